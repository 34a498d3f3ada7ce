"""Case 1: the realtime closed loop at 1 kHz beside a bare rclpy ping-pong.

Runs: hand_sim + one joint_controller for all 12 joints + bag_recorder, hand_sim and the
controller under SCHED_FIFO 10 (what held 1 kHz before, docs/interfaces.md); then one
controller per finger with SCHED_FIFO on hand_sim only (config/bringup.yaml's scheduling: four
SCHED_FIFO controllers need nearly two cores and starve the recorder); then the single
controller under normal scheduling. Each run is measured in ``repeats`` consecutive windows
(30 s in all; 9 s for the normal-scheduling run) and the medians are reported. The smoke run
does the first configuration only.
Baseline: :mod:`bench.pingpong` in timer mode at 1 kHz, same messages, same scheduling,
measured before and after the loop runs (medians over both sets of windows).

Latency is measured inside hand_sim (its ``command_latency_histogram``): receipt of a command
minus the stamp of the state it answers, so no observer process or extra subscriber changes
the loop; the ping-pong measures the same way on its own side.
"""

from __future__ import annotations

import tempfile
from pathlib import Path
from typing import TYPE_CHECKING, Any

from bench.common import FIFO_PRIORITY, PERIOD_NS, Histogram, median, ratio, target
from bench.loop import SETTLE_S, Loop, LoopSpec
from bench.pingpong import run_pingpong

if TYPE_CHECKING:
    from collections.abc import Callable

TITLE = 'Realtime closed loop, 1 kHz: hand_sim + controllers + bag_recorder'
#: "1000 Hz sustained": the achieved rate may fall short of 1000 Hz by the late-cycle budget.
RATE_TARGET_HZ = 995.0
LATE_TARGET_PERCENT = 0.5
LATENCY_RATIO_TARGET = 1.3
CORES_TARGET = 1.5


def baseline_key(priority: int) -> str:
    """The results key of the baseline measured under ``priority`` (0: normal scheduling)."""
    return 'pingpong' if priority else 'pingpong_normal'


def baseline_rows(work_dir: Path, *, priority: int, window_s: float, repeats: int,
                  ) -> list[dict[str, float]]:
    """Per window of the timer-mode ping-pong: p50/p99/p99.9 round trip [µs], rate, CPU."""
    result = run_pingpong(work_dir, mode='timer', warmup_s=1.0, duration_s=window_s,
                          windows=repeats, priority=priority)
    rows = []
    cores = sum(result['cores'].values())
    for window in result['windows']:
        hist = Histogram.parse(window['latency_histogram'])
        sent = window['sent']
        rows.append({'p50': hist.percentile_us(0.5), 'p99': hist.percentile_us(0.99),
                     'p999': hist.percentile_us(0.999), 'rate': window['sent_per_s'],
                     'late': 100.0 * (1.0 - hist.at_most(PERIOD_NS) / sent) if sent else 0.0,
                     'cores': cores})
    return rows


def summarise_baseline(rows: list[dict[str, float]]) -> dict[str, float]:
    """Medians over the baseline windows (before and after the loop runs)."""
    return {
        'latency_p50_us': median(r['p50'] for r in rows),
        'latency_p99_us': median(r['p99'] for r in rows),
        'latency_p999_us': median(r['p999'] for r in rows),
        'rate_hz': median(r['rate'] for r in rows),
        'late_percent': median(r['late'] for r in rows),
        'cores_total': median(r['cores'] for r in rows),
    }


def loop_windows(spec: LoopSpec, work_dir: Path, *, window_s: float, repeats: int,
                 log: Callable[[str], None], smoke: bool = False) -> dict[str, float]:
    """Medians over ``repeats`` windows of one run of the loop ``spec``."""
    loop = Loop(spec, work_dir, work_dir / 'bag' if spec.recorder else None,
                settle_s=0.5 if smoke else SETTLE_S)
    windows = []
    try:
        for index in range(repeats):
            window = loop.measure(window_s)
            windows.append(window)
            if spec.lockstep:
                detail = f'{window["step_rate_hz"]:.0f} steps/s'
            else:
                detail = (f'{window["control_rate_hz"]:.1f} Hz, late '
                          f'{100 * window["late_fraction"]:.2f} %, p99 '
                          f'{window["latency_p99_us"]:.0f} µs')
            log(f'  window {index + 1}/{repeats}: {detail}, {window["cores_total"]:.2f} cores')
    finally:
        codes = loop.close()
    bad = {name: code for name, code in codes.items() if code != 0}
    if bad:
        log(f'  note: exit codes {bad}')
    out = {
        'control_rate_hz': median(w['control_rate_hz'] for w in windows),
        'step_rate_hz': median(w['step_rate_hz'] for w in windows),
        'cores_total': median(w['cores_total'] for w in windows),
    }
    if not spec.lockstep:
        out.update({
            'late_percent': median(100.0 * w['late_fraction'] for w in windows),
            'latency_p50_us': median(w['latency_p50_us'] for w in windows),
            'latency_p99_us': median(w['latency_p99_us'] for w in windows),
            'latency_p999_us': median(w['latency_p999_us'] for w in windows),
        })
    for name in windows[0]['cores']:
        out[f'cpu_{name}'] = median(w['cores'][name] for w in windows)
    if spec.lockstep:
        for name in windows[0]['cpu_us_per_step']:
            out[f'cpu_us_per_step_{name}'] = median(w['cpu_us_per_step'][name]
                                                    for w in windows)
    return out


def run(*, smoke: bool, repeats: int, log: Callable[[str], None]) -> dict[str, Any]:
    """Case 1 (see the module docstring)."""
    total_s = 4.0 if smoke else 30.0
    repeats = max(1, min(repeats, 2) if smoke else repeats)
    window_s = total_s / repeats
    runs = [('one', LoopSpec(controllers='one'))]
    if not smoke:  # the smoke run exercises the same code with one configuration
        runs += [('finger', LoopSpec(controllers='finger', controller_priority=0)),
                 ('one_normal', LoopSpec(controllers='one', priority=0, controller_priority=0))]
    metrics: dict[str, float] = {}
    baseline: dict[str, float] = {}
    ratios: dict[str, float] = {}
    targets: list[dict[str, Any]] = []
    with tempfile.TemporaryDirectory(prefix='bench-realtime-') as tmp:
        work = Path(tmp)
        priorities = sorted({spec.priority for _, spec in runs}, reverse=True)
        rows: dict[int, list[dict[str, float]]] = {priority: [] for priority in priorities}

        def measure_baseline(when: str) -> None:
            # Before and after the loop runs: the machine drifts within a run (baseline p99
            # 450-1 470 µs between runs of one day), and the median of both sides is the
            # fairer denominator for the loop windows measured in between.
            for priority in priorities:
                key = baseline_key(priority)
                log(f'baseline ({when}): rclpy ping-pong at 1 kHz, '
                    f'{"SCHED_FIFO " + str(priority) if priority else "normal scheduling"}')
                found = baseline_rows(work / f'{key}_{when}', priority=priority,
                                      window_s=min(window_s, 4.0 if priority else 2.0),
                                      repeats=repeats)
                baseline[f'{key}.latency_p99_us_{when}'] = median(r['p99'] for r in found)
                rows[priority] += found

        measure_baseline('before')
        loops: dict[str, dict[str, float]] = {}
        for key, spec in runs:
            # The comparison run under normal scheduling gets 30 % of the time (make bench's
            # budget of 8 minutes).
            run_window_s = 0.3 * window_s if key == 'one_normal' else window_s
            log(f'{key}: {spec.label}, {repeats} × {run_window_s:g} s')
            loops[key] = loop_windows(spec, work / key, window_s=run_window_s,
                                      repeats=repeats, log=log, smoke=smoke)
            metrics.update({f'{key}.{name}': value for name, value in loops[key].items()})
        if not smoke:
            measure_baseline('after')
        for priority in priorities:
            key = baseline_key(priority)
            baseline.update({f'{key}.{name}': value
                             for name, value in summarise_baseline(rows[priority]).items()})
        for key, spec in runs:
            values = loops[key]
            base = baseline_key(spec.priority)
            ratios[f'{key}.latency_p99_over_baseline'] = ratio(
                values['latency_p99_us'], baseline[f'{base}.latency_p99_us'])
            ratios[f'{key}.latency_p50_over_baseline'] = ratio(
                values['latency_p50_us'], baseline[f'{base}.latency_p50_us'])
            if key == 'one_normal':  # a comparison, not a configuration the issue targets
                continue
            targets += [
                target(f'{key}: control rate', values['control_rate_hz'], '>=',
                       RATE_TARGET_HZ, 'Hz', baseline=baseline[f'{base}.rate_hz']),
                target(f'{key}: late cycles', values['late_percent'], '<=',
                       LATE_TARGET_PERCENT, '%', baseline=baseline[f'{base}.late_percent']),
                target(f'{key}: latency p99 / baseline p99',
                       ratios[f'{key}.latency_p99_over_baseline'], '<=',
                       LATENCY_RATIO_TARGET, '×',
                       baseline=baseline[f'{base}.latency_p99_us']),
                target(f'{key}: CPU of all processes', values['cores_total'], '<=',
                       CORES_TARGET, 'cores', baseline=baseline[f'{base}.cores_total']),
            ]
    return {
        'case': 'realtime', 'title': TITLE, 'metrics': metrics, 'baseline': baseline,
        'ratios': ratios, 'targets': targets,
        'notes': [
            f'{repeats} window(s) of {window_s:g} s per run after a {SETTLE_S:g} s settle; '
            'medians; the baseline is measured before and after the loop runs (the smoke run: '
            'before only) and its medians are over both',
            f'one = one joint_controller for 12 joints, hand_sim and it under SCHED_FIFO '
            f'{FIFO_PRIORITY}; finger = one per finger, SCHED_FIFO on hand_sim only (as '
            'config/bringup.yaml; four SCHED_FIFO controllers starved the recorder); '
            'one_normal = normal scheduling for all',
            "latency = receipt in hand_sim minus the answered state's stamp (10 µs bins, "
            'upper edges); late = no answer within one period, per controller and state',
        ],
    }
