"""Case 6, realtime half: case 1's loop at 12, 24 and 48 joints (one, two and four hands).

One hand_sim simulating all joints (``joints`` = :func:`hand_joint_names`: the first hand's
plain names, then ``hand2_*``, ``hand4_*`` ...) and one joint_controller for all of them, with
bag_recorder, SCHED_FIFO 10 -- the single-controller configuration of case 1, grown. Reports
how the achieved rate, latency and CPU per process grow with the joints. The offline half of
case 6 is in case_offline.py. No targets (the issue asks how time and CPU grow).
"""

from __future__ import annotations

import tempfile
from pathlib import Path
from typing import TYPE_CHECKING, Any

from bench.case_realtime import loop_windows
from bench.common import ratio
from bench.loop import LoopSpec

if TYPE_CHECKING:
    from collections.abc import Callable

TITLE = 'Growth, realtime: the 1 kHz loop at 12, 24 and 48 joints'
HANDS = (1, 2, 4)


def run(*, smoke: bool, repeats: int, log: Callable[[str], None]) -> dict[str, Any]:
    """Case 6, realtime (see the module docstring)."""
    total_s = 2.0 if smoke else 9.0
    repeats = max(1, 1 if smoke else repeats)
    window_s = total_s / repeats
    metrics: dict[str, float] = {}
    with tempfile.TemporaryDirectory(prefix='bench-growth-') as tmp:
        for hands in HANDS[:2] if smoke else HANDS:  # smoke: the same code, two sizes
            spec = LoopSpec(controllers='one', hands=hands)
            log(f'{12 * hands} joints: {spec.label}, {repeats} × {window_s:g} s')
            values = loop_windows(spec, Path(tmp) / f'j{12 * hands}', window_s=window_s,
                                  repeats=repeats, log=log, smoke=smoke)
            metrics.update({f'j{12 * hands}.{name}': value for name, value in values.items()})
    ratios = {}
    for hands in HANDS[1:]:
        joints = 12 * hands
        if f'j{joints}.cpu_hand_sim' not in metrics:
            continue
        for name in ('cpu_hand_sim', 'cpu_joint_controller', 'latency_p50_us'):
            ratios[f'j{joints}_over_j12.{name}'] = ratio(metrics[f'j{joints}.{name}'],
                                                         metrics[f'j12.{name}'])
    return {
        'case': 'growth', 'title': TITLE, 'metrics': metrics,
        'baseline': {name.replace('j12.', ''): value for name, value in metrics.items()
                     if name.startswith('j12.')},
        'ratios': ratios, 'targets': [],
        'notes': [f'{repeats} window(s) of {window_s:g} s per size; medians',
                  'baseline = the 12-joint run of this case; ratios = 24 or 48 joints over 12'],
    }
