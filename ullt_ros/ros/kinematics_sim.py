"""``kinematics_sim``: publishes prescribed wing kinematics (ullt_msgs/WingKinematics and
optionally sensor_msgs/JointState) at up to 5 kHz, stamped on its own timeline
t = t0 + n / rate (t0 = the node clock at start; /clock with use_sim_time).

Motions (parameter ``motion``): heave | pitch | flap (sinusoids), flapping (multi-harmonic:
flap + pitch with a phase lead, plus ``harmonic_amplitudes`` of the flap), sweep (the
sinusoid of ``sweep_motion`` with the frequency swept to ``sweep_to_frequency``).
Frequency from ``frequency`` [Hz], or from ``reduced_frequency`` k with ``chord`` and
``speed`` when frequency is 0. Samples are sent in small bursts from a timer so the average
rate is exact; ``duration`` > 0 stops after that many seconds of samples and exits.
"""
from __future__ import annotations

import math
import time

from builtin_interfaces.msg import Time as TimeMsg
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from rclpy.qos_overriding_options import QoSOverridingOptions
from sensor_msgs.msg import JointState
from ullt_msgs.msg import WingKinematics

from ullt_ros.core.kinematics import Harmonic, Kinematics, reduced_to_hz
from ullt_ros.ros import params as P
from ullt_ros.ros.declare import declare_table, print_help_and_exit
from ullt_ros.ros.spin import quiet_at_shutdown, spin_node


def kinematics_msg(stamp_ns: int, q, rates=None, accels=None, *, frame_id: str = "wing",
                   speed: float = math.nan, pivot: float = math.nan) -> WingKinematics:
    """The WingKinematics message of one sample: ``q`` = (heave [m], pitch [rad], flap [rad])
    at ``stamp_ns`` [ns]; ``rates`` [m/s, rad/s] and ``accels`` [m/s^2, rad/s^2] in the same
    order, None: not given (NaN); ``speed`` [m/s] and ``pivot`` NaN: the node's defaults."""
    nan3 = (math.nan,) * 3
    m = WingKinematics()
    m.header.stamp = TimeMsg(sec=int(stamp_ns // 1_000_000_000),
                             nanosec=int(stamp_ns % 1_000_000_000))
    m.header.frame_id = frame_id
    m.freestream_speed = float(speed)
    m.heave, m.pitch, m.flap = (float(x) for x in q)
    m.heave_rate, m.pitch_rate, m.flap_rate = (float(x) for x in
                                               (nan3 if rates is None else rates))
    m.heave_accel, m.pitch_accel, m.flap_accel = (float(x) for x in
                                                  (nan3 if accels is None else accels))
    m.pitch_pivot = float(pivot)
    return m


def kinematics_from(values: dict) -> Kinematics:
    """The motion described by the simulator's parameters."""
    f = values["frequency"] or reduced_to_hz(values["reduced_frequency"], values["speed"],
                                             values["chord"])
    ha, pa, fa = values["heave_amplitude"], values["pitch_amplitude"], values["flap_amplitude"]
    motion = values["motion"]
    if motion == "sweep":
        base = kinematics_from(dict(values, motion=values["sweep_motion"]))
        return Kinematics(base.frequency, base.harmonics, values["sweep_to_frequency"],
                          values["sweep_time"])
    if motion == "heave":
        return Kinematics.sinusoid(f, heave=ha)
    if motion == "pitch":
        return Kinematics.sinusoid(f, pitch=pa)
    if motion == "flap":
        return Kinematics.sinusoid(f, flap=fa)
    harmonics = [Harmonic(1, heave=ha, pitch=pa, flap=fa, pitch_phase=values["pitch_phase"])]
    for n, a in enumerate(values["harmonic_amplitudes"], start=2):
        if a:
            harmonics.append(Harmonic(n, flap=a * fa))
    return Kinematics(f, tuple(harmonics))


class KinematicsSim(Node):
    def __init__(self, **kwargs):
        super().__init__("kinematics_sim", **kwargs)
        v = declare_table(self, P.SIM_PARAMS)
        self.values = v
        self.kin = kinematics_from(v)
        qos = QoSOverridingOptions.with_default_policies()
        self.pub = self.create_publisher(WingKinematics, v["topic"], qos_profile_sensor_data,
                                         qos_overriding_options=qos)
        self.js_pub = None
        if v["publish_joint_states"]:
            self.js_pub = self.create_publisher(JointState, "joint_states", qos_profile_sensor_data,
                                                qos_overriding_options=QoSOverridingOptions
                                                .with_default_policies())
        self.n = 0
        self.t0 = None          # node-clock seconds at start
        self.wall0 = None
        self.done = False
        self.create_timer(v["burst_period"], quiet_at_shutdown(self, self._tick))
        self.get_logger().info(
            f"{v['motion']} at {self.kin.frequency:.4g} Hz, {v['rate']:g} samples/s")

    def _tick(self):
        now = self.get_clock().now().nanoseconds * 1e-9
        if self.t0 is None:
            if self.wall0 is None:
                self.wall0 = time.monotonic()
            if (self.pub.get_subscription_count() < self.values["wait_for_subscribers"]
                    and time.monotonic() - self.wall0 < 20.0):
                return
            self.t0 = now
            self.t0_ns = self.get_clock().now().nanoseconds
        rate, dur = self.values["rate"], self.values["duration"]
        due = int((now - self.t0) * rate) + 1
        if dur > 0:
            due = min(due, int(round(dur * rate)))
        while self.n < due:
            self._send(self.n / rate)
            self.n += 1
        if dur > 0 and self.n >= int(round(dur * rate)):
            self.done = True

    def _send(self, t):
        q, qd, qdd = self.kin.sample(t)
        v = self.values
        given = v["include_rates"]
        m = kinematics_msg(self.t0_ns + round(t * 1e9), q,       # exact ns timeline
                           qd if given else None, qdd if given else None,
                           frame_id=v["frame_id"], speed=v["speed"], pivot=v["pitch_pivot"])
        self.pub.publish(m)
        if self.js_pub is not None:
            js = JointState()
            js.header = m.header
            js.name = list(v["joint_names"])
            js.position = list(q)
            js.velocity = list(qd) if v["include_rates"] else []
            self.js_pub.publish(js)


def main(args=None) -> None:
    print_help_and_exit(args, P.SIM_PARAMS, "kinematics_sim", __doc__.split("\n\n")[0])
    spin_node(KinematicsSim, args)


if __name__ == "__main__":
    main()
