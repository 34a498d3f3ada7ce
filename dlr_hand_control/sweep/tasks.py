"""One sample of a sweep: run an offline experiment on a perturbed plant, never raise.

:func:`run_sample` is what the engines execute, in this process, in a pool worker or on a
Dask worker. It returns a :class:`SampleResult` for every task: an experiment that raises, a
state that turns non-finite, or a joint or motor that reaches its mechanical stop is a
*failure* recorded with the sample's parameters, never an exception and never dropped.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from enum import StrEnum
from typing import TYPE_CHECKING, Any

import numpy as np

from dlr_hand_control.sweep.pid import PidGains, pid_factory
from dlr_hand_control.sweep.sampling import PlantSample

if TYPE_CHECKING:
    from collections.abc import Mapping

    from dlr_hand_control.experiments import ExperimentResult, Recording
    from dlr_hand_sim.plant import PlantParams

#: Experiments a sweep can run (fig7a has no pass/fail targets beyond "no switch").
SWEEP_EXPERIMENTS: tuple[str, ...] = ('fig7b', 'fig7c', 'fig7d')


class ControllerKind(StrEnum):
    """The controller under test."""

    SMC = 'smc'  #: the paper's parallel controller (sliding mode + impedance + observer)
    PID = 'pid'  #: the joint position PID baseline (:mod:`dlr_hand_control.sweep.pid`)


class FailureKind(StrEnum):
    """Why a sample failed (the simulation did not give a usable run)."""

    NON_FINITE = 'non_finite'  #: a state, measurement or command became NaN/inf
    AT_STOP = 'at_stop'        #: a joint reached its joint limit or the motor its end stop
    EXCEPTION = 'exception'    #: the experiment raised
    WORKER = 'worker'          #: the worker running it died or was lost


@dataclass(frozen=True)
class SampleTask:
    """Everything a worker needs for one run (plain data, pickles anywhere).

    Attributes:
        experiment: ``fig7b``, ``fig7c`` or ``fig7d``.
        controller: Which controller.
        sample: The perturbed plant.
        config_path: Controller params file ('' = config/joint_controller.yaml).
        pid_gains: Gains of the PID baseline (used when ``controller`` is PID).
    """

    experiment: str
    controller: ControllerKind
    sample: PlantSample
    config_path: str = ''
    pid_gains: PidGains = field(default_factory=PidGains)

    @property
    def key(self) -> tuple[int, str]:
        """``(sample index, controller)``: identifies a result in a sweep."""
        return self.sample.index, self.controller.value


@dataclass(frozen=True)
class TargetOutcome:
    """One target of issue 3 on one run: ``metric op limit``, the value and the verdict."""

    metric: str
    op: str
    limit: float
    value: float
    passed: bool

    @property
    def label(self) -> str:
        """``metric op limit`` (unique within an experiment)."""
        return f'{self.metric} {self.op} {self.limit:g}'


@dataclass(frozen=True)
class SampleResult:
    """The outcome of one task.

    Attributes:
        index: Sample number.
        controller: Controller (value of :class:`ControllerKind`).
        factors: ``(parameter, factor)`` pairs of the sample.
        failure: '' when the run completed sanely, else ``<FailureKind>: <details>``.
        targets: Every target with value and verdict (empty when no metrics exist).
        metrics: The experiment's metrics (float, int, bool or lists of floats).
        elapsed_s: Wall time of the run [s] (not compared: it differs from run to run).
    """

    index: int
    controller: str
    factors: tuple[tuple[str, float], ...]
    failure: str
    targets: tuple[TargetOutcome, ...]
    metrics: Mapping[str, Any]
    elapsed_s: float = field(default=0.0, compare=False)

    @property
    def key(self) -> tuple[int, str]:
        """``(sample index, controller)``."""
        return self.index, self.controller

    @property
    def failed(self) -> bool:
        """Whether the simulation failed (unstable, at a stop, exception, lost worker)."""
        return bool(self.failure)

    @property
    def passed(self) -> bool:
        """Whether the run completed and met every target."""
        return not self.failure and bool(self.targets) and all(t.passed for t in self.targets)

    def target(self, label: str) -> TargetOutcome | None:
        """The target with ``label`` (None if this run has no metrics)."""
        return next((t for t in self.targets if t.label == label), None)


def run_sample(task: SampleTask) -> SampleResult:
    """Run ``task``'s experiment on its plant; a failure is a result, not an exception."""
    from dlr_hand_control.experiments import run_experiment

    started = time.perf_counter()
    result: ExperimentResult | None = None
    failure = ''
    try:
        params = task.sample.plant_params()
        factory = (pid_factory(task.pid_gains) if task.controller is ControllerKind.PID
                   else None)
        with np.errstate(all='ignore'):
            result, recording = run_experiment(
                task.experiment, config_path=task.config_path or None, plant_params=params,
                obstacle_stiffness_nm_per_rad=task.sample.obstacle_stiffness_nm_per_rad,
                controller_factory=factory)
        failure = check_recording(recording, params)
    except Exception as err:  # any failure of one sample is recorded as such
        failure = f'{FailureKind.EXCEPTION}: {type(err).__name__}: {err}'
    return failed_or_complete(task, result, failure, time.perf_counter() - started)


def failed_or_complete(task: SampleTask, result: ExperimentResult | None, failure: str,
                       elapsed_s: float) -> SampleResult:
    """Assemble the :class:`SampleResult` of ``task``."""
    targets: tuple[TargetOutcome, ...] = ()
    metrics: dict[str, Any] = {}
    if result is not None:
        targets = tuple(TargetOutcome(t.metric, t.op, float(t.limit), _float(t.value),
                                      bool(t.passed) and not failure) for t in result.targets)
        metrics = {key: _plain(value) for key, value in result.metrics.items()}
    return SampleResult(task.sample.index, task.controller.value, task.sample.factors,
                        failure, targets, metrics, elapsed_s)


def check_recording(recording: Recording, params: PlantParams) -> str:
    """'' when the run stayed finite and away from the stops, else the failure's description.

    A joint at its joint limit or a motor at its roller-screw end stop means the controller
    drove the mechanism into its hard stops (for the PID pressing into an obstacle, or an
    unstable loop): the metrics of such a run say nothing about control.
    """
    signals = recording.signals
    for name in ('measured.joint_angle_rad', 'measured.motor_angle_rad',
                 'measured.joint_torque_nm', 'measured.motor_current_a',
                 'status.current_command_a'):
        bad = ~np.isfinite(signals[name])
        if bad.any():
            step, joint = (int(v) for v in np.argwhere(bad)[0])
            return (f'{FailureKind.NON_FINITE}: {name} of {recording.joint_names[joint]} at '
                    f't = {step * recording.dt_s:.3f} s')
    link, motor = params.link, params.motor
    checks = (
        ('measured.joint_angle_rad', 'joint', link.lower_limit_rad, link.upper_limit_rad),
        ('measured.motor_angle_rad', 'motor', link.lower_limit_rad - motor.travel_margin_rad,
         link.upper_limit_rad + motor.travel_margin_rad),
    )
    for name, what, lower, upper in checks:
        angle = signals[name]
        outside = (angle <= lower) | (angle >= upper)
        if outside.any():
            step, joint = (int(v) for v in np.argwhere(outside)[0])
            value = math.degrees(float(angle[step, joint]))
            return (f'{FailureKind.AT_STOP}: {what} of {recording.joint_names[joint]} at '
                    f'{value:.2f}° (stops {math.degrees(float(lower[joint])):.1f}° / '
                    f'{math.degrees(float(upper[joint])):.1f}°) at '
                    f't = {step * recording.dt_s:.3f} s')
    return ''


def worker_failure(task: SampleTask, err: BaseException) -> SampleResult:
    """The result of a task whose worker died or was lost (recorded, never dropped)."""
    return failed_or_complete(task, None, f'{FailureKind.WORKER}: {type(err).__name__}: {err}',
                              0.0)


def _float(value: Any) -> float:
    try:
        return float(value)
    except (TypeError, ValueError):
        return math.nan


def _plain(value: Any) -> Any:
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, np.ndarray | list | tuple):
        return [_plain(item) for item in value]
    if isinstance(value, bool | int | float | str) or value is None:
        return value
    return _float(value)
