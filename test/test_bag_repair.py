"""repair_bag after a killed writer and on damaged files; reader errors; the CLI commands."""

from __future__ import annotations

import hashlib
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from dlr_hand_control import cli
from dlr_hand_control.analysis.cdr import JointStateDecoder, encode_joint_states
from dlr_hand_control.bag import (
    BagCorruptError,
    BagMissingError,
    BagReader,
    BagWriter,
    FileStatus,
    McapScanner,
    WriterOptions,
    read_info,
    repair_bag,
    scan_counts,
)

T0 = 1_700_000_000_000_000_000
TOPICS = ('/hand/joint_states', '/hand/motor_states', '/hand/motor_current_command',
          '/hand/controller/state', '/glove/joint_states')

WRITER_SCRIPT = textwrap.dedent("""
    import sys, time
    import numpy as np
    from dlr_hand_control.analysis.cdr import encode_joint_states
    from dlr_hand_control.bag import BagWriter, WriterOptions
    names = [f'joint{i}' for i in range(16)]
    topics = sys.argv[2].split(',')
    writer = BagWriter(sys.argv[1], options=WriterOptions(
        split_max_duration_ns=int(float(sys.argv[3]) * 1e9)))
    writer.open()
    handles = [writer.add_topic(t, 'sensor_msgs/msg/JointState') for t in topics]
    start = time.monotonic()
    seq = 0
    while True:
        now = time.time_ns()
        values = np.full((1, 16), float(seq))
        payload = encode_joint_states(names, np.array([now]), values, values, values)[0]
        for handle in handles:
            writer.write(handle, now, payload)
        writer.poll()
        seq += 1
        if seq % 500 == 0:
            print(seq, flush=True)
        delay = start + seq * 0.001 - time.monotonic()
        if delay > 0:
            time.sleep(delay)
""")


def payloads(count: int) -> list[bytes]:
    values = np.arange(count, dtype=float)[:, None] * np.ones(4)
    return encode_joint_states(['a', 'b', 'c', 'd'], T0 + np.arange(count) * 1_000_000,
                               values, values, values)


def write_unfinished(path: Path, count: int, *, options: WriterOptions | None = None) -> None:
    """A bag whose writer stopped without closing (the open chunk is lost)."""
    writer = BagWriter(path, options=options or WriterOptions(chunk_max_bytes=30_000,
                                                              fsync=False))
    writer.open()
    handles = [writer.add_topic(t, 'sensor_msgs/msg/JointState') for t in TOPICS[:2]]
    for index, payload in enumerate(payloads(count)):
        for handle in handles:
            writer.write(handle, T0 + index * 1_000_000, payload)
    writer.abort()


def sequence_numbers(bag: Path, topic: str) -> np.ndarray:
    decoder = JointStateDecoder()
    for block in McapScanner(bag, topics=[topic]).blocks():
        decoder.add_block(block)
    groups = decoder.groups()
    return np.concatenate([g.position[:, 0] for g in groups]).astype(np.int64)


def kill_writer_after(bag: Path, messages: int, split_s: float = 0.0) -> tuple[int, int]:
    """Run the writer script, SIGKILL it after ``messages`` per topic; return (kill_ns, seen)."""
    process = subprocess.Popen(
        [sys.executable, '-c', WRITER_SCRIPT, str(bag), ','.join(TOPICS), str(split_s)],
        stdout=subprocess.PIPE, text=True)
    try:
        seen = 0
        assert process.stdout is not None
        while seen < messages:
            line = process.stdout.readline()
            assert line, 'writer script ended early'
            seen = int(line)
        kill_ns = time.time_ns()
        os.kill(process.pid, signal.SIGKILL)
        process.wait(10)
    finally:
        if process.poll() is None:
            process.kill()
            process.wait(10)
    return kill_ns, seen


@pytest.mark.parametrize('split_s', [0.0, 0.7])
def test_sigkill_loses_at_most_the_last_second(tmp_path: Path, split_s: float) -> None:
    bag = tmp_path / 'killed'
    kill_ns, seen = kill_writer_after(bag, 2000, split_s)
    with pytest.raises(BagCorruptError, match='bag-repair'):
        read_info(bag)
    report = repair_bag(bag)
    assert report.metadata_written
    assert report.files[-1].status == FileStatus.REBUILT
    assert report.files[-1].backup is not None
    info = read_info(bag)
    assert {n: t.message_count for n, t in info.topics.items()} == report.topics
    assert set(report.topics) == set(TOPICS)
    print(f'writer SIGKILL: last recovered message {(kill_ns - report.end_ns) / 1e9:.3f} s '
          'before the kill')
    assert kill_ns - report.end_ns <= 1_000_000_000, 'more than 1 s lost before the kill'
    for topic in TOPICS:
        sequence = sequence_numbers(bag, topic)
        # Every message up to the last recovered one is there, none twice, in order.
        assert np.array_equal(sequence, np.arange(sequence.size))
        assert sequence.size >= seen - 1000 - 100
    if split_s:
        assert len(report.files) >= 2
        assert all(f.status == FileStatus.INTACT for f in report.files[:-1])


def test_truncation_anywhere_recovers_exactly_the_complete_chunks(tmp_path: Path) -> None:
    original = tmp_path / 'orig'
    write_unfinished(original, 3000)
    file = next(original.glob('*.mcap'))
    data = file.read_bytes()
    full = scan_counts(original).messages
    previous = -1
    for fraction in (0.02, 0.5, 0.999):
        cut = int(len(data) * fraction)
        bag = tmp_path / f'cut{cut}'
        bag.mkdir()
        (bag / f'{bag.name}_0.mcap').write_bytes(data[:cut])
        expected = scan_counts(bag).messages  # independent reader: our scanner
        report = repair_bag(bag)
        assert report.topics == {t: expected.get(t, 0) for t in report.topics}
        total = sum(report.topics.values())
        assert previous <= total <= sum(full.values())
        previous = total
        with BagReader(bag) as reader:
            assert sum(1 for _ in reader.records()) == total


def test_repair_of_a_complete_bag_changes_nothing(tmp_path: Path) -> None:
    bag = tmp_path / 'ok'
    with BagWriter(bag, options=WriterOptions(fsync=False)) as writer:
        handle = writer.add_topic('/a', 'sensor_msgs/msg/JointState')
        for index, payload in enumerate(payloads(100)):
            writer.write(handle, T0 + index, payload)
    digests = {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in bag.iterdir()}
    report = repair_bag(bag)
    assert not report.changed
    assert report.topics == {'/a': 100}
    assert 'nothing to repair' in report.summary_lines()[-1]
    assert {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in bag.iterdir()} == digests


def test_repair_errors_and_unreadable_files(tmp_path: Path) -> None:
    with pytest.raises(BagMissingError, match='does not exist'):
        repair_bag(tmp_path / 'nope')
    empty = tmp_path / 'empty'
    empty.mkdir()
    with pytest.raises(BagCorruptError, match=r'no \.mcap file'):
        repair_bag(empty)
    bag = tmp_path / 'mixed'
    write_unfinished(bag, 500)
    (bag / 'mixed_1.mcap').write_bytes(b'garbage, not an mcap file')
    report = repair_bag(bag, keep_backup=False)
    statuses = {f.name: f.status for f in report.files}
    assert statuses == {'mixed_0.mcap': FileStatus.REBUILT, 'mixed_1.mcap': FileStatus.UNREADABLE}
    assert not (bag / 'mixed_1.mcap').exists()
    assert not (bag / 'mixed_0.mcap.orig').exists()
    assert [p.name for p in read_info(bag).files] == ['mixed_0.mcap']


def test_reader_explains_what_is_wrong(tmp_path: Path) -> None:
    with pytest.raises(BagMissingError, match='does not exist'):
        BagReader(tmp_path / 'nope').open()
    bag = tmp_path / 'unfinished'
    write_unfinished(bag, 200)
    with pytest.raises(BagCorruptError, match=r'no metadata\.yaml.*bag-repair'):
        BagReader(bag).open()
    plain = tmp_path / 'plain'
    plain.mkdir()
    with pytest.raises(BagCorruptError, match='not a rosbag2 bag'):
        BagReader(plain).open()
    # A finished bag whose file was truncated afterwards.
    finished = tmp_path / 'finished'
    with BagWriter(finished, options=WriterOptions(fsync=False)) as writer:
        handle = writer.add_topic('/a', 'sensor_msgs/msg/JointState')
        for index, payload in enumerate(payloads(50)):
            writer.write(handle, T0 + index, payload)
    file = next(finished.glob('*.mcap'))
    file.write_bytes(file.read_bytes()[:-100])
    with pytest.raises(BagCorruptError, match='cannot read bag'):
        BagReader(finished).open()


def test_cli_bag_repair_and_info(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bag = tmp_path / 'run'
    write_unfinished(bag, 1000)
    assert cli.main(['bag-info', str(bag)]) == 1
    out = capsys.readouterr()
    assert 'bag-repair' in out.err
    assert 'messages in complete chunks' in out.out
    assert cli.main(['bag-repair', str(bag)]) == 0
    out = capsys.readouterr().out
    assert 'rebuilt' in out and 'wrote metadata.yaml' in out
    assert cli.main(['bag-info', str(bag)]) == 0
    out = capsys.readouterr().out
    assert '/hand/joint_states' in out
    assert cli.main(['bag-repair', str(tmp_path / 'missing')]) == 2
    assert 'does not exist' in capsys.readouterr().err
