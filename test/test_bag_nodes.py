"""bag_recorder and bag_player as real processes: no loss at 1 kHz, SIGKILL + repair, replay.

Each test leases its own ROS_DOMAIN_ID and runs with ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
(``ros_harness`` in ros_helpers.py); every process is stopped in the fixture's finaliser.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from dlr_hand_control import cli
from dlr_hand_control.analysis.cdr import encode_joint_states
from dlr_hand_control.bag import BagWriter, WriterOptions, read_info

if TYPE_CHECKING:
    from ros_helpers import RosHarness

pytestmark = pytest.mark.ros

TOPICS = ('/hand/joint_states', '/hand/motor_states', '/hand/motor_current_command',
          '/hand/controller/state', '/glove/joint_states')

#: Publishes JointState (16 joints, position[0] = sequence number, stamp = send time) on the
#: given topics at a fixed rate once every topic has a subscriber; prints progress lines and
#: a final JSON line with the per-topic counts.
PUBLISHER = textwrap.dedent("""
    import json, sys, time
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from sensor_msgs.msg import JointState
    from dlr_hand_control.ros_common import STATE_QOS
    duration_s, rate_hz = float(sys.argv[1]), float(sys.argv[2])
    topics = sys.argv[3].split(',')
    rclpy.init()
    node = rclpy.create_node('test_publisher')
    publishers = [node.create_publisher(JointState, t, STATE_QOS) for t in topics]
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    deadline = time.monotonic() + 30.0
    while any(p.get_subscription_count() == 0 for p in publishers):
        executor.spin_once(timeout_sec=0.05)
        if time.monotonic() > deadline:
            print('no subscriber', flush=True)
            sys.exit(1)
    message = JointState()
    message.name = [f'joint{i}' for i in range(16)]
    message.velocity = [0.0] * 16
    message.effort = [0.0] * 16
    count = int(duration_s * rate_hz)
    start = time.monotonic()
    first_ns = time.time_ns()
    for seq in range(count):
        delay = start + seq / rate_hz - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        now = time.time_ns()
        message.header.stamp.sec, message.header.stamp.nanosec = divmod(now, 10**9)
        message.position = [float(seq)] + [0.5] * 15
        for publisher in publishers:
            publisher.publish(message)
        if seq % 250 == 0:
            print(f'progress {seq}', flush=True)
    print('done', flush=True)
    time.sleep(1.0)  # reliable delivery of the last samples
    print(json.dumps({'sent': {t: count for t in topics}, 'first_ns': first_ns}), flush=True)
""")


def run_publisher(harness: RosHarness, duration_s: float, rate_hz: float,
                  topics: tuple[str, ...] = TOPICS) -> subprocess.Popen[bytes]:
    return harness.start('publisher', [sys.executable, '-c', PUBLISHER, str(duration_s),
                                       str(rate_hz), ','.join(topics)])


def publisher_result(harness: RosHarness, process: subprocess.Popen[bytes],
                     timeout_s: float) -> dict[str, object]:
    process.wait(timeout_s)
    lines = harness.log('publisher').strip().splitlines()
    assert process.returncode == 0, harness.logs()
    return json.loads(lines[-1])


def cpu_seconds(pid: int) -> float:
    fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def mcap_sequences(bag: Path) -> dict[str, list[int]]:
    """Per topic the position[0] of every message, decoded by mcap_ros2 (not rosbags)."""
    sequences: dict[str, list[int]] = {}
    for file in sorted(bag.glob('*.mcap')):
        with file.open('rb') as stream:
            reader = make_reader(stream, decoder_factories=[DecoderFactory()])
            for _, channel, _, decoded in reader.iter_decoded_messages(topics=list(TOPICS)):
                sequences.setdefault(channel.topic, []).append(int(decoded.position[0]))
    return sequences


CONFIG = Path(__file__).resolve().parents[1] / 'config'


def recorder_args(bag: Path, *extra: str) -> list[str]:
    return ['--ros-args', '--params-file', str(CONFIG / 'bag_recorder.yaml'),
            '-p', f'output:={bag}', '-p', 'discovery_period_s:=0.2', *extra]


def test_recorder_loses_nothing_at_1khz_on_five_topics(ros_harness: RosHarness) -> None:
    from diagnostic_msgs.msg import DiagnosticArray
    from ros_helpers import diagnostic_values

    bag = ros_harness.tmp_path / 'run'
    diagnostics = ros_harness.collect('/diagnostics', DiagnosticArray)
    recorder = ros_harness.start_node('recorder', 'bag_recorder', *recorder_args(bag))
    publisher = run_publisher(ros_harness, 3.0, 1000.0)
    ros_harness.wait_for('publishing', lambda: 'progress 500' in ros_harness.log('publisher'),
                         30.0)
    cpu_start, wall_start = cpu_seconds(recorder.pid), time.monotonic()
    ros_harness.wait_for('the last message', lambda: 'done' in ros_harness.log('publisher'),
                         30.0)
    cpu = (cpu_seconds(recorder.pid) - cpu_start) / (time.monotonic() - wall_start)
    result = publisher_result(ros_harness, publisher, 30.0)

    def status() -> dict[str, object] | None:
        for message in reversed(diagnostics.messages):
            values = diagnostic_values(message, 'bag_recorder: bag_recorder')
            if values is not None:
                return values
        return None

    ros_harness.wait_for('a diagnostics status after the run',
                         lambda: (s := status()) is not None
                         and str(s.get('/hand/joint_states', '')).startswith('received 3000,'))
    values = status()
    assert values is not None
    assert values['level'] == 0
    assert values['message_lost events'] == '0'
    assert values['/hand/joint_states'].startswith('received 3000, written 3000, lost 0')
    recorder.send_signal(signal.SIGTERM)  # SIGTERM finalises the bag like SIGINT
    assert recorder.wait(30) == 0, ros_harness.logs()
    summary = ros_harness.log('recorder').strip().splitlines()[-1]
    print(f'recorder CPU at 5 x 1 kHz: {100 * cpu:.0f} % of a core; {summary}')
    sent = result['sent']
    assert isinstance(sent, dict)
    info = read_info(bag)
    recorded = {n: t.message_count for n, t in info.topics.items() if n in TOPICS}
    assert recorded == sent
    sequences = mcap_sequences(bag)
    for topic, count in sent.items():
        assert sequences[topic] == list(range(count)), f'{topic}: lost or reordered messages'
    assert info.topics['/diagnostics'].message_count >= 1
    assert 'lost 0 ' in summary and 'writer dropped 0' in summary
    qos = info.topics['/hand/joint_states'].qos
    assert qos and qos[0].reliability.name == 'RELIABLE'
    assert qos[0].durability.name == 'VOLATILE'
    assert cpu < 0.75, f'recorder used {100 * cpu:.0f} % of a core'


def test_sigkill_then_bag_repair_recovers_up_to_a_second_before(
        ros_harness: RosHarness, capsys: pytest.CaptureFixture[str]) -> None:
    bag = ros_harness.tmp_path / 'killed'
    recorder = ros_harness.start_node('recorder', 'bag_recorder', *recorder_args(bag))
    publisher = run_publisher(ros_harness, 3.0, 1000.0, TOPICS[:3])
    ros_harness.wait_for('publishing', lambda: 'progress 2250' in ros_harness.log('publisher'),
                         40.0)
    kill_ns = time.time_ns()
    os.kill(recorder.pid, signal.SIGKILL)
    recorder.wait(10)
    publisher_result(ros_harness, publisher, 30.0)
    assert not (bag / 'metadata.yaml').exists()
    assert cli.main(['bag-repair', str(bag)]) == 0
    assert 'rebuilt' in capsys.readouterr().out
    info = read_info(bag)
    print(f'recorder SIGKILL: last recovered message {(kill_ns - info.end_ns) / 1e9:.3f} s '
          'before the kill')
    assert kill_ns - info.end_ns <= 1_000_000_000, (
        f'{(kill_ns - info.end_ns) / 1e9:.3f} s lost before the kill')
    for topic, sequence in mcap_sequences(bag).items():
        assert sequence == list(range(len(sequence))), topic
        assert len(sequence) >= 1500, topic
        assert info.topics[topic].message_count == len(sequence)


def test_recorder_on_sim_time_logs_messages_from_before_its_first_clock_at_their_time(
        ros_harness: RosHarness) -> None:
    """Under use_sim_time the recorder's clock reads 0 until its first /clock message.

    Here the glove stream (stamped on simulation time) and an unstamped topic start before
    any clock, as when the recorder's /clock reader matches later than its other readers (on a
    loaded machine 24 glove frames were logged at bag time 0, seconds before the rest; a paced
    replay burst them out and stalled). Nothing may be lost, and every log time must be a
    simulation time: a stamped message's own stamp, else the first clock reading.
    """
    from builtin_interfaces.msg import Time
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Header, String

    def stamp(ns: int) -> Time:
        return Time(sec=ns // 10**9, nanosec=ns % 10**9)

    bag = ros_harness.tmp_path / 'sim'
    node = ros_harness.node
    glove = node.create_publisher(JointState, '/glove/joint_states', 1000)
    notes = node.create_publisher(String, '/hand/notes', 1000)
    clock = node.create_publisher(Clock, '/clock', 1000)
    ros_harness.start_node('recorder', 'bag_recorder', *recorder_args(
        bag, '-p', 'use_sim_time:=true', '-p', 'topics:=[/glove/joint_states,/hand/notes]'))
    ros_harness.wait_for('the recorder on both topics', lambda: (
        glove.get_subscription_count() >= 1 and notes.get_subscription_count() >= 1), 30.0)
    ros_harness.spin(0.5)
    sim_ns = 3_000_000_000  # the glove's simulation time; 0 is then never a real stamp
    glove_stamps: list[int] = []
    for _ in range(30):  # no clock yet: a glove at 100 Hz and unstamped notes
        glove.publish(JointState(name=['a'], position=[0.0], header=Header(stamp=stamp(sim_ns))))
        glove_stamps.append(sim_ns)
        notes.publish(String(data='before'))
        sim_ns += 10_000_000
        ros_harness.spin(0.01)
    first_clock_ns = sim_ns
    end = time.monotonic() + 2.0
    while time.monotonic() < end:  # the clock runs, 1 ms per ~1 ms wall
        clock.publish(Clock(clock=stamp(sim_ns)))
        if sim_ns % 10_000_000 == 0:
            glove.publish(JointState(name=['a'], position=[0.0],
                                     header=Header(stamp=stamp(sim_ns))))
            glove_stamps.append(sim_ns)
        sim_ns += 1_000_000
        ros_harness.spin(0.001)
    assert ros_harness.stop('recorder') == 0, ros_harness.log('recorder')
    log = ros_harness.log('recorder')
    assert 'before the first /clock; logging them at their header stamps' in log, log
    assert '30 message(s) without a stamp from before the first /clock logged at' in log, log
    log_times: dict[str, list[int]] = {}
    with (bag / next(p.name for p in bag.glob('*.mcap'))).open('rb') as stream:
        for _, channel, message in make_reader(stream).iter_messages():
            log_times.setdefault(channel.topic, []).append(message.log_time)
    # Nothing lost; the glove frames from before the clock at exactly their stamps; the rest
    # at receive times on the clock (no later than 0.1 s of simulation time after their stamp,
    # a generous bound for this loaded 2-core machine).
    glove_log = log_times['/glove/joint_states']
    assert len(glove_log) == len(glove_stamps)
    assert glove_log[:30] == glove_stamps[:30]
    delays_ns = np.array(glove_log[30:]) - np.array(glove_stamps[30:])
    assert delays_ns.min() >= 0 and delays_ns.max() <= 100_000_000, delays_ns
    # The unstamped notes waited for the first clock reading.
    assert len(log_times['/hand/notes']) == 30
    assert all(first_clock_ns <= t <= first_clock_ns + 100_000_000
               for t in log_times['/hand/notes']), log_times['/hand/notes']
    print(f'sim-time recorder: 30 glove frames before the clock at their stamps, '
          f'{len(glove_log) - 30} after it within {delays_ns.max() / 1e6:.1f} ms of theirs; '
          f'30 notes at {(log_times["/hand/notes"][0] - first_clock_ns) / 1e6:.1f} ms after '
          'the first clock reading')


def test_recorder_refuses_an_existing_or_unwritable_target(ros_harness: RosHarness) -> None:
    existing = ros_harness.tmp_path / 'existing'
    existing.mkdir()
    (existing / 'keep').write_text('precious')
    blocker = ros_harness.tmp_path / 'a_file'
    blocker.write_text('x')
    for name, target in (('exists', existing), ('unwritable', blocker / 'bag')):
        process = ros_harness.start_node(name, 'bag_recorder', *recorder_args(target))
        assert process.wait(30) == 2
        fatal = [line for line in ros_harness.log(name).splitlines() if 'FATAL' in line]
        assert len(fatal) == 1, ros_harness.log(name)
        assert str(target) in fatal[0]
    assert 'exists already' in ros_harness.log('exists')
    assert (existing / 'keep').read_text() == 'precious'
    assert list(existing.iterdir()) == [existing / 'keep']


def write_replay_bag(path: Path) -> int:
    """200 messages at 100 Hz on /glove/joint_states and /hand/joint_states, 100 on /other."""
    t0 = 1_700_000_000_000_000_000
    with BagWriter(path, options=WriterOptions(fsync=False)) as writer:
        handles = {t: writer.add_topic(t, 'sensor_msgs/msg/JointState')
                   for t in ('/glove/joint_states', '/hand/joint_states', '/other')}
        for index in range(200):
            stamp = t0 + index * 10_000_000
            payload = encode_joint_states(['a'], np.array([stamp]),
                                          np.array([[float(index)]]))[0]
            writer.write(handles['/glove/joint_states'], stamp, payload)
            writer.write(handles['/hand/joint_states'], stamp, payload)
            if index % 2 == 0:
                writer.write(handles['/other'], stamp, payload)
    return t0


def test_player_timing_rate_remap_include_and_clock(ros_harness: RosHarness) -> None:
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState

    bag = ros_harness.tmp_path / 'replay'
    t0 = write_replay_bag(bag)
    glove = ros_harness.collect('/replay/glove', JointState)
    hand = ros_harness.collect('/hand/joint_states', JointState)
    other = ros_harness.collect('/other', JointState)
    clock = ros_harness.collect('/clock', Clock)
    player = ros_harness.start_node(
        'player', 'bag_player', str(bag), '--ros-args',
        '--params-file', str(CONFIG / 'bag_player.yaml'), '-p', 'rate:=2.0',
        '-p', 'topics:=[/glove/joint_states,/hand/joint_states]',
        '-p', "remap:=['/glove/joint_states:=/replay/glove']",
        '-p', 'publish_clock:=true', '-p', 'wait_for_subscribers:=true', '-p', 'delay_s:=0.3')
    ros_harness.wait_for('the replay', lambda: len(hand.messages) == 200, 30.0)
    assert player.wait(15) == 0, ros_harness.logs()
    ros_harness.spin(0.3)
    assert len(glove.messages) == 200
    assert [int(m.position[0]) for m in glove.messages] == list(range(200))
    assert other.messages == []
    # 1.99 s of bag time at rate 2 takes about 1 s of wall time.
    span = hand.times_s[-1] - hand.times_s[0]
    assert span == pytest.approx(1.99 / 2.0, abs=0.12)
    gaps = np.diff(hand.times_s)
    assert np.median(gaps) == pytest.approx(0.005, abs=0.002)
    stamps = [m.clock.sec * 10**9 + m.clock.nanosec for m in clock.messages]
    assert len(stamps) >= 50
    assert stamps == sorted(stamps)
    assert stamps[-1] == t0 + 199 * 10_000_000
    assert 'published 400 messages on 2 topics' in ros_harness.log('player')


def test_player_start_offset_and_loop(ros_harness: RosHarness) -> None:
    from sensor_msgs.msg import JointState

    bag = ros_harness.tmp_path / 'loop'
    write_replay_bag(bag)
    hand = ros_harness.collect('/hand/joint_states', JointState)
    ros_harness.start_node(
        'player', 'bag_player', '--ros-args', '-p', f'bag:={bag}', '-p', 'loop:=true',
        '-p', 'start_offset:=1.5', '-p', 'topics:=[/hand/joint_states]',
        '-p', 'wait_for_subscribers:=true', '-p', 'delay_s:=0.2')
    ros_harness.wait_for('three loops', lambda: len(hand.messages) >= 150, 30.0)
    assert ros_harness.stop('player') == 0
    values = [int(m.position[0]) for m in hand.messages]
    assert min(values) == 150
    assert values[:150] == list(range(150, 200)) * 3


def test_player_rejects_bad_parameters(ros_harness: RosHarness, tmp_path: Path) -> None:
    bag = tmp_path / 'small'
    write_replay_bag(bag)
    cases = {
        'missing': [str(tmp_path / 'nope')],
        'rate': [str(bag), '--ros-args', '-p', 'rate:=0.0'],
        'offset': [str(bag), '--ros-args', '-p', 'start_offset:=5.0'],
        'clocks': [str(bag), '--ros-args', '-p', 'publish_clock:=true', '-p',
                   'use_sim_time:=true'],
        'restamp': [str(bag), '--ros-args', '-p', 'publish_clock:=true', '-p', 'restamp:=true'],
    }
    for name, args in cases.items():
        process = ros_harness.start_node(name, 'bag_player', *args)
        assert process.wait(30) == 2, ros_harness.log(name)
        assert 'FATAL' in ros_harness.log(name)
    assert 'does not exist' in ros_harness.log('missing')
    assert 'rate must be > 0' in ros_harness.log('rate')
    assert 'not inside the bag' in ros_harness.log('offset')
    assert 'publish_clock and use_sim_time exclude each other' in ros_harness.log('clocks')
    assert 'restamp and publish_clock exclude each other' in ros_harness.log('restamp')


@pytest.mark.parametrize('executable', ['bag_recorder', 'bag_player'])
def test_help(executable: str) -> None:
    from ros_helpers import command_for

    done = subprocess.run([*command_for(executable), '--help'], capture_output=True,
                          text=True, timeout=60, check=False)
    assert done.returncode == 0
    assert 'parameters:' in done.stdout
    assert '--ros-args' in done.stdout
