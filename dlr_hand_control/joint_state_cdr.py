"""``sensor_msgs/JointState`` as CDR bytes, without rclpy: fast decode and in-place encode.

The controller node runs one cycle per hand state at 1 kHz. Converting a JointState between
its C and Python forms costs rclpy 20-50 µs per message (mostly the name strings: 16 in a
joint state, 72 in a controller state), so the node subscribes raw (``raw=True``) and
publishes serialized bytes:

* :class:`JointStateDecoder` parses a message once per distinct layout (the name block) and
  then reads the stamp and the three float64 arrays straight out of the bytes;
* :class:`JointStateWriter` holds one serialized message for fixed names and array lengths
  whose stamp and arrays are overwritten in place each cycle.

Format: the ROS 2 default, plain little-endian CDR with a 4-byte encapsulation header
(``00 01 00 00``); alignment is relative to the end of that header; a float64 sequence is
aligned to 8 before its first element only when it has elements. Stamps are integer
nanoseconds.
"""

from __future__ import annotations

import struct
from typing import Any, NamedTuple

import numpy as np

FloatArray = np.ndarray[Any, np.dtype[np.float64]]

_HEADER = b'\x00\x01\x00\x00'  # CDR, little endian, no options
_BASE = 4                       # alignment origin: the end of the encapsulation header
_STAMP = struct.Struct('<iI')
_UINT32 = struct.Struct('<I')
_NS_PER_S = 1_000_000_000
#: A message longer than this is not a plausible JointState of a hand (defensive bound).
_MAX_COUNT = 100_000


class CdrError(ValueError):
    """Bytes that are not a little-endian CDR ``sensor_msgs/JointState``."""


class DecodedJointState(NamedTuple):
    """One JointState: stamp [ns], names, and read-only float64 arrays (views of the bytes)."""

    stamp_ns: int
    names: tuple[str, ...]
    position: FloatArray
    velocity: FloatArray
    effort: FloatArray


class _Layout(NamedTuple):
    names_end: int           # offset just after the name sequence
    name_block: bytes        # bytes 12..names_end (frame_id and names)
    names: tuple[str, ...]
    arrays: tuple[tuple[int, int], tuple[int, int], tuple[int, int]]  # (offset, count)


def _align(offset: int, size: int) -> int:
    return offset + (-(offset - _BASE)) % size


def _parse_layout(blob: bytes) -> _Layout:
    """Walk the message once: names and where the three arrays lie."""
    if len(blob) < 16 or blob[:2] != _HEADER[:2]:
        msg = f'not a little-endian CDR message (header {bytes(blob[:4])!r})'
        raise CdrError(msg)
    try:
        offset = 12
        (frame_length,) = _UINT32.unpack_from(blob, offset)
        offset += 4 + frame_length
        offset = _align(offset, 4)
        (count,) = _UINT32.unpack_from(blob, offset)
        if count > _MAX_COUNT:
            msg = f'{count} joint names'
            raise CdrError(msg)
        offset += 4
        names = []
        for _ in range(count):
            offset = _align(offset, 4)
            (length,) = _UINT32.unpack_from(blob, offset)
            start = offset + 4
            end = start + length
            if length == 0 or end > len(blob):
                msg = 'truncated or malformed joint name'
                raise CdrError(msg)
            names.append(bytes(blob[start:end - 1]).decode('utf-8', errors='replace'))
            offset = end
        names_end = offset
        arrays = []
        for _ in range(3):
            offset = _align(offset, 4)
            (length,) = _UINT32.unpack_from(blob, offset)
            offset += 4
            if length:
                offset = _align(offset, 8)
            if length > _MAX_COUNT or offset + 8 * length > len(blob):
                msg = 'truncated float64 sequence'
                raise CdrError(msg)
            arrays.append((offset, length))
            offset += 8 * length
    except struct.error as err:
        msg = f'truncated JointState ({len(blob)} bytes)'
        raise CdrError(msg) from err
    return _Layout(names_end, bytes(blob[12:names_end]), tuple(names),
                   (arrays[0], arrays[1], arrays[2]))


class JointStateDecoder:
    """Decodes serialized JointStates, parsing each distinct layout only once.

    Messages of one publisher have the same names every time, so after the first message a
    decode is a length lookup, one bytes comparison of the name block and three
    ``numpy.frombuffer`` views.
    """

    def __init__(self, *, capacity: int = 16) -> None:
        self._layouts: dict[int, _Layout] = {}
        self._capacity = capacity

    def decode(self, blob: bytes) -> DecodedJointState:
        """Stamp, names and arrays of one serialized JointState.

        Raises:
            CdrError: the bytes are not a little-endian CDR JointState.
        """
        layout = self._layouts.get(len(blob))
        if layout is None or blob[12:layout.names_end] != layout.name_block:
            layout = _parse_layout(blob)
            if len(self._layouts) >= self._capacity:
                self._layouts.clear()
            self._layouts[len(blob)] = layout
        if blob[:2] != _HEADER[:2]:
            msg = 'not a little-endian CDR message'
            raise CdrError(msg)
        sec, nanosec = _STAMP.unpack_from(blob, 4)
        (p_off, p_n), (v_off, v_n), (e_off, e_n) = layout.arrays
        return DecodedJointState(
            sec * _NS_PER_S + nanosec, layout.names,
            np.frombuffer(blob, '<f8', p_n, p_off), np.frombuffer(blob, '<f8', v_n, v_off),
            np.frombuffer(blob, '<f8', e_n, e_off))


def encode_joint_state(
    stamp_ns: int,
    names: list[str] | tuple[str, ...],
    position: Any = (),
    velocity: Any = (),
    effort: Any = (),
    *,
    frame_id: str = '',
) -> bytes:
    """Serialize one JointState (zero padding) exactly as rclpy's serializer lays it out."""
    out = bytearray(_HEADER)
    sec, nanosec = divmod(int(stamp_ns), _NS_PER_S)
    out += _STAMP.pack(sec, nanosec)

    def pad(size: int) -> None:
        out.extend(bytes((-(len(out) - _BASE)) % size))

    def string(text: str) -> None:
        pad(4)
        data = text.encode('utf-8') + b'\x00'
        out.extend(_UINT32.pack(len(data)))
        out.extend(data)

    string(frame_id)
    pad(4)
    out.extend(_UINT32.pack(len(names)))
    for name in names:
        string(name)
    for values in (position, velocity, effort):
        array = np.asarray(values, dtype='<f8').reshape(-1)
        pad(4)
        out.extend(_UINT32.pack(array.size))
        if array.size:
            pad(8)
            out.extend(array.tobytes())
    return bytes(out)


class JointStateWriter:
    """One serialized JointState for fixed names and array lengths, rewritten in place.

    Write into :attr:`position`, :attr:`velocity` and :attr:`effort` (float64 numpy views of
    the message bytes), then :meth:`serialized` stamps the message and returns its bytes for
    ``Publisher.publish``.
    """

    def __init__(self, names: list[str] | tuple[str, ...], *, position: int = 0,
                 velocity: int = 0, effort: int = 0) -> None:
        self.names = tuple(names)
        blob = encode_joint_state(0, self.names, np.zeros(position), np.zeros(velocity),
                                  np.zeros(effort))
        self._buffer = bytearray(blob)
        layout = _parse_layout(blob)
        views = [np.frombuffer(self._buffer, '<f8', count, offset)
                 for offset, count in layout.arrays]
        self.position: FloatArray = views[0]
        self.velocity: FloatArray = views[1]
        self.effort: FloatArray = views[2]

    def serialized(self, stamp_ns: int) -> bytes:
        """The message bytes with ``header.stamp`` = ``stamp_ns`` [ns]."""
        sec, nanosec = divmod(int(stamp_ns), _NS_PER_S)
        _STAMP.pack_into(self._buffer, 4, sec, nanosec)
        return bytes(self._buffer)
