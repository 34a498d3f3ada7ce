"""hand_sim as a real process, talked to over ROS from the test (realtime and lockstep).

The realtime tests share one hand_sim process (module fixture) and leave it as they found it
(no commands, reset); the lockstep tests start their own. A small PD controller in the test
process plays the joint_controller: current from the motor angle error, stamped with the state
it answers.
"""

from __future__ import annotations

import math
import signal
import time
from typing import TYPE_CHECKING, Any

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from ros_helpers import RosHarness, diagnostic_values
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from dlr_hand_control.ros_common import CONTROL_SUB_QOS, STATE_QOS, stamp_to_ns
from dlr_hand_sim.plant import DIP_NAMES, JOINT_NAMES

if TYPE_CHECKING:
    from collections.abc import Iterator, Sequence

pytestmark = pytest.mark.ros

INDEX_PIP = JOINT_NAMES.index('index_pip')
#: For collectors that only need the newest sample: no backlog when the test process stalls.
LATEST = CONTROL_SUB_QOS
TARGET_RAD = math.radians(20.0)
TIMEOUT_S = 0.02


class PdController:
    """Current PD on the motor angle for some joints: i = kp (θ_ref - θ_m) - kd θ̇_m [A].

    Answers every new ``/hand/motor_states`` stamp once, stamping the command with it.
    """

    def __init__(self, harness: RosHarness, joints: Sequence[str], targets_rad: Sequence[float],
                 *, kp_a_per_rad: float = 60.0, kd_a_s_per_rad: float = 0.0,
                 publisher: Any = None) -> None:
        self.joints = list(joints)
        self.index = np.array([JOINT_NAMES.index(name) for name in joints])
        self.targets = np.asarray(targets_rad, dtype=float)
        self.kp, self.kd = kp_a_per_rad, kd_a_s_per_rad
        self.enabled = True
        self.answered = -1
        self.sent = 0
        self.last_send_ns = 0
        self.publisher = publisher or harness.node.create_publisher(
            JointState, '/hand/motor_current_command', STATE_QOS)
        # Depth 1, as a real controller: act on the newest state, never work off a backlog.
        self.subscription = harness.node.create_subscription(
            JointState, '/hand/motor_states', self._on_state, CONTROL_SUB_QOS)
        self.command = JointState()
        self.command.name = self.joints

    def _on_state(self, msg: JointState) -> None:
        stamp = stamp_to_ns(msg.header.stamp)
        if not self.enabled or stamp == self.answered:
            return
        self.answered = stamp
        position = np.asarray(msg.position)[self.index]
        velocity = np.asarray(msg.velocity)[self.index]
        current = self.kp * (self.targets - position) - self.kd * velocity
        self.command.header.stamp = msg.header.stamp
        self.command.effort = np.clip(current, -5.0, 5.0).tolist()
        self.publisher.publish(self.command)
        self.sent += 1
        self.last_send_ns = time.time_ns()

    def close(self, harness: RosHarness) -> None:
        self.enabled = False
        harness.node.destroy_subscription(self.subscription)


def fresh_state(harness: RosHarness, states: Any, since_ns: int) -> Any:
    """The newest state stamped after ``since_ns`` (system time: realtime stamps)."""
    harness.wait_for('a fresh state', lambda: bool(states.messages) and stamp_to_ns(
        states.messages[-1].header.stamp) > since_ns, 5.0)
    return states.messages[-1]


def latest_status(diagnostics: Any, name: str) -> dict[str, Any] | None:
    for msg in reversed(diagnostics.messages):
        values = diagnostic_values(msg, name)
        if values is not None:
            return values
    return None


def wait_for_status(harness: RosHarness, diagnostics: Any, name: str, what: str,
                    predicate: Any, seconds: float = 5.0) -> dict[str, Any]:
    found: dict[str, Any] = {}

    def check() -> bool:
        values = latest_status(diagnostics, name)
        if values is not None and predicate(values):
            found.update(values)
            return True
        return False

    harness.wait_for(what, check, seconds)
    return found


@pytest.fixture(scope='module')
def realtime_sim(module_ros_harness: RosHarness) -> Iterator[RosHarness]:
    harness = module_ros_harness
    harness.start_node('hand_sim', 'hand_sim', '--realtime-priority', '10', '--ros-args',
                       '--params-file', 'config/hand_sim.yaml',
                       '-p', f'command_timeout:={TIMEOUT_S}')
    states = harness.collect('/hand/motor_states', JointState)
    harness.wait_for('the first /hand/motor_states', lambda: len(states.messages) > 5, 20.0)
    harness.forget(states)
    yield harness
    assert harness.processes['hand_sim'].poll() is None, harness.log('hand_sim')
    assert harness.stop('hand_sim') == 0, harness.log('hand_sim')
    log = harness.log('hand_sim')
    assert 'Traceback' not in log, log


def test_state_topics_contents_and_rate(realtime_sim: RosHarness):
    harness = realtime_sim
    joints = harness.collect('/hand/joint_states', JointState)
    motors = harness.collect('/hand/motor_states', JointState)
    diagnostics = harness.collect('/diagnostics', DiagnosticArray)
    harness.spin(3.0)
    harness.forget(joints, motors, diagnostics)
    assert len(joints.messages) > 300 and len(motors.messages) > 300
    first = joints.messages[-1]
    assert list(first.name) == [*JOINT_NAMES, *DIP_NAMES]
    assert first.header.frame_id == ''
    assert len(first.position) == len(first.velocity) == len(first.effort) == 16
    assert list(first.velocity[12:]) == [0.0] * 4 and list(first.effort[12:]) == [0.0] * 4
    np.testing.assert_allclose(first.position, 0.0, atol=1e-9)  # at rest, no command
    motor = motors.messages[-1]
    assert list(motor.name) == list(JOINT_NAMES)
    assert len(motor.position) == len(motor.velocity) == len(motor.effort) == 12
    stamps = np.array([stamp_to_ns(msg.header.stamp) for msg in joints.messages])
    assert np.all(np.diff(stamps) > 0)
    # Stamps are the node clock (system time) in realtime.
    assert abs(stamps[-1] / 1e9 - time.time()) < 5.0
    interval_ms = np.median(np.diff(stamps)) / 1e6
    sim = latest_status(diagnostics, 'hand_sim: simulation')
    assert sim is not None and sim['sim_mode'] == 'realtime'
    print(f'joint_states received at {joints.rate_hz():.0f} Hz, median stamp interval '
          f'{interval_ms:.3f} ms; hand_sim reports {sim["step_rate_hz"]} Hz, late fraction '
          f'{sim["late_fraction"]}, missed periods {sim["missed_periods"]}, step cost '
          f'{sim["step_cost_mean_us"]} µs')
    assert 0.9 < interval_ms < 1.6, interval_ms  # 1 kHz timer (1.6: a loaded 2-core machine)
    assert float(sim['step_rate_hz']) > 400.0
    assert joints.rate_hz() > 300.0
    log = harness.log('hand_sim')
    assert 'hand_sim: SCHED_FIFO priority 10' in log or 'cannot use SCHED_FIFO' in log


def test_pd_controller_moves_index_pip_to_20_degrees_realtime(realtime_sim: RosHarness):
    harness = realtime_sim
    joints = harness.collect('/hand/joint_states', JointState, LATEST)
    # A moderate gain: the test process may stall on a loaded machine while hand_sim holds
    # its last command, and a saturated command held for 0.1 s overshoots by several degrees.
    controller = PdController(harness, ['index_pip'], [TARGET_RAD], kp_a_per_rad=20.0)
    try:
        harness.wait_for('index_pip near 20°', lambda: joints.messages and abs(
            joints.messages[-1].position[INDEX_PIP] - TARGET_RAD) < math.radians(1.5), 15.0)
        joints.clear()
        harness.spin(0.5)
        angles = np.array([msg.position[INDEX_PIP] for msg in joints.messages])
        assert abs(np.median(angles) - TARGET_RAD) < math.radians(1.5), np.degrees(angles)
        assert controller.sent > 200
    finally:
        controller.close(harness)
        harness.forget(joints)
        harness.spin(0.1)
        harness.call(Trigger, '/hand_sim/reset', Trigger.Request())


def test_watchdog_zeroes_a_silent_joint_then_recovers(realtime_sim: RosHarness):
    harness = realtime_sim
    motors = harness.collect('/hand/motor_states', JointState)
    diagnostics = harness.collect('/diagnostics', DiagnosticArray)
    publisher = harness.node.create_publisher(JointState, '/hand/motor_current_command',
                                              STATE_QOS)
    command = JointState(name=['index_pip'], effort=[0.8])
    try:
        end = time.monotonic() + 0.5
        last_send_ns = 0
        while time.monotonic() < end:
            publisher.publish(command)
            last_send_ns = time.time_ns()
            harness.spin(0.001)
        assert abs(motors.messages[-1].effort[INDEX_PIP] - 0.8) < 0.05
        harness.wait_for('the current to drop', lambda: motors.messages[-1].effort[
            INDEX_PIP] < 0.05, 2.0)
        stamps = np.array([stamp_to_ns(msg.header.stamp) for msg in motors.messages])
        current = np.array([msg.effort[INDEX_PIP] for msg in motors.messages])
        after = stamps > last_send_ns
        zero_stamp = stamps[after & (current < 0.05)][0]
        window = stamps[(stamps > last_send_ns - 5_000_000) & (stamps <= zero_stamp)]
        largest_gap_ns = np.diff(window).max() if window.size > 1 else 0
        delay_s = (zero_stamp - last_send_ns) / 1e9
        print(f'current zeroed {delay_s * 1e3:.1f} ms after the last command '
              f'(timeout {TIMEOUT_S * 1e3:g} ms, largest step gap {largest_gap_ns / 1e6:.1f} ms)')
        # Held until the timeout, zeroed within timeout + one period (+ any late step, + 5 ms
        # for the delivery of the last command on a loaded machine).
        held = after & (stamps < last_send_ns + (TIMEOUT_S - 0.004) * 1e9)
        assert np.all(current[held] > 0.7)
        assert delay_s <= TIMEOUT_S + 0.001 + largest_gap_ns / 1e9 + 0.005, delay_s
        status = wait_for_status(harness, diagnostics, 'hand_sim: watchdog', 'a watchdog WARN',
                                 lambda v: v['level'] == 1 and 'index_pip' in v['timed_out'])
        assert status['index_pip.command'] == 'timed_out'
        # Commands come back: the joint is active again.
        def sending(condition: Any) -> Any:
            def publish_and_check() -> bool:
                publisher.publish(command)
                return bool(condition())
            return publish_and_check

        harness.wait_for('the current to return', sending(
            lambda: abs(motors.messages[-1].effort[INDEX_PIP] - 0.8) < 0.05), 2.0)
        harness.wait_for('the watchdog OK again', sending(lambda: (
            (values := latest_status(diagnostics, 'hand_sim: watchdog')) is not None
            and values['level'] == 0 and values['index_pip.command'] == 'active')), 5.0)
        assert 'watchdog: commands are back for index_pip' in harness.log('hand_sim')
    finally:
        harness.node.destroy_publisher(publisher)
        harness.forget(motors, diagnostics)
        harness.spin(0.1)
        harness.call(Trigger, '/hand_sim/reset', Trigger.Request())


def test_commands_from_two_publishers_merge_by_name(realtime_sim: RosHarness):
    harness = realtime_sim
    motors = harness.collect('/hand/motor_states', JointState, LATEST)
    first = harness.node.create_publisher(JointState, '/hand/motor_current_command', STATE_QOS)
    second = harness.node.create_publisher(JointState, '/hand/motor_current_command', STATE_QOS)
    try:
        end = time.monotonic() + 0.4
        while time.monotonic() < end:
            first.publish(JointState(name=['index_pip', 'index_mcp'], effort=[0.6, -0.3]))
            second.publish(JointState(name=['thumb_abd'], effort=[0.4]))
            harness.spin(0.002)
        effort = np.array(motors.messages[-1].effort)
        expected = np.zeros(12)
        expected[[INDEX_PIP, JOINT_NAMES.index('index_mcp'), JOINT_NAMES.index('thumb_abd')]] = (
            0.6, -0.3, 0.4)
        np.testing.assert_allclose(effort, expected, atol=0.03)
    finally:
        harness.node.destroy_publisher(first)
        harness.node.destroy_publisher(second)
        harness.forget(motors)
        harness.spin(0.1)
        harness.call(Trigger, '/hand_sim/reset', Trigger.Request())


def test_bad_commands_are_rejected_counted_and_never_applied(realtime_sim: RosHarness):
    harness = realtime_sim
    motors = harness.collect('/hand/motor_states', JointState, LATEST)
    diagnostics = harness.collect('/diagnostics', DiagnosticArray)
    publisher = harness.node.create_publisher(JointState, '/hand/motor_current_command',
                                              STATE_QOS)
    before = latest_status(diagnostics, 'hand_sim: commands')
    harness.wait_for('diagnostics', lambda: latest_status(
        diagnostics, 'hand_sim: commands') is not None, 5.0)
    before = latest_status(diagnostics, 'hand_sim: commands')
    assert before is not None
    bad = {
        'unknown_joint': JointState(name=['index_pip', 'pinky_pip'], effort=[1.0, 1.0]),
        'non_finite': JointState(name=['index_pip'], effort=[math.nan]),
        'length_mismatch': JointState(name=['index_pip'], effort=[1.0, 2.0]),
        'duplicate_name': JointState(name=['index_pip', 'index_pip'], effort=[1.0, 1.0]),
        'empty': JointState(),
    }
    bad['non_finite_inf'] = JointState(name=['index_pip'], effort=[math.inf])
    try:
        for _ in range(3):
            for msg in bad.values():
                publisher.publish(msg)
            harness.spin(0.01)

        def counted(values: dict[str, Any]) -> bool:
            return all(int(values[f'rejected_{reason}']) >= int(
                before[f'rejected_{reason}']) + 3 for reason in (
                'unknown_joint', 'length_mismatch', 'duplicate_name', 'empty')) and int(
                values['rejected_non_finite']) >= int(before['rejected_non_finite']) + 6

        status = wait_for_status(harness, diagnostics, 'hand_sim: commands',
                                 'the rejections in /diagnostics', counted)
        assert status['level'] == 1  # WARN while rejections happen
        assert harness.processes['hand_sim'].poll() is None
        harness.spin(0.1)
        assert np.all(np.abs(np.array(motors.messages[-1].effort)) < 1e-3)  # nothing applied
        assert 'rejected /hand/motor_current_command' in harness.log('hand_sim')
    finally:
        harness.node.destroy_publisher(publisher)
        harness.forget(motors, diagnostics)


def test_environment_changes_at_runtime_are_validated(realtime_sim: RosHarness):
    harness = realtime_sim
    joints = harness.collect('/hand/joint_states', JointState, LATEST)
    diagnostics = harness.collect('/diagnostics', DiagnosticArray)
    obstacle = 'plant.joints.index_pip.environment.upper_obstacle_rad'
    publisher = harness.node.create_publisher(JointState, '/hand/motor_current_command',
                                              STATE_QOS)
    try:
        [result] = harness.set_parameters('hand_sim', {obstacle: 0.1})
        assert result.successful, result.reason
        assert harness.get_parameters('hand_sim', [obstacle]) == [0.1]
        [result] = harness.set_parameters(
            'hand_sim', {'plant.joints.index_pip.environment.lower_obstacle_rad': 0.2})
        assert not result.successful
        assert 'lower_obstacle_rad must be below' in result.reason
        [result] = harness.set_parameters(
            'hand_sim', {'plant.environment.stiffness_nm_per_rad': -1.0})
        assert not result.successful and 'out of range' in result.reason
        [result] = harness.set_parameters('hand_sim', {'plant.motor.current_limit_a': 1.0})
        assert not result.successful and 'read-only' in result.reason
        assert harness.get_parameters(
            'hand_sim', ['plant.joints.index_pip.environment.lower_obstacle_rad',
                         'plant.motor.current_limit_a'])[1] == 5.0
        # The accepted obstacle stops the finger: 2 A press, contact in the diagnostics.
        end = time.monotonic() + 1.5
        while time.monotonic() < end:
            publisher.publish(JointState(name=['index_pip'], effort=[2.0]))
            harness.spin(0.002)
        angle = joints.messages[-1].position[INDEX_PIP]
        torque = joints.messages[-1].effort[INDEX_PIP]
        # Pressing (the soft tendon winds up slowly against B_m), held at the obstacle: the
        # penetration is what K_e = 150 N·m/rad gives for the measured torque.
        assert torque > 0.1, torque
        assert 0.1 < angle < 0.1 + torque / 150.0 + 0.003, (angle, torque)
        status = wait_for_status(harness, diagnostics, 'hand_sim: contact', 'contact',
                                 lambda v: v['index_pip.contact'] == 'True')
        assert 'index_pip' in status['message']
    finally:
        harness.node.destroy_publisher(publisher)
        harness.forget(joints, diagnostics)
        harness.spin(0.1)
        harness.set_parameters('hand_sim', {obstacle: math.nan})
        harness.call(Trigger, '/hand_sim/reset', Trigger.Request())


def test_reset_returns_to_the_initial_state(realtime_sim: RosHarness):
    harness = realtime_sim
    joints = harness.collect('/hand/joint_states', JointState, LATEST)
    publisher = harness.node.create_publisher(JointState, '/hand/motor_current_command',
                                              STATE_QOS)
    try:
        end = time.monotonic() + 0.4
        while time.monotonic() < end:
            publisher.publish(JointState(name=['index_pip', 'ring_mcp'], effort=[1.5, 1.5]))
            harness.spin(0.002)
        assert joints.messages[-1].position[INDEX_PIP] > math.radians(3.0)
        harness.node.destroy_publisher(publisher)
        publisher = None
        response = harness.call(Trigger, '/hand_sim/reset', Trigger.Request())
        assert response.success and 'initial state' in response.message
        state = fresh_state(harness, joints, time.time_ns())
        np.testing.assert_allclose(state.position, 0.0, atol=1e-6)
        np.testing.assert_allclose(state.velocity, 0.0, atol=1e-6)
        # The reset pose is a runtime parameter.
        pose = [0.0] * 12
        pose[INDEX_PIP] = 0.3
        [result] = harness.set_parameters('hand_sim', {'initial_positions': pose})
        assert result.successful, result.reason
        [result] = harness.set_parameters('hand_sim', {'initial_positions': [0.0]})
        assert not result.successful and 'one angle per joint' in result.reason
        harness.call(Trigger, '/hand_sim/reset', Trigger.Request())
        state = fresh_state(harness, joints, time.time_ns())
        assert state.position[INDEX_PIP] == pytest.approx(0.3, abs=1e-6)
        assert state.position[12 + 1] == pytest.approx(0.3, abs=1e-6)  # index_dip
    finally:
        if publisher is not None:
            harness.node.destroy_publisher(publisher)
        harness.forget(joints)
        harness.set_parameters('hand_sim', {'initial_positions': [0.0] * 12})
        harness.call(Trigger, '/hand_sim/reset', Trigger.Request())


def test_per_joint_overrides_from_the_command_line(ros_harness: RosHarness):
    harness = ros_harness
    pose = ['0.0'] * 12
    pose[INDEX_PIP] = '1.0'
    harness.start_node('hand_sim', 'hand_sim', '--ros-args', '--params-file',
                       'config/hand_sim.yaml',
                       '-p', 'plant.joints.index_pip.limits.upper_rad:=0.5',
                       '-p', f'initial_positions:=[{",".join(pose)}]')
    joints = harness.collect('/hand/joint_states', JointState)
    harness.wait_for('a state', lambda: bool(joints.messages), 20.0)
    assert joints.messages[-1].position[INDEX_PIP] == pytest.approx(0.5)  # clipped to the limit
    from rcl_interfaces.srv import DescribeParameters

    request = DescribeParameters.Request(names=['plant.joints.index_pip.limits.upper_rad',
                                                'plant.motor.current_limit_a',
                                                'plant.environment.upper_obstacle_rad'])
    described = harness.call(DescribeParameters, '/hand_sim/describe_parameters', request)
    limit, current, obstacle = described.descriptors
    assert limit.read_only and current.read_only and not obstacle.read_only
    assert '[A] range [0.001, 100]' in current.description
    # SIGTERM is a clean stop too.
    process = harness.processes['hand_sim']
    process.send_signal(signal.SIGTERM)
    assert process.wait(timeout=10) == 0, harness.log('hand_sim')
    assert 'Traceback' not in harness.log('hand_sim')


# ------------------------------------------------------------------------------------ lockstep
def run_lockstep(harness: RosHarness, name: str, steps: int, *extra: str
                 ) -> tuple[dict[int, list[float]], float, list[int]]:
    """Start a lockstep hand_sim, drive all joints with the PD for ``steps`` steps.

    Returns the joint positions by stamp, the achieved steps per second and the /clock stamps.
    """
    harness.start_node(name, 'hand_sim', '--ros-args', '--params-file', 'config/hand_sim.yaml',
                       '-p', 'sim_mode:=lockstep', *extra)
    joints = harness.collect('/hand/joint_states', JointState)
    clock = harness.collect('/clock', Clock)
    targets = np.zeros(12)
    targets[INDEX_PIP] = TARGET_RAD
    controller = PdController(harness, JOINT_NAMES, targets)
    try:
        harness.wait_for('lockstep to start', lambda: len(joints.messages) > 10, 20.0)
        start = time.monotonic()
        first = len(joints.messages)
        harness.wait_for(f'{steps} lockstep steps', lambda: stamp_to_ns(
            joints.messages[-1].header.stamp) >= steps * 1_000_000, 60.0)
        rate = (len(joints.messages) - first) / (time.monotonic() - start)
    finally:
        controller.close(harness)
        harness.forget(joints, clock)
    assert harness.stop(name) == 0, harness.log(name)
    trajectory: dict[int, list[float]] = {}
    for msg in joints.messages:
        trajectory.setdefault(stamp_to_ns(msg.header.stamp), list(msg.position))
    return trajectory, rate, [stamp_to_ns(msg.clock) for msg in clock.messages]


def test_lockstep_pd_reaches_20_degrees_deterministically(ros_harness: RosHarness):
    steps = 700
    first, rate, clock = run_lockstep(ros_harness, 'lockstep_a', steps)
    second, _, _ = run_lockstep(ros_harness, 'lockstep_b', steps)
    stamps = sorted(first)
    assert stamps[:3] == [0, 1_000_000, 2_000_000]  # one period per step, from t = 0
    assert np.all(np.diff(stamps) == 1_000_000)
    assert set(stamps[:steps]) <= set(clock)  # /clock carries every step's time
    final = np.array(first[steps * 1_000_000])
    assert abs(final[INDEX_PIP] - TARGET_RAD) < math.radians(1.5), math.degrees(final[INDEX_PIP])
    common = sorted(set(first) & set(second))[: steps + 1]
    assert len(common) == steps + 1
    difference = max(np.max(np.abs(np.subtract(first[stamp], second[stamp])))
                     for stamp in common)
    print(f'lockstep: {rate:.0f} steps/s with the PD in the test process; max difference '
          f'between two runs {difference:.3g} rad over {steps} steps')
    assert difference <= 1e-9


def test_lockstep_drops_a_dead_controller_after_the_wall_timeout(ros_harness: RosHarness):
    harness = ros_harness
    harness.start_node('lockstep', 'hand_sim', '--ros-args', '--params-file',
                       'config/hand_sim.yaml', '-p', 'sim_mode:=lockstep',
                       '-p', 'lockstep_joints:=[index_pip,thumb_pip]',
                       '-p', 'lockstep_timeout:=0.3')
    joints = harness.collect('/hand/joint_states', JointState)
    motors = harness.collect('/hand/motor_states', JointState)
    diagnostics = harness.collect('/diagnostics', DiagnosticArray)
    index = PdController(harness, ['index_pip'], [TARGET_RAD])
    thumb = PdController(harness, ['thumb_pip'], [TARGET_RAD])
    harness.wait_for('100 lockstep steps', lambda: joints.messages and stamp_to_ns(
        joints.messages[-1].header.stamp) >= 100_000_000, 30.0)
    thumb.close(harness)  # the thumb's controller dies
    died = time.monotonic()
    stalled_at = stamp_to_ns(joints.messages[-1].header.stamp)
    harness.spin(0.15)
    assert stamp_to_ns(joints.messages[-1].header.stamp) <= stalled_at + 2_000_000  # waits
    harness.wait_for('lockstep to go on without the thumb', lambda: stamp_to_ns(
        joints.messages[-1].header.stamp) >= stalled_at + 50_000_000, 10.0)
    assert time.monotonic() - died >= 0.28
    assert abs(motors.messages[-1].effort[JOINT_NAMES.index('thumb_pip')]) < 0.01
    status = wait_for_status(harness, diagnostics, 'hand_sim: watchdog', 'the watchdog WARN',
                             lambda v: v['level'] == 1 and 'thumb_pip' in v['timed_out'])
    assert 'index_pip' not in status['timed_out']
    index.close(harness)


def test_lockstep_waits_for_the_clock_readers_before_the_first_step(ros_harness: RosHarness):
    """``lockstep_clock_subscribers``: answered, but no step until enough /clock readers."""
    harness = ros_harness
    harness.start_node('lockstep', 'hand_sim', '--ros-args', '--params-file',
                       'config/hand_sim.yaml', '-p', 'sim_mode:=lockstep',
                       '-p', 'lockstep_joints:=[index_pip]', '-p', 'lockstep_clock_subscribers:=2',
                       '-p', 'lockstep_republish_period:=0.1')
    joints = harness.collect('/hand/joint_states', JointState)
    controller = PdController(harness, ['index_pip'], [TARGET_RAD])
    try:
        # The controller answers the re-published initial state; this process's /clock reader
        # is the only one: simulation time must stand at 0.
        harness.wait_for('the initial state answered', lambda: len(joints.messages) >= 5, 20.0)
        first_clock = harness.collect('/clock', Clock)
        harness.spin(1.0)
        assert {stamp_to_ns(msg.header.stamp) for msg in joints.messages} == {0}
        assert 'waiting for 2 /clock reader(s) before the first step' in harness.log('lockstep')
        second_clock = harness.collect('/clock', Clock)  # the second reader: it starts
        harness.wait_for('lockstep to start', lambda: joints.messages and stamp_to_ns(
            joints.messages[-1].header.stamp) >= 100_000_000, 20.0)
        assert second_clock.messages and first_clock.messages
    finally:
        controller.close(harness)
    assert harness.stop('lockstep') == 0, harness.log('lockstep')

def test_lockstep_republish_period_changes_at_runtime(ros_harness: RosHarness):
    """A held first state (30 s) is re-sent every 0.1 s once the period is lowered at runtime.

    ``dlr-hand experiment`` holds the state until its reset, then lowers the period: a reset
    state that missed a late-matched controller reader is sent again within 0.1 s (with the
    hold, the loop stood 30 s; 2 of 7 CLI runs). Out-of-range values are refused.
    """
    harness = ros_harness
    harness.start_node('lockstep', 'hand_sim', '--ros-args', '--params-file',
                       'config/hand_sim.yaml', '-p', 'sim_mode:=lockstep',
                       '-p', 'lockstep_republish_period:=30.0')
    joints = harness.collect('/hand/joint_states', JointState)
    diagnostics = harness.collect('/diagnostics', DiagnosticArray)
    status = wait_for_status(harness, diagnostics, 'hand_sim: simulation', 'diagnostics',
                             lambda v: 'lockstep_republished' in v, 30.0)
    assert int(status['lockstep_republished']) == 0
    harness.spin(1.0)
    held = len(joints.messages)
    assert held <= 1  # the first state, if this reader matched before it was sent
    for bad in (0.0, 61.0):
        (result,) = harness.set_parameters('hand_sim', {'lockstep_republish_period': bad})
        assert not result.successful and 'lockstep_republish_period' in result.reason
    (result,) = harness.set_parameters('hand_sim', {'lockstep_republish_period': 0.1})
    assert result.successful, result.reason
    harness.spin(1.5)
    # 1.5 s at 0.1 s: about 15 re-sends; at least 8 leaves room for a loaded machine's timer.
    resent = len(joints.messages) - held
    assert resent >= 8, resent
    assert {stamp_to_ns(msg.header.stamp) for msg in joints.messages} == {0}  # no step
    status = wait_for_status(harness, diagnostics, 'hand_sim: simulation', 'the count',
                             lambda v: int(v['lockstep_republished']) >= 8)
    assert int(status['lockstep_republished']) >= resent - 1



# ------------------------------------------------------------------------- start-up validation
@pytest.mark.parametrize(('override', 'message'), [
    ('plant.motor.current_limit_a:=-1.0',
     "parameter 'motor.current_limit_a' = -1.0 is out of range [0.001, 100] A"),
    ('plant.motor.current_limit_a:=fast', "parameter 'motor.current_limit_a' must be a number"),
    ('publish_rate:=0', "parameter 'publish_rate' = 0 is out of range"),
    ('bogus_key:=1', "unknown parameter 'bogus_key'"),
    ('plant.joints.pinky_pip.limits.upper_rad:=1.0', "names unknown joint 'pinky_pip'"),
    ('plant.joints.index_pip.environment.lower_obstacle_rad:=0.5',
     "'index_pip': environment.lower_obstacle_rad must be below"),
])
def test_bad_parameters_stop_the_node_at_start_with_one_clear_line(ros_harness: RosHarness,
                                                                     override: str, message: str):
    process = ros_harness.start_node('bad', 'hand_sim', '--ros-args', '--params-file',
                                     'config/hand_sim.yaml', '-p', override,
                                     '-p', 'plant.joints.index_pip.environment.'
                                           'upper_obstacle_rad:=0.4')
    assert process.wait(timeout=30) == 2, ros_harness.log('bad')
    fatal = [line for line in ros_harness.log('bad').splitlines() if '[FATAL]' in line]
    assert len(fatal) == 1 and message in fatal[0], ros_harness.log('bad')
    assert 'Traceback' not in ros_harness.log('bad')


def test_help_lists_the_options():
    import subprocess

    from ros_helpers import command_for

    result = subprocess.run([*command_for('hand_sim'), '--help'], capture_output=True,
                            text=True, timeout=60, check=False)
    assert result.returncode == 0 and '--executor' in result.stdout
