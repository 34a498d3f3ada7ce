"""The dynamic variable reference of section 6 / Fig. 7(b), vectorised over joints.

The sliding mode law makes the *motor* follow its reference; between motor and joint lie about
2° of backlash and the tendon's stretch, so the joint would stop short by that much. The motor
reference is therefore the joint reference plus a correction ``c`` that, as the paper puts it,
"changes according to the error between the motor position and the real joint angle"::

    dc/dt = clip(k·((q_m - θ) - c), -rate_max, rate_max),   |c| <= c_max

c is a first-order estimate (time constant 1/k) of the transmission offset q_m - θ: the
backlash taken up and the tendon's stretch. At rest, with the motor on its reference
(q_m = θ_d + c), this is ``dc/dt = k·(θ_d - θ)``: an integral of the joint error, so the joint
reaches θ_d exactly and the motor ends beyond it (above it after a move up), as the paper's
Fig. 7(b) shows. While the motor lags or leads its reference (a plant whose B_m/K_I differs
from the nominal feed-forward), that tracking error ``e_m = θ_d + c - q_m`` is the sliding
mode law's to reject and does *not* enter c: integrating θ_d - θ instead (the law before
issue 10) is this law plus ``k·e_m``, and stored the motor's lag as a correction that pushed the
joint past θ_d when the reference stopped (docs/control.md, docs/robustness.md).

The correction's rate is *not* fed forward into the motor reference speed (the controller
uses θ̇_d): dc/dt is k times the raw measured offset, which carries every impact of the joint
in the backlash, and as speed reference (through e2 and the u_eq term B_m/K_I·ṙ) it turned
those impacts into current pulses of up to 1.5 A that kept the joint bouncing.

The rate limit keeps the correction from driving the motor across the backlash violently; the
bound (backlash + expected compliance) keeps it from running away when the joint cannot move
(blocked, saturated). The integration is frozen while the current saturates (anti-windup) and
outside free motion.

Disabled (``--no-backlash-compensation``), the correction only carries the offset that makes a
start or a return to free motion bumpless, and that offset returns to zero at the rate limit:
the motor then simply follows θ_d.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from dlr_hand_control.control.arrays import BoolArray, FloatArray, clip


@dataclass(frozen=True)
class DynamicReferenceArrays:
    """Settings of every joint (arrays of shape (n,)); ``enabled`` False = no correction."""

    enabled: BoolArray
    gain_per_s: FloatArray
    max_rate_rad_s: FloatArray
    max_correction_rad: FloatArray


class CorrectionStep(NamedTuple):
    """New correction [rad] and its rate this cycle [rad/s] (for analysis; not fed forward)."""

    correction_rad: FloatArray
    rate_rad_s: FloatArray


def update_correction(
    settings: DynamicReferenceArrays,
    correction_rad: FloatArray,
    motor_angle_rad: FloatArray,
    joint_angle_rad: FloatArray,
    active: BoolArray,
    dt_s: float,
) -> CorrectionStep:
    """Move the motor-reference correction towards the measured transmission offset.

    Args:
        settings: Gain, rate limit and bound.
        correction_rad: Present correction c [rad].
        motor_angle_rad: q_m, the Hall motor angle as joint angle [rad].
        joint_angle_rad: θ, the PSD joint angle [rad].
        active: Joints whose correction may integrate this cycle (free motion, not saturated).
        dt_s: Period [s].
    """
    limit = settings.max_rate_rad_s
    offset = motor_angle_rad - joint_angle_rad
    integrate = clip(settings.gain_per_s * (offset - correction_rad), -limit, limit)
    # Disabled: only the bumpless alignment is carried, and it returns to 0 at the rate limit.
    to_zero = clip(-correction_rad / dt_s, -limit, limit)
    rate = np.where(settings.enabled, np.where(active, integrate, 0.0), to_zero)
    bound = settings.max_correction_rad
    new = clip(correction_rad + dt_s * rate, -bound, bound)
    return CorrectionStep(new, (new - correction_rad) / dt_s)


def aligned_correction(
    settings: DynamicReferenceArrays, motor_angle_rad: FloatArray, target_rad: FloatArray
) -> FloatArray:
    """The correction that puts the motor reference on the measured motor angle (bumpless).

    Clipped to the bound (a larger offset is closed by the sliding mode law).
    """
    bound = settings.max_correction_rad
    result: FloatArray = clip(motor_angle_rad - target_rad, -bound, bound)
    return result
