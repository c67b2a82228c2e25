"""The output process (``formats.outputs``) and its shared-memory ring (``formats.ring``):
records through many laps of the ring, the drop policy, lossless mode, and what the files
look like after CLOSE, SIGTERM, SIGINT and a SIGKILL of the writing side. Real processes,
real MCAP and .rrd files; no ROS."""
from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest
import yaml

from ullt_ros.formats.messages import LOADS_TYPE, MODEL_TYPE, invalid_loads_bytes
from ullt_ros.formats.outputs import BAG, RERUN, Outputs, RerunConfig
from ullt_ros.formats.ring import Ring, create_memory
from ullt_ros.ros.testing import rerun_cli

T0 = 1_700_000_000 * 10**9


def _loads(i: int) -> bytes:
    return invalid_loads_bytes(T0 + i * 1_000_000, "wing", 1, "harmonic")


def _bag_count(folder) -> int:
    from ullt_ros.formats.bag_reader import read_bag
    return len(read_bag(folder, types=[LOADS_TYPE]).records)


# ------------------------------------------------------------------------------------------
def test_ring_many_laps_in_order_and_full_is_refused():
    cap = 4096
    fd = create_memory(Ring.size(cap))
    prod, cons = Ring(fd, cap), Ring(fd, cap)
    os.close(fd)
    rng = np.random.default_rng(1)
    sent, got = [], []
    for _ in range(400):                       # ~30 laps, sizes 0..300 bytes
        for _ in range(int(rng.integers(1, 12))):
            data = bytes(rng.integers(0, 256, int(rng.integers(0, 300)), dtype=np.uint8))
            if not prod.put(1, 3, 7, len(sent), data):
                break
            sent.append(data)
        got += [(r.time_ns, r.data, r.kind, r.flags, r.topic) for r in cons.records(prod.head)]
        cons.release()
    assert [g[1] for g in got] == sent and [g[0] for g in got] == list(range(len(sent)))
    assert {g[2:] for g in got} == {(1, 3, 7)}
    assert prod.head > 20 * cap
    while prod.put(1, 0, 0, 0, bytes(100)):    # fill: refused, nothing half-written
        pass
    assert prod.used() > cap - 200
    n = sum(1 for _ in cons.records(prod.head))
    cons.release()
    assert n > 0 and prod.put(1, 0, 0, 0, bytes(100))
    prod.close()
    cons.close()


def test_lossless_outputs_write_everything_and_finalize(tmp_path):
    from ullt_ros.formats.messages import model_bytes
    from ullt_ros.estimation.estimator import LoadEstimator
    from ullt_ros.ros import params as P
    info = LoadEstimator(P.estimator_config(P.defaults())).info
    out = Outputs(str(tmp_path / "bag"), RerunConfig("save", str(tmp_path / "o.rrd")),
                  ring_bytes=64 * 1024, lossless=True)
    lid = out.add_topic("/l", LOADS_TYPE)
    mid = out.add_topic("/m", MODEL_TYPE)
    assert out.write(mid, model_bytes(info, T0, "wing"), T0, BAG | RERUN)
    n = 3000                                   # 64 KiB ring: many waits for room
    assert all(out.write(lid, _loads(i), T0 + i, BAG | RERUN) for i in range(n))
    st = out.close()
    assert st.closed and not st.error and not st.bag_error and not st.rerun_error, st
    assert st.recorded == n + 1 and st.rerun_frames == n
    assert out.dropped_bag == out.dropped_rerun == 0
    meta = yaml.safe_load((tmp_path / "bag" / "metadata.yaml").read_text())
    assert meta["rosbag2_bagfile_information"]["message_count"] == n + 1
    assert rerun_cli("rrd", "verify", tmp_path / "o.rrd").returncode == 0


def test_two_threads_writing_lose_and_mix_nothing(tmp_path):
    """The node writes from its executor and, after a model rebuild, from the build thread:
    two threads writing at once (the ring has one producer: before the lock, records were
    lost or overlapped) give every message intact in the bag read back."""
    import threading
    from ullt_ros.formats.bag_reader import read_bag
    out = Outputs(str(tmp_path / "bag"), None, lossless=True)
    ids = [out.add_topic(f"/t{k}", LOADS_TYPE) for k in range(2)]
    n = 20000

    def writer(k):
        for i in range(n):
            out.write(ids[k], _loads(i), T0 + 2 * i + k, BAG)
    threads = [threading.Thread(target=writer, args=(k,)) for k in range(2)]
    for th in threads:
        th.start()
    for th in threads:
        th.join(120)
    st = out.close()
    assert st.closed and not st.bag_error and st.recorded == 2 * n, st
    recs = read_bag(tmp_path / "bag", types=[LOADS_TYPE]).records
    assert len(recs) == 2 * n
    for k in range(2):
        mine = [r for r in recs if r.topic == f"/t{k}"]
        assert [r.log_time_ns for r in mine] == [T0 + 2 * i + k for i in range(n)]
        assert all(r.data == _loads(i) for i, r in enumerate(mine))

def test_a_full_ring_drops_and_counts_never_blocks(tmp_path):
    out = Outputs(str(tmp_path / "bag"), None, ring_bytes=64 * 1024)
    lid = out.add_topic("/l", LOADS_TYPE)
    data = _loads(0) + bytes(1500)             # ~1.6 KB frames, as WingLoads at 32 stations
    t = time.perf_counter()
    accepted = sum(out.write(lid, data, T0 + i, BAG) for i in range(5000))
    burst = time.perf_counter() - t
    assert out.dropped_bag == 5000 - accepted > 0
    assert burst < 1.0, f"writes took {burst:.2f} s: they must not wait"
    st = out.close()
    assert st.closed and st.recorded == accepted


def test_sigterm_to_the_output_process_finalizes_and_sigint_is_ignored(tmp_path):
    out = Outputs(str(tmp_path / "bag"), RerunConfig("save", str(tmp_path / "o.rrd")),
                  ring_bytes=64 * 1024)
    lid = out.add_topic("/l", LOADS_TYPE)
    assert out.wait_ready().ready
    for i in range(200):
        out.write(lid, _loads(i), T0 + i, BAG | RERUN)
    out.flush()
    os.kill(out.pid, signal.SIGINT)            # a terminal's Ctrl-C: the node decides
    time.sleep(0.5)
    assert out.alive()
    os.kill(out.pid, signal.SIGTERM)
    out.proc.wait(30)
    for i in range(5000):                      # the process is gone: writes drop, no wait
        out.write(lid, _loads(i), T0 + i, BAG)
    st = out.close()
    assert st.closed and st.recorded == 200, st
    assert (tmp_path / "bag" / "metadata.yaml").is_file()
    assert rerun_cli("rrd", "verify", tmp_path / "o.rrd").returncode == 0
    assert out.dropped_bag > 0


_KILLED_WRITER = textwrap.dedent("""
    import os, signal, sys, time
    from ullt_ros.formats.messages import LOADS_TYPE, invalid_loads_bytes
    from ullt_ros.formats.outputs import BAG, RERUN, Outputs, RerunConfig
    base = sys.argv[1]
    out = Outputs(base + "/bag", RerunConfig("save", base + "/o.rrd"))
    lid = out.add_topic("/l", LOADS_TYPE)
    out.wait_ready()
    print(out.pid, flush=True)
    t0 = time.monotonic()
    i = 0
    while time.monotonic() - t0 < 2.5:                  # 1 kHz for 2.5 s
        out.write(lid, invalid_loads_bytes(10**18 + i * 10**6, "w", 1, "harmonic"), i, BAG | RERUN)
        i += 1
        time.sleep(max(0.0, t0 + i * 1e-3 - time.monotonic()))
    print(i, flush=True)
    os.kill(os.getpid(), signal.SIGKILL)
""")


def test_sigkill_of_the_writer_leaves_a_recoverable_bag(tmp_path):
    """The node SIGKILLed: its output process writes what was committed, leaves the bag
    unfinalized (recoverable, like a killed recorder), closes the .rrd and exits."""
    p = subprocess.run([sys.executable, "-c", _KILLED_WRITER, str(tmp_path)],
                       capture_output=True, text=True, timeout=60)
    assert p.returncode == -signal.SIGKILL, p.stderr[-2000:]
    pid, written = (int(x) for x in p.stdout.split())
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline and os.path.exists(f"/proc/{pid}") \
            and open(f"/proc/{pid}/stat").read().split()[2] != "Z":
        time.sleep(0.05)
    assert not os.path.exists(f"/proc/{pid}") or \
        open(f"/proc/{pid}/stat").read().split()[2] == "Z", "output process still running"
    assert not (tmp_path / "bag" / "metadata.yaml").exists()
    n = _bag_count(tmp_path / "bag")
    assert written - 40 <= n <= written, (n, written)  # all but the last commit (20 ms)
    assert rerun_cli("rrd", "verify", tmp_path / "o.rrd").returncode == 0


def test_output_process_start_failure_is_reported(tmp_path):
    (tmp_path / "afile").write_text("x")
    out = Outputs(str(tmp_path / "afile" / "bag"), None)
    lid = out.add_topic("/l", LOADS_TYPE)
    st = out.wait_ready()
    assert st.ready and "cannot record" in st.bag_error
    out.write(lid, _loads(1), 1, BAG)
    st = out.close()
    assert st.recorded == 0 and "cannot record" in st.bag_error
    assert not math.isnan(st.rss_mb)


@pytest.mark.parametrize("flags", [BAG, RERUN])
def test_each_output_alone(tmp_path, flags):
    out = Outputs(str(tmp_path / "bag") if flags == BAG else None,
                  RerunConfig("save", str(tmp_path / "o.rrd")) if flags == RERUN else None)
    lid = out.add_topic("/l", LOADS_TYPE)
    for i in range(100):
        out.write(lid, _loads(i), T0 + i, flags)
    st = out.close()
    assert st.closed
    assert (st.recorded, st.rerun_frames) == ((100, 0) if flags == BAG else (0, 100))
    assert (tmp_path / "bag").exists() == (flags == BAG)
    assert (tmp_path / "o.rrd").exists() == (flags == RERUN)
