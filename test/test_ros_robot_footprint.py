"""The Raspberry Pi's executables stay light (issue 20, diffbot.ros.bench_robot): nodes/plant_hw
and nodes/imu import none of numba, scipy, rosbags and matplotlib, load none of their extension
modules while running, and hold and take about what they were measured to.

The bounds are about twice the figures measured here (docs/performance.md, "The robot side"):
after their imports 49.4 and 49.7 MB, running 54.8 and 55.0 MB at most; start-up (medians of 5
on a loaded machine) 1.3 s for nodes/plant_hw (largest 2.0 s) and 3.9 s for nodes/imu (largest
5.3 s; the BNO055's reset takes 0.65 s of it and the gyro-bias calibration standing still 1 s).
Before the robot side was made light, nodes/plant_hw took 100.6 MB after its imports and 5.1 s
to start.
"""
import subprocess
import sys

import pytest

from diffbot.ros import bench_robot
from diffbot.ros.bench_robot import EXECUTABLES, HEAVY, IMU, PLANT

pytestmark = pytest.mark.ros

MB = 1e6
IMPORT_RSS_BOUND = 100 * MB
RUNNING_RSS_BOUND = 110.0           # MB
START_BOUND = {PLANT: 3.0, IMU: 8.0}    # s


@pytest.mark.parametrize('exe', EXECUTABLES, ids=lambda e: e.label)
def test_a_pi_executable_imports_no_heavy_module_and_is_small_after_its_imports(exe):
    footprint = bench_robot.import_footprint(exe.module)
    assert footprint.heavy == (), f'{exe.label} imports {footprint.heavy}'
    assert footprint.rss <= IMPORT_RSS_BOUND, footprint.rss / MB


def test_the_import_check_finds_a_heavy_module():
    footprint = bench_robot.import_footprint('diffbot.trajectory')     # spline tables: scipy
    assert 'scipy' in footprint.heavy and set(footprint.heavy) <= set(HEAVY)


def test_the_running_check_finds_a_heavy_extension_module():
    proc = subprocess.Popen([sys.executable, '-c', 'import scipy.interpolate, sys, time\n'
                             'print("imported", flush=True)\ntime.sleep(60)'], stdout=subprocess.PIPE)
    try:
        assert proc.stdout.readline().strip() == b'imported'
        assert bench_robot.heavy_extensions(proc.pid) == ('scipy',)
    finally:
        proc.kill()
        proc.wait()


def test_the_pi_executables_run_small_and_start_in_time_on_emulated_devices():
    running, elapsed = bench_robot.measure_running(starts=1, duration=5.0)
    assert elapsed >= 4.0
    for exe, r in running.items():
        assert r.loaded == (), f'{exe.label} loaded {r.loaded}'
        assert max(r.usage.rss) <= RUNNING_RSS_BOUND, (exe.label, r.usage.rss)
        assert r.start_up[0] <= START_BOUND[exe], (exe.label, r.start_up)
        assert r.rate >= 50.0, (exe.label, r.rate)          # it really ran: 100 Hz nominal
