"""Sliding mode gain design, eqs (13)-(18): hand-computed gains, the conditions, and the
sliding condition s·ds/dt < 0 checked on the paper's model over the whole parameter box."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from dlr_hand_control.control import (
    Interval,
    MotorModel,
    PlantBounds,
    ReferenceBounds,
    check_conditions,
    default_plant_bounds,
    design_smc,
)
from dlr_hand_control.control.smc import MotorReference, SmcGains, smc_current
from dlr_hand_control.errors import DesignError

# Table 1 by hand: a1 = B R/(J L) = 4.7963e6 1/s², a2 = B/J + R/L = 685.19 + 7000 = 7685.19 1/s,
# b = K_I R/(J L) = 3.8889e8 A⁻¹·rad/s³.
A1, A2, B = 4796296.296296, 7685.185185185, 388888888.888889
C1, C2 = 22500.0, 300.0
G = 1.05 * 323.0


def _point_bounds(**disturbances: Interval) -> PlantBounds:
    motor = MotorModel()
    point = {name: Interval(getattr(motor, name), getattr(motor, name)) for name in (
        'inertia_kg_m2', 'damping_nm_s_per_rad', 'torque_constant_nm_per_a', 'resistance_ohm',
        'inductance_h')}
    zero = Interval(0.0, 0.0)
    return PlantBounds(nominal=motor, friction_nm=disturbances.get('friction', zero),
                       gravity_nm=disturbances.get('gravity', zero),
                       load_torque_nm=disturbances.get('load', zero), **point)


def test_gains_of_the_nominal_plant_equal_the_hand_computed_values():
    design = design_smc(_point_bounds(), ReferenceBounds(), C1, C2)
    # ψ1 = c1 (a2 - c2)/b = 22500·7385.19/3.8889e8; ψ2 = (c1 - a1 - c2 (c2 - a2))/b.
    assert design.alpha1_a_per_rad == pytest.approx(0.4272857, rel=1e-6)
    assert design.beta1_a_per_rad == pytest.approx(0.4272857, rel=1e-6)
    assert design.alpha2_a_s_per_rad == pytest.approx(-0.00657833, rel=1e-5)
    assert design.beta2_a_s_per_rad == pytest.approx(design.alpha2_a_s_per_rad, rel=1e-12)
    # A point box has no spread: with u_eq the dither covers nothing but the (zero) disturbance.
    assert design.d_a == pytest.approx(0.0, abs=1e-15)
    assert design.ueq_velocity_a_s_per_rad == pytest.approx(1.11e-4 / 9.0e-3, rel=1e-12)
    assert design.hitting_margin_per_s == pytest.approx(A2 - C2, rel=1e-9)
    assert design.stability_margin_per_s == pytest.approx(0.0, abs=1e-9)


def test_dither_without_equivalent_control_is_eq_13_at_the_reference_bounds():
    bounds = _point_bounds(friction=Interval(-2e-5, 2e-5), gravity=Interval(-5e-3, 5e-3),
                           load=Interval(-2e-2, 2e-2))
    reference = ReferenceBounds(velocity_rad_s=1.0, acceleration_rad_s2=20.0, jerk_rad_s3=800.0)
    design = design_smc(bounds, reference, C1, C2, equivalent_control=False)
    # (13): d > (T_f + T_g/g + τ_L/g)/K_I + J L/(K_I R)·(a1 r2 + dr3/dt + a2 r3), motor side.
    disturbance = (2e-5 + 0.025 / G) / 9.0e-3
    r2, r3, jerk = G * 1.0, G * 20.0, G * 800.0
    expected = disturbance + 1.62e-10 / 6.3e-2 * (A1 * r2 + jerk + A2 * r3)
    assert design.d_a == pytest.approx(expected, rel=1e-9)
    assert design.d_a == pytest.approx(4.328005, rel=1e-6)
    assert design.ueq_velocity_a_s_per_rad == 0.0


def test_equivalent_control_leaves_d_only_the_spread_of_the_bounds():
    bounds = default_plant_bounds()
    with_ueq = design_smc(bounds, ReferenceBounds(), C1, C2)
    without = design_smc(bounds, ReferenceBounds(), C1, C2, equivalent_control=False)
    # B_m ±2 % and K_I ±1 % put B_m/K_I within [0.98/1.01, 1.02/0.99] of 0.012333 A·s/rad.
    spread = 1.11e-4 / 9.0e-3 * (1.02 / 0.99 - 1.0)
    assert with_ueq.d_velocity_a_s_per_rad == pytest.approx(spread, rel=1e-9)
    assert with_ueq.d_a < 0.05 * without.d_a
    # α >= β whenever the box has width.
    assert with_ueq.alpha1_a_per_rad > with_ueq.beta1_a_per_rad
    assert with_ueq.alpha2_a_s_per_rad > with_ueq.beta2_a_s_per_rad


@pytest.mark.parametrize(('c1', 'c2', 'condition'), [
    (22500.0, 299.0, r'\(17\) c2 >= 2·sqrt\(c1\) violated: c2 = 299 1/s < 2·sqrt\(c1\) = 300'),
    (1.0e4, -5.0, r'\(17\) requires c1, c2 >= 0'),
    (0.0, 10.0, r'\(17\) requires c1, c2 >= 0, and c1 > 0'),
    (1.0e6, 7000.0, r'\(18\) c2 < B_m/J_m \+ R_m/L_m violated: c2 = 7000 1/s >= 6337.7'),
])
def test_designs_violating_17_or_18_are_rejected_naming_the_condition(c1, c2, condition):
    with pytest.raises(DesignError, match=condition):
        design_smc(default_plant_bounds(), ReferenceBounds(), c1, c2)


def test_hitting_condition_uses_the_worst_corner_of_the_box():
    bounds = default_plant_bounds()
    _, margin, min_a2 = check_conditions(C1, C2, bounds)
    # Smallest a2: largest J_m (1.1·J), smallest B_m (0.98·B), smallest R_m, largest L_m.
    expected = 0.98 * 1.11e-4 / (1.1 * 1.62e-7) + 6.3 / 1.1e-3
    assert min_a2 == pytest.approx(expected, rel=1e-6)
    assert margin == pytest.approx(expected - C2, rel=1e-6)
    # Just below that limit passes (17) and (18); at it, (18) fails.
    check_conditions(min_a2**2 / 4.0 * 0.99, min_a2 * 0.999, bounds)
    with pytest.raises(DesignError, match=r'\(18\)'):
        check_conditions(1.0, min_a2, bounds)


def _motor_terms(j, b_m, k, r, ind):
    return b_m * r / (j * ind), b_m / j + r / ind, k * r / (j * ind)


def test_sliding_condition_holds_for_random_plants_inside_the_bounds():
    """s·ds/dt < 0 with ds/dt of the paper's model (8) for plants, states, references and
    disturbances drawn inside the design's bounds: the derivation of (13)-(15) checked."""
    rng = np.random.default_rng(3)
    bounds = default_plant_bounds()
    reference = ReferenceBounds()
    design = design_smc(bounds, reference, C1, C2)
    gains = SmcGains.from_designs([design], boundary_layer_rad_s2=[0.0], scheduled=[True])
    count = 20000

    def draw(interval: Interval) -> np.ndarray:
        return rng.uniform(interval.lower, interval.upper, count)

    j, b_m, k = draw(bounds.inertia_kg_m2), draw(bounds.damping_nm_s_per_rad), draw(
        bounds.torque_constant_nm_per_a)
    r, ind = draw(bounds.resistance_ohm), draw(bounds.inductance_h)
    a1, a2, b = _motor_terms(j, b_m, k, r, ind)
    disturbance = draw(bounds.disturbance_nm)
    # Joint-side reference and errors; the law works on g times them (motor shaft).
    r2j = rng.uniform(-1.0, 1.0, count) * reference.velocity_rad_s
    r3j = rng.uniform(-1.0, 1.0, count) * reference.acceleration_rad_s2
    jerkj = rng.uniform(-1.0, 1.0, count) * reference.jerk_rad_s3
    e1 = rng.normal(0.0, 0.05, count)
    e2 = rng.normal(0.0, 5.0, count)
    s = rng.normal(0.0, 1.0, count) * np.abs(rng.normal(0.0, 100.0, count))
    e3 = s - C1 * e1 - C2 * e2
    # Measured state that produces these errors against the reference.
    q_m = -e1 / G
    w_m = (G * r2j - e2) / G
    acc = (G * r3j - e3) / G
    out = smc_current(gains, MotorReference(np.zeros(count), r2j, r3j, jerkj), q_m, w_m, acc)
    np.testing.assert_allclose(out.surface, s, rtol=1e-9, atol=1e-6)
    u = out.current_a
    r2, r3, jerk = G * r2j, G * r3j, G * jerkj
    forcing = jerk + a1 * r2 + a2 * r3 + r / (j * ind) * disturbance
    s_dot = ((C2 - a2) * s - C1 * (C2 - a2) * e1 + (C1 - C2 * (C2 - a2) - a1) * e2
             + forcing - b * u)
    assert np.all(s * s_dot < 0.0)


def test_the_paper_printed_alpha_with_k_i_over_j_m_would_break_the_sliding_condition():
    """The misprint of the α formulas (K_I/J_m where R_m/L_m belongs) is not harmless: as β1
    (taken where e1·s < 0) it is far too large and drives s away from the surface."""
    design = design_smc(_point_bounds(), ReferenceBounds(), C1, C2)
    jl_over_kr = 1.62e-10 / 6.3e-2
    misprinted = jl_over_kr * (-C1 * C2 + C1 * (1.11e-4 / 1.62e-7 + 9.0e-3 / 1.62e-7))
    assert misprinted == pytest.approx(3.23657, rel=1e-5)
    assert misprinted > 7.0 * design.beta1_a_per_rad
    # e2 = 0, e1·s < 0: ds/dt = (c2 - a2)·s + [c1 (a2 - c2) - b ψ1]·e1 with ψ1 = β1.
    s, e1 = 1.0, -1.0e-3
    for beta1, sign in ((design.beta1_a_per_rad, -1.0), (misprinted, 1.0)):
        s_dot = (C2 - A2) * s + (C1 * (A2 - C2) - B * beta1) * e1
        assert np.sign(s * s_dot) == sign


def test_nominal_outside_its_bounds_is_a_config_error_naming_the_key():
    bounds = default_plant_bounds()
    with pytest.raises(ValueError, match=r'bounds.damping_nm_s_per_rad = \[0.0002, 0.0003\] '
                                         r'must contain the nominal motor.damping'):
        dataclasses.replace(bounds, damping_nm_s_per_rad=Interval(2e-4, 3e-4))
