"""loads_node with its own work taken out, for ``bench_node.py`` (not a product).

The node is the real one (its decode, source check, counters, recording, Rerun frames, publish
and executor) except that the estimate and its encoding are replaced, once the first valid
answer exists, by that answer's WingLoads (and WrenchStamped) bytes re-stamped with each
sample's stamp: what the node would cost with an estimator that costs nothing (and without the
estimator's own checks of the sample). It logs "answer cached" once it has one. Its p99
against the relay's is the floor that a faster estimator (compiled code) can reach, measured
in the same run as the node itself.

Run: bound_node.py --ros-args ... (the arguments of loads_node)
"""
from __future__ import annotations

from ullt_ros.formats.cdr import restamped
from ullt_ros.pipeline import LoadsPipeline, Output
from ullt_ros.ros import loads_node

_process = LoadsPipeline.process


def _cached(self: LoadsPipeline, sample) -> Output:
    first = self.__dict__.get("_bound_answer")
    if first is None:
        out = _process(self, sample)
        if out.estimate.valid:
            self.__dict__["_bound_answer"] = out
            print("[bound_node] answer cached", flush=True)
        return out
    ns = sample.stamp_ns
    return Output(first.estimate, restamped(first.loads, ns),
                  None if first.wrench is None else restamped(first.wrench, ns))


LoadsPipeline.process = _cached           # type: ignore[method-assign]

if __name__ == "__main__":
    loads_node.main()
