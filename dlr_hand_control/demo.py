"""``dlr-hand demo``: the whole hand, teleoperated from a simulated glove, recorded, analysed.

Starts the suite as separate processes through :class:`~dlr_hand_control.bringup.Supervisor`:
``hand_sim`` with a virtual object that every finger meets at its own contact angle, one
``joint_controller`` per finger, ``glove_publisher`` playing open → power grasp on the object →
hold → release → pinch → open (or a recorded glove CSV file), ``glove_bridge`` and
``bag_recorder``. A small monitor node shows the glove phase and the hand time; after
``--duration`` seconds of hand time everything is stopped with SIGINT (the bag is finalised),
then the bag is analysed: a per-joint table, PNG plots, and a health verdict that sets the exit
code.
"""

from __future__ import annotations

import math
import re
import sys
import threading
import time
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path
from typing import TYPE_CHECKING, Any, TextIO

import numpy as np

from dlr_hand_control.bringup import BringupConfig, NodeSpec, Supervisor
from dlr_hand_sim.plant.joints import FINGERS, JOINT_NAMES, finger_joints

if TYPE_CHECKING:
    from collections.abc import Sequence

    from dlr_hand_control.analysis.data import HandData
    from dlr_hand_control.analysis.report import AnalysisReport

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_SEQUENCE = ('power_grasp', 'pinch', 'open')
#: Where the virtual object stops each finger's flexion joints [deg]: a cylinder in the palm
#: that every finger meets at its own angle, 10-15° before the glove's fist (thumb ~50°, fingers
#: ~80-83°), so the impedance law presses with K_d·Δθ ≈ 0.1 N·m instead of crushing it.
OBJECT_CONTACT_DEG: dict[str, float] = {
    'thumb_mcp': 38.0, 'thumb_pip': 42.0,
    'index_mcp': 66.0, 'index_pip': 68.0,
    'middle_mcp': 68.0, 'middle_pip': 70.0,
    'ring_mcp': 70.0, 'ring_pip': 72.0,
}
# A hard object: with J_d = 0 the torque settles with B_d/(K_d + K_e) = 60 ms (20 N·m/rad: 0.3 s).
OBJECT_STIFFNESS_NM_PER_RAD = 100.0
#: [s wall] hand_sim's lockstep watchdog in the demo (see build_config).
DEMO_LOCKSTEP_TIMEOUT_S = 5.0
_RECORDER_SUMMARY = re.compile(r'bag_recorder: (finished|FAILED).*?lost (\d+)')


@dataclass(frozen=True)
class DemoOptions:
    """What ``dlr-hand demo`` runs."""

    duration_s: float = 15.0
    lockstep: bool = True
    bag: Path | None = None
    record: bool = True
    glove_file: Path | None = None
    plots: Path | None = None
    domain_id: int | None = None


@dataclass
class _Progress:
    """What the monitor saw, shared with the main thread."""

    hand_time_s: float = 0.0
    phase: str = 'starting'
    started: bool = False
    late_cycles: dict[str, int] = field(default_factory=dict)
    done: threading.Event = field(default_factory=threading.Event)


class _Tee:
    """Writes the nodes' prefixed log lines to a file and remembers the recorder summary."""

    def __init__(self, path: Path) -> None:
        self._file = path.open('w', encoding='utf-8')
        self.recorder_summary: str | None = None
        self.lost: int | None = None

    def write(self, text: str) -> int:
        match = _RECORDER_SUMMARY.search(text)
        if match:
            self.recorder_summary = text.strip()
            self.lost = int(match.group(2)) if match.group(1) == 'finished' else None
        return self._file.write(text)

    def flush(self) -> None:
        self._file.flush()

    def close(self) -> None:
        self._file.close()


def object_parameters() -> tuple[tuple[str, Any], ...]:
    """hand_sim parameters that put the virtual object in the hand."""
    parameters: list[tuple[str, Any]] = []
    for joint, angle_deg in OBJECT_CONTACT_DEG.items():
        prefix = f'plant.joints.{joint}.environment'
        parameters.append((f'{prefix}.upper_obstacle_rad', math.radians(angle_deg)))
        parameters.append((f'{prefix}.stiffness_nm_per_rad', OBJECT_STIFFNESS_NM_PER_RAD))
    return tuple(parameters)


def natural_sequence_s() -> float:
    """Duration of the default glove sequence at time scale 1 [s]."""
    from dlr_hand_control.glove.profile import load_profile
    from dlr_hand_sim.glove.motions import MotionKind, build_keyframes

    profile = load_profile(ROOT / 'config' / 'glove_profiles' / 'cyberglove_22.yaml')
    frames = build_keyframes(profile, MotionKind.SEQUENCE, sequence=DEFAULT_SEQUENCE)
    return sum(frame.move_s + frame.hold_s for frame in frames)


def build_config(options: DemoOptions, bag: Path | None) -> BringupConfig:
    """The processes of the demo."""
    config_dir = ROOT / 'config'
    # Lockstep: simulation time starts once the nodes on it read /clock: the glove publisher
    # and bridge, and the recorder twice (its sim-time clock and its recording of /clock).
    # Started beside a loop that already takes both cores, the bridge was seen never to get
    # /clock (docs/interfaces.md, lockstep protocol).
    clock_readers = 2 + (2 if bag is not None else 0)
    # A lockstep watchdog of 5 s instead of 1 s: a controller starved for a second on a loaded
    # machine (seen once in CI: the thumb missed one step) is waited for, not dropped; a dead
    # one is still found, and the supervisor reports any process that exits.
    nodes = [NodeSpec('hand_sim', 'hand_sim', params_files=(config_dir / 'hand_sim.yaml',),
                      parameters=(*object_parameters(),
                                  ('lockstep_clock_subscribers', clock_readers),
                                  ('lockstep_timeout', DEMO_LOCKSTEP_TIMEOUT_S)),
                      sim_node=True)]
    nodes.extend(
        NodeSpec(f'{finger}_controller', 'joint_controller',
                 params_files=(config_dir / 'joint_controller.yaml',),
                 parameters=(('joints', list(finger_joints(finger))),))
        for finger in FINGERS)
    if options.glove_file is not None:
        glove_parameters: tuple[tuple[str, Any], ...] = (
            ('csv_file', str(options.glove_file.resolve())), ('loop', False))
    else:
        scale = min(max(options.duration_s / natural_sequence_s(), 0.1), 10.0)
        glove_parameters = (('motion', 'sequence'), ('sequence', list(DEFAULT_SEQUENCE)),
                            ('time_scale', round(scale, 3)), ('loop', False))
    # The glove starts once the bridge, the monitor and (when recording) the recorder listen,
    # so the bag holds the whole sequence.
    subscribers = 3 if bag is not None else 2
    nodes.append(NodeSpec('glove_publisher', 'glove_publisher',
                          params_files=(config_dir / 'glove_publisher.yaml',),
                          parameters=(*glove_parameters,
                                      ('wait_for_subscribers', subscribers))))
    nodes.append(NodeSpec('glove_bridge', 'glove_bridge',
                          params_files=(config_dir / 'glove_bridge.yaml',)))
    if bag is not None:
        recorder_file = config_dir / 'bag_recorder.yaml'
        nodes.append(NodeSpec('bag_recorder', 'bag_recorder',
                              params_files=(recorder_file,) if recorder_file.exists() else (),
                              # Each topic is subscribed on the discovery pass that first
                              # sees its publisher; a short period keeps what a state topic
                              # found after the glove started misses to a few steps.
                              parameters=(('output', str(bag)), ('discovery_period_s', 0.1))))
    return BringupConfig(nodes=tuple(nodes), ros_domain_id=options.domain_id,
                         sim_mode='lockstep' if options.lockstep else 'realtime')


def _monitor(progress: _Progress, supervisor: Supervisor, duration_s: float,
             domain_id: int | None, out: TextIO) -> None:
    """A small rclpy node in its own context: prints progress, stops the run at the end."""
    import os

    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from rclpy.signals import SignalHandlerOptions
    from sensor_msgs.msg import JointState
    from std_msgs.msg import String

    if domain_id is not None:
        os.environ['ROS_DOMAIN_ID'] = str(domain_id)
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    context = Context()
    rclpy.init(context=context, signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node('demo_monitor', context=context)
    # Hand time counts from the first glove frame: the run is the glove sequence, whatever
    # the processes took to start (the recorder is subscribed by then).
    glove_start_ns: list[int] = []

    def on_state(msg: JointState) -> None:
        if glove_start_ns:
            stamp_ns = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
            progress.hand_time_s = max((stamp_ns - glove_start_ns[0]) * 1e-9, 0.0)
            progress.started = True

    def on_glove(msg: JointState) -> None:
        if not glove_start_ns:
            glove_start_ns.append(msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec)

    def on_phase(msg: String) -> None:
        progress.phase = msg.data

    def on_diagnostics(msg: DiagnosticArray) -> None:
        for status in msg.status:
            if status.name.endswith(': controller'):
                for value in status.values:
                    if value.key == 'late_cycles':
                        progress.late_cycles[status.name.split(':')[0]] = int(value.value)

    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    node.create_subscription(JointState, '/hand/joint_states', on_state, 1)
    node.create_subscription(JointState, '/glove/joint_states', on_glove, 10)
    node.create_subscription(String, '/glove/phase', on_phase, latched)
    node.create_subscription(DiagnosticArray, '/diagnostics', on_diagnostics, 10)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    started_wall = time.monotonic()
    last_print = 0.0
    try:
        while not progress.done.is_set():
            executor.spin_once(timeout_sec=0.05)
            now = time.monotonic()
            if now - last_print >= 1.0:
                last_print = now
                print(f'[demo] {now - started_wall:5.1f} s wall | hand time '
                      f'{progress.hand_time_s:5.2f} / {duration_s:g} s | glove: {progress.phase}',
                      file=out, flush=True)
            if progress.started and progress.hand_time_s >= duration_s:
                print('[demo] duration reached: stopping the suite', file=out, flush=True)
                supervisor.request_stop()
                break
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)


@dataclass(frozen=True)
class Verdict:
    """The health of a run: healthy only if every check passed."""

    checks: tuple[tuple[str, bool, str], ...]

    @property
    def healthy(self) -> bool:
        """All checks passed."""
        return all(ok for _, ok, _ in self.checks)


def stamp_gaps(data: HandData, period_ns: int = 1_000_000) -> dict[str, int]:
    """Missing samples per stamped stream in a lockstep recording (every step is published).

    In lockstep each simulation step publishes one joint and one motor state, and each
    controller answers it with one command and one controller state, all stamped with the
    step's time; a gap longer than one period in a joint's stamps is a lost message.
    """
    gaps: dict[str, int] = {}
    streams = {'joint_states': data.joint_states, 'motor_states': data.motor_states,
               'motor_current_command': data.commands, 'controller/state': data.controller}
    for topic, tracks in streams.items():
        missing = 0
        for track in tracks.values():
            steps = np.diff(np.unique(np.asarray(track.t_ns, dtype=np.int64)))
            missing += int(np.sum(np.maximum(np.round(steps / period_ns) - 1, 0)))
        gaps[topic] = missing
    return gaps


def judge(report: AnalysisReport | None, *, nodes_ok: bool, lost: int | None,
          recorded: bool, contact_joints: Sequence[str],
          gaps: dict[str, int] | None = None) -> Verdict:
    """The health verdict of a demo run (see the module docstring)."""
    checks: list[tuple[str, bool, str]] = [
        ('no node died', nodes_ok, 'every process ran until the requested stop'
         if nodes_ok else 'a process exited early (see the log)'),
    ]
    if recorded:
        checks.append(('no message lost', lost == 0,
                       f'recorder reports {lost} lost' if lost is not None
                       else 'no recorder summary'))
    if gaps is not None:
        missing = sum(gaps.values())
        checks.append(('no step missing in the bag', missing == 0,
                       ', '.join(f'{topic} {count}' for topic, count in gaps.items())))
    if report is not None:
        for joint in contact_joints:
            try:
                switches = report.joint(joint).mode_switches
            except KeyError:
                checks.append((f'{joint} contact and release', False, 'not in the bag'))
                continue
            to_contact = sum(1 for s in switches if s.to_contact)
            to_free = len(switches) - to_contact
            ended_free = bool(switches) and not switches[-1].to_contact
            ok = to_contact >= 1 and to_free >= 1 and ended_free
            checks.append((f'{joint} contact and release', ok,
                           f'{to_contact} to contact, {to_free} to free'))
    return Verdict(tuple(checks))


def met_object(data: HandData) -> list[str]:
    """Joints whose angle went past the object's contact angle during the run."""
    met = []
    for joint, angle_deg in OBJECT_CONTACT_DEG.items():
        track = data.joint_states.get(joint)
        if track is not None and track.position.size and (
                math.degrees(float(track.position.max())) > angle_deg):
            met.append(joint)
    return met


def run_demo(options: DemoOptions, out: TextIO = sys.stdout) -> int:
    """Run the demo; return the exit code (0 only for a healthy run)."""
    stamp = datetime.now().strftime('%Y%m%d-%H%M%S')
    bag = (options.bag or ROOT / 'bags' / f'demo-{stamp}') if options.record else None
    if bag is not None and bag.exists():
        print(f'dlr-hand demo: {bag} exists; choose another --bag', file=sys.stderr)
        return 2
    log_dir = bag.parent if bag is not None else ROOT / 'bags'
    log_dir.mkdir(parents=True, exist_ok=True)
    log_path = log_dir / f'demo-{stamp}.log'
    tee = _Tee(log_path)
    config = build_config(options, bag)
    supervisor = Supervisor(config, domain_id=options.domain_id, output=tee)
    progress = _Progress()
    mode = 'lockstep' if options.lockstep else 'realtime'
    print(f'[demo] starting {len(config.nodes)} processes ({mode}); node logs: {log_path}',
          file=out, flush=True)
    monitor = threading.Thread(
        target=_monitor, args=(progress, supervisor, options.duration_s, options.domain_id, out),
        name='demo-monitor', daemon=True)
    monitor.start()
    started = time.monotonic()
    try:
        code = supervisor.run()
    finally:
        progress.done.set()
        monitor.join(5.0)
        tee.close()
    interrupted = code == 0 and not (progress.started
                                     and progress.hand_time_s >= options.duration_s)
    print(f'[demo] suite stopped after {time.monotonic() - started:.1f} s wall, '
          f'{progress.hand_time_s:.2f} s hand time', file=out, flush=True)
    if tee.recorder_summary:
        print(f'[demo] {tee.recorder_summary}', file=out, flush=True)
    report, data = None, None
    if bag is not None and bag.exists():
        report, data = _analyse(bag, options, out)
    contact_joints = met_object(data) if data is not None else []
    gaps = stamp_gaps(data) if data is not None and options.lockstep else None
    verdict = judge(report, nodes_ok=code == 0, lost=tee.lost, recorded=bag is not None,
                    contact_joints=contact_joints, gaps=gaps)
    _print_summary(report, progress, verdict, contact_joints, out)
    if interrupted:
        print('[demo] interrupted before the end: verdict is about the part that ran',
              file=out)
        return 130
    return 0 if verdict.healthy else 1


def _analyse(bag: Path, options: DemoOptions, out: TextIO) -> tuple[Any, Any]:
    from dlr_hand_control.analysis import analyze, load_hand_data, write_plots

    print(f'[demo] analysing {bag} ...', file=out, flush=True)
    data = load_hand_data(bag)
    for problem in data.problems:
        print(f'[demo] note: {problem}', file=out)
    report = analyze(data)
    plots_dir = options.plots or bag / 'plots'
    paths = write_plots(data, plots_dir)
    for path in paths:
        print(f'[demo] plot: {path}', file=out)
    return report, data


def _print_summary(report: AnalysisReport | None, progress: _Progress, verdict: Verdict,
                   contact_joints: Sequence[str], out: TextIO) -> None:
    if report is not None:
        late = _late_by_joint(progress.late_cycles)
        rows = [('joint', 'free RMS [deg]', 'contact τ err RMS [N·mm]', 'mode switches',
                 'late cycles')]
        for joint in JOINT_NAMES:
            try:
                j = report.joint(joint)
            except KeyError:
                continue
            rows.append((
                joint + (' *' if joint in contact_joints else ''),
                f'{j.free_error_deg.rms:.3f}' if j.free_error_deg else '-',
                (f'{j.contact_torque_error_nmm.rms:.2f}' if j.contact_torque_error_nmm
                 else '-'),
                str(len(j.mode_switches)),
                str(late.get(joint, '-')),
            ))
        widths = [max(len(row[i]) for row in rows) for i in range(len(rows[0]))]
        for row in rows:
            print('  '.join(cell.ljust(w) if i == 0 else cell.rjust(w)
                            for i, (cell, w) in enumerate(zip(row, widths, strict=True))),
                  file=out)
        print('(* = met the object)', file=out)
    for name, ok, detail in verdict.checks:
        print(f'[demo] {"ok  " if ok else "FAIL"} {name}: {detail}', file=out)
    print(f'[demo] verdict: {"HEALTHY" if verdict.healthy else "NOT HEALTHY"}', file=out,
          flush=True)


def _late_by_joint(late_by_node: dict[str, int]) -> dict[str, int]:
    late: dict[str, int] = {}
    for finger in FINGERS:
        count = late_by_node.get(f'{finger}_controller')
        if count is not None:
            for joint in finger_joints(finger):
                late[joint] = count
    return late
