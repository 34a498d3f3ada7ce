"""PNG plots of a sweep: each target's metric against each swept parameter (matplotlib Agg).

One figure per target, ``<experiment>_<metric>_<op>.png``: a panel per parameter with the
parameter's value relative to nominal on x and the metric on y, a marker per plant and
controller (filled = target met, × = missed), the limit as a dashed line. Failed runs have no
value and are counted in the panel title. A last figure, ``<experiment>_pass_rates.png``,
shows the pass rate of every target per controller.
"""

from __future__ import annotations

import math
import re
from typing import TYPE_CHECKING

import numpy as np

from dlr_hand_control.sweep.report import ALL_TARGETS
from dlr_hand_control.sweep.sampling import DERIVED, PARAMETERS, analysis_factors

if TYPE_CHECKING:
    from pathlib import Path

    from dlr_hand_control.sweep.report import SweepReport

COLOURS = {'smc': '#1f77b4', 'pid': '#ff7f0e'}
_UNSAFE = re.compile(r'[^A-Za-z0-9_.-]+')
_OPS = {'<=': 'le', '>=': 'ge', '==': 'eq'}


def _filename(experiment: str, label: str) -> str:
    metric, op, limit = label.split(' ')
    return _UNSAFE.sub('_', f'{experiment}_{metric}_{_OPS.get(op, op)}_{limit}') + '.png'


def write_plots(report: SweepReport, directory: Path) -> list[Path]:
    """Write the figures into ``directory`` (created); return their paths."""
    import matplotlib as mpl

    mpl.use('Agg')
    import matplotlib.pyplot as plt

    directory.mkdir(parents=True, exist_ok=True)
    outcome = report.outcome
    experiment = outcome.spec.experiment
    labels = [t.label for t in report.controllers[0].targets] if report.controllers else []
    names = [info.parameter.value for info in PARAMETERS] + list(DERIVED)
    titles = {info.parameter.value: info.description for info in PARAMETERS}
    titles.update({name: 'ratio (current per speed)' if name.startswith('B_m') else
                   'ratio (current per acceleration)' for name in DERIVED})
    table = {r.key: analysis_factors(r.factors) for r in outcome.results}
    varied = [name for name in names
              if len({row[name] for row in table.values()}) > 1] or names
    columns = min(5, len(varied))
    rows = math.ceil(len(varied) / columns)
    paths = []
    for label in labels:
        metric, _, limit_text = label.split(' ')
        limit = float(limit_text)
        figure, axes = plt.subplots(rows, columns, figsize=(3.2 * columns, 2.8 * rows),
                                    squeeze=False, sharey=True)
        positive = True
        for panel, name in zip(axes.flat, varied, strict=False):
            failed_counts = []
            for summary in report.controllers:
                controller = summary.controller
                chosen = [r for r in outcome.results if r.controller == controller]
                x, y, ok = [], [], []
                failed = 0
                for result in chosen:
                    target = result.target(label)
                    if result.failed or target is None or not math.isfinite(target.value):
                        failed += 1
                        continue
                    x.append(table[result.key][name])
                    y.append(target.value)
                    ok.append(target.passed)
                failed_counts.append(f'{controller}: {failed}')
                xs, ys, oks = np.array(x), np.array(y), np.array(ok, dtype=bool)
                positive = positive and bool(np.all(ys > 0)) if ys.size else positive
                colour = COLOURS.get(controller, 'grey')
                panel.scatter(xs[oks], ys[oks], s=14, color=colour, label=f'{controller} met')
                panel.scatter(xs[~oks], ys[~oks], s=22, color=colour, marker='x',
                              label=f'{controller} missed')
            panel.axhline(limit, color='k', linestyle='--', linewidth=0.8)
            panel.set_xlabel(f'{name} / nominal')
            panel.set_title(f'{titles[name]}\nno value: {", ".join(failed_counts)}',
                            fontsize=7)
            panel.grid(alpha=0.3)
        for panel in list(axes.flat)[len(varied):]:
            panel.set_visible(False)
        for row in axes:
            row[0].set_ylabel(metric)
        if positive and limit > 0:
            for panel in axes.flat:
                panel.set_yscale('log')
        axes.flat[0].legend(fontsize=6)
        figure.suptitle(f'{experiment}: {label} vs parameters ({outcome.spec.samples} plants, '
                        f'±{100 * outcome.spec.spread:g} %)')
        figure.tight_layout()
        path = directory / _filename(experiment, label)
        figure.savefig(path, dpi=100)
        plt.close(figure)
        paths.append(path)
    paths.append(_pass_rates(report, directory, [ALL_TARGETS, *labels]))
    return paths


def _pass_rates(report: SweepReport, directory: Path, labels: list[str]) -> Path:
    import matplotlib.pyplot as plt

    experiment = report.outcome.spec.experiment
    figure, axis = plt.subplots(figsize=(8, 0.45 * len(labels) + 1.5))
    height = 0.8 / max(len(report.controllers), 1)
    positions = np.arange(len(labels))
    for offset, summary in enumerate(report.controllers):
        rates = [summary.rate] + [t.rate for t in summary.targets]
        axis.barh(positions + offset * height, [100.0 * r for r in rates], height=height,
                  color=COLOURS.get(summary.controller, 'grey'),
                  label=summary.controller.upper())
    axis.set_yticks(positions + 0.4 - height / 2, labels, fontsize=7)
    axis.invert_yaxis()
    axis.set_xlim(0, 100)
    axis.set_xlabel('plants meeting the target [%]')
    axis.axvline(95.0, color='k', linestyle='--', linewidth=0.8)
    axis.legend(fontsize=7)
    axis.set_title(f'{experiment}: pass rates ({report.outcome.spec.samples} plants, '
                   f'±{100 * report.outcome.spec.spread:g} %)')
    figure.tight_layout()
    path = directory / f'{experiment}_pass_rates.png'
    figure.savefig(path, dpi=100)
    plt.close(figure)
    return path
