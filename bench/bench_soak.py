"""Soak benchmark: loads_node with recording + Rerun save at a sustained rate, RSS slopes.

Run: .venv/bin/python bench/bench_soak.py [--minutes 60] [--rate 1000] [--every 0.25]
     [--outputs both|bag|rrd] [--rerun-footer]

kinematics_sim -> loads_node (record:=true, rerun_mode:=save) -> probe (this process), reliable
QoS (depth 1000) on the kinematics and loads links, random ROS_DOMAIN_ID; --stall seconds of
SIGSTOP 10 s into the warm-up fill the node's input history once (the sim's reliable history
arrives at once after it), as in the CI soak. After --warm-up seconds the resident memory of
the node and of its output process is sampled every --every seconds with a random jitter (out
of step with the output process's periodic, bounded swings: the MCAP chunk buffer cut every
second, Rerun's batches every few seconds, so that they are noise and not an aliased slow
wave; over an hour 0.25 s is fine, the CI soak's 150 s take 0.05 s); printed: one line per
minute, the least-squares slope over all samples [MB/min] and the floor's
(``floor_slope_mb_per_min``: the median slope between the smallest samples of every two 10 s
blocks) of each one's RSS
and of its anonymous + shared resident memory (RssAnon + RssShmem: where a leak grows; file-
backed pages of the libraries come and go with the kernel's reclaim), the loads lost at the
probe (gaps in the stamps received), the node's recording_dropped and rerun_dropped_frames, and
whether the bag and the .rrd finalize after SIGTERM (``rerun rrd verify``, its footer checked
only with --rerun-footer, the node's rerun_footer; off by default, as the node's). CI variant:
test/ros/test_soak.py.
"""
from __future__ import annotations

import argparse
import os
import signal
import tempfile
import time
from pathlib import Path

import numpy as np

from ullt_ros.formats.cdr import header_stamp


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--minutes", type=float, default=3.0, help="measured minutes")
    ap.add_argument("--rate", type=float, default=1000.0, help="samples per second")
    ap.add_argument("--warm-up", type=float, default=30.0, help="seconds before sampling")
    ap.add_argument("--every", type=float, default=0.25,
                    help="seconds between RSS samples (+- 40 %% random jitter)")
    ap.add_argument("--keep", action="store_true", help="keep the bag and .rrd")
    ap.add_argument("--outputs", choices=("both", "bag", "rrd"), default="both",
                    help="which outputs the node runs (one alone: where memory grows)")
    ap.add_argument("--rerun-footer", action="store_true",
                    help="rerun_footer:=true (the footer's chunk index grows with the file)")
    ap.add_argument("--stall", type=float, default=2.0,
                    help="seconds the node is stopped (SIGSTOP) 10 s into the warm-up (at most "
                         "half of it): the sim's reliable history then arrives at once and "
                         "fills the node's input history (0: none)")
    ap.add_argument("--mappings", type=int, default=8, metavar="N",
                    help="print the N memory mappings of the node whose resident memory grew "
                         "most over the measured window (0: none)")
    args = ap.parse_args()

    import psutil
    import rclpy
    from rclpy.context import Context
    from rclpy.experimental import EventsExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rclpy.signals import SignalHandlerOptions
    from ullt_msgs.msg import WingLoads
    import ullt_ros.ros.testing as T

    base = Path(tempfile.mkdtemp(prefix="bench_soak_"))
    domain = T.random_domain()
    env = T.ros_env(domain)
    print(f"soak: {args.rate:g} samples/s, record + rerun save, {args.minutes:g} min after "
          f"{args.warm_up:g} s warm-up, RSS every {args.every:g} s, domain {domain}, files in "
          f"{base}; load average {' '.join(f'{x:.2f}' for x in os.getloadavg())} "
          f"({os.cpu_count()} cores)")
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain, signal_handler_options=SignalHandlerOptions.NO)
    probe = rclpy.create_node(f"soak_probe_{os.getpid()}", context=ctx)
    ex = EventsExecutor(context=ctx)
    ex.add_node(probe)
    stamps: list = []
    qos = QoSProfile(depth=T.DEPTH, reliability=ReliabilityPolicy.RELIABLE)
    sub = probe.create_subscription(WingLoads, "/loads_node/loads",
                                    lambda d: stamps.append(header_stamp(d)), qos,
                                    raw=True)
    diag = T.latest_diagnostics(probe, qos=qos)

    def spin_for(seconds):
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            ex.spin_once(timeout_sec=0.05)

    bag, rrd = base / "bag", base / "soak.rrd"
    procs = []
    try:
        outs = []
        if args.outputs in ("both", "bag"):
            outs += ["-p", "record:=true", "-p", f"record_path:={bag}"]
        if args.outputs in ("both", "rrd"):
            outs += ["-p", "rerun_mode:=save", "-p", f"rerun_path:={rrd}",
                     "-p", f"rerun_footer:={str(args.rerun_footer).lower()}"]
        node = T.Proc("loads_node", T.node_argv("loads_node", *outs), env, base)
        procs.append(node)
        if not node.wait_log("ready:", 60):
            raise SystemExit("loads_node did not start:\n" + node.log()[-3000:])
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline and sub.get_publisher_count() < 1:
            ex.spin_once(timeout_sec=0.05)
        sim = T.Proc("kinematics_sim", T.sim_argv(rate=args.rate), env, base)
        procs.append(sim)
        stall_at = min(10.0, args.warm_up / 2)
        if args.stall > 0:                     # as test/ros/test_soak.py
            spin_for(stall_at)
            node.stall(args.stall)
        spin_for(max(0.0, args.warm_up - (stall_at + args.stall if args.stall > 0 else 0.0)))
        node_ps = psutil.Process(node.pid)
        out_ps = next(c for c in node_ps.children()
                      if "ullt_ros.formats.outputs" in " ".join(c.cmdline()))
        t, rss = [], []                          # (node, output) x (RSS, anon + shmem)
        rng = np.random.default_rng()
        stamps.clear()
        skipped0 = int(diag.get("skipped_overload", 0))     # (a total, once non-zero)
        maps0 = mappings_kb(node_ps.pid)
        t0 = time.monotonic()
        print(f"{'t [s]':>7} {'node MB':>8} {'output MB':>10} {'probe rx':>9} "
              f"{'rec dropped':>11} {'rerun dropped':>13} {'skipped':>8}")
        next_print = 0.0
        while time.monotonic() - t0 < args.minutes * 60:
            t.append(time.monotonic() - t0)
            rss.append(T.memory_mb(node_ps.pid) + T.memory_mb(out_ps.pid))
            if t[-1] >= next_print:
                next_print += 60.0
                print(f"{t[-1]:7.0f} {rss[-1][0]:8.2f} {rss[-1][2]:10.2f} {len(stamps):9d} "
                      f"{diag.get('recording_dropped', '?'):>11} "
                      f"{diag.get('rerun_dropped_frames', '?'):>13} "
                      f"{int(diag.get('skipped_overload', 0)) - skipped0:8d}", flush=True)
            spin_for(args.every * rng.uniform(0.6, 1.4))
        maps1 = mappings_kb(node_ps.pid)
        got = np.array([a * 1_000_000_000 + b for a, b in stamps], dtype=np.int64)
        spin_for(1.5)
        d = dict(diag)
        node.send(signal.SIGTERM)
        t_term = time.monotonic()
        rc = node.wait(120)
        close_s = time.monotonic() - t_term
        sim.stop(signal.SIGINT)
        log = node.log()
    finally:
        for p in procs:
            p.stop(signal.SIGKILL, timeout=5)
        ex.shutdown()
        probe.destroy_node()
        rclpy.try_shutdown(context=ctx)
    tm = np.array(t) / 60.0
    r = np.array(rss)
    slopes = [float(np.polyfit(tm, r[:, j], 1)[0]) for j in range(4)]
    floors = [T.floor_slope_mb_per_min(np.array(t), r[:, j]) for j in range(4)]
    span = int(round((got.max() - got.min()) * 1e-9 * args.rate)) + 1 if got.size else 0
    for label, j in (("RSS", 0), ("anon+shmem", 1)):
        print(f"{label} slope: node {slopes[j]:+.3f} MB/min (floor {floors[j]:+.3f}; "
              f"{r[0, j]:.1f} -> {r[-1, j]:.1f} MB), output process {slopes[j + 2]:+.3f} MB/min "
              f"(floor {floors[j + 2]:+.3f}; {r[0, j + 2]:.1f} -> {r[-1, j + 2]:.1f} MB), "
              f"{len(t)} samples over {t[-1] / 60:.1f} min (target < 0.2 MB/min)")
    skipped = int(d.get("skipped_overload", 0)) - skipped0
    print(f"probe: {np.unique(got).size} loads of {span} stamps in the window, lost "
          f"{span - np.unique(got).size}, of which the node skipped about {skipped} over "
          f"capacity (recorded, not answered; its /diagnostics total, read 1.5 s after the "
          f"window) and the link lost the rest; node recording_dropped "
          f"{d.get('recording_dropped')}, rerun_dropped_frames {d.get('rerun_dropped_frames')}, "
          f"latency p50/p99 {d.get('latency_p50_ms')}/{d.get('latency_p99_ms')} ms")
    if args.mappings:
        grew = sorted(((maps1[k] - maps0.get(k, 0), k) for k in maps1), reverse=True)
        print(f"node mappings that grew most (resident kB, first -> last sample; "
              f"{len(maps0)} -> {len(maps1)} mappings):")
        for d_kb, k in grew[:args.mappings]:
            print(f"    {d_kb:+8d} kB  {maps0.get(k, 0):8d} -> {maps1[k]:8d}  {k}")
    files = []
    if args.outputs in ("both", "bag"):
        meta = "written" if (bag / "metadata.yaml").is_file() else "MISSING"
        files.append(f"metadata.yaml {meta}"
                     f"; {[ln for ln in log.splitlines() if 'bag closed' in ln][-1:]}, "
                     f"{sum(f.stat().st_size for f in bag.iterdir()) / 1e6:.0f} MB bag")
    if args.outputs in ("both", "rrd"):
        v = T.rerun_cli("rrd", "verify", "--check-footers", str(args.rerun_footer).lower(),
                        rrd, timeout=600)
        files.append(f"rrd verify {'ok' if v.returncode == 0 else 'FAILED: ' + v.stderr[-300:]}"
                     f" ({rrd.stat().st_size / 1e6:.0f} MB .rrd)")
    print(f"SIGTERM: exit {rc} after {close_s:.1f} s; " + "; ".join(files))
    if not args.keep:
        import shutil
        shutil.rmtree(base, ignore_errors=True)


def mappings_kb(pid: int) -> dict[str, int]:
    """Resident kB per memory mapping of a process (/proc/pid/smaps), keyed by start address
    and name (a heap that grows keeps its start): glibc's thread arenas are the unnamed ones,
    the main heap is [heap]."""
    out: dict[str, int] = {}
    key = ""
    with open(f"/proc/{pid}/smaps") as f:
        for line in f:
            first = line.split(None, 1)[0]
            if "-" in first and not first.endswith(":"):
                parts = line.split()
                key = f"{parts[0].split('-')[0]} {parts[5] if len(parts) > 5 else '[anon]'}"
            elif first == "Rss:":
                out[key] = int(line.split()[1])
    return out


if __name__ == "__main__":
    main()
