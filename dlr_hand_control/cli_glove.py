"""``dlr-hand calibrate-glove`` and ``dlr-hand glove-record-csv``.

``calibrate-glove`` guides the user through the profile's calibration poses (flat hand, fist,
spread, thumb opposition) while listening to ``/glove/joint_states``, fits a per-sensor gain
and offset by least squares against the poses' nominal angles and writes a calibration YAML
that ``glove_bridge`` loads (``-p calibration_file:=FILE``). Each prompt is also published on
``/glove/calibration_pose`` (std_msgs/String, latched), which ``glove_publisher`` with
``motion: calibration`` follows, so the whole procedure runs end to end without a person
(``--yes``).

``glove-record-csv`` records ``/glove/joint_states`` (and the phase on ``/glove/phase``) into a
glove CSV that ``glove_publisher -p csv_file:=FILE`` replays.

Both also run stand-alone: ``python -m dlr_hand_control.cli_glove calibrate-glove ...``.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from dlr_hand_control.glove.bridge import FrameValidator, Rejection
from dlr_hand_control.glove.calibration import FitKind, fit_calibration, write_calibration
from dlr_hand_control.glove.errors import GloveError
from dlr_hand_control.glove.profile import (
    CALIBRATION_POSES,
    DEFAULT_PROFILE,
    load_profile,
    resolve_config_path,
)
from dlr_hand_control.glove.source import BufferedSource, GloveSample

if TYPE_CHECKING:
    from collections.abc import Sequence

    from numpy.typing import NDArray

    from dlr_hand_control.glove.profile import GloveProfile

GLOVE_TOPIC = '/glove/joint_states'
PHASE_TOPIC = '/glove/phase'
PROMPT_TOPIC = '/glove/calibration_pose'


def register(subparsers: Any) -> None:
    """Add ``calibrate-glove`` and ``glove-record-csv`` to the ``dlr-hand`` command."""
    calibrate = subparsers.add_parser(
        'calibrate-glove',
        help='guide through calibration poses and write a glove calibration YAML',
        description=('Guide the user through the calibration poses while listening to '
                     f'{GLOVE_TOPIC}; fit gain and offset per sensor (least squares against '
                     "the poses' nominal angles from the profile) and write a calibration "
                     'YAML for glove_bridge (-p calibration_file:=FILE).'),
    )
    calibrate.add_argument('--out', required=True, type=Path, help='calibration YAML to write')
    calibrate.add_argument('--profile', default=DEFAULT_PROFILE,
                           help=f'glove profile YAML (default {DEFAULT_PROFILE})')
    calibrate.add_argument('--seconds-per-pose', type=float, default=2.0, metavar='S',
                           help='recording time per pose [s] (default 2.0)')
    calibrate.add_argument('--settle-s', type=float, default=1.0, metavar='S',
                           help='time to get into a pose before recording starts [s] '
                                '(default 1.0)')
    calibrate.add_argument('--yes', action='store_true',
                           help='non-interactive: do not wait for Enter, just follow the '
                                'timing (for scripts, tests and glove_publisher)')
    calibrate.add_argument('--poses', default=','.join(CALIBRATION_POSES),
                           help=f'comma-separated poses (default {",".join(CALIBRATION_POSES)})')
    calibrate.add_argument('--max-std-rad', type=float, default=0.03, metavar='RAD',
                           help='a pose whose sensors vary more than this while recorded was '
                                'not held still (default 0.03 rad)')
    calibrate.add_argument('--topic', default=GLOVE_TOPIC, help=f'default {GLOVE_TOPIC}')
    calibrate.add_argument('--timeout-s', type=float, default=10.0, metavar='S',
                           help='give up when no valid glove frame arrives this long')
    calibrate.set_defaults(func=run_calibrate)

    record = subparsers.add_parser(
        'glove-record-csv',
        help='record /glove/joint_states into a glove CSV file for replay',
        description=(f'Record {GLOVE_TOPIC} (and {PHASE_TOPIC}) into a glove CSV: time_s plus '
                     'one column per profile sensor (replay: glove_publisher -p '
                     'csv_file:=FILE). Stops after --frames, --duration or Ctrl-C.'),
    )
    record.add_argument('--out', required=True, type=Path, help='CSV file to write')
    record.add_argument('--profile', default=DEFAULT_PROFILE,
                        help=f'glove profile YAML (default {DEFAULT_PROFILE})')
    record.add_argument('--frames', type=int, default=0, help='stop after N frames')
    record.add_argument('--duration', type=float, default=0.0, metavar='S',
                        help='stop after S seconds of glove time')
    record.add_argument('--decimals', type=int, default=None,
                        help='digits after the point (default: exact round-trip repr)')
    record.add_argument('--topic', default=GLOVE_TOPIC, help=f'default {GLOVE_TOPIC}')
    record.add_argument('--timeout-s', type=float, default=10.0, metavar='S',
                        help='give up when no valid glove frame arrives this long')
    record.set_defaults(func=run_record)


class _GloveListener:
    """A small rclpy node that validates glove frames into a :class:`BufferedSource`."""

    def __init__(self, name: str, profile: GloveProfile, topic: str, *, prompts: bool = False,
                 phases: bool = False) -> None:
        import rclpy
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import JointState
        from std_msgs.msg import String

        from dlr_hand_control.ros_common import LATCHED_QOS, stamp_to_ns

        self._rclpy = rclpy
        self._stamp_to_ns = stamp_to_ns
        self._string = String
        rclpy.init()
        self.node = rclpy.create_node(name)
        self.validator = FrameValidator(profile)
        self.source = BufferedSource(profile.sensor_names)
        self.rejected: dict[str, int] = {}
        self.phase = ''
        # RELIABLE like STATE_QOS, but a deep reader history: a recording or a calibration
        # must keep every frame even when this process is briefly descheduled.
        deep = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        self.node.create_subscription(JointState, topic, self._on_glove, deep)
        self._prompt_pub = (self.node.create_publisher(String, PROMPT_TOPIC, LATCHED_QOS)
                            if prompts else None)
        if phases:
            self.node.create_subscription(String, PHASE_TOPIC, self._on_phase, LATCHED_QOS)

    def _on_glove(self, msg: Any) -> None:
        checked = self.validator.check(msg.name, np.asarray(msg.position, dtype=float),
                                       velocity_len=len(msg.velocity),
                                       effort_len=len(msg.effort))
        if isinstance(checked, Rejection):
            key = checked.reason.name.lower()
            self.rejected[key] = self.rejected.get(key, 0) + 1
            return
        self.source.push(GloveSample(t_ns=self._stamp_to_ns(msg.header.stamp), values=checked,
                                     phase=self.phase))

    def _on_phase(self, msg: Any) -> None:
        self.phase = msg.data

    def announce(self, pose: str) -> None:
        """Publish the pose the user is asked for (glove_publisher follows it)."""
        if self._prompt_pub is not None:
            self._prompt_pub.publish(self._string(data=pose))

    def spin_for(self, seconds: float) -> None:
        """Process messages for ``seconds``."""
        end = time.monotonic() + seconds
        while (remaining := end - time.monotonic()) > 0.0:
            self._rclpy.spin_once(self.node, timeout_sec=min(0.05, remaining))

    def wait_for_frames(self, timeout_s: float) -> list[GloveSample]:
        """Spin until at least one valid frame arrived (returned), or ``timeout_s`` passed."""
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            self._rclpy.spin_once(self.node, timeout_sec=0.05)
            frames = self.source.poll(0)
            if frames:
                return frames
        return []

    def no_data_message(self, topic: str, timeout_s: float) -> str:
        """Why nothing arrived, for the error line."""
        rejected = ', '.join(f'{k}: {v}' for k, v in sorted(self.rejected.items()))
        extra = (f'; frames arrived but were rejected ({rejected}): does the glove match the '
                 f'profile {self.validator.profile.name}?' if rejected else
                 '; is the glove driver (or glove_publisher) running on this ROS_DOMAIN_ID?')
        return f'no valid glove frame on {topic} within {timeout_s:g} s{extra}'

    def close(self) -> None:
        """Destroy the node and shut rclpy down."""
        self.node.destroy_node()
        self._rclpy.try_shutdown()


def _pose_list(text: str, profile: GloveProfile) -> list[str]:
    poses = [name.strip() for name in text.split(',') if name.strip()]
    if len(poses) < 2:
        msg = f'--poses: need at least two poses (got {text!r})'
        raise GloveError(msg)
    for name in poses:
        profile.pose(name)
    return poses


def _record_pose(
    listener: _GloveListener, seconds: float, settle_s: float
) -> NDArray[np.float64]:
    listener.spin_for(settle_s)
    listener.source.poll(0)
    listener.spin_for(seconds)
    frames = listener.source.poll(0)
    if not frames:
        return np.empty((0, listener.validator.profile.size))
    return np.vstack([frame.values for frame in frames])


def run_calibrate(args: argparse.Namespace) -> int:
    """``dlr-hand calibrate-glove``; exit 0 written, 1 no/bad data, 2 bad arguments or files."""
    try:
        profile = load_profile(resolve_config_path(args.profile))
        poses = _pose_list(args.poses, profile)
        if not args.seconds_per_pose > 0.0 or not args.settle_s >= 0.0:
            msg = '--seconds-per-pose must be > 0 and --settle-s >= 0'
            raise GloveError(msg)
    except GloveError as err:
        print(f'dlr-hand calibrate-glove: error: {err}', file=sys.stderr)
        return 2
    listener = _GloveListener('glove_calibration', profile, args.topic, prompts=True)
    try:
        return _calibrate(args, profile, poses, listener)
    finally:
        listener.announce('flat')
        listener.spin_for(0.1)
        listener.close()


def _calibrate(
    args: argparse.Namespace, profile: GloveProfile, poses: list[str], listener: _GloveListener
) -> int:
    print(f'Calibrating glove profile {profile.name} ({profile.size} sensors) on {args.topic}; '
          f'{len(poses)} poses, {args.seconds_per_pose:g} s each.', flush=True)
    listener.announce(poses[0])
    if not listener.wait_for_frames(args.timeout_s):
        print(f'dlr-hand calibrate-glove: error: '
              f'{listener.no_data_message(args.topic, args.timeout_s)}', file=sys.stderr)
        return 1
    samples: dict[str, NDArray[np.float64]] = {}
    for number, pose in enumerate(poses, start=1):
        while True:
            listener.announce(pose)
            print(f'[{number}/{len(poses)}] {pose}: {profile.poses[pose].prompt}', flush=True)
            if args.yes:
                print(f'      recording starts in {args.settle_s:g} s', flush=True)
            else:
                try:
                    input('      press Enter while holding the pose ... ')
                except EOFError:
                    print('dlr-hand calibrate-glove: error: no terminal to read Enter from; '
                          'use --yes for timed poses', file=sys.stderr)
                    return 2
            frames = _record_pose(listener, args.seconds_per_pose, args.settle_s)
            if frames.shape[0] < 5:
                print(f'dlr-hand calibrate-glove: error: only {frames.shape[0]} frame(s) '
                      f'while recording {pose}; '
                      f'{listener.no_data_message(args.topic, args.seconds_per_pose)}',
                      file=sys.stderr)
                return 1
            spread = frames.std(axis=0)
            worst = int(np.argmax(spread))
            if spread[worst] <= args.max_std_rad:
                print(f'      {frames.shape[0]} frames, steadiest-to-worst sensor std '
                      f'{spread.min():.4f}..{spread[worst]:.4f}', flush=True)
                samples[pose] = frames
                break
            text = (f'the hand moved while recording {pose} (sensor '
                    f'{profile.sensors[worst].name} std {spread[worst]:.3f} > '
                    f'{args.max_std_rad:g})')
            if args.yes:
                print(f'dlr-hand calibrate-glove: error: {text}', file=sys.stderr)
                return 1
            print(f'      {text}; again, please.', flush=True)
    try:
        fits = fit_calibration(profile, samples)
    except GloveError as err:
        print(f'dlr-hand calibrate-glove: error: {err}', file=sys.stderr)
        return 1
    print(f'{"sensor":<24} {"gain":>8} {"offset":>9} {"rms":>8}  fit')
    for fit in fits:
        print(f'{fit.sensor:<24} {fit.gain:8.4f} {fit.offset:9.4f} {fit.residual_rms:8.4f}  '
              f'{fit.fit.name.lower()}')
    offset_only = [fit.sensor for fit in fits if fit.fit == FitKind.OFFSET_ONLY]
    if offset_only:
        print(f'note: the poses do not move {", ".join(offset_only)}: offset only (gain 1).')
    try:
        write_calibration(args.out, profile, fits,
                          note=f'poses {", ".join(poses)}; {args.seconds_per_pose:g} s each')
    except GloveError as err:
        print(f'dlr-hand calibrate-glove: error: {err}', file=sys.stderr)
        return 2
    print(f'wrote {args.out}; use it with: glove_bridge --ros-args --params-file '
          f'config/glove_bridge.yaml -p calibration_file:={args.out}', flush=True)
    return 0


def run_record(args: argparse.Namespace) -> int:
    """``dlr-hand glove-record-csv``; exit 0 written, 1 no data, 2 bad arguments or files."""
    from dlr_hand_sim.glove.csvfile import GloveCsvWriter

    try:
        profile = load_profile(resolve_config_path(args.profile))
        if args.frames < 0 or args.duration < 0.0 or (args.decimals is not None
                                                      and not 0 <= args.decimals <= 17):
            msg = '--frames and --duration must be >= 0, --decimals in [0, 17]'
            raise GloveError(msg)
        writer = GloveCsvWriter(args.out, profile, decimals=args.decimals,
                                comment=f'recorded by dlr-hand glove-record-csv from '
                                        f'{args.topic}, glove profile {profile.name}')
    except GloveError as err:
        print(f'dlr-hand glove-record-csv: error: {err}', file=sys.stderr)
        return 2
    listener = _GloveListener('glove_csv_recorder', profile, args.topic, phases=True)
    first_ns: int | None = None
    last_ns = 0
    try:
        frames = listener.wait_for_frames(args.timeout_s)
        if not frames:
            print(f'dlr-hand glove-record-csv: error: '
                  f'{listener.no_data_message(args.topic, args.timeout_s)}', file=sys.stderr)
            return 1
        print(f'recording {args.topic} to {args.out} ...', flush=True)
        while True:
            for frame in frames:
                first_ns = frame.t_ns if first_ns is None else first_ns
                if args.duration and (frame.t_ns - first_ns) * 1e-9 > args.duration:
                    return 0
                writer.write(frame)
                last_ns = frame.t_ns
                if args.frames and writer.rows >= args.frames:
                    return 0
            listener.spin_for(0.02)
            frames = listener.source.poll(0)
    except KeyboardInterrupt:
        return 0
    finally:
        writer.close()
        listener.close()
        span = 0.0 if first_ns is None else (last_ns - first_ns) * 1e-9
        rejected = sum(listener.rejected.values())
        print(f'wrote {writer.rows} frames ({span:.2f} s) to {args.out}'
              + (f'; skipped {rejected} rejected frame(s)' if rejected else ''), flush=True)


def main(argv: Sequence[str] | None = None) -> int:
    """Stand-alone entry: ``python -m dlr_hand_control.cli_glove COMMAND ...``."""
    parser = argparse.ArgumentParser(prog='dlr-hand', description='Glove tools of dlr-hand.')
    register(parser.add_subparsers(title='commands', dest='command', metavar='COMMAND'))
    args = parser.parse_args(argv)
    if getattr(args, 'func', None) is None:
        parser.print_help()
        return 2
    return int(args.func(args))


if __name__ == '__main__':
    sys.exit(main())
