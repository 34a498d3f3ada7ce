"""Per-joint control metrics from recorded tracks: pure numpy functions (ROS-free).

Units: inputs in SI (s, rad, rad/s, N·m, A); results carry their unit in the field name
(``_deg``, ``_nmm``, ``_s``). Times are seconds from the recording's time origin.

Definitions (docs/bags.md has the same text):

* **Free-motion tracking error** e = θ_d − θ over the samples in free mode (all samples when
  no mode is recorded): RMS and max |e|.
* **Step**: a change of the reference target by at least ``step_min_deg`` that is then held
  for at least ``step_hold_s`` (a hold ends at the next target change or switch into contact).
  Over the hold: *overshoot* = the largest excursion of θ past the
  new target, in the step's direction (0 if none); *settling time* = time from the step until θ
  stays inside ±``settle_band_deg`` of the target for the rest of the hold (None if it never
  does), also counted from the end of the reference trajectory (``time_from_start``);
  *final error* = mean(θ − target) over the last 0.2 s of the hold.
* **Mode switches**: every change of the controller's mode, with its time and direction.
* **Contact torque tracking error** e_τ = τ_d − τ (joint torque sensor) in contact mode: RMS, max.
* **Chattering**: mode switches per second and sign changes of s per second (zeros ignored).
* **Current saturation**: time with |u| ≥ the current limit (to within 1e-9 relative).
* **Realised impedance**: K and B of τ = K·(θ_d − θ) + B·(θ̇_d − θ̇) fitted by linear least
  squares over the contact samples, with R²; B is left out (None) when θ̇_d − θ̇ does not vary
  independently of θ_d − θ.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

NMM_PER_NM = 1000.0
DEG_PER_RAD = 180.0 / np.pi


class ErrorStats(NamedTuple):
    """RMS and max of |error| over ``samples`` samples (units as named by the caller)."""

    rms: float
    max: float
    samples: int


class StepMetrics(NamedTuple):
    """One reference step of one joint."""

    t_s: float
    from_deg: float
    to_deg: float
    overshoot_deg: float
    overshoot_percent: float
    settling_time_s: float | None
    final_error_deg: float | None
    trajectory_s: float = 0.0
    """The step's ``time_from_start``: how long the reference takes to reach the target."""
    settling_after_end_s: float | None = None
    """Settling time counted from the end of the reference trajectory (0 if earlier)."""


class ModeSwitch(NamedTuple):
    """A change of the active mode."""

    t_s: float
    to_contact: bool


class ImpedanceFit(NamedTuple):
    """Least-squares fit of τ = K·(θ_d − θ) + B·(θ̇_d − θ̇) on contact samples."""

    k_nmm_per_rad: float
    b_nmm_s_per_rad: float | None
    r2: float
    samples: int


def error_stats(error: np.ndarray, mask: np.ndarray | None = None) -> ErrorStats | None:
    """RMS and max of |error| over ``mask`` (finite samples only); None without samples."""
    values = error if mask is None else error[mask]
    values = values[np.isfinite(values)]
    if not values.size:
        return None
    return ErrorStats(float(np.sqrt(np.mean(values * values))), float(np.max(np.abs(values))),
                      int(values.size))


def hold(t_query: np.ndarray, t: np.ndarray, values: np.ndarray) -> np.ndarray:
    """Sample-and-hold ``values`` (at times ``t``, sorted) at ``t_query``; NaN before the first.
    """
    if not t.size:
        return np.full(t_query.shape, np.nan)
    if t_query is t or (t_query.shape == t.shape and np.array_equal(t_query, t)):
        return values.astype(np.float64, copy=False)
    index = np.searchsorted(t, t_query, side='right') - 1
    out = values[np.clip(index, 0, None)].astype(np.float64)
    out[index < 0] = np.nan
    return out


def sample_durations(t_s: np.ndarray) -> np.ndarray:
    """Duration [s] each sample stands for: the time to the next one (median for the last)."""
    if t_s.size < 2:
        return np.zeros(t_s.shape)
    dt = np.diff(t_s)
    return np.append(dt, np.median(dt))


def mode_switches(t_s: np.ndarray, mode: np.ndarray) -> tuple[ModeSwitch, ...]:
    """The switches of an integer mode track (0 free, 1 contact) with their times [s]."""
    if mode.size < 2:
        return ()
    changed = np.flatnonzero(mode[1:] != mode[:-1]) + 1
    return tuple(ModeSwitch(float(t_s[i]), bool(mode[i] != 0)) for i in changed)


def sign_changes(values: np.ndarray) -> int:
    """How often the sign of ``values`` changes, ignoring zeros and NaN."""
    signs = np.sign(values[np.isfinite(values)])
    signs = signs[signs != 0]
    return int(np.count_nonzero(signs[1:] != signs[:-1])) if signs.size > 1 else 0


def saturation_time_s(t_s: np.ndarray, current_a: np.ndarray, limit_a: float) -> float:
    """Time [s] during which |current| is at the limit (to within 1e-9 relative)."""
    if limit_a <= 0.0 or not current_a.size:
        return 0.0
    saturated = np.abs(current_a) >= limit_a * (1.0 - 1e-9)
    return float(np.sum(sample_durations(t_s)[saturated]))


def infer_current_limit_a(current_a: np.ndarray, *, min_samples: int = 3) -> float | None:
    """The saturation limit if the largest |current| occurs at least ``min_samples`` times
    exactly (a clipped signal sits on its limit); None otherwise."""
    values = np.abs(current_a[np.isfinite(current_a)])
    if not values.size:
        return None
    peak = float(values.max())
    if peak > 0.0 and np.count_nonzero(values == peak) >= min_samples:
        return peak
    return None


def step_metrics(
    t_s: np.ndarray,
    theta_rad: np.ndarray,
    ref_t_s: np.ndarray,
    ref_rad: np.ndarray,
    *,
    step_min_deg: float = 2.0,
    step_hold_s: float = 0.5,
    settle_band_deg: float = 0.2,
    final_window_s: float = 0.2,
    interruptions_s: np.ndarray | None = None,
    ref_duration_s: np.ndarray | None = None,
    initial_rad: float | None = None,
) -> tuple[StepMetrics, ...]:
    """Steps of a reference target track and the joint's response to each (see module doc).

    Args:
        t_s, theta_rad: The joint angle samples.
        ref_t_s, ref_rad: The reference target samples (sorted by time).
        step_min_deg: Smallest target change counted as a step [deg].
        step_hold_s: The target must then stay (within 1e-6 rad) for this long [s].
        settle_band_deg: Half-width of the settling band [deg].
        final_window_s: Window at the end of the hold for the final error [s].
        interruptions_s: Times that end a hold early (e.g. switches into contact: a step
            response is judged in free motion only).
        ref_duration_s: Per reference sample its ``time_from_start`` [s] (for the settling
            time after the reference trajectory ends).
        initial_rad: The target held before the first reference sample, from the first joint
            sample on (a controller holds the angle it starts at); None: the first reference
            sample only sets the target. Without it a run whose one reference is the step
            (``dlr-hand experiment fig7b`` over ROS) would have no step.
    """
    finite = np.isfinite(ref_rad)
    durations = (np.zeros(ref_rad.shape) if ref_duration_s is None
                 else np.asarray(ref_duration_s, dtype=np.float64))[finite]
    ref_t_s, ref_rad = ref_t_s[finite], ref_rad[finite]
    if (initial_rad is not None and np.isfinite(initial_rad) and t_s.size and ref_t_s.size
            and ref_t_s[0] > t_s[0]):
        ref_t_s = np.concatenate(([t_s[0]], ref_t_s))
        ref_rad = np.concatenate(([initial_rad], ref_rad))
        durations = np.concatenate(([0.0], durations))
    if ref_rad.size < 2 or not t_s.size:
        return ()
    changes = np.flatnonzero(np.abs(np.diff(ref_rad)) > 1e-6) + 1
    steps = []
    band = np.deg2rad(settle_band_deg)
    for position, index in enumerate(changes):
        start, target, before = ref_t_s[index], ref_rad[index], ref_rad[index - 1]
        following = changes[position + 1] if position + 1 < len(changes) else None
        end = ref_t_s[following] if following is not None else t_s[-1]
        if interruptions_s is not None:
            later = interruptions_s[interruptions_s > start]
            if later.size:
                end = min(end, float(later.min()))
        if abs(target - before) < np.deg2rad(step_min_deg) or end - start < step_hold_s:
            continue
        window = (t_s >= start) & (t_s < end) & np.isfinite(theta_rad)
        if not window.any():
            continue
        tw, xw = t_s[window], theta_rad[window]
        direction = np.sign(target - before)
        overshoot = max(0.0, float(np.max(direction * (xw - target))))
        outside = np.flatnonzero(np.abs(xw - target) > band)
        if not outside.size:
            settling: float | None = 0.0
        elif outside[-1] + 1 < tw.size:
            settling = float(tw[outside[-1] + 1] - start)
        else:
            settling = None
        tail = tw >= tw[-1] - final_window_s
        trajectory = float(durations[index])
        steps.append(StepMetrics(
            t_s=float(start),
            from_deg=float(np.rad2deg(before)),
            to_deg=float(np.rad2deg(target)),
            overshoot_deg=float(np.rad2deg(overshoot)),
            overshoot_percent=float(100.0 * overshoot / abs(target - before)),
            settling_time_s=settling,
            final_error_deg=float(np.rad2deg(np.mean(xw[tail] - target))),
            trajectory_s=trajectory,
            settling_after_end_s=None if settling is None else max(0.0, settling - trajectory),
        ))
    return tuple(steps)


def fit_impedance(
    torque_nm: np.ndarray,
    theta_d_rad: np.ndarray,
    theta_rad: np.ndarray,
    theta_dot_d_rad_s: np.ndarray,
    theta_dot_rad_s: np.ndarray,
    *,
    min_samples: int = 20,
    max_condition: float = 1e6,
) -> ImpedanceFit | None:
    """Fit τ = K·(θ_d − θ) + B·(θ̇_d − θ̇) by least squares (results in N·mm units).

    Returns None with fewer than ``min_samples`` finite samples or no variation of θ_d − θ.
    B is None (and K fitted alone) when the two regressors are (nearly) collinear, i.e. the
    scaled regressor matrix has a condition number above ``max_condition``.
    """
    x1 = theta_d_rad - theta_rad
    x2 = theta_dot_d_rad_s - theta_dot_rad_s
    ok = np.isfinite(torque_nm) & np.isfinite(x1) & np.isfinite(x2)
    x1, x2, y = x1[ok], x2[ok], torque_nm[ok]
    if y.size < min_samples or not np.any(x1 != x1[0]):
        return None
    total = float(np.sum((y - y.mean()) ** 2))
    scale = np.array([np.linalg.norm(x1), np.linalg.norm(x2)])
    if scale[1] > 0.0:
        design = np.column_stack([x1, x2]) / scale
        if np.linalg.cond(design) <= max_condition:
            coef, *_ = np.linalg.lstsq(design, y, rcond=None)
            k, b = coef / scale
            residual = y - k * x1 - b * x2
            r2 = 1.0 - float(residual @ residual) / total if total > 0 else 1.0
            return ImpedanceFit(float(k * NMM_PER_NM), float(b * NMM_PER_NM), r2, int(y.size))
    k = float(x1 @ y / (x1 @ x1))
    residual = y - k * x1
    r2 = 1.0 - float(residual @ residual) / total if total > 0 else 1.0
    return ImpedanceFit(k * NMM_PER_NM, None, r2, int(y.size))
