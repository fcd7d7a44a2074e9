"""``python -m diffbot bench --quick`` produces every figure; the benchmark compares like with like.

Timings are not asserted (they depend on the machine and its load): the benchmark prints them.
"""
import math

import numpy as np
import pytest

from diffbot.bag import read_bag
from diffbot.bench import bag as bench_bag
from diffbot.bench import estimators
from diffbot.bench.dense_ekf import DenseEkf
from diffbot.bench.figures import QUICK, report
from diffbot.cli import bench as bench_cli
from diffbot.estimation import load_estimation_config, records
from diffbot.estimation.ekf import VL, VR, Ekf

FIGURES = {
    'EKF step': 4, 'Controller step': 2, 'Offline replay': 10, 'Closed-loop simulation': 1, 'compare': 3,
    'ROS nodes': 16, 'Latency': 6, 'Robot side': 11,
}


@pytest.fixture(scope='module')
def quick(tmp_path_factory):
    return bench_cli.run_bench(QUICK, tmp_path_factory.mktemp('bench'))


@pytest.mark.ros
def test_quick_bench_measures_every_figure(quick):
    figures, ratios, failed = quick
    assert failed == {}
    sections = {}
    for f in figures:
        sections.setdefault(f.section, []).append(f)
    assert {s: len(fs) for s, fs in sections.items()} == FIGURES
    recorded_elsewhere = [f for f in figures if 'as compare.md records' in f.name]
    (pace,) = [f for f in figures if f.name == 'simulated plant: behind its pace']
    assert len(pace.samples) == 1 and pace.samples[0] >= 0.0 and 'fell behind' in pace.note
    for f in figures:
        if f not in recorded_elsewhere and f is not pace:
            assert f.samples and all(math.isfinite(v) and v > 0 for v in f.samples), f.name
            assert f.median <= f.p99
    assert all(r.samples and all(math.isfinite(v) and v > 0 for v in r.samples) for r in ratios)
    assert {r.name for r in ratios} >= {'ekf_dense / ekf (the same model, dense)', 'lqr_paper / lqr',
                                        'replay ekf / generic read-only rate'}


@pytest.mark.ros
def test_report_has_a_row_per_figure_and_comparison(quick, tmp_path):
    figures, ratios, _ = quick
    text = report(figures, ratios, QUICK, quick=True)
    for f in figures:
        assert f'| {f.name} |' in text
    for r in ratios:
        assert f'| {r.name} |' in text


def test_cli_writes_the_report(tmp_path, monkeypatch):
    import argparse
    parser = argparse.ArgumentParser()
    bench_cli.add_parsers(parser.add_subparsers())
    monkeypatch.setattr(bench_cli, 'SECTION_NAMES', ('controllers',))
    monkeypatch.setattr(bench_cli, 'sections', lambda: (lambda size, folder: estimators.bench_controllers(size),))
    out = tmp_path / 'bench.md'
    args = parser.parse_args(['bench', '--quick', '--out', str(out)])
    assert args.func(args) == 0
    assert out.read_text().startswith('# Benchmark') and 'lqr_paper / lqr' in out.read_text()


def test_a_section_that_fails_is_reported_and_the_others_measured(tmp_path, monkeypatch, capsys):
    import argparse

    def bench_ros_graph(size, folder):
        raise RuntimeError('the controller did not start driving within 120 s (logs in /tmp/x)\nmore')
    parser = argparse.ArgumentParser()
    bench_cli.add_parsers(parser.add_subparsers())
    monkeypatch.setattr(bench_cli, 'SECTION_NAMES', ('ros_graph', 'controllers'))
    monkeypatch.setattr(bench_cli, 'sections', lambda: (bench_ros_graph,
                                                        lambda size, folder: estimators.bench_controllers(size)))
    out = tmp_path / 'bench.md'
    args = parser.parse_args(['bench', '--quick', '--out', str(out)])
    assert args.func(args) == 1
    text = out.read_text()
    assert 'lqr_paper / lqr' in text
    assert '| ros_graph | the controller did not start driving within 120 s (logs in /tmp/x) |' in text
    err = capsys.readouterr().err
    assert 'diffbot bench: ros_graph not measured: the controller did not start' in err and 'Traceback' not in err


def test_dense_reference_computes_what_the_ekf_computes():
    config = load_estimation_config().ekf
    enc, gyro, cmds = estimators.drive_measurements(300)
    fast, dense = Ekf(config=config), DenseEkf(config=config)
    for e, g, c in zip(enc, gyro, cmds):
        for f in (fast, dense):
            f.set_command(c)
            f.update(e)
            f.update(g)
    # Both evaluate the same equations; only the order of rounding differs (1e-16 relative a step).
    assert np.allclose(fast.x, dense.x, rtol=1e-9, atol=1e-12)
    assert np.allclose(fast.P, dense.P, rtol=1e-9, atol=1e-15)
    assert fast.rejected == dense.rejected and fast.updates == dense.updates > 500


def test_bench_bag_has_the_contract_rates(tmp_path):
    path = tmp_path / 'b.bag'
    n = bench_bag.write_bench_bag(path, bench_bag.BenchBagConfig(duration=2.0))
    kinds = read_bag(path).readings['kind'].tolist()
    assert n == len(kinds) == 2 * (250 + 100 + 20)
    assert (kinds.count(records.IMU), kinds.count(records.WHEELS), kinds.count(records.COMMAND)) == (500, 200, 40)


def test_filterpy_reference_tracks_like_the_ekf():
    config = load_estimation_config().ekf
    enc, gyro, cmds = estimators.drive_measurements(200)
    ours, model = Ekf(config=config), Ekf(config=config)
    for f in (ours, model):                  # start at the measured speeds: nothing is gated
        f.x[VR], f.x[VL] = enc[0].z
    model.set_command(cmds[0])
    fp = estimators.FilterpyEkf(model)
    for e, g, c in zip(enc, gyro, cmds):
        ours.set_command(c)
        model.set_command(c)
        ours.update(e)
        ours.update(g)
        fp.step(e.stamp, e, g)
    # The same model and measurements, the same product of equations: only rounding differs.
    assert np.allclose(fp.kf.x.ravel(), ours.x, atol=1e-9)
    assert ours.rejected == {}
