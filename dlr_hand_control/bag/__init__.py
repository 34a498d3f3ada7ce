"""ROS-free bag core: rosbag2/MCAP writing, reading, scanning and repair (no rclpy import).

* :class:`BagWriter` -- rosbag2 v9 bags with MCAP storage through rosbags, zstd chunks, QoS in
  the metadata, bounded open chunks (crash loss), optional splitting.
* :class:`BagReader` -- rosbags ``AnyReader`` with typed records and clear errors.
* :class:`McapScanner` -- fast, truncation-tolerant chunk-wise reading for the analysis.
* :func:`repair_bag` -- rebuild a bag whose writer was killed.
"""

from __future__ import annotations

from .errors import (
    BagCorruptError,
    BagError,
    BagExistsError,
    BagMissingError,
    BagWriteError,
    MessageDefinitionError,
)
from .msgdefs import MessageDefinition, MessageDefinitionSource
from .reader import BagInfo, BagReader, BagRecord, TopicInfo, check_bag_dir, read_info
from .repair import FileRepair, FileStatus, RepairReport, repair_bag
from .restamp import read_stamp_ns, with_stamp_ns
from .scan import McapScanner, MessageBlock, ScanReport, scan_counts
from .writer import BagWriter, ChunkCompression, FileStats, TopicHandle, WriterOptions

__all__ = [
    'BagCorruptError',
    'BagError',
    'BagExistsError',
    'BagInfo',
    'BagMissingError',
    'BagReader',
    'BagRecord',
    'BagWriteError',
    'BagWriter',
    'ChunkCompression',
    'FileRepair',
    'FileStats',
    'FileStatus',
    'McapScanner',
    'MessageBlock',
    'MessageDefinition',
    'MessageDefinitionError',
    'MessageDefinitionSource',
    'RepairReport',
    'ScanReport',
    'TopicHandle',
    'TopicInfo',
    'WriterOptions',
    'check_bag_dir',
    'read_info',
    'read_stamp_ns',
    'repair_bag',
    'scan_counts',
    'with_stamp_ns',
]
