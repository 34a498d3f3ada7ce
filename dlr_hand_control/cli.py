"""The ``dlr-hand`` umbrella command.

Each subcommand lives in its own module that exposes ``register(subparsers)``; the module adds
one parser and sets ``func`` to a callable taking the parsed namespace and returning an exit code.
Modules are imported lazily by name so that ``dlr-hand --help`` stays fast and a broken optional
module names itself instead of breaking every command.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from collections.abc import Sequence

# Subcommand modules, in the order `dlr-hand --help` lists them.
SUBCOMMAND_MODULES: tuple[str, ...] = (
    'dlr_hand_control.cli_demo',
    'dlr_hand_sim.cli_plant',
    'dlr_hand_control.cli_design',
    'dlr_hand_control.cli_experiment',
    'dlr_hand_control.cli_glove',
    'dlr_hand_control.cli_bag',
    'dlr_hand_control.cli_bringup',
    'dlr_hand_control.cli_sweep',
)


def build_parser() -> argparse.ArgumentParser:
    """Build the top-level parser with every registered subcommand."""
    parser = argparse.ArgumentParser(
        prog='dlr-hand',
        description=('Tools for the emulated DLR four-finger hand: simulation, controller design, '
                     'experiments, bags and analysis.'),
    )
    subparsers = parser.add_subparsers(title='commands', dest='command', metavar='COMMAND')
    for module_name in SUBCOMMAND_MODULES:
        module = importlib.import_module(module_name)
        module.register(subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``dlr-hand``; returns the process exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, 'func', None) is None:
        parser.print_help()
        return 2
    try:
        return int(args.func(args))
    except KeyboardInterrupt:
        print('dlr-hand: interrupted', file=sys.stderr)
        return 130


if __name__ == '__main__':
    sys.exit(main())
