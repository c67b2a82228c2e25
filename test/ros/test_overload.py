"""Overload: loads_node fed faster than it can answer, over real DDS, recording on.

Before load shedding, a node slower than its input queued one executor event per message
without bound: its memory grew ~12 MB/min at 3 kHz and /diagnostics stopped (the timer's
event waited behind the queue). Now, fed at 4 kHz (reliable kinematics, depth 1000):

* /diagnostics keeps arriving through the overload (about once a second on an idle machine);
* the node's heap (RssAnon) stays flat (bounded growth, not a queue);
* if it skipped samples, it said so: ``skipped_overload`` counted and the WARN "over
  capacity" in /diagnostics (on a machine fast enough to keep up, nothing is skipped);
* every kinematics sample received, skipped or not, is in the bag but those the recorder
  itself said it dropped (``recording_dropped``: it cannot keep up either);
* after SIGTERM the bag is finalized.
"""
from __future__ import annotations

import signal
import time

import pytest

from ullt_ros.ros.testing import Proc, bag_message_count, collect_diagnostics, memory_mb, \
    node_argv, probe_node, sim_argv

RATE = 4000.0
WARM_UP, MEASURE = 6.0, 20.0


@pytest.mark.timeout(180)
def test_overload_is_shed_and_said(tmp_path):
    bag = tmp_path / "bag"
    with probe_node("overload_probe") as (probe, env):
        diag = collect_diagnostics(probe, timed=True)
        node = Proc("loads_node", node_argv("loads_node", "-p", "record:=true",
                                            "-p", f"record_path:={bag}",
                                            "-p", "max_behind:=0.5"), env, tmp_path)
        sim = None
        try:
            assert node.wait_log("ready:", 60), node.log()[-3000:]
            sim = Proc("kinematics_sim", sim_argv(rate=RATE), env, tmp_path)
            assert probe.until(lambda: any(int(d.get("received", 0)) > 0 for _, d in diag),
                               30), node.log()[-3000:]
            probe.until(lambda: False, WARM_UP)
            mem0 = memory_mb(node.pid, anon_only=True)[1]
            t0 = time.monotonic()
            probe.until(lambda: False, MEASURE)
            mem1 = memory_mb(node.pid, anon_only=True)[1]
            probe.until(lambda: False, 1.5)
            assert sim.alive(), sim.log()[-2000:]
            sim.stop(signal.SIGINT)
            sim = None
            t_stop = time.monotonic()                # the last samples reach the node: its

            def settled():                           # count stops in two diagnostics after
                ds = [d for t, d in diag if t > t_stop]                 # the sim's stop
                return len(ds) >= 2 and ds[-1]["received"] == ds[-2]["received"]
            assert probe.until(settled, 30), diag[-2:]
            last = diag[-1][1]
            node.send(signal.SIGTERM)
            rc = node.wait(60)
            log = node.log()
        finally:
            if sim is not None:
                sim.stop(signal.SIGKILL)
            node.stop(signal.SIGKILL, timeout=5)
    during = [d for t, d in diag if t0 <= t <= t0 + MEASURE]
    # /diagnostics kept coming (the unbounded queue held the timer back: none at all in 60 s);
    # one in 10 s at least, as a stalling VM delays them (2 and 3 in 20 s seen, 16 when idle)
    assert len(during) >= 0.1 * MEASURE, (len(during), log[-2000:])
    # bounded memory (the unbounded queue grew ~4 MB in this span at 3 kHz)
    keys = ("received", "input_busy", "input_kept", "skipped_overload", "_message")
    assert mem1 - mem0 < 1.5, (mem0, mem1, [{k: d.get(k) for k in keys} for d in during[::4]])
    skipped = int(last.get("skipped_overload", 0))
    if skipped:
        assert any("over capacity" in d["_message"] for d in during), during[-3:]
        assert "cannot keep up with its input" in log
    print(f"received {last['received']}, skipped {skipped}, memory {mem0:.1f} -> "
          f"{mem1:.1f} MB, {len(during)} diagnostics in {MEASURE:g} s")
    # everything received is in the bag, skipped samples included
    assert rc == 0 and "bag closed" in log, log[-3000:]
    recorded = bag_message_count(bag, "/loads_node/kinematics")
    dropped = int(last.get("recording_dropped", 0))    # the recorder's own, counted
    assert int(last["received"]) - dropped <= recorded <= int(last["received"]), \
        (recorded, last["received"], dropped)
