"""CompiledPlant (dlr_hand_sim/plant/compiled.py) steps as HandPlant does.

What hand_sim runs per period must be the plant the physics tests verified. The kernels repeat
the numpy expressions in the same order, so without gravity every state and measurement field
is compared for exact equality, every period; with gravity within 1e-12 (rad, rad/s, A, N·m):
the only transcendental function, ``cos``, may differ by an ulp between numpy and the
compiled libm, and an ulp of the gravity torque moves nothing measurable.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np
import pytest

from dlr_hand_sim.plant import HandPlant, build_plant_params
from dlr_hand_sim.plant.compiled import CompiledPlant, make_plant
from dlr_hand_sim.plant.fast import COMPILED

pytestmark = pytest.mark.skipif(not COMPILED, reason='numba is not installed')

DEG = math.pi / 180.0
GRAVITY_TOLERANCE = 1e-12  # see the module docstring


def assert_same(expected: Any, got: Any, what: str, atol: float = 0.0) -> None:
    for field in dataclasses.fields(expected):
        want, have = getattr(expected, field.name), getattr(got, field.name)
        if isinstance(want, np.ndarray):
            assert want.dtype == have.dtype and want.shape == have.shape, field.name
            if atol and want.dtype == np.float64:
                if not np.allclose(have, want, rtol=0.0, atol=atol):
                    np.testing.assert_allclose(have, want, rtol=0.0, atol=atol,
                                               err_msg=f'{what}.{field.name}')
            elif not np.array_equal(have, want):
                np.testing.assert_array_equal(have, want, err_msg=f'{what}.{field.name}')
        else:
            assert want == have, f'{what}.{field.name}'


def run_both(flat: dict[str, Any], steps: int, *, seed: int, atol: float = 0.0,
             faults: dict[int, str] | None = None) -> tuple[CompiledPlant, int]:
    """Reference and compiled plant side by side under random currents; contact periods."""
    rng = np.random.default_rng(seed)
    params = build_plant_params(flat)
    count = params.joint_count
    reference = HandPlant(params).with_environment(
        upper_obstacle_rad=np.where(np.arange(count) % 2 == 0, 8 * DEG, np.inf),
        lower_obstacle_rad=-4 * DEG, stiffness_nm_per_rad=80.0)
    compiled = CompiledPlant(reference)
    start = rng.uniform(-2, 6, count) * DEG
    ref_state, cmp_state = reference.initial_state(start), compiled.initial_state(start)
    contact = 0
    command = np.zeros(count)
    for k in range(steps):
        if k % 50 == 0:  # a new current every 50 ms: moves, impacts, backlash crossings
            command = rng.uniform(-3.0, 3.0, count)
        dt_s = 1e-3 + rng.uniform(-3e-5, 3e-5)
        applied: Any = command
        fault = (faults or {}).get(k)
        if fault == 'nan':
            applied = np.where(np.arange(count) == 3, np.nan, command)
        if fault == 'short':
            with pytest.raises(ValueError, match='shape'):
                reference.step(ref_state, command[:4], dt_s)
            with pytest.raises(ValueError, match='shape'):
                compiled.step(cmp_state, command[:4], dt_s)
            continue
        ref_state, ref_meas = reference.step(ref_state, applied, dt_s)
        cmp_state, cmp_meas = compiled.step(cmp_state, applied, dt_s)
        assert_same(ref_state, cmp_state, f'period {k} state', atol)
        assert_same(ref_meas, cmp_meas, f'period {k} measurement', atol)
        contact += int(np.count_nonzero(ref_meas.environment_torque_nm))
    return compiled, contact


def test_periods_with_backlash_quantisation_and_obstacles_are_identical() -> None:
    flat = {'transmission.backlash_rad': 2 * DEG, 'sensors.hall_counts_per_rev': 512,
            'sensors.torque_offset_nm': 1e-3, 'substeps': 3}
    compiled, contact = run_both(flat, 2000, seed=3)
    assert compiled.compiled_steps == 2000 and compiled.reference_steps == 0
    assert contact > 1000  # the obstacles were hit: the contact branches ran


def test_gravity_within_an_ulp_of_cos() -> None:
    flat = {'link.gravity_torque_nm': 0.01, 'link.gravity_phase_rad': 0.3}
    run_both(flat, 800, seed=4, atol=GRAVITY_TOLERANCE)


def test_faulted_commands_take_the_reference_path() -> None:
    compiled, _ = run_both({}, 600, seed=5, faults={100: 'nan', 101: 'nan', 300: 'short'})
    # The two NaN periods (zeroed and flagged as before) and the wrong shape (which raised).
    assert compiled.reference_steps == 3
    assert compiled.compiled_steps == 597


def test_make_plant_engines_and_noise() -> None:
    plain = HandPlant(build_plant_params({}))
    assert isinstance(make_plant(plain, 'auto')[0], CompiledPlant)
    assert make_plant(plain, 'reference')[0] is plain
    noisy = HandPlant(build_plant_params({'sensors.psd_noise_std_rad': 1e-4}))
    chosen, reason = make_plant(noisy, 'auto')
    assert chosen is noisy and 'noise' in reason
    with pytest.raises(ValueError, match="engine 'compiled' cannot run this plant: sensor noise"):
        make_plant(noisy, 'compiled')
    with pytest.raises(ValueError, match="engine must be 'auto', 'compiled' or 'reference'"):
        make_plant(plain, 'turbo')
    assert isinstance(make_plant(plain)[0].with_environment(upper_obstacle_rad=0.2),
                      CompiledPlant)
