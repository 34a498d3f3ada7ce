"""``dlr-hand sweep``: robustness of the controllers over perturbed plants (issue 10).

``dlr-hand sweep --experiment fig7b|fig7c|fig7d --controller smc|pid|both --samples N
[--spread 0.3] [--seed S] [--method uniform|lhs] [--workers W | --scheduler ADDRESS] [--json]
[--plots DIR] [--results FILE] [--resume]``

Draws N plants within ±spread of the defaults, runs the offline experiment on each with the
controller designed for the nominal bounds, writes every finished sample to the results file
(JSON lines) and prints the pass rates, the metric distributions and what breaks first.
With ``--json`` the last line is one JSON object of the report. Exit code 0 when the sweep
completed, 130 when interrupted (the results file keeps the finished samples; ``--resume``
continues), 2 for usage, configuration or results-file errors.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

from dlr_hand_control.errors import ConfigError, DesignError

if TYPE_CHECKING:
    import argparse

    from dlr_hand_control.sweep import Engine, SweepSpec

CONTROLLER_CHOICES = ('smc', 'pid', 'both')


def register(subparsers: Any) -> None:
    """Add the ``sweep`` subcommand to the umbrella CLI."""
    from dlr_hand_control.sweep.sampling import SamplingMethod
    from dlr_hand_control.sweep.tasks import SWEEP_EXPERIMENTS

    parser = subparsers.add_parser(
        'sweep',
        help='robustness sweep: pass rates of SMC and a PID over perturbed plants',
        description=('Run an offline Fig. 7 experiment on N plants whose J_m, B_m, K_I, R_m, '
                     'L_m, motor and link friction, backlash, tendon and obstacle stiffness '
                     'are perturbed within ±spread, with the controller designed for the '
                     'nominal bounds; report the fraction of plants meeting each target.'),
    )
    parser.add_argument('--experiment', required=True, choices=SWEEP_EXPERIMENTS)
    parser.add_argument('--controller', default='both', choices=CONTROLLER_CHOICES,
                        help='smc (the paper), pid (the baseline) or both (default)')
    parser.add_argument('--samples', type=int, required=True, metavar='N',
                        help='number of perturbed plants')
    parser.add_argument('--spread', type=float, default=0.3,
                        help='± fraction of each default (default 0.3)')
    parser.add_argument('--seed', type=int, default=0, help='sampling seed (default 0)')
    parser.add_argument('--method', default=SamplingMethod.LHS.value,
                        choices=[m.value for m in SamplingMethod],
                        help='uniform or Latin hypercube sampling (default lhs)')
    where = parser.add_mutually_exclusive_group()
    where.add_argument('--workers', type=int, default=None, metavar='W',
                       help='local worker processes (default: all cores; 1 = this process)')
    where.add_argument('--scheduler', default=None, metavar='ADDRESS',
                       help='run on a Dask distributed cluster, e.g. tcp://host:8786')
    parser.add_argument('--json', action='store_true',
                        help='print the report as one JSON object on the last line')
    parser.add_argument('--plots', type=Path, default=None, metavar='DIR',
                        help='write PNG plots of metric vs parameter into DIR')
    parser.add_argument('--results', type=Path, default=None, metavar='FILE',
                        help='JSON-lines results file (default '
                             'sweep-<experiment>-<method>-n<N>-spread<S>-seed<S>.jsonl)')
    parser.add_argument('--resume', action='store_true',
                        help='continue the sweep recorded in the results file')
    parser.add_argument('--config', type=Path, default=None, metavar='FILE',
                        help='controller params file (default: config/joint_controller.yaml)')
    parser.add_argument('--pid-gains', type=float, nargs=3, default=None,
                        metavar=('KP', 'KI', 'KD'),
                        help='PID gains [A/rad, A/(rad·s), A·s/rad] (default: the tuned ones)')
    parser.add_argument('--within-design-bounds', action='store_true',
                        help='draw J_m, B_m, K_I, R_m, L_m and the motor friction within the '
                             "controller's design bounds (bounds.* of the params file), the "
                             "other parameters within ±spread: the paper's claim proper")
    parser.add_argument('--no-progress', action='store_true', help='no progress bar')
    parser.set_defaults(func=run)


def default_results_path(spec: SweepSpec) -> Path:
    """``sweep-<experiment>-<method>-n<N>-spread<S>-seed<S>.jsonl`` in the working directory."""
    return Path(f'sweep-{spec.experiment}-{spec.method.value}-n{spec.samples}-'
                f'spread{spec.spread:g}-seed{spec.seed}.jsonl')


def build_spec(args: argparse.Namespace) -> SweepSpec:
    """The sweep of the command line (SweepError on bad values)."""
    from dlr_hand_control.sweep import ControllerKind, PidGains, SamplingMethod, SweepSpec
    from dlr_hand_control.sweep.sampling import check_spread

    controllers = ((ControllerKind.SMC, ControllerKind.PID) if args.controller == 'both'
                   else (ControllerKind(args.controller),))
    gains = PidGains() if args.pid_gains is None else PidGains(*args.pid_gains)
    spec = SweepSpec(args.experiment, controllers, args.samples, check_spread(args.spread),
                     args.seed, SamplingMethod(args.method),
                     str(args.config.resolve()) if args.config is not None else '', gains,
                     design_bounds=args.within_design_bounds)
    from dlr_hand_control.sweep.run import plan_tasks

    plan_tasks(spec)  # validates count, seed and method up front
    return spec


def build_engine(args: argparse.Namespace) -> Engine:
    """Inline for ``--workers 1``, a local pool by default, Dask with ``--scheduler``."""
    from dlr_hand_control.sweep import DaskEngine, InlineEngine, ProcessPoolEngine

    if args.scheduler is not None:
        return DaskEngine(args.scheduler)
    if args.workers == 1:
        return InlineEngine()
    return ProcessPoolEngine(args.workers)


def run(args: argparse.Namespace) -> int:
    """Run the sweep, print the report, return the exit code."""
    from dlr_hand_control.control import load_controller_config
    from dlr_hand_control.sweep import SweepError, format_report, report_json, run_sweep
    from dlr_hand_control.sweep import summarise as summarise_outcome

    try:
        spec = build_spec(args)
        load_controller_config(spec.config_path or None)  # a bad config fails here, once
        engine = build_engine(args)
    except (SweepError, ConfigError, DesignError) as err:
        print(f'dlr-hand sweep: {err}', file=sys.stderr)
        return 2
    path = args.results if args.results is not None else default_results_path(spec)
    try:
        outcome = run_sweep(spec, engine=engine, results_path=path, resume=args.resume,
                            progress=not args.no_progress)
    except SweepError as err:
        print(f'dlr-hand sweep: {err}', file=sys.stderr)
        return 2
    finally:
        engine.close()
    report = summarise_outcome(outcome)
    if outcome.resumed:
        print(f'resumed {path}: {outcome.resumed} runs were already there')
    print(format_report(report))
    print(f'results: {path}')
    payload = report_json(report)
    if args.plots is not None and outcome.results:
        from dlr_hand_control.sweep.plots import write_plots

        paths = write_plots(report, args.plots)
        payload['plots'] = [str(p) for p in paths]
        print(f'plots: {len(paths)} PNG files in {args.plots}')
    if outcome.interrupted:
        total = spec.samples * len(spec.controllers)
        print(f'dlr-hand sweep: interrupted; {len(outcome.results)} of {total} runs are in '
              f'{path}; run the same command with --resume to continue', file=sys.stderr)
    if args.json:
        print(json.dumps(payload))
    return 130 if outcome.interrupted else 0
