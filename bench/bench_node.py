"""End-to-end benchmark of loads_node against a trivial rclpy relay, in ONE run on this machine
(prints figures, asserts nothing).

Run: .venv/bin/python bench/bench_node.py [--seconds 4] [--repeat 3] [--no-hog] [--no-bound]
     [--observe-input] [--rows 1000:on,2000:on,5000:off]

Paths, each fed by its own fresh kinematics_sim (reliable QoS, history depth --depth on both
sides of the kinematics link, sim burst_period 2 ms) and received by one probe in this
process (rclpy EventsExecutor, raw CDR, only the header stamp read, reliable depth 10000):

* relay:      a trivial rclpy node on the EventsExecutor (the one loads_node spins with):
              raw WingKinematics in -> the same bytes' std_msgs/Header prefix out, with the
              node's QoS (subscription reliable depth --depth, publisher reliable depth 10);
* loads_node: outputs on (record:=true, rerun_mode:=save) or off, profile:=true.

A row is one rate and output setting; the relay, the node and its floor run it one after the
other, --repeat times, in turn. Figures per run and path: probe loss (stamps missing in the
window), node rx / sent (its /diagnostics), latency stamp -> probe receipt p50 / p99 [ms]
(the sim clock is the system time), CPU of the node and of its output process; then the
node / relay p99 ratio (targets: zero loss, <= 1.5x), per run and for the row: the best
(lowest) p99 of each path's runs (a stall of a few hundred ms, met now and then by either
path, the relay too, decides the p99 of the run it falls in, not the verdict). With
--observe-input the probe also reads each path's kinematics and prints what the path itself
adds (its output's receipt minus its input's, per stamp): a stall of the sim or of the probe
cancels there. All rows run in two machine states: as found ("idle"), and with a busy-loop process
pinned to one core (``taskset -c 1``; "hog"). Last, the node's per-stage profile of the
sample callback (profile_*_us from /diagnostics, mean per sample, with the relay's own
callback time of the same run) and an in-process split of decode / estimate / encode on the
same kind of sample, back to back and with a 1 ms sleep before each (as the node meets them).

Every run also feeds a third path after the node (unless --no-bound): bench/bound_node.py, the
same node with its estimate and encoding replaced by a re-stamped cached answer, i.e. the floor
that a faster estimator can reach (one untimed run first gives it its answer), with a verdict
per row of what the floor shows.
"""
from __future__ import annotations

import argparse
import math
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import rclpy  # noqa: E402
from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from rclpy.serialization import deserialize_message  # noqa: E402
from rclpy.signals import SignalHandlerOptions  # noqa: E402
from std_msgs.msg import Header  # noqa: E402
from ullt_msgs.msg import WingKinematics, WingLoads  # noqa: E402

import ullt_ros.ros.testing as H  # noqa: E402
from ullt_ros.formats.cdr import header_stamp  # noqa: E402

TARGET_RATIO = 1.5            # node p99 / relay p99
STALLED = 3.0                 # a relay run with a p99 over this many times its best run's
                              # gives no verdict ("stall in relay run")
BUSY_SHARE = 0.7              # of one core: above it, queueing delays grow without bound
LEAD_IN = 3.0                 # s of sim samples while DDS matching completes
GAP = 0.001                   # s idle before each sample of the in-process split's cold run
STAGES = ("decode_other", "estimate_encode", "publish", "record_enqueue", "rerun_enqueue")

RELAY = r"""
import sys
import time
import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.experimental import EventsExecutor
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import Header
from ullt_msgs.msg import WingKinematics
name, depth = sys.argv[1], int(sys.argv[2])
rclpy.init()
node = rclpy.create_node(name)
pub = node.create_publisher(Header, f"/{name}/header", 10)      # as loads_node's ~/loads
n, busy, last = 0, 0, 0.0


def relay(data):            # the WingKinematics CDR starts with its std_msgs/Header
    global n, busy, last
    t0 = time.perf_counter_ns()
    k = int.from_bytes(data[12:16], "little")
    pub.publish(data[:16 + k])
    n += 1
    busy += time.perf_counter_ns() - t0
    last = time.monotonic()


node.create_subscription(WingKinematics, f"/{name}/kinematics", relay,
                         QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE),
                         raw=True)
ex = EventsExecutor()
ex.add_node(node)
try:
    while rclpy.ok():
        ex.spin_once(timeout_sec=0.1)
        if n and time.monotonic() - last > 1.0:    # a run is over: its mean callback time
            print(f"relay callback {busy / n / 1e3:.1f} us over {n}", flush=True)
            n, busy = 0, 0
except (KeyboardInterrupt, ExternalShutdownException):
    pass
finally:
    node.destroy_node()
    rclpy.try_shutdown()
"""


class Stamps:
    """Raw subscription keeping (header stamp ns, receipt time ns) per message."""

    def __init__(self, node, msg_type, topic, reliable: bool = True):
        self.rows = []
        qos = QoSProfile(depth=10000, reliability=ReliabilityPolicy.RELIABLE if reliable
                         else ReliabilityPolicy.BEST_EFFORT)
        self.sub = node.create_subscription(msg_type, topic, self._cb, qos, raw=True)

    def _cb(self, data: bytes):
        t = time.time_ns()
        sec, nsec = header_stamp(data)
        self.rows.append((sec * 1_000_000_000 + nsec, t))

    def take(self):
        rows, self.rows = self.rows, []
        return np.array(rows, dtype=np.int64).reshape(-1, 2)


def window(rows, rate, skip_s=0.5, expected=0):
    """(received, sent, p50, p99 [ms]) over the stamps after the first ``skip_s``; a path that
    delivered nothing lost all ``expected`` samples."""
    if rows.size == 0:
        return 0, expected, math.nan, math.nan
    rows = rows[rows[:, 0] >= rows[:, 0].min() + int(skip_s * 1e9)]
    s = np.unique(rows[:, 0])
    if s.size == 0:
        return 0, expected, math.nan, math.nan
    sent = int(round((s[-1] - s[0]) * 1e-9 * rate)) + 1
    lat = (rows[:, 1] - rows[:, 0]) * 1e-6
    return s.size, sent, float(np.percentile(lat, 50)), float(np.percentile(lat, 99))


def added(rows, kin, skip_s=0.5):
    """(p50, p99 [ms]) of what a path adds: its output's receipt minus the receipt of the same
    stamp's kinematics, both at the probe (stamps in both, after the first ``skip_s``). A stall
    before the path (the sim, the probe) is in both receipts and cancels."""
    if rows.size == 0 or kin.size == 0:
        return math.nan, math.nan
    rows = rows[rows[:, 0] >= rows[:, 0].min() + int(skip_s * 1e9)]
    ks, first = np.unique(kin[:, 0], return_index=True)
    i = np.searchsorted(ks, rows[:, 0])
    hit = (i < ks.size) & (ks[np.minimum(i, ks.size - 1)] == rows[:, 0])
    if not hit.any():
        return math.nan, math.nan
    d = (rows[hit, 1] - kin[first[i[hit]], 1]) * 1e-6
    return float(np.percentile(d, 50)), float(np.percentile(d, 99))


class Bench:
    def __init__(self, args):
        self.args = args
        self.domain = H.random_domain()
        self.env = H.ros_env(self.domain)
        self.log_dir = Path(tempfile.mkdtemp(prefix="bench_node_"))
        rclpy.init(domain_id=self.domain, signal_handler_options=SignalHandlerOptions.NO)
        self.probe = rclpy.create_node("bench_probe")
        from rclpy.experimental import EventsExecutor
        self.ex = EventsExecutor()
        self.ex.add_node(self.probe)
        self.rec = {}
        self.kin = {}                # the kinematics each path is fed, seen by the probe
        self.diag: dict = {}
        self.busy: dict = {}
        self.probe.create_subscription(DiagnosticArray, "/diagnostics", self._on_diag,
                                       QoSProfile(depth=100), raw=True)
        self.procs: list = []

    def _on_diag(self, data):
        for st in deserialize_message(data, DiagnosticArray).status:
            name = st.name.split(":")[0]
            d = {kv.key: kv.value for kv in st.values}
            self.diag[name] = (time.monotonic(), d)
            if "profile_latency_us" in d and float(d.get("input_rate_hz", 0)) > 0:
                self.busy[name] = d                  # the last window with input

    def take_kin(self, name):
        """The kinematics stamps the probe saw on ``name``'s input (none without
        --observe-input)."""
        obs = self.kin.get(name)
        return obs.take() if obs is not None else np.zeros((0, 2), np.int64)

    def spin_until(self, pred, timeout):
        return H.spin_until(self.probe, pred, timeout, executor=self.ex)

    def spin_for(self, seconds):
        H.spin_for(self.probe, seconds, executor=self.ex)

    def fresh_diag(self, name):
        t0 = time.monotonic()
        self.spin_until(lambda: self.diag.get(name, (0,))[0] > t0, 5.0)
        return self.diag.get(name, (0, {}))[1]

    def start(self, name, argv):
        p = H.RosProcess(name, argv, self.env, self.log_dir)
        self.procs.append(p)
        return p

    def run_sim(self, tag, rate, topic, watch=()):
        """A fresh sim on ``topic`` for LEAD_IN + seconds; CPU % of ``watch`` processes."""
        a = self.args
        sim = H.start_sim(f"sim_{tag}", self.env, self.log_dir,
                          "-p", f"rate:={rate}", "-p", f"duration:={a.seconds + LEAD_IN}",
                          "-p", "speed:=1.0", "-p", "chord:=0.1",
                          "-p", "reduced_frequency:=0.4", "-p", "heave_amplitude:=0.05",
                          "-p", f"topic:={topic}",
                          *H.reliable(topic, side="publisher", depth=a.depth),
                          reliable_output=False)
        import psutil
        ps = [psutil.Process(p) for p in watch]
        try:
            self.spin_for(LEAD_IN)
            for p in ps:
                p.cpu_percent()
            if not self.spin_until(lambda: not sim.alive(), a.seconds + 30):
                print(f"  ! sim_{tag} did not finish in time")
            cpu = [p.cpu_percent() for p in ps]
            self.spin_for(0.5)                        # drain
        finally:
            sim.stop()
        return cpu

    def run_node(self, tag, p, rate, expected, out_pid) -> dict:
        """One run of the sim into node ``p``: its probe figures, /diagnostics counts and
        callback profile."""
        d0 = node_counts(self.fresh_diag(p.name))
        self.rec[p.name].take()
        self.take_kin(p.name)
        cpu = self.run_sim(tag, rate, f"/{p.name}/kinematics", (p.pid, *out_pid[p.name]))
        rows_n, kin_n = self.rec[p.name].take(), self.take_kin(p.name)
        d = self.fresh_diag(p.name)
        d1 = node_counts(d)
        return dict(node=window(rows_n, rate, expected=expected) + added(rows_n, kin_n),
                    cpu=cpu, rx=d1[0] - d0[0], rec_drop=d1[1] - d0[1],
                    rr_drop=d1[2] - d0[2], skipped=d1[3] - d0[3],
                    profile={s: self.busy.get(p.name, {}).get(f"profile_{s}_us", "nan")
                             for s in STAGES + ("latency",)},
                    queue_kb=d.get("output_queue_kb", "-"))

    def close(self):
        for p in self.procs:
            p.stop(signal.SIGTERM, timeout=20)
        self.ex.shutdown()
        self.probe.destroy_node()
        rclpy.try_shutdown()


def node_counts(d):
    g = lambda k: int(d.get(k, "0"))
    return g("received"), g("recording_dropped"), g("rerun_dropped_frames"), \
        g("skipped_overload")


def in_process_profile(n: int = 3000, gap: float = 0.0) -> dict:
    """µs per sample (mean) of decode (CDR -> Sample), estimate and encode, in this process, on
    the samples the sim sends (paper wing, heave at k 0.4, U 1 m/s, 1 kHz); ``gap`` [s]: a
    sleep before each sample, as the node idles between samples (its caches and branch
    predictors go cold, and every stage, numpy's calls as the pure-Python decode, costs
    several times more)."""
    from rclpy.serialization import serialize_message
    from ullt_ros.estimation.estimator import LoadEstimator
    from ullt_ros.ros.kinematics_sim import kinematics_msg
    from ullt_ros.formats.messages import kinematics_sample_cdr, loads_bytes
    from ullt_ros.pipeline import wing_wrench
    from ullt_ros.ros import params as P
    from ullt_ros.cli.replay import _params_from_file
    values = _params_from_file(str(H.PAPER))
    values["default_speed"] = 1.0
    est = LoadEstimator(P.estimator_config(values))
    w = 0.4 * 2 * 1.0 / 0.1
    datas = []
    for i in range(2 * n):
        ns = 1_700_000_000 * 10**9 + i * 1_000_000
        th = w * i * 1e-3
        m = kinematics_msg(ns, (0.05 * math.cos(th), 0.0, 0.0),
                           (-0.05 * w * math.sin(th), 0.0, 0.0),
                           (-0.05 * w * w * math.cos(th), 0.0, 0.0), speed=1.0)
        datas.append(serialize_message(m))
    for d in datas[:n]:                           # warm up: the window locked
        est.push(kinematics_sample_cdr(d))
    t = {"decode": 0, "estimate": 0, "encode": 0}
    for d in datas[n:]:
        if gap:
            time.sleep(gap)
        t0 = time.perf_counter_ns()
        s = kinematics_sample_cdr(d)
        t1 = time.perf_counter_ns()
        e = est.push(s)
        t2 = time.perf_counter_ns()
        loads_bytes(e, "wing")
        if e.valid:
            wing_wrench(e)
        t3 = time.perf_counter_ns()
        t["decode"] += t1 - t0
        t["estimate"] += t2 - t1
        t["encode"] += t3 - t2
    return {k: v / n / 1e3 for k, v in t.items()}


def hog_start():
    """A busy loop pinned to core 1 (taskset), or unpinned if taskset is missing."""
    loop = [sys.executable, "-c", "while True: pass"]
    pinned = shutil.which("taskset") is not None and (os.cpu_count() or 1) > 1
    argv = (["taskset", "-c", "1"] if pinned else []) + loop
    return subprocess.Popen(argv, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                            start_new_session=True), pinned


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=4.0, help="measured seconds per path")
    ap.add_argument("--rows", default="1000:on,2000:on,5000:off",
                    help="rate:outputs, comma separated")
    ap.add_argument("--mode", default="harmonic", choices=("harmonic", "state_space"))
    ap.add_argument("--depth", type=int, default=1000, help="kinematics QoS history depth")
    ap.add_argument("--no-hog", action="store_true", help="skip the runs with a CPU hog")
    ap.add_argument("--observe-input", action="store_true",
                    help="the probe also reads each path's kinematics (best effort), for the "
                         "'adds' columns: what the path itself adds to the latency. It loads "
                         "the probe and the sim, and so shifts the ratios")
    ap.add_argument("--no-bound", dest="bound", action="store_false",
                    help="skip the node's floor (bench/bound_node.py: the node with its "
                         "estimate and encoding replaced by a re-stamped cached answer, run "
                         "after the node in every run: what a faster estimator can reach)")
    ap.add_argument("--repeat", type=int, default=3,
                    help="runs of every row (relay, node and floor in turn); the verdict "
                         "compares each path's best run")
    args = ap.parse_args()
    if args.repeat < 1:
        ap.error("--repeat must be at least 1")
    rows = [(float(r.split(":")[0]), r.split(":")[1] == "on") for r in args.rows.split(",")]
    import psutil
    load0 = os.getloadavg()
    busy = psutil.cpu_percent(interval=1.0)
    b = Bench(args)
    print(f"loads_node vs trivial relay: {os.cpu_count()} cores, load average "
          f"{' '.join(f'{x:.2f}' for x in load0)}, CPU busy {busy:.0f} % before start; "
          f"domain {b.domain}, {args.mode} mode, reliable kinematics depth {args.depth}, "
          f"EventsExecutor everywhere, {args.seconds:g} s per path; logs in {b.log_dir}")
    results = []
    try:
        relay = b.start("relay", [sys.executable, "-c", RELAY, "relay", str(args.depth)])
        b.rec["relay"] = Stamps(b.probe, Header, "/relay/header")
        if args.observe_input:
            b.kin["relay"] = Stamps(b.probe, WingKinematics, "/relay/kinematics",
                                    reliable=False)
        nodes, bounds = {}, {}
        variants = [(o, False) for o in sorted({o for _, o in rows})]
        if args.bound:
            variants += [(o, True) for o, _ in variants]
        for outputs, bound in variants:
            name = ("bound" if bound else "node") + ("_out" if outputs else "_plain")
            extra = ["-p", "default_speed:=1.0", "-p", f"estimator_mode:={args.mode}",
                     "-p", "profile:=true", "-p", "diagnostics_period:=1.0"]
            if outputs:
                extra += ["-p", "record:=true", "-p", f"record_path:={b.log_dir / name}",
                          "-p", "rerun_mode:=save",
                          "-p", f"rerun_path:={b.log_dir / name}.rrd"]
            prog = [sys.executable, str(Path(__file__).with_name("bound_node.py"))] \
                if bound else None
            (bounds if bound else nodes)[outputs] = p = H.start_loads_node(
                name, b.env, b.log_dir, *extra, depth=args.depth, program=prog)
            b.procs.append(p)
            b.rec[name] = Stamps(b.probe, WingLoads, f"/{name}/loads")
            if args.observe_input:
                b.kin[name] = Stamps(b.probe, WingKinematics, f"/{name}/kinematics",
                                     reliable=False)
        every = [*nodes.values(), *bounds.values()]
        for p in every:
            if not p.wait_log("ready:", 60):
                raise SystemExit(f"{p.name} did not start:\n{p.log()[-2000:]}")
        if not b.spin_until(lambda: b.probe.count_publishers("/relay/header") > 0
                            and all(b.probe.count_publishers(f"/{p.name}/loads") > 0
                                    for p in every), 30):
            raise SystemExit("the relay or the nodes were not discovered")
        b.spin_for(1.0)
        out_pid = {}
        for p in every:
            kids = psutil.Process(p.pid).children()
            out_pid[p.name] = [k.pid for k in kids
                               if "ullt_ros.formats.outputs" in " ".join(k.cmdline())]
        for p in bounds.values():                   # each floor keeps its first valid answer
            b.run_sim(f"warm_{p.name}", 1000.0, f"/{p.name}/kinematics")   # from this on
            b.rec[p.name].take()
            if not p.wait_log("answer cached", 10):
                print(f"  ! {p.name} has no valid answer after its warm-up run: its runs "
                      f"measure the real estimate until it has one")
        loads = [("idle", None)] if args.no_hog else [("idle", None), ("hog", True)]
        for state, hog in loads:
            hog_proc = None
            if hog:
                hog_proc, pinned = hog_start()
                state = "hog (busy loop " + ("pinned to core 1)" if pinned else "unpinned)")
                time.sleep(0.5)
            try:
                for rep, (rate, outputs) in ((r, x) for r in range(args.repeat) for x in rows):
                    tag = f"{int(rate)}_{'on' if outputs else 'off'}_{'h' if hog else 'i'}{rep}"
                    expected = int(round(args.seconds * rate))
                    b.rec["relay"].take()
                    b.take_kin("relay")
                    at = relay.log_size()
                    b.run_sim(f"relay_{tag}", rate, "/relay/kinematics", (relay.pid,))
                    rows_r, kin_r = b.rec["relay"].take(), b.take_kin("relay")
                    relay_fig = window(rows_r, rate, expected=expected) + added(rows_r, kin_r)
                    res = dict(state=state, rate=rate, outputs=outputs, rep=rep,
                               relay=relay_fig, relay_us=relay_callback(relay, at))
                    res.update(b.run_node(f"node_{tag}", nodes[outputs], rate, expected,
                                          out_pid))
                    if outputs in bounds:
                        res["bound"] = b.run_node(f"bound_{tag}", bounds[outputs], rate,
                                                  expected, out_pid)
                    results.append(res)
                    node_fig = res["node"]
                    print(f"  {state[:4]} {rate:5.0f}/s outputs {'on ' if outputs else 'off'} "
                          f"run {rep + 1}: relay p99 {relay_fig[3]:.3f} ms (adds "
                          f"{_f(relay_fig[5], 0)}), node p99 {node_fig[3]:.3f} ms (adds "
                          f"{_f(node_fig[5], 0)}), lost {node_fig[1] - node_fig[0]}"
                          + (f"; bound p99 {res['bound']['node'][3]:.3f} ms, lost "
                             f"{res['bound']['node'][1] - res['bound']['node'][0]}"
                             if "bound" in res else ""), flush=True)
            finally:
                if hog_proc is not None:
                    hog_proc.kill()
                    hog_proc.wait()
    finally:
        b.close()
    print_tables(results, args)


def relay_callback(relay, offset: int, timeout: float = 5.0) -> float:
    """The relay's mean callback time [us] over the run just over: the lines it logged since
    ``offset`` (one after each second without input), weighted by their sample counts; nan if
    none comes within ``timeout`` s."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        lines = [ln.split() for ln in relay.log_since(offset).splitlines()
                 if ln.startswith("relay callback ")]
        if lines:           # "relay callback <us> us over <n>"
            n = sum(int(w[5]) for w in lines)
            return sum(float(w[2]) * int(w[5]) for w in lines) / n
        time.sleep(0.1)
    return math.nan


def _best(values) -> float:
    """The lowest of ``values``, nan if any is nan (a run without figures spoils the row)."""
    v = list(values)
    return min(v) if v and all(math.isfinite(x) for x in v) else math.nan


def _mean(values) -> float:
    """The mean of the finite ``values`` (nan if none)."""
    v = [x for x in values if math.isfinite(x)]
    return sum(v) / len(v) if v else math.nan


def _ratio(node: float, relay: float) -> float:
    return node / relay if relay > 0 else math.nan


def _f(x: float, width: int, digits: int = 3, unit: str = "") -> str:
    """``x`` right-aligned in ``width``, or "-" when it was not measured (nan)."""
    return f"{x:{width}.{digits}f}{unit}" if math.isfinite(x) else f"{'-':>{width}s}" + \
        " " * len(unit)


def print_tables(results, args):
    print(f"\nratio table, one line per run (probe loss = stamps missing in the window; sent = "
          f"window x rate; targets: zero loss, node/relay p99 <= {TARGET_RATIO:g}x)")
    print(f"{'machine':10s} {'rate/s':>6s} {'outputs':>7s} {'run':>3s} | "
          f"{'relay lost/sent':>15s} {'p50':>6s} {'p99':>6s} {'adds':>6s} | "
          f"{'node lost/sent':>14s} {'node rx':>7s} {'p50':>6s} {'p99':>6s} {'adds':>6s} "
          f"{'skipped':>7s} | {'p99 ratio':>9s} {'adds ratio':>10s} {'rec/rr dropped':>14s} "
          f"{'CPU node/out %':>14s}")
    groups: dict = {}
    for r in results:
        groups.setdefault((r["state"], r["rate"], r["outputs"]), []).append(r)
    for r in results:
        rl, nd = r["relay"], r["node"]
        cpu = "/".join(f"{c:.0f}" for c in r["cpu"])
        ratio, aratio = _ratio(nd[3], rl[3]), _ratio(nd[5], rl[5])
        ok = "ok" if (nd[1] - nd[0] == 0 and ratio <= TARGET_RATIO) else "MISS"
        best = _best(x["relay"][3] for x in groups[(r["state"], r["rate"], r["outputs"])])
        if not math.isfinite(nd[3]):
            ok = "MISS (no loads)"
        elif rl[1] - rl[0] > 0 or not rl[3] <= STALLED * best:
            ok = "stall in relay run"        # no verdict from this run
        print(f"{r['state'][:10]:10s} {r['rate']:6.0f} {'on' if r['outputs'] else 'off':>7s} "
              f"{r['rep'] + 1:3d} | "
              f"{rl[1] - rl[0]:>6d}/{rl[1]:<8d} {rl[2]:6.3f} {rl[3]:6.3f} {_f(rl[5], 6)} | "
              f"{nd[1] - nd[0]:>5d}/{nd[1]:<8d} {r['rx']:7d} {nd[2]:6.3f} {nd[3]:6.3f} "
              f"{_f(nd[5], 6)} {r['skipped']:7d} | "
              f"{ratio:8.2f}x {_f(aratio, 9, 2, 'x')} {r['rec_drop']:>6d}/{r['rr_drop']:<7d} "
              f"{cpu:>14s}  {ok}")
    print("  (latency: kinematics header stamp -> probe receipt, ms; it includes the sim's "
          "2 ms burst period for both paths; adds: the path's own share, its output's receipt "
          "minus the receipt of the same stamp's kinematics at the probe (a stall of the sim "
          "or of the probe cancels); skipped: samples the node itself skipped over capacity, "
          f"recorded and not answered, part of its loss; stall in relay run: the relay lost "
          f"samples or its p99 was over {STALLED:g}x its best run's, whatever stalled)")
    print(f"\nverdict per row, on the best of its {args.repeat} run(s) for each path (the lowest "
          f"p99 of the relay's runs against the lowest of the node's: a stall of a few hundred "
          f"ms, which either path meets now and then, the relay too, spoils the run it falls "
          f"in, not the verdict; every run is in the table above) and zero loss in all runs")
    print(f"{'machine':10s} {'rate/s':>6s} {'outputs':>7s} | {'node lost':>9s} "
          f"{'best p99 relay':>14s} {'node':>6s} {'ratio':>6s} | {'ratios per run':>22s} "
          f"{'adds ratio':>10s} | target")
    for (state, rate, outputs), rs in groups.items():
        lost = sum(r["node"][1] - r["node"][0] for r in rs)
        best_relay = _best(r["relay"][3] for r in rs)
        best_node = _best(r["node"][3] for r in rs)
        ratio = _ratio(best_node, best_relay)
        per_run = " ".join(f"{_ratio(r['node'][3], r['relay'][3]):.2f}" for r in rs)
        aratio = _ratio(_best(r["node"][5] for r in rs), _best(r["relay"][5] for r in rs))
        ok = "ok" if lost == 0 and ratio <= TARGET_RATIO else "MISS"
        print(f"{state[:10]:10s} {rate:6.0f} {'on' if outputs else 'off':>7s} | {lost:9d} "
              f"{best_relay:14.3f} {best_node:6.3f} {ratio:5.2f}x | {per_run:>22s} "
              f"{_f(aratio, 9, 2, 'x')} | {ok}")
    print("\ncallback profile of loads_node (profile:=true; mean us per sample over the "
          "last diagnostics window of the row)")
    print(f"{'machine':10s} {'rate/s':>6s} {'outputs':>7s} {'run':>3s} | " + " ".join(
        f"{s:>15s}" for s in STAGES) + f" {'callback total':>15s} {'core share':>10s} "
        f"{'budget us':>9s} {'relay':>6s}")
    for r in results:
        pr = r["profile"]
        total = float(pr["latency"])
        share, budget = core_budget(total, r["rate"])
        print(f"{r['state'][:10]:10s} {r['rate']:6.0f} {'on' if r['outputs'] else 'off':>7s} "
              f"{r['rep'] + 1:3d} | " + " ".join(f"{float(pr[s]):15.1f}" for s in STAGES)
              + f" {total:15.1f} {share:9.0%} {budget:9.0f} {_f(r['relay_us'], 6, 1)}"
              + ("" if share <= BUSY_SHARE else "  over budget"))
    print("  decode_other = callback total - the stages measured (decode, counters, bookkeeping);"
          " relay: the relay's mean callback in the same run, on its own clock")
    print(f"  core share = callback total x rate (one executor thread); budget = the callback "
          f"that keeps it at {BUSY_SHARE:.0%} of a core, what meeting the targets needs (above "
          f"it, the input queue grows: loss with best effort, latency with reliable QoS)")
    if any("bound" in r for r in results):
        print_bound(results)
    hot, cold = in_process_profile(), in_process_profile(gap=GAP)
    print("in-process split of the same sample path (this process, 3000 samples after 3000, "
          "mean us), back to back -> with a sleep of "
          f"{GAP * 1e3:g} ms before each (the node idles between samples: cold caches and branch "
          "predictors): " + ", ".join(
              f"{k} {hot[k]:.1f} -> {cold[k]:.1f} ({cold[k] / hot[k]:.1f}x)" for k in hot))


def print_bound(results):
    """The node against its floor (bound_node.py: the same node without its estimate and
    encoding), each against the relay of the same run."""
    print("\nthe node against its floor (bound_node.py: the node with its estimate and encoding "
          "replaced by a re-stamped cached answer, run right after it; p99 ratios to the same "
          "run's relay; mean callback us per sample: node and floor over their last "
          "diagnostics window with input, the relay over its whole run, on its own clock)")
    print(f"{'machine':10s} {'rate/s':>6s} {'outputs':>7s} {'run':>3s} | {'node lost':>9s} "
          f"{'ratio':>6s} {'callback':>8s} {'est+enc':>7s} | {'floor lost':>10s} {'ratio':>6s} "
          f"{'callback':>8s} {'est+enc':>7s} | {'relay callback':>14s}")
    groups: dict = {}
    for r in results:
        if "bound" not in r:
            continue
        groups.setdefault((r["state"], r["rate"], r["outputs"]), []).append(r)
        rl = r["relay"]
        cols = []
        for nd, pr in ((r["node"], r["profile"]), (r["bound"]["node"], r["bound"]["profile"])):
            cols.append(f"{nd[1] - nd[0]:>9d} {_ratio(nd[3], rl[3]):5.2f}x "
                        f"{float(pr['latency']):8.1f} {float(pr['estimate_encode']):7.1f}")
        print(f"{r['state'][:10]:10s} {r['rate']:6.0f} {'on' if r['outputs'] else 'off':>7s} "
              f"{r['rep'] + 1:3d} | {cols[0]} |  {cols[1]} | {_f(r['relay_us'], 14, 1)}")
    for (state, rate, outputs), rs in groups.items():
        relay = _best(r["relay"][3] for r in rs)
        node = _ratio(_best(r["node"][3] for r in rs), relay)
        floor = _ratio(_best(r["bound"]["node"][3] for r in rs), relay)
        lost = sum(r["bound"]["node"][1] - r["bound"]["node"][0] for r in rs)
        est = _mean(float(r["profile"]["estimate_encode"]) for r in rs)
        est_floor = _mean(float(r["bound"]["profile"]["estimate_encode"]) for r in rs)
        cb_node = _mean(float(r["profile"]["latency"]) for r in rs)
        cb_floor = _mean(float(r["bound"]["profile"]["latency"]) for r in rs)
        cb_relay = _mean(r["relay_us"] for r in rs)
        node_lost = sum(r["node"][1] - r["node"][0] for r in rs)
        node_ok = node_lost == 0 and node <= TARGET_RATIO
        floor_ok = lost == 0 and floor <= TARGET_RATIO
        if not math.isfinite(floor):
            verdict = "no verdict (a run without figures)"
        elif node_ok:
            verdict = "the node meets the target" + (
                ", and so does the floor" if floor_ok else " (the floor's runs met a stall)")
        elif floor_ok:
            verdict = (f"the floor meets the target: an estimate + encoding between the "
                       f"floor's {est_floor:.0f} and the node's {est:.0f} us a sample would")
        else:
            verdict = (f"the floor misses it too: without its estimate the node's callback "
                       f"takes {cb_floor:.0f} us against the relay's {cb_relay:.0f} "
                       f"({cb_floor / cb_relay:.1f}x; the node {cb_node:.0f}): meeting it needs "
                       f"the decode, source check{', recording' if outputs else ''} and "
                       f"publish cheaper as well, i.e. the sample path out of Python, not only "
                       f"the estimator")
        print(f"  {state[:10]} {rate:.0f}/s outputs {'on' if outputs else 'off'}: best p99 "
              f"ratio node {node:.2f}x, floor {floor:.2f}x (floor lost {lost}): {verdict}")


def core_budget(callback_us: float, rate: float) -> tuple[float, float]:
    """(share of one core the callback takes at ``rate`` samples/s, the callback [us] that
    would take ``BUSY_SHARE`` of it)."""
    return callback_us * 1e-6 * rate, BUSY_SHARE / rate * 1e6


if __name__ == "__main__":
    main()
