"""Minimum-jerk timing (Flash & Hogan 1985), the standard model of human point-to-point motion.

Between rest states the minimum-jerk path is ``p0 + (p1 - p0) s(tau)`` with
``s = 10 tau^3 - 15 tau^4 + 6 tau^5``, ``tau = t / T``: zero velocity and acceleration at both
ends, peak speed ``1.875 |p1 - p0| / T`` at mid-time. From a moving state (a glove that is
redirected mid-motion) the minimum-jerk solution is the quintic that matches position, velocity
and acceleration at both ends, :func:`quintic_coefficients`; it reduces to ``s`` at rest.
All functions are vectorised over sensors (arrays broadcast).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from numpy.typing import ArrayLike, NDArray


def min_jerk(tau: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64],
                                      NDArray[np.float64]]:
    """Normalised rest-to-rest profile ``s(tau)`` and its first two derivatives in ``tau``.

    ``tau`` is clipped to [0, 1] (before the move: 0, after: 1, derivatives 0).
    """
    t = np.clip(np.asarray(tau, dtype=float), 0.0, 1.0)
    s = t**3 * (10.0 + t * (-15.0 + 6.0 * t))
    ds = 30.0 * t**2 * (1.0 - t) ** 2
    dds = 60.0 * t * (1.0 - t) * (1.0 - 2.0 * t)
    return s, ds, dds


def quintic_coefficients(
    p0: ArrayLike, v0: ArrayLike, a0: ArrayLike,
    p1: ArrayLike, v1: ArrayLike, a1: ArrayLike,
    duration_s: float,
) -> NDArray[np.float64]:
    """Coefficients ``c[0..5]`` (shape ``(6, n)``) of ``p(t) = sum c_i t^i`` on [0, T] with the
    given position [rad], velocity [rad/s] and acceleration [rad/s^2] at both ends.

    Raises:
        ValueError: ``duration_s`` is not positive.
    """
    if not duration_s > 0.0:
        msg = f'duration_s: must be > 0 (got {duration_s})'
        raise ValueError(msg)
    p0, v0, a0, p1, v1, a1 = np.broadcast_arrays(
        *(np.asarray(x, dtype=float) for x in (p0, v0, a0, p1, v1, a1)))
    t = duration_s
    dp = p1 - p0
    c3 = (20.0 * dp - (8.0 * v1 + 12.0 * v0) * t - (3.0 * a0 - a1) * t**2) / (2.0 * t**3)
    c4 = (-30.0 * dp + (14.0 * v1 + 16.0 * v0) * t + (3.0 * a0 - 2.0 * a1) * t**2) / (
        2.0 * t**4)
    c5 = (12.0 * dp - 6.0 * (v1 + v0) * t - (a0 - a1) * t**2) / (2.0 * t**5)
    return np.stack([p0, v0, 0.5 * a0, c3, c4, c5])


def quintic_eval(coefficients: NDArray[np.float64], t_s: float) -> tuple[
        NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Position, velocity and acceleration of a quintic at time ``t_s`` [s]."""
    c = coefficients
    position = c[0] + t_s * (c[1] + t_s * (c[2] + t_s * (c[3] + t_s * (c[4] + t_s * c[5]))))
    velocity = c[1] + t_s * (2 * c[2] + t_s * (3 * c[3] + t_s * (4 * c[4] + t_s * 5 * c[5])))
    acceleration = 2 * c[2] + t_s * (6 * c[3] + t_s * (12 * c[4] + t_s * 20 * c[5]))
    return position, velocity, acceleration
