"""CompiledController (dlr_hand_control/control/compiled.py) equals ParallelController.

What the nodes run per cycle must be the controller the rest of the suite verified. The
compiled kernel repeats the numpy expressions in the same order with the same filter weights,
so the results are compared for exact equality (bit for bit), every field of the command, the
state and the status, every cycle; a change of the numpy law that the kernel does not mirror
fails here. The fault paths (NaN, wrong shapes, bad periods, re-initialisation) must be the
reference controller's own, with the kernel taking over again afterwards.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np
import pytest

from dlr_hand_control.control import ParallelController, load_controller_config
from dlr_hand_control.control.compiled import CompiledController, make_controller
from dlr_hand_control.control.controller import ControllerInput
from dlr_hand_control.control.reference import (
    JointReference,
    QuinticTrajectory,
    evaluate,
    retarget,
)
from dlr_hand_control.experiments import build_scenario
from dlr_hand_control.experiments.runner import run_scenario
from dlr_hand_sim.plant import HandPlant, build_plant_params
from dlr_hand_sim.plant.fast import COMPILED

pytestmark = pytest.mark.skipif(not COMPILED, reason='numba is not installed')

DEG = math.pi / 180.0


def assert_identical(expected: Any, got: Any, what: str) -> None:
    """Same NamedTuple/array structure, dtypes and bits."""
    if isinstance(expected, tuple):
        assert type(expected) is type(got), what
        names = getattr(expected, '_fields', range(len(expected)))
        for name, value, other in zip(names, expected, got, strict=True):
            assert_identical(value, other, f'{what}.{name}')
        return
    expected, got = np.asarray(expected), np.asarray(got)
    assert expected.dtype == got.dtype, what
    # Bit for bit: equal values (NaN where NaN) and equal signs of zeros.
    if not (np.array_equal(got, expected, equal_nan=True)
            and np.array_equal(np.signbit(got), np.signbit(expected))):
        np.testing.assert_array_equal(got, expected, err_msg=what, strict=True)
        pytest.fail(f'{what}: the sign of a zero differs')


def measurement_of(plant_measurement: Any) -> ControllerInput:
    return ControllerInput(plant_measurement.motor_angle_rad,
                           plant_measurement.motor_velocity_rad_s,
                           plant_measurement.joint_angle_rad,
                           plant_measurement.joint_velocity_rad_s,
                           plant_measurement.joint_torque_nm)


@pytest.mark.parametrize(('name', 'duration_s'), [
    ('fig7b', 1.6),   # as test_fast_loop.py: every phase of each experiment, within budget
    ('fig7c', 2.5),
    ('fig7d', 2.0),
])
def test_the_fig7_runs_are_identical_through_the_runner(name: str, duration_s: float) -> None:
    """The reference runner's loop with CompiledController recorded as with the reference."""
    scenario = dataclasses.replace(build_scenario(name), duration_s=duration_s)
    reference = run_scenario(scenario, engine='reference')
    controllers: list[CompiledController] = []

    def factory(config: Any) -> CompiledController:
        controllers.append(CompiledController(config))
        return controllers[-1]

    compiled = run_scenario(scenario, engine='reference', controller_factory=factory)
    assert reference.signals.keys() == compiled.signals.keys()
    for key, values in reference.signals.items():
        assert_identical(values, compiled.signals[key], key)
    assert controllers[0].reference_cycles == 0
    assert controllers[0].compiled_cycles == reference.time_s.size
    if name != 'fig7b':  # contact and back: the comparison covers both laws and the switch
        assert reference.joint('status.mode').max() == 1


def closed_loop(steps: int, *, seed: int, faults: dict[int, str] | None = None
                ) -> tuple[CompiledController, int]:
    """Both controllers on one plant with jittered periods, an obstacle and a moving target.

    The plant is driven by the reference controller's command; the compiled one gets the very
    same inputs and must answer identically every cycle. Returns the compiled controller and
    the cycles in contact.
    """
    rng = np.random.default_rng(seed)
    params = build_plant_params({'transmission.backlash_rad': 1.5 * DEG})
    names = params.joint_names
    plant = HandPlant(params).with_environment(
        upper_obstacle_rad=np.where(np.arange(len(names)) % 3 == 1, 12 * DEG, np.inf),
        stiffness_nm_per_rad=60.0)
    config = load_controller_config(None, names)
    reference, compiled = ParallelController(config), CompiledController(config)
    state = plant.initial_state()
    measurement = measurement_of(plant.measure(state))
    ref_state = reference.initial_state(measurement)
    cmp_state = compiled.initial_state(measurement)
    trajectory = QuinticTrajectory.hold(measurement.joint_angle_rad)
    now_s, contact_cycles = 0.0, 0
    for k in range(steps):
        if k % 400 == 0:  # a new target for every joint, some past the obstacle
            target = JointReference.hold(rng.uniform(-5, 25, len(names)) * DEG)
            trajectory = retarget(trajectory, now_s, target, 0.25)
        dt_s = 1e-3 + rng.uniform(-2e-5, 2e-5)  # realtime stamps jitter by microseconds
        reference_sample = evaluate(trajectory, now_s)
        # The node samples the quintic with the kernel: same bits, and its resting flag is
        # the numpy test the node made before.
        kernel_sample, inside = compiled.evaluate(trajectory, now_s)
        assert_identical(reference_sample, kernel_sample, f'reference at cycle {k}')
        assert inside == bool(np.any(now_s - trajectory.start_s < trajectory.duration_s))
        fault = (faults or {}).get(k)
        dt_used: float = dt_s
        sample = measurement
        if fault == 'nan':
            sample = measurement._replace(joint_torque_nm=np.where(
                np.arange(len(names)) == 4, np.nan, measurement.joint_torque_nm))
        elif fault == 'period':
            dt_used = 0.0
        elif fault == 'short':
            sample = measurement._replace(motor_angle_rad=measurement.motor_angle_rad[:5])
        try:
            expected = reference.step(ref_state, sample, reference_sample, dt_used)
        except ValueError:
            with pytest.raises(ValueError):
                compiled.step(cmp_state, sample, reference_sample, dt_used)
            continue
        sent: list[np.ndarray] = []  # the node publishes the command from on_command
        got = compiled.step(cmp_state, sample, reference_sample, dt_used,
                            on_command=lambda command_a, sent=sent: sent.append(command_a.copy()))
        assert_identical(expected, got, f'cycle {k}')
        assert len(sent) == 1, f'cycle {k}: on_command called {len(sent)} times'
        assert_identical(expected[0], sent[0], f'command sent at cycle {k}')
        _, ref_state, status = expected
        _, cmp_state, _ = got
        contact_cycles += int(status.mode.sum())
        state, plant_measurement = plant.step(state, expected[0], dt_s)
        measurement = measurement_of(plant_measurement)
        now_s += dt_s
    return compiled, contact_cycles


def test_a_jittered_closed_loop_with_contact_is_identical_every_cycle() -> None:
    compiled, contact_cycles = closed_loop(3000, seed=1)
    assert compiled.reference_cycles == 0 and compiled.compiled_cycles == 3000
    assert contact_cycles > 500  # the obstacle joints were pushed into contact


def test_faults_take_the_reference_path_and_the_kernel_resumes() -> None:
    faults = {500: 'nan', 501: 'nan', 900: 'period', 1300: 'short'}
    compiled, _ = closed_loop(1800, seed=2, faults=faults)
    # The faulted cycles and the re-initialising cycle after each ran on the reference.
    assert 4 <= compiled.reference_cycles <= 8, compiled.reference_cycles
    assert compiled.compiled_cycles >= 1790


def test_with_config_is_bumpless_like_the_reference() -> None:
    params = build_plant_params({})
    names = params.joint_names
    plant = HandPlant(params)
    config = load_controller_config(None, names)
    softer = load_controller_config(None, names, overrides={'impedance.k_d_nm_per_rad': 0.3})
    reference: Any = ParallelController(config)
    compiled: Any = CompiledController(config)
    state = plant.initial_state()
    measurement = measurement_of(plant.measure(state))
    ref_state = reference.initial_state(measurement)
    cmp_state = compiled.initial_state(measurement)
    hold = JointReference.hold(np.full(len(names), 5 * DEG))
    for k in range(300):
        if k == 150:
            reference, ref_state = reference.with_config(softer, ref_state)
            compiled, cmp_state = compiled.with_config(softer, cmp_state)
            assert isinstance(compiled, CompiledController)
        expected = reference.step(ref_state, measurement, hold, 1e-3)
        got = compiled.step(cmp_state, measurement, hold, 1e-3)
        assert_identical(expected, got, f'cycle {k}')
        _, ref_state, _ = expected
        _, cmp_state, _ = got
        state, plant_measurement = plant.step(state, expected[0], 1e-3)
        measurement = measurement_of(plant_measurement)


def test_make_controller_engines() -> None:
    config = load_controller_config(None, build_plant_params({}).joint_names)
    assert isinstance(make_controller(config, 'auto'), CompiledController)
    assert isinstance(make_controller(config, 'compiled'), CompiledController)
    assert type(make_controller(config, 'reference')) is ParallelController
    with pytest.raises(ValueError, match="engine must be 'auto', 'compiled' or 'reference'"):
        make_controller(config, 'turbo')
