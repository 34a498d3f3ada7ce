"""``dlr-hand demo``: the main job (see :mod:`dlr_hand_control.demo`)."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import argparse


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``demo`` subcommand."""
    parser = subparsers.add_parser(
        'demo',
        help='run the whole hand: glove teleoperation, contact, recording and analysis',
        description=('Start hand_sim (with a virtual object every finger meets at its own '
                     'angle), one joint_controller per finger, glove_publisher (open, power '
                     'grasp, hold, release, pinch, open), glove_bridge and bag_recorder as '
                     'processes; run for --duration seconds of hand time; stop cleanly; analyse '
                     'the bag (per-joint table, PNG plots) and exit 0 only if the run was '
                     'healthy.'),
    )
    parser.add_argument('--duration', type=float, default=15.0, metavar='S',
                        help='hand time to run [s] (default 15)')
    mode = parser.add_mutually_exclusive_group()
    mode.add_argument('--lockstep', dest='lockstep', action='store_true', default=True,
                      help='simulation advances one step per complete command set (default; '
                           'deterministic, as fast as the machine allows)')
    mode.add_argument('--realtime', dest='lockstep', action='store_false',
                      help='simulation runs on the wall clock at 1 kHz')
    parser.add_argument('--bag', type=Path, metavar='DIR',
                        help='bag directory to create (default bags/demo-<timestamp>)')
    parser.add_argument('--no-record', dest='record', action='store_false',
                        help='do not record (and so do not analyse)')
    parser.add_argument('--glove-file', type=Path, metavar='CSV',
                        help='drive the hand from a recorded glove CSV file instead')
    parser.add_argument('--plots', type=Path, metavar='DIR',
                        help='where to write the PNG plots (default <bag>/plots)')
    parser.add_argument('--domain-id', type=int, metavar='ID',
                        help="ROS_DOMAIN_ID for the suite (default: the environment's)")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run the demo and return its exit code."""
    from dlr_hand_control.demo import DemoOptions, run_demo

    if not args.duration > 0:
        print('dlr-hand demo: --duration must be > 0', file=sys.stderr)
        return 2
    if args.glove_file is not None and not args.glove_file.is_file():
        print(f'dlr-hand demo: glove file {args.glove_file} does not exist', file=sys.stderr)
        return 2
    options = DemoOptions(duration_s=args.duration, lockstep=args.lockstep, bag=args.bag,
                          record=args.record, glove_file=args.glove_file, plots=args.plots,
                          domain_id=args.domain_id)
    return run_demo(options)
