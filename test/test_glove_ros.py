"""The glove path over ROS with real processes: glove_publisher -> glove_bridge -> a test node.

Each test gets its own ROS_DOMAIN_ID and keeps discovery on this host
(ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST); the processes it starts are stopped in finalisers.
The end-to-end "the hand follows the glove" test needs hand_sim and joint_controller and lives
with them; here the bridge's output itself is checked.
"""

from __future__ import annotations

import math
import signal
import subprocess
import sys
import time
from typing import TYPE_CHECKING, Any

import numpy as np
import pytest
import yaml
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.qos import QoSProfile, ReliabilityPolicy
from ros_helpers import RosHarness
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from test_glove_helpers import ROOT, cyberglove, cyberglove_mapping, default_limits
from trajectory_msgs.msg import JointTrajectory

from dlr_hand_control.glove.bridge import BridgeConfig, GloveBridgeCore, Reference
from dlr_hand_control.glove.calibration import Calibration, SensorCalibration, load_calibration
from dlr_hand_control.glove_bridge import RUNTIME_DEFAULTS
from dlr_hand_control.ros_common import LATCHED_QOS, stamp_to_ns
from dlr_hand_sim.plant.joints import JOINT_NAMES

if TYPE_CHECKING:
    pass

pytestmark = pytest.mark.ros

PERIOD_S = 0.01
DEEP = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)


@pytest.fixture
def ros(ros_harness: RosHarness) -> RosHarness:
    """The shared harness (leased ROS_DOMAIN_ID, LOCALHOST discovery, processes stopped)."""
    return ros_harness


class Recorder:
    """Keeps every message of a few topics, with its receipt time."""

    def __init__(self, harness: RosHarness) -> None:
        node = harness.node
        self.glove: list[tuple[float, JointState]] = []
        self.refs: list[tuple[float, JointTrajectory]] = []
        self.phases: list[str] = []
        self.diagnostics: list[dict[str, Any]] = []
        node.create_subscription(JointState, '/glove/joint_states',
                                 lambda m: self.glove.append((time.monotonic(), m)), DEEP)
        self.ref_subscription = node.create_subscription(
            JointTrajectory, '/hand/reference', lambda m: self.refs.append((time.monotonic(), m)),
            DEEP)
        node.create_subscription(String, '/glove/phase', lambda m: self.phases.append(m.data),
                                 LATCHED_QOS)
        node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diagnostics, DEEP)

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            if status.name == 'glove_bridge: glove input':
                values = {kv.key: kv.value for kv in status.values}
                values['level'] = status.level[0] if isinstance(status.level, bytes) else int(
                    status.level)
                values['message'] = status.message
                self.diagnostics.append(values)


def _positions(refs: list[tuple[float, JointTrajectory]]) -> np.ndarray:
    return np.array([msg.points[0].positions for _, msg in refs])


def _bridge_args(*extra: str) -> list[str]:
    return ['dlr_hand_control.glove_bridge', '--ros-args', '--params-file',
            'config/glove_bridge.yaml', *extra]


def _publisher_args(*extra: str) -> list[str]:
    return ['dlr_hand_sim.glove_publisher', '--ros-args', '--params-file',
            'config/glove_publisher.yaml', *extra]


def _wait_for_bridge(ros: RosHarness) -> None:
    ros.wait_for('glove_bridge', lambda: (
        ros.node.count_publishers('/hand/reference') >= 1
        and ros.node.count_subscribers('/glove/joint_states') >= 1))


def _offline_core() -> GloveBridgeCore:
    """The core built from config/glove_bridge.yaml as the node builds it."""
    profile = cyberglove()
    params = yaml.safe_load((ROOT / 'config' / 'glove_bridge.yaml').read_text())
    params = params['glove_bridge']['ros__parameters']
    inline = params['calibration']['cyberglove_22']
    calibration = Calibration.from_sensors(profile, {
        name: SensorCalibration(name, **{k: tuple(v) for k, v in entry.items()})
        for name, entry in inline.items()})
    config = BridgeConfig.from_values(**{name: params[name] for name in RUNTIME_DEFAULTS})
    return GloveBridgeCore(profile, calibration, cyberglove_mapping(profile), default_limits(),
                           config)


def _replay_offline(core: GloveBridgeCore, glove: list[tuple[float, JointState]],
                    refs: list[tuple[float, JointTrajectory]]) -> list[Reference | None]:
    """Feed the frames the bridge saw through ``core``; enter hold where the bridge held
    (a reference whose stamp is no glove stamp). Returns one entry per reference."""
    frames = {stamp_to_ns(msg.header.stamp): msg for _, msg in glove}
    out: list[Reference | None] = []
    for _, ref in refs:
        stamp = stamp_to_ns(ref.header.stamp)
        frame = frames.get(stamp)
        if frame is None:
            core.tick(2**62, stamp)  # the bridge was holding here (now: far after any frame)
            out.append(None)
            continue
        result = core.process(frame.name, np.asarray(frame.position), stamp_ns=stamp,
                              now_ns=stamp)
        assert isinstance(result, Reference)
        out.append(result)
    return out


def test_bridge_follows_the_glove_holds_when_it_stops_and_resumes_without_a_jump(ros):
    record = Recorder(ros)
    ros.start_module('bridge', *_bridge_args())
    publisher = ros.start_module('publisher', *_publisher_args(
        '-p', 'motion:=power_grasp', '-p', 'seed:=1', '-p', 'wait_for_subscribers:=2'))
    index_pip = cyberglove().index('index_pip')
    ros.wait_for('the hand to start closing', lambda: bool(record.glove) and (
        record.glove[-1][1].position[index_pip] > 0.2))  # 12 % of the way to the fist
    publisher.send_signal(signal.SIGSTOP)  # the glove stream stops dead, moving fast ...
    stopped_at = time.monotonic()
    ros.spin(0.9)
    publisher.send_signal(signal.SIGCONT)  # ... and comes back 0.9 s further on, near the fist
    ros.spin(1.5)
    ros.stop('publisher')
    ros.spin(0.3)
    ros.stop('bridge')
    ros.spin(0.2)

    refs = record.refs
    glove_stamps = {stamp_to_ns(msg.header.stamp) for _, msg in record.glove}
    holding = np.array([stamp_to_ns(m.header.stamp) not in glove_stamps for _, m in refs])
    assert holding.any(), 'the bridge never held'
    positions = _positions(refs)

    # 1. The node is exactly the core: the same frames through an offline core give the same
    #    references, bit for bit (1e-12 rad allows nothing but identical arithmetic).
    offline = _replay_offline(_offline_core(), record.glove, refs)
    for (_, ref), expected in zip(refs, offline, strict=True):
        if expected is None:
            continue
        point = ref.points[0]
        np.testing.assert_allclose(point.positions, expected.positions_rad, atol=1e-12)
        np.testing.assert_allclose(point.velocities, expected.velocities_rad_s, atol=1e-12)
        np.testing.assert_allclose(point.accelerations, expected.accelerations_rad_s2,
                                   atol=1e-9)
        assert list(ref.joint_names) == list(JOINT_NAMES)
        assert point.time_from_start.nanosec == 10_000_000

    # 2. It follows the mapped glove: the lag of the 10 Hz Butterworth (group delay 22 ms) at
    #    the grasp's peak joint speed (~2.3 rad/s) is ~3 deg; RMS over the run well below that.
    mapping = cyberglove_mapping()
    by_stamp = {stamp_to_ns(m.header.stamp): m for _, m in record.glove}
    first_hold = int(np.argmax(holding))
    resumed = first_hold + int(np.argmax(~holding[first_hold:]))
    settled = [i for i in range(len(refs)) if not holding[i]
               and (i < first_hold or i > resumed + 60)]
    targets = np.array([mapping.apply(np.asarray(by_stamp[stamp_to_ns(refs[i][1].header.stamp)]
                                                 .position)) for i in settled])
    error_deg = np.degrees(np.abs(positions[settled] - default_limits().clamp(targets)))
    assert np.sqrt(np.mean(error_deg**2)) < 1.5
    assert error_deg.max() < 4.0

    # 3. Hold: within the 0.2 s timeout plus one 20 ms watchdog tick (+ scheduling slack) after
    #    the last frame, the last reference is held at rest.
    last_frame_at = max(t for t, _ in record.glove if t < stopped_at + 0.1)
    hold_at = refs[first_hold][0]
    assert 0.2 <= hold_at - last_frame_at < 0.2 + 0.02 + 0.15
    hold_point = refs[first_hold][1].points[0]
    np.testing.assert_array_equal(hold_point.positions, positions[first_hold - 1])
    assert not any(hold_point.velocities) and not any(hold_point.accelerations)
    assert any(d['state'] == 'holding' and d['level'] == 1 for d in record.diagnostics)

    # 4. Resume without a jump: every reference-to-reference step, across hold and ramp, is
    #    within max speed x period (the limiter's bound, 1e-12 for rounding) ...
    steps = np.abs(np.diff(positions, axis=0))
    assert steps.max() <= 3.0 * PERIOD_S + 1e-12
    # ... although the glove came back far away (the limiter had to work) ...
    jump = np.abs(mapping.apply(np.asarray(by_stamp[stamp_to_ns(refs[resumed][1].header.stamp)]
                                           .position)) - positions[first_hold]).max()
    assert jump > 5 * 3.0 * PERIOD_S
    final = record.diagnostics[-1]
    assert int(final['resumes']) >= 1 and int(final['rate_limited_frames']) > 5
    # ... and it catches up: 0.6 s after the resume it follows again.
    assert error_deg[-50:].max() < 4.0
    assert float(final['latency_callback_p50_us']) > 0.0
    print(f'\nreference vs mapped glove: RMS {np.sqrt(np.mean(error_deg**2)):.2f} deg, max '
          f'{error_deg.max():.2f} deg; hold after {hold_at - last_frame_at:.3f} s')
    print(f"latency p50/p99 [us]: callback {final['latency_callback_p50_us']}/"
          f"{final['latency_callback_p99_us']}, DDS receipt {final['latency_receipt_p50_us']}/"
          f"{final['latency_receipt_p99_us']}, stamp {final['latency_stamp_p50_us']}/"
          f"{final['latency_stamp_p99_us']}")


def _wait_for_references(ros: RosHarness, record: Recorder, publishers: int = 1) -> None:
    """Until this node's /hand/reference reader has matched ``publishers`` bridges: what a
    bridge publishes before the match never arrives here."""
    ros.wait_for(f'{publishers} /hand/reference publisher(s) matched',
                 lambda: record.ref_subscription.get_publisher_count() == publishers)


def test_bad_frames_are_never_forwarded_and_are_counted(ros):
    record = Recorder(ros)
    # A long glove timeout: a loaded machine stalling this test for 0.2 s would put the bridge
    # on hold, after which a stale stamp is accepted again (by design) and the count is off.
    ros.start_module('bridge', *_bridge_args('-p', 'glove_timeout_s:=5.0'))
    _wait_for_bridge(ros)
    glove = ros.node.create_publisher(JointState, '/glove/joint_states', DEEP)
    ros.wait_for('the bridge to subscribe', lambda: glove.get_subscription_count() >= 1)
    profile = cyberglove()
    names = list(profile.sensor_names)
    flat, fist = profile.pose('flat'), profile.pose('fist')  # every bad frame carries a fist

    sent_good: set[int] = set()

    def send(frame_names: list[str], values: np.ndarray, stamp_ns: int, **arrays: Any) -> None:
        if frame_names == names and values is flat:
            sent_good.add(stamp_ns)
        msg = JointState(name=frame_names, position=[float(v) for v in values], **arrays)
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
        glove.publish(msg)

    def with_value(index: int, value: float) -> np.ndarray:
        out = fist.copy()
        out[index] = value
        return out

    bad = {
        'length_mismatch': lambda s: send(names, fist[:-1], s),
        'duplicate_name': lambda s: send([*names[:-1], names[0]], fist, s),
        'unknown_sensor': lambda s: send([*names[:-1], 'elbow'], fist, s),
        'missing_sensor': lambda s: send(names[:-1], fist[:-1], s),
        'non_finite': lambda s: send(names, with_value(5, math.nan), s),
        'out_of_range': lambda s: send(names, with_value(5, 3.0), s),
        'stale_stamp': lambda s: send(names, fist, s - 50_000_000),
        'future_stamp': lambda s: send(names, fist, s + 5_000_000_000),
    }
    repeats = 4
    start_ns = time.time_ns()
    good = 0
    # warm up until the bridge answers: discovery can match our writer before its reader
    while not record.refs:
        send(names, flat, start_ns + good * 10_000_000)
        good += 1
        ros.spin(0.02)
        assert good < 500, ros.log('bridge')
    for cycle in range(repeats):
        for bad_kind, send_bad in bad.items():
            stamp = start_ns + good * 10_000_000
            send(names, flat, stamp)
            good += 1
            ros.spin(0.005)
            send_bad(stamp + 1)
            if bad_kind == 'length_mismatch' and cycle == 0:
                send(names, fist, stamp + 2, velocity=[0.0])  # velocity array too short
            ros.spin(0.005)
    send(names, flat, start_ns + good * 10_000_000)
    good += 1
    expected_total = repeats * len(bad) + 1
    ros.wait_for('the rejection counts', lambda: bool(record.diagnostics) and int(
        record.diagnostics[-1]['rejected_total']) >= expected_total, seconds=5.0)
    ros.spin(0.1)
    final = record.diagnostics[-1]
    for kind in bad:
        assert int(final[f'rejected_{kind}']) == repeats + (kind == 'length_mismatch'), kind
    assert int(final['rejected_total']) == expected_total
    lost_in_warm_up = (stamp_to_ns(record.refs[0][1].header.stamp) - start_ns) // 10_000_000
    accepted = good - lost_in_warm_up
    assert int(final['frames_accepted']) == accepted
    assert any(int(d['level']) == 1 for d in record.diagnostics)  # WARN: frames rejected
    # Only the flat hand ever reached /hand/reference: one reference per good frame (plus the
    # hold references once the test stops sending), all at the flat hand's zero.
    stream = [(t, m) for t, m in record.refs if stamp_to_ns(m.header.stamp) in sent_good]
    assert len(stream) == accepted
    np.testing.assert_allclose(_positions(record.refs), 0.0, atol=1e-12)
    assert 'rejected glove frame' in ros.log('bridge')


def test_csv_replay_reproduces_the_live_references(ros):
    record = Recorder(ros)
    csv_path = ros.tmp_path / 'live.csv'
    frames = 200
    # a long timeout: this test is about identical input giving identical output; a stall of
    # the loaded machine must not turn into a hold in one run and not in the other.
    # The publisher starts once bridge, recorder and this node listen.
    ros.start_module('bridge', *_bridge_args('-p', 'glove_timeout_s:=5.0'))
    _wait_for_references(ros, record)
    ros.start_module('recorder', 'dlr_hand_control.cli_glove', 'glove-record-csv', '--out',
              str(csv_path), '--frames', str(frames))
    ros.start_module('publisher', *_publisher_args('-p', 'motion:=tapping', '-p', 'seed:=4',
                                            '-p', 'wait_for_subscribers:=3'))
    ros.wait_for('the recording', lambda: ros.processes['recorder'].poll() is not None,
                 seconds=30.0)
    assert ros.processes['recorder'].returncode == 0, ros.log('recorder')
    ros.spin(0.3)
    ros.stop('publisher')
    ros.stop('bridge')
    _wait_for_references(ros, record, publishers=0)
    live = record.refs[:frames]
    assert f'wrote {frames} frames' in ros.log('recorder')

    replay_from_ns = time.time_ns()  # the first bridge's last messages may still trickle in
    ros.start_module('bridge2', *_bridge_args('-p', 'glove_timeout_s:=5.0'))
    _wait_for_references(ros, record)
    replay = ros.start_module('replay', *_publisher_args(
        '-p', f'csv_file:={csv_path}', '-p', 'loop:=false', '-p', 'exit_when_done:=true',
        '-p', 'wait_for_subscribers:=2'))
    ros.wait_for('the replay to finish', lambda: replay.poll() is not None, seconds=30.0)
    assert replay.returncode == 0, ros.log('replay')

    def replayed_refs() -> list[tuple[float, JointTrajectory]]:
        return [(t, m) for t, m in record.refs if stamp_to_ns(m.header.stamp) > replay_from_ns]

    ros.wait_for('the last reference', lambda: len(replayed_refs()) >= frames, seconds=5.0)
    replayed = replayed_refs()[:frames]

    def offsets(refs: list[tuple[float, JointTrajectory]]) -> np.ndarray:
        stamps = np.array([stamp_to_ns(m.header.stamp) for _, m in refs])
        return stamps - stamps[0]

    # Same frame times to the nanosecond, same references to the last bit.
    np.testing.assert_array_equal(offsets(live), offsets(replayed))
    for (_, a), (_, b) in zip(live, replayed, strict=True):
        np.testing.assert_array_equal(a.points[0].positions, b.points[0].positions)
        np.testing.assert_array_equal(a.points[0].velocities, b.points[0].velocities)
        np.testing.assert_array_equal(a.points[0].accelerations, b.points[0].accelerations)
    assert 'phase: tapping' in ros.log('replay')  # the phase column is replayed too
    assert np.ptp(_positions(live), axis=0).max() > 0.3  # the motion did move the hand


def test_calibrate_glove_end_to_end_and_the_bridge_loads_it(ros):
    gain, offset = 1.1, 0.05  # the simulated glove reports raw = 1.1 angle + 0.05
    distortion = ['-p', f'distortion_gain:=[{gain}]', '-p', f'distortion_offset_rad:=[{offset}]']
    # time_scale 0.5: the simulated user gets into each pose in 0.6 s (no hand in the loop)
    ros.start_module('publisher', *_publisher_args('-p', 'motion:=calibration',
                                                   '-p', 'time_scale:=0.5', *distortion))
    out = ros.tmp_path / 'calibration.yaml'
    result = subprocess.run(
        [sys.executable, '-m', 'dlr_hand_control.cli_glove', 'calibrate-glove', '--yes',
         '--seconds-per-pose', '0.4', '--settle-s', '0.8', '--out', str(out)],
        env=ros.env, cwd=ROOT, capture_output=True, text=True, timeout=60, check=False)
    assert result.returncode == 0, result.stdout + result.stderr
    assert '[4/4] thumb_opposition' in result.stdout
    profile = cyberglove()
    fitted = load_calibration(out, profile)
    for sensor in profile.sensors:
        entry = fitted[sensor.name]
        if sensor.finger == 'wrist':  # not moved by the poses: offset only
            assert entry.gain == 1.0 and entry.offset == pytest.approx(-offset, abs=3e-3)
            continue
        # noise 0.002 rad, 40 frames per pose: standard errors ~3e-4, tolerance 10x that
        assert entry.gain == pytest.approx(1 / gain, abs=3e-3), sensor.name
        assert entry.offset == pytest.approx(-offset / gain, abs=3e-3), sensor.name
    ros.stop('publisher')

    # The bridge loads the file and undoes the distortion: a distorted open hand maps to the
    # hand's zero again (noise 0.002 rad through gain <= 1 and the 10 Hz filter: < 0.5 deg).
    record = Recorder(ros)
    ros.start_module('bridge', *_bridge_args('-p', f'calibration_file:={out}'))
    ros.start_module('publisher2', *_publisher_args('-p', 'motion:=open', *distortion))
    ros.wait_for('references', lambda: len(record.refs) > 50)
    assert f'calibration: {out}' in ros.log('bridge')
    np.testing.assert_allclose(_positions(record.refs[-20:]), 0.0, atol=math.radians(0.5))


def _run_nodes(ros: RosHarness, *commands: list[str]) -> list[tuple[int, str, str]]:
    """Run node commands side by side (start-up dominates); (exit code, stdout, stderr)."""
    processes = [subprocess.Popen([sys.executable, '-m', *args], env=ros.env, cwd=ROOT,
                                  stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
                 for args in commands]
    results = []
    for process in processes:
        try:
            out, err = process.communicate(timeout=60)
        except subprocess.TimeoutExpired:
            process.kill()
            out, err = process.communicate()
        results.append((process.returncode, out, err))
    return results


def test_nodes_explain_themselves_and_stop_on_bad_configuration(ros, tmp_path):
    # As processes: --help, and a bad parameter / a malformed glove file end the node at start
    # with exit code 2 and one [FATAL] line naming the parameter / the file, line and column.
    bad_csv = tmp_path / 'bad.csv'
    names = ','.join(cyberglove().sensor_names)
    bad_csv.write_text(f'time_s,{names}\n0.0' + ',0.0' * 22 + '\n0.01' + ',0.0' * 5 + ',x'
                       + ',0.0' * 16 + '\n')
    cases = [
        (_bridge_args('-p', 'filter_cutoff_hz:=80.0'),
         'parameter filter_cutoff_hz: must be in (0, 50] Hz'),
        (_publisher_args('-p', f'csv_file:={bad_csv}'),
         f"{bad_csv}:3, column 7 ('index_pip'): 'x' is not a number"),
    ]
    helps = [['dlr_hand_control.glove_bridge', '--help'],
             ['dlr_hand_sim.glove_publisher', '--help']]
    results = _run_nodes(ros, *helps, *(args for args, _ in cases))
    for code, out, _ in results[:2]:
        assert code == 0 and '/glove/joint_states' in out
    for (args, expected), (code, _, err) in zip(cases, results[2:], strict=True):
        assert code == 2, (args, err)
        fatal = [line for line in err.splitlines() if line.startswith('[FATAL]')]
        assert len(fatal) == 1 and expected in fatal[0], (args, err)


def test_node_configuration_errors_name_the_parameter_or_file(ros, tmp_path):
    from dlr_hand_control.glove.errors import GloveError
    from dlr_hand_control.glove_bridge import GloveBridgeNode
    from dlr_hand_sim.glove_publisher import GlovePublisherNode

    bad_profile = tmp_path / 'profile.yaml'
    bad_profile.write_text('glove_profile:\n  name: x\n  sensors: 3\n')
    cases = [
        (GloveBridgeNode, ['-p', 'cutof_hz:=5.0'], 'parameter cutof_hz: not a parameter of'),
        (GloveBridgeNode, ['-p', 'mapping.cyberglove_22.index_pip.sensors:=[index_toe, x]'],
         "parameter mapping.cyberglove_22.index_pip.sensors: 'index_toe' is not a sensor"),
        (GloveBridgeNode, ['-p', 'effort_source:=sensor'],
         "effort_source: sensor needs a torque sensor named 'grasp_torque'"),
        (GloveBridgeNode, ['-p', 'joint_limits.pip_deg:=[5.0, 5.0]'],
         'joint_limits.pip_deg: [5.0, 5.0] with margin 1.0 deg leaves no range'),
        (GloveBridgeNode, ['-p', f'profile_file:={bad_profile}'],
         f'{bad_profile}:3: glove_profile.sensors: must be a non-empty list'),
        (GloveBridgeNode, ['-p', f'calibration_file:={tmp_path / "none.yaml"}'],
         f'{tmp_path / "none.yaml"}: cannot read'),
        (GlovePublisherNode, ['-p', 'motion:=juggle'], "motion: 'juggle' is not one of"),
        (GlovePublisherNode, ['-p', 'rate_hz:=0.0'], 'parameter rate_hz: must be in [1, 1000]'),
        (GlovePublisherNode, ['-p', 'distortion_gain:=[1.0, 2.0]'],
         'parameter distortion_gain: must be 1 or 22 finite numbers'),
    ]
    for node_class, args, expected in cases:
        params = 'glove_bridge' if node_class is GloveBridgeNode else 'glove_publisher'
        cli_args = ['--ros-args', '--params-file', str(ROOT / 'config' / f'{params}.yaml'), *args]
        with pytest.raises(GloveError) as info:
            node_class(context=ros.context, cli_args=cli_args)
        assert expected in str(info.value), (args, str(info.value))
    # and a good configuration builds, with its runtime parameters validated on change
    bridge = GloveBridgeNode(context=ros.context, cli_args=[
        '--ros-args', '--params-file', str(ROOT / 'config' / 'glove_bridge.yaml')])
    from rclpy.parameter import Parameter

    rejected = bridge.set_parameters([Parameter('filter_cutoff_hz', value=70.0)])[0]
    assert not rejected.successful and 'filter_cutoff_hz' in rejected.reason
    accepted = bridge.set_parameters([Parameter('max_joint_speed_rad_s', value=2)])[0]
    assert accepted.successful and bridge.core.config.max_joint_speed_rad_s == 2.0
    read_only = bridge.set_parameters([Parameter('profile_file', value='x.yaml')])[0]
    assert not read_only.successful
    bridge.destroy_node()
