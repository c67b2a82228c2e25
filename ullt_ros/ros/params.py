"""Node parameters: names, defaults, ranges and descriptions in one place, no ROS import.

``PARAMS`` is ``loads_node``'s table, ``SIM_PARAMS`` ``kinematics_sim``'s; both nodes declare
theirs with descriptors through ``ros.declare``. ``estimator_config`` turns a {name: value}
mapping into the wing and ``EstimatorConfig`` the core needs.
"""
from __future__ import annotations

import array
import math
from dataclasses import dataclass, fields, replace

import numpy as np

from ullt_ros.core.conventions import LESP_CRITICAL_PAPER
from ullt_ros.core.geometry import PLANFORMS, Wing
from ullt_ros.core.kinematics import MOTIONS
from ullt_ros.estimation.estimator import MODES, EstimatorConfig
from ullt_ros.estimation.source import POLICIES as SOURCE_POLICIES, RELEASE_AFTER
from ullt_ros.pipeline import WrenchFrame

_CFG = {f.name: f.default for f in fields(EstimatorConfig)}
_BOUNDS = ("max_heave_chords", "max_heave_spans", "max_pitch", "max_flap", "max_heave_rate",
           "max_pitch_rate", "max_reduced_frequency", "max_speed")


@dataclass(frozen=True)
class Param:
    name: str
    default: object
    description: str
    lo: float | None = None          # numeric range (inclusive)
    hi: float | None = None
    choices: tuple = ()
    rebuild: bool = False            # a change rebuilds the transfer table / model
    read_only: bool = False


PARAMS = (
    # wing geometry (rebuilds the model)
    Param("planform", "rectangular", "wing planform: rectangular | elliptic | tapered | "
          "samples (chord_samples from root to tip)", choices=PLANFORMS + ("samples",),
          rebuild=True),
    Param("span", 0.3, "full span b = 2s [m]", 1e-4, 1e3, rebuild=True),
    Param("chord", 0.1, "mean chord cbar [m] (rectangular: the chord)", 1e-5, 1e2,
          rebuild=True),
    Param("taper", 0.5, "tip/root chord ratio (tapered planform)", 0.01, 1.0, rebuild=True),
    Param("chord_samples", [0.1, 0.1], "chord distribution at equally spaced stations from "
          "root to tip (planform samples; scaled to the mean chord 'chord', span kept)",
          rebuild=True),
    Param("pitch_pivot", 0.25, "pitch axis x_p, chord fraction from the leading edge "
          "(default when a sample carries NaN)", 0.0, 1.0, rebuild=True),
    Param("moment_reference", 0.5, "moment reference x_m, chord fraction from the leading edge",
          0.0, 1.0, rebuild=True),
    Param("n_stations", 32, "number of span stations (cosine spaced)", 1, 256, rebuild=True),
    Param("estimator_mode", "harmonic", "harmonic (periodic flapping, exact per harmonic) | "
          "state_space (causal, any motion)", choices=MODES, rebuild=True),
    Param("n_harmonics", 3, "harmonic mode: harmonics fitted", 1, 16, rebuild=True),
    Param("window_cycles", 2.0, "harmonic mode: fit window [cycles]", 1.0, 20.0, rebuild=True),
    Param("k_max", 4.0, "highest reduced frequency of the transfer table", 0.1, 20.0,
          rebuild=True),
    # flow (take effect at the next sample)
    Param("density", 1000.0, "fluid density rho [kg/m^3]", 1e-3, 2e4),
    Param("default_speed", 0.1, "freestream speed U [m/s] when a sample carries none",
          1e-4, 1e3),
    Param("min_speed", 1e-3, "below this U [m/s] estimates are flagged SPEED_TOO_LOW", 0.0, 1e3),
    Param("lesp_critical", LESP_CRITICAL_PAPER, "critical LESP for the LEV flags", 1e-4, 10.0),
    Param("lesp_limited_suction", False, "thrust with the leading-edge suction above "
          "lesp_critical not realised (LEV); the loss is reported in thrust_loss_coefficient"),
    Param("use_input_rates", True, "use the rates and accelerations the input carries; false: "
          "estimate them from the positions (a simulator whose velocities are not the "
          "derivative of its positions: /diagnostics rates_drifting)"),
    # plausibility bounds (docs/estimation.md section 4): samples outside are rejected as
    # implausible; defaults are EstimatorConfig's
    Param("max_heave_chords", _CFG["max_heave_chords"], "|heave| bound in mean chords (the "
          "larger of this and max_heave_spans applies)", 0.1, 1e4, rebuild=True),
    Param("max_heave_spans", _CFG["max_heave_spans"], "|heave| bound in spans", 0.01, 1e3,
          rebuild=True),
    Param("max_pitch", _CFG["max_pitch"], "|pitch| bound [rad]", 1e-3, math.pi, rebuild=True),
    Param("max_flap", _CFG["max_flap"], "|flap| bound [rad]", 1e-3, math.pi, rebuild=True),
    Param("max_heave_rate", _CFG["max_heave_rate"], "|heave rate| bound, in U (also the flap "
          "tip's speed)", 0.01, 1e3, rebuild=True),
    Param("max_pitch_rate", _CFG["max_pitch_rate"], "|pitch rate| bound, in 2U/cbar (reduced "
          "pitch rate)", 0.01, 1e3, rebuild=True),
    Param("max_reduced_frequency", _CFG["max_reduced_frequency"], "accelerations are bounded "
          "by the rate bound x this x 2U/cbar", 0.01, 1e3, rebuild=True),
    Param("max_speed", _CFG["max_speed"], "freestream speed bound U [m/s]", 1e-3, 1e4,
          rebuild=True),
    Param("max_gap", 0.0, "stamp jump [s] beyond which the estimator resynchronises (0 = "
          "adaptive, from the stamp intervals seen)", 0.0, 3600.0, rebuild=True),
    # interfaces
    Param("frame_id", "wing", "frame of the outputs when the input header has none"),
    Param("wrench_frame_id", "", "frame of ~/wrench ('' = the loads' frame); body axes "
          "x forward, y left, z up (REP 103)"),
    Param("wrench_reference", [0.0, 0.0, 0.0], "point [m] about which ~/wrench gives the "
          "moment, relative to the wing's moment reference (x_m on the root chord), in the "
          "wrench frame"),
    Param("joint_states_topic", "", "sensor_msgs/JointState input topic ('' = off)",
          read_only=True),
    Param("input_sources", "first", "first: only the first source's samples are used "
          "(told by header frame_id; another frame is rejected as other_source until it "
          f"has been rejected for {RELEASE_AFTER:g} s with no sample of the first in between) | "
          "all: samples of every frame are used",
          choices=SOURCE_POLICIES),
    Param("heave_joint", "heave", "JointState name of the heave joint [m]"),
    Param("pitch_joint", "pitch", "JointState name of the pitch joint [rad]"),
    Param("flap_joint", "flap", "JointState name of the flap joint [rad]"),
    Param("lev_warning_period", 1.0, "republish ~/lev_warning at this period [s] (also on "
          "change)", 0.01, 3600.0),
    Param("diagnostics_period", 1.0, "period of /diagnostics [s]", 0.05, 3600.0),
    Param("max_behind", 3.0, "seconds the sample callback may stay saturated (slower than "
          "its input) before samples are skipped: recorded, counted as skipped_overload, not "
          "answered", 0.05, 3600.0),
    Param("warn_throttle", 2.0, "minimum seconds between repeated input warnings", 0.0, 3600.0),
    # recording and visualisation (set at start-up)
    Param("record", False, "record the kinematics received and everything published to a "
          "rosbag2 MCAP bag folder", read_only=True),
    Param("record_path", "", "bag folder ('' = ullt_bag_<date>_<time> in the working "
          "directory); must not exist or be empty", read_only=True),
    Param("rerun_mode", "off", "Rerun: off | spawn (start a viewer) | connect (rerun_address) "
          "| save (rerun_path .rrd)", choices=("off", "spawn", "connect", "save"),
          read_only=True),
    Param("rerun_address", "", "gRPC address for rerun_mode connect ('' = the default "
          "local viewer)", read_only=True),
    Param("rerun_path", "ullt_loads.rrd", "recording file for rerun_mode save",
          read_only=True),
    Param("rerun_rate", 10.0, "Rerun logging rate [Hz of sample time]", 0.1, 1000.0,
          read_only=True),
    Param("rerun_footer", False, "rerun_mode save: end the .rrd with Rerun's footer (its chunk "
          "index, for random access): kept in memory until the file closes, about 1 kB per "
          "chunk, 0.11 MB/min at 1 kHz; off, memory stays flat for any run length and "
          "'rerun rrd optimize' adds the footer afterwards", read_only=True),
    Param("profile", False, "per-stage timings of the sample callback in /diagnostics "
          "(profile_<stage>_us, mean per sample over the window)", read_only=True),
)

#: (read at start: all read-only, so that a change is refused rather than ignored)
SIM_PARAMS = tuple(replace(p, read_only=True) for p in (
    Param("motion", "heave", "heave | pitch | flap (sinusoids) | flapping (flap + pitch with "
          "a phase lead, plus harmonics) | sweep", choices=MOTIONS),
    Param("sweep_motion", "heave", "the sinusoid swept (motion sweep)",
          choices=("heave", "pitch", "flap")),
    Param("rate", 1000.0, "samples per second", 1.0, 5000.0),
    Param("duration", 0.0, "seconds of samples, 0 = forever", 0.0, 1e7),
    Param("frequency", 0.0, "fundamental [Hz]; 0: from reduced_frequency", 0.0, 1e3),
    Param("reduced_frequency", 0.4, "k = omega c/(2U)", 0.0, 50.0),
    Param("chord", 0.1, "mean chord [m] for k", 1e-5, 1e2),
    Param("speed", 0.1, "freestream U [m/s] sent and used for k", 1e-4, 1e3),
    Param("heave_amplitude", 0.05, "[m]", -1e3, 1e3),
    Param("pitch_amplitude", 0.0, "[rad]", -10.0, 10.0),
    Param("flap_amplitude", 0.0, "[rad]", -10.0, 10.0),
    Param("pitch_phase", math.pi / 2, "pitch phase lead [rad] (flapping)", -100.0, 100.0),
    Param("harmonic_amplitudes", [0.0], "flapping: flap harmonics 2, 3, ... as fractions of "
          "flap_amplitude"),
    Param("sweep_to_frequency", 0.0, "[Hz]", 0.0, 1e3),
    Param("sweep_time", 10.0, "[s]", 1e-3, 1e7),
    Param("pitch_pivot", math.nan, "sent in each sample; NaN = node default"),
    Param("include_rates", True, "send rates and accelerations (else NaN)"),
    Param("publish_joint_states", False, "also publish sensor_msgs/JointState on joint_states"),
    Param("joint_names", ["heave", "pitch", "flap"], "JointState names of heave, pitch, flap"),
    Param("frame_id", "wing", "header frame"),
    Param("topic", "/loads_node/kinematics", "WingKinematics topic (default: loads_node's "
          "input)", read_only=True),
    Param("burst_period", 0.002, "timer period [s]", 1e-4, 1.0),
    Param("wait_for_subscribers", 0, "start only when this many subscribers matched (or after "
          "20 s)", 0, 1000),
))

BY_NAME = {p.name: p for p in PARAMS}


def defaults(table=PARAMS) -> dict:
    return {p.name: p.default for p in table}


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def validate(name: str, value, table=PARAMS) -> str | None:
    """Why ``value`` is refused for ``name`` (one line), or None if it is acceptable; names
    not in ``table`` are accepted (they are not this table's)."""
    p = next((q for q in table if q.name == name), None)
    if p is None:
        return None
    d = p.default
    if isinstance(value, array.array):   # (a double array set through the parameter service)
        value = value.tolist()
    if isinstance(d, bool):
        if not isinstance(value, bool):
            return f"{name} must be true or false, not {value!r}"
    elif _is_number(d):
        if not _is_number(value):
            return f"{name} must be a number, not {value!r}"
        if isinstance(d, int) and not float(value).is_integer():
            return f"{name} must be a whole number, not {value!r}"
        if not math.isfinite(value) and not (isinstance(d, float) and math.isnan(d)):
            return f"{name} must be finite, not {value!r}"
    elif isinstance(d, str):
        if not isinstance(value, str):
            return f"{name} must be a string, not {value!r}"
    elif isinstance(d, list):
        if not isinstance(value, (list, tuple)) or not all(
                isinstance(x, type(d[0])) or (_is_number(x) and _is_number(d[0]))
                for x in value):
            return f"{name} must be a list like {d!r}, not {value!r}"
    if p.choices and value not in p.choices:
        return f"{name} must be one of {', '.join(p.choices)}, not {value!r}"
    if p.lo is not None and not (p.lo <= value <= p.hi):
        return f"{name} must be in [{p.lo:g}, {p.hi:g}], not {value!r}"
    if name == "chord_samples":
        c = np.asarray(value, dtype=float)
        if c.size < 2 or not np.all(np.isfinite(c)) or np.any(c[:-1] <= 0) or c[-1] < 0:
            return "chord_samples needs >= 2 finite chords, positive except possibly the tip"
    if name == "wrench_reference":
        if len(value) != 3 or not all(math.isfinite(float(x)) for x in value):
            return "wrench_reference must be 3 finite numbers [x, y, z] in m"
    return None


def coerce(name: str, value, table=PARAMS):
    """``value`` in the type of the parameter's default (integers for doubles)."""
    p = next((q for q in table if q.name == name), None)
    if p is not None and isinstance(p.default, float) and _is_number(value):
        return float(value)
    if p is not None and isinstance(p.default, list) and p.default \
            and isinstance(p.default[0], float):
        return [float(x) for x in value]
    return value


def help_text(table, node: str) -> str:
    """The parameter table as ``--help`` prints it."""
    lines = [f"{node} parameters (set with --ros-args -p name:=value or --params-file FILE):"]
    for p in table:
        rng = f" [{p.lo:g}, {p.hi:g}]" if p.lo is not None else ""
        ch = f" ({' | '.join(p.choices)})" if p.choices else ""
        ro = " (start-up only)" if p.read_only else ""
        lines.append(f"  {p.name} = {p.default!r}{rng}{ch}{ro}\n      {p.description}")
    return "\n".join(lines)


def build_wing(values: dict) -> Wing:
    span, chord = float(values["span"]), float(values["chord"])
    kind = values["planform"]
    if kind != "samples":
        return Wing.from_planform(kind, span / chord, chord, float(values["taper"]))
    # chord samples from root to tip, rescaled to the mean chord; the span is kept
    c = np.asarray(values["chord_samples"], dtype=float)
    y = np.linspace(0.0, span / 2, c.size)
    raw = Wing.from_chord_samples(y, c)
    return Wing.from_chord_samples(y, c * (chord / raw.mean_chord))


def wrench_frame(values: dict) -> WrenchFrame:
    """Where ~/wrench is given, from the parameters."""
    x, y, z = (float(v) for v in values["wrench_reference"])
    return WrenchFrame(values["wrench_frame_id"], (x, y, z))


def flow_settings(values: dict) -> dict:
    """The ``EstimatorConfig`` fields of the flow parameters (applied without a rebuild)."""
    return dict(density=float(values["density"]), speed=float(values["default_speed"]),
                min_speed=max(float(values["min_speed"]), 1e-12),
                lesp_critical=float(values["lesp_critical"]),
                lesp_limited_suction=bool(values["lesp_limited_suction"]),
                use_input_rates=bool(values["use_input_rates"]))


def estimator_config(values: dict) -> EstimatorConfig:
    bounds: dict = {k: float(values[k]) for k in _BOUNDS}
    return EstimatorConfig(
        build_wing(values), pivot=float(values["pitch_pivot"]),
        xm=float(values["moment_reference"]),
        n_stations=int(values["n_stations"]), mode=values["estimator_mode"],
        n_harmonics=int(values["n_harmonics"]), window_cycles=float(values["window_cycles"]),
        k_max=float(values["k_max"]), **flow_settings(values), **bounds,
        max_gap=float(values["max_gap"]) or None)
