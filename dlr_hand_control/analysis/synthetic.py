"""Synthetic hand recordings with known metrics, for tests and benchmarks (ROS-free).

Every joint follows the same script (times in s from the start):

* free motion: the reference target steps from 0 to ``step_deg`` at ``step_t_s``; the joint
  answers as a first-order lag with time constant ``lag_s`` (no overshoot; it enters the
  ±band and stays there ``lag_s·ln(step/band)`` after the step);
* contact from ``contact_t_s`` for ``contact_s``: θ_d oscillates around the step target and the
  joint lags it, the measured torque is exactly τ = K·(θ_d − θ) + B·(θ̇_d − θ̇) (plus optional
  Gaussian noise), τ_d the same law with K_d, B_d;
* the current command u sits at +``current_limit_a`` during ``saturation_s`` inside the contact
  phase and is small otherwise; s is a sine of ``s_frequency_hz`` (2 sign changes per period).

The topics and encodings are those of docs/bags.md; all stamps are the sample times.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from dlr_hand_control.bag.writer import BagWriter, WriterOptions
from dlr_hand_control.controller_state import pack_state, state_names
from dlr_hand_sim.plant.joints import DIP_NAMES, JOINT_NAMES

from .cdr import encode_joint_states, encode_trajectories

if TYPE_CHECKING:
    from collections.abc import Callable, Sequence
    from pathlib import Path

T0_NS = 1_700_000_000_000_000_000


@dataclass(frozen=True)
class SyntheticSpec:
    """The script of a synthetic recording (SI units unless named otherwise)."""

    duration_s: float = 4.0
    rate_hz: float = 1000.0
    reference_rate_hz: float = 100.0
    joints: tuple[str, ...] = JOINT_NAMES
    step_deg: float = 20.0
    step_t_s: float = 0.5
    lag_s: float = 0.05
    contact_t_s: float = 2.0
    contact_s: float = 1.5
    k_nm_per_rad: float = 0.8
    b_nm_s_per_rad: float = 0.02
    kd_nm_per_rad: float = 0.57
    bd_nm_s_per_rad: float = 0.006
    oscillation_deg: float = 3.0
    oscillation_hz: float = 2.0
    torque_noise_nm: float = 0.0
    current_limit_a: float = 1.5
    saturation_s: float = 0.25
    s_frequency_hz: float = 5.0
    glove: bool = True
    seed: int = 1
    joint_offsets_deg: tuple[float, ...] = field(default_factory=tuple)
    """Optional per-joint offset added to every angle (to tell joints apart in plots)."""


class SyntheticTruth(NamedTuple):
    """The values an analysis must find (per joint, identical for all joints)."""

    settling_time_s: float
    """Time from the step into ±``band_deg`` for good, of the first-order lag."""
    band_deg: float
    overshoot_deg: float
    free_rms_deg: float
    """RMS of θ_d − θ over the free-mode samples (computed from the written samples)."""
    mode_switch_times_s: tuple[float, ...]
    saturation_time_s: float
    s_sign_changes_per_s: float
    k_nmm_per_rad: float
    b_nmm_s_per_rad: float
    kd_nmm_per_rad: float
    bd_nmm_s_per_rad: float
    messages: dict[str, int]


def synthetic_signals(spec: SyntheticSpec) -> dict[str, np.ndarray]:
    """The per-sample signals of one joint (rad, rad/s, N·m, A) on the 1/rate grid."""
    n = round(spec.duration_s * spec.rate_hz)
    t = np.arange(n) / spec.rate_hz
    step = np.deg2rad(spec.step_deg)
    after = t >= spec.step_t_s
    lag_t = np.where(after, t - spec.step_t_s, 0.0)
    theta_free = np.where(after, step * (1.0 - np.exp(-lag_t / spec.lag_s)), 0.0)
    theta_dot_free = np.where(after, step / spec.lag_s * np.exp(-lag_t / spec.lag_s), 0.0)
    target = np.where(after, step, 0.0)
    contact = (t >= spec.contact_t_s) & (t < spec.contact_t_s + spec.contact_s)
    w = 2 * np.pi * spec.oscillation_hz
    amp = np.deg2rad(spec.oscillation_deg)
    tc = t - spec.contact_t_s
    theta_d = target.copy()
    theta_dot_d = np.zeros(n)
    theta = theta_free.copy()
    theta_dot = theta_dot_free.copy()
    # In contact the joint follows θ_d with a smaller amplitude and a phase lag, so that
    # θ_d − θ and its derivative vary independently (the fit is well posed).
    theta_d[contact] = step + amp * np.sin(w * tc[contact])
    theta_dot_d[contact] = amp * w * np.cos(w * tc[contact])
    theta[contact] = step + 0.4 * amp * np.sin(w * tc[contact] - 0.6)
    theta_dot[contact] = 0.4 * amp * w * np.cos(w * tc[contact] - 0.6)
    rng = np.random.default_rng(spec.seed)
    tau = np.zeros(n)
    tau[contact] = (spec.k_nm_per_rad * (theta_d - theta)[contact]
                    + spec.b_nm_s_per_rad * (theta_dot_d - theta_dot)[contact])
    if spec.torque_noise_nm:
        tau = tau + rng.normal(0.0, spec.torque_noise_nm, n)
    tau_d = np.zeros(n)
    tau_d[contact] = (spec.kd_nm_per_rad * (theta_d - theta)[contact]
                      + spec.bd_nm_s_per_rad * (theta_dot_d - theta_dot)[contact])
    u = 0.1 * np.sin(2 * np.pi * 1.3 * t)
    saturated = (t >= spec.contact_t_s + 0.5) & (t < spec.contact_t_s + 0.5 + spec.saturation_s)
    u[saturated] = spec.current_limit_a
    s = np.sin(2 * np.pi * spec.s_frequency_hz * t + 0.1)
    return {
        't': t, 'target': target, 'theta': theta, 'theta_dot': theta_dot,
        'theta_d': theta_d, 'theta_dot_d': theta_dot_d, 'tau': tau, 'tau_d': tau_d,
        'u': u, 's': s, 'mode': contact.astype(np.float64), 'saturated': saturated,
    }


def synthetic_truth(spec: SyntheticSpec, band_deg: float = 0.2) -> SyntheticTruth:
    """The metrics of :func:`write_synthetic_bag`'s recording, from the script's formulas."""
    sig = synthetic_signals(spec)
    dt = 1.0 / spec.rate_hz
    # First-order lag: |θ − step| = step·exp(−t/lag) ≤ band  <=>  t ≥ lag·ln(step/band);
    # the analysis reports the first sample at or after that time.
    settle = spec.lag_s * np.log(spec.step_deg / band_deg)
    settle = np.ceil(settle / dt - 1e-9) * dt
    free = sig['mode'] == 0
    err = np.rad2deg(sig['theta_d'] - sig['theta'])[free]
    n = sig['t'].size
    span = sig['t'][-1] - sig['t'][0]
    messages = {'/hand/joint_states': n, '/hand/motor_states': n,
                '/hand/motor_current_command': n, '/hand/controller/state': n,
                '/hand/reference': len(_reference_times(spec))}
    if spec.glove:
        messages['/glove/joint_states'] = n
    end = spec.contact_t_s + spec.contact_s
    return SyntheticTruth(
        settling_time_s=float(settle),
        band_deg=band_deg,
        overshoot_deg=0.0,
        free_rms_deg=float(np.sqrt(np.mean(err ** 2))),
        mode_switch_times_s=(spec.contact_t_s, end) if end < spec.duration_s else (
            spec.contact_t_s,),
        saturation_time_s=float(np.count_nonzero(sig['saturated']) * dt),
        s_sign_changes_per_s=float(_sign_changes(sig['s']) / span),
        k_nmm_per_rad=spec.k_nm_per_rad * 1000.0,
        b_nmm_s_per_rad=spec.b_nm_s_per_rad * 1000.0,
        kd_nmm_per_rad=spec.kd_nm_per_rad * 1000.0,
        bd_nmm_s_per_rad=spec.bd_nm_s_per_rad * 1000.0,
        messages=messages,
    )


def _sign_changes(values: np.ndarray) -> int:
    signs = np.sign(values)
    signs = signs[signs != 0]
    return int(np.count_nonzero(signs[1:] != signs[:-1]))


def _reference_times(spec: SyntheticSpec) -> np.ndarray:
    return np.arange(0.0, spec.duration_s, 1.0 / spec.reference_rate_hz)


def write_synthetic_bag(
    path: Path | str,
    spec: SyntheticSpec | None = None,
    *,
    options: WriterOptions | None = None,
    topics: Sequence[str] | None = None,
    progress: Callable[[int, int], None] | None = None,
    batch: int = 5000,
) -> SyntheticTruth:
    """Write the synthetic recording as a rosbag2/MCAP bag; return its known metrics.

    Args:
        path: Bag directory to create.
        spec: The script (default :class:`SyntheticSpec`).
        options: Writer options (default: the recorder's, without fsync).
        topics: Write only these topics (to test missing ones).
        progress: Called with (samples written, samples total).
        batch: Samples encoded at once (bounds memory on long recordings).
    """
    spec = spec or SyntheticSpec()
    sig = synthetic_signals(spec)
    joints = spec.joints
    count = len(joints)
    offsets = np.deg2rad(np.asarray(spec.joint_offsets_deg or (0.0,) * count))
    ref_t = _reference_times(spec)
    stamps = T0_NS + np.round(sig['t'] * 1e9).astype(np.int64)
    ref_stamps = T0_NS + np.round(ref_t * 1e9).astype(np.int64)
    ref_index = np.clip(np.round(ref_t * spec.rate_hz).astype(np.int64), 0, sig['t'].size - 1)
    dips = [d for d, pip in zip(DIP_NAMES, (f'{f}_pip' for f in
                                            ('thumb', 'index', 'middle', 'ring')), strict=True)
            if pip in joints]
    js_names = [*joints, *dips]
    ctl_names = state_names(joints)
    wanted = set(topics) if topics is not None else None
    options = options or WriterOptions(fsync=False)
    with BagWriter(path, options=options,
                   custom_data={'synthetic': 'dlr_hand_control.analysis.synthetic',
                                'current_limit_a': str(spec.current_limit_a)}) as writer:

        def add(name: str, msgtype: str) -> int | None:
            if wanted is not None and name not in wanted:
                return None
            return writer.add_topic(name, msgtype).id

        h_js = add('/hand/joint_states', 'sensor_msgs/msg/JointState')
        h_ms = add('/hand/motor_states', 'sensor_msgs/msg/JointState')
        h_cmd = add('/hand/motor_current_command', 'sensor_msgs/msg/JointState')
        h_ctl = add('/hand/controller/state', 'sensor_msgs/msg/JointState')
        h_ref = add('/hand/reference', 'trajectory_msgs/msg/JointTrajectory')
        h_glove = add('/glove/joint_states', 'sensor_msgs/msg/JointState') if spec.glove else None
        total = sig['t'].size
        ref_done = 0
        for start in range(0, total, batch):
            stop = min(total, start + batch)
            rows = slice(start, stop)
            k = stop - start

            def col(name: str, rows: slice = rows, k: int = k) -> np.ndarray:
                return np.repeat(sig[name][rows, None], count, axis=1)

            theta = col('theta') + offsets
            per_message: list[tuple[int, list[bytes], np.ndarray]] = []
            if h_js is not None:
                pos = np.concatenate([theta, np.repeat(sig['theta'][rows, None], len(dips),
                                                       axis=1)], axis=1)
                vel = np.concatenate([col('theta_dot'), np.zeros((k, len(dips)))], axis=1)
                eff = np.concatenate([col('tau'), np.zeros((k, len(dips)))], axis=1)
                per_message.append((h_js, encode_joint_states(js_names, stamps[rows], pos, vel,
                                                              eff), stamps[rows]))
            if h_ms is not None:
                motor = theta + np.deg2rad(1.0) * np.tanh(col('theta_dot') * 0.2)
                per_message.append((h_ms, encode_joint_states(
                    joints, stamps[rows], motor, col('theta_dot'), col('u')), stamps[rows]))
            if h_cmd is not None:
                per_message.append((h_cmd, encode_joint_states(
                    joints, stamps[rows], None, None, col('u')), stamps[rows]))
            if h_ctl is not None:
                values = np.stack([pack_state(sig['mode'][i].repeat(count),
                                              sig['theta_d'][i] + offsets,
                                              sig['theta_dot_d'][i].repeat(count),
                                              sig['tau_d'][i].repeat(count),
                                              sig['s'][i].repeat(count),
                                              sig['u'][i].repeat(count))
                                   for i in range(start, stop)])
                per_message.append((h_ctl, encode_joint_states(ctl_names, stamps[rows], values),
                                    stamps[rows]))
            if h_glove is not None:
                per_message.append((h_glove, encode_joint_states(
                    joints, stamps[rows], theta, None, None), stamps[rows]))
            ref_rows = np.flatnonzero((ref_index >= start) & (ref_index < stop))
            ref_payloads: list[bytes] = []
            if h_ref is not None and ref_rows.size:
                targets = np.repeat(sig['target'][ref_index[ref_rows], None], count, axis=1)
                ref_payloads = encode_trajectories(
                    joints, ref_stamps[ref_rows], targets + offsets, np.zeros_like(targets),
                    np.zeros_like(targets), None,
                    np.full(ref_rows.size, 10_000_000, dtype=np.int64))
            ref_cursor = 0
            for i in range(k):
                now = int(stamps[start + i])
                while (ref_cursor < len(ref_payloads)
                       and ref_stamps[ref_rows[ref_cursor]] <= now):
                    assert h_ref is not None
                    writer.write(h_ref, int(ref_stamps[ref_rows[ref_cursor]]),
                                 ref_payloads[ref_cursor])
                    ref_cursor += 1
                    ref_done += 1
                for handle, payloads, _ in per_message:
                    writer.write(handle, now, payloads[i])
            if progress is not None:
                progress(stop, total)
    truth = synthetic_truth(spec)
    if wanted is not None:
        messages = {t: c for t, c in truth.messages.items() if t in wanted}
        truth = truth._replace(messages=messages)
    return truth
