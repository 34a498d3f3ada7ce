"""The PID baseline: a joint position PID with feed-forward and anti-windup.

This is the controller a ros2_control user would put on the joint (``pid_controller`` on the
joint position state interface, current as the command interface), written for this plant:

    e   = θ_d − θ                     (θ: the joint PSD angle, where the target must be met)
    u   = u_ff + K_p·e + I + K_d·(dθ_d/dt − dq_m/dt)
    dI/dt = K_i·e + (sat(u) − u)/T_t   (back-calculation anti-windup, T_t = K_p/K_i)
    u_ff = [g²J_m·d²θ_d/dt² + g²B_m·dθ_d/dt] / (g·K_I)   (nominal motor model, as the SMC's u_eq)

and the command ``sat(u)`` is clipped at the controller's ``current_limit_a``, the SMC's limit.
The derivative acts on the motor speed (the tracking converter, in joint units): the joint's
own speed carries the 2° backlash and the lightly damped link mode (√(k_1/J_link) ≈ 260 rad/s,
ζ ≈ 0.06), the motor speed is the collocated damping signal. There is no torque control and
no observer: in contact (fig7c, fig7d) the PID keeps controlling position.

Tuning (documented in docs/robustness.md, reproduced by :func:`tune_pid`): the gains minimise
the ITAE of the joint angle, ``∫ (t − t0)·|θ_d − θ| dt`` [deg·s²] from the start of the move to
the end of the run, on the *nominal* fig7b step (the real closed loop: plant, backlash,
quantisation, 1 kHz), by Nelder–Mead in log-gain space, subject to a gain margin of 2 (6 dB)
checked in the same simulation: with all gains doubled the nominal loop must not limit-cycle
(peak-to-peak of θ over the last 0.3 s at most :data:`LIMIT_CYCLE_PP_DEG`). Without that
constraint the ITAE optimum sits on the edge of the limit cycle through the backlash and the
link mode (K_p = 100 A/rad, K_d = 0.3 A·s/rad gives 0.0120 deg·s²; K_p = 135 A/rad there
already limit-cycles).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from dlr_hand_control.control import ControllerStatus, FaultFlag
from dlr_hand_control.control.arrays import BoolArray, FloatArray, IntArray, clip
from dlr_hand_control.sweep.errors import SweepError

if TYPE_CHECKING:
    from collections.abc import Callable

    from dlr_hand_control.control import ControllerConfig, JointReference, MeasurementLike
    from dlr_hand_control.experiments import Recording

#: A joint that moves more than this peak to peak over the last 0.3 s is limit-cycling [deg].
LIMIT_CYCLE_PP_DEG = 0.05
#: Window of the limit-cycle check, at the end of the run [s].
LIMIT_CYCLE_WINDOW_S = 0.3


@dataclass(frozen=True)
class PidGains:
    """Gains of the PID baseline (joint side, current in A).

    The defaults are the result of :func:`tune_pid` on the nominal fig7b step (see the module
    docstring and docs/robustness.md): ITAE 0.01457 deg·s²; the grid's best point with a
    gain margin was (100, 2000, 3.0) with 0.0211 deg·s²; 1.1 × the defaults already
    limit-cycles when doubled, so the margin is just above 2.

    Attributes:
        kp_a_per_rad: Proportional gain on the joint angle error [A/rad].
        ki_a_per_rad_s: Integral gain [A/(rad·s)].
        kd_a_s_per_rad: Derivative gain on the speed error (motor speed) [A·s/rad].
        tracking_time_s: Back-calculation time constant T_t [s]; 0 = K_p/K_i.
        velocity_feedforward: Fraction of the nominal g²B_m·dθ_d/dt fed forward [1].
        acceleration_feedforward: Fraction of the nominal g²J_m·d²θ_d/dt² fed forward [1].
    """

    kp_a_per_rad: float = 121.4
    ki_a_per_rad_s: float = 1925.0
    kd_a_s_per_rad: float = 3.017
    tracking_time_s: float = 0.0
    velocity_feedforward: float = 1.0
    acceleration_feedforward: float = 1.0

    def __post_init__(self) -> None:
        for name in self.__dataclass_fields__:
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | float) or not (
                    math.isfinite(value) and value >= 0.0):
                msg = f'PID gain {name} must be a finite number >= 0, got {value!r}'
                raise SweepError(msg)
        if self.tracking_time_s == 0.0 and self.ki_a_per_rad_s > 0.0 and self.kp_a_per_rad == 0:
            msg = 'PID tracking_time_s must be > 0 when kp_a_per_rad is 0 and ki is not'
            raise SweepError(msg)

    @property
    def antiwindup_gain_per_s(self) -> float:
        """``1/T_t`` of the back-calculation [1/s] (0 without an integrator)."""
        if self.ki_a_per_rad_s == 0.0:
            return 0.0
        tracking = self.tracking_time_s or self.kp_a_per_rad / self.ki_a_per_rad_s
        return 1.0 / tracking

    def scaled(self, factor: float) -> PidGains:
        """The same controller with K_p, K_i and K_d multiplied by ``factor`` (T_t kept)."""
        tracking = self.tracking_time_s or (self.kp_a_per_rad / self.ki_a_per_rad_s
                                            if self.ki_a_per_rad_s > 0 else 0.0)
        return PidGains(self.kp_a_per_rad * factor, self.ki_a_per_rad_s * factor,
                        self.kd_a_s_per_rad * factor, tracking,
                        self.velocity_feedforward, self.acceleration_feedforward)

    def as_dict(self) -> dict[str, float]:
        """Every field by name (for reports and results files)."""
        return {name: float(getattr(self, name)) for name in self.__dataclass_fields__}


class PidState(NamedTuple):
    """Memory of the PID between cycles (arrays of shape (n,))."""

    integrator_a: FloatArray
    command_a: FloatArray


class PidController:
    """The PID baseline for every joint of a config; steps like :class:`ParallelController`.

    Only the nominal motor model (for the feed-forward) and the current limit are taken from
    the controller config; the sliding mode design, the dynamic reference, the impedance law
    and the observer are not used.
    """

    def __init__(self, config: ControllerConfig, gains: PidGains | None = None) -> None:
        self.config = config
        self.gains = gains if gains is not None else PidGains()
        self._n = config.joint_count
        motors = [joint.motor for joint in config.joints]
        gear = np.array([motor.gear_ratio for motor in motors])
        torque_per_amp = gear * np.array([motor.torque_constant_nm_per_a for motor in motors])
        g = self.gains
        self._velocity_ff = g.velocity_feedforward * gear ** 2 * np.array(
            [motor.damping_nm_s_per_rad for motor in motors]) / torque_per_amp
        self._acceleration_ff = g.acceleration_feedforward * gear ** 2 * np.array(
            [motor.inertia_kg_m2 for motor in motors]) / torque_per_amp
        self._limit = np.asarray(config.arrays.current_limit_a, dtype=np.float64)
        self._antiwindup = g.antiwindup_gain_per_s

    @property
    def joint_names(self) -> tuple[str, ...]:
        """The joints, in array order."""
        return self.config.joint_names

    def initial_state(self, measurement: MeasurementLike) -> PidState:
        """Integrator and command at zero (the start reference holds the measured angle)."""
        del measurement
        return PidState(np.zeros(self._n), np.zeros(self._n))

    def step(self, state: PidState, measurement: MeasurementLike, reference: JointReference,
             dt_s: float) -> tuple[FloatArray, PidState, ControllerStatus]:
        """One cycle for every joint: (current command [A], new state, status).

        Non-finite inputs of a joint give 0 A and a fault flag for it; its integrator holds.
        """
        with np.errstate(over='ignore', invalid='ignore'):
            return self._step(state, measurement, reference, dt_s)

    def _step(self, state: PidState, measurement: MeasurementLike, reference: JointReference,
              dt_s: float) -> tuple[FloatArray, PidState, ControllerStatus]:
        g = self.gains
        joint = np.asarray(measurement.joint_angle_rad, dtype=np.float64)
        motor_speed = np.asarray(measurement.motor_velocity_rad_s, dtype=np.float64)
        target = np.asarray(reference.position_rad, dtype=np.float64)
        speed = np.asarray(reference.velocity_rad_s, dtype=np.float64)
        acceleration = np.asarray(reference.acceleration_rad_s2, dtype=np.float64)
        error = target - joint
        feedforward = self._velocity_ff * speed + self._acceleration_ff * acceleration
        law = (feedforward + g.kp_a_per_rad * error + state.integrator_a
               + g.kd_a_s_per_rad * (speed - motor_speed))
        ok: BoolArray = np.isfinite(law) & bool(math.isfinite(dt_s) and dt_s > 0.0)
        command = np.where(ok, clip(law, -self._limit, self._limit), 0.0)
        integrator = state.integrator_a + dt_s * (
            g.ki_a_per_rad_s * error + self._antiwindup * (command - law))
        integrator = np.where(ok & np.isfinite(integrator), integrator, state.integrator_a)
        zeros = np.zeros(self._n)
        fault: IntArray = np.where(ok, 0, int(FaultFlag.NUMERIC)).astype(np.int8)
        status = ControllerStatus(
            mode=np.zeros(self._n, dtype=np.int8),
            target_rad=target,
            target_velocity_rad_s=speed,
            desired_torque_nm=zeros,
            surface=np.where(ok, error, 0.0),
            current_command_a=command,
            law_current_a=np.where(ok, law, 0.0),
            motor_reference_rad=target,
            correction_rad=zeros,
            contact_torque_nm=np.asarray(measurement.joint_torque_nm, dtype=np.float64),
            saturated=ok & (np.abs(law) > self._limit),
            switched=np.zeros(self._n, dtype=bool),
            fault=fault,
        )
        return command, PidState(integrator, command), status


def pid_factory(gains: PidGains | None = None) -> Callable[[ControllerConfig], PidController]:
    """A ``controller_factory`` for :func:`dlr_hand_control.experiments.run_experiment`."""
    def build(config: ControllerConfig) -> PidController:
        return PidController(config, gains)
    return build


# --- tuning ---------------------------------------------------------------------------------


class TuningPoint(NamedTuple):
    """One evaluation of the tuning objective on the nominal fig7b step."""

    gains: PidGains
    itae_deg_s2: float
    doubled_pp_deg: float
    passed: bool

    @property
    def margin_ok(self) -> bool:
        """Whether the doubled gains leave the loop free of a limit cycle."""
        return self.doubled_pp_deg <= LIMIT_CYCLE_PP_DEG


def itae_deg_s2(recording: Recording) -> float:
    """``∫ (t − t0)·|θ_d − θ| dt`` of the experiment's joint from its first segment [deg·s²]."""
    start = recording.scenario.segments[0].time_s
    time = recording.time_s
    error = np.degrees(recording.joint('reference.position_rad')
                       - recording.joint('measured.joint_angle_rad'))
    after = time >= start - 0.5 * recording.dt_s
    value = float(np.sum((time[after] - start) * np.abs(error[after])) * recording.dt_s)
    return value if math.isfinite(value) else math.inf


def tail_peak_to_peak_deg(recording: Recording) -> float:
    """Peak-to-peak joint angle over the last :data:`LIMIT_CYCLE_WINDOW_S` [deg]."""
    tail = recording.joint('measured.joint_angle_rad')[
        -round(LIMIT_CYCLE_WINDOW_S / recording.dt_s):]
    value = float(np.degrees(np.max(tail) - np.min(tail)))
    return value if math.isfinite(value) else math.inf


def evaluate_gains(gains: PidGains) -> TuningPoint:
    """ITAE of ``gains`` and the limit-cycle check of ``2·gains`` on the nominal fig7b step."""
    from dlr_hand_control.experiments import run_experiment

    with np.errstate(all='ignore'):
        result, recording = run_experiment('fig7b', controller_factory=pid_factory(gains))
        _, doubled = run_experiment('fig7b', controller_factory=pid_factory(gains.scaled(2.0)))
    return TuningPoint(gains, itae_deg_s2(recording), tail_peak_to_peak_deg(doubled),
                       result.passed)


#: Stage 1 of the tuning: the grid of K_p [A/rad], K_i/K_p [1/s] and K_d [A·s/rad].
TUNING_GRID: tuple[tuple[float, ...], tuple[float, ...], tuple[float, ...]] = (
    (40.0, 55.0, 70.0, 85.0, 100.0), (6.0, 12.0, 20.0), (0.3, 1.0, 3.0))


def tune_pid(*, max_evaluations: int = 80,
             log: Callable[[TuningPoint], None] | None = None) -> TuningPoint:
    """Minimise the ITAE of the nominal fig7b step over (K_p, K_i, K_d), gain margin 2.

    Stage 1 evaluates :data:`TUNING_GRID`; stage 2 refines the best point with a gain margin
    by Nelder–Mead (scipy) on ``log(K_p), log(K_i), log(K_d)``. A point whose doubled gains
    limit-cycle costs ``1 + peak-to-peak [deg]`` (a wall: the limit cycle sets in abruptly),
    so the search stays on the side with a gain margin of 2.

    Args:
        max_evaluations: Budget of stage 2 (two simulations per evaluation).
        log: Called with every evaluation.

    Returns:
        The best point found.
    """
    from scipy.optimize import minimize

    best: list[TuningPoint] = []

    def evaluate(gains: PidGains) -> float:
        point = evaluate_gains(gains)
        if log is not None:
            log(point)
        if not best or _cost(point) < _cost(best[0]):
            best[:] = [point]
        return _cost(point)

    kps, ratios, kds = TUNING_GRID
    for kp in kps:
        for ratio in ratios:
            for kd in kds:
                evaluate(PidGains(kp, kp * ratio, kd))
    first = best[0].gains
    x0 = np.log([first.kp_a_per_rad, first.ki_a_per_rad_s, first.kd_a_s_per_rad])

    def objective(x: Any) -> float:
        kp, ki, kd = (float(v) for v in np.exp(x))
        return evaluate(PidGains(kp, ki, kd))

    minimize(objective, x0, method='Nelder-Mead',
             options={'maxfev': max_evaluations, 'xatol': 0.01, 'fatol': 1e-5,
                      'initial_simplex': x0 + np.vstack((np.zeros(3), 0.15 * np.eye(3)))})
    return best[0]


def _cost(point: TuningPoint) -> float:
    return point.itae_deg_s2 if point.margin_ok else 1.0 + point.doubled_pp_deg


def main() -> None:
    """``python -m dlr_hand_control.sweep.pid``: re-run the tuning and print the gains."""
    def show(point: TuningPoint) -> None:
        g = point.gains
        print(f'K_p={g.kp_a_per_rad:9.3f} K_i={g.ki_a_per_rad_s:10.3f} '
              f'K_d={g.kd_a_s_per_rad:7.4f}  ITAE={point.itae_deg_s2:.5f} deg·s²  '
              f'2x p-p={point.doubled_pp_deg:.4f}°  targets {"met" if point.passed else "MISSED"}',
              flush=True)

    best = tune_pid(log=show)
    print('best:')
    show(best)


if __name__ == '__main__':
    main()
