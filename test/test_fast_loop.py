"""The compiled offline loop equals the numpy reference runner (dlr_hand_control/experiments/
fast_loop.py, dlr_hand_sim/plant/fast.py, dlr_hand_control/control/fast.py).

Tolerance: the kernels repeat the numpy expressions operation by operation, in the same order,
with the same precomputed constants (filter weights, current-loop decay, quintic
coefficients), so on this machine the recordings are bit-identical. The tests allow 1e-9 (rad,
A, N·m, rad/s) -- far below any physical or control effect, and far below what a change of a
law produces (a gain changed by 1 % moves the command by ~1e-3 A within a few cycles), but
room for a compiler that contracts a multiply-add into an FMA (1 ulp ≈ 1e-16 relative). Modes,
switches and saturation flags must be identical. A change of the numpy law that the kernel does
not mirror therefore fails here.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from dlr_hand_control.control import ParallelController, load_controller_config
from dlr_hand_control.control import fast as ctrl
from dlr_hand_control.errors import ConfigError, DesignError, FastLoopUnavailableError
from dlr_hand_control.experiments import build_scenario, run_experiment
from dlr_hand_control.experiments.fast_loop import (
    FastClosedLoop,
    fast_unsupported_reason,
    run_scenario_fast,
)
from dlr_hand_control.experiments.runner import ENGINE_ENV, run_scenario
from dlr_hand_control.experiments.scenarios import DEG, Scenario, Segment
from dlr_hand_control.sweep.pid import pid_factory
from dlr_hand_sim.plant import HandPlant, build_plant_params, default_plant_params
from dlr_hand_sim.plant.fast import COMPILED

pytestmark = pytest.mark.skipif(not COMPILED, reason='numba is not installed')

TOLERANCE = 1e-9  # see the module docstring
EXACT = ('status.mode', 'status.saturated', 'status.switched', 'status.fault')


def assert_same_recording(reference: Any, fast: Any) -> None:
    """Every recorded signal within TOLERANCE; discrete ones identical; same shapes."""
    assert reference.signals.keys() == fast.signals.keys()
    np.testing.assert_array_equal(reference.stamp_ns, fast.stamp_ns)
    np.testing.assert_array_equal(reference.time_s, fast.time_s)
    for key, expected in reference.signals.items():
        got = fast.signals[key]
        assert got.shape == expected.shape, key
        assert got.dtype == expected.dtype, key
        if key in EXACT:
            np.testing.assert_array_equal(got, expected, err_msg=key)
        else:
            np.testing.assert_allclose(got, expected, rtol=0.0, atol=TOLERANCE, err_msg=key)


def shortened(scenario: Scenario, duration_s: float) -> Scenario:
    """``scenario`` cut to ``duration_s`` (keeps the test budget; every phase still runs)."""
    return dataclasses.replace(scenario, duration_s=duration_s)


@pytest.mark.parametrize(('name', 'duration_s'), [
    ('fig7b', 1.6),   # whole: free-space step, dynamic reference, hold
    ('fig7c', 2.5),   # approach, contact switch, two torque steps (impedance, integrator)
    ('fig7d', 2.0),   # free → contact → free (observer both ways, blending)
])
def test_fig7_scenarios_match_the_reference_runner(name: str, duration_s: float) -> None:
    scenario = shortened(build_scenario(name), duration_s)
    reference = run_scenario(scenario, engine='reference')
    fast = run_scenario(scenario, engine='fast')
    assert_same_recording(reference, fast)
    # The scenarios do what they are for (not an empty comparison).
    modes = reference.joint('status.mode')
    if name == 'fig7b':
        assert abs(reference.joint('measured.joint_angle_rad')[-1] - 20 * DEG) < 0.1 * DEG
    else:
        assert modes.max() == 1
    if name == 'fig7d':
        assert modes[-1] == 0  # released again


def test_ablations_match() -> None:
    """Observer off and dynamic reference off (other branches of the kernel)."""
    for scenario in (shortened(build_scenario('fig7d', observer=False), 1.2),
                     shortened(build_scenario('fig7b', backlash_compensation=False), 1.0)):
        assert_same_recording(run_scenario(scenario, engine='reference'),
                              run_scenario(scenario, engine='fast'))


_FLOATS = {'allow_nan': False, 'allow_infinity': False}


@st.composite
def random_cases(draw: st.DrawFn) -> tuple[Scenario, dict[str, object], float]:
    """A random reference, obstacles, plant parameters and controller settings."""
    start = draw(st.floats(-2.0, 40.0, **_FLOATS)) * DEG
    segments = []
    time_s = draw(st.floats(0.0, 0.05, **_FLOATS))
    for _ in range(draw(st.integers(1, 3))):
        segments.append(Segment(time_s, draw(st.floats(-3.0, 60.0, **_FLOATS)) * DEG,
                                draw(st.floats(-0.5, 0.5, **_FLOATS)),
                                draw(st.floats(0.0005, 0.3, **_FLOATS))))
        time_s += draw(st.floats(0.01, 0.2, **_FLOATS))
    lower = draw(st.one_of(st.just(-math.inf), st.floats(-4.0, start / DEG - 0.5, **_FLOATS)))
    upper = draw(st.one_of(st.just(math.inf), st.floats(start / DEG + 0.5, 70.0, **_FLOATS)))
    overrides = draw(st.fixed_dictionaries({
        'impedance.k_d_nm_per_rad': st.floats(0.1, 2.0, **_FLOATS),
        'impedance.kp_a_per_nm': st.floats(50.0, 400.0, **_FLOATS),
        'smc.boundary_layer_rad_s2': st.sampled_from([0.0, 50.0, 5000.0]),
        'smc.switching_gain': st.sampled_from(['scheduled', 'worst_case']),
        'observer.enabled': st.booleans(),
        'dynamic_reference.enabled': st.booleans(),
    }))
    plant = draw(st.fixed_dictionaries({
        'transmission.backlash_rad': st.floats(0.0, 4.0 * DEG, **_FLOATS),
        'motor.current_limit_a': st.floats(0.5, 5.0, **_FLOATS),
        'sensors.hall_counts_per_rev': st.sampled_from([0, 512, 4096]),
        'sensors.torque_offset_nm': st.floats(-0.002, 0.002, **_FLOATS),
        'link.coulomb_friction_nm': st.floats(0.0, 1e-3, **_FLOATS),
        'substeps': st.integers(1, 4),
    }))
    scenario = Scenario(name='random', description='hypothesis case',
                        duration_s=time_s + draw(st.floats(0.05, 0.25, **_FLOATS)),
                        start_angle_rad=start, segments=tuple(segments),
                        lower_obstacle_rad=lower * DEG, upper_obstacle_rad=upper * DEG,
                        controller_overrides=overrides)
    stiffness = draw(st.floats(20.0, 500.0, **_FLOATS))
    return scenario, plant, stiffness


@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(random_cases())
def test_random_cases_match(case: tuple[Scenario, dict[str, object], float]) -> None:
    scenario, flat, stiffness = case
    params = build_plant_params(flat)
    try:
        load_controller_config(None, params.joint_names,
                               overrides=scenario.controller_overrides)
    except (ConfigError, DesignError):  # settings the config rejects: not a loop case
        return
    kwargs: dict[str, Any] = {'plant_params': params, 'obstacle_stiffness_nm_per_rad': stiffness}
    assert_same_recording(run_scenario(scenario, engine='reference', **kwargs),
                          run_scenario(scenario, engine='fast', **kwargs))


def test_gravity_and_friction_feedforward_match() -> None:
    """The two transcendental terms (cos of gravity, tanh of the friction feed-forward)."""
    scenario = dataclasses.replace(
        shortened(build_scenario('fig7b'), 0.6),
        controller_overrides={'impedance.friction_feedforward': 0.5})
    params = build_plant_params({'link.gravity_torque_nm': 0.01, 'link.gravity_phase_rad': 0.3})
    assert_same_recording(run_scenario(scenario, engine='reference', plant_params=params),
                          run_scenario(scenario, engine='fast', plant_params=params))


def test_noise_falls_back_to_the_reference() -> None:
    scenario = shortened(build_scenario('fig7b'), 0.3)
    params = build_plant_params({'sensors.psd_noise_std_rad': 1e-4})
    plant = HandPlant(params)
    config = load_controller_config(None, params.joint_names)
    assert 'noise' in (fast_unsupported_reason(plant, ParallelController(config)) or '')
    assert 'PidController' in (fast_unsupported_reason(plant, pid_factory()(config)) or '')
    with pytest.raises(FastLoopUnavailableError, match='noise'):
        FastClosedLoop(plant, config)
    with pytest.raises(FastLoopUnavailableError, match='noise'):
        run_scenario_fast(scenario, plant_params=params)
    with pytest.raises(FastLoopUnavailableError, match='noise'):
        run_scenario(scenario, plant_params=params, engine='fast')
    # auto: the reference path, noise and all (same as forcing it).
    assert_same_recording(run_scenario(scenario, plant_params=params, engine='reference'),
                          run_scenario(scenario, plant_params=params, engine='auto'))


def test_other_controllers_use_the_reference_path() -> None:
    scenario = shortened(build_scenario('fig7b'), 0.2)
    factory = pid_factory()
    auto = run_scenario(scenario, controller_factory=factory, engine='auto')
    reference = run_scenario(scenario, controller_factory=factory, engine='reference')
    assert_same_recording(reference, auto)
    with pytest.raises(FastLoopUnavailableError, match='parallel controller'):
        run_scenario(scenario, controller_factory=factory, engine='fast')


def test_engine_from_the_environment(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(ENGINE_ENV, 'turbo')
    with pytest.raises(ConfigError, match='DLR_HAND_OFFLINE_ENGINE must be one of'):
        run_experiment('fig7b')
    with pytest.raises(ConfigError, match='engine must be one of'):
        run_scenario(build_scenario('fig7b'), engine='turbo')  # type: ignore[arg-type]


def test_controller_kernel_refuses_non_finite_inputs() -> None:
    """A NaN measurement is the reference controller's fault path: the kernel says so."""
    names = default_plant_params().joint_names
    config = load_controller_config(None, names)
    packed = ctrl.pack_config(config.arrays, 1e-3)
    count = len(names)
    state = np.zeros((ctrl.CS_FIELDS, count))
    meas = np.zeros((7, count))
    ref = np.zeros((ctrl.REF_FIELDS, count))
    status = np.zeros((ctrl.ST_FIELDS, count))
    assert ctrl.step_joints(packed, state, meas, ref, 1e-3, status)
    meas[2, 5] = math.nan
    assert not ctrl.step_joints(packed, state, meas, ref, 1e-3, status)
    meas[2, 5] = 0.0
    ref[0, 1] = math.inf
    assert not ctrl.step_joints(packed, state, meas, ref, 1e-3, status)
    # Finite but absurd: the laws overflow, as the reference's NUMERIC fault.
    ref[0, 1] = 1e306
    assert not ctrl.step_joints(packed, state, meas, ref, 1e-3, status)


def test_growth_workload_runs_on_more_joints() -> None:
    """24 joints (two hands): each joint as the 12-joint loop would move it."""
    from dlr_hand_sim.plant.joints import hand_joint_names

    results = []
    for hands in (1, 2):
        names = hand_joint_names(hands)
        plant = HandPlant(default_plant_params(names))
        loop = FastClosedLoop(plant, load_controller_config(None, names))
        start = np.full(len(names), 5 * DEG)
        results.append(loop.run(start, 300, record=False).plant_state)
    np.testing.assert_allclose(results[1][:, 12:], results[0], rtol=0.0, atol=TOLERANCE)
    np.testing.assert_allclose(results[1][:, :12], results[0], rtol=0.0, atol=TOLERANCE)


def test_a_changed_callee_recompiles_the_caller(tmp_path: Any) -> None:
    """numba's cache checks only the caller's own file; refresh_cache covers the callees.

    Two throw-away modules in fresh processes: after the callee's law changes, the cached
    caller must run the new law (without the refresh it ran the old one: the stale kernel
    the robustness work met once).
    """
    import subprocess
    import sys

    callee = tmp_path / 'fast_callee.py'
    (tmp_path / 'fast_caller.py').write_text(
        'import fast_callee\n'
        'from dlr_hand_sim.plant.fast import compiled, refresh_cache\n'
        '@compiled\n'
        'def run(x):\n'
        '    return fast_callee.law(x)\n'
        'refresh_cache((run,), (__file__, fast_callee.__file__))\n')

    def result(law: str) -> str:
        callee.write_text(f'from dlr_hand_sim.plant.fast import compiled\n'
                          f'@compiled\ndef law(x):\n    return {law}\n')
        done = subprocess.run(
            [sys.executable, '-c', 'import fast_caller; print(fast_caller.run(1.0))'],
            cwd=tmp_path, capture_output=True, text=True, check=True, timeout=120)
        return done.stdout.strip()

    assert result('x + 1.0') == '2.0'
    assert result('x + 1.0') == '2.0'   # from the cache
    assert result('x * 10.0') == '10.0'
