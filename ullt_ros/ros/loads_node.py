"""``loads_node``: unsteady wing loads and LEV warnings from streamed kinematics (ROS 2 Jazzy).

Subscribes ``~/kinematics`` (ullt_msgs/WingKinematics; best-effort sensor QoS with depth 100,
overridable with ``qos_overrides.<topic>.subscription.*``) and optionally a
sensor_msgs/JointState topic; publishes ``~/loads`` (ullt_msgs/WingLoads), ``~/model``
(ullt_msgs/WingModel, latched), ``~/wrench`` (geometry_msgs/WrenchStamped: thrust, lift and
the moments in body axes x forward, y left, z up), ``~/lev_warning`` (std_msgs/Bool, latched,
on change) and ``/diagnostics``. All timing comes from message stamps. With ``record`` it
writes a rosbag2 MCAP bag of the kinematics received and everything it publishes; with
``rerun_mode`` it streams spanwise plots and full-rate time series to Rerun. Both are written
by an output process (``formats.outputs``) fed through shared memory: the callback only copies
bytes, and drops (and counts) them rather than wait. Files are finalized on Ctrl-C / SIGTERM
(the .rrd without Rerun's footer unless ``rerun_footer``: its index would grow in memory).

A thin adapter: parameters are ``ros.params.PARAMS``, the estimator lives in a
``ros.model.ModelHolder``, each sample goes through ``pipeline.LoadsPipeline`` and
/diagnostics comes from ``ros.diagnostics.build_status``.
"""
from __future__ import annotations

import math
import struct
import sys
import time
from collections import Counter, deque

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import WrenchStamped
from rclpy.node import Node
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy)
from rclpy.qos_overriding_options import QoSOverridingOptions
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool
from ullt_msgs.msg import WingKinematics, WingLoads, WingModel

from ullt_ros.estimation.estimator import LoadEstimator
from ullt_ros.estimation.outputs import Status
from ullt_ros.estimation.sample import RejectedSample, Sample
from ullt_ros.estimation.shedding import LoadShedder
from ullt_ros.estimation.source import SourceLock
from ullt_ros.formats.cdr import header_stamp
from ullt_ros.formats.outputs import BAG, RERUN, Outputs, RerunConfig, StageTimes
from ullt_ros.formats.messages import (BOOL_TYPE, DIAGNOSTICS_TYPE, JOINT_STATE_TYPE,
                                       KINEMATICS_TYPE, LOADS_TYPE, MODEL_TYPE, WRENCH_TYPE,
                                       invalid_loads_bytes, joint_state_sample,
                                       kinematics_sample_cdr, model_bytes)
from ullt_ros.pipeline import LoadsPipeline
from ullt_ros.ros import diagnostics as D
from ullt_ros.ros import params as P
from ullt_ros.ros.declare import declare_table, print_help_and_exit
from ullt_ros.ros.model import ModelHolder
from ullt_ros.ros.spin import or_at_shutdown, quiet_at_shutdown, spin_node

#: default input QoS: best effort like sensor data, with a history deep enough for 1 kHz
#: bursts on a loaded machine (rclpy's qos_profile_sensor_data keeps 5)
INPUT_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                       reliability=ReliabilityPolicy.BEST_EFFORT,
                       durability=DurabilityPolicy.VOLATILE)
#: latched state topics (~/model, ~/lev_warning)
LATCHED_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)


#: s between checks of whether ~/loads and ~/wrench have a matched subscription
SUBSCRIBER_CHECK = 0.05


class LoadsNode(Node):
    """The ROS adapter: message bytes -> ``Sample`` -> ``LoadsPipeline`` -> message bytes."""

    def __init__(self, **kwargs):
        super().__init__("loads_node", **kwargs)
        self._values = declare_table(self, P.PARAMS)
        self.add_post_set_parameters_callback(self._apply_parameters)
        self.counts: Counter = Counter()
        self._diag_prev: Counter = Counter()
        self._latency: deque = deque(maxlen=4096)
        self._stamps: deque = deque(maxlen=4096)
        self._last_status: int | None = None
        self._lev_state: bool | None = None
        self._warn_last: dict = {}
        self._pipeline: LoadsPipeline | None = None
        self._last_k = math.nan
        self._source = SourceLock(self._values["input_sources"])
        self._shed = LoadShedder(max_behind=self._values["max_behind"])
        self._sim_checked, self._sim_active = -math.inf, False

        # the answers' history depth and reliability can be overridden (qos_overrides.*)
        self.loads_pub = self.create_publisher(
            WingLoads, "~/loads", 10,
            qos_overriding_options=QoSOverridingOptions.with_default_policies())
        self.model_pub = self.create_publisher(WingModel, "~/model", LATCHED_QOS)
        self.wrench_pub = self.create_publisher(
            WrenchStamped, "~/wrench", 10,
            qos_overriding_options=QoSOverridingOptions.with_default_policies())
        self.lev_pub = self.create_publisher(Bool, "~/lev_warning", LATCHED_QOS)
        # the per-sample answers skip the middleware while nobody subscribes (_is_listened):
        # key -> [last check (monotonic s), matched]
        self._listened: dict[str, list] = {"loads": [-math.inf, True],
                                           "wrench": [-math.inf, True]}
        self.diag_pub = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        qos = QoSOverridingOptions.with_default_policies()
        # raw subscriptions: the bytes are recorded as received and decoded once here
        self.kin_sub = self.create_subscription(WingKinematics, "~/kinematics",
                                                quiet_at_shutdown(self, self._on_kinematics),
                                                INPUT_QOS, raw=True, qos_overriding_options=qos)
        self.js_sub = None
        if self._values["joint_states_topic"]:
            self.js_sub = self.create_subscription(
                JointState, self._values["joint_states_topic"],
                quiet_at_shutdown(self, self._on_joint_state), INPUT_QOS, raw=True,
                qos_overriding_options=QoSOverridingOptions.with_default_policies())
        self._lev_timer = self._timer("lev_warning_period", self._lev_tick)
        self._diag_timer = self._timer("diagnostics_period", self._diag_tick)
        self._diag_t0 = time.monotonic()
        self._output_state()
        self._model_msg: bytes | None = None
        self.model = ModelHolder(self._model_changed)
        self.model.rebuild(self._values, blocking=True)
        if self.model.current() is None:           # refused: no bag or .rrd is started
            raise RuntimeError(self.model.error or "model build failed")
        try:
            self._open_outputs()
            if self._model_msg is not None:        # the latched model published meanwhile
                self._record("model", self._model_msg)
        except BaseException:       # stopped (SIGTERM shuts the context down under the build)
            try:                    # or failed while they opened: the files are finalized
                self._close_outputs()
            except BaseException as exc:    # (the build's own error is the one raised)
                print(f"[loads_node] outputs: not closed: {type(exc).__name__}: {exc}",
                      file=sys.stderr, flush=True)
            raise
        v = self._values
        self.get_logger().info(
            f"ready: {v['planform']} wing, span {v['span']:g} m, chord {v['chord']:g} m, "
            f"{v['estimator_mode']} mode, {v['n_stations']} stations")

    # -- outputs: recording and Rerun, in an output process (formats.outputs) ---------------
    def _output_state(self) -> None:
        """The topics and the (empty) routes of the outputs, before they are opened."""
        v = self._values
        self.topics = {
            "kinematics": self.resolve_topic_name("~/kinematics"),
            "joint_states": self.resolve_topic_name(v["joint_states_topic"])
            if v["joint_states_topic"] else "",
            "loads": self.resolve_topic_name("~/loads"),
            "model": self.resolve_topic_name("~/model"),
            "wrench": self.resolve_topic_name("~/wrench"),
            "lev": self.resolve_topic_name("~/lev_warning"),
            "diagnostics": "/diagnostics",
        }
        self.outputs: Outputs | None = None
        self._routes: dict[str, tuple[int, int]] = {}      # key -> (ring topic id, flags)
        self._out_logged: set = set()
        self._bag_path = (v["record_path"] or time.strftime("ullt_bag_%Y%m%d_%H%M%S")) \
            if v["record"] else ""
        self._out_error = ""
        self._profile = None
        if v["profile"]:
            self._profile = StageTimes()
            self._profile_prev = 0

    def _open_outputs(self) -> None:
        """Start the output process when recording or Rerun is on: every message the node
        records or shows is then one copy into its shared-memory ring (``_record``); the
        bag (MCAP + zstd) and the Rerun stream are written there, never in this process."""
        v = self._values
        rerun = v["rerun_mode"] != "off"
        if not self._bag_path and not rerun:
            return
        try:
            out = Outputs(self._bag_path or None, RerunConfig(
                v["rerun_mode"], v["rerun_path"], v["rerun_address"], v["rerun_rate"],
                footer=v["rerun_footer"])
                if rerun else None)
        except Exception as exc:          # no outputs must not stop the node
            self._out_error = f"cannot start the output process: {type(exc).__name__}: {exc}"
            self.get_logger().error(f"{self._out_error}; loads are still published")
            return
        self.outputs = out
        t = self.topics
        bag = BAG if self._bag_path else 0
        show = RERUN if rerun else 0
        if bag:                   # the inputs' offered QoS: of the publishers known now
            self._route("kinematics", KINEMATICS_TYPE,   # ([] if none is, not a made-up one)
                        self.get_publishers_info_by_topic(t["kinematics"]), bag)
            if t["joint_states"]:
                self._route("joint_states", JOINT_STATE_TYPE,
                            self.get_publishers_info_by_topic(t["joint_states"]), bag)
        for key, type_name, pub, flags in (("loads", LOADS_TYPE, self.loads_pub, bag | show),
                                           ("model", MODEL_TYPE, self.model_pub, bag | show),
                                           ("wrench", WRENCH_TYPE, self.wrench_pub, bag),
                                           ("lev", BOOL_TYPE, self.lev_pub, bag),
                                           ("diagnostics", DIAGNOSTICS_TYPE, self.diag_pub, bag)):
            if flags:
                self._route(key, type_name, pub.qos_profile, flags)
        self._out_timer = self.create_timer(0.1, quiet_at_shutdown(self, self._poll_outputs))

    def _publisher_counts(self, topics) -> dict:
        """{topic: publishers}; {} once the context is shut down (the graph is gone, the last
        /diagnostics is still published and recorded)."""
        return or_at_shutdown(self, {}, lambda: {t: self.count_publishers(t) for t in topics})

    def _timer(self, period_param: str, fn):
        return self.create_timer(self._values[period_param], quiet_at_shutdown(self, fn))

    def _route(self, key: str, type_name: str, qos, flags: int) -> None:
        self._routes[key] = (self.outputs.add_topic(self.topics[key], type_name, qos), flags)

    def _poll_outputs(self) -> None:
        """Commit what is queued, read the output process's status, report its errors once."""
        out = self.outputs
        if out is None:
            return
        out.flush()
        st = out.poll()
        log = self.get_logger()
        if st.ready and "ready" not in self._out_logged:
            self._out_logged.add("ready")
            if self._bag_path and not st.bag_error:
                log.info(f"recording to {st.mcap_path}")
            if st.bag_error:
                self._out_logged.add("bag")
                log.error(f"{st.bag_error}; continuing without recording")
                self._drop_route(BAG)
        if st.bag_error and "bag" not in self._out_logged:
            self._out_logged.add("bag")
            log.error(f"{st.bag_error}; loads are still published")
            self._drop_route(BAG)
        if st.rerun_error and "rerun" not in self._out_logged:
            self._out_logged.add("rerun")
            log.error(f"Rerun {self._values['rerun_mode']} failed: {st.rerun_error}; "
                      f"continuing without it")
            self._drop_route(RERUN)
        if st.error and "process" not in self._out_logged:
            self._out_logged.add("process")
            self._out_error = st.error
            log.error(f"{st.error}; loads are still published")
            self._routes = {}

    def _drop_route(self, flag: int) -> None:
        self._routes = {k: (tid, f & ~flag) for k, (tid, f) in self._routes.items()
                        if f & ~flag}

    def _sim_time(self) -> bool:
        """Whether the node clock is the simulated one (use_sim_time), read from the clock at
        most every 0.1 s (asking rclpy costs µs on every recorded message)."""
        now = time.monotonic()
        if now - self._sim_checked >= 0.1:
            self._sim_checked = now
            self._sim_active = bool(getattr(self.get_clock(), "ros_time_is_active", False))
        return self._sim_active

    def _clock_ns(self) -> int:
        """The node clock [ns]: the system time, or the simulated one (use_sim_time)."""
        if not self._sim_time():
            return time.time_ns()
        return self.get_clock().now().nanoseconds

    def _log_time(self, stamp_ns: int | None) -> int:
        """Log time of a recorded message: the node clock; while a simulated clock has not
        started (use_sim_time without /clock gives 0), the message stamp, or for a message
        without one the newest sample stamp (0 before any): one clock in the bag."""
        now = self._clock_ns()
        if now:
            return now
        if stamp_ns is not None:
            return stamp_ns
        return self._stamps[-1] if self._stamps else 0

    def _record(self, key: str, data: bytes, stamp_ns: int | None = None) -> None:
        """Queue ``data`` for the bag and/or Rerun (a copy; dropped and counted when the
        output process lags, never waited for)."""
        p = self._profile
        route = self._routes.get(key)
        if route is None:
            if p is not None and key in ("kinematics", "joint_states"):
                p.mark = time.perf_counter_ns()
            return
        if p is None:
            self.outputs.write(route[0], data, self._log_time(stamp_ns), route[1])
            return
        t0 = time.perf_counter_ns()
        self.outputs.write(route[0], data, self._log_time(stamp_ns), route[1])
        p.mark = time.perf_counter_ns()
        p.add("record_enqueue" if route[1] & BAG else "rerun_enqueue", p.mark - t0)

    def _publish(self, pub, key: str, data: bytes, stamp_ns: int | None = None) -> None:
        """Publish once-serialized bytes and record the same bytes. ~/loads and ~/wrench
        (volatile) are put on the wire only while a subscription is matched: without one the
        middleware write is skipped (counted as ``unsent_<key>``), the recording is not."""
        p = self._profile
        if p is not None:
            t0 = time.perf_counter_ns()
            if key == "loads" and p.mark:
                p.add("estimate_encode", t0 - p.mark)
                p.mark = 0
        try:                               # (or_at_shutdown inline: once per publish)
            sent = key not in self._listened or self._is_listened(key, pub)
            if sent:
                pub.publish(data)
        except Exception:                  # the context shut down under this callback:
            if self.context.ok():          # unsent, still recorded
                raise
            sent = False
        if not sent:
            self.counts[f"unsent_{key}"] += 1
        if p is not None:
            p.add("publish", time.perf_counter_ns() - t0)
        self._record(key, data, stamp_ns)

    def _is_listened(self, key: str, pub) -> bool:
        """Whether ``pub`` has a matched subscription, asked at most every SUBSCRIBER_CHECK s
        (asking costs more than a publish when the graph is busy): a subscription that comes
        gets its first answer that much later at most, one that goes is noticed then."""
        entry = self._listened[key]
        now = time.monotonic()
        if now - entry[0] >= SUBSCRIBER_CHECK:
            entry[0], entry[1] = now, pub.get_subscription_count() > 0
        return entry[1]

    def _output_counts(self) -> Counter:
        """The counters of /diagnostics with the outputs' (and, with profile, the stages)."""
        c: Counter = Counter(self.counts)
        out = self.outputs
        if out is not None:
            st = out.status
            if self._bag_path:
                c["recording_dropped"] = out.dropped_bag + st.bag_dropped
            c["output_queue_kb"] = out.used_bytes() // 1024
            c["output_process_rss_kb"] = int(st.rss_mb * 1000) if st.rss_mb == st.rss_mb \
                else 0
        p = self._profile
        if p is not None:
            n = self.counts["published"] - self._profile_prev
            self._profile_prev = self.counts["published"]
            lat = list(self._latency)[-n:] if n > 0 else []
            for stage, us in p.take(n, lat).items():
                c[f"profile_{stage}_us"] = round(us, 2)  # type: ignore[assignment]
        return c

    def destroy_node(self):
        """Finalize the bag and the Rerun stream (the output process), then destroy the
        node."""
        self._close_outputs()
        return super().destroy_node()

    def _close_outputs(self) -> None:
        """Finalize the bag and the Rerun stream and stop the output process (if started)."""
        out, self.outputs, self._routes = getattr(self, "outputs", None), None, {}
        if out is not None:
            st = out.close()
            # the context may already be shut down (SIGTERM): no rosout then
            if self._bag_path and not st.bag_error and st.closed:
                print(f"[loads_node] bag closed: {st.recorded} messages in {self._bag_path}",
                      file=sys.stderr, flush=True)
            v = self._values
            if v["rerun_mode"] == "save" and not st.rerun_error and st.closed:
                tail = "" if v["rerun_footer"] else (
                    " (no footer, rerun_footer false: 'rerun rrd optimize IN -o OUT' adds it)")
                print(f"[loads_node] .rrd closed: {st.rerun_frames} samples in "
                      f"{v['rerun_path']}{tail}", file=sys.stderr, flush=True)
            for problem in (st.bag_error, st.rerun_error, st.error):
                if problem:
                    print(f"[loads_node] outputs: {problem}", file=sys.stderr, flush=True)

    # -- parameters and model ----------------------------------------------------------------
    def _apply_parameters(self, changes) -> None:
        changes = [p for p in changes if p.name in P.BY_NAME]      # not qos_overrides etc.
        if not changes or not hasattr(self, "model"):
            return
        for p in changes:
            self._values[p.name] = P.coerce(p.name, p.value)
            if p.name == "input_sources":
                self._source = SourceLock(self._values["input_sources"])
            if p.name == "max_behind":
                self._shed.max_behind = self._values["max_behind"]
        if any(P.BY_NAME[p.name].rebuild for p in changes):
            self._pipeline = None                  # answered MODEL_REBUILDING meanwhile
            self.model.rebuild(self._values, blocking=False)
        else:
            self.model.apply_flow(self._values)
        for name, attr, cb in (("lev_warning_period", "_lev_timer", self._lev_tick),
                               ("diagnostics_period", "_diag_timer", self._diag_tick)):
            if any(p.name == name for p in changes):
                self.destroy_timer(getattr(self, attr))
                setattr(self, attr, self._timer(name, cb))

    def _model_changed(self, est: LoadEstimator | None, error: str) -> None:
        """After a (re)build or a flow change: a new pipeline and the latched ~/model."""
        v = self._values
        if est is None:
            self._pipeline = None
            if error:
                self.get_logger().error(error)
            return
        self._pipeline = LoadsPipeline(est, v["frame_id"], P.wrench_frame(v))
        now = self.get_clock().now().nanoseconds
        self._model_msg = model_bytes(est.info, now, v["frame_id"])
        self._publish(self.model_pub, "model", self._model_msg)

    # -- input ------------------------------------------------------------------------------
    def _throttled(self, key: str, message) -> None:
        """Log the warning ``message()`` unless one of ``key`` was logged within
        ``warn_throttle`` seconds (the text is built only when it is logged)."""
        now = time.monotonic()
        if now - self._warn_last.get(key, -math.inf) >= self._values["warn_throttle"]:
            self._warn_last[key] = now
            self.get_logger().warning(message())

    def _warn(self, reason: str, message: str) -> None:
        self._throttled(reason, lambda: f"rejected sample ({reason}, "
                        f"{self.counts[f'rejected_{reason}']} so far): {message}")

    def _reject(self, reason: str, message: str) -> None:
        self.counts["rejected"] += 1
        self.counts[f"rejected_{reason}"] += 1
        self._warn(reason, message)

    def _on_kinematics(self, data: bytes) -> None:
        self._admit(data, "kinematics", kinematics_sample_cdr)

    def _on_joint_state(self, data: bytes) -> None:
        v = self._values
        joints = (v["heave_joint"], v["pitch_joint"], v["flap_joint"])
        self._admit(data, "joint_states",
                    lambda d: joint_state_sample(deserialize_message(d, JointState), joints))

    def _admit(self, data: bytes, key: str, decode) -> None:
        """Process the sample, or skip it while the callback cannot keep up with its input
        (``LoadShedder``: the executor's queue of events would grow without bound). A
        skipped sample is recorded and counted, never answered."""
        t0 = time.perf_counter()
        shed = self._shed
        try:
            sec, nsec = header_stamp(data)
            lag = (self._clock_ns() - sec * 1_000_000_000 - nsec) * 1e-9
        except struct.error:
            lag = math.nan
        if shed.admit():
            self._on_bytes(data, key, decode, t0)
        else:
            self.counts["received"] += 1
            self.counts["skipped_overload"] += 1
            self._record(key, data)
            self._throttled("overload", lambda: (
                f"the node cannot keep up with its input: processing {100 * shed.kept:.0f} % "
                f"of the samples (the others recorded, not answered; "
                f"{self.counts['skipped_overload']} skipped so far)"))
        shed.done(t0, time.perf_counter(), lag)

    def _on_bytes(self, data: bytes, key: str, decode, t_in: float) -> None:
        self.counts["received"] += 1
        try:
            sample = decode(data)
        except RejectedSample as exc:
            self._record(key, data)
            self._reject(exc.reason, str(exc))
            return
        except (Exception, KeyboardInterrupt) as exc:   # garbage bytes: count, never die
            self._record(key, data)
            if _interrupted(exc):
                # a Ctrl-C that raised (a node embedded in a program of its own; spin_node
                # raises none): the bytes were good, the process is stopping. Recorded, not
                # answered, not a rejection; the interrupt goes on. Inside rclpy's C++
                # deserializer it comes out as a TypeError caused by the KeyboardInterrupt.
                self.counts["unanswered_shutdown"] += 1
                if isinstance(exc, KeyboardInterrupt):
                    raise
                raise KeyboardInterrupt from exc
            self._reject("undecodable", f"{key} message: {type(exc).__name__}: {exc}")
            return
        self._record(key, data, sample.stamp_ns)
        try:
            self._source.check(sample, t_in)
        except RejectedSample as exc:              # another publisher's frame
            self._reject(exc.reason, str(exc))
            return
        self._process(sample, t_in)

    def _process(self, sample: Sample, t_in: float) -> None:
        pipe = self._pipeline
        if pipe is None:
            self.counts["unanswered_rebuilding"] += 1
            self._answer_without_values(sample, Status.MODEL_REBUILDING)
            return
        try:
            out = pipe.process(sample)
        except RejectedSample as exc:
            self._reject(exc.reason, str(exc))
            return
        except Exception as exc:                   # never let the estimator kill the node
            self._reject("estimator_error", f"{type(exc).__name__}: {exc}")
            self._answer_without_values(sample, Status.MODEL_REBUILDING)
            return
        e = out.estimate
        self._stamps.append(e.stamp_ns)
        self._last_status = int(e.status)
        self._last_k = e.k
        self._publish(self.loads_pub, "loads", out.loads, e.stamp_ns)
        self.counts["published"] += 1
        if out.wrench is None:
            self.counts["published_invalid_values"] += 1
        else:
            self._publish(self.wrench_pub, "wrench", out.wrench, e.stamp_ns)
            if e.lev_warning != self._lev_state:
                self._lev_state = e.lev_warning
                self._publish(self.lev_pub, "lev", serialize_message(Bool(data=e.lev_warning)),
                              e.stamp_ns)
        self._latency.append(time.perf_counter() - t_in)

    def _answer_without_values(self, sample: Sample, status: Status) -> None:
        data = invalid_loads_bytes(sample.stamp_ns, sample.frame_id or self._values["frame_id"],
                                   int(status), self._values["estimator_mode"])
        self._publish(self.loads_pub, "loads", data, sample.stamp_ns)
        self._last_status = int(status)
        self.counts["published"] += 1
        self.counts["published_invalid_values"] += 1

    # -- periodic ---------------------------------------------------------------------------
    def _lev_tick(self) -> None:
        if self._lev_state is not None:
            self._publish(self.lev_pub, "lev", serialize_message(Bool(data=self._lev_state)))

    def _diag_tick(self) -> None:
        now = time.monotonic()
        est = self.model.current()
        self.counts["model_builds"] = self.model.builds
        gaps = 0
        if len(self._stamps) > 8:
            dt = np.diff(np.fromiter(self._stamps, np.int64, len(self._stamps)))
            gaps = int(np.sum(dt > 1.5 * np.median(dt)))
        drift = est.rates_drifting if est is not None else ()
        inputs = [self.topics["kinematics"]] + ([self.topics["joint_states"]]
                                                if self.topics["joint_states"] else [])
        out = self.outputs
        window = D.Window(
            seconds=now - self._diag_t0, counts=self._output_counts(), previous=self._diag_prev,
            last_status=self._last_status, mode=self._values["estimator_mode"],
            locked=bool(est is not None and est.locked), k=self._last_k,
            build_error=self.model.error, rebuilding=self.model.rebuilding,
            latencies_ms=np.fromiter(self._latency, float, len(self._latency)) * 1e3,
            stamp_gaps=gaps,
            publishers=self._publisher_counts(inputs),
            waiting_for_clock=self.get_clock().now().nanoseconds == 0,
            recording=self._bag_path,
            recording_error=(out.status.bag_error if out is not None else "")
            or (self._out_error if self._bag_path else ""),
            recorded=out.status.recorded if out is not None else 0,
            rerun_frames=out.status.rerun_frames if out is not None
            and self._values["rerun_mode"] != "off" else None,
            rerun_dropped=out.dropped_rerun if out is not None else 0,
            fit_error=est.model.fit_error if est is not None and est.model is not None
            else None,
            source=None if self._source.policy == "all" else (self._source.frame_id or ""),
            input_busy=self._shed.busy, input_kept=self._shed.kept, rates_drifting=drift)
        self._diag_t0, self._diag_prev = now, Counter(self.counts)
        level, message, kv = D.build_status(window)
        if kv["rates_drifting"] != "none":             # (in the log too)
            self._throttled("rates_drifting", lambda: D.rates_drift_message(drift))
        st = DiagnosticStatus(name=f"{self.get_name()}: ULLT load estimator",
                              hardware_id=self.get_fully_qualified_name(),
                              level=bytes([level]), message=message,
                              values=[KeyValue(key=k, value=v) for k, v in kv.items()])
        arr = DiagnosticArray(status=[st])
        arr.header.stamp = self.get_clock().now().to_msg()
        self._publish(self.diag_pub, "diagnostics", serialize_message(arr))


def _interrupted(exc: BaseException) -> bool:
    """True when ``exc`` is or wraps a KeyboardInterrupt (its ``__cause__``/``__context__``)."""
    seen: set[int] = set()
    e: BaseException | None = exc
    while e is not None and id(e) not in seen:
        if isinstance(e, KeyboardInterrupt):
            return True
        seen.add(id(e))
        e = e.__cause__ or e.__context__
    return False


def main(args=None) -> None:
    print_help_and_exit(args, P.PARAMS, "loads_node", __doc__.split("\n\n")[0])
    spin_node(LoadsNode, args)


if __name__ == "__main__":
    main()
