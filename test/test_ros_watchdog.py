"""The subscriber watchdog's rule, without a master: resubscribe only a subscription that has had
no connection for ``checks`` checks in a row while the master lists a publisher of its topic.
And publishers always have a bounded queue."""
import pytest
from std_msgs.msg import String

from diffbot.ros.watchdog import SubscriberWatchdog, publisher


class FakeSubscription:
    """Stands in for WatchedSubscription: a topic, a connection count, a remake counter."""

    def __init__(self, name, connections):
        self.resolved_name = name
        self.count = connections
        self.idle_checks = 0
        self.resubscribed = 0

    def connections(self):
        return self.count

    def remake(self):
        self.resubscribed += 1
        self.idle_checks = 0


def watchdog_with(*subscriptions, checks=2):
    dog = SubscriberWatchdog(period=1.0, checks=checks)
    dog.subscriptions.extend(subscriptions)
    return dog


def test_dropped_connection_with_a_listed_publisher_is_remade_after_the_grace_checks():
    cmd = FakeSubscription('/cmd_vel', 0)
    dog = watchdog_with(cmd)
    assert dog.check({'/cmd_vel'}) == []              # first check: could be a connect in progress
    assert dog.check({'/cmd_vel'}) == ['/cmd_vel']
    assert cmd.resubscribed == 1


class FakeMaster:
    """Stands in for rosgraph.Master: the topics it lists, and how often it was asked."""

    def __init__(self, *topics):
        self.topics = [(t, 'std_msgs/String') for t in topics]
        self.asked = 0

    def getPublishedTopics(self, namespace):
        self.asked += 1
        return self.topics


def test_the_master_is_asked_only_while_a_subscription_has_no_connection():
    imu, cmd = FakeSubscription('/imu/data', 1), FakeSubscription('/cmd_vel', 1)
    dog, master = watchdog_with(imu, cmd), FakeMaster('/imu/data', '/cmd_vel')
    for _ in range(3):
        assert dog.tick(master) == []
    assert master.asked == 0
    cmd.count = 0
    assert dog.tick(master) == [] and dog.tick(master) == ['/cmd_vel']
    assert master.asked == 2 and cmd.resubscribed == 1


def test_no_publisher_listed_means_nothing_to_reconnect_to():
    imu = FakeSubscription('/imu/data', 0)
    dog = watchdog_with(imu)
    for _ in range(5):
        assert dog.check({'/joint_states'}) == []
    assert imu.resubscribed == 0


def test_a_connection_in_between_resets_the_count():
    pose = FakeSubscription('/robot_pose_ekf', 0)
    dog = watchdog_with(pose, checks=3)
    dog.check({'/robot_pose_ekf'})
    dog.check({'/robot_pose_ekf'})
    pose.count = 1
    dog.check({'/robot_pose_ekf'})
    pose.count = 0
    assert dog.check({'/robot_pose_ekf'}) == [] and dog.check({'/robot_pose_ekf'}) == []
    assert dog.check({'/robot_pose_ekf'}) == ['/robot_pose_ekf']


def test_connected_subscriptions_are_left_alone():
    joints = FakeSubscription('/joint_states', 1)
    dog = watchdog_with(joints)
    for _ in range(5):
        dog.check({'/joint_states'})
    assert joints.resubscribed == 0


@pytest.mark.parametrize('queue_size', [None, 0, -1, True, 2.5])
def test_publisher_refuses_an_unbounded_or_meaningless_queue(queue_size):
    with pytest.raises(ValueError, match='queue_size'):
        publisher('/chatter', String, queue_size)
