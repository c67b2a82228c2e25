"""Ctrl-C while a callback runs: the node stops between callbacks, counts no rejection.

rclpy's deserializer builds the Python message in C++; a KeyboardInterrupt raised in the
middle of that comes out as a TypeError ("Unable to convert function return value") whose
cause is the KeyboardInterrupt. The node used to count such a sample as undecodable and warn
about it on the way down (a CI run of test_examples met it). The first test shows the shape
with real rclpy and a real SIGINT, the second what the node does with it should one arrive
(a node embedded in a program that raises on Ctrl-C). The last one: the nodes' own main()
(``spin.spin_node``) raises no KeyboardInterrupt on the first Ctrl-C at all, so a callback
is never cut in half nor logged as a FATAL exception.
"""
from __future__ import annotations

import json
import signal
import subprocess
import textwrap
import time

import pytest

from ullt_ros.ros.testing import BIN, node_in_this_process, random_domain, ros_env

PROBE = textwrap.dedent("""
    import json, os, signal, threading, time
    import rclpy
    from rclpy.serialization import deserialize_message, serialize_message
    from sensor_msgs.msg import JointState
    from ullt_ros.ros.loads_node import _interrupted

    # Ctrl-C raises KeyboardInterrupt here whatever this process inherited: started from a
    # background job of a shell without job control, SIGINT comes ignored and Python then
    # installs no handler (a CI run met it: the signal never arrived)
    signal.signal(signal.SIGINT, signal.default_int_handler)
    rclpy.init()                    # rclpy's signal handlers, as the node's main() installs
    data = serialize_message(JointState(name=["flap", "pitch"], position=[0.1, 0.2]))
    out = {"wrapped": [], "bare": 0}
    for attempt in range(30):       # until a SIGINT lands inside the deserializer
        deadline = time.monotonic() + 5.0
        try:
            threading.Timer(0.02, os.kill, (os.getpid(), signal.SIGINT)).start()
            while time.monotonic() < deadline:
                try:
                    deserialize_message(data, JointState)
                except Exception as exc:
                    out["wrapped"].append([type(exc).__name__, _interrupted(exc)])
                    break
            else:
                out["no_signal"] = True
        except KeyboardInterrupt:   # landed in Python code (this loop's, rclpy's) instead
            out["bare"] += 1
        if out["wrapped"] or out.get("no_signal"):
            break
    try:
        deserialize_message(b"\\x00\\x01\\x00\\x00garbage", JointState)
    except Exception as exc:
        out["garbage"] = [type(exc).__name__, _interrupted(exc)]
    print(json.dumps(out))
""")


@pytest.mark.timeout(120)
def test_rclpy_deserializer_wraps_a_ctrl_c():
    """Real rclpy, real SIGINT: the interrupted decode raises an Exception (not the
    KeyboardInterrupt itself) and ``_interrupted`` tells it from garbage bytes."""
    r = subprocess.run([str(BIN / "python"), "-c", PROBE], capture_output=True, text=True,
                       timeout=100)
    assert r.returncode == 0, r.stderr[-3000:]
    out = json.loads(r.stdout.strip().splitlines()[-1])
    assert "no_signal" not in out, out
    assert out["wrapped"], out                   # a SIGINT met the deserializer
    name, interrupted = out["wrapped"][0]
    assert name == "TypeError" and interrupted is True, out
    assert "garbage" in out, out                 # the garbage bytes did not decode
    assert out["garbage"][1] is False, out       # and their error is not an interrupt


@pytest.mark.timeout(120)
def test_interrupted_decode_stops_the_node_and_rejects_nothing(tmp_path):
    """A decode that fails because of Ctrl-C, wrapped (rclpy's deserializer) or not:
    KeyboardInterrupt out of the callback (the spin loop's clean shutdown), the sample
    recorded, not rejected and not warned about. Garbage bytes beside it are still rejected
    as undecodable and recorded too."""
    from rclpy.serialization import serialize_message

    from ullt_ros.formats.bag_reader import read_bag
    from ullt_ros.ros.kinematics_sim import kinematics_msg

    def interrupted(_data: bytes):
        try:
            raise KeyboardInterrupt
        except KeyboardInterrupt as ki:
            raise TypeError("Unable to convert function return value to a Python type!") \
                from ki

    def plain(_data: bytes):
        raise KeyboardInterrupt

    def garbage(_data: bytes):
        raise RuntimeError("Failed to deserialize ROS message")

    bag = tmp_path / "b"
    good = serialize_message(kinematics_msg(1_000_000_000, (0.005, 0.0, 0.0), speed=0.1))
    with node_in_this_process("-p", "record:=true", "-p", f"record_path:={bag}",
                              "-r", "__ns:=/interrupt") as node:
        t_before = time.time_ns()
        with pytest.raises(KeyboardInterrupt):
            node._on_bytes(good, "kinematics", interrupted, time.perf_counter())
        assert node.counts["rejected"] == 0
        assert node.counts["unanswered_shutdown"] == 1
        with pytest.raises(KeyboardInterrupt):   # Ctrl-C in the decode's Python code itself
            node._on_bytes(good, "kinematics", plain, time.perf_counter())
        assert node.counts["rejected"] == 0
        assert node.counts["unanswered_shutdown"] == 2
        node._on_bytes(b"\x00\x01\x00\x00garbage", "kinematics", garbage, time.perf_counter())
        assert node.counts["rejected"] == node.counts["rejected_undecodable"] == 1
        assert node.counts["received"] == 3 and node.counts["published"] == 0
        t_after = time.time_ns()
    topic = "/interrupt/loads_node/kinematics"
    recs = [r for r in read_bag(bag).records if r.topic == topic]
    assert [bytes(r.data) for r in recs] == [good, good, b"\x00\x01\x00\x00garbage"]
    assert all(t_before <= r.log_time_ns <= t_after for r in recs)   # logged on receipt


BUSY = textwrap.dedent("""
    import time
    from rclpy.node import Node
    from ullt_ros.ros.spin import spin_node

    class Busy(Node):
        def __init__(self):
            super().__init__("busy_node")
            self.ticks = 0
            self.create_timer(0.01, self._tick)

        def _tick(self):
            self.ticks += 1
            print("tick start", self.ticks, flush=True)
            end = time.perf_counter() + 0.3
            while time.perf_counter() < end:   # Python bytecode all along: where a raised
                pass                           # KeyboardInterrupt lands
            print("tick done", self.ticks, flush=True)

        def destroy_node(self):
            print("destroyed after", self.ticks, "ticks", flush=True)
            super().destroy_node()

    spin_node(Busy)
    print("exited", flush=True)
""")


@pytest.mark.timeout(60)
def test_ctrl_c_stops_spin_node_between_callbacks():
    """A node whose timer callback is busy in Python for 300 ms at a time, run by the nodes'
    main() (``spin_node``): SIGINT while its second tick runs. It exits 0 after that tick has
    finished, with no traceback and no FATAL log line (Python's own handler would raise
    inside it)."""
    p = subprocess.Popen([str(BIN / "python"), "-c", BUSY], env=ros_env(random_domain()),
                         stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    seen = []
    try:
        for line in p.stdout:                    # (the test's timeout bounds this wait)
            seen.append(line)
            if line.startswith("tick start 2"):  # one tick over, the next one busy
                break
        p.send_signal(signal.SIGINT)             # lands inside tick 2 (300 ms long)
        rest = p.stdout.read()
        p.wait(timeout=20)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait(timeout=5)
    text = "".join(seen) + rest
    lines = text.splitlines()
    assert p.returncode == 0, text
    assert "Traceback" not in text and "FATAL" not in text, text
    done = [int(line.split()[-1]) for line in lines if line.startswith("tick done")]
    destroyed = [line for line in lines if line.startswith("destroyed after")]
    assert len(destroyed) == 1 and "exited" in lines, text
    ticks = int(destroyed[0].split()[2])
    assert ticks >= 2 and done and done[-1] == ticks, text     # no tick cut in half


@pytest.mark.timeout(60)
def test_quiet_at_shutdown_keeps_the_signature_and_raises_while_the_context_is_ok():
    """The wrapper rclpy is handed: the signature it reads is the callback's (a timer callback
    without parameters gets no TimerInfo); a failure is raised while the context is ok and
    ends the callback quietly once it was shut down under it."""
    import inspect

    import rclpy

    from ullt_ros.ros.spin import quiet_at_shutdown

    class Holder:
        def __init__(self, ctx):
            self.context = ctx
            self.calls = 0

        def tick(self):
            self.calls += 1
            raise RuntimeError("Failed to publish: publisher's context is invalid")

    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    h = Holder(ctx)
    cb = quiet_at_shutdown(h, h.tick)
    assert len(inspect.signature(cb).parameters) == 0
    with pytest.raises(RuntimeError):
        cb()
    rclpy.shutdown(context=ctx)
    assert cb() is None and h.calls == 2


@pytest.mark.timeout(120)
def test_context_shut_down_under_the_callbacks_ends_them_quietly(tmp_path):
    """SIGINT/SIGTERM shut the context down from rclpy's signal thread while a callback may
    run (bench_ctrl_c met it in 2 stops of 20: a FATAL "publisher's context is invalid").
    A real node in this process, its context shut down, then its timer and input callbacks
    as rclpy holds them: no exception, and what they publish is still recorded."""
    from rclpy.serialization import serialize_message

    from ullt_ros.formats.bag_reader import read_bag
    from ullt_ros.ros.kinematics_sim import kinematics_msg

    bag = tmp_path / "b"
    with node_in_this_process("-p", "record:=true", "-p", f"record_path:={bag}",
                              "-r", "__ns:=/cut") as node:
        node.context.shutdown()
        assert not node.context.ok()
        assert node._diag_timer.callback() is None          # publishes /diagnostics
        data = serialize_message(kinematics_msg(1_000_000_000, (0.005, 0.0, 0.0), speed=0.1))
        assert node.kin_sub.callback(data) is None
        assert node.counts["unsent_diagnostics"] == 1
        assert node.counts["unsent_loads"] == 1                # the answer to the sample
    topics = [r.topic for r in read_bag(bag).records]
    assert topics.count("/diagnostics") == 1, topics
    assert topics.count("/cut/loads_node/kinematics") == 1, topics
    assert topics.count("/cut/loads_node/loads") == 1, topics


@pytest.mark.timeout(120)
def test_stopped_while_building_the_started_outputs_are_finalized(tmp_path, monkeypatch):
    """SIGTERM shuts the context down while the node may still be building (spin_node then
    exits quietly without a node to destroy): the output process it had started must still
    finalize its bag and .rrd. A real node in this process whose context is shut down while it
    routes its topics to the outputs (what a SIGTERM from rclpy's signal thread does)."""
    from ullt_ros.formats.bag_reader import read_bag
    from ullt_ros.ros import loads_node as LN
    from ullt_ros.ros.testing import rerun_cli

    route = LN.LoadsNode._route
    seen, contexts = [], []

    def route_then_stop(self, *args):
        seen.append(args[0])
        contexts.append(self.context)
        if len(seen) == 2:                       # the outputs are open, the build goes on
            self.context.shutdown()
        return route(self, *args)

    monkeypatch.setattr(LN.LoadsNode, "_route", route_then_stop)
    bag, rrd = tmp_path / "b", tmp_path / "r.rrd"
    with pytest.raises(Exception) as failed:
        with node_in_this_process("-p", "record:=true", "-p", f"record_path:={bag}",
                                  "-p", "rerun_mode:=save", "-p", f"rerun_path:={rrd}"):
            pass
    # (one of the kinds spin_node takes for a stop while building: no traceback then)
    assert isinstance(failed.value, RuntimeError), repr(failed.value)
    ctx = contexts[0]
    assert len(seen) >= 2 and not ctx.ok()
    assert (bag / "metadata.yaml").is_file(), "the bag was not finalized"
    contents = read_bag(bag)
    assert not contents.problems, contents.problems
    assert rerun_cli("rrd", "verify", "--check-footers", "false", rrd).returncode == 0
