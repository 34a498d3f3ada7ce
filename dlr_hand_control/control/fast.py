"""A compiled (numba) mirror of one healthy :meth:`ParallelController.step`.

:class:`~dlr_hand_control.control.controller.ParallelController` is the reference
implementation (vectorised numpy, what the nodes run; about 300 µs per cycle on 12 joints,
nearly all numpy call overhead). For offline loops this module packs the
:class:`~dlr_hand_control.control.settings.VectorisedConfig` into one ``(CTRL_FIELDS, n)``
float64 array and runs a cycle per joint in scalar compiled code
(:mod:`dlr_hand_control.experiments.fast_loop` calls it inside its loop).

Every expression repeats the numpy one in the same operation order, so the results are the
same bits (``test/test_fast_loop.py`` checks it on the Fig. 7 experiments and random cases).
The filter weights ``1 - exp(-dt/T)`` are computed by the reference code's own function and
passed in, so no transcendental function is evaluated twice by different libraries; the only
one left in the cycle is the friction feed-forward's ``tanh`` (off by default).

Scope: the healthy cycle. Fault handling (non-finite inputs, overflow, restart) stays in the
reference controller: :func:`step_joints` returns False when a measurement, reference or
result is not finite, and the caller then hands the run to the reference path.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np

from dlr_hand_control.control.arrays import FloatArray, low_pass_coefficient
from dlr_hand_sim.plant.fast import compiled

if TYPE_CHECKING:
    from dlr_hand_control.control.controller import ControllerState
    from dlr_hand_control.control.settings import VectorisedConfig

# Rows of the packed configuration (one column per joint).
C_LIMIT = 0
C_GEAR = 1
C_C1 = 2
C_C2 = 3
C_ALPHA1 = 4
C_BETA1 = 5
C_ALPHA2 = 6
C_BETA2 = 7
C_D_CONSTANT = 8
C_D_VELOCITY = 9
C_D_ACCELERATION = 10
C_D_JERK = 11
C_SCHEDULED = 12
C_UEQ_VELOCITY = 13
C_UEQ_ACCELERATION = 14
C_UEQ_JERK = 15
C_UEQ_DISTURBANCE = 16
C_BOUNDARY_LAYER = 17
C_DR_ENABLED = 18
C_DR_GAIN = 19
C_DR_MAX_RATE = 20
C_DR_MAX_CORRECTION = 21
C_K_D = 22
C_B_D = 23
C_J_D = 24
C_VELOCITY_WEIGHT = 25
C_KP = 26
C_KI = 27
C_INTEGRATOR_LIMIT = 28
C_ANTIWINDUP = 29
C_REFLECTED_INERTIA = 30
C_REFLECTED_DAMPING = 31
C_REFLECTED_FRICTION = 32
C_FRICTION_VELOCITY = 33
C_TORQUE_PER_AMP = 34
C_OBS_ENABLED = 35
C_OBS_THRESHOLD = 36
C_OBS_RELEASE = 37
C_OBS_DWELL = 38
C_OBS_RELEASE_MARGIN = 39
C_OBS_LOST_MARGIN = 40
C_OBS_LINK_INERTIA = 41
C_BLEND_WINDOW = 42
C_W_MOTOR_ACCELERATION = 43   # filter weights 1 - exp(-dt/T) for the packed dt
C_W_JOINT_VELOCITY = 44
C_W_JOINT_ACCELERATION = 45
C_W_OBSERVER_ACCELERATION = 46
C_W_BLEND = 47
CTRL_FIELDS = 48

# Rows of the controller state (CS_FIELDS, n); booleans and the mode as 0.0/1.0.
X_MODE = 0
X_TIME_IN_MODE = 1
X_CONTACT_ANGLE = 2
X_CONTACT_SIGN = 3
X_CORRECTION = 4
X_INTEGRATOR = 5
X_MOTOR_VELOCITY = 6
X_MOTOR_ACCELERATION = 7
X_JOINT_VELOCITY = 8
X_FILTERED_JOINT_VELOCITY = 9
X_JOINT_ACCELERATION = 10
X_OBSERVER_ACCELERATION = 11
X_COMMAND = 12
X_BLEND_REMAINING = 13
X_SATURATED = 14
CS_FIELDS = 15

# Rows of the per-cycle status (ST_FIELDS, n), as runner.STATUS without 'fault' (always 0).
T_MODE = 0
T_TARGET = 1
T_TARGET_VELOCITY = 2
T_DESIRED_TORQUE = 3
T_SURFACE = 4
T_COMMAND = 5
T_LAW = 6
T_CORRECTION = 7
T_CONTACT_TORQUE = 8
T_SATURATED = 9
T_SWITCHED = 10
ST_FIELDS = 11

# Rows of a reference sample (REF_FIELDS, n), as JointReference.
R_POSITION = 0
R_VELOCITY = 1
R_ACCELERATION = 2
R_JERK = 3
R_EFFORT = 4
REF_FIELDS = 5


def pack_config(arrays: VectorisedConfig, dt_s: float) -> FloatArray:
    """The controller's settings and its filter weights for period ``dt_s`` as one array."""
    smc, dyn, imp, obs = arrays.smc, arrays.dynamic_reference, arrays.impedance, arrays.observer
    rows: dict[int, Any] = {
        C_LIMIT: arrays.current_limit_a, C_GEAR: smc.gear_ratio, C_C1: smc.c1, C_C2: smc.c2,
        C_ALPHA1: smc.alpha1, C_BETA1: smc.beta1, C_ALPHA2: smc.alpha2, C_BETA2: smc.beta2,
        C_D_CONSTANT: smc.d_constant, C_D_VELOCITY: smc.d_velocity,
        C_D_ACCELERATION: smc.d_acceleration, C_D_JERK: smc.d_jerk, C_SCHEDULED: smc.scheduled,
        C_UEQ_VELOCITY: smc.ueq_velocity, C_UEQ_ACCELERATION: smc.ueq_acceleration,
        C_UEQ_JERK: smc.ueq_jerk, C_UEQ_DISTURBANCE: smc.ueq_disturbance,
        C_BOUNDARY_LAYER: smc.boundary_layer,
        C_DR_ENABLED: dyn.enabled, C_DR_GAIN: dyn.gain_per_s, C_DR_MAX_RATE: dyn.max_rate_rad_s,
        C_DR_MAX_CORRECTION: dyn.max_correction_rad,
        C_K_D: imp.stiffness_nm_per_rad, C_B_D: imp.damping_nm_s_per_rad,
        C_J_D: imp.inertia_kg_m2, C_VELOCITY_WEIGHT: imp.desired_velocity_weight,
        C_KP: imp.kp_a_per_nm, C_KI: imp.ki_a_per_nm_s,
        C_INTEGRATOR_LIMIT: imp.integrator_limit_a, C_ANTIWINDUP: imp.antiwindup_gain_per_s,
        C_REFLECTED_INERTIA: imp.reflected_inertia_kg_m2,
        C_REFLECTED_DAMPING: imp.reflected_damping_nm_s_per_rad,
        C_REFLECTED_FRICTION: imp.reflected_friction_nm,
        C_FRICTION_VELOCITY: imp.friction_velocity_rad_s,
        C_TORQUE_PER_AMP: imp.torque_per_amp_nm_per_a,
        C_OBS_ENABLED: obs.enabled, C_OBS_THRESHOLD: obs.threshold_nm,
        C_OBS_RELEASE: obs.release_nm, C_OBS_DWELL: obs.min_dwell_s,
        C_OBS_RELEASE_MARGIN: obs.release_margin_rad,
        C_OBS_LOST_MARGIN: obs.lost_contact_margin_rad,
        C_OBS_LINK_INERTIA: arrays.observer_link_inertia_kg_m2,
        C_BLEND_WINDOW: arrays.blend_window_s,
        # The reference controller's own weights (ParallelController._filter_weights).
        C_W_MOTOR_ACCELERATION: low_pass_coefficient(
            dt_s, arrays.smc_acceleration_time_constant_s),
        C_W_JOINT_VELOCITY: low_pass_coefficient(dt_s, arrays.joint_velocity_time_constant_s),
        C_W_JOINT_ACCELERATION: low_pass_coefficient(
            dt_s, arrays.joint_acceleration_time_constant_s),
        C_W_OBSERVER_ACCELERATION: low_pass_coefficient(
            dt_s, arrays.observer_acceleration_time_constant_s),
        C_W_BLEND: low_pass_coefficient(dt_s, arrays.blend_time_constant_s),
    }
    packed = np.zeros((CTRL_FIELDS, arrays.current_limit_a.size))
    for row, values in rows.items():
        packed[row] = np.asarray(values, dtype=np.float64)
    return packed


def pack_state(state: ControllerState) -> FloatArray:
    """A reference :class:`ControllerState` as the kernel's (CS_FIELDS, n) array.

    Raises:
        ValueError: if a joint still needs its (fault) re-initialisation, which only the
            reference controller does.
    """
    if np.any(state.needs_init):
        msg = 'joints needing re-initialisation are for the reference controller'
        raise ValueError(msg)
    obs = state.observer
    rows = (obs.mode, obs.time_in_mode_s, obs.contact_angle_rad, obs.contact_sign,
            state.correction_rad, state.integrator_a, state.motor_velocity_rad_s,
            state.motor_acceleration_rad_s2, state.joint_velocity_rad_s,
            state.filtered_joint_velocity_rad_s, state.joint_acceleration_rad_s2,
            state.observer_acceleration_rad_s2, state.command_a, state.blend_remaining_s,
            state.saturated)
    return np.array([np.asarray(row, dtype=np.float64) for row in rows])


@compiled
def _clip(value: float, lower: float, upper: float) -> float:
    """``arrays.clip`` for one number: ``min(max(value, lower), upper)``."""
    return min(max(value, lower), upper)


@compiled
def step_joints(c: FloatArray, x: FloatArray, meas: FloatArray, ref: FloatArray,
                dt_s: float, status: FloatArray) -> bool:
    """One healthy ``ParallelController.step`` of every joint, in place on ``x``.

    Args:
        c: Packed configuration (:func:`pack_config`, for this ``dt_s``).
        x: Controller state (CS_FIELDS, n), updated in place.
        meas: Measurement (7, n) in the plant kernel's row order (motor angle, motor speed,
            joint angle, joint speed, joint torque, ...).
        ref: Reference (REF_FIELDS, n).
        dt_s: Period [s].
        status: Receives the cycle's status (ST_FIELDS, n); its T_COMMAND row is the command.

    Returns:
        False when an input or a result was not finite; ``x`` is then partly updated and
        must be discarded: the reference controller takes the run over.
    """
    count = x.shape[1]
    for j in range(count):
        for row in range(5):
            if not (math.isfinite(meas[row, j]) and math.isfinite(ref[row, j])):
                return False
    for j in range(count):
        ma = meas[0, j]
        mv = meas[1, j]
        ja = meas[2, j]
        jv = meas[3, j]
        torque = meas[4, j]
        pos = ref[R_POSITION, j]
        vel = ref[R_VELOCITY, j]
        acc = ref[R_ACCELERATION, j]
        jerk = ref[R_JERK, j]
        effort = ref[R_EFFORT, j]
        # Filters and estimates (ParallelController._cycle).
        prev_ma = x[X_MOTOR_ACCELERATION, j]
        motor_acc = prev_ma + c[C_W_MOTOR_ACCELERATION, j] * (
            (mv - x[X_MOTOR_VELOCITY, j]) / dt_s - prev_ma)
        fjv = x[X_FILTERED_JOINT_VELOCITY, j]
        joint_speed = fjv + c[C_W_JOINT_VELOCITY, j] * (jv - fjv)
        prev_ja = x[X_JOINT_ACCELERATION, j]
        joint_acc = prev_ja + c[C_W_JOINT_ACCELERATION, j] * ((joint_speed - fjv) / dt_s - prev_ja)
        prev_oa = x[X_OBSERVER_ACCELERATION, j]
        observer_acc = prev_oa + c[C_W_OBSERVER_ACCELERATION, j] * (
            (jv - x[X_JOINT_VELOCITY, j]) / dt_s - prev_oa)
        contact_torque = torque - c[C_OBS_LINK_INERTIA, j] * observer_acc
        # Observer (observer.observe).
        magnitude = abs(contact_torque)
        time_in_mode = x[X_TIME_IN_MODE, j]
        dwelt = time_in_mode + dt_s >= c[C_OBS_DWELL, j]
        mode = x[X_MODE, j]
        free = mode == 0.0
        enabled = c[C_OBS_ENABLED, j] != 0.0
        to_contact = enabled and free and dwelt and magnitude > c[C_OBS_THRESHOLD, j]
        sigma = x[X_CONTACT_SIGN, j]
        contact_angle = x[X_CONTACT_ANGLE, j]
        reference_left = sigma * (pos - contact_angle) < -c[C_OBS_RELEASE_MARGIN, j]
        obstacle_gone = sigma * (ja - contact_angle) > c[C_OBS_LOST_MARGIN, j]
        to_free = ((not free) and dwelt and magnitude < c[C_OBS_RELEASE, j]
                   and (reference_left or obstacle_gone))
        to_free = to_free or ((not enabled) and (not free))
        switched = to_contact or to_free
        if switched:
            mode = 1.0 - mode
            time_in_mode = 0.0
        else:
            time_in_mode = time_in_mode + dt_s
        if to_contact:
            contact_angle = ja
            sigma = -1.0 if contact_torque < 0.0 else 1.0
        contact = mode == 1.0
        # Bumpless hand-over and the dynamic reference (dynref).
        bound = c[C_DR_MAX_CORRECTION, j]
        correction = x[X_CORRECTION, j]
        if to_free:
            correction = _clip(ma - pos, -bound, bound)
        integrator = x[X_INTEGRATOR, j] if (contact and not to_contact) else 0.0
        active = (not contact) and x[X_SATURATED, j] == 0.0
        rate_limit = c[C_DR_MAX_RATE, j]
        if c[C_DR_ENABLED, j] != 0.0:
            rate = (_clip(c[C_DR_GAIN, j] * ((ma - ja) - correction), -rate_limit, rate_limit)
                    if active else 0.0)
        else:
            rate = _clip(-correction / dt_s, -rate_limit, rate_limit)
        new_correction = _clip(correction + dt_s * rate, -bound, bound)
        # Sliding mode law (smc.smc_current) on the motor reference θ_d + c (c's rate is not
        # fed forward, see dynref).
        g = c[C_GEAR, j]
        r2 = g * vel
        r3 = g * acc
        jerk_m = g * jerk
        e1 = g * ((pos + new_correction) - ma)
        e2 = r2 - g * mv
        e3 = r3 - g * motor_acc
        surface = c[C_C1, j] * e1 + c[C_C2, j] * e2 + e3
        psi1 = c[C_ALPHA1, j] if e1 * surface > 0.0 else c[C_BETA1, j]
        psi2 = c[C_ALPHA2, j] if e2 * surface > 0.0 else c[C_BETA2, j]
        dither = c[C_D_CONSTANT, j] + c[C_SCHEDULED, j] * (
            c[C_D_VELOCITY, j] * abs(r2) + c[C_D_ACCELERATION, j] * abs(r3)
            + c[C_D_JERK, j] * abs(jerk_m))
        equivalent = (c[C_UEQ_VELOCITY, j] * r2 + c[C_UEQ_ACCELERATION, j] * r3
                      + c[C_UEQ_JERK, j] * jerk_m + c[C_UEQ_DISTURBANCE, j])
        width = c[C_BOUNDARY_LAYER, j]
        if width > 0.0:
            switching = _clip(surface / width, -1.0, 1.0)
        else:
            switching = 1.0 if surface > 0.0 else (-1.0 if surface < 0.0 else 0.0)
        smc = psi1 * e1 + psi2 * e2 + dither * switching + equivalent
        # Impedance law (impedance.impedance_current) on the filtered joint speed.
        tau_d = (c[C_J_D, j] * (acc - joint_acc)
                 + c[C_B_D, j] * (c[C_VELOCITY_WEIGHT, j] * vel - joint_speed)
                 + c[C_K_D, j] * (pos - ja) + effort)
        tau_e = tau_d - torque
        dynamics_nm = c[C_REFLECTED_INERTIA, j] * acc + c[C_REFLECTED_DAMPING, j] * mv
        friction_nm = c[C_REFLECTED_FRICTION, j]
        if friction_nm != 0.0:  # off by default; 0·tanh(...) adds an exact 0, tanh is slow
            dynamics_nm = dynamics_nm + friction_nm * math.tanh(mv / c[C_FRICTION_VELOCITY, j])
        imp = ((dynamics_nm + tau_d) / c[C_TORQUE_PER_AMP, j] + c[C_KP, j] * tau_e
               + integrator)
        law = imp if contact else smc
        # Post-switch low pass, saturation, integrator.
        blend = (c[C_BLEND_WINDOW, j] if switched
                 else max(x[X_BLEND_REMAINING, j] - dt_s, 0.0))
        limit = c[C_LIMIT, j]
        previous = x[X_COMMAND, j]
        bounded = _clip(law, -limit, limit)
        smoothed = previous + c[C_W_BLEND, j] * (bounded - previous)
        unsaturated = smoothed if blend > 0.0 else law
        command = _clip(unsaturated, -limit, limit)
        saturated = abs(unsaturated) > limit
        if contact:
            rate_i = (c[C_KI, j] * tau_e
                      + c[C_ANTIWINDUP, j] * (_clip(imp, -limit, limit) - imp))
            integrator_limit = c[C_INTEGRATOR_LIMIT, j]
            integrator = _clip(integrator + dt_s * rate_i, -integrator_limit, integrator_limit)
        else:
            integrator = 0.0
        # One sum, as the reference's overflow check.
        if not math.isfinite(law + surface + tau_d + integrator + new_correction + motor_acc
                             + joint_acc + observer_acc + joint_speed):
            return False
        x[X_MODE, j] = mode
        x[X_TIME_IN_MODE, j] = time_in_mode
        x[X_CONTACT_ANGLE, j] = contact_angle
        x[X_CONTACT_SIGN, j] = sigma
        x[X_CORRECTION, j] = new_correction
        x[X_INTEGRATOR, j] = integrator
        x[X_MOTOR_VELOCITY, j] = mv
        x[X_MOTOR_ACCELERATION, j] = motor_acc
        x[X_JOINT_VELOCITY, j] = jv
        x[X_FILTERED_JOINT_VELOCITY, j] = joint_speed
        x[X_JOINT_ACCELERATION, j] = joint_acc
        x[X_OBSERVER_ACCELERATION, j] = observer_acc
        x[X_COMMAND, j] = command
        x[X_BLEND_REMAINING, j] = blend
        x[X_SATURATED, j] = 1.0 if saturated else 0.0
        status[T_MODE, j] = mode
        status[T_TARGET, j] = pos
        status[T_TARGET_VELOCITY, j] = vel
        status[T_DESIRED_TORQUE, j] = tau_d
        status[T_SURFACE, j] = surface
        status[T_COMMAND, j] = command
        status[T_LAW, j] = law
        status[T_CORRECTION, j] = new_correction
        status[T_CONTACT_TORQUE, j] = contact_torque
        status[T_SATURATED, j] = 1.0 if saturated else 0.0
        status[T_SWITCHED, j] = 1.0 if switched else 0.0
    return True


@compiled
def evaluate_quintic(coefficients: FloatArray, start_s: FloatArray, duration_s: FloatArray,
                     effort_nm: FloatArray, now_s: float, out: FloatArray) -> bool:
    """``reference.evaluate`` at ``now_s`` into ``out`` (REF_FIELDS, n); True if any joint is
    still inside its segment (the node's resting test, ``any(now - start < duration)``).

    ``coefficients`` (6, n), lowest order first; the rest (n,). Same operation order as the
    numpy code, hence the same bits.
    """
    inside_any = False
    for j in range(out.shape[1]):
        c0 = coefficients[0, j]
        c1 = coefficients[1, j]
        c2 = coefficients[2, j]
        c3 = coefficients[3, j]
        c4 = coefficients[4, j]
        c5 = coefficients[5, j]
        duration = duration_s[j]
        elapsed = now_s - start_s[j]
        tau = min(max(elapsed, 0.0), duration)
        out[R_POSITION, j] = c0 + tau * (c1 + tau * (c2 + tau * (c3 + tau * (c4 + tau * c5))))
        if elapsed < duration:
            inside_any = True
            out[R_VELOCITY, j] = c1 + tau * (2.0 * c2 + tau * (3.0 * c3 + tau * (
                4.0 * c4 + tau * 5.0 * c5)))
            out[R_ACCELERATION, j] = 2.0 * c2 + tau * (6.0 * c3 + tau * (
                12.0 * c4 + tau * 20.0 * c5))
            out[R_JERK, j] = 6.0 * c3 + tau * (24.0 * c4 + tau * 60.0 * c5)
        else:
            out[R_VELOCITY, j] = 0.0
            out[R_ACCELERATION, j] = 0.0
            out[R_JERK, j] = 0.0
        out[R_EFFORT, j] = effort_nm[j]
    return inside_any
