"""Starting the nodes with parameters as a user types them: integers for doubles, misspelled
names, refused values (one line, no traceback), under a namespace with the config files."""
from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from ullt_ros.ros.testing import random_domain, ros_env

REPO = Path(__file__).resolve().parents[2]
BIN = Path(sys.executable).parent


def _start(tmp_path, name, *args):
    log = tmp_path / f"{name}.log"
    f = open(log, "w")
    p = subprocess.Popen([str(BIN / name), "--ros-args", *args], stdout=f,
                         stderr=subprocess.STDOUT, env=ros_env(random_domain()), cwd=REPO)
    return p, log


def _until_ready(p, log, timeout=60.0) -> str:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and p.poll() is None:
        if "ready:" in log.read_text() or "Hz," in log.read_text():
            break
        time.sleep(0.1)
    p.send_signal(signal.SIGINT)
    try:
        p.wait(timeout=15)
    except subprocess.TimeoutExpired:
        p.kill()
        p.wait(timeout=5)
    return log.read_text()


def test_integers_accepted_for_doubles_and_unknown_names_warned(tmp_path):
    p, log = _start(tmp_path, "loads_node", "-p", "span:=1", "-p", "chord:=1",
                    "-p", "densty:=1.2")
    text = _until_ready(p, log)
    assert "ready: rectangular wing, span 1 m, chord 1 m" in text, text
    assert "ignoring unknown parameter(s) densty" in text, text
    assert p.returncode == 0 and "Traceback" not in text


@pytest.mark.parametrize("arg,reason", [
    ("span:=-1", "span must be in [0.0001, 1000]"),
    ("planform:=triangle", "planform must be one of rectangular, elliptic, tapered, samples"),
    ("span:=wide", "span must be a number"),
    ("record:=3", "record must be true or false"),
    ("n_stations:=2.5", "n_stations"),
])
def test_refused_values_give_one_line_and_exit_2(tmp_path, arg, reason):
    r = subprocess.run([str(BIN / "loads_node"), "--ros-args", "-p", arg], capture_output=True,
                       text=True, timeout=60, env=ros_env(random_domain()))
    assert r.returncode == 2, r.stdout + r.stderr
    assert "Traceback" not in r.stderr and reason in r.stderr, r.stderr
    assert len([ln for ln in r.stderr.splitlines() if "error" in ln]) == 1, r.stderr


def test_simulator_refuses_an_unknown_motion(tmp_path):
    r = subprocess.run([str(BIN / "kinematics_sim"), "--ros-args", "-p", "motion:=wobble"],
                       capture_output=True, text=True, timeout=60, env=ros_env(random_domain()))
    assert r.returncode == 2 and "motion must be one of" in r.stderr, r.stderr
    assert "Traceback" not in r.stderr


def test_config_files_apply_under_a_namespace(tmp_path):
    p, log = _start(tmp_path, "loads_node", "-r", "__ns:=/mav1", "--params-file",
                    str(REPO / "config" / "mav_air.yaml"))
    text = _until_ready(p, log)
    assert "ready: tapered wing, span 0.15 m, chord 0.04 m, state_space mode, 16 stations" \
        in text, text


def test_a_refused_start_leaves_no_bag_and_no_rrd(tmp_path):
    """A configuration the model build refuses (max_speed below min_speed) with recording and
    Rerun on: exit 2 with one line, and no bag folder or .rrd left behind (before: an
    unfinalized 37-byte bag, which also made the next run with that record_path refuse)."""
    bag, rrd = tmp_path / "bag", tmp_path / "r.rrd"
    r = subprocess.run([str(BIN / "loads_node"), "--ros-args", "-p", "max_speed:=0.001",
                        "-p", "record:=true", "-p", f"record_path:={bag}",
                        "-p", "rerun_mode:=save", "-p", f"rerun_path:={rrd}"],
                       capture_output=True, text=True, timeout=60, env=ros_env(random_domain()))
    assert r.returncode == 2, r.stdout + r.stderr
    assert "max_speed" in r.stderr and "Traceback" not in r.stderr, r.stderr
    assert not bag.exists() and not rrd.exists()
