#!/usr/bin/env bash
# tools/setup.sh - make (or bring up to date) the project's Python/ROS 2 Jazzy environment in .venv/
#
#   bash tools/setup.sh          # from any directory; CI runs it via .ci/run
#
# Steps (each is skipped when its inputs are unchanged AND its product still works):
#   venv       .venv/ with Python 3.11 (the ROS wheels are cp311 only)
#   pip        tools/requirements.txt (ROS 2 Jazzy from the PyPI ros-* wheels, numpy, scipy, ...)
#   ullt_msgs  msg_defs/ built with cmake and installed straight into the venv prefix
#              (the ros-* wheels install their C/C++ trees into the venv root: it is an ament prefix)
#   ullt_ros   pip install --no-deps -e . (console scripts linked into .venv/bin, see below)
# Inputs are hashed into .venv/.setup/<step>.sha256; logs go to .venv/logs/<step>.log.
# Environment: PYTHON=/path/to/python3.11 to choose the interpreter.
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="$ROOT/.venv"
VPY="$VENV/bin/python"
STAMPS="$VENV/.setup"
LOGS="$VENV/logs"
MSG_BUILD="$VENV/build/ullt_msgs"

# A sourced ROS, another venv or a parent venv python must not leak in. In particular the
# ros-wheels-bootstrapper .pth (re-exec with LD_LIBRARY_PATH) is skipped when its guard is inherited.
unset PYTHONPATH PYTHONHOME _ROS_WHEELS_BOOTSTRAP_COMPLETE CMAKE_PREFIX_PATH AMENT_PREFIX_PATH \
      COLCON_PREFIX_PATH VIRTUAL_ENV || true
export PIP_DISABLE_PIP_VERSION_CHECK=1 PIP_NO_INPUT=1 PIP_PROGRESS_BAR=off PYTHONDONTWRITEBYTECODE=1

T0=$SECONDS
say() { printf '[setup] %-10s %s\n' "$1" "$2"; }

# run STEP CMD...: output to the step's log; on failure show the log's tail and stop
run() {
  local step=$1; shift
  if ! "$@" >>"$LOGS/$step.log" 2>&1 </dev/null; then
    say "$step" "FAILED: $*"
    echo "---- last lines of $LOGS/$step.log"
    tail -n 40 "$LOGS/$step.log"
    exit 1
  fi
}

# hash_of PATH...: one hash of the names and contents of the files (dirs: recursively) under ROOT
hash_of() {
  (cd "$ROOT" && find "$@" -type f -print0 2>/dev/null | LC_ALL=C sort -z | xargs -0 -r sha256sum) \
    | sha256sum | cut -d' ' -f1
}
fresh() { [ -f "$STAMPS/$1.sha256" ] && [ "$(cat "$STAMPS/$1.sha256")" = "$2" ]; }
stamp() { echo "$2" >"$STAMPS/$1.sha256"; }
quiet() { "$@" >/dev/null 2>&1 </dev/null; }
t_step() { echo "$((SECONDS - $1))s"; }

# ----------------------------------------------------------------------------------------- venv
t=$SECONDS
if [ -e "$VPY" ]; then
  quiet "$VPY" -c 'import sys; assert sys.version_info[:2] == (3, 11)' || {
    say venv "FAILED: $VPY is not a working Python 3.11; delete $VENV and run again"; exit 1; }
  venv_msg="exists"
else
  PY="${PYTHON:-}"
  if [ -z "$PY" ]; then
    if command -v python3.11 >/dev/null; then PY=python3.11; else PY=python3; fi
  fi
  quiet "$PY" -c 'import sys; assert sys.version_info[:2] == (3, 11)' || {
    say venv "FAILED: need Python 3.11 for the cp311 ROS wheels ($PY is $("$PY" -V 2>&1))"; exit 1; }
  mkdir -p "$VENV"
  mkdir -p "$LOGS"
  run venv "$PY" -m venv "$VENV"
  venv_msg="created with $("$VPY" -V 2>&1) $(t_step "$t")"
fi
mkdir -p "$STAMPS" "$LOGS"
say venv "$venv_msg"

# one setup at a time (CI and a developer shell, or two terminals)
if command -v flock >/dev/null; then
  exec 9>"$STAMPS/lock"
  flock 9
fi

# ------------------------------------------------------------------------------------------ pip
t=$SECONDS
PY_ID="$("$VPY" -c 'import sys; print(sys.version)')"
H_PIP="$( (echo "$PY_ID"; hash_of tools/requirements.txt) | sha256sum | cut -d' ' -f1)"
if fresh pip "$H_PIP" && quiet "$VPY" -c 'import rclpy, numpy, scipy, mcap, mcap_ros2, rerun, pytest'; then
  say pip "up to date"
else
  : >"$LOGS/pip.log"
  run pip "$VPY" -m pip install -r "$ROOT/tools/requirements.txt"
  run pip "$VPY" -c 'import rclpy, numpy, scipy, mcap, mcap_ros2, rerun, pytest'
  stamp pip "$H_PIP"
  say pip "installed tools/requirements.txt $(t_step "$t")"
fi

# ---------------------------------------------------------------------------------------- rerun
# The rerun CLI (tests use `rerun rrd verify`) has usage analytics on by default; this machine has
# no network but the package registries, so opt out (per user: ~/.config/rerun/analytics.json).
RR_CFG="${XDG_CONFIG_HOME:-$HOME/.config}/rerun/analytics.json"
if grep -q '"analytics_enabled": *false' "$RR_CFG" 2>/dev/null; then
  say rerun "analytics already off"
else
  : >"$LOGS/rerun.log"
  run rerun "$VENV/bin/rerun" analytics disable
  say rerun "analytics disabled ($RR_CFG)"
fi

# ------------------------------------------------------------------------------------ ullt_msgs
t=$SECONDS
H_MSG="$( (echo "$H_PIP"; hash_of msg_defs) | sha256sum | cut -d' ' -f1)"
MSG_CHECK='from ullt_msgs.msg import WingKinematics, WingLoads
for T in (WingKinematics, WingLoads):
    type(T).__import_type_support__()
    assert T._TYPE_SUPPORT is not None, T'
if fresh ullt_msgs "$H_MSG" && quiet "$VPY" -c "$MSG_CHECK"; then
  say ullt_msgs "up to date"
else
  : >"$LOGS/ullt_msgs.log"
  GEN=(); command -v ninja >/dev/null && GEN=(-G Ninja)
  # configure needs AMENT_PREFIX_PATH (else "No 'rosidl_typesupport_c' found")
  export AMENT_PREFIX_PATH="$VENV"
  PATH="$VENV/bin:$PATH"
  if [ -f "$MSG_BUILD/CMakeCache.txt" ] && ! grep -q "^CMAKE_INSTALL_PREFIX:PATH=$VENV\$" "$MSG_BUILD/CMakeCache.txt"; then
    rm -rf "$MSG_BUILD"   # build dir from another venv location
  fi
  run ullt_msgs cmake -S "$ROOT/msg_defs" -B "$MSG_BUILD" "${GEN[@]}" \
      -DCMAKE_PREFIX_PATH="$VENV" -DCMAKE_INSTALL_PREFIX="$VENV" \
      -DPython3_EXECUTABLE="$VPY" -DBUILD_TESTING=OFF -DCMAKE_BUILD_TYPE=Release
  run ullt_msgs cmake --build "$MSG_BUILD" --parallel "$(nproc 2>/dev/null || echo 2)"
  # remove what the previous install put there (a deleted .msg must not linger)
  if [ -f "$MSG_BUILD/install_manifest.txt" ]; then
    xargs -r -d '\n' rm -f <"$MSG_BUILD/install_manifest.txt"
  fi
  run ullt_msgs cmake --install "$MSG_BUILD"
  unset AMENT_PREFIX_PATH
  run ullt_msgs "$VPY" -c "$MSG_CHECK"
  stamp ullt_msgs "$H_MSG"
  say ullt_msgs "built and installed into .venv $(t_step "$t")"
fi

# ------------------------------------------------------------------------------------- ullt_ros
# setup.cfg's [develop] script_dir=$base/lib/ullt_ros (the `ros2 run` layout) also applies to
# `pip install -e .` here (no pyproject.toml, so pip runs the legacy `setup.py develop`): the console
# scripts land in .venv/lib/ullt_ros/ only. They are symlinked into .venv/bin/ so that
# `.venv/bin/ullt_solve` etc. work. (Should pip put them in .venv/bin itself, nothing is linked.)
t=$SECONDS
H_PKG="$( (echo "$H_PIP"; hash_of setup.py setup.cfg package.xml resource) | sha256sum | cut -d' ' -f1)"
PKG_CHECK='import importlib.metadata as md, os, sys
names = [e.name for e in md.distribution("ullt_ros").entry_points if e.group == "console_scripts"]
missing = [n for n in names if not os.access(os.path.join(sys.prefix, "bin", n), os.X_OK)]
sys.exit(f"console scripts missing from bin: {missing}" if missing or not names else 0)'
if fresh ullt_ros "$H_PKG" && quiet "$VPY" -c "$PKG_CHECK"; then
  say ullt_ros "up to date"
else
  : >"$LOGS/ullt_ros.log"
  (cd "$ROOT" && run ullt_ros "$VPY" -m pip install --no-deps -e .)
  # drop links to scripts that no longer exist, then link the current ones
  find "$VENV/bin" -maxdepth 1 -type l -lname '../lib/ullt_ros/*' ! -exec test -e {} \; -delete
  if [ -d "$VENV/lib/ullt_ros" ]; then
    for s in "$VENV"/lib/ullt_ros/*; do
      [ -f "$s" ] || continue
      n="$(basename "$s")"
      [ -e "$VENV/bin/$n" ] && [ ! -L "$VENV/bin/$n" ] && continue   # pip put a real one there
      ln -sfn "../lib/ullt_ros/$n" "$VENV/bin/$n"
    done
  fi
  run ullt_ros "$VPY" -c "$PKG_CHECK"
  stamp ullt_ros "$H_PKG"
  say ullt_ros "pip install -e . done, console scripts in .venv/bin $(t_step "$t")"
fi

say done "environment ready in $((SECONDS - T0))s ($VENV)"
