"""launch/params.launch and values already on the parameter server (issue 24, docs/ros.md,
"Parameters"): every key its YAML files hold is set to the file's value, whatever the server had
(the master outlives launches: a value left by an earlier launch must not win over this one's
files); keys the files do not hold are left alone; a launch file that sets a key after including
params.launch wins over the file."""
import xmlrpc.client

import pytest

from diffbot.ros.launcher import Process
from rosgraph_helpers import REPO, ros_environment, ros_graph

pytestmark = pytest.mark.ros

QUEUE = '/diffbot/ros/plant/queue_size'          # config/ros.yaml: 50
EXTRA = '/diffbot/ros/not_in_any_file'
TRAJECTORY = '/diffbot/trajectory/description'


def run_launch(env, path, log):
    launch = Process(['roslaunch', str(path)], env, log)
    try:
        assert launch.wait(60.0) == 0, launch.output()[-3000:]   # loads the parameters, ends
    finally:
        launch.stop()


def test_params_launch_sets_its_files_keys_over_the_servers_and_keeps_the_others(tmp_path):
    ros_environment()
    with ros_graph(tmp_path) as env:
        master = xmlrpc.client.ServerProxy(env['ROS_MASTER_URI'])
        master.setParam('/test', QUEUE, 7)
        master.setParam('/test', EXTRA, 'kept')
        master.setParam('/test', TRAJECTORY, 'left by an earlier launch')
        run_launch(env, REPO / 'launch' / 'params.launch', tmp_path / 'params.log')
        assert master.getParam('/test', QUEUE)[2] == 50
        assert master.getParam('/test', EXTRA)[2] == 'kept'
        assert master.getParam('/test', TRAJECTORY)[2].startswith('paper')

        override = tmp_path / 'mine.launch'
        override.write_text(f'<launch>\n  <include file="{REPO / "launch" / "params.launch"}"/>\n'
                            f'  <param name="{QUEUE}" value="7" type="int"/>\n</launch>\n')
        run_launch(env, override, tmp_path / 'mine.log')
        assert master.getParam('/test', QUEUE)[2] == 7
