"""``loads_node``'s /diagnostics status, built by a pure function from a snapshot of its
state over the last diagnostics window (no ROS import: a test calls it directly).

Levels are those of diagnostic_msgs/DiagnosticStatus: OK 0, WARN 1, ERROR 2, STALE 3. The
status describes the last window only, so it clears when the cause is gone:

* ERROR: the model could not be built, the recording failed, the estimator raised on a sample,
  or input arrived in the window but no valid estimate was published (other than while
  warming up or rebuilding);
* WARN: samples were rejected or undecodable, or skipped because the node could not keep up
  with its input, in the window, the estimate is not valid
  (warming up, rebuilding, unlocked ...), the positions drift from the integral of the given
  rates, more than one publisher feeds the input, or ``use_sim_time`` is on and no /clock
  has arrived;
* STALE: no input in the window;
* OK otherwise.
"""
from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass, field

import numpy as np

__all__ = ["Window", "build_status", "rates_drift_message", "OK", "WARN", "ERROR", "STALE"]

OK, WARN, ERROR, STALE = 0, 1, 2, 3

#: status bits that are expected on the way to a valid estimate (not an error)
_TRANSIENT = 1 | 16 | 32          # WARMING_UP, MODEL_REBUILDING, RESYNC


@dataclass
class Window:
    """What happened since the previous diagnostics message, and the node's current state."""
    seconds: float
    counts: Counter                       # totals since start
    previous: Counter                     # totals at the previous message
    last_status: int | None               # status bits of the last estimate (None: none yet)
    mode: str
    locked: bool
    k: float = float("nan")
    build_error: str = ""
    rebuilding: bool = False
    latencies_ms: np.ndarray = field(default_factory=lambda: np.empty(0))
    stamp_gaps: int = 0
    publishers: dict = field(default_factory=dict)      # input topic -> publisher count
    waiting_for_clock: bool = False
    recording: str = ""                   # bag path ('' = off)
    recording_error: str = ""
    recorded: int = 0
    rerun_frames: int | None = None
    rerun_dropped: int = 0
    fit_error: float | None = None
    source: str | None = None             # frame_id of the source in use (None: all merged)
    input_busy: float = 0.0               # share of the last shedding window the callback took
    input_kept: float = 1.0               # share of the input samples processed (1: all)
    rates_drifting: tuple = ()            # channels whose given rates disagree (estimator)


def rates_drift_message(channels) -> str:
    """What the node says of given rates that its positions do not integrate to."""
    names = " and ".join(channels) + (" rates" if len(channels) > 1 else " rate")
    return (f"the positions drift from the integral of the given {names}: in other units, "
            "of the wrong sign or scale, biased or shifted in time? The estimates are "
            "IMPLAUSIBLE while they do (set use_input_rates false, or send no rates, to have "
            "them estimated from the positions)")


#: samples behind the track in one window, as a share of those received, that tell of two
#: interleaved sources (a single source reordered by the network stays far below)
INTERLEAVED_SHARE = 0.1


def build_status(w: Window) -> tuple[int, str, dict[str, str]]:
    """(level, message, key/values) of one diagnostics message."""
    d = {k: w.counts[k] - w.previous[k] for k in w.counts}
    received = d.get("received", 0)
    valid = d.get("published", 0) - d.get("published_invalid_values", 0)
    rejected = {k[len("rejected_"):]: v for k, v in sorted(d.items())
                if k.startswith("rejected_") and v}
    problems: list[tuple[int, str]] = []
    if w.build_error:
        problems.append((ERROR, w.build_error))
    if w.recording_error:
        problems.append((ERROR, f"recording: {w.recording_error}"))
    if received and not valid and not w.rebuilding \
            and not (w.last_status or 0) & _TRANSIENT:
        problems.append((ERROR, f"{received} samples in {w.seconds:.1f} s but no valid "
                         f"estimate (status {w.last_status})"))
    if d.get("rejected_estimator_error"):          # an exception: answered MODEL_REBUILDING,
        problems.append((ERROR, f"the estimator failed on {d['rejected_estimator_error']} "
                         "samples (see the log)"))       # but no rebuild will mend it
    if w.rebuilding:
        problems.append((WARN, "rebuilding the model"))
    if d.get("skipped_overload"):
        problems.append((WARN, f"over capacity: {d['skipped_overload']} samples skipped "
                         "(recorded, not answered)"))
    if rejected:
        problems.append((WARN, "rejected " + ", ".join(f"{k} {v}" for k, v in rejected.items())))
    if received and w.last_status:
        problems.append((WARN, f"estimate not valid (status {w.last_status})"))
    drift = w.rates_drifting if received else ()    # (the last sample's: only with input)
    if drift:
        problems.append((WARN, rates_drift_message(drift)))
    many = {t: n for t, n in w.publishers.items() if n > 1}
    if many:
        use = ("their samples are merged (input_sources all)" if w.source is None else
               f"only the first source's samples are used (frame_id '{w.source}')")
        problems.append((WARN, "; ".join(f"{n} publishers on {t}: {use}"
                                         for t, n in many.items())))
    behind = d.get("rejected_out_of_order", 0) + d.get("rejected_repeated_stamp", 0)
    if received and behind >= max(5, INTERLEAVED_SHARE * received):
        problems.append((WARN, f"{behind} of {received} samples stamped behind the track: "
                         "two sources interleave? (the first one's are used)"))
    if w.waiting_for_clock:
        problems.append((WARN, "use_sim_time is set but no /clock received: recorded log "
                         "times are the message stamps"))
    if problems:
        level = max(p[0] for p in problems)
        message = "; ".join(p[1] for p in problems)
    elif not received:
        level, message = STALE, "no input in the last window"
    else:
        level, message = OK, "valid"
    lat = w.latencies_ms
    p50, p99 = np.percentile(lat, (50, 99)) if lat.size else (math.nan, math.nan)
    kv = {
        "input_rate_hz": f"{received / max(w.seconds, 1e-9):.1f}",
        "valid_in_window": str(valid),
        "latency_p50_ms": f"{p50:.3f}",                # ("nan" without samples)
        "latency_p99_ms": f"{p99:.3f}",
        "stamp_gaps": str(w.stamp_gaps),
        "estimator_mode": w.mode,
        "estimator_status": "none" if w.last_status is None else str(w.last_status),
        "reduced_frequency": f"{w.k:.5g}",
        "locked": str(w.locked),
        "source_frame_id": "(all merged)" if w.source is None else w.source,
        "input_busy": f"{w.input_busy:.2f}",
        "input_kept": f"{w.input_kept:.3f}",
        "rates_drifting": ",".join(drift) or "none",
    }
    for topic, n in w.publishers.items():
        kv[f"publishers {topic}"] = str(n)
    if w.fit_error is not None:
        kv["state_space_fit_error"] = f"{w.fit_error:.3g}"
    if w.rerun_frames is not None:
        kv["rerun_frames"] = str(w.rerun_frames)
        kv["rerun_dropped_frames"] = str(w.rerun_dropped)
    if w.recording or w.recording_error:
        kv["recording"] = w.recording_error or w.recording
        kv["recorded_messages"] = str(w.recorded)
    for key in sorted(w.counts):
        kv[key] = str(w.counts[key])
    return level, message, kv
