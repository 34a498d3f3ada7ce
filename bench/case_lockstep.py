"""Case 2: lockstep throughput -- simulated control steps per second over ROS.

hand_sim in lockstep (one plant period per complete command set) with one joint_controller for
the 12 joints (use_sim_time), so the loop runs as fast as the two processes and DDS allow.
Baseline: :mod:`bench.pingpong` in free mode (the next ping as soon as the answer is in), the
same two state messages and command, so its round trips per second are what rclpy and DDS
allow without the plant and the controller. Normal scheduling for both (lockstep needs no
timer on time). Medians over ``repeats`` windows of one run each.
"""

from __future__ import annotations

import tempfile
from pathlib import Path
from typing import TYPE_CHECKING, Any

from bench.case_realtime import loop_windows
from bench.common import median, ratio, target
from bench.loop import LoopSpec
from bench.pingpong import run_pingpong

if TYPE_CHECKING:
    from collections.abc import Callable

TITLE = 'Lockstep throughput: hand_sim + one controller vs ping-pong round trips'
RATIO_TARGET = 0.8


def run(*, smoke: bool, repeats: int, log: Callable[[str], None]) -> dict[str, Any]:
    """Case 2 (see the module docstring)."""
    repeats = max(1, min(repeats, 2) if smoke else repeats)
    window_s = 1.5 if smoke else 3.0
    with tempfile.TemporaryDirectory(prefix='bench-lockstep-') as tmp:
        work = Path(tmp)
        log(f'baseline: rclpy ping-pong, free running, {repeats} × {window_s:g} s')
        result = run_pingpong(work / 'pingpong', mode='free', warmup_s=1.0,
                              duration_s=window_s, windows=repeats)
        rate = median(w['round_trips_per_s'] for w in result['windows'])
        cores = result['cores']
        baseline = {
            'round_trips_per_s': rate,
            'cpu_us_per_round_trip_ping': 1e6 * cores['ping'] / rate,
            'cpu_us_per_round_trip_pong': 1e6 * cores['pong'] / rate,
        }
        spec = LoopSpec(controllers='one', priority=0, controller_priority=0, recorder=False,
                    lockstep=True)
        log(f'lockstep: {spec.label}, {repeats} × {window_s:g} s')
        metrics = loop_windows(spec, work / 'lockstep', window_s=window_s, repeats=repeats,
                               log=log, smoke=smoke)
    steps = metrics['step_rate_hz']
    ratios = {'steps_over_round_trips': ratio(steps, rate)}
    return {
        'case': 'lockstep', 'title': TITLE,
        'metrics': {'steps_per_s': steps, 'real_time_factor': steps / 1000.0,
                    **{k: v for k, v in metrics.items() if k.startswith('cpu')}},
        'baseline': baseline, 'ratios': ratios,
        'targets': [target('lockstep steps/s / ping-pong round trips/s',
                           ratios['steps_over_round_trips'], '>=', RATIO_TARGET, '×',
                           baseline=rate)],
        'notes': [f'{repeats} window(s) of {window_s:g} s; medians; normal scheduling',
                  "steps/s from hand_sim's diagnostics (steps over receipt times)"],
    }
