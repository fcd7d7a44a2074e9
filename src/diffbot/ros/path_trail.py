"""A robot's path so far, as nav_msgs/Path for rviz.

``PathTrail`` keeps the poses (Pose2D, in one frame) at least ``spacing`` m apart, the newest
``poses`` of them, and makes the message. The controller's driven path, the simulated plant's
ground-truth path and the odometry path node (diffbot.ros.odometry_path_node) draw with it.
"""
from __future__ import annotations

from collections import deque

from nav_msgs.msg import Path

from diffbot.ros.plant_convert import pose_stamped, sec_to_stamp
from diffbot.types import Pose2D


class PathTrail:
    """spacing: m between kept poses. poses: how many are kept (the oldest go first)."""

    def __init__(self, spacing: float, poses: int):
        self.spacing = spacing
        self._poses: deque = deque(maxlen=poses)

    def __len__(self) -> int:
        return len(self._poses)

    def add(self, pose: Pose2D) -> bool:
        """Keep ``pose`` if it is ``spacing`` or more from the last one kept; True if kept."""
        last = self._poses[-1] if self._poses else None
        if last is None or (last.x - pose.x) ** 2 + (last.y - pose.y) ** 2 >= self.spacing ** 2:
            self._poses.append(pose)
            return True
        return False

    def clear(self) -> None:
        self._poses.clear()

    def message(self, stamp: float, frame_id: str) -> Path:
        """The kept poses as a nav_msgs/Path in ``frame_id``, every pose stamped ``stamp`` (s)."""
        msg = Path()
        msg.header.stamp = sec_to_stamp(stamp)
        msg.header.frame_id = frame_id
        msg.poses = [pose_stamped(stamp, p, frame_id) for p in self._poses]
        return msg
