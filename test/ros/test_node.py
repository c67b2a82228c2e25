"""ROS 2 integration tests of ``loads_node`` over real DDS, nodes in separate processes.

The probe node runs in this process (rclpy initialised once per module on a random
ROS_DOMAIN_ID, discovery limited to localhost). Node processes are started with the venv's
console scripts and stopped in fixture teardowns. Two groups share node processes:

* ``TestStream``: kinematics_sim -> three loads_node instances (harmonic, state_space and
  JointState input) -> probe; steady-state first harmonics against the ULLT solver, and
  JointState against WingKinematics per stamp.
* ``TestDriven``: one loads_node fed by the probe itself (stamps need not follow the wall
  clock: all node timing comes from stamps), for parameters, malformed input and logging.
"""
from __future__ import annotations

import math
import os
import signal
import time
from types import SimpleNamespace

import numpy as np
import pytest

import rclpy  # noqa: E402
from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from rclpy.parameter import Parameter, parameter_value_to_python  # noqa: E402
from rclpy.parameter_client import AsyncParameterClient  # noqa: E402
from rclpy.qos import (DurabilityPolicy, QoSProfile, ReliabilityPolicy,  # noqa: E402
                       qos_profile_sensor_data)
from rclpy.signals import SignalHandlerOptions  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from ullt_msgs.msg import WingKinematics, WingLoads, WingModel  # noqa: E402

from ullt_ros.ros.kinematics_sim import kinematics_msg  # noqa: E402
from ullt_ros.ros.testing import (diag_values, fit_first_harmonic, ns_to_stamp, phase_deg,  # noqa: E402
                         random_domain, reliable, ros_env, spin_for, spin_future,
                         spin_until, stamp_ns, start_loads_node, start_sim)
from ullt_ros import ULLTSolver, Wing, heave  # noqa: E402
from ullt_ros.estimation.estimator import SPEED_CONFIRM  # noqa: E402

FREQ_OUT_OF_RANGE = WingLoads.STATUS_FREQUENCY_OUT_OF_RANGE
MODEL_REBUILDING = WingLoads.STATUS_MODEL_REBUILDING
MODES = {"harmonic": WingLoads.MODE_HARMONIC, "state_space": WingLoads.MODE_STATE_SPACE}
RELIABLE = QoSProfile(depth=5000, reliability=ReliabilityPolicy.RELIABLE)

# the streamed case: paper wing (rectangular AR 3, chord 0.1 m), heave h0* = 0.5 at k = 0.4.
# U = 1 m/s (not the tunnel's 0.1) so that a cycle lasts 0.785 s: omega = 2 U k / c = 8 rad/s.
CHORD, K, U, H0 = 0.1, 0.4, 1.0, 0.05
OMEGA = 2 * U * K / CHORD
PERIOD = 2 * math.pi / OMEGA


@pytest.fixture(scope="module")
def ros(tmp_path_factory):
    domain = random_domain()
    saved = {k: os.environ.get(k) for k in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE")}
    os.environ["ROS_DOMAIN_ID"] = str(domain)
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    rclpy.init(domain_id=domain, signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node(f"probe_{os.getpid()}")
    try:
        yield SimpleNamespace(domain=domain, env=ros_env(domain), node=node,
                              log_dir=tmp_path_factory.mktemp("ros_logs"))
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def _fail_with_logs(msg, *procs):
    tails = "\n".join(f"--- {p.name} (rc={p.proc.poll()}) ---\n{p.log()[-3000:]}"
                      for p in procs)
    pytest.fail(f"{msg}\n{tails}")


class Diag:
    """Latest /diagnostics values per node name, with the arrival time."""

    def __init__(self, node):
        self.latest: dict[str, tuple[float, dict]] = {}
        self.sub = node.create_subscription(DiagnosticArray, "/diagnostics", self._cb, 50)

    def _cb(self, arr):
        for st in arr.status:
            name = st.name.split(":")[0]
            self.latest[name] = (time.monotonic(), diag_values(arr, name))

    def get(self, name):
        return self.latest.get(name, (None, None))[1]

    def fresh(self, node, name, timeout=3.0, pred=lambda d: True):
        """The first diagnostics of ``name`` arriving after now that satisfy ``pred``."""
        t0 = time.monotonic()
        ok = spin_until(node, lambda: name in self.latest and self.latest[name][0] > t0
                        and pred(self.latest[name][1]), timeout)
        return self.latest[name][1] if ok else None


# ==========================================================================================
# 1-2: simulator -> node -> probe
# ==========================================================================================
@pytest.fixture(scope="class")
def stream(ros):
    node = ros.node
    # (each node's answers in a history deep enough for a probe that lags on a slow VM)
    common = ["-p", f"default_speed:={U}", "-p", "diagnostics_period:=0.25"]
    procs = []
    data = {n: [] for n in ("loads_node", "loads_ss", "loads_js")}
    kin = []
    first, last_valid = {}, {}                   # per node: its first and last valid stamp [s]

    def on_loads(m, n):
        data[n].append(m)
        if m.valid:
            last_valid[n] = stamp_ns(m.header.stamp) * 1e-9
            first.setdefault(n, last_valid[n])
    subs = [node.create_subscription(WingLoads, f"/{n}/loads",
                                     lambda m, n=n: on_loads(m, n), RELIABLE) for n in data]
    subs.append(node.create_subscription(WingKinematics, "/loads_node/kinematics",
                                         kin.append, qos_profile_sensor_data))
    diag = Diag(node)
    try:
        procs.append(start_loads_node("loads_node", ros.env, ros.log_dir, *common,
                                      *reliable("/loads_node/loads", "publisher", 1000)))
        procs.append(start_loads_node(
            "loads_ss", ros.env, ros.log_dir, *common, "-p", "estimator_mode:=state_space",
            "-r", "/loads_ss/kinematics:=/loads_node/kinematics",
            *reliable("/loads_node/kinematics"), *reliable("/loads_ss/loads", "publisher", 1000)))
        procs.append(start_loads_node(
            "loads_js", ros.env, ros.log_dir, *common, "-p", "joint_states_topic:=/js",
            *reliable("/js"), *reliable("/loads_js/loads", "publisher", 1000)))
        if not spin_until(node, lambda: all(diag.get(n) for n in data), 30):
            _fail_with_logs("loads_node instances did not come up", *procs)
        sim = start_sim("sim", ros.env, ros.log_dir,
                        "-p", "rate:=200.0", "-p", "duration:=40.0",
                        "-p", f"reduced_frequency:={K}", "-p", f"chord:={CHORD}",
                        "-p", f"speed:={U}", "-p", f"heave_amplitude:={H0}",
                        "-p", "publish_joint_states:=true", "-r", "joint_states:=/js",
                        *reliable("/js", side="publisher"))
        procs.append(sim)

        def valid_stamps(name):
            return [stamp_ns(m.header.stamp) * 1e-9 for m in data[name] if m.valid]

        def enough():                            # (O(1): called at every spin)
            if len(last_valid) < len(data):
                return False
            last = min(last_valid.values())
            # harmonic: 2 cycles after lock; state space: skip 1.5 cycles of start transient;
            # JointState vs WingKinematics: both valid >= 3 cycles, then 2 cycles compared
            return (last - first["loads_node"] >= 2.2 * PERIOD
                    and last - first["loads_ss"] >= 3.7 * PERIOD
                    and last - max(first["loads_node"], first["loads_js"]) >= 5.2 * PERIOD)

        if not spin_until(node, enough, 40):
            _fail_with_logs(f"not enough valid loads: { {n: len(valid_stamps(n)) for n in data} }"
                            f" of { {n: len(d) for n, d in data.items()} }", *procs)
        sim.stop()
        diags = {n: diag.fresh(node, n) for n in data}
        yield SimpleNamespace(loads=data, kin=kin, diag=diags, procs=procs)
    finally:
        for p in procs:
            p.stop()
        for s in subs + [diag.sub]:
            node.destroy_subscription(s)


@pytest.fixture(scope="module")
def reference():
    return ULLTSolver(Wing.rectangular(3, CHORD)).solve(K, heave(), xm=0.5)


def _window(msgs, t_end, length):
    return [m for m in msgs if t_end - length <= stamp_ns(m.header.stamp) * 1e-9 <= t_end]


@pytest.mark.timeout(90)
class TestStream:
    @pytest.mark.parametrize("name,mode", [("loads_node", "harmonic"),
                                           ("loads_ss", "state_space")])
    def test_steady_state_first_harmonic_matches_ullt(self, stream, reference, name, mode):
        msgs = stream.loads[name]
        valid = [m for m in msgs if m.valid]
        t_end = stamp_ns(valid[-1].header.stamp) * 1e-9
        win = _window(msgs, t_end, 2 * PERIOD)
        assert all(m.valid for m in win), \
            f"invalid loads in steady state: statuses {sorted({m.status for m in win})}"
        assert {m.estimator_mode for m in win} == {MODES[mode]}
        assert len(win) >= 2 * PERIOD * 200 * 0.95, "samples lost in steady state"
        t = np.array([stamp_ns(m.header.stamp) * 1e-9 for m in win])
        kin = _window(stream.kin, t_end, 2 * PERIOD)
        tk = np.array([stamp_ns(m.header.stamp) * 1e-9 for m in kin])
        h = fit_first_harmonic(tk, [m.heave for m in kin], OMEGA, t_end)
        assert abs(abs(h) / CHORD - H0 / CHORD) < 1e-6
        for field, ref in (("lift_coefficient", reference.CL),
                           ("moment_coefficient", reference.CM)):
            a = fit_first_harmonic(t, [getattr(m, field) for m in win], OMEGA, t_end)
            amp_err = abs(a) / (abs(ref) * H0 / CHORD) - 1
            ph_err = (phase_deg(a / h) - phase_deg(ref) + 180) % 360 - 180
            assert abs(amp_err) < 0.01, f"{field} amplitude off by {amp_err:+.3%}"
            assert abs(ph_err) < 1.0, f"{field} phase off by {ph_err:+.3f} deg"
        d = stream.diag[name]
        assert d is not None and d.get("rejected", "0") == "0", d

    def test_joint_state_input_matches_wing_kinematics(self, stream):
        """JointState (no speed: default_speed = the sim's speed) gives the same loads.

        Compared per stamp, relative to the CL amplitude: the two nodes' harmonic fit
        windows differ (each discovered the sim at its own time) and the sim's stamps carry
        +-256 ns of float rounding, so near zero crossings CL itself differs by ~1e-7 of
        the amplitude, i.e. far more than 1e-6 of the local |CL|."""
        k = {stamp_ns(m.header.stamp): m for m in stream.loads["loads_node"] if m.valid}
        j = {stamp_ns(m.header.stamp): m for m in stream.loads["loads_js"] if m.valid}
        t_from = max(min(k), min(j)) + int(3 * PERIOD * 1e9)
        common = sorted(s for s in set(k) & set(j) if s >= t_from)
        assert len(common) >= 2 * PERIOD * 200 * 0.9, len(common)
        a = np.array([k[s].lift_coefficient for s in common])
        b = np.array([j[s].lift_coefficient for s in common])
        rel = np.abs(a - b) / np.abs(a).max()
        assert rel.max() < 1e-6, f"max CL difference {rel.max():.2e} of the amplitude"
        assert all(j[s].freestream_speed == U for s in common)
        assert stream.diag["loads_js"].get("rejected", "0") == "0"


# ==========================================================================================
# 3-5, 7: probe-driven node
# ==========================================================================================
class Driver:
    """Publishes WingKinematics / JointState to the node ``drv`` with stamps of its own."""
    DT = 0.005                                   # 200 samples/s of stamp time

    def __init__(self, ros, proc):
        self.node, self.proc = ros.node, proc
        self.pub = self.node.create_publisher(WingKinematics, "/drv/kinematics", RELIABLE)
        self.js_pub = self.node.create_publisher(JointState, "/drv_js", RELIABLE)
        self.answers: dict[int, list] = {}
        self.sub = self.node.create_subscription(WingLoads, "/drv/loads", self._on_loads,
                                                 RELIABLE)
        self.diag = Diag(self.node)
        self.models: list = []
        self.model_sub = self.node.create_subscription(
            WingModel, "/drv/model", self.models.append,
            QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.TRANSIENT_LOCAL))
        self.params = AsyncParameterClient(self.node, "drv")
        self.t0 = time.time_ns()
        self.i = 0                               # next stamp index (stamp = t0 + i DT)
        self.last_good = None

    def _on_loads(self, m):
        self.answers.setdefault(stamp_ns(m.header.stamp), []).append(m)

    def close(self):
        self.node.destroy_publisher(self.pub)
        self.node.destroy_publisher(self.js_pub)
        self.node.destroy_subscription(self.sub)
        self.node.destroy_subscription(self.diag.sub)
        self.node.destroy_subscription(self.model_sub)

    def model(self):
        """The latest ~/model (spinning briefly for a fresh one)."""
        spin_for(self.node, 0.3)
        assert self.models, "no ~/model received"
        return self.models[-1]

    # -- samples ---------------------------------------------------------------------------
    def next_stamp(self) -> int:
        s = self.t0 + int(round(self.i * self.DT * 1e9))
        self.i += 1
        return s

    def kin(self, stamp, heave_m=None, pitch=0.0, speed=math.nan):
        t = (stamp - self.t0) * 1e-9
        h = H0 * math.cos(OMEGA * t) if heave_m is None else heave_m
        return kinematics_msg(stamp, (h, pitch, 0.0), speed=speed)

    def send(self, msg):
        self.pub.publish(msg)
        rclpy.spin_once(self.node, timeout_sec=0)

    def good(self, n=1):
        stamps = []
        for _ in range(n):
            s = self.next_stamp()
            self.send(self.kin(s))
            stamps.append(s)
            if len(stamps) % 50 == 0:            # keep the reader's queue short
                self.answer(s, 5.0)
        self.last_good = stamps[-1]
        return stamps

    def answer(self, stamp, timeout=5.0):
        if not spin_until(self.node, lambda: stamp in self.answers, timeout):
            _fail_with_logs(f"no WingLoads for stamp {stamp}", self.proc)
        return self.answers[stamp][-1]

    def until_valid(self, max_samples=4000, timeout=15.0, chunk=20):
        """Good samples until one is answered valid; returns the answers seen on the way."""
        seen = []
        deadline = time.monotonic() + timeout
        while len(seen) < max_samples and time.monotonic() < deadline:
            stamps = self.good(chunk)
            self.answer(stamps[-1])
            seen += [self.answers[s][-1] for s in stamps if s in self.answers]
            if seen[-1].valid:
                return seen
            if seen[-1].status & MODEL_REBUILDING:
                spin_for(self.node, 0.05)         # the rebuild runs on the wall clock
        _fail_with_logs(f"no valid loads after {len(seen)} samples; statuses "
                        f"{sorted({m.status for m in seen})}", self.proc)

    # -- parameters ------------------------------------------------------------------------
    def set(self, name, value):
        res = spin_future(self.node, self.params.set_parameters([Parameter(name, value=value)]),
                          5.0)
        return res.results[0]

    def get(self, name):
        res = spin_future(self.node, self.params.get_parameters([name]), 5.0)
        return parameter_value_to_python(res.values[0])


@pytest.fixture(scope="class")
def drv(ros):
    proc = start_loads_node("drv", ros.env, ros.log_dir, "-p", f"default_speed:={U}",
                            "-p", "joint_states_topic:=/drv_js", "-p", "diagnostics_period:=0.2",
                            *reliable("/drv/kinematics", depth=2000),
                            *reliable("/drv_js", depth=200),
                            *reliable("/drv/loads", "publisher", 2000))
    d = None
    try:
        d = Driver(ros, proc)
        ok = spin_until(ros.node, lambda: (d.pub.get_subscription_count() > 0
                                           and d.js_pub.get_subscription_count() > 0
                                           and d.diag.get("drv") is not None
                                           and d.params.services_are_ready()), 30)
        if not ok:
            _fail_with_logs("drv did not come up", proc)

        sent = [0.0]

        def answered():                          # a round trip: the node's reader and its
            now = time.monotonic()               # answers' writer have matched too (a
            if not d.answers and now - sent[0] > 0.1:      # sample every 0.1 s until one
                d.good(1)                                  # is answered)
                sent[0] = now
            return bool(d.answers)
        if not spin_until(ros.node, answered, 30):
            _fail_with_logs("drv did not answer", proc)
        yield d
    finally:
        if d is not None:
            d.close()
        proc.stop()


def _count(d, key):
    return int(d.get(key, "0"))


@pytest.mark.timeout(60)
class TestDriven:
    def test_lesp_critical_change_shows_in_next_loads(self, drv):
        drv.until_valid()
        r = drv.set("lesp_critical", 0.3)
        assert r.successful, r.reason
        m = drv.answer(drv.good(1)[0])
        assert drv.model().lesp_critical == 0.3          # the latched ~/model
        assert m.valid
        assert list(m.lev_flags) == [abs(x) > 0.3 for x in m.lesp]
        assert drv.get("lesp_critical") == 0.3

    def test_default_speed_change_changes_lift(self, drv):
        """Samples carry NaN speed: the node's default_speed is the speed used."""
        m0 = drv.answer(drv.good(1)[0])
        assert m0.freestream_speed == U and m0.valid
        r = drv.set("default_speed", 0.5)
        assert r.successful, r.reason
        try:
            m = drv.answer(drv.good(1)[0])
            assert m.freestream_speed == 0.5
            assert m.valid
            qS = 0.5 * 1000.0 * 0.5 ** 2 * (0.3 * 0.1)
            assert m.lift == pytest.approx(qS * m.lift_coefficient, rel=1e-9)
            assert m.pitching_moment == pytest.approx(qS * 0.1 * m.moment_coefficient, rel=1e-9)
        finally:
            assert drv.set("default_speed", U).successful

    def test_span_change_rebuilds_and_recovers(self, drv):
        before = _count(drv.diag.fresh(drv.node, "drv"), "model_builds")
        r = drv.set("span", 0.45)
        assert r.successful, r.reason
        seen = drv.until_valid()
        statuses = {m.status for m in seen}
        assert statuses <= {0, MODEL_REBUILDING, WingLoads.STATUS_WARMING_UP,
                            WingLoads.STATUS_UNLOCKED}, statuses
        assert any(m.status & MODEL_REBUILDING or m.status & WingLoads.STATUS_WARMING_UP
                   for m in seen), "no sign of the rebuild"
        d = drv.diag.fresh(drv.node, "drv", pred=lambda d: _count(d, "model_builds") > before)
        assert d is not None and _count(d, "model_builds") == before + 1
        # the new geometry is used: first harmonic of CL against AR 4.5
        stamps = drv.good(int(2.2 * PERIOD / drv.DT))
        drv.answer(stamps[-1])
        win = [drv.answers[s][-1] for s in stamps if s in drv.answers]
        assert all(m.valid for m in win) and drv.model().lesp_critical == 0.3
        assert drv.model().span == pytest.approx(0.45)
        t = np.array([(stamp_ns(m.header.stamp) - drv.t0) * 1e-9 for m in win])
        a = fit_first_harmonic(t, [m.lift_coefficient for m in win], OMEGA, 0.0)
        ref = ULLTSolver(Wing.rectangular(4.5, CHORD)).solve(K, heave(), xm=0.5).CL * H0 / CHORD
        assert abs(a / ref - 1) < 0.01

    def test_flow_parameter_set_during_rebuild_is_kept(self, drv):
        """Reproduces a bug: a flow parameter (lesp_critical) set while the model rebuilds
        is lost: the rebuild uses the values at its start and the new estimator's config
        keeps the old value, although get_parameters reports the new one."""
        assert drv.set("span", 0.3).successful
        assert drv.set("lesp_critical", 0.2).successful       # during the rebuild
        seen = drv.until_valid()
        assert drv.get("lesp_critical") == 0.2
        assert seen[-1].valid
        assert drv.model().lesp_critical == 0.2, \
            f"WingModel.lesp_critical {drv.model().lesp_critical} after the rebuild, param 0.2"

    @pytest.mark.parametrize("name,value", [("lesp_critical", -1.0), ("n_stations", 0),
                                            ("planform", "triangle"), ("estimator_mode", "x")])
    def test_out_of_range_parameter_refused(self, drv, name, value):
        before = drv.get(name)
        r = drv.set(name, value)
        assert not r.successful
        assert drv.get(name) == before
        m = drv.answer(drv.good(1)[0])
        assert m.estimator_mode == WingLoads.MODE_HARMONIC
        assert m.status & MODEL_REBUILDING == 0

    def test_list_parameter_set_at_run_time(self, drv):
        """Through the parameter service a double array arrives as array.array (rclpy):
        accepted and applied (before: refused, "must be a list")."""
        before = list(drv.get("wrench_reference"))
        r = drv.set("wrench_reference", [0.01, 0.0, -0.02])
        assert r.successful, r.reason
        assert list(drv.get("wrench_reference")) == pytest.approx([0.01, 0.0, -0.02])
        assert not drv.set("wrench_reference", [0.01, 0.0]).successful     # still checked
        assert drv.set("wrench_reference", before).successful

    def test_rejected_sample_warning_is_throttled(self, drv):
        """50 bad samples in 1 s: far fewer than 50 warning lines (warn_throttle 2 s)."""
        d0 = drv.diag.fresh(drv.node, "drv")
        offset = drv.proc.log_size()
        for _ in range(50):                      # 50 in 1 s
            drv.send(drv.kin(drv.next_stamp(), heave_m=math.nan))
            spin_for(drv.node, 0.02)
        drv.answer(drv.good(1)[0])
        d = drv.diag.fresh(drv.node, "drv", pred=lambda d: _count(d, "rejected_non_finite")
                           >= _count(d0, "rejected_non_finite") + 50)
        assert d is not None, "the node did not count 50 non-finite samples"
        spin_for(drv.node, 0.2)
        lines = [ln for ln in drv.proc.log_since(offset).splitlines()
                 if "rejected sample" in ln]
        assert 1 <= len(lines) <= 3, lines
        assert "non_finite" in lines[0]

    def test_malformed_input_barrage(self, drv):
        drv.until_valid()
        d0 = drv.diag.fresh(drv.node, "drv")
        bad, good = [], []
        good += drv.good(1)

        def bad_kin(**kw):
            s = drv.next_stamp()
            drv.send(drv.kin(s, **kw))
            bad.append(s)
            good.extend(drv.good(1))

        bad_kin(heave_m=math.nan)
        bad_kin(pitch=math.inf)
        bad_kin(speed=0.0)
        bad_kin(speed=-0.1)
        repeated = drv.last_good
        drv.send(drv.kin(repeated))                               # repeated stamp
        good += drv.good(1)
        older = drv.last_good - int(drv.DT * 0.5e9)               # older than the last
        drv.send(drv.kin(older))
        bad.append(older)
        good += drv.good(1)
        js = JointState(name=["heave", "pitch", "flap"], position=[0.01, 0.0])
        js_stamp = drv.next_stamp()
        js.header.stamp = ns_to_stamp(js_stamp)
        drv.js_pub.publish(js)
        bad.append(js_stamp)
        good += drv.good(1)
        drv.answer(good[-1])
        spin_for(drv.node, 0.1)

        expect = {"rejected_non_finite": 2, "rejected_bad_speed": 2,
                  "rejected_repeated_stamp": 1, "rejected_out_of_order": 1,
                  "rejected_bad_lengths": 1, "rejected": 7}
        d = drv.diag.fresh(drv.node, "drv", pred=lambda d: all(
            _count(d, k) - _count(d0, k) >= v for k, v in expect.items()))
        assert d is not None, f"diagnostics: {drv.diag.get('drv')}"
        assert {k: _count(d, k) - _count(d0, k) for k in expect} == expect
        assert not [s for s in bad if any(m.valid for m in drv.answers.get(s, []))]
        assert not [s for s in bad if s in drv.answers], "rejected samples were answered"
        assert len(drv.answers[repeated]) == 1
        assert all(drv.answers[s][-1].valid for s in good), \
            "a rejected sample disturbed the estimator"
        assert drv.proc.alive()

    def test_absurd_frequency_flagged_out_of_range(self, drv):
        """1 kHz heave on a 0.1 m chord at 0.1 m/s (k ~ 3000): FREQUENCY_OUT_OF_RANGE."""
        drv.until_valid()
        absurd = []
        for n in range(600):
            s = drv.t0 + int(round(drv.i * drv.DT * 1e9)) + n * 50_000    # 20 kHz stamps
            drv.send(drv.kin(s, heave_m=H0 * math.cos(2 * math.pi * 1000 * n / 20000),
                             speed=0.1))
            absurd.append(s)
            if n % 50 == 49:
                drv.answer(s)
        drv.i += 1 + int(600 * 50_000 / (drv.DT * 1e9))
        drv.answer(absurd[-1])
        # the burst's speed (0.1 m/s, the node's default U otherwise) is a change: its first
        # SPEED_CONFIRM - 1 samples are refused as speed outliers, then the estimator resyncs
        answered = [s for s in absurd if s in drv.answers]
        assert absurd[SPEED_CONFIRM - 1:] == answered, len(answered)
        st = [drv.answers[s][-1].status for s in answered]
        first = next((i for i, x in enumerate(st) if x & FREQ_OUT_OF_RANGE), None)
        assert first is not None, f"statuses {sorted(set(st))}"
        tail = [drv.answers[s][-1] for s in answered[first:]]
        assert not any(m.valid for m in tail)
        assert all(m.status & FREQ_OUT_OF_RANGE for m in tail[-300:])
        assert first < 100, f"{first} absurd samples answered before the tracker flagged them"
        assert drv.proc.alive()

    def test_recovers_after_absurd_frequency(self, drv):
        """Good samples after the absurd burst are answered and valid again within 10 cycles.

        Fails (estimator bug): the tracker keeps the burst's omega, its 2-cycle window then
        holds a single 200 Hz sample, samples-per-cycle is 0/0 = NaN and
        ``min(4096, nan)`` sets the refit interval to 4096 samples (20 s here): every
        answer stays FREQUENCY_OUT_OF_RANGE until then."""
        assert drv.proc.alive()
        # back at the default speed: SPEED_CONFIRM - 1 speed outliers, then answered
        good = drv.good(SPEED_CONFIRM)
        m = drv.answer(good[-1])                # answered at all
        assert m.freestream_speed == U and not any(s in drv.answers for s in good[:-1])
        drv.until_valid(max_samples=int(10 * PERIOD / drv.DT))
        assert drv.proc.alive()


# ==========================================================================================
# 6: signals
# ==========================================================================================
@pytest.mark.timeout(120)
def test_sigterm_and_sigint_exit_cleanly(ros):
    procs = {sig: start_loads_node(f"sig_{sig.name.lower()}", ros.env, ros.log_dir)
             for sig in (signal.SIGTERM, signal.SIGINT)}
    try:
        for p in procs.values():
            if not p.wait_log("ready:", 60):
                _fail_with_logs("node not ready", p)
        time.sleep(0.5)                          # spinning
        for sig, p in procs.items():
            p.send_signal(sig)
        for sig, p in procs.items():
            rc = p.wait(10.0)
            assert rc == 0, f"{sig.name}: exit code {rc}\n{p.log()[-2000:]}"
            assert "Traceback" not in p.log(), p.log()[-2000:]
    finally:
        for p in procs.values():
            p.stop(signal.SIGKILL, timeout=1)
