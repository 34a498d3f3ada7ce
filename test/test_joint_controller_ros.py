"""joint_controller as real processes with hand_sim, talked to over ROS from the test.

Two class-wide setups keep the run short (each on its own leased ROS_DOMAIN_ID):

* a realtime hand_sim (free space) for the realtime step, the two-finger kill/restart test and
  the loop-rate measurement with 1 and 4 controllers; each test starts its own controllers and
  resets the hand afterwards;
* a lockstep hand_sim with one controller for all 12 joints and an obstacle above middle_pip
  at 10° (pressed with a 25° reference: K_d·15° ≈ 150 N·mm, about 0.05 A of motor current),
  for the lockstep step, runtime parameters, enable/stop.
  Lockstep is deterministic and independent of the machine's load, so the tests of the
  command/physics outcome use it.

Tolerances are the issue's: within 0.2° of 20° at 1.5 s; zero current within command_timeout
+ one period;
torque jump of a K_d change below 10 % of the step it causes. The zero-current bound is
measured from hand_sim's own samples: from the state before the one that first held the dead
controller's last command, to the first state below 1 % of the current limit; the hand_sim
timer's measured lateness in that window and the cost of the zeroing step (states are stamped
after their step) are added to command_timeout + one period, and printed.
"""

from __future__ import annotations

import math
import os
import re
import signal
import time
from typing import TYPE_CHECKING, Any

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.srv import SetParameters
from rclpy.parameter import Parameter
from ros_helpers import DEEP_QOS, Collector, RosHarness, diagnostic_values, leased_harness
from sensor_msgs.msg import JointState
from std_srvs.srv import SetBool, Trigger
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from dlr_hand_control.controller_state import decode_rows
from dlr_hand_control.joint_state_cdr import JointStateDecoder
from dlr_hand_control.ros_common import REFERENCE_QOS, ns_to_stamp, stamp_to_ns
from dlr_hand_sim.plant import JOINT_NAMES, finger_joints

if TYPE_CHECKING:
    from collections.abc import Iterator, Sequence

pytestmark = pytest.mark.ros

DEG = math.pi / 180.0
TIMEOUT_S = 0.02
PERIOD_S = 0.001
CONTROLLER_PARAMS = ('--params-file', 'config/joint_controller.yaml')
COMPILED = ('-p', 'engine:=compiled')  # the numba per-cycle engine (docs/benchmarks.md)
CONTACT_JOINT = 'middle_pip'
CONTACT_K_D = 0.57  # N·m/rad, the paper's (declared as a per-joint override to change it)
PRESS_RAD = 25.0 * DEG
OBSTACLE_RAD = 10.0 * DEG
#: SCHED_FIFO priority of the realtime tests' hand_sim; controllers run normally (0): with
#: them under SCHED_FIFO too the test process itself starves on a loaded 2-core machine.
SIM_PRIORITY, CONTROLLER_PRIORITY = 10, 0


# --------------------------------------------------------------------------------- helpers
class _Stamp:
    __slots__ = ('nanosec', 'sec')

    def __init__(self, stamp_ns: int) -> None:
        self.sec, self.nanosec = divmod(stamp_ns, 1_000_000_000)


class _Header:
    __slots__ = ('stamp',)

    def __init__(self, stamp_ns: int) -> None:
        self.stamp = _Stamp(stamp_ns)


class StateMsg:
    """The fields of a JointState the tests read, from the raw bytes (no rclpy conversion)."""

    __slots__ = ('effort', 'header', 'name', 'position', 'velocity')

    def __init__(self, decoded: Any) -> None:
        self.header = _Header(decoded.stamp_ns)
        self.name = decoded.names
        self.position, self.velocity, self.effort = (decoded.position, decoded.velocity,
                                                     decoded.effort)


def collect_states(harness: RosHarness, topic: str) -> Collector:
    """Like ``harness.collect`` for a JointState topic, but subscribed raw.

    The test process reads three 1 kHz topics at once; rclpy's conversion of each message to
    Python costs it more CPU than the nodes under test get on a loaded 2-core machine.
    """
    collector = Collector()
    decoder = JointStateDecoder()

    def on_raw(blob: bytes) -> None:
        collector(StateMsg(decoder.decode(blob)))

    collector.subscription = harness.node.create_subscription(JointState, topic, on_raw,
                                                              DEEP_QOS, raw=True)
    return collector


def start_controller(harness: RosHarness, name: str, joints: Sequence[str] | None = None,
                     *extra: str, priority: int = 0) -> None:
    """A joint_controller named ``name`` (same process name) for ``joints`` (default all).

    ``priority`` > 0 runs it under SCHED_FIFO (``--realtime-priority``; normal scheduling with
    a warning where that is not permitted).
    """
    args = ['--realtime-priority', str(priority), '--ros-args', *CONTROLLER_PARAMS, '-r',
            f'__node:={name}']
    if joints is not None:
        args += ['-p', f'joints:=[{",".join(joints)}]']
    harness.start_node(name, 'joint_controller', *args, *extra)


def send_reference(harness: RosHarness, publisher: Any, targets: dict[str, float], *,
                   duration_s: float = 0.0, stamp_ns: int = 0) -> None:
    message = JointTrajectory()
    ns_to_stamp(stamp_ns, message.header.stamp)
    message.joint_names = list(targets)
    point = JointTrajectoryPoint(positions=list(targets.values()))
    point.time_from_start.sec, point.time_from_start.nanosec = divmod(
        round(duration_s * 1e9), 1_000_000_000)
    message.points = [point]
    publisher.publish(message)
    harness.spin(0.01)


def stamps(collector: Any) -> np.ndarray:
    return np.array([stamp_to_ns(msg.header.stamp) for msg in collector.messages],
                    dtype=np.int64)


def column(collector: Any, joint: str, field: str = 'position') -> np.ndarray:
    """One joint's values per message (by name; messages without the joint are NaN)."""
    out = []
    for msg in collector.messages:
        names = list(msg.name)
        out.append(getattr(msg, field)[names.index(joint)] if joint in names else math.nan)
    return np.array(out)


def effective_stamp(message: str) -> int:
    """The stamp after which a ~/enable or ~/stop call takes effect (from its response)."""
    match = re.search(r'stamped (\d+) ns', message)
    assert match, message
    return int(match.group(1))


def latest_stamp(collector: Any) -> int:
    return stamp_to_ns(collector.messages[-1].header.stamp) if collector.messages else -1


def wait_until_stamp(harness: RosHarness, collector: Any, stamp_ns: int, what: str,
                     seconds: float = 30.0) -> None:
    harness.wait_for(what, lambda: latest_stamp(collector) >= stamp_ns, seconds)


def wait_caught_up(harness: RosHarness, stamp_ns: int, *collectors: Any) -> None:
    """Until every collector has a message stamped ``stamp_ns`` or later.

    This process reads several 1-2 kHz streams in one Python executor, and on a loaded machine
    it falls behind, one topic more than another (seen: the commands half a second behind the
    joint states). Before comparing streams up to a stamp, each must have got there.
    """
    harness.wait_for(f'this process to catch up to stamp {stamp_ns}', lambda: all(
        latest_stamp(collector) >= stamp_ns for collector in collectors), 30.0)


def wait_settled(harness: RosHarness, joints: Any, joint: str, target_rad: float, what: str,
                 *, tolerance_deg: float = 0.2, hold_s: float = 0.2, seconds: float = 30.0
                 ) -> None:
    """Until ``joint`` has stayed within the tolerance for ``hold_s`` of state stamps."""
    index = JOINT_NAMES.index(joint)
    last_check = [0.0]

    def settled() -> bool:
        # Cheap: at most every 50 ms, over the newest messages only (the executor calls this
        # after every message; a scan of the whole recording would starve the nodes).
        now = time.monotonic()
        if now - last_check[0] < 0.05 or len(joints.messages) < 2:
            return False
        last_check[0] = now
        recent = joints.messages[-round(hold_s * 2000):]
        newest = stamp_to_ns(recent[-1].header.stamp)
        window = [msg.position[index] for msg in recent
                  if stamp_to_ns(msg.header.stamp) >= newest - round(hold_s * 1e9)]
        if stamp_to_ns(recent[0].header.stamp) > newest - round(hold_s * 1e9):
            return False
        return bool(np.all(np.abs(np.array(window) - target_rad) <= tolerance_deg * DEG))

    start = time.monotonic()
    harness.wait_for(f'{what}: {joint} within {tolerance_deg}° of {target_rad / DEG:g}° for '
                     f'{hold_s} s', settled, seconds)
    print(f'{what}: settled after {time.monotonic() - start:.2f} s (wall)')


def latest_status(diagnostics: Any, name: str) -> dict[str, Any] | None:
    for msg in reversed(diagnostics.messages):
        values = diagnostic_values(msg, name)
        if values is not None:
            return values
    return None


def set_parameters(harness: RosHarness, node: str, values: dict[str, Any]) -> list[Any]:
    """Through the node's ``set_parameters`` service (one result per parameter)."""
    request = SetParameters.Request()
    request.parameters = [Parameter(name, value=value).to_parameter_msg()
                          for name, value in values.items()]
    return list(harness.call(SetParameters, f'/{node}/set_parameters', request).results)


def assert_within(angles_rad: np.ndarray, target_rad: float, tolerance_deg: float,
                  what: str) -> None:
    worst = float(np.max(np.abs(angles_rad - target_rad))) / DEG
    print(f'{what}: largest deviation {worst:.4f}° (tolerance {tolerance_deg}°)')
    assert angles_rad.size > 0 and worst <= tolerance_deg, (what, worst)


def check_step(harness: RosHarness, label: str) -> None:
    """Step index_pip to 20°: within 0.2° from 1.5 s to 2.0 s after the controller took it.

    The start is the first cycle whose θ_d (``/hand/controller/state``) has left 0: the
    reference's arrival, whatever the test process's own delay in reading the states.
    """
    joints = collect_states(harness, '/hand/joint_states')
    states = collect_states(harness, '/hand/controller/state')
    try:
        harness.wait_for('controller states', lambda: len(states.messages) > 10, 30.0)
        published_ns = latest_stamp(joints)
        send_reference(harness, harness.reference, {'index_pip': 20.0 * DEG})
        harness.wait_for('the reference to take effect', lambda: _theta_d(
            states.messages[-1], 'index_pip') > 0.0, 10.0)
        state_t = stamps(states)
        theta_d = np.array([_theta_d(msg, 'index_pip') for msg in states.messages])
        start_ns = int(state_t[np.argmax(theta_d > 0.0)])
        wait_until_stamp(harness, joints, start_ns + 2_000_000_000, f'2 s after the step '
                         f'({label})')
        t = (stamps(joints) - start_ns) / 1e9
        angle = column(joints, 'index_pip')
        window = (t >= 1.5) & (t <= 2.0)
        at_1_5 = angle[np.argmax(t >= 1.5)]
        print(f'{label}: reference took effect {(start_ns - published_ns) / 1e6:.1f} ms after '
              f'the latest state seen at publication; index_pip at 1.5 s: '
              f'{at_1_5 / DEG:.4f}°, {window.sum()} states in 1.5-2 s')
        assert_within(angle[window], 20.0 * DEG, 0.2, f'{label} step, 1.5-2.0 s')
    finally:
        harness.forget(joints, states)
        send_reference(harness, harness.reference, {'index_pip': 0.0}, duration_s=0.7)
        harness.spin(0.3)


def _theta_d(msg: Any, joint: str) -> float:
    rows = decode_rows(msg.name, [msg.position])
    return float(rows.theta_d_rad[0, rows.joints.index(joint)])


# ------------------------------------------------------------------------------ realtime
@pytest.fixture(scope='class')
def realtime_sim(tmp_path_factory: pytest.TempPathFactory) -> Iterator[RosHarness]:
    """A realtime hand_sim (free space) shared by the tests of one class.

    It runs under SCHED_FIFO (``--realtime-priority 10``, as config/bringup.yaml does): on a
    machine loaded by other work its 1 kHz timer otherwise runs late, and since hand_sim steps
    the plant one period per tick but stamps states with the wall clock, late ticks make the
    controllers' dt and references run ahead of the physics (see docs/interfaces.md).
    """
    # UDP only, no shared-memory transport: this class SIGKILLs and restarts a controller
    # beside a SCHED_FIFO hand_sim, and with Fast-DDS's shared memory the kill/restart test
    # passed 2 of 6 runs (a restarted controller's commands reached hand_sim but never this
    # process; a finger's timing went wrong), with UDPv4 10 of 11 (2026-12-14, no reruns; the
    # failure: both controllers starved). The controllers stay at normal priority: under
    # SCHED_FIFO 5 this process starved instead (0 of 5).
    with leased_harness(tmp_path_factory.mktemp('realtime'), 'realtime_test',
                        {'FASTDDS_BUILTIN_TRANSPORTS': 'UDPv4'}) as harness:
        # The compiled plant (bit-identical, test_plant_compiled.py): the numpy one took 0.6
        # of a core at 1 kHz under SCHED_FIFO, which the controllers and this process lacked.
        harness.start_node('hand_sim', 'hand_sim', '--realtime-priority', str(SIM_PRIORITY),
                           '--ros-args', '--params-file', 'config/hand_sim.yaml', '-p',
                           f'command_timeout:={TIMEOUT_S}', *COMPILED)
        states = collect_states(harness, '/hand/joint_states')
        harness.wait_for('hand_sim states', lambda: len(states.messages) > 5, 30.0)
        harness.forget(states)
        harness.reference = harness.node.create_publisher(  # type: ignore[attr-defined]
            JointTrajectory, '/hand/reference', REFERENCE_QOS)
        yield harness
        assert harness.processes['hand_sim'].poll() is None, harness.log('hand_sim')
        assert harness.stop('hand_sim') == 0, harness.log('hand_sim')


def finish(harness: RosHarness, *names: str) -> None:
    """Stop controllers (SIGINT: clean exit 0, no traceback) and reset the hand."""
    running = [name for name in names if harness.processes[name].poll() is None]
    codes = {name: harness.stop(name) for name in names}
    harness.spin(0.1)
    harness.call(Trigger, '/hand_sim/reset', Trigger.Request())
    for name in running:
        assert codes[name] == 0, harness.log(name)
        assert 'Traceback' not in harness.log(name), harness.log(name)


@pytest.mark.usefixtures('realtime_sim')
class TestRealtime:
    """Realtime hand_sim: wall-clock loop, stamps on hand_sim's clock."""

    def test_step_to_20_degrees_realtime(self, realtime_sim: RosHarness):
        harness = realtime_sim
        start_controller(harness, 'rt_controller', priority=CONTROLLER_PRIORITY)
        try:
            check_step(harness, 'realtime')
        finally:
            finish(harness, 'rt_controller')

    def test_two_finger_controllers_kill_and_restart(self, realtime_sim: RosHarness):
        two_finger_kill_and_restart(realtime_sim)

    @pytest.mark.skipif(os.environ.get('DLR_HAND_MEASURE') != '1',
                        reason='a measurement of the realtime loop, not a check: tests do not '
                               'time things; run with DLR_HAND_MEASURE=1 (figures in '
                               'docs/interfaces.md)')
    def test_loop_rate_with_one_and_four_controllers(self, realtime_sim: RosHarness):
        loop_rate_with_one_and_four_controllers(realtime_sim)


def two_finger_kill_and_restart(harness: RosHarness) -> None:
    """Index and ring controllers; SIGKILL index mid-move; ring goes on; restart index."""
    index, ring = finger_joints('index'), finger_joints('ring')
    joints = collect_states(harness, '/hand/joint_states')
    motors = collect_states(harness, '/hand/motor_states')
    commands = collect_states(harness, '/hand/motor_current_command')
    diagnostics = harness.collect('/diagnostics', DiagnosticArray)
    # The compiled engine (bit-identical to numpy, test_control_compiled.py): two numpy
    # controllers at normal priority took about 0.7 of a core beside the SCHED_FIFO hand_sim
    # and this process's three 1 kHz readers, and on a loaded CI machine they starved (hand_sim's
    # watchdog fired every second; the move never got under way). This test is about killing and
    # restarting a controller, not about its engine.
    start_controller(harness, 'index_controller', index, *COMPILED, priority=CONTROLLER_PRIORITY)
    start_controller(harness, 'ring_controller', ring, *COMPILED, priority=CONTROLLER_PRIORITY)
    try:
        harness.wait_for('both controllers commanding', lambda: {
            msg.name[0] for msg in commands.messages[-50:]} >= {index[0], ring[0]}, 30.0)
        # Commanding is not listening: a reference sent before a controller's reader matched
        # this publisher is lost to it (VOLATILE), and that finger never moves (seen).
        harness.wait_for('both controllers on /hand/reference',
                         lambda: harness.reference.get_subscription_count() >= 2, 30.0)
        harness.spin(0.2)  # the controllers' readers match this writer too (both directions)
        # Both follow: a ring step and an index step; no timing is specified here, so they
        # are judged on the outcome (a loaded machine may starve the realtime loop).
        send_reference(harness, harness.reference, {'ring_pip': 15.0 * DEG})
        send_reference(harness, harness.reference, {'index_pip': 10.0 * DEG})
        wait_settled(harness, joints, 'ring_pip', 15.0 * DEG, 'ring follows')
        wait_settled(harness, joints, 'index_pip', 10.0 * DEG, 'index follows')
        # Then a slow index move (about 2 A of viscous current, unsaturated), killed half way.
        start_ns = latest_stamp(joints)
        send_reference(harness, harness.reference, {'index_pip': 70.0 * DEG}, duration_s=4.0)
        wait_until_stamp(harness, joints, start_ns + 2_000_000_000, 'the index move under way')
        wait_caught_up(harness, start_ns + 2_000_000_000, motors)
        index_current = abs(column(motors, 'index_pip', 'effort')[-1])
        print(f'index_pip current while moving: {index_current:.2f} A')
        assert index_current > 0.5

        # SIGKILL the index controller mid-move.
        harness.processes['index_controller'].send_signal(signal.SIGKILL)
        harness.processes['index_controller'].wait()
        send_reference(harness, harness.reference, {'ring_pip': 5.0 * DEG})
        wait_settled(harness, joints, 'ring_pip', 5.0 * DEG, 'ring after the kill')
        # Every index command is in once the ring's commands (still coming) and the motor
        # states have reached the newest joint state.
        wait_caught_up(harness, latest_stamp(joints), commands, motors)
        last_cmd_ns = max(stamp_to_ns(msg.header.stamp) for msg in commands.messages
                          if 'index_pip' in msg.name)
        # hand_sim's own data tells when it got the last command: from the step after the
        # receipt on, the current holds that command exactly (the live controller changed it
        # every cycle), until the watchdog's 0 A; the current is "zero" below 1 % of the limit
        # (it decays with the 0.14 ms electrical time constant).
        motor_stamps = stamps(motors)
        efforts = np.abs(np.stack([column(motors, j, 'effort') for j in index]))
        zero = (motor_stamps > last_cmd_ns) & np.all(efforts < 0.05, axis=0)
        assert zero.any(), ('index currents never reached zero', efforts[:, -5:],
                            (motor_stamps[-1] - last_cmd_ns) / 1e6)
        first_zero = int(np.argmax(zero))
        zero_ns = int(motor_stamps[first_zero])
        pip = column(motors, 'index_pip', 'effort')
        held_a = pip[first_zero - 1]
        # The held value identifies the last command only below the current limit (5 A). The
        # measured current follows a held command to within a few mA while the motor turns
        # (seen 1-4 mA: the back-EMF against the amplifier); consecutive commands of the
        # moving joint differ by 50-150 mA, so 10 mA tells which command is held. It need not
        # be the last one this process saw: SIGKILL can land while the controller's last
        # command is on its way, so that it reaches this process and not hand_sim (seen in 1
        # of 5 runs). It must be one of the last few.
        sent = [(stamp_to_ns(msg.header.stamp), float(msg.effort[2]))
                for msg in commands.messages if 'index_pip' in msg.name][-3:]
        matching = [(stamp, value) for stamp, value in sent if abs(value - held_a) < 0.01]
        assert abs(held_a) < 4.99 and matching, (held_a, sent)
        last_cmd_ns = matching[-1][0]
        applied = first_zero - 1
        while applied > 0 and abs(pip[applied - 1] - held_a) < 1e-4:
            applied -= 1
        received_before_ns = int(motor_stamps[applied - 1])  # the receipt came after this state
        window = motor_stamps[applied - 1:first_zero + 1]
        lateness_ns = max(int(np.diff(window).max()) - 1_000_000, 0)
        delay_s = (zero_ns - received_before_ns) / 1e9
        # A state is stamped when published, after its step: the watchdog's 0 A applies from
        # the start of the step, the current is seen at its end, one step's work later.
        costs = [float(values['step_cost_max_us']) for msg in diagnostics.messages
                 if (values := diagnostic_values(msg, 'hand_sim: simulation')) is not None]
        step_cost_s = max(costs) / 1e6 if costs else 0.0
        limit_s = TIMEOUT_S + PERIOD_S + lateness_ns / 1e9 + step_cost_s
        print(f'index_pip held {held_a:.2f} A from the last command; below 0.05 A at most '
              f'{delay_s * 1e3:.1f} ms after hand_sim received it ('
              f'{(zero_ns - last_cmd_ns) / 1e6:.1f} ms after the state it answered); limit '
              f'command_timeout + one period = {(TIMEOUT_S + PERIOD_S) * 1e3:.0f} ms, + '
              f'{lateness_ns / 1e6:.1f} ms of measured hand_sim timer lateness in that window, '
              f'+ {step_cost_s * 1e3:.2f} ms for the step that shows the zero (its cost)')
        assert abs(held_a) > 0.5 and delay_s <= limit_s
        assert np.all(efforts[:, motor_stamps > zero_ns] < 0.05), 'current came back while dead'
        # The other finger keeps working.


        # Restart: the new controller starts from the measured state (no jump).
        rest_angles = {j: column(joints, j)[-1] for j in index}
        restart_ns = latest_stamp(joints)
        start_controller(harness, 'index_controller', index, *COMPILED,
                         priority=CONTROLLER_PRIORITY)
        harness.wait_for('the restarted controller', lambda: any(
            'index_pip' in msg.name and stamp_to_ns(msg.header.stamp) > restart_ns
            for msg in commands.messages[-20:]), 30.0)
        first_ns = min(stamp_to_ns(msg.header.stamp) for msg in commands.messages
                       if 'index_pip' in msg.name and stamp_to_ns(msg.header.stamp) > restart_ns)
        wait_until_stamp(harness, joints, first_ns + 500_000_000, '0.5 s of the new controller')
        wait_caught_up(harness, first_ns + 500_000_000, commands)
        new = [msg for msg in commands.messages if 'index_pip' in msg.name
               and stamp_to_ns(msg.header.stamp) >= first_ns]
        effort = np.array([list(msg.effort) for msg in new])
        steps_a = np.abs(np.diff(effort, axis=0)).max() if len(effort) > 1 else 0.0
        moved = {j: abs(column(joints, j)[stamps(joints) >= first_ns] - rest_angles[j]).max()
                 / DEG for j in index}
        print(f'restart: first command {np.abs(effort[0]).max():.4f} A, largest step '
              f'{steps_a:.4f} A, joints moved {moved} °')
        assert np.abs(effort[0]).max() <= 0.05
        assert steps_a <= 0.1
        assert max(moved.values()) <= 0.2
    finally:
        harness.forget(joints, motors, commands, diagnostics)
        finish(harness, 'index_controller', 'ring_controller')


def _loop_stats(harness: RosHarness, names: Sequence[str], seconds: float
                ) -> dict[str, dict[str, Any]]:
    """Run ``seconds``, then the latest diagnostics of hand_sim and each controller."""
    diagnostics = harness.collect('/diagnostics', DiagnosticArray)
    harness.spin(seconds)
    # Diagnostics come at 2 Hz per node: wait (a little) for a status of every node.
    harness.wait_for('diagnostics of every node', lambda: all(
        latest_status(diagnostics, status) is not None for status in
        ['hand_sim: simulation', *(f'{name}: controller' for name in names)]), 10.0)
    harness.forget(diagnostics)
    out: dict[str, dict[str, Any]] = {}
    sim = latest_status(diagnostics, 'hand_sim: simulation')
    assert sim is not None
    out['hand_sim'] = sim
    for name in names:
        status = latest_status(diagnostics, f'{name}: controller')
        assert status is not None, name
        out[name] = status
    return out


def loop_rate_with_one_and_four_controllers(harness: RosHarness) -> None:
    """Measured, reported (printed), and judged only on the outcome: every joint commanded.

    hand_sim runs under SCHED_FIFO (the fixture), the controllers with normal scheduling, as a
    user starting them by hand would; docs/interfaces.md has the table for both schedulings.
    """
    report = []
    for label, layout in (('1 controller', {'all_controller': None}),
                          ('4 controllers', {f'{finger}_controller': finger_joints(finger)
                                             for finger in ('thumb', 'index', 'middle',
                                                            'ring')})):
        for name, joints in layout.items():
            start_controller(harness, name, joints)
        try:
            commands = collect_states(harness, '/hand/motor_current_command')
            harness.wait_for(f'{label} commanding every joint', lambda c=commands: {
                n for msg in c.messages[-200:] for n in msg.name} >= set(JOINT_NAMES), 30.0)
            harness.forget(commands)
            harness.spin(0.5)  # settle after start-up
            first = _loop_stats(harness, list(layout), 0.6)
            second = _loop_stats(harness, list(layout), 2.0)
            sim0, sim1 = first['hand_sim'], second['hand_sim']
            steps = int(sim1['steps']) - int(sim0['steps'])
            late = int(sim1['late_steps']) - int(sim0['late_steps'])
            answered = []
            for name in layout:
                cycles = int(second[name]['cycles']) - int(first[name]['cycles'])
                answered.append(cycles / steps)
            late_cmd = int(sim1['late_command_steps']) - int(sim0['late_command_steps'])
            line = (f'{label} (hand_sim SCHED_FIFO {SIM_PRIORITY}, controllers normal): '
                    f'hand_sim {float(sim1["step_rate_hz"]):.0f} steps/s, late steps '
                    f'{100 * late / steps:.2f} %, steps where a joint held a command older than '
                    f'the latest state {100 * late_cmd / steps:.1f} %, controllers answered '
                    f'{", ".join(f"{100 * a:.0f} %" for a in answered)} of the states; '
                    'controller late cycles '
                    + ', '.join(f'{second[n]["late_fraction"]}' for n in layout))
            report.append(line)
            print(line)
            # A measurement (the numbers depend on the machine's load): valid when the loop
            # ran and every controller answered states during it.
            assert steps > 0 and all(a > 0.0 for a in answered), line
        finally:
            finish(harness, *layout)
    print('\n'.join(report))


# ------------------------------------------------------------------------------ lockstep
@pytest.fixture(scope='class')
def lockstep_suite(tmp_path_factory: pytest.TempPathFactory) -> Iterator[RosHarness]:
    """Lockstep hand_sim (obstacle above middle_pip) and one controller for all 12 joints."""
    with leased_harness(tmp_path_factory.mktemp('lockstep'), 'lockstep_test') as harness:
        harness.start_node('hand_sim', 'hand_sim', '--ros-args', '--params-file',
                           'config/hand_sim.yaml', '-p', 'sim_mode:=lockstep', '-p',
                           f'plant.joints.{CONTACT_JOINT}.environment.upper_obstacle_rad:='
                           f'{OBSTACLE_RAD!r}')
        start_controller(harness, 'joint_controller', None, '-p', 'use_sim_time:=true', '-p',
                         f'overrides.{CONTACT_JOINT}.impedance.k_d_nm_per_rad:={CONTACT_K_D}')
        states = collect_states(harness, '/hand/joint_states')
        harness.wait_for('lockstep running', lambda: latest_stamp(states) > 100_000_000, 60.0)
        harness.forget(states)
        harness.reference = harness.node.create_publisher(  # type: ignore[attr-defined]
            JointTrajectory, '/hand/reference', REFERENCE_QOS)
        yield harness
        for name in ('joint_controller', 'hand_sim'):
            assert harness.processes[name].poll() is None, harness.log(name)
            assert harness.stop(name) == 0, harness.log(name)
            assert 'Traceback' not in harness.log(name), harness.log(name)


class TestLockstep:
    """Lockstep hand_sim and one controller: deterministic, independent of the load."""

    def test_step_to_20_degrees_lockstep(self, lockstep_suite: RosHarness):
        check_step(lockstep_suite, 'lockstep')

    def test_runtime_k_d_change_is_bumpless_and_bad_changes_are_rejected(
            self, lockstep_suite: RosHarness):
        runtime_k_d_change(lockstep_suite)

    def test_enable_disable_and_stop(self, lockstep_suite: RosHarness):
        enable_disable_and_stop(lockstep_suite)


def press(harness: RosHarness, joints: Any, *, settle_s: float = 1.5) -> int:
    """Reference middle_pip to 25° (obstacle at 10°) and wait until pressed; the stamp."""
    send_reference(harness, harness.reference, {CONTACT_JOINT: PRESS_RAD}, duration_s=0.3)
    start = latest_stamp(joints)
    wait_until_stamp(harness, joints, start + round(settle_s * 1e9), 'pressing the obstacle')
    return latest_stamp(joints)


def release(harness: RosHarness, joints: Any) -> None:
    send_reference(harness, harness.reference, {CONTACT_JOINT: 0.0}, duration_s=0.3)
    wait_until_stamp(harness, joints, latest_stamp(joints) + 600_000_000, 'release')


def runtime_k_d_change(harness: RosHarness) -> None:
    """K_d halved in contact: takes effect, no jump; (17) and K_d < 0 rejected."""
    joints = collect_states(harness, '/hand/joint_states')
    states = collect_states(harness, '/hand/controller/state')
    try:
        pressed_ns = press(harness, joints)
        torque = column(joints, CONTACT_JOINT, 'effort')
        before = float(np.mean(torque[-100:]))
        assert abs(before - CONTACT_K_D * (PRESS_RAD - OBSTACLE_RAD)) < 0.01, before
        # Invalid changes: (17) violated, negative K_d; rejected with a reason, nothing changes.
        bad = set_parameters(harness, 'joint_controller', {'smc.c2': 100.0})
        print(f'smc.c2 = 100: {bad[0].reason}')
        assert not bad[0].successful and '17' in bad[0].reason
        negative = set_parameters(harness, 'joint_controller',
                                  {f'overrides.{CONTACT_JOINT}.impedance.k_d_nm_per_rad': -1.0})
        print(f'K_d = -1: {negative[0].reason}')
        assert not negative[0].successful and negative[0].reason
        assert harness.get_parameters('joint_controller', ['smc.c2']) == [300.0]
        harness.spin(0.3)
        torque = column(joints, CONTACT_JOINT, 'effort')
        assert abs(float(np.mean(torque[-100:])) - before) < 0.005 * before

        # A valid change in contact: K_d halved.
        changed_ns = latest_stamp(joints)
        good = set_parameters(harness, 'joint_controller',
                              {f'overrides.{CONTACT_JOINT}.impedance.k_d_nm_per_rad':
                               CONTACT_K_D / 2})
        assert good[0].successful, good[0].reason
        wait_until_stamp(harness, joints, changed_ns + 800_000_000, 'the new torque')
        t = stamps(joints)
        torque = column(joints, CONTACT_JOINT, 'effort')
        after = float(np.mean(torque[-100:]))
        step = before - after
        transition = torque[t >= changed_ns - 50_000_000]
        jump = float(np.max(np.abs(np.diff(transition))))
        print(f'K_d {CONTACT_K_D} -> {CONTACT_K_D / 2} N·m/rad in contact: torque '
              f'{before * 1e3:.1f} -> {after * 1e3:.1f} N·mm, largest change per cycle '
              f'{jump * 1e3:.2f} N·mm = {100 * jump / step:.1f} % of the step')
        assert step > 0.3 * before  # it took effect (about half)
        assert jump <= 0.1 * step
        rows = decode_rows(states.messages[-1].name, [states.messages[-1].position])
        assert rows.mode[0, rows.joints.index(CONTACT_JOINT)] == 1
        assert pressed_ns > 0
    finally:
        set_parameters(harness, 'joint_controller',
                       {f'overrides.{CONTACT_JOINT}.impedance.k_d_nm_per_rad': CONTACT_K_D})
        release(harness, joints)
        harness.forget(joints, states)


def enable_disable_and_stop(harness: RosHarness) -> None:
    """~/enable false: 0 A; true: resumes from the measured state; ~/stop: ramp to 0."""
    joints = collect_states(harness, '/hand/joint_states')
    commands = collect_states(harness, '/hand/motor_current_command')
    try:
        press(harness, joints)
        held_a = float(np.mean(column(commands, CONTACT_JOINT, 'effort')[-100:]))
        held_nm = float(np.mean(column(joints, CONTACT_JOINT, 'effort')[-100:]))
        print(f'{CONTACT_JOINT} holds {held_nm * 1e3:.1f} N·mm with {held_a:.3f} A on average')
        assert abs(held_nm - CONTACT_K_D * (PRESS_RAD - OBSTACLE_RAD)) < 0.01

        response = harness.call(SetBool, '/joint_controller/enable', SetBool.Request(data=False))
        assert response.success, response.message
        off_ns = effective_stamp(response.message)
        wait_until_stamp(harness, commands, off_ns + 300_000_000, 'disabled commands')
        t = stamps(commands)
        efforts = np.stack([column(commands, j, 'effort') for j in JOINT_NAMES])
        zeros = int(np.sum(t > off_ns))
        print(f'disable ({response.message}): {zeros} cycles since, all 0 A: '
              f'{bool(np.all(efforts[:, t > off_ns] == 0.0))}; the cycle before '
              f'{efforts[JOINT_NAMES.index(CONTACT_JOINT), t <= off_ns][-1]:.3f} A')
        assert zeros >= 200 and np.all(efforts[:, t > off_ns] == 0.0)
        motor = collect_states(harness, '/hand/motor_states')
        harness.wait_for('motor states', lambda: len(motor.messages) > 5, 10.0)
        harness.forget(motor)
        assert abs(motor.messages[-1].effort[JOINT_NAMES.index(CONTACT_JOINT)]) < 1e-6

        response = harness.call(SetBool, '/joint_controller/enable', SetBool.Request(data=True))
        assert response.success, response.message
        on_ns = effective_stamp(response.message)
        wait_until_stamp(harness, joints, on_ns, 'the state of the re-enable')
        before = stamps(joints) <= on_ns
        angle_on = column(joints, CONTACT_JOINT)[before][-1]
        torque_on = column(joints, CONTACT_JOINT, 'effort')[before][-1]
        wait_until_stamp(harness, commands, on_ns + 400_000_000, 're-enabled commands')
        t = stamps(commands)
        effort = column(commands, CONTACT_JOINT, 'effort')[t > on_ns]
        after = stamps(joints) > on_ns
        moved = np.abs(column(joints, CONTACT_JOINT)[after] - angle_on).max()
        torque_change = np.abs(column(joints, CONTACT_JOINT, 'effort')[after] - torque_on).max()
        steps_a = float(np.abs(np.diff(effort)).max())
        print(f're-enable in contact ({torque_on * 1e3:.1f} N·mm still on the tendon): largest '
              f'command step {steps_a:.4f} A, torque changed by at most '
              f'{torque_change * 1e3:.2f} N·mm, joint moved {moved / DEG:.4f}°')
        # Bumpless as for the mode switches of fig7d: < 10 % of the current limit per cycle;
        # and the finger keeps its grasp (torque within 10 %) and its place.
        assert steps_a <= 0.5 and torque_change <= 0.1 * abs(torque_on)
        assert moved <= 0.2 * DEG

        press(harness, joints)
        held_a = float(np.mean(column(commands, CONTACT_JOINT, 'effort')[-20:]))
        response = harness.call(Trigger, '/joint_controller/stop', Trigger.Request())
        assert response.success, response.message
        stop_ns = effective_stamp(response.message)
        wait_until_stamp(harness, commands, stop_ns + 400_000_000, 'the stop ramp')
        t = stamps(commands)
        effort = column(commands, CONTACT_JOINT, 'effort')
        # The ramp is u0·(1 - k·period/stop_ramp_time), k = 1..100: find its end (the first
        # 0 A after the call) and check the 100 cycles up to it are that straight line.
        zero = np.flatnonzero((t > stop_ns) & (effort == 0.0))
        assert zero.size, 'the stop never reached 0 A'
        end = int(zero[0])
        cycles = round(0.1 / PERIOD_S)
        ramp = effort[end - cycles:end + 1]
        start_offset_ms = (t[end - cycles] - stop_ns) / 1e6
        bend = float(np.max(np.abs(np.diff(ramp, 2))))
        print(f'stop from {ramp[0]:.4f} A (holding about {held_a:.3f} A): a straight ramp to '
              f'0 A over {cycles} cycles (largest second difference {bend:.2e} A), starting '
              f'{start_offset_ms:.1f} ms after the stamp it took effect after')
        assert bend <= 1e-9 and abs(ramp[0]) > 0.0
        assert np.all(np.diff(np.abs(ramp)) <= 1e-12)  # monotone towards zero
        assert start_offset_ms == 0.0  # the ramp's u0 is the command of that very cycle
        assert t[end] - stop_ns == round(0.1 * 1e9)
        assert np.all(effort[end:] == 0.0)  # then disabled: 0 A
    finally:
        harness.call(SetBool, '/joint_controller/enable', SetBool.Request(data=True))
        release(harness, joints)
        harness.forget(joints, commands)
