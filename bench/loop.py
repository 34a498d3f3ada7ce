"""The closed loop as node processes: start it, move it, measure windows of it.

Used by the realtime case (1), the lockstep case (2), the recording case (4) and the growth
case (6). Every figure of a window comes from the nodes themselves or from psutil:

* plant steps: hand_sim's ``steps`` (``hand_sim: simulation`` status) over the receipt times
  of two of its diagnostics;
* control rate: each controller's ``cycles`` the same way (the slowest controller counts);
* state → command latency: the difference of two snapshots of hand_sim's cumulative
  ``command_latency_histogram`` (receipt in hand_sim minus the stamp of the answered state);
* late cycles: states that did not get an answer within one period from every controller,
  ``1 - on_time / (steps · controllers)`` (a missing answer is late too);
* CPU: psutil per process over the window.

The hand is kept moving: the monitor node publishes a new ``/hand/reference`` target every
0.5 s (flexion joints between 0 and 0.3 rad, reached in 0.4 s), so the controllers compute
quintic references, not the resting shortcut.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from bench.common import (
    CONFIG,
    FIFO_PRIORITY,
    PERIOD_NS,
    CpuMeter,
    DiagMonitor,
    Histogram,
    Status,
    Suite,
)
from dlr_hand_sim.plant.joints import FINGERS, JOINT_NAMES, finger_joints, hand_joint_names

if TYPE_CHECKING:
    from collections.abc import Sequence
    from pathlib import Path

SIM_STATUS = 'hand_sim: simulation'
#: Seconds the loop runs before the first window (discovery, controllers ramping in).
SETTLE_S = 2.0


@dataclass(frozen=True)
class LoopSpec:
    """What one run starts."""

    controllers: str = 'one'     # 'one' (one node for all joints) or 'finger' (one per finger)
    priority: int = FIFO_PRIORITY  # SCHED_FIFO priority of hand_sim; 0: normal scheduling
    controller_priority: int = FIFO_PRIORITY  # of the controllers
    recorder: bool = True
    #: SCHED_FIFO priority of bag_recorder, None: below the loop's when the whole loop runs
    #: SCHED_FIFO (at normal priority beside it, the recorder starved and the loop's RELIABLE
    #: histories filled), else normal.
    recorder_priority: int | None = None
    glove: bool = False          # glove_publisher + glove_bridge drive the references
    lockstep: bool = False
    hands: int = 1               # 12 joints per hand, one hand_sim (hand_joint_names)
    engine: str = 'compiled'     # hand_sim's and the controllers' `engine` parameter

    @property
    def recorder_fifo(self) -> int:
        """The recorder's SCHED_FIFO priority (0: normal scheduling)."""
        if self.recorder_priority is not None:
            return self.recorder_priority
        if self.priority and self.controller_priority:
            return max(1, min(self.priority, self.controller_priority) - 5)
        return 0

    @property
    def label(self) -> str:
        """Short text for progress lines and tables."""
        parts = ['lockstep' if self.lockstep else 'realtime', f'{self.engine} engine',
                 f'{12 * self.hands} joints',
                 '1 controller' if self.controllers == 'one' else 'controller per finger',
                 f'hand_sim SCHED_FIFO {self.priority}' if self.priority
                 else 'hand_sim normal scheduling',
                 f'controllers SCHED_FIFO {self.controller_priority}'
                 if self.controller_priority else 'controllers normal scheduling']
        if self.recorder:
            parts.append(f'bag_recorder SCHED_FIFO {self.recorder_fifo}' if self.recorder_fifo
                         else 'bag_recorder')
        if self.glove:
            parts.append('glove')
        return ', '.join(parts)


class Loop:
    """A running suite: processes, monitor, the names of the controllers."""

    def __init__(self, spec: LoopSpec, work_dir: Path, bag_dir: Path | None = None, *,
                 settle_s: float = SETTLE_S) -> None:
        self.spec = spec
        self._settle_s = settle_s
        self.suite = Suite(work_dir)
        self.monitor: DiagMonitor | None = None
        self.controllers: list[str] = []
        self.bag_dir = bag_dir
        self._reference_timer: Any = None
        try:
            self._start(bag_dir)
        except BaseException:
            self.close()
            raise

    def _start(self, bag_dir: Path | None) -> None:
        spec, suite = self.spec, self.suite
        fifo = ['--realtime-priority', str(spec.priority)] if spec.priority else []
        self.monitor = DiagMonitor(suite.domain_id)
        if spec.recorder:
            if bag_dir is None:
                msg = 'a recorder needs a bag directory'
                raise ValueError(msg)
            recorder_fifo = (['--realtime-priority', str(spec.recorder_fifo)]
                             if spec.recorder_fifo else [])
            recorder_args = [*recorder_fifo, '--ros-args', '--params-file',
                             str(CONFIG / 'bag_recorder.yaml'), '-p', f'output:={bag_dir}']
            if spec.lockstep:
                recorder_args += ['-p', 'use_sim_time:=true']
            suite.start_node('bag_recorder', 'bag_recorder', *recorder_args)
        joints = hand_joint_names(spec.hands)
        sim_args = [*fifo, '--ros-args', '--params-file', str(CONFIG / 'hand_sim.yaml'),
                    '-p', f'engine:={spec.engine}']
        if spec.hands > 1:
            sim_args += ['-p', f'joints:=[{",".join(joints)}]',
                         '-p', f'initial_positions:=[{",".join(["0.0"] * len(joints))}]']
        if spec.lockstep:
            sim_args += ['-p', 'sim_mode:=lockstep']
        suite.start_node('hand_sim', 'hand_sim', *sim_args)
        groups: list[tuple[str, Sequence[str]]]
        if spec.controllers == 'one':
            groups = [('joint_controller', joints)]
        else:
            groups = []
            for hand in range(1, spec.hands + 1):
                prefix = '' if hand == 1 else f'hand{hand}_'
                groups += [(f'{prefix}{finger}_controller',
                            [f'{prefix}{name}' for name in finger_joints(finger)])
                           for finger in FINGERS]
        controller_fifo = (['--realtime-priority', str(spec.controller_priority)]
                           if spec.controller_priority else [])
        for name, names in groups:
            args = [*controller_fifo, '--ros-args', '--params-file',
                    str(CONFIG / 'joint_controller.yaml'), '-p', f'engine:={spec.engine}']
            if name != 'joint_controller':
                args += ['-r', f'__node:={name}']
            if list(names) != list(JOINT_NAMES):
                args += ['-p', f'joints:=[{",".join(names)}]']
            # No use_sim_time in lockstep, as dlr-hand bringup (bringup.STAMP_TIMED): the
            # controller's time is the state stamps.
            suite.start_node(name, 'joint_controller', *args)
            self.controllers.append(name)
        if spec.glove:
            suite.start_node('glove_publisher', 'glove_publisher', '--ros-args',
                             '--params-file', str(CONFIG / 'glove_publisher.yaml'))
            suite.start_node('glove_bridge', 'glove_bridge', '--ros-args',
                             '--params-file', str(CONFIG / 'glove_bridge.yaml'))
        else:
            self._start_references(joints)
        self._wait_running()

    def _start_references(self, joints: Sequence[str]) -> None:
        from builtin_interfaces.msg import Duration
        from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

        from dlr_hand_control.ros_common import REFERENCE_QOS

        assert self.monitor is not None
        node = self.monitor.node
        publisher = node.create_publisher(JointTrajectory, '/hand/reference', REFERENCE_QOS)
        flexion = [not name.endswith('_abd') for name in joints]
        count = [0]

        def publish() -> None:
            count[0] += 1
            angle = 0.3 if count[0] % 2 else 0.0
            msg = JointTrajectory()
            msg.joint_names = list(joints)
            point = JointTrajectoryPoint()
            point.positions = [angle if flex else 0.0 for flex in flexion]
            point.time_from_start = Duration(sec=0, nanosec=400_000_000)
            msg.points = [point]
            publisher.publish(msg)

        self._reference_timer = node.create_timer(0.5, publish)

    def _wait_running(self) -> None:
        monitor, suite = self.monitor, self.suite
        assert monitor is not None

        def running() -> bool:
            sim = monitor.get(SIM_STATUS)
            if sim is None or float(sim.values.get('steps', 0)) < 100:
                return False
            if not self.spec.lockstep and int(sim.values.get('command_latency_count', 0)) < 100:
                return False
            for name in self.controllers:
                status = monitor.get(f'{name}: controller')
                if status is None or float(status.values.get('cycles', 0)) < 100:
                    return False
            if self.spec.recorder:
                status = monitor.get('bag_recorder: bag_recorder')
                if status is None or int(status.values.get('topics', 0)) < 4:
                    return False
            return True

        monitor.wait_for('every node of the loop running', running, 60.0, suite)
        time.sleep(self._settle_s)

    # -- measuring ---------------------------------------------------------------------------

    def _statuses(self, after_s: float) -> dict[str, Status]:
        assert self.monitor is not None
        names = [SIM_STATUS, *(f'{c}: controller' for c in self.controllers)]
        return {name: self.monitor.fresh(name, after_s) for name in names}

    def measure(self, window_s: float) -> dict[str, Any]:
        """One window: rates, latency, late cycles, CPU per process (see the module doc)."""
        self.suite.check_alive()
        meter = CpuMeter(self.suite.pids())
        meter.start()
        before = self._statuses(time.monotonic())
        time.sleep(window_s)
        after = self._statuses(time.monotonic())
        cores = meter.stop()
        self.suite.check_alive()
        sim0, sim1 = before[SIM_STATUS], after[SIM_STATUS]

        def elapsed_s(first: Status, last: Status) -> float:
            # Realtime: the publishing node's own stamps (its clock when it counted; immune to
            # this process being scheduled late). Lockstep stamps are simulation time, so
            # there the receipt times count (windows of seconds: ms of jitter).
            if self.spec.lockstep:
                return last.received_s - first.received_s
            return last.stamp_s - first.stamp_s

        dt = elapsed_s(sim0, sim1)
        steps = float(sim1.values['steps']) - float(sim0.values['steps'])
        rates = []
        for name in self.controllers:
            c0, c1 = before[f'{name}: controller'], after[f'{name}: controller']
            rates.append((float(c1.values['cycles']) - float(c0.values['cycles']))
                         / elapsed_s(c0, c1))
        result: dict[str, Any] = {
            'wall_s': dt, 'steps': steps, 'step_rate_hz': steps / dt,
            'control_rate_hz': min(rates), 'cores': cores,
            'cores_total': sum(cores.values()),
        }
        if not self.spec.lockstep:
            hist = Histogram.parse(sim1.values['command_latency_histogram']).minus(
                Histogram.parse(sim0.values['command_latency_histogram']))
            expected = steps * len(self.controllers)
            result.update({
                'latency_p50_us': hist.percentile_us(0.5),
                'latency_p99_us': hist.percentile_us(0.99),
                'latency_p999_us': hist.percentile_us(0.999),
                'answers': hist.total,
                'late_fraction': (1.0 - hist.at_most(PERIOD_NS) / expected) if expected
                else math.nan,
            })
        else:
            result['cpu_us_per_step'] = {name: 1e6 * value / (steps / dt)
                                         for name, value in cores.items()}
        return result

    def close(self) -> dict[str, int]:
        """Stop everything (controllers first, the recorder last); exit codes by process."""
        codes: dict[str, int] = {}
        suite = self.suite
        order = [name for name in reversed(list(suite.processes)) if name != 'bag_recorder']
        if 'bag_recorder' in suite.processes:
            order.append('bag_recorder')  # after the publishers: it sees their last messages
        try:
            for name in order:
                # The recorder writes its backlog and finalises the bag after SIGINT: on a
                # loaded machine (it runs at normal priority beside SCHED_FIFO nodes) that can
                # take tens of seconds.
                codes[name] = suite.stop(name, timeout_s=90.0 if name == 'bag_recorder'
                                         else 15.0)
        finally:
            if self.monitor is not None:
                self.monitor.close()
            suite.close()
        return codes
