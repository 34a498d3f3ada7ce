"""Reading rosbag2 bags through rosbags' AnyReader, with typed records and clear errors."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal, NamedTuple

from rosbags.highlevel import AnyReader, AnyReaderError
from rosbags.interfaces import ConnectionExtRosbag2
from rosbags.rosbag2 import ReaderError
from ruamel.yaml import YAML
from ruamel.yaml.error import YAMLError

from .errors import BagCorruptError, BagMissingError

if TYPE_CHECKING:
    from collections.abc import Collection, Iterator, Mapping
    from types import TracebackType
    from typing import Self

    from rosbags.interfaces import Connection, Qos


class TopicInfo(NamedTuple):
    """One topic of a bag as its metadata describes it."""

    name: str
    msgtype: str
    message_count: int
    serialization_format: str
    qos: tuple[Qos, ...]
    """QoS profiles offered by the recorded publishers (``offered_qos_profiles``)."""


@dataclass(frozen=True)
class BagInfo:
    """What ``metadata.yaml`` and the MCAP summaries say about a bag.

    Times are log (receive) times in integer nanoseconds since the epoch.
    """

    path: Path
    files: tuple[Path, ...]
    start_ns: int
    end_ns: int
    message_count: int
    topics: Mapping[str, TopicInfo]
    custom_data: Mapping[str, str]
    """The ``custom_data`` string pairs of metadata.yaml (empty when none)."""

    @property
    def duration_ns(self) -> int:
        """Log time from the first to the last message [ns]."""
        return max(0, self.end_ns - self.start_ns) if self.message_count else 0


class BagRecord(NamedTuple):
    """One serialized message of a bag."""

    topic: str
    msgtype: str
    log_time_ns: int
    """Time the recorder received the message [ns since the epoch, or sim time]."""
    data: bytes
    """CDR bytes, exactly as published."""


def mcap_files(path: Path) -> list[Path]:
    """The ``.mcap`` files of a bag directory in split order (``<bag>_0``, ``<bag>_1``, ...)."""

    def split_index(file: Path) -> tuple[int, str]:
        stem = file.stem
        _, sep, tail = stem.rpartition('_')
        return (int(tail), stem) if sep and tail.isdigit() else (-1, stem)

    return sorted((p for p in path.glob('*.mcap') if p.is_file()), key=split_index)


def check_bag_dir(path: Path | str) -> Path:
    """Check that ``path`` is a finished rosbag2 bag directory and return it.

    Raises:
        BagMissingError: ``path`` does not exist.
        BagCorruptError: It is not a directory, or has no ``metadata.yaml`` (with what to do).
    """
    path = Path(path)
    if not path.exists():
        msg = f'bag {path} does not exist'
        raise BagMissingError(msg)
    if not path.is_dir():
        msg = f'bag {path} is not a directory (a rosbag2 bag is a directory with metadata.yaml)'
        raise BagCorruptError(msg)
    if not (path / 'metadata.yaml').is_file():
        files = mcap_files(path)
        if files:
            msg = (f'bag {path} has no metadata.yaml but {len(files)} .mcap file(s): the '
                   f'recorder did not finish (killed or power loss?); run '
                   f'`dlr-hand bag-repair {path}` to recover it')
        else:
            msg = f'{path} is not a rosbag2 bag: no metadata.yaml and no .mcap files'
        raise BagCorruptError(msg)
    return path


class BagReader:
    """Reads a rosbag2 bag (MCAP or SQLite storage) with rosbags' ``AnyReader``.

    Use as a context manager. Records come in log-time order over all files.

    Args:
        path: Bag directory.

    Raises:
        BagMissingError: The bag does not exist.
        BagCorruptError: The bag cannot be opened (no metadata, truncated file, bad records);
            the message says what and, where it helps, to run ``dlr-hand bag-repair``.
    """

    def __init__(self, path: Path | str) -> None:
        self.path = Path(path)
        self._reader: AnyReader | None = None
        self._info: BagInfo | None = None

    def open(self) -> None:
        """Open the bag (reads metadata and every file's summary)."""
        path = check_bag_dir(self.path)
        reader = AnyReader([path])
        try:
            reader.open()
        except (AnyReaderError, ReaderError, OSError, KeyError, ValueError) as err:
            # One line: a broken metadata.yaml gives a multi-line YAML error with a caret
            # drawing; its words (line and column included) are kept.
            detail = ' '.join(str(err).replace('^', ' ').split())
            msg = (f'cannot read bag {path}: {detail}; if the recorder was killed, '
                   f'run `dlr-hand bag-repair {path}`')
            raise BagCorruptError(msg) from err
        self._reader = reader
        self._info = self._make_info(reader)

    def close(self) -> None:
        """Close the bag."""
        reader, self._reader = self._reader, None
        if reader is not None:
            reader.close()

    def __enter__(self) -> Self:
        self.open()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc_val: BaseException | None,
        exc_tb: TracebackType | None,
    ) -> Literal[False]:
        self.close()
        return False

    @property
    def info(self) -> BagInfo:
        """Topics, counts, time range and files of the open bag."""
        if self._info is None:
            msg = f'bag {self.path} is not open'
            raise BagCorruptError(msg)
        return self._info

    def records(
        self,
        topics: Collection[str] | None = None,
        *,
        start_ns: int | None = None,
        stop_ns: int | None = None,
    ) -> Iterator[BagRecord]:
        """Yield serialized messages in log-time order.

        Args:
            topics: Only these topics (default: all).
            start_ns: Only messages logged at or after this time [ns].
            stop_ns: Only messages logged before this time [ns].

        Raises:
            BagCorruptError: A record cannot be read.
        """
        reader = self._require()
        connections = [c for c in reader.connections if topics is None or c.topic in topics]
        if not connections:
            return
        try:
            for connection, log_time_ns, data in reader.messages(
                connections=connections, start=start_ns, stop=stop_ns
            ):
                yield BagRecord(connection.topic, connection.msgtype, log_time_ns, bytes(data))
        except (AnyReaderError, ReaderError, OSError, ValueError) as err:
            msg = f'reading bag {self.path} failed: {err}'
            raise BagCorruptError(msg) from err

    def deserialize(self, record: BagRecord) -> Any:
        """Deserialize a record's CDR into a rosbags message object (slow; for inspection)."""
        return self._require().deserialize(record.data, record.msgtype)

    def _require(self) -> AnyReader:
        if self._reader is None:
            msg = f'bag {self.path} is not open'
            raise BagCorruptError(msg)
        return self._reader

    def _make_info(self, reader: AnyReader) -> BagInfo:
        topics: dict[str, TopicInfo] = {}
        for connection in reader.connections:
            topics[connection.topic] = _merge_topic(topics.get(connection.topic), connection)
        document = _metadata_document(self.path)
        listed = [self.path / Path(str(p)).name
                  for p in document.get('relative_file_paths', None) or []]
        files = tuple(listed) if listed else tuple(mcap_files(self.path))
        custom = document.get('custom_data', None) or {}
        count = sum(t.message_count for t in topics.values())
        return BagInfo(
            path=self.path,
            files=files,
            start_ns=reader.start_time if count else 0,
            end_ns=max(reader.end_time - 1, reader.start_time) if count else 0,
            message_count=count,
            topics=topics,
            custom_data={str(k): str(v) for k, v in custom.items()},
        )


def _metadata_document(path: Path) -> dict[str, Any]:
    """The ``rosbag2_bagfile_information`` mapping of metadata.yaml ({} if unreadable)."""
    try:
        document = YAML(typ='safe').load((path / 'metadata.yaml').read_text(encoding='utf-8'))
        info = document['rosbag2_bagfile_information']
    except (OSError, KeyError, TypeError, YAMLError):
        return {}
    return info if isinstance(info, dict) else {}


def _merge_topic(previous: TopicInfo | None, connection: Connection) -> TopicInfo:
    ext = connection.ext
    fmt = ext.serialization_format if isinstance(ext, ConnectionExtRosbag2) else 'cdr'
    qos = tuple(ext.offered_qos_profiles) if isinstance(ext, ConnectionExtRosbag2) else ()
    if previous is None:
        return TopicInfo(connection.topic, connection.msgtype, connection.msgcount, fmt, qos)
    return previous._replace(message_count=previous.message_count + connection.msgcount,
                             qos=previous.qos + qos)


def read_info(path: Path | str) -> BagInfo:
    """Open a bag only to read its :class:`BagInfo`."""
    with BagReader(path) as reader:
        return reader.info
