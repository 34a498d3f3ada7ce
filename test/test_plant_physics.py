"""Physics of the plant core: rest, limits, electrical time constant, contact, hysteresis,
passivity and convergence. Pure numpy, no ROS."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from dlr_hand_sim.plant import HandPlant, PlantParams, build_plant_params, default_plant_params
from dlr_hand_sim.plant.characterize import (
    electrical_time_constant_s,
    hysteresis_width_rad,
    static_contact,
)
from dlr_hand_sim.plant.joints import JOINT_NAMES

N = len(JOINT_NAMES)
PIP = JOINT_NAMES.index('index_pip')


def _plant(**flat: float) -> HandPlant:
    return HandPlant(build_plant_params(flat))


def _with(params: PlantParams, **changes: object) -> HandPlant:
    return HandPlant(dataclasses.replace(params, **changes))


def _run(plant: HandPlant, state, currents, dt_s=1e-3):
    """Step with a sequence of (n,) current commands; return final state and stacked samples."""
    samples = []
    for command in currents:
        state, measurement = plant.step(state, command, dt_s)
        samples.append(measurement)
    return state, samples


def _series_stiffness(params: PlantParams) -> float:
    trans = params.transmission
    taut = 2.0 * trans.tendon_stiffness_n_per_m[PIP] * trans.pulley_radius_m[PIP] ** 2
    return 1.0 / (1.0 / taut + 1.0 / trans.sensing_joint_stiffness_nm_per_rad[PIP])


def test_rest_without_current_or_gravity_stays_at_rest():
    plant = HandPlant(default_plant_params())
    start = np.radians(np.linspace(-4.0, 25.0, N))
    state = plant.initial_state(start)
    state, samples = _run(plant, state, [np.zeros(N)] * 2000)
    # Exactly at rest: no force acts inside the backlash gap, so nothing may move at all.
    np.testing.assert_array_equal(state.joint_angle_rad, start)
    np.testing.assert_array_equal(state.motor_angle_rad, start)
    assert np.all(samples[-1].joint_torque_nm == 0.0)


def test_long_random_input_stays_finite_and_within_limits():
    params = default_plant_params()
    plant = HandPlant(params).with_environment(upper_obstacle_rad=np.radians(40.0))
    rng = np.random.default_rng(7)
    limit = params.motor.current_limit_a
    state = plant.initial_state()
    currents = rng.uniform(-2.0, 2.0, (5000, N)) * limit  # commands twice beyond the limit
    currents[::97, 3] = np.nan                            # and some garbage the amplifier drops
    max_current = 0.0
    lower, upper = params.link.lower_limit_rad, params.link.upper_limit_rad
    worst_excursion = 0.0
    for command in currents:
        state, m = plant.step(state, command, 1e-3)
        max_current = max(max_current, float(np.max(np.abs(m.motor_current_a) - limit)))
        worst_excursion = max(worst_excursion, float(np.max(np.maximum(
            lower - m.joint_angle_rad, m.joint_angle_rad - upper))))
        assert np.all(np.isfinite(m.joint_angle_rad)) and np.all(np.isfinite(m.joint_torque_nm))
    # The current loop is first order towards a clipped command: it can never exceed the limit.
    assert max_current <= 1e-12
    # The joint stops are springs of 50 N·m/rad; the tendon can push at most with the torque its
    # deflection allows once the motor sits on its end stop (travel margin 0.1 rad beyond the
    # limit), about 0.12 N·m, so the joint may enter a stop by at most ~2.5 mrad.
    assert worst_excursion < 3e-3


def test_current_step_shows_the_electrical_time_constant():
    plant = _plant()
    params = plant.params
    expected_s = params.motor.inductance_h[0] / params.motor.resistance_ohm[0]
    assert electrical_time_constant_s(plant, PIP) == pytest.approx(expected_s, rel=0.05)
    assert expected_s == pytest.approx(0.14e-3, rel=0.03)  # Table 1: t_E = 0.14 ms


def test_static_contact_torque_and_series_compliance():
    plant = _plant()
    params = plant.params
    result = static_contact(plant, PIP, obstacle_rad=np.radians(10.0), target_nm=0.06)
    assert result.penetration_rad > 0
    # Steady state: the sensor reads the obstacle's torque K_e × penetration; only the link's
    # Coulomb friction (0.3 mN·m, 0.5 % of the torque) may hold a part of it.
    environment_nm = params.environment.stiffness_nm_per_rad[PIP] * result.penetration_rad
    assert result.sensor_torque_nm == pytest.approx(environment_nm, rel=0.01)
    assert result.environment_torque_nm == pytest.approx(environment_nm, rel=1e-6)
    assert result.sensor_torque_nm == pytest.approx(0.06, rel=0.1)
    # Motor and joint differ by half the backlash gap plus the series compliance of tendon and
    # sensing joint at that torque (both tendons taut below 2·T0·r0 = 0.2 N·m).
    compliance = 1.0 / _series_stiffness(params)
    half_gap = 0.5 * params.transmission.backlash_rad[PIP]
    expected_rad = half_gap + result.sensor_torque_nm * compliance
    assert result.motor_minus_joint_rad == pytest.approx(expected_rad, rel=0.01)


def test_contact_on_the_lower_side_reads_negative_torque():
    plant = _plant().with_environment(lower_obstacle_rad=np.radians(5.0))
    state = plant.initial_state(np.radians(7.0))
    command = np.zeros(N)
    m = plant.measure(state)
    for k in range(2500):
        if k < 1200:
            command[PIP] = np.clip(-0.02 + 40.0 * (-0.05 - m.joint_torque_nm[PIP]), -1.0, 1.0)
        state, m = plant.step(state, command, 1e-3)
    penetration = np.radians(5.0) - m.joint_angle_rad[PIP]
    assert penetration > 0
    assert m.joint_torque_nm[PIP] == pytest.approx(-150.0 * penetration, rel=0.01)
    assert m.environment_torque_nm[PIP] == pytest.approx(-150.0 * penetration, rel=1e-6)


def test_slow_cycle_hysteresis_width_matches_the_backlash():
    plant = _plant()
    backlash = plant.params.transmission.backlash_rad[PIP]
    width = hysteresis_width_rad(plant, PIP)
    assert width == pytest.approx(backlash, rel=0.2)
    # And it scales with the configured backlash, i.e. it is the backlash that makes it.
    wider = hysteresis_width_rad(_plant(**{'transmission.backlash_rad': 2.0 * backlash}), PIP)
    assert wider == pytest.approx(2.0 * backlash, rel=0.2)


def test_energy_never_increases_without_current():
    params = default_plant_params()
    plant = HandPlant(params).with_environment(
        upper_obstacle_rad=np.radians(20.0), lower_obstacle_rad=np.radians(-3.0))
    rng = np.random.default_rng(3)
    state = plant.initial_state(np.radians(rng.uniform(0.0, 18.0, N)))
    # Start with kinetic energy and wound-up tendons, hitting obstacles and stops.
    state = dataclasses.replace(
        state,
        motor_angle_rad=state.motor_angle_rad + rng.normal(0.0, 0.1, N),
        motor_velocity_rad_s=rng.normal(0.0, 2.0, N),
        joint_velocity_rad_s=rng.normal(0.0, 10.0, N),
    )
    energy = [plant.energy_j(state)]
    for _ in range(3000):
        state, _ = plant.step(state, np.zeros(N), 1e-3)
        energy.append(plant.energy_j(state))
    energy_j = np.array(energy)
    increase = np.diff(energy_j, axis=0)
    # Backward Euler with convex potentials and bounded friction impulses is dissipative; allow
    # only floating-point rounding (1e-12 of the initial energy).
    assert increase.max() <= 1e-12 * energy_j[0].max()
    assert energy_j[-1].sum() < 0.05 * energy_j[0].sum()


def test_halving_the_step_converges_at_first_order():
    base = default_plant_params()
    plant_env = HandPlant(base).with_environment(upper_obstacle_rad=np.radians(12.0))
    times = np.arange(400) * 1e-3
    command = np.zeros((times.size, N))
    command[:, PIP] = 0.3 * np.sin(2 * math.pi * 3.0 * times) + 0.15

    def final_state(substeps: int) -> np.ndarray:
        plant = _with(plant_env.params, substeps=substeps)
        state, _ = _run(plant, plant.initial_state(), command)
        return np.array([state.joint_angle_rad[PIP], state.motor_angle_rad[PIP]])

    reference = final_state(128)
    errors = [np.max(np.abs(final_state(s) - reference)) for s in (4, 8, 16)]
    ratios = [errors[i] / errors[i + 1] for i in range(len(errors) - 1)]
    # Backward Euler is first order: halving h halves the error (ratio 2). The reference at
    # h/32 itself carries ~1/8 of the h/4 error, so the last ratio is somewhat above 2.
    assert all(e > 0 for e in errors)
    assert all(1.6 < r < 3.0 for r in ratios), ratios
    assert errors[0] < np.radians(0.05)  # the default 4 substeps: well below 0.05° here


def test_dip_follows_pip_through_the_coupling():
    plant = _plant(**{'link.dip_coupling_ratio': 0.8})
    state = plant.initial_state(np.radians(np.arange(N, dtype=float)))
    m = plant.measure(state)
    pips = [JOINT_NAMES.index(f'{f}_pip') for f in ('thumb', 'index', 'middle', 'ring')]
    np.testing.assert_allclose(m.dip_angle_rad, 0.8 * state.joint_angle_rad[pips])


def test_hall_sensor_quantises_the_motor_angle():
    plant = _plant()
    gear = plant.params.gear_ratio[0]
    step_rad = 2 * math.pi / 4096 / gear
    state = plant.initial_state(np.full(N, 0.3 * step_rad + 0.01))
    m = plant.measure(state)
    residual = m.motor_angle_rad / step_rad
    np.testing.assert_allclose(residual, np.round(residual), atol=1e-9)
    assert np.max(np.abs(m.motor_angle_rad - state.motor_angle_rad)) <= 0.5 * step_rad + 1e-15


def test_noise_is_seeded_and_off_by_default():
    quiet = _plant()
    noisy = _plant(**{'sensors.psd_noise_std_rad': 1e-3, 'sensors.noise_seed': 5})
    state = quiet.initial_state()
    assert np.all(quiet.measure(state).joint_angle_rad == 0.0)
    first = noisy.measure(state).joint_angle_rad
    again = noisy.measure(state).joint_angle_rad
    np.testing.assert_array_equal(first, again)
    assert 1e-4 < np.std(first) < 1e-2


def test_non_finite_command_gives_zero_current_and_a_flag():
    plant = _plant()
    command = np.zeros(N)
    command[2] = np.inf
    command[5] = np.nan
    _, m = plant.step(plant.initial_state(), command, 1e-3)
    assert m.command_fault.tolist() == [i in (2, 5) for i in range(N)]
    assert m.motor_current_a[2] == 0.0 and m.motor_current_a[5] == 0.0


def test_wrong_command_shape_is_rejected():
    plant = _plant()
    with pytest.raises(ValueError, match=r'shape \(12,\)'):
        plant.step(plant.initial_state(), np.zeros(11), 1e-3)
