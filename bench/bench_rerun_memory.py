"""What Rerun's .rrd writer holds while a file is open: resident memory per minute of a 1 kHz
stream and per chunk, through the output process's own Rerun path (prints figures, asserts
nothing).

Run: .venv/bin/python bench/bench_rerun_memory.py [--minutes 10] [--warm-up 1] [--no-footer]

``RerunLog("save")`` is fed the WingLoads of ``bench_replay.synthetic_loads`` (32 stations,
every sample valid) as the output process feeds it: ``log_loads`` in runs of 20 messages (20 ms
of 1 kHz), ``tick`` after each run, the allocator tuned (``allocator.tune``) and trimmed once
per second of sample time and the environment of the output process (``OUTPUT_PROCESS_ENV``:
Rerun's allocator returns freed pages at once), as it does. Sample time runs faster than real
time here (nothing waits), so an hour of 1 kHz takes a few minutes. After --warm-up minutes of
sample time the anonymous resident memory (RssAnon) is sampled every 10 s of sample time;
printed: its least-squares slope per minute of 1 kHz sample time, the chunks sent
(``send_columns`` calls, counted on the real stream) and the growth per chunk sent.

The growth is the .rrd footer's chunk index, which the writer keeps until the file is closed
(Rerun documents it at ``save(write_footer=...)``): ``--no-footer`` gives +0.000 MB/min against
+0.111 with it, 980 B per chunk, in the same session (18 Dec 2026, 20 min each). It is why the
chunks are few (``SAVE_PERIOD``, ``SAVE_SERIES_PERIOD``, ``batch_rows``, traded against
``rerun rrd verify`` time) and why loads_node writes no footer by default (``rerun_footer``).
tracemalloc sees no Python object grow, and pyarrow's pool holds 0 MB between chunks.
"""
from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from bench_replay import synthetic_loads


def rss_anon_mb() -> float:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("RssAnon:"):
                return int(line.split()[1]) / 1e3
    raise RuntimeError("no RssAnon in /proc/self/status")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--minutes", type=float, default=10.0, help="measured minutes of 1 kHz")
    ap.add_argument("--warm-up", type=float, default=1.0, help="minutes before sampling")
    def name_value(text: str) -> str:
        if "=" not in text:
            raise argparse.ArgumentTypeError(f"{text!r} is not NAME=VALUE")
        return text

    ap.add_argument("--env", action="append", default=[], metavar="NAME=VALUE", type=name_value,
                    help="run with this environment variable set as well (a variant to try, "
                         "e.g. ARROW_DEFAULT_MEMORY_POOL=system); repeatable")
    ap.add_argument("--no-footer", action="store_true",
                    help="save without the .rrd footer (RerunLog(footer=False))")
    args = ap.parse_args()

    from ullt_ros.formats import allocator
    from ullt_ros.formats.cdr import restamped
    from ullt_ros.formats.messages import model_bytes
    from ullt_ros.formats.outputs import OUTPUT_PROCESS_ENV
    from ullt_ros.formats.rerun_view import RerunLog

    want = dict(OUTPUT_PROCESS_ENV, **dict(e.split("=", 1) for e in args.env))
    missing = {k: v for k, v in want.items() if os.environ.get(k) != v}
    if missing:                                     # the output process's allocator settings,
        os.environ.update(missing)                  # read when Rerun's library loads
        os.execv(sys.executable, [sys.executable] + sys.argv)
    allocator.tune()
    import pyarrow as pa                            # (rerun hands its columns over as Arrow)
    datas, est, t0 = synthetic_loads(60_000)
    run = 20                                        # messages per log_loads (20 ms at 1 kHz)
    with tempfile.TemporaryDirectory(prefix="bench_rerun_memory_") as tmp:
        path = Path(tmp) / "m.rrd"
        log = RerunLog("save", path=str(path), footer=not args.no_footer)
        assert log.rec is not None
        log.log_model(model_bytes(est.info, t0, "wing"))
        chunks = [0]
        send = log.rec.send_columns

        def counted(*a, **kw):                      # the real call, counted
            chunks[0] += 1
            return send(*a, **kw)
        log.rec.send_columns = counted              # type: ignore[method-assign]
        per_cycle = len(datas)
        total = int((args.warm_up + args.minutes) * 60_000)
        t_s, mb, ch, arrow = [], [], [], []
        wall = time.perf_counter()
        for i in range(0, total, run):
            batch = []
            for j in range(i, i + run):
                batch.append(restamped(datas[j % per_cycle], t0 + j * 1_000_000))
            log.log_loads(batch)
            log.tick()
            if (i + run) % 1000 == 0:
                allocator.trim()
            if i >= args.warm_up * 60_000 and i % 10_000 == 0:
                t_s.append(i / 1000.0)
                mb.append(rss_anon_mb())
                ch.append(chunks[0])
                arrow.append(pa.total_allocated_bytes() / 1e6)
        log.close()
        wall = time.perf_counter() - wall
        size = path.stat().st_size / 1e6
    tm = np.array(t_s) / 60.0
    slope = float(np.polyfit(tm, mb, 1)[0])
    per_min = (ch[-1] - ch[0]) / (tm[-1] - tm[0])
    print(f"rerun .rrd writer, 1 kHz WingLoads (32 stations), {args.minutes:g} min of sample "
          f"time after {args.warm_up:g} min (run in {wall:.0f} s; {size:.0f} MB .rrd)")
    arrow_slope = float(np.polyfit(tm, arrow, 1)[0])
    print(f"    environment {want}; pyarrow memory pool {pa.default_memory_pool().backend_name}")
    print(f"    RssAnon {mb[0]:.1f} -> {mb[-1]:.1f} MB: slope {slope:+.3f} MB/min; "
          f"{per_min:.0f} chunks/min ({ch[-1]} in all): {slope * 1e6 / per_min:,.0f} B per "
          f"chunk sent")
    print(f"    live Arrow allocations {arrow[0]:.2f} -> {arrow[-1]:.2f} MB: slope "
          f"{arrow_slope:+.3f} MB/min (pyarrow.total_allocated_bytes)")


if __name__ == "__main__":
    main()
