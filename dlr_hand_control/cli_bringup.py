"""``dlr-hand bringup``: start hand_sim and the controllers as separate processes."""

from __future__ import annotations

import sys
from typing import TYPE_CHECKING

from dlr_hand_control.bringup import SIM_MODES, run_bringup
from dlr_hand_control.errors import ConfigError

if TYPE_CHECKING:
    import argparse


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``bringup`` subcommand."""
    parser = subparsers.add_parser(
        'bringup',
        help='start the node suite (hand_sim + one joint_controller per finger) as processes',
        description=('Start the nodes described in a bringup file as separate processes, '
                     'prefix their log lines with the node name, forward Ctrl-C/SIGTERM, and '
                     'stop everything when one node dies (exit code non-zero then). DDS '
                     'discovery stays on this host (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST) '
                     'unless the environment already sets it.'),
    )
    parser.add_argument('--config', metavar='FILE',
                        help='bringup description (default: config/bringup.yaml)')
    parser.add_argument('--domain-id', type=int, metavar='ID',
                        help="ROS_DOMAIN_ID for every node (default: the file's ros_domain_id, "
                             "else the environment's)")
    parser.add_argument('--sim-mode', choices=SIM_MODES,
                        help="override the file's sim_mode (lockstep also sets use_sim_time "
                             'on every other node)')
    parser.add_argument('--dry-run', action='store_true',
                        help='print the command of every node and exit')
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run the bringup; exit code 2 on a configuration error."""
    try:
        return run_bringup(args.config, domain_id=args.domain_id, sim_mode=args.sim_mode,
                           dry_run=args.dry_run)
    except ConfigError as err:
        print(f'dlr-hand bringup: {err}', file=sys.stderr)
        return 2
