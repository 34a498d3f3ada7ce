"""Vectorised signal conditioning of the bridge: deadband, low-pass, differences, rate limit.

Every class holds one state vector (one entry per hand joint) and advances all joints at once
with numpy; none loops over joints in Python.

* :class:`Deadband` -- backlash-type: the output moves only when the input leaves a band of
  ``±width`` around it. It is continuous (no jump when the band is left), suppresses glove
  noise at rest and costs a lag of at most ``width`` while moving.
* :class:`LowPassFilter` -- first order, or second order with damping ``zeta`` (0.7071 =
  Butterworth), discretised exactly for a zero-order-hold input over the frame interval
  ``dt`` (so a glove with jitter is filtered correctly; a step response sampled at the frames
  equals the continuous one).
* :class:`DifferenceEstimator` -- velocity (or acceleration) as the backward difference
  ``(x_k - x_{k-1}) / dt`` smoothed by a first-order low-pass.
* :class:`RateLimiter` -- makes a reference that a joint can physically follow: per step of
  ``period_s`` the speed is at most ``max_speed`` and changes by at most
  ``max_accel * period_s``; approaching a target it brakes along the discrete braking curve
  (about ``sqrt(2 a |gap|)``) so it does not overshoot. While both limits are inactive it
  reproduces its input exactly.
"""

from __future__ import annotations

import math
from enum import IntEnum
from typing import TYPE_CHECKING

import numpy as np

from dlr_hand_control.glove.errors import GloveError

if TYPE_CHECKING:
    from numpy.typing import NDArray

BUTTERWORTH_DAMPING = 1.0 / math.sqrt(2.0)


class FilterOrder(IntEnum):
    """Order of the position low-pass filter."""

    FIRST = 1
    SECOND = 2


def first_order_alpha(cutoff_hz: float, dt_s: float) -> float:
    """Smoothing factor ``1 - exp(-2 pi fc dt)`` of the exact first-order discretisation."""
    return 1.0 - math.exp(-2.0 * math.pi * cutoff_hz * dt_s)


def second_order_transition(
    cutoff_hz: float, damping: float, dt_s: float
) -> tuple[float, float, float, float]:
    """``exp(A dt)`` of ``x'' = w^2 (u - x) - 2 zeta w x'`` as ``(p11, p12, p21, p22)``.

    With ``sigma = zeta w`` and ``wd = w sqrt(1 - zeta^2)``:
    ``exp(A t) = e^(-sigma t) [cos(wd t) I + sin(wd t)/wd (A + sigma I)]``, which for
    ``zeta = 1`` reduces to the critically damped ``e^(-w t) [I + t (A + w I)]``.
    """
    omega = 2.0 * math.pi * cutoff_hz
    sigma = damping * omega
    omega_d = omega * math.sqrt(max(0.0, 1.0 - damping * damping))
    decay = math.exp(-sigma * dt_s)
    cos_term = math.cos(omega_d * dt_s)
    sin_over_wd = dt_s * float(np.sinc(omega_d * dt_s / math.pi))  # sin(wd t)/wd, -> t at 0
    p11 = decay * (cos_term + sigma * sin_over_wd)
    p12 = decay * sin_over_wd
    p21 = -decay * omega * omega * sin_over_wd
    p22 = decay * (cos_term - sigma * sin_over_wd)
    return p11, p12, p21, p22


class Deadband:
    """Backlash deadband of half-width ``width`` (same unit as the signal)."""

    def __init__(self, size: int, width: float) -> None:
        self.width = width
        self.state = np.zeros(size)

    def reset(self, value: NDArray[np.float64]) -> None:
        """Set the output to ``value``."""
        self.state = np.array(value, dtype=float)

    def step(self, value: NDArray[np.float64]) -> NDArray[np.float64]:
        """Output for input ``value``: moves only as far as needed to keep ``|in - out| <= w``."""
        self.state = np.clip(self.state, value - self.width, value + self.width)
        return self.state.copy()


class LowPassFilter:
    """First- or second-order low-pass of cutoff ``cutoff_hz``, exact for a ZOH input."""

    def __init__(
        self,
        size: int,
        order: FilterOrder,
        cutoff_hz: float,
        damping: float = BUTTERWORTH_DAMPING,
    ) -> None:
        self.position = np.zeros(size)
        self.velocity = np.zeros(size)
        self.configure(order, cutoff_hz, damping)

    def configure(self, order: FilterOrder, cutoff_hz: float, damping: float) -> None:
        """Change order, cutoff or damping, keeping the state (bumpless).

        Raises:
            GloveError: cutoff not positive, or damping outside (0, 1].
        """
        if not math.isfinite(cutoff_hz) or cutoff_hz <= 0.0:
            msg = f'filter_cutoff_hz: must be > 0 (got {cutoff_hz})'
            raise GloveError(msg)
        if not math.isfinite(damping) or not 0.0 < damping <= 1.0:
            msg = f'filter_damping: must be in (0, 1] (got {damping})'
            raise GloveError(msg)
        if order == FilterOrder.FIRST:
            self.velocity[:] = 0.0
        self.order = FilterOrder(order)
        self.cutoff_hz = cutoff_hz
        self.damping = damping

    def reset(self, value: NDArray[np.float64]) -> None:
        """Settle the filter at ``value`` (output = value, internal velocity 0)."""
        self.position = np.array(value, dtype=float)
        self.velocity = np.zeros_like(self.position)

    def step(self, value: NDArray[np.float64], dt_s: float) -> NDArray[np.float64]:
        """Advance by ``dt_s`` with input ``value`` held constant over the interval."""
        if self.order == FilterOrder.FIRST:
            self.position = self.position + first_order_alpha(self.cutoff_hz, dt_s) * (
                value - self.position)
            return self.position.copy()
        p11, p12, p21, p22 = second_order_transition(self.cutoff_hz, self.damping, dt_s)
        position = p11 * self.position + p12 * self.velocity + (1.0 - p11) * value
        velocity = p21 * self.position + p22 * self.velocity - p21 * value
        self.position, self.velocity = position, velocity
        return self.position.copy()


class DifferenceEstimator:
    """Derivative estimate: backward difference over ``dt`` smoothed by a first-order low-pass."""

    def __init__(self, size: int, cutoff_hz: float) -> None:
        self.cutoff_hz = cutoff_hz
        self.previous = np.zeros(size)
        self.estimate = np.zeros(size)

    def reset(self, value: NDArray[np.float64], derivative: NDArray[np.float64] | None = None,
              ) -> None:
        """Restart from ``value`` with derivative ``derivative`` (default 0)."""
        self.previous = np.array(value, dtype=float)
        self.estimate = (np.zeros_like(self.previous) if derivative is None
                         else np.array(derivative, dtype=float))

    def step(self, value: NDArray[np.float64], dt_s: float) -> NDArray[np.float64]:
        """Derivative estimate after sample ``value`` taken ``dt_s`` after the previous one."""
        raw = (value - self.previous) / dt_s
        self.previous = np.array(value, dtype=float)
        self.estimate = self.estimate + first_order_alpha(self.cutoff_hz, dt_s) * (
            raw - self.estimate)
        return self.estimate.copy()


class RateLimiter:
    """Speed- and acceleration-limited follower of a target, stepped every ``period_s``.

    With ``L = y_{k-1} - r_{k-1}`` the lag behind the target and ``v_y = (y_k - y_{k-1}) / T``
    the target's own speed, the desired speed is ``v_y + sign(L) min(|L| / T, v_b(|L|))``
    (close the lag in one step, or no faster than one can still brake within it, see
    :meth:`braking_speed`), then clipped
    to ``±a T`` around the previous speed and to ``±v_max``; ``r_k = r_{k-1} + v T``.
    """

    def __init__(self, size: int, max_speed: float, max_accel: float, period_s: float) -> None:
        self.max_speed = max_speed
        self.max_accel = max_accel
        self.period_s = period_s
        self.position = np.zeros(size)
        self.velocity = np.zeros(size)
        self._target: NDArray[np.float64] | None = None
        self.limited = False

    def reset(self, position: NDArray[np.float64]) -> None:
        """Start at ``position`` at rest; the next target is approached from there."""
        self.position = np.array(position, dtype=float)
        self.velocity = np.zeros_like(self.position)
        self._target = None

    def braking_speed(self, gap: NDArray[np.float64]) -> NDArray[np.float64]:
        """Highest speed from which a stop within ``gap`` is possible in discrete steps.

        Slowing by ``a T`` per step from ``v = m a T`` covers ``a T^2 m (m + 1) / 2`` including
        the current step; solving for ``m`` gives ``v = a T (sqrt(1/4 + 2 gap / (a T^2)) - 1/2)``
        (the continuous ``sqrt(2 a gap)`` would overshoot by up to ``v T / 2``).
        """
        step = self.max_accel * self.period_s
        return step * (np.sqrt(0.25 + 2.0 * gap / (step * self.period_s)) - 0.5)

    def step(self, target: NDArray[np.float64]) -> NDArray[np.float64]:
        """Next limited position for ``target``; sets :attr:`limited` when a limit acted."""
        period = self.period_s
        previous_target = target if self._target is None else self._target
        lag = previous_target - self.position
        target_speed = (target - previous_target) / period
        catch_up = np.minimum(np.abs(lag) / period, self.braking_speed(np.abs(lag)))
        desired = target_speed + np.sign(lag) * catch_up
        step_accel = self.max_accel * period
        speed = np.clip(desired, self.velocity - step_accel, self.velocity + step_accel)
        speed = np.clip(speed, -self.max_speed, self.max_speed)
        self.limited = bool(np.any(np.abs(speed - desired) > 1e-12))
        self.position = self.position + speed * period
        self.velocity = speed
        self._target = np.array(target, dtype=float)
        return self.position.copy()

    def clamp(self, lower: NDArray[np.float64], upper: NDArray[np.float64]) -> None:
        """Clamp the position into limits; a clamped joint stops there (its speed becomes 0)."""
        clamped = np.clip(self.position, lower, upper)
        moved = clamped != self.position
        if np.any(moved):
            self.velocity = np.where(moved, 0.0, self.velocity)
            self.position = clamped
