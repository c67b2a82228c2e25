"""Benchmark of the replay loop and of the cost of recording + Rerun in loads_node
(prints figures, asserts nothing).

Run: .venv/bin/python bench/bench_replay.py [--samples 60000] [--seconds 5] [--node]

(a) replay: a synthetic bag (BagWriter) of --samples WingKinematics at 1 kHz, heave
    h0* = 0.5 at k = 0.4 on the paper wing (rectangular AR 3, chord 0.1 m, U = 0.1 m/s),
    each sample rclpy-serialized once at build time (not timed). Timed: ``read_bag`` (raw
    read + decode, the same-run baseline) and ``replay.replay`` throughput, of the loop
    (res['loop_seconds'], model build excluded) and with the outputs finalized
    (+ res['outputs_seconds']), per mode with outputs off / loads bag / loads bag + .rrd.
    The outputs are written by the output process (``formats.outputs``, lossless: the loop
    waits when it is ahead).
(a') the outputs alone: the same kind of WingLoads bytes, precomputed, through the output
    process (loads bag, loads bag + .rrd), end to end including finalize, i.e. what the
    outputs cost a replay whatever the estimator. Target: >= 50,000 samples/s.
(b) (--node) node: kinematics_sim -> loads_node -> probe (this process) at 1000 and 2000 samples/s,
    reliable QoS (depth 1000) on both sides of the kinematics link, with record + Rerun save
    off vs on, --seconds each after a lead-in while DDS matches. "sent" is the stamp window
    the probe saw ((last - first) x rate + 1), "rx" the WingLoads that reached the probe;
    latency p50 / p99 are the node's own /diagnostics figures (callback entry -> publish).
    Also at 1000/s: the bag alone and Rerun alone. Target: recording + Rerun <= 10 % slower.
"""
from __future__ import annotations

import argparse
import os
import random
import signal
import tempfile
import time
from pathlib import Path

import numpy as np


import ullt_ros.ros.testing as T  # noqa: E402  (the streamed case and process helpers)
from ullt_ros.formats.cdr import header_stamp, restamped  # noqa: E402

K, H0_STAR, SPEED, CHORD = 0.4, 0.5, 0.1, 0.1
TARGET_REPLAY = 50_000.0
LEAD_IN = 3.0
RUNS = [(1000.0, "off"), (1000.0, "bag+rrd"), (1000.0, "bag"), (1000.0, "rrd"),
        (2000.0, "off"), (2000.0, "bag+rrd")]


# ------------------------------------------------------------------------------------------
# (a) replay
# ------------------------------------------------------------------------------------------
def build_bag(path: Path, n: int, rate: float = 1000.0) -> float:
    from rclpy.serialization import serialize_message
    from ullt_ros.core.kinematics import Kinematics, reduced_to_hz
    from ullt_ros.formats.recording import BagWriter
    from ullt_ros.ros.kinematics_sim import kinematics_msg

    t_start = time.perf_counter()
    kin = Kinematics.sinusoid(reduced_to_hz(K, SPEED, CHORD), heave=H0_STAR * CHORD)
    w = BagWriter(str(path))
    w.add_topic("/loads_node/kinematics", "ullt_msgs/msg/WingKinematics")
    t0 = 1_700_000_000 * 10**9
    for i in range(n):
        ns = t0 + int(round(i * 1e9 / rate))
        q, qd, qdd = kin.sample(i / rate)
        m = kinematics_msg(ns, q, qd, qdd, speed=SPEED)
        w.write("/loads_node/kinematics", serialize_message(m), ns)
    w.close(timeout=120)
    if not w.ok:
        raise RuntimeError(w.error)
    return time.perf_counter() - t_start


def bench_replay(n: int) -> None:
    from ullt_ros.ros import params as P
    from ullt_ros.cli.replay import read_bag, replay

    with tempfile.TemporaryDirectory(prefix="bench_replay_") as tmp:
        tmp = Path(tmp)
        bag = tmp / "bag"
        build = build_bag(bag, n)
        size = sum(f.stat().st_size for f in bag.iterdir())
        print(f"(a) replay: {n} WingKinematics at 1 kHz, paper wing, heave h0* {H0_STAR} at "
              f"k {K}; bag built in {build:.1f} s ({size / 1e6:.2f} MB)")
        t = time.perf_counter()
        contents = read_bag(bag)
        records, problems = contents.records, contents.problems
        read_s = time.perf_counter() - t
        assert not problems and len(records) == n
        print(f"    read_bag (StreamReader + decode_kinematics): {n / read_s:10.0f} messages/s "
              f"({read_s:.2f} s)   <- same-run baseline")
        print(f"    {'mode':12s} {'outputs':10s} {'loop samples/s':>14s} {'with finalize':>13s} "
              f"{'loop [s]':>8s} {'finish [s]':>10s} {'build [s]':>9s}  valid")
        for mode in ("state_space", "harmonic"):
            values = dict(P.defaults(), estimator_mode=mode)
            for label, kw in (("off", dict(out_dir=None)),
                              ("loads bag", dict(out_dir=tmp / f"o_{mode}_b", rrd=False)),
                              ("bag + rrd", dict(out_dir=tmp / f"o_{mode}_br", rrd=True))):
                try:
                    res, est = replay(records, values, **kw)
                except Exception as exc:          # e.g. an estimator being reworked
                    print(f"    {mode:12s} {label:10s} failed: {type(exc).__name__}: {exc}")
                    break
                loop, fin = res["loop_seconds"], res["outputs_seconds"]
                m = res["t"].size
                print(f"    {mode:12s} {label:10s} {m / loop:14.0f} {m / (loop + fin):13.0f} "
                      f"{loop:8.2f} {fin:10.2f} {res['model_build_seconds']:9.2f}  "
                      f"{int((res['status'] == 0).sum()):6d}")
                for key in ("bag_error", "rrd_error"):
                    if res[key]:
                        print(f"      {key}: {res[key]}")
        profile_replay(records, tmp)
        bench_outputs(tmp, n)


def profile_replay(records, tmp: Path) -> None:
    """Where a replay's time goes, per sample and stage: the replay loop's own clock
    (``replay(stages=...)``, bag + .rrd): decode (blocks of WingKinematics as arrays),
    estimate (``LoadEstimator.push_block``), serialize (WingLoads of a block at once: replay
    writes no wrench), results (the summary's arrays), hand-off to the output process
    (lossless: it includes waiting for it) and its finalize; then the estimator's own
    functions by internal time (cProfile, a second pass), per estimator mode."""
    import cProfile
    import pstats
    from ullt_ros.cli.replay import _BLOCK, STAGES, replay
    from ullt_ros.formats.messages import kinematics_block_cdr
    from ullt_ros.estimation.estimator import LoadEstimator
    from ullt_ros.ros import params as P

    print(f"(a'') where a replay's time goes (bag + rrd, {len(records)} samples), per sample "
          f"[us]; {TARGET_REPLAY:,.0f}/s leaves {1e6 / TARGET_REPLAY:.0f} us for all stages")
    blocks = [kinematics_block_cdr([r.data for r in records[i:i + _BLOCK]])
              for i in range(0, len(records), _BLOCK)]
    for mode in ("state_space", "harmonic"):
        values = dict(P.defaults(), estimator_mode=mode)
        ns: dict = {}
        res, _ = replay(records, values, out_dir=tmp / f"profile_{mode}", rrd=True, bag=True,
                        stages=ns)
        n = ns["samples"]
        total = sum(ns[k] for k in STAGES)
        print(f"    {mode:12s} " + "  ".join(f"{k} {ns[k] / 1e3 / n:6.1f}" for k in STAGES)
              + f"  | total {total / 1e3 / n:6.1f} us = {n / (total * 1e-9):,.0f} samples/s; "
              f"{res['vectorized'] / max(n, 1):.0%} of the samples estimated as arrays")
        est = LoadEstimator(P.estimator_config(values))
        prof = cProfile.Profile()
        prof.enable()
        for got in blocks:
            if got is not None:
                est.push_block(got[0])
        prof.disable()
        stats = pstats.Stats(prof).stats                             # type: ignore[attr-defined]
        rows = sorted(stats.items(), key=lambda kv: -kv[1][2])[:6]
        print("      estimate by internal time (cProfile, inflated by its own overhead): "
              + "; ".join(f"{fn} {tot / n * 1e6:.1f}"
                          for (_, _, fn), (_, _, tot, _, _) in rows))
        budget = 1e6 / TARGET_REPLAY
        per = {k: ns[k] / 1e3 / n for k in STAGES}
        top = max(per, key=per.get)                                  # type: ignore[arg-type]
        print(f"      all stages {total / 1e3 / n:.1f} us a sample against the {budget:.0f} us "
              f"budget: " + ("met" if total / 1e3 / n <= budget else
                             f"over it; the largest stage is {top} ({per[top]:.1f} us)"
                             + (" (the loop waits for the output process: its own rate is "
                                "in (a'))" if top == "hand_off" else "")
                             + (" (samples through push, one at a time: state space has no "
                                "array path)" if top == "estimate" and mode == "state_space"
                                else "")))


def synthetic_loads(n: int, u: float = 1.0):
    """(WingLoads bytes of n valid estimates restamped at 1 kHz, the estimator, first stamp
    [ns]): the node bench's case (heave h0* 0.5 at k 0.4, 32 stations, U = u)."""
    import math as m
    from ullt_ros.estimation.estimator import LoadEstimator
    from ullt_ros.estimation.sample import Sample
    from ullt_ros.pipeline import LoadsPipeline
    from ullt_ros.ros import params as P
    est = LoadEstimator(P.estimator_config(dict(P.defaults(), default_speed=u)))
    pipe = LoadsPipeline(est)
    omega = 2 * K * u / CHORD
    t0 = 1_700_000_000 * 10**9
    cycle = []
    for i in range(4000):                       # one set of estimates, restamped below
        s = Sample(t0 + i * 1_000_000, H0_STAR * CHORD * m.cos(omega * i * 1e-3), 0.0, 0.0,
                   u, (m.nan,) * 3, (m.nan,) * 3, m.nan, "wing")
        out = pipe.process(s)
        if out.estimate.valid:
            cycle.append(out.loads)
    datas = []
    for i in range(n):
        datas.append(restamped(cycle[i % len(cycle)], t0 + i * 1_000_000))
    return datas, est, t0


def bench_outputs(tmp: Path, n: int, batch: int = 1024) -> None:
    """The outputs alone: the WingLoads of a replay through the output process (loads bag +
    .rrd, lossless), as fast as it takes them, so that the estimator is not what is timed:
    one ring record a message (the node's ``write``) and ``batch`` messages a record (the
    replay's ``write_batch``)."""
    import numpy as np
    from ullt_ros.formats.messages import LOADS_TYPE, MODEL_TYPE, model_bytes
    from ullt_ros.formats.outputs import BAG, RERUN, Outputs, RerunConfig
    datas, est, t0 = synthetic_loads(n)
    size = len(datas[0])
    times = t0 + np.arange(n, dtype=np.int64) * 1_000_000
    blocks = [(b"".join(datas[i:i + batch]), times[i:i + batch]) for i in range(0, n, batch)]
    print(f"(a') the outputs alone: {n} WingLoads ({size} bytes each) into the output "
          f"process, lossless (the writer waits when the ring is full)")
    for label, bag, rrd, batched in (("loads bag", True, False, False),
                                     ("bag + rrd", True, True, False),
                                     ("loads bag", True, False, True),
                                     ("bag + rrd", True, True, True)):
        name = f"{bag}_{rrd}_{batched}"
        out = Outputs(str(tmp / f"out_{name}") if bag else None,
                      RerunConfig("save", str(tmp / f"out_{name}.rrd")) if rrd else None,
                      lossless=True)
        lid = out.add_topic("/loads_node/loads", LOADS_TYPE)
        mid = out.add_topic("/loads_node/model", MODEL_TYPE)
        flags = (BAG if bag else 0) | (RERUN if rrd else 0)
        out.wait_ready()
        t = time.perf_counter()
        out.write(mid, model_bytes(est.info, t0, "wing"), t0, flags)
        if batched:
            for data, ts in blocks:
                out.write_batch(lid, data, size, ts, flags)
        else:
            for i, d in enumerate(datas):
                out.write(lid, d, t0 + i * 1_000_000, flags)
        t_loop = time.perf_counter() - t
        st = out.close()
        total = time.perf_counter() - t
        how = f"{batch} a record" if batched else "1 a record"
        print(f"    {label:10s} {how:14s} {n / total:10.0f} samples/s with finalize "
              f"({total:.2f} s; writer loop {t_loop:.2f} s); recorded {st.recorded}, rerun rows "
              f"{st.rerun_frames}   {'ok' if n / total >= TARGET_REPLAY else 'BELOW'} "
              f"vs target {TARGET_REPLAY:,.0f}/s")


# ------------------------------------------------------------------------------------------
# (b) the node with recording + Rerun on / off
# ------------------------------------------------------------------------------------------
def node_run(rate: float, seconds: float, config: str, base: Path, env: dict, ctx) -> dict:
    """config: off | bag | rrd | bag+rrd"""
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rclpy.serialization import deserialize_message
    from ullt_msgs.msg import WingLoads
    import rclpy

    try:
        from rclpy.experimental import EventsExecutor
        ex = EventsExecutor(context=ctx)
    except Exception:                        # pragma: no cover
        from rclpy.executors import SingleThreadedExecutor
        ex = SingleThreadedExecutor(context=ctx)
    tag = f"{config.replace('+', '_')}_{int(rate)}"
    node = rclpy.create_node(f"bench_probe_{tag}", context=ctx)
    ex.add_node(node)
    qos = QoSProfile(depth=T.DEPTH, reliability=ReliabilityPolicy.RELIABLE)
    stamps = []
    sub = node.create_subscription(WingLoads, "/loads_node/loads",
                                   lambda d: stamps.append(header_stamp(d)), qos,
                                   raw=True)
    diag = {}

    def on_diag(d):
        for st in deserialize_message(d, DiagnosticArray).status:
            if st.name.startswith("loads_node:"):
                diag.update({kv.key: kv.value for kv in st.values})
                diag["_t"] = time.monotonic()
    node.create_subscription(DiagnosticArray, "/diagnostics", on_diag, qos, raw=True)
    extra = []
    if "bag" in config:
        extra += ["-p", "record:=true", "-p", f"record_path:={base / ('bag_' + tag)}"]
    if "rrd" in config:
        extra += ["-p", "rerun_mode:=save", "-p", f"rerun_path:={base / (tag + '.rrd')}"]
    procs = []
    out = dict(tag=tag, rate=rate, config=config)
    try:
        n = T.Proc(f"node_{tag}", T.node_argv("loads_node", *extra), env, base)
        procs.append(n)
        if not n.wait_log("ready:", 60):
            out["error"] = "node did not start: " + n.log()[-500:]
            return out
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline and sub.get_publisher_count() < 1:
            ex.spin_once(timeout_sec=0.05)
        s = T.Proc(f"sim_{tag}", T.sim_argv(rate=rate), env, base)
        procs.append(s)
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline and not stamps:
            ex.spin_once(timeout_sec=0.05)
        end_lead = time.monotonic() + LEAD_IN
        while time.monotonic() < end_lead:
            ex.spin_once(timeout_sec=0.05)
        stamps.clear()
        diag.clear()
        w0 = time.time()
        t_end = time.monotonic() + seconds
        while time.monotonic() < t_end:
            ex.spin_once(timeout_sec=0.05)
        got = list(stamps)
        w1 = time.time()
        # the diagnostics published during the window (period 1 s)
        deadline = time.monotonic() + 2.0
        while time.monotonic() < deadline and "_t" not in diag:
            ex.spin_once(timeout_sec=0.05)
        d = dict(diag)
        if len(got) > 1:
            ns = np.array([a * 10**9 + b for a, b in got], dtype=np.int64)
            span = int(round((ns.max() - ns.min()) * 1e-9 * rate)) + 1
            sent = rate * (w1 - w0)              # the sim's schedule is exact
            out.update(rx=len(got), sent=sent, ratio=len(got) / sent, lost=span - len(got),
                       lag_ms=(w1 - ns.max() * 1e-9) * 1e3)
        out.update(p50=float(d.get("latency_p50_ms", "nan")),
                   p99=float(d.get("latency_p99_ms", "nan")),
                   input_rate=float(d.get("input_rate_hz", "nan")),
                   recorded=d.get("recorded_messages", "-"))
    finally:
        for p in reversed(procs):
            p.stop(signal.SIGINT if p.name.startswith("sim") else signal.SIGTERM, timeout=20)
        node.destroy_node()
        ex.shutdown()
    return out


def bench_node(seconds: float) -> None:
    import rclpy
    from rclpy.context import Context
    from rclpy.signals import SignalHandlerOptions

    domain = random.SystemRandom().randint(1, 100)
    env = T.ros_env(domain)
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain, signal_handler_options=SignalHandlerOptions.NO)
    print(f"\n(b) node: kinematics_sim -> loads_node (paper config, harmonic, U 1 m/s) -> probe, "
          f"reliable depth {T.DEPTH}, {seconds:g} s windows after {LEAD_IN:g} s lead-in, "
          f"domain {domain}")
    rows = []
    try:
        with tempfile.TemporaryDirectory(prefix="bench_node_rec_") as tmp:
            for rate, config in RUNS:
                r = node_run(rate, seconds, config, Path(tmp), env, ctx)
                rows.append(r)
                if "error" in r:
                    print(f"    {r['tag']}: {r['error']}")
    finally:
        rclpy.try_shutdown(context=ctx)
    print(f"    {'rate':>6s} {'outputs':>7s} {'rx / sent':>15s} {'rx/sent':>7s} {'lost':>5s} "
          f"{'lag ms':>7s} {'node Hz':>8s} {'p50 ms':>7s} {'p99 ms':>7s}")
    for r in rows:
        if "rx" not in r:
            continue
        print(f"    {r['rate']:6.0f} {r['config']:>7s} "
              f"{r['rx']:>7d}/{r['sent']:<7.0f} {r['ratio']:7.4f} {r['lost']:5d} "
              f"{r['lag_ms']:7.1f} {r['input_rate']:8.1f} {r['p50']:7.3f} {r['p99']:7.3f}")
    print("    (rx/sent: WingLoads received in the window / samples the sim sent in it; lost: "
          "gaps in the stamps received; lag: window end - newest stamp received)")
    base = {r["rate"]: r for r in rows if r["config"] == "off" and "rx" in r}
    for r in rows:
        a = base.get(r["rate"])
        if r["config"] == "off" or a is None or "rx" not in r:
            continue
        print(f"    {r['rate']:.0f}/s, {r['config']:7s} vs off: throughput "
              f"{100 * (r['ratio'] / a['ratio'] - 1):+.1f} %, p50 "
              f"{100 * (r['p50'] / a['p50'] - 1):+.1f} %, p99 "
              f"{100 * (r['p99'] / a['p99'] - 1):+.1f} %  (target: <= 10 % slower)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--samples", type=int, default=60_000)
    ap.add_argument("--seconds", type=float, default=5.0)
    ap.add_argument("--node", action="store_true",
                    help="also (b): the node with outputs on/off (bench_node.py is the full one)")
    ap.add_argument("--skip-replay", action="store_true")
    args = ap.parse_args()
    print(f"load average before: {' '.join(f'{x:.2f}' for x in os.getloadavg())} "
          f"({os.cpu_count()} cores)")
    if not args.skip_replay:
        bench_replay(args.samples)
    if args.node:
        bench_node(args.seconds)


if __name__ == "__main__":
    main()
