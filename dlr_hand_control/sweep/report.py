"""Summaries of a sweep: pass rates per target, metric distributions, what breaks first.

* **Pass rate** of a target: the fraction of plants whose run completed and met it. A failed
  run (non-finite, at a stop, exception, lost worker) meets no target.
* **Distribution** of a target's metric over the plants: the median, the p95 and the worst,
  ranked by how *bad* a value is for that target (large for ``<=``, small for ``>=``, far from
  the limit for ``==``; NaN and failed runs rank worst). "p95" is the value that 95 % of the
  plants meet or beat. Quantiles are empirical (the inverted CDF: a value some plant had).
* **What breaks first**: for each target some plants miss, the parameter (or the ratio
  B_m/K_I, J_m/K_I of two that act together) whose factor best separates the failing plants
  from the passing ones: the Mann–Whitney AUC of the factor
  (failing vs passing), reported as separation ``|2·AUC − 1|`` (0 = no relation, 1 = a clean
  threshold), the side (high/low values) where most failures are, and the open interval
  around nominal that holds no failing plant (between the failing factors nearest to 1 on
  each side, or the sampled extremes where a side has none;
  other parameters vary at the same time, so it is what the sample shows, not a proof).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from dlr_hand_control.sweep.results import encode_float
from dlr_hand_control.sweep.sampling import analysis_factors

if TYPE_CHECKING:
    from collections.abc import Sequence

    from dlr_hand_control.sweep.run import SweepOutcome
    from dlr_hand_control.sweep.tasks import SampleResult

ALL_TARGETS = 'all targets'
#: Attributions weaker than this are reported as "no single parameter".
MIN_SEPARATION = 0.3


@dataclass(frozen=True)
class Distribution:
    """Median, p95 and worst of one metric over the plants (NaN = a failed run's)."""

    median: float
    p95: float
    worst: float
    worst_failed: bool


@dataclass(frozen=True)
class TargetSummary:
    """One target over every plant of one controller."""

    label: str
    metric: str
    op: str
    limit: float
    passed: int
    total: int
    distribution: Distribution

    @property
    def rate(self) -> float:
        """Fraction of plants that met the target."""
        return self.passed / self.total if self.total else math.nan


@dataclass(frozen=True)
class Attribution:
    """The parameter that best separates the plants failing ``target`` from the others."""

    target: str
    failing: int
    total: int
    parameter: str
    separation: float
    side: str
    clear_low: float
    clear_high: float


@dataclass(frozen=True)
class ControllerSummary:
    """Everything the report says about one controller."""

    controller: str
    total: int
    passed_all: int
    failures: tuple[tuple[int, str], ...]
    targets: tuple[TargetSummary, ...]
    attributions: tuple[Attribution, ...]

    @property
    def rate(self) -> float:
        """Fraction of plants that met every target."""
        return self.passed_all / self.total if self.total else math.nan


@dataclass(frozen=True)
class SweepReport:
    """The report of a sweep."""

    outcome: SweepOutcome
    controllers: tuple[ControllerSummary, ...]


def _badness(op: str, limit: float, value: float) -> float:
    if math.isnan(value):
        return math.inf
    if op == '<=':
        return value
    if op == '>=':
        return -value
    return abs(value - limit)


def distribution(op: str, limit: float, values: Sequence[float],
                 failed: Sequence[bool]) -> Distribution:
    """Median, p95, worst of ``values`` ranked by badness for ``op limit``."""
    keyed = sorted(((math.inf if bad else _badness(op, limit, value), index)
                    for index, (value, bad) in enumerate(zip(values, failed, strict=True))))
    count = len(keyed)

    def at(quantile: float) -> int:
        return keyed[min(max(math.ceil(quantile * count) - 1, 0), count - 1)][1]

    worst = keyed[-1][1]
    return Distribution(float(values[at(0.5)]), float(values[at(0.95)]),
                        float(values[worst]), bool(failed[worst]))


def _auc(failing: np.ndarray, passing: np.ndarray) -> float:
    """P(a failing plant's factor > a passing plant's), ties count half."""
    greater = (failing[:, None] > passing[None, :]).mean()
    ties = (failing[:, None] == passing[None, :]).mean()
    return float(greater + 0.5 * ties)


def attribute(label: str, results: Sequence[SampleResult], passed: Sequence[bool]
              ) -> Attribution | None:
    """The parameter separating failing from passing plants best (None if all or none fail)."""
    mask = np.asarray(passed, dtype=bool)
    failing_count = int((~mask).sum())
    if failing_count in {0, len(results)}:
        return None
    best: tuple[float, str, float] | None = None
    table = [analysis_factors(r.factors) for r in results]
    factors = {name: np.array([row[name] for row in table]) for name in table[0]}
    for name, values in factors.items():
        if np.ptp(values) == 0.0:
            continue
        auc = _auc(values[~mask], values[mask])
        separation = abs(2.0 * auc - 1.0)
        if best is None or separation > best[0]:
            best = (separation, name, auc)
    if best is None:
        return Attribution(label, failing_count, len(results), '', 0.0, '', 1.0, 1.0)
    separation, name, auc = best
    failing = factors[name][~mask]
    below, above = failing[failing < 1.0], failing[failing >= 1.0]
    return Attribution(label, failing_count, len(results), name, separation,
                       'high' if auc > 0.5 else 'low',
                       float(below.max()) if below.size else float(factors[name].min()),
                       float(above.min()) if above.size else float(factors[name].max()))


def _target_labels(results: Sequence[SampleResult]) -> list[tuple[str, str, str, float]]:
    labels: dict[str, tuple[str, str, str, float]] = {}
    for result in results:
        for target in result.targets:
            labels.setdefault(target.label, (target.label, target.metric, target.op,
                                             target.limit))
    return list(labels.values())


def summarise_controller(controller: str, results: Sequence[SampleResult]
                         ) -> ControllerSummary:
    """Pass rates, distributions and attributions of one controller's results."""
    failed = [result.failed for result in results]
    targets = []
    attributions = []
    all_passed = [result.passed for result in results]
    overall = attribute(ALL_TARGETS, results, all_passed)
    if overall is not None:
        attributions.append(overall)
    for label, metric, op, limit in _target_labels(results):
        outcomes = [result.target(label) for result in results]
        values = [math.nan if t is None else t.value for t in outcomes]
        passed = [t is not None and t.passed and not r.failed
                  for t, r in zip(outcomes, results, strict=True)]
        targets.append(TargetSummary(label, metric, op, limit, sum(passed), len(results),
                                     distribution(op, limit, values, failed)))
        found = attribute(label, results, passed)
        if found is not None:
            attributions.append(found)
    failures = tuple((result.index, result.failure) for result in results if result.failed)
    return ControllerSummary(controller, len(results), sum(all_passed), failures,
                             tuple(targets), tuple(attributions))


def summarise(outcome: SweepOutcome) -> SweepReport:
    """The report of ``outcome``, one summary per controller of the spec."""
    summaries = []
    for controller in outcome.spec.controllers:
        results = [r for r in outcome.results if r.controller == controller.value]
        summaries.append(summarise_controller(controller.value, results))
    return SweepReport(outcome, tuple(summaries))


# --- text -------------------------------------------------------------------------------------


def _number(value: float) -> str:
    if math.isnan(value):
        return 'nan'
    if math.isinf(value):
        return '∞' if value > 0 else '−∞'
    return f'{value:.3g}'


def _rate(passed: int, total: int) -> str:
    return f'{passed}/{total} ({100.0 * passed / total:.0f} %)' if total else '—'


def _table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> list[str]:
    lines = ['| ' + ' | '.join(header) + ' |', '|' + '|'.join('---' for _ in header) + '|']
    lines += ['| ' + ' | '.join(row) + ' |' for row in rows]
    return lines


def format_report(report: SweepReport) -> str:
    """The report as text: a heading line and Markdown tables (paste into docs)."""
    outcome = report.outcome
    spec = outcome.spec
    names = [s.controller.upper() for s in report.controllers]
    ranges = (f'J_m, B_m, K_I, R_m, L_m, T_f_motor within the design bounds, the rest '
              f'±{100.0 * spec.spread:g} %' if spec.design_bounds
              else f'±{100.0 * spec.spread:g} % around the defaults')
    lines = [
        f'{spec.experiment} sweep: {spec.samples} plants, {spec.method.value}, '
        f'{ranges}, seed {spec.seed}; controllers '
        f'designed for the nominal bounds and kept fixed; ran on {outcome.engine}'
        + ('' if outcome.complete else
           f' — INCOMPLETE: {len(outcome.results)} of '
           f'{spec.samples * len(spec.controllers)} runs'),
        '',
        'Pass rates (fraction of plants meeting each target of issue 3):',
        '',
    ]
    labels = [t.label for t in report.controllers[0].targets] if report.controllers else []
    rows = [[ALL_TARGETS] + [_rate(s.passed_all, s.total) for s in report.controllers]]
    for label in labels:
        row = [f'`{label}`']
        for summary in report.controllers:
            target = next((t for t in summary.targets if t.label == label), None)
            row.append(_rate(target.passed, target.total) if target else '—')
        rows.append(row)
    rows.append(['simulation failures'] + [str(len(s.failures)) for s in report.controllers])
    lines += _table(['target', *names], rows)
    lines += ['', 'Metric distributions over the plants (median / p95 / worst; "fail" = a '
              'failed run):', '']
    rows = []
    for label in labels:
        row = [f'`{label}`']
        for summary in report.controllers:
            target = next((t for t in summary.targets if t.label == label), None)
            if target is None:
                row.append('—')
                continue
            d = target.distribution
            worst = 'fail' if d.worst_failed else _number(d.worst)
            row.append(f'{_number(d.median)} / {_number(d.p95)} / {worst}')
        rows.append(row)
    lines += _table(['metric', *names], rows)
    rows = []
    for summary in report.controllers:
        for found in summary.attributions:
            if found.parameter and found.separation >= MIN_SEPARATION:
                where = (f'{found.side}; none failed in ({found.clear_low:.2f}, '
                         f'{found.clear_high:.2f})× nominal')
                rows.append([summary.controller.upper(), f'`{found.target}`',
                             f'{found.failing}/{found.total}', found.parameter,
                             f'{found.separation:.2f}', where])
            else:
                rows.append([summary.controller.upper(), f'`{found.target}`',
                             f'{found.failing}/{found.total}', 'no single parameter',
                             f'{found.separation:.2f}', '—'])
    if rows:
        lines += ['', 'What breaks first (parameter that best separates failing plants; '
                  'separation = |2·AUC − 1|):', '']
        lines += _table(['controller', 'target', 'failing', 'parameter', 'separation',
                         'failures'], rows)
    for summary in report.controllers:
        for index, reason in summary.failures[:5]:
            lines.append(f'  {summary.controller} sample {index} failed: {reason}')
        if len(summary.failures) > 5:
            lines.append(f'  {summary.controller}: {len(summary.failures) - 5} more failures')
    return '\n'.join(lines)


def report_json(report: SweepReport) -> dict[str, Any]:
    """The report as one JSON-ready object (non-finite floats as strings)."""
    outcome = report.outcome
    spec = outcome.spec
    return {
        'experiment': spec.experiment, 'samples': spec.samples, 'spread': spec.spread,
        'seed': spec.seed, 'method': spec.method.value, 'engine': outcome.engine,
        'design_bounds': spec.design_bounds,
        'complete': outcome.complete, 'interrupted': outcome.interrupted,
        'results_file': str(outcome.results_path), 'pid_gains': spec.pid_gains.as_dict(),
        'controllers': {
            s.controller: {
                'plants': s.total, 'passed_all': s.passed_all,
                'pass_rate': encode_float(s.rate),
                'failures': [{'index': i, 'reason': r} for i, r in s.failures],
                'targets': {t.label: {
                    'passed': t.passed, 'pass_rate': encode_float(t.rate),
                    'median': encode_float(t.distribution.median),
                    'p95': encode_float(t.distribution.p95),
                    'worst': encode_float(t.distribution.worst),
                    'worst_is_failed_run': t.distribution.worst_failed,
                } for t in s.targets},
                'breaks_first': [{
                    'target': a.target, 'failing': a.failing, 'parameter': a.parameter,
                    'separation': a.separation, 'side': a.side,
                    'clear_range': [a.clear_low, a.clear_high],
                } for a in s.attributions],
            } for s in report.controllers
        },
    }
