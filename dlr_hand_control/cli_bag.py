"""``dlr-hand analyze``, ``dlr-hand bag-repair`` and ``dlr-hand bag-info``."""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any, TextIO

if TYPE_CHECKING:
    import argparse

#: Bags larger than this [bytes] get a progress bar on stderr.
PROGRESS_MIN_BYTES = 8_000_000
#: Mode switches listed per joint in the text output.
MAX_SWITCH_LINES = 10


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the bag subcommands to ``dlr-hand``."""
    analyze = subparsers.add_parser(
        'analyze', help='per-joint control metrics and Fig. 7 plots from a bag',
        description=('Analyse a recorded run: per joint the free-motion tracking error, step '
                     'settling and overshoot, mode switches, contact torque error, chattering, '
                     'current saturation and the realised impedance (K, B fitted on contact '
                     'samples) beside the desired K_d, B_d. A truncated bag or missing topics '
                     'are reported and what is there is analysed.'))
    analyze.add_argument('bag', type=Path, help='bag directory (or one .mcap file)')
    analyze.add_argument('--json', action='store_true',
                         help='print the metrics as one JSON object on the last line')
    analyze.add_argument('--plots', type=Path, metavar='DIR',
                         help='write fig7a..fig7d and overview PNGs into DIR')
    analyze.add_argument('--joints', nargs='+', metavar='JOINT',
                         help='analyse only these joints (default: all)')
    analyze.add_argument('--plot-joint', metavar='JOINT',
                         help='joint of the Fig. 7 panels (default: index_pip)')
    analyze.add_argument('--current-limit-a', type=float, metavar='A',
                         help='current limit [A] (default: bag metadata, else inferred)')
    analyze.add_argument('--kd', type=float, metavar='N·mm/rad',
                         help='desired stiffness K_d (default: bag metadata, else fit of τ_d)')
    analyze.add_argument('--bd', type=float, metavar='N·mm·s/rad', help='desired damping B_d')
    analyze.add_argument('--step-min-deg', type=float, default=2.0,
                         help='smallest reference change counted as a step [deg]')
    analyze.add_argument('--settle-band-deg', type=float, default=0.2,
                         help='settling band half-width [deg]')
    analyze.add_argument('--no-progress', action='store_true', help='no progress bar')
    analyze.set_defaults(func=run_analyze)

    repair = subparsers.add_parser(
        'bag-repair', help='recover a bag whose recorder was killed',
        description=('Rebuild metadata.yaml and complete MCAP files from a bag whose writer '
                     'died (SIGKILL, power loss): everything up to the last complete chunk is '
                     'recovered. Replaced files are kept as *.orig.'))
    repair.add_argument('bag', type=Path, help='bag directory')
    repair.add_argument('--no-backup', action='store_true',
                        help='delete replaced files instead of keeping *.orig')
    repair.add_argument('--json', action='store_true', help='also print a JSON summary')
    repair.set_defaults(func=run_repair)

    info = subparsers.add_parser('bag-info', help='topics, counts and time range of a bag',
                                 description='Show what a bag holds (from its metadata, or '
                                             'from scanning its files when it is unfinished).')
    info.add_argument('bag', type=Path, help='bag directory')
    info.add_argument('--json', action='store_true', help='print JSON instead of text')
    info.set_defaults(func=run_info)


class ProgressBar:
    """A plain stderr progress bar, redrawn at most 10 times a second."""

    def __init__(self, label: str, stream: TextIO = sys.stderr, width: int = 30) -> None:
        self._label = label
        self._stream = stream
        self._width = width
        self._last = 0.0
        self._shown = False

    def __call__(self, done: int, total: int) -> None:
        now = time.monotonic()
        if now - self._last < 0.1 and done < total:
            return
        self._last = now
        fraction = min(1.0, done / total) if total else 1.0
        filled = round(fraction * self._width)
        bar = '#' * filled + '.' * (self._width - filled)
        self._stream.write(f'\r{self._label} [{bar}] {100 * fraction:3.0f}% '
                           f'{done / 1e6:.1f}/{total / 1e6:.1f} MB')
        self._stream.flush()
        self._shown = True

    def close(self) -> None:
        """End the bar's line."""
        if self._shown:
            self._stream.write('\n')
            self._stream.flush()


def _bag_bytes(path: Path) -> int:
    if path.is_file():
        return path.stat().st_size
    return sum(p.stat().st_size for p in path.glob('*.mcap'))


def run_analyze(args: argparse.Namespace) -> int:
    """``dlr-hand analyze``."""
    from dlr_hand_control.analysis import AnalysisOptions, analyze, load_hand_data, write_plots
    from dlr_hand_control.bag import BagError

    bag: Path = args.bag
    if not bag.exists():
        print(f'dlr-hand analyze: bag {bag} does not exist', file=sys.stderr)
        return 2
    bar = None
    if not args.no_progress and _bag_bytes(bag) >= PROGRESS_MIN_BYTES:
        bar = ProgressBar(f'reading {bag.name}')
    started = time.perf_counter()
    try:
        data = load_hand_data(bag, joints=args.joints, progress=bar)
    except BagError as err:
        if bar is not None:
            bar.close()
        print(f'dlr-hand analyze: {err}', file=sys.stderr)
        return 2
    if bar is not None:
        bar.close()
    read_s = time.perf_counter() - started
    for problem in data.problems:
        print(f'dlr-hand analyze: note: {problem}', file=sys.stderr)
    if not data.joints:
        print(f'dlr-hand analyze: {bag} holds no joint data to analyse', file=sys.stderr)
        if args.json:
            print(json.dumps({'bag': str(bag), 'joints': {}, 'problems': list(data.problems)}))
        return 1
    options = AnalysisOptions(
        step_min_deg=args.step_min_deg, settle_band_deg=args.settle_band_deg,
        current_limit_a=args.current_limit_a, kd_nmm_per_rad=args.kd, bd_nmm_s_per_rad=args.bd)
    report = analyze(data, options)
    total_s = time.perf_counter() - started
    print(f'{bag}: {report.message_count} messages, {report.duration_s:.2f} s, '
          f'{len(report.joints)} joints (read {read_s:.2f} s, '
          f'{report.message_count / max(read_s, 1e-9):.0f} messages/s)')
    print(report.table())
    for joint in report.joints:
        for switch in joint.mode_switches[:MAX_SWITCH_LINES]:
            to = 'contact' if switch.to_contact else 'free'
            print(f'  {joint.joint}: switch to {to} at {switch.t_s:.4f} s')
        if len(joint.mode_switches) > MAX_SWITCH_LINES:
            print(f'  {joint.joint}: ... {len(joint.mode_switches) - MAX_SWITCH_LINES} more '
                  'switches (all of them are in --json)')
    plots: list[str] = []
    if args.plots is not None:
        plots = [str(p) for p in write_plots(data, args.plots, joint=args.plot_joint)]
        for path in plots:
            print(f'plot: {path}')
    if args.json:
        document: dict[str, Any] = report.to_dict()
        document['plots'] = plots
        document['analysis_s'] = total_s
        print(json.dumps(document, allow_nan=False, default=_json_default))
    return 0


def _json_default(value: object) -> object:
    msg = f'not JSON serialisable: {value!r}'
    raise TypeError(msg)


def run_repair(args: argparse.Namespace) -> int:
    """``dlr-hand bag-repair``."""
    from dlr_hand_control.bag import BagCorruptError, BagError, BagMissingError, repair_bag

    try:
        report = repair_bag(args.bag, keep_backup=not args.no_backup)
    except BagMissingError as err:
        print(f'dlr-hand bag-repair: {err}', file=sys.stderr)
        return 2
    except BagCorruptError as err:
        print(f'dlr-hand bag-repair: {err}', file=sys.stderr)
        return 1
    except BagError as err:
        print(f'dlr-hand bag-repair: {err}', file=sys.stderr)
        return 1
    print(f'{report.path}:')
    for line in report.summary_lines():
        print(f'  {line}' if not line.startswith('  ') else line)
    if args.json:
        print(json.dumps({
            'bag': str(report.path),
            'changed': report.changed,
            'messages': report.message_count,
            'topics': dict(report.topics),
            'start_ns': report.start_ns,
            'end_ns': report.end_ns,
            'metadata_written': report.metadata_written,
            'files': [{'name': f.name, 'status': f.status.name.lower(),
                       'messages': f.message_count, 'bytes_before': f.bytes_before,
                       'bytes_recovered': f.bytes_recovered, 'problem': f.problem,
                       'backup': f.backup} for f in report.files],
        }))
    return 0


def run_info(args: argparse.Namespace) -> int:
    """``dlr-hand bag-info``."""
    from dlr_hand_control.bag import BagCorruptError, BagMissingError, read_info, scan_counts

    try:
        info = read_info(args.bag)
    except BagMissingError as err:
        print(f'dlr-hand bag-info: {err}', file=sys.stderr)
        return 2
    except BagCorruptError as err:
        print(f'dlr-hand bag-info: {err}', file=sys.stderr)
        try:
            scan = scan_counts(args.bag)
        except (BagMissingError, BagCorruptError):
            return 1
        print(f'{args.bag} (unfinished; from scanning {len(scan.files)} file(s)):')
        for topic, count in sorted(scan.messages.items()):
            print(f'  {topic}: {count} messages in complete chunks')
        for problem in scan.problems:
            print(f'  {problem}')
        return 1
    duration_s = info.duration_ns / 1e9
    if args.json:
        print(json.dumps({
            'bag': str(info.path),
            'files': [str(f) for f in info.files],
            'start_ns': info.start_ns,
            'end_ns': info.end_ns,
            'duration_s': duration_s,
            'messages': info.message_count,
            'topics': {name: {'type': t.msgtype, 'messages': t.message_count,
                              'qos': [{'reliability': q.reliability.name.lower(),
                                       'durability': q.durability.name.lower(),
                                       'depth': q.depth} for q in t.qos]}
                       for name, t in info.topics.items()},
        }))
        return 0
    print(f'{info.path}: {info.message_count} messages, {duration_s:.3f} s, '
          f'{len(info.files)} file(s): {", ".join(f.name for f in info.files)}')
    width = max((len(n) for n in info.topics), default=5)
    for name, topic in sorted(info.topics.items()):
        rate = topic.message_count / duration_s if duration_s > 0 else 0.0
        qos = ', '.join(sorted({f'{q.reliability.name.lower()}/{q.durability.name.lower()}'
                                for q in topic.qos})) or 'no QoS recorded'
        print(f'  {name.ljust(width)}  {topic.message_count:8d}  {rate:8.1f} Hz  '
              f'{topic.msgtype}  [{qos}]')
    return 0
