"""The node's outputs off its critical path: recording and Rerun run in an output process.

    node process                                 output process (python -m ullt_ros.formats.outputs)
    Outputs.write(topic, bytes, t, flags)        BagWriter (MCAP + zstd, unthreaded)
      = one copy into the ring  --> Ring (shared memory, SPSC) --> RerunLog (WingLoads CDR ->
      + every 20 ms: 8 bytes on the commit pipe (wakes it up)      send_columns at full rate)
    Outputs.poll() <--------------- status, JSON lines on its stdout (counts, errors, RSS)

The node serializes each message once and publishes it; the same bytes go to the ring with
``flags`` (``BAG``: record it, ``RERUN``: show it; WingLoads and WingModel are decoded for
Rerun in the output process). Bag compression and Rerun encoding therefore never hold the
node's interpreter lock. The process is started with ``subprocess`` (fork + exec of a fresh
interpreter, like multiprocessing's 'spawn': the node's DDS threads are never forked) and
inherits the ring's memory and the commit pipe as file descriptors. It runs at a lower
priority (nice 10, SCHED_BATCH on Linux): it never preempts the node, and under CPU
contention it is the one that falls behind.

Replay writes its loads in batches (``write_batch``: messages of one size back to back, one
ring record for up to half the ring), which the process records with ``BagWriter.write_many``
and decodes for Rerun as columns of the buffer itself (``RerunLog.log_loads_block``): the
per-message costs of both sides are paid once a batch.

Overload is explicit: ``write`` never waits; when the ring is full the message is dropped and
counted (``dropped_bag``, ``dropped_rerun``). ``lossless=True`` (replay) waits for room
instead. Shutdown: ``close`` queues a CLOSE record; the process writes everything before it,
finalizes the bag (MCAP summary, metadata.yaml) and the .rrd, reports its counts and exits.
If the node dies (SIGKILL), the commit pipe reaches end-of-file: the process writes what had
been committed, flushes the chunk and leaves the bag unfinalized, as a killed recorder would
(recoverable, and reported as such), closes the .rrd and exits. It ignores SIGINT (a terminal's
Ctrl-C reaches the whole process group: the node decides) and finalizes on SIGTERM.
Its allocator is tuned and trimmed every second (``allocator``): resident memory stays flat.
"""
from __future__ import annotations

import json
import math
import os
import select
import signal
import struct
import subprocess
import sys
import threading
import time
from collections import Counter
from dataclasses import asdict, dataclass, field

import numpy as np

from ullt_ros.formats import allocator
from ullt_ros.formats.ring import Ring, create_memory

__all__ = ["Outputs", "OutputStatus", "RerunConfig", "StageTimes", "BAG", "RERUN",
           "RING_BYTES", "OUTPUT_PROCESS_ENV", "serve"]

BAG, RERUN = 1, 2                        # record flags
_MESSAGE, _TOPIC, _CLOSE, _BATCH = 1, 2, 3, 4   # record kinds
#: a _BATCH payload: u32 count, u32 size, then count x i64 log times, then count x size bytes
_BATCH_HEAD = struct.Struct("<II")
RING_BYTES = 16 * 1024 * 1024            # 8 s of 1 kHz loads + kinematics + wrench
COMMIT_PERIOD = 0.02                     # s between commits while messages flow
NICE = 10                                # the output process yields the CPU to the node
_COMMIT_BYTES = 256 * 1024
BAG_CHUNK = 4 * 1024 * 1024              # chunks are cut by the 1 s flush (few chunk indexes)
_STATUS_PERIOD = 1.0
#: Rerun's allocator (mimalloc) returns freed pages at once, not after a delay (flat RSS)
OUTPUT_PROCESS_ENV = {"MIMALLOC_PURGE_DELAY": "0"}


@dataclass(frozen=True)
class RerunConfig:
    mode: str                            # spawn | connect | save
    path: str = ""
    address: str = ""
    rate: float = 10.0
    application_id: str = "ullt_ros"
    footer: bool = True                  # save: the .rrd footer (RerunLog)


@dataclass
class OutputStatus:
    """What the output process last reported."""
    ready: bool = False
    closed: bool = False                 # finished after CLOSE (or SIGTERM)
    abandoned: bool = False              # stopped because the node went away
    mcap_path: str = ""
    recorded: int = 0
    bag_error: str = ""
    bag_dropped: int = 0                 # the BagWriter's own (after an error)
    rerun_frames: int = 0
    rerun_error: str = ""
    rss_mb: float = math.nan
    error: str = ""                      # the process itself (did not start, exited)


def _max_payload(capacity: int) -> int:
    """The largest record payload a lossless writer waits for room for (half the ring, less
    a header and its alignment): larger ones may never fit. ``write_batch`` splits to it."""
    return capacity // 2 - 32


class Outputs:
    """The node-side handle of one output process (started here). Thread-safe: the ring has a
    single producer, so every call that writes to it holds one lock (the node writes from its
    executor and, after a model rebuild, from the build thread)."""

    def __init__(self, bag_path: str | None = None, rerun: RerunConfig | None = None, *,
                 ring_bytes: int = RING_BYTES, lossless: bool = False,
                 commit_period: float = COMMIT_PERIOD, bag_chunk: int = BAG_CHUNK,
                 nice: int = NICE):
        self.lossless = lossless
        self.status = OutputStatus()
        self.dropped_bag = 0
        self.dropped_rerun = 0
        self._commit_ns = int(commit_period * 1e9)
        self._last_commit = 0
        self._committed = 0
        self._topics = 0
        self._lines = b""
        self._closed = False
        self._lock = threading.Lock()
        config = {"capacity": ring_bytes, "bag": bag_path, "bag_chunk": bag_chunk,
                  "nice": nice, "rerun": asdict(rerun) if rerun is not None else None}
        mem = create_memory(Ring.size(ring_bytes))
        r, self._wfd = os.pipe()
        try:
            os.set_blocking(self._wfd, False)
            self.ring = Ring(mem, ring_bytes)
            self.proc = subprocess.Popen(
                [sys.executable, "-m", "ullt_ros.formats.outputs", str(mem), str(r),
                 json.dumps(config)], pass_fds=(mem, r), stdin=subprocess.DEVNULL,
                stdout=subprocess.PIPE, env=dict(os.environ, **OUTPUT_PROCESS_ENV))
        except Exception:
            os.close(self._wfd)
            raise
        finally:
            os.close(mem)                # the mapping (and the child's copy) keep it
            os.close(r)
        os.set_blocking(self.proc.stdout.fileno(), False)
        self.pid = self.proc.pid

    # -- the hot path -----------------------------------------------------------------------
    def write(self, topic: int, data, time_ns: int, flags: int) -> bool:
        """Queue one message (a copy); False if it was dropped (ring full, process gone)."""
        with self._lock:
            if self.ring.put(_MESSAGE, flags, topic, time_ns, data):
                self._commit_if_due()
                return True
            if self.lossless and self._wait_put(_MESSAGE, flags, topic, time_ns, data):
                return True
            self._dropped(flags, 1)
            return False

    def write_batch(self, topic: int, data, size: int, times_ns, flags: int) -> bool:
        """Queue ``len(times_ns)`` messages of ``size`` bytes each, back to back in the
        bytes-like ``data``, with their log times ``times_ns`` (int64 ns): what ``write`` of
        each does, as one ring record (or one a half ring of them, for a larger batch). False
        if dropped: without ``lossless``, the whole batch when the ring has no room for it
        (counted, like ``write``'s, in ``dropped_bag`` / ``dropped_rerun``, one a message)."""
        times = np.ascontiguousarray(times_ns, dtype=np.int64).reshape(-1)
        count = len(times)
        view = memoryview(data).cast("B")
        if size <= 0 or len(view) < count * size:
            raise ValueError(f"write_batch: {len(view)} bytes for {count} messages of {size}")
        if count == 0:
            return True
        per = max(1, (_max_payload(self.ring.capacity) - _BATCH_HEAD.size) // (size + 8))
        spans = [(i, min(count, i + per)) for i in range(0, count, per)]
        with self._lock:
            if not self.lossless and not self.ring.fits(
                    [_BATCH_HEAD.size + (j - i) * (size + 8) for i, j in spans]):
                self._dropped(flags, count)
                return False
            ok = True
            for i, j in spans:
                parts = (_BATCH_HEAD.pack(j - i, size), times[i:j], view[i * size:j * size])
                t = int(times[i])
                if self.ring.put_parts(_BATCH, flags, topic, t, parts) or (
                        self.lossless and self._wait_put_parts(_BATCH, flags, topic, t, parts)):
                    self._commit_if_due()
                else:
                    self._dropped(flags, j - i)
                    ok = False
            return ok

    def _commit_if_due(self) -> None:
        """(with the lock held) Publish the head once enough bytes or time have gathered."""
        if self.ring.head - self._committed >= _COMMIT_BYTES \
                or time.monotonic_ns() - self._last_commit >= self._commit_ns:
            self._flush()

    def _dropped(self, flags: int, count: int) -> None:
        if flags & BAG:
            self.dropped_bag += count
        if flags & RERUN:
            self.dropped_rerun += count

    def flush(self) -> None:
        """Publish what was queued to the output process (cheap; also called by ``write``)."""
        with self._lock:
            self._flush()

    def _flush(self) -> None:
        self._last_commit = time.monotonic_ns()
        head = self.ring.head
        if head == self._committed or self._closed:
            return
        try:
            if Ring.commit(self._wfd, head):
                self._committed = head
        except OSError:                  # the process is gone (EPIPE): writes now drop
            self._closed = True

    def _wait_put(self, kind, flags, topic, time_ns, data) -> bool:
        """(with the lock held) Wait for room for one record (lossless)."""
        return self._wait_put_parts(kind, flags, topic, time_ns, (data,))

    def _wait_put_parts(self, kind, flags, topic, time_ns, parts) -> bool:
        """(with the lock held) Wait for room for a record in parts (``Ring.put_parts``);
        False if the process is gone or the record may never fit."""
        self._flush()
        length = sum(memoryview(p).nbytes for p in parts)
        while self.alive() and not self._closed:
            if self.ring.put_parts(kind, flags, topic, time_ns, parts):
                return True
            if length > _max_payload(self.ring.capacity):
                return False             # may never fit
            time.sleep(0.0005)
            self._flush()
        return False

    # -- set-up and status ------------------------------------------------------------------
    def add_topic(self, name: str, type_name: str, qos=None) -> int:
        """Declare a topic (recorded with ``qos``, see ``recording.BagWriter.add_topic``);
        returns its id for ``write``."""
        from ullt_ros.formats.recording import qos_profiles
        body = json.dumps({"name": name, "type": type_name, "qos": qos_profiles(qos)}).encode()
        with self._lock:
            self._topics += 1
            if not self.ring.put(_TOPIC, 0, self._topics, 0, body):
                self._wait_put(_TOPIC, 0, self._topics, 0, body)
            self._flush()
            return self._topics

    def alive(self) -> bool:
        return self.proc.poll() is None

    def poll(self) -> OutputStatus:
        """Read the status lines the process wrote since the last call."""
        try:
            while True:
                chunk = os.read(self.proc.stdout.fileno(), 65536)
                if not chunk:
                    break
                self._lines += chunk
        except BlockingIOError:
            pass
        except (OSError, ValueError):
            pass
        *lines, self._lines = self._lines.split(b"\n")
        for line in lines:
            try:
                d = json.loads(line)
            except ValueError:
                continue
            for k, v in d.items():
                if hasattr(self.status, k):
                    setattr(self.status, k, v)
        if not self.alive() and not (self.status.closed or self.status.abandoned) \
                and not self.status.error:
            self.status.error = f"output process exited with code {self.proc.returncode}"
        return self.status

    def wait_ready(self, timeout: float = 30.0) -> OutputStatus:
        deadline = time.monotonic() + timeout
        while not self.poll().ready and self.alive() and time.monotonic() < deadline:
            time.sleep(0.01)
        return self.status

    def close(self, timeout: float = 60.0) -> OutputStatus:
        """Write everything queued, finalize the files, stop the process; its last status."""
        if self._closed and not self.alive():
            return self.poll()
        with self._lock:
            if self.alive() and not self._closed:
                if not self.ring.put(_CLOSE, 0, 0, 0, b""):
                    self._wait_put(_CLOSE, 0, 0, 0, b"")
                self._flush()
            self._closed = True
        try:
            os.close(self._wfd)
        except OSError:
            pass
        deadline = time.monotonic() + timeout
        while self.alive() and time.monotonic() < deadline:
            self.poll()                  # keep its status pipe drained while it finishes
            time.sleep(0.01)
        if self.alive():
            self.proc.kill()
            self.proc.wait(5)
            self.status.error = f"output process did not finish in {timeout:g} s (killed)"
        os.set_blocking(self.proc.stdout.fileno(), True)
        st = self.poll()
        self.proc.stdout.close()
        self.ring.close()
        return st

    def used_bytes(self) -> int:
        """Bytes queued and not yet taken by the output process."""
        return self.ring.used()


# ------------------------------------------------------------------------------------------
# profile:=true, the node's callback path per stage
# ------------------------------------------------------------------------------------------
@dataclass
class StageTimes:
    """Accumulated ns per stage since the last ``take``."""
    ns: Counter = field(default_factory=Counter)
    mark: int = 0                        # perf_counter_ns at the end of the input's record

    def add(self, stage: str, ns: int) -> None:
        self.ns[stage] += ns

    def take(self, samples: int, latency_s) -> dict[str, float]:
        """Mean µs per sample of each stage over ``samples`` samples (``latency_s``: their
        callback latencies [s]); ``decode_other`` = latency minus the stages measured."""
        ns, self.ns = self.ns, Counter()
        if samples <= 0:
            return {}
        out = {k: ns[k] / samples / 1e3 for k in ("estimate_encode", "publish",
                                                  "record_enqueue", "rerun_enqueue")}
        lat = sum(latency_s) / max(len(latency_s), 1) * 1e6
        out["latency"] = lat
        out["decode_other"] = lat - sum(out[k] for k in ("estimate_encode", "publish",
                                                         "record_enqueue", "rerun_enqueue"))
        return out


# ------------------------------------------------------------------------------------------
# the output process
# ------------------------------------------------------------------------------------------
def _rss_mb() -> float:
    try:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 1e6
    except (OSError, ValueError, IndexError):
        return math.nan


class _Server:
    def __init__(self, ring: Ring, config: dict):
        self.ring = ring
        self.topics: dict[int, tuple[str, str]] = {}
        self.bag = None
        self.rerun = None
        self.rerun_error = ""
        self._loads: list[bytes] = []          # WingLoads for Rerun, decoded as columns
        self._status_t = 0.0
        if config.get("bag"):
            from ullt_ros.formats.recording import BagWriter
            self.bag = BagWriter(config["bag"], chunk_size=int(config.get("bag_chunk",
                                                                          BAG_CHUNK)),
                                 threaded=False)
        rc = config.get("rerun")
        if rc:
            try:
                from ullt_ros.formats.rerun_view import RerunLog
                self.rerun = RerunLog(rc["mode"], path=rc["path"], address=rc["address"],
                                      rate=float(rc["rate"]),
                                      application_id=rc["application_id"],
                                      footer=rc["footer"])
            except Exception as exc:      # a viewer that cannot start must not stop the bag
                self.rerun_error = f"{type(exc).__name__}: {exc}"

    def status(self, final: bool = False, **extra) -> None:
        """One JSON line on stdout (non-blocking, skipped if the node is not reading, except
        the ``final`` one)."""
        bag, rr = self.bag, self.rerun
        d = dict(extra, rss_mb=round(_rss_mb(), 2))
        if bag is not None:
            d.update(recorded=bag.message_count, bag_error=bag.error[:1000],
                     bag_dropped=bag.dropped,
                     mcap_path=str(getattr(bag, "mcap_path", "")))
        d.update(rerun_frames=rr.count if rr is not None else 0,
                 rerun_error=(self.rerun_error or (rr.error if rr is not None else ""))[:1000])
        line = json.dumps(d).encode() + b"\n"
        try:
            if final:
                os.set_blocking(1, True)
            os.write(1, line)
        except (BlockingIOError, BrokenPipeError):
            pass
        self._status_t = time.monotonic()

    def handle(self, rec) -> bool:
        """One record; False at CLOSE."""
        if rec.kind == _MESSAGE:
            name, type_name = self.topics.get(rec.topic, ("", ""))
            if rec.flags & BAG and self.bag is not None:
                self.bag.write(name, rec.data, rec.time_ns)
            if rec.flags & RERUN and self.rerun is not None:
                if type_name.endswith("/WingLoads"):
                    self._loads.append(rec.data)
                elif type_name.endswith("/WingModel"):
                    self._to_rerun()
                    self._guard_rerun(self.rerun.log_model, rec.data)
        elif rec.kind == _BATCH:
            self._batch(rec)
        elif rec.kind == _TOPIC:
            d = json.loads(rec.data)
            self.topics[rec.topic] = (d["name"], d["type"])
            if self.bag is not None:
                self.bag.add_topic(d["name"], d["type"], d["qos"])
        elif rec.kind == _CLOSE:
            return False
        return True

    def _batch(self, rec) -> None:
        """A batch record: messages of one size, back to back (``Outputs.write_batch``)."""
        count, size = _BATCH_HEAD.unpack_from(rec.data, 0)
        at = _BATCH_HEAD.size + 8 * count
        times = np.frombuffer(rec.data, "<i8", count, _BATCH_HEAD.size)
        body = memoryview(rec.data)[at:at + count * size]
        name, type_name = self.topics.get(rec.topic, ("", ""))
        if rec.flags & BAG and self.bag is not None:
            self.bag.write_many(name, body, size, times)
        if rec.flags & RERUN and self.rerun is not None:
            if type_name.endswith("/WingLoads"):
                self._to_rerun()                  # the single messages before it first
                self._guard_rerun(self.rerun.log_loads_block, body, size)
            elif type_name.endswith("/WingModel"):
                self._to_rerun()
                for i in range(count):
                    self._guard_rerun(self.rerun.log_model, bytes(body[i * size:(i + 1) * size]))

    def _guard_rerun(self, fn, *args) -> None:
        try:
            fn(*args)
        except Exception as exc:          # a bad message or a viewer gone: report, go on
            self.rerun_error = f"{type(exc).__name__}: {exc}"

    def _to_rerun(self) -> None:
        if self._loads:
            loads, self._loads = self._loads, []
            self._guard_rerun(self.rerun.log_loads, loads)

    def tick(self) -> None:
        if self.bag is not None:
            self.bag.tick()
        if self.rerun is not None:
            self._to_rerun()
            self.rerun.tick()
        if time.monotonic() - self._status_t >= _STATUS_PERIOD:
            allocator.trim()              # free heap back to the system (flat RSS)
            self.status()

    def finish(self, finalize: bool) -> None:
        if self.bag is not None:
            if finalize:
                self.bag.close()
            else:
                self.bag.abandon()
        if self.rerun is not None:
            self._to_rerun()
            self._guard_rerun(self.rerun.close)


def _yield_cpu(nice: int) -> None:
    """Lower this process (and the threads it starts, e.g. Rerun's) below the node: nice,
    and SCHED_BATCH (Linux), so that its wake-ups never preempt the node's callback. Under
    CPU contention it falls behind first, and the node drops output frames, not samples."""
    try:
        os.nice(nice)
    except OSError:
        pass
    if hasattr(os, "sched_setscheduler") and hasattr(os, "SCHED_BATCH"):
        try:
            os.sched_setscheduler(0, os.SCHED_BATCH, os.sched_param(0))
        except OSError:
            pass


def serve(mem_fd: int, commit_fd: int, config: dict) -> int:
    """The output process: records from the ring to the bag and Rerun until CLOSE, SIGTERM
    or the end of the commit pipe (the node is gone)."""
    _yield_cpu(int(config.get("nice", NICE)))
    allocator.tune()
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    term = []
    signal.signal(signal.SIGTERM, lambda *_: term.append(True))
    os.set_blocking(1, False)
    ring = Ring(mem_fd, int(config["capacity"]))
    os.close(mem_fd)
    server = _Server(ring, config)
    allocator.freeze()                    # (set up: Python's full collections stay short)
    server.status(ready=True)
    head, pending, eof, running = 0, b"", False, True
    while running and not term and not eof:
        readable, _, _ = select.select([commit_fd], [], [], 0.05)
        if readable:
            data = os.read(commit_fd, 65536)
            if data:
                h, pending = Ring.heads(pending + data)
                if h is not None:
                    head = max(head, h)
            else:
                eof = True
        n = 0
        for rec in ring.records(head):
            running = server.handle(rec)
            n += 1
            if not running:
                break
            if n % 256 == 0 or rec.kind == _BATCH:
                ring.release()
                server.tick()
        ring.release()
        server.tick()
    finalize = not eof or not running
    server.finish(finalize)
    server.status(final=True, closed=finalize, abandoned=not finalize)
    return 0


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    return serve(int(argv[0]), int(argv[1]), json.loads(argv[2]))


if __name__ == "__main__":
    sys.exit(main())
