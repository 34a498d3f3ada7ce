"""The fast MCAP scanner returns exactly what the independent ``mcap`` reader returns."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.writer import CompressionType, IndexType
from mcap.writer import Writer as McapWriter

from dlr_hand_control.analysis.cdr import encode_joint_states
from dlr_hand_control.bag import (
    BagCorruptError,
    BagMissingError,
    BagWriter,
    McapScanner,
    MessageDefinitionSource,
    WriterOptions,
)

T0 = 1_700_000_000_000_000_000


def scanned(path: Path) -> list[tuple[str, int, bytes]]:
    out = []
    for block in McapScanner(path).blocks():
        out.extend((block.topic, int(block.log_time_ns[i]), block.payload(i))
                   for i in range(block.offsets.size))
    return sorted(out, key=lambda m: (m[1], m[0]))


def reference(path: Path) -> list[tuple[str, int, bytes]]:
    out = []
    for file in sorted(path.glob('*.mcap')) if path.is_dir() else [path]:
        with file.open('rb') as stream:
            out.extend((channel.topic, message.log_time, message.data)
                       for _, channel, message in make_reader(stream).iter_messages())
    return sorted(out, key=lambda m: (m[1], m[0]))


def messages(count: int, width: int) -> list[bytes]:
    values = np.random.default_rng(width).normal(size=(count, width))
    return encode_joint_states([f'j{i}' for i in range(width)],
                               T0 + np.arange(count), values, values)


def test_scanner_equals_mcap_on_a_rosbags_bag(tmp_path: Path) -> None:
    bag = tmp_path / 'bag'
    with BagWriter(bag, options=WriterOptions(chunk_max_bytes=50_000, fsync=False)) as writer:
        a = writer.add_topic('/a', 'sensor_msgs/msg/JointState')
        long, short = messages(3000, 12), messages(3000, 2)
        for index in range(3000):
            writer.write(a, T0 + 2 * index, long[index])
            if index == 1500:  # a topic that appears mid-recording, inside a chunk
                b = writer.add_topic('/b', 'sensor_msgs/msg/JointState')
            if index > 1500:
                writer.write(b, T0 + 2 * index + 1, short[index])
    assert scanned(bag) == reference(bag)
    scanner = McapScanner(bag, topics=['/b'])
    assert {block.topic for block in scanner.blocks()} == {'/b'}
    assert scanner.report.messages == {'/a': 3000, '/b': 1499}
    assert scanner.report.complete_files == 1
    assert not scanner.report.truncated


@pytest.mark.parametrize(('index_types', 'compression', 'chunked'), [
    (IndexType.ALL, CompressionType.LZ4, True),
    (IndexType.NONE, CompressionType.ZSTD, True),
    (IndexType.ALL, CompressionType.NONE, False),
])
def test_scanner_equals_mcap_on_foreign_files(tmp_path: Path, index_types: IndexType,
                                              compression: CompressionType,
                                              chunked: bool) -> None:
    file = tmp_path / 'foreign.mcap'
    schema_text = MessageDefinitionSource().get('sensor_msgs/msg/JointState').text.encode()
    with file.open('wb') as stream:
        writer = McapWriter(stream, chunk_size=20_000, compression=compression,
                            index_types=index_types, use_chunking=chunked)
        writer.start(profile='ros2', library='test')
        schema = writer.register_schema('sensor_msgs/msg/JointState', 'ros2msg', schema_text)
        channels = [writer.register_channel(t, 'cdr', schema) for t in ('/x', '/y')]
        for index, payload in enumerate(messages(800, 5)):
            writer.add_message(channels[index % 2], T0 + index, payload, T0 + index)
        writer.finish()
    assert scanned(file) == reference(file)


def test_scanner_reports_truncation_and_reads_the_complete_part(tmp_path: Path) -> None:
    bag = tmp_path / 'bag'
    writer = BagWriter(bag, options=WriterOptions(chunk_max_bytes=20_000, fsync=False))
    writer.open()
    handle = writer.add_topic('/a', 'sensor_msgs/msg/JointState')
    for index, payload in enumerate(messages(2000, 12)):
        writer.write(handle, T0 + index, payload)
    writer.abort()
    file = next(bag.glob('*.mcap'))
    complete = scanned(bag)
    file.write_bytes(file.read_bytes()[: file.stat().st_size - 5000])
    scanner = McapScanner(bag)
    partial = [(b.topic, int(b.log_time_ns[i])) for b in scanner.blocks()
               for i in range(b.offsets.size)]
    assert scanner.report.truncated
    assert 'incomplete' in scanner.report.problems[0]
    assert 0 < len(partial) < len(complete)
    assert partial == [(t, ts) for t, ts, _ in complete[: len(partial)]]


def test_scanner_errors(tmp_path: Path) -> None:
    with pytest.raises(BagMissingError):
        McapScanner(tmp_path / 'none')
    with pytest.raises(BagCorruptError, match=r'no \.mcap'):
        McapScanner(tmp_path)
    junk = tmp_path / 'junk.mcap'
    junk.write_bytes(b'definitely not mcap')
    scanner = McapScanner(junk)
    assert list(scanner.blocks()) == []
    assert 'bad magic' in scanner.report.problems[0]
