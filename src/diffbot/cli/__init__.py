"""``python -m diffbot``: one subcommand per job. Errors are one line on stderr and exit code 2.

Each subcommand lives in its own module (``SUBCOMMANDS``), imported only when that subcommand
runs (or for the full --help): a replay does not pay for the demo's or the benchmarks' imports.
"""
from __future__ import annotations

import argparse
import importlib
import sys

#: subcommand -> the module that defines its parser (``add_parsers``) and runs it.
SUBCOMMANDS = {'demo': 'diffbot.cli.demo', 'replay': 'diffbot.cli.replay',
               'replay-many': 'diffbot.cli.replay_many', 'sim': 'diffbot.cli.sim',
               'compare': 'diffbot.cli.compare', 'bench': 'diffbot.cli.bench',
               'check-imu': 'diffbot.cli.check_hw', 'check-encoders': 'diffbot.cli.check_hw',
               'check-motors': 'diffbot.cli.check_hw'}


def build_parser(only=None) -> argparse.ArgumentParser:
    """The parser of every subcommand, or of subcommand ``only``."""
    parser = argparse.ArgumentParser(prog='python -m diffbot',
                                     description='diffbot: EKF and LQR for a differential-drive robot.')
    sub = parser.add_subparsers(dest='command', metavar='COMMAND')
    modules = dict.fromkeys(m for name, m in SUBCOMMANDS.items() if only is None or name == only)
    for module in modules:                     # check_hw adds its three
        importlib.import_module(module).add_parsers(sub)
    return parser


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    first = next((a for a in argv if not a.startswith('-')), None)
    parser = build_parser(first if first in SUBCOMMANDS else None)
    args = parser.parse_args(argv)
    if not getattr(args, 'func', None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        print('interrupted', file=sys.stderr)
        return 130
