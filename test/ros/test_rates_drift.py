"""Given rates that the positions do not integrate to, over real DDS: named, not valid.

A state-space node is sent a heave motion whose heave rates are 1.5x the true ones (a wrong
scale, as from a mistaken gear ratio or unit), then the same motion with the right rates.
Asserted: while the rates are wrong, no answer after the first cycle is valid, /diagnostics
names the heave rate (``rates_drifting``) in its message and the node logs it; once they are
right again, the answers are valid and ``rates_drifting`` is ``none``; with
``use_input_rates`` set false at run time, the wrong rates again give valid answers
(estimated from the positions).
"""
from __future__ import annotations

import math

import pytest
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message
from ullt_msgs.msg import WingKinematics, WingLoads

from ullt_ros.ros.kinematics_sim import kinematics_msg
from ullt_ros.ros.testing import latest_diagnostics, probe_node, reliable, stamp_ns, \
    start_loads_node

CHORD, K, U, H0 = 0.1, 0.4, 1.0, 0.05
OMEGA = 2 * U * K / CHORD
DT = 1.0 / 200.0
CYCLE = round(2 * math.pi / OMEGA / DT)        # samples a cycle
RELIABLE = QoSProfile(depth=10000, reliability=ReliabilityPolicy.RELIABLE)


def _kin(i: int, t0: int, rate_scale: float) -> bytes:
    t = i * DT
    h, hd = H0 * math.cos(OMEGA * t), -H0 * OMEGA * math.sin(OMEGA * t)
    m = kinematics_msg(t0 + round(t * 1e9), (h, 0.0, 0.0), (rate_scale * hd, 0.0, 0.0))
    return bytes(serialize_message(m))


@pytest.mark.timeout(180)
def test_given_rates_that_do_not_integrate_to_the_positions_are_named(tmp_path):
    with probe_node("drift_probe") as (node, env):
        proc = start_loads_node("drift", env, tmp_path, "-p", f"default_speed:={U}",
                                "-p", "diagnostics_period:=0.25",
                                "-p", "estimator_mode:=state_space",
                                # (answers go out in bursts: a history that holds them)
                                *reliable("/drift/loads", "publisher", 2000), depth=10000)
        answers: dict[int, WingLoads] = {}
        try:
            diag = latest_diagnostics(node, "drift")
            node.create_subscription(WingLoads, "/drift/loads",
                                     lambda m: answers.setdefault(stamp_ns(m.header.stamp), m),
                                     RELIABLE)
            pub = node.create_publisher(WingKinematics, "/drift/kinematics", RELIABLE)
            assert proc.wait_log("ready:", 60), proc.log()[-3000:]
            assert node.until(lambda: pub.get_subscription_count() > 0 and diag, 30)
            t0 = 1_000_000_000_000

            def send(first: int, n: int, scale: float) -> list[int]:
                stamps = []
                for i in range(first, first + n):
                    pub.publish(_kin(i, t0, scale))
                    stamps.append(t0 + round(i * DT * 1e9))
                    if i % 25 == 24:                    # ~1000 samples/s: no overload
                        node.until(lambda: False, 0.02)
                assert node.until(lambda: stamps[-1] in answers, 30), \
                    (len(answers), proc.log()[-2000:])
                return stamps

            wrong = send(0, 5 * CYCLE, 1.5)
            assert node.until(lambda: diag.get("rates_drifting") == "heave", 10), diag
            assert "integral of the given heave rate" in diag["_message"], diag
            late = [answers[s] for s in wrong[CYCLE:] if s in answers]
            assert len(late) >= 0.95 * 4 * CYCLE and not any(m.valid for m in late)
            right = send(5 * CYCLE, 5 * CYCLE, 1.0)
            assert node.until(lambda: diag.get("rates_drifting") == "none", 10), diag
            tail = [answers[s] for s in right[-CYCLE:] if s in answers]
            assert len(tail) >= 0.95 * CYCLE and all(m.valid for m in tail)
            assert proc.wait_log("integral of the given heave rate", 5), proc.log()[-2000:]
            # the remedy it names: use_input_rates false, set at run time (a flow setting),
            # and the same wrong rates give valid answers, estimated from the positions
            params = AsyncParameterClient(node, "drift")
            assert params.wait_for_services(10)
            done = params.set_parameters([Parameter("use_input_rates", value=False)])
            assert node.until(done.done, 10) and done.result().results[0].successful
            again = send(10 * CYCLE, 3 * CYCLE, 1.5)
            tail = [answers[s] for s in again[-CYCLE:] if s in answers]
            assert len(tail) >= 0.95 * CYCLE and all(m.valid for m in tail)
            assert node.until(lambda: diag.get("rates_drifting") == "none", 10), diag
        finally:
            proc.stop()
