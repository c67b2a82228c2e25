"""The batched output path of replay: ``BagWriter.write_many`` (byte-identical to ``write`` of
each message, on the fast path and its fallback), ``RerunLog.log_loads_block`` (what
``log_loads`` of the same messages gives) and ``Outputs.write_batch`` through the real output
process (order kept with single writes, split above half the ring, dropped whole when the ring
has no room). Real MCAP and .rrd files; no ROS."""
from __future__ import annotations

import math
import os
import re

import numpy as np
import pytest

from ullt_ros.formats import recording
from ullt_ros.formats.cdr import restamped
from ullt_ros.formats.messages import LOADS_TYPE, MODEL_TYPE, loads_bytes, model_bytes
from ullt_ros.formats.outputs import BAG, RERUN, Outputs, RerunConfig
from ullt_ros.formats.recording import BagWriter
from ullt_ros.formats.rerun_view import SERIES, SPANWISE, RerunLog
from ullt_ros.ros.testing import rerun_cli

T0 = 1_700_000_000 * 10**9


@pytest.fixture(scope="module")
def loads():
    """(estimator info, {message length: WingLoads of that length}) of a 10 Hz heave at
    1 kHz: the valid ones (1749 bytes at 32 stations) and those of the warm-up."""
    from ullt_ros.estimation.estimator import LoadEstimator
    from ullt_ros.estimation.sample import Sample
    from ullt_ros.ros import params as P
    est = LoadEstimator(P.estimator_config(dict(P.defaults(), default_speed=1.0)))
    by_len: dict[int, list[bytes]] = {}
    for i in range(600):
        h = 0.005 * math.cos(2 * math.pi * 10.0 * i / 1000.0)
        e = est.push(Sample(T0 + i * 1_000_000, h, 0.0, 0.0, 1.0, (math.nan,) * 3,
                            (math.nan,) * 3, math.nan, "wing"))
        d = loads_bytes(e, "wing")
        by_len.setdefault(len(d), []).append(d)
    assert len(by_len) >= 2 and all(len(v) > 100 for v in by_len.values())
    return est.info, by_len


def _messages(by_len, size: int, n: int, t0: int = T0) -> list[bytes]:
    """n messages of ``size`` bytes, stamped t0 + i ms."""
    cycle = by_len[size]
    return [restamped(cycle[i % len(cycle)], t0 + i * 1_000_000) for i in range(n)]


def _writer(path, compression: str, chunk_size: int) -> BagWriter:
    b = BagWriter(str(path), chunk_size=chunk_size, compression=compression, threaded=False,
                  flush_period=3600.0)      # no flush on time: the chunks are cut by size
    b.add_topic("/a", LOADS_TYPE)
    b.add_topic("/b", LOADS_TYPE)
    return b


def _plan(by_len):
    """Single writes and batches (incl. of 1 and one over many chunks), on two topics with
    messages of two sizes, out-of-order log times within a batch included."""
    big, small = sorted(by_len, reverse=True)[:2]
    steps, t = [], T0
    for topic, size, n, single in (("/a", big, 1, True), ("/a", big, 1, False),
                                   ("/b", small, 3, False), ("/a", big, 2, True),
                                   ("/a", big, 50, False), ("/b", small, 1, True),
                                   ("/b", small, 17, False), ("/a", big, 7, False),
                                   ("/a", big, 1, True), ("/b", small, 120, False),
                                   ("/a", big, 5, False)):
        datas = _messages(by_len, size, n, t)
        times = [t + 1_000_000 * i for i in range(n)]
        if n == 7:
            times[2], times[4] = times[4], times[2]
        steps.append((topic, size, datas, times, single))
        t += n * 1_000_000 + 333
    return steps


def _replay(b: BagWriter, steps, batched: bool) -> None:
    for topic, size, datas, times, single in steps:
        if single or not batched:
            for d, t in zip(datas, times):
                b.write(topic, d, t)
        else:
            b.write_many(topic, b"".join(datas), size, np.array(times, np.int64))
    assert not b.error, b.error
    b.close()


def _read_mcap(path):
    from mcap.reader import make_reader
    with open(path, "rb") as f:
        r = make_reader(f)
        msgs = [(ch.topic, m.sequence, m.log_time, m.publish_time, m.data)
                for _, ch, m in r.iter_messages(log_time_order=False)]
        summary = r.get_summary()
    return msgs, summary


# ------------------------------------------------------------------------------------------
# Ring.put_parts and Ring.fits
# ------------------------------------------------------------------------------------------
def test_ring_put_parts_and_fits_through_many_laps():
    """Records in parts and whole, mixed, through many laps of a 4 KiB ring: read back as
    their joined payloads, in order; ``fits`` says beforehand whether a series of records
    will all be taken, exactly."""
    from ullt_ros.formats.ring import Ring, create_memory
    cap = 4096
    fd = create_memory(Ring.size(cap))
    prod, cons = Ring(fd, cap), Ring(fd, cap)
    rng = np.random.default_rng(7)
    sent, got, refused = [], [], 0
    for _ in range(600):
        series = [[bytes(rng.integers(0, 256, int(rng.integers(0, 200)), dtype=np.uint8))
                   for _ in range(int(rng.integers(1, 4)))] for _ in range(int(rng.integers(1, 6)))]
        lengths = [sum(len(p) for p in parts) for parts in series]
        before = prod.head
        if prod.fits(lengths):
            for k, parts in enumerate(series):
                ok = prod.put_parts(4, 1, 2, len(sent), parts) if k % 2 else \
                    prod.put(4, 1, 2, len(sent), b"".join(parts))
                assert ok
                sent.append(b"".join(parts))
        else:
            refused += 1
            assert prod.head == before
            ok = [prod.put_parts(4, 1, 2, -1, parts) for parts in series]
            assert not all(ok)                     # fits was right that they would not
            sent += [b"".join(parts) for parts, o in zip(series, ok) if o]  # went in anyway
        if rng.random() < 0.5:
            got += [r.data for r in cons.records(prod.head)]
            cons.release()
    got += [r.data for r in cons.records(prod.head)]
    assert got == sent and refused > 10 and prod.head > 30 * cap
    prod.close()
    cons.close()
    os.close(fd)


# ------------------------------------------------------------------------------------------
# BagWriter.write_many
# ------------------------------------------------------------------------------------------
@pytest.mark.parametrize("compression", ["zstd", "none"])
@pytest.mark.parametrize("chunk_size", [8 * 1024, 4 * 1024 * 1024])
def test_write_many_is_byte_identical_to_write(tmp_path, loads, compression, chunk_size):
    """8 KiB chunks: a batch of 50 crosses ten chunk boundaries, and each is cut at the
    message where add_message cuts it."""
    _, by_len = loads
    steps = _plan(by_len)
    files = {}
    for batched in (False, True):
        b = _writer(tmp_path / str(batched) / "bag", compression, chunk_size)
        assert recording._mcap_internals(b._writer) is not None      # mcap 1.6.0: fast path
        _replay(b, steps, batched)
        assert b.message_count == sum(len(s[2]) for s in steps) and b.dropped == 0
        files[batched] = tmp_path / str(batched) / "bag" / "bag_0.mcap"
        assert (tmp_path / str(batched) / "bag" / "metadata.yaml").is_file()
    assert files[True].read_bytes() == files[False].read_bytes()
    assert (tmp_path / "True/bag/metadata.yaml").read_text() == \
        (tmp_path / "False/bag/metadata.yaml").read_text()
    msgs, summary = _read_mcap(files[True])
    expected, seq = [], {"/a": 0, "/b": 0}
    for topic, _, datas, times, _ in steps:
        for d, t in zip(datas, times):
            expected.append((topic, seq[topic], t, t, d))
            seq[topic] += 1
    assert msgs == expected
    st = summary.statistics
    assert st.message_count == len(expected)
    assert st.message_start_time == min(e[2] for e in expected)
    assert st.message_end_time == max(e[2] for e in expected)
    if chunk_size == 8 * 1024:
        assert st.chunk_count > 30
    else:
        assert st.chunk_count == 1


def test_write_many_fallback_gives_the_same_file(tmp_path, loads, monkeypatch):
    """Without mcap 1.6.0's internals (forced here), write_many writes message by message:
    the same file."""
    _, by_len = loads
    steps = _plan(by_len)
    b = _writer(tmp_path / "per" / "bag", "zstd", 8 * 1024)
    _replay(b, steps, batched=False)
    monkeypatch.setattr(recording, "_FAST_BAG", False)
    b = _writer(tmp_path / "fallback" / "bag", "zstd", 8 * 1024)
    assert recording._mcap_internals(b._writer) is None
    _replay(b, steps, batched=True)
    assert (tmp_path / "fallback/bag/bag_0.mcap").read_bytes() == \
        (tmp_path / "per/bag/bag_0.mcap").read_bytes()


def test_write_many_threaded_and_after_close(tmp_path, loads):
    """The threaded writer queues a batch (a copy: the caller may reuse its buffer); after
    close a batch is dropped and counted."""
    _, by_len = loads
    steps = _plan(by_len)
    b = BagWriter(str(tmp_path / "thr" / "bag"), chunk_size=8 * 1024, threaded=True,
                  flush_period=3600.0)
    b.add_topic("/a", LOADS_TYPE)
    b.add_topic("/b", LOADS_TYPE)
    for topic, size, datas, times, _ in steps:
        buf = bytearray(b"".join(datas))
        b.write_many(topic, buf, size, np.array(times, np.int64))
        buf[:] = bytes(len(buf))
    b.close()
    assert not b.error
    msgs, _ = _read_mcap(tmp_path / "thr" / "bag" / "bag_0.mcap")
    assert [m[4] for m in msgs] == [d for s in steps for d in s[2]]
    d = _messages(by_len, 1749, 4)
    b.write_many("/a", b"".join(d), 1749, np.arange(4))
    assert b.dropped == 4


# ------------------------------------------------------------------------------------------
# RerunLog.log_loads_block
# ------------------------------------------------------------------------------------------
def _print(path, verbose: bool = False) -> str:
    p = rerun_cli("rrd", "print", *(["-vvv"] if verbose else []), path)
    assert p.returncode == 0, p.stderr[-2000:]
    return p.stdout


def _entity_rows(verbose: str, entity: str) -> list[str]:
    """The data rows (time and values, row ids left out) of an entity in ``rrd print -vvv``."""
    rows, inside = [], False
    for line in verbose.splitlines():
        if line.startswith("Chunk("):
            inside = f" - /{entity} - " in line
        elif inside and re.search(r"┆ \S+T[\d:.]+ ", line):
            cells = [c.strip() for c in line.strip("│ ").split("┆")]
            rows.append(" | ".join(c for c in cells if not re.fullmatch(r"[0-9A-F_]{20,}", c)
                                   and "row_" not in c))
    return rows


def test_log_loads_block_logs_what_log_loads_does(tmp_path, loads):
    info, by_len = loads
    size = max(by_len)
    datas = _messages(by_len, size, 700)
    paths = {}
    for how in ("list", "block"):
        paths[how] = tmp_path / f"{how}.rrd"
        rr = RerunLog("save", path=str(paths[how]), batch_rows=256)
        rr.log_model(model_bytes(info, T0, "wing"))
        if how == "list":
            rr.log_loads(datas[:1])
            rr.log_loads(datas[1:300])
            rr.log_loads(datas[300:])
        else:
            rr.log_loads_block(datas[0], size)
            rr.log_loads_block(memoryview(b"".join(datas[1:300])), size)
            rr.log_loads_block(np.frombuffer(b"".join(datas[300:]), np.uint8), size)
        assert rr.count == len(datas)
        rr.close()
        assert rerun_cli("rrd", "verify", paths[how]).returncode == 0
    out = {k: _print(p, verbose=True) for k, p in paths.items()}
    for entity in list(SERIES) + list(SPANWISE) + ["spanwise/lesp/lev"]:
        rows = _entity_rows(out["list"], entity)
        assert rows == _entity_rows(out["block"], entity), entity
        if entity in SERIES and entity not in ("loads/CT", "loads/CP"):
            assert len(rows) == len(datas), entity
    assert len(_entity_rows(out["list"], "spanwise/cl")) > 400


def test_log_loads_block_of_nothing_or_off(loads):
    _, by_len = loads
    rr = RerunLog("off")
    rr.log_loads_block(b"".join(_messages(by_len, max(by_len), 3)), max(by_len))
    assert rr.count == 0


# ------------------------------------------------------------------------------------------
# Outputs.write_batch, end to end
# ------------------------------------------------------------------------------------------
def test_write_batch_end_to_end_with_single_writes_and_split(tmp_path, loads):
    """Batches (one of them over half the 64 KiB ring: split in records of 18) mixed with
    single writes, lossless, bag + .rrd: every message in the bag in order with its log
    time, every row in Rerun."""
    from ullt_ros.formats.bag_reader import read_bag
    info, by_len = loads
    size = max(by_len)
    out = Outputs(str(tmp_path / "bag"), RerunConfig("save", str(tmp_path / "o.rrd")),
                  ring_bytes=64 * 1024, lossless=True)
    lid = out.add_topic("/l", LOADS_TYPE)
    mid = out.add_topic("/m", MODEL_TYPE)
    assert out.wait_ready().ready
    model = model_bytes(info, T0, "wing")
    assert out.write_batch(mid, model, len(model), [T0], BAG | RERUN)     # a batch of 1
    datas = _messages(by_len, size, 1000)
    times = T0 + 1_000_000 * np.arange(len(datas), dtype=np.int64)
    i = 0
    for n, single in ((3, True), (1, False), (5, False), (2, True), (400, False),
                      (20, False), (1, True), (568, False)):
        if single:
            for k in range(i, i + n):
                assert out.write(lid, datas[k], int(times[k]), BAG | RERUN)
        else:
            assert out.write_batch(lid, b"".join(datas[i:i + n]), size, times[i:i + n],
                                   BAG | RERUN)
        i += n
    assert i == len(datas)
    st = out.close()
    assert st.closed and not st.error and not st.bag_error and not st.rerun_error, st
    assert st.recorded == len(datas) + 1 and st.rerun_frames == len(datas)
    assert out.dropped_bag == out.dropped_rerun == 0
    recs = read_bag(tmp_path / "bag", types=[LOADS_TYPE]).records
    assert [r.log_time_ns for r in recs] == times.tolist()
    assert [r.data for r in recs] == datas
    assert read_bag(tmp_path / "bag", types=[MODEL_TYPE]).records[0].data == model
    assert rerun_cli("rrd", "verify", tmp_path / "o.rrd").returncode == 0
    verbose = _print(tmp_path / "o.rrd", verbose=True)
    assert len(_entity_rows(verbose, "lev/warning")) == len(datas)
    assert "+LESP_crit" in verbose                   # the model reached Rerun


def test_write_batch_without_room_is_dropped_whole_and_counted(tmp_path, loads):
    """Not lossless, a 64 KiB ring: batches of 30 (two records each) go in whole or not at
    all; one larger than the ring never does. The bag has exactly the whole batches taken."""
    from ullt_ros.formats.bag_reader import read_bag
    _, by_len = loads
    size = max(by_len)
    out = Outputs(str(tmp_path / "bag"), None, ring_bytes=64 * 1024)
    lid = out.add_topic("/l", LOADS_TYPE)
    assert out.wait_ready().ready
    n, per = 400, 30
    block = b"".join(_messages(by_len, size, per))
    taken = []
    for k in range(n):
        times = T0 + k * 10**9 + 1_000_000 * np.arange(per, dtype=np.int64)
        if out.write_batch(lid, block, size, times, BAG):
            taken.append(k)
    assert 0 < len(taken) < n
    assert out.dropped_bag == (n - len(taken)) * per and out.dropped_rerun == 0
    dropped = out.dropped_bag
    too_big = b"".join(_messages(by_len, size, 40))        # 70 kB > the whole ring
    assert not out.write_batch(lid, too_big, size, T0 + 10**12 + np.arange(40), BAG | RERUN)
    assert out.dropped_bag == dropped + 40 and out.dropped_rerun == 40
    st = out.close()
    assert st.closed and st.recorded == len(taken) * per, st
    recs = read_bag(tmp_path / "bag", types=[LOADS_TYPE]).records
    got = [r.log_time_ns for r in recs]
    assert got == [T0 + k * 10**9 + 1_000_000 * i for k in taken for i in range(per)]


def test_write_batch_checks_its_arguments(tmp_path):
    out = Outputs(None, None)
    try:
        with pytest.raises(ValueError):
            out.write_batch(1, bytes(10), 4, np.arange(3), BAG)
        assert out.write_batch(1, b"", 4, np.arange(0), BAG)
    finally:
        out.close()


def test_chunks_are_zstd_level_1_as_rosbag2_writes_them(tmp_path):
    """BagWriter's chunks are zstd at ZSTD_LEVEL (1, mcap C++'s and so rosbag2's default),
    and read back."""
    import zstandard
    from mcap.reader import make_reader
    from mcap.records import Chunk
    from mcap.stream_reader import StreamReader
    from ullt_ros.formats.recording import ZSTD_LEVEL, BagWriter
    assert ZSTD_LEVEL == 1
    w = BagWriter(str(tmp_path / "bag"), chunk_size=64 * 1024, threaded=False)
    w.add_topic("/x", "std_msgs/msg/String")
    payloads = [bytes([0, 1, 0, 0]) + (b"%08d" % i) * 40 for i in range(2000)]
    for i, d in enumerate(payloads):
        w.write("/x", d, 1_000 + i)
    w.close()
    assert w.ok
    path = next((tmp_path / "bag").glob("*.mcap"))
    with open(path, "rb") as f:
        chunks = [r for r in StreamReader(f, emit_chunks=True).records if isinstance(r, Chunk)]
    assert len(chunks) > 1 and all(c.compression == "zstd" for c in chunks)
    for c in chunks:
        raw = zstandard.ZstdDecompressor().decompress(c.data, max_output_size=c.uncompressed_size)
        assert zstandard.compress(raw, ZSTD_LEVEL) == c.data
        assert zstandard.compress(raw, 3) != c.data
    with open(path, "rb") as f:
        got = [m.data for _, _, m in make_reader(f).iter_messages()]
    assert got == payloads


@pytest.mark.parametrize("size", [1629, 1749, 3000])
def test_write_batch_split_records_are_always_taken_lossless(tmp_path, size):
    """Every record ``write_batch`` splits a batch into is one a lossless writer waits for
    (none over the largest payload it waits for room for): with a 64 KiB ring and 1629-byte
    messages a split at half the ring less a header had made records 16 bytes too large,
    which were dropped."""
    from ullt_ros.formats.bag_reader import read_bag
    out = Outputs(str(tmp_path / "bag"), None, ring_bytes=64 * 1024, lossless=True)
    lid = out.add_topic("/l", "std_msgs/msg/String")
    assert out.wait_ready().ready
    datas = [bytes([0, 1, 0, 0]) + bytes([i % 251]) * (size - 4) for i in range(300)]
    times = T0 + 1_000_000 * np.arange(len(datas), dtype=np.int64)
    assert out.write_batch(lid, b"".join(datas), size, times, BAG)
    st = out.close()
    assert out.dropped_bag == 0 and st.recorded == len(datas)
    assert [r.data for r in read_bag(tmp_path / "bag").records] == datas
