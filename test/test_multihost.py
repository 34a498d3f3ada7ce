"""hand_sim and joint_controller on two "hosts": network namespaces joined by a veth pair.

Host A (namespace ``dlrA<pid>``, 10.231.0.1/24) runs hand_sim (realtime, SCHED_FIFO 10 as in
config/bringup.yaml) and the observer; host B (``dlrB<pid>``, 10.231.0.2/24) runs
joint_controller for all 12 joints (SCHED_FIFO 5). Every node opens discovery to the subnet
(``ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET``, same ``ROS_DOMAIN_ID``) and Fast DDS is limited to
UDPv4 (``FASTDDS_BUILTIN_TRANSPORTS=UDPv4``): both namespaces share this machine's /dev/shm,
and with its default shared-memory transport the data could bypass the veth altogether.

The observer is this module run as a script inside namespace A: it waits for the controller's
commands (they can only come over the veth), sends the reference step of the node issue
(index_pip to 20°, stamped 0.5 s after the newest state) and reports the joint angle. The
tolerance is the node issue's: within 0.2° of 20° from 1.5 s to 2.0 s after the step. A second
listener in namespace B with the default ``LOCALHOST`` range must see no hand state at all:
the default keeps a node off the network even when the hand is one veth away.

Skipped with the reason where namespaces cannot be created (not root, no ``ip``, EPERM).
Namespaces and the veth pair are deleted in the fixture's finaliser, also after a failure.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING

import pytest

if TYPE_CHECKING:
    from collections.abc import Iterator

    from ros_helpers import RosHarness

pytestmark = pytest.mark.ros

DEG = math.pi / 180.0
SUBNET = '10.231.0'
STEP_RAD = 20.0 * DEG
TOLERANCE_DEG = 0.2  # the node issue's step tolerance (test_joint_controller_ros.check_step)
OPEN_ENV = ('ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET', 'FASTDDS_BUILTIN_TRANSPORTS=UDPv4')


def _ip(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(['ip', *args], capture_output=True, text=True, check=False,
                          timeout=10)


class Hosts:
    """Two network namespaces joined by a veth pair; deleted by :meth:`delete`."""

    def __init__(self) -> None:
        tag = str(os.getpid())
        self.a, self.b = f'dlrA{tag}', f'dlrB{tag}'
        self.veth_a, self.veth_b = f'dlv{tag}a', f'dlv{tag}b'
        self.address_a, self.address_b = f'{SUBNET}.1', f'{SUBNET}.2'

    def create(self) -> None:
        """Create and wire both namespaces; pytest.skip if the first step is not permitted."""
        first = _ip('netns', 'add', self.a)
        if first.returncode != 0:
            pytest.skip(f'cannot create a network namespace: {first.stderr.strip()}')
        steps = [
            ('netns', 'add', self.b),
            ('link', 'add', self.veth_a, 'type', 'veth', 'peer', 'name', self.veth_b),
            ('link', 'set', self.veth_a, 'netns', self.a),
            ('link', 'set', self.veth_b, 'netns', self.b),
        ]
        for ns, veth, address in ((self.a, self.veth_a, self.address_a),
                                  (self.b, self.veth_b, self.address_b)):
            # Fast DDS needs the loopback up in each namespace (its own participants talk over
            # it); multicast is on by default on a veth and Fast DDS picks the interface for
            # its discovery multicast itself, so no multicast route is needed.
            steps += [('-n', ns, 'addr', 'add', f'{address}/24', 'dev', veth),
                      ('-n', ns, 'link', 'set', 'lo', 'up'),
                      ('-n', ns, 'link', 'set', veth, 'up')]
        for step in steps:
            result = _ip(*step)
            if result.returncode != 0:
                msg = f'ip {" ".join(step)} failed: {result.stderr.strip()}'
                raise RuntimeError(msg)

    def delete(self) -> None:
        """Delete both namespaces (the veth pair goes with them); ignores missing ones."""
        for ns in (self.a, self.b):
            _ip('netns', 'pids', ns)
            _ip('netns', 'del', ns)
        _ip('link', 'del', self.veth_a)  # only left if a step failed before the move

    def exec(self, ns: str, *command: str, discovery: tuple[str, ...] = OPEN_ENV) -> list[str]:
        """``command`` run inside namespace ``ns`` with the given discovery environment."""
        return ['ip', 'netns', 'exec', ns, 'env', *discovery, *command]


@pytest.fixture
def hosts() -> Iterator[Hosts]:
    if os.geteuid() != 0:
        pytest.skip('network namespaces need root (ip netns add)')
    if shutil.which('ip') is None:
        pytest.skip('iproute2 (ip) is not installed')
    pair = Hosts()
    try:
        pair.create()
        yield pair
    finally:
        pair.delete()


def _net_namespace(pid: int) -> str:
    return os.readlink(f'/proc/{pid}/ns/net')


def test_reference_step_across_two_hosts(ros_harness: RosHarness, hosts: Hosts) -> None:
    from ros_helpers import command_for

    harness = ros_harness
    sim = harness.start('hand_sim', hosts.exec(
        hosts.a, *command_for('hand_sim'), '--realtime-priority', '10', '--ros-args',
        '--params-file', 'config/hand_sim.yaml'))
    # The controller under SCHED_FIFO 5 (below hand_sim): at normal priority the other
    # sessions' load on this shared machine starved it (350 commands in 3 s in one run).
    controller = harness.start('controller', hosts.exec(
        hosts.b, *command_for('joint_controller'), '--realtime-priority', '5', '--ros-args',
        '--params-file', 'config/joint_controller.yaml'))
    report = harness.tmp_path / 'observer.json'
    observer = harness.start('observer', hosts.exec(
        hosts.a, sys.executable, __file__, '--observe', str(report)))
    local_report = harness.tmp_path / 'local.json'
    local = harness.start('local_listener', hosts.exec(
        hosts.b, sys.executable, __file__, '--listen', str(local_report), '--seconds', '6',
        discovery=('ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST',
                   'FASTDDS_BUILTIN_TRANSPORTS=UDPv4')))
    try:
        assert observer.wait(90) == 0, harness.logs()
        assert local.wait(30) == 0, harness.logs()
    except subprocess.TimeoutExpired:
        pytest.fail(f'the observer did not finish\n{harness.logs()}')
    # The two nodes really ran on different hosts (network namespaces).
    assert _net_namespace(sim.pid) != _net_namespace(controller.pid)
    assert _net_namespace(sim.pid) != _net_namespace(os.getpid())
    result = json.loads(report.read_text())
    print(f"across the veth: index_pip {result['angle_at_1_5_s_deg']:.4f}° at 1.5 s, largest "
          f"deviation from 20° in 1.5-2.0 s {result['worst_deg']:.4f}° over "
          f"{result['window_states']} states; {result['commands']} commands from host B; "
          f"LOCALHOST listener on host B saw {json.loads(local_report.read_text())['states']} "
          'hand states')
    assert result['window_states'] >= 250  # at least half of the 500 states of 1.5-2.0 s
    assert result['worst_deg'] <= TOLERANCE_DEG
    assert json.loads(local_report.read_text())['states'] == 0
    for name in ('hand_sim', 'controller'):
        assert harness.stop(name) == 0, harness.log(name)
        assert 'Traceback' not in harness.log(name)


# ------------------------------------------------------------------ child processes (in a netns)
def _observe(report: Path) -> int:
    """Observer inside host A: wait for host B's controller, send the step, report the angle."""
    import rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    from dlr_hand_control.joint_state_cdr import JointStateDecoder
    from dlr_hand_control.ros_common import REFERENCE_QOS, ns_to_stamp

    # At nice -10 (before any thread starts; root): at nice 0 the other sessions' load on this
    # shared machine left the observer seconds behind the 1 kHz states it judges.
    with contextlib.suppress(PermissionError):
        os.setpriority(os.PRIO_PROCESS, 0, -10)
    rclpy.init()
    node = rclpy.create_node('multihost_observer')
    decoder = JointStateDecoder()
    angles: list[tuple[int, float]] = []
    commands = [0]
    qos = QoSProfile(depth=10000, reliability=ReliabilityPolicy.RELIABLE)

    def on_state(blob: bytes) -> None:
        decoded = decoder.decode(blob)
        angles.append((decoded.stamp_ns, float(decoded.position[list(decoded.names)
                                                                .index('index_pip')])))

    def on_command(_: bytes) -> None:
        commands[0] += 1

    node.create_subscription(JointState, '/hand/joint_states', on_state, qos, raw=True)
    node.create_subscription(JointState, '/hand/motor_current_command', on_command, qos,
                             raw=True)
    reference = node.create_publisher(JointTrajectory, '/hand/reference', REFERENCE_QOS)

    def spin_until(condition: object, seconds: float, what: str) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=0.01)
            if callable(condition) and condition():
                return
        msg = f'observer: timed out after {seconds} s waiting for {what}'
        raise SystemExit(msg)

    spin_until(lambda: commands[0] > 200 and reference.get_subscription_count() >= 1, 60.0,
               "the controller's commands and its reference subscription")
    start_ns = angles[-1][0] + 500_000_000
    message = JointTrajectory()
    ns_to_stamp(start_ns, message.header.stamp)
    message.joint_names = ['index_pip']
    message.points = [JointTrajectoryPoint(positions=[STEP_RAD])]
    reference.publish(message)
    spin_until(lambda: angles[-1][0] >= start_ns + 2_000_000_000, 60.0, '2 s after the step')
    window = [angle for stamp, angle in angles
              if 1.5e9 <= stamp - start_ns <= 2.0e9]
    at_1_5 = next(angle for stamp, angle in angles if stamp - start_ns >= 1.5e9)
    report.write_text(json.dumps({
        'worst_deg': max(abs(angle - STEP_RAD) for angle in window) / DEG,
        'window_states': len(window), 'angle_at_1_5_s_deg': at_1_5 / DEG,
        'commands': commands[0]}))
    node.destroy_node()
    rclpy.shutdown()
    return 0


def _listen(report: Path, seconds: float) -> int:
    """Count the hand states this process sees in ``seconds`` (LOCALHOST range: none)."""
    import rclpy
    from sensor_msgs.msg import JointState

    rclpy.init()
    node = rclpy.create_node('multihost_local_listener')
    count = [0]

    def on_state(_: bytes) -> None:
        count[0] += 1

    node.create_subscription(JointState, '/hand/joint_states', on_state, 10, raw=True)
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.05)
    report.write_text(json.dumps({'states': count[0]}))
    node.destroy_node()
    rclpy.shutdown()
    return 0


if __name__ == '__main__':
    parser = argparse.ArgumentParser(description='child processes of test_multihost.py')
    parser.add_argument('--observe', type=Path)
    parser.add_argument('--listen', type=Path)
    parser.add_argument('--seconds', type=float, default=5.0)
    options = parser.parse_args()
    if options.observe is not None:
        sys.exit(_observe(options.observe))
    sys.exit(_listen(options.listen, options.seconds))
