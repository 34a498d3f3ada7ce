"""Baseline of cases 1 and 2: two bare rclpy processes doing ping-pong with the hand's messages.

``ping`` plays hand_sim's part without a plant: each period (``--mode timer``, a 1 kHz steady
timer like hand_sim's) or as soon as the previous answer is in (``--mode free``) it publishes a
16-name ``sensor_msgs/JointState`` (joint state) and a 12-name one (motor state) with the same
stamp (the system clock just before publishing, as hand_sim stamps). ``pong`` plays a
controller without a controller: when both states of one stamp have arrived it publishes a
12-name command carrying that stamp. ``ping`` records receipt minus stamp of every answer in
the same 10 µs histogram hand_sim uses (:class:`dlr_hand_sim.sim_core.CommandLatency`).

Both sides do what the nodes do around their computation -- raw (CDR) subscriptions,
preallocated serialized messages, rclpy's EventsExecutor, the same QoS -- and nothing else, so
the baseline is the floor that rclpy and DDS set for the loop on this machine.

Usage: ``python -m bench.pingpong pong`` and ``python -m bench.pingpong ping --out r.json
--warmup 2 --duration 10 [--mode free] [--realtime-priority 10]`` in one ROS domain.
"""

from __future__ import annotations

import argparse
import json
import os
import struct
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from rclpy.node import Node
from sensor_msgs.msg import JointState

from dlr_hand_control.bag_recorder import run_events_node
from dlr_hand_control.joint_state_cdr import JointStateWriter
from dlr_hand_control.ros_common import CONTROL_SUB_QOS, STATE_QOS, steady_clock
from dlr_hand_sim.plant.joints import DIP_NAMES, JOINT_NAMES
from dlr_hand_sim.sim_core import CommandLatency

if TYPE_CHECKING:
    from collections.abc import Sequence

JOINT_TOPIC = '/bench/joint_states'
MOTOR_TOPIC = '/bench/motor_states'
COMMAND_TOPIC = '/bench/motor_current_command'
_STAMP = struct.Struct('<iI')
_NS_PER_S = 1_000_000_000
#: Free mode: send again when no answer came for this long (discovery at start) [ns].
_RESEND_NS = 200_000_000


def _stamp_ns(blob: bytes) -> int:
    sec, nanosec = _STAMP.unpack_from(blob, 4)
    return sec * _NS_PER_S + nanosec


class PingNode(Node):
    """hand_sim's side: states out, answers in, round trip histogram."""

    def __init__(self, options: argparse.Namespace) -> None:
        super().__init__('bench_ping')
        self._options = options
        names = list(JOINT_NAMES)
        self._joint = JointStateWriter([*names, *DIP_NAMES], position=16, velocity=16, effort=16)
        self._motor = JointStateWriter(names, position=12, velocity=12, effort=12)
        self._joint.position[:] = np.linspace(0.0, 1.0, 16)
        self._motor.position[:] = np.linspace(0.0, 1.0, 12)
        self._joint_pub = self.create_publisher(JointState, JOINT_TOPIC, STATE_QOS)
        self._motor_pub = self.create_publisher(JointState, MOTOR_TOPIC, STATE_QOS)
        self.create_subscription(JointState, COMMAND_TOPIC, self._on_answer, STATE_QOS,
                                 raw=True)
        self.latency = CommandLatency()
        self.free = options.mode == 'free'
        self.sent = 0
        self.answered = 0
        self._outstanding_since = -1
        self._first_answer_ns = -1
        self._window_start_ns = -1
        self._windows: list[dict[str, object]] = []
        self._window_sent = 0
        self._window_answered = 0
        self.finished = False
        self.exit_code = 0
        self._result: dict[str, object] = {}
        period_s = 0.2 if self.free else options.period_s
        self._timer = self.create_timer(period_s, self._on_timer, clock=steady_clock())

    def _send(self) -> None:
        now = time.time_ns()
        self._joint_pub.publish(self._joint.serialized(now))
        self._motor_pub.publish(self._motor.serialized(now))
        self._outstanding_since = time.monotonic_ns()
        if self._window_start_ns >= 0:
            self.sent += 1

    def _on_timer(self) -> None:
        self._advance_window()
        if not self.free:
            self._send()
        elif self._outstanding_since < 0 or (
                time.monotonic_ns() - self._outstanding_since > _RESEND_NS):
            self._send()  # the first ping, or one lost before the other side matched

    def _on_answer(self, blob: bytes) -> None:
        receipt = time.time_ns()
        if self._first_answer_ns < 0:
            self._first_answer_ns = time.monotonic_ns()
        if self._window_start_ns >= 0 and not self.finished:
            self.latency.record(receipt - _stamp_ns(blob))
            self.answered += 1
        if self.free:
            self._advance_window()
            if not self.finished:
                self._send()

    def _advance_window(self) -> None:
        if self._first_answer_ns < 0 or self.finished:
            return
        now = time.monotonic_ns()
        warmup_ns = int(self._options.warmup * 1e9)
        if self._window_start_ns < 0 and now - self._first_answer_ns >= warmup_ns:
            self._window_start_ns = now
            self._mark('window_start')
        elif self._window_start_ns >= 0 and (
                now - self._window_start_ns >= int(self._options.duration * 1e9)):
            self._close_window(now)
            if len(self._windows) >= self._options.windows:
                self.finished = True
                out = Path(self._options.out)
                partial = out.with_suffix('.partial')
                partial.write_text(json.dumps({
                    'mode': self._options.mode, 'windows': self._windows,
                    'sched_fifo': os.sched_getscheduler(0) == os.SCHED_FIFO}))
                partial.replace(out)  # atomic: the runner never reads half a file
            else:
                self._window_start_ns = now

    def _mark(self, what: str) -> None:
        path = Path(self._options.out).with_suffix(f'.{what}')
        path.write_text(str(time.monotonic()))

    def _close_window(self, now_ns: int) -> None:
        wall_s = (now_ns - self._window_start_ns) / 1e9
        sent, answered = self.sent - self._window_sent, self.answered - self._window_answered
        self._window_sent, self._window_answered = self.sent, self.answered
        self._windows.append({
            'wall_s': wall_s, 'sent': sent, 'answered': answered,
            'round_trips_per_s': answered / wall_s, 'sent_per_s': sent / wall_s,
            'latency_histogram': self.latency.encode()})  # this window's answers only
        self.latency = CommandLatency()


class PongNode(Node):
    """A controller's side without a controller: answer each complete state pair."""

    def __init__(self) -> None:
        super().__init__('bench_pong')
        self._command = JointStateWriter(list(JOINT_NAMES), effort=12)
        self._pub = self.create_publisher(JointState, COMMAND_TOPIC, STATE_QOS)
        self._joint_stamp = -1
        self._motor_stamp = -2
        self._answered_stamp = -3
        self.create_subscription(JointState, JOINT_TOPIC, self._on_joint, CONTROL_SUB_QOS,
                                 raw=True)
        self.create_subscription(JointState, MOTOR_TOPIC, self._on_motor, CONTROL_SUB_QOS,
                                 raw=True)

    def _on_joint(self, blob: bytes) -> None:
        self._joint_stamp = _stamp_ns(blob)
        self._answer()

    def _on_motor(self, blob: bytes) -> None:
        self._motor_stamp = _stamp_ns(blob)
        self._answer()

    def _answer(self) -> None:
        stamp = self._joint_stamp
        if stamp == self._motor_stamp and stamp != self._answered_stamp:
            self._answered_stamp = stamp
            self._pub.publish(self._command.serialized(stamp))


def build_parser() -> argparse.ArgumentParser:
    """Options of ``python -m bench.pingpong``."""
    parser = argparse.ArgumentParser(prog='python -m bench.pingpong', description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('role', choices=('ping', 'pong'))
    parser.add_argument('--mode', choices=('timer', 'free'), default='timer',
                        help='ping each period (timer) or on each answer (free)')
    parser.add_argument('--period-s', type=float, default=0.001, help='timer period [s]')
    parser.add_argument('--warmup', type=float, default=2.0,
                        help='seconds after the first answer before measuring')
    parser.add_argument('--duration', type=float, default=10.0,
                        help='measured seconds per window')
    parser.add_argument('--windows', type=int, default=1, help='consecutive windows')
    parser.add_argument('--out', default='pingpong.json', help='ping: result file (JSON)')
    parser.add_argument('--realtime-priority', type=int, default=0, metavar='N',
                        help='SCHED_FIFO priority N (0: normal scheduling)')
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point: run one side until SIGINT (pong) or the window is measured (ping)."""
    args = list(sys.argv if argv is None else argv)
    options = build_parser().parse_args(args[1:])
    if options.realtime_priority > 0:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(options.realtime_priority))
    if options.role == 'pong':
        return run_events_node(PongNode, args[:1])
    return run_events_node(lambda: PingNode(options), args[:1])


if __name__ == '__main__':
    sys.exit(main())


def run_pingpong(work_dir: Path, *, mode: str, warmup_s: float, duration_s: float,
                 windows: int = 1, priority: int = 0, timeout_s: float = 60.0,
                 ) -> dict[str, Any]:
    """Run ping and pong as two processes in a leased domain; ping's result plus CPU [cores].

    The result has ``windows``: one dict per window of ``duration_s`` (``round_trips_per_s``,
    ``latency_histogram`` of that window, ...), and ``cores`` per process over all windows.
    ``priority`` > 0 runs both under SCHED_FIFO (as the loop under test is run).
    """
    from bench.common import BenchError, CpuMeter, Suite

    suite = Suite(work_dir)
    out = work_dir / f'ping-{mode}.json'
    out.unlink(missing_ok=True)
    marker = out.with_suffix('.window_start')
    marker.unlink(missing_ok=True)
    fifo = ['--realtime-priority', str(priority)] if priority > 0 else []
    module = [sys.executable, '-m', 'bench.pingpong']
    try:
        suite.start('pong', [*module, 'pong', *fifo])
        suite.start('ping', [*module, 'ping', '--mode', mode, '--warmup', str(warmup_s),
                             '--duration', str(duration_s), '--windows', str(windows),
                             '--out', str(out), *fifo])
        meter = CpuMeter(suite.pids())
        end = time.monotonic() + timeout_s
        while not marker.exists():
            if time.monotonic() > end:
                msg = f'ping-pong ({mode}) never answered:\n{suite.log("ping")[-2000:]}'
                raise BenchError(msg)
            suite.check_alive()
            time.sleep(0.02)
        meter.start()
        while not out.exists():
            if suite.processes['ping'].poll() is not None and not out.exists():
                msg = f'ping exited without a result:\n{suite.log("ping")[-2000:]}'
                raise BenchError(msg)
            if time.monotonic() > end + duration_s * windows:
                msg = f'ping-pong ({mode}) did not finish'
                raise BenchError(msg)
            time.sleep(0.02)
        cores = meter.stop()
        result: dict[str, Any] = json.loads(out.read_text())
        result['cores'] = cores
        return result
    finally:
        suite.close()
