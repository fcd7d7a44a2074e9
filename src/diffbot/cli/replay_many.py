"""``python -m diffbot replay-many DIR_OR_GLOB --out DIR``: every bag through the estimators, one
task per bag, on this machine or a dask cluster; each bag's outputs in its folder and a summary."""
from __future__ import annotations

import sys
import time
from pathlib import Path

from diffbot import config as cfg
from diffbot.cli.replay import add_settings_arguments, chosen_estimators, settings_from_args
from diffbot.cli.runner import add_runner_arguments, open_runner
from diffbot.replay import OutputExists


def add_parsers(sub) -> None:
    p = sub.add_parser('replay-many', help='replay many bags, one task per bag (here or on a dask cluster)',
                       description='Replay every bag of a folder (and its subfolders) or of a glob pattern '
                                   'through the estimators, as `replay` does, each into its own folder of '
                                   '--out, and write summary.csv and summary.md there. Exit code 1 when '
                                   'some bags failed (their rows say why), 2 for bad arguments.')
    p.add_argument('bags', metavar='DIR_OR_GLOB', help="a folder of bags, or a pattern ('fleet/**/*.bag')")
    p.add_argument('--out', required=True, metavar='DIR', help='output folder')
    p.add_argument('--force', action='store_true', help='overwrite existing outputs')
    add_runner_arguments(p, 'bag')
    add_settings_arguments(p)
    p.set_defaults(func=run)


def _error(message: str) -> int:
    print(f'diffbot replay-many: error: {message}', file=sys.stderr)
    return 2


def run(args) -> int:
    from diffbot.distributed import Progress
    from diffbot.replay_many import (ReplaySettings, bag_names, check_free, failed_bags, find_bags, replay_many,
                                     write_summary)
    out = Path(args.out)
    try:
        bags = find_bags(args.bags)
        if not bags:
            raise ValueError(f'no bags in {args.bags}')
        names = bag_names(bags)
        check_free(out, names, args.force)
        geometry, config, topics, mount = settings_from_args(args)
        settings = ReplaySettings(tuple(chosen_estimators(args)), topics, geometry, config, mount, args.imu_frame)
        runner = open_runner(args)
    except (cfg.ConfigError, ValueError, OutputExists, ConnectionError) as exc:
        return _error(str(exc))
    start = time.monotonic()
    progress = Progress('replay-many', 'bag')
    with runner:
        try:
            rows = replay_many(bags, names, out, settings, runner, progress)
        finally:
            progress.close()
    elapsed = time.monotonic() - start
    write_summary(rows, out, elapsed, runner.description)
    failed = failed_bags(rows)
    print(f'replayed {len(bags)} bags in {elapsed:.0f} s on {runner.description}: wrote {out}/summary.csv, '
          f'summary.md and a folder per bag')
    for bag, error in failed.items():
        print(f'diffbot replay-many: {bag} failed: {error}', file=sys.stderr)
    return 1 if failed else 0
