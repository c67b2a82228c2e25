"""~/loads and ~/wrench go on the wire only while someone subscribes, over real DDS.

Without a matched subscription the node skips the middleware write (a publish costs it more
than the estimate's serialization) and counts it (``unsent_wrench`` in /diagnostics); the
bytes are recorded all the same. A subscription that appears gets the answers from then on;
one that goes is noticed within ``SUBSCRIBER_CHECK``.
"""
from __future__ import annotations

import signal

import pytest

from ullt_ros.ros.testing import Proc, bag_message_count, collect_diagnostics, node_argv, \
    probe_node, sim_argv

RATE = 200.0


@pytest.mark.timeout(300)
def test_wrench_is_sent_only_while_subscribed_and_always_recorded(tmp_path):
    from geometry_msgs.msg import WrenchStamped
    from ullt_msgs.msg import WingLoads
    bag = tmp_path / "bag"
    with probe_node("unsubscribed_probe") as (probe, env):
        diag = collect_diagnostics(probe)
        loads: list = []
        probe.create_subscription(WingLoads, "/loads_node/loads", loads.append, 100)
        node = Proc("loads_node", node_argv("loads_node", "-p", "record:=true",
                                            "-p", f"record_path:={bag}",
                                            "-p", "diagnostics_period:=0.25"), env, tmp_path)
        sim = None

        def unsent() -> int:
            return int(diag[-1].get("unsent_wrench", 0)) if diag else 0
        try:
            assert node.wait_log("ready:", 60), node.log()[-3000:]
            sim = Proc("kinematics_sim", sim_argv(rate=RATE), env, tmp_path)
            # valid answers flow to the loads subscriber; the wrench nobody reads is not sent
            assert probe.until(lambda: sum(m.valid for m in loads) > 50 and unsent() > 50, 60), \
                (len(loads), diag[-1:], node.log()[-2000:])
            # ... and none is skipped while subscribed. (The answers before the node's graph
            # showed the probe's subscription are skipped, SUBSCRIBER_CHECK or a DDS discovery
            # late after start: 73 of 302 in one CI run; the count is taken once it has moved
            # on, as for the wrench below)
            n0 = len(diag)
            assert probe.until(lambda: len(diag) > n0 + 2, 10)
            held_loads = int(diag[-1].get("unsent_loads", 0))
            n1 = len(diag)
            assert probe.until(lambda: len(diag) > n1 + 4, 10)
            assert int(diag[-1].get("unsent_loads", 0)) == held_loads, \
                ("loads skipped while subscribed", diag[-1])
            # a wrench subscriber gets them from its match on
            wrenches: list = []
            sub = probe.create_subscription(WrenchStamped, "/loads_node/wrench",
                                            wrenches.append, 100)
            assert probe.until(lambda: len(wrenches) > 50, 30), (diag[-1:], node.log()[-2000:])
            n0 = len(diag)
            assert probe.until(lambda: len(diag) > n0 + 2, 10)
            held = unsent()
            n1 = len(diag)
            assert probe.until(lambda: len(diag) > n1 + 4, 10)
            assert unsent() == held, "wrench messages skipped while subscribed"
            # and when it goes, the node stops sending again
            probe.destroy_subscription(sub)
            assert probe.until(lambda: unsent() > held + 20, 30), diag[-1:]
            sim.stop(signal.SIGINT)
            sim = None
            # the node's totals once its last answers are counted: three windows alike
            n_stop = len(diag)

            def settled() -> bool:
                return len(diag) >= n_stop + 3 and \
                    diag[-1]["published"] == diag[-2]["published"] == diag[-3]["published"]
            assert probe.until(settled, 30), diag[-3:]
            last = diag[-1]
            node.send(signal.SIGTERM)
            rc = node.wait(60)
            log = node.log()
        finally:
            if sim is not None:
                sim.stop(signal.SIGKILL)
            node.stop(signal.SIGKILL, timeout=5)
    assert rc == 0 and "bag closed" in log, log[-3000:]
    # every wrench is in the bag, sent or not
    recorded = bag_message_count(bag, "/loads_node/wrench")
    dropped = int(last.get("recording_dropped", 0))
    assert recorded + dropped >= int(last["unsent_wrench"]) + len(wrenches), \
        (recorded, dropped, last["unsent_wrench"], len(wrenches))
    valid = int(last["published"]) - int(last["published_invalid_values"])
    assert valid - dropped <= recorded <= valid, (recorded, valid, dropped)
