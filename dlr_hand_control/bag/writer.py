"""Crash-tolerant rosbag2 writer: MCAP storage through rosbags, bounded open chunks, splitting.

The MCAP writer of rosbags (0.11.9) keeps the chunk it is filling in memory and writes it to the
file when it exceeds 1 MiB; the chunk index, statistics and footer are only written at close.
After a SIGKILL or power loss the file therefore ends after the last chunk that reached the
file, and everything in the open chunk is gone. This module bounds that loss:

* a chunk is closed when it holds ``chunk_max_bytes`` (at most rosbags' own 1 MiB bound) or
  when its first message is ``chunk_max_age_ns`` old (wall clock, checked by :meth:`poll`);
* every closed chunk is flushed from Python's buffer to the OS, and ``fsync``-ed when asked,
  so it survives a killed process (flush) or a power loss (fsync);
* chunks are zstd-compressed (the only chunk compression rosbags' MCAP writer offers; the
  metadata then says ``compression_mode: ''`` as rosbag2 does for storage-level compression).

``dlr_hand_control.bag.repair`` rebuilds ``metadata.yaml`` and a complete MCAP from what
reached the disk.

Split files are named like rosbag2 names them, ``<bag>_0.mcap``, ``<bag>_1.mcap``, ...; every
file repeats all schemas and channels so each one can be read alone.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass
from enum import IntEnum
from io import StringIO
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal, NamedTuple

from rosbags.interfaces import Connection
from rosbags.rosbag2 import StoragePlugin, Writer, WriterError
from rosbags.rosbag2.enums import CompressionFormat, CompressionMode
from rosbags.rosbag2.storage_mcap import McapWriter
from ruamel.yaml import YAML

from .errors import BagExistsError, BagWriteError
from .msgdefs import MessageDefinitionSource, normalize_msgtype

if TYPE_CHECKING:
    from collections.abc import Mapping, Sequence
    from types import TracebackType
    from typing import Self

    from rosbags.interfaces import Qos

    from .msgdefs import MessageDefinition

#: rosbags' MCAP writer closes a chunk itself once it exceeds this many bytes (uncompressed).
ROSBAGS_CHUNK_BYTES = 2**20


class ChunkCompression(IntEnum):
    """Compression of MCAP chunks."""

    NONE = 0
    ZSTD = 1


@dataclass(frozen=True)
class WriterOptions:
    """How a bag is written.

    Attributes:
        compression: Chunk compression (zstd by default).
        chunk_max_bytes: Close a chunk once it holds this many uncompressed bytes (1 to 1 MiB).
        chunk_max_age_ns: Close a chunk when its first message is this old [ns] (wall clock,
            checked by :meth:`BagWriter.poll`); 0 disables the age bound.
        split_max_bytes: Start a new ``.mcap`` file once the current one reaches this size [B];
            0 never splits by size.
        split_max_duration_ns: Start a new file once the current one spans this much log time
            [ns]; 0 never splits by duration.
        fsync: ``fsync`` each closed chunk (survives power loss, not only a killed process).
    """

    compression: ChunkCompression = ChunkCompression.ZSTD
    chunk_max_bytes: int = ROSBAGS_CHUNK_BYTES
    chunk_max_age_ns: int = 500_000_000
    split_max_bytes: int = 0
    split_max_duration_ns: int = 0
    fsync: bool = True

    def __post_init__(self) -> None:
        if not 1 <= self.chunk_max_bytes <= ROSBAGS_CHUNK_BYTES:
            msg = (f'chunk_max_bytes must be in [1, {ROSBAGS_CHUNK_BYTES}] (the rosbags MCAP '
                   f'writer bound), got {self.chunk_max_bytes}')
            raise ValueError(msg)
        for name in ('chunk_max_age_ns', 'split_max_bytes', 'split_max_duration_ns'):
            if getattr(self, name) < 0:
                msg = f'{name} must be >= 0, got {getattr(self, name)}'
                raise ValueError(msg)


class TopicHandle(NamedTuple):
    """A topic added to a :class:`BagWriter`; pass it to :meth:`BagWriter.write`."""

    id: int
    name: str
    msgtype: str


class FileStats(NamedTuple):
    """One ``.mcap`` file of a bag as listed in ``metadata.yaml``."""

    path: Path
    message_count: int
    start_ns: int
    end_ns: int


class _McapFile(McapWriter):
    """rosbags' MCAP storage writer with a chosen file name, a chunk bound and flushed chunks."""

    def __init__(self, bag_dir: Path, file_name: str, compression: CompressionMode,
                 options: WriterOptions) -> None:
        # rosbags names the file <bag>/<bag>.mcap; rename it right away to the split name
        # (the open handle keeps writing to the renamed file).
        super().__init__(bag_dir, compression)
        target = bag_dir / file_name
        if target != self.path:
            self.path.rename(target)
            self.path = target
        self._chunk_max_bytes = options.chunk_max_bytes
        self._chunk_max_age_ns = options.chunk_max_age_ns
        self._fsync = options.fsync
        self._chunk_opened_ns: int | None = None
        self.message_count = 0
        self.start_ns = 2**63 - 1
        self.end_ns = 0

    def write(self, connection: Connection, timestamp: int, data: bytes | memoryview) -> None:
        if self._chunk_opened_ns is None:
            self._chunk_opened_ns = time.monotonic_ns()
        super().write(connection, timestamp, data)
        self.message_count += 1
        self.start_ns = min(self.start_ns, timestamp)
        self.end_ns = max(self.end_ns, timestamp)
        if self.chunk.bio.tell() >= self._chunk_max_bytes:
            self.close_chunk()

    def close_chunk(self) -> None:
        super().close_chunk()
        self._chunk_opened_ns = None
        self.bio.flush()
        if self._fsync:
            os.fsync(self.bio.fileno())

    def poll(self, now_ns: int) -> bool:
        """Close the open chunk if it is older than the age bound; return whether it did."""
        opened = self._chunk_opened_ns
        if opened is None or not self._chunk_max_age_ns:
            return False
        if now_ns - opened >= self._chunk_max_age_ns:
            self.close_chunk()
            return True
        return False

    @property
    def bytes_on_disk(self) -> int:
        """Bytes handed to the file so far (the open chunk is not included)."""
        return self.bio.tell()


class _SplitStorage:
    """Storage plugin for rosbags' ``Writer``: one or more :class:`_McapFile` in a bag dir."""

    def __init__(self, path: Path, compression: CompressionMode, *,
                 options: WriterOptions) -> None:
        self._dir = path
        self._compression = compression
        self._options = options
        self._msgtypes: list[Connection] = []
        self._connections: list[tuple[Connection, str]] = []
        self.closed_files: list[_McapFile] = []
        self.current = self._new_file()

    @property
    def path(self) -> Path:
        return self.current.path

    def _new_file(self) -> _McapFile:
        index = len(self.closed_files)
        mcap = _McapFile(self._dir, f'{self._dir.name}_{index}.mcap', self._compression,
                         self._options)
        for connection in self._msgtypes:
            mcap.add_msgtype(connection)
        for connection, qos in self._connections:
            mcap.add_connection(connection, qos)
        return mcap

    def add_msgtype(self, connection: Connection) -> None:
        self._msgtypes.append(connection)
        self.current.add_msgtype(connection)

    def add_connection(self, connection: Connection, offered_qos_profiles: str) -> None:
        self._connections.append((connection, offered_qos_profiles))
        self.current.add_connection(connection, offered_qos_profiles)

    def write(self, connection: Connection, timestamp: int, data: bytes | memoryview) -> None:
        current = self.current
        options = self._options
        if current.message_count and (
            (options.split_max_bytes and current.bytes_on_disk >= options.split_max_bytes)
            or (options.split_max_duration_ns
                and timestamp - current.start_ns >= options.split_max_duration_ns)
        ):
            current.close(9, '')
            self.closed_files.append(current)
            self.current = current = self._new_file()
        current.write(connection, timestamp, data)

    def close(self, version: int, metadata: str) -> None:
        self.current.close(version, metadata)

    def abort(self) -> None:
        self.current.abort()

    @property
    def files(self) -> list[_McapFile]:
        return [*self.closed_files, self.current]


class BagWriter:
    """Writes a rosbag2 bag (metadata.yaml + MCAP files) from serialized CDR messages.

    Use as a context manager; on a clean exit ``metadata.yaml`` is written, on an exception the
    files are closed without index (``repair_bag`` can still recover them). Not thread-safe:
    call it from one thread (the recorder runs it in its writer thread).

    Args:
        path: Bag directory to create; it must not exist (bags are never overwritten).
        options: Chunking, compression and splitting.
        definitions: Where message definitions come from (default: installed ``.msg`` files,
            then rosbags' Jazzy typestore).
        custom_data: String pairs stored under ``custom_data`` in metadata.yaml.
    """

    def __init__(
        self,
        path: Path | str,
        *,
        options: WriterOptions | None = None,
        definitions: MessageDefinitionSource | None = None,
        custom_data: Mapping[str, str] | None = None,
    ) -> None:
        self.path = Path(path)
        self.options = options or WriterOptions()
        self._definitions = definitions or MessageDefinitionSource()
        self._custom_data = dict(custom_data or {})
        self._writer: Writer | None = None
        self._storage: _SplitStorage | None = None
        self._connections: list[Connection] = []
        self._handles: list[TopicHandle] = []
        self._closed = False

    # -- lifecycle -------------------------------------------------------------------------

    def open(self) -> None:
        """Create the bag directory and the first MCAP file.

        Raises:
            BagExistsError: The target exists already.
            BagWriteError: The target cannot be created (permissions, missing parent, ...).
        """
        if self.path.exists() or self.path.is_symlink():
            msg = f'bag target {self.path} exists already; not overwriting'
            raise BagExistsError(msg)
        writer = Writer(self.path, version=9, storage_plugin=StoragePlugin.MCAP)
        options = self.options

        def make_storage(path: Path, compression: CompressionMode) -> _SplitStorage:
            self._storage = _SplitStorage(path, compression, options=options)
            return self._storage

        # An instance attribute shadows the class-level plugin table of rosbags' Writer.
        writer.STORAGE_PLUGINS = {StoragePlugin.MCAP: make_storage}  # type: ignore[dict-item]
        if options.compression == ChunkCompression.ZSTD:
            writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
        for key, value in self._custom_data.items():
            writer.set_custom_data(key, value)
        try:
            writer.open()
        except WriterError as err:
            msg = f'cannot create bag {self.path}: {err}'
            raise BagExistsError(msg) from err
        except OSError as err:
            msg = f'cannot create bag {self.path}: {err.strerror or err}'
            raise BagWriteError(msg) from err
        self._writer = writer

    def close(self) -> None:
        """Close the last chunk and file, write the MCAP summary and ``metadata.yaml``."""
        writer = self._require_open()
        storage = self._storage
        assert storage is not None
        try:
            writer.close()
            self._rewrite_file_list(storage.files)
        except OSError as err:
            msg = f'cannot finish bag {self.path}: {err.strerror or err}'
            raise BagWriteError(msg) from err
        finally:
            self._writer = None
            self._closed = True

    def abort(self) -> None:
        """Close the files without index or metadata (what a crash leaves, minus the loss)."""
        writer, self._writer = self._writer, None
        self._closed = True
        if writer is not None:
            try:
                writer.abort()
            except OSError as err:
                # The buffered tail cannot be flushed, e.g. the disk is full: the files are
                # closed anyway and what reached the disk stays repairable.
                msg = f'aborting bag {self.path}: {err.strerror or err}'
                raise BagWriteError(msg) from err

    def __enter__(self) -> Self:
        self.open()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc_val: BaseException | None,
        exc_tb: TracebackType | None,
    ) -> Literal[False]:
        if exc_type is None:
            self.close()
        else:
            self.abort()
        return False

    # -- writing ---------------------------------------------------------------------------

    def add_topic(
        self,
        name: str,
        msgtype: str,
        *,
        qos: Sequence[Qos] = (),
        definition: MessageDefinition | None = None,
        serialization_format: str = 'cdr',
    ) -> TopicHandle:
        """Register a topic; its schema (ros2msg text) and channel go into the open chunk.

        Args:
            name: Topic name, e.g. ``/hand/joint_states``.
            msgtype: Message type, ``pkg/msg/Name``.
            qos: QoS profiles the topic's publishers offered (go to ``offered_qos_profiles``).
            definition: Message definition; looked up by type name when not given.
            serialization_format: ``cdr`` for ROS 2.

        Raises:
            MessageDefinitionError: The type's definition is unknown.
            BagWriteError: The bag is not open or the topic was added already.
        """
        writer = self._require_open()
        msgtype = normalize_msgtype(msgtype)
        if definition is None:
            definition = self._definitions.get(msgtype)
        try:
            connection = writer.add_connection(
                name, msgtype, msgdef=definition.text, rihs01=definition.rihs01,
                serialization_format=serialization_format, offered_qos_profiles=list(qos),
            )
        except WriterError as err:
            msg = f'cannot add topic {name} ({msgtype}) to {self.path}: {err}'
            raise BagWriteError(msg) from err
        handle = TopicHandle(len(self._handles), name, msgtype)
        self._connections.append(connection)
        self._handles.append(handle)
        return handle

    def write(self, topic: TopicHandle | int, log_time_ns: int, data: bytes | memoryview) -> None:
        """Append one serialized message with its log (receive) time [ns since the epoch]."""
        writer = self._require_open()
        index = topic if isinstance(topic, int) else topic.id
        try:
            writer.write(self._connections[index], log_time_ns, data)
        except OSError as err:
            msg = f'writing {self.path} failed: {err.strerror or err}'
            raise BagWriteError(msg) from err

    def poll(self, now_ns: int | None = None) -> bool:
        """Close the open chunk if it is older than ``chunk_max_age_ns``; call this regularly.

        Args:
            now_ns: ``time.monotonic_ns()`` now (read when not given).

        Returns:
            Whether a chunk was closed (and flushed to the OS).
        """
        self._require_open()
        assert self._storage is not None
        try:
            return self._storage.current.poll(time.monotonic_ns() if now_ns is None else now_ns)
        except OSError as err:
            msg = f'writing {self.path} failed: {err.strerror or err}'
            raise BagWriteError(msg) from err

    # -- state -----------------------------------------------------------------------------

    @property
    def topics(self) -> tuple[TopicHandle, ...]:
        """The topics added so far, in order."""
        return tuple(self._handles)

    @property
    def counts(self) -> dict[str, int]:
        """Messages written per topic."""
        writer = self._writer
        if writer is None:
            return {}
        return {c.topic: writer.counts[c.id] for c in self._connections}

    @property
    def bytes_on_disk(self) -> int:
        """Bytes handed to the OS so far over all files (the open chunk excluded)."""
        if self._storage is None:
            return 0
        return sum(f.bytes_on_disk for f in self._storage.files)

    @property
    def files(self) -> tuple[Path, ...]:
        """The ``.mcap`` files written so far."""
        if self._storage is None:
            return ()
        return tuple(f.path for f in self._storage.files)

    @property
    def file_stats(self) -> tuple[FileStats, ...]:
        """Per-file message counts and log-time ranges [ns] of the files written so far."""
        if self._storage is None:
            return ()
        return tuple(FileStats(f.path, f.message_count, f.start_ns, f.end_ns)
                     for f in self._storage.files)

    def _require_open(self) -> Writer:
        if self._writer is None:
            state = 'closed' if self._closed else 'not open'
            msg = f'bag {self.path} is {state}'
            raise BagWriteError(msg)
        return self._writer

    def _rewrite_file_list(self, files: Sequence[_McapFile]) -> None:
        """Replace rosbags' single-file list in metadata.yaml by the real split files."""
        metapath = self.path / 'metadata.yaml'
        yaml = YAML(typ='safe')
        yaml.default_flow_style = False
        document: Any = yaml.load(metapath.read_text(encoding='utf-8'))
        info = document['rosbag2_bagfile_information']
        info['relative_file_paths'] = [f.path.name for f in files]
        info['files'] = [
            {
                'path': f.path.name,
                'starting_time': {'nanoseconds_since_epoch': f.start_ns if f.message_count
                                  else info['starting_time']['nanoseconds_since_epoch']},
                'duration': {'nanoseconds': max(0, f.end_ns - f.start_ns)
                             if f.message_count else 0},
                'message_count': f.message_count,
            }
            for f in files
        ]
        stream = StringIO()
        yaml.dump(document, stream)
        tmp = metapath.with_suffix('.yaml.tmp')
        tmp.write_text(stream.getvalue(), encoding='utf-8')
        tmp.replace(metapath)


__all__ = [
    'BagWriter',
    'ChunkCompression',
    'FileStats',
    'TopicHandle',
    'WriterOptions',
]
