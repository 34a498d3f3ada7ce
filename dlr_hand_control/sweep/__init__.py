"""Robustness sweeps: the paper's claim that bounds suffice, measured on perturbed plants.

Typical use::

    from pathlib import Path
    from dlr_hand_control.sweep import (ControllerKind, ProcessPoolEngine, SamplingMethod,
                                        SweepSpec, run_sweep, summarise, format_report)
    spec = SweepSpec('fig7b', (ControllerKind.SMC, ControllerKind.PID), samples=32,
                     spread=0.3, seed=0, method=SamplingMethod.LHS)
    engine = ProcessPoolEngine(2)
    try:
        outcome = run_sweep(spec, engine=engine, results_path=Path('fig7b.jsonl'))
    finally:
        engine.close()
    print(format_report(summarise(outcome)))

No rclpy import anywhere in this package; see docs/robustness.md.
"""

from __future__ import annotations

from dlr_hand_control.sweep.engine import DaskEngine, Engine, InlineEngine, ProcessPoolEngine
from dlr_hand_control.sweep.errors import ResultsFileError, SweepError
from dlr_hand_control.sweep.pid import PidController, PidGains, pid_factory, tune_pid
from dlr_hand_control.sweep.report import SweepReport, format_report, report_json, summarise
from dlr_hand_control.sweep.results import SweepSpec, read_results
from dlr_hand_control.sweep.run import SweepOutcome, plan_tasks, run_sweep
from dlr_hand_control.sweep.sampling import (
    PARAMETERS,
    PlantSample,
    SamplingMethod,
    SweepParameter,
    draw_samples,
)
from dlr_hand_control.sweep.tasks import (
    SWEEP_EXPERIMENTS,
    ControllerKind,
    FailureKind,
    SampleResult,
    SampleTask,
    run_sample,
)

__all__ = [
    'PARAMETERS',
    'SWEEP_EXPERIMENTS',
    'ControllerKind',
    'DaskEngine',
    'Engine',
    'FailureKind',
    'InlineEngine',
    'PidController',
    'PidGains',
    'PlantSample',
    'ProcessPoolEngine',
    'ResultsFileError',
    'SampleResult',
    'SampleTask',
    'SamplingMethod',
    'SweepError',
    'SweepOutcome',
    'SweepParameter',
    'SweepReport',
    'SweepSpec',
    'draw_samples',
    'format_report',
    'pid_factory',
    'plan_tasks',
    'read_results',
    'report_json',
    'run_sample',
    'run_sweep',
    'summarise',
    'tune_pid',
]
