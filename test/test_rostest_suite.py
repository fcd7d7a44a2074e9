"""The rostest versions of the launch tests, as ``catkin_make run_tests`` runs them.

``run_tests`` exits 0 even when tests fail, so the verdict is ``catkin_test_results``'. The test
builds its own workspace (the package linked into it) so that it depends on nothing left behind.
"""
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

pytestmark = pytest.mark.ros


def test_catkin_make_run_tests_passes(tmp_path):
    ws = tmp_path / 'ws'
    (ws / 'src').mkdir(parents=True)
    (ws / 'src' / 'diffbot').symlink_to(ROOT)
    env = dict(os.environ)
    env['ROS_PACKAGE_PATH'] = str(ws / 'src')
    python = sys.executable
    env.pop('PWD', None)
    build = subprocess.run(['catkin_make', '-C', str(ws), f'-DPYTHON_EXECUTABLE={python}',
                            '-DCATKIN_ENABLE_TESTING=ON'], env=env, capture_output=True, text=True, timeout=300)
    assert build.returncode == 0, build.stdout[-3000:] + build.stderr[-3000:]
    script = f'source {ws}/devel/setup.bash && catkin_make -C {ws} run_tests -DPYTHON_EXECUTABLE={python}'
    subprocess.run(['bash', '-c', script], env=env, capture_output=True, text=True, timeout=900)
    results = subprocess.run(['catkin_test_results', str(ws / 'build' / 'test_results')],
                             capture_output=True, text=True, timeout=60)
    assert results.returncode == 0, results.stdout[-3000:]
    assert 'Summary: ' in results.stdout and ' 0 failures' in results.stdout
    assert shutil.which('catkin_test_results')
