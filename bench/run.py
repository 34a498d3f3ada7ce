"""``python -m bench.run``: run the benchmark cases, write results.json, render the doc.

Every ``bench/case_<name>.py`` is a case: ``run(*, smoke, repeats, log) -> dict`` with ``case``,
``title``, ``metrics``, ``baseline``, ``ratios`` (name: number), ``targets`` (name, value, op,
target, met, unit) and ``notes``. The runner imports them (a case listed in ``--cases`` whose
module is missing is skipped with a note), records machine facts and the load average before
and after, writes the results as JSON (NaN as null) and regenerates docs/benchmarks.md from
bench/benchmarks_template.md. A case that fails is recorded with its error and the others go
on. Exit code: 0 when every requested case ran (targets are reported, not enforced, unless
``--check``), 1 when a case failed or (with ``--check``) a target was missed, 2 for bad usage.
"""

from __future__ import annotations

import argparse
import importlib
import json
import math
import os
import sys
import time
import traceback
from datetime import UTC, datetime
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from collections.abc import Sequence

BENCH = Path(__file__).resolve().parent
ROOT = BENCH.parent
TEMPLATE = BENCH / 'benchmarks_template.md'
#: Cases in the order of the issue; others follow alphabetically.
ORDER = ('realtime', 'lockstep', 'offline', 'recording', 'analysis', 'growth')


def available_cases() -> list[str]:
    """Names of the ``bench/case_*.py`` modules, in :data:`ORDER`."""
    names = sorted(path.stem.removeprefix('case_') for path in BENCH.glob('case_*.py'))
    return sorted(names, key=lambda n: (ORDER.index(n) if n in ORDER else len(ORDER), n))


def build_parser() -> argparse.ArgumentParser:
    """The command line."""
    parser = argparse.ArgumentParser(
        prog='python -m bench.run',
        description='Run the benchmarks of docs/benchmarks.md (issue 8): each case beside a '
                    'baseline measured in the same run; print a table, write the results and '
                    'regenerate the doc.')
    parser.add_argument('--smoke', action='store_true',
                        help='a very short run of every case (same code paths, no figures)')
    parser.add_argument('--cases', default='',
                        help=f'comma-separated cases (default: all of {", ".join(ORDER)})')
    parser.add_argument('--repeats', type=int, default=3,
                        help='repeats (windows) per measurement; medians are reported')
    parser.add_argument('--out', type=Path, default=BENCH / 'results.json',
                        help='results file (JSON)')
    parser.add_argument('--doc', type=Path, default=ROOT / 'docs' / 'benchmarks.md',
                        help='Markdown file to regenerate from bench/benchmarks_template.md')
    parser.add_argument('--check', action='store_true',
                        help='exit with 1 when a target is missed')
    parser.add_argument('--render', type=Path, metavar='RESULTS',
                        help='run nothing: regenerate --doc from this results file (after '
                             'editing the template)')
    return parser


def _log(text: str, started: float) -> None:
    print(f'[bench {time.monotonic() - started:6.1f} s] {text}', flush=True)


def _clean(value: Any) -> Any:
    """JSON-able copy with NaN/inf as None."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {str(k): _clean(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_clean(v) for v in value]
    return value


def run_case(name: str, *, smoke: bool, repeats: int, started: float) -> dict[str, Any]:
    """Import and run one case; its result, or a record of its error."""
    module = importlib.import_module(f'bench.case_{name}')
    case_started = time.monotonic()

    def log(text: str) -> None:
        _log(f'{name}: {text}', started)

    try:
        result = dict(module.run(smoke=smoke, repeats=repeats, log=log))
    except Exception as err:  # a failed case is recorded; the others still run
        log(f'FAILED: {err}')
        return {'case': name, 'title': getattr(module, 'TITLE', name), 'error': str(err),
                'traceback': traceback.format_exc(), 'metrics': {}, 'baseline': {},
                'ratios': {}, 'targets': [], 'notes': [],
                'wall_s': time.monotonic() - case_started}
    result['wall_s'] = time.monotonic() - case_started
    missing = {'case', 'title', 'metrics', 'baseline', 'ratios', 'targets', 'notes'} - set(result)
    if missing:
        result['error'] = f'case result lacks {sorted(missing)}'
    return result


def _fmt(value: Any) -> str:
    if value is None:
        return '–'
    if isinstance(value, bool):
        return 'yes' if value else 'no'
    if isinstance(value, int | float):
        if isinstance(value, float) and not math.isfinite(value):
            return '–'
        magnitude = abs(value)
        if magnitude >= 1000:
            return f'{value:,.0f}'.replace(',', ' ')
        if magnitude >= 100:
            return f'{value:.0f}'
        if magnitude >= 10:
            return f'{value:.1f}'
        return f'{value:.3g}'
    return str(value)


def summary_rows(cases: Sequence[dict[str, Any]]) -> list[list[str]]:
    """One row per target (or per metric of a case without targets): the summary table."""
    rows = []
    for case in cases:
        if case.get('error'):
            rows.append([case['case'], 'FAILED: ' + case['error'].splitlines()[0][:80],
                         '–', '–', '–', '–', 'no'])
            continue
        if case.get('skipped'):
            rows.append([case['case'], case['skipped'], '–', '–', '–', '–', '–'])
            continue
        for item in case['targets']:
            rows.append([case['case'], item['name'], f'{_fmt(item["value"])} {item["unit"]}',
                         _fmt(item.get('baseline')), _fmt(item.get('ratio')),
                         f'{item["op"]} {_fmt(item["target"])}',
                         'yes' if item['met'] else '**no**'])
        if not case['targets']:
            rows.append([case['case'], 'no targets (see the case table)', '–', '–', '–', '–',
                         '–'])
    return rows


def markdown_table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    """A Markdown table."""
    lines = ['| ' + ' | '.join(header) + ' |', '|' + '---|' * len(header)]
    lines += ['| ' + ' | '.join(str(c).replace('|', '\\|') for c in row) + ' |' for row in rows]
    return '\n'.join(lines)


def case_table(case: dict[str, Any]) -> str:
    """Every metric of a case with its baseline and ratio (where one has the same name)."""
    if case.get('error'):
        return f'**Failed:** `{case["error"].splitlines()[0]}`'
    if case.get('skipped'):
        return f'*{case["skipped"]}*'
    rows = [[name, _fmt(value), _fmt(case['baseline'].get(name)), _fmt(case['ratios'].get(name))]
            for name, value in case['metrics'].items()]
    rows += [[f'baseline: {name}', '', _fmt(value), ''] for name, value in
             case['baseline'].items() if name not in case['metrics']]
    rows += [[f'ratio: {name}', '', '', _fmt(value)] for name, value in case['ratios'].items()
             if name not in case['metrics']]
    text = markdown_table(('metric', 'value', 'baseline', 'ratio'), rows)
    if case['targets']:
        text += '\n\n' + markdown_table(
            ('target', 'value', 'target', 'met'),
            [[t['name'], f'{_fmt(t["value"])} {t["unit"]}', f'{t["op"]} {_fmt(t["target"])} '
              f'{t["unit"]}', 'yes' if t['met'] else '**no**'] for t in case['targets']])
    if case.get('notes'):
        text += '\n\n' + '\n'.join(f'- {note}' for note in case['notes'])
    text += f'\n\n(case wall time {case.get("wall_s", 0.0):.0f} s)'
    return text


def render(results: dict[str, Any], template: str) -> str:
    """The doc: the template with ``{{machine}}``, ``{{summary}}``, ``{{case:NAME}}`` filled."""
    machine = results['machine']
    packages = ', '.join(f'{k} {v}' for k, v in machine['packages'].items())
    machine_text = (
        f'{machine["cpu_model"]}, {machine["cores_logical"]} logical cores '
        f'({machine["cores_physical"]} physical), {machine["memory_gb"]} GB; {machine["os"]}; '
        f'Python {machine["python"]}; {packages}; RMW {machine["rmw"]}; SCHED_FIFO '
        f'{"available" if machine["can_sched_fifo"] else "not available"}. Load average '
        f'before {results["load_before"]}, after {results["load_after"]}. Run '
        f'{results["started_utc"]}, {results["wall_s"]:.0f} s, repeats {results["repeats"]}'
        + (', **smoke run (figures not meaningful)**' if results['smoke'] else '') + '.')
    summary = markdown_table(('case', 'target', 'value', 'baseline', 'ratio', 'target',
                              'met'), summary_rows(results['cases']))
    text = template.replace('{{machine}}', machine_text).replace('{{summary}}', summary)
    extra = []
    for case in results['cases']:
        marker = '{{case:' + case['case'] + '}}'
        if marker in text:
            text = text.replace(marker, case_table(case))
        else:
            extra.append(f'## {case["title"]}\n\n{case_table(case)}\n')
    text = '\n'.join(line for line in text.splitlines()
                     if not (line.startswith('{{case:') and line.endswith('}}'))
                     ) + '\n'
    if extra:
        text += '\n' + '\n'.join(extra)
    return text


def print_summary(cases: Sequence[dict[str, Any]]) -> None:
    """The summary table on stdout."""
    rows = summary_rows(cases)
    widths = [max(len(str(row[i])) for row in [*rows, ['case', 'target', 'value', '', '',
                                                       'target', 'met']])
              for i in range(7)]
    print()
    for row in [['case', 'target', 'value', '', '', 'target', 'met'], *rows]:
        cells = [row[0], row[1], row[2], row[5], row[6].strip('*')]
        sizes = [widths[0], widths[1], widths[2], widths[5], widths[6]]
        print('  '.join(str(c).ljust(w) for c, w in zip(cells, sizes, strict=True)))


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point."""
    options = build_parser().parse_args(argv)
    if options.repeats < 1:
        print('bench.run: --repeats must be >= 1', file=sys.stderr)
        return 2
    if options.render is not None:
        results = json.loads(options.render.read_text())
        options.doc.write_text(render(results, TEMPLATE.read_text()))
        print(f'bench.run: {options.doc} rendered from {options.render}')
        return 0
    available = available_cases()
    wanted = [c.strip() for c in options.cases.split(',') if c.strip()] or available
    started = time.monotonic()
    from bench.common import machine_facts

    machine = machine_facts()
    load_before = [round(x, 2) for x in os.getloadavg()]
    _log(f'{len(wanted)} case(s): {", ".join(wanted)}; '
         f'{"smoke" if options.smoke else "full"} run, repeats {options.repeats}; load '
         f'{load_before}', started)
    cases: list[dict[str, Any]] = []
    for name in wanted:
        if name not in available:
            _log(f'{name}: skipped (no bench/case_{name}.py)', started)
            cases.append({'case': name, 'title': name, 'skipped':
                          f'skipped: bench/case_{name}.py does not exist', 'metrics': {},
                          'baseline': {}, 'ratios': {}, 'targets': [], 'notes': []})
            continue
        _log(f'{name}: start', started)
        result = run_case(name, smoke=options.smoke, repeats=options.repeats, started=started)
        _log(f'{name}: done in {result["wall_s"]:.1f} s', started)
        cases.append(result)
    results = {
        'started_utc': datetime.now(UTC).strftime('%Y-%m-%d %H:%M UTC'),
        'wall_s': time.monotonic() - started, 'smoke': options.smoke,
        'repeats': options.repeats, 'machine': machine, 'load_before': load_before,
        'load_after': [round(x, 2) for x in os.getloadavg()], 'cases': cases,
    }
    results = _clean(results)
    options.out.parent.mkdir(parents=True, exist_ok=True)
    options.out.write_text(json.dumps(results, indent=1, allow_nan=False) + '\n')
    options.doc.parent.mkdir(parents=True, exist_ok=True)
    options.doc.write_text(render(results, TEMPLATE.read_text()))
    print_summary(cases)
    _log(f'results: {options.out}; doc: {options.doc}', started)
    failed = [c['case'] for c in cases if c.get('error')]
    missed = [f'{c["case"]}: {t["name"]}' for c in cases for t in c.get('targets', [])
              if not t['met']]
    if failed:
        _log(f'failed cases: {", ".join(failed)}', started)
    if missed:
        _log(f'{len(missed)} target(s) missed', started)
    return 1 if failed or (options.check and missed) else 0


if __name__ == '__main__':
    sys.exit(main())
