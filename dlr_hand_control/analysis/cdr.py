"""Vectorised CDR decoding of ``sensor_msgs/JointState`` and ``trajectory_msgs/JointTrajectory``.

A stream of JointState messages from one publisher has the same byte layout in every message:
the same names, the same array sizes, hence the same length and the same offsets of the
``position``/``velocity``/``effort`` doubles. This module parses the layout of one message in
Python, checks with numpy which messages of a block share it (same length, same bytes in the
frame id, names and every sequence length), and decodes all of those at once by gathering a
``(messages, length)`` byte matrix and viewing the columns as ``float64``. Messages that do not
share the layout are parsed one by one, so the result is always complete.

CDR (XCDR1, little endian, as rmw_fastrtps writes it): 4 bytes encapsulation header, then
fields aligned to their size relative to the end of that header; strings are a uint32 length
(including the terminating NUL) and the bytes; sequences a uint32 count and the elements.
"""

from __future__ import annotations

import struct
from typing import TYPE_CHECKING, Any, Generic, NamedTuple, TypeVar

import numpy as np

if TYPE_CHECKING:
    from collections.abc import Sequence

    from dlr_hand_control.bag.scan import MessageBlock

_ENCAPSULATION = 4
_L = TypeVar('_L')
_LITTLE_ENDIAN_IDS = {b'\x00\x01', b'\x00\x03'}


class CdrError(ValueError):
    """A message is not valid CDR of the expected type."""


class _Cursor:
    """Reads CDR fields from one payload, tracking the offset of each array it meets."""

    def __init__(self, data: bytes) -> None:
        if len(data) < _ENCAPSULATION or data[:2] not in _LITTLE_ENDIAN_IDS:
            msg = 'not little-endian CDR (bad encapsulation header)'
            raise CdrError(msg)
        self.data = data
        self.pos = _ENCAPSULATION
        self.checks: list[tuple[int, int]] = []
        """(offset, length) byte ranges every message of the same layout has identical."""

    def align(self, size: int) -> None:
        rel = self.pos - _ENCAPSULATION
        self.pos += (-rel) % size

    def u32(self, *, check: bool = False) -> int:
        self.align(4)
        if self.pos + 4 > len(self.data):
            msg = 'message ends inside a uint32'
            raise CdrError(msg)
        value: int = struct.unpack_from('<I', self.data, self.pos)[0]
        if check:
            self.checks.append((self.pos, 4))
        self.pos += 4
        return value

    def time(self) -> int:
        """Read a builtin_interfaces Time/Duration; return its offset."""
        self.align(4)
        offset = self.pos
        self.pos += 8
        if self.pos > len(self.data):
            msg = 'message ends inside a time stamp'
            raise CdrError(msg)
        return offset

    def string(self) -> str:
        start = self.pos
        length = self.u32()
        end = self.pos + length
        if end > len(self.data) or length == 0:
            msg = 'bad string length'
            raise CdrError(msg)
        text = self.data[self.pos:end - 1].decode('utf-8', errors='replace')
        self.pos = end
        self.checks.append((start, end - start))
        return text

    def strings(self) -> tuple[str, ...]:
        count = self.u32(check=True)
        return tuple(self.string() for _ in range(count))

    def doubles(self) -> tuple[int, int]:
        """Skip a float64 sequence; return (offset of the first double, count)."""
        count = self.u32(check=True)
        if count:  # an empty sequence has no element to align (as fastcdr and rosbags do)
            self.align(8)
        offset = self.pos
        self.pos += 8 * count
        if self.pos > len(self.data):
            msg = 'message ends inside a float64 sequence'
            raise CdrError(msg)
        return offset, count


class JointStateLayout(NamedTuple):
    """Byte layout of one JointState message."""

    length: int
    stamp: int
    names: tuple[str, ...]
    position: tuple[int, int]
    velocity: tuple[int, int]
    effort: tuple[int, int]
    checks: tuple[tuple[int, int], ...]


def joint_state_layout(data: bytes) -> JointStateLayout:
    """Parse the layout of one JointState CDR payload.

    Raises:
        CdrError: The payload is not a JointState.
    """
    cursor = _Cursor(data)
    stamp = cursor.time()
    cursor.string()
    names = cursor.strings()
    position = cursor.doubles()
    velocity = cursor.doubles()
    effort = cursor.doubles()
    if cursor.pos != len(data):
        msg = f'JointState of {len(data)} bytes has {len(data) - cursor.pos} trailing bytes'
        raise CdrError(msg)
    return JointStateLayout(len(data), stamp, names, position, velocity, effort,
                            tuple(cursor.checks))


class TrajectoryLayout(NamedTuple):
    """Byte layout of one JointTrajectory message; the last point is the one decoded."""

    length: int
    stamp: int
    names: tuple[str, ...]
    positions: tuple[int, int]
    velocities: tuple[int, int]
    accelerations: tuple[int, int]
    effort: tuple[int, int]
    time_from_start: int
    checks: tuple[tuple[int, int], ...]


def trajectory_layout(data: bytes) -> TrajectoryLayout:
    """Parse the layout of one JointTrajectory CDR payload (its last point is kept).

    Raises:
        CdrError: The payload is not a JointTrajectory or has no point.
    """
    cursor = _Cursor(data)
    stamp = cursor.time()
    cursor.string()
    names = cursor.strings()
    points = cursor.u32(check=True)
    if points == 0:
        msg = 'JointTrajectory without points'
        raise CdrError(msg)
    for _ in range(points):
        positions, velocities = cursor.doubles(), cursor.doubles()
        accelerations, effort = cursor.doubles(), cursor.doubles()
        time_from_start = cursor.time()
    if cursor.pos != len(data):
        msg = f'JointTrajectory of {len(data)} bytes has trailing bytes'
        raise CdrError(msg)
    return TrajectoryLayout(len(data), stamp, names, positions, velocities, accelerations,
                            effort, time_from_start, tuple(cursor.checks))


class JointStateGroup(NamedTuple):
    """Messages of one topic that name the same joints, decoded column-wise.

    ``position``/``velocity``/``effort`` are ``(messages, len(names))`` arrays in the message's
    units (rad, rad/s, N·m or A as the topic defines); an array the messages leave empty is
    NaN (a read-only broadcast view when no message of the group filled it).
    """

    names: tuple[str, ...]
    stamp_ns: np.ndarray
    log_time_ns: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    effort: np.ndarray


class TrajectoryGroup(NamedTuple):
    """JointTrajectory messages with the same joint names: the (last) point of each."""

    names: tuple[str, ...]
    stamp_ns: np.ndarray
    log_time_ns: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    accelerations: np.ndarray
    effort: np.ndarray
    time_from_start_ns: np.ndarray


def _rows(block: MessageBlock, index: np.ndarray, length: int) -> np.ndarray:
    """The payloads ``index`` of a block, all ``length`` bytes long, as a (n, length) matrix."""
    # A zero-copy window view of the buffer; indexing its first axis copies whole rows.
    windows = np.lib.stride_tricks.sliding_window_view(block.buffer, length)
    rows: np.ndarray = windows[block.offsets[index]]
    return rows


def _stamps(rows: np.ndarray, offset: int) -> np.ndarray:
    raw = np.ascontiguousarray(rows[:, offset:offset + 8])
    sec = raw[:, :4].copy().view('<i4').reshape(-1).astype(np.int64)
    nanosec = raw[:, 4:].copy().view('<u4').reshape(-1).astype(np.int64)
    return sec * 1_000_000_000 + nanosec


class _Absent(NamedTuple):
    """An array the messages left empty: ``rows`` rows of NaN, allocated only if needed."""

    rows: int
    width: int


def _doubles(rows: np.ndarray, field: tuple[int, int], width: int) -> np.ndarray | _Absent:
    offset, count = field
    if count == 0:
        return _Absent(rows.shape[0], width)
    if count != width:
        msg = f'array of {count} values for {width} names'
        raise CdrError(msg)
    raw = np.ascontiguousarray(rows[:, offset:offset + 8 * count])
    return raw.view('<f8').reshape(rows.shape[0], count)


def _in_order(key: np.ndarray, columns: Sequence[np.ndarray]) -> list[np.ndarray]:
    """``columns`` reordered by ``key`` (stable); untouched when already in order."""
    if key.size < 2 or bool(np.all(key[1:] >= key[:-1])):
        return list(columns)
    order = np.argsort(key, kind='stable')
    # An all-NaN broadcast column (stride 0) is the same in any order.
    return [c if c.ndim and c.strides[0] == 0 else c[order] for c in columns]


class _LayoutCache(Generic[_L]):
    """Layouts seen so far with their reference bytes and check masks (few per topic)."""

    def __init__(self) -> None:
        self._entries: list[tuple[_L, np.ndarray, np.ndarray, int, int]] = []

    def add(self, layout: _L, reference: np.ndarray) -> None:
        mask = np.zeros(reference.size, dtype=bool)
        for offset, size in layout.checks:  # type: ignore[attr-defined]
            mask[offset:offset + size] = True
        columns = np.flatnonzero(mask)
        first, last = (int(columns[0]), int(columns[-1]) + 1) if columns.size else (0, 0)
        self._entries.append((layout, reference[first:last].copy(), ~mask[first:last],
                              first, last))

    def _entry(self, layout: _L) -> tuple[_L, np.ndarray, np.ndarray, int, int]:
        for entry in self._entries:
            if entry[0] is layout:
                return entry
        msg = 'layout not in cache'
        raise KeyError(msg)

    def matches(self, layout: _L, rows: np.ndarray) -> np.ndarray:
        """Which rows share ``layout`` (same bytes in every checked range)."""
        _, reference, free, first, last = self._entry(layout)
        if first == last:
            return np.ones(rows.shape[0], dtype=bool)
        same: np.ndarray = ((rows[:, first:last] == reference) | free).all(axis=1)
        return same

    def find(self, row: np.ndarray, length: int) -> _L | None:
        """A cached layout of this length whose checked bytes ``row`` has, if any."""
        for layout, reference, free, first, last in self._entries:
            if layout.length == length and (  # type: ignore[attr-defined]
                    (row[first:last] == reference) | free).all():
                return layout
        return None


class _GroupBuilder:
    """Collects decoded column blocks per name tuple."""

    def __init__(self) -> None:
        self.parts: dict[tuple[str, ...], list[tuple[np.ndarray | _Absent, ...]]] = {}

    def add(self, names: tuple[str, ...], *columns: np.ndarray | _Absent) -> None:
        self.parts.setdefault(names, []).append(columns)

    def concatenated(self) -> dict[tuple[str, ...], list[np.ndarray]]:
        """The columns joined per name tuple; the parts are released as they are joined."""
        out = {}
        while self.parts:
            names, parts = self.parts.popitem()
            columns = list(zip(*parts, strict=True))
            del parts
            out[names] = [_join(c) for c in columns]
        return out


def _join(parts: Sequence[np.ndarray | _Absent]) -> np.ndarray:
    """Concatenate column parts; all-absent parts become one read-only NaN view (no memory)."""
    if all(isinstance(p, _Absent) for p in parts):
        rows = sum(p.rows for p in parts if isinstance(p, _Absent))
        width = next(p.width for p in parts if isinstance(p, _Absent))
        return np.broadcast_to(np.float64(np.nan), (rows, width))
    return np.concatenate([np.full((p.rows, p.width), np.nan) if isinstance(p, _Absent) else p
                           for p in parts])


class JointStateDecoder:
    """Accumulates JointState blocks of one topic; :meth:`groups` returns the decoded data.

    Messages that fail to decode are counted in :attr:`rejected` (with the first reason kept
    in :attr:`first_error`), not raised.
    """

    def __init__(self) -> None:
        self._builder = _GroupBuilder()
        self._layouts: _LayoutCache[Any] = _LayoutCache()
        self.rejected = 0
        self.first_error: str | None = None
        self.count = 0

    def add_block(self, block: MessageBlock) -> None:
        """Decode every message of one scanner block."""
        lengths = block.lengths
        for length in np.unique(lengths):
            index = np.flatnonzero(lengths == length)
            self._decode_same_length(block, index, int(length))

    def _decode_same_length(self, block: MessageBlock, index: np.ndarray, length: int) -> None:
        rows = _rows(block, index, length)
        pending = np.ones(index.size, dtype=bool)
        while pending.any():
            first = int(np.flatnonzero(pending)[0])
            layout = self._layouts.find(rows[first], length)
            if layout is None:
                try:
                    layout = joint_state_layout(rows[first].tobytes())
                except CdrError as err:
                    self._reject(str(err))
                    pending[first] = False
                    continue
                self._layouts.add(layout, rows[first])
            same = pending & self._layouts.matches(layout, rows)
            selected = rows[same]
            width = len(layout.names)
            try:
                columns = (_doubles(selected, layout.position, width),
                           _doubles(selected, layout.velocity, width),
                           _doubles(selected, layout.effort, width))
            except CdrError as err:
                self._reject(str(err), int(same.sum()))
            else:
                self._builder.add(layout.names, _stamps(selected, layout.stamp),
                                  block.log_time_ns[index[same]], *columns)
                self.count += int(same.sum())
            pending &= ~same

    def _reject(self, reason: str, count: int = 1) -> None:
        self.rejected += count
        if self.first_error is None:
            self.first_error = reason

    def groups(self) -> list[JointStateGroup]:
        """The decoded messages, one group per distinct name tuple, in stamp order.

        Hands the data over: a second call returns only what was added since.
        """
        out = []
        for names, columns in self._builder.concatenated().items():
            stamp, log, pos, vel, eff = _in_order(columns[0], columns)
            out.append(JointStateGroup(names, stamp, log, pos, vel, eff))
        return out


class TrajectoryDecoder:
    """Accumulates JointTrajectory blocks of one topic (the last point of each message)."""

    def __init__(self) -> None:
        self._builder = _GroupBuilder()
        self._layouts: _LayoutCache[Any] = _LayoutCache()
        self.rejected = 0
        self.first_error: str | None = None
        self.count = 0

    def add_block(self, block: MessageBlock) -> None:
        """Decode every message of one scanner block."""
        lengths = block.lengths
        for length in np.unique(lengths):
            index = np.flatnonzero(lengths == length)
            rows = _rows(block, index, int(length))
            pending = np.ones(index.size, dtype=bool)
            while pending.any():
                first = int(np.flatnonzero(pending)[0])
                layout = self._layouts.find(rows[first], int(length))
                if layout is None:
                    try:
                        layout = trajectory_layout(rows[first].tobytes())
                    except CdrError as err:
                        self._reject(str(err))
                        pending[first] = False
                        continue
                    self._layouts.add(layout, rows[first])
                same = pending & self._layouts.matches(layout, rows)
                selected = rows[same]
                width = len(layout.names)
                try:
                    columns = (_doubles(selected, layout.positions, width),
                               _doubles(selected, layout.velocities, width),
                               _doubles(selected, layout.accelerations, width),
                               _doubles(selected, layout.effort, width))
                except CdrError as err:
                    self._reject(str(err), int(same.sum()))
                else:
                    self._builder.add(layout.names, _stamps(selected, layout.stamp),
                                      block.log_time_ns[index[same]], *columns,
                                      _stamps(selected, layout.time_from_start))
                    self.count += int(same.sum())
                pending &= ~same

    def _reject(self, reason: str, count: int = 1) -> None:
        self.rejected += count
        if self.first_error is None:
            self.first_error = reason

    def groups(self) -> list[TrajectoryGroup]:
        """The decoded messages, one group per distinct joint-name tuple, in log-time order.

        Hands the data over: a second call returns only what was added since.
        """
        out = []
        for names, cols in self._builder.concatenated().items():
            stamp, log, pos, vel, acc, eff, tfs = _in_order(cols[1], cols)
            out.append(TrajectoryGroup(names, stamp, log, pos, vel, acc, eff, tfs))
        return out


# -- encoding (synthetic recordings, benchmarks; the inverse of the decoders) ----------------


class _Encoder:
    """Builds one CDR payload field by field (little endian, XCDR1 alignment)."""

    def __init__(self) -> None:
        self.buffer = bytearray(b'\x00\x01\x00\x00')
        self.doubles_at: list[int] = []
        self.stamps_at: list[int] = []

    def align(self, size: int) -> None:
        rel = len(self.buffer) - _ENCAPSULATION
        self.buffer.extend(b'\x00' * ((-rel) % size))

    def u32(self, value: int) -> None:
        self.align(4)
        self.buffer.extend(struct.pack('<I', value))

    def time(self) -> None:
        self.align(4)
        self.stamps_at.append(len(self.buffer))
        self.buffer.extend(b'\x00' * 8)

    def string(self, text: str) -> None:
        data = text.encode('utf-8') + b'\x00'
        self.u32(len(data))
        self.buffer.extend(data)

    def doubles(self, count: int) -> None:
        self.u32(count)
        if count:
            self.align(8)
        self.doubles_at.append(len(self.buffer))
        self.buffer.extend(b'\x00' * (8 * count))


def _fill(template: _Encoder, stamps_ns: Sequence[np.ndarray],
          arrays: Sequence[np.ndarray | None]) -> list[bytes]:
    rows = np.tile(np.frombuffer(bytes(template.buffer), dtype=np.uint8),
                   (len(stamps_ns[0]), 1))
    for offset, stamp in zip(template.stamps_at, stamps_ns, strict=True):
        sec, nanosec = np.divmod(np.asarray(stamp, dtype=np.int64), 1_000_000_000)
        rows[:, offset:offset + 4] = sec.astype('<i4').view(np.uint8).reshape(-1, 4)
        rows[:, offset + 4:offset + 8] = nanosec.astype('<u4').view(np.uint8).reshape(-1, 4)
    for offset, values in zip(template.doubles_at, arrays, strict=True):
        if values is None or not values.shape[1]:
            continue
        data = np.ascontiguousarray(values, dtype='<f8').view(np.uint8)
        rows[:, offset:offset + data.shape[1]] = data
    return [row.tobytes() for row in rows]


def encode_joint_states(
    names: Sequence[str],
    stamp_ns: np.ndarray,
    position: np.ndarray | None,
    velocity: np.ndarray | None = None,
    effort: np.ndarray | None = None,
    *,
    frame_id: str = '',
) -> list[bytes]:
    """CDR payloads of ``sensor_msgs/JointState`` messages, one per row (vectorised).

    Arrays are ``(messages, len(names))``; None leaves that array empty in every message.
    """
    template = _Encoder()
    template.time()
    template.string(frame_id)
    template.u32(len(names))
    for name in names:
        template.string(name)
    arrays = (position, velocity, effort)
    for values in arrays:
        template.doubles(0 if values is None else len(names))
    return _fill(template, [stamp_ns], arrays)


def encode_trajectories(
    names: Sequence[str],
    stamp_ns: np.ndarray,
    positions: np.ndarray,
    velocities: np.ndarray | None = None,
    accelerations: np.ndarray | None = None,
    effort: np.ndarray | None = None,
    time_from_start_ns: np.ndarray | None = None,
) -> list[bytes]:
    """CDR payloads of one-point ``trajectory_msgs/JointTrajectory`` messages, one per row."""
    template = _Encoder()
    template.time()
    template.string('')
    template.u32(len(names))
    for name in names:
        template.string(name)
    template.u32(1)
    arrays = (positions, velocities, accelerations, effort)
    for values in arrays:
        template.doubles(0 if values is None else len(names))
    template.time()
    tfs = (np.zeros(len(stamp_ns), dtype=np.int64) if time_from_start_ns is None
           else time_from_start_ns)
    return _fill(template, [stamp_ns, tfs], arrays)
