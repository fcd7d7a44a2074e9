"""replay-many (diffbot.replay_many, diffbot.cli.replay_many): every bag's outputs as `replay` writes
them, a summary row per bag and estimator, an unreadable bag a row with its error, and the same
files from a dask cluster (conftest's dask_cluster) as from local processes, a worker killed."""
import csv
import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from diffbot.bag import Topics
from diffbot.cli import main
from diffbot.distributed import DaskCluster, LocalPool
from diffbot.estimation import ESTIMATORS, load_estimation_config, load_geometry
from diffbot.replay import OUTPUT_FILES
from diffbot.replay_many import (SUMMARY_HEADER, ReplaySettings, bag_names, find_bags, replay_many,
                                 write_summary)

ROOT = Path(__file__).resolve().parents[1]
BAGS = sorted((ROOT / 'bags').glob('*.bag'))
BROKEN = b'#ROSBAG V2.0\n' + bytes(range(256)) * 8        # a bag's magic, then nothing readable


@pytest.fixture
def fleet(tmp_path) -> Path:
    """The project's bags, in two robots' folders, and an unreadable one."""
    folder = tmp_path / 'fleet'
    for i, bag in enumerate(BAGS):
        robot = folder / ('robot1' if i % 2 else 'robot2')
        robot.mkdir(parents=True, exist_ok=True)
        shutil.copy(bag, robot / bag.name)
    (folder / 'robot1' / 'broken.bag').write_bytes(BROKEN)
    return folder


def _settings() -> ReplaySettings:
    return ReplaySettings(tuple(ESTIMATORS), Topics(), load_geometry(), load_estimation_config())


def _files(out: Path) -> dict:
    return {p.relative_to(out).as_posix(): p.read_bytes() for p in sorted(out.rglob('*')) if p.is_file()}


def _summary(out: Path) -> list[dict]:
    with open(out / 'summary.csv', newline='') as f:
        return list(csv.DictReader(f))


def test_bags_are_found_in_subfolders_or_by_a_pattern_and_named_by_their_path_under_the_shared_folder(fleet):
    bags = find_bags(str(fleet))
    assert len(bags) == len(BAGS) + 1 and all(b.is_absolute() for b in bags)
    names = bag_names(bags)
    assert 'robot1/broken.bag' in names and f'robot2/{BAGS[0].name}' in names
    assert find_bags(str(fleet / '*' / 'broken.bag')) == [fleet / 'robot1' / 'broken.bag']
    assert find_bags(str(fleet / '**' / 'k*.bag')) == [fleet / 'robot2' / 'kidnap.bag']
    assert bag_names([fleet / 'robot1' / 'broken.bag']) == ['broken.bag']
    assert find_bags(str(fleet / 'nothing*')) == []


def test_command_writes_each_bag_as_replay_does_and_a_summary_row_per_bag_and_estimator(fleet, tmp_path):
    out = tmp_path / 'out'
    assert main(['replay-many', str(fleet), '--out', str(out), '--workers', '2']) == 1     # broken.bag
    kidnap = 'robot2/kidnap'
    assert main(['replay', str(fleet / f'{kidnap}.bag'), '--out', str(tmp_path / 'one'), '--no-progress']) == 0
    for name in OUTPUT_FILES:
        assert (out / kidnap / name).read_bytes() == (tmp_path / 'one' / name).read_bytes(), name
    rows = _summary(out)
    header = list(rows[0])
    assert header[:len(SUMMARY_HEADER)] == SUMMARY_HEADER
    assert set(header[len(SUMMARY_HEADER):]) == {'rejected:encoders/gate', 'rejected:gyro/gate'}
    assert len(rows) == len(BAGS) * len(ESTIMATORS) + 1
    broken = [r for r in rows if r['bag'] == 'robot1/broken.bag']
    assert len(broken) == 1 and broken[0]['status'] == 'failed' and broken[0]['estimator'] == ''
    assert 'broken.bag' in broken[0]['error'] and not (out / 'robot1' / 'broken').exists()
    metrics = json.loads((out / kidnap / 'metrics.json').read_text())
    for row in (r for r in rows if r['bag'] == 'robot2/kidnap.bag'):
        m = metrics[row['estimator']]
        assert row['status'] == 'ok' and row['error'] == ''
        assert float(row['duration']) == pytest.approx(12.37, abs=0.01)
        assert int(row['estimates']) == m['estimates']
        assert float(row['position_rmse']) == pytest.approx(m['position_rmse'], rel=1e-8)
        assert float(row['heading_rmse']) == pytest.approx(m['heading_rmse'], rel=1e-8)
        assert int(row['rejected']) == sum(m['rejected'].values())
        for reason, n in m['rejected'].items():
            assert int(row[f'rejected:{reason}']) == n
    text = (out / 'summary.md').read_text()
    assert f'{len(BAGS) + 1} bags (1 failed)' in text and '## Failed bags' in text


def test_command_exit_codes_say_whether_every_bag_was_replayed(fleet, tmp_path, capsys):
    out = tmp_path / 'out'
    assert main(['replay-many', str(fleet / 'robot2' / 'kidnap.bag'), '--out', str(out), '--estimator', 'ekf']) == 0
    assert main(['replay-many', str(fleet / 'robot2' / 'kidnap.bag'), '--out', str(out)]) == 2   # outputs exist
    assert 'exists; use --force' in capsys.readouterr().err
    assert main(['replay-many', str(fleet / 'robot2' / 'kidnap.bag'), '--out', str(out), '--force',
                 '--estimator', 'dead_reckoning']) == 0
    assert {r['estimator'] for r in _summary(out)} == {'dead_reckoning'}
    assert main(['replay-many', str(tmp_path / 'none*.bag'), '--out', str(out)]) == 2
    assert 'no bags in' in capsys.readouterr().err
    assert main(['replay-many', str(fleet), '--out', str(tmp_path / 'o2'), '--workers', '2',
                 '--scheduler', 'tcp://127.0.0.1:1']) == 2


def test_summary_keeps_a_failed_task_as_a_row_with_its_error(tmp_path):
    from diffbot.distributed import TaskFailure
    from diffbot.replay_many import summary_rows
    rows = summary_rows('a.bag', TaskFailure('KilledWorker: all its workers died'), ESTIMATORS)
    write_summary(rows, tmp_path, 1.0, '2 processes')
    (row,) = _summary(tmp_path)
    assert (row['bag'], row['status'], row['error']) == ('a.bag', 'failed', 'KilledWorker: all its workers died')


def test_replay_many_on_the_cluster_equals_the_local_run_with_a_worker_killed_mid_run(dask_cluster, fleet, tmp_path):
    bags = find_bags(str(fleet))
    names = bag_names(bags)
    local_out, remote_out = tmp_path / 'local', tmp_path / 'remote'
    local = replay_many(bags, names, local_out, _settings(), LocalPool(2))
    killed = []
    with DaskCluster(dask_cluster.address) as cluster:
        def kill_one(done, total):
            busy = [dask_cluster.names(cluster.client)[a] for a, keys in cluster.client.processing().items() if keys]
            if not killed and busy:
                dask_cluster.kill_worker(busy[0])
                killed.append((busy[0], done, total))
        remote = replay_many(bags, names, remote_out, _settings(), cluster, kill_one)
    assert killed and killed[0][1] < killed[0][2], 'the worker was killed with bags left to do'
    assert remote == local
    assert [r['status'] for r in remote].count('failed') == 1          # broken.bag, and only it
    assert _files(remote_out) == _files(local_out)
    assert len(_files(local_out)) == len(BAGS) * len(OUTPUT_FILES)


def test_replay_many_command_on_the_cluster_writes_the_local_files(dask_cluster, fleet, tmp_path):
    def replay_many_command(out, *flags):
        return subprocess.run([sys.executable, '-m', 'diffbot', 'replay-many', str(fleet / '**' / 's*.bag'),
                               '--out', str(out), '--estimator', 'ekf', *flags],
                              capture_output=True, text=True, cwd=tmp_path, timeout=300)
    local = replay_many_command(tmp_path / 'local')
    remote = replay_many_command(tmp_path / 'remote', '--scheduler', dask_cluster.address)
    assert local.returncode == 0 and remote.returncode == 0, remote.stderr
    assert f'dashboard: http://127.0.0.1:{dask_cluster.dashboard_port}/status' in remote.stderr
    files = _files(tmp_path / 'local')
    assert set(files) == {'robot1/slip/' + f for f in OUTPUT_FILES} | {'robot2/straight/' + f for f in OUTPUT_FILES} | {
        'summary.csv', 'summary.md'}
    remote_files = _files(tmp_path / 'remote')
    assert remote_files.pop('summary.md') != b'' and files.pop('summary.md') != b''   # time and place differ
    assert remote_files == files
