"""Built-in human-like glove motions, timed with minimum jerk.

A motion is a list of :class:`Keyframe` (target pose, move time, hold time, phase name) that a
:class:`KeyframeTrajectory` visits from the flat hand; every move is a minimum-jerk quintic.
Poses come from the glove profile (``flat``, ``fist``, ``pinch``, ``point``, ``spread``,
``thumb_opposition``), and derived poses (one finger curled, a half-open tap) are built from
those and the sensors' ``finger``/``kind`` fields, so the same motions work for any profile.

:class:`MotionSource` turns a trajectory into glove frames: an optional gain/offset distortion
(``raw = gain * angle + offset``, to test calibration), seeded Gaussian noise, and clipping to
the sensor range (what a glove driver's ADC does).
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass
from enum import IntEnum
from typing import TYPE_CHECKING

import numpy as np

from dlr_hand_control.glove.errors import GloveError
from dlr_hand_control.glove.profile import CALIBRATION_POSES, SensorKind
from dlr_hand_control.glove.source import GloveSample
from dlr_hand_sim.glove.minjerk import quintic_coefficients, quintic_eval

if TYPE_CHECKING:
    from collections.abc import Callable, Sequence

    from numpy.typing import ArrayLike, NDArray

    from dlr_hand_control.glove.profile import GloveProfile

NS_PER_S = 1_000_000_000


class MotionKind(IntEnum):
    """The built-in motions of ``glove_publisher`` (parameter ``motion``, lower case)."""

    OPEN = 0  #: open hand, held
    POWER_GRASP = 1  #: open -> fist (power grasp) -> hold -> release
    PINCH = 2  #: precision pinch of thumb and index, then release
    POINT = 3  #: index pointing, the others curled
    WAVE = 4  #: fingers half curl one after the other, twice (a ripple)
    TAPPING = 5  #: index taps the thumb four times
    SEQUENCE = 6  #: the motions named in ``sequence``, one after the other
    CALIBRATION = 7  #: the calibration poses (or follows the prompts of calibrate-glove)

    @classmethod
    def parse(cls, name: str) -> MotionKind:
        """Enum from a lower-case parameter value.

        Raises:
            GloveError: unknown motion name.
        """
        try:
            return cls[name.strip().upper()]
        except KeyError:
            choices = ', '.join(kind.name.lower() for kind in cls)
            msg = f'motion: {name!r} is not one of {choices}'
            raise GloveError(msg) from None


@dataclass(frozen=True, eq=False)
class Keyframe:
    """Move to ``target`` in ``move_s`` (minimum jerk), then hold it ``hold_s``; ``phase``
    names both parts."""

    target: NDArray[np.float64]
    move_s: float
    hold_s: float
    phase: str

    def __post_init__(self) -> None:
        if not (math.isfinite(self.move_s) and math.isfinite(self.hold_s)
                and self.move_s >= 0.0 and self.hold_s >= 0.0):
            msg = f'keyframe {self.phase!r}: move_s and hold_s must be >= 0'
            raise GloveError(msg)


@dataclass(frozen=True, eq=False)
class _Segment:
    start_ns: int
    move_ns: int
    hold_ns: int
    coefficients: NDArray[np.float64] | None  # None: no move (hold only)
    target: NDArray[np.float64]
    phase: str


class KeyframeTrajectory:
    """Minimum-jerk path through keyframes, starting at rest at ``start``."""

    def __init__(self, start: ArrayLike, keyframes: Sequence[Keyframe], *, loop: bool) -> None:
        if not keyframes:
            msg = 'motion: needs at least one keyframe'
            raise GloveError(msg)
        self.start = np.array(start, dtype=float)
        self.loop = loop
        self._segments: list[_Segment] = []
        position = self.start
        t_ns = 0
        for frame in keyframes:
            move_ns = round(frame.move_s * NS_PER_S)
            hold_ns = round(frame.hold_s * NS_PER_S)
            coefficients = None
            if move_ns > 0:
                zero = np.zeros_like(position)
                coefficients = quintic_coefficients(position, zero, zero, frame.target, zero,
                                                    zero, move_ns / NS_PER_S)
            self._segments.append(_Segment(t_ns, move_ns, hold_ns, coefficients,
                                           np.array(frame.target, dtype=float), frame.phase))
            t_ns += move_ns + hold_ns
            position = frame.target
        if t_ns <= 0:
            msg = 'motion: total duration must be > 0'
            raise GloveError(msg)
        self.duration_ns = t_ns
        self._starts = [segment.start_ns for segment in self._segments]

    def evaluate(self, t_ns: int) -> tuple[NDArray[np.float64], NDArray[np.float64],
                                           NDArray[np.float64], str]:
        """Position, velocity, acceleration and phase at time ``t_ns`` since the start."""
        if self.loop:
            t_ns %= self.duration_ns
        if t_ns < self._starts[0]:
            zero = np.zeros_like(self.start)
            return self.start.copy(), zero, zero.copy(), self._segments[0].phase
        segment = self._segments[bisect.bisect_right(self._starts, t_ns) - 1]
        local_ns = t_ns - segment.start_ns
        if segment.coefficients is not None and local_ns < segment.move_ns:
            position, velocity, acceleration = quintic_eval(segment.coefficients,
                                                            local_ns / NS_PER_S)
            return position, velocity, acceleration, segment.phase
        zero = np.zeros_like(segment.target)
        return segment.target.copy(), zero, zero.copy(), segment.phase

    def finished(self, t_ns: int) -> bool:
        """Past the end of a non-looping trajectory."""
        return not self.loop and t_ns >= self.duration_ns

    def retarget(self, t_ns: int, target: ArrayLike, move_s: float, phase: str) -> None:
        """From time ``t_ns`` on, go to ``target`` and stay: a minimum-jerk quintic from the
        current position, velocity and acceleration (no jump) to rest at ``target``."""
        position, velocity, acceleration, _ = self.evaluate(t_ns)
        target = np.array(target, dtype=float)
        zero = np.zeros_like(target)
        move_ns = max(1, round(move_s * NS_PER_S))
        coefficients = quintic_coefficients(position, velocity, acceleration, target, zero,
                                            zero, move_ns / NS_PER_S)
        self.start = position
        self.loop = False
        self._segments = [_Segment(t_ns, move_ns, 2**62, coefficients, target, phase)]
        self._starts = [t_ns]
        self.duration_ns = t_ns + move_ns


def curl_finger(profile: GloveProfile, finger: str, amount: float = 0.5) -> NDArray[np.float64]:
    """The flat pose with one finger's flexion sensors ``amount`` of the way to the fist."""
    pose = profile.pose('flat')
    fist = profile.pose('fist')
    indices = list(profile.sensors_of(finger, SensorKind.FLEXION))
    pose[indices] += amount * (fist[indices] - pose[indices])
    return pose


def _open(profile: GloveProfile, scale: float) -> list[Keyframe]:
    return [Keyframe(profile.pose('flat'), 0.5 * scale, 2.0 * scale, 'open')]


def _power_grasp(profile: GloveProfile, scale: float) -> list[Keyframe]:
    flat, fist = profile.pose('flat'), profile.pose('fist')
    return [
        Keyframe(flat, 0.0, 0.5 * scale, 'open'),
        Keyframe(fist, 1.2 * scale, 0.3 * scale, 'power_grasp'),
        Keyframe(fist, 0.0, 1.5 * scale, 'hold'),
        Keyframe(flat, 1.2 * scale, 0.3 * scale, 'release'),
    ]


def _pose_and_back(pose: str) -> Callable[[GloveProfile, float], list[Keyframe]]:
    def build(profile: GloveProfile, scale: float) -> list[Keyframe]:
        flat = profile.pose('flat')
        return [
            Keyframe(flat, 0.0, 0.5 * scale, 'open'),
            Keyframe(profile.pose(pose), 1.0 * scale, 1.0 * scale, pose),
            Keyframe(flat, 1.0 * scale, 0.3 * scale, 'release'),
        ]
    return build


def _wave(profile: GloveProfile, scale: float) -> list[Keyframe]:
    flat = profile.pose('flat')
    fingers = [finger for finger in ('index', 'middle', 'ring', 'pinky')
               if profile.sensors_of(finger, SensorKind.FLEXION)]
    frames = [Keyframe(flat, 0.0, 0.3 * scale, 'open')]
    for _ in range(2):
        frames.extend(Keyframe(curl_finger(profile, finger), 0.6 * scale, 0.0, 'wave')
                      for finger in fingers)
        frames.append(Keyframe(flat, 0.6 * scale, 0.0, 'wave'))
    frames.append(Keyframe(flat, 0.0, 0.3 * scale, 'open'))
    return frames


def _tapping(profile: GloveProfile, scale: float) -> list[Keyframe]:
    flat, pinch = profile.pose('flat'), profile.pose('pinch')
    half_open = flat + 0.5 * (pinch - flat)
    frames = [Keyframe(flat, 0.0, 0.3 * scale, 'open'),
              Keyframe(half_open, 0.6 * scale, 0.0, 'tapping')]
    for _ in range(4):
        frames.append(Keyframe(pinch, 0.35 * scale, 0.05 * scale, 'tapping'))
        frames.append(Keyframe(half_open, 0.35 * scale, 0.05 * scale, 'tapping'))
    frames.append(Keyframe(flat, 0.6 * scale, 0.3 * scale, 'open'))
    return frames


def _calibration(profile: GloveProfile, scale: float) -> list[Keyframe]:
    frames = [Keyframe(profile.pose(name), 1.2 * scale, 2.5 * scale, f'calibration_{name}')
              for name in CALIBRATION_POSES]
    frames.append(Keyframe(profile.pose('flat'), 1.2 * scale, 0.2 * scale, 'open'))
    return frames


_BUILDERS: dict[MotionKind, Callable[[GloveProfile, float], list[Keyframe]]] = {
    MotionKind.OPEN: _open,
    MotionKind.POWER_GRASP: _power_grasp,
    MotionKind.PINCH: _pose_and_back('pinch'),
    MotionKind.POINT: _pose_and_back('point'),
    MotionKind.WAVE: _wave,
    MotionKind.TAPPING: _tapping,
    MotionKind.CALIBRATION: _calibration,
}
DEFAULT_SEQUENCE: tuple[str, ...] = ('open', 'power_grasp', 'pinch', 'point', 'wave', 'tapping')


def build_keyframes(
    profile: GloveProfile,
    motion: MotionKind,
    *,
    sequence: Sequence[str] = DEFAULT_SEQUENCE,
    time_scale: float = 1.0,
) -> list[Keyframe]:
    """Keyframes of a built-in motion; all start and end at the profile's flat hand.

    Args:
        profile: supplies the poses.
        motion: which motion.
        sequence: motion names played one after the other for :attr:`MotionKind.SEQUENCE`.
        time_scale: multiplies every duration (2.0 = half as fast).

    Raises:
        GloveError: bad ``time_scale``, or a sequence entry that is not a plain motion.
    """
    if not math.isfinite(time_scale) or not 0.1 <= time_scale <= 10.0:
        msg = f'time_scale: must be in [0.1, 10] (got {time_scale})'
        raise GloveError(msg)
    if motion != MotionKind.SEQUENCE:
        return _BUILDERS[motion](profile, time_scale)
    if not sequence:
        msg = 'sequence: must name at least one motion'
        raise GloveError(msg)
    frames: list[Keyframe] = []
    for name in sequence:
        kind = MotionKind.parse(name)
        if kind == MotionKind.SEQUENCE:
            msg = 'sequence: cannot contain sequence itself'
            raise GloveError(msg)
        frames.extend(_BUILDERS[kind](profile, time_scale))
    return frames


def _broadcast(name: str, values: Sequence[float], size: int) -> NDArray[np.float64]:
    array = np.array(values, dtype=float)
    if array.ndim != 1 or array.size not in (1, size) or not np.all(np.isfinite(array)):
        msg = f'{name}: must be 1 or {size} finite numbers (got {list(values)})'
        raise GloveError(msg)
    return np.broadcast_to(array, (size,)).copy()


class MotionSource:
    """A :class:`~dlr_hand_control.glove.source.GloveSource` playing a built-in motion."""

    def __init__(
        self,
        profile: GloveProfile,
        motion: MotionKind,
        *,
        loop: bool = True,
        sequence: Sequence[str] = DEFAULT_SEQUENCE,
        time_scale: float = 1.0,
        noise_std_rad: float = 0.0,
        seed: int = 0,
        distortion_gain: Sequence[float] = (1.0,),
        distortion_offset_rad: Sequence[float] = (0.0,),
    ) -> None:
        if not math.isfinite(noise_std_rad) or not 0.0 <= noise_std_rad <= 0.1:
            msg = f'noise_std_rad: must be in [0, 0.1] rad (got {noise_std_rad})'
            raise GloveError(msg)
        self.profile = profile
        self.motion = motion
        self.time_scale = time_scale
        self.trajectory = KeyframeTrajectory(
            profile.pose('flat'),
            build_keyframes(profile, motion, sequence=sequence, time_scale=time_scale),
            loop=loop)
        self.noise_std_rad = noise_std_rad
        self._rng = np.random.default_rng(seed)
        self.gain = _broadcast('distortion_gain', distortion_gain, profile.size)
        if np.any(np.abs(self.gain) < 0.1):
            msg = f'distortion_gain: |gain| must be >= 0.1 (got {list(distortion_gain)})'
            raise GloveError(msg)
        self.offset = _broadcast('distortion_offset_rad', distortion_offset_rad, profile.size)
        self._lower, self._upper = profile.lower, profile.upper
        self._last_sample_ns: int | None = None

    @property
    def sensor_names(self) -> tuple[str, ...]:
        """The profile's sensor names."""
        return self.profile.sensor_names

    def angles(self, t_ns: int) -> tuple[NDArray[np.float64], str]:
        """Noise-free, undistorted sensor values and phase at ``t_ns``."""
        position, _, _, phase = self.trajectory.evaluate(t_ns)
        return position, phase

    def poll(self, t_ns: int) -> list[GloveSample]:
        """One frame sampled at ``t_ns`` (a glove samples when asked); none when the last
        frame was sampled at ``t_ns`` already.

        A timer can fire twice at one simulation time (rclpy's EventsExecutor did): a glove
        never sends two frames with one time, and a recorded CSV with a repeated time cannot
        be replayed.
        """
        if t_ns == self._last_sample_ns:
            return []
        self._last_sample_ns = t_ns
        position, phase = self.angles(t_ns)
        raw = self.gain * position + self.offset
        if self.noise_std_rad > 0.0:
            raw = raw + self._rng.normal(0.0, self.noise_std_rad, raw.shape)
        return [GloveSample(t_ns=t_ns, values=np.clip(raw, self._lower, self._upper),
                            phase=phase)]

    def finished(self, t_ns: int) -> bool:
        """A non-looping motion has played out (polling goes on returning its final pose)."""
        return self.trajectory.finished(t_ns)

    def go_to_pose(self, pose: str, t_ns: int, *, move_s: float = 1.2) -> str:
        """Follow a calibration prompt: move to the profile pose ``pose`` from wherever the
        glove is now (minimum jerk, no jump) and stay. Returns the new phase name.

        Raises:
            GloveError: the profile has no such pose.
        """
        phase = f'calibration_{pose}'
        self.trajectory.retarget(t_ns, self.profile.pose(pose), move_s * self.time_scale, phase)
        return phase
