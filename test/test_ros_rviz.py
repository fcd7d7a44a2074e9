"""rviz on config/diffbot.rviz against a running simulation, on a virtual display; on the
laptop while the robot's clock is 2 s off; and on config/playback.rviz while a bag is played.

Once the robot drives, a screenshot must show the reference path in its configured colour (so
the window is not blank and the path display works) and no display in error: rviz writes a
display's name in red in the Displays panel when the display has an error (a missing transform,
a transform that would need extrapolation into the past or future, a URDF it cannot parse, a
topic of the wrong type). rviz must also log no error.

With the robot's clock 2 s ahead of the laptop's and 2 s behind (libfaketime on the robot's
side, as test_ros_clock_offset.py), rviz on the laptop shows the robot held where it stands,
with no display in error: the estimates and their TF odom -> base_link keep the stamps of the
readings (the robot's clock), the same clock as the robot's own TF (its wheels, its ground
truth), and what the laptop stamps itself needs no transform that moves (world -> odom is
static). The playback view must show the estimated paths and the ground truth's.
"""
import subprocess
import time

import numpy as np
from matplotlib import image

import pytest

from diffbot.ros.launcher import RosLaunch
from rosgraph_helpers import REPO, faketime, kill_in_netns, ros_environment, ros_graph, two_hosts, xvfb


pytestmark = pytest.mark.ros
REFERENCE_COLOUR = (255, 0, 255)     # config/diffbot.rviz, display "Reference path"
EKF_PATH_COLOUR = (30, 110, 230)     # config/playback.rviz, "EKF path"
TRUTH_PATH_COLOUR = (40, 180, 60)    # config/playback.rviz, "Ground truth path"
ERROR_TEXT = (190, 0, 0)             # rviz's colour for the name of a display in error
DISPLAY_NAMES = (slice(180, 420), slice(44, 170))   # rows, columns of the Displays panel's names
HARMLESS = ('no such package media_export',)
CLOCK_HOLD = "holding: the robot's clock and this computer's disagree"


def colour_pixels(rgb, colour, tolerance):
    return int(np.sum(np.all(np.abs(rgb - np.array(colour)) <= tolerance, axis=-1)))


def screenshot(display, path):
    subprocess.run(['/usr/bin/import', '-window', 'root', str(path)], env={'DISPLAY': display},
                   check=True, timeout=20)
    return image.imread(path)[..., :3] * 255.0


def wait_for_output(launch, text, timeout):
    deadline = time.monotonic() + timeout
    while text not in launch.output():
        assert time.monotonic() < deadline and launch.running(), launch.output()[-3000:]
        time.sleep(1.0)


def shot_once(launch, display, shot, text, timeout, settle=5.0):
    """Once ``text`` is in the launch's output, ``settle`` s more, a screenshot to ``shot``: its
    pixels and the launch's output. The launch is stopped."""
    try:
        wait_for_output(launch, text, timeout)
        time.sleep(settle)
        return screenshot(display, shot), launch.output()
    finally:
        launch.stop()


def assert_no_display_error(rgb, shot, output):
    red_names = colour_pixels(rgb[DISPLAY_NAMES], ERROR_TEXT, 60)
    assert red_names == 0, f'a display is in error (red name in the Displays panel of {shot})'
    errors = [line for line in output.splitlines()
              if ('ERROR' in line or 'Error' in line or 'xtrapolation' in line)
              and not any(h in line for h in HARMLESS)]
    assert not errors, '\n'.join(errors)


def assert_shows(rgb, shot, colour, least, what):
    pixels = colour_pixels(rgb, colour, 40)
    assert pixels >= least, f'{what} covers only {pixels} pixels of {shot}'


def test_rviz_shows_the_reference_path_and_no_display_error(tmp_path):
    ros_environment()
    shot = tmp_path / 'rviz.png'
    with xvfb(tmp_path) as display, ros_graph(tmp_path) as env:
        env['DISPLAY'] = display
        launch = RosLaunch('sim.launch', {'rviz': True}, env, tmp_path / 'launch.log')
        rgb, output = shot_once(launch, display, shot, 'controller on the', 90.0)   # it starts driving
    # The path is 2.5 m long and 15 mm wide at 400 px/m: about 6000 pixels when all in view.
    assert_shows(rgb, shot, REFERENCE_COLOUR, 3000, 'the reference path colour')
    assert_no_display_error(rgb, shot, output)


def test_rviz_on_the_laptop_shows_no_display_error_while_the_robots_clock_is_2_s_off(tmp_path):
    ros_environment()
    with xvfb(tmp_path) as display, two_hosts(tmp_path, '10.232.6') as hosts:
        laptop_env = {**hosts.laptop_env, 'DISPLAY': display}
        for offset in (2.0, -2.0):
            shot = tmp_path / f'rviz{offset:+g}.png'
            plant = RosLaunch('plant.launch', {'sim': True, 'use_sim_time': False},
                              faketime(hosts.robot_env, offset), tmp_path / f'plant{offset:+g}.log',
                              netns=hosts.robot_ns)
            controller = RosLaunch('controller.launch', {'sim': False, 'rviz': True}, laptop_env,
                                   tmp_path / f'controller{offset:+g}.log', netns=hosts.laptop_ns)
            try:
                rgb, output = shot_once(controller, display, shot, CLOCK_HOLD, 90.0)
            finally:
                plant.stop(grace=2.0)       # its nodes do not end under libfaketime
                kill_in_netns(hosts.robot_ns)
            assert_shows(rgb, shot, REFERENCE_COLOUR, 3000, 'the reference path colour')
            assert_no_display_error(rgb, shot, output)


def test_rviz_shows_the_played_back_estimates_and_ground_truth_paths(tmp_path):
    """bags/paper.bag played at twice its speed; the screenshot once it has been played."""
    ros_environment()
    shot = tmp_path / 'playback.png'
    with xvfb(tmp_path) as display, ros_graph(tmp_path) as env:
        env['DISPLAY'] = display
        launch = RosLaunch('playback.launch', {'bag': REPO / 'bags' / 'paper.bag', 'rate': 2.0},
                           env, tmp_path / 'launch.log')
        rgb, output = shot_once(launch, display, shot, 'Done.', 120.0, settle=3.0)   # rosbag play's last line
    # Each path is 2.5 m long at 400 px/m (1000 px), the EKF's 3 px wide on top of the truth's 8 px.
    assert_shows(rgb, shot, EKF_PATH_COLOUR, 1500, 'the EKF path colour')
    assert_shows(rgb, shot, TRUTH_PATH_COLOUR, 2000, 'the ground truth path colour')
    assert_no_display_error(rgb, shot, output)
