"""The bag player of playback.launch: ``rosbag play``, once every node that must see the bag from
its first message has subscribed.

``rosbag play --wait-for-subscribers`` waits for one subscriber per topic, but each estimator
node (and a recorder) needs every message from the start, and each starts in its own time (an
estimator takes seconds to load). This program asks the master until each node named with
``--wait-for`` subscribes to ``--wait-topic`` (the bag's first topic of the contract,
/joint_states), then becomes ``rosbag play`` with the remaining arguments (and roslaunch's
remappings: the node keeps its name), which end it when the bag is played.

  bag_play [--wait-for NODE]... [--wait-topic TOPIC] [--timeout S] -- ROSBAG_PLAY_ARGS...

A bag file that does not exist, or nodes that do not subscribe within --timeout s of wall time,
end it with one line and exit code 2.
"""
from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import rosgraph

POLL = 0.2                 # s of wall time between questions to the master
#: s rosbag play waits after advertising each topic, for every subscriber's connection: its
#: --wait-for-subscribers is content with one per topic (an estimator), and a recorder that
#: connected 0.3 s later on a loaded machine lost the bag's first 13 commands.
CONNECT = 1.0


def subscribed(master: rosgraph.Master, topic: str) -> set:
    """The nodes the master lists as subscribers of ``topic``."""
    _, subscribers, _ = master.getSystemState()
    return next((set(nodes) for name, nodes in subscribers if name == topic), set())


def main(argv=None) -> None:
    argv = list(sys.argv[1:] if argv is None else argv)
    remaps = [a for a in argv if a.startswith('__')]         # roslaunch's __name:=, __log:=
    argv = [a for a in argv if not a.startswith('__')]
    parser = argparse.ArgumentParser(prog='bag_play', description=__doc__.split('\n\n')[0])
    parser.add_argument('--wait-for', action='append', default=[], metavar='NODE')
    parser.add_argument('--wait-topic', default='/joint_states')
    parser.add_argument('--timeout', type=float, default=60.0)
    parser.add_argument('play', nargs=argparse.REMAINDER)
    args = parser.parse_args(argv)
    play = args.play[1:] if args.play[:1] == ['--'] else args.play
    bags = [a for a in play if a.endswith('.bag')]
    missing = [b for b in bags if not Path(b).is_file()]
    if not bags or missing:
        print(f'bag_play: no bag file {" ".join(missing) or "given"}', file=sys.stderr)
        sys.exit(2)
    master = rosgraph.Master('/bag_play')
    deadline = time.monotonic() + args.timeout
    while True:
        waiting = set(args.wait_for) - subscribed(master, args.wait_topic)
        if not waiting:
            break
        if time.monotonic() > deadline:
            print(f'bag_play: {", ".join(sorted(waiting))} did not subscribe to {args.wait_topic} '
                  f'within {args.timeout:g} s', file=sys.stderr)
            sys.exit(2)
        time.sleep(POLL)
    # the remappings first: rosbag play takes every argument after --topics as a topic
    os.execvp('rosbag', ['rosbag', 'play', *remaps, '-d', str(CONNECT), '--wait-for-subscribers', *play])
