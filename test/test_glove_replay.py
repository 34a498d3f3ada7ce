"""A recorded glove stream drives the hand as the live glove did (issues 5 and 6), over ROS.

The original run: hand_sim (lockstep), one joint_controller, glove_bridge and glove_publisher
(built-in power grasp) as processes, every node on simulation time, while
``dlr-hand glove-record-csv`` writes the glove stream to a CSV file and ``bag_recorder``
records it into an MCAP bag. Then two fresh suites (new processes, simulation time from 0 again)
are driven from the recordings: glove_publisher replaying the CSV, and bag_player replaying
``/glove/joint_states`` paced by the hand's ``/clock`` with the stamps moved onto it. Each
replay must move the hand like the original run, joint by joint.

Runs are aligned on the first reference the bridge published (it carries the stamp of the first
glove frame), so they are compared on time since the glove started, whatever sim time each run
started the glove at.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import pytest
from ros_helpers import leased_harness
from rosbags.highlevel import AnyReader
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from dlr_hand_sim.plant.joints import JOINT_NAMES

if TYPE_CHECKING:
    from pathlib import Path

    from ros_helpers import RosHarness

pytestmark = pytest.mark.ros

#: The built-in power grasp: 0 to 5.0 s at 100 Hz, both ends: 501 frames (the CSV keeps these),
#: and one more past 5.0 s when the phase of the glove's sim-time timer puts its last sample
#: just after the end (it samples when it fires; the bag holds whatever was sent).
GRASP_FRAMES = 501
#: Compared window [s after the first glove frame]: the whole grasp, open to released.
WINDOW_S = (0.0, 4.9)
#: Joint angle RMS difference allowed between a replay and the original [deg] (issue 6). The
#: replays get the same frames with the same stamp spacing; what differs is the simulation step
#: at which each frame reaches the bridge and the controller (lockstep does not wait for the
#: glove): a step of 1 ms at the grasp's ~1 rad/s is 0.06°.
REPLAY_RMS_DEG = 0.5
SIM_TIME = ('-p', 'use_sim_time:=true')


@dataclass(frozen=True)
class HandRun:
    """What one run of the suite showed: joint angles [rad] on time since the glove started."""

    time_s: np.ndarray  # (n,) state stamp − first reference stamp
    joint_rad: np.ndarray  # (n, 12) in JOINT_NAMES order
    references: int  # references the bridge published

    def at(self, time_s: np.ndarray) -> np.ndarray:
        """Joint angles interpolated at ``time_s`` [s] (states come every 1 ms of sim time)."""
        return np.column_stack([np.interp(time_s, self.time_s, self.joint_rad[:, j])
                                for j in range(len(JOINT_NAMES))])


def _stamp_ns(msg) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def _start_hand(harness: RosHarness) -> tuple:
    states = harness.collect('/hand/joint_states', JointState)
    references = harness.collect('/hand/reference', JointTrajectory)
    harness.start_node('hand_sim', 'hand_sim', '--ros-args', '--params-file',
                       'config/hand_sim.yaml', '-p', 'sim_mode:=lockstep')
    harness.start_node('joint_controller', 'joint_controller', '--ros-args', '--params-file',
                       'config/joint_controller.yaml', *SIM_TIME)
    # Limited to what the hand can follow, as in test_glove_e2e.py (the grasp peaks at
    # ~2.3 rad/s; at 5 A the motor allows 1.19 rad/s at the joint).
    harness.start_node('glove_bridge', 'glove_bridge', '--ros-args', '--params-file',
                       'config/glove_bridge.yaml', *SIM_TIME,
                       '-p', 'max_joint_speed_rad_s:=1.0', '-p', 'max_joint_accel_rad_s2:=20.0')
    harness.wait_for('the lockstep hand', lambda: len(states.messages) > 50, seconds=60)
    # The glove may start only when the bridge's references reach the controller and this node:
    # a reference published before the controller's reader matched is lost to it, and the hand
    # would start the grasp later than in the run it is compared with.
    harness.wait_for('the controller and this node on /hand/reference', lambda: (
        harness.node.count_subscribers('/hand/reference') >= 2
        and references.subscription.get_publisher_count() >= 1), seconds=60)
    harness.spin(0.5)  # the controller's reader matches the bridge's writer (discovery)
    return states, references


def _hand_run(harness: RosHarness, states, references) -> HandRun:
    harness.wait_for('the hand to settle after the grasp', lambda: bool(references.messages)
                     and _stamp_ns(states.messages[-1]) - _stamp_ns(references.messages[0])
                     > (WINDOW_S[1] + 0.3) * 1e9, seconds=240)
    start_ns = _stamp_ns(references.messages[0])
    index = [list(states.messages[0].name).index(joint) for joint in JOINT_NAMES]
    time_s = np.array([(_stamp_ns(m) - start_ns) * 1e-9 for m in states.messages])
    joint_rad = np.array([[m.position[i] for i in index] for m in states.messages])
    return HandRun(time_s, joint_rad, len(references.messages))


@dataclass(frozen=True)
class Original:
    """The live run and the recordings it left."""

    run: HandRun
    csv_path: Path
    bag_path: Path
    bag_frames: int  # GRASP_FRAMES or one more (see there)


def record_original(tmp: Path) -> Original:
    """The live run: lockstep hand, the glove's power grasp, recorded to a CSV and a bag."""
    tmp.mkdir(parents=True, exist_ok=True)
    csv_path, bag_path = tmp / 'grasp.csv', tmp / 'grasp_bag'
    with leased_harness(tmp, 'glove_live') as harness:
        states, references = _start_hand(harness)
        harness.start_node('bag_recorder', 'bag_recorder', '--ros-args', '-p',
                           f'output:={bag_path}', '-p', 'topics:=[/glove/joint_states]',
                           *SIM_TIME)
        harness.start_node('csv', 'dlr-hand', 'glove-record-csv', '--out', str(csv_path),
                           '--frames', str(GRASP_FRAMES), '--timeout-s', '120')
        # Three subscribers: the bridge and both recorders, so no frame goes unrecorded.
        glove = harness.start_node(
            'glove_publisher', 'glove_publisher', '--ros-args', '--params-file',
            'config/glove_publisher.yaml', *SIM_TIME, '-p', 'motion:=power_grasp',
            '-p', 'loop:=false', '-p', 'exit_when_done:=true', '-p', 'wait_for_subscribers:=3')
        run = _hand_run(harness, states, references)
        harness.wait_for('the glove to finish', lambda: glove.poll() is not None, seconds=60)
        harness.wait_for('the CSV', lambda: harness.processes['csv'].poll() is not None,
                         seconds=30)
        assert harness.processes['csv'].returncode == 0, harness.log('csv')
        assert harness.stop('bag_recorder') == 0, harness.log('bag_recorder')
        with AnyReader([bag_path]) as reader:
            bag_frames = sum(1 for _ in reader.messages())
    return Original(run, csv_path, bag_path, bag_frames)


@pytest.fixture(scope='module')
def original(tmp_path_factory: pytest.TempPathFactory) -> Original:
    return record_original(tmp_path_factory.mktemp('live'))


def live_run(original: Original, request: pytest.FixtureRequest, tmp_path: Path) -> Original:
    """The live run a replay is compared with; on a rerun attempt, a new one.

    The difference measures both runs, and lockstep does not wait for the glove: a live run
    whose frames reached the bridge late (a busy machine) made every replay differ by the same
    0.65-0.68° RMS, and the reruns, comparing against that same module fixture, could not pass.
    """
    if getattr(request.node, 'execution_count', 1) > 1:
        return record_original(tmp_path / 'live')
    return original


def _assert_same_motion(replay: HandRun, original: HandRun, logs: str = '') -> None:
    grid = np.arange(*WINDOW_S, 0.001)
    assert original.time_s[-1] >= WINDOW_S[1] and replay.time_s[-1] >= WINDOW_S[1]
    reference = original.at(grid)
    span_deg = np.degrees(np.ptp(reference, axis=0))
    assert span_deg.max() > 60.0, span_deg  # a real fist: the comparison is not of a hand at rest
    difference_deg = np.degrees(replay.at(grid) - reference)
    rms_deg = np.sqrt(np.mean(difference_deg ** 2, axis=0))
    print(f'replay vs original: joint RMS difference max {rms_deg.max():.4f} deg, mean '
          f'{rms_deg.mean():.4f} deg, max |difference| {np.abs(difference_deg).max():.3f} deg')
    worst = np.unravel_index(np.argmax(np.abs(difference_deg)), difference_deg.shape)
    assert rms_deg.max() <= REPLAY_RMS_DEG, (
        f'{dict(zip(JOINT_NAMES, rms_deg.round(4), strict=True))}; worst at '
        f'{grid[worst[0]]:.3f} s, {JOINT_NAMES[worst[1]]}\n{logs}')


def test_the_csv_and_the_bag_hold_every_frame_of_the_grasp_with_its_stamp(original):
    lines = [line for line in original.csv_path.read_text().splitlines()
             if line and not line.startswith('#')]
    header, rows = lines[0].split(','), lines[1:]
    assert header[0] == 'time_s' and len(rows) == GRASP_FRAMES
    csv_time_s = np.array([float(row.split(',')[0]) for row in rows])
    with AnyReader([original.bag_path]) as reader:
        records = [(reader.deserialize(data, conn.msgtype).header.stamp, log_time_ns)
                   for conn, log_time_ns, data in reader.messages()]
    stamps = [stamp for stamp, _ in records]
    assert len(stamps) in (GRASP_FRAMES, GRASP_FRAMES + 1)
    stamps = stamps[:GRASP_FRAMES]
    # The recorder's receive times are simulation times too: the 5 s grasp spans ~5 s of bag
    # time (a frame logged before the recorder's clock ran would sit at 0, seconds early).
    log_time_s = np.array([log_time_ns for _, log_time_ns in records[:GRASP_FRAMES]]) * 1e-9
    assert np.ptp(log_time_s) == pytest.approx(5.0, abs=0.2), log_time_s[:30]
    stamp_ns = np.array([s.sec * 1_000_000_000 + s.nanosec for s in stamps])
    # Both hold the glove's own sample times (the CSV from its first frame, in seconds).
    np.testing.assert_allclose(csv_time_s, (stamp_ns - stamp_ns[0]) * 1e-9, atol=1e-9)
    # 100 Hz on average; single frames move by the simulation steps a sim-time timer lags.
    assert np.diff(csv_time_s).mean() == pytest.approx(0.01, abs=1e-4)


def test_a_csv_replay_moves_the_hand_as_the_live_glove_did(original, request, tmp_path):
    original = live_run(original, request, tmp_path)
    with leased_harness(tmp_path, 'glove_csv_replay') as harness:
        states, references = _start_hand(harness)
        harness.start_node('glove_publisher', 'glove_publisher', '--ros-args', '--params-file',
                           'config/glove_publisher.yaml', *SIM_TIME,
                           '-p', f'csv_file:={original.csv_path}', '-p', 'loop:=false',
                           '-p', 'exit_when_done:=true', '-p', 'wait_for_subscribers:=1')
        replay = _hand_run(harness, states, references)
        logs = harness.logs()
    _assert_same_motion(replay, original.run, logs)


def test_a_bag_replay_paced_by_the_hand_clock_moves_the_hand_as_the_live_glove_did(
        original, request, tmp_path):
    original = live_run(original, request, tmp_path)
    with leased_harness(tmp_path, 'glove_bag_replay') as harness:
        states, references = _start_hand(harness)
        player = harness.start_node(
            'bag_player', 'bag_player', str(original.bag_path), '--ros-args', *SIM_TIME,
            '-p', 'restamp:=true', '-p', 'wait_for_subscribers:=true',
            '-p', 'topics:=[/glove/joint_states]')
        replay = _hand_run(harness, states, references)
        harness.wait_for('the player to finish', lambda: player.poll() is not None, seconds=60)
        assert player.returncode == 0, harness.log('bag_player')
        assert f'published {original.bag_frames} messages' in harness.log('bag_player')
        assert '(sim time)' in harness.log('bag_player')
        logs = harness.logs()
    _assert_same_motion(replay, original.run, logs)
