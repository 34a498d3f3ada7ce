"""Repair of a bag whose writer died: rebuild readable MCAP files and ``metadata.yaml``.

A recorder killed by SIGKILL (or a power loss) leaves a bag directory without ``metadata.yaml``
whose last ``.mcap`` file has no chunk index, summary or footer, and may end in the middle of
a chunk. Every chunk that reached the file completely is still valid, so:

1. Each ``.mcap`` file whose footer and summary read fine is kept as it is.
2. Any other file is read record by record with ``mcap``'s ``StreamReader`` (independent of
   the rosbags writer that wrote it) up to the first incomplete or unreadable record, and its
   schemas, channels (with their ``offered_qos_profiles``) and messages are written to a new
   complete MCAP file (zstd chunks) that replaces it; the original is kept as
   ``<file>.mcap.orig`` unless asked otherwise.
3. ``metadata.yaml`` (rosbag2 version 9) is rebuilt from what the files now hold, unless an
   existing one already matches them.

The result opens with rosbags' ``AnyReader`` (checked before returning) and with ``mcap``.
"""

from __future__ import annotations

import datetime
import struct
from dataclasses import dataclass, field
from enum import IntEnum
from io import StringIO
from pathlib import Path
from typing import TYPE_CHECKING, Any

from mcap.exceptions import EndOfFile, McapError
from mcap.reader import make_reader
from mcap.records import Channel, Message, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType
from mcap.writer import Writer as McapFileWriter
from rosbags.rosbag2.metadata import dump_qos_v9, parse_qos
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from ruamel.yaml import YAML

from .errors import BagCorruptError, BagError, BagMissingError
from .reader import BagReader, mcap_files

if TYPE_CHECKING:
    from collections.abc import Iterable, Mapping

_MSGDEF_SEPARATOR = '=' * 80 + '\n'


class FileStatus(IntEnum):
    """What repair did with one ``.mcap`` file."""

    INTACT = 0
    """Complete (footer and summary); kept as it is."""
    REBUILT = 1
    """Truncated or without summary; rewritten from its readable records."""
    UNREADABLE = 2
    """Not an MCAP file at all; moved aside and left out of the bag."""


@dataclass(frozen=True)
class TopicSummary:
    """A topic as the repaired files hold it."""

    name: str
    msgtype: str
    serialization_format: str
    offered_qos_profiles: str
    """The channel's ``offered_qos_profiles`` YAML as the writer stored it."""
    schema_text: str
    message_count: int


@dataclass(frozen=True)
class FileRepair:
    """The outcome for one file; times are log times [ns since the epoch]."""

    name: str
    status: FileStatus
    message_count: int
    start_ns: int
    end_ns: int
    bytes_before: int
    bytes_recovered: int
    """Bytes of the original covered by complete records (equal to ``bytes_before`` if
    intact)."""
    problem: str | None = None
    backup: str | None = None


@dataclass(frozen=True)
class RepairReport:
    """What :func:`repair_bag` found and did."""

    path: Path
    files: tuple[FileRepair, ...]
    topics: Mapping[str, int]
    """Messages per topic in the repaired bag."""
    start_ns: int
    end_ns: int
    metadata_written: bool
    metadata_backup: str | None = None
    notes: tuple[str, ...] = field(default_factory=tuple)

    @property
    def message_count(self) -> int:
        """All messages in the repaired bag."""
        return sum(self.topics.values())

    @property
    def changed(self) -> bool:
        """Whether anything on disk was changed."""
        return self.metadata_written or any(f.status != FileStatus.INTACT for f in self.files)

    def summary_lines(self) -> list[str]:
        """Human-readable lines: per file, per topic, and the recovered time range."""
        lines = []
        for item in self.files:
            if item.status == FileStatus.INTACT:
                lines.append(f'{item.name}: intact, {item.message_count} messages')
            elif item.status == FileStatus.REBUILT:
                lost = item.bytes_before - item.bytes_recovered
                lines.append(
                    f'{item.name}: rebuilt, {item.message_count} messages recovered from '
                    f'{item.bytes_recovered} of {item.bytes_before} bytes ({lost} bytes '
                    f'unreadable: {item.problem or "no summary"})'
                    + (f'; original kept as {item.backup}' if item.backup else ''))
            else:
                lines.append(f'{item.name}: unreadable ({item.problem}); moved to '
                             f'{item.backup or "nowhere"} and left out')
        for topic, count in sorted(self.topics.items()):
            lines.append(f'  {topic}: {count} messages')
        if self.message_count:
            span_s = (self.end_ns - self.start_ns) / 1e9
            end = datetime.datetime.fromtimestamp(self.end_ns / 1e9, tz=datetime.UTC)
            lines.append(f'recovered {self.message_count} messages over {span_s:.3f} s, the '
                         f'last logged at {end.isoformat(timespec="milliseconds")}')
        else:
            lines.append('no message could be recovered')
        lines.extend(self.notes)
        if self.metadata_written:
            lines.append('wrote metadata.yaml' + (f' (previous kept as {self.metadata_backup})'
                                                  if self.metadata_backup else ''))
        elif not self.changed:
            lines.append('nothing to repair: the bag is complete')
        return lines


class _FileContent:
    """Per-topic counts and the time range of one file's messages."""

    def __init__(self) -> None:
        self.topics: dict[str, TopicSummary] = {}
        self.counts: dict[str, int] = {}
        self.start_ns = 2**63 - 1
        self.end_ns = 0

    @property
    def message_count(self) -> int:
        return sum(self.counts.values())

    def add_channel(self, channel: Channel, schema: Schema | None) -> None:
        if channel.topic in self.topics:
            return
        self.topics[channel.topic] = TopicSummary(
            name=channel.topic,
            msgtype=schema.name if schema else '',
            serialization_format=channel.message_encoding,
            offered_qos_profiles=channel.metadata.get('offered_qos_profiles', ''),
            schema_text=schema.data.decode('utf-8', errors='replace') if schema else '',
            message_count=0,
        )
        self.counts.setdefault(channel.topic, 0)

    def add_messages(self, topic: str, count: int, start_ns: int, end_ns: int) -> None:
        self.counts[topic] = self.counts.get(topic, 0) + count
        if count:
            self.start_ns = min(self.start_ns, start_ns)
            self.end_ns = max(self.end_ns, end_ns)


def _read_intact(path: Path) -> _FileContent | None:
    """The content of a complete MCAP file from its summary, or None if it has none."""
    try:
        with path.open('rb') as stream:
            summary = make_reader(stream).get_summary()
    except (McapError, struct.error, ValueError, OSError, EOFError):
        return None
    if summary is None or summary.statistics is None:
        return None
    content = _FileContent()
    stats = summary.statistics
    for channel_id, channel in summary.channels.items():
        content.add_channel(channel, summary.schemas.get(channel.schema_id))
        count = stats.channel_message_counts.get(channel_id, 0)
        content.add_messages(channel.topic, count, stats.message_start_time,
                             stats.message_end_time)
    return content


class _Salvage:
    """Copies the readable records of a damaged MCAP file into a new complete one."""

    def __init__(self, source: Path, target: Path) -> None:
        self.source = source
        self.target = target
        self.content = _FileContent()
        self.bytes_recovered = 0
        self.problem: str | None = None

    def run(self) -> None:
        schemas: dict[int, Schema] = {}
        channels: dict[int, Channel] = {}
        new_schema: dict[int, int] = {}
        new_channel: dict[int, int] = {}
        times: dict[str, list[int]] = {}
        with self.source.open('rb') as stream, self.target.open('xb') as out:
            writer = McapFileWriter(out, compression=CompressionType.ZSTD)
            writer.start(profile='ros2', library='dlr_hand_control bag-repair')
            reader = StreamReader(stream, emit_chunks=False)
            try:
                for record in reader.records:
                    if isinstance(record, Schema):
                        schemas[record.id] = record
                    elif isinstance(record, Channel):
                        channels[record.id] = record
                    elif isinstance(record, Message):
                        channel = channels.get(record.channel_id)
                        if channel is None:
                            continue
                        if record.channel_id not in new_channel:
                            schema = schemas.get(channel.schema_id)
                            if schema is not None and schema.id not in new_schema:
                                new_schema[schema.id] = writer.register_schema(
                                    schema.name, schema.encoding, schema.data)
                            new_channel[record.channel_id] = writer.register_channel(
                                channel.topic, channel.message_encoding,
                                new_schema.get(channel.schema_id, 0), dict(channel.metadata))
                            self.content.add_channel(channel, schema)
                        writer.add_message(new_channel[record.channel_id], record.log_time,
                                           record.data, record.publish_time, record.sequence)
                        times.setdefault(channel.topic, []).append(record.log_time)
                    self.bytes_recovered = stream.tell()
                self.bytes_recovered = stream.tell()
            except EndOfFile:
                at_end = self.bytes_recovered == self.source.stat().st_size
                self.problem = ('ends after its last complete record, without summary or '
                                'footer' if at_end else
                                'ends inside a record (the writer was stopped mid-write)')
            except (McapError, struct.error, ValueError, UnicodeDecodeError) as err:
                self.problem = f'{type(err).__name__}: {err}' if str(err) else 'ends early'
            # Topics whose channel was recorded but which got no message stay in the bag.
            for channel_id, channel in channels.items():
                if channel_id not in new_channel:
                    schema = schemas.get(channel.schema_id)
                    if schema is not None and schema.id not in new_schema:
                        new_schema[schema.id] = writer.register_schema(
                            schema.name, schema.encoding, schema.data)
                    new_channel[channel_id] = writer.register_channel(
                        channel.topic, channel.message_encoding,
                        new_schema.get(channel.schema_id, 0), dict(channel.metadata))
                    self.content.add_channel(channel, schema)
            writer.finish()  # type: ignore[no-untyped-call]
        for topic, stamps in times.items():
            self.content.add_messages(topic, len(stamps), min(stamps), max(stamps))


def _type_hash(msgtype: str, schema_text: str) -> str:
    """RIHS01 hash of a type from its ros2msg schema text ('' if it cannot be computed)."""
    if not msgtype or not schema_text:
        return ''
    try:
        store = get_typestore(Stores.EMPTY)
        parts = schema_text.split(_MSGDEF_SEPARATOR)
        types = dict(get_types_from_msg(parts[0], msgtype))
        for part in parts[1:]:
            header, _, body = part.partition('\n')
            name = header.removeprefix('MSG: ').strip()
            if '/msg/' not in name:
                package, _, base = name.partition('/')
                name = f'{package}/msg/{base}'
            types.update(get_types_from_msg(body, name))
        store.register(types)
        return store.hash_rihs01(msgtype)
    except Exception:  # any parse problem only means no hash in the metadata
        return ''


def _qos_list(text: str) -> list[Any]:
    """The v9 metadata form of a channel's ``offered_qos_profiles`` YAML ([] if unreadable)."""
    try:
        return dump_qos_v9(parse_qos(text)) if text else []
    except Exception:  # unreadable QoS only means none in the metadata
        return []


def _metadata(files: list[tuple[str, _FileContent]],
              custom_data: Mapping[str, str] | None) -> dict[str, Any]:
    topics: dict[str, TopicSummary] = {}
    counts: dict[str, int] = {}
    for _, content in files:
        for name, topic in content.topics.items():
            topics.setdefault(name, topic)
            counts[name] = counts.get(name, 0) + content.counts.get(name, 0)
    with_messages = [c for _, c in files if c.message_count]
    start = min((c.start_ns for c in with_messages), default=0)
    end = max((c.end_ns for c in with_messages), default=0)
    return {
        'rosbag2_bagfile_information': {
            'version': 9,
            'storage_identifier': 'mcap',
            'relative_file_paths': [name for name, _ in files],
            'duration': {'nanoseconds': max(0, end - start)},
            'starting_time': {'nanoseconds_since_epoch': start},
            'message_count': sum(counts.values()),
            'topics_with_message_count': [
                {
                    'topic_metadata': {
                        'name': topic.name,
                        'type': topic.msgtype,
                        'serialization_format': topic.serialization_format or 'cdr',
                        'offered_qos_profiles': _qos_list(topic.offered_qos_profiles),
                        'type_description_hash': _type_hash(topic.msgtype, topic.schema_text),
                    },
                    'message_count': counts[topic.name],
                }
                for topic in topics.values()
            ],
            'compression_format': '',
            'compression_mode': '',
            'files': [
                {
                    'path': name,
                    'starting_time': {'nanoseconds_since_epoch':
                                      content.start_ns if content.message_count else start},
                    'duration': {'nanoseconds': max(0, content.end_ns - content.start_ns)
                                 if content.message_count else 0},
                    'message_count': content.message_count,
                }
                for name, content in files
            ],
            'custom_data': dict(custom_data) if custom_data else None,
            'ros_distro': 'rosbags',
        },
    }


def _load_yaml(path: Path) -> Any:
    try:
        return YAML(typ='safe').load(path.read_text(encoding='utf-8'))
    except Exception:  # an unreadable metadata.yaml is simply rebuilt
        return None


def _metadata_matches(document: Any, files: list[tuple[str, _FileContent]]) -> bool:
    """Whether an existing metadata.yaml lists exactly these files and per-topic counts."""
    try:
        info = document['rosbag2_bagfile_information']
        listed = [Path(p).name for p in info['relative_file_paths']]
        counts = {t['topic_metadata']['name']: int(t['message_count'])
                  for t in info['topics_with_message_count']}
    except (KeyError, TypeError, ValueError):
        return False
    actual: dict[str, int] = {}
    for _, content in files:
        for topic, count in content.counts.items():
            actual[topic] = actual.get(topic, 0) + count
    return listed == [name for name, _ in files] and counts == actual


def _custom_data(document: Any) -> dict[str, str]:
    try:
        data = document['rosbag2_bagfile_information'].get('custom_data') or {}
        return {str(k): str(v) for k, v in data.items()}
    except (KeyError, TypeError, AttributeError):
        return {}


def _backup_name(path: Path) -> Path:
    candidate = path.with_name(path.name + '.orig')
    index = 1
    while candidate.exists():
        candidate = path.with_name(f'{path.name}.orig{index}')
        index += 1
    return candidate


def repair_bag(path: Path | str, *, keep_backup: bool = True) -> RepairReport:
    """Make a bag readable again after its writer died, recovering every complete chunk.

    Args:
        path: Bag directory.
        keep_backup: Keep replaced files as ``*.orig`` (default); ``False`` deletes them.

    Returns:
        What was found, rebuilt and recovered.

    Raises:
        BagMissingError: ``path`` does not exist.
        BagCorruptError: ``path`` is no directory, holds no ``.mcap`` file, or the repaired
            bag still does not open.
        BagError: A file cannot be written (permissions, disk full).
    """
    path = Path(path)
    if not path.exists():
        msg = f'bag {path} does not exist'
        raise BagMissingError(msg)
    if not path.is_dir():
        msg = f'bag {path} is not a directory'
        raise BagCorruptError(msg)
    sources = mcap_files(path)
    if not sources:
        msg = f'bag {path} holds no .mcap file; nothing can be recovered'
        raise BagCorruptError(msg)
    try:
        outcomes, kept = _repair_files(sources, keep_backup=keep_backup)
        metapath = path / 'metadata.yaml'
        existing = _load_yaml(metapath) if metapath.exists() else None
        all_intact = all(o.status == FileStatus.INTACT for o in outcomes)
        metadata_written = False
        metadata_backup = None
        if not (existing is not None and all_intact and _metadata_matches(existing, kept)):
            custom = _custom_data(existing)
            custom['repaired_by'] = 'dlr-hand bag-repair'
            document = _metadata(kept, custom)
            if metapath.exists():
                backup = _backup_name(metapath)
                metapath.replace(backup)
                metadata_backup = backup.name
            stream = StringIO()
            yaml = YAML(typ='safe')
            yaml.default_flow_style = False
            yaml.dump(document, stream)
            tmp = metapath.with_suffix('.yaml.tmp')
            tmp.write_text(stream.getvalue(), encoding='utf-8')
            tmp.replace(metapath)
            metadata_written = True
    except OSError as err:
        msg = f'repairing {path} failed: {err.strerror or err}'
        raise BagError(msg) from err
    topics: dict[str, int] = {}
    for _, content in kept:
        for topic, count in content.counts.items():
            topics[topic] = topics.get(topic, 0) + count
    with_messages = [c for _, c in kept if c.message_count]
    report = RepairReport(
        path=path,
        files=tuple(outcomes),
        topics=topics,
        start_ns=min((c.start_ns for c in with_messages), default=0),
        end_ns=max((c.end_ns for c in with_messages), default=0),
        metadata_written=metadata_written,
        metadata_backup=metadata_backup,
    )
    _verify(report)
    return report


def _repair_files(sources: Iterable[Path], *, keep_backup: bool,
                  ) -> tuple[list[FileRepair], list[tuple[str, _FileContent]]]:
    outcomes: list[FileRepair] = []
    kept: list[tuple[str, _FileContent]] = []
    for source in sources:
        size = source.stat().st_size
        content = _read_intact(source)
        if content is not None:
            outcomes.append(FileRepair(source.name, FileStatus.INTACT, content.message_count,
                                       content.start_ns, content.end_ns, size, size))
            kept.append((source.name, content))
            continue
        with source.open('rb') as stream:
            magic = stream.read(8)
        if magic != b'\x89MCAP0\r\n':
            backup = _backup_name(source)
            source.replace(backup)
            outcomes.append(FileRepair(source.name, FileStatus.UNREADABLE, 0, 0, 0, size, 0,
                                       'not an MCAP file (bad magic)', backup.name))
            continue
        target = source.with_name(source.name + '.repairing')
        target.unlink(missing_ok=True)
        salvage = _Salvage(source, target)
        salvage.run()
        backup_name = None
        if keep_backup:
            backup = _backup_name(source)
            source.replace(backup)
            backup_name = backup.name
        else:
            source.unlink()
        target.replace(source)
        content = salvage.content
        outcomes.append(FileRepair(source.name, FileStatus.REBUILT, content.message_count,
                                   content.start_ns if content.message_count else 0,
                                   content.end_ns, size, salvage.bytes_recovered,
                                   salvage.problem, backup_name))
        kept.append((source.name, content))
    return outcomes, kept


def _verify(report: RepairReport) -> None:
    """Open the repaired bag with rosbags and compare its per-topic counts with the report."""
    with BagReader(report.path) as reader:
        counts = {name: topic.message_count for name, topic in reader.info.topics.items()}
    if counts != dict(report.topics):
        msg = (f'repaired bag {report.path} does not read back as expected: metadata counts '
               f'{counts}, files {dict(report.topics)}')
        raise BagCorruptError(msg)
