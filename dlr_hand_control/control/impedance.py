"""Impedance torque control, section 4 and Fig. 4 of the paper, vectorised over joints.

Desired torque (21), with the reference's effort as a feed-forward (gap fill)::

    τ_d = J_d·(θ̈_d - θ̈) + B_d·(w·dθ_d/dt - dθ/dt) + K_d·(θ_d - θ) + τ_ff

``w`` is :attr:`ImpedanceGains.desired_velocity_weight` (1 = (21) literally, see
docs/control.md for why the default is 0). The torque error (22) ``τ_e = τ_d - τ_ext`` uses the
joint torque sensor, which reads the torque the finger exerts on the environment (+ when
pressing towards +θ), the τ_ext of (19). A PI acts on τ_e; the estimated finger dynamics of
Fig. 4 (motor side reflected through ``g``) and τ_d itself are fed forward::

    i = [f_J·g²J_m·θ̈_d + f_B·g²B_m·dq_m/dt + f_F·g·T_f·tanh(dq_m/dt / v) + τ_d] / (g·K_I)
        + k_p·τ_e + ∫(k_i·τ_e + k_aw·(i_sat - i)) dt

As in (20), the inertia term uses the *desired* acceleration and the damping term the measured
motor speed: feeding the measured acceleration back through the reflected inertia would cancel
the inertia with a one-cycle delay and make the torque loop ring.

The integrator is held in amperes (so a change of k_i is bumpless), clamped to
``±integrator_limit_a``, and fed back the saturation excess (back-calculation anti-windup).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from dlr_hand_control.control.arrays import FloatArray, clip


@dataclass(frozen=True)
class ImpedanceGains:
    """Impedance and torque-loop gains of every joint (arrays of shape (n,), SI)."""

    stiffness_nm_per_rad: FloatArray        # K_d
    damping_nm_s_per_rad: FloatArray        # B_d
    inertia_kg_m2: FloatArray               # J_d
    desired_velocity_weight: FloatArray     # w
    kp_a_per_nm: FloatArray
    ki_a_per_nm_s: FloatArray
    integrator_limit_a: FloatArray
    antiwindup_gain_per_s: FloatArray
    reflected_inertia_kg_m2: FloatArray     # f_J·g²·J_m
    reflected_damping_nm_s_per_rad: FloatArray  # f_B·g²·B_m
    reflected_friction_nm: FloatArray       # f_F·g·T_f
    friction_velocity_rad_s: FloatArray     # v
    torque_per_amp_nm_per_a: FloatArray     # g·K_I


class ImpedanceInput(NamedTuple):
    """Joint-side signals the impedance law needs (arrays of shape (n,))."""

    target_rad: FloatArray             # θ_d
    target_velocity_rad_s: FloatArray  # dθ_d/dt
    target_acceleration_rad_s2: FloatArray
    effort_nm: FloatArray              # τ_ff
    joint_angle_rad: FloatArray        # θ (PSD)
    joint_velocity_rad_s: FloatArray
    joint_acceleration_rad_s2: FloatArray  # estimated
    joint_torque_nm: FloatArray        # τ_ext (torque sensor)
    motor_velocity_rad_s: FloatArray   # joint-equivalent dq_m/dt


class ImpedanceOutput(NamedTuple):
    """What the impedance law computed (before saturation)."""

    current_a: FloatArray
    desired_torque_nm: FloatArray   # τ_d of (21)
    torque_error_nm: FloatArray     # τ_e of (22)


def desired_torque(gains: ImpedanceGains, signals: ImpedanceInput) -> FloatArray:
    """τ_d of (21) plus the effort feed-forward [N·m]."""
    result: FloatArray = (
        gains.inertia_kg_m2 * (signals.target_acceleration_rad_s2
                               - signals.joint_acceleration_rad_s2)
        + gains.damping_nm_s_per_rad * (gains.desired_velocity_weight
                                        * signals.target_velocity_rad_s
                                        - signals.joint_velocity_rad_s)
        + gains.stiffness_nm_per_rad * (signals.target_rad - signals.joint_angle_rad)
        + signals.effort_nm)
    return result


def impedance_current(
    gains: ImpedanceGains, signals: ImpedanceInput, integrator_a: FloatArray
) -> ImpedanceOutput:
    """The impedance controller's current command before saturation [A].

    Args:
        gains: Impedance and torque-loop gains.
        signals: Reference and measured joint/motor signals.
        integrator_a: Present state of the PI integrator [A].
    """
    tau_d = desired_torque(gains, signals)
    tau_e = tau_d - signals.joint_torque_nm
    speed = signals.motor_velocity_rad_s
    dynamics_nm = (gains.reflected_inertia_kg_m2 * signals.target_acceleration_rad_s2
                   + gains.reflected_damping_nm_s_per_rad * speed
                   + gains.reflected_friction_nm * np.tanh(speed / gains.friction_velocity_rad_s))
    current = ((dynamics_nm + tau_d) / gains.torque_per_amp_nm_per_a
               + gains.kp_a_per_nm * tau_e + integrator_a)
    return ImpedanceOutput(current, tau_d, tau_e)


def update_integrator(
    gains: ImpedanceGains,
    integrator_a: FloatArray,
    torque_error_nm: FloatArray,
    unsaturated_a: FloatArray,
    saturated_a: FloatArray,
    dt_s: float,
) -> FloatArray:
    """One step of the PI integrator with back-calculation and a clamp [A]."""
    rate = (gains.ki_a_per_nm_s * torque_error_nm
            + gains.antiwindup_gain_per_s * (saturated_a - unsaturated_a))
    limit = gains.integrator_limit_a
    result: FloatArray = clip(integrator_a + dt_s * rate, -limit, limit)
    return result
