#!/usr/bin/env bash
# Idempotent set-up of everything diffbot needs on Debian 12, sourced by scripts/main.sh and
# scripts/test.sh: Debian's ROS 1 packages, the venv at .venv with the pinned pip packages, and a
# catkin workspace whose nodes run with the venv's interpreter. The workspace lives outside the
# repository (DIFFBOT_WS, by default one per checkout under ~/.cache/diffbot): inside it, its
# link back to the package would make a loop that rosrun finds every executable twice through.
# A second run only checks and takes a few seconds.
#
# Run (`bash scripts/setup.sh`), it is strict throughout (set -euo pipefail). Sourced (`source
# scripts/setup.sh`, the interactive environment), the set-up runs as such a strict child process
# and only the environment is set in the calling shell, whose options (set -o, shopt) stay as they
# were: a failing command never ends the caller's shell; the source returns 1 when the set-up
# failed, and the environment is then not set.

DIFFBOT_ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="$DIFFBOT_ROOT/.venv"
WS="${DIFFBOT_WS:-${XDG_CACHE_HOME:-$HOME/.cache}/diffbot/ws-$(printf %s "$DIFFBOT_ROOT" | md5sum | cut -c1-10)}"
STAMP="$VENV/.diffbot-requirements"

if [[ "${BASH_SOURCE[0]}" != "$0" ]]; then
  "${BASH:-bash}" "$DIFFBOT_ROOT/scripts/setup.sh" || {
    echo "[diffbot setup] set-up failed; the environment is not set" >&2
    return 1
  }
  # The environment for what follows: ROS from the workspace (catkin's setup reads unset
  # variables: without nounset, restored after), the venv's Python first.
  # shellcheck disable=SC1091
  case $- in
    *u*) set +u; source "$WS/devel/setup.bash"; set -u ;;
    *) source "$WS/devel/setup.bash" ;;
  esac
  export PATH="$VENV/bin:$PATH"
  export DIFFBOT_ROOT
  export DIFFBOT_WS="$WS"
  return 0
fi
set -euo pipefail

APT_PACKAGES=(ros-core python3-rospy python3-roslaunch python3-rosbag python3-rostest
  python3-rosnode python3-rostopic python3-rosmsg python3-rosservice python3-tf2-ros python3-nav-msgs
  python3-sensor-msgs python3-geometry-msgs python3-std-msgs python3-diagnostic-msgs catkin
  librostest-dev rosbash rviz ros-robot-state-publisher xvfb imagemagick x11-apps iproute2
  python3-paramiko openssh-client openssh-server faketime
  python3-venv cmake g++ make)
# python3-paramiko is roslaunch's SSH client (remote.launch's <machine>; python3-roslaunch only
# recommends it); openssh-server and faketime are for the tests of remote.launch and of a robot
# whose clock is off.

log() { echo "[diffbot setup] $*" >&2; }

install_apt() {
  local missing=()
  for p in "${APT_PACKAGES[@]}"; do
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
  done
  if ((${#missing[@]})); then
    log "installing Debian packages: ${missing[*]}"
    local sudo=""
    [ "$(id -u)" -eq 0 ] || sudo="sudo"
    $sudo apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
  fi
}

install_venv() {
  if [ ! -x "$VENV/bin/python" ]; then
    log "creating the venv at $VENV"
    /usr/bin/python3 -m venv --system-site-packages "$VENV"
  fi
  if ! cmp -s "$DIFFBOT_ROOT/requirements.txt" "$STAMP"; then
    log "installing pinned pip packages"
    "$VENV/bin/python" -m pip install -q --disable-pip-version-check -r "$DIFFBOT_ROOT/requirements.txt"
    cp "$DIFFBOT_ROOT/requirements.txt" "$STAMP"
  fi
  # The package's source is importable from the venv (python -m diffbot) without installing it.
  local site
  site=$("$VENV/bin/python" -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')
  [ "$(cat "$site/diffbot-src.pth" 2>/dev/null)" = "$DIFFBOT_ROOT/src" ] || echo "$DIFFBOT_ROOT/src" > "$site/diffbot-src.pth"
}

build_workspace() {
  mkdir -p "$WS/src"
  [ -L "$WS/src/diffbot" ] || ln -sfn "$DIFFBOT_ROOT" "$WS/src/diffbot"
  # Rebuild when the package's build description or its executables change.
  local sig
  sig=$(cd "$DIFFBOT_ROOT" && cat package.xml CMakeLists.txt setup.py && { ls nodes test/rostest 2>/dev/null || true; })
  if [ ! -f "$WS/devel/setup.bash" ] || [ "$sig" != "$(cat "$WS/.diffbot-build" 2>/dev/null)" ]; then
    log "building the catkin workspace $WS"
    (cd "$WS" && \
      catkin_make --force-cmake -DPYTHON_EXECUTABLE="$VENV/bin/python" -DCATKIN_ENABLE_TESTING=ON >"$WS/build.log" 2>&1) \
      || { tail -30 "$WS/build.log" >&2; log "catkin_make failed (full log: $WS/build.log)"; exit 1; }
    echo "$sig" > "$WS/.diffbot-build"
  fi
}

compile_kernels() {
  # numba compiles the estimators' per-reading code (diffbot.estimation.step) and the
  # simulator's physics on first use and caches them beside the source; doing it here keeps the
  # first node or test from spending a minute or two on it (a no-op once cached).
  "$VENV/bin/python" -c "
from diffbot.estimation.pipeline import compile_all
from diffbot.sim import plant
compile_all()
plant.compile_all()"
}

install_apt
install_venv
build_workspace
compile_kernels
