"""The offline closed loop (plant + parallel controller at 1 kHz) as one compiled kernel.

:func:`dlr_hand_control.experiments.runner.run_scenario` steps the numpy reference classes
from Python: about 0.5 ms per 1 ms period (real-time factor ≈ 2), almost all numpy per-call
overhead on 12-element arrays. Here the whole loop -- reference sampling, controller cycle,
recording, plant period with its substeps -- runs for all steps inside numba-compiled code
(:mod:`dlr_hand_sim.plant.fast`, :mod:`dlr_hand_control.control.fast`), with the same
arithmetic in the same order, so it produces the reference runner's recording
(``test/test_fast_loop.py``).

What stays in Python, computed by the reference code itself: the initial plant and
controller states, the measurement at t = 0, the filter weights, and the quintic reference
segments (:func:`~dlr_hand_control.control.reference.retarget` at each segment start; the
reference does not depend on the loop). numpy's ``power`` differs from libm's ``pow`` in the
last bit, so the kernel only *evaluates* the precomputed polynomials (Horner, exact mirror).

When the kernel cannot reproduce the reference -- sensor noise configured, another controller,
a non-finite value appearing (the reference controller's fault handling takes over) -- the
caller runs the reference path: :func:`fast_unsupported_reason` and
:class:`~dlr_hand_control.errors.FastLoopUnavailableError` say why.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from dlr_hand_control.control import (
    JointReference,
    ParallelController,
    QuinticTrajectory,
    load_controller_config,
    retarget,
)
from dlr_hand_control.control import fast as ctrl
from dlr_hand_control.errors import FastLoopUnavailableError
from dlr_hand_control.experiments.runner import (
    MEASURED,
    REFERENCE,
    STATUS,
    Recording,
    build_plant,
)
from dlr_hand_control.experiments.scenarios import JOINT, OBSTACLE_STIFFNESS_NM_PER_RAD
from dlr_hand_sim.plant import fast as plant_fast
from dlr_hand_sim.plant.fast import COMPILED, compiled, refresh_cache

if TYPE_CHECKING:
    from collections.abc import Sequence
    from pathlib import Path

    from dlr_hand_control.control import ControllerConfig
    from dlr_hand_control.experiments.scenarios import Scenario
    from dlr_hand_sim.plant import HandPlant, PlantParams

FloatArray = np.ndarray[Any, np.dtype[np.float64]]
IntArray = np.ndarray[Any, np.dtype[np.int64]]

#: Row of the kernel's measurement array for each name of runner.MEASURED.
_MEASURED_ROWS = {
    'joint_angle_rad': plant_fast.M_JOINT_ANGLE,
    'joint_velocity_rad_s': plant_fast.M_JOINT_VELOCITY,
    'joint_torque_nm': plant_fast.M_JOINT_TORQUE,
    'motor_angle_rad': plant_fast.M_MOTOR_ANGLE,
    'motor_velocity_rad_s': plant_fast.M_MOTOR_VELOCITY,
    'motor_current_a': plant_fast.M_MOTOR_CURRENT,
    'environment_torque_nm': plant_fast.M_ENVIRONMENT_TORQUE,
}
#: Row of the kernel's reference array for each name of runner.REFERENCE.
_REFERENCE_ROWS = {'position_rad': ctrl.R_POSITION, 'velocity_rad_s': ctrl.R_VELOCITY,
                   'acceleration_rad_s2': ctrl.R_ACCELERATION, 'effort_nm': ctrl.R_EFFORT}
#: Row of the kernel's status array for each name of runner.STATUS ('fault' is always 0).
_STATUS_ROWS = {
    'mode': ctrl.T_MODE, 'target_rad': ctrl.T_TARGET,
    'target_velocity_rad_s': ctrl.T_TARGET_VELOCITY,
    'desired_torque_nm': ctrl.T_DESIRED_TORQUE, 'surface': ctrl.T_SURFACE,
    'current_command_a': ctrl.T_COMMAND, 'law_current_a': ctrl.T_LAW,
    'correction_rad': ctrl.T_CORRECTION, 'contact_torque_nm': ctrl.T_CONTACT_TORQUE,
    'saturated': ctrl.T_SATURATED, 'switched': ctrl.T_SWITCHED,
}
_STATUS_DTYPES = {'mode': np.int8, 'saturated': bool, 'switched': bool, 'fault': np.int8}


@dataclass(frozen=True)
class Retarget:
    """Start quintic segments at cycle ``step`` (the runner's ``retarget`` at ``step·dt``).

    Attributes:
        step: Cycle index at which the segment starts.
        target: Position, speed, acceleration and effort to reach (all joints' arrays).
        duration_s: Time to reach it [s], scalar or per joint.
        mask: Joints to retarget (None = all).
    """

    step: int
    target: JointReference
    duration_s: float | FloatArray
    mask: np.ndarray[Any, np.dtype[np.bool_]] | None = None


@dataclass(frozen=True)
class LoopResult:
    """Raw output of :meth:`FastClosedLoop.run`.

    Attributes:
        steps: Cycles run.
        plant_state: Final plant state (5, n): current, motor angle, motor speed, joint
            angle, joint speed (rows of :mod:`dlr_hand_sim.plant.fast`).
        controller_state: Final controller state (CS_FIELDS, n).
        measured: (7, steps, n) measurements in the plant kernel's row order, or None.
        reference: (5, steps, n) reference samples, or None.
        status: (ST_FIELDS, steps, n) controller status, or None.
        dip_angle_rad: (steps, fingers) coupled DIP angles, or None.
    """

    steps: int
    plant_state: FloatArray
    controller_state: FloatArray
    measured: FloatArray | None
    reference: FloatArray | None
    status: FloatArray | None
    dip_angle_rad: FloatArray | None


def fast_unsupported_reason(plant: HandPlant, controller: object) -> str | None:
    """Why the compiled loop cannot run ``plant`` with ``controller`` (None: it can)."""
    if not COMPILED:
        return 'numba is not installed'
    if type(controller) is not ParallelController:
        return f'the controller is a {type(controller).__name__}, not ParallelController'
    return plant_fast.supported(plant)


class FastClosedLoop:
    """Plant and parallel controller stepped together in compiled code.

    Args:
        plant: The reference plant (its parameters and derived constants are packed).
        config: Controller settings for the plant's joints.
        dt_s: Control period [s].

    Raises:
        FastLoopUnavailableError: when the kernels cannot mirror this plant (e.g. sensor noise).
    """

    def __init__(self, plant: HandPlant, config: ControllerConfig, dt_s: float = 1e-3) -> None:
        controller = ParallelController(config)
        reason = plant_fast.supported(plant)
        if reason is not None:
            raise FastLoopUnavailableError(reason)
        if config.joint_names != plant.joint_names:
            msg = (f"controller joints {config.joint_names!r} differ from the plant's "
                   f'{plant.joint_names!r}')
            raise ValueError(msg)
        self.plant = plant
        self.controller = controller
        self.dt_s = float(dt_s)
        self._plant_params, self._plant_flags = plant_fast.pack(plant, self.dt_s)
        self._config = ctrl.pack_config(config.arrays, self.dt_s)
        self._dip_index = np.asarray(plant.params.dip_driver_index, dtype=np.int64)
        self._dip_ratio = np.asarray(plant.params.link.dip_coupling_ratio,
                                     dtype=np.float64)[self._dip_index]

    def run(self, start_angle_rad: FloatArray, steps: int, retargets: Sequence[Retarget] = (),
            *, record: bool = True) -> LoopResult:
        """Run ``steps`` cycles from rest at ``start_angle_rad`` (the runner's loop).

        The reference starts as a hold of ``start_angle_rad``; ``retargets`` (in step order)
        start segments as the runner's ``retarget`` calls do.

        Raises:
            FastLoopUnavailableError: when a value became non-finite (the reference controller's
                fault handling must run instead).
        """
        plant, controller = self.plant, self.controller
        count = plant.params.joint_count
        start = np.asarray(start_angle_rad, dtype=np.float64)
        state = plant.initial_state(start)
        measurement = plant.measure(state)
        memory = controller.initial_state(measurement)
        if np.any(memory.needs_init):
            msg = 'a non-finite start state: the reference controller re-initialises it'
            raise FastLoopUnavailableError(msg)
        table = _reference_table(start, retargets, self.dt_s)
        plant_state = np.array([state.current_a, state.motor_angle_rad,
                                state.motor_velocity_rad_s, state.joint_angle_rad,
                                state.joint_velocity_rad_s])
        meas = np.zeros((plant_fast.MEAS_FIELDS, count))
        for name, row in _MEASURED_ROWS.items():
            meas[row] = getattr(measurement, name)
        x = ctrl.pack_state(memory)
        rows = steps if record else 1
        rec_meas = np.zeros((plant_fast.MEAS_FIELDS, rows, count))
        rec_ref = np.zeros((ctrl.REF_FIELDS, rows, count))
        rec_status = np.zeros((ctrl.ST_FIELDS, rows, count))
        rec_dip = np.zeros((rows, self._dip_index.size))
        done = _run_loop(self._plant_params, self._plant_flags, self._config, plant_state, x,
                         meas, *table, steps, self.dt_s, self._dip_index, self._dip_ratio,
                         rec_meas, rec_ref, rec_status, rec_dip, record)
        if done < steps:
            msg = (f"a non-finite value at cycle {done}: the reference controller's fault "
                   'handling must run this case')
            raise FastLoopUnavailableError(msg)
        return LoopResult(steps, plant_state, x, rec_meas if record else None,
                          rec_ref if record else None, rec_status if record else None,
                          rec_dip if record else None)


def _reference_table(start: FloatArray, retargets: Sequence[Retarget], dt_s: float
                     ) -> tuple[IntArray, FloatArray, FloatArray, FloatArray, FloatArray]:
    """The quintic trajectory in force from each retarget step on, by the reference code."""
    trajectory = QuinticTrajectory.hold(start)
    steps, tables = [0], [trajectory]
    for event in retargets:
        if event.step < steps[-1]:
            msg = 'retargets must be in step order'
            raise ValueError(msg)
        trajectory = retarget(trajectory, event.step * dt_s, event.target, event.duration_s,
                              mask=event.mask)
        if event.step == steps[-1]:
            tables[-1] = trajectory
        else:
            steps.append(event.step)
            tables.append(trajectory)
    return (np.array(steps, dtype=np.int64),
            np.array([t.coefficients for t in tables]),
            np.array([t.start_s for t in tables]),
            np.array([t.duration_s for t in tables]),
            np.array([t.effort_nm for t in tables]))


@compiled
def _evaluate(coefficients: FloatArray, start_s: FloatArray, duration_s: FloatArray,
              effort_nm: FloatArray, entry: int, now_s: float, out: FloatArray) -> None:
    """``reference.evaluate`` of table entry ``entry`` at ``now_s`` into ``out`` (5, n)."""
    ctrl.evaluate_quintic(coefficients[entry], start_s[entry], duration_s[entry],
                          effort_nm[entry], now_s, out)


@compiled
def _run_loop(plant_params: FloatArray, plant_flags: IntArray, config: FloatArray,
              state: FloatArray, x: FloatArray, meas: FloatArray, table_steps: IntArray,
              coefficients: FloatArray, start_s: FloatArray, duration_s: FloatArray,
              effort_nm: FloatArray, steps: int, dt_s: float, dip_index: IntArray,
              dip_ratio: FloatArray, rec_meas: FloatArray, rec_ref: FloatArray,
              rec_status: FloatArray, rec_dip: FloatArray, record: bool) -> int:
    """``steps`` cycles of the runner's loop; returns the cycles completed (< steps: bail)."""
    count = state.shape[1]
    ref = np.zeros((ctrl.REF_FIELDS, count))
    status = np.zeros((ctrl.ST_FIELDS, count))
    command = np.zeros(count)
    applied = np.zeros(count)
    entry = 0
    entries = table_steps.shape[0]
    for k in range(steps):
        now = k * dt_s
        while entry + 1 < entries and table_steps[entry + 1] <= k:
            entry += 1
        _evaluate(coefficients, start_s, duration_s, effort_nm, entry, now, ref)
        if not ctrl.step_joints(config, x, meas, ref, dt_s, status):
            return k
        if record:
            for j in range(count):
                for row in range(plant_fast.MEAS_FIELDS):
                    rec_meas[row, k, j] = meas[row, j]
                for row in range(ctrl.REF_FIELDS):
                    rec_ref[row, k, j] = ref[row, j]
                for row in range(ctrl.ST_FIELDS):
                    rec_status[row, k, j] = status[row, j]
            for finger in range(dip_index.shape[0]):
                rec_dip[k, finger] = (dip_ratio[finger]
                                      * state[plant_fast.S_JOINT_ANGLE, dip_index[finger]])
        for j in range(count):
            command[j] = status[ctrl.T_COMMAND, j]
        plant_fast.step_joints(plant_params, plant_flags, state, command, dt_s, applied)
        plant_fast.measure_joints(plant_params, plant_flags, state, meas)
    return steps


# The loop embeds the plant and controller kernels: recompile it when any of them changed.
refresh_cache((_evaluate, _run_loop), (__file__, plant_fast.__file__, ctrl.__file__))


def scenario_retargets(scenario: Scenario, joint_names: Sequence[str], dt_s: float,
                       start: FloatArray, steps: int) -> list[Retarget]:
    """The runner's segment starts of ``scenario`` as :class:`Retarget` events.

    Same test as the runner's loop: a segment starts at the first cycle ``k`` with
    ``segment.time_s <= k·dt + dt/2``.
    """
    names = tuple(joint_names)
    count = len(names)
    mask = np.arange(count) == names.index(JOINT)
    events: list[Retarget] = []
    k = 0
    for segment in scenario.segments:
        while k < steps and not segment.time_s <= k * dt_s + 0.5 * dt_s:
            k += 1
        if k >= steps:
            break
        target = JointReference(np.where(mask, segment.position_rad, start),
                                np.where(mask, segment.velocity_rad_s, 0.0),
                                np.zeros(count), np.zeros(count), np.zeros(count))
        events.append(Retarget(k, target, segment.duration_s, mask))
    return events


def run_scenario_fast(
    scenario: Scenario,
    *,
    config_path: str | Path | None = None,
    plant_params: PlantParams | None = None,
    dt_s: float = 1e-3,
    obstacle_stiffness_nm_per_rad: float = OBSTACLE_STIFFNESS_NM_PER_RAD,
) -> Recording:
    """:func:`~dlr_hand_control.experiments.runner.run_scenario` through the compiled loop.

    Raises:
        FastLoopUnavailableError: when the kernel cannot reproduce the reference for this case.
    """
    if not COMPILED:
        msg = 'numba is not installed'
        raise FastLoopUnavailableError(msg)
    plant = build_plant(scenario, plant_params,
                        obstacle_stiffness_nm_per_rad=obstacle_stiffness_nm_per_rad)
    names = plant.joint_names
    index = names.index(JOINT)
    config = load_controller_config(config_path, names, overrides=scenario.controller_overrides)
    loop = FastClosedLoop(plant, config, dt_s)
    start = np.zeros(len(names))
    start[index] = scenario.start_angle_rad
    steps = round(scenario.duration_s / dt_s)
    result = loop.run(start, steps, scenario_retargets(scenario, names, dt_s, start, steps))
    return Recording(
        scenario=scenario, joint_names=names, joint_index=index, dt_s=dt_s,
        time_s=np.arange(steps, dtype=np.float64) * dt_s,
        stamp_ns=np.arange(steps, dtype=np.int64) * round(dt_s * 1e9),
        signals=recording_signals(result, len(names)),
        backlash_rad=float(plant.params.transmission.backlash_rad[index]),
        current_limit_a=float(config.arrays.current_limit_a[index]), config=config)


def recording_signals(result: LoopResult, count: int) -> dict[str, np.ndarray[Any, Any]]:
    """The runner's ``Recording.signals`` (names and dtypes) from a recorded loop result."""
    if result.measured is None or result.reference is None or result.status is None:
        msg = 'the loop ran without recording'
        raise ValueError(msg)
    signals: dict[str, np.ndarray[Any, Any]] = {}
    for name in MEASURED:
        signals[f'measured.{name}'] = result.measured[_MEASURED_ROWS[name]]
    signals['measured.dip_angle_rad'] = result.dip_angle_rad  # type: ignore[assignment]
    for name in REFERENCE:
        signals[f'reference.{name}'] = result.reference[_REFERENCE_ROWS[name]]
    for name in STATUS:
        dtype = _STATUS_DTYPES.get(name, np.float64)
        if name == 'fault':
            signals[f'status.{name}'] = np.zeros((result.steps, count), dtype=dtype)
        else:
            signals[f'status.{name}'] = result.status[_STATUS_ROWS[name]].astype(dtype)
    return signals
