"""The glove bridge core: validate a glove frame, map it to the hand and condition it.

One accepted frame becomes one :class:`Reference` (12 joints) through a fixed pipeline::

    raw (profile order) -> calibration -> mapping matrix -> joint limits -> deadband
        -> low-pass -> rate limiter (speed, acceleration) -> joint limits
        -> velocity, acceleration = filtered differences

Safety lives here too, so it is tested without ROS: a frame that breaks a rule is rejected with
a :class:`RejectReason` and never reaches the pipeline; no valid frame for ``glove_timeout_s``
switches to :attr:`BridgeState.HOLDING` (hold the last reference at rest); the first valid frame
afterwards resumes from the held reference through the rate limiter, so the reference never
jumps. Times are integer nanoseconds: ``stamp_ns`` is the glove's sample time, ``now_ns`` a
monotonic receipt time used for the timeout.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import IntEnum
from typing import TYPE_CHECKING, Any

import numpy as np

from dlr_hand_control.glove.errors import GloveError
from dlr_hand_control.glove.filters import (
    BUTTERWORTH_DAMPING,
    Deadband,
    DifferenceEstimator,
    FilterOrder,
    LowPassFilter,
    RateLimiter,
)
from dlr_hand_control.glove.profile import GRASP_TORQUE_SENSOR, SensorKind
from dlr_hand_sim.plant.joints import JOINT_NAMES

if TYPE_CHECKING:
    from collections.abc import Sequence

    from numpy.typing import NDArray

    from dlr_hand_control.glove.calibration import Calibration
    from dlr_hand_control.glove.mapping import HandMapping, JointLimits
    from dlr_hand_control.glove.profile import GloveProfile

#: Default joints that receive the grasp torque as effort: the flexion joints.
GRASP_JOINTS: tuple[str, ...] = tuple(name for name in JOINT_NAMES if not name.endswith('_abd'))
#: The stamp interval used by the filters is clamped to this multiple range of the period.
DT_CLAMP = (0.25, 4.0)


class EffortSource(IntEnum):
    """Where the desired grasp torque (JointTrajectory effort) comes from."""

    NONE = 0  #: no effort field
    PARAMETER = 1  #: ``grasp_torque_nm`` on ``grasp_torque_joints``
    SENSOR = 2  #: the profile's ``grasp_torque`` sensor [N·m] on ``grasp_torque_joints``


class BridgeState(IntEnum):
    """What the bridge is doing."""

    WAITING = 0  #: no valid frame yet
    STREAMING = 1  #: valid frames arrive within the timeout
    HOLDING = 2  #: glove lost: holding the last reference at rest


class RejectReason(IntEnum):
    """Why a glove frame was rejected (checked in this order)."""

    LENGTH_MISMATCH = 0  #: position/velocity/effort length differs from name length
    DUPLICATE_NAME = 1  #: a sensor name appears twice
    UNKNOWN_SENSOR = 2  #: a name that is not in the profile
    MISSING_SENSOR = 3  #: a profile sensor is absent
    NON_FINITE = 4  #: NaN or Inf
    OUT_OF_RANGE = 5  #: a value outside the profile's range for that sensor
    STALE_STAMP = 6  #: stamp not after the previous accepted frame's
    FUTURE_STAMP = 7  #: stamp further ahead of the bridge's clock than ``max_stamp_ahead_s``


def _number(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        msg = f'{name}: must be a number (got {value!r})'
        raise GloveError(msg)
    return float(value)


def _check_range(name: str, value: float, low: float, high: float, *, open_low: bool = True,
                 unit: str = '') -> None:
    inside = (low < value if open_low else low <= value) and value <= high
    if not (math.isfinite(value) and inside):
        bracket = '(' if open_low else '['
        msg = f'{name}: must be in {bracket}{low:g}, {high:g}]{unit} (got {value:g})'
        raise GloveError(msg)


@dataclass(frozen=True)
class BridgeConfig:
    """Tunable bridge parameters; field names equal the ROS parameter names.

    Defaults are chosen for a 100 Hz glove: a 10 Hz Butterworth keeps human hand motion
    (mostly below 5 Hz) and removes sensor noise and tremor above it; 3 rad/s (~170 deg/s) and
    40 rad/s^2 bound what the tendon-driven joints are asked to do.
    """

    expected_rate_hz: float = 100.0  #: nominal glove rate; time_from_start = 1/rate [Hz]
    glove_timeout_s: float = 0.2  #: no valid frame this long -> hold [s]
    filter_order: FilterOrder = FilterOrder.SECOND  #: low-pass order (1 or 2)
    filter_cutoff_hz: float = 10.0  #: low-pass cutoff [Hz]
    filter_damping: float = BUTTERWORTH_DAMPING  #: second-order damping ratio zeta (0, 1]
    velocity_cutoff_hz: float = 20.0  #: cutoff of the velocity/acceleration estimators [Hz]
    max_joint_speed_rad_s: float = 3.0  #: speed bound of every reference [rad/s]
    max_joint_accel_rad_s2: float = 40.0  #: acceleration bound of every reference [rad/s^2]
    deadband_rad: float = 0.002  #: backlash deadband half-width on the mapped target [rad]
    max_stamp_ahead_s: float = 0.5  #: a frame stamped further in the future is rejected [s]
    effort_source: EffortSource = EffortSource.NONE  #: where the grasp torque comes from
    grasp_torque_nm: float = 0.0  #: desired grasp torque for EffortSource.PARAMETER [N·m]
    grasp_torque_joints: tuple[str, ...] = GRASP_JOINTS  #: joints that get the grasp torque

    def __post_init__(self) -> None:
        _check_range('expected_rate_hz', self.expected_rate_hz, 1.0, 1000.0, open_low=False,
                     unit=' Hz')
        nyquist = self.expected_rate_hz / 2.0
        _check_range('glove_timeout_s', self.glove_timeout_s, 2.0 / self.expected_rate_hz, 10.0,
                     open_low=False, unit=' s (at least two glove periods)')
        try:
            object.__setattr__(self, 'filter_order', FilterOrder(self.filter_order))
        except ValueError:
            msg = f'filter_order: must be 1 or 2 (got {self.filter_order!r})'
            raise GloveError(msg) from None
        _check_range('filter_cutoff_hz', self.filter_cutoff_hz, 0.0, nyquist,
                     unit=' Hz (below half the expected glove rate)')
        _check_range('filter_damping', self.filter_damping, 0.0, 1.0)
        _check_range('velocity_cutoff_hz', self.velocity_cutoff_hz, 0.0, nyquist,
                     unit=' Hz (below half the expected glove rate)')
        _check_range('max_joint_speed_rad_s', self.max_joint_speed_rad_s, 0.0, 50.0,
                     unit=' rad/s')
        _check_range('max_joint_accel_rad_s2', self.max_joint_accel_rad_s2, 0.0, 5000.0,
                     unit=' rad/s^2')
        _check_range('deadband_rad', self.deadband_rad, 0.0, 0.1, open_low=False, unit=' rad')
        _check_range('max_stamp_ahead_s', self.max_stamp_ahead_s, 0.0, 3600.0, unit=' s')
        try:
            object.__setattr__(self, 'effort_source', EffortSource(self.effort_source))
        except ValueError:
            msg = f'effort_source: unknown value {self.effort_source!r}'
            raise GloveError(msg) from None
        _check_range('grasp_torque_nm', self.grasp_torque_nm, -1.0, 1.0, open_low=False,
                     unit=' N·m')
        joints = tuple(self.grasp_torque_joints)
        unknown = [name for name in joints if name not in JOINT_NAMES]
        if unknown or len(set(joints)) != len(joints):
            msg = (f'grasp_torque_joints: must be distinct hand joints (bad: '
                   f'{unknown or "duplicates"}; joints are {", ".join(JOINT_NAMES)})')
            raise GloveError(msg)
        object.__setattr__(self, 'grasp_torque_joints', joints)

    @property
    def period_ns(self) -> int:
        """Expected glove period [ns] (also the published ``time_from_start``)."""
        return round(1e9 / self.expected_rate_hz)

    @property
    def period_s(self) -> float:
        """Expected glove period [s]."""
        return 1.0 / self.expected_rate_hz

    @classmethod
    def from_values(cls, **values: Any) -> BridgeConfig:
        """Build from loosely typed values (ROS parameters): ints become floats, enum names
        (``'sensor'``) become enums.

        Raises:
            GloveError: an unknown name or a value that breaks a rule (the message names it).
        """
        fields = cls.__dataclass_fields__
        kwargs: dict[str, Any] = {}
        for name, value in values.items():
            if name not in fields:
                msg = f'{name}: not a bridge parameter'
                raise GloveError(msg)
            if name == 'filter_order':
                if isinstance(value, bool) or not isinstance(value, int):
                    msg = f'filter_order: must be the integer 1 or 2 (got {value!r})'
                    raise GloveError(msg)
                kwargs[name] = value
            elif name == 'effort_source':
                kwargs[name] = _enum(EffortSource, name, value)
            elif name == 'grasp_torque_joints':
                kwargs[name] = tuple(value)
            else:
                kwargs[name] = _number(name, value)
        return cls(**kwargs)


def _enum(enum: type[EffortSource], name: str, value: Any) -> EffortSource:
    if isinstance(value, str):
        try:
            return enum[value.upper()]
        except KeyError:
            pass
    choices = ', '.join(member.name.lower() for member in enum)
    msg = f'{name}: must be one of {choices} (got {value!r})'
    raise GloveError(msg)


@dataclass(frozen=True)
class Rejection:
    """A rejected frame: the reason and a human-readable detail for the log."""

    reason: RejectReason
    detail: str


@dataclass(frozen=True, eq=False)
class Reference:
    """One reference point for the 12 hand joints (JointTrajectory with one point)."""

    stamp_ns: int  #: glove sample time of the frame it came from (hold: time of the hold)
    positions_rad: NDArray[np.float64]
    velocities_rad_s: NDArray[np.float64]
    accelerations_rad_s2: NDArray[np.float64]
    effort_nm: NDArray[np.float64] | None  #: desired torque per joint, or None
    time_from_start_ns: int  #: when the controllers should reach it
    holding: bool  #: True for a hold reference (glove lost)


class FrameValidator:
    """Checks one JointState frame against a profile and reorders it to profile order.

    The permutation for the last seen name list is cached, so a glove that always sends the
    same names costs one tuple comparison per frame.
    """

    def __init__(self, profile: GloveProfile) -> None:
        self.profile = profile
        self._lower = profile.lower
        self._upper = profile.upper
        self._names: tuple[str, ...] | None = None
        self._order: NDArray[np.intp] | None = None

    def check(
        self,
        names: Sequence[str],
        positions: NDArray[np.float64],
        *,
        velocity_len: int = 0,
        effort_len: int = 0,
    ) -> NDArray[np.float64] | Rejection:
        """The frame's values in profile order, or the :class:`Rejection` that stops it."""
        count = len(names)
        if positions.shape != (count,) or velocity_len not in (0, count) or effort_len not in (
                0, count):
            return Rejection(RejectReason.LENGTH_MISMATCH,
                             f'{count} names but {positions.size} positions, {velocity_len} '
                             f'velocities, {effort_len} efforts')
        key = tuple(names)
        if key != self._names:
            order = self._order_for(key)
            if isinstance(order, Rejection):
                return order
            self._names, self._order = key, order
        assert self._order is not None
        values = np.empty(self.profile.size)
        values[self._order] = positions
        finite = np.isfinite(values)
        if not np.all(finite):
            bad = int(np.argmin(finite))
            return Rejection(RejectReason.NON_FINITE,
                             f'sensor {self.profile.sensors[bad].name} = {values[bad]}')
        outside = (values < self._lower) | (values > self._upper)
        if np.any(outside):
            bad = int(np.argmax(outside))
            sensor = self.profile.sensors[bad]
            return Rejection(RejectReason.OUT_OF_RANGE,
                             f'sensor {sensor.name} = {values[bad]:.6g} outside '
                             f'[{sensor.lower:g}, {sensor.upper:g}] {sensor.unit}')
        return values

    def _order_for(self, names: tuple[str, ...]) -> NDArray[np.intp] | Rejection:
        if len(set(names)) != len(names):
            duplicate = next(name for index, name in enumerate(names) if name in names[:index])
            return Rejection(RejectReason.DUPLICATE_NAME, f'sensor {duplicate!r} appears twice')
        unknown = [name for name in names if not self.profile.has_sensor(name)]
        if unknown:
            return Rejection(RejectReason.UNKNOWN_SENSOR,
                             f'{unknown[:3]} not in profile {self.profile.name}')
        if len(names) != self.profile.size:
            missing = [name for name in self.profile.sensor_names if name not in names]
            return Rejection(RejectReason.MISSING_SENSOR,
                             f'missing {missing[:3]}{" ..." if len(missing) > 3 else ""} '
                             f'({len(missing)} of {self.profile.size})')
        return np.array([self.profile.index(name) for name in names], dtype=np.intp)


@dataclass
class BridgeCounters:
    """What the bridge has seen (for diagnostics)."""

    frames_received: int = 0
    frames_accepted: int = 0
    rejected: dict[RejectReason, int] = field(
        default_factory=lambda: dict.fromkeys(RejectReason, 0))
    holds: int = 0
    resumes: int = 0
    limited_frames: int = 0

    @property
    def rejected_total(self) -> int:
        """All rejected frames."""
        return sum(self.rejected.values())


class GloveBridgeCore:
    """Glove frames in, hand references out; see the module docstring for the pipeline."""

    def __init__(
        self,
        profile: GloveProfile,
        calibration: Calibration,
        mapping: HandMapping,
        limits: JointLimits,
        config: BridgeConfig,
    ) -> None:
        if mapping.sensor_names != profile.sensor_names or calibration.sensor_names != (
                profile.sensor_names):
            msg = 'bridge: mapping, calibration and profile disagree on the sensors'
            raise GloveError(msg)
        if mapping.joint_names != limits.joint_names:
            msg = 'bridge: mapping and joint limits disagree on the joints'
            raise GloveError(msg)
        self.profile = profile
        self.calibration = calibration
        self.mapping = mapping
        self.limits = limits
        self.joint_names = mapping.joint_names
        self.validator = FrameValidator(profile)
        self.counters = BridgeCounters()
        self.state = BridgeState.WAITING
        size = len(self.joint_names)
        self._deadband = Deadband(size, config.deadband_rad)
        self._lowpass = LowPassFilter(size, config.filter_order, config.filter_cutoff_hz,
                                      config.filter_damping)
        self._limiter = RateLimiter(size, config.max_joint_speed_rad_s,
                                    config.max_joint_accel_rad_s2, config.period_s)
        self._velocity = DifferenceEstimator(size, config.velocity_cutoff_hz)
        self._acceleration = DifferenceEstimator(size, config.velocity_cutoff_hz)
        self._hand_state: NDArray[np.float64] | None = None
        self._last_stamp_ns: int | None = None
        self._last_valid_ns: int | None = None
        self._last: Reference | None = None
        self._effort_sensor: int | None = None
        self.config = config
        self.reconfigure(config)

    def reconfigure(self, config: BridgeConfig) -> None:
        """Apply new tunables without resetting any state (bumpless).

        Raises:
            GloveError: ``effort_source: sensor`` but the profile has no ``grasp_torque``.
        """
        effort_sensor = None
        if config.effort_source == EffortSource.SENSOR:
            if not self.profile.has_sensor(GRASP_TORQUE_SENSOR) or self.profile.sensors[
                    self.profile.index(GRASP_TORQUE_SENSOR)].kind != SensorKind.TORQUE:
                msg = (f'effort_source: sensor needs a torque sensor named '
                       f'{GRASP_TORQUE_SENSOR!r} in glove profile {self.profile.name!r}')
                raise GloveError(msg)
            effort_sensor = self.profile.index(GRASP_TORQUE_SENSOR)
        self._effort_sensor = effort_sensor
        self._effort_mask = np.array([name in config.grasp_torque_joints
                                      for name in self.joint_names], dtype=float)
        self._deadband.width = config.deadband_rad
        self._lowpass.configure(config.filter_order, config.filter_cutoff_hz,
                                config.filter_damping)
        self._limiter.max_speed = config.max_joint_speed_rad_s
        self._limiter.max_accel = config.max_joint_accel_rad_s2
        self._limiter.period_s = config.period_s
        self._velocity.cutoff_hz = config.velocity_cutoff_hz
        self._acceleration.cutoff_hz = config.velocity_cutoff_hz
        self.config = config

    def set_hand_state(self, positions_rad: NDArray[np.float64]) -> None:
        """The measured hand position [rad]: where the first reference starts from."""
        self._hand_state = np.array(positions_rad, dtype=float)

    @property
    def last_reference(self) -> Reference | None:
        """The last reference produced (stream or hold)."""
        return self._last

    def process(
        self,
        names: Sequence[str],
        positions: NDArray[np.float64],
        *,
        stamp_ns: int,
        now_ns: int,
        clock_ns: int | None = None,
        velocity_len: int = 0,
        effort_len: int = 0,
    ) -> Reference | Rejection:
        """Handle one glove frame.

        Args:
            names: JointState names (glove sensors).
            positions: JointState positions, same order as ``names``.
            stamp_ns: the frame's sample time [ns] (header stamp).
            now_ns: monotonic receipt time [ns], for the timeout.
            clock_ns: the bridge's clock at receipt [ns], same clock as the stamps; a stamp
                more than ``max_stamp_ahead_s`` ahead of it is rejected (None: not checked).
            velocity_len: length of the frame's velocity array (must be 0 or len(names)).
            effort_len: length of the frame's effort array (must be 0 or len(names)).

        Returns:
            The reference to publish, or the rejection (nothing to publish).
        """
        self.counters.frames_received += 1
        checked = self.validator.check(names, positions, velocity_len=velocity_len,
                                       effort_len=effort_len)
        if isinstance(checked, Rejection):
            self.counters.rejected[checked.reason] += 1
            return checked
        if clock_ns is not None and stamp_ns - clock_ns > round(
                self.config.max_stamp_ahead_s * 1e9):
            rejection = Rejection(RejectReason.FUTURE_STAMP,
                                  f'stamp {(stamp_ns - clock_ns) * 1e-9:.3f} s ahead of this '
                                  "node's clock; are the glove's and this host's clocks "
                                  'synchronised?')
            self.counters.rejected[rejection.reason] += 1
            return rejection
        if (self.state == BridgeState.STREAMING and self._last_stamp_ns is not None
                and stamp_ns <= self._last_stamp_ns):
            rejection = Rejection(RejectReason.STALE_STAMP,
                                  f'stamp {stamp_ns} ns is not after the previous '
                                  f'{self._last_stamp_ns} ns')
            self.counters.rejected[rejection.reason] += 1
            return rejection
        self.counters.frames_accepted += 1
        calibrated = self.calibration.apply(checked)
        target = self.limits.clamp(self.mapping.apply(calibrated))
        config = self.config
        if self.state == BridgeState.STREAMING and self._last_stamp_ns is not None:
            dt_s = (stamp_ns - self._last_stamp_ns) * 1e-9
            dt_s = min(max(dt_s, DT_CLAMP[0] * config.period_s), DT_CLAMP[1] * config.period_s)
        else:
            dt_s = config.period_s
            self._restart(target)
        self.state = BridgeState.STREAMING
        self._last_stamp_ns = stamp_ns
        self._last_valid_ns = now_ns
        smoothed = self._lowpass.step(self._deadband.step(target), dt_s)
        self._limiter.step(smoothed)
        self._limiter.clamp(self.limits.lower_rad, self.limits.upper_rad)
        if self._limiter.limited:
            self.counters.limited_frames += 1
        positions_rad = self._limiter.position.copy()
        speed, accel = config.max_joint_speed_rad_s, config.max_joint_accel_rad_s2
        velocities = np.clip(self._velocity.step(positions_rad, dt_s), -speed, speed)
        accelerations = np.clip(self._acceleration.step(velocities, dt_s), -accel, accel)
        reference = Reference(
            stamp_ns=stamp_ns,
            positions_rad=positions_rad,
            velocities_rad_s=velocities,
            accelerations_rad_s2=accelerations,
            effort_nm=self._effort(calibrated),
            time_from_start_ns=config.period_ns,
            holding=False,
        )
        self._last = reference
        return reference

    def tick(self, now_ns: int, stamp_ns: int) -> Reference | None:
        """Watchdog: call periodically. Returns a hold reference while the glove is lost.

        Args:
            now_ns: monotonic time [ns], same clock as ``process(now_ns=...)``.
            stamp_ns: time to stamp a hold reference with [ns].
        """
        if self.state == BridgeState.STREAMING and self._last_valid_ns is not None and (
                now_ns - self._last_valid_ns >= round(self.config.glove_timeout_s * 1e9)):
            self.state = BridgeState.HOLDING
            self.counters.holds += 1
        if self.state != BridgeState.HOLDING or self._last is None:
            return None
        last = self._last
        zeros = np.zeros_like(last.positions_rad)
        hold = Reference(stamp_ns=stamp_ns, positions_rad=last.positions_rad.copy(),
                         velocities_rad_s=zeros, accelerations_rad_s2=zeros.copy(),
                         effort_nm=None if last.effort_nm is None else last.effort_nm.copy(),
                         time_from_start_ns=self.config.period_ns, holding=True)
        self._last = hold
        return hold

    def seconds_since_valid(self, now_ns: int) -> float:
        """Seconds since the last accepted frame (inf before the first)."""
        if self._last_valid_ns is None:
            return math.inf
        return (now_ns - self._last_valid_ns) * 1e-9

    def _restart(self, target: NDArray[np.float64]) -> None:
        """First frame, or first after a hold: filters settle on the new target, the limiter
        starts where the hand is (or at the held reference) at rest."""
        if self.state == BridgeState.HOLDING and self._last is not None:
            start = self._last.positions_rad
            self.counters.resumes += 1
        elif self._hand_state is not None:
            start = self.limits.clamp(self._hand_state)
        else:
            start = target
        self._deadband.reset(target)
        self._lowpass.reset(target)
        self._limiter.reset(start)
        self._velocity.reset(start)
        self._acceleration.reset(np.zeros_like(start))

    def _effort(self, calibrated: NDArray[np.float64]) -> NDArray[np.float64] | None:
        source = self.config.effort_source
        if source == EffortSource.NONE:
            return None
        if source == EffortSource.SENSOR and self._effort_sensor is not None:
            torque = float(calibrated[self._effort_sensor])
        else:
            torque = self.config.grasp_torque_nm
        return self._effort_mask * torque
