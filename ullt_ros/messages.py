"""Conversions between ROS messages and the estimator, shared by ``loads_node`` and replay.

Input readers work on any object with the message's attributes (rclpy messages, or
messages decoded by mcap_ros2 from a bag).
"""
from __future__ import annotations

import math

from .estimator import LoadEstimate, LoadEstimator, RejectedSample

__all__ = ["stamp_to_sec", "stamp_to_ns", "kinematics_sample", "joint_state_sample",
           "fill_loads", "fill_invalid_loads", "KINEMATICS_TYPE", "JOINT_STATE_TYPE",
           "LOADS_TYPE"]

KINEMATICS_TYPE = "ullt_msgs/msg/WingKinematics"
JOINT_STATE_TYPE = "sensor_msgs/msg/JointState"
LOADS_TYPE = "ullt_msgs/msg/WingLoads"


def stamp_to_sec(stamp) -> float:
    return stamp.sec + stamp.nanosec * 1e-9


def stamp_to_ns(stamp) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def kinematics_sample(msg) -> dict:
    """Keyword arguments of ``LoadEstimator.update`` from a WingKinematics message."""
    return dict(t=stamp_to_sec(msg.header.stamp), heave=msg.heave, pitch=msg.pitch,
                flap=msg.flap, speed=msg.freestream_speed,
                rates=(msg.heave_rate, msg.pitch_rate, msg.flap_rate),
                accels=(msg.heave_accel, msg.pitch_accel, msg.flap_accel),
                pivot=msg.pitch_pivot)


def joint_state_sample(msg, joints: tuple[str, str, str]) -> dict:
    """``update`` arguments from a JointState with the (heave, pitch, flap) joint names;
    unmapped joints are zero, velocities (if present) are the rates."""
    n = len(msg.name)
    if len(msg.position) != n or len(msg.velocity) not in (0, n):
        raise RejectedSample("bad_lengths", f"JointState with {n} names, {len(msg.position)} "
                             f"positions, {len(msg.velocity)} velocities")
    index = {name: i for i, name in enumerate(msg.name)}
    found = [index.get(j) for j in joints]
    if all(i is None for i in found):
        raise RejectedSample("no_joints", f"none of the joints {list(joints)} in {list(msg.name)}")
    pos = tuple(float(msg.position[i]) if i is not None else 0.0 for i in found)
    if len(msg.velocity):
        vel = tuple(float(msg.velocity[i]) if i is not None else 0.0 for i in found)
    else:
        vel = (math.nan, math.nan, math.nan)
    return dict(t=stamp_to_sec(msg.header.stamp), heave=pos[0], pitch=pos[1], flap=pos[2],
                speed=None, rates=vel, accels=None)


def fill_loads(m, e: LoadEstimate, est: LoadEstimator):
    """Fill a ullt_msgs/WingLoads ``m`` (header set by the caller) from an estimate."""
    cfg = est.config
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
    return m


def fill_invalid_loads(m, status: int, mode: str, lesp_critical: float, xm: float):
    """A WingLoads that answers a sample without any value (e.g. while the model builds)."""
    nan = math.nan
    m.lift_coefficient = m.moment_coefficient = m.lift = m.pitching_moment = nan
    m.reduced_frequency = m.freestream_speed = nan
    m.lesp_critical = float(lesp_critical)
    m.moment_reference = float(xm)
    m.estimator_mode = mode
    m.status = int(status)
    m.valid = False
    return m
