"""``python -m diffbot bench [--quick]``: the cost of each part of the stack, as docs/results/bench.md."""
from __future__ import annotations

import sys
from pathlib import Path


def add_parsers(sub) -> None:
    p = sub.add_parser('bench', help='benchmark the EKF, the controllers, replay, simulation and compare',
                       description='Measure each figure of issue 9 (median and p99 over repeated runs, '
                                   'comparisons as ratios in the same run), print them and write them '
                                   'to docs/results/bench.md.')
    p.add_argument('--quick', action='store_true', help='tiny sizes (seconds): checks that every figure runs')
    p.add_argument('--out', default=None, metavar='FILE',
                   help='report file (default docs/results/bench.md; with --quick, bench-quick.md)')
    p.add_argument('--bag-dir', default=None, metavar='DIR',
                   help='where the generated replay bag is kept between runs (default: the temp folder)')
    p.set_defaults(func=run)


def run(args) -> int:
    from diffbot.bench import FULL, QUICK, RESULTS, report, run_bench
    size = QUICK if args.quick else FULL
    default = 'bench-quick.md' if args.quick else 'bench.md'
    out = Path(args.out) if args.out else RESULTS / default

    def progress(name):
        print(f'bench: {name} ...', file=sys.stderr, flush=True)

    figures, ratios, failed = run_bench(size, args.bag_dir, progress)
    text = report(figures, ratios, size, args.quick, failed)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text)
    print(text)
    print(f'wrote {out}')
    for name, why in failed.items():
        print(f'diffbot bench: {name} not measured: {why}', file=sys.stderr)
    return 1 if failed else 0
