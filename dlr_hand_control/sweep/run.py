"""Running a sweep: plan the tasks, skip what a resumed file holds, record as results come.

The controller is the one configured for the *nominal* bounds (config/joint_controller.yaml,
or ``--config``); it is the same for every sample, while the plant varies. Each sample runs
with every controller of the spec on the same plant, so their rates compare plant by plant.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

from dlr_hand_control.sweep.errors import ResultsFileError, SweepError
from dlr_hand_control.sweep.progress import ProgressBar
from dlr_hand_control.sweep.results import (
    ResultsWriter,
    SweepSpec,
    check_header,
    read_results,
)
from dlr_hand_control.sweep.sampling import (
    PARAMETERS,
    SweepParameter,
    design_bounds_ranges,
    draw_samples,
)
from dlr_hand_control.sweep.tasks import SWEEP_EXPERIMENTS, SampleResult, SampleTask

if TYPE_CHECKING:
    from collections.abc import Callable
    from pathlib import Path

    from dlr_hand_control.sweep.engine import Engine


@dataclass(frozen=True)
class SweepOutcome:
    """What a sweep produced (possibly interrupted).

    Attributes:
        spec: The sweep.
        results: Every finished result, sorted by (sample, controller).
        complete: Whether every task has a result.
        interrupted: Whether Ctrl-C stopped it.
        resumed: Results taken from the results file at the start.
        engine: Description of the engine that ran the new tasks.
        results_path: The results file.
    """

    spec: SweepSpec
    results: tuple[SampleResult, ...]
    complete: bool
    interrupted: bool
    resumed: int
    engine: str
    results_path: Path


def varied_parameters(experiment: str) -> dict[SweepParameter, bool]:
    """Which parameters an experiment varies: fig7b has no obstacle, so K_e stays nominal."""
    return {info.parameter: not (experiment == 'fig7b'
                                 and info.parameter is SweepParameter.OBSTACLE_STIFFNESS)
            for info in PARAMETERS}


def plan_tasks(spec: SweepSpec) -> tuple[SampleTask, ...]:
    """Every (sample, controller) task of ``spec``, in sample order.

    Raises:
        SweepError: on an unknown experiment or a bad count, spread, seed or method.
    """
    if spec.experiment not in SWEEP_EXPERIMENTS:
        msg = (f'unknown sweep experiment {spec.experiment!r}; expected one of '
               f'{", ".join(SWEEP_EXPERIMENTS)}')
        raise SweepError(msg)
    if not spec.controllers:
        msg = 'a sweep needs at least one controller'
        raise SweepError(msg)
    ranges = None
    if spec.design_bounds:
        from dlr_hand_control.control import load_controller_config
        from dlr_hand_control.experiments import JOINT

        config = load_controller_config(spec.config_path or None, (JOINT,))
        ranges = design_bounds_ranges(config.joints[0].bounds)
    samples = draw_samples(spec.samples, spread=spec.spread, seed=spec.seed, method=spec.method,
                           parameters=varied_parameters(spec.experiment), ranges=ranges)
    return tuple(SampleTask(spec.experiment, controller, sample, spec.config_path,
                            spec.pid_gains)
                 for sample in samples for controller in spec.controllers)


def run_sweep(
    spec: SweepSpec,
    *,
    engine: Engine,
    results_path: Path,
    resume: bool = False,
    progress: bool = True,
    on_result: Callable[[SampleResult], None] | None = None,
) -> SweepOutcome:
    """Run (or continue) a sweep, writing each result to ``results_path`` as it finishes.

    Args:
        spec: The sweep.
        engine: Where the tasks run.
        results_path: JSON-lines results file; must not exist unless ``resume``.
        resume: Continue the sweep recorded in ``results_path`` (a missing file starts anew).
        progress: Draw a progress bar on stderr.
        on_result: Called with every new result after it is written.

    Returns:
        The outcome; on Ctrl-C, ``interrupted`` with the results finished so far (they are
        in the file too).

    Raises:
        SweepError: bad spec.
        ResultsFileError: the file exists (not resuming), belongs to another sweep, or is
            malformed.
    """
    tasks = plan_tasks(spec)
    by_key = {task.key: task for task in tasks}
    done: dict[tuple[int, str], SampleResult] = {}
    resume_at: int | None = None
    if resume and results_path.exists():
        content = read_results(results_path)
        check_header(results_path, content.header, spec)
        for result in content.results:
            task = by_key.get(result.key)
            if task is None or task.sample.factors != result.factors:
                msg = (f'{results_path}: sample {result.index} ({result.controller}) does not '
                       "match this sweep's plan (different parameters or code)")
                raise ResultsFileError(msg)
            done[result.key] = result
        resume_at = content.good_bytes
    resumed = len(done)
    todo = [task for task in tasks if task.key not in done]
    bar = ProgressBar(len(tasks), done=resumed, enabled=progress)
    interrupted = False
    with ResultsWriter(results_path, spec, resume_at_bytes=resume_at) as writer:
        stream = engine.run(todo) if todo else iter(())
        try:
            for result in stream:
                writer.write(result)
                done[result.key] = result
                bar.advance(failed=result.failed)
                if on_result is not None:
                    on_result(result)
        except KeyboardInterrupt:
            interrupted = True
        finally:
            close = getattr(stream, 'close', None)
            if close is not None:
                close()
            bar.finish()
    results = tuple(done[key] for key in sorted(done, key=lambda k: (k[0], k[1])))
    return SweepOutcome(spec, results, len(results) == len(tasks), interrupted, resumed,
                        engine.description, results_path)
