"""A fast, truncation-tolerant MCAP scanner that hands out messages in numpy-indexed blocks.

``AnyReader`` yields one Python tuple per message (about 150 000 messages/s here). The
analysis reads millions of fixed-layout messages, so this scanner works chunk by chunk: it
decompresses a chunk, walks its records with one ``struct.unpack_from`` per record, and returns
per topic the chunk buffer plus numpy arrays of payload offsets, lengths and log times. Decoders
then gather all messages of a chunk at once (see ``dlr_hand_control.analysis.cdr``).

It reads the data section in order and needs neither the summary nor the footer, so a file
whose writer was killed reads up to its last complete chunk; what could not be read is reported
in :class:`ScanReport`, never raised (only a missing path or a non-MCAP file raises).
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, BinaryIO, NamedTuple

import numpy as np

from .errors import BagCorruptError, BagMissingError
from .reader import mcap_files

if TYPE_CHECKING:
    from collections.abc import Callable, Collection, Iterator, Sequence

MAGIC = b'\x89MCAP0\r\n'

OP_HEADER = 0x01
OP_FOOTER = 0x02
OP_SCHEMA = 0x03
OP_CHANNEL = 0x04
OP_MESSAGE = 0x05
OP_CHUNK = 0x06
OP_MESSAGE_INDEX = 0x07
OP_DATA_END = 0x0F

#: opcode (uint8) + record length (uint64) of every MCAP record.
_RECORD_HEAD = struct.Struct('<BQ')
_CHUNK_HEAD = struct.Struct('<QQQI')
#: message record: channel id, sequence, log time, publish time; then the payload.
_MESSAGE_HEAD_BYTES = 2 + 4 + 8 + 8


class ScannedChannel(NamedTuple):
    """An MCAP channel (a topic) with its schema."""

    id: int
    topic: str
    msgtype: str
    message_encoding: str
    schema_encoding: str
    schema_text: str
    metadata: dict[str, str]


class MessageBlock(NamedTuple):
    """The messages of one topic from one chunk, indexed into the chunk's buffer."""

    topic: str
    buffer: np.ndarray
    """The decompressed chunk as ``uint8``."""
    offsets: np.ndarray
    """Start of each CDR payload in ``buffer`` (int64)."""
    lengths: np.ndarray
    """Payload lengths [bytes] (int64)."""
    log_time_ns: np.ndarray
    """Log (receive) time of each message [ns] (int64)."""

    def payload(self, index: int) -> bytes:
        """The CDR bytes of message ``index`` of this block."""
        start = int(self.offsets[index])
        return self.buffer[start:start + int(self.lengths[index])].tobytes()


@dataclass
class ScanReport:
    """What a scan read and what it could not read."""

    files: list[Path] = field(default_factory=list)
    bytes_total: int = 0
    bytes_read: int = 0
    """Bytes of the files covered by complete records."""
    chunks: int = 0
    messages: dict[str, int] = field(default_factory=dict)
    """Messages per topic read (all topics, not only the selected ones)."""
    channels: dict[str, ScannedChannel] = field(default_factory=dict)
    problems: list[str] = field(default_factory=list)
    """One line per file that ended early or had unreadable records."""
    complete_files: int = 0
    """Files that ended with a DataEnd record or footer (the writer closed them)."""

    @property
    def truncated(self) -> bool:
        """Whether some file did not end properly or had unreadable parts."""
        return bool(self.problems)


def _u64(buffer: np.ndarray, index: np.ndarray) -> np.ndarray:
    """Gather little-endian uint64 values at byte positions ``index`` of ``buffer``."""
    if not index.size:
        return np.zeros(0, dtype=np.int64)
    raw = buffer[index[:, None] + np.arange(8)]
    values: np.ndarray = raw.view('<u8').reshape(-1).astype(np.int64)
    return values


def _u16(buffer: np.ndarray, index: np.ndarray) -> np.ndarray:
    values: np.ndarray = buffer[index].astype(np.int64) | (buffer[index + 1].astype(np.int64) << 8)
    return values


def _read_string(data: bytes | memoryview, pos: int) -> tuple[str, int]:
    (length,) = struct.unpack_from('<I', data, pos)
    end = pos + 4 + length
    if end > len(data):
        msg = 'string runs past its record'
        raise ValueError(msg)
    return bytes(data[pos + 4:end]).decode('utf-8'), end


def _decompress(compression: str, data: bytes, size: int) -> bytes:
    if compression == '':
        return data
    if compression == 'zstd':
        from backports import zstd

        return zstd.decompress(data)
    if compression == 'lz4':
        import lz4.frame  # type: ignore[import-untyped]

        return bytes(lz4.frame.decompress(data))
    msg = f'unsupported chunk compression {compression!r}'
    raise ValueError(msg)


class McapScanner:
    """Scans the MCAP files of a bag (or single files) and yields :class:`MessageBlock`.

    Args:
        path: Bag directory (all its ``.mcap`` files, in split order) or one ``.mcap`` file.
        topics: Topics to return blocks for (default: all). Counts cover every topic.
        progress: Called with (bytes done, bytes total) after each chunk.

    Raises:
        BagMissingError: ``path`` does not exist.
        BagCorruptError: ``path`` holds no ``.mcap`` file.
    """

    def __init__(
        self,
        path: Path | str,
        *,
        topics: Collection[str] | None = None,
        progress: Callable[[int, int], None] | None = None,
    ) -> None:
        path = Path(path)
        if not path.exists():
            msg = f'bag {path} does not exist'
            raise BagMissingError(msg)
        files = [path] if path.is_file() else mcap_files(path)
        if not files:
            msg = f'{path} holds no .mcap file'
            raise BagCorruptError(msg)
        self._files: Sequence[Path] = files
        self._topics = None if topics is None else set(topics)
        self._progress = progress
        self.report = ScanReport(files=list(files),
                                 bytes_total=sum(f.stat().st_size for f in files))
        self._done_bytes = 0

    def blocks(self) -> Iterator[MessageBlock]:
        """Yield the selected topics' messages chunk by chunk, in file order."""
        for file in self._files:
            with file.open('rb') as stream:
                yield from self._scan_file(file, stream)
            self._done_bytes += file.stat().st_size
            if self._progress is not None:
                self._progress(self._done_bytes, self.report.bytes_total)

    # -- one file --------------------------------------------------------------------------

    def _scan_file(self, file: Path, stream: BinaryIO) -> Iterator[MessageBlock]:
        report = self.report
        if stream.read(8) != MAGIC:
            report.problems.append(f'{file.name}: not an MCAP file (bad magic)')
            return
        schemas: dict[int, tuple[str, str, str]] = {}
        channels: dict[int, ScannedChannel] = {}
        position = 8
        report.bytes_read += 8
        # A chunk is decoded once the message index records that follow it have been read.
        pending: tuple[bytes, int] | None = None
        indexes: list[bytes] = []
        while True:
            head = stream.read(9)
            problem = None
            if not head:
                problem = (f'{file.name}: ends after {position} bytes without DataEnd/footer '
                           '(writer did not close it)')
            elif len(head) < 9:
                problem = f'{file.name}: truncated record header at byte {position}'
            else:
                opcode, length = _RECORD_HEAD.unpack(head)
                if length > report.bytes_total:
                    problem = f'{file.name}: corrupt record at byte {position} (length {length})'
            body = b''
            if problem is None and opcode not in {OP_FOOTER, OP_DATA_END}:
                body = stream.read(length)
                if len(body) < length:
                    what = 'chunk' if opcode == OP_CHUNK else f'record (opcode {opcode:#04x})'
                    problem = (f'{file.name}: last {what} at byte {position} is incomplete '
                               f'({len(body)} of {length} bytes); the data after the last '
                               'complete chunk is lost')
            if problem is None and opcode == OP_MESSAGE_INDEX and pending is not None:
                indexes.append(body)
                position += 9 + length
                report.bytes_read += 9 + length
                continue
            if pending is not None:
                yield from self._guarded(file, pending[1], self._records(
                    pending[0], schemas, channels, indexes))
                pending, indexes = None, []
            if problem is not None:
                report.problems.append(problem)
                return
            if opcode in {OP_FOOTER, OP_DATA_END}:
                report.bytes_read += 9 + length
                report.complete_files += 1
                return
            if opcode == OP_CHUNK:
                try:
                    pending = (self._chunk_records(body), position)
                except (ValueError, struct.error) as err:
                    report.problems.append(f'{file.name}: unreadable chunk at byte '
                                           f'{position}: {err}')
            elif opcode == OP_MESSAGE:
                framed = head + body
                yield from self._guarded(file, position,
                                         self._records(framed, schemas, channels, []))
            elif opcode in {OP_SCHEMA, OP_CHANNEL}:
                yield from self._guarded(file, position,
                                         self._records(head + body, schemas, channels, []))
            position += 9 + length
            report.bytes_read += 9 + length
            if self._progress is not None and opcode == OP_CHUNK:
                self._progress(self._done_bytes + position, report.bytes_total)

    def _guarded(self, file: Path, position: int,
                 blocks: Iterator[MessageBlock]) -> Iterator[MessageBlock]:
        """Yield from ``blocks``; a decoding error becomes a reported problem."""
        try:
            yield from blocks
        except (ValueError, struct.error, KeyError, IndexError) as err:
            self.report.problems.append(f'{file.name}: unreadable record at byte {position}: '
                                        f'{err}')

    def _chunk_records(self, body: bytes) -> bytes:
        """The decompressed records of one chunk record body."""
        _, _, uncompressed_size, _ = _CHUNK_HEAD.unpack_from(body, 0)
        compression, pos = _read_string(body, _CHUNK_HEAD.size)
        (records_length,) = struct.unpack_from('<Q', body, pos)
        pos += 8
        if pos + records_length > len(body):
            msg = 'chunk records run past the chunk'
            raise ValueError(msg)
        data = _decompress(compression, body[pos:pos + records_length], uncompressed_size)
        if len(data) != uncompressed_size:
            msg = f'chunk decompressed to {len(data)} bytes, expected {uncompressed_size}'
            raise ValueError(msg)
        self.report.chunks += 1
        return data

    def _walk(self, data: bytes, pos: int, end: int, schemas: dict[int, tuple[str, str, str]],
              channels: dict[int, ScannedChannel]) -> list[int]:
        """Walk records in ``data[pos:end]``: parse schemas/channels, return message starts."""
        positions: list[int] = []
        append = positions.append
        unpack = _RECORD_HEAD.unpack_from
        while pos < end:
            opcode, length = unpack(data, pos)
            if opcode == OP_MESSAGE:
                append(pos)
            elif opcode == OP_SCHEMA:
                self._schema(data, pos + 9, schemas)
            elif opcode == OP_CHANNEL:
                self._channel(data, pos + 9, schemas, channels)
            pos += 9 + length
        if pos != end:
            msg = 'records run past the end of their chunk'
            raise ValueError(msg)
        return positions

    def _indexed_starts(self, data: bytes, buffer: np.ndarray, indexes: Sequence[bytes],
                        schemas: dict[int, tuple[str, str, str]],
                        channels: dict[int, ScannedChannel]) -> np.ndarray | None:
        """Message starts from the chunk's message indexes, or None if they do not cover it.

        The indexed records must be messages that tile the chunk together with the records
        between them; those in-between records are walked (schemas, channels) and must not
        be messages, else the index is incomplete and the caller walks the whole chunk.
        """
        parts = []
        for body in indexes:
            (size,) = struct.unpack_from('<I', body, 2)
            if size % 16 or 6 + size > len(body):
                return None
            parts.append(np.frombuffer(body, dtype='<u8', count=size // 8, offset=6)[1::2])
        if not parts:
            return None
        starts = np.sort(np.concatenate(parts)).astype(np.int64)
        end = len(data)
        if not starts.size or starts[-1] + 9 > end or np.any(np.diff(starts) <= 0):
            return None
        if np.any(buffer[starts] != OP_MESSAGE):
            return None
        ends = starts + 9 + _u64(buffer, starts + 1)
        if np.any(ends[:-1] > starts[1:]) or ends[-1] > end:
            return None
        open_gap = ends[:-1] != starts[1:]
        gap_from = [0, *ends[:-1][open_gap].tolist(), int(ends[-1])]
        gap_to = [int(starts[0]), *starts[1:][open_gap].tolist(), end]
        for low, high in zip(gap_from, gap_to, strict=True):
            if low < high and self._walk(data, low, high, schemas, channels):
                return None
        return starts

    def _records(self, data: bytes, schemas: dict[int, tuple[str, str, str]],
                 channels: dict[int, ScannedChannel],
                 indexes: Sequence[bytes]) -> Iterator[MessageBlock]:
        """Blocks of the messages in ``data`` (a chunk's records, or framed top-level ones)."""
        buffer = np.frombuffer(data, dtype=np.uint8)
        starts = self._indexed_starts(data, buffer, indexes, schemas, channels)
        if starts is None:
            starts = np.asarray(self._walk(data, 0, len(data), schemas, channels),
                                dtype=np.int64)
        if not starts.size:
            return
        record_lengths = _u64(buffer, starts + 1)
        channel_ids = _u16(buffer, starts + 9)
        for channel_id in np.unique(channel_ids):
            channel = channels.get(int(channel_id))
            if channel is None:
                msg = f'message on unknown channel {int(channel_id)}'
                raise ValueError(msg)
            mask = channel_ids == channel_id
            count = int(mask.sum())
            topic = channel.topic
            self.report.messages[topic] = self.report.messages.get(topic, 0) + count
            if self._topics is not None and topic not in self._topics:
                continue
            selected = starts[mask]
            yield MessageBlock(
                topic=topic,
                buffer=buffer,
                offsets=selected + 9 + _MESSAGE_HEAD_BYTES,
                lengths=record_lengths[mask] - _MESSAGE_HEAD_BYTES,
                log_time_ns=_u64(buffer, selected + 9 + 6),
            )

    @staticmethod
    def _schema(data: bytes, pos: int, schemas: dict[int, tuple[str, str, str]]) -> None:
        (schema_id,) = struct.unpack_from('<H', data, pos)
        name, pos = _read_string(data, pos + 2)
        encoding, pos = _read_string(data, pos)
        text, _ = _read_string(data, pos)
        schemas[schema_id] = (name, encoding, text)

    def _channel(self, data: bytes, pos: int, schemas: dict[int, tuple[str, str, str]],
                 channels: dict[int, ScannedChannel]) -> None:
        channel_id, schema_id = struct.unpack_from('<HH', data, pos)
        topic, pos = _read_string(data, pos + 4)
        message_encoding, pos = _read_string(data, pos)
        (map_length,) = struct.unpack_from('<I', data, pos)
        pos += 4
        map_end = pos + map_length
        metadata: dict[str, str] = {}
        while pos < map_end:
            key, pos = _read_string(data, pos)
            value, pos = _read_string(data, pos)
            metadata[key] = value
        name, schema_encoding, text = schemas.get(schema_id, ('', '', ''))
        channel = ScannedChannel(channel_id, topic, name, message_encoding, schema_encoding,
                                 text, metadata)
        channels[channel_id] = channel
        self.report.channels.setdefault(topic, channel)


def scan_counts(path: Path | str) -> ScanReport:
    """Scan a bag or file completely and return what it holds (per-topic counts, problems)."""
    scanner = McapScanner(path, topics=())
    for _ in scanner.blocks():
        pass
    return scanner.report
