"""Many independent tasks at once: on this machine's cores, or on a dask.distributed cluster.

``compare`` hands it one task per closed-loop run, ``replay-many`` one per bag. A task is
``fn(item, shared)``: ``item`` is its own input, ``shared`` what every task of the call reads
(sent once to each process, not with every task). Its outcome is what ``fn`` returned, or a
``TaskFailure`` when it failed twice (it raised, or the process running it died): a task is
retried once, then reported, and the others go on.

Two runners with one interface, ``completed(fn, items, shared)``, which yields
(index in items, outcome) as the tasks finish:

- ``LocalPool``: a process pool on this machine (on Linux its processes are forked, so they start
  with what the parent loaded). A process that dies breaks the pool; a new pool takes the tasks
  that had not finished, and each of them has used one of its two tries.
- ``DaskCluster``: the tasks go to the workers of a running ``dask scheduler``. dask reruns a
  task that raised once (``retries=1``); the scheduler reruns a task whose worker died on another
  worker, up to its ``distributed.scheduler.allowed-failures`` (1 in the README's command line:
  one retry), then reports it as ``KilledWorker``.

A task's outcome does not depend on which worker ran it: its inputs, configuration included,
travel with it (a worker's own config/ files are not read), and on a worker whose diffbot sources
or numeric libraries differ from the client's (``environment_fingerprint``) it fails with an error
that says so instead of computing other numbers.
"""
from __future__ import annotations

import concurrent.futures
import hashlib
import os
import platform
import uuid
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from functools import lru_cache
from importlib import metadata
from typing import Callable, Iterator, Optional, Sequence

from distributed import Client, as_completed, get_worker
from tqdm import tqdm

import diffbot

#: How many times a failed task is run again before it is reported.
RETRIES = 1
#: The libraries besides diffbot whose versions decide the numbers a task computes.
NUMERIC_PACKAGES = ('numpy', 'scipy', 'numba', 'llvmlite', 'rosbags', 'matplotlib')
#: s to wait for a scheduler to answer, and for its first worker.
CONNECT_TIMEOUT = 5.0
WORKER_TIMEOUT = 60.0


class ClusterError(ConnectionError):
    """The scheduler cannot be reached or has no worker. One line."""


class EnvironmentMismatch(Exception):
    """A worker runs other diffbot sources or library versions than the client."""


@dataclass(frozen=True)
class TaskFailure:
    """A task that failed on each of its tries. error: the last one, one line."""
    error: str


def describe(exc: BaseException) -> str:
    """An exception as one line: its type and the first line of its message."""
    lines = str(exc).strip().splitlines()
    return f'{type(exc).__name__}: {lines[0]}' if lines else type(exc).__name__


@lru_cache(maxsize=1)
def environment_fingerprint() -> str:
    """A SHA-1 of what decides a task's numbers in this process: diffbot's sources (each .py file's
    path in the package and its contents), the Python version and NUMERIC_PACKAGES' versions."""
    digest = hashlib.sha1()
    here = diffbot.source_dir()
    for path in sorted(here.rglob('*.py')):
        digest.update(f'{path.relative_to(here)}\0'.encode() + path.read_bytes() + b'\0')
    digest.update(f'python {platform.python_version()}\n'.encode())
    for name in NUMERIC_PACKAGES:
        try:
            version = metadata.version(name)
        except metadata.PackageNotFoundError:
            version = 'missing'
        digest.update(f'{name} {version}\n'.encode())
    return digest.hexdigest()


class _Runner:
    """What both runners share: a context manager; ``description`` says where tasks run."""
    description = ''

    def completed(self, fn: Callable, items: Sequence, shared=None) -> Iterator[tuple[int, object]]:
        """Run fn(item, shared) for every item; yield (index in items, outcome) as each finishes,
        the outcome being what fn returned or a TaskFailure. Each runner implements it."""
        raise NotImplementedError

    def close(self) -> None:
        pass

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()


_shared = None     # in a LocalPool's process: what its tasks share (set as the process starts)


def _share(value) -> None:
    global _shared
    _shared = value


def _call_shared(fn: Callable, item):
    return fn(item, _shared)


class LocalPool(_Runner):
    """Tasks on ``workers`` processes of this machine (default: one per core)."""

    def __init__(self, workers: Optional[int] = None):
        self.workers = workers or os.cpu_count() or 1
        self.description = f'{self.workers} processes'

    def completed(self, fn: Callable, items: Sequence, shared=None) -> Iterator[tuple[int, object]]:
        tries = [0] * len(items)
        todo = list(range(len(items)))
        pool = None
        try:
            while todo:                        # a pass over the tasks, then one over their retries
                if pool is None:
                    pool = ProcessPoolExecutor(self.workers, initializer=_share, initargs=(shared,))
                futures = {pool.submit(_call_shared, fn, items[i]): i for i in todo}
                todo = []
                for future in concurrent.futures.as_completed(futures):
                    i = futures[future]
                    exc = future.exception()
                    if exc is None:
                        yield i, future.result()
                        continue
                    if isinstance(exc, BrokenProcessPool) and pool is not None:
                        pool.shutdown(wait=False)      # each of its tasks ends with this error
                        pool = None
                    tries[i] += 1
                    if tries[i] > RETRIES:
                        yield i, TaskFailure(describe(exc))
                    else:
                        todo.append(i)
        finally:
            if pool is not None:
                pool.shutdown(cancel_futures=True)


def _run_checked(item, fn: Callable, expected: str, shared):
    """A task on a dask worker: fn(item, shared), if this worker's environment is the client's."""
    mine = environment_fingerprint()
    if mine != expected:
        raise EnvironmentMismatch(
            f'worker {get_worker().address} runs other diffbot sources or library versions than the '
            f'client (environment {mine[:12]}, the client\'s {expected[:12]}): install the same there')
    return fn(item, shared)


class DaskCluster(_Runner):
    """Tasks on the workers of the dask scheduler at ``address`` (tcp://HOST:PORT)."""

    def __init__(self, address: str, worker_timeout: float = WORKER_TIMEOUT):
        self.address = address
        try:
            self.client = Client(address, timeout=CONNECT_TIMEOUT, set_as_default=False)
        except (OSError, TimeoutError, ValueError) as exc:
            raise ClusterError(f'cannot reach the dask scheduler at {address}: {describe(exc)}') from None
        try:
            self.client.wait_for_workers(1, timeout=worker_timeout)
        except TimeoutError:
            self.client.close()
            raise ClusterError(f'no worker joined the dask scheduler at {address} within {worker_timeout:g} s '
                               f'(start one with: dask worker {address})') from None
        workers = self.client.scheduler_info(n_workers=-1)['workers']
        threads = sum(w['nthreads'] for w in workers.values())
        self.description = f'{len(workers)} dask workers ({threads} threads) of {address}'

    @property
    def dashboard_link(self) -> Optional[str]:
        """The scheduler's dashboard, None when it has none (bokeh missing where it runs)."""
        try:
            return self.client.dashboard_link
        except KeyError:
            return None

    def completed(self, fn: Callable, items: Sequence, shared=None) -> Iterator[tuple[int, object]]:
        if not items:
            return
        run = f'{getattr(fn, "__name__", "task")}-{uuid.uuid4().hex[:8]}'
        keys = [f'{run}-{i}' for i in range(len(items))]
        index = {key: i for i, key in enumerate(keys)}
        shared_data = None if shared is None else self.client.scatter(shared, broadcast=True, hash=False)
        futures = self.client.map(_run_checked, items, fn=fn, expected=environment_fingerprint(),
                                  shared=shared_data, key=keys, retries=RETRIES, pure=False)
        try:
            for future in as_completed(futures, loop=self.client.loop):
                if future.status == 'finished':
                    outcome = future.result()
                elif future.status == 'error':
                    outcome = TaskFailure(describe(future.exception()))
                else:
                    outcome = TaskFailure(f'the task was {future.status}')
                i = index[future.key]
                futures[i] = future = None     # the result leaves the cluster once it is taken
                yield i, outcome
        finally:
            self.client.cancel([f for f in futures if f is not None])

    def close(self) -> None:
        self.client.close()


def open_runner(scheduler: Optional[str] = None, workers: Optional[int] = None) -> _Runner:
    """The dask scheduler at ``scheduler`` when given (raises ClusterError when it cannot be used),
    otherwise a pool of ``workers`` local processes."""
    return LocalPool(workers) if scheduler is None else DaskCluster(scheduler)


class Progress:
    """A tqdm bar of tasks done, drawn on a terminal only; call it with (done, total)."""

    def __init__(self, desc: str, unit: str):
        self.desc, self.unit = desc, unit
        self.bar = None

    def __call__(self, done: int, total: int) -> None:
        if self.bar is None:
            self.bar = tqdm(total=total, desc=self.desc, unit=self.unit, disable=None)
        self.bar.update(done - self.bar.n)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
