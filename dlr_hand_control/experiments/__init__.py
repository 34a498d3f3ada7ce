"""The paper's Fig. 7 experiments, run offline (plant and controller in one process).

Typical use::

    from dlr_hand_control.experiments import run_experiment
    result, recording = run_experiment('fig7b')
    print(result.metrics['final_error_deg'], result.passed)
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from dlr_hand_control.experiments.metrics import METRICS, ExperimentResult, Target
from dlr_hand_control.experiments.runner import Recording, run_scenario
from dlr_hand_control.experiments.scenarios import (
    EXPERIMENT_NAMES,
    JOINT,
    OBSTACLE_STIFFNESS_NM_PER_RAD,
    Scenario,
    fig7a,
    fig7b,
    fig7c,
    fig7d,
)

if TYPE_CHECKING:
    from collections.abc import Callable
    from pathlib import Path

    from dlr_hand_control.control import ControllerConfig
    from dlr_hand_control.experiments.runner import Engine, SteppedController
    from dlr_hand_sim.plant import PlantParams


def build_scenario(name: str, *, backlash_compensation: bool = True,
                   observer: bool = True) -> Scenario:
    """The scenario of experiment ``name`` with the ablation switches applied."""
    if name == 'fig7a':
        return fig7a()
    if name == 'fig7b':
        return fig7b(backlash_compensation=backlash_compensation)
    if name == 'fig7c':
        return fig7c()
    if name == 'fig7d':
        return fig7d(observer=observer)
    msg = f'unknown experiment {name!r}; expected one of {", ".join(EXPERIMENT_NAMES)}'
    raise ValueError(msg)


def run_experiment(
    name: str,
    *,
    backlash_compensation: bool = True,
    observer: bool = True,
    config_path: str | Path | None = None,
    plant_params: PlantParams | None = None,
    dt_s: float = 1e-3,
    obstacle_stiffness_nm_per_rad: float = OBSTACLE_STIFFNESS_NM_PER_RAD,
    controller_factory: Callable[[ControllerConfig], SteppedController] | None = None,
    engine: Engine | None = None,
) -> tuple[ExperimentResult, Recording]:
    """Run one experiment offline and compute its metrics.

    Args:
        name: ``fig7a``, ``fig7b``, ``fig7c`` or ``fig7d``.
        backlash_compensation: False disables the dynamic reference (fig7b ablation).
        observer: False disables the parallel observer: position control only (fig7d).
        config_path: Controller params file (default config/joint_controller.yaml).
        plant_params: Plant parameters (default: the hand_sim defaults).
        dt_s: Control period [s].
        obstacle_stiffness_nm_per_rad: K_e of the scenario's obstacles [N·m/rad].
        controller_factory: Builds the controller from the loaded config (default: the
            parallel controller); e.g. a baseline position controller.
        engine: ``auto`` (default), ``fast`` or ``reference``: how the loop is stepped
            (:func:`~dlr_hand_control.experiments.runner.run_scenario`).
    """
    scenario = build_scenario(name, backlash_compensation=backlash_compensation,
                              observer=observer)
    recording = run_scenario(
        scenario, config_path=config_path, plant_params=plant_params, dt_s=dt_s,
        obstacle_stiffness_nm_per_rad=obstacle_stiffness_nm_per_rad,
        controller_factory=controller_factory, engine=engine)
    return METRICS[name](recording), recording


__all__ = [
    'EXPERIMENT_NAMES',
    'JOINT',
    'ExperimentResult',
    'Recording',
    'Scenario',
    'Target',
    'build_scenario',
    'run_experiment',
    'run_scenario',
]
