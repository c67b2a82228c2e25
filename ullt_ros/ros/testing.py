"""Test harness for ROS 2 runs of the package's nodes (tests, benchmarks, examples).

Nodes run as separate processes (the console scripts in the venv, ``--ros-args ...``); the
probe node lives in the calling process. Everything that waits has a deadline and every
process started here is stopped by ``RosProcess.stop`` (and, as a last resort, at exit).
"""
from __future__ import annotations

import atexit
import contextlib
import math
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
BIN = Path(sys.executable).parent          # the venv's bin (console scripts live here)
PAPER = REPO / "config" / "paper_water_tunnel.yaml"

_LIVE: set = set()


def random_domain() -> int:
    """A ROS_DOMAIN_ID for one run (1..100: valid port range with any participant count)."""
    return random.SystemRandom().randint(1, 100)


def memory_mb(pid: int, anon_only: bool = False) -> tuple[float, float]:
    """(RSS, RssAnon + RssShmem) of a process [MB] (Linux /proc): the second is where a leak
    grows; file-backed pages (library code) come and go with the kernel's reclaim. With
    ``anon_only`` the second is RssAnon alone (the heap, without the shared output ring,
    whose pages count as they are first touched)."""
    kb = {}
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            key, _, value = line.partition(":")
            if key in ("VmRSS", "RssAnon", "RssShmem"):
                kb[key] = int(value.split()[0])
    shmem = 0 if anon_only else kb["RssShmem"]
    return kb["VmRSS"] / 1e3, (kb["RssAnon"] + shmem) / 1e3


#: s per block of ``floor_slope_mb_per_min``
FLOOR_BLOCK = 10.0


def slope_mb_per_min(t, mb) -> float:
    """Least-squares slope [MB/min] of memory samples [MB] at times t [s]."""
    import numpy as np
    return float(np.polyfit(np.asarray(t, float) / 60.0, np.asarray(mb, float), 1)[0])


def floor_slope_mb_per_min(t, mb, block: float = FLOOR_BLOCK) -> float:
    """Slope [MB/min] of the memory's floor: the smallest sample of each ``block`` seconds
    (at the block's middle), and the median of the slopes between every two blocks (Theil-Sen).
    Memory that is kept raises every later floor; a buffer that comes and goes (a bag chunk,
    a Rerun batch) does not, and a block whose floor one of them raised, or whose samples
    missed a buffer's low point, moves the median little (a least-squares line through the
    floors moved up to 0.2 MB/min in 2 minutes on such blocks)."""
    import numpy as np
    t, mb = np.asarray(t, float), np.asarray(mb, float)
    idx = np.floor((t - t[0]) / block).astype(int)
    blocks = np.unique(idx)
    if blocks.size < 2:
        raise ValueError(f"a floor slope needs samples over two blocks of {block:g} s at least")
    floor = np.array([mb[idx == b].min() for b in blocks])
    x = (blocks + 0.5) * block / 60.0
    i, j = np.triu_indices(blocks.size, 1)
    return float(np.median((floor[j] - floor[i]) / (x[j] - x[i])))


def ros_env(domain: int) -> dict:
    env = dict(os.environ)
    env.update(ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
               RCUTILS_LOGGING_BUFFERED_STREAM="0", RCUTILS_COLORIZED_OUTPUT="0",
               PYTHONUNBUFFERED="1")
    env.pop("ROS_LOCALHOST_ONLY", None)
    return env


def reliable(topic: str, side: str = "subscription", depth: int | None = None) -> list[str]:
    """``-p`` arguments overriding the QoS of ``topic`` (a resolved name) to reliable."""
    out = ["-p", f"qos_overrides.{topic}.{side}.reliability:=reliable"]
    if depth is not None:
        out += ["-p", f"qos_overrides.{topic}.{side}.depth:={int(depth)}"]
    return out


class RosProcess:
    """One node process; output (stdout + stderr, i.e. the ROS log) goes to a file."""

    def __init__(self, name: str, argv: list[str], env: dict, log_dir: Path):
        self.name = name
        self.log_path = Path(log_dir) / f"{name}.log"
        self._log = open(self.log_path, "wb")
        self.argv = [str(a) for a in argv]
        self.proc = subprocess.Popen(self.argv, stdout=self._log, stderr=subprocess.STDOUT,
                                     stdin=subprocess.DEVNULL, env=env, cwd=REPO,
                                     start_new_session=True)
        self.pid = self.proc.pid
        _LIVE.add(self)

    def log(self) -> str:
        self._log.flush()
        return self.log_path.read_text(errors="replace")

    def log_size(self) -> int:
        return self.log_path.stat().st_size

    def log_since(self, offset: int) -> str:
        with open(self.log_path, "rb") as f:
            f.seek(offset)
            return f.read().decode(errors="replace")

    def alive(self) -> bool:
        return self.proc.poll() is None

    def wait_log(self, text: str, timeout: float) -> bool:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if text in self.log():
                return True
            if not self.alive():
                return text in self.log()
            time.sleep(0.05)
        return False

    def send_signal(self, sig) -> None:
        if self.alive():
            os.kill(self.pid, sig)

    def stall(self, seconds: float) -> None:
        """Stop the process for ``seconds`` (SIGSTOP, then SIGCONT), as a loaded machine's
        stall would: its middleware input history fills to its depth meanwhile."""
        self.send_signal(signal.SIGSTOP)
        try:
            time.sleep(seconds)
        finally:
            self.send_signal(signal.SIGCONT)

    def wait(self, timeout: float):
        """Exit code, or None if still running after ``timeout``."""
        try:
            return self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            return None

    def stop(self, sig=signal.SIGINT, timeout: float = 5.0):
        """Signal, wait, then SIGKILL the process (by its own pid only). Returns the code."""
        try:
            if self.alive():
                self.send_signal(sig)
                if self.wait(timeout) is None:
                    self.proc.kill()
                    self.proc.wait(timeout=5)
            return self.proc.returncode
        finally:
            _LIVE.discard(self)
            self._log.close()


@atexit.register
def _kill_leftovers():
    for p in list(_LIVE):
        try:
            p.proc.kill()
            p.proc.wait(timeout=2)
        except Exception:
            pass


def start_loads_node(name: str, env: dict, log_dir: Path, *extra: str, params_file=PAPER,
                     reliable_input: bool = True, depth: int | None = None,
                     program: list[str] | None = None) -> RosProcess:
    """loads_node renamed to ``name`` (topics /<name>/...), paper config by default;
    ``program``: the command instead of the ``loads_node`` console script (a bench's
    variant of the node)."""
    args = []
    if params_file:
        args += ["--params-file", str(params_file)]
    if name != "loads_node":
        args += ["-r", f"__node:={name}"]
    if reliable_input:
        args += reliable(f"/{name}/kinematics", depth=depth)
    args += list(extra)
    cmd = program if program is not None else [str(BIN / "loads_node")]
    return RosProcess(name, [*cmd, "--ros-args", *args], env, log_dir)


def start_sim(name: str, env: dict, log_dir: Path, *extra: str,
              reliable_output: bool = True) -> RosProcess:
    args = ["-r", f"__node:={name}"] if name != "kinematics_sim" else []
    if reliable_output:
        args += reliable("/loads_node/kinematics", side="publisher")
    args += list(extra)
    return RosProcess(name, [str(BIN / "kinematics_sim"), "--ros-args", *args], env, log_dir)


# ------------------------------------------------------------------------------------------
# probe side (needs rclpy initialised)
# ------------------------------------------------------------------------------------------
def stamp_ns(stamp) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def ns_to_stamp(ns: int):
    from builtin_interfaces.msg import Time
    return Time(sec=int(ns // 1_000_000_000), nanosec=int(ns % 1_000_000_000))


def diag_values(arr, node_name: str) -> dict | None:
    """key -> value of ``node_name``'s status in a DiagnosticArray (None if absent)."""
    for st in arr.status:
        if st.name.startswith(f"{node_name}:"):
            d = {kv.key: kv.value for kv in st.values}
            d["_level"] = int.from_bytes(st.level, "little") if isinstance(st.level, bytes) \
                else int(st.level)
            d["_message"] = st.message
            return d
    return None


def _spinner(node, executor):
    if executor is not None:
        return lambda t: executor.spin_once(timeout_sec=t)
    import rclpy
    return lambda t: rclpy.spin_once(node, timeout_sec=t)


def spin_until(node, pred, timeout: float, step: float = 0.01, executor=None) -> bool:
    """spin_once until ``pred()`` is true or the deadline passes; returns pred()."""
    spin = _spinner(node, executor)
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if pred():
            return True
        spin(step)
    return bool(pred())


def spin_for(node, seconds: float, step: float = 0.01, executor=None) -> None:
    spin = _spinner(node, executor)
    deadline = time.monotonic() + seconds
    while True:
        left = deadline - time.monotonic()
        if left <= 0:
            return
        spin(min(step, left))


def spin_future(node, future, timeout: float):
    if not spin_until(node, future.done, timeout):
        raise TimeoutError("service call did not complete in time")
    return future.result()


def collect_diagnostics(probe, node_name: str = "loads_node", timed: bool = False) -> list:
    """Subscribe ``probe`` to /diagnostics; returns the list that fills with ``node_name``'s
    key/values (``(monotonic s, values)`` pairs with ``timed``)."""
    from diagnostic_msgs.msg import DiagnosticArray
    out: list = []

    def on_diag(msg):
        d = diag_values(msg, node_name)
        if d is not None:
            out.append((time.monotonic(), d) if timed else d)
    probe.create_subscription(DiagnosticArray, "/diagnostics", on_diag, 50)
    return out


def latest_diagnostics(probe, node_name: str = "loads_node", qos=50) -> dict:
    """Subscribe ``probe`` to /diagnostics; returns a dict that holds ``node_name``'s latest
    key/values (replaced at each message)."""
    from diagnostic_msgs.msg import DiagnosticArray
    latest: dict = {}

    def on_diag(msg):
        d = diag_values(msg, node_name)
        if d is not None:
            latest.clear()
            latest.update(d)
    probe.create_subscription(DiagnosticArray, "/diagnostics", on_diag, qos)
    return latest


def bag_message_count(bag, topic: str) -> int:
    """Messages on ``topic`` in a finalized bag folder's MCAP (its summary statistics)."""
    from mcap.reader import make_reader
    with open(next(Path(bag).glob("*.mcap")), "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None and summary.statistics is not None, f"{bag}: not finalized"
    counts = summary.statistics.channel_message_counts
    return sum(int(counts.get(c.id, 0)) for c in summary.channels.values() if c.topic == topic)


def fit_first_harmonic(t, y, omega, t_ref):
    """Least squares y ~ c0 + Re(A e^{i omega (t - t_ref)}); returns complex A."""
    import numpy as np
    tau = np.asarray(t, float) - t_ref
    A = np.column_stack([np.ones_like(tau), np.cos(omega * tau), -np.sin(omega * tau)])
    c, *_ = np.linalg.lstsq(A, np.asarray(y, float), rcond=None)
    return complex(c[1], c[2])


def phase_deg(z: complex) -> float:
    return math.degrees(math.atan2(z.imag, z.real))


# ------------------------------------------------------------------------------------------
# the streamed case of the recording tests and benchmarks
# ------------------------------------------------------------------------------------------
import numpy as np  # noqa: E402

RERUN = BIN / "rerun"
# the streamed case: U = 1 m/s so that a cycle lasts 0.785 s
CHORD, K, U, H0 = 0.1, 0.4, 1.0, 0.05
FREQ = K * 2 * U / CHORD / (2 * math.pi)
RATE = 200.0
DEPTH = 1000                # history depth of the reliable kinematics link


class Proc(RosProcess):
    """RosProcess, stopped with SIGTERM by default (the recording's finalizer)."""

    def send(self, sig) -> None:
        self.send_signal(sig)

    def stop(self, sig=signal.SIGTERM, timeout: float = 10.0):
        return super().stop(sig, timeout)




def node_argv(name: str, *extra, kin_topic: str = "/loads_node/kinematics", params=PAPER):
    args = ["--params-file", str(params)] if params else []
    if name != "loads_node":
        args += ["-r", f"__node:={name}"]
        if kin_topic != f"/{name}/kinematics":
            args += ["-r", f"/{name}/kinematics:={kin_topic}"]
    args += reliable(kin_topic, "subscription", DEPTH)
    return [BIN / "loads_node", "--ros-args", *args, "-p", f"default_speed:={U}", *extra]


def sim_argv(*extra, rate=RATE):
    return [BIN / "kinematics_sim", "--ros-args", "-p", "motion:=heave",
            "-p", f"reduced_frequency:={K}", "-p", f"chord:={CHORD}", "-p", f"speed:={U}",
            "-p", f"heave_amplitude:={H0}", "-p", f"rate:={rate}",
            *reliable("/loads_node/kinematics", "publisher", DEPTH), *extra]




def rerun_cli(*args, timeout=60):
    return subprocess.run([str(RERUN), *map(str, args)], capture_output=True, text=True,
                          timeout=timeout)


def fields_equal(a, b, names) -> list[str]:
    """Names of the fields that differ (NaN == NaN; sequences element-wise)."""
    bad = []
    for n in names:
        x, y = getattr(a, n), getattr(b, n)
        if isinstance(x, (bool, str)):
            same = x == y
        elif isinstance(x, (float, int)):
            same = (x == y) or (isinstance(x, float) and math.isnan(x) and math.isnan(y))
        else:
            xa, ya = np.asarray(list(x)), np.asarray(list(y))
            same = xa.shape == ya.shape and bool(np.all((xa == ya) | (
                np.isnan(xa.astype(float)) & np.isnan(ya.astype(float)))))
        if not same:
            bad.append(n)
    return bad


LOADS_FIELDS = ("estimator_mode", "lift_coefficient", "moment_coefficient", "thrust_coefficient",
                "suction_coefficient", "thrust_loss_coefficient", "power_coefficient", "lift",
                "pitching_moment", "thrust", "power", "freestream_speed", "reduced_frequency",
                "cl", "cm", "lesp", "chordwise_force", "suction", "lesp_amplitude",
                "lev_flags", "lev_warning", "status", "valid")
KIN_FIELDS = ("freestream_speed", "heave", "pitch", "flap", "heave_rate", "pitch_rate",
              "flap_rate", "heave_accel", "pitch_accel", "flap_accel", "pitch_pivot")


@contextlib.contextmanager
def node_in_this_process(*ros_args):
    """A LoadsNode in this process, in its own rclpy context with ``ros_args``; destroyed (its
    files finalized) and the context shut down on exit, or when the node fails to build."""
    import rclpy

    from ullt_ros.ros.loads_node import LoadsNode
    ctx = rclpy.Context()
    rclpy.init(context=ctx, args=["--ros-args", *ros_args])
    try:
        node = LoadsNode(context=ctx)
    except BaseException:                        # a node that does not build: no context left
        rclpy.try_shutdown(context=ctx)
        raise
    try:
        yield node
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)          # (a test may have shut it down already)


@contextlib.contextmanager
def probe_node(name: str):
    """A probe node in its own context on a random ROS_DOMAIN_ID, spun by a
    SingleThreadedExecutor; ``node.until(pred, timeout)`` spins until ``pred()``. Yields
    (node, the environment for the processes under test)."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions
    domain = random_domain()
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain, signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node(f"{name}_{os.getpid()}", context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    node.until = lambda pred, timeout: spin_until(node, pred, timeout, executor=ex)  # type: ignore[attr-defined]
    try:
        yield node, ros_env(domain)
    finally:
        ex.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
