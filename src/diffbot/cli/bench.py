"""``python -m diffbot bench [--quick]``: the cost of each part of the stack, as docs/results/bench.md.

The sections: the EKF step and the controllers (diffbot.bench.estimators), the offline replay
(diffbot.bench.replay), the closed loop and compare (diffbot.bench.closed_loop), and the ROS
graph (diffbot.ros.bench_graph). A section that cannot be measured (RuntimeError) is reported;
the others are measured all the same.
"""
from __future__ import annotations

import sys
import tempfile
from pathlib import Path


def add_parsers(sub) -> None:
    p = sub.add_parser('bench', help='benchmark the EKF, the controllers, replay, simulation and compare',
                       description='Measure each figure (median and p99 over repeated runs, comparisons '
                                   'as ratios in the same run), print them and write them to '
                                   'docs/results/bench.md.')
    p.add_argument('--quick', action='store_true', help='tiny sizes (seconds): checks that every figure runs')
    p.add_argument('--out', default=None, metavar='FILE',
                   help='report file (default docs/results/bench.md; with --quick, bench-quick.md)')
    p.add_argument('--bag-dir', default=None, metavar='DIR',
                   help='where the generated replay bag is kept between runs (default: the temp folder)')
    p.set_defaults(func=run)


def sections() -> tuple:
    """The benchmark sections, in report order: each takes (size, folder) and returns
    (figures, ratios)."""
    from diffbot.bench import closed_loop, estimators, replay
    from diffbot.ros import bench_graph
    return (lambda size, folder: estimators.bench_ekf(size),
            lambda size, folder: estimators.bench_controllers(size),
            replay.bench_replay,
            lambda size, folder: closed_loop.bench_closed_loop(size),
            lambda size, folder: closed_loop.bench_compare(size),
            lambda size, folder: bench_graph.bench_ros_graph(size.ros_duration, size.latency_duration))


SECTION_NAMES = ('ekf', 'controllers', 'replay', 'closed_loop', 'compare', 'ros_graph')


def run_bench(size, folder: Path | None = None, progress=None, names=SECTION_NAMES) -> tuple[list, list, dict]:
    """Every figure and comparison of the sections ``names``, and those that could not be
    measured (name -> why: a ROS graph that did not drive, a bag that could not be read).
    folder: where the generated bag is kept."""
    folder = Path(tempfile.gettempdir()) / 'diffbot_bench' if folder is None else Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    figures, ratios, failed = [], [], {}
    for name, section in zip(SECTION_NAMES, sections()):
        if name not in names:
            continue
        if progress is not None:
            progress(name)
        try:
            f, r = section(size, folder)
        except RuntimeError as exc:
            failed[name] = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            continue
        figures += f
        ratios += r
    return figures, ratios, failed


def run(args) -> int:
    from diffbot.bench.figures import FULL, QUICK, RESULTS, report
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
