"""``python -m diffbot compare``: every controller x estimator on the scenario suite, many seeds."""
from __future__ import annotations

import dataclasses
import sys
import time
from pathlib import Path

from diffbot import config as cfg
from diffbot.cli.runner import add_runner_arguments, open_runner


def add_parsers(sub) -> None:
    p = sub.add_parser('compare', help='every controller on every estimator over the scenario suite',
                       description='Run the suite of config/compare.yaml and write docs/results/compare.md '
                                   'and compare.png.')
    p.add_argument('--config', default=None, metavar='FILE', help='suite YAML (default config/compare.yaml)')
    p.add_argument('--seeds', type=int, default=None, help='override the number of seeds')
    p.add_argument('--scenarios', default=None, help='comma-separated scenario names (override)')
    p.add_argument('--out', default='docs/results', help='output folder (default docs/results)')
    add_runner_arguments(p, 'closed-loop run')
    p.set_defaults(func=run)


def run(args) -> int:
    """Exit code 0: every run done; 1: the report is written but some runs failed (listed in it);
    2: bad arguments or configuration, or the scheduler could not be used."""
    from diffbot.compare import failed_runs, load_compare_config, plot_results, run_suite, write_report
    from diffbot.distributed import Progress
    try:
        config = load_compare_config(args.config)
        if args.seeds is not None:
            config = dataclasses.replace(config, seeds=args.seeds)
        if args.scenarios:
            config = dataclasses.replace(config, scenarios=tuple(args.scenarios.split(',')))
        from diffbot.sim.scenario import load_scenario
        for name in config.scenarios:
            load_scenario(name)
        runner = open_runner(args)
    except (cfg.ConfigError, ValueError, ConnectionError) as exc:
        print(f'diffbot compare: error: {exc}', file=sys.stderr)
        return 2
    start = time.monotonic()
    progress = Progress('compare', 'run')
    with runner:
        try:
            results = run_suite(config, progress=progress, runner=runner)
        finally:
            progress.close()
    elapsed = time.monotonic() - start
    out = Path(args.out)
    text = write_report(results, config, out / 'compare.md', elapsed, runner.description)
    plot_results(results, config, out / 'compare.png')
    print(text)
    print(f'wrote {out}/compare.md and compare.png ({elapsed:.0f} s)')
    failures = failed_runs(results)
    if failures:
        print(f'diffbot compare: {len(failures)} runs failed (listed in {out}/compare.md)', file=sys.stderr)
        return 1
    return 0
