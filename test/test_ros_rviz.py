"""rviz on config/diffbot.rviz against a running simulation, on a virtual display.

Once the robot drives, a screenshot must show the reference path in its configured colour (so
the window is not blank and the path display works) and no display in error: rviz writes a
display's name in red in the Displays panel when the display has an error (a missing transform,
a URDF it cannot parse, a topic of the wrong type). rviz must also log no error.
"""
import subprocess
import time

import numpy as np
from matplotlib import image

import pytest

from diffbot.ros.launcher import RosLaunch
from rosgraph_helpers import ros_environment, ros_graph, xvfb


pytestmark = pytest.mark.ros
REFERENCE_COLOUR = (255, 0, 255)     # config/diffbot.rviz, display "Reference path"
ERROR_TEXT = (190, 0, 0)             # rviz's colour for the name of a display in error
DISPLAY_NAMES = (slice(180, 420), slice(44, 170))   # rows, columns of the Displays panel's names
HARMLESS = ('no such package media_export',)


def colour_pixels(rgb, colour, tolerance):
    return int(np.sum(np.all(np.abs(rgb - np.array(colour)) <= tolerance, axis=-1)))


def screenshot(display, path):
    subprocess.run(['/usr/bin/import', '-window', 'root', str(path)], env={'DISPLAY': display},
                   check=True, timeout=20)
    return image.imread(path)[..., :3] * 255.0


def test_rviz_shows_the_reference_path_and_no_display_error(tmp_path):
    ros_environment()
    shot = tmp_path / 'rviz.png'
    with xvfb(tmp_path) as display, ros_graph(tmp_path) as env:
        env['DISPLAY'] = display
        launch = RosLaunch('sim.launch', {'rviz': True}, env, tmp_path / 'launch.log')
        try:
            deadline = time.monotonic() + 90.0
            while 'controller on the' not in launch.output():     # the robot starts driving
                assert time.monotonic() < deadline, launch.output()[-3000:]
                time.sleep(1.0)
            time.sleep(5.0)
            rgb = screenshot(display, shot)
            output = launch.output()
        finally:
            launch.stop()
    # The path is 2.5 m long and 15 mm wide at 400 px/m: about 6000 pixels when all in view.
    path_pixels = colour_pixels(rgb, REFERENCE_COLOUR, 40)
    assert path_pixels >= 3000, f'the reference path colour covers only {path_pixels} pixels of {shot}'
    red_names = colour_pixels(rgb[DISPLAY_NAMES], ERROR_TEXT, 60)
    assert red_names == 0, f'a display is in error (red name in the Displays panel of {shot})'
    errors = [line for line in output.splitlines()
              if ('ERROR' in line or 'Error' in line) and not any(h in line for h in HARMLESS)]
    assert not errors, '\n'.join(errors)
