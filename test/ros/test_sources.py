"""Two publishers on the kinematics topic, over real DDS: only the first source is used.

Publisher A (frame ``wing``) sends a heave motion, alone for its first 20 samples; publisher
B (frame ``sim_b``, a second simulator) then sends another plausible motion on the same
topic, its stamps 1 ms after A's.
Asserted: the node answers only A's stamps, its loads equal those of a node fed A alone,
B's samples are counted as ``other_source`` and /diagnostics names the two publishers and the
source in use. With ``input_sources:=all`` the same stream is merged (B's stamps answered).
A node stopped (SIGSTOP) for longer than the source lock's release time while both publish
keeps A as its source when it resumes.
"""
from __future__ import annotations

import math
import signal
import time

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message
from ullt_msgs.msg import WingKinematics, WingLoads

from ullt_ros.estimation.source import RELEASE_AFTER
from ullt_ros.ros.kinematics_sim import kinematics_msg
from ullt_ros.ros.testing import diag_values, latest_diagnostics, probe_node, reliable, \
    stamp_ns, start_loads_node

CHORD, K, U, H0 = 0.1, 0.4, 1.0, 0.05
OMEGA = 2 * U * K / CHORD
DT = 1.0 / 200.0
RELIABLE = QoSProfile(depth=10000, reliability=ReliabilityPolicy.RELIABLE)
FIELDS = ("lift_coefficient", "moment_coefficient", "thrust_coefficient", "lift",
          "pitching_moment")


def _kin(stamp: int, t: float, frame: str, h0: float, phase: float) -> bytes:
    th = OMEGA * t + phase
    m = kinematics_msg(stamp, (h0 * math.cos(th), 0.0, 0.0),
                       (-h0 * OMEGA * math.sin(th), 0.0, 0.0),
                       (-h0 * OMEGA ** 2 * math.cos(th), 0.0, 0.0), frame_id=frame)
    return bytes(serialize_message(m))


@pytest.fixture(scope="module")
def ros(tmp_path_factory):
    with probe_node("sources_probe") as (node, env):
        yield node, env, tmp_path_factory.mktemp("sources_logs")


@pytest.mark.timeout(240)
def test_second_publisher_is_not_merged_in(ros):
    node, env, logs = ros
    names = {"two": ("src_two", "first"), "ref": ("src_ref", "first"),
             "all": ("src_all", "all")}
    procs, answers, diag, pubs = {}, {k: {} for k in names}, {k: [] for k in names}, {}
    t0 = time.time_ns()
    n = int(4 * 2 * math.pi / OMEGA / DT)                        # four cycles
    a_stamps = [t0 + int(round(i * DT * 1e9)) for i in range(n)]
    b_stamps = [s + 1_000_000 for s in a_stamps]
    try:
        for key, (name, policy) in names.items():
            procs[key] = start_loads_node(
                name, env, logs, "-p", f"default_speed:={U}", "-p", "diagnostics_period:=0.5",
                "-p", "estimator_mode:=state_space", "-p", f"input_sources:={policy}",
                *reliable(f"/{name}/loads", "publisher", 2000), depth=10000)

        def on_diag(msg):
            for key, (name, _) in names.items():
                d = diag_values(msg, name)
                if d is not None:
                    diag[key].append(d)
        node.create_subscription(DiagnosticArray, "/diagnostics", on_diag, RELIABLE)
        for key, (name, _) in names.items():
            assert procs[key].wait_log("ready:", 60), procs[key].log()[-3000:]
            node.create_subscription(WingLoads, f"/{name}/loads",
                                     lambda m, k=key: answers[k].setdefault(
                                         stamp_ns(m.header.stamp), m), RELIABLE)
            topic = f"/{name}/kinematics"
            pubs[key] = [node.create_publisher(WingKinematics, topic, RELIABLE)]
            if key != "ref":                                     # the second simulator
                pubs[key].append(node.create_publisher(WingKinematics, topic, RELIABLE))
        assert node.until(lambda: all(p.get_subscription_count() for ps in pubs.values()
                                      for p in ps), 30)
        lead = 20                               # A alone first: it is the first source
        start = time.monotonic()
        for i, (sa, sb) in enumerate(zip(a_stamps, b_stamps)):
            t = i * DT
            a = _kin(sa, t, "wing", H0, 0.0)
            b = _kin(sb, t + 1e-3, "sim_b", 2 * H0, 1.0)         # another motion, plausible
            for ps in pubs.values():
                ps[0].publish(a)
                if len(ps) > 1 and i >= lead:
                    ps[1].publish(b)
            if i == lead - 1:                   # ... answered before the second one starts
                assert node.until(lambda: all(any(x in answers[k] for x in a_stamps[:lead])
                                              for k in names), 30), procs["two"].log()[-2000:]
                start = time.monotonic() - (i + 1) * DT         # (no burst to catch up)
            # two 200 Hz simulators: paced in real time, as they would be
            due = start + (i + 1) * DT
            node.until(lambda due=due: time.monotonic() >= due, 1.0)
        assert node.until(lambda: a_stamps[-1] in answers["two"]
                          and a_stamps[-1] in answers["ref"], 60), \
            {k: len(v) for k, v in answers.items()}
        node.until(lambda: b_stamps[-1] in answers["all"], 10)  # merged: may reject some
        # the received counts settled (the diagnostics can lag the last samples)
        node.until(lambda: all(len(d) > 2 and d[-1].get("received") is not None
                               and d[-1].get("received") == d[-2].get("received")
                               for d in diag.values()), 15)
    finally:
        for p in procs.values():
            p.stop()
    two, ref, merged = answers["two"], answers["ref"], answers["all"]
    # only A's samples are answered; B's are rejected as another source's
    assert not any(s in two for s in b_stamps)
    missing = [i for i, s in enumerate(a_stamps) if s not in two]
    assert len(missing) <= 0.05 * n, missing
    msgs = [d["_message"] for d in diag["two"]]
    assert any("other_source" in m and "2 publishers" in m and
               "only the first source's samples are used (frame_id 'wing')" in m
               for m in msgs), msgs
    assert diag["two"][-1]["source_frame_id"] == "wing"
    # ... and the loads are those of a node fed A alone
    n_valid = 0
    for s in a_stamps:
        if s in two and s in ref:
            assert two[s].valid == ref[s].valid
            if two[s].valid:
                n_valid += 1
                for f in FIELDS:
                    assert getattr(two[s], f) == pytest.approx(getattr(ref[s], f), rel=1e-9,
                                                               abs=1e-12), f
    assert n_valid > 0.5 * n
    # input_sources:=all merges them: both publishers' samples are received and none is
    # rejected as another source's, so B's reach the estimator. B's motion does not integrate
    # A's given rates: the estimator may answer them or refuse them as outliers (positions
    # against the given rates), but they are not filtered by source
    last = diag["all"][-1]
    assert int(last.get("rejected_other_source", "0")) == 0, last
    assert int(last["received"]) >= 0.95 * (2 * n - lead), last
    assert sum(s in merged for s in b_stamps) + int(last.get("rejected_outlier", "0")) \
        >= 0.25 * (n - lead), last
    assert diag["all"][-1]["source_frame_id"] == "(all merged)"
    assert any("their samples are merged" in d["_message"] for d in diag["all"])


@pytest.mark.timeout(120)
def test_a_stalled_node_keeps_its_source(ros):
    """Both simulators publish while the node is stopped for RELEASE_AFTER + 1 s: on resume
    the two backlogs arrive in any order, and the node stays on A (the lock passes only to a
    frame rejected for the release time with no sample of A in between)."""
    node, env, logs = ros
    name = "src_stall"
    proc = start_loads_node(name, env, logs, "-p", f"default_speed:={U}",
                            "-p", "diagnostics_period:=0.5", "-p", "estimator_mode:=state_space",
                            *reliable(f"/{name}/loads", "publisher", 2000), depth=10000)
    answers: dict = {}
    try:
        last = latest_diagnostics(node, name, RELIABLE)
        assert proc.wait_log("ready:", 60), proc.log()[-3000:]
        node.create_subscription(WingLoads, f"/{name}/loads", lambda m: answers.setdefault(
            stamp_ns(m.header.stamp), m), RELIABLE)
        topic = f"/{name}/kinematics"
        pa = node.create_publisher(WingKinematics, topic, RELIABLE)
        pb = node.create_publisher(WingKinematics, topic, RELIABLE)
        assert node.until(lambda: pa.get_subscription_count() and pb.get_subscription_count(),
                          30)
        t0 = time.time_ns()
        lead, both, stall = 20, round(1.0 / DT), round((RELEASE_AFTER + 1.0) / DT)
        n = lead + 2 * both + stall
        a_stamps = [t0 + round(i * DT * 1e9) for i in range(n)]
        b_stamps = [s + 1_000_000 for s in a_stamps]
        start = time.monotonic()
        for i in range(n):
            t = i * DT
            pa.publish(_kin(a_stamps[i], t, "wing", H0, 0.0))
            if i >= lead:
                pb.publish(_kin(b_stamps[i], t + 1e-3, "sim_b", 2 * H0, 1.0))
            if i == lead - 1:
                assert node.until(lambda: a_stamps[0] in answers, 30), proc.log()[-2000:]
                start = time.monotonic() - (i + 1) * DT
            if i == lead + both:
                proc.send_signal(signal.SIGSTOP)
            if i == lead + both + stall:
                proc.send_signal(signal.SIGCONT)
            due = start + (i + 1) * DT
            node.until(lambda due=due: time.monotonic() >= due, 1.0)
        # (the node sheds load while it works off the stall's backlog: the very last sample
        # may be one it skips, recorded and not answered; the last of its tail is not)
        assert node.until(lambda: any(s in answers for s in a_stamps[-20:]), 60), \
            proc.log()[-3000:]
        # the received count settled (the diagnostics lag the stall's backlog)
        seen = {"received": None, "since": time.monotonic()}

        def settled():
            r, now = last.get("received"), time.monotonic()
            if r != seen["received"]:
                seen.update(received=r, since=now)
            return r is not None and now - seen["since"] > 1.5     # (3 diagnostics periods)
        node.until(settled, 30)
    finally:
        proc.send_signal(signal.SIGCONT)
        proc.stop()
    assert not any(s in answers for s in b_stamps), "the other source's samples were used"
    assert last["source_frame_id"] == "wing", last
    # B was there: its samples before the stall were refused as it came; of the stall's
    # backlog, those the node skipped to catch up (load shedding, before any check: A's and
    # B's alike) are not refused but counted as skipped
    other, skipped = int(last["rejected_other_source"]), int(last.get("skipped_overload", 0))
    numbers = dict(other=other, skipped=skipped, received=last.get("received"), n=n, lead=lead)
    assert other >= 0.5 * both, numbers
    assert other + skipped >= 0.5 * (n - lead), numbers
    # A's samples are answered but those the node skipped to catch up after the stall
    # (recorded and counted, not answered: the load shedding's design)
    missing = [i for i, s in enumerate(a_stamps) if s not in answers]
    assert len(missing) <= int(last.get("skipped_overload", 0)) + 0.02 * n, (missing, last)
