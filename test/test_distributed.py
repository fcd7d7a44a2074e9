"""diffbot.distributed: tasks on local processes or on a real dask cluster (a scheduler and two
workers started as processes: conftest's dask_cluster), each retried once and then reported,
none lost, and compare's results on the cluster equal to the local ones, a worker killed mid-run."""
import math
import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from diffbot.compare import CompareConfig, failed_runs, run_suite
from diffbot.distributed import (DaskCluster, EnvironmentMismatch, LocalPool, TaskFailure, _run_checked,
                                 environment_fingerprint)

ROOT = Path(__file__).resolve().parents[1]

SMALL_SUITE = CompareConfig(scenarios=('straight',), controllers=('pid', 'lqr'),
                            estimators=('dead_reckoning', 'ekf'), seeds=4)


def _flaky(item: int, folder: str) -> int:
    """Task: item 3 always raises, item 5 on its first try only; each try leaves a file."""
    tries = Path(folder) / str(item)
    tries.mkdir(exist_ok=True)
    attempt = len(list(tries.iterdir())) + 1
    (tries / f'{attempt}-{os.getpid()}').touch()
    if item == 3 or (item == 5 and attempt == 1):
        raise ValueError(f'item {item} fails (try {attempt})')
    return item * item


def _dies_once(item: int, folder: str) -> int:
    """Task: item 2 kills its own process on its first try."""
    marker = Path(folder) / f'{item}-tried'
    if item == 2 and not marker.exists():
        marker.touch()
        os.kill(os.getpid(), signal.SIGKILL)
    return item + 100


def _tries(folder: Path) -> dict:
    return {int(p.name): len(list(p.iterdir())) for p in folder.iterdir()}


def _check_flaky_outcomes(outcomes: list, folder: Path) -> None:
    assert sorted(i for i, _ in outcomes) == list(range(8))           # each task reported once
    by_index = dict(outcomes)
    assert isinstance(by_index[3], TaskFailure)
    assert by_index[3].error == 'ValueError: item 3 fails (try 2)'    # the retry's error
    assert {i: v for i, v in by_index.items() if i != 3} == {i: i * i for i in range(8) if i != 3}
    assert _tries(folder) == {i: 2 if i in (3, 5) else 1 for i in range(8)}


def _same_results(a: dict, b: dict) -> bool:
    """Equal suites, bit for bit, seed by seed (NaN equal to NaN)."""
    def same(x, y):
        return x == y or (isinstance(x, float) and isinstance(y, float) and math.isnan(x) and math.isnan(y))
    return a.keys() == b.keys() and all(
        len(a[c]) == len(b[c]) and all(r.keys() == s.keys() and all(same(r[k], s[k]) for k in r)
                                       for r, s in zip(a[c], b[c])) for c in a)


def test_local_pool_retries_a_failing_task_once_then_reports_it_and_keeps_the_others(tmp_path):
    outcomes = list(LocalPool(2).completed(_flaky, list(range(8)), str(tmp_path)))
    _check_flaky_outcomes(outcomes, tmp_path)


def test_local_pool_runs_again_the_task_whose_process_was_killed(tmp_path):
    outcomes = dict(LocalPool(2).completed(_dies_once, list(range(6)), str(tmp_path)))
    assert (tmp_path / '2-tried').exists()
    assert outcomes == {i: i + 100 for i in range(6)}


def test_environment_fingerprint_changes_with_the_sources_and_nothing_else(tmp_path):
    def fingerprint(src: Path) -> str:
        env = {**os.environ, 'PYTHONPATH': str(src), 'NUMBA_CACHE_DIR': str(tmp_path / 'numba')}
        return subprocess.run([sys.executable, '-c', 'from diffbot.distributed import environment_fingerprint; '
                               'print(environment_fingerprint())'], env=env, capture_output=True, text=True,
                              check=True, cwd=tmp_path).stdout.strip()
    copy = tmp_path / 'elsewhere' / 'src'
    shutil.copytree(ROOT / 'src' / 'diffbot', copy / 'diffbot', ignore=shutil.ignore_patterns('__pycache__'))
    assert fingerprint(copy) == environment_fingerprint()      # another folder, the same sources
    with open(copy / 'diffbot' / 'kinematics.py', 'a') as f:
        f.write('\n# one more line\n')
    assert fingerprint(copy) != environment_fingerprint()


def test_dask_cluster_retries_a_failing_task_once_then_reports_it_and_keeps_the_others(dask_cluster, tmp_path):
    with DaskCluster(dask_cluster.address) as cluster:
        assert cluster.description == f'2 dask workers (2 threads) of {dask_cluster.address}'
        assert cluster.dashboard_link == f'http://127.0.0.1:{dask_cluster.dashboard_port}/status'
        outcomes = list(cluster.completed(_flaky, list(range(8)), str(tmp_path)))
    _check_flaky_outcomes(outcomes, tmp_path)


def test_dask_worker_refuses_a_task_from_a_client_with_other_sources(dask_cluster):
    with DaskCluster(dask_cluster.address) as cluster:
        future = cluster.client.submit(_run_checked, 1, fn=_dies_once, expected='0' * 40, shared=None, pure=False)
        with pytest.raises(EnvironmentMismatch, match='other diffbot sources or library versions'):
            future.result(timeout=60)


def test_compare_on_the_cluster_equals_the_local_run_with_a_worker_killed_mid_run(dask_cluster):
    local = run_suite(SMALL_SUITE, workers=2)
    killed = []
    with DaskCluster(dask_cluster.address) as cluster:
        def kill_one(done, total):
            if killed:
                return
            busy = {name: keys for name, keys in
                    ((dask_cluster.names(cluster.client).get(a), k) for a, k in cluster.client.processing().items())
                    if keys}
            if busy:
                victim = sorted(busy)[0]
                dask_cluster.kill_worker(victim)
                killed.append((victim, done, total))
        remote = run_suite(SMALL_SUITE, progress=kill_one, runner=cluster)
    assert killed and killed[0][1] < killed[0][2], 'the worker was killed with runs left to do'
    assert sum(len(runs) for runs in remote.values()) == 16
    assert not failed_runs(remote), failed_runs(remote)
    assert _same_results(remote, local)


def test_compare_command_on_the_cluster_writes_the_local_report(dask_cluster, tmp_path):
    suite = tmp_path / 'suite.yaml'
    suite.write_text('scenarios: [straight]\ncontrollers: [pid]\nestimators: [dead_reckoning, truth]\nseeds: 2\n')

    def compare(out, *flags):
        return subprocess.run([sys.executable, '-m', 'diffbot', 'compare', '--config', str(suite), '--out', str(out),
                               *flags], capture_output=True, text=True, cwd=ROOT, timeout=300)
    local = compare(tmp_path / 'local')
    remote = compare(tmp_path / 'remote', '--scheduler', dask_cluster.address)
    assert local.returncode == 0 and remote.returncode == 0, remote.stderr
    assert f'dashboard: http://127.0.0.1:{dask_cluster.dashboard_port}/status' in remote.stderr
    # The same report but for its first paragraph (time taken, and where).
    local_md, remote_md = ((tmp_path / d / 'compare.md').read_text().split('\n') for d in ('local', 'remote'))
    assert 'on 2 processes' in local_md[2] and f'on 2 dask workers (2 threads) of {dask_cluster.address}' in remote_md[2]
    assert local_md[3:] == remote_md[3:]
    assert (tmp_path / 'remote' / 'compare.png').stat().st_size > 0


def test_compare_command_without_a_scheduler_says_so_in_one_line(tmp_path):
    from diffbot.ros.launcher import free_port
    result = subprocess.run([sys.executable, '-m', 'diffbot', 'compare', '--seeds', '1', '--scenarios', 'straight',
                             '--out', str(tmp_path), '--scheduler', f'tcp://127.0.0.1:{free_port()}'],
                            capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert result.returncode == 2
    assert result.stderr.startswith('diffbot compare: error: cannot reach the dask scheduler at tcp://127.0.0.1:')
    assert len(result.stderr.strip().splitlines()) == 1
    assert not (tmp_path / 'compare.md').exists()


def test_the_command_line_imports_dask_only_when_a_subcommand_that_uses_it_runs():
    code = ('import sys; from diffbot.cli import build_parser; build_parser(); '
            'print(sorted(m for m in ("dask", "distributed", "diffbot.distributed") if m in sys.modules))')
    result = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True, check=True, cwd=ROOT)
    assert result.stdout.strip() == '[]'
