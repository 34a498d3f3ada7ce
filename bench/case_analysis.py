"""Case 5: ``dlr-hand analyze`` on the 60 s all-topics bag of case 4, beside a rosbags loop.

Figure: messages in the bag / wall time of reading and analysing it in one process
(``load_hand_data`` + ``analyze``, exactly what ``dlr-hand analyze`` runs; the command line as a
subprocess, with Python start and imports, is reported too). Baseline: a plain rosbags
``AnyReader`` loop that deserialises every message of the same bag. Medians over ``repeats``.
If case 4 did not leave a bag (``--cases analysis``), one is recorded first.
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

from bench.case_recording import BAG_DIR, record
from bench.common import ROOT, BenchError, median, ratio, target

if TYPE_CHECKING:
    from collections.abc import Callable

TITLE = 'Analysis: dlr-hand analyze messages/s vs. a rosbags deserialise loop'
RATIO_TARGET = 2.0


def analyze_time(bag: Path) -> tuple[float, int]:
    """Wall time [s] of reading and analysing ``bag`` in this process; the analysed count."""
    from dlr_hand_control.analysis import AnalysisOptions, analyze, load_hand_data

    started = time.perf_counter()
    data = load_hand_data(bag)
    report = analyze(data, AnalysisOptions())
    elapsed = time.perf_counter() - started
    if not report.joints:
        msg = f'dlr-hand analyze found no joints in {bag}'
        raise BenchError(msg)
    return elapsed, int(report.message_count)


def rosbags_rate(bag: Path) -> tuple[float, int]:
    """Messages/s of an AnyReader loop deserialising every message; the message count."""
    from rosbags.highlevel import AnyReader

    started = time.perf_counter()
    count = 0
    with AnyReader([bag]) as reader:
        deserialize = reader.deserialize
        for connection, _, data in reader.messages():
            deserialize(data, connection.msgtype)
            count += 1
    return count / (time.perf_counter() - started), count


def _bag_ready(smoke: bool) -> bool:
    marker = BAG_DIR.parent / 'all-topics.json'
    if not marker.exists() or not (BAG_DIR / 'metadata.yaml').exists():
        return False
    return bool(json.loads(marker.read_text()).get('smoke')) == smoke


def run(*, smoke: bool, repeats: int, log: Callable[[str], None]) -> dict[str, Any]:
    """Case 5 (see the module docstring)."""
    if not _bag_ready(smoke):
        with tempfile.TemporaryDirectory(prefix='bench-analysis-') as tmp:
            record(3.0 if smoke else 60.0, Path(tmp), BAG_DIR, log, smoke=smoke)
        (BAG_DIR.parent / 'all-topics.json').write_text(json.dumps({'smoke': smoke}))
    # At most two passes: one deserialising pass over the 60 s bag takes 10-20 s here.
    repeats = max(1, min(repeats, 1 if smoke else 2))
    analyze_rates, reader_rates = [], []
    analysed = total = 0
    analysed_rates = []
    for index in range(repeats):
        base, total = rosbags_rate(BAG_DIR)
        reader_rates.append(base)
        elapsed, analysed = analyze_time(BAG_DIR)
        rate = total / elapsed  # the bag's messages, as the baseline counts them
        analyze_rates.append(rate)
        analysed_rates.append(analysed / elapsed)
        log(f'  repeat {index + 1}/{repeats}: analyze {rate:.0f} msg/s, AnyReader '
            f'deserialise {base:.0f} msg/s')
    started = time.perf_counter()
    done = subprocess.run([sys.executable, '-m', 'dlr_hand_control.cli', 'analyze',
                           str(BAG_DIR), '--no-progress'], cwd=ROOT, capture_output=True,
                          text=True, check=False)
    cli_s = time.perf_counter() - started
    if done.returncode != 0:
        msg = f'dlr-hand analyze exited with {done.returncode}: {done.stderr[-2000:]}'
        raise BenchError(msg)
    metrics = {'analyze_messages_per_s': median(analyze_rates),
               'analyze_decoded_messages_per_s': median(analysed_rates),
               'analysed_messages': float(analysed), 'bag_messages': float(total),
               'cli_wall_s': cli_s, 'cli_messages_per_s': total / cli_s}
    baseline = {'anyreader_deserialize_messages_per_s': median(reader_rates)}
    ratios = {'analyze_over_anyreader': ratio(metrics['analyze_messages_per_s'],
                                              baseline['anyreader_deserialize_messages_per_s'])}
    return {
        'case': 'analysis', 'title': TITLE, 'metrics': metrics, 'baseline': baseline,
        'ratios': ratios,
        'targets': [target('analyze msgs/s / AnyReader deserialise msgs/s',
                           ratios['analyze_over_anyreader'], '>=', RATIO_TARGET, '×',
                           baseline=baseline['anyreader_deserialize_messages_per_s'])],
        'notes': [f'bag {BAG_DIR}: {total} messages; medians of {repeats}',
                  'both rates count every message of the bag; analyze decodes only the '
                  'topics it analyses (analysed_messages), the baseline deserialises all',
                  'cli = `dlr-hand analyze BAG` as a subprocess, with start-up and imports'],
    }
