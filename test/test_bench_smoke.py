"""The benchmark suite cannot rot: a smoke run of every case, and its bookkeeping.

``python -m bench.run --smoke`` runs every ``bench/case_*.py`` for a few seconds (same code
paths as ``make bench``: real node processes, the ping-pong baseline, recording, analysis). The
test checks that every case ran and produced finite numbers and that the doc was rendered. It
does not check targets: the benchmark reports them (issue 8), and a smoke run's figures on a
loaded machine mean nothing.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

from bench.common import Histogram, median, target
from bench.run import available_cases, render
from dlr_hand_sim.sim_core import CommandLatency, decode_latency_histogram, latency_percentile_ns

ROOT = Path(__file__).resolve().parents[1]
#: Wall-clock guard for the subprocess; the smoke run's budget is 90 s on a quiet machine, and
#: the shared 2-core machine under other suites' load can take several times as long.
SMOKE_TIMEOUT_S = 600


def _numbers(mapping: dict[str, object]) -> list[tuple[str, object]]:
    return [(name, value) for name, value in mapping.items()
            if not (isinstance(value, int | float) and not isinstance(value, bool)
                    and math.isfinite(value))]


@pytest.mark.ros
def test_smoke_run_of_every_case(tmp_path: Path) -> None:
    """Every case runs, reports finite metrics/baselines/ratios and well-formed targets."""
    out, doc = tmp_path / 'results.json', tmp_path / 'benchmarks.md'
    env = {**os.environ, 'BENCH_WORK_DIR': str(tmp_path / 'work')}
    done = subprocess.run([sys.executable, '-m', 'bench.run', '--smoke', '--out', str(out),
                           '--doc', str(doc)], cwd=ROOT, env=env, capture_output=True,
                          text=True, timeout=SMOKE_TIMEOUT_S, check=False)
    assert done.returncode == 0, done.stdout[-4000:] + done.stderr[-4000:]
    results = json.loads(out.read_text())
    assert results['smoke'] is True
    assert results['machine']['cores_logical'] >= 1
    assert 'numpy' in results['machine']['packages']
    cases = {case['case']: case for case in results['cases']}
    assert sorted(cases) == sorted(available_cases())
    for name, case in cases.items():
        assert 'error' not in case, f'{name}: {case.get("error")}'
        assert case['metrics'], f'{name} reported no metrics'
        for part in ('metrics', 'baseline', 'ratios'):
            bad = _numbers(case[part])
            assert not bad, f'{name} {part}: not finite numbers: {bad}'
        for item in case['targets']:
            assert item['op'] in {'>=', '<='}
            assert isinstance(item['met'], bool)
            assert math.isfinite(item['value']) and math.isfinite(item['target']), item
    # Cases with a baseline of the same run report ratios to it (issue 8).
    for name in ('realtime', 'lockstep', 'recording', 'analysis'):
        assert cases[name]['baseline'] and cases[name]['ratios'], name
    # Recording: per topic published vs. in the bag, for the 1 kHz topics at least.
    metrics = cases['recording']['metrics']
    for topic in ('hand_joint_states', 'hand_motor_states', 'hand_motor_current_command'):
        assert metrics[f'published.{topic}'] > 0
        assert metrics[f'in_bag.{topic}'] >= metrics[f'published.{topic}'] - \
            metrics[f'lost.{topic}']
    text = doc.read_text()
    assert '{{' not in text
    for case in cases.values():
        assert case['title'] in text or f'{case["case"]}' in text
    assert '| case | target | value | baseline | ratio | target | met |' in text
    assert 'smoke run' in text


def test_runner_help() -> None:
    """``python -m bench.run --help`` documents the options."""
    done = subprocess.run([sys.executable, '-m', 'bench.run', '--help'], cwd=ROOT,
                          capture_output=True, text=True, timeout=60, check=True)
    for option in ('--smoke', '--cases', '--repeats', '--out', '--doc'):
        assert option in done.stdout


def test_latency_histogram_round_trip_and_percentiles() -> None:
    """hand_sim's histogram: encode/decode, window by subtraction, upper-edge percentiles."""
    hist = CommandLatency(bin_ns=10_000, bins=100)
    for latency_us in [100] * 90 + [500] * 9 + [5000]:  # 5 ms lands in the overflow bin
        hist.record(latency_us * 1000)
    hist.record(-5)  # a clock step: counted, in the first bin
    before = Histogram.parse(hist.encode())
    assert before.total == 101
    assert decode_latency_histogram(hist.encode())[1][99] == 1  # overflow bin
    # Upper edges: 100 µs lies in bin 10 (100-110 µs).
    assert before.percentile_us(0.5) == pytest.approx(110.0)
    assert before.percentile_us(0.99) == pytest.approx(510.0)
    assert before.percentile_us(1.0) == pytest.approx(1000.0)  # overflow bin's edge
    for _ in range(10):
        hist.record(2_000)  # 2 µs
    window = Histogram.parse(hist.encode()).minus(before)
    assert window.total == 10
    assert window.percentile_us(0.5) == pytest.approx(10.0)
    assert window.at_most(10_000) == 10
    assert math.isnan(latency_percentile_ns(10_000, {}, 0.5))
    with pytest.raises(ValueError, match='not a latency histogram'):
        decode_latency_histogram('x;1:2')


def test_targets_and_render() -> None:
    """Targets compare as stated (NaN never meets one); the doc fills every placeholder."""
    assert target('rate', 999.0, '>=', 995.0, 'Hz')['met']
    assert not target('late', 0.6, '<=', 0.5, '%')['met']
    assert not target('nan', math.nan, '<=', 1.0, '')['met']
    assert median([3.0, math.nan, 1.0, 2.0]) == 2.0
    case = {'case': 'demo', 'title': 'Demo case', 'metrics': {'rate_hz': 990.0},
            'baseline': {'rate_hz': 1000.0}, 'ratios': {'rate_hz': 0.99},
            'targets': [target('rate', 990.0, '>=', 995.0, 'Hz', baseline=1000.0, ratio=0.99)],
            'notes': ['a note'],
            'wall_s': 1.0}
    results = {'machine': {'cpu_model': 'cpu', 'cores_logical': 2, 'cores_physical': 1,
                           'memory_gb': 1.0, 'os': 'os', 'python': '3', 'packages': {},
                           'rmw': 'rmw', 'can_sched_fifo': True},
               'load_before': [1, 1, 1], 'load_after': [1, 1, 1], 'started_utc': 'now',
               'wall_s': 1.0, 'repeats': 1, 'smoke': False, 'cases': [case]}
    text = render(results, 'M {{machine}}\n\n{{summary}}\n\n{{case:demo}}\n{{case:other}}\n')
    assert '{{' not in text
    assert '| demo | rate | 990 Hz | 1 000 | 0.99 | >= 995 | **no** |' in text
    assert '| rate_hz | 990 | 1 000 | 0.99 |' in text
