"""``glove_publisher``: a simulated dataglove, or the replay of a recorded glove CSV.

Publishes ``/glove/joint_states`` (sensor_msgs/JointState: one value per sensor of the glove
profile, named as in the profile, radians; header.stamp = the frame's sample time;
STATE_QOS) at ``rate_hz`` and the current motion phase on ``/glove/phase`` (std_msgs/String,
latched, published when it changes, so a demo can show it). With ``motion: calibration`` it
also follows the prompts of ``dlr-hand calibrate-glove`` on ``/glove/calibration_pose``
(std_msgs/String, latched), like a user holding each pose when asked.

Run: ``glove_publisher --ros-args --params-file config/glove_publisher.yaml`` (or
``python -m dlr_hand_sim.glove_publisher --ros-args ...``).
"""

from __future__ import annotations

import argparse
import math
import sys
from typing import TYPE_CHECKING, Any

from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from dlr_hand_control.glove.errors import GloveError
from dlr_hand_control.glove.profile import DEFAULT_PROFILE, load_profile, resolve_config_path
from dlr_hand_control.glove_bridge import (
    declare_parameters,
    reject_unknown_parameters,
    run_configured,
)
from dlr_hand_control.ros_common import (
    LATCHED_QOS,
    OK,
    STATE_QOS,
    WARN,
    DiagnosticsPublisher,
    RateCounter,
    diagnostic_status,
    ns_to_stamp,
    strip_ros_args,
)
from dlr_hand_sim.glove.csvfile import CsvSource, read_glove_csv
from dlr_hand_sim.glove.motions import DEFAULT_SEQUENCE, MotionKind, MotionSource

if TYPE_CHECKING:
    from collections.abc import Sequence

    from diagnostic_msgs.msg import DiagnosticStatus

NODE_NAME = 'glove_publisher'
GLOVE_TOPIC = '/glove/joint_states'
PHASE_TOPIC = '/glove/phase'
PROMPT_TOPIC = '/glove/calibration_pose'
#: Polling period of a CSV replay [s] (its timing resolution).
CSV_POLL_PERIOD_S = 0.001
#: After wait_for_subscribers is reached on this side, give the subscribers' side of the DDS
#: match this long to complete, so that nobody misses the first frame [ns].
MATCH_GRACE_NS = 100_000_000

DEFAULTS: dict[str, Any] = {
    'profile_file': DEFAULT_PROFILE,
    'rate_hz': 100.0,
    'motion': 'sequence',
    'sequence': list(DEFAULT_SEQUENCE),
    'loop': True,
    'time_scale': 1.0,
    'csv_file': '',
    'noise_std_rad': 0.002,
    'seed': 0,
    'distortion_gain': [1.0],
    'distortion_offset_rad': [0.0],
    'wait_for_subscribers': 0,
    'exit_when_done': False,
    'frame_id': 'glove',
}


def _require(name: str, value: Any, kind: type | tuple[type, ...], rule: str) -> Any:
    if isinstance(value, bool) and kind is not bool:
        msg = f'parameter {name}: {rule} (got {value!r})'
        raise GloveError(msg)
    if not isinstance(value, kind):
        msg = f'parameter {name}: {rule} (got {value!r})'
        raise GloveError(msg)
    return value


class GlovePublisherNode(Node):
    """The ``glove_publisher`` node (see the module docstring)."""

    def __init__(self, **node_options: Any) -> None:
        """Args:
            node_options: passed to :class:`rclpy.node.Node` (e.g. ``context``, ``cli_args``).

        Raises:
            GloveError: a parameter or file is invalid (the message names it).
        """
        super().__init__(NODE_NAME, **node_options)
        values = declare_parameters(self, DEFAULTS, read_only=True)
        reject_unknown_parameters(self, lambda name: name in DEFAULTS)
        rate_hz = float(_require('rate_hz', values['rate_hz'], (int, float),
                                 'must be a number of Hz in [1, 1000]'))
        if not (math.isfinite(rate_hz) and 1.0 <= rate_hz <= 1000.0):
            msg = f'parameter rate_hz: must be in [1, 1000] Hz (got {rate_hz:g})'
            raise GloveError(msg)
        loop = _require('loop', values['loop'], bool, 'must be true or false')
        self._exit_when_done = _require('exit_when_done', values['exit_when_done'], bool,
                                        'must be true or false')
        self._wait_for = _require('wait_for_subscribers', values['wait_for_subscribers'], int,
                                  'must be an integer >= 0')
        if self._wait_for < 0:
            msg = f'parameter wait_for_subscribers: must be >= 0 (got {self._wait_for})'
            raise GloveError(msg)
        self._frame_id = str(values['frame_id'])
        profile_path = resolve_config_path(str(values['profile_file']))
        self.profile = load_profile(profile_path)
        csv_file = str(values['csv_file'] or '')
        self._motion_source: MotionSource | None = None
        if csv_file:
            csv_path = resolve_config_path(csv_file)
            recording = read_glove_csv(csv_path, self.profile)
            self.source: CsvSource | MotionSource = CsvSource(recording, loop=loop)
            what = (f'replaying {csv_path} ({recording.times_ns.size} frames, '
                    f'{recording.duration_ns * 1e-9:.2f} s{", looped" if loop else ""})')
        else:
            motion = MotionKind.parse(str(values['motion']))
            try:
                self._motion_source = MotionSource(
                    self.profile, motion, loop=loop,
                    sequence=[str(name) for name in values['sequence'] or []],
                    time_scale=float(_require('time_scale', values['time_scale'],
                                              (int, float), 'must be a number')),
                    noise_std_rad=float(_require('noise_std_rad', values['noise_std_rad'],
                                                 (int, float), 'must be a number of rad')),
                    seed=_require('seed', values['seed'], int, 'must be an integer'),
                    distortion_gain=list(values['distortion_gain'] or [1.0]),
                    distortion_offset_rad=list(values['distortion_offset_rad'] or [0.0]))
            except GloveError as err:
                msg = f'parameter {err}'
                raise GloveError(msg) from err
            self.source = self._motion_source
            duration = self._motion_source.trajectory.duration_ns * 1e-9
            what = (f'motion {motion.name.lower()} ({duration:.1f} s'
                    f'{", looped" if loop else ""})')
        self._names = list(self.profile.sensor_names)
        self._start_ns: int | None = None
        self._matched_ns: int | None = None
        self._phase = ''
        self._frames = RateCounter()
        self._publisher = self.create_publisher(JointState, GLOVE_TOPIC, STATE_QOS)
        self._phase_publisher = self.create_publisher(String, PHASE_TOPIC, LATCHED_QOS)
        if self._motion_source is not None and self._motion_source.motion == (
                MotionKind.CALIBRATION):
            self.create_subscription(String, PROMPT_TOPIC, self._on_prompt, LATCHED_QOS)
        # A recording is polled at 1 kHz whatever its rate: each row goes out within 1 ms of its
        # recorded time (at 1/rate_hz a row could leave up to a glove period late, and the
        # bridge and controllers, which schedule by stamp, would see it late).
        period_s = CSV_POLL_PERIOD_S if csv_file else 1.0 / rate_hz
        self._timer = self.create_timer(period_s, self._on_timer)
        DiagnosticsPublisher(self, self._collect_diagnostics)
        waiting = (f'; waiting for {self._wait_for} subscriber(s) on {GLOVE_TOPIC}'
                   if self._wait_for else '')
        self.get_logger().info(
            f'glove profile {self.profile.name} ({self.profile.size} sensors) from '
            f'{profile_path}: {what} at {rate_hz:g} Hz on {GLOVE_TOPIC}{waiting}')

    def _on_timer(self) -> None:
        now_ns = self.get_clock().now().nanoseconds
        if self._start_ns is None:
            if self._publisher.get_subscription_count() < self._wait_for:
                self._matched_ns = None
                return
            if self._wait_for:
                if self._matched_ns is None:
                    self._matched_ns = now_ns
                if now_ns - self._matched_ns < MATCH_GRACE_NS:
                    return
            self._start_ns = now_ns
            self.get_logger().info('publishing')
        t_ns = now_ns - self._start_ns
        for sample in self.source.poll(t_ns):
            msg = JointState()
            msg.header.stamp = ns_to_stamp(self._start_ns + sample.t_ns)
            msg.header.frame_id = self._frame_id
            msg.name = self._names
            msg.position = sample.values.tolist()
            self._publisher.publish(msg)
            self._frames.tick()
            if sample.phase and sample.phase != self._phase:
                self._set_phase(sample.phase, sample.t_ns)
        if self.source.finished(t_ns) and self._exit_when_done:
            self.get_logger().info(f'done after {t_ns * 1e-9:.2f} s ({self._frames.total} '
                                   'frames); exiting')
            self._timer.cancel()
            self.context.try_shutdown()

    def _set_phase(self, phase: str, t_ns: int) -> None:
        if phase == self._phase:
            return
        self._phase = phase
        self._phase_publisher.publish(String(data=phase))
        self.get_logger().info(f'phase: {phase} (t = {t_ns * 1e-9:.2f} s)')

    def _on_prompt(self, msg: String) -> None:
        if self._motion_source is None:
            return
        t_ns = 0 if self._start_ns is None else (
            self.get_clock().now().nanoseconds - self._start_ns)
        try:
            phase = self._motion_source.go_to_pose(msg.data, t_ns)
        except GloveError as err:
            self.get_logger().warning(f'ignoring calibration prompt: {err}')
            return
        self._set_phase(phase, t_ns)

    def _collect_diagnostics(self) -> list[DiagnosticStatus]:
        rate = self._frames.roll()
        started = self._start_ns is not None
        level = OK if started else WARN
        message = (f'publishing, phase {self._phase or "-"}' if started
                   else f'waiting for {self._wait_for} subscriber(s)')
        return [diagnostic_status(f'{self.get_name()}: glove output', level, message, [
            ('profile', self.profile.name), ('frames', self._frames.total),
            ('rate_hz', rate), ('phase', self._phase)])]


def build_arg_parser() -> argparse.ArgumentParser:
    """``--help`` of the node."""
    motions = ', '.join(kind.name.lower() for kind in MotionKind)
    return argparse.ArgumentParser(
        prog=NODE_NAME,
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description=(
            'Simulated dataglove: built-in human-like motions with minimum-jerk timing, or the\n'
            'replay of a recorded glove CSV (time_s plus one column per profile sensor).\n\n'
            f'  publishes  {GLOVE_TOPIC} (sensor_msgs/JointState, one value per sensor)\n'
            f'  publishes  {PHASE_TOPIC} (std_msgs/String, latched: the motion phase)\n'
            f'  subscribes {PROMPT_TOPIC} (std_msgs/String; motion calibration only)\n\n'
            'ROS parameters (see config/glove_publisher.yaml): ' + ', '.join(DEFAULTS) + '\n'
            f'motions: {motions}'),
        epilog=('example: glove_publisher --ros-args --params-file config/glove_publisher.yaml '
                '-p motion:=power_grasp -p loop:=false'),
    )


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``glove_publisher``; returns the exit code (2 on a configuration or
    glove file error)."""
    argv = list(sys.argv if argv is None else argv)
    build_arg_parser().parse_args(strip_ros_args(argv[1:]))
    # Not the EventsExecutor: on simulation time its timer fired twice at one clock time now
    # and then (two frames with one stamp: the bridge rejected the second as stale, and a
    # glove-record-csv file of the run had a repeated time and could not be replayed).
    return run_configured(GlovePublisherNode, argv, events_executor=False)


if __name__ == '__main__':
    sys.exit(main())
