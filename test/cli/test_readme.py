"""What the README says is what exists and runs: every command in its fenced bash blocks names
an installed console script, a module, a file, a launch argument or a pinned package that
exists, with options that the command accepts; the cheap ones run here verbatim, and every
installed console script answers ``--help`` from the installed environment."""
from __future__ import annotations

import importlib.util
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
BIN = Path(sys.executable).parent
README = (REPO / "README.md").read_text()
SCRIPTS = re.findall(r"'(\w+) = ullt_ros[\w.]+:main'", (REPO / "setup.py").read_text())
ROS_SCRIPTS = {"loads_node", "kinematics_sim"}
PINS = dict(re.findall(r"^([A-Za-z0-9_.\-\[\]]+)==([\w.]+)", (REPO / "tools" / "requirements.txt")
                       .read_text(), re.M))
TESTS_TEXT = "\n".join(p.read_text() for p in (REPO / "test").rglob("*.py"))


def _commands() -> list[str]:
    cmds = []
    for block in re.findall(r"```bash\n(.*?)```", README, re.S):
        for line in block.splitlines():
            line = re.sub(r"\s+#\s.*$", "", line).strip()
            if line and not line.startswith("#"):
                cmds += [c.strip() for c in line.split("&&")]
    return cmds


COMMANDS = _commands()


def _help(name: str) -> str:
    r = subprocess.run([str(BIN / name), "--help"], capture_output=True, text=True, timeout=60,
                       cwd=REPO)
    assert r.returncode == 0, f"{name} --help: {r.stderr[-2000:]}"
    return r.stdout


def _check_options(name: str, args: list[str]) -> None:
    """Every --option of a ullt_* command is one its parser knows."""
    text = _help(name)
    for a in args:
        if a.startswith("--") and a not in ("--ros-args", "--params-file"):
            assert a.split("=")[0] in text, f"{name}: README option {a} not in --help"


def test_the_two_setup_commands_come_first():
    blocks = re.findall(r"```bash\n(.*?)```", README, re.S)
    assert blocks[0].strip() == "bash tools/setup.sh && .venv/bin/python -m ullt_ros"
    assert blocks[1].strip() == "bash tools/setup.sh && .venv/bin/python -m pytest -q"
    ci = (REPO / ".ci" / "run").read_text()
    assert ".venv/bin/python -m pytest -q" in ci


def test_every_console_script_named_is_installed():
    named = set(re.findall(r"\b(ullt_\w+|loads_node|kinematics_sim)\b", README))
    named -= {"ullt_ros", "ullt_msgs", "ullt_venv"}
    assert named <= set(SCRIPTS), named - set(SCRIPTS)
    for s in SCRIPTS:
        assert (BIN / s).is_file(), s


@pytest.mark.parametrize("name", sorted(set(SCRIPTS) - ROS_SCRIPTS))
def test_offline_console_scripts_help(name):
    assert "usage" in _help(name).lower()


@pytest.mark.ros
@pytest.mark.parametrize("name", sorted(ROS_SCRIPTS))
def test_node_help_prints_the_parameter_table_and_exits(name):
    from ullt_ros.ros import params as P
    text = _help(name)
    table = P.PARAMS if name == "loads_node" else P.SIM_PARAMS
    for p in table:
        assert f"  {p.name} = " in text, p.name


@pytest.mark.parametrize("cmd", COMMANDS)
def test_readme_command_names_what_exists(cmd):
    words = shlex.split(cmd.replace("<this repo>", "REPO"))
    env = [w for w in words if re.match(r"^[A-Z_]+=", w)]
    words = words[len(env):]
    head, args = words[0], words[1:]
    if head == "bash":
        assert (REPO / args[0]).is_file()
    elif head == ".venv/bin/python":
        if args[0] == "-m":
            assert importlib.util.find_spec(args[1]) is not None, args[1]
        else:
            assert (REPO / args[0]).is_file(), args[0]
    elif head == ".venv/bin/rerun":     # Rerun's CLI (rerun-sdk): the subcommand a test runs
        assert f'"{args[0]}", "{args[1]}"' in TESTS_TEXT, f"no test runs rerun {args[:2]}"
    elif head.startswith(".venv/bin/"):
        name = head.split("/")[-1]
        assert name in SCRIPTS, name
        if name not in ROS_SCRIPTS:
            _check_options(name, args)
        for i, a in enumerate(args):
            if a == "--params-file":
                assert (REPO / args[i + 1]).is_file(), args[i + 1]
    elif head == "ros2":
        assert args[1] == "ullt_ros", cmd
        if args[0] == "run":
            assert args[2] in SCRIPTS
            for i, a in enumerate(args):
                if a == "--params-file":
                    assert (REPO / args[i + 1]).is_file(), args[i + 1]
        else:
            assert args[0] == "launch"
            launch = (REPO / "launch" / args[2]).read_text()
            declared = re.findall(r"DeclareLaunchArgument\(\s*['\"](\w+)['\"]", launch)
            for a in args[3:]:
                key, _, value = a.partition(":=")
                assert key in declared, f"launch argument {key} not declared: {declared}"
                if value.endswith(".yaml"):
                    assert (REPO / value).is_file(), value
    elif head == "ln":                  # the workspace link to the interface package
        assert args[1] == "ullt_ros/msg_defs" and (REPO / "msg_defs" / "package.xml").is_file()
        assert "ln -s ullt_ros/msg_defs" in TESTS_TEXT
    elif head in ("colcon", "rosdep"):
        # typed verbatim by the colcon test (test/ros/test_colcon.py)
        assert cmd in TESTS_TEXT, f"no test types {cmd!r}"
    elif head == "python3" and args[:2] == ["-m", "venv"]:
        pass
    elif head.endswith("/pip") and args[0] == "install":
        for spec in args[1:]:
            name, _, version = spec.partition("==")
            pinned = PINS.get(name)
            assert pinned == version, f"{spec}: tools/requirements.txt pins {pinned}"
    elif head in ("cd", "git", "source"):
        pass
    else:
        pytest.fail(f"README command not understood by this test: {cmd}")


SOLVE_RUNS = [c for c in COMMANDS if c.startswith(".venv/bin/ullt_solve")]


@pytest.mark.parametrize("cmd", SOLVE_RUNS)
def test_readme_solver_commands_run_verbatim(cmd):
    r = subprocess.run(shlex.split(cmd), capture_output=True, text=True, timeout=120, cwd=REPO)
    assert r.returncode == 0, r.stderr[-2000:]
    assert "CT_mean" in r.stdout if "--json" in cmd else "mean thrust C_T" in r.stdout
