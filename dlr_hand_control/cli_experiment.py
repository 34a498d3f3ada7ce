"""``dlr-hand experiment {fig7a,fig7b,fig7c,fig7d} --offline [--bag DIR] [--json]``.

Runs one of the paper's Fig. 7 experiments with plant and controller in one process (1 kHz
unless ``--rate``), prints the metrics and the targets of the controller issue, and with
``--json`` prints one JSON object of the metrics as the last line. ``--bag DIR`` also writes a
rosbag2/MCAP bag of the run with the ROS suite's topics. Exit code 0 when every target is met,
1 when one is missed, 2 for usage or configuration errors.

Without ``--offline`` the experiment runs over ROS (:data:`ROS_RUNNER`): hand_sim and a
joint_controller as processes, lockstep by default (``--realtime`` for the wall-clock loop),
with the same metrics, report and targets.
"""

from __future__ import annotations

import importlib
import json
import math
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

from dlr_hand_control.errors import ConfigError, DesignError, FastLoopUnavailableError
from dlr_hand_control.experiments import EXPERIMENT_NAMES, run_experiment
from dlr_hand_control.experiments.runner import ENGINE_ENV, ENGINES

if TYPE_CHECKING:
    import argparse

    from dlr_hand_control.experiments import ExperimentResult

#: Module that runs an experiment over ROS: ``run_over_ros(args) -> int``.
ROS_RUNNER = 'dlr_hand_control.experiment_ros'


def register(subparsers: Any) -> None:
    """Add the ``experiment`` subcommand to the umbrella CLI."""
    parser = subparsers.add_parser(
        'experiment',
        help="run one of the paper's Fig. 7 experiments and check its targets",
        description=('Run a Fig. 7 experiment on joint index_pip (the other joints hold '
                     'position): fig7a tendon hysteresis, fig7b position step 0-20°, fig7c '
                     'torque steps in contact, fig7d free/contact transition.'),
    )
    parser.add_argument('name', choices=EXPERIMENT_NAMES, help='the experiment')
    parser.add_argument('--offline', action='store_true',
                        help='plant and controller in this process (no ROS)')
    parser.add_argument('--bag', type=Path, default=None, metavar='DIR',
                        help='also write the run as a rosbag2 (MCAP) bag into DIR (new)')
    parser.add_argument('--json', action='store_true',
                        help='print the metrics as one JSON object on the last line')
    parser.add_argument('--config', type=Path, default=None, metavar='FILE',
                        help='controller params file (default: config/joint_controller.yaml)')
    parser.add_argument('--rate', type=float, default=1000.0, metavar='HZ',
                        help='control rate [Hz] (default 1000)')
    parser.add_argument('--no-backlash-compensation', action='store_true',
                        help='fig7b: switch the dynamic reference off')
    parser.add_argument('--no-observer', action='store_true',
                        help='fig7d: position control only (no parallel observer)')
    parser.add_argument('--engine', choices=ENGINES, default=None,
                        help='offline: auto (compiled loop when it reproduces the case, the '
                             'default), fast, or reference (the numpy classes); default from '
                             f"{ENGINE_ENV} (docs/benchmarks.md). Over ROS: the nodes' "
                             'engine parameter (auto, the default: compiled kernels when numba '
                             'is installed; fast: compiled; reference: numpy)')
    parser.add_argument('--realtime', action='store_true',
                        help='over ROS: hand_sim in realtime mode (wall-clock loop) instead of '
                             'lockstep (deterministic, simulation time)')
    parser.add_argument('--log-dir', type=Path, default=None, metavar='DIR',
                        help="over ROS: keep the nodes' output in DIR (default: a new "
                             'temporary directory)')
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run, print, return the exit code."""
    if not args.offline:
        return _run_over_ros(args)
    if not valid_rate(args.rate):
        return 2
    started = time.perf_counter()
    try:
        result, recording = run_experiment(
            args.name, backlash_compensation=not args.no_backlash_compensation,
            observer=not args.no_observer, config_path=args.config, dt_s=1.0 / args.rate,
            engine=args.engine)
    except (ConfigError, DesignError, FastLoopUnavailableError) as err:
        print(f'dlr-hand experiment: {err}', file=sys.stderr)
        return 2
    elapsed = time.perf_counter() - started
    return print_result(
        result, recording, heading=f'{result.name} (offline, {args.rate:g} Hz): '
                                   f'{result.description}',
        lines=[f'simulated {recording.time_s[-1] + recording.dt_s:.2f} s in {elapsed:.1f} s'],
        payload=result.as_json(), bag=args.bag, json_line=args.json)


def valid_rate(rate_hz: float) -> bool:
    """Whether ``--rate`` is usable; prints the reason when not."""
    if math.isfinite(rate_hz) and 10.0 <= rate_hz <= 100_000.0:
        return True
    print(f'dlr-hand experiment: --rate must be within 10..100000 Hz, got {rate_hz}',
          file=sys.stderr)
    return False


def print_result(result: ExperimentResult, recording: Any, *, heading: str, lines: list[str],
                 payload: dict[str, Any], bag: Path | None, json_line: bool) -> int:
    """The report of a run (offline or over ROS): metrics, targets, verdict, JSON line.

    Writes ``recording`` as a bag into ``bag`` when given. Returns the exit code: 0 when
    every target is met, 1 when one is missed, 2 when the bag cannot be written.
    """
    print(heading)
    for line in lines:
        print(f'  {line}')
    for line in _metric_lines(result):
        print(f'  {line}')
    for target in result.targets:
        print(f'  target: {target.describe()}')
    if bag is not None:
        code = _write_bag(recording, bag, payload)
        if code:
            return code
    print(f'  {"all targets met" if result.passed else "TARGETS MISSED"}')
    if json_line:
        print(json.dumps(payload))
    return 0 if result.passed else 1


def _write_bag(recording: Any, path: Path, payload: dict[str, Any]) -> int:
    from dlr_hand_control.bag import BagError
    from dlr_hand_control.experiments.bag_export import write_bag

    try:
        counts = write_bag(recording, path)
    except BagError as err:
        print(f'dlr-hand experiment: {err}', file=sys.stderr)
        return 2
    payload['bag'] = {'path': str(path), 'messages': counts}
    print(f'  bag: {path} ({sum(counts.values())} messages on {len(counts)} topics)')
    return 0


def _metric_lines(result: ExperimentResult) -> list[str]:
    lines = []
    for key, value in result.metrics.items():
        if isinstance(value, list):
            shown = ', '.join(f'{item:.4g}' for item in value)
            lines.append(f'{key}: [{shown}]')
        elif isinstance(value, float):
            lines.append(f'{key}: {value:.6g}')
        else:
            lines.append(f'{key}: {value}')
    return lines


def _run_over_ros(args: argparse.Namespace) -> int:
    try:
        module = importlib.import_module(ROS_RUNNER)
    except ModuleNotFoundError as err:
        if err.name != ROS_RUNNER:
            raise
        print('dlr-hand experiment: running over ROS is not available in this installation; '
              'use --offline', file=sys.stderr)
        return 2
    return int(module.run_over_ros(args))
