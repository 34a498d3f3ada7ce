"""The per-cycle laws against hand-computed values: sliding mode, acceleration estimate,
impedance with PI and anti-windup, dynamic reference."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from dlr_hand_control.control.arrays import low_pass_coefficient
from dlr_hand_control.control.dynref import (
    DynamicReferenceArrays,
    aligned_correction,
    update_correction,
)
from dlr_hand_control.control.impedance import (
    ImpedanceGains,
    ImpedanceInput,
    impedance_current,
    update_integrator,
)
from dlr_hand_control.control.smc import (
    MotorReference,
    SmcGains,
    estimate_acceleration,
    smc_current,
)


def _a(*values: float) -> np.ndarray:
    return np.array(values, dtype=np.float64)


def _smc_gains(**changes: np.ndarray) -> SmcGains:
    """Round numbers so the expected currents can be worked out by hand (g = 2)."""
    four = np.ones(4)
    gains = SmcGains(
        gear_ratio=2.0 * four, c1=100.0 * four, c2=20.0 * four,
        alpha1=3.0 * four, beta1=1.0 * four, alpha2=0.5 * four, beta2=0.25 * four,
        d_constant=0.1 * four, d_velocity=0.01 * four, d_acceleration=0.0 * four,
        d_jerk=0.0 * four, scheduled=four.copy(),
        ueq_velocity=0.2 * four, ueq_acceleration=0.001 * four, ueq_jerk=0.0 * four,
        ueq_disturbance=0.05 * four, boundary_layer=0.0 * four)
    return dataclasses.replace(gains, **changes)


def test_sliding_mode_law_picks_alpha_or_beta_by_the_sign_of_e_i_s():
    gains = _smc_gains()
    # Joint-side reference 0.1 rad at 1 rad/s, 2 rad/s²; four measured states.
    reference = MotorReference(_a(0.1, 0.1, 0.1, 0.1), _a(1, 1, 1, 1), _a(2, 2, 2, 2),
                               _a(0, 0, 0, 0))
    q_m = _a(0.09, 0.11, 0.09, 0.09)
    w_m = _a(0.9, 1.1, 1.1, 1.025)
    acc = _a(2.0, 2.0, 2.0, 2.0)
    out = smc_current(gains, reference, q_m, w_m, acc)
    # e = g·(r - x): e1 = ±0.02, e2 = ±0.2, e3 = 0; s = 100·e1 + 20·e2.
    e1 = _a(0.02, -0.02, 0.02, 0.02)
    e2 = _a(0.2, -0.2, -0.2, -0.05)
    s = 100 * e1 + 20 * e2
    np.testing.assert_allclose(out.surface, s, atol=1e-12)
    np.testing.assert_allclose(out.surface, [6.0, -6.0, -2.0, 1.0], atol=1e-12)
    # Joints 0, 1: e1·s > 0 and e2·s > 0 → α1, α2; joint 2: e1·s < 0 → β1, e2·s > 0 → α2;
    # joint 3: e1·s > 0 → α1, e2·s < 0 → β2.
    psi1 = _a(3.0, 3.0, 1.0, 3.0)
    psi2 = _a(0.5, 0.5, 0.5, 0.25)
    # d = 0.1 + 0.01·|g·r2| = 0.12; u_eq = 0.2·2 + 0.001·4 + 0.05 = 0.454.
    expected = psi1 * e1 + psi2 * e2 + 0.12 * np.sign(s) + 0.454
    np.testing.assert_allclose(out.current_a, expected, atol=1e-12)
    np.testing.assert_allclose(out.current_a, [0.734, 0.174, 0.254, 0.6215], atol=1e-12)


def test_sliding_mode_boundary_layer_replaces_sgn_by_saturation():
    gains = _smc_gains(boundary_layer=np.full(4, 4.0), ueq_velocity=np.zeros(4),
                       ueq_acceleration=np.zeros(4), ueq_disturbance=np.zeros(4),
                       d_velocity=np.zeros(4))
    reference = MotorReference(np.zeros(4), np.zeros(4), np.zeros(4), np.zeros(4))
    # e1 = g·(0 - q) with e2 = e3 = 0: s = 100·e1 = 1, 2, 8, -8 → sat(s/4) = .25, .5, 1, -1.
    q_m = -_a(0.005, 0.01, 0.04, -0.04)
    out = smc_current(gains, reference, q_m, np.zeros(4), np.zeros(4))
    e1 = -2.0 * q_m
    np.testing.assert_allclose(out.current_a, 3.0 * e1 + 0.1 * _a(0.25, 0.5, 1.0, -1.0),
                               atol=1e-12)


def test_worst_case_dither_does_not_follow_the_reference():
    gains = _smc_gains(scheduled=np.zeros(4), d_constant=np.full(4, 0.3))
    reference = MotorReference(np.zeros(4), _a(0, 1, 10, 100), np.zeros(4), np.zeros(4))
    out = smc_current(gains, reference, np.full(4, -1e-3), reference.velocity_rad_s,
                      np.zeros(4))
    without_dither = 3.0 * 2e-3 + 0.2 * 2.0 * reference.velocity_rad_s + 0.05
    np.testing.assert_allclose(out.current_a - without_dither, 0.3, atol=1e-12)


def test_acceleration_estimate_is_a_filtered_difference():
    dt = 1e-3
    k = low_pass_coefficient(dt, np.array([2e-3]))
    assert k[0] == pytest.approx(1.0 - np.exp(-0.5))
    assert low_pass_coefficient(dt, np.array([0.0]))[0] == 1.0
    # Constant 50 rad/s²: raw differences are exactly 50, the filter converges to it.
    estimate = np.zeros(1)
    for step in range(40):
        estimate = estimate_acceleration(np.array([50.0 * (step + 1) * dt]),
                                         np.array([50.0 * step * dt]), estimate, dt, k)
    assert estimate[0] == pytest.approx(50.0, rel=1e-6)
    # The first sample after a step of 0.1 rad/s: raw 100 rad/s², weighted by k.
    first = estimate_acceleration(np.array([0.1]), np.array([0.0]), np.zeros(1), dt, k)
    assert first[0] == pytest.approx(100.0 * k[0])


def _impedance_gains(**changes: float) -> ImpedanceGains:
    values = {
        'stiffness_nm_per_rad': 0.57, 'damping_nm_s_per_rad': 6.0, 'inertia_kg_m2': 0.0,
        'desired_velocity_weight': 0.0, 'kp_a_per_nm': 300.0, 'ki_a_per_nm_s': 6000.0,
        'integrator_limit_a': 0.05, 'antiwindup_gain_per_s': 200.0,
        'reflected_inertia_kg_m2': 0.0186, 'reflected_damping_nm_s_per_rad': 10.0,
        'reflected_friction_nm': 0.0, 'friction_velocity_rad_s': 0.01,
        'torque_per_amp_nm_per_a': 3.0,
    }
    values.update(changes)
    return ImpedanceGains(**{name: np.array([value]) for name, value in values.items()})


def _impedance_input(**changes: float) -> ImpedanceInput:
    values = {
        'target_rad': 0.30, 'target_velocity_rad_s': 0.5, 'target_acceleration_rad_s2': 2.0,
        'effort_nm': 0.0, 'joint_angle_rad': 0.26, 'joint_velocity_rad_s': 0.01,
        'joint_acceleration_rad_s2': 0.0, 'joint_torque_nm': 0.02,
        'motor_velocity_rad_s': 0.05,
    }
    values.update(changes)
    return ImpedanceInput(**{name: np.array([value]) for name, value in values.items()})


def test_impedance_desired_torque_error_and_current_by_hand():
    out = impedance_current(_impedance_gains(), _impedance_input(), np.array([0.01]))
    # τ_d = 6·(0·0.5 - 0.01) + 0.57·0.04 = -0.06 + 0.0228 = -0.0372 N·m (w = 0: no θ̇_d).
    assert out.desired_torque_nm[0] == pytest.approx(-0.0372)
    assert out.torque_error_nm[0] == pytest.approx(-0.0572)
    # i = (0.0186·2 + 10·0.05 + τ_d)/3 + 300·τ_e + 0.01.
    expected = (0.0372 + 0.5 - 0.0372) / 3.0 + 300.0 * -0.0572 + 0.01
    assert out.current_a[0] == pytest.approx(expected)


def test_impedance_with_full_velocity_weight_and_inertia_is_eq_21():
    gains = _impedance_gains(desired_velocity_weight=1.0, inertia_kg_m2=0.001)
    signals = _impedance_input(joint_acceleration_rad_s2=0.5, effort_nm=-0.01)
    out = impedance_current(gains, signals, np.zeros(1))
    # τ_d = J_d(θ̈_d - θ̈) + B_d(θ̇_d - θ̇) + K_d(θ_d - θ) + τ_ff.
    expected = 0.001 * 1.5 + 6.0 * 0.49 + 0.57 * 0.04 - 0.01
    assert out.desired_torque_nm[0] == pytest.approx(expected)


def test_friction_feedforward_follows_the_motor_speed():
    gains = _impedance_gains(reflected_friction_nm=0.0034, reflected_damping_nm_s_per_rad=0.0,
                             reflected_inertia_kg_m2=0.0, kp_a_per_nm=0.0)
    signals = _impedance_input(motor_velocity_rad_s=0.01, joint_torque_nm=0.0,
                               target_rad=0.26, joint_velocity_rad_s=0.0)
    out = impedance_current(gains, signals, np.zeros(1))
    assert out.current_a[0] == pytest.approx(0.0034 * np.tanh(1.0) / 3.0)


def test_integrator_winds_up_no_further_than_its_clamp_and_unwinds_by_back_calculation():
    gains = _impedance_gains()
    integrator = np.zeros(1)
    error = np.array([0.05])     # a torque error the output cannot remove
    for _ in range(2000):        # 2 s
        integrator = update_integrator(gains, integrator, error, np.array([3.0]),
                                       np.array([3.0]), 1e-3)
    assert integrator[0] == pytest.approx(0.05)       # clamped at integrator_limit_a
    # Saturated: the law asks 5.5 A, the limit gives 5 A; back-calculation pulls the
    # integrator by 200·(5 - 5.5)·dt = -0.1 A per cycle against ki·τ_e·dt = +0.06 A.
    one = update_integrator(gains, np.array([0.0]), np.array([0.01]), np.array([5.5]),
                            np.array([5.0]), 1e-3)
    assert one[0] == pytest.approx(1e-3 * (6000.0 * 0.01 + 200.0 * (5.0 - 5.5)))
    assert one[0] < 0.0


def _dynref(enabled: bool = True) -> DynamicReferenceArrays:
    return DynamicReferenceArrays(enabled=np.array([enabled] * 3), gain_per_s=np.full(3, 15.0),
                                  max_rate_rad_s=np.full(3, 0.35),
                                  max_correction_rad=np.full(3, 0.05))


def test_dynamic_reference_integrates_rate_limits_bounds_and_freezes():
    settings = _dynref()
    # Motor-joint offset minus c: 0.001 (slow), 0.1 (rate limited) and -0.1501 (rate limited,
    # negative).
    step = update_correction(settings, _a(0.0, 0.0, -0.0499), _a(0.2, 0.2, 0.0),
                             _a(0.199, 0.1, 0.2), np.array([True, True, True]), 1e-3)
    np.testing.assert_allclose(step.rate_rad_s, [0.015, 0.35, -0.1], atol=1e-9)
    # The third hit the bound -0.05 after 0.1e-3 rad: its effective rate is -0.1 rad/s.
    np.testing.assert_allclose(step.correction_rad, [1.5e-5, 3.5e-4, -0.05], atol=1e-12)
    frozen = update_correction(settings, _a(0.01, 0.01, 0.01), _a(0.2, 0.2, 0.2),
                               _a(0.0, 0.0, 0.0), np.array([False, False, False]), 1e-3)
    np.testing.assert_array_equal(frozen.correction_rad, 0.01)


def test_dynamic_reference_follows_the_transmission_offset_not_the_motor_lag():
    """dc/dt = k·((q_m − θ) − c): with the motor on its reference (q_m = θ_d + c) that is the
    integral of the joint error k·(θ_d − θ); a motor lagging its reference by e_m changes
    nothing (the sliding mode law rejects it), where integrating θ_d − θ would store it."""
    settings = _dynref()
    theta_d, theta, correction = 0.30, 0.29, _a(0.01, 0.01, 0.01)
    on_reference = theta_d + correction          # motor exactly on θ_d + c
    lagging = on_reference - 0.004               # motor 0.004 rad behind its reference
    active = np.ones(3, dtype=bool)
    step = update_correction(settings, correction, on_reference, np.full(3, theta), active, 1e-3)
    np.testing.assert_allclose(step.rate_rad_s, 15.0 * (theta_d - theta), rtol=1e-9)
    step = update_correction(settings, correction, lagging, np.full(3, theta), active, 1e-3)
    # The offset q_m − θ is 0.016 rad: c (0.01) moves towards it, not towards 0.024.
    np.testing.assert_allclose(step.rate_rad_s, 15.0 * (0.016 - 0.01), rtol=1e-9)
    # Held at a fixed offset, c converges to it (67 ms time constant) and stops.
    c = _a(0.0, 0.0, 0.0)
    for _ in range(2000):
        c = update_correction(settings, c, _a(0.5, 0.5, 0.5), _a(0.48, 0.48, 0.48), active,
                              1e-3).correction_rad
    np.testing.assert_allclose(c, 0.02, atol=1e-12)


def test_disabled_dynamic_reference_returns_its_alignment_to_zero_at_the_rate_limit():
    settings = _dynref(enabled=False)
    correction = _a(0.02, -0.0001, 0.0)
    step = update_correction(settings, correction, np.zeros(3), np.full(3, -1.0),
                             np.ones(3, dtype=bool), 1e-3)
    np.testing.assert_allclose(step.correction_rad, [0.02 - 0.35e-3, 0.0, 0.0], atol=1e-15)
    aligned = aligned_correction(settings, _a(0.3, 0.1, 0.0), _a(0.28, 0.2, 0.0))
    np.testing.assert_allclose(aligned, [0.02, -0.05, 0.0])
