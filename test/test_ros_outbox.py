"""The outbox publishes from its own thread, in order, never blocks its caller, and counts what
it had to drop (full, or rospy shutting down). No master: the publishers are stand-ins."""
import threading
import time

import pytest
import rospy

from diffbot.ros.outbox import Outbox


class Recorder:
    """A publisher stand-in: records messages; ``gate`` (an Event) holds each publish until set."""

    def __init__(self, gate=None, fail_after=None):
        self.sent = []
        self.gate = gate
        self.fail_after = fail_after
        self.entered = threading.Event()

    def publish(self, msg):
        self.entered.set()
        if self.gate is not None:
            self.gate.wait(5.0)
        if self.fail_after is not None and len(self.sent) >= self.fail_after:
            raise rospy.ROSException('publish() to a closed topic')
        self.sent.append(msg)


def wait_until(predicate, timeout=5.0):
    deadline = time.monotonic() + timeout
    while not predicate():
        assert time.monotonic() < deadline
        time.sleep(0.005)


def test_messages_to_two_publishers_go_out_in_the_order_they_were_put():
    imu, diag, both = Recorder(), Recorder(), []
    imu.publish = lambda m, f=imu.publish: (both.append(m), f(m))
    diag.publish = lambda m, f=diag.publish: (both.append(m), f(m))
    box = Outbox('test-publish', capacity=100)
    for k in range(50):
        box.put(diag if k % 10 == 0 else imu, k)
    box.close()
    assert both == list(range(50))
    assert diag.sent == list(range(0, 50, 10)) and box.published == 50 and box.dropped == 0


def test_put_does_not_wait_for_a_slow_publisher_and_a_full_box_drops_the_oldest():
    gate = threading.Event()
    slow = Recorder(gate)
    box = Outbox('test-publish', capacity=3)
    box.put(slow, 'held')                    # taken by the thread, which now waits in publish
    slow.entered.wait(5.0)
    started = time.monotonic()
    for k in range(10):
        box.put(slow, k)
    assert time.monotonic() - started < 0.5
    gate.set()
    box.close()
    assert slow.sent == ['held', 7, 8, 9] and box.dropped == 7 and box.published == 4


def test_rospy_shutting_down_ends_the_thread_and_counts_what_was_not_sent():
    gate = threading.Event()
    pub = Recorder(gate, fail_after=2)
    box = Outbox('test-publish', capacity=10)
    for k in range(6):
        box.put(pub, k)
    gate.set()
    wait_until(lambda: not box._thread.is_alive())
    box.put(pub, 'late')                     # after the end: counted, never raised
    assert pub.sent == [0, 1] and box.published == 2 and box.dropped == 5


@pytest.mark.parametrize('capacity', [0, -1, 2.5, True])
def test_a_capacity_that_is_not_a_positive_integer_is_refused(capacity):
    with pytest.raises(ValueError, match='capacity'):
        Outbox('test-publish', capacity)
