"""diffbot.ros.path_trail (no master): poses kept at least the spacing apart, the newest ones,
as a nav_msgs/Path; and diffbot.ros.bag_play's refusal of a bag that is not there."""
import pytest

from diffbot.ros import bag_play
from diffbot.ros.path_trail import PathTrail
from diffbot.types import Pose2D


def test_poses_closer_than_the_spacing_are_not_kept_and_the_oldest_go_first():
    trail = PathTrail(spacing=0.01, poses=3)
    kept = [trail.add(Pose2D(x, 0.0, 0.0)) for x in (0.0, 0.004, 0.009, 0.011, 0.02, 0.031)]
    assert kept == [True, False, False, True, False, True]
    msg = trail.message(12.5, 'odom')
    assert [p.pose.position.x for p in msg.poses] == [0.0, 0.011, 0.031]
    trail.add(Pose2D(0.05, 0.0, 1.0))
    msg = trail.message(13.0, 'odom')
    assert [p.pose.position.x for p in msg.poses] == [0.011, 0.031, 0.05]
    assert msg.header.frame_id == 'odom' and msg.header.stamp.to_sec() == pytest.approx(13.0)
    assert all(p.header.frame_id == 'odom' for p in msg.poses)
    trail.clear()
    assert len(trail) == 0 and trail.add(Pose2D(0.05, 0.0, 0.0))


def test_the_player_refuses_a_bag_that_is_not_there_with_exit_code_2(tmp_path, capsys):
    with pytest.raises(SystemExit) as ended:
        bag_play.main(['--wait-for', '/robot_state_estimate/ekf', '--', '--clock',
                       str(tmp_path / 'nowhere.bag'), '--topics', '/joint_states', '__name:=player'])
    assert ended.value.code == 2
    assert f'bag_play: no bag file {tmp_path / "nowhere.bag"}' in capsys.readouterr().err
