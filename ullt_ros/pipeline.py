"""The node's path for a sample (no ROS import):

    Sample --LoadEstimator.push--> LoadEstimate --> WingLoads bytes (+ WrenchStamped bytes)

The node publishes and records these bytes. Replay takes the same path a block of samples at a
time (``LoadEstimator.push_block``, ``messages.loads_block_bytes``), which gives the same
estimates and bytes, bit for bit; so a replay of a recorded bag gives bit-identical loads for
the same samples.
"""
from __future__ import annotations

from dataclasses import dataclass


from ullt_ros.estimation.estimator import LoadEstimate, LoadEstimator
from ullt_ros.estimation.sample import NS_PER_S, Sample
from ullt_ros.formats.cdr import encode_wrench
from ullt_ros.formats.messages import loads_bytes

__all__ = ["LoadsPipeline", "Output", "WrenchFrame", "wing_wrench"]


@dataclass(frozen=True)
class WrenchFrame:
    """Where ``~/wrench`` is given: ``frame_id`` ('' = the loads' frame) and the point
    ``reference`` [m] about which the moment is taken, relative to the wing's moment
    reference (x_m on the root chord), in body axes x forward, y left, z up (REP 103)."""
    frame_id: str = ""
    reference: tuple[float, float, float] = (0.0, 0.0, 0.0)


def wing_wrench(e: LoadEstimate, reference=(0.0, 0.0, 0.0)):
    """(force, torque) [N, N m] of a valid estimate in body axes (x forward, y left, z up).

    Force: x = thrust (negative: drag), z = lift; both as the theory defines them, along and
    normal to the freestream, which flows along -x. Torque about ``reference``: x = roll from
    the spanwise lift (y/s positive to the left), y = -(nose-up pitching moment about x_m), z =
    yaw from the spanwise thrust; then minus ``reference`` x force."""
    info = e.info
    assert info is not None, "an estimate of a LoadEstimator carries its ModelInfo"
    qS = 0.5 * info.density * e.speed * e.speed * info.area
    s = 0.5 * info.span
    eta_w = info.weights * info.stations
    roll = qS * s * float(eta_w.dot(e.cl))
    yaw = -qS * s * float(eta_w.dot(e.ct))
    fx, fy, fz = float(e.thrust), 0.0, float(e.lift)
    rx, ry, rz = (float(c) for c in reference)
    # torque - reference x force, in scalars (np.cross costs ~60 us on 3-vectors)
    return (fx, fy, fz), (roll - (ry * fz - rz * fy), -e.moment - (rz * fx - rx * fz),
                          yaw - (rx * fy - ry * fx))


@dataclass(frozen=True)
class Output:
    """What one sample produces: the estimate and the serialized messages."""
    estimate: LoadEstimate
    loads: bytes                # ullt_msgs/WingLoads
    wrench: bytes | None        # geometry_msgs/WrenchStamped (valid estimates only, if asked)


class LoadsPipeline:
    """``process(sample)``: estimate and serialize. Raises ``RejectedSample`` (nothing is
    produced) for a sample the estimator refuses. ``wrench`` None: no WrenchStamped is
    serialized (replay, which does not write one)."""

    def __init__(self, estimator: LoadEstimator, frame_id: str = "wing",
                 wrench: WrenchFrame | None = WrenchFrame()):
        self.estimator = estimator
        self.frame_id = frame_id
        self.wrench = wrench

    def process(self, sample: Sample) -> Output:
        return self.serialize(self.estimator.push(sample), sample)

    def serialize(self, e: LoadEstimate, sample: Sample) -> Output:
        """The messages of an estimate of ``sample`` (``process`` without the estimate)."""
        frame = sample.frame_id or self.frame_id
        wrench = None
        if e.valid and self.wrench is not None:
            force, torque = wing_wrench(e, self.wrench.reference)
            sec, nsec = divmod(e.stamp_ns, NS_PER_S)
            wrench = encode_wrench(sec, nsec, self.wrench.frame_id or frame, force, torque)
        return Output(e, loads_bytes(e, frame), wrench)
