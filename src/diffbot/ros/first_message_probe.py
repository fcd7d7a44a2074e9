"""The start-up probe of ``python -m diffbot bench``: waits for a topic's first message.

    python -m diffbot.ros.first_message_probe TOPIC TIMEOUT

Subscribes to TOPIC (any stamped type, taken as raw bytes: rospy.AnyMsg, so that it can subscribe
before anything publishes it and before the type is known), and prints one line for the first
message: ``stamp RECEIPT`` with the message's header stamp and its receipt on the wall clock,
both in ns. Exit code 0 when one came, 1 when none came within TIMEOUT s of wall time.
diffbot.ros.bench_robot starts it before the node it times and waits for the master to list it.
"""
from __future__ import annotations

import sys
import threading
import time

import rospy

from diffbot.ros.latency_probe import HEADER_STAMP, _ns


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if len(argv) != 2:
        print(__doc__.split('\n\n')[1], file=sys.stderr)
        return 2
    topic, timeout = argv[0], float(argv[1])
    rospy.init_node('bench_first_message_probe', anonymous=True, disable_signals=True)
    first = []
    came = threading.Event()

    def on_message(msg) -> None:
        if not came.is_set():
            first.append((_ns(*HEADER_STAMP.unpack_from(msg._buff)), time.time_ns()))
            came.set()

    sub = rospy.Subscriber(topic, rospy.AnyMsg, on_message, queue_size=1, tcp_nodelay=True)
    try:
        if not came.wait(timeout):
            return 1
        print(f'stamp {first[0][0]} {first[0][1]}', flush=True)
        return 0
    finally:
        sub.unregister()
        rospy.signal_shutdown('first message probe done')


if __name__ == '__main__':
    sys.exit(main())
