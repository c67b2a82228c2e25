"""Soak: loads_node at 1 kHz with both outputs (record + Rerun save) for a few minutes, over
real DDS, reliable QoS on the kinematics and loads links.

The warm-up brings the node to its steady state: the output ring's pages touched, the
allocators settled, and, by a ``STALL``-second stop of the node (SIGSTOP) ``STALL_AT`` seconds
in, its middleware input history filled to its depth once, as a loaded machine's first stall
would: the sim's reliable history (1000 samples) arrives at once after it, with an executor
event each (Fast DDS allocates a history one sample at a time as the reader lags: without the
stall, a VM that stalls during the window grew the node by +0.7 MB/min in steps, then flat). A
stall longer than the sim's history, or a node saturated for ``max_behind`` seconds, could
still step the floor in the window. Then the resident memory of the node and of its output
process is sampled every ``SAMPLE_EVERY`` seconds, with a random jitter, and the slope of its
floor (``floor_slope_mb_per_min``: the median slope between the smallest samples of every two
10 s blocks; memory that is kept raises it, a buffer that comes and goes does not) must stay
under ``SLOPE_LIMIT`` for the node (+0.01 to +0.04 MB/min measured) and for its output
process, bag + .rrd without the footer as here: +0.04 over a 400 s trace sampled every 20 ms,
about its bag part (+0.05, ``bench/bench_soak.py --outputs bag``). Its memory is a 2.4 MB
sawtooth (the MCAP chunk buffer, cut every second) over a floor that wanders by 0.1-0.2 MB:
sampled every 0.25 s over 2 minutes, a least-squares floor slope read +0.09, +0.10 and
+0.20 MB/min in three runs; the median slope of samples every 50 ms over 150 s reads
+0.04 +- 0.04 over that trace's windows. The leaks it guards against grew 4.5 MB/min (the
first release), 1.4-12 MB/min (the events executor's queue of a node behind its input, now
bounded by load shedding) and, in the output process, about +0.11 MB/min: the .rrd footer's
chunk index that Rerun's writer holds until the file closes (``rerun_footer``, false by
default; ``bench/bench_rerun_memory.py``). The slope asserted is that
of the resident anonymous + shared memory (RssAnon + RssShmem: heap, buffers, the ring), where
a leak grows; file-backed resident pages (the shared libraries' code, ~80 MB with Rerun) come
and go as the kernel reclaims and re-reads them and are reported, not asserted. The output
process has periodic, bounded swings (the MCAP chunk buffer, ~2 MB, cut every second; Rerun's
batches every few seconds): sampling out of step with them and taking the floor keeps them out
of the slope. The probe must receive every loads answer in the window (reliable QoS, deep
histories) but those of the samples the node reports it skipped (over capacity, see
``ullt_ros.estimation.shedding``) or rejected: no silent loss. Zero loss at 1 kHz is a speed
figure, measured by ``bench/bench_soak.py`` and ``bench/bench_node.py``, not asserted here. The
outputs may drop frames they cannot keep up with (counted; at most 1 % here), and after SIGTERM
the bag and the .rrd must be finalized (the .rrd a complete stream without the footer).
"""
from __future__ import annotations

import os
import re
import signal
import time

import numpy as np
import pytest

from ullt_ros.formats.cdr import header_stamp
from ullt_ros.ros.testing import DEPTH, Proc, floor_slope_mb_per_min, \
    latest_diagnostics, memory_mb, node_argv, random_domain, reliable, rerun_cli, ros_env, \
    sim_argv, slope_mb_per_min

RATE = 1000.0
WARM_UP = 60.0              # s before the first RSS sample
STALL_AT, STALL = 10.0, 2.0  # s into the warm-up, s stopped (the sim's 1000-deep history
#                              is delivered at once after it)
MEASURE = float(os.environ.get("ULLT_SOAK_SECONDS", "150"))
SAMPLE_EVERY = 0.05         # s between RSS samples (+- 40 % random jitter)
SLOPE_LIMIT = 0.2           # MB/min of the node's floor and of its output process's


@pytest.mark.timeout(int(WARM_UP + MEASURE + 150))
def test_soak_1khz_record_and_rerun(tmp_path):
    import psutil
    import rclpy
    from rclpy.context import Context
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rclpy.signals import SignalHandlerOptions
    from ullt_msgs.msg import WingLoads

    domain = random_domain()
    env = ros_env(domain)
    bag, rrd = tmp_path / "bag", tmp_path / "soak.rrd"
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain, signal_handler_options=SignalHandlerOptions.NO)
    procs = []
    try:
        from rclpy.experimental import EventsExecutor
        probe = rclpy.create_node(f"soak_probe_{os.getpid()}", context=ctx)
        ex = EventsExecutor(context=ctx)
        ex.add_node(probe)
        stamps: list = []
        qos = QoSProfile(depth=DEPTH, reliability=ReliabilityPolicy.RELIABLE)
        sub = probe.create_subscription(WingLoads, "/loads_node/loads",
                                        lambda d: stamps.append(header_stamp(d)), qos,
                                        raw=True)
        diag = latest_diagnostics(probe, qos=qos)

        def spin_for(seconds):
            end = time.monotonic() + seconds
            while time.monotonic() < end:
                ex.spin_once(timeout_sec=0.05)

        node = Proc("loads_node", node_argv(
            "loads_node", "-p", "record:=true", "-p", f"record_path:={bag}",
            "-p", "rerun_mode:=save", "-p", f"rerun_path:={rrd}",
            *reliable("/loads_node/loads", "publisher", 50)), env, tmp_path)
        procs.append(node)
        assert node.wait_log("ready:", 60), node.log()[-3000:]
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline and sub.get_publisher_count() < 1:
            ex.spin_once(timeout_sec=0.05)
        sim = Proc("kinematics_sim", sim_argv(rate=RATE), env, tmp_path)
        procs.append(sim)
        spin_for(STALL_AT)
        # a stall of the node fills its input history and event queue to their depth once,
        # as a loaded machine's first stall would: their memory is then all there
        node.stall(STALL)
        spin_for(WARM_UP - STALL_AT - STALL)
        assert stamps, "no loads reached the probe:\n" + node.log()[-3000:]
        node_ps = psutil.Process(node.pid)
        outs = [c for c in node_ps.children()
                if "ullt_ros.formats.outputs" in " ".join(c.cmdline())]
        assert len(outs) == 1, "no output process"
        t, mem_node, mem_out = [], [], []
        rng = np.random.default_rng()
        stamps.clear()
        t0 = time.monotonic()
        while time.monotonic() - t0 < MEASURE:
            t.append(time.monotonic() - t0)
            mem_node.append(memory_mb(node_ps.pid))
            mem_out.append(memory_mb(outs[0].pid))
            spin_for(SAMPLE_EVERY * rng.uniform(0.6, 1.4))
        got = np.array([a * 1_000_000_000 + b for a, b in stamps], dtype=np.int64)
        spin_for(1.5)                                    # a /diagnostics of the window
        d = dict(diag)
        assert sim.alive(), "the sim stopped early"
        node.send(signal.SIGTERM)
        rc = node.wait(60)
        sim.stop(signal.SIGINT)
        log = node.log()
    finally:
        for p in procs:
            p.stop(signal.SIGKILL, timeout=5)
        rclpy.try_shutdown(context=ctx)

    rows = []
    for name, mem in (("node", np.array(mem_node)), ("output process", np.array(mem_out))):
        rows.append((name, floor_slope_mb_per_min(t, mem[:, 1]), slope_mb_per_min(t, mem[:, 1]),
                     slope_mb_per_min(t, mem[:, 0]), mem[0], mem[-1]))
    report = "; ".join(f"{n}: anon+shmem {a[1]:.1f} -> {b[1]:.1f} MB (floor {sf:+.3f} MB/min, "
                       f"all samples {sa:+.3f}), RSS {a[0]:.1f} -> {b[0]:.1f} MB ({sr:+.3f} "
                       f"MB/min)" for n, sf, sa, sr, a, b in rows) + f" over {t[-1]:.0f} s"
    for name, mem in (("node", np.array(mem_node)), ("output process", np.array(mem_out))):
        idx = np.linspace(0, len(t) - 1, 13).astype(int)      # the trace, for a failure's reader
        report += f"\n{name} anon+shmem [MB] at " + ", ".join(
            f"{t[i]:.0f} s {mem[i, 1]:.1f}" for i in idx)
    print(report)
    assert rows[0][1] < SLOPE_LIMIT and rows[1][1] < SLOPE_LIMIT, report
    # no silent loss: every answer of the window reached the probe (reliable QoS, deep
    # histories) but those of samples the node said it skipped (over capacity, counted in
    # /diagnostics) or rejected; zero loss itself is a speed figure (bench/bench_soak.py)
    span = int(round((got.max() - got.min()) * 1e-9 * RATE)) + 1
    received = np.unique(got).size
    excused = int(d.get("skipped_overload", 0)) + int(d.get("rejected", 0))
    print(f"answers {received} of {span} in the window; skipped or rejected since start "
          f"{excused}: " + ", ".join(f"{k} {v}" for k, v in sorted(d.items())
                                    if k.startswith(("rejected", "skipped")) and v != "0"))
    assert span - received <= excused and received > 0.5 * RATE * MEASURE, \
        (received, span, excused)
    # an output that cannot keep up drops its own frames, counted (few at 1 kHz)
    recorded_n = int(d.get("recorded_messages", 0))
    dropped = int(d.get("recording_dropped", 0)) + int(d.get("rerun_dropped_frames", 0))
    assert recorded_n > 0 and dropped <= 0.01 * recorded_n, d
    # the files are finalized after SIGTERM
    assert rc == 0, log[-3000:]
    assert "bag closed" in log and (bag / "metadata.yaml").is_file()
    from mcap.reader import make_reader
    with open(next(bag.glob("*.mcap")), "rb") as f:
        assert make_reader(f).get_summary() is not None
    assert ".rrd closed: " in log, log[-3000:]
    v = rerun_cli("rrd", "verify", "--check-footers", "false", rrd, timeout=300)
    assert v.returncode == 0, v.stdout + v.stderr
    out = rerun_cli("rrd", "print", rrd, timeout=300).stdout
    rows = sum(int(n) for n in re.findall(
        r"with (\d+) rows .* - /lev/warning - data columns: \[Scalars:scalars\]", out))
    recorded = int(re.search(r"bag closed: (\d+) messages", log).group(1))
    assert rows > RATE * (WARM_UP + MEASURE) * 0.5 and rows < recorded
