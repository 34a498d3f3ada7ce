"""ParallelController: bumpless start, faults (NaN, bad dt, misshapen arrays) give 0 A and a
flag without raising, saturation, the post-switch low pass, bumpless gain changes,
per-joint independence, and a closed-loop step on the simulated plant."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from dlr_hand_control.control import (
    ControllerConfig,
    ControllerInput,
    ControlMode,
    FaultFlag,
    ImpedanceSettings,
    JointReference,
    JointSettings,
    ParallelController,
    QuinticTrajectory,
    evaluate,
    retarget,
)
from dlr_hand_sim.plant import JOINT_NAMES, HandPlant, default_plant_params

# The loop must not spam warnings either (overflow of absurd inputs is a flagged fault).
pytestmark = pytest.mark.filterwarnings('error::RuntimeWarning')

N = len(JOINT_NAMES)
PIP = JOINT_NAMES.index('index_pip')
DT = 1e-3


def _controller(names=JOINT_NAMES, settings: JointSettings | None = None) -> ParallelController:
    return ParallelController(ControllerConfig.uniform(names, settings))


def _input(count: int = N, **values: float | np.ndarray) -> ControllerInput:
    fields = {name: np.zeros(count) for name in ControllerInput._fields}
    for name, value in values.items():
        fields[name] = np.broadcast_to(np.asarray(value, dtype=float), (count,)).copy()
    return ControllerInput(**fields)


def test_start_from_the_measured_state_holds_it_without_a_jump():
    plant = HandPlant(default_plant_params())
    start = np.radians(np.linspace(-3.0, 30.0, N))
    state = plant.initial_state(start)
    measurement = plant.measure(state)
    controller = _controller()
    memory = controller.initial_state(measurement)
    reference = JointReference.hold(measurement.joint_angle_rad)
    largest = 0.0
    for _ in range(300):
        command, memory, status = controller.step(memory, measurement, reference, DT)
        largest = max(largest, float(np.max(np.abs(command))))
        state, measurement = plant.step(state, command, DT)
    # Holding at rest needs no current: only the dither d0 (10 mA) and Hall rounding remain.
    assert largest < 0.03
    np.testing.assert_allclose(measurement.joint_angle_rad, start, atol=np.radians(0.01))
    assert np.all(status.mode == ControlMode.FREE) and np.all(status.fault == 0)


def test_nan_measurement_gives_zero_current_and_a_flag_for_that_joint_only():
    controller = _controller()
    good = _input(motor_angle_rad=0.1, joint_angle_rad=0.09, motor_velocity_rad_s=0.2)
    reference = JointReference.hold(np.full(N, 0.15))
    memory = controller.initial_state(good, reference)
    bad = good._replace(joint_torque_nm=good.joint_torque_nm.copy())
    bad.joint_torque_nm[3] = np.nan
    bad.motor_velocity_rad_s[7] = np.inf
    reference_ok, _, _ = controller.step(memory, good, reference, DT)
    command, state, status = controller.step(memory, bad, reference, DT)
    assert command[3] == 0.0 and command[7] == 0.0
    assert status.fault[3] == FaultFlag.MEASUREMENT and status.fault[7] == FaultFlag.MEASUREMENT
    healthy = np.delete(np.arange(N), [3, 7])
    np.testing.assert_array_equal(command[healthy], reference_ok[healthy])
    assert np.all(status.fault[healthy] == 0)
    assert np.all(np.isfinite(np.concatenate([np.ravel(x) for x in state[1:]])))
    assert state.needs_init[3] and state.needs_init[7] and not state.needs_init[0]
    # Recovery: valid data again → re-initialised, ramping in from 0 A through the low pass.
    command, state, status = controller.step(state, good, reference, DT)
    assert status.fault[3] == 0 and not state.needs_init[3]
    weight = 1.0 - math.exp(-DT / JointSettings().observer.blend_time_constant_s)
    assert abs(command[3]) <= weight * 5.0 + 1e-12


@pytest.mark.parametrize('bad', [np.nan, np.inf, -np.inf])
def test_non_finite_reference_gives_zero_current_and_a_reference_flag(bad):
    controller = _controller()
    measurement = _input(joint_angle_rad=0.1, motor_angle_rad=0.1)
    position = np.full(N, 0.2)
    position[PIP] = bad
    memory = controller.initial_state(measurement)
    command, _, status = controller.step(memory, measurement, JointReference.hold(position), DT)
    assert command[PIP] == 0.0 and status.fault[PIP] == FaultFlag.REFERENCE
    assert np.count_nonzero(status.fault) == 1 and np.count_nonzero(command) == N - 1


@pytest.mark.parametrize('dt_s', [0.0, -1e-3, math.nan, math.inf])
def test_invalid_period_gives_zero_current_for_all_joints_then_recovers(dt_s):
    controller = _controller()
    measurement = _input(joint_angle_rad=0.1, motor_angle_rad=0.12)
    memory = controller.initial_state(measurement)
    reference = JointReference.hold(np.full(N, 0.3))
    command, memory, status = controller.step(memory, measurement, reference, dt_s)
    assert np.all(command == 0.0) and np.all(status.fault == FaultFlag.PERIOD)
    command, memory, status = controller.step(memory, measurement, reference, DT)
    assert np.all(status.fault == 0) and not memory.needs_init.any()
    assert np.all(np.isfinite(command))


def test_misshapen_measurement_faults_every_joint_without_raising():
    controller = _controller()
    memory = controller.initial_state(_input())
    wrong = _input()._replace(joint_angle_rad=np.zeros(N - 1))
    command, _, status = controller.step(memory, wrong, JointReference.hold(np.zeros(N)), DT)
    assert np.all(command == 0.0) and np.all(status.fault == FaultFlag.MEASUREMENT)


_ANY_FLOAT = st.one_of(st.floats(allow_nan=True, allow_infinity=True),
                      st.floats(-1.0, 1.0), st.sampled_from([0.0, 1e300, -1e300, 5e-324]))


@settings(max_examples=60, deadline=None, derandomize=True)
@given(values=arrays(np.float64, (10, 3), elements=_ANY_FLOAT),
       dt_s=st.one_of(st.just(1e-3), st.floats(allow_nan=True, allow_infinity=True)))
def test_hostile_inputs_never_raise_and_never_command_beyond_the_limit(values, dt_s):
    controller = _controller(names=('index_mcp', 'index_pip', 'ring_abd'))
    memory = controller.initial_state(_input(3))
    for _ in range(3):
        measurement = ControllerInput(*values[:5])
        reference = JointReference(*values[5:])
        command, memory, status = controller.step(memory, measurement, reference, dt_s)
        assert command.shape == (3,) and np.all(np.isfinite(command))
        assert np.all(np.abs(command) <= 5.0)
        for field in memory[1:]:
            assert np.all(np.isfinite(field))
        bad = ~np.all(np.isfinite(values), axis=0)
        # Every non-finite input is flagged (and its joint gets 0 A).
        assert np.all(status.fault[bad] != 0) and np.all(command[status.fault != 0] == 0.0)
        values = np.roll(values, 1, axis=1)


def test_command_is_saturated_at_the_current_limit_and_flagged():
    settings = dataclasses.replace(JointSettings(), current_limit_a=2.0)
    controller = _controller(settings=settings)
    measurement = _input()
    memory = controller.initial_state(measurement)._replace(blend_remaining_s=np.zeros(N))
    # A 0.5 rad position error is 0.5·339·0.4 ≈ 70 A of ψ1·e1.
    command, _, status = controller.step(memory, measurement,
                                         JointReference.hold(np.full(N, 0.5)), DT)
    np.testing.assert_array_equal(command, 2.0)
    assert status.saturated.all() and np.all(status.law_current_a > 2.0)


def test_switch_to_contact_blends_the_command_through_the_low_pass():
    controller = _controller(names=('index_pip',))
    free = _input(1, joint_angle_rad=0.26, motor_angle_rad=0.27, motor_velocity_rad_s=0.87,
                  joint_velocity_rad_s=0.87)
    reference = JointReference(np.array([0.27]), np.array([0.87]), np.zeros(1), np.zeros(1),
                               np.zeros(1))
    memory = controller.initial_state(free, reference)._replace(blend_remaining_s=np.zeros(1))
    before, memory, status = controller.step(memory, free, reference, DT)
    assert status.mode[0] == ControlMode.FREE and before[0] > 2.0   # 50°/s needs ~3.6 A
    # Impact: the torque jumps over τ_th and the joint stops.
    contact = free._replace(joint_torque_nm=np.array([0.004]), joint_velocity_rad_s=np.zeros(1))
    after, memory, status = controller.step(memory, contact, reference, DT)
    assert status.switched[0] and status.mode[0] == ControlMode.CONTACT
    # One cycle of the 30 ms low pass moves at most 1 - e^(-1/30) of the way (≤ 0.33 A).
    weight = 1.0 - math.exp(-DT / JointSettings().observer.blend_time_constant_s)
    assert abs(after[0] - before[0]) <= weight * abs(status.law_current_a[0] - before[0]) + 1e-9
    assert abs(after[0] - before[0]) < 0.5


def test_new_gains_apply_bumplessly():
    controller = _controller(names=('index_pip',))
    contact = _input(1, joint_angle_rad=0.26, motor_angle_rad=0.28, joint_torque_nm=0.03)
    reference = JointReference.hold([0.32])
    memory = controller.initial_state(contact, reference)
    for _ in range(200):
        command, memory, status = controller.step(memory, contact, reference, DT)
    assert status.mode[0] == ControlMode.CONTACT
    stiffer = dataclasses.replace(JointSettings(), impedance=ImpedanceSettings(k_d_nm_per_rad=1.5))
    controller2, memory2 = controller.with_config(
        ControllerConfig.uniform(('index_pip',), stiffer), memory)
    new_command, _, status2 = controller2.step(memory2, contact, reference, DT)
    jump = abs(status2.law_current_a[0] - command[0])
    assert jump > 1.0          # the new law alone would jump the current ...
    weight = 1.0 - math.exp(-DT / JointSettings().observer.blend_time_constant_s)
    assert abs(new_command[0] - command[0]) <= weight * jump + 1e-9
    with pytest.raises(ValueError, match='new config is for joints'):
        controller.with_config(ControllerConfig.uniform(('index_mcp',)), memory)


def test_each_joint_is_independent_of_the_others():
    """Twelve joints at once give exactly what a one-joint controller gives for each."""
    rng = np.random.default_rng(2)
    names = ('index_mcp', 'index_pip', 'ring_abd')
    together = _controller(names)
    alone = [_controller((name,)) for name in names]
    streams = [_input(3, **{name: rng.normal(0.0, scale, 3) for name, scale in (
        ('motor_angle_rad', 0.2), ('motor_velocity_rad_s', 0.5), ('joint_angle_rad', 0.2),
        ('joint_velocity_rad_s', 0.5), ('joint_torque_nm', 0.004))}) for _ in range(50)]
    reference = JointReference.hold(rng.normal(0.0, 0.2, 3))
    memory = together.initial_state(streams[0], reference)
    memories = [c.initial_state(_pick(streams[0], i), _pick_ref(reference, i))
                for i, c in enumerate(alone)]
    for measurement in streams:
        command, memory, status = together.step(memory, measurement, reference, DT)
        for i, controller in enumerate(alone):
            single, memories[i], single_status = controller.step(
                memories[i], _pick(measurement, i), _pick_ref(reference, i), DT)
            assert single[0] == pytest.approx(command[i], rel=1e-12, abs=1e-15)
            assert single_status.mode[0] == status.mode[i]


def _pick(measurement: ControllerInput, index: int) -> ControllerInput:
    return ControllerInput(*(np.array([field[index]]) for field in measurement))


def _pick_ref(reference: JointReference, index: int) -> JointReference:
    return JointReference(*(np.array([field[index]]) for field in reference))


def test_closed_loop_step_on_the_plant_reaches_the_target_despite_the_backlash():
    plant = HandPlant(default_plant_params())
    state = plant.initial_state()
    measurement = plant.measure(state)
    controller = _controller()
    memory = controller.initial_state(measurement)
    target = np.zeros(N)
    target[PIP] = np.radians(10.0)
    trajectory = retarget(QuinticTrajectory.hold(np.zeros(N)), 0.0, JointReference.hold(target),
                          0.5)
    for step in range(1200):
        reference = evaluate(trajectory, step * DT)
        command, memory, status = controller.step(memory, measurement, reference, DT)
        state, measurement = plant.step(state, command, DT)
    # 0.7 s after the reference ends the joint is on target to well within the 0.1° of Fig.
    # 7(b)'s target; the motor stands about half the 2° backlash above it.
    assert np.degrees(measurement.joint_angle_rad[PIP]) == pytest.approx(10.0, abs=0.02)
    gap = np.degrees(measurement.motor_angle_rad[PIP] - measurement.joint_angle_rad[PIP])
    assert 0.8 < gap < 1.3
    others = np.delete(np.arange(N), PIP)
    np.testing.assert_allclose(measurement.joint_angle_rad[others], 0.0, atol=1e-9)
    assert np.all(status.mode == ControlMode.FREE)
