"""A hostile barrage through the real node over DDS, as the field meets it.

At least 2,000 generated hostile samples (finite extremes, NaN and infinities, stamp jumps
both ways, nanosec >= 1e9, bursts, a second interleaved source (another frame or the same),
wrong JointState lengths and missing joints, raw garbage bytes on both input topics) are
interleaved with a clean stream and sent to ``loads_node``. Then, after a stamp gap longer
than the node's ``max_gap``, a clean stream follows; the same clean stream goes to a fresh
node. Asserted: the node survives, no loads message flagged valid carries a non-finite or
implausible number, and after the barrage its loads equal the fresh node's.
"""
from __future__ import annotations

import math
import os
import time

import numpy as np
import pytest
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState
from ullt_msgs.msg import WingKinematics, WingLoads

from ullt_ros.ros.kinematics_sim import kinematics_msg
from ullt_ros.ros.testing import (ns_to_stamp, probe_node, reliable, stamp_ns,
                                  start_loads_node)

CHORD, K, U, H0 = 0.1, 0.4, 1.0, 0.05          # paper wing, heave h0* = 0.5, U = 1 m/s
OMEGA = 2 * U * K / CHORD
RATE = 200.0
DT = 1.0 / RATE
N_HOSTILE = 2000
RELIABLE = QoSProfile(depth=10000, reliability=ReliabilityPolicy.RELIABLE)
FIELDS = ("lift_coefficient", "moment_coefficient", "thrust_coefficient", "power_coefficient",
          "lift", "pitching_moment", "thrust", "power")


def _kin(stamp: int, t: float, *, heave=None, pitch=0.0, speed=math.nan, rates=None,
         nanosec=None, frame="wing") -> bytes:
    h = H0 * math.cos(OMEGA * t) if heave is None else heave
    accels = None
    if rates is None:
        rates = (-H0 * OMEGA * math.sin(OMEGA * t), 0.0, 0.0)
        accels = (-H0 * OMEGA ** 2 * math.cos(OMEGA * t), 0.0, 0.0)
    m = kinematics_msg(stamp, (h, pitch, 0.0), rates, accels, frame_id=frame, speed=speed)
    if nanosec is not None:
        m.header.stamp.nanosec = nanosec
    return bytes(serialize_message(m))


def _js(stamp: int, names, positions, velocities) -> bytes:
    m = JointState()
    m.header.stamp = ns_to_stamp(stamp)
    m.name, m.position, m.velocity = list(names), list(positions), list(velocities)
    return bytes(serialize_message(m))


def _barrage(rng, t0_ns: int, i0: int):
    """(topic key, bytes) of the clean stream interleaved with N_HOSTILE hostile messages;
    returns them and the next clean sample index."""
    out, i, hostile = [], i0, 0
    big = [1e300, -1e300, 1e30, 1e6, 50.0, -7.0]
    while hostile < N_HOSTILE:
        s = t0_ns + int(round(i * DT * 1e9))
        t = i * DT
        out.append(("kin", _kin(s, t)))
        i += 1
        for _ in range(int(rng.integers(1, 4))):
            kind = int(rng.integers(0, 14))
            j = s + int(rng.integers(1, 4_000_000))         # within the clean sample period
            if kind == 0:
                msg = ("kin", _kin(j, t, heave=float(rng.choice(big))))
            elif kind == 1:
                msg = ("kin", _kin(j, t, rates=(float(rng.choice(big)), 0.0, 0.0)))
            elif kind == 2:
                msg = ("kin", _kin(j, t, heave=float(rng.choice([math.nan, math.inf, -math.inf]))))
            elif kind == 3:
                msg = ("kin", _kin(j, t, speed=float(rng.choice([0.0, -1.0, 1e6, math.inf]))))
            elif kind == 4:
                msg = ("kin", _kin(j, t, pitch=float(rng.choice([100.0, -30.0, 1e10]))))
            elif kind == 5:                                   # a stamp far in the future
                msg = ("kin", _kin(s + int(rng.choice([1e15, 1e12, 5e9])), t))
            elif kind == 6:                                   # a stamp far in the past
                msg = ("kin", _kin(max(s - int(rng.choice([1e15, 1e12, 5e9])), 0), t))
            elif kind == 7:
                msg = ("kin", _kin(s, t, nanosec=1_000_000_000 + int(rng.integers(0, 1e9))))
            elif kind == 8:                                   # a burst: 20 µs apart
                msg = ("kin", _kin(s + 20_000 * int(rng.integers(1, 5)), t + 2e-5))
            elif kind == 9:                   # a second source, offset: another frame or
                frame = "other_wing" if rng.integers(2) else "wing"      # the same one
                msg = ("kin", _kin(j - 300_000_000, t - 0.3, frame=frame))
            elif kind == 10:                                  # garbage bytes (*)
                msg = ("kin", bytes(rng.integers(0, 256, int(rng.integers(1, 200)),
                                                 dtype=np.uint8)))
            elif kind == 11:
                msg = ("js", bytes(rng.integers(0, 256, int(rng.integers(1, 200)),
                                                dtype=np.uint8)))
            elif kind == 12:                                  # wrong lengths
                msg = ("js", _js(j, ["heave", "pitch", "flap"], [0.0, 0.0], [0.0]))
            else:                                             # joints the node does not know
                msg = ("js", _js(j, ["a", "b"], [1.0, 2.0], []))
            out.append(msg)
            hostile += 1
    return out, i


# (*) at least one byte: an EMPTY serialized message on a reliable Fast DDS link stalls that
# writer's stream to the reader for good (seen with the pinned rmw_fastrtps, across processes;
# the node stays alive, the other writers are unaffected). That is the transport's behaviour,
# not the node's, and a hostile publisher only silences itself with it.


def _clean(t0_ns: int, i0: int, n: int):
    return [("kin", _kin(t0_ns + int(round(i * DT * 1e9)), i * DT)) for i in range(i0, i0 + n)]


@pytest.fixture(scope="module")
def ros(tmp_path_factory):
    with probe_node("fuzz_probe") as (node, env):
        yield node, env, tmp_path_factory.mktemp("fuzz_logs")


def _send(node, pubs, msgs, answers, expect_at_least):
    for k, (key, data) in enumerate(msgs):
        pubs[key].publish(data)
        if k % 50 == 0:
            node.until(lambda: False, 0.002)
    node.until(lambda: len(answers) >= expect_at_least, 60)


@pytest.mark.timeout(300)
@pytest.mark.parametrize("mode", ["state_space", "harmonic"])
def test_barrage_survived_nothing_false_and_loads_equal_a_fresh_node(ros, mode):
    node, env, logs = ros
    rng = np.random.default_rng(2026 if mode == "state_space" else 2027)
    names = {"fuzz": f"fz_{mode}", "fresh": f"fr_{mode}"}
    procs, answers, pubs = {}, {n: {} for n in names}, {}
    try:
        for key, name in names.items():
            procs[key] = start_loads_node(
                name, env, logs, "-p", f"default_speed:={U}", "-p", f"estimator_mode:={mode}",
                "-p", f"joint_states_topic:=/{name}_js", "-p", "diagnostics_period:=0.5",
                *(["-p", "record:=true", "-p", f"record_path:={logs}/{name}_bag"]
                  if os.environ.get("FUZZ_RECORD") else []),
                *reliable(f"/{name}_js"),
                # answers come in bursts as the probe sends: a history that holds them all
                *reliable(f"/{name}/loads", "publisher", 10000), depth=10000)
        for key, name in names.items():
            assert procs[key].wait_log("ready:", 60), procs[key].log()[-3000:]
            node.create_subscription(WingLoads, f"/{name}/loads",
                                     lambda m, k=key: answers[k].setdefault(
                                         stamp_ns(m.header.stamp), m), RELIABLE)
            pubs[key] = {"kin": node.create_publisher(WingKinematics, f"/{name}/kinematics",
                                                      RELIABLE),
                         "js": node.create_publisher(JointState, f"/{name}_js", RELIABLE)}
        assert node.until(lambda: all(p["kin"].get_subscription_count() and
                                            p["js"].get_subscription_count()
                                            for p in pubs.values()), 30)
        t0 = time.time_ns()
        barrage, i = _barrage(rng, t0, 0)
        assert sum(1 for _ in barrage) >= N_HOSTILE
        _send(node, pubs["fuzz"], barrage, answers["fuzz"], 1)
        # after the barrage: a stamp gap longer than max_gap, then the same clean stream to both
        gap_i = i + int(5.0 / DT)
        n_clean = int(4 * 2 * math.pi / OMEGA / DT)             # four cycles
        clean = _clean(t0, gap_i, n_clean)
        stamps = [t0 + int(round(k * DT * 1e9)) for k in range(gap_i, gap_i + n_clean)]
        for key in names:
            _send(node, pubs[key], clean, answers[key], 0)
        answered = lambda k: sum(s in answers[k] for s in stamps)
        assert node.until(lambda: all(s in answers[k] for k in names for s in stamps[-5:]),
                          60), (f"the clean stream was not answered: "
                                f"{ {k: answered(k) for k in names} } of {len(stamps)}; "
                                f"{len(answers['fuzz'])} answers, last stamps "
                                f"{sorted((s - t0) * 1e-9 for s in answers['fuzz'])[-3:]}; "
                                f"{procs['fuzz'].log()[-2500:]}")
        assert procs["fuzz"].alive(), procs["fuzz"].log()[-3000:]
        assert "Traceback" not in procs["fuzz"].log()
    finally:
        for p in procs.values():
            p.stop()
    fz, fr = answers["fuzz"], answers["fresh"]
    # no false "valid": every valid answer is finite and plausible
    valid = [m for m in fz.values() if m.valid]
    assert valid, "no valid loads at all"
    clean_peak = max(abs(m.lift_coefficient) for m in fr.values() if m.valid)
    for m in valid:
        vals = [getattr(m, f) for f in FIELDS] + list(m.cl) + list(m.cm) + list(m.lesp)
        assert all(math.isfinite(v) for v in vals), m
        assert abs(m.lift_coefficient) <= 3 * clean_peak, m.lift_coefficient
    # after the barrage and the gap: the loads of a fresh node fed the same clean stream
    both = [s for s in stamps if s in fz and s in fr]
    missing = {k: [round((s - stamps[0]) * 1e-9, 3) for s in stamps if s not in answers[k]]
               for k in names}
    assert len(both) >= 0.99 * len(stamps), (missing, logs)
    n_valid = 0
    for s in both:
        a, b = fz[s], fr[s]
        # the first sample after the gap is held as a stamp jump (RESYNC) where the fresh node
        # is warming up: validity and values must agree, the reason bits may differ
        assert a.valid == b.valid, (s, a.status, b.status)
        if a.valid:
            n_valid += 1
            for f in FIELDS:
                assert getattr(a, f) == pytest.approx(getattr(b, f), rel=1e-9, abs=1e-12), f
    assert n_valid > 0.3 * len(both)
