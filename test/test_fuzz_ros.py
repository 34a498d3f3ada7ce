"""Property-based fuzzing over ROS of every subscribed topic of every node (hypothesis).

Real node processes, one of each, started once for the module and kept up across hypothesis
examples; the test process sends them well-typed but hostile messages (NaN/Inf, huge values,
empty and mismatched arrays, unknown and duplicate names, stale and future stamps, out of
order, bursts, undecodable bytes on the raw subscriptions) mixed with valid ones, and checks
after every example that

* the node is alive and still answers (a fresh output after the batch),
* every output it published is finite and within limits (hand_sim: joint angles inside the
  joint limits; joint_controller: |current| <= current_limit_a; glove_bridge: references
  inside the joint limits),
* its rejection counters in /diagnostics grew by exactly the number of bad messages of each
  reason, and its accepted counters by the number of good ones.

The nodes' topics are remapped apart (hand_sim on /sim/*, the bridge's output on
/fuzz/glove_reference), so each node hears only the test. Subscribed topics, from the code
(``create_subscription``): hand_sim /hand/motor_current_command (raw); joint_controller
/hand/joint_states and /hand/motor_states (raw, depth 1), /hand/reference; glove_bridge
/glove/joint_states, /hand/joint_states (only until its first glove frame); bag_recorder every
topic raw; glove_publisher /glove/calibration_pose (calibration motion only, not fuzzed here);
bag_player /clock (use_sim_time only, not fuzzed here). Runtime parameter changes with bad values
(the parameter services are inputs too) are rejected with the reason and change nothing.
"""

from __future__ import annotations

import math
import os
import string
import time
from typing import TYPE_CHECKING, Any

import numpy as np
import pytest
from builtin_interfaces.msg import Duration
from diagnostic_msgs.msg import DiagnosticArray
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st
from rcl_interfaces.srv import GetParameters
from rclpy.serialization import serialize_message
from ros_helpers import RosHarness, diagnostic_values
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from dlr_hand_control.glove.profile import load_profile
from dlr_hand_control.joint_io import joint_limits_rad
from dlr_hand_control.joint_state_cdr import CdrError, JointStateDecoder
from dlr_hand_control.ros_common import CONTROL_SUB_QOS, REFERENCE_QOS, STATE_QOS, stamp_to_ns
from dlr_hand_sim.plant import DIP_NAMES, JOINT_NAMES

if TYPE_CHECKING:
    from collections.abc import Iterator

pytestmark = pytest.mark.ros

ROOT_CONFIG = 'config'
LOWER_RAD, UPPER_RAD = joint_limits_rad(JOINT_NAMES)
#: hand_sim's joint limits are stiff end stops, not constraints: at the 5 A current limit a
#: link presses slightly into its stop. 0.5° is far below any limit-to-limit range and above
#: the penetration the plant model allows (docs/model.md, end stops).
STOP_TOLERANCE_RAD = math.radians(0.5)
CURRENT_LIMIT_A = 5.0  # config/joint_controller.yaml current_limit_a
SIM_TOPICS = ('-r', '/hand/joint_states:=/sim/joint_states', '-r',
              '/hand/motor_states:=/sim/motor_states', '-r',
              '/hand/motor_current_command:=/sim/motor_current_command')
#: Examples per topic test (DLR_FUZZ_EXAMPLES=50 for a longer hunt); the nodes stay up across
#: them, and no example database is written.
FUZZ = settings(max_examples=int(os.environ.get('DLR_FUZZ_EXAMPLES', '5')), deadline=None,
                database=None, phases=[Phase.generate],  # no shrinking: seconds per example
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
NAME_TEXT = st.text(string.ascii_lowercase + string.digits + '_', min_size=1, max_size=16)
HUGE = st.floats(min_value=-1e300, max_value=1e300, allow_nan=False, allow_infinity=False)
NON_FINITE = st.sampled_from([math.nan, math.inf, -math.inf])


def _stamp(msg: Any, stamp_ns: int) -> Any:
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(int(stamp_ns), 1_000_000_000)
    return msg


def _latest(diagnostics: Any, name: str) -> dict[str, Any] | None:
    for msg in reversed(diagnostics.messages):
        values = diagnostic_values(msg, name)
        if values is not None:
            return values
    return None


def _counters(values: dict[str, Any], prefix: str = 'rejected_') -> dict[str, int]:
    return {key: int(value) for key, value in values.items() if key.startswith(prefix)}


def _wait_counts(harness: RosHarness, diagnostics: Any, status: str, what: str,
                 done: Any, seconds: float = 20.0) -> dict[str, Any]:
    found: dict[str, Any] = {}

    def check() -> bool:
        values = _latest(diagnostics, status)
        if values is not None and done(values):
            found.update(values)
            return True
        return False

    harness.wait_for(f'{what} (latest: {_latest(diagnostics, status)})', check, seconds)
    return found


def _settled(harness: RosHarness, status: str, after_s: float = 0.6) -> dict[str, Any]:
    """The status from a /diagnostics message received ``after_s`` after now: every message
    sent before now has been taken by then (the subscriptions are reliable and deep)."""
    diagnostics = harness.diagnostics  # type: ignore[attr-defined]
    since = time.monotonic() + after_s
    found: dict[str, Any] = {}

    def check() -> bool:
        for msg, received in zip(reversed(diagnostics.messages), reversed(diagnostics.times_s),
                                 strict=True):
            if received < since:
                return False
            values = diagnostic_values(msg, status)
            if values is not None:
                found.update(values)
                return True
        return False

    harness.wait_for(f'a fresh {status!r}', check, 20.0)
    return found


def _truncated(msg: Any, cut: float) -> bytes:
    """The message's CDR bytes cut short after the 4-byte encapsulation header: never decodes.

    rclpy's serialized bytes can end in a few bytes past the message (8 for a 2-name state),
    and a cut among those still decodes, so the cut moves back until the node's own decoder
    refuses it. Fewer than 4 bytes are not delivered to the node at all (the middleware drops
    a sample without its encapsulation header), so they would never be counted.
    """
    blob = serialize_message(msg)
    size = 4 + int(cut * (len(blob) - 5))
    while size > 4:
        try:
            JointStateDecoder().decode(blob[:size])
        except CdrError:
            break
        size -= 1
    return blob[:size]


# ------------------------------------------------------------------------------- the nodes
@pytest.fixture(scope='module')
def nodes(module_ros_harness: RosHarness) -> Iterator[RosHarness]:
    harness = module_ros_harness
    harness.start_node('hand_sim', 'hand_sim', '--ros-args', '--params-file',
                       f'{ROOT_CONFIG}/hand_sim.yaml', *SIM_TOPICS)
    harness.start_node('joint_controller', 'joint_controller', '--ros-args', '--params-file',
                       f'{ROOT_CONFIG}/joint_controller.yaml')
    harness.start_node('glove_bridge', 'glove_bridge', '--ros-args', '--params-file',
                       f'{ROOT_CONFIG}/glove_bridge.yaml', '-r',
                       '/hand/reference:=/fuzz/glove_reference',
                       # A stale frame is only stale while streaming (after a hold, older
                       # stamps resume: a restarted glove); with the 0.2 s default a stall of
                       # the loaded machine between two frames of a burst made one a resume.
                       '-p', 'glove_timeout_s:=5.0')
    harness.diagnostics = harness.collect('/diagnostics', DiagnosticArray)  # type: ignore[attr-defined]
    wanted = ('hand_sim: commands', 'joint_controller: controller', 'glove_bridge: glove input')
    harness.wait_for('diagnostics of every node', lambda: all(
        _latest(harness.diagnostics, name) is not None for name in wanted), 40.0)  # type: ignore[attr-defined]
    yield harness
    for name in ('hand_sim', 'joint_controller', 'glove_bridge'):
        assert harness.processes[name].poll() is None, harness.log(name)
        assert harness.stop(name) == 0, harness.log(name)
        assert 'Traceback' not in harness.log(name), harness.log(name)


# -------------------------------------------------------------- hand_sim: motor commands
def command_items(data: st.DataObject, latest_stamp_ns: int) -> list[tuple[str, Any]]:
    """A batch of (expected outcome, message or bytes) for /hand/motor_current_command."""
    items: list[tuple[str, Any]] = []
    kinds = data.draw(st.lists(st.sampled_from([
        'accepted', 'empty', 'length_mismatch', 'duplicate_name', 'unknown_joint',
        'non_finite', 'stale_stamp', 'future_stamp', 'malformed']), min_size=4, max_size=30))
    for kind in kinds:
        names = data.draw(st.lists(st.sampled_from(JOINT_NAMES), min_size=1, max_size=12,
                                   unique=True))
        efforts = data.draw(st.lists(HUGE, min_size=len(names), max_size=len(names)))
        msg = JointState(name=names, effort=efforts)
        if kind == 'empty':
            msg = JointState(effort=efforts[:data.draw(st.integers(0, len(efforts)))])
        elif kind == 'length_mismatch':
            count = len(names)
            size = data.draw(st.integers(0, count + 3).filter(count.__ne__))
            msg.effort = data.draw(st.lists(HUGE, min_size=size, max_size=size))
        elif kind == 'duplicate_name':
            msg.name = [*names, data.draw(st.sampled_from(names))]
            msg.effort = [*efforts, 0.0]
        elif kind == 'unknown_joint':
            stranger = data.draw(NAME_TEXT.filter(lambda n: n not in JOINT_NAMES))
            msg.name = [*names, stranger]
            msg.effort = [*efforts, 0.0]
        elif kind == 'non_finite':
            msg.effort[data.draw(st.integers(0, len(names) - 1))] = data.draw(NON_FINITE)
        elif kind == 'stale_stamp':
            # An accepted command stamped with the newest state, then an older one.
            items.append(('accepted', _stamp(JointState(name=names, effort=efforts),
                                             latest_stamp_ns)))
            _stamp(msg, latest_stamp_ns - data.draw(st.integers(1, 10**9)))
        elif kind == 'future_stamp':
            # Ahead of any state hand_sim can have published when it takes the message.
            _stamp(msg, latest_stamp_ns + data.draw(st.integers(10**10, 10**17)))
        elif kind == 'malformed':
            msg = _truncated(msg, data.draw(st.floats(0.0, 0.99)))
        items.append((kind, msg))
    return items


@pytest.fixture(scope='module')
def sim_io(nodes: RosHarness) -> Iterator[tuple[Any, Any, Any]]:
    """hand_sim's two state streams (newest only) and a command publisher, kept for the module."""
    states = nodes.collect('/sim/joint_states', JointState, CONTROL_SUB_QOS)
    motors = nodes.collect('/sim/motor_states', JointState, CONTROL_SUB_QOS)
    publisher = nodes.node.create_publisher(JointState, '/sim/motor_current_command', STATE_QOS)
    # Discovery can match our writer before hand_sim's reader matches it, and what is sent in
    # between is lost: send 0 A until hand_sim has counted one.
    start = int(_settled(nodes, 'hand_sim: commands', 0.0)['accepted'])
    zero = JointState(name=['thumb_abd'], effort=[0.0])
    for _ in range(400):
        publisher.publish(zero)
        nodes.spin(0.05)
        latest = _latest(nodes.diagnostics, 'hand_sim: commands')  # type: ignore[attr-defined]
        if latest is not None and int(latest['accepted']) > start:
            break
    else:
        pytest.fail(f'hand_sim never took a command\n{nodes.logs()}')
    yield states, motors, publisher
    nodes.node.destroy_publisher(publisher)
    nodes.forget(states, motors)


@FUZZ
@given(data=st.data())
def test_fuzz_hand_sim_commands(nodes: RosHarness, sim_io: tuple[Any, Any, Any],
                                data: st.DataObject) -> None:
    harness = nodes
    states, motors, publisher = sim_io
    diagnostics = harness.diagnostics  # type: ignore[attr-defined]
    states.clear()
    harness.wait_for('hand_sim to subscribe', lambda: publisher.get_subscription_count()
                     >= 1 and bool(motors.messages) and bool(states.messages) and _latest(
                         diagnostics, 'hand_sim: commands') is not None)
    before = _settled(harness, 'hand_sim: commands')
    latest_ns = stamp_to_ns(motors.messages[-1].header.stamp)
    items = command_items(data, latest_ns)
    for _, msg in items:  # one burst: the subscription's depth 1000 keeps every sample
        publisher.publish(msg)
    expected = {f'rejected_{kind}': sum(k == kind for k, _ in items) for kind, _ in items
                if kind != 'accepted'}
    accepted = sum(kind == 'accepted' for kind, _ in items)
    total = int(before['accepted']) + int(before['rejected']) + len(items)
    after = _wait_counts(harness, diagnostics, 'hand_sim: commands', 'every command counted',
                         lambda v: int(v['accepted']) + int(v['rejected']) >= total)
    deltas = {key: int(after[key]) - int(before[key]) for key in after
              if key.startswith(('accepted', 'rejected_')) and key != 'rejected_recently'}
    sent = [(kind, getattr(msg, 'name', None), stamp_to_ns(msg.header.stamp)
             if hasattr(msg, 'header') else None) for kind, msg in items]
    assert deltas.pop('accepted') == accepted, (deltas, sent, latest_ns)
    for key, count in deltas.items():
        assert count == expected.get(key, 0), (key, deltas, sent, latest_ns)
    # Still stepping, and the hand stayed inside its limits with finite states throughout
    # (huge finite currents are accepted and saturate at the amplifier's 5 A).
    stamp_then = stamp_to_ns(states.messages[-1].header.stamp)
    harness.wait_for('a fresh state', lambda: stamp_to_ns(
        states.messages[-1].header.stamp) > stamp_then, 5.0)
    for msg in states.messages:
        values = np.array([msg.position, msg.velocity, msg.effort])
        assert np.isfinite(values).all()
        position = np.asarray(msg.position)[:len(JOINT_NAMES)]
        assert np.all(position >= LOWER_RAD - STOP_TOLERANCE_RAD), position
        assert np.all(position <= UPPER_RAD + STOP_TOLERANCE_RAD), position
    assert harness.processes['hand_sim'].poll() is None


# --------------------------------------------------- joint_controller: states and references
class ControllerProbe:
    """The test as the hand of a joint_controller: paired states in, commands out.

    Every round sends one or two messages and then asks the controller's parameter service
    (a round trip through its executor): the state subscriptions have depth 1, so a round's
    sample must be taken before the next one arrives, or it would be replaced unseen.
    """

    def __init__(self, harness: RosHarness) -> None:
        self.harness = harness
        node = harness.node
        self.joint_pub = node.create_publisher(JointState, '/hand/joint_states', STATE_QOS)
        self.motor_pub = node.create_publisher(JointState, '/hand/motor_states', STATE_QOS)
        self.reference_pub = node.create_publisher(JointTrajectory, '/hand/reference',
                                                   REFERENCE_QOS)
        self.commands = harness.collect('/hand/motor_current_command', JointState)
        self.states = harness.collect('/hand/controller/state', JointState)
        self.client = node.create_client(GetParameters, '/joint_controller/get_parameters')
        harness.wait_for('the controller', lambda: self.client.service_is_ready() and all(
            pub.get_subscription_count() >= 1
            for pub in (self.joint_pub, self.motor_pub, self.reference_pub)), 20.0)
        self.stamp_ns = time.time_ns()
        self.faulted: dict[int, int] = {}  # stamp: a joint whose input was not finite

    def next_stamp(self) -> int:
        self.stamp_ns += 1_000_000
        return self.stamp_ns

    def round_trip(self) -> None:
        request = GetParameters.Request()
        request.names = ['state_timeout']
        future = self.client.call_async(request)
        self.harness.wait_for('the controller to answer', future.done, 10.0)

    def close(self) -> None:
        node = self.harness.node
        for pub in (self.joint_pub, self.motor_pub, self.reference_pub):
            node.destroy_publisher(pub)
        node.destroy_client(self.client)
        self.harness.forget(self.commands, self.states)


def valid_states(stamp_ns: int, values: np.ndarray | None = None
                 ) -> tuple[JointState, JointState]:
    """A hand at rest (or at ``values`` [3, 12]) as hand_sim would publish it."""
    arrays = np.zeros((3, len(JOINT_NAMES))) if values is None else values
    joint = _stamp(JointState(name=[*JOINT_NAMES, *DIP_NAMES]), stamp_ns)
    pad = [0.0] * len(DIP_NAMES)
    joint.position = [*arrays[0].tolist(), *pad]
    joint.velocity = [*arrays[1].tolist(), *pad]
    joint.effort = [*arrays[2].tolist(), *pad]
    motor = _stamp(JointState(name=list(JOINT_NAMES), position=arrays[0].tolist(),
                              velocity=arrays[1].tolist(), effort=[0.0] * len(JOINT_NAMES)),
                   stamp_ns)
    return joint, motor


STATE_KINDS = ['valid', 'missing_joint', 'duplicate_name', 'unknown_name', 'length_mismatch',
               'malformed', 'non_finite', 'huge', 'stamp_back', 'stamp_future']
REFERENCE_KINDS = ['ref_accepted', 'ref_no_points', 'ref_no_names', 'ref_length_mismatch',
                   'ref_duplicate_name', 'ref_unknown_name', 'ref_non_finite', 'ref_out_of_range',
                   'ref_effort_out_of_range', 'ref_negative_time', 'ref_far_future']
#: The controller's rejection reason of each hostile kind; the others are accepted and handled
#: (a non-finite state faults that joint, stamps going back or jumping restart the laws).
REASON = {'missing_joint': 'missing_joint', 'duplicate_name': 'duplicate_name',
          'unknown_name': 'unknown_name', 'length_mismatch': 'length_mismatch',
          'malformed': 'malformed', 'ref_no_points': 'empty', 'ref_no_names': 'empty',
          'ref_length_mismatch': 'length_mismatch', 'ref_duplicate_name': 'duplicate_name',
          'ref_unknown_name': 'unknown_name', 'ref_non_finite': 'non_finite',
          'ref_out_of_range': 'out_of_range', 'ref_effort_out_of_range': 'out_of_range',
          'ref_negative_time': 'bad_time', 'ref_far_future': 'bad_time'}


def send_state_round(probe: ControllerProbe, data: st.DataObject, kind: str) -> int | None:
    """One state round of ``kind``; the stamp a command must answer (None: rejected)."""
    stamp = probe.next_stamp()
    arrays = None
    if kind == 'huge':
        arrays = np.array(data.draw(st.lists(HUGE, min_size=36, max_size=36))).reshape(3, 12)
    elif kind == 'stamp_back':
        stamp = probe.stamp_ns - data.draw(st.integers(2_000_000, 10**12))
    elif kind == 'stamp_future':
        stamp = probe.stamp_ns + data.draw(st.integers(10**8, 10**15))
        probe.stamp_ns = stamp  # later rounds go on from there, as after a hand_sim jump
    joint, motor = valid_states(stamp, arrays)
    hostile: Any = joint
    if kind == 'missing_joint':
        keep = data.draw(st.integers(0, len(JOINT_NAMES) - 1))
        hostile.name, hostile.position = hostile.name[:keep], hostile.position[:keep]
        hostile.velocity, hostile.effort = hostile.velocity[:keep], hostile.effort[:keep]
    elif kind == 'duplicate_name':
        hostile.name = [*hostile.name[:-1], data.draw(st.sampled_from(JOINT_NAMES))]
    elif kind == 'unknown_name':
        hostile.name = [*hostile.name[:-1], data.draw(NAME_TEXT.filter(
            lambda n: n not in JOINT_NAMES and n not in DIP_NAMES))]
    elif kind == 'length_mismatch':
        hostile.position = hostile.position[:data.draw(st.integers(0, len(joint.name) - 1))]
    elif kind == 'malformed':
        hostile = _truncated(joint, data.draw(st.floats(0.0, 0.99)))
    elif kind == 'non_finite':
        which = data.draw(st.integers(0, len(JOINT_NAMES) - 1))
        field = data.draw(st.sampled_from(['position', 'velocity', 'effort']))
        values = list(getattr(hostile, field))
        values[which] = data.draw(NON_FINITE)
        setattr(hostile, field, values)
        probe.faulted[stamp] = which
    # The hostile one on either topic; the other topic carries the valid half of the pair.
    if data.draw(st.booleans()) and kind not in ('malformed',):
        probe.motor_pub.publish(motor)
        probe.round_trip()
        probe.joint_pub.publish(hostile)
    else:
        probe.joint_pub.publish(hostile)
        probe.round_trip()
        probe.motor_pub.publish(motor)
    probe.round_trip()
    return None if kind in REASON else stamp


def reference_message(data: st.DataObject, kind: str, latest_ns: int) -> JointTrajectory:
    """A /hand/reference message of ``kind`` (without its ``ref_`` prefix)."""
    names = data.draw(st.lists(st.sampled_from(JOINT_NAMES), min_size=1, max_size=12,
                               unique=True))
    index = [JOINT_NAMES.index(name) for name in names]
    positions = [data.draw(st.floats(float(LOWER_RAD[i]), float(UPPER_RAD[i]))) for i in index]
    point = JointTrajectoryPoint(positions=positions,
                                 time_from_start=Duration(sec=0, nanosec=data.draw(
                                     st.integers(1_000_000, 500_000_000))))
    msg = JointTrajectory(joint_names=names, points=[point])
    if kind == 'no_points':
        msg.points = []
    elif kind == 'no_names':
        msg.joint_names = []
    elif kind == 'length_mismatch':
        point.velocities = [0.0] * (len(names) + data.draw(st.integers(1, 3)))
    elif kind == 'duplicate_name':
        msg.joint_names = [*names, names[0]]
        point.positions = [*positions, positions[0]]
    elif kind == 'unknown_name':
        msg.joint_names = [*names, data.draw(NAME_TEXT.filter(
            lambda n: n not in JOINT_NAMES and n not in DIP_NAMES))]
        point.positions = [*positions, 0.0]
    elif kind == 'non_finite':
        field = data.draw(st.sampled_from(['positions', 'velocities', 'accelerations',
                                           'effort']))
        values = [0.0] * len(names) if field != 'positions' else list(positions)
        values[data.draw(st.integers(0, len(names) - 1))] = data.draw(NON_FINITE)
        setattr(point, field, values)
    elif kind == 'out_of_range':
        which = data.draw(st.integers(0, len(names) - 1))
        beyond = data.draw(st.floats(0.01, 1e300))
        positions[which] = float(UPPER_RAD[index[which]]) + beyond if data.draw(
            st.booleans()) else float(LOWER_RAD[index[which]]) - beyond
        point.positions = positions
    elif kind == 'effort_out_of_range':
        point.effort = [data.draw(st.floats(1.001, 1e300)) * data.draw(st.sampled_from(
            [-1.0, 1.0])) for _ in names]
    elif kind == 'negative_time':
        point.time_from_start = Duration(sec=-data.draw(st.integers(1, 2**31 - 1)))
    elif kind == 'far_future':
        _stamp(msg, latest_ns + data.draw(st.integers(3601 * 10**9, 10**18)))
    return msg


@pytest.fixture(scope='module')
def probe(nodes: RosHarness) -> Iterator[ControllerProbe]:
    probe = ControllerProbe(nodes)
    for _ in range(400):  # until answered: discovery may match our writers first
        joint, motor = valid_states(probe.next_stamp())
        probe.joint_pub.publish(joint)
        probe.motor_pub.publish(motor)
        probe.round_trip()
        if nodes.spin(0.05, lambda: bool(probe.commands.messages)):
            break
    else:
        pytest.fail(f'the controller never answered\n{nodes.logs()}')
    yield probe
    probe.close()


@FUZZ
@given(data=st.data())
def test_fuzz_joint_controller_states_and_references(nodes: RosHarness, probe: ControllerProbe,
                                                     data: st.DataObject) -> None:
    harness = nodes
    diagnostics = harness.diagnostics  # type: ignore[attr-defined]
    status = 'joint_controller: controller'
    before = _settled(harness, status)
    probe.commands.clear()
    probe.states.clear()
    kinds = data.draw(st.lists(st.sampled_from(STATE_KINDS + REFERENCE_KINDS),
                               min_size=3, max_size=12))
    answered: list[int] = []
    probe.faulted.clear()
    expected: dict[str, int] = {}
    for kind in kinds:
        if kind in STATE_KINDS:
            stamp = send_state_round(probe, data, kind)
            if stamp is not None:
                answered.append(stamp)
        else:
            probe.reference_pub.publish(reference_message(data, kind.removeprefix('ref_'),
                                                                probe.stamp_ns))
            probe.round_trip()
        if kind in REASON:
            expected[REASON[kind]] = expected.get(REASON[kind], 0) + 1
    # A valid pair last: the controller still answers.
    final = probe.next_stamp()
    joint, motor = valid_states(final)
    probe.joint_pub.publish(joint)
    probe.motor_pub.publish(motor)
    answered.append(final)
    harness.wait_for('the last command', lambda: any(
        stamp_to_ns(m.header.stamp) == final for m in probe.commands.messages), 10.0)
    rejected_before = _counters(before)
    total = sum(rejected_before.values()) + sum(expected.values())
    after = _wait_counts(harness, diagnostics, status, 'the rejections counted', lambda v: sum(
        _counters(v).values()) >= total and int(v['cycles']) >= int(before['cycles']) + 1)
    for key, count in _counters(after).items():
        if key == 'rejected_parameter_changes':
            continue
        assert count - rejected_before.get(key, 0) == expected.get(
            key.removeprefix('rejected_'), 0), (key, kinds, after)
    # Every command: finite and within the current limit; rejected states got none.
    stamps = [stamp_to_ns(m.header.stamp) for m in probe.commands.messages]
    assert set(stamps) <= set(answered), (stamps, answered, kinds)
    for msg in probe.commands.messages:
        effort = np.asarray(msg.effort)
        assert list(msg.name) == list(JOINT_NAMES)
        assert np.isfinite(effort).all() and np.all(np.abs(effort) <= CURRENT_LIMIT_A), effort
        which = probe.faulted.get(stamp_to_ns(msg.header.stamp))
        if which is not None:  # a non-finite input faults that joint: exactly 0 A
            assert effort[which] == 0.0, (which, effort)
    # The controller state (mode, θ_d, θ̇_d, τ_d, s, u per joint) is finite too, faults included.
    for msg in probe.states.messages:
        assert np.isfinite(np.asarray(msg.position)).all(), msg.position
    assert harness.processes['joint_controller'].poll() is None


# ------------------------------------------------------------------- glove_bridge: frames
PROFILE = load_profile(f'{ROOT_CONFIG}/glove_profiles/cyberglove_22.yaml')
SENSORS = list(PROFILE.sensor_names)
GLOVE_KINDS = ['accepted', 'length_mismatch', 'duplicate_name', 'unknown_sensor',
               'missing_sensor', 'non_finite', 'out_of_range', 'stale_stamp', 'future_stamp']


def glove_items(data: st.DataObject, start_ns: int) -> list[tuple[str, JointState]]:
    """A batch of glove frames: every stamp fresh (send time), hostile ones by kind."""
    flat = PROFILE.pose('flat')
    fist = PROFILE.pose('fist')
    lows = np.array([sensor.lower for sensor in PROFILE.sensors])
    highs = np.array([sensor.upper for sensor in PROFILE.sensors])
    items: list[tuple[str, JointState]] = []
    stamp = start_ns
    kinds = data.draw(st.lists(st.sampled_from(GLOVE_KINDS), min_size=4, max_size=30))
    for kind in kinds:
        stamp += 1_000_000
        mix = data.draw(st.floats(0.0, 1.0))
        values = [float(v) for v in (1.0 - mix) * np.asarray(flat) + mix * np.asarray(fist)]
        msg = _stamp(JointState(name=list(SENSORS), position=values), stamp)
        if kind == 'length_mismatch':
            field = data.draw(st.sampled_from(['position', 'velocity', 'effort']))
            size = data.draw(st.integers(1, len(SENSORS) + 3).filter(
                lambda n: n != len(SENSORS)))
            setattr(msg, field, [0.0] * size)
        elif kind == 'duplicate_name':
            msg.name = [*SENSORS[:-1], data.draw(st.sampled_from(SENSORS[:-1]))]
        elif kind == 'unknown_sensor':
            msg.name = [*SENSORS[:-1], data.draw(NAME_TEXT.filter(lambda n: n not in SENSORS))]
        elif kind == 'missing_sensor':
            keep = data.draw(st.integers(0, len(SENSORS) - 1))
            msg.name, msg.position = msg.name[:keep], msg.position[:keep]
        elif kind == 'non_finite':
            values[data.draw(st.integers(0, len(SENSORS) - 1))] = data.draw(NON_FINITE)
            msg.position = values
        elif kind == 'out_of_range':
            which = data.draw(st.integers(0, len(SENSORS) - 1))
            beyond = data.draw(st.floats(1e-3, 1e300))
            values[which] = float(highs[which] + beyond if data.draw(st.booleans())
                                  else lows[which] - beyond)
            msg.position = values
        elif kind == 'stale_stamp':
            # after an accepted frame, one stamped at or before it
            items.append(('accepted', msg))
            msg = _stamp(JointState(name=list(SENSORS), position=values),
                         stamp - data.draw(st.integers(0, 10**9)))
        elif kind == 'future_stamp':
            msg = _stamp(msg, stamp + data.draw(st.integers(5 * 10**9, 10**17)))
        items.append((kind, msg))
    return items


@pytest.fixture(scope='module')
def glove_io(nodes: RosHarness) -> Iterator[tuple[Any, Any]]:
    """The bridge's references and a glove publisher, kept for the module."""
    references = nodes.collect('/fuzz/glove_reference', JointTrajectory)
    glove = nodes.node.create_publisher(JointState, '/glove/joint_states', STATE_QOS)
    flat = [float(v) for v in PROFILE.pose('flat')]
    for _ in range(400):  # until the bridge answers: discovery may match our writer first
        glove.publish(_stamp(JointState(name=list(SENSORS), position=flat), time.time_ns()))
        if nodes.spin(0.05, lambda: bool(references.messages)):
            break
    else:
        pytest.fail(f'the bridge never answered\n{nodes.logs()}')
    yield references, glove
    nodes.node.destroy_publisher(glove)
    nodes.forget(references)


@FUZZ
@given(data=st.data())
def test_fuzz_glove_bridge_frames(nodes: RosHarness, glove_io: tuple[Any, Any],
                                  data: st.DataObject) -> None:
    harness = nodes
    diagnostics = harness.diagnostics  # type: ignore[attr-defined]
    references, glove = glove_io
    references.clear()
    status = 'glove_bridge: glove input'
    before = _settled(harness, status)
    items = glove_items(data, time.time_ns())
    for _, msg in items:  # one burst (depth 1000)
        glove.publish(msg)
    received = int(before['frames_received']) + len(items)
    after = _wait_counts(harness, diagnostics, status, 'every frame counted',
                         lambda v: int(v['frames_received']) >= received)
    accepted = sum(kind == 'accepted' for kind, _ in items)
    assert int(after['frames_accepted']) - int(before['frames_accepted']) == accepted
    for reason in GLOVE_KINDS[1:]:
        count = sum(kind == reason for kind, _ in items)
        key = f'rejected_{reason}'
        assert int(after[key]) - int(before[key]) == count, (reason, items, after)
    # Every reference the bridge published: 12 joints, finite, inside the joint limits.
    if accepted:
        harness.wait_for('the references', lambda: bool(references.messages), 5.0)
    for msg in references.messages:
        assert list(msg.joint_names) == list(JOINT_NAMES)
        point = msg.points[-1]
        positions = np.asarray(point.positions)
        arrays = np.array([point.positions, point.velocities, point.accelerations])
        assert np.isfinite(arrays).all()
        assert np.all(positions >= LOWER_RAD) and np.all(positions <= UPPER_RAD), positions
    assert harness.processes['glove_bridge'].poll() is None


# ------------------------------------------------- runtime parameter changes (services)
RUNTIME_CASES: dict[str, list[tuple[dict[str, Any], str]]] = {
    'hand_sim': [
        ({'command_timeout': -1.0}, "'command_timeout' = -1.0 is out of range (0, 10] s"),
        ({'command_timeout': 'soon'}, "'command_timeout' must be a number"),
        ({'initial_positions': [0.0, 1.0]}, 'one angle per joint (12), got 2'),
        ({'publish_rate': 500.0}, 'read-only'),
    ],
    'joint_controller': [
        ({'smc.c2': 100.0}, 'condition (17) c2 >= 2·sqrt(c1) violated'),
        ({'smc.c2': 8000.0}, 'condition (18) c2 < B_m/J_m + R_m/L_m violated'),
        ({'smc.c1': 22500.0, 'smc.c2': 100.0}, 'condition (17)'),  # atomically: none applied
        ({'state_timeout': -1.0}, "'state_timeout' must be a positive number of seconds"),
        ({'joints': ['index_pip']}, 'joints cannot change at runtime'),
        # rclpy checks the declared type before any callback; its reason names no key
        ({'current_limit_a': 'fast'}, "Wrong parameter type, expected 'Type.DOUBLE'"),
    ],
    'glove_bridge': [
        ({'filter_cutoff_hz': 70.0}, 'filter_cutoff_hz'),
        ({'filter_order': 3}, 'filter_order'),
        ({'profile_file': 'other.yaml'}, 'read-only'),
    ],
}


@pytest.mark.parametrize('node', list(RUNTIME_CASES))
def test_bad_runtime_parameter_changes_are_rejected_and_change_nothing(
        nodes: RosHarness, node: str) -> None:
    harness = nodes
    cases = RUNTIME_CASES[node]
    names = sorted({name for changes, _ in cases for name in changes})
    before = harness.get_parameters(node, names)
    for changes, reason in cases:
        (result,) = harness.set_parameters(node, changes)
        assert not result.successful, (changes, result.reason)
        assert reason in result.reason, (changes, result.reason)
    assert harness.get_parameters(node, names) == before
    assert harness.processes[node].poll() is None, harness.log(node)
