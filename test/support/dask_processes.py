"""A dask cluster made of separate processes, for the tests and test/support/measure_distributed.py: the
venv's ``dask scheduler`` and ``dask worker`` commands on free ports of 127.0.0.1, each in its own
process group (diffbot.ros.launcher.Process, which imports no rospy), logs in a folder.

The scheduler runs with ``distributed.scheduler.allowed-failures`` 1, as the README starts it: a
task whose worker dies is run once more on another worker, then reported as failed. The scheduler
and the workers import the package from this checkout's src/, and the tests' modules from test/
(the scheduler unpickles the tasks, so it must be able to import the functions they call).
"""
from __future__ import annotations

import contextlib
import os
import signal
import sys
import time
from pathlib import Path

from distributed import Client

from diffbot.ros.launcher import Process, free_port

SUPPORT = Path(__file__).resolve().parent
TEST = SUPPORT.parent
SRC = TEST.parent / 'src'
DASK = str(Path(sys.executable).parent / 'dask')
START_TIMEOUT = 60.0        # s for the scheduler to answer and the workers to join


class DaskProcesses:
    """A scheduler and named workers (one process, one thread each), started by ``start``."""

    def __init__(self, folder: Path):
        self.folder = folder
        self.port = free_port()
        self.dashboard_port = free_port()
        self.address = f'tcp://127.0.0.1:{self.port}'
        self.env = {**os.environ, 'DASK_DISTRIBUTED__SCHEDULER__ALLOWED_FAILURES': '1',
                    'PYTHONPATH': os.pathsep.join(filter(None, [str(SRC), str(TEST), str(SUPPORT),
                                                                os.environ.get('PYTHONPATH')]))}
        self.scheduler = None
        self.workers: dict[str, Process] = {}

    def start(self, workers=('w1', 'w2')) -> 'DaskProcesses':
        self.scheduler = Process([DASK, 'scheduler', '--host', '127.0.0.1', '--port', str(self.port),
                                  '--dashboard-address', f'127.0.0.1:{self.dashboard_port}'],
                                 self.env, self.folder / 'scheduler.log')
        for name in workers:
            self.start_worker(name, wait=False)
        self.wait_for_workers()
        return self

    def start_worker(self, name: str, wait: bool = True) -> None:
        """A worker called ``name`` (again, if it was killed)."""
        self.workers[name] = Process([DASK, 'worker', self.address, '--name', name, '--nworkers', '1',
                                      '--nthreads', '1', '--host', '127.0.0.1',
                                      '--local-directory', str(self.folder / name)],
                                     self.env, self.folder / f'{name}.log')
        if wait:
            self.wait_for_workers()

    def names(self, client: Client) -> dict:
        """{worker address: name} of the workers the scheduler knows."""
        return {a: w['name'] for a, w in client.scheduler_info(n_workers=-1)['workers'].items()}

    def wait_for_workers(self) -> None:
        """Until the scheduler has every running worker."""
        alive = {n for n, p in self.workers.items() if p.running()}
        deadline = time.monotonic() + START_TIMEOUT
        with Client(self.address, timeout=START_TIMEOUT, set_as_default=False) as client:
            while set(self.names(client).values()) != alive:
                if time.monotonic() > deadline:
                    raise RuntimeError(f'dask workers {sorted(alive)} did not all join in {START_TIMEOUT:g} s; '
                                       f'logs in {self.folder}')
                time.sleep(0.1)

    def ensure_workers(self) -> None:
        """Start again every worker that is not running (one a test killed)."""
        for name, process in list(self.workers.items()):
            if not process.running():
                self.start_worker(name, wait=False)
        self.wait_for_workers()

    def kill_worker(self, name: str) -> None:
        """SIGKILL to the worker's process group (its nanny and its worker process) at once; returns
        once the scheduler has noticed."""
        process = self.workers[name]
        with contextlib.suppress(ProcessLookupError):
            os.killpg(process.proc.pid, signal.SIGKILL)
        process.stop(grace=0.0)
        self.wait_for_workers()

    def stop(self) -> None:
        """Every worker and the scheduler: SIGINT to all at once, SIGKILL to what is left after a
        grace period."""
        processes = [*self.workers.values(), *([self.scheduler] if self.scheduler else [])]
        for process in processes:
            if process.running():
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(process.proc.pid, signal.SIGINT)
        for process in processes:
            process.stop(grace=10.0)
