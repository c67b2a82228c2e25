"""``loads_node``: unsteady wing loads and LEV warnings from streamed kinematics (ROS 2 Jazzy).

Subscribes ``~/kinematics`` (ullt_msgs/WingKinematics; sensor-data QoS, overridable with the
standard ``qos_overrides.<topic>.subscription.*`` parameters) and optionally a
sensor_msgs/JointState topic; publishes ``~/loads`` (ullt_msgs/WingLoads), ``~/wrench``
(geometry_msgs/WrenchStamped in the wing frame, x forward, y left, z up: force.z = lift,
torque.y = -(nose-up pitching moment)), ``~/lev_warning`` (std_msgs/Bool, on change and
periodically) and ``/diagnostics``. All timing comes from message stamps.

A thin adapter over ``ullt_ros.estimator``; parameters are defined in ``ullt_ros.params``.
"""
from __future__ import annotations

import dataclasses
import math
import threading
import time
from collections import Counter, deque

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import WrenchStamped
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                SetParametersResult)
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import QoSProfile, qos_profile_sensor_data
from rclpy.qos_overriding_options import QoSOverridingOptions
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool
from ullt_msgs.msg import WingKinematics, WingLoads

from . import params as P
from .estimator import LoadEstimator, RejectedSample, Status

_FLOW = ("density", "default_speed", "min_speed", "lesp_critical")


def stamp_to_sec(stamp) -> float:
    return stamp.sec + stamp.nanosec * 1e-9


def _descriptor(p: P.Param) -> ParameterDescriptor:
    d = ParameterDescriptor(description=p.description, read_only=p.read_only)
    if p.choices:
        d.additional_constraints = "one of: " + ", ".join(p.choices)
    if p.lo is not None:
        if isinstance(p.default, int) and not isinstance(p.default, bool):
            d.integer_range = [IntegerRange(from_value=int(p.lo), to_value=int(p.hi), step=1)]
        else:
            d.floating_point_range = [FloatingPointRange(from_value=float(p.lo),
                                                         to_value=float(p.hi), step=0.0)]
    return d


class LoadsNode(Node):
    """The ROS adapter: messages -> ``LoadEstimator.update`` -> messages."""

    def __init__(self, **kwargs):
        super().__init__("loads_node", **kwargs)
        for p in P.PARAMS:
            self.declare_parameter(p.name, p.default, _descriptor(p))
        self._values = {p.name: self.get_parameter(p.name).value for p in P.PARAMS}
        bad = [m for m in (P.validate(n, v) for n, v in self._values.items()) if m]
        if bad:
            raise ValueError("; ".join(bad))
        self.add_on_set_parameters_callback(self._validate_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)

        self._lock = threading.Lock()
        self._estimator: LoadEstimator | None = None
        self._rebuilding = False
        self._rebuild_again = False
        self._build_error = ""
        self.counts = Counter()
        self._latency = deque(maxlen=4096)
        self._stamps = deque(maxlen=4096)
        self._last_est = None
        self._lev_state = None
        self._warn_last = {}

        self.loads_pub = self.create_publisher(WingLoads, "~/loads", 10)
        self.wrench_pub = self.create_publisher(WrenchStamped, "~/wrench", 10)
        self.lev_pub = self.create_publisher(Bool, "~/lev_warning", 10)
        self.diag_pub = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        qos_over = QoSOverridingOptions.with_default_policies()
        self.create_subscription(WingKinematics, "~/kinematics", self._on_kinematics,
                                 qos_profile_sensor_data, qos_overriding_options=qos_over)
        js = self._values["joint_states_topic"]
        if js:
            self.create_subscription(JointState, js, self._on_joint_state,
                                     qos_profile_sensor_data,
                                     qos_overriding_options=QoSOverridingOptions
                                     .with_default_policies())
        self._lev_timer = self.create_timer(self._values["lev_warning_period"], self._lev_tick)
        self._diag_timer = self.create_timer(self._values["diagnostics_period"], self._diag_tick)
        self._diag_t0 = time.monotonic()
        self._diag_n0 = 0
        self._build_estimator(blocking=True)
        self.get_logger().info(
            f"ready: {self._values['planform']} wing, span {self._values['span']:g} m, "
            f"chord {self._values['chord']:g} m, {self._values['estimator_mode']} mode, "
            f"{self._values['n_stations']} stations")

    # -- parameters ---------------------------------------------------------------------
    def _validate_parameters(self, changes) -> SetParametersResult:
        for p in changes:
            why = P.validate(p.name, p.value)
            if why:
                return SetParametersResult(successful=False, reason=why)
        return SetParametersResult(successful=True)

    def _apply_parameters(self, changes) -> None:
        rebuild = False
        for p in changes:
            self._values[p.name] = p.value
            spec = P.BY_NAME.get(p.name)
            rebuild |= bool(spec and spec.rebuild)
        if rebuild:
            self._build_estimator(blocking=False)
        else:
            with self._lock:
                est = self._estimator
                if est is not None:
                    est.config = dataclasses.replace(
                        est.config, density=float(self._values["density"]),
                        speed=float(self._values["default_speed"]),
                        min_speed=max(float(self._values["min_speed"]), 1e-12),
                        lesp_critical=float(self._values["lesp_critical"]))
        for name, timer in (("lev_warning_period", "_lev_timer"),
                            ("diagnostics_period", "_diag_timer")):
            if any(p.name == name for p in changes):
                self.destroy_timer(getattr(self, timer))
                cb = self._lev_tick if timer == "_lev_timer" else self._diag_tick
                setattr(self, timer, self.create_timer(self._values[name], cb))

    def _build_estimator(self, blocking: bool) -> None:
        """Build the transfer table (and fit) off the executor thread; samples arriving
        meanwhile are answered with STATUS_MODEL_REBUILDING."""
        with self._lock:
            if self._rebuilding:
                self._rebuild_again = True
                return
            self._rebuilding = True
            self._estimator = None if not blocking else self._estimator
        values = dict(self._values)

        def work():
            while True:
                try:
                    est = LoadEstimator(P.estimator_config(values))
                    err = ""
                except Exception as exc:          # keep running; report in diagnostics
                    est, err = None, f"model build failed: {exc}"
                with self._lock:
                    if self._rebuild_again:
                        self._rebuild_again = False
                        values.clear()
                        values.update(self._values)
                        continue
                    self._estimator = est
                    self._build_error = err
                    self._rebuilding = False
                    self.counts["model_builds"] += 1
                if err:
                    self.get_logger().error(err)
                return

        if blocking:
            work()
        else:
            threading.Thread(target=work, name="ullt_model_build", daemon=True).start()

    # -- input ----------------------------------------------------------------------------
    def _warn(self, reason: str, message: str) -> None:
        now = time.monotonic()
        if now - self._warn_last.get(reason, -math.inf) >= self._values["warn_throttle"]:
            self._warn_last[reason] = now
            n = self.counts[f"rejected_{reason}"]
            self.get_logger().warning(f"rejected sample ({reason}, {n} so far): {message}")

    def _reject(self, reason: str, message: str) -> None:
        self.counts["rejected"] += 1
        self.counts[f"rejected_{reason}"] += 1
        self._warn(reason, message)

    def _on_kinematics(self, msg: WingKinematics) -> None:
        t_in = time.perf_counter()
        self.counts["received"] += 1
        rates = (msg.heave_rate, msg.pitch_rate, msg.flap_rate)
        accels = (msg.heave_accel, msg.pitch_accel, msg.flap_accel)
        self._process(msg.header, msg.heave, msg.pitch, msg.flap, msg.freestream_speed,
                      msg.pitch_pivot, rates, accels, t_in)

    def _on_joint_state(self, msg: JointState) -> None:
        t_in = time.perf_counter()
        self.counts["received"] += 1
        n = len(msg.name)
        if len(msg.position) != n or (len(msg.velocity) not in (0, n)):
            self._reject("bad_lengths", f"JointState with {n} names, {len(msg.position)} "
                         f"positions, {len(msg.velocity)} velocities")
            return
        index = {name: i for i, name in enumerate(msg.name)}
        pos, vel = [], []
        for key in ("heave_joint", "pitch_joint", "flap_joint"):
            i = index.get(self._values[key])
            pos.append(msg.position[i] if i is not None else 0.0)
            vel.append(msg.velocity[i] if (i is not None and msg.velocity) else math.nan)
        if all(index.get(self._values[k]) is None
               for k in ("heave_joint", "pitch_joint", "flap_joint")):
            self._reject("no_joints", f"none of the mapped joints in JointState {list(msg.name)}")
            return
        self._process(msg.header, pos[0], pos[1], pos[2], math.nan, math.nan, tuple(vel),
                      None, t_in)

    def _process(self, header, heave, pitch, flap, speed, pivot, rates, accels, t_in) -> None:
        with self._lock:
            est = self._estimator
        t = stamp_to_sec(header.stamp)
        if est is None:
            self.counts["unanswered_rebuilding"] += 1
            self._publish_invalid(header, Status.MODEL_REBUILDING)
            return
        cfg_pivot = est.config.pivot
        if pivot == pivot and abs(pivot - cfg_pivot) > 1e-9:
            if est.wing.planform != "rectangular" or not (0.0 <= pivot <= 1.0):
                self._reject("pivot", f"sample pitch_pivot {pivot:g} differs from the model's "
                             f"{cfg_pivot:g} (set the pitch_pivot parameter)")
                return
            # same motion about the model's pivot: heave of that point (uniform chord)
            heave = heave + pitch * est.wing.mean_chord * (pivot - cfg_pivot)
        try:
            e = est.update(t, heave, pitch, flap, speed=speed, rates=rates, accels=accels)
        except RejectedSample as exc:
            self._reject(exc.reason, str(exc))
            return
        self._stamps.append(t)
        self._publish(header, e, est)
        self._latency.append(time.perf_counter() - t_in)

    # -- output ---------------------------------------------------------------------------
    def _frame(self, header) -> str:
        return header.frame_id or self._values["frame_id"]

    def _publish_invalid(self, header, status) -> None:
        m = WingLoads()
        m.header.stamp = header.stamp
        m.header.frame_id = self._frame(header)
        nan = math.nan
        m.lift_coefficient = m.moment_coefficient = m.lift = m.pitching_moment = nan
        m.reduced_frequency = nan
        m.freestream_speed = nan
        m.lesp_critical = float(self._values["lesp_critical"])
        m.moment_reference = float(self._values["moment_reference"])
        m.estimator_mode = self._values["estimator_mode"]
        m.status = int(status)
        m.valid = False
        self.loads_pub.publish(m)
        self.counts["published_invalid"] += 1

    def _publish(self, header, e, est) -> None:
        cfg = est.config
        m = WingLoads()
        m.header.stamp = header.stamp
        m.header.frame_id = frame = self._frame(header)
        m.lift_coefficient = e.CL
        m.moment_coefficient = e.CM
        m.lift = e.lift
        m.pitching_moment = e.moment
        m.moment_reference = cfg.xm
        m.freestream_speed = e.speed
        m.reduced_frequency = e.k
        m.span_stations = est.table.stations
        m.cl = e.cl
        m.cm = e.cm
        m.lesp = e.lesp
        if e.lesp_amplitude is not None:
            m.lesp_amplitude = e.lesp_amplitude
        m.lesp_critical = cfg.lesp_critical
        m.lev_flags = e.lev_flags.tolist()
        m.lev_warning = e.lev_warning
        m.estimator_mode = cfg.mode
        m.status = int(e.status)
        m.valid = e.valid
        self.loads_pub.publish(m)
        self.counts["published"] += 1
        self._last_est = e
        if e.valid:
            w = WrenchStamped()
            w.header.stamp = header.stamp
            w.header.frame_id = frame
            w.wrench.force.z = e.lift
            w.wrench.torque.y = -e.moment
            self.wrench_pub.publish(w)
            if e.lev_warning != self._lev_state:
                self._lev_state = e.lev_warning
                self.lev_pub.publish(Bool(data=e.lev_warning))

    def _lev_tick(self) -> None:
        if self._lev_state is not None:
            self.lev_pub.publish(Bool(data=self._lev_state))

    def _diag_tick(self) -> None:
        now = time.monotonic()
        n = self.counts["received"]
        rate = (n - self._diag_n0) / max(now - self._diag_t0, 1e-9)
        self._diag_t0, self._diag_n0 = now, n
        lat = np.array(self._latency) * 1e3
        with self._lock:
            est, err, rebuilding = self._estimator, self._build_error, self._rebuilding
        e = self._last_est
        gaps = 0
        if len(self._stamps) > 8:
            dt = np.diff(np.array(self._stamps))
            gaps = int(np.sum(dt > 1.5 * np.median(dt)))
        st = DiagnosticStatus(name=f"{self.get_name()}: ULLT load estimator",
                              hardware_id=self.get_fully_qualified_name())
        if err:
            st.level, st.message = DiagnosticStatus.ERROR, err
        elif rebuilding:
            st.level, st.message = DiagnosticStatus.WARN, "rebuilding model"
        elif e is None or not e.valid:
            st.level = DiagnosticStatus.WARN
            st.message = "no valid estimate yet" if e is None else \
                f"estimate not valid: {Status(e.status)!r}"
        elif self.counts["rejected"]:
            st.level, st.message = DiagnosticStatus.WARN, "valid; some samples rejected"
        else:
            st.level, st.message = DiagnosticStatus.OK, "valid"
        kv = {
            "input_rate_hz": f"{rate:.1f}",
            "latency_p50_ms": f"{np.percentile(lat, 50):.3f}" if lat.size else "nan",
            "latency_p99_ms": f"{np.percentile(lat, 99):.3f}" if lat.size else "nan",
            "stamp_gaps": str(gaps),
            "estimator_mode": self._values["estimator_mode"],
            "estimator_status": str(int(e.status)) if e is not None else "none",
            "reduced_frequency": f"{e.k:.5g}" if e is not None else "nan",
            "locked": str(bool(est is not None and est.locked)),
        }
        if est is not None and est.model is not None:
            kv["state_space_fit_error"] = f"{est.model.fit_error:.3g}"
        for key in sorted(self.counts):
            kv[key] = str(self.counts[key])
        st.values = [KeyValue(key=k, value=v) for k, v in kv.items()]
        arr = DiagnosticArray(status=[st])
        arr.header.stamp = self.get_clock().now().to_msg()
        self.diag_pub.publish(arr)


def main(args=None) -> None:
    rclpy.init(args=args)
    node = None
    try:
        node = LoadsNode()
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
