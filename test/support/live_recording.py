"""The shared live recording run of the recording and replay tests (over real DDS).

One live run (``live_run``, shared with test_replay.py) starts three loads_node processes on
a random ROS_DOMAIN_ID fed by one kinematics_sim (heave h0* = 0.5 at k = 0.4 on the paper
wing, U = 1 m/s: 1.27 Hz, 200 samples/s, reliable QoS on both sides):

* ``loads_node``: record:=true and rerun_mode:=save, stopped with SIGTERM while the sim runs;
* ``loads_kill``: record:=true, killed with SIGKILL mid-run;
* ``loads_bad``: record_path under a regular file (unwritable), stopped with SIGTERM.

An in-process probe (its own rclpy Context) subscribes to their outputs and the kinematics.
The BagWriter / RerunLog unit tests at the end start no process.
"""
from __future__ import annotations

import os
import random
import signal
import time
from dataclasses import dataclass, field
from pathlib import Path

import pytest

from ullt_ros.ros.testing import (CHORD, DEPTH, FREQ, H0, K, KIN_FIELDS, LOADS_FIELDS, PAPER, RATE,  # noqa: F401
                                  REPO, RERUN, U, Proc, fields_equal, node_argv, rerun_cli,
                                  ros_env, sim_argv, stamp_ns)



DATA_SECONDS = 6.0          # of loads received before the SIGTERM
KILL_AFTER = 3.5            # seconds of data before the SIGKILL of loads_kill


@dataclass
class LiveRun:
    base: Path
    domain: int
    bag: Path                      # loads_node (SIGTERM)
    rrd: Path
    kill_bag: Path                 # loads_kill (SIGKILL)
    bad_path: Path                 # loads_bad (unwritable)
    rc: dict = field(default_factory=dict)
    logs: dict = field(default_factory=dict)
    sim_alive_at_sigterm: bool = False
    probe: dict = field(default_factory=dict)        # topic -> [raw bytes]
    diag: dict = field(default_factory=dict)         # node name -> (level, {key: value})
    kill_last_out_ns: int = 0      # newest loads stamp of loads_kill's the probe had at the
                                   # SIGKILL (the node records a sample before answering it)
    error: str = ""


_CACHE: dict = {}


def live_run(tmp_path_factory) -> LiveRun:
    """The live run, done once per session (test_replay.py uses the same bag)."""
    if "run" not in _CACHE:
        try:
            _CACHE["run"] = _do_live_run(tmp_path_factory.mktemp("live"))
        except Exception as exc:       # do not retry in every module
            _CACHE["run"] = exc
    run = _CACHE["run"]
    if isinstance(run, Exception):
        raise run
    if run.error:
        pytest.fail(run.error)
    return run


def _do_live_run(base: Path) -> LiveRun:
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rclpy.serialization import deserialize_message
    from rclpy.signals import SignalHandlerOptions
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import WrenchStamped
    from std_msgs.msg import Bool
    from ullt_msgs.msg import WingKinematics, WingLoads

    domain = random.SystemRandom().randint(1, 100)
    env = ros_env(domain)
    (base / "afile").write_text("a regular file, not a folder\n")
    run = LiveRun(base=base, domain=domain, bag=base / "bag", rrd=base / "live.rrd",
                  kill_bag=base / "kill_bag", bad_path=base / "afile" / "bag")
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain, signal_handler_options=SignalHandlerOptions.NO)
    procs = {}
    try:
        probe = rclpy.create_node(f"rec_probe_{os.getpid()}", context=ctx)
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(probe)
        qos = QoSProfile(depth=DEPTH, reliability=ReliabilityPolicy.RELIABLE)
        topics = {"/loads_node/loads": WingLoads, "/loads_node/wrench": WrenchStamped,
                  "/loads_node/lev_warning": Bool, "/loads_node/kinematics": WingKinematics,
                  "/loads_bad/loads": WingLoads, "/loads_kill/loads": WingLoads}
        subs = {}
        for name, typ in topics.items():
            run.probe[name] = []
            subs[name] = probe.create_subscription(
                typ, name, lambda data, n=name: run.probe[n].append(data), qos, raw=True)

        def on_diag(data):
            arr = deserialize_message(data, DiagnosticArray)
            for st in arr.status:
                level = st.level if isinstance(st.level, int) else int.from_bytes(st.level,
                                                                                  "little")
                run.diag[st.name.split(":")[0]] = (level, {kv.key: kv.value for kv in st.values},
                                                   st.message)
        probe.create_subscription(DiagnosticArray, "/diagnostics", on_diag, qos, raw=True)

        def spin_until(pred, timeout):
            deadline = time.monotonic() + timeout
            while time.monotonic() < deadline and not pred():
                ex.spin_once(timeout_sec=0.01)
            return pred()

        def spin_for(seconds):
            deadline = time.monotonic() + seconds
            while time.monotonic() < deadline:
                ex.spin_once(timeout_sec=0.01)

        procs["node"] = Proc("loads_node", node_argv(
            "loads_node", "-p", "record:=true", "-p", f"record_path:={run.bag}",
            "-p", "rerun_mode:=save", "-p", f"rerun_path:={run.rrd}"), env, base)
        procs["kill"] = Proc("loads_kill", node_argv(
            "loads_kill", "-p", "record:=true", "-p", f"record_path:={run.kill_bag}"), env, base)
        procs["bad"] = Proc("loads_bad", node_argv(
            "loads_bad", "-p", "record:=true", "-p", f"record_path:={run.bad_path}"), env, base)
        for p in procs.values():
            if not p.wait_log("ready:", 60):
                run.error = f"{p.name} did not start:\n{p.log()[-3000:]}"
                return run
        # the probe sees every node's publishers before the sim starts
        nodes_loads = ("/loads_node/loads", "/loads_kill/loads", "/loads_bad/loads")
        if not spin_until(lambda: all(subs[t].get_publisher_count() >= 1 for t in nodes_loads),
                          20):
            run.error = "probe did not discover the nodes' publishers"
            return run
        procs["sim"] = Proc("kinematics_sim", sim_argv(), env, base)
        if not spin_until(lambda: all(run.probe[t] for t in nodes_loads)
                          and run.probe["/loads_node/kinematics"], 30):
            run.error = ("no loads reached the probe:\n"
                         + "\n".join(f"--- {p.name}\n{p.log()[-2000:]}" for p in procs.values()))
            return run
        # count-based, not wall-clock: a loaded machine only makes the run longer
        n_loads = lambda: len(run.probe["/loads_node/loads"])
        n0 = n_loads()
        # loads_kill is killed after KILL_AFTER s of its own output: its discovery of the sim
        # may come later than loads_node's on a loaded machine
        spin_until(lambda: len(run.probe["/loads_kill/loads"]) >= RATE * KILL_AFTER
                   and n_loads() - n0 >= RATE * KILL_AFTER, 10 * KILL_AFTER + 30)
        run.kill_last_out_ns = stamp_ns(deserialize_message(
            run.probe["/loads_kill/loads"][-1], WingLoads).header.stamp)
        run.rc["kill"] = procs["kill"].stop(signal.SIGKILL)
        spin_until(lambda: n_loads() - n0 >= RATE * DATA_SECONDS
                   and len(run.probe["/loads_bad/loads"]) >= RATE * DATA_SECONDS,
                   10 * DATA_SECONDS + 30)
        run.sim_alive_at_sigterm = procs["sim"].alive()
        procs["node"].send(signal.SIGTERM)
        procs["bad"].send(signal.SIGTERM)
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline and (procs["node"].alive() or procs["bad"].alive()):
            ex.spin_once(timeout_sec=0.01)
        spin_for(0.3)
        run.rc["node"] = procs["node"].stop()
        run.rc["bad"] = procs["bad"].stop()
        run.rc["sim"] = procs["sim"].stop(signal.SIGINT)
        probe.destroy_node()
        ex.shutdown()
    finally:
        for p in procs.values():
            p.stop(signal.SIGKILL, timeout=5)
            run.logs[p.name] = p.log_path.read_text(errors="replace")
        rclpy.try_shutdown(context=ctx)
    return run


