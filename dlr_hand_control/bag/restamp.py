"""Shift the ``header.stamp`` of a serialised ROS 2 message without deserialising it.

A message whose first field is ``std_msgs/Header`` starts, after the 4-byte CDR encapsulation
header, with ``stamp.sec`` (int32) and ``stamp.nanosec`` (uint32), aligned to 4 bytes from the
start of the payload, so the stamp sits at bytes 4..12 in the byte order the encapsulation
names. Replaying a bag into a live system with stamps moved onto the playback clock keeps
nodes that schedule by stamp (the controllers' reference schedule, the glove bridge's stale and
future checks) working as they did when the bag was recorded.
"""

from __future__ import annotations

import struct

from dlr_hand_control.bag.errors import BagError

#: Encapsulation kinds (second byte of the CDR header) and their byte order.
_BYTE_ORDER = {0x00: '>', 0x01: '<'}
_STAMP = slice(4, 12)


def read_stamp_ns(data: bytes) -> int:
    """The ``header.stamp`` of a serialised header-first message [ns].

    Raises:
        BagError: The bytes are too short or not plain CDR.
    """
    order = _byte_order(data)
    sec, nanosec = struct.unpack(f'{order}iI', data[_STAMP])
    return int(sec) * 1_000_000_000 + int(nanosec)


def with_stamp_ns(data: bytes, stamp_ns: int) -> bytes:
    """A copy of ``data`` whose ``header.stamp`` is ``stamp_ns`` (>= 0) [ns].

    Raises:
        BagError: The bytes are too short or not plain CDR, or the stamp is negative.
    """
    if stamp_ns < 0:
        msg = f'cannot restamp a message to a negative time ({stamp_ns} ns)'
        raise BagError(msg)
    order = _byte_order(data)
    sec, nanosec = divmod(stamp_ns, 1_000_000_000)
    return data[:4] + struct.pack(f'{order}iI', sec, nanosec) + data[12:]


def _byte_order(data: bytes) -> str:
    if len(data) < 12 or data[0] != 0x00 or data[1] not in _BYTE_ORDER:
        msg = (f'not a CDR message with a header ({len(data)} bytes, encapsulation '
               f'{bytes(data[:2]).hex() or "none"})')
        raise BagError(msg)
    return _BYTE_ORDER[data[1]]
