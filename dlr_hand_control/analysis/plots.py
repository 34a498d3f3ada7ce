"""PNG plots of a recording: the paper's Fig. 7 panels for one joint and an all-joint overview.

Matplotlib with the Agg backend (no display needed). Angles in degrees, torques in N·mm, time
in seconds from the recording's origin. Long recordings are thinned to at most
``MAX_POINTS`` points per line (every k-th sample) so plotting stays fast.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .metrics import NMM_PER_NM, hold

if TYPE_CHECKING:
    from matplotlib.axes import Axes

    from .data import HandData

MAX_POINTS = 20_000
DEFAULT_JOINT = 'index_pip'


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    return plt


def _thin(x: np.ndarray, y: np.ndarray) -> list[np.ndarray]:
    """At most about ``MAX_POINTS`` points: per bucket of samples its first x with the
    bucket's min and max y (an envelope, so spikes and chattering stay visible)."""
    size = x.size
    if size <= MAX_POINTS:
        return [x, y]
    bucket = -(-size // (MAX_POINTS // 2))
    count = size // bucket
    xs = x[:count * bucket:bucket]
    block = y[:count * bucket].reshape(count, bucket)
    low, high = np.nanmin(block, axis=1), np.nanmax(block, axis=1)
    return [np.repeat(xs, 2), np.column_stack([low, high]).reshape(-1)]


def pick_joint(data: HandData, joint: str | None = None) -> str | None:
    """The joint for the Fig. 7 panels: ``joint``, else index_pip, else the first with data."""
    if joint is not None:
        return joint if joint in data.joint_states or joint in data.controller else None
    if DEFAULT_JOINT in data.joint_states:
        return DEFAULT_JOINT
    return next((j for j in data.joints if j in data.joint_states), None)


def _contact_spans(t_s: np.ndarray, mode: np.ndarray) -> list[tuple[float, float]]:
    contact = mode == 1
    if not contact.any():
        return []
    edges = np.diff(contact.astype(np.int8), prepend=0, append=0)
    starts = np.flatnonzero(edges == 1)
    ends = np.flatnonzero(edges == -1) - 1
    return [(float(t_s[a]), float(t_s[b])) for a, b in zip(starts, ends, strict=True)]


def write_plots(data: HandData, out_dir: Path | str, *, joint: str | None = None,
                dpi: int = 100) -> list[Path]:
    """Write fig7a..fig7d for one joint and overview.png; return the paths written.

    Panels whose data is missing are skipped (their topics are listed in the analysis
    problems).
    """
    plt = _pyplot()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    name = pick_joint(data, joint)
    t0 = data.t0_ns
    if name is not None:
        js = data.joint_states.get(name)
        ms = data.motor_states.get(name)
        ctl = data.controller.get(name)
        ref = data.reference.get(name)
        t_s = (js.t_ns - t0) / 1e9 if js is not None else None
        theta_deg = np.rad2deg(js.position) if js is not None else None
        motor_deg = (np.rad2deg(hold(js.t_ns, ms.t_ns, ms.position))
                     if js is not None and ms is not None else None)
        if ctl is not None and js is not None:
            ref_deg = np.rad2deg(hold(js.t_ns, ctl.t_ns, ctl.theta_d_rad))
            ref_label = 'reference θ_d'
        elif ref is not None and js is not None:
            ref_deg = np.rad2deg(hold(js.t_ns, ref.t_ns, ref.position_rad))
            ref_label = 'reference target'
        else:
            ref_deg, ref_label = None, ''

        if theta_deg is not None and motor_deg is not None:
            fig, ax = plt.subplots(figsize=(6, 5))
            step = max(1, -(-motor_deg.size // MAX_POINTS))
            ax.plot(motor_deg[::step], theta_deg[::step], lw=0.8)
            ax.set_xlabel('motor angle (Hall, as joint angle) [deg]')
            ax.set_ylabel('joint angle (PSD) [deg]')
            ax.set_title(f'(a) hysteresis, {name}')
            ax.grid(True, alpha=0.3)
            written.append(_save(fig, out / 'fig7a_hysteresis.png', dpi))

        if t_s is not None and theta_deg is not None:
            fig, ax = plt.subplots(figsize=(8, 4.5))
            if motor_deg is not None:
                ax.plot(*_thin(t_s, motor_deg), lw=0.8, label='motor angle')
            ax.plot(*_thin(t_s, theta_deg), lw=0.8, label='joint angle')
            if ref_deg is not None:
                ax.plot(*_thin(t_s, ref_deg), lw=0.8, ls='--', label=ref_label)
            ax.set_xlabel('time [s]')
            ax.set_ylabel('angle [deg]')
            ax.set_title(f'(b) position, {name}')
            ax.legend(loc='best')
            ax.grid(True, alpha=0.3)
            written.append(_save(fig, out / 'fig7b_position.png', dpi))

        if js is not None and t_s is not None and theta_deg is not None:
            fig, ax = plt.subplots(figsize=(8, 4.5))
            ax.plot(*_thin(t_s, js.effort * NMM_PER_NM), lw=0.8, label='joint torque τ')
            if ctl is not None:
                tau_d = hold(js.t_ns, ctl.t_ns, ctl.tau_d_nm) * NMM_PER_NM
                ax.plot(*_thin(t_s, tau_d), lw=0.8, ls='--', label='desired torque τ_d')
            ax.set_xlabel('time [s]')
            ax.set_ylabel('torque [N·mm]')
            ax.set_title(f'(c) torque, {name}')
            ax.legend(loc='best')
            ax.grid(True, alpha=0.3)
            written.append(_save(fig, out / 'fig7c_torque.png', dpi))

            fig, ax = plt.subplots(figsize=(8, 4.5))
            ax.plot(*_thin(t_s, theta_deg), lw=0.8, color='C0', label='joint angle')
            if ref_deg is not None:
                ax.plot(*_thin(t_s, ref_deg), lw=0.8, ls='--', color='C2', label=ref_label)
            ax.set_xlabel('time [s]')
            ax.set_ylabel('angle [deg]')
            twin = ax.twinx()
            twin.plot(*_thin(t_s, js.effort * NMM_PER_NM), lw=0.8, color='C3',
                      label='joint torque')
            twin.set_ylabel('torque [N·mm]')
            if ctl is not None:
                ctl_t_s = (ctl.t_ns - t0) / 1e9
                for k, (a, b) in enumerate(_contact_spans(ctl_t_s, ctl.mode)):
                    ax.axvspan(a, b, color='0.85', zorder=0,
                               label='contact mode' if k == 0 else None)
            lines = ax.get_legend_handles_labels()
            more = twin.get_legend_handles_labels()
            ax.legend(lines[0] + more[0], lines[1] + more[1], loc='best')
            ax.set_title(f'(d) transition, {name} (shaded: contact mode)')
            ax.grid(True, alpha=0.3)
            written.append(_save(fig, out / 'fig7d_transition.png', dpi))

    joints = [j for j in data.joints if j in data.joint_states]
    if joints:
        columns = 3
        rows = -(-len(joints) // columns)
        fig, axes = plt.subplots(rows, columns, figsize=(4 * columns, 2.6 * rows),
                                 squeeze=False, sharex=True)
        for index, joint_name in enumerate(joints):
            panel: Axes = axes[index // columns][index % columns]
            track = data.joint_states[joint_name]
            t_s = (track.t_ns - t0) / 1e9
            panel.plot(*_thin(t_s, np.rad2deg(track.position)), lw=0.7, label='joint angle')
            ctl = data.controller.get(joint_name)
            if ctl is not None:
                panel.plot(*_thin((ctl.t_ns - t0) / 1e9, np.rad2deg(ctl.theta_d_rad)), lw=0.7,
                        ls='--', label='θ_d')
                for a, b in _contact_spans((ctl.t_ns - t0) / 1e9, ctl.mode):
                    panel.axvspan(a, b, color='0.88', zorder=0)
            panel.set_title(joint_name, fontsize=9)
            panel.set_ylabel('angle [deg]', fontsize=8)
            panel.tick_params(labelsize=7)
            panel.grid(True, alpha=0.3)
        for index in range(len(joints), rows * columns):
            axes[index // columns][index % columns].axis('off')
        for panel in axes[-1]:
            panel.set_xlabel('time [s]', fontsize=8)
        axes[0][0].legend(fontsize=7, loc='best')
        fig.suptitle('all joints: angle and reference (shaded: contact mode)')
        written.append(_save(fig, out / 'overview.png', dpi))
    return written


def _save(fig: object, path: Path, dpi: int) -> Path:
    plt = _pyplot()
    fig.tight_layout()  # type: ignore[attr-defined]
    fig.savefig(path, dpi=dpi)  # type: ignore[attr-defined]
    plt.close(fig)
    return path
