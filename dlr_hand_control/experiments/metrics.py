"""Metrics of the Fig. 7 experiments and their targets (issue 3), in the paper's units.

Angles are reported in degrees, torques in N·mm, times in s or ms, currents in A. Each target
names its metric, the limit, and whether the run met it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from dlr_hand_control.control import ControlMode
from dlr_hand_control.experiments.scenarios import FIG7C_LEVELS_NM

if TYPE_CHECKING:
    from dlr_hand_control.experiments.runner import Recording

#: Averaging window of "final" and "settled" values [s].
WINDOW_S = 0.2
#: Overshoots below 1 % of a 10 N·mm step count as equal when comparing loosening and
#: tightening (fig7c): a ratio of two near-zero numbers says nothing.
OVERSHOOT_FLOOR_NMM = 0.1


@dataclass(frozen=True)
class Target:
    """One target of the issue: ``metric <op> limit``."""

    metric: str
    op: str
    limit: float
    value: float

    @property
    def passed(self) -> bool:
        """Whether the value meets the limit (NaN never does)."""
        value = float(self.value)
        if math.isnan(value):
            return False
        if self.op == '<=':
            return value <= self.limit
        if self.op == '>=':
            return value >= self.limit
        return value == self.limit

    def describe(self) -> str:
        """``metric = value (op limit) ok|FAILED``."""
        verdict = 'ok' if self.passed else 'FAILED'
        return f'{self.metric} = {self.value:.4g} (target {self.op} {self.limit:g}) {verdict}'


@dataclass(frozen=True)
class ExperimentResult:
    """Metrics and targets of one run."""

    name: str
    description: str
    metrics: dict[str, Any]
    targets: tuple[Target, ...] = field(default_factory=tuple)

    @property
    def passed(self) -> bool:
        """Whether every target was met."""
        return all(target.passed for target in self.targets)

    def as_json(self) -> dict[str, Any]:
        """One JSON-ready object: name, metrics, targets, passed."""
        return {
            'experiment': self.name,
            'description': self.description,
            'passed': bool(self.passed),
            'metrics': {key: _plain(value) for key, value in self.metrics.items()},
            'targets': [{'metric': t.metric, 'op': t.op, 'limit': t.limit,
                         'value': _plain(t.value), 'passed': t.passed} for t in self.targets],
        }


def _plain(value: Any) -> Any:
    if isinstance(value, np.generic | np.ndarray):
        value = value.tolist()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, list | tuple):
        return [_plain(item) for item in value]
    return value


def _deg(value: Any) -> Any:
    return np.degrees(value)


def _tail_mean(series: np.ndarray[Any, Any], rec: Recording, end_s: float | None = None
               ) -> float:
    end = rec.index_at(end_s) if end_s is not None else len(series)
    start = max(end - round(WINDOW_S / rec.dt_s), 0)
    return float(np.mean(series[start:end]))


def _switch_indices(rec: Recording) -> tuple[np.ndarray[Any, Any], np.ndarray[Any, Any]]:
    switched = rec.joint('status.switched')
    mode = rec.joint('status.mode')
    to_contact = np.flatnonzero(switched & (mode == ControlMode.CONTACT))
    to_free = np.flatnonzero(switched & (mode == ControlMode.FREE))
    return to_contact, to_free


def fig7a_metrics(rec: Recording) -> ExperimentResult:
    """Hysteresis loop between motor and joint angle over joint angles 5°-25°."""
    marks = rec.scenario.marks
    joint, motor = _deg(rec.joint('measured.joint_angle_rad')), _deg(
        rec.joint('measured.motor_angle_rad'))
    down = slice(rec.index_at(marks['down_start']), rec.index_at(marks['up_start']))
    up = slice(rec.index_at(marks['up_start']), rec.index_at(marks['up_end']))
    grid = np.linspace(5.0, 25.0, 81)
    motor_up = _motor_at(joint[up], motor[up], grid)
    motor_down = _motor_at(joint[down], motor[down], grid)
    width = motor_up - motor_down
    backlash_deg = math.degrees(rec.backlash_rad)
    to_contact, to_free = _switch_indices(rec)
    error = joint - _deg(rec.joint('reference.position_rad'))
    metrics: dict[str, Any] = {
        'hysteresis_width_deg': float(np.mean(width)),
        'hysteresis_width_min_deg': float(np.min(width)),
        'hysteresis_width_max_deg': float(np.max(width)),
        'backlash_deg': backlash_deg,
        'width_over_backlash': float(np.mean(width)) / backlash_deg,
        'joint_tracking_rms_deg': float(np.sqrt(np.mean(error**2))),
        'mode_switches': int(len(to_contact) + len(to_free)),
    }
    return ExperimentResult('fig7a', rec.scenario.description, metrics, (
        Target('mode_switches', '==', 0, metrics['mode_switches']),
    ))


def _motor_at(joint: np.ndarray[Any, Any], motor: np.ndarray[Any, Any],
              grid: np.ndarray[Any, Any]) -> np.ndarray[Any, Any]:
    """Motor angle as a function of joint angle along one stroke (joint sorted)."""
    order = np.argsort(joint, kind='stable')
    result: np.ndarray[Any, Any] = np.interp(grid, joint[order], motor[order])
    return result


def fig7b_metrics(rec: Recording) -> ExperimentResult:
    """Final error, overshoot, settling after the reference ends, motor above joint."""
    marks = rec.scenario.marks
    target = math.degrees(marks['target_rad'])
    joint = _deg(rec.joint('measured.joint_angle_rad'))
    motor = _deg(rec.joint('measured.motor_angle_rad'))
    final = _tail_mean(joint, rec)
    end = rec.index_at(marks['reference_end'])
    outside = np.flatnonzero(np.abs(joint[end:] - target) > 0.2)
    if outside.size == 0:
        settle_s = 0.0
    elif outside[-1] == len(joint) - end - 1:
        settle_s = math.inf
    else:
        settle_s = (outside[-1] + 1) * rec.dt_s
    backlash_deg = math.degrees(rec.backlash_rad)
    motor_above = _tail_mean(motor - joint, rec)
    to_contact, to_free = _switch_indices(rec)
    metrics: dict[str, Any] = {
        'final_joint_deg': final,
        'final_error_deg': abs(final - target),
        'miss_deg': target - final,
        'overshoot_deg': max(float(np.max(joint)) - target, 0.0),
        'settle_after_reference_end_s': settle_s,
        'final_motor_deg': _tail_mean(motor, rec),
        'motor_above_joint_deg': motor_above,
        'motor_above_joint_over_backlash': motor_above / backlash_deg,
        'max_current_a': float(np.max(np.abs(rec.joint('status.current_command_a')))),
        'mode_switches': int(len(to_contact) + len(to_free)),
    }
    compensated = bool(rec.config.joints[rec.joint_index].dynamic_reference.enabled)
    targets: tuple[Target, ...]
    if compensated:
        targets = (
            Target('final_error_deg', '<=', 0.1, metrics['final_error_deg']),
            Target('overshoot_deg', '<=', 0.5, metrics['overshoot_deg']),
            Target('settle_after_reference_end_s', '<=', 0.3,
                   metrics['settle_after_reference_end_s']),
            Target('motor_above_joint_over_backlash', '>=', 0.4,
                   metrics['motor_above_joint_over_backlash']),
        )
    else:
        targets = (Target('miss_deg', '>=', 1.0, metrics['miss_deg']),)
    metrics['backlash_compensation'] = compensated
    return ExperimentResult('fig7b', rec.scenario.description, metrics, targets)


def fig7c_metrics(rec: Recording) -> ExperimentResult:
    """Per level: settled mean; per step: 10-90 % rise, overshoot; loosening vs tightening."""
    first = rec.scenario.marks['first_level']
    torque = rec.joint('measured.joint_torque_nm') * 1e3
    levels = [level * 1e3 for level in FIG7C_LEVELS_NM]
    means = [_tail_mean(torque, rec, first + i + 1) for i in range(len(levels))]
    rises, overshoots, overshoot_pct = [], [], []
    for i in range(1, len(levels)):
        segment = torque[rec.index_at(first + i):rec.index_at(first + i + 1)]
        step = means[i] - means[i - 1]
        progress = (segment - means[i - 1]) / step
        rises.append(float((np.argmax(progress >= 0.9) - np.argmax(progress >= 0.1))
                           * rec.dt_s))
        beyond = max(float(np.max((segment - means[i]) * np.sign(step))), 0.0)
        overshoots.append(beyond)
        overshoot_pct.append(100.0 * beyond / abs(levels[i] - levels[i - 1]))
    tightening = [o for i, o in enumerate(overshoots, 1) if abs(levels[i]) > abs(levels[i - 1])]
    loosening = [o for i, o in enumerate(overshoots, 1) if abs(levels[i]) < abs(levels[i - 1])]
    mean_t, mean_l = float(np.mean(tightening)), float(np.mean(loosening))
    factor = ((max(mean_t, mean_l) + OVERSHOOT_FLOOR_NMM)
              / (min(mean_t, mean_l) + OVERSHOOT_FLOOR_NMM))
    errors = [abs(mean - level) for mean, level in zip(means, levels, strict=True)]
    to_contact, to_free = _switch_indices(rec)
    metrics: dict[str, Any] = {
        'levels_nmm': levels,
        'settled_nmm': means,
        'max_level_error_nmm': max(errors),
        'rise_10_90_s': rises,
        'max_rise_10_90_s': max(rises),
        'overshoot_nmm': overshoots,
        'overshoot_pct_of_step': overshoot_pct,
        'max_overshoot_pct_of_step': max(overshoot_pct),
        'mean_overshoot_tightening_nmm': mean_t,
        'mean_overshoot_loosening_nmm': mean_l,
        'overshoot_factor': factor,
        'switches_to_contact': len(to_contact),
        'switches_to_free': len(to_free),
        'in_contact_from_s': float(to_contact[0] * rec.dt_s) if len(to_contact) else math.nan,
    }
    return ExperimentResult('fig7c', rec.scenario.description, metrics, (
        Target('max_level_error_nmm', '<=', 0.5, metrics['max_level_error_nmm']),
        Target('max_rise_10_90_s', '<=', 0.150, metrics['max_rise_10_90_s']),
        Target('max_overshoot_pct_of_step', '<=', 25.0, metrics['max_overshoot_pct_of_step']),
        Target('overshoot_factor', '<=', 1.5, factor),
        Target('switches_to_free', '==', 0, len(to_free)),
    ))


def fig7d_metrics(rec: Recording) -> ExperimentResult:
    """Switches, detection delay, settled torque vs K_d·(θ_d - θ), return, current steps."""
    marks = rec.scenario.marks
    joint_settings = rec.config.joints[rec.joint_index]
    threshold_nm = joint_settings.observer.torque_threshold_nm
    k_d = joint_settings.impedance.k_d_nm_per_rad
    torque = rec.joint('measured.joint_torque_nm')
    theta = rec.joint('measured.joint_angle_rad')
    theta_d = rec.joint('reference.position_rad')
    command = rec.joint('status.current_command_a')
    to_contact, to_free = _switch_indices(rec)
    contact_on = np.flatnonzero(np.abs(rec.joint('measured.environment_torque_nm'))
                                > threshold_nm)
    sensor_on = np.flatnonzero(np.abs(torque) > threshold_nm)
    first_contact_s = contact_on[0] * rec.dt_s if contact_on.size else math.nan
    switch_s = to_contact[0] * rec.dt_s if to_contact.size else math.nan
    hold_end = marks['hold_end']
    settled = _tail_mean(torque, rec, hold_end) * 1e3
    target = _tail_mean(k_d * (theta_d - theta), rec, hold_end) * 1e3
    contact_phase = slice(to_contact[0] if to_contact.size else rec.index_at(marks['up_start']),
                          rec.index_at(hold_end))
    peak = float(np.max(torque[contact_phase])) * 1e3
    steps = np.abs(np.diff(command))
    window = round(float(rec.config.arrays.blend_window_s[rec.joint_index]) / rec.dt_s)
    across = [float(np.max(steps[max(i - 1, 0):i + window])) for i in
              np.concatenate((to_contact, to_free))]
    metrics: dict[str, Any] = {
        'switches_to_contact': len(to_contact),
        'switches_to_free': len(to_free),
        'first_contact_torque_s': first_contact_s,
        'first_sensor_torque_above_threshold_s': (sensor_on[0] * rec.dt_s if sensor_on.size
                                                  else math.nan),
        'switch_to_contact_s': switch_s,
        'switch_to_free_s': to_free[0] * rec.dt_s if to_free.size else math.nan,
        'detection_delay_ms': (switch_s - first_contact_s) * 1e3,
        'settled_torque_nmm': settled,
        'impedance_target_nmm': target,
        'settled_error_pct': 100.0 * abs(settled - target) / abs(target),
        'torque_overshoot_pct': 100.0 * max(peak - settled, 0.0) / abs(settled),
        'settled_over_target': settled / target,
        'final_joint_deg': math.degrees(_tail_mean(theta, rec)),
        'max_current_step_across_switch_a': max(across) if across else math.nan,
        'max_current_step_a': float(np.max(steps)),
        'current_limit_a': rec.current_limit_a,
    }
    observer = bool(joint_settings.observer.enabled)
    metrics['observer'] = observer
    if not observer:
        return ExperimentResult('fig7d', rec.scenario.description, metrics, (
            Target('settled_over_target', '>=', 3.0, metrics['settled_over_target']),
        ))
    return ExperimentResult('fig7d', rec.scenario.description, metrics, (
        Target('switches_to_contact', '==', 1, len(to_contact)),
        Target('switches_to_free', '==', 1, len(to_free)),
        Target('detection_delay_ms', '<=', 5.0, metrics['detection_delay_ms']),
        Target('detection_delay_ms', '>=', 0.0, metrics['detection_delay_ms']),
        Target('settled_error_pct', '<=', 10.0, metrics['settled_error_pct']),
        Target('torque_overshoot_pct', '<=', 30.0, metrics['torque_overshoot_pct']),
        Target('final_joint_abs_deg', '<=', 0.2, abs(metrics['final_joint_deg'])),
        Target('max_current_step_across_switch_a', '<=', 0.1 * rec.current_limit_a,
               metrics['max_current_step_across_switch_a']),
    ))


METRICS = {'fig7a': fig7a_metrics, 'fig7b': fig7b_metrics, 'fig7c': fig7c_metrics,
           'fig7d': fig7d_metrics}
