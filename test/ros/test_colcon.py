"""Both packages of the repository build, install, run and test in a colcon workspace (issue 11).

The repository is the ament_python package ``ullt_ros`` with the ament_cmake package
``ullt_msgs`` in ``msg_defs/``. colcon's crawler (colcon-recursive-crawl) and rosdep's
``--from-paths`` (catkin_pkg ``find_package_paths``) stop descending at the first folder that is
a package, so in ``~/ws/src/ullt_ros`` a plain ``colcon build`` finds ``ullt_ros`` alone and a
plain ``rosdep install --from-paths src --ignore-src`` fails on the key ``ullt_msgs``. No file in
the repository changes that: ``COLCON_IGNORE`` drops the whole subtree, ``colcon.pkg`` only
describes the folder it is in, ``colcon_defaults.yaml`` and ``colcon.meta`` are read from the
current directory (the workspace root) or ``$COLCON_HOME``. Two ways work, both typed here:

* the workspace layout: one symlink ``src/ullt_msgs -> ullt_ros/msg_defs`` (both crawlers follow
  symlinks); after it every plain command finds both packages::

      ln -s ullt_ros/msg_defs src/ullt_msgs
      rosdep install --from-paths src --ignore-src -y
      colcon build

* naming ``msg_defs/`` on every command (the README's)::

      rosdep install --from-paths src/ullt_ros src/ullt_ros/msg_defs --ignore-src -y
      colcon build --base-paths src/ullt_ros src/ullt_ros/msg_defs

The workspace is a copy of this repository in a scratch folder; colcon is the project venv's
(tools/requirements.txt), built against the venv's PyPI ROS 2 Jazzy wheels as the underlay (what
``/opt/ros/jazzy`` is on a real install): ``AMENT_PREFIX_PATH`` and ``CMAKE_PREFIX_PATH`` are the
venv, ``VIRTUAL_ENV`` makes CMake's FindPython3 take the venv interpreter. The venv itself
already holds an editable ``ullt_ros`` and a cmake-built ``ullt_msgs`` (tools/setup.sh), so
every check asserts that what ran came from the workspace's install tree. The wheels'
``.pth`` bootstrap re-executes Python with ``LD_LIBRARY_PATH`` in set order (random) unless
``_ROS_WHEELS_BOOTSTRAP_COMPLETE`` is set: child processes get that guard and an
``LD_LIBRARY_PATH`` with the workspace's libraries first (as ``install/setup.sh`` prepends them),
else the venv's own ``libullt_msgs__*.so`` could be loaded instead.

rosdep has no database here: a local one (every key of both package.xml files except ours, each
mapped to an installed Debian package, as the ROS index maps them) and an empty rosdistro index
stand in for ``rosdep init``/``rosdep update``; ``ullt_msgs`` is unknown to it, as to the real one.
"""
from __future__ import annotations

import os
import random
import re
import shutil
import signal
import subprocess
import sys
import sysconfig
import time
from pathlib import Path

import pytest

pytestmark = [pytest.mark.ros, pytest.mark.timeout(600)]

REPO = Path(__file__).resolve().parents[2]
VENV = Path(sys.prefix)
BIN = Path(sys.executable).parent
TOP_LEVEL_SKIP = {".git", ".venv", "out", "build", "install", "log"}
ANYWHERE_SKIP = {"__pycache__", ".pytest_cache", ".ruff_cache", ".mypy_cache"}
# colcon test: a small fast subset of the suite (seconds), through the pytest step of colcon
PYTEST_SUBSET = ["test/core/test_theodorsen.py", "-m", "not ros"]


def _tool(name: str) -> str:
    path = BIN / name
    if not path.is_file():
        pytest.fail(f"{path} missing: run tools/setup.sh (tools/requirements.txt pins colcon "
                    "and rosdep)")
    return str(path)


def _venv_libs() -> list[str]:
    """What the ros-wheels bootstrap puts on LD_LIBRARY_PATH, in a fixed order."""
    site = Path(sysconfig.get_paths()["purelib"])
    return [str(VENV / "lib")] + sorted(str(p.resolve()) for p in site.glob("ros_*.libs")
                                        if p.is_dir())


def _run(cmd, cwd, env, timeout=120, ok=True):
    r = subprocess.run([str(c) for c in cmd], cwd=cwd, env=env, stdout=subprocess.PIPE,
                       stderr=subprocess.STDOUT, text=True, timeout=timeout,
                       stdin=subprocess.DEVNULL)
    if ok and r.returncode != 0:
        pytest.fail(f"{' '.join(map(str, cmd))} (cwd {cwd}) exited {r.returncode}:\n"
                    f"{r.stdout[-6000:]}")
    return r


def _listed(out: str) -> dict[str, str]:
    """``colcon list`` lines ``name<TAB>path<TAB>(type)`` -> {name: path}."""
    return {m[0]: m[1] for m in re.findall(r"^(\S+)\t(\S+)\t\(", out, re.M)}


def _copy_repo(dst: Path) -> None:
    def ignore(folder, names):
        skip = {n for n in names if n in ANYWHERE_SKIP or n.endswith(".egg-info")}
        if Path(folder).resolve() == REPO:
            skip |= TOP_LEVEL_SKIP & set(names)
        return skip
    shutil.copytree(REPO, dst, ignore=ignore, symlinks=True)


def _rosdep_db(root: Path, src: Path) -> dict:
    """An offline rosdep database for every key that the packages name (not ullt_*)."""
    import yaml
    from catkin_pkg.package import parse_package
    keys = set()
    for xml in (src / "package.xml", src / "msg_defs" / "package.xml"):
        pkg = parse_package(str(xml))
        for kind in ("build_depends", "buildtool_depends", "build_export_depends",
                     "buildtool_export_depends", "exec_depends", "test_depends", "doc_depends"):
            keys |= {d.name for d in getattr(pkg, kind)}
    keys -= {"ullt_ros", "ullt_msgs"}
    db = root / "rosdep"
    (db / "sources.list.d").mkdir(parents=True)
    # coreutils: an installed Debian package, so that `rosdep install -y` has nothing to install
    rules = {k: {"debian": ["coreutils"], "ubuntu": ["coreutils"]} for k in sorted(keys)}
    (db / "local.yaml").write_text(yaml.safe_dump(rules))
    (db / "sources.list.d" / "10-local.list").write_text(f"yaml file://{db / 'local.yaml'}\n")
    (db / "index.yaml").write_text("%YAML 1.1\n---\ntype: index\nversion: 4\ndistributions: {}\n")
    return {"ROSDEP_SOURCE_PATH": str(db / "sources.list.d"), "ROS_HOME": str(root / "ros_home"),
            "ROSDISTRO_INDEX_URL": f"file://{db / 'index.yaml'}", "ROS_DISTRO": "jazzy",
            "ROS_PYTHON_VERSION": "3"}


@pytest.fixture(scope="module")
def ws(tmp_path_factory):
    colcon, rosdep = _tool("colcon"), _tool("rosdep")
    root = tmp_path_factory.mktemp("colcon")
    ws = root / "ws"
    _copy_repo(ws / "src" / "ullt_ros")
    drop = ("PYTEST_", "COLCON", "COV_CORE_", "AMENT_", "ROS_", "RMW_", "CMAKE_", "PYTHON")
    base = {k: v for k, v in os.environ.items() if not k.startswith(drop)}
    base.pop("VIRTUAL_ENV", None)
    base.update(
        PATH=f"{BIN}{os.pathsep}{os.environ.get('PATH', '/usr/bin:/bin')}",
        AMENT_PREFIX_PATH=str(VENV),           # the underlay: /opt/ros/jazzy on a real install
        COLCON_HOME=str(root / "colcon_home"),  # no user defaults.yaml or mixins
        LD_LIBRARY_PATH=os.pathsep.join(_venv_libs()), _ROS_WHEELS_BOOTSTRAP_COMPLETE="1",
        ROS_DOMAIN_ID=str(random.SystemRandom().randint(1, 100)),
        ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", ROS_LOG_DIR=str(root / "ros_log"),
        RCUTILS_LOGGING_BUFFERED_STREAM="0", RCUTILS_COLORIZED_OUTPUT="0", PYTHONUNBUFFERED="1")
    build = dict(base, CMAKE_PREFIX_PATH=str(VENV), VIRTUAL_ENV=str(VENV))
    # rosdep: no AMENT_PREFIX_PATH (--ignore-src also skips what it lists, and the venv's ament
    # index holds the ullt_msgs of tools/setup.sh, which would hide the missing msg_defs)
    rosdep_env = {k: v for k, v in base.items() if k != "AMENT_PREFIX_PATH"}
    rosdep_env.update(_rosdep_db(root, ws / "src" / "ullt_ros"))
    _run([rosdep, "update"], root, rosdep_env)
    state = {"root": root, "path": ws, "base": base, "build": build, "rosdep": rosdep_env,
             "colcon": colcon, "rosdep_bin": rosdep}
    return state


def _colcon(ws, cmd: str, env, *extra: str, timeout=120):
    """Run ``cmd`` as typed (a README line) in the workspace root, the venv's colcon."""
    words = cmd.split()
    assert words[0] == "colcon", cmd
    return _run([ws["colcon"], *words[1:], *extra], ws["path"], env, timeout=timeout)


def _colcon_list(ws, cmd: str = "colcon list") -> dict[str, str]:
    return _listed(_colcon(ws, cmd, ws["build"]).stdout)


def _rosdep(ws, cmd: str, ok=True):
    """``cmd`` as typed, plus --simulate: nothing is ever installed by this test (it prints
    the install commands it would run, and nothing when every key resolves to an installed
    package; exit 1 on a key that no source package and no database rule provides)."""
    words = cmd.split()
    assert words[0] == "rosdep", cmd
    return _run([ws["rosdep_bin"], *words[1:], "--simulate"], ws["path"], ws["rosdep"], ok=ok)


def test_plain_commands_miss_msg_defs_without_the_link(ws):
    """Issue 11 as it was: one package for colcon, an unknown key ullt_msgs for rosdep."""
    assert _colcon_list(ws) == {"ullt_ros": "src/ullt_ros"}
    r = _rosdep(ws, "rosdep install --from-paths src --ignore-src -y", ok=False)
    assert r.returncode != 0 and "Cannot locate rosdep definition for [ullt_msgs]" in r.stdout, \
        r.stdout


def test_naming_msg_defs_finds_both(ws):
    """The README's commands, in a workspace without the link."""
    assert _colcon_list(ws, "colcon list --base-paths src/ullt_ros src/ullt_ros/msg_defs") == {
        "ullt_ros": "src/ullt_ros", "ullt_msgs": "src/ullt_ros/msg_defs"}
    r = _rosdep(
        ws, "rosdep install --from-paths src/ullt_ros src/ullt_ros/msg_defs --ignore-src -y")
    assert "install" not in r.stdout, r.stdout       # resolved, and nothing left to install


def test_linked_workspace_plain_commands_find_both(ws):
    _run(["ln", "-s", "ullt_ros/msg_defs", "src/ullt_msgs"], ws["path"], ws["base"])
    assert _colcon_list(ws) == {"ullt_ros": "src/ullt_ros", "ullt_msgs": "src/ullt_msgs"}
    # a base path given twice (through the link and by name) is crawled once
    assert _colcon_list(ws, "colcon list --base-paths src src/ullt_ros/msg_defs") == {
        "ullt_ros": "src/ullt_ros", "ullt_msgs": "src/ullt_msgs"}
    r = _rosdep(ws, "rosdep install --from-paths src --ignore-src -y")
    assert "install" not in r.stdout, r.stdout       # resolved, and nothing left to install


@pytest.fixture(scope="module")
def built(ws):
    """Plain ``colcon build`` in the linked workspace, from scratch; then the README's
    ``colcon build --base-paths src/ullt_ros src/ullt_ros/msg_defs`` over it (incremental)."""
    if not (ws["path"] / "src" / "ullt_msgs").is_symlink():
        _run(["ln", "-s", "ullt_ros/msg_defs", "src/ullt_msgs"], ws["path"], ws["base"])
    t0 = time.monotonic()
    plain = _colcon(ws, "colcon build", ws["build"], timeout=540)
    ws["build_s"] = time.monotonic() - t0
    named = _colcon(ws, "colcon build --base-paths src/ullt_ros src/ullt_ros/msg_defs", ws["build"],
                    timeout=300)
    install = ws["path"] / "install"
    # the environment of `source install/setup.bash` (sh flavour) over the base environment
    out = _run(["sh", "-c", '. "$1" && env -0', "sh", install / "setup.sh"],
               ws["path"], ws["base"]).stdout
    env = dict(item.split("=", 1) for item in out.split("\0") if "=" in item)
    # (colcon's prepend leaves a trailing ':' on an empty variable: the current directory)
    env["LD_LIBRARY_PATH"] = os.pathsep.join(
        p for p in env["LD_LIBRARY_PATH"].split(os.pathsep) if p)
    env["_ROS_WHEELS_BOOTSTRAP_COMPLETE"] = "1"
    ws.update(plain=plain.stdout, named=named.stdout, install=install, run_env=env)
    return ws


def test_colcon_build_builds_both(built):
    for out in (built["plain"], built["named"]):
        assert "Finished <<< ullt_msgs" in out and "Finished <<< ullt_ros" in out, out[-3000:]
        assert "Failed" not in out and "Aborted" not in out, out[-3000:]
    cache = (built["path"] / "build" / "ullt_msgs" / "CMakeCache.txt").read_text()
    py = re.search(r"^_?Python3_EXECUTABLE:\w+=(.+)$", cache, re.M)
    assert py and Path(py[1]).parent == BIN, "CMake did not take the venv's Python"
    install = built["install"]
    assert (install / "ullt_msgs" / "share" / "ament_index" / "resource_index" / "packages"
            / "ullt_msgs").is_file()
    assert os.access(install / "ullt_ros" / "lib" / "ullt_ros" / "loads_node", os.X_OK)


PROBE = r"""
import json, os, sys
from ament_index_python.packages import get_package_prefix
import ullt_msgs, ullt_ros
from ullt_msgs.msg import WingKinematics, WingLoads, WingModel
for T in (WingKinematics, WingLoads, WingModel):
    type(T).__import_type_support__()
    assert T._TYPE_SUPPORT is not None, T
maps = sorted({l.split()[-1] for l in open('/proc/self/maps') if 'ullt_msgs' in l and '/' in l})
print(json.dumps({'ros_prefix': get_package_prefix('ullt_ros'),
                  'msgs_prefix': get_package_prefix('ullt_msgs'),
                  'ullt_msgs': ullt_msgs.__file__, 'ullt_ros': ullt_ros.__file__, 'maps': maps}))
"""


def _in(path, folder: Path) -> bool:
    return Path(path).resolve().is_relative_to(folder.resolve())


def test_install_tree_is_what_python_finds(built):
    import json
    install, env = built["install"], built["run_env"]
    assert env["LD_LIBRARY_PATH"].split(os.pathsep)[0] == str(install / "ullt_msgs" / "lib")
    assert env["AMENT_PREFIX_PATH"].split(os.pathsep)[:2] == [
        str(install / "ullt_ros"), str(install / "ullt_msgs")]
    r = _run([sys.executable, "-c", PROBE], built["root"], env)
    info = json.loads(r.stdout.strip().splitlines()[-1])
    assert Path(info["ros_prefix"]) == install / "ullt_ros"
    assert Path(info["msgs_prefix"]) == install / "ullt_msgs"
    assert _in(info["ullt_msgs"], install / "ullt_msgs"), info["ullt_msgs"]
    assert _in(info["ullt_ros"], install / "ullt_ros"), info["ullt_ros"]
    assert info["maps"] and all(_in(m, install) for m in info["maps"]), info["maps"]


def _loads_node(built) -> Path:
    """What ``ros2 run ullt_ros loads_node`` runs: <prefix of ullt_ros>/lib/ullt_ros/loads_node,
    the prefix from the ament index (AMENT_PREFIX_PATH)."""
    r = _run([sys.executable, "-c", "from ament_index_python.packages import get_package_prefix;"
              "print(get_package_prefix('ullt_ros'))"], built["root"], built["run_env"])
    exe = Path(r.stdout.strip().splitlines()[-1]) / "lib" / "ullt_ros" / "loads_node"
    assert exe == built["install"] / "ullt_ros" / "lib" / "ullt_ros" / "loads_node"
    return exe


def test_loads_node_help_from_the_install_tree(built):
    r = _run([_loads_node(built), "--help"], built["root"], built["run_env"], timeout=60)
    assert "usage: loads_node" in r.stdout and "loads_node parameters" in r.stdout, r.stdout
    assert "  n_stations = 32" in r.stdout and "  span = 0.3" in r.stdout, r.stdout


def test_loads_node_runs_from_the_install_tree(built):
    exe, log_path = _loads_node(built), built["root"] / "loads_node.log"
    with open(log_path, "wb") as log:
        proc = subprocess.Popen([str(exe), "--ros-args", "-p", "span:=0.42", "-p",
                                 "n_stations:=16"], cwd=built["root"], env=built["run_env"],
                                stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)
        try:
            deadline, text = time.monotonic() + 60, ""
            while time.monotonic() < deadline and proc.poll() is None:
                text = log_path.read_text(errors="replace")
                if "ready:" in text:
                    break
                time.sleep(0.1)
            assert "ready: rectangular wing, span 0.42 m" in text and "16 stations" in text, \
                f"rc={proc.poll()}\n{text[-3000:]}"
            maps = {line.split()[-1] for line in open(f"/proc/{proc.pid}/maps")
                    if "ullt_msgs" in line and "/" in line}
            assert maps and all(_in(m, built["install"]) for m in maps), maps
            proc.send_signal(signal.SIGINT)
            rc = proc.wait(timeout=30)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait(timeout=10)
    assert rc == 0, log_path.read_text(errors="replace")[-3000:]


def test_colcon_test_runs_tests(built):
    env = built["run_env"]        # after `source install/setup.bash`, as in the README
    r = _colcon(built, "colcon test --packages-select ullt_ros", env, "--pytest-args",
                *PYTEST_SUBSET, timeout=300)
    assert "Finished <<< ullt_ros" in r.stdout, r.stdout[-3000:]
    xml = built["path"] / "build" / "ullt_ros" / "pytest.xml"
    assert xml.is_file()
    # colcon test-result exits 1 on any failure or error
    res = _colcon(built, "colcon test-result --verbose", env).stdout
    m = re.search(r"Summary: (\d+) tests, (\d+) errors, (\d+) failures", res)
    assert m, res
    assert int(m[1]) > 0 and m[2] == "0" and m[3] == "0", res
    print(f"colcon build (plain, from scratch): {built['build_s']:.1f} s; colcon test: {m[0]}")
