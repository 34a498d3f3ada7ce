"""Sliding mode position control of the motor, eqs (8)-(15), vectorised over joints.

The sensors give the motor angle as a *joint-equivalent* angle ``q_m = θ_m / g`` (Hall angle
divided by the gear ratio ``g = K_r/n``). The paper's state is the motor shaft angle, so the
errors are formed on the joint side and multiplied by ``g``::

    e1 = g·(r_q - q_m),  e2 = g·(dr_q/dt - dq_m/dt),  e3 = g·(d²r_q/dt² - q̈_m)

and the gains of :mod:`dlr_hand_control.control.design` (per motor rad) apply unchanged. The
acceleration ``q̈_m`` is not measured: :func:`estimate_acceleration` differences the
tracking-converter speed and low-passes the result.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from dlr_hand_control.control.arrays import FloatArray, frozen, sign_or_saturation

if TYPE_CHECKING:
    from collections.abc import Sequence

    from dlr_hand_control.control.design import SmcDesign


@dataclass(frozen=True)
class SmcGains:
    """Designed sliding mode gains of every joint (arrays of shape (n,), motor-shaft units).

    Build with :meth:`from_designs`; see :class:`~dlr_hand_control.control.design.SmcDesign`
    for the meaning and unit of each field.
    """

    gear_ratio: FloatArray
    c1: FloatArray
    c2: FloatArray
    alpha1: FloatArray
    beta1: FloatArray
    alpha2: FloatArray
    beta2: FloatArray
    d_constant: FloatArray
    d_velocity: FloatArray
    d_acceleration: FloatArray
    d_jerk: FloatArray
    scheduled: FloatArray     # 1.0 where d follows the present reference, 0.0: worst case
    ueq_velocity: FloatArray
    ueq_acceleration: FloatArray
    ueq_jerk: FloatArray
    ueq_disturbance: FloatArray
    boundary_layer: FloatArray  # φ [motor rad/s²]; 0 = sgn(s)

    @staticmethod
    def from_designs(
        designs: Sequence[SmcDesign],
        *,
        boundary_layer_rad_s2: Sequence[float],
        scheduled: Sequence[bool],
    ) -> SmcGains:
        """Stack per-joint designs into arrays."""
        count = len(designs)

        def column(name: str) -> FloatArray:
            return frozen([getattr(design, name) for design in designs])

        return SmcGains(
            gear_ratio=column('gear_ratio'),
            c1=column('c1'),
            c2=column('c2'),
            alpha1=column('alpha1_a_per_rad'),
            beta1=column('beta1_a_per_rad'),
            alpha2=column('alpha2_a_s_per_rad'),
            beta2=column('beta2_a_s_per_rad'),
            # Worst case: d of (13) at the reference bounds, the reference terms dropped.
            d_constant=np.where(frozen(scheduled, count) > 0.5, column('d0_a'), column('d_a')),
            d_velocity=column('d_velocity_a_s_per_rad'),
            d_acceleration=column('d_acceleration_a_s2_per_rad'),
            d_jerk=column('d_jerk_a_s3_per_rad'),
            scheduled=frozen([1.0 if flag else 0.0 for flag in scheduled]),
            ueq_velocity=column('ueq_velocity_a_s_per_rad'),
            ueq_acceleration=column('ueq_acceleration_a_s2_per_rad'),
            ueq_jerk=column('ueq_jerk_a_s3_per_rad'),
            ueq_disturbance=column('ueq_disturbance_a'),
            boundary_layer=frozen(boundary_layer_rad_s2),
        )


class MotorReference(NamedTuple):
    """Motor reference on the joint side (joint-equivalent motor angle and derivatives)."""

    position_rad: FloatArray
    velocity_rad_s: FloatArray
    acceleration_rad_s2: FloatArray
    jerk_rad_s3: FloatArray


class SmcOutput(NamedTuple):
    """What the sliding mode law computed for every joint."""

    current_a: FloatArray   # u of (11) plus u_eq, before saturation [A]
    surface: FloatArray     # s = c1·e1 + c2·e2 + e3 [motor rad/s²]
    e1_rad: FloatArray      # position error at the motor shaft [motor rad]


def estimate_acceleration(
    velocity_rad_s: FloatArray,
    previous_velocity_rad_s: FloatArray,
    previous_estimate_rad_s2: FloatArray,
    dt_s: float,
    coefficient: FloatArray,
) -> FloatArray:
    """Filtered difference of a speed signal: ``a += k·((v - v_prev)/dt - a)``.

    Args:
        velocity_rad_s: Speed now [rad/s].
        previous_velocity_rad_s: Speed one period earlier [rad/s].
        previous_estimate_rad_s2: Last acceleration estimate [rad/s²].
        dt_s: Period [s].
        coefficient: Low-pass weight ``1 - exp(-dt/T)`` (1 = the raw difference).

    Returns:
        The new estimate [rad/s²]; it lags the true acceleration by about ``T + dt/2``.
    """
    raw = (velocity_rad_s - previous_velocity_rad_s) / dt_s
    result: FloatArray = previous_estimate_rad_s2 + coefficient * (raw - previous_estimate_rad_s2)
    return result


def smc_current(
    gains: SmcGains,
    reference: MotorReference,
    motor_angle_rad: FloatArray,
    motor_velocity_rad_s: FloatArray,
    motor_acceleration_rad_s2: FloatArray,
) -> SmcOutput:
    """The sliding mode law ``u = ψ1·e1 + ψ2·e2 + d·sgn(s) + u_eq`` for every joint.

    ``ψ_i`` is α_i where ``e_i·s > 0`` and β_i where ``e_i·s < 0`` (the paper prints ``> 0`` in
    both cases of (14)/(15)). ``d`` is (13) evaluated at the present reference (scheduled) or
    at the reference bounds (worst case). With a boundary layer φ > 0, ``sgn(s)`` becomes
    ``sat(s/φ)``.

    Args:
        gains: Designed gains.
        reference: Motor reference on the joint side [rad, rad/s, rad/s², rad/s³].
        motor_angle_rad: Measured joint-equivalent motor angle q_m [rad].
        motor_velocity_rad_s: Measured joint-equivalent motor speed [rad/s].
        motor_acceleration_rad_s2: Estimated joint-equivalent motor acceleration [rad/s²].

    Returns:
        The unsaturated current [A], the surface s and e1 (motor-shaft units).
    """
    g = gains.gear_ratio
    r2 = g * reference.velocity_rad_s
    r3 = g * reference.acceleration_rad_s2
    jerk = g * reference.jerk_rad_s3
    e1 = g * (reference.position_rad - motor_angle_rad)
    e2 = r2 - g * motor_velocity_rad_s
    e3 = r3 - g * motor_acceleration_rad_s2
    surface = gains.c1 * e1 + gains.c2 * e2 + e3
    psi1 = np.where(e1 * surface > 0.0, gains.alpha1, gains.beta1)
    psi2 = np.where(e2 * surface > 0.0, gains.alpha2, gains.beta2)
    dither = gains.d_constant + gains.scheduled * (
        gains.d_velocity * np.abs(r2) + gains.d_acceleration * np.abs(r3)
        + gains.d_jerk * np.abs(jerk))
    equivalent = (gains.ueq_velocity * r2 + gains.ueq_acceleration * r3 + gains.ueq_jerk * jerk
                  + gains.ueq_disturbance)
    current = (psi1 * e1 + psi2 * e2 + dither * sign_or_saturation(surface, gains.boundary_layer)
               + equivalent)
    return SmcOutput(current, surface, e1)
