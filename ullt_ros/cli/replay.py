"""Replay analysis of a recorded run: ``python -m ullt_ros.cli.replay BAG`` (``ullt_replay``).

Reads a rosbag2 bag folder or ``.mcap`` with ullt_msgs/WingKinematics (or
sensor_msgs/JointState) topics, ours or any rosbag2 MCAP, runs the estimator as fast as it
can with the given configuration (a node parameter file and/or options), and writes into the
output folder: a bag with the loads, an ``.rrd`` and ``summary.json``; a readable summary is
printed: per-cycle C_L / C_M first-harmonic amplitude and phase, LESP peaks per section and
LEV-warning intervals. A bad or truncated input file gives a clear error naming the problem,
and whatever could be read is still analysed.
"""
from __future__ import annotations

import json
import math
import os
import shutil
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import yaml

from ullt_ros.ros import params as P
from ullt_ros.core.conventions import CONVENTIONS
from ullt_ros.estimation.block import SampleBlock
from ullt_ros.estimation.estimator import MODES, LoadEstimator, RejectedSample
from ullt_ros.estimation.source import SourceLock
from ullt_ros.formats.bag_reader import BagReadError, read_bag, reindex
from ullt_ros.formats.figures import write_figures
from ullt_ros.formats.messages import (JOINT_STATE_TYPE, KINEMATICS_TYPE, LOADS_TYPE, MODEL_TYPE,
                                       joint_state_sample, kinematics_block_cdr,
                                       kinematics_sample_cdr, loads_block_bytes, model_bytes)
from ullt_ros.ros.diagnostics import rates_drift_message
from ullt_ros.cli.solve import _Parser, _positive

if TYPE_CHECKING:
    from ullt_ros.formats.outputs import Outputs

__all__ = ["replay", "summarize", "main", "STAGES"]


def _decoders(joints):
    """type name -> (raw bytes -> Sample): the node's own decoders."""
    def joint_state(data):
        from rclpy.serialization import deserialize_message      # JointState only
        from sensor_msgs.msg import JointState
        return joint_state_sample(deserialize_message(data, JointState), joints)
    return {KINEMATICS_TYPE: kinematics_sample_cdr,
            JOINT_STATE_TYPE: joint_state}


def _params_from_file(path: str | None) -> dict:
    values = P.defaults()
    if not path:
        return values
    doc = yaml.safe_load(Path(path).read_text()) or {}
    if not isinstance(doc, dict):
        raise ValueError(f"{path}: not a ROS parameter file (a mapping of node names)")
    # the loads_node section (any namespace) or the wildcard one, as ros2 would apply them
    for node, body in doc.items():
        name = str(node).rsplit("/", 1)[-1]
        if name in ("loads_node", "**") and isinstance(body, dict) \
                and "ros__parameters" in body:
            params = body["ros__parameters"]
            if not isinstance(params, dict):
                raise ValueError(f"{path}: {node}: ros__parameters is not a mapping")
            for k, v in params.items():
                if k in values:
                    values[k] = v
    return values


#: the result columns kept per sample (q0..q2: heave/cbar, pitch, flap)
LOADS_TOPIC = "/loads_node/loads"
_COLUMNS = ("t", "CL", "CM", "CT", "CP", "lift", "moment", "speed", "status", "lev", "q0", "q1",
            "q2")
#: messages decoded, estimated, serialized and handed to the output process at a time
_BLOCK = 1024

#: the stages of the replay loop that ``replay(stages=...)`` times, in order
STAGES = ("decode", "estimate", "serialize", "results", "hand_off", "finalize")


def _decoded(chunk, decode, use_js: bool):
    """The samples of ``chunk`` (BagRecords): ([(indexes in chunk, SampleBlock)] in order, one
    block per run of one frame_id; {index: reason} of the messages refused). WingKinematics of
    one layout are decoded as arrays (``kinematics_block_cdr``), the others one by one."""
    if not use_js:
        try:
            got = kinematics_block_cdr([r.data for r in chunk])
        except Exception:                              # the first is garbage: one by one
            got = None
        if got is not None:
            block, ok = got
            return [(np.flatnonzero(ok), block)], {int(i): "bad_stamp"
                                                    for i in np.flatnonzero(~ok)}
    parts, bad = [], {}
    run: list = []
    idx: list = []
    for i, rec in enumerate(chunk):
        try:
            sample = decode[rec.type_name](rec.data)
        except RejectedSample as exc:
            bad[i] = exc.reason
            continue
        except Exception:                             # undecodable bytes: count, go on
            bad[i] = "undecodable"
            continue
        if run and sample.frame_id != run[0].frame_id:
            parts.append((np.array(idx), SampleBlock.of(run)))
            run, idx = [], []
        run.append(sample)
        idx.append(i)
    if run:
        parts.append((np.array(idx), SampleBlock.of(run)))
    return parts, bad


@dataclass
class _ReplayOutputs:
    """The output process of a replay (``_start_outputs``) and its topic ids."""
    outputs: "Outputs"
    flags: int                   # formats.outputs BAG | RERUN
    loads_id: int
    model_id: int


def _start_outputs(out_dir, values: dict, *, bag: bool, rrd: bool) -> _ReplayOutputs | None:
    """Start the output process that writes a replay's loads bag and ``replay.rrd`` under
    ``out_dir`` (None if neither is asked for). It takes a few tenths of a second to import
    its libraries: started before the model is built, that overlaps."""
    if not (bag or rrd):
        return None
    # the loads bag and the .rrd are written by an output process (formats.outputs), fed the
    # same WingLoads bytes; lossless: the loop waits when it is ahead
    from ullt_ros.formats.outputs import BAG, RERUN, Outputs, RerunConfig
    os.makedirs(out_dir, exist_ok=True)
    target = Path(out_dir) / "loads_bag"
    if bag and ((target / "metadata.yaml").is_file()
                or target.is_dir() and not any(target.iterdir())):
        shutil.rmtree(target)                     # a previous replay's output
    out = Outputs(str(target) if bag else None,
                  RerunConfig("save", str(Path(out_dir) / "replay.rrd"),
                              rate=float(values.get("rerun_rate", 10.0)),
                              application_id="ullt_replay") if rrd else None,
                  lossless=True)
    return _ReplayOutputs(out, (BAG if bag else 0) | (RERUN if rrd else 0),
                         out.add_topic(LOADS_TOPIC, LOADS_TYPE),
                         out.add_topic("/loads_node/model", MODEL_TYPE))


def replay(records, values: dict, *, start=None, end=None, kinematics_topic=None,
           joint_states_topic=None, out_dir=None, rrd=True, bag=True, progress=None,
           stages: dict | None = None):
    """Run ``records`` (``BagRecord``s) through the node's estimator; returns (result dict of
    arrays, estimator). ``loop_seconds``: the loop; ``outputs_seconds``: finishing the bag
    and the .rrd after it. The loop takes ``_BLOCK`` messages at a time: decoded as arrays,
    estimated by ``LoadEstimator.push_block`` (bit for bit what the node's ``push`` of each
    gives), serialized as one buffer of WingLoads per block and handed to the output process
    as one record. ``stages``: a dict that receives the nanoseconds spent in each of
    ``STAGES`` over the samples used, and ``samples``: decode includes the time window and
    source checks; results is storing the estimates in the result arrays; hand_off includes
    the model message and, lossless, any wait for the output process (its start-up once its
    ring is full, then its pace). Without outputs no message is made (serialize is then ~0).
    ``vectorized``: the samples the estimator evaluated as arrays."""

    kin = [r for r in records if r.type_name == KINEMATICS_TYPE
           and (kinematics_topic is None or r.topic == kinematics_topic)]
    use_js = not kin or joint_states_topic is not None
    if use_js:
        kin = [r for r in records if r.type_name == JOINT_STATE_TYPE
               and (joint_states_topic is None or r.topic == joint_states_topic)]
    decode = _decoders((values["heave_joint"], values["pitch_joint"], values["flap_joint"]))
    opened = _start_outputs(out_dir, values, bag=bag, rrd=rrd) if out_dir is not None else None
    # (the output process starts first: its imports overlap the model build)
    t_build = time.perf_counter()
    try:
        est = LoadEstimator(P.estimator_config(values))
    except BaseException:
        if opened is not None:                    # (no output process left behind)
            opened.outputs.close()
        raise
    build_seconds = time.perf_counter() - t_build
    n = len(kin)
    n_st = est.n_st
    mode = est.config.mode
    table = np.full((n, len(_COLUMNS)), np.nan)
    lesp = np.full((n, n_st), np.nan)
    rejected: dict = {}
    drifting: dict = {}                           # channel -> samples its given rates drifted
    source = SourceLock(values["input_sources"])
    t0 = None
    used = 0
    vectorized = 0
    clock = time.perf_counter_ns if stages is not None else None
    ns = dict.fromkeys(STAGES, 0)
    c0 = c1 = c2 = c3 = c4 = 0
    log_ns = np.array([r.log_time_ns for r in kin], dtype=np.int64)
    t_loop = time.perf_counter()
    for b0 in range(0, n, _BLOCK):
        chunk = kin[b0:b0 + _BLOCK]
        arrived = log_ns[b0:b0 + _BLOCK]
        if clock is not None:
            c0 = clock()
        parts, bad = _decoded(chunk, decode, use_js)
        refused = dict(bad)               # chunk index -> reason, counted in message order
        for part, (idx, block) in enumerate(parts):
            if clock is not None and part:
                c0 = clock()              # (the chunk's decode is in the first part's)
            if not len(block):
                continue
            if t0 is None:
                t0 = int(block.stamp_ns[0])
            rel = (block.stamp_ns - t0) * 1e-9
            inside = np.ones(len(block), dtype=bool)
            if start is not None:
                inside &= ~(rel < start)
            if end is not None:
                inside &= ~(rel > end)
            if not inside.all():
                block, idx = block.select(inside), idx[inside]
            ok = source.check_block(block.frame_id, arrived[idx] * 1e-9)   # arrival times
            if not ok.all():
                refused.update(dict.fromkeys(idx[~ok].tolist(), "other_source"))
                block, idx = block.select(ok), idx[ok]
            if not len(block):
                continue
            if clock is not None:
                c1 = clock()
            eb = est.push_block(block)
            vectorized += eb.vectorized
            if clock is not None:
                c2 = clock()
            for row, reason in eb.reasons.items():
                refused[int(idx[row])] = reason
            for channels in eb.drifting.values():
                for channel in channels:
                    drifting[channel] = drifting.get(channel, 0) + 1
            frame = block.frame_id or values["frame_id"]
            # (= the pipeline's WingLoads of each estimate); no output: no message to make
            runs = list(loads_block_bytes(eb, frame, mode)) if opened is not None else []
            if clock is not None:
                c3 = clock()
            r = np.flatnonzero(eb.accepted)
            m = r.size
            j = used
            sc = eb.scalars
            rows = table[j:j + m]
            for c, name in enumerate(_COLUMNS[:8]):          # (the estimate's own columns)
                rows[:, c] = sc[name][r]
            rows[:, 8] = eb.status[r]
            rows[:, 9] = eb.lev_warning[r]
            rows[:, 10] = block.heave[r] / est.cbar
            rows[:, 11] = block.pitch[r]
            rows[:, 12] = block.flap[r]
            lesp[j:j + m] = eb.spans["lesp"][r]
            used += m
            if clock is not None:
                c4 = clock()
            if opened is not None and m:
                times = arrived[idx]
                out, flags = opened.outputs, opened.flags
                if j == 0:                            # the model first
                    out.write(opened.model_id, model_bytes(est.info, int(times[r[0]]),
                                                           values["frame_id"]),
                              int(times[r[0]]), flags)
                for rr, data, size in runs:
                    out.write_batch(opened.loads_id, data, size, times[rr], flags)
            if clock is not None:
                ns["decode"] += c1 - c0
                ns["estimate"] += c2 - c1
                ns["serialize"] += c3 - c2
                ns["results"] += c4 - c3
                ns["hand_off"] += clock() - c4
        for i in sorted(refused):
            reason = refused[i]
            rejected[reason] = rejected.get(reason, 0) + 1
        if progress is not None:
            progress(min(b0 + _BLOCK, n), n)
    loop_seconds = time.perf_counter() - t_loop
    if progress is not None:
        progress(n, n)
    t_close = time.perf_counter()
    closed = opened.outputs.close() if opened is not None else None
    outputs_seconds = time.perf_counter() - t_close
    if stages is not None:
        ns["finalize"] = round(outputs_seconds * 1e9)
        stages.update(ns, samples=used)
    col = dict(zip(_COLUMNS, table[:used].T.copy()))
    q = np.column_stack([col.pop("q0"), col.pop("q1"), col.pop("q2")])
    col.update(lev=col["lev"].astype(bool), status=col["status"].astype(np.int32))
    result = dict(col, lesp=lesp[:used], q=q, rejected=rejected, rates_drifting=drifting,
                  input_messages=n, source="JointState" if use_js else "WingKinematics",
                  model_build_seconds=build_seconds, loop_seconds=loop_seconds,
                  outputs_seconds=outputs_seconds, vectorized=vectorized,
                  bag_error=(closed.bag_error or closed.error)
                  if closed is not None and bag else "",
                  rrd_error=(closed.rerun_error or closed.error)
                  if closed is not None and rrd else "")
    return result, est


def _first_harmonic(t, y, omega):
    A = np.column_stack([np.cos(omega * t), np.sin(omega * t), np.ones_like(t)])
    c, *_ = np.linalg.lstsq(A, y, rcond=None)
    return complex(c[0], -c[1])          # y ~ Re(Y e^{i omega t})


#: a cycle is complete (reported in the summary) if no two of its samples, nor its edges and
#: their nearest samples, are more than this many sample intervals (the 90th percentile) apart
CYCLE_GAP = 1.5


def summarize(res: dict, est: LoadEstimator) -> dict:
    """Per-cycle first harmonics and means of the complete cycles (every estimate valid, no
    samples missing; the others are counted in ``partial_cycles``), LESP peaks per section,
    LEV-warning intervals."""
    from ullt_ros.estimation.harmonic import dominant_crossings

    t, valid = res["t"], res["status"] == 0
    out = {"samples": int(t.size), "input_messages": res["input_messages"],
           "source": res["source"], "rejected": res["rejected"],
           "rates_drifting": res.get("rates_drifting", {}),
           "valid_samples": int(valid.sum()), "estimator_mode": est.config.mode,
           "wing": est.wing.describe(), "lesp_critical": est.config.lesp_critical,
           "stations": [float(s) for s in est.table.stations], "conventions": CONVENTIONS,
           "cycles": [], "partial_cycles": 0, "lesp_peaks": [], "lev_intervals": []}
    if t.size == 0:
        return out
    out["t_start"], out["t_end"] = float(t[0]), float(t[-1])
    # cycles of the dominant kinematic channel: only complete ones (every estimate in the
    # cycle valid, no gap wider than CYCLE_GAP intervals): a mean over part of a cycle is not a
    # cycle mean (the first cycle after the warm-up was up to 7 % off in C_T). The interval is
    # the 90th percentile: in a bursty stream (pairs microseconds apart) the median is the
    # burst's spacing
    x, tc = dominant_crossings(t, res["q"])
    dt = float(np.percentile(np.diff(t), 90)) if t.size > 1 else 0.0
    for a, b in zip(tc[:-1], tc[1:]):
        inside = (t >= a) & (t < b)
        sel = inside & valid
        if sel.sum() < 8:
            continue
        edges = np.diff(np.concatenate([[a], t[inside], [b]]))
        if not valid[inside].all() or edges.max() > CYCLE_GAP * dt:
            out["partial_cycles"] += 1
            continue
        omega = 2 * math.pi / (b - a)
        ts = t[sel] - a
        ref = _first_harmonic(ts, x[sel], omega)
        row = {"t_start": float(a), "t_end": float(b), "frequency_hz": 1.0 / (b - a),
               "k": omega * est.cbar / (2 * float(np.mean(res["speed"][sel])))}
        for name in ("CL", "CM"):
            z = _first_harmonic(ts, res[name][sel], omega)
            row[f"{name}_amplitude"] = abs(z)
            row[f"{name}_phase_deg"] = math.degrees(np.angle(z / ref)) if ref != 0 else math.nan
            row[f"{name}_mean"] = float(np.mean(res[name][sel]))
        for name in ("CT", "CP"):          # cycle means of the quadratic loads
            if name in res:
                row[f"{name}_mean"] = float(np.mean(res[name][sel]))
        if "CT_mean" in row and "CP_mean" in row:
            row["efficiency"] = row["CT_mean"] / row["CP_mean"] if row["CP_mean"] > 0 \
                else math.nan
        out["cycles"].append(row)
    lv = res["lesp"][valid]
    if lv.size:
        absl = np.abs(lv)
        imax = np.argmax(absl, axis=0)
        tv = t[valid]
        for j, s in enumerate(est.table.stations):
            out["lesp_peaks"].append({"station": float(s), "peak_abs_lesp": float(absl[imax[j], j]),
                                      "t": float(tv[imax[j]]),
                                      "lev": bool(absl[imax[j], j] > est.config.lesp_critical)})
    lev = res["lev"] & valid
    edges = np.flatnonzero(np.diff(np.concatenate([[0], lev.astype(int), [0]])))
    for a, b in zip(edges[0::2], edges[1::2]):
        out["lev_intervals"].append({"t_start": float(t[a]), "t_end": float(t[b - 1]),
                                     "samples": int(b - a)})
    return out


def format_summary(s: dict) -> str:
    lines = [f"ullt_replay: {s['samples']} samples from {s['source']} "
             f"({s['valid_samples']} valid), mode {s['estimator_mode']}, "
             f"{s['wing']['planform']} AR {s['wing']['aspect_ratio']:g}"]
    if s["rejected"]:
        lines.append("  rejected: " + ", ".join(f"{k} {v}" for k, v in s["rejected"].items()))
    drift = s.get("rates_drifting")
    if drift:
        lines.append("  IMPLAUSIBLE with drifting rates: " + ", ".join(
            f"{k} {v} samples" for k, v in drift.items()) + "; " + rates_drift_message(drift))
    if s["cycles"]:
        lines.append(f"  times from the first sample (stamp {s['t_start']:.3f} s); phases relative "
                     f"to the dominant kinematic channel")
        lines.append("  cycle   t_start [s]   f [Hz]      k     |C_L|  ph_L[deg]   |C_M|  ph_M[deg]"
                     "   mean C_T   mean C_P")
        for i, c in enumerate(s["cycles"]):
            lines.append(f"  {i:5d} {c['t_start'] - s['t_start']:13.3f} {c['frequency_hz']:8.4f} "
                         f"{c['k']:6.3f} "
                         f"{c['CL_amplitude']:9.4f} {c['CL_phase_deg']:9.2f} "
                         f"{c['CM_amplitude']:7.4f} {c['CM_phase_deg']:9.2f} "
                         f"{c.get('CT_mean', math.nan):10.5f} {c.get('CP_mean', math.nan):10.5f}")
    else:
        lines.append("  no complete cycle with valid estimates")
    if s.get("partial_cycles"):
        lines.append(f"  {s['partial_cycles']} cycles not reported: not every estimate in them is "
                     f"valid, or samples are missing (warm-up, resync, dropped samples)")
    if s["lesp_peaks"]:
        peaks = s["lesp_peaks"]
        top = max(peaks, key=lambda p: p["peak_abs_lesp"])
        flagged = [p for p in peaks if p["lev"]]
        lines.append(f"  LESP peak {top['peak_abs_lesp']:.4f} at y/s {top['station']:+.3f} "
                     f"(LESP_crit {s['lesp_critical']:g}); {len(flagged)} of {len(peaks)} "
                     f"sections exceed it")
        lines.append("    y/s:   " + " ".join(f"{p['station']:+.2f}" for p in peaks))
        lines.append("    |LESP|:" + " ".join(f"{p['peak_abs_lesp']:5.3f}" for p in peaks))
    if s["lev_intervals"]:
        lines.append(f"  LEV warning in {len(s['lev_intervals'])} intervals:")
        for iv in s["lev_intervals"][:20]:
            a, b = iv["t_start"] - s["t_start"], iv["t_end"] - s["t_start"]
            lines.append(f"    {a:.3f} .. {b:.3f} s ({iv['samples']} samples)")
        if len(s["lev_intervals"]) > 20:
            lines.append(f"    ... {len(s['lev_intervals']) - 20} more")
    else:
        lines.append("  no LEV warning")
    return "\n".join(lines)


def build_parser():
    p = _Parser(prog="ullt_replay", description=__doc__.split("\n\n")[0])
    p.add_argument("bag", help="rosbag2 bag folder or .mcap file")
    p.add_argument("--params-file", help="loads_node parameter YAML (geometry, flow, model)")
    p.add_argument("-o", "--output-dir", help="output folder (default: <bag>_replay)")
    p.add_argument("--mode", choices=MODES, help="estimator mode")
    p.add_argument("--lesp-critical", type=_positive("--lesp-critical"))
    p.add_argument("--default-speed", type=_positive("--default-speed"),
                   help="U [m/s] for samples without one")
    source = p.add_mutually_exclusive_group()
    source.add_argument("--topic", help="WingKinematics topic (default: every one in the bag)")
    source.add_argument("--joint-states-topic", help="use this JointState topic instead")
    p.add_argument("--start", type=float, help="skip samples before this time [s from the first]")
    p.add_argument("--end", type=float, help="stop after this time [s from the first]")
    p.add_argument("--no-rrd", action="store_true", help="do not write replay.rrd")
    p.add_argument("--no-bag", action="store_true", help="do not write the loads bag")
    p.add_argument("--no-figures", action="store_true",
                   help="do not write the PNG figures and cycles.csv")
    p.add_argument("--reindex", action="store_true",
                   help="first write the metadata.yaml of a bag whose recorder was killed "
                        "(as ros2 bag reindex does), then replay it")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    return p


def _progress(i, n):
    if sys.stderr.isatty():
        w = 30
        f = i / n if n else 1.0
        sys.stderr.write(f"\r  [{'#' * int(w * f):<{w}}] {i}/{n} samples")
        if i >= n:
            sys.stderr.write("\n")
        sys.stderr.flush()


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        values = _params_from_file(args.params_file)
    except (OSError, ValueError, yaml.YAMLError) as exc:
        print(f"ullt_replay: error: parameter file: {exc}", file=sys.stderr)
        return 2
    if args.start is not None and args.end is not None and args.start > args.end:
        print(f"ullt_replay: error: --start {args.start:g} is after --end {args.end:g}",
              file=sys.stderr)
        return 2
    if args.mode:
        values["estimator_mode"] = args.mode
    if args.lesp_critical:
        values["lesp_critical"] = args.lesp_critical
    if args.default_speed:
        values["default_speed"] = args.default_speed
    bad = [m for m in (P.validate(k, v) for k, v in values.items()) if m]
    if bad:
        print(f"ullt_replay: error: {'; '.join(bad)}", file=sys.stderr)
        return 2
    if args.reindex:
        try:
            print(f"ullt_replay: wrote {reindex(args.bag)}", file=sys.stderr)
        except (BagReadError, OSError, ValueError) as exc:
            print(f"ullt_replay: error: reindex: {exc}", file=sys.stderr)
            return 2
    try:
        contents = read_bag(args.bag, types=(KINEMATICS_TYPE, JOINT_STATE_TYPE))
        records, problems = contents.records, contents.problems
    except BagReadError as exc:
        print(f"ullt_replay: error: {exc}", file=sys.stderr)
        return 2
    for prob in problems:
        print(f"ullt_replay: error: {prob}; analysing what was read", file=sys.stderr)
    for topic, type_name, option in ((args.topic, KINEMATICS_TYPE, "--topic"),
                                     (args.joint_states_topic, JOINT_STATE_TYPE,
                                      "--joint-states-topic")):
        if topic is None:                              # (no pass over the records then)
            continue
        there = sorted({r.topic for r in records if r.type_name == type_name})
        if topic not in there:                         # not silently the other input type
            print(f"ullt_replay: error: {option} {topic}: no {type_name} messages on it "
                  f"(its topics in the bag: {', '.join(there) or 'none'})", file=sys.stderr)
            return 2
    out_dir = args.output_dir or (str(Path(args.bag)).rstrip("/") + "_replay")
    os.makedirs(out_dir, exist_ok=True)            # (also with --no-bag --no-rrd --no-figures)
    t_start = time.perf_counter()
    res, est = replay(records, values, start=args.start, end=args.end,
                      kinematics_topic=args.topic, joint_states_topic=args.joint_states_topic,
                      out_dir=out_dir, rrd=not args.no_rrd, bag=not args.no_bag,
                      progress=_progress)
    elapsed = time.perf_counter() - t_start
    s = summarize(res, est)
    s["replay_seconds"] = elapsed
    s["model_build_seconds"] = res["model_build_seconds"]
    loop = res["loop_seconds"]
    s["samples_per_second"] = s["samples"] / loop if loop > 0 else math.nan
    s["vectorized_samples"] = res["vectorized"]
    s["read_problems"] = problems
    s["output_dir"] = out_dir
    if res["bag_error"]:
        print(f"ullt_replay: error: {res['bag_error']}", file=sys.stderr)
    if res["rrd_error"]:
        print(f"ullt_replay: error: replay.rrd: {res['rrd_error']}", file=sys.stderr)
    s["figures"] = [] if args.no_figures or not s["samples"] else \
        [str(p) for p in write_figures(res, s, out_dir)]
    with open(Path(out_dir) / "summary.json", "w") as f:
        json.dump(s, f, indent=1)
    if args.json:
        print(json.dumps(s))
    else:
        print(format_summary(s))
        print(f"  {s['samples']} samples at {s['samples_per_second']:.0f}/s "
              f"(+ {s['model_build_seconds']:.2f} s model build); outputs in {out_dir}")
        for f in s["figures"]:
            print(f"  figure: {f}")
    if not records:
        print("ullt_replay: error: no WingKinematics or JointState messages read",
              file=sys.stderr)
        return 1
    if not s["samples"]:
        print("ullt_replay: error: no sample was used (the time window, the topic, or every "
              "sample rejected)", file=sys.stderr)
        return 1
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
