"""spin_node, the nodes' main(): the heap it leaves to the garbage collector.

Python's full collections (started by the interpreter itself, every few tens of seconds at kHz
input) visit every tracked object and hold the interpreter meanwhile: over the ~65,000 objects
of a built loads_node they took 20-40 ms, a stall of 40-80 samples at 2 kHz. spin_node freezes
the heap once the node is built (``allocator.freeze``), so that they visit only what was made
since.
"""
from __future__ import annotations

import json
import subprocess
import textwrap

import pytest

from ullt_ros.ros.testing import BIN, random_domain, ros_env

FROZEN = textwrap.dedent("""
    import gc, json, time
    import rclpy
    from rclpy.node import Node
    from ullt_ros.ros.spin import spin_node

    class Probe(Node):
        def __init__(self):
            super().__init__("gc_probe")
            self.ballast = [[i] for i in range(20000)]     # long-lived objects of the node
            self.done = False
            self.create_timer(0.05, self.tick)

        def tick(self):
            t = time.perf_counter()
            gc.collect()
            full_ms = (time.perf_counter() - t) * 1e3
            print(json.dumps({"frozen": gc.get_freeze_count(),
                              "tracked": len(gc.get_objects()), "full_ms": full_ms}))
            self.done = True

    spin_node(Probe)
""")


@pytest.mark.timeout(60)
def test_spin_node_takes_the_built_node_out_of_full_collections():
    """A node with 20,000 long-lived lists, run by spin_node: once it spins they are frozen,
    and a full collection in its callback visits only the few objects made since."""
    out = subprocess.run([str(BIN / "python"), "-c", FROZEN], env=ros_env(random_domain()),
                         capture_output=True, text=True, timeout=50)
    assert out.returncode == 0, out.stderr
    d = json.loads(out.stdout.strip().splitlines()[-1])
    assert d["frozen"] > 20000, d
    assert d["tracked"] < 2000, d


@pytest.mark.parametrize("mode", ["harmonic", "state_space"])
def test_a_replaced_model_is_freed_without_the_collector(mode):
    """A frozen object is never freed by the collector, only by reference counting: the
    estimator the node is built with (frozen by spin_node) must hold no reference cycle, or a
    model rebuild (a parameter change) would leak it. A locked estimator and its pipeline, as
    the node builds them, after samples: none of the objects they reach is cyclic garbage once
    they are dropped, and they are gone when the holder rebuilds."""
    import gc
    import math
    import types
    import weakref

    from ullt_ros.estimation.sample import Sample
    from ullt_ros.pipeline import LoadsPipeline
    from ullt_ros.ros import params as P
    from ullt_ros.ros.model import ModelHolder

    values = dict(P.defaults(), estimator_mode=mode, default_speed=1.0)
    holder = ModelHolder(lambda est, error: None)
    holder.rebuild(values, blocking=True)
    est = holder.current()
    pipe = LoadsPipeline(est, values["frame_id"], P.wrench_frame(values))    # (as the node)
    for i in range(4000):                        # 785 samples a cycle: locked, refitted
        pipe.process(Sample(10**18 + i * 10**6, 0.005 * math.cos(8e-3 * i), 0.0, 0.0, 1.0,
                            (math.nan,) * 3, (math.nan,) * 3, math.nan, "wing"))
    assert est.locked
    skip = (types.ModuleType, types.FunctionType, type)
    reached: dict = {}                           # the model's own tracked objects
    stack = [est, pipe]
    while stack:
        o = stack.pop()
        if id(o) not in reached and gc.is_tracked(o) and not isinstance(o, skip):
            reached[id(o)] = type(o).__name__
            stack.extend(gc.get_referents(o))
    refs = [weakref.ref(x) for x in (est, pipe, est.table)]
    enabled = gc.isenabled()
    gc.collect()
    gc.disable()
    try:
        del est, pipe, o, stack
        holder.rebuild(dict(values, n_stations=16), blocking=True)
        assert [r() is None for r in refs] == [True, True, True]
        gc.set_debug(gc.DEBUG_SAVEALL)
        gc.collect()
        cyclic = [type(g).__name__ for g in gc.garbage if id(g) in reached]
        assert not cyclic, cyclic
    finally:
        gc.set_debug(0)
        gc.garbage.clear()
        if enabled:
            gc.enable()
