"""The per-joint analysis of a recording: metrics assembled from :class:`HandData`."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from .metrics import (
    NMM_PER_NM,
    ErrorStats,
    ImpedanceFit,
    ModeSwitch,
    StepMetrics,
    error_stats,
    fit_impedance,
    hold,
    infer_current_limit_a,
    mode_switches,
    saturation_time_s,
    sign_changes,
    step_metrics,
)

if TYPE_CHECKING:
    from collections.abc import Mapping

    from .data import HandData

#: ``custom_data`` keys an experiment may store in metadata.yaml for the analysis.
KEY_CURRENT_LIMIT = 'current_limit_a'
KEY_KD = 'K_d_nmm_per_rad'
KEY_BD = 'B_d_nmm_s_per_rad'


@dataclass(frozen=True)
class AnalysisOptions:
    """Thresholds and known values of an analysis (None: from the bag or inferred)."""

    step_min_deg: float = 2.0
    step_hold_s: float = 0.5
    settle_band_deg: float = 0.2
    current_limit_a: float | None = None
    kd_nmm_per_rad: float | None = None
    bd_nmm_s_per_rad: float | None = None


@dataclass(frozen=True)
class JointReport:
    """The metrics of one joint (see ``dlr_hand_control.analysis.metrics`` for definitions)."""

    joint: str
    samples: int
    duration_s: float
    free_error_deg: ErrorStats | None
    steps: tuple[StepMetrics, ...]
    mode_switches: tuple[ModeSwitch, ...]
    switches_per_s: float | None
    s_sign_changes_per_s: float | None
    contact_time_s: float | None
    contact_torque_error_nmm: ErrorStats | None
    saturation_time_s: float | None
    current_limit_a: float | None
    current_limit_source: str
    impedance: ImpedanceFit | None
    desired_impedance: ImpedanceFit | None
    desired_source: str
    notes: tuple[str, ...] = ()

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict with unit-suffixed keys."""
        free = self.free_error_deg
        contact = self.contact_torque_error_nmm
        return {
            'samples': self.samples,
            'duration_s': self.duration_s,
            'free_rms_deg': free.rms if free else None,
            'free_max_deg': free.max if free else None,
            'free_samples': free.samples if free else 0,
            'steps': [s._asdict() for s in self.steps],
            'mode_switches': [{'t_s': m.t_s, 'to': 'contact' if m.to_contact else 'free'}
                              for m in self.mode_switches],
            'mode_switch_count': len(self.mode_switches),
            'mode_switches_per_s': self.switches_per_s,
            's_sign_changes_per_s': self.s_sign_changes_per_s,
            'contact_time_s': self.contact_time_s,
            'contact_torque_rms_nmm': contact.rms if contact else None,
            'contact_torque_max_nmm': contact.max if contact else None,
            'saturation_time_s': self.saturation_time_s,
            'current_limit_a': self.current_limit_a,
            'current_limit_source': self.current_limit_source,
            'k_fit_nmm_per_rad': self.impedance.k_nmm_per_rad if self.impedance else None,
            'b_fit_nmm_s_per_rad': self.impedance.b_nmm_s_per_rad if self.impedance else None,
            'impedance_fit_r2': self.impedance.r2 if self.impedance else None,
            'k_d_nmm_per_rad': (self.desired_impedance.k_nmm_per_rad
                                if self.desired_impedance else None),
            'b_d_nmm_s_per_rad': (self.desired_impedance.b_nmm_s_per_rad
                                  if self.desired_impedance else None),
            'desired_impedance_source': self.desired_source,
            'notes': list(self.notes),
        }


@dataclass(frozen=True)
class AnalysisReport:
    """The analysis of one bag."""

    bag: str
    joints: tuple[JointReport, ...]
    message_count: int
    duration_s: float
    counts: Mapping[str, int]
    problems: tuple[str, ...] = ()
    options: AnalysisOptions = field(default_factory=AnalysisOptions)

    def joint(self, name: str) -> JointReport:
        """The report of one joint (KeyError if it was not analysed)."""
        for report in self.joints:
            if report.joint == name:
                return report
        raise KeyError(name)

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict."""
        return {
            'bag': self.bag,
            'messages': self.message_count,
            'duration_s': self.duration_s,
            'topics': dict(self.counts),
            'problems': list(self.problems),
            'joints': {j.joint: j.to_dict() for j in self.joints},
        }

    def table(self) -> str:
        """A fixed-width per-joint table (degrees and N·mm)."""
        header = ('joint', 'free RMS', 'free max', 'steps', 'settle', 'oversh.', 'switch',
                  'τ RMS', 'chatter', 's sign', 'sat.', 'K fit/K_d', 'B fit/B_d')
        units = ('', '[deg]', '[deg]', '', '[s]', '[deg]', '', '[N·mm]', '[1/s]', '[1/s]',
                 '[s]', '[N·mm/rad]', '[N·mm·s/rad]')
        rows = [header, units]
        for j in self.joints:
            settle = [s.settling_time_s for s in j.steps]
            worst_settle = (None if not settle else
                            ('never' if any(v is None for v in settle)
                             else max(v for v in settle if v is not None)))
            rows.append((
                j.joint,
                _f(j.free_error_deg.rms if j.free_error_deg else None, 3),
                _f(j.free_error_deg.max if j.free_error_deg else None, 3),
                str(len(j.steps)),
                worst_settle if isinstance(worst_settle, str) else _f(worst_settle, 3),
                _f(max((s.overshoot_deg for s in j.steps), default=None), 3),
                str(len(j.mode_switches)),
                _f(j.contact_torque_error_nmm.rms if j.contact_torque_error_nmm else None, 2),
                _f(j.switches_per_s, 2),
                _f(j.s_sign_changes_per_s, 1),
                _f(j.saturation_time_s, 3),
                f'{_f(j.impedance.k_nmm_per_rad if j.impedance else None, 0)}/'
                f'{_f(j.desired_impedance.k_nmm_per_rad if j.desired_impedance else None, 0)}',
                f'{_f(j.impedance.b_nmm_s_per_rad if j.impedance else None, 0)}/'
                f'{_f(j.desired_impedance.b_nmm_s_per_rad if j.desired_impedance else None, 0)}',
            ))
        widths = [max(len(r[i]) for r in rows) for i in range(len(header))]
        return '\n'.join('  '.join(cell.rjust(w) if k else cell.ljust(w)
                                   for k, (cell, w) in enumerate(zip(r, widths, strict=True)))
                         for r in rows)


def _f(value: float | None, digits: int) -> str:
    return '-' if value is None or not np.isfinite(value) else f'{value:.{digits}f}'


def _custom_float(data: HandData, key: str) -> float | None:
    try:
        return float(data.custom_data[key])
    except (KeyError, ValueError):
        return None


def analyze_joint(data: HandData, joint: str, options: AnalysisOptions) -> JointReport:
    """The metrics of one joint of ``data``."""
    notes: list[str] = []
    t0 = data.t0_ns
    js = data.joint_states.get(joint)
    ctl = data.controller.get(joint)
    ref = data.reference.get(joint)
    cmd = data.commands.get(joint)
    if js is not None and js.t_ns.size:
        t_ns = js.t_ns
        theta, theta_dot, tau = js.position, js.velocity, js.effort
    else:
        notes.append('no joint states: angle and torque metrics skipped')
        t_ns = ctl.t_ns if ctl is not None else np.zeros(0, dtype=np.int64)
        theta = theta_dot = tau = np.full(t_ns.shape, np.nan)
    t_s = (t_ns - t0) / 1e9
    duration_s = float(t_s[-1] - t_s[0]) if t_s.size > 1 else 0.0

    if ctl is not None and ctl.t_ns.size:
        mode = hold(t_ns, ctl.t_ns, ctl.mode)
        theta_d = hold(t_ns, ctl.t_ns, ctl.theta_d_rad)
        theta_dot_d = hold(t_ns, ctl.t_ns, ctl.theta_dot_d_rad_s)
        tau_d = hold(t_ns, ctl.t_ns, ctl.tau_d_nm)
        free, contact = mode == 0, mode == 1
    else:
        notes.append('no controller state: all samples count as free motion against '
                     '/hand/reference; contact, chattering and impedance metrics skipped')
        mode = None
        theta_d = (hold(t_ns, ref.t_ns, ref.position_rad) if ref is not None
                   else np.full(t_ns.shape, np.nan))
        theta_dot_d = tau_d = np.full(t_ns.shape, np.nan)
        free, contact = np.ones(t_ns.shape, dtype=bool), np.zeros(t_ns.shape, dtype=bool)

    free_error = error_stats(np.rad2deg(theta_d - theta), free)
    steps: tuple[StepMetrics, ...] = ()
    if ref is not None and ref.t_ns.size:
        contact_starts = None
        if ctl is not None and ctl.t_ns.size:
            contact_starts = np.array([m.t_s for m in mode_switches((ctl.t_ns - t0) / 1e9,
                                                                     ctl.mode) if m.to_contact])
        steps = step_metrics(t_s, theta, (ref.t_ns - t0) / 1e9, ref.position_rad,
                             step_min_deg=options.step_min_deg,
                             step_hold_s=options.step_hold_s,
                             settle_band_deg=options.settle_band_deg,
                             interruptions_s=contact_starts,
                             ref_duration_s=ref.time_from_start_ns / 1e9,
                             initial_rad=_first_finite(theta))
    elif js is not None:
        notes.append('no /hand/reference for this joint: steps not evaluated')

    switches: tuple[ModeSwitch, ...] = ()
    switches_per_s = s_changes_per_s = contact_time_s = None
    if ctl is not None and ctl.t_ns.size:
        ctl_t_s = (ctl.t_ns - t0) / 1e9
        switches = mode_switches(ctl_t_s, ctl.mode)
        span = float(ctl_t_s[-1] - ctl_t_s[0]) if ctl_t_s.size > 1 else 0.0
        if span > 0:
            switches_per_s = len(switches) / span
            s_changes_per_s = sign_changes(ctl.s) / span
        contact_time_s = float(np.sum(np.diff(ctl_t_s, append=ctl_t_s[-1])[ctl.mode == 1]))
    contact_error = error_stats((tau_d - tau) * NMM_PER_NM, contact)

    current = u_t_s = None
    if ctl is not None and ctl.t_ns.size:
        current, u_t_s = ctl.u_a, (ctl.t_ns - t0) / 1e9
    elif cmd is not None and cmd.t_ns.size:
        current, u_t_s = cmd.effort, (cmd.t_ns - t0) / 1e9
    limit, limit_source = options.current_limit_a, 'option'
    if limit is None:
        limit, limit_source = _custom_float(data, KEY_CURRENT_LIMIT), 'bag metadata'
    if limit is None and current is not None:
        limit, limit_source = infer_current_limit_a(current), 'inferred (clipped plateau)'
    if limit is None:
        limit_source = 'unknown'
    saturation = (saturation_time_s(u_t_s, current, limit)
                  if current is not None and u_t_s is not None and limit is not None
                  else (0.0 if current is not None else None))

    impedance = desired = None
    desired_source = 'none'
    if contact.any():
        impedance = fit_impedance(tau[contact], theta_d[contact], theta[contact],
                                  theta_dot_d[contact], theta_dot[contact])
        kd = options.kd_nmm_per_rad if options.kd_nmm_per_rad is not None else _custom_float(
            data, KEY_KD)
        bd = options.bd_nmm_s_per_rad if options.bd_nmm_s_per_rad is not None else (
            _custom_float(data, KEY_BD))
        if kd is not None:
            desired = ImpedanceFit(kd, bd, float('nan'), 0)
            desired_source = 'option' if options.kd_nmm_per_rad is not None else 'bag metadata'
        else:
            desired = fit_impedance(tau_d[contact], theta_d[contact], theta[contact],
                                    theta_dot_d[contact], theta_dot[contact])
            desired_source = 'fit of τ_d' if desired is not None else 'none'
        if impedance is None:
            notes.append('too few contact samples with varying θ_d − θ to fit K, B')
    return JointReport(
        joint=joint,
        samples=int(t_ns.size),
        duration_s=duration_s,
        free_error_deg=free_error,
        steps=steps,
        mode_switches=switches,
        switches_per_s=switches_per_s,
        s_sign_changes_per_s=s_changes_per_s,
        contact_time_s=contact_time_s,
        contact_torque_error_nmm=contact_error,
        saturation_time_s=saturation,
        current_limit_a=limit,
        current_limit_source=limit_source,
        impedance=impedance,
        desired_impedance=desired,
        desired_source=desired_source,
        notes=tuple(notes),
    )


def analyze(data: HandData, options: AnalysisOptions | None = None) -> AnalysisReport:
    """Analyse every joint of ``data``."""
    options = options or AnalysisOptions()
    joints = tuple(analyze_joint(data, joint, options) for joint in data.joints)
    spans = [j.duration_s for j in joints]
    return AnalysisReport(
        bag=str(data.path),
        joints=joints,
        message_count=data.message_count,
        duration_s=max(spans, default=0.0),
        counts=dict(data.counts),
        problems=data.problems,
        options=options,
    )


def _first_finite(values: np.ndarray) -> float | None:
    """The first finite entry (the joint angle a controller starts holding), or None."""
    finite = np.flatnonzero(np.isfinite(values))
    return float(values[finite[0]]) if finite.size else None
