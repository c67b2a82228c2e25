"""The main job on the embedded default: ``python -m ullt_ros`` (console script ``ullt_demo``).

The paper's case (rectangular wing AR 3, chord 0.1 m, water at U = 0.1 m/s, heave at
k = 0.4 with h0* = 0.5): prints the frequency-domain ULLT solution, then runs
``kinematics_sim`` and ``loads_node`` as two ROS 2 processes for a few cycles with recording
(a rosbag2 MCAP bag) and a Rerun ``.rrd``, stops the node with SIGTERM (which finalizes the
files) and prints the replay summary of the bag, checked against the physics core.
No arguments, no hardware, no viewer needed; outputs go to ``out/demo_<date>_<time>/``.
"""
from __future__ import annotations

import argparse
import json
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from ullt_ros.cli import replay
from ullt_ros.cli import solve
from ullt_ros.core.conventions import LESP_CRITICAL_PAPER, frequency_hz
from ullt_ros.core.geometry import Wing
from ullt_ros.core.motion import heave
from ullt_ros.core.ullt import ULLTSolver
from ullt_ros.estimation.estimator import MODES

K, H0_STAR, SPEED, CHORD, AR = 0.4, 0.5, 0.1, 0.1, 3.0


def config_file(name: str = "paper_water_tunnel.yaml") -> Path:
    """The package's config file: the source tree's, else the installed share/ one."""
    for base in (Path(__file__).resolve().parents[2] / "config",
                 Path(sys.prefix) / "share" / "ullt_ros" / "config"):
        if (base / name).is_file():
            return base / name
    raise FileNotFoundError(f"config/{name} not found")


def paper_lev_table() -> list[tuple[float, float, float, bool]]:
    """(AR, h0*, centre |LESP|, LEV expected) for the paper's rectangular cases at k = 0.4."""
    rows = []
    for ar in (6.0, 3.0, 1.0):
        sol = ULLTSolver(Wing.rectangular(ar)).solve(K, heave(), stations=np.array([0.0]))
        for h0 in (0.05, 0.5, 1.0):
            lesp = abs(sol.lesp[0]) * h0
            rows.append((ar, h0, lesp, lesp > LESP_CRITICAL_PAPER))
    return rows


def _wait_for(proc, log: Path, text: str, timeout: float) -> bool:
    """Wait until ``text`` appears in the process's log file (True), or timeout / exit."""
    end = time.monotonic() + timeout
    while time.monotonic() < end and proc.poll() is None:
        if text in log.read_text(errors="replace"):
            return True
        time.sleep(0.1)
    return False


def run_live(out: Path, cycles: float, rate: float, mode: str) -> Path:
    """Simulator + node as processes; returns the bag folder."""
    env = dict(os.environ)
    env.setdefault("ROS_DOMAIN_ID", str(random.randint(1, 100)))
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    env["PYTHONUNBUFFERED"] = "1"
    bag = out / "bag"
    period = 1.0 / frequency_hz(K, SPEED, CHORD)
    node_cmd = [sys.executable, "-m", "ullt_ros.ros.loads_node", "--ros-args",
                "--params-file", str(config_file()), "-p", f"estimator_mode:={mode}",
                "-p", "record:=true", "-p", f"record_path:={bag}",
                "-p", "rerun_mode:=save", "-p", f"rerun_path:={out / 'live.rrd'}",
                "-p", "rerun_footer:=true"]                   # a short run: the footer too
    sim_cmd = [sys.executable, "-m", "ullt_ros.ros.kinematics_sim", "--ros-args",
               "-p", "motion:=heave", "-p", f"reduced_frequency:={K}",
               "-p", f"heave_amplitude:={H0_STAR * CHORD}", "-p", f"speed:={SPEED}",
               "-p", f"chord:={CHORD}", "-p", f"rate:={rate}", "-p", "wait_for_subscribers:=1",
               "-p", f"duration:={cycles * period:.3f}"]
    node_log, sim_log = out / "loads_node.log", out / "kinematics_sim.log"
    with open(node_log, "w") as f:
        node = subprocess.Popen(node_cmd, env=env, stdout=f, stderr=subprocess.STDOUT)
    sim = None
    try:
        if not _wait_for(node, node_log, "ready:", 60):
            raise RuntimeError(f"loads_node did not start (see {node_log})")
        print(f"  loads_node ready; kinematics_sim: heave h0* = {H0_STAR}, k = {K}, "
              f"{rate:g} samples/s for {cycles:g} cycles ({cycles * period:.1f} s) ...",
              flush=True)
        time.sleep(2.0)                               # discovery
        with open(sim_log, "w") as f:
            sim = subprocess.run(sim_cmd, env=env, stdout=f, stderr=subprocess.STDOUT,
                                 timeout=cycles * period + 60)
        time.sleep(1.0)                               # the last loads
    finally:
        if node.poll() is None:
            node.send_signal(signal.SIGTERM)          # finalizes the bag and the .rrd
            try:
                node.wait(timeout=30)
            except subprocess.TimeoutExpired:
                node.kill()
    if sim is None or sim.returncode != 0:
        raise RuntimeError(f"kinematics_sim failed (see {sim_log})")
    print(f"  loads_node stopped with SIGTERM (exit code {node.returncode})")
    return bag


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="ullt_demo", description=__doc__.split("\n\n")[0])
    p.add_argument("--cycles", type=float, default=4.0, help="cycles of motion (default 4)")
    p.add_argument("--rate", type=float, default=100.0, help="kinematics rate [Hz]")
    p.add_argument("--mode", choices=MODES, default="harmonic")
    p.add_argument("--out", help="output folder (default out/demo_<date>_<time>)")
    args = p.parse_args(argv)
    out = Path(args.out or time.strftime("out/demo_%Y%m%d_%H%M%S"))
    out.mkdir(parents=True, exist_ok=True)

    print("1. Frequency-domain ULLT, the paper's case (per unit h0*):\n")
    solve.main(["--planform", "rectangular", "--aspect-ratio", str(AR), "--k", str(K),
                "--motion", "heave"])
    print(f"Paper's cases, k = {K}, LESP_crit = {LESP_CRITICAL_PAPER}:")
    print("   AR    h0*   |LESP(y=0)|   LEV expected")
    for ar, h0, lesp, lev in paper_lev_table():
        print(f"  {ar:3g}  {h0:5.2f}   {lesp:10.4f}    {'yes' if lev else 'no'}")

    print(f"\n2. Live: kinematics_sim -> loads_node ({args.mode}), recording to {out}/")
    bag = run_live(out, args.cycles, args.rate, args.mode)

    print(f"\n3. Replay of {bag}:\n")
    code = replay.main([str(bag), "--params-file", str(config_file()), "--mode", args.mode,
                        "-o", str(out / "replay")])
    sol = ULLTSolver(Wing.rectangular(AR, CHORD)).solve(K, heave(), stations=np.array([0.0]))
    summary = json.loads((out / "replay" / "summary.json").read_text())
    if summary["cycles"]:
        last = summary["cycles"][-1]
        ref = abs(sol.CL) * H0_STAR
        print(f"\n  last cycle |C_L| {last['CL_amplitude']:.4f} vs frequency-domain ULLT "
              f"{ref:.4f} ({100 * (last['CL_amplitude'] / ref - 1):+.2f} %)")
        print(f"  last cycle mean C_T {last['CT_mean']:.5f} (thrust > 0), mean C_P "
              f"{last['CP_mean']:.5f}")
    print(f"\nOutputs: {bag}/ (rosbag2 MCAP), {out / 'live.rrd'}, "
          f"{out / 'replay'}/ (loads bag, replay.rrd, summary.json, cycles.csv)")
    for f in summary.get("figures", []):
        print(f"Figure: {f}")
    return code


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
