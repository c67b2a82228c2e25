"""Ctrl-C on a streaming loads_node, many times: what each stop leaves in the node's log
(prints figures, asserts nothing).

Run: .venv/bin/python bench/bench_ctrl_c.py [--stops 20] [--rate 2000] [--seconds 2.5]
     [--signal INT|TERM]

Each stop: loads_node with config/mav_air.yaml (JointState input, best effort) on a random
ROS_DOMAIN_ID, examples/mav_joint_state_publisher.py at --rate samples/s, --seconds of
streaming, then SIGINT to the node (as Ctrl-C in its terminal; --signal TERM: as a launch
system or a container stop). Counted over the stops: exit
codes, the time from the signal to exit, and the logs holding a traceback or a FATAL line (a
KeyboardInterrupt raised inside a callback) or a "rejected sample" (a good sample counted
as bad on the way down). The test of the mechanism is test/ros/test_interrupt.py; this is
its rate in the field, which a few runs of the test could not show.
"""
from __future__ import annotations

import argparse
import signal
import tempfile
import time
from pathlib import Path

import numpy as np

import ullt_ros.ros.testing as H

MAV = H.REPO / "config" / "mav_air.yaml"
PUBLISHER = H.REPO / "examples" / "mav_joint_state_publisher.py"


def one_stop(rate: float, seconds: float, log_dir: Path, sig=signal.SIGINT) -> dict:
    env = H.ros_env(H.random_domain())
    node = H.start_loads_node("loads_node", env, log_dir, params_file=MAV,
                              reliable_input=False)
    pub = None
    try:
        if not node.wait_log("ready:", 60):
            return dict(rc=None, exit_s=float("nan"), log=node.log())
        pub = H.RosProcess("publisher", [str(H.BIN / "python"), str(PUBLISHER), "--ros-args",
                                         "-p", f"rate:={rate}"], env, log_dir)
        time.sleep(seconds)
        t0 = time.monotonic()
        node.send_signal(sig)
        rc = node.wait(15.0)
        exit_s = time.monotonic() - t0
    finally:
        node.stop(signal.SIGKILL, timeout=1)
        if pub is not None:
            pub.stop()
    return dict(rc=rc, exit_s=exit_s, log=node.log_path.read_text(errors="replace"))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--stops", type=int, default=20)
    ap.add_argument("--rate", type=float, default=2000.0, help="JointState samples/s")
    ap.add_argument("--seconds", type=float, default=2.5, help="streaming before each signal")
    ap.add_argument("--signal", choices=("INT", "TERM"), default="INT")
    args = ap.parse_args()
    sig = getattr(signal, f"SIG{args.signal}")
    log_root = Path(tempfile.mkdtemp(prefix="bench_ctrl_c_"))
    print(f"{args.stops} SIG{args.signal} stops of a streaming loads_node ({args.rate:g} "
          f"JointState/s, {args.seconds:g} s each); logs in {log_root}", flush=True)
    rows = []
    for i in range(args.stops):
        log_dir = log_root / f"stop{i:02d}"
        log_dir.mkdir()
        r = one_stop(args.rate, args.seconds, log_dir, sig)
        bad = [k for k, s in (("traceback", "Traceback"), ("FATAL", "[FATAL]"),
                              ("rejected", "rejected sample")) if s in r["log"]]
        rows.append((r["rc"], r["exit_s"], bad))
        print(f"  stop {i + 1:2d}: exit code {r['rc']}, {r['exit_s']:.2f} s after SIG{args.signal}"
              + (f", log: {', '.join(bad)}" if bad else ""), flush=True)
    codes = [rc for rc, _, _ in rows]
    exits = np.array([s for _, s, _ in rows], float)
    print(f"exit code 0: {codes.count(0)} of {len(rows)}; time to exit p50 / max "
          f"{np.nanmedian(exits):.2f} / {np.nanmax(exits):.2f} s")
    for what in ("traceback", "FATAL", "rejected"):
        n = sum(what in bad for _, _, bad in rows)
        print(f"logs with {what}: {n} of {len(rows)}")


if __name__ == "__main__":
    main()
