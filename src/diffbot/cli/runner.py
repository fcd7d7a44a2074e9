"""The flags that choose where a subcommand's tasks run (diffbot.distributed), shared by
``compare`` and ``replay-many``."""
from __future__ import annotations

import sys


def add_runner_arguments(p, task: str) -> None:
    """--scheduler and --workers; task names one task in the help ('closed-loop run', 'bag')."""
    p.add_argument('--scheduler', default=None, metavar='ADDRESS',
                   help=f'a dask scheduler (tcp://HOST:PORT) to send each {task} to as a task; '
                        'default: processes of this machine')
    p.add_argument('--workers', type=int, default=None,
                   help='local processes (default: every core); not with --scheduler')


def open_runner(args):
    """The runner the flags ask for; on a scheduler, says on stderr which workers and where its
    dashboard is. Raises ValueError for conflicting flags, ConnectionError (diffbot.distributed.
    ClusterError) when the scheduler cannot be used."""
    from diffbot.distributed import open_runner as open_

    if args.scheduler is not None and args.workers is not None:
        raise ValueError('--workers sets the local pool; a scheduler has the workers started with '
                         '`dask worker ADDRESS --nworkers N`')
    if args.workers is not None and args.workers < 1:
        raise ValueError('--workers must be at least 1')
    runner = open_(args.scheduler, args.workers)
    if args.scheduler is not None:
        link = runner.dashboard_link or 'none (bokeh is not installed where the scheduler runs)'
        print(f'{args.command}: {runner.description}; dashboard: {link}', file=sys.stderr)
    return runner
