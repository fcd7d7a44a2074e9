#!/usr/bin/env python3
"""rostest node: one closed-loop run of the trajectory, judged on the ground truth.

Waits for the controller's status to say 'done: <reason>' and checks, from /ground_truth/odom
(odom, whose origin is the trajectory's start: see diffbot.ros.frames), the end reason, the
distance of the true end pose from the goal and the RMS cross-track error of the true path.

Private parameters: ~max_goal_distance, ~max_rms_cross_track (m), ~reasons (accepted end
reasons, comma separated), ~scrub_track_factor (0: none; else the bounds are widened by the
dead-reckoning drift that tyre scrub of this effective-track factor builds up; see
rosgraph_helpers.scrub_drift; -1: the paper scenario's), ~time_limit (s of wall time).
"""
import os
import sys
import threading
import time
import unittest

import numpy as np
import rospy
import rostest
from nav_msgs.msg import Odometry
from std_msgs.msg import String

sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), 'support'))

from diffbot.cli.demo import to_world, tracking_metrics   # noqa: E402
from diffbot.ros import convert                             # noqa: E402
from diffbot.ros.trajectory_node import load_trajectory     # noqa: E402
from rosgraph_helpers import scrub_drift, track_factor      # noqa: E402


class PaperRun(unittest.TestCase):
    def test_run_completes_within_its_bounds(self):
        rospy.init_node('paper_run_check')
        max_goal = rospy.get_param('~max_goal_distance', 0.05)
        max_rms = rospy.get_param('~max_rms_cross_track', 0.02)
        reasons = rospy.get_param('~reasons', 'goal_reached').split(',')
        factor = float(rospy.get_param('~scrub_track_factor', 0.0))
        factor = track_factor('paper') if factor < 0.0 else factor
        time_limit = rospy.get_param('~time_limit', 120.0)
        trajectory = load_trajectory()
        if factor > 0.0:
            drift = scrub_drift(trajectory, factor)
            max_goal += drift[-1]
            max_rms += float(np.sqrt(np.mean(drift ** 2)))
        lock = threading.Lock()
        truth, status = [], []

        def on_truth(msg):
            est = convert.estimate_from_odometry(msg)
            with lock:
                truth.append((est.stamp, est.x, est.y, est.theta))

        rospy.Subscriber('/ground_truth/odom', Odometry, on_truth, queue_size=100)
        rospy.Subscriber('/robot_controller/status', String, lambda m: status.append(m.data),
                         queue_size=10)
        deadline = time.monotonic() + time_limit
        while not any(s.startswith('done: ') for s in status):
            self.assertLess(time.monotonic(), deadline, f'no end within {time_limit} s: {status[-3:]}')
            time.sleep(0.2)
        time.sleep(1.0)                     # the stop after the end
        reason = [s for s in status if s.startswith('done: ')][0][len('done: '):]
        with lock:
            rows = np.array(truth)
        metrics = tracking_metrics(trajectory, to_world(trajectory.start_pose(), rows))
        rospy.loginfo(f'end {reason}: {metrics}')
        self.assertIn(reason, reasons)
        self.assertLessEqual(metrics.goal_distance, max_goal)
        self.assertLess(metrics.rms_cross_track, max_rms)


if __name__ == '__main__':
    rostest.rosrun('diffbot', 'paper_run', PaperRun)
