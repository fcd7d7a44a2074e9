"""Plant safety as a running system: the simulated plant's command guard provoked over /cmd_vel.

Runs the rostest test/rostest/plant_safety.test (rostest picks its own master port): the wheels
stop within the 0.5 s command timeout when commands cease, at once on a NaN or infinite command
(and drive again on good ones), the ground truth never exceeds the configured wheel-speed and
acceleration limits, and a shutdown ends with a reported zero setpoint. The guard's own logic
is tested without ROS in test_safety.py.
"""
import subprocess

import pytest

from rosgraph_helpers import REPO, ros_environment


pytestmark = pytest.mark.ros

def test_plant_stops_on_timeout_nan_and_shutdown_and_clamps_commands(tmp_path):
    env = {**ros_environment(), 'ROS_HOME': str(tmp_path)}
    proc = subprocess.run(['rostest', 'diffbot', 'plant_safety.test'], cwd=REPO, env=env,
                          capture_output=True, text=True, timeout=180)
    results = sorted((tmp_path / 'test_results').rglob('*.xml'))
    detail = '\n'.join(p.read_text(errors='replace')[-3000:] for p in results)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-2000:] + detail
    assert 'RESULT: SUCCESS' in proc.stdout
