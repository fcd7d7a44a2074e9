#!/usr/bin/env bash
# Runs its arguments in diffbot's environment (ROS, the catkin workspace, the venv): a roslaunch
# <machine> env-loader, or `scripts/env.sh rosrun diffbot ...` from any shell.
source "$(dirname "${BASH_SOURCE[0]}")/setup.sh" >&2 || exit 1
exec "$@"
