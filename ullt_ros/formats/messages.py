"""Conversions between the ROS messages and the estimation layer, shared by ``loads_node``
and replay (no ROS import).

Input readers work on any object with the message's attributes (rclpy messages, or
``cdr.Kinematics``) and return a ``Sample``; outputs are serialized bytes, published raw and
recorded as they are.
"""
from __future__ import annotations

import math
import operator

import numpy as np

from ullt_ros.estimation.estimator import LoadEstimate, ModelInfo
from ullt_ros.estimation.sample import NS_PER_S, RejectedSample, Sample, stamp_ns
from ullt_ros.estimation.block import ESTIMATE_SPANS, EstimateBlock, SampleBlock
from ullt_ros.formats.cdr import (LOADS_ARRAYS, LOADS_SCALARS, decode_kinematics_block,
                                  decode_kinematics_fields, encode_loads, encode_loads_block,
                                  encode_model)

__all__ = ["kinematics_sample", "kinematics_sample_cdr", "kinematics_block_cdr",
           "joint_state_sample", "loads_bytes", "loads_block_bytes", "invalid_loads_bytes",
           "model_bytes", "MODE_CODES", "KINEMATICS_TYPE", "JOINT_STATE_TYPE", "LOADS_TYPE",
           "MODEL_TYPE", "WRENCH_TYPE", "BOOL_TYPE",
           "DIAGNOSTICS_TYPE"]

KINEMATICS_TYPE = "ullt_msgs/msg/WingKinematics"
JOINT_STATE_TYPE = "sensor_msgs/msg/JointState"
LOADS_TYPE = "ullt_msgs/msg/WingLoads"
MODEL_TYPE = "ullt_msgs/msg/WingModel"
WRENCH_TYPE = "geometry_msgs/msg/WrenchStamped"
BOOL_TYPE = "std_msgs/msg/Bool"
DIAGNOSTICS_TYPE = "diagnostic_msgs/msg/DiagnosticArray"

#: WingLoads / WingModel MODE_* constants of the estimator modes
MODE_CODES = {"harmonic": 0, "state_space": 1}


def kinematics_sample(msg) -> Sample:
    """The ``Sample`` of a WingKinematics message (NaN speed, rates, pivot: not given)."""
    st = msg.header.stamp
    return Sample(stamp_ns(st.sec, st.nanosec), msg.heave, msg.pitch, msg.flap,
                  msg.freestream_speed, (msg.heave_rate, msg.pitch_rate, msg.flap_rate),
                  (msg.heave_accel, msg.pitch_accel, msg.flap_accel), msg.pitch_pivot,
                  msg.header.frame_id)


def kinematics_sample_cdr(data: bytes) -> Sample:
    """``kinematics_sample(decode_kinematics(data))`` of serialized WingKinematics bytes,
    without the message objects (the node's and replay's decoder)."""
    sec, nsec, frame, (speed, heave, pitch, flap, hr, pr, fr, ha, pa, fa,
                       pivot) = decode_kinematics_fields(data)
    return Sample(stamp_ns(sec, nsec), heave, pitch, flap, speed, (hr, pr, fr), (ha, pa, fa),
                  pivot, frame)


def kinematics_block_cdr(datas: list) -> tuple[SampleBlock, np.ndarray] | None:
    """``kinematics_sample_cdr`` of many serialized WingKinematics at once: (the block of
    the samples, the mask of the messages in it: False for a stamp whose nanosec is not below
    1e9, refused as ``bad_stamp``). None unless every message has the first one's length,
    encapsulation and frame_id (then decode them one by one)."""
    got = decode_kinematics_block(datas) if datas else None
    if got is None:
        return None
    sec, nanosec, frame, v = got
    ok = nanosec < NS_PER_S
    v = v[ok]
    block = SampleBlock(sec[ok] * NS_PER_S + nanosec[ok], v[:, 1].copy(), v[:, 2].copy(),
                        v[:, 3].copy(), v[:, 0].copy(), v[:, 4:7].copy(), v[:, 7:10].copy(),
                        v[:, 10].copy(), frame)
    return block, ok


def joint_state_sample(msg, joints: tuple[str, str, str]) -> Sample:
    """The ``Sample`` of a JointState with the (heave, pitch, flap) joint names.

    An empty name means "no such joint" (zero); a configured name that the message does not
    hold is refused with the names it does hold. Velocities, when present, are the rates."""
    n = len(msg.name)
    if len(msg.position) != n or len(msg.velocity) not in (0, n):
        raise RejectedSample("bad_lengths", f"JointState with {n} names, {len(msg.position)} "
                             f"positions, {len(msg.velocity)} velocities")
    index = {name: i for i, name in enumerate(msg.name)}
    missing = [j for j in joints if j and j not in index]
    if missing:
        raise RejectedSample("missing_joints", f"JointState has no joint {missing} "
                             f"(it holds {list(msg.name)}); set heave_joint, pitch_joint, "
                             f"flap_joint (or '' for none)")
    found = [index[j] if j else None for j in joints]
    pos = tuple(float(msg.position[i]) if i is not None else 0.0 for i in found)
    if len(msg.velocity):
        vel = tuple(float(msg.velocity[i]) if i is not None else 0.0 for i in found)
    else:
        vel = (math.nan, math.nan, math.nan)
    st = msg.header.stamp
    return Sample(stamp_ns(st.sec, st.nanosec), pos[0], pos[1], pos[2], None,
                  (vel[0], vel[1], vel[2]), None, None, msg.header.frame_id)


def _split(ns: int) -> tuple[int, int]:
    return divmod(int(ns), NS_PER_S)


#: the ``LoadEstimate`` names of the WingLoads scalars (``LOADS_SCALARS``) and arrays
#: (``LOADS_ARRAYS``), in message order: one place for both encoders
_ESTIMATE_OF_SCALAR = ("CL", "CM", "CT", "CS", "CT_loss", "CP", "lift", "moment", "thrust",
                       "power", "speed", "k")
_ESTIMATE_OF_ARRAY = ESTIMATE_SPANS
_scalars_of = operator.attrgetter(*_ESTIMATE_OF_SCALAR)
_arrays_of = operator.attrgetter(*_ESTIMATE_OF_ARRAY)


def loads_bytes(e: LoadEstimate, frame_id: str) -> bytes:
    """Serialized ullt_msgs/WingLoads of an estimate (stamped with its sample's stamp)."""
    sec, nsec = _split(e.stamp_ns)
    assert e.info is not None, "an estimate of a LoadEstimator carries its ModelInfo"
    cl, cm, lesp, ct, cs, amp = _arrays_of(e)                   # (None: an empty array)
    arrays = (cl, cm, lesp, () if ct is None else ct, () if cs is None else cs,
              () if amp is None else amp)
    return encode_loads(sec, nsec, frame_id, mode=MODE_CODES[e.info.mode],
                        scalars=_scalars_of(e), arrays=arrays, lev_flags=e.lev_flags,
                        lev_warning=e.lev_warning, status=int(e.status), valid=e.valid)


def loads_block_bytes(b: EstimateBlock, frame_id: str, mode: str):
    """The WingLoads of the accepted rows of ``b``: (rows, the messages back to back, the
    size of each) per run of rows of one message layout (a valid harmonic estimate carries
    its LESP amplitude, the others an empty one); each message is what ``loads_bytes`` of the
    row's estimate gives."""
    rows = np.flatnonzero(b.accepted)
    if not rows.size:
        return
    amp = b.has_amplitude[rows]
    cuts = np.flatnonzero(amp[1:] != amp[:-1]) + 1
    code = MODE_CODES[mode]
    for r in np.split(rows, cuts):
        arrays = [b.spans[k][r] for k in _ESTIMATE_OF_ARRAY]
        if not b.has_amplitude[r[0]]:
            arrays[-1] = arrays[-1][:, :0]
        data, size = encode_loads_block(
            b.stamp_ns[r], frame_id, mode=code,
            scalars=np.column_stack([b.scalars[k][r] for k in _ESTIMATE_OF_SCALAR]),
            arrays=arrays, lev_flags=b.lev_flags[r], lev_warning=b.lev_warning[r],
            status=b.status[r], valid=b.status[r] == 0)
        yield r, data, size


def invalid_loads_bytes(stamp: int, frame_id: str, status: int, mode: str) -> bytes:
    """A WingLoads that answers a sample stamped ``stamp`` [ns] without any value (e.g. while
    the model builds)."""
    sec, nsec = _split(stamp)
    return encode_loads(sec, nsec, frame_id, mode=MODE_CODES[mode],
                        scalars=(math.nan,) * len(LOADS_SCALARS),
                        arrays=((),) * len(LOADS_ARRAYS), lev_flags=(), lev_warning=False,
                        status=int(status), valid=False)


def model_bytes(info: ModelInfo, stamp: int, frame_id: str) -> bytes:
    """Serialized ullt_msgs/WingModel of an estimator's ``ModelInfo``."""
    sec, nsec = _split(stamp)
    return encode_model(sec, nsec, frame_id, mode=MODE_CODES[info.mode], planform=info.planform,
                        scalars=(info.span, info.mean_chord, info.aspect_ratio, info.area,
                                 info.density, info.xm, info.pivot, info.lesp_critical),
                        stations=np.asarray(info.stations), chords=np.asarray(info.chords))
