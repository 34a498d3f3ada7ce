"""BagWriter/BagReader round trips, checked with the independent mcap + mcap_ros2 readers."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from mcap_ros2.writer import Writer as Ros2McapWriter
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability
from rosbags.interfaces import QosTime as T
from rosbags.typesys import Stores, get_typestore

from dlr_hand_control.analysis.cdr import encode_joint_states, encode_trajectories
from dlr_hand_control.bag import (
    BagExistsError,
    BagReader,
    BagWriteError,
    BagWriter,
    ChunkCompression,
    MessageDefinitionError,
    MessageDefinitionSource,
    WriterOptions,
    read_info,
    repair_bag,
    scan_counts,
)

T0 = 1_700_000_000_000_000_000
NAMES = ['thumb_abd', 'thumb_mcp', 'index_pip']
RELIABLE_LATCHED = Qos(QosHistory.KEEP_LAST, 1, QosReliability.RELIABLE,
                       QosDurability.TRANSIENT_LOCAL, T(0, 0), T(0, 0),
                       QosLiveliness.AUTOMATIC, T(0, 0), False)
BEST_EFFORT = RELIABLE_LATCHED._replace(reliability=QosReliability.BEST_EFFORT,
                                        durability=QosDurability.VOLATILE, depth=10)


def joint_payloads(count: int, offset: float = 0.0) -> list[bytes]:
    stamps = T0 + np.arange(count, dtype=np.int64) * 1_000_000
    pos = np.arange(count, dtype=float)[:, None] + offset + np.arange(len(NAMES))
    return encode_joint_states(NAMES, stamps, pos, pos * 0.1, pos * 0.01)


def write_bag(path: Path, counts: dict[str, int], options: WriterOptions | None = None,
              ) -> dict[str, int]:
    """Interleave messages of topics /a (JointState), /b (JointState), /ref (trajectory)."""
    payloads = {
        '/a': joint_payloads(counts['/a']),
        '/b': joint_payloads(counts['/b'], 1000.0),
        '/ref': encode_trajectories(NAMES, T0 + np.arange(counts['/ref']) * 10_000_000,
                                    np.ones((counts['/ref'], len(NAMES)))),
    }
    with BagWriter(path, options=options or WriterOptions(fsync=False)) as writer:
        handles = {
            '/a': writer.add_topic('/a', 'sensor_msgs/msg/JointState', qos=[RELIABLE_LATCHED]),
            '/b': writer.add_topic('/b', 'sensor_msgs/JointState', qos=[BEST_EFFORT]),
            '/ref': writer.add_topic('/ref', 'trajectory_msgs/msg/JointTrajectory'),
        }
        events = sorted((i * (1_000_000 if t != '/ref' else 10_000_000), t, i)
                        for t, n in counts.items() for i in range(n))
        for offset, topic, index in events:
            writer.write(handles[topic], T0 + offset, payloads[topic][index])
    return counts


def mcap_counts(path: Path) -> dict[str, int]:
    counts: dict[str, int] = {}
    for file in sorted(path.glob('*.mcap')):
        with file.open('rb') as stream:
            for _, channel, _ in make_reader(stream).iter_messages():
                counts[channel.topic] = counts.get(channel.topic, 0) + 1
    return counts


def test_round_trip_counts_match_in_mcap_metadata_and_rosbags(tmp_path: Path) -> None:
    bag = tmp_path / 'bag'
    sent = write_bag(bag, {'/a': 1500, '/b': 700, '/ref': 150})
    assert mcap_counts(bag) == sent
    info = read_info(bag)
    assert {n: t.message_count for n, t in info.topics.items()} == sent
    assert info.start_ns == T0
    assert info.end_ns == T0 + 1499 * 1_000_000
    with BagReader(bag) as reader:
        records = list(reader.records(['/b']))
        assert len(records) == 700
        assert all(r.log_time_ns == T0 + i * 1_000_000 for i, r in enumerate(records))
        message = reader.deserialize(records[5])
        assert list(message.name) == NAMES
        assert message.position[0] == pytest.approx(1005.0)


def test_mcap_ros2_decodes_the_schemas_we_write(tmp_path: Path) -> None:
    bag = tmp_path / 'bag'
    write_bag(bag, {'/a': 20, '/b': 3, '/ref': 2})
    file = next(bag.glob('*.mcap'))
    seen = {}
    with file.open('rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            assert schema.encoding == 'ros2msg'
            seen.setdefault(channel.topic, []).append((message.log_time, decoded))
    assert seen['/a'][7][1].position == pytest.approx([7.0, 8.0, 9.0])
    assert seen['/a'][7][1].name == NAMES
    assert seen['/ref'][1][1].points[0].positions == pytest.approx([1.0, 1.0, 1.0])


def test_chunks_are_zstd_and_qos_is_in_channel_and_metadata(tmp_path: Path) -> None:
    bag = tmp_path / 'bag'
    write_bag(bag, {'/a': 3000, '/b': 10, '/ref': 10})
    with next(bag.glob('*.mcap')).open('rb') as stream:
        summary = make_reader(stream).get_summary()
    assert summary is not None
    assert summary.chunk_indexes and all(c.compression == 'zstd' for c in summary.chunk_indexes)
    channels = {c.topic: c for c in summary.channels.values()}
    assert 'transient_local' in channels['/a'].metadata['offered_qos_profiles']
    assert 'best_effort' in channels['/b'].metadata['offered_qos_profiles']
    info = read_info(bag)
    assert info.topics['/a'].qos == (RELIABLE_LATCHED,)
    assert info.topics['/b'].qos == (BEST_EFFORT,)
    assert info.topics['/ref'].qos == ()
    text = (bag / 'metadata.yaml').read_text()
    assert 'version: 9' in text
    assert 'storage_identifier: mcap' in text
    assert 'RIHS01_' in text


def test_uncompressed_option(tmp_path: Path) -> None:
    bag = tmp_path / 'bag'
    write_bag(bag, {'/a': 100, '/b': 1, '/ref': 1},
              WriterOptions(compression=ChunkCompression.NONE, fsync=False))
    with next(bag.glob('*.mcap')).open('rb') as stream:
        summary = make_reader(stream).get_summary()
    assert summary is not None
    assert all(c.compression == '' for c in summary.chunk_indexes)


def test_chunk_size_bound(tmp_path: Path) -> None:
    bag = tmp_path / 'bag'
    write_bag(bag, {'/a': 2000, '/b': 1, '/ref': 1},
              WriterOptions(chunk_max_bytes=20_000, fsync=False))
    with next(bag.glob('*.mcap')).open('rb') as stream:
        summary = make_reader(stream).get_summary()
    assert summary is not None
    sizes = [c.uncompressed_size for c in summary.chunk_indexes]
    record_bytes = len(joint_payloads(1)[0]) + 31
    assert max(sizes) < 20_000 + 2 * record_bytes
    assert len(sizes) >= 2000 * record_bytes // (20_000 + 2 * record_bytes)


def test_split_by_duration_lists_every_file(tmp_path: Path) -> None:
    bag = tmp_path / 'bag'
    sent = write_bag(bag, {'/a': 2500, '/b': 2500, '/ref': 250},
                     WriterOptions(split_max_duration_ns=1_000_000_000, fsync=False))
    files = sorted(p.name for p in bag.glob('*.mcap'))
    assert files == ['bag_0.mcap', 'bag_1.mcap', 'bag_2.mcap']
    info = read_info(bag)
    assert [p.name for p in info.files] == files
    assert {n: t.message_count for n, t in info.topics.items()} == sent
    assert mcap_counts(bag) == sent
    # Every split file reads alone (schemas and channels are repeated in each).
    for name in files[1:]:
        with (bag / name).open('rb') as stream:
            summary = make_reader(stream).get_summary()
        assert summary is not None
        assert {c.topic for c in summary.channels.values()} == {'/a', '/b', '/ref'}


def test_split_by_size(tmp_path: Path) -> None:
    bag = tmp_path / 'bag'
    options = WriterOptions(split_max_bytes=60_000, chunk_max_bytes=20_000,
                            compression=ChunkCompression.NONE, fsync=False)
    sent = write_bag(bag, {'/a': 1500, '/b': 500, '/ref': 10}, options)
    files = list(bag.glob('*.mcap'))
    assert len(files) >= 3
    assert all(f.stat().st_size < 60_000 + 25_000 for f in files)
    assert {n: t.message_count for n, t in read_info(bag).topics.items()} == sent


def test_chunk_age_bound_puts_old_messages_on_disk(tmp_path: Path) -> None:
    bag = tmp_path / 'bag'
    writer = BagWriter(bag, options=WriterOptions(chunk_max_age_ns=50_000_000, fsync=False))
    writer.open()
    handle = writer.add_topic('/a', 'sensor_msgs/msg/JointState')
    for index, payload in enumerate(joint_payloads(10)):
        writer.write(handle, T0 + index, payload)
    assert writer.poll() is False
    before = writer.bytes_on_disk
    time.sleep(0.06)
    assert writer.poll() is True
    assert writer.bytes_on_disk > before + 200
    writer.write(handle, T0 + 100, joint_payloads(1)[0])  # stays in the open chunk
    writer.abort()  # what a killed writer leaves (the open chunk is lost)
    report = scan_counts(bag)
    assert report.messages == {'/a': 10}
    assert report.truncated


def test_existing_or_unusable_target_is_refused(tmp_path: Path) -> None:
    existing = tmp_path / 'exists'
    existing.mkdir()
    (existing / 'keep.txt').write_text('x')
    with pytest.raises(BagExistsError, match='exists already'):
        BagWriter(existing).open()
    assert (existing / 'keep.txt').read_text() == 'x'
    blocker = tmp_path / 'file'
    blocker.write_text('not a directory')
    with pytest.raises(BagWriteError, match='cannot create bag'):
        BagWriter(blocker / 'bag').open()


def test_use_after_close_and_unknown_type(tmp_path: Path) -> None:
    writer = BagWriter(tmp_path / 'bag', options=WriterOptions(fsync=False))
    writer.open()
    with pytest.raises(MessageDefinitionError, match='no message definition for nope_msgs'):
        writer.add_topic('/x', 'nope_msgs/msg/Thing')
    handle = writer.add_topic('/a', 'sensor_msgs/msg/JointState')
    with pytest.raises(BagWriteError, match=r'only be added once'):
        writer.add_topic('/a', 'sensor_msgs/msg/JointState')
    writer.close()
    with pytest.raises(BagWriteError, match='closed'):
        writer.write(handle, T0, b'')


def test_options_are_validated() -> None:
    with pytest.raises(ValueError, match='chunk_max_bytes'):
        WriterOptions(chunk_max_bytes=2**21)
    with pytest.raises(ValueError, match='split_max_bytes'):
        WriterOptions(split_max_bytes=-1)


def test_installed_definitions_match_the_rosbags_jazzy_store() -> None:
    store = get_typestore(Stores.ROS2_JAZZY)
    source = MessageDefinitionSource()
    for msgtype in ('sensor_msgs/msg/JointState', 'trajectory_msgs/msg/JointTrajectory',
                    'diagnostic_msgs/msg/DiagnosticArray', 'rosgraph_msgs/msg/Clock'):
        definition = source.get(msgtype)
        assert definition.source == 'installed'
        assert definition.text == store.generate_msgdef(msgtype, ros_version=2)[0]
        assert definition.rihs01 == store.hash_rihs01(msgtype)
    fallback = MessageDefinitionSource(prefixes=[], use_installed=True).get('std_msgs/Header')
    assert fallback.source == 'rosbags'
    assert fallback.msgtype == 'std_msgs/msg/Header'


def test_bag_written_by_mcap_ros2_is_read_after_repair(tmp_path: Path) -> None:
    """Vice versa: an MCAP from the independent writer becomes a rosbag2 bag we read."""
    bag = tmp_path / 'foreign'
    bag.mkdir()
    definition = MessageDefinitionSource().get('sensor_msgs/msg/JointState')
    with (bag / 'foreign_0.mcap').open('wb') as stream:
        writer = Ros2McapWriter(stream)
        schema = writer.register_msgdef('sensor_msgs/msg/JointState', definition.text)
        for index in range(250):
            for topic in ('/hand/joint_states', '/glove/joint_states'):
                writer.write_message(topic, schema, {
                    'header': {'stamp': {'sec': 10, 'nanosec': index}, 'frame_id': ''},
                    'name': NAMES, 'position': [float(index), 0.0, 1.0],
                    'velocity': [], 'effort': []}, log_time=T0 + index * 1000)
        writer.finish()
    report = repair_bag(bag)
    assert report.metadata_written
    assert report.topics == {'/hand/joint_states': 250, '/glove/joint_states': 250}
    info = read_info(bag)
    assert {n: t.message_count for n, t in info.topics.items()} == report.topics
    assert info.topics['/hand/joint_states'].msgtype == 'sensor_msgs/msg/JointState'
    with BagReader(bag) as reader:
        records = list(reader.records(['/hand/joint_states']))
        assert reader.deserialize(records[42]).position[0] == 42.0
    assert scan_counts(bag).messages == report.topics
