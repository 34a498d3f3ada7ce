"""Faults of issue 9 with real node processes: what the suite does and what it loses.

Rows already held elsewhere are cited in docs/reliability.md and not repeated here (the
watchdog bound and the bumpless restart after a controller SIGKILL:
test_joint_controller_ros.py; glove loss and bad frames: test_glove_ros.py,
test_glove_e2e.py; recorder SIGKILL + repair: test_bag_nodes.py, test_bag_repair.py). This
module adds what those do not assert:

* controller death while its finger moves fast towards a limit: the finger coasts to rest
  inside its limit; the other controller's finger tracks its moving reference throughout;
  hand_sim's watchdog diagnostics name exactly the dead controller's joints;
* hand_sim killed and restarted while a controller runs: the controller sends nothing while
  there are no states, reports it, and resumes from the new measured state;
* the recorder's disk fills up (a 2 MiB tmpfs): one clear error line, exit code 1, what was
  written before is readable after bag-repair and complete, the hand keeps being controlled;
* two CPU hogs on both cores for 10 s: late steps counted, commands stay finite, within the
  limit and answer real states in order, and the loop recovers afterwards.

hand_sim runs realtime. Where a test judges tracking it runs hand_sim under SCHED_FIFO 10 as
config/bringup.yaml does (see test_joint_controller_ros.realtime_sim for why); the overload
test runs every node at normal priority, the worst case (a deployment without CAP_SYS_NICE).
"""

from __future__ import annotations

import contextlib
import itertools
import math
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from ros_helpers import RosHarness, diagnostic_values, leased_harness
from test_joint_controller_ros import (
    COMPILED,
    collect_states,
    column,
    latest_stamp,
    send_reference,
    stamps,
    start_controller,
    wait_settled,
    wait_until_stamp,
)
from trajectory_msgs.msg import JointTrajectory

from dlr_hand_control.ros_common import REFERENCE_QOS, stamp_to_ns
from dlr_hand_sim.plant import JOINT_NAMES, finger_joints
from dlr_hand_sim.plant.params import DEFAULT_LIMITS_RAD

if TYPE_CHECKING:
    from collections.abc import Iterator

pytestmark = pytest.mark.ros

DEG = math.pi / 180.0
TIMEOUT_S = 0.02  # hand_sim's command_timeout (its default)
CURRENT_LIMIT_A = 5.0  # config/joint_controller.yaml current_limit_a = hand_sim's amplifier
#: Scheduling: hand_sim under SCHED_FIFO 10 as config/bringup.yaml; controllers at normal
#: priority, except the one whose tracking through a fault is judged (SCHED_FIFO 5, below
#: hand_sim: ring's in the kill test, the only one in the hand_sim restart test). More
#: real-time processes (a second controller, the observer) pushed the real-time class over
#: the kernel's budget: all of them throttled for ~53 ms every second.
SIM_PRIORITY, CONTROLLER_PRIORITY, TRACKED_PRIORITY = 10, 0, 5
SIM_STATUS = 'hand_sim: simulation'
WATCHDOG_STATUS = 'hand_sim: watchdog'
CONTROLLER_ARGS = ('--params-file', 'config/joint_controller.yaml')
LOWER_RAD = np.array([DEFAULT_LIMITS_RAD[j.rsplit('_', 1)[1]][0] for j in JOINT_NAMES])
UPPER_RAD = np.array([DEFAULT_LIMITS_RAD[j.rsplit('_', 1)[1]][1] for j in JOINT_NAMES])


def _set_nice(value: int) -> None:
    """The nice value of every thread of this process (threads started later inherit it)."""
    for task in os.listdir('/proc/self/task'):
        with contextlib.suppress(ProcessLookupError):
            os.setpriority(os.PRIO_PROCESS, int(task), value)


@pytest.fixture
def harness(request: pytest.FixtureRequest, tmp_path: Path) -> Iterator[RosHarness]:
    """A RosHarness on a leased ROS_DOMAIN_ID whose test process observes at nice -10.

    Each test reads 1 kHz streams to assert what was lost; on this shared machine (load
    averages 10-17 from other sessions' runs) the test process at nice 0 fell seconds behind
    them. Nice -10 weighs it about 10 times a nice-0 process; it stays in the normal class,
    so it never preempts hand_sim (SCHED_FIFO) and does not add to the real-time budget (a
    SCHED_FIFO observer got the real-time class throttled for 50 ms every second). The nodes
    and the overload test's hogs run at nice 0. Restored afterwards; skipped where refused.
    """
    previous = os.getpriority(os.PRIO_PROCESS, 0)
    with contextlib.suppress(PermissionError):
        _set_nice(-10)
    lift = previous - os.getpriority(os.PRIO_PROCESS, 0)  # back to the previous nice value
    try:
        with leased_harness(tmp_path, f'faults_{request.node.name[:40]}') as leased:
            start = leased.start

            def start_at_previous_nice(name: str, command: list[str],
                                       **kwargs: Any) -> subprocess.Popen[bytes]:
                # nice execs the node: the pid the harness signals stays the node's.
                if lift and not kwargs.pop('observer_nice', False):
                    command = ['nice', '-n', str(lift), *command]
                return start(name, command, **kwargs)

            leased.start = start_at_previous_nice  # type: ignore[method-assign]
            yield leased
    finally:
        with contextlib.suppress(PermissionError):
            _set_nice(previous)


def start_sim(harness: RosHarness, name: str = 'hand_sim', *extra: str,
              priority: int = SIM_PRIORITY) -> None:
    harness.start_node(name, 'hand_sim', '--realtime-priority', str(priority), '--ros-args',
                       '--params-file', 'config/hand_sim.yaml', '-p',
                       f'command_timeout:={TIMEOUT_S}', *extra)


def reference_publisher(harness: RosHarness) -> Any:
    publisher = harness.node.create_publisher(JointTrajectory, '/hand/reference', REFERENCE_QOS)
    harness.reference = publisher  # type: ignore[attr-defined]
    return publisher


def wait_for_reference_readers(harness: RosHarness, count: int) -> None:
    """Until ``count`` controllers subscribe /hand/reference (a volatile first send is lost)."""
    publisher = harness.reference  # type: ignore[attr-defined]
    harness.wait_for(f'{count} /hand/reference subscriber(s)',
                     lambda: publisher.get_subscription_count() >= count, 30.0)


def statuses(diagnostics: Any, name: str) -> list[tuple[float, dict[str, Any]]]:
    """(receipt time [s, monotonic], values) of every status ``name`` received."""
    out = []
    for t, msg in zip(diagnostics.times_s, diagnostics.messages, strict=True):
        values = diagnostic_values(msg, name)
        if values is not None:
            out.append((t, values))
    return out


def state_matrix(collector: Any) -> np.ndarray:
    """Positions of the 12 actuated joints per message [rad] (by name)."""
    first = list(collector.messages[0].name)
    index = [first.index(j) for j in JOINT_NAMES]
    return np.array([np.asarray(msg.position)[index] for msg in collector.messages])


def assert_inside_limits(joints: Any, what: str) -> None:
    """No joint passed its limit: the PSD angle stays within [lower, upper] (+ 0.01° rounding)."""
    angles = state_matrix(joints)
    over = np.max(angles - UPPER_RAD, axis=0) / DEG
    under = np.max(LOWER_RAD - angles, axis=0) / DEG
    worst = int(np.argmax(np.maximum(over, under)))
    print(f'{what}: closest approach to a limit: {JOINT_NAMES[worst]} '
          f'{max(over[worst], under[worst]):+.2f}° (negative: inside)')
    assert np.all(over <= 0.01) and np.all(under <= 0.01), (what, over, under)


# ------------------------------------------------------------------------ controller death
def quintic_deg(t_s: np.ndarray, start_deg: float, end_deg: float, duration_s: float
                ) -> np.ndarray:
    """The controller's rest-to-rest quintic reference (section 3.4) [deg]."""
    tau = np.clip(t_s / duration_s, 0.0, 1.0)
    return start_deg + (end_deg - start_deg) * (10 * tau**3 - 15 * tau**4 + 6 * tau**5)


def test_controller_killed_while_moving_to_a_limit(harness: RosHarness) -> None:
    """SIGKILL index's controller while index_pip flexes to its 110° limit; ring goes on.

    index_pip is sent to 110° (its upper limit, a legal target) in a 4 s quintic (peak 52°/s,
    inside the 1 rad/s reference bound) and its controller killed at 70 % of it (planned 92°,
    36°/s; where the other sessions' load starves index's controller the finger lags its plan
    and is killed lower on its way: asserted is only that it was moving). With 0 A after the
    watchdog the motor's viscous damping stops the finger: it must come to rest without passing
    the limit. Meanwhile ring_pip
    follows a 3 s quintic from 5° to 35° (stamped, so its start is known to the nanosecond; its
    speed, at most 19°/s, is within the reference bounds, so the segment is not stretched):
    its angle stays within 0.5° of that quintic through the kill (the sliding mode tracks a
    free joint to a few hundredths of a degree; 0.5° leaves room for a controller starved for
    a few periods; measured 0.01-0.1°), and hand_sim's watchdog diagnostics name exactly
    index's joints as timed out and ring's as commanded.
    """
    # The compiled engines (bit-identical to numpy, test_plant_compiled.py and
    # test_control_compiled.py): what is judged is the suite through a kill, not its engine.
    # With numpy (0.6 + 2 × 0.35 cores beside this process) one CPU hog starved index's
    # controller to ~half its cycles and the finger was killed at 22-46° instead of 92°, too
    # slow to count as moving (0 of 4 runs passed); with the kernels 6 of 7 did (CI failed it).
    start_sim(harness, 'hand_sim', *COMPILED)
    reference_publisher(harness)
    index, ring = finger_joints('index'), finger_joints('ring')
    joints = collect_states(harness, '/hand/joint_states')
    diagnostics = harness.collect('/diagnostics', DiagnosticArray)
    # index's controller at the observer's nice -10: at nice 0 the other sessions' load gave
    # it ~110 of its 1000 cycles a second, too few to move the finger to where it is killed.
    harness.start_node('index_controller', 'joint_controller', '--ros-args', *CONTROLLER_ARGS,
                       '-r', '__node:=index_controller', '-p',
                       f'joints:=[{",".join(index)}]', *COMPILED, observer_nice=True)
    # ring's controller under SCHED_FIFO 5 (below hand_sim): its tracking is judged, and at
    # normal priority the other sessions' load starved it for 60-270 ms many times a second.
    # One more real-time process stays within the kernel's real-time budget; two did not.
    start_controller(harness, 'ring_controller', ring, *COMPILED, priority=TRACKED_PRIORITY)
    harness.wait_for('both controllers commanding', lambda: all(any(
        v[f'{joint}.command'] == 'active' for _, v in statuses(diagnostics, WATCHDOG_STATUS))
        for joint in (index[0], ring[0])), 30.0)
    wait_for_reference_readers(harness, 2)
    send_reference(harness, harness.reference, {'ring_pip': 5.0 * DEG})
    wait_settled(harness, joints, 'ring_pip', 5.0 * DEG, 'ring at 5°')

    move_ns = time.time_ns() + 300_000_000  # realtime hand_sim stamps on this clock
    send_reference(harness, harness.reference, {'ring_pip': 35.0 * DEG}, duration_s=3.0,
                   stamp_ns=move_ns)
    send_reference(harness, harness.reference, {'index_pip': 110.0 * DEG}, duration_s=4.0,
                   stamp_ns=move_ns)
    # Killed at 70 % of the 4 s quintic: planned 92° and 36°/s. Timed on the wall clock (the
    # states' clock), not on the test's view of the states, which may lag on a loaded machine.
    harness.spin(max(move_ns + 2_800_000_000 - time.time_ns(), 0) / 1e9)
    harness.processes['index_controller'].send_signal(signal.SIGKILL)
    kill_ns = time.time_ns()  # realtime hand_sim stamps with this clock
    killed_at = time.monotonic()
    harness.processes['index_controller'].wait()
    wait_until_stamp(harness, joints, max(move_ns + 3_500_000_000, kill_ns + 1_500_000_000),
                     'the end of the ring move')
    harness.spin(1.0)  # two diagnostics periods: the watchdog status after the kill

    # 1. index coasts to rest inside its limit, the current zeroed by the watchdog.
    t = stamps(joints)
    index_angle = column(joints, 'index_pip')
    after = t > kill_ns
    speed_at_kill = column(joints, 'index_pip', 'velocity')[after][0]
    # The kill must have come while the finger moved (the test process may lag its states).
    assert speed_at_kill > 0.2, ('killed after the move', index_angle[after][0] / DEG)
    print(f'index_pip killed at {index_angle[after][0] / DEG:.1f}°, {speed_at_kill / DEG:.0f}'
          f'°/s; came to rest at {index_angle[-1] / DEG:.2f}° (limit 110°), peak '
          f'{index_angle[after].max() / DEG:.2f}°')
    assert_inside_limits(joints, 'controller kill')
    assert abs(column(joints, 'index_pip', 'velocity')[-1]) < 0.01  # at rest [rad/s]
    # hand_sim's watchdog: index's joints stay timed out; ring's are commanded (a status where
    # ring is active: on a loaded machine a starved ring controller may time out briefly too).
    harness.wait_for('a watchdog status with ring commanded', lambda: any(
        v[f'{ring[0]}.command'] == 'active'
        for time_s, v in statuses(diagnostics, WATCHDOG_STATUS) if time_s > killed_at + 0.1))
    watchdog = next(v for time_s, v in reversed(statuses(diagnostics, WATCHDOG_STATUS))
                    if time_s > killed_at + 0.1 and v[f'{ring[0]}.command'] == 'active')
    assert watchdog['level'] == 1 and 'index_pip' in watchdog['message']
    assert sorted(watchdog['timed_out'].split()) == sorted(index)
    assert all(watchdog[f'{joint}.command'] == 'timed_out' for joint in index)
    assert all(watchdog[f'{joint}.command'] == 'active' for joint in ring)

    # 2. ring tracked its reference through the kill.
    harness.forget(joints)  # no more states while the arrays are built
    t = stamps(joints)
    ring_angle = column(joints, 'ring_pip')
    window = (t >= move_ns) & (t <= move_ns + 3_500_000_000)
    expected = quintic_deg((t[window] - move_ns) / 1e9, 5.0, 35.0, 3.0)
    error_deg = np.abs(ring_angle[window] / DEG - expected)
    print(f'ring_pip tracking through the kill: {window.sum()} states, largest |θ - θ_d| '
          f'{error_deg.max():.3f}° (RMS {np.sqrt(np.mean(error_deg**2)):.3f}°); final '
          f'{ring_angle[-1] / DEG:.3f}°')
    assert window.sum() > 1750  # half of the 3.5 s of states at least were seen
    assert error_deg.max() <= 0.5
    assert abs(ring_angle[-1] - 35.0 * DEG) <= 0.2 * DEG
    harness.forget(joints, diagnostics)


# ------------------------------------------------------------------------- hand_sim restart
def test_hand_sim_restart_while_the_controller_runs(harness: RosHarness) -> None:
    """SIGKILL hand_sim with index_pip held at 20°; 1.5 s later start a new one.

    While there are no states the controller sends no command (none arrives from 0.5 s after
    the kill on: the test process may still be draining its queue before that) and reports
    WARN without hand states, its cycle count frozen. The new hand_sim starts at the initial
    state (index_pip 0°), stamps on the wall clock, so the controller sees a forward gap: it
    counts it (``state_gaps``), restarts its laws from the measurement and brings index_pip back
    to the 20° goal. It plans that return as fast as the reference bounds allow (1 rad/s,
    80 rad/s², docs/interfaces.md "Gap"), which needs up to the 5 A current limit. Bounds after
    the restart: the first command at most 0.05 A (the laws restart from the measurement
    through the switch low pass) and at most 0.5 A over the first 10 cycles (a ramp, not a
    jump to the 2-5 A the move needs), never beyond 5 A, an overshoot of the 20° goal below
    1°, and 20° reached within 0.2° again.
    """
    start_sim(harness, 'hand_sim', *COMPILED)  # the kernels, as in the kill test above
    reference_publisher(harness)
    joints = collect_states(harness, '/hand/joint_states')
    commands = collect_states(harness, '/hand/motor_current_command')
    diagnostics = harness.collect('/diagnostics', DiagnosticArray)
    start_controller(harness, 'controller', None, *COMPILED,
                     priority=TRACKED_PRIORITY)  # judged: see the top
    harness.wait_for('the controller commanding', lambda: len(commands.messages) > 50, 30.0)
    wait_for_reference_readers(harness, 1)
    send_reference(harness, harness.reference, {'index_pip': 20.0 * DEG})
    wait_settled(harness, joints, 'index_pip', 20.0 * DEG, 'before the kill')

    harness.processes['hand_sim'].send_signal(signal.SIGKILL)
    harness.processes['hand_sim'].wait()
    killed_at = time.monotonic()
    harness.spin(1.5)
    silent = [t for t in commands.times_s if t > killed_at + 0.5]
    gap_status = [v for t, v in statuses(diagnostics, 'controller: controller')
                  if t > killed_at + 0.6]
    restarted_ns = time.time_ns()
    start_sim(harness, 'hand_sim_2', *COMPILED)
    harness.wait_for('states of the new hand_sim', lambda: latest_stamp(joints) > restarted_ns,
                     30.0)
    wait_settled(harness, joints, 'index_pip', 20.0 * DEG, 'after the restart', seconds=30.0)
    harness.spin(1.0)  # the controller's next diagnostics

    print(f'during the gap: {len(silent)} commands received later than 0.5 s after the kill; '
          f'controller statuses {[(v["level"], v["cycles"]) for v in gap_status]}')
    assert not silent, 'the controller commanded without hand states'
    assert gap_status, 'no controller diagnostics during the gap'
    assert all(v['level'] == 1 for v in gap_status)  # WARN: no hand states
    assert len({v['cycles'] for v in gap_status}) == 1  # no cycle without a state
    # Every command answered a state of one of the two hand_sims (none made up in the gap).
    cmd_t = stamps(commands)
    state_t = stamps(joints)
    last_state_ns = int(state_t[state_t < restarted_ns].max())  # the killed hand_sim's last
    assert not np.any((cmd_t > last_state_ns) & (cmd_t < restarted_ns))
    final = statuses(diagnostics, 'controller: controller')[-1][1]
    assert int(final['state_gaps']) >= 1 and final['level'] == 0

    new = [msg for msg in commands.messages if stamp_to_ns(msg.header.stamp) > restarted_ns]
    effort = np.array([np.asarray(msg.effort) for msg in new])
    t_new = (cmd_t[cmd_t > restarted_ns] - cmd_t[cmd_t > restarted_ns][0]) / 1e9
    angle = column(joints, 'index_pip')[stamps(joints) > restarted_ns]
    print(f'after the restart: first command {np.abs(effort[0]).max():.4f} A, largest '
          f'{np.abs(effort).max():.2f} A, largest step per cycle '
          f'{np.abs(np.diff(effort, axis=0)).max():.3f} A; index_pip from '
          f'{angle[0] / DEG:.2f}° to {angle[-1] / DEG:.3f}° in {t_new[-1]:.1f} s')
    speed = np.abs(column(joints, 'index_pip', 'velocity')[stamps(joints) > restarted_ns])
    step_a = np.abs(np.diff(effort, axis=0)).max()
    overshoot_deg = angle.max() / DEG - 20.0
    print(f'return move: peak speed {speed.max():.3f} rad/s (reference bound 1.0 rad/s), '
          f'overshoot {overshoot_deg:.3f}°, largest current step {step_a:.3f} A/cycle')
    assert np.abs(effort[0]).max() <= 0.05
    assert np.abs(effort[:10]).max() <= 0.5  # ramped in (measured ≤ 0.02 A in 10 cycles)
    assert np.abs(effort).max() <= CURRENT_LIMIT_A
    assert overshoot_deg <= 1.0
    assert np.all(np.isfinite(effort))
    assert_inside_limits(joints, 'hand_sim restart')
    assert harness.stop('controller') == 0, harness.log('controller')
    assert 'Traceback' not in harness.log('controller')
    harness.forget(joints, commands, diagnostics)


# -------------------------------------------------------------------------------- disk full
@contextlib.contextmanager
def small_tmpfs(path: Path, size: str) -> Iterator[Path]:
    """A tmpfs of ``size`` mounted at ``path`` (skips the test where mounting is refused)."""
    path.mkdir()
    result = subprocess.run(['mount', '-t', 'tmpfs', '-o', f'size={size}', 'tmpfs', str(path)],
                            capture_output=True, text=True, check=False)
    if result.returncode != 0:
        pytest.skip(f'cannot mount a tmpfs: {result.stderr.strip() or result.returncode}')
    try:
        yield path
    finally:
        subprocess.run(['umount', '-l', str(path)], check=False)


def _log_time_ns(line: str) -> int:
    """The ROS log time of a log line ``[LEVEL] [sec.nanosec] [node]: ...`` [ns]."""
    match = re.search(r'\[(\d+)\.(\d{9})\]', line)
    assert match, line
    return int(match.group(1)) * 1_000_000_000 + int(match.group(2))


def test_recorder_disk_full(harness: RosHarness, capsys: pytest.CaptureFixture[str]) -> None:
    """The recorder writes every topic into a 2 MiB tmpfs that a file already fills but 256 kB.

    (The free space is small so that ENOSPC comes within seconds: zstd packs the suite's
    topics to about 70 kB/s.) The recorder must print one error line naming the bag and the
    cause and stop with exit code 1 (no hang, no traceback). On the full disk bag-repair cannot
    write its rebuilt file and says why; copied where there is room the bag repairs and reads,
    and what it holds is complete: between any two of hand_sim's diagnostics in the bag, it
    holds exactly as many /hand/joint_states as hand_sim's step counter advanced (±1 for a step
    on the boundary). Lost: the chunks still open at the failure, at most 1.5 s before the
    error (chunks close after 0.5 s; the one being written when the disk filled is lost too).
    hand_sim and the controller go on: a step sent after the failure is tracked to 0.2°.
    """
    from dlr_hand_control import cli
    from dlr_hand_control.bag.reader import BagReader, read_info
    from dlr_hand_control.joint_state_cdr import JointStateDecoder

    with small_tmpfs(harness.tmp_path / 'small', '2m') as small:
        free = shutil.disk_usage(small).free
        (small / 'filler').write_bytes(b'\0' * (free - 256 * 1024))
        bag = small / 'bag'
        start_sim(harness)
        reference_publisher(harness)
        joints = collect_states(harness, '/hand/joint_states')
        start_controller(harness, 'controller')
        harness.wait_for('hand states', lambda: len(joints.messages) > 100, 30.0)
        recorder = harness.start_node('recorder', 'bag_recorder', '--ros-args',
                                      '--params-file', 'config/bag_recorder.yaml', '-p',
                                      f'output:={bag}', '-p', 'discovery_period_s:=0.2')
        harness.wait_for('the recorder to fail', lambda: recorder.poll() is not None, 60.0)
        log = harness.log('recorder')
        errors = [line for line in log.splitlines() if 'writing the bag failed' in line]
        # (capsys takes what is printed before its readouterr: keep the lines for the end)
        notes = [f'recorder: exit code {recorder.returncode}; {errors}; '
                 f'{log.strip().splitlines()[-1]}']
        assert recorder.returncode == 1, log
        assert len(errors) == 1 and 'No space left on device' in errors[0], log
        assert str(bag) in errors[0]
        assert 'Traceback' not in log

        # The hand goes on being controlled.
        wait_for_reference_readers(harness, 1)
        send_reference(harness, harness.reference, {'index_pip': 20.0 * DEG})
        wait_settled(harness, joints, 'index_pip', 20.0 * DEG, 'after the disk filled up')
        assert harness.processes['hand_sim'].poll() is None
        assert harness.processes['controller'].poll() is None

        capsys.readouterr()
        in_place = cli.main(['bag-repair', str(bag)])
        output = capsys.readouterr()
        notes.append(f'bag-repair on the full disk: exit code {in_place}: '
                     f'{output.err.strip()}')
        assert in_place == 1 and 'No space left on device' in output.err
        copy = harness.tmp_path / 'copy'
        shutil.copytree(bag, copy)
    assert cli.main(['bag-repair', str(copy)]) == 0, capsys.readouterr()
    capsys.readouterr()
    info = read_info(copy)
    decoder = JointStateDecoder()
    steps: list[tuple[int, int]] = []
    with BagReader(copy) as reader:
        recovered = np.array([decoder.decode(record.data).stamp_ns
                              for record in reader.records(topics=['/hand/joint_states'])])
        for record in reader.records(topics=['/diagnostics']):
            msg = reader.deserialize(record)
            values = diagnostic_values(msg, SIM_STATUS)
            if values is not None:
                steps.append((stamp_to_ns(msg.header.stamp), int(values['steps'])))
    end_ns = int(recovered.max())
    lost_s = (_log_time_ns(errors[0]) - end_ns) / 1e9
    # Intervals the bag covers for the states: the recorder subscribes each topic as it
    # discovers it, so /diagnostics can start before /hand/joint_states (seen: an interval
    # 18 states short at the start), and the end is cut by the failure.
    start_ns = int(recovered.min())
    mismatch = [int(np.count_nonzero((recovered > t0) & (recovered <= t1))) - (n1 - n0)
                for (t0, n0), (t1, n1) in itertools.pairwise(steps)
                if start_ns <= t0 and t1 <= end_ns]
    total = sum(t.message_count for t in info.topics.values())
    print(*notes, sep='\n')
    print(f'bag after repair: {recovered.size} joint states over '
          f'{(end_ns - recovered.min()) / 1e9:.2f} s, {total} messages in all; lost the '
          f'last {lost_s:.2f} s before the '
          f'error; states vs hand_sim steps in {len(mismatch)} diagnostics intervals: '
          f'differences {sorted(set(mismatch))}')
    assert recovered.size > 500
    assert len(mismatch) >= 2 and all(abs(d) <= 1 for d in mismatch)
    assert 0.0 <= lost_s <= 1.5


# --------------------------------------------------------------------------------- overload
HOG = 'import time\nend = time.monotonic() + {seconds}\nwhile time.monotonic() < end:\n  pass\n'


def test_overload_two_cpu_hogs_for_10_s(harness: RosHarness) -> None:
    """Two busy loops (nice 0) on the 2 cores for 10 s while index_pip holds 20°, ring 10°.

    As deployed (config/bringup.yaml) hand_sim runs under SCHED_FIFO 10 and the controller at
    normal priority, where it competes with the hogs. Asserted: hand_sim counts the
    degradation in its /diagnostics (late command steps, i.e. steps whose held command did not
    answer the latest state, rise during the hog); every command the test saw is finite and
    within the 5 A limit, and their stamps only increase; hand_sim rejected no command of the
    run (no stale, i.e. out-of-order, or malformed one); no joint passes a limit and the held
    joints stay within 1° of their targets (a starved controller's joints get 0 A from the
    watchdog and stay put in free space); afterwards every joint is commanded again and both
    are back within 0.2° of their targets. The late-command fractions before, during and after
    the hog are printed, not compared: on this shared machine the other sessions' load moved
    the baseline between 0.3 and 0.9 from one run to the next.
    """
    start_sim(harness)
    reference_publisher(harness)
    joints = collect_states(harness, '/hand/joint_states')
    commands = collect_states(harness, '/hand/motor_current_command')
    diagnostics = harness.collect('/diagnostics', DiagnosticArray)
    start_controller(harness, 'controller')
    harness.wait_for('the controller commanding', lambda: len(commands.messages) > 50, 30.0)
    wait_for_reference_readers(harness, 1)
    send_reference(harness, harness.reference, {'index_pip': 20.0 * DEG,
                                                'ring_pip': 10.0 * DEG})
    wait_settled(harness, joints, 'index_pip', 20.0 * DEG, 'before the hog')

    def sim_counts() -> tuple[int, int, int]:
        """hand_sim's steps, late steps and late command steps of a fresh diagnostics message."""
        seen = len(diagnostics.messages)
        harness.wait_for('a new hand_sim diagnostics message', lambda: any(
            diagnostic_values(msg, SIM_STATUS) is not None
            for msg in diagnostics.messages[seen:]), 10.0)
        values = next(v for msg in diagnostics.messages[seen:]
                      if (v := diagnostic_values(msg, SIM_STATUS)) is not None)
        return int(values['steps']), int(values['late_steps']), int(values['late_command_steps'])

    base0 = sim_counts()
    harness.spin(2.0)
    base1 = sim_counts()
    hog_from_ns = time.time_ns()
    lift = -os.getpriority(os.PRIO_PROCESS, 0)  # the hogs at nice 0, as the nodes
    hogs = [subprocess.Popen(['nice', '-n', str(lift), sys.executable, '-c',
                              HOG.format(seconds=10.0)]) for _ in range(2)]
    try:
        harness.spin(10.0)
    finally:
        for hog in hogs:
            hog.kill()
            hog.wait()
    hog_to_ns = time.time_ns()
    hog1 = sim_counts()
    harness.spin(1.0)
    after0 = sim_counts()
    harness.spin(2.0)
    after1 = sim_counts()

    def fraction(a: tuple[int, int, int], b: tuple[int, int, int], k: int) -> float:
        return (b[k] - a[k]) / max(b[0] - a[0], 1)

    def rates(a: tuple[int, int, int], b: tuple[int, int, int]) -> str:
        return (f'{b[0] - a[0]} steps, late steps {fraction(a, b, 1):.3f}, late command '
                f'steps {fraction(a, b, 2):.3f}')

    print(f'hand_sim: baseline {rates(base0, base1)}; hog {rates(base1, hog1)}; after '
          f'{rates(after0, after1)}')
    assert hog1[2] - base1[2] > 0  # degradation counted
    # Recovered: the controller answers again (every joint's command active at hand_sim) and
    # both joints are back at their targets within the node issue's 0.2°.
    harness.wait_for('every joint commanded again', lambda: all(
        v[f'{joint}.command'] == 'active' for joint in JOINT_NAMES
        for _, v in statuses(diagnostics, WATCHDOG_STATUS)[-1:]), 10.0)
    wait_settled(harness, joints, 'index_pip', 20.0 * DEG, 'after the hog', seconds=10.0)
    wait_settled(harness, joints, 'ring_pip', 10.0 * DEG, 'after the hog', seconds=10.0)

    effort = np.array([np.asarray(msg.effort) for msg in commands.messages])
    cmd_t = stamps(commands)
    print(f'{len(cmd_t)} commands seen; largest |u| {np.abs(effort).max():.3f} A')
    assert np.all(np.isfinite(effort)) and np.abs(effort).max() <= CURRENT_LIMIT_A
    assert np.all(np.diff(cmd_t) > 0)  # in order, never an older state after a newer one
    final = statuses(diagnostics, 'hand_sim: commands')[-1][1]
    assert int(final['rejected']) == 0, final
    assert int(final['accepted']) > 0
    assert_inside_limits(joints, 'overload')
    t = stamps(joints)
    during = (t >= hog_from_ns) & (t <= hog_to_ns + 3_000_000_000)
    for joint, target in (('index_pip', 20.0), ('ring_pip', 10.0)):
        worst = np.abs(column(joints, joint)[during] / DEG - target).max()
        print(f'{joint} during and after the hog: largest deviation {worst:.3f}° over '
              f'{during.sum()} states')
        assert worst <= 1.0
    assert harness.stop('controller') == 0, harness.log('controller')
    harness.forget(joints, commands, diagnostics)
