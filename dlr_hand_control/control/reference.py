"""Fifth-order polynomial (quintic) reference generation, vectorised over joints.

A target (position, speed, acceleration) to be reached ``duration`` seconds from now is joined
to the present reference by the unique quintic that matches position, speed and acceleration at
both ends, so sparse targets (50-100 Hz from a glove) become a smooth reference sampled at the
control rate (paper section 3.4). After the end of a segment the reference holds the end
position with zero speed and acceleration; senders that give a non-zero end speed are expected
to send the next target before the segment ends.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from dlr_hand_control.control.arrays import BoolArray, FloatArray, clip

#: Shortest segment accepted [s]; shorter durations are stretched to it (no division by ~0).
MIN_DURATION_S = 1e-3


class JointReference(NamedTuple):
    """Reference of every joint at one instant (arrays of shape (n,), joint side).

    Attributes:
        position_rad: θ_d [rad].
        velocity_rad_s: dθ_d/dt [rad/s].
        acceleration_rad_s2: d²θ_d/dt² [rad/s²].
        jerk_rad_s3: d³θ_d/dt³ [rad/s³] (the SMC's dr3/dt).
        effort_nm: Desired torque feed-forward of the impedance law [N·m] (0 = none).
    """

    position_rad: FloatArray
    velocity_rad_s: FloatArray
    acceleration_rad_s2: FloatArray
    jerk_rad_s3: FloatArray
    effort_nm: FloatArray

    @staticmethod
    def hold(position_rad: ArrayLike, effort_nm: ArrayLike = 0.0) -> JointReference:
        """A reference at rest at ``position_rad`` (zero derivatives)."""
        position = np.array(position_rad, dtype=np.float64, ndmin=1)
        zeros = np.zeros_like(position)
        return JointReference(position, zeros, zeros.copy(), zeros.copy(),
                              np.broadcast_to(np.asarray(effort_nm, dtype=np.float64),
                                              position.shape).copy())


class QuinticTrajectory(NamedTuple):
    """Active quintic segment of every joint.

    Attributes:
        coefficients: (6, n) polynomial coefficients in τ = t - start_s, lowest order first.
        start_s: (n,) start time of each segment [s].
        duration_s: (n,) length of each segment [s].
        effort_nm: (n,) desired torque carried with the target [N·m].
    """

    coefficients: FloatArray
    start_s: FloatArray
    duration_s: FloatArray
    effort_nm: FloatArray

    @staticmethod
    def hold(position_rad: ArrayLike, now_s: float = 0.0) -> QuinticTrajectory:
        """A trajectory that rests at ``position_rad`` from ``now_s`` on."""
        position = np.array(position_rad, dtype=np.float64, ndmin=1)
        coefficients = np.zeros((6, position.size))
        coefficients[0] = position
        count = position.size
        return QuinticTrajectory(coefficients, np.full(count, now_s),
                                 np.full(count, MIN_DURATION_S), np.zeros(count))


def quintic_coefficients(
    start: tuple[FloatArray, FloatArray, FloatArray],
    end: tuple[FloatArray, FloatArray, FloatArray],
    duration_s: FloatArray,
) -> FloatArray:
    """Coefficients (6, n) of the quintic from ``start`` to ``end`` over ``duration_s``.

    Args:
        start: (position [rad], speed [rad/s], acceleration [rad/s²]) at τ = 0.
        end: The same at τ = duration.
        duration_s: Segment length [s], > 0.
    """
    p0, v0, a0 = start
    p1, v1, a1 = end
    t = duration_s
    delta = p1 - p0
    c3 = (20.0 * delta - (8.0 * v1 + 12.0 * v0) * t - (3.0 * a0 - a1) * t**2) / (2.0 * t**3)
    c4 = (-30.0 * delta + (14.0 * v1 + 16.0 * v0) * t + (3.0 * a0 - 2.0 * a1) * t**2) / (
        2.0 * t**4)
    c5 = (12.0 * delta - 6.0 * (v1 + v0) * t - (a0 - a1) * t**2) / (2.0 * t**5)
    result: FloatArray = np.stack((p0, v0, 0.5 * a0, c3, c4, c5))
    return result


def evaluate(trajectory: QuinticTrajectory, now_s: float) -> JointReference:
    """Sample every joint's segment at ``now_s`` (clamped to the segment, holding after it)."""
    c = trajectory.coefficients
    elapsed = now_s - trajectory.start_s
    tau = clip(elapsed, 0.0, trajectory.duration_s)
    inside = elapsed < trajectory.duration_s
    position = c[0] + tau * (c[1] + tau * (c[2] + tau * (c[3] + tau * (c[4] + tau * c[5]))))
    velocity = c[1] + tau * (2.0 * c[2] + tau * (3.0 * c[3] + tau * (4.0 * c[4]
                                                                    + tau * 5.0 * c[5])))
    acceleration = 2.0 * c[2] + tau * (6.0 * c[3] + tau * (12.0 * c[4] + tau * 20.0 * c[5]))
    jerk = 6.0 * c[3] + tau * (24.0 * c[4] + tau * 60.0 * c[5])
    # After the segment: rest at its end position (see the module docstring).
    return JointReference(
        position,
        np.where(inside, velocity, 0.0),
        np.where(inside, acceleration, 0.0),
        np.where(inside, jerk, 0.0),
        trajectory.effort_nm.copy(),
    )


def retarget(
    trajectory: QuinticTrajectory,
    now_s: float,
    target: JointReference,
    duration_s: ArrayLike,
    mask: BoolArray | None = None,
) -> QuinticTrajectory:
    """Start new segments at ``now_s`` from the present reference to ``target``.

    Args:
        trajectory: The present trajectory (sampled at ``now_s`` for the start state).
        now_s: Time of the new segments' start [s].
        target: Position, speed and acceleration to reach, and the effort to carry
            (its jerk is ignored).
        duration_s: Time to reach the target [s], scalar or (n,); stretched to at least
            :data:`MIN_DURATION_S`.
        mask: Joints to retarget (default all); the others keep their segments.

    Returns:
        The new trajectory.
    """
    count = trajectory.start_s.size
    duration = np.maximum(np.broadcast_to(np.asarray(duration_s, dtype=np.float64), (count,)),
                          MIN_DURATION_S)
    present = evaluate(trajectory, now_s)
    coefficients = quintic_coefficients(
        (present.position_rad, present.velocity_rad_s, present.acceleration_rad_s2),
        (target.position_rad, target.velocity_rad_s, target.acceleration_rad_s2),
        duration,
    )
    if mask is None:
        mask = np.ones(count, dtype=bool)
    return QuinticTrajectory(
        np.where(mask, coefficients, trajectory.coefficients),
        np.where(mask, now_s, trajectory.start_s),
        np.where(mask, duration, trajectory.duration_s),
        np.where(mask, target.effort_nm, trajectory.effort_nm),
    )


def rest_to_rest_duration_s(
    distance_rad: ArrayLike,
    *,
    max_velocity_rad_s: float,
    max_acceleration_rad_s2: float,
    max_jerk_rad_s3: float,
) -> FloatArray:
    """Shortest rest-to-rest quintic duration that respects speed, acceleration, jerk bounds.

    A rest-to-rest quintic over ``T`` peaks at ``15·Δ/(8·T)`` in speed, ``10·Δ/(sqrt(3)·T²)``
    in acceleration and ``60·Δ/T³`` in jerk (at the ends).
    """
    distance = np.abs(np.asarray(distance_rad, dtype=np.float64))
    by_velocity = 1.875 * distance / max_velocity_rad_s
    by_acceleration = np.sqrt(10.0 / np.sqrt(3.0) * distance / max_acceleration_rad_s2)
    by_jerk = np.cbrt(60.0 * distance / max_jerk_rad_s3)
    result: FloatArray = np.maximum(np.maximum(by_velocity, by_acceleration),
                                    np.maximum(by_jerk, MIN_DURATION_S))
    return result
