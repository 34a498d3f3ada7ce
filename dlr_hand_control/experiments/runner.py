"""Closed loop of plant and controller in one process, recorded cycle by cycle.

Each cycle at ``t_k = k·dt``: sample the quintic reference, step the controller with the
measurement taken at ``t_k``, record, and advance the plant by ``dt`` with that command (zero
order hold). The controller serves all 12 joints; the joints other than the experiment's hold
their start angle.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Literal, Protocol

import numpy as np

from dlr_hand_control.control import (
    JointReference,
    ParallelController,
    QuinticTrajectory,
    evaluate,
    load_controller_config,
    retarget,
)
from dlr_hand_control.control.controller import ControllerStatus
from dlr_hand_control.errors import ConfigError
from dlr_hand_control.experiments.scenarios import (
    JOINT,
    OBSTACLE_DAMPING_NM_S_PER_RAD,
    OBSTACLE_STIFFNESS_NM_PER_RAD,
)
from dlr_hand_sim.plant import HandPlant, default_plant_params

if TYPE_CHECKING:
    from collections.abc import Callable
    from pathlib import Path

    from dlr_hand_control.control import ControllerConfig
    from dlr_hand_control.control.controller import MeasurementLike
    from dlr_hand_control.experiments.scenarios import Scenario
    from dlr_hand_sim.plant import PlantParams

FloatArray = np.ndarray[Any, np.dtype[np.float64]]

#: How :func:`run_scenario` steps the loop: ``auto`` = the compiled loop
#: (:mod:`.fast_loop`) when it reproduces this case, else the numpy reference classes;
#: ``fast`` = the compiled loop or an error; ``reference`` = always the numpy classes.
Engine = Literal['auto', 'fast', 'reference']
ENGINES: tuple[Engine, ...] = ('auto', 'fast', 'reference')
#: Environment variable that sets the default engine (e.g. ``reference`` for a sweep).
ENGINE_ENV = 'DLR_HAND_OFFLINE_ENGINE'


class SteppedController(Protocol):
    """What the runner steps: :class:`ParallelController` or another position controller."""

    def initial_state(self, measurement: MeasurementLike) -> Any:
        """The controller's memory at the start (from the first measurement)."""

    def step(self, state: Any, measurement: MeasurementLike, reference: JointReference,
             dt_s: float) -> tuple[FloatArray, Any, ControllerStatus]:
        """One cycle: (current command [A], new memory, status)."""

#: Per-cycle signals recorded for every joint, (steps, joints) each.
MEASURED = ('joint_angle_rad', 'joint_velocity_rad_s', 'joint_torque_nm', 'motor_angle_rad',
            'motor_velocity_rad_s', 'motor_current_a', 'environment_torque_nm')
REFERENCE = ('position_rad', 'velocity_rad_s', 'acceleration_rad_s2', 'effort_nm')
STATUS = ('mode', 'target_rad', 'target_velocity_rad_s', 'desired_torque_nm', 'surface',
          'current_command_a', 'law_current_a', 'correction_rad', 'contact_torque_nm',
          'saturated', 'switched', 'fault')


@dataclass(frozen=True)
class Recording:
    """Everything one offline run produced.

    Attributes:
        scenario: The experiment that ran.
        joint_names: Joints in array order.
        joint_index: Index of the experiment's joint.
        dt_s: Control period [s].
        time_s: (steps,) time of each cycle [s].
        stamp_ns: (steps,) simulation stamp of each cycle's measurement [ns].
        signals: ``measured.<name>``, ``reference.<name>``, ``status.<name>`` → (steps, n);
            ``measured.dip_angle_rad`` → (steps, fingers).
        backlash_rad: The plant's backlash at the experiment's joint [rad].
        current_limit_a: The controller's current limit at the experiment's joint [A].
        config: The controller configuration used.
    """

    scenario: Scenario
    joint_names: tuple[str, ...]
    joint_index: int
    dt_s: float
    time_s: FloatArray
    stamp_ns: np.ndarray[Any, np.dtype[np.int64]]
    signals: dict[str, np.ndarray[Any, Any]]
    backlash_rad: float
    current_limit_a: float
    config: ControllerConfig

    def joint(self, key: str) -> np.ndarray[Any, Any]:
        """The (steps,) series of ``key`` for the experiment's joint."""
        return self.signals[key][:, self.joint_index]

    def index_at(self, time_s: float) -> int:
        """Index of the first cycle at or after ``time_s``."""
        return int(np.searchsorted(self.time_s, time_s - 0.5 * self.dt_s))


def build_plant(scenario: Scenario, params: PlantParams | None = None, *,
                obstacle_stiffness_nm_per_rad: float = OBSTACLE_STIFFNESS_NM_PER_RAD
                ) -> HandPlant:
    """The default hand with the scenario's obstacles at the experiment's joint."""
    plant = HandPlant(params if params is not None else default_plant_params())
    index = plant.joint_names.index(JOINT)
    count = len(plant.joint_names)
    lower = np.full(count, -np.inf)
    upper = np.full(count, np.inf)
    lower[index] = scenario.lower_obstacle_rad
    upper[index] = scenario.upper_obstacle_rad
    return plant.with_environment(
        lower_obstacle_rad=lower, upper_obstacle_rad=upper,
        stiffness_nm_per_rad=obstacle_stiffness_nm_per_rad,
        damping_nm_s_per_rad=OBSTACLE_DAMPING_NM_S_PER_RAD)


def run_scenario(
    scenario: Scenario,
    *,
    config_path: str | Path | None = None,
    plant_params: PlantParams | None = None,
    dt_s: float = 1e-3,
    obstacle_stiffness_nm_per_rad: float = OBSTACLE_STIFFNESS_NM_PER_RAD,
    controller_factory: Callable[[ControllerConfig], SteppedController] | None = None,
    engine: Engine | None = None,
) -> Recording:
    """Run ``scenario`` offline and record every cycle.

    Args:
        scenario: The experiment.
        config_path: Controller params file (default config/joint_controller.yaml); the
            scenario's overrides apply on top.
        plant_params: Plant parameters (default: the hand_sim defaults).
        dt_s: Control period [s] (1 kHz by default).
        obstacle_stiffness_nm_per_rad: K_e of the scenario's obstacles [N·m/rad].
        controller_factory: Builds the controller from the loaded config (default:
            :class:`ParallelController`); e.g. a baseline position controller.
        engine: ``auto``, ``fast`` or ``reference`` (see :data:`Engine`); default: the
            ``DLR_HAND_OFFLINE_ENGINE`` environment variable, else ``auto``. Both paths give
            the same recording (test/test_fast_loop.py); ``auto`` falls back to the
            reference for another controller, sensor noise, or a fault during the run.

    Raises:
        ConfigError: for an unknown engine.
        FastLoopUnavailableError: with ``engine='fast'`` when the compiled loop cannot
            reproduce this case.
    """
    chosen = resolve_engine(engine)
    if chosen != 'reference':
        from dlr_hand_control.errors import FastLoopUnavailableError
        from dlr_hand_control.experiments.fast_loop import run_scenario_fast

        if controller_factory is not None:
            if chosen == 'fast':
                msg = 'the compiled loop runs the parallel controller only'
                raise FastLoopUnavailableError(msg)
        else:
            try:
                return run_scenario_fast(
                    scenario, config_path=config_path, plant_params=plant_params, dt_s=dt_s,
                    obstacle_stiffness_nm_per_rad=obstacle_stiffness_nm_per_rad)
            except FastLoopUnavailableError:
                if chosen == 'fast':
                    raise
    plant = build_plant(scenario, plant_params,
                        obstacle_stiffness_nm_per_rad=obstacle_stiffness_nm_per_rad)
    names = plant.joint_names
    index = names.index(JOINT)
    config = load_controller_config(config_path, names, overrides=scenario.controller_overrides)
    controller: SteppedController = (ParallelController(config) if controller_factory is None
                                     else controller_factory(config))
    start = np.zeros(len(names))
    start[index] = scenario.start_angle_rad
    state = plant.initial_state(start)
    measurement = plant.measure(state)
    memory = controller.initial_state(measurement)
    trajectory = QuinticTrajectory.hold(start)
    steps = round(scenario.duration_s / dt_s)
    signals = _allocate(steps, len(names))
    signals['measured.dip_angle_rad'] = np.zeros((steps, len(measurement.dip_angle_rad)))
    stamps = np.zeros(steps, dtype=np.int64)
    mask = np.arange(len(names)) == index
    pending = list(scenario.segments)
    for k in range(steps):
        now = k * dt_s
        while pending and pending[0].time_s <= now + 0.5 * dt_s:
            segment = pending.pop(0)
            target = JointReference(np.where(mask, segment.position_rad, start),
                                    np.where(mask, segment.velocity_rad_s, 0.0),
                                    np.zeros(len(names)), np.zeros(len(names)),
                                    np.zeros(len(names)))
            trajectory = retarget(trajectory, now, target, segment.duration_s, mask=mask)
        reference = evaluate(trajectory, now)
        command, memory, status = controller.step(memory, measurement, reference, dt_s)
        _record(signals, k, measurement, reference, status)
        stamps[k] = measurement.stamp_ns
        state, measurement = plant.step(state, command, dt_s)
    return Recording(
        scenario=scenario, joint_names=names, joint_index=index, dt_s=dt_s,
        time_s=np.arange(steps, dtype=np.float64) * dt_s, stamp_ns=stamps, signals=signals,
        backlash_rad=float(plant.params.transmission.backlash_rad[index]),
        current_limit_a=float(config.arrays.current_limit_a[index]), config=config)


def resolve_engine(engine: str | None) -> Engine:
    """``engine``, or the ``DLR_HAND_OFFLINE_ENGINE`` default, checked."""
    value = engine if engine is not None else os.environ.get(ENGINE_ENV, '') or 'auto'
    for known in ENGINES:
        if value == known:
            return known
    source = 'engine' if engine is not None else ENGINE_ENV
    msg = f'{source} must be one of {", ".join(ENGINES)}, got {value!r}'
    raise ConfigError(msg)


def _allocate(steps: int, count: int) -> dict[str, np.ndarray[Any, Any]]:
    signals: dict[str, np.ndarray[Any, Any]] = {}
    for name in MEASURED:
        signals[f'measured.{name}'] = np.zeros((steps, count))
    for name in REFERENCE:
        signals[f'reference.{name}'] = np.zeros((steps, count))
    dtypes = {'mode': np.int8, 'saturated': bool, 'switched': bool, 'fault': np.int8}
    for name in STATUS:
        signals[f'status.{name}'] = np.zeros((steps, count), dtype=dtypes.get(name, np.float64))
    return signals


def _record(signals: dict[str, np.ndarray[Any, Any]], k: int, measurement: Any,
            reference: JointReference, status: ControllerStatus) -> None:
    for name in MEASURED:
        signals[f'measured.{name}'][k] = getattr(measurement, name)
    signals['measured.dip_angle_rad'][k] = measurement.dip_angle_rad
    for name in REFERENCE:
        signals[f'reference.{name}'][k] = getattr(reference, name)
    for name in STATUS:
        signals[f'status.{name}'][k] = getattr(status, name)
