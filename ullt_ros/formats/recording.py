"""rosbag2-layout MCAP recording: a bag folder with ``metadata.yaml`` and one ``.mcap``.

The MCAP is what ``ros2 bag record -s mcap`` writes on Jazzy: profile ``ros2``, schemas in
``ros2msg`` encoding (the .msg text, then each nested type after a line of 80 ``=`` and
``MSG: pkg/Type``), ``cdr`` messages, zstd-compressed chunks at zstd level 1 (``ZSTD_LEVEL``:
what rosbag2's MCAP plugin writes, mcap C++'s default), a ``rosbag2`` metadata record;
``metadata.yaml`` (version 9) is written when the bag is closed. Each topic carries the offered
QoS profiles its caller passes (``add_topic``) and the RIHS01 type-description hash that rosidl
generated for its type (``share/<pkg>/msg/<Type>.json`` under the ament prefixes), in the MCAP
channel metadata (``offered_qos_profiles``, ``topic_type_hash``) and in metadata.yaml.
Chunks are flushed to the operating system at least every ``flush_period`` seconds, so a hard
kill loses at most the chunk in progress. Writing happens on a background thread, or in the
caller (``threaded=False``: the node's output process, ``formats.outputs``); an I/O error (full
disk, unwritable path) stops the recording, is reported once through ``error`` and never
raises into the caller.
"""
from __future__ import annotations

import functools
import json
import os
import queue
import re
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

__all__ = ["message_definition", "type_description_hash", "qos_profile", "qos_profiles",
           "qos_profiles_yaml", "metadata_yaml", "BagWriter", "RELIABLE_QOS", "SENSOR_QOS"]

_PRIMITIVES = {"bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16",
               "int32", "uint32", "int64", "uint64", "string", "wstring"}
_SEP = "=" * 80


def _share_dirs():
    seen = []
    for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) + [sys.prefix]:
        if p and p not in seen:
            seen.append(p)
    return [Path(p) / "share" for p in seen]


def _msg_text(pkg: str, name: str) -> str:
    for share in _share_dirs():
        f = share / pkg / "msg" / f"{name}.msg"
        if f.is_file():
            return f.read_text()
    raise FileNotFoundError(f"message definition {pkg}/msg/{name}.msg not found under "
                            f"AMENT_PREFIX_PATH or {sys.prefix}/share")


def _dependencies(pkg: str, text: str):
    for line in text.splitlines():
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        ftype, _, rest = line.partition(" ")
        if "=" in rest:                                # a constant, not a field
            continue
        base = re.sub(r"\[.*\]$", "", re.sub(r"<=\d+", "", ftype))
        if base in _PRIMITIVES:
            continue
        if base == "Header":
            yield "std_msgs", "Header"
        elif "/" in base:
            parts = base.split("/")
            yield parts[0], parts[-1]
        else:
            yield pkg, base


def message_definition(type_name: str) -> str:
    """The ros2msg schema text of ``pkg/msg/Name`` with its nested definitions, as rosbag2
    writes it."""
    pkg, _, name = type_name.split("/")
    root = _msg_text(pkg, name)
    out, seen, todo = [root.rstrip("\n")], set(), list(_dependencies(pkg, root))
    while todo:
        dep = todo.pop(0)
        if dep in seen:
            continue
        seen.add(dep)
        text = _msg_text(*dep)
        out.append(f"{_SEP}\nMSG: {dep[0]}/{dep[1]}\n{text.rstrip(chr(10))}")
        todo.extend(_dependencies(dep[0], text))
    return "\n".join(out) + "\n"


def type_description_hash(type_name: str) -> str:
    """The ``RIHS01_<64 hex>`` hash of ``pkg/msg/Name`` that rosidl wrote into
    ``share/<pkg>/msg/<Name>.json`` (``type_hashes``), or "" if no install has it."""
    pkg, _, name = type_name.split("/")
    for share in _share_dirs():
        f = share / pkg / "msg" / f"{name}.json"
        if f.is_file():
            try:
                hashes = json.loads(f.read_text()).get("type_hashes", [])
            except (OSError, ValueError):
                continue
            for h in hashes:
                if h.get("type_name") == type_name:
                    return str(h.get("hash_string", ""))
    return ""


_INF = {"sec": 9223372036, "nsec": 854775807}
_QOS_KEYS = ("history", "depth", "reliability", "durability", "deadline", "lifespan",
             "liveliness", "liveliness_lease_duration", "avoid_ros_namespace_conventions")
_TIMES = ("deadline", "lifespan", "liveliness_lease_duration")


def _qos(reliability: str, depth: int) -> dict:
    return {"history": "keep_last", "depth": depth, "reliability": reliability,
            "durability": "volatile", "deadline": dict(_INF), "lifespan": dict(_INF),
            "liveliness": "automatic", "liveliness_lease_duration": dict(_INF),
            "avoid_ros_namespace_conventions": False}


RELIABLE_QOS = _qos("reliable", 10)
SENSOR_QOS = _qos("best_effort", 5)


def _time(value) -> dict:
    if isinstance(value, dict):
        return {"sec": int(value["sec"]), "nsec": int(value["nsec"])}
    ns = int(getattr(value, "nanoseconds", value))           # rclpy Duration or int ns
    return {"sec": ns // 10**9, "nsec": ns % 10**9}


def qos_profile(profile) -> dict:
    """One offered QoS profile as rosbag2 (metadata version 9) stores it.

    ``profile``: a dict with the keys of ``RELIABLE_QOS``, an ``rclpy.qos.QoSProfile`` or a
    ``rclpy.topic_endpoint_info.TopicEndpointInfo`` (its ``qos_profile``), read by attribute
    name only (no rclpy import here). Policies become lower-case names (``reliable``,
    ``best_effort``, ``keep_last``, ``transient_local``, ...), durations ``{sec, nsec}``
    (rclpy ``Duration`` or nanoseconds)."""
    profile = getattr(profile, "qos_profile", profile)
    get = profile.get if isinstance(profile, dict) else lambda k: getattr(profile, k)
    out: dict = {}
    for key in _QOS_KEYS:
        value = get(key)
        if key in _TIMES:
            out[key] = _time(value)
        elif key == "depth":
            out[key] = int(value or 0)
        elif key == "avoid_ros_namespace_conventions":
            out[key] = bool(value)
        else:
            out[key] = str(getattr(value, "name", value)).lower()   # enum member or str
    return out


def qos_profiles(qos=None) -> list[dict]:
    """``offered_qos_profiles`` of a topic: ``None`` gives ``[RELIABLE_QOS]``; one profile
    (see ``qos_profile``) or a list of them (one per publisher, e.g. the result of
    ``node.get_publishers_info_by_topic(topic)``; ``[]``: no publisher known) gives their
    list."""
    if qos is None:
        return [qos_profile(RELIABLE_QOS)]
    if isinstance(qos, (list, tuple)):
        return [qos_profile(q) for q in qos]
    return [qos_profile(qos)]


def qos_profiles_yaml(qos, indent: str = "") -> str:
    """The YAML block of ``qos_profiles(qos)`` (``[]`` if empty), each line prefixed with
    ``indent``: the MCAP channel's ``offered_qos_profiles`` string (``indent=""``) and the
    metadata.yaml entry."""
    lines = []
    for p in qos_profiles(qos):
        first = True
        for key, value in p.items():
            lead = indent + ("- " if first else "  ")
            first = False
            if isinstance(value, dict):
                lines.append(f"{lead}{key}:")
                for k2, v2 in value.items():
                    lines.append(f"{indent}    {k2}: {v2}")
            else:
                v = str(value).lower() if isinstance(value, bool) else value
                lines.append(f"{lead}{key}: {v}")
    return "\n".join(lines) if lines else indent + "[]"


def metadata_yaml(topics, files, ros_distro: str = "jazzy") -> str:
    """rosbag2 ``metadata.yaml`` (version 9) of an uncompressed MCAP bag.

    ``topics``: (name, type, offered QoS profiles, type-description hash, message count);
    ``files``: (relative path, start ns, duration ns, message count), in bag order."""
    topics, files = list(topics), list(files)
    used = [f for f in files if f[3]]
    start = min((f[1] for f in used), default=0)
    dur = max((f[1] + f[2] for f in used), default=start) - start
    count = sum(f[3] for f in files)
    lines = ["rosbag2_bagfile_information:", "  version: 9", "  storage_identifier: mcap",
             "  duration:", f"    nanoseconds: {dur}", "  starting_time:",
             f"    nanoseconds_since_epoch: {start}", f"  message_count: {count}",
             "  topics_with_message_count:" + ("" if topics else " []")]
    for name, type_name, qos, type_hash, n in topics:
        profiles = qos_profiles(qos)
        lines += ["    - topic_metadata:", f"        name: {name}", f"        type: {type_name}",
                  "        serialization_format: cdr",
                  "        offered_qos_profiles:" + ("" if profiles else " []")]
        if profiles:
            lines.append(qos_profiles_yaml(profiles, " " * 10))
        lines += [f'        type_description_hash: "{type_hash}"', f"      message_count: {n}"]
    lines += ['  compression_format: ""', '  compression_mode: ""', "  relative_file_paths:"]
    lines += [f"    - {f[0]}" for f in files]
    lines.append("  files:")
    for path, f_start, f_dur, n in files:
        lines += [f"    - path: {path}", "      starting_time:",
                  f"        nanoseconds_since_epoch: {f_start}", "      duration:",
                  f"        nanoseconds: {f_dur}", f"      message_count: {n}"]
    lines += ["  custom_data: ~", f"  ros_distro: {ros_distro}", ""]
    return "\n".join(lines)


def _message_dtype(size: int) -> np.dtype:
    """An MCAP Message record with ``size`` bytes of data, as mcap's ``Message.write`` packs
    it: opcode 0x05, u64 record length, u16 channel, u32 sequence, u64 log and publish time."""
    return np.dtype([("op", "u1"), ("length", "<u8"), ("channel", "<u2"), ("sequence", "<u4"),
                     ("log_time", "<u8"), ("publish_time", "<u8"), ("data", "u1", (size,))])


def _mcap_internals(writer):
    """The private state of an mcap 1.6.0 ``Writer`` that ``Writer.add_message`` and its
    ``ChunkBuilder.add_message`` update, or None if this writer does not have all of it
    (another mcap version, or no chunking: the caller then writes message by message).
    The one place that reaches inside mcap (name-mangled attributes of ``mcap.writer``)::

        statistics      Writer.__statistics: message_count, channel_message_counts,
                        message_start_time, message_end_time
        builder         Writer.__chunk_builder: message_start_time, message_end_time,
                        message_indices {channel: MessageIndex}, num_messages,
                        record_writer._buffer (the chunk's records, a BytesIO)
        chunk_size      Writer.__chunk_size
        maybe_finalize  Writer.__maybe_finalize_chunk (called after each add_message)

    and a ``mcap.records.MessageIndex`` subclass that writes its records at once
    (``__finalize_chunk`` writes each message index with ``index.write(record_builder)``).
    """
    if not _FAST_BAG:
        return None
    try:
        from mcap.data_stream import RecordBuilder
        from mcap.opcode import Opcode
        from mcap.records import MessageIndex
        stats = writer._Writer__statistics
        builder = writer._Writer__chunk_builder
        chunk_size = writer._Writer__chunk_size
        maybe_finalize = writer._Writer__maybe_finalize_chunk
        for obj, names in ((stats, ("message_count", "channel_message_counts",
                                    "message_start_time", "message_end_time")),
                           (builder, ("message_start_time", "message_end_time",
                                      "message_indices", "num_messages", "record_writer"))):
            for attr in names:
                getattr(obj, attr)
        buffer = builder.record_writer._buffer
        for attr in ("start_record", "write2", "write4", "write", "finish_record"):
            getattr(RecordBuilder, attr)
        if not (callable(buffer.tell) and callable(buffer.write) and callable(maybe_finalize)
                and isinstance(chunk_size, int) and isinstance(builder.message_indices, dict)):
            return None
    except (AttributeError, ImportError):
        return None
    return stats, builder, chunk_size, maybe_finalize, _bulk_index(MessageIndex, Opcode)


#: zstd level of the chunks: 1, as rosbag2's MCAP plugin writes them (mcap C++'s
#: CompressionLevel::Default); mcap's Python writer calls ``zstandard.compress`` at its
#: default, 3, which took 7 us a 1.7 kB WingLoads against 3.4 at level 1, for the same size
#: (compression ratio 2.48 against 2.49)
ZSTD_LEVEL = 1


class _ZstdAtLevel:
    """The ``zstandard`` module as mcap's writer sees it, compressing at ``ZSTD_LEVEL``."""

    def __init__(self, module):
        self._module = module

    def compress(self, data, level: int = ZSTD_LEVEL) -> bytes:
        return self._module.compress(data, ZSTD_LEVEL)

    def __getattr__(self, name):
        return getattr(self._module, name)


def _zstd_level() -> None:
    """Make mcap's writer compress chunks at ``ZSTD_LEVEL``: for the whole process, every
    mcap ``Writer`` in it (the first BagWriter with zstd does it, once; left alone if mcap's
    module no longer calls ``zstandard.compress``)."""
    import mcap.writer as mw
    z = getattr(mw, "zstandard", None)
    if z is not None and not isinstance(z, _ZstdAtLevel) and hasattr(z, "compress"):
        mw.zstandard = _ZstdAtLevel(z)              # type: ignore[assignment]


@functools.cache
def _bulk_index(message_index, opcode):
    """mcap's ``MessageIndex`` whose ``write`` packs its (log_time, offset) records with numpy
    in one write: the bytes of ``MessageIndex.write``, without its two calls a message."""
    class BulkMessageIndex(message_index):
        def write(self, stream):
            stream.start_record(opcode.MESSAGE_INDEX)
            stream.write2(self.channel_id)
            stream.write4(len(self.records) * 16)
            stream.write(np.array(self.records, dtype="<u8").reshape(-1).tobytes())
            stream.finish_record()
    return BulkMessageIndex


def _append_messages(writer, channel_id: int, sequence: int, view: memoryview, size: int,
                     times: np.ndarray) -> bool:
    """Append ``len(times)`` messages of ``size`` bytes (``view``) on ``channel_id``, with
    sequences from ``sequence`` and publish time = log time, to the mcap ``writer``'s chunk in
    progress exactly as that many ``add_message`` calls would: the same record bytes, message
    indexes, statistics and chunk boundaries (a chunk is finalized after the first message
    that takes it past ``chunk_size``). False, nothing written, if the writer's internals are
    not mcap 1.6.0's or a value would not pack (the caller then writes message by message)."""
    internals = _mcap_internals(writer)
    count = len(times)
    if internals is None or count == 0 or int(times.min()) < 0 \
            or not 0 <= channel_id < 2 ** 16 or not 0 <= sequence <= 2 ** 32 - count:
        return False
    stats, builder, chunk_size, maybe_finalize, bulk_index = internals
    record = 9 + 22 + size                         # opcode, u64 length, header, data
    records = np.empty(count, _message_dtype(size))
    records["op"] = 0x05                           # mcap.opcode.Opcode.MESSAGE
    records["length"] = 22 + size
    records["channel"] = channel_id
    records["sequence"] = np.arange(sequence, sequence + count, dtype=np.uint64)
    records["log_time"] = times
    records["publish_time"] = times
    records["data"] = np.frombuffer(view, np.uint8, count * size).reshape(count, size)
    raw = records.view(np.uint8).reshape(-1)
    t_list = times.tolist()
    # Writer.add_message: the statistics (min / max of the batch give what it gives one by one)
    lo, hi = min(t_list), max(t_list)
    stats.message_start_time = lo if stats.message_count == 0 \
        else min(lo, stats.message_start_time)
    stats.message_end_time = max(hi, stats.message_end_time)
    stats.channel_message_counts[channel_id] += count
    stats.message_count += count
    i = 0
    while i < count:                               # ChunkBuilder.add_message, chunk by chunk
        buffer = builder.record_writer._buffer     # (a new BytesIO after each chunk)
        start = buffer.tell()
        # add_message finalizes after the first message that takes the chunk past chunk_size
        j = min(count, i + max(1, (chunk_size - start) // record + 1))
        seg = t_list[i:j]
        lo, hi = min(seg), max(seg)
        builder.message_start_time = lo if builder.num_messages == 0 \
            else min(builder.message_start_time, lo)
        builder.message_end_time = max(builder.message_end_time, hi)
        index = builder.message_indices.get(channel_id)
        if type(index) is not bulk_index:          # (add_message appends to it as well)
            index = builder.message_indices[channel_id] = bulk_index(
                channel_id=channel_id, records=index.records if index else [])
        index.records.extend(zip(seg, range(start, start + (j - i) * record, record)))
        builder.num_messages += j - i
        buffer.write(raw[i * record:j * record])
        maybe_finalize()
        i = j
    return True


_FAST_BAG = True                     # False: always message by message (tests: the fallback)


@dataclass
class _Topic:
    name: str
    type: str
    qos: list                       # offered QoS profiles (dicts, see qos_profile)
    type_hash: str = ""
    channel_id: int = -1
    count: int = 0


@dataclass
class BagWriter:
    """Write a rosbag2 bag folder ``path`` (created; must not exist or be empty).

    ``threaded`` (default): ``write`` queues and a background thread encodes and compresses;
    otherwise ``write`` does it in the caller (the output process, which has nothing else to
    do) and ``tick`` flushes the chunk in progress when ``flush_period`` has passed."""
    path: str
    chunk_size: int = 256 * 1024
    flush_period: float = 1.0
    compression: str = "zstd"
    threaded: bool = True
    topics: dict = field(default_factory=dict)
    error: str = ""

    def __post_init__(self):
        self._q: queue.SimpleQueue = queue.SimpleQueue()
        self._closed = False
        self._start_ns = None
        self._end_ns = None
        self._count = 0
        self._dropped = 0
        self._last_flush = time.monotonic()
        self._thread = None
        folder = Path(self.path)
        try:
            if folder.exists() and any(folder.iterdir()):
                raise FileExistsError(f"bag folder {folder} exists and is not empty")
            folder.mkdir(parents=True, exist_ok=True)
            self.mcap_path = folder / f"{folder.name}_0.mcap"
            try:
                from mcap.writer import CompressionType, Writer   # only when recording
            except ImportError:
                raise RuntimeError("recording needs the Python package mcap "
                                   "(pip install mcap==1.6.0, see README)") from None
            self._file = open(self.mcap_path, "wb")
            comp = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4,
                    "none": CompressionType.NONE}[self.compression]
            if comp == CompressionType.ZSTD:
                _zstd_level()
            self._writer = Writer(self._file, chunk_size=self.chunk_size, compression=comp,
                                  enable_data_crcs=True)
            self._writer.start(profile="ros2", library="ullt_ros")
        except (OSError, KeyError) as exc:
            self.error = f"cannot record to {self.path}: {exc}"
            self._writer = None
            return
        if self.threaded:
            self._thread = threading.Thread(target=self._run, name="ullt_bag_writer",
                                            daemon=True)
            self._thread.start()

    @property
    def ok(self) -> bool:
        return not self.error

    @property
    def message_count(self) -> int:
        return self._count

    @property
    def dropped(self) -> int:
        """Messages not recorded (after an error, after close, or to an undeclared topic)."""
        return self._dropped

    def add_topic(self, name: str, type_name: str, qos=None) -> None:
        """Declare a topic before writing to it (its schema and type hash are looked up now).

        ``qos``: the QoS offered by the topic's publisher(s), as rosbag2 records it: ``None``
        (``RELIABLE_QOS``), one profile or a list of them, each a dict like ``RELIABLE_QOS``,
        an ``rclpy.qos.QoSProfile`` or a ``TopicEndpointInfo``, e.g. for a topic the node
        publishes ``add_topic(topic, type_name, publisher.qos_profile)`` and for one it
        subscribes to ``add_topic(topic, type_name, node.get_publishers_info_by_topic(topic))``
        (see ``qos_profile``). It is written as given into the MCAP channel and metadata.yaml.
        """
        if name in self.topics:
            return
        t = _Topic(name, type_name, qos_profiles(qos), type_description_hash(type_name))
        self.topics[name] = t
        try:
            definition = message_definition(type_name)
        except OSError as exc:
            self._fail(f"no schema for {type_name}: {exc}")
            return
        if self._thread is not None:
            self._q.put(("topic", t, definition))
        elif self._writer is not None and not self._closed:
            self._guard(self._register, t, definition)

    def write(self, topic: str, data: bytes, log_time_ns: int, publish_time_ns: int | None = None):
        """Record one serialized (CDR) message; never raises (threaded: never blocks on I/O)."""
        if self.error or self._closed or topic not in self.topics:
            self._dropped += 1
            return
        pub = log_time_ns if publish_time_ns is None else publish_time_ns
        if self._thread is not None:
            self._q.put(("msg", topic, data, log_time_ns, pub))
        else:
            self._guard(self._add, topic, data, log_time_ns, pub)
            self.tick()

    def write_many(self, topic: str, data, size: int, log_times_ns) -> None:
        """Record ``len(log_times_ns)`` serialized messages of ``size`` bytes each, back to
        back in the bytes-like ``data`` (publish time = log time). The file is byte-identical
        to ``write(topic, data[i * size:(i + 1) * size], log_times_ns[i])`` for each i (the
        MCAP Message records are built at once, see ``_append_messages``); unthreaded, the
        chunk in progress is flushed on time (``tick``) once, after the batch."""
        times = np.asarray(log_times_ns, dtype=np.int64).reshape(-1)
        count = len(times)
        if count == 0:
            return
        if self.error or self._closed or topic not in self.topics:
            self._dropped += count
            return
        view = memoryview(data).cast("B")
        if len(view) < count * size:
            raise ValueError(f"write_many: {len(view)} bytes for {count} x {size}")
        if self._thread is not None:
            self._q.put(("many", topic, bytes(view[:count * size]), size, times.copy()))
        else:
            self._guard(self._add_many, topic, view, size, times)
            self.tick()

    def tick(self) -> None:
        """Unthreaded: flush the chunk in progress if ``flush_period`` has passed."""
        if self._thread is None and self._writer is not None and not self._closed \
                and time.monotonic() - self._last_flush >= self.flush_period:
            self._guard(self._flush)

    def close(self, timeout: float = 10.0) -> None:
        """Write the remaining messages, the MCAP summary and metadata.yaml."""
        if self._closed:
            return
        self._closed = True
        if self._writer is None:
            return
        if self._thread is not None:
            self._q.put(("close",))
            self._thread.join(timeout)
        else:
            self._close_file(finish=True)

    def abandon(self) -> None:
        """Unthreaded: flush what was written and close the file without the summary and
        metadata.yaml: the bag a killed recorder leaves (recoverable, reported as such)."""
        if self._closed or self._thread is not None:
            return
        self._closed = True
        if self._writer is not None:
            self._guard(self._flush)
            self._file.close()

    # -- writing (the writer thread, or the caller when unthreaded) -------------------------
    def _fail(self, message: str) -> None:
        if not self.error:
            self.error = message

    def _guard(self, fn, *args) -> None:
        if self.error:
            return
        try:
            fn(*args)
        except Exception as exc:           # I/O error (full disk) or anything else:
            self._fail(f"recording stopped: {type(exc).__name__}: {exc}")  # report, go on

    def _flush(self) -> None:
        self._writer.flush()                   # finish the chunk: it reaches the OS
        self._last_flush = time.monotonic()

    def _register(self, t: _Topic, definition: str) -> None:
        w = self._writer
        sid = w.register_schema(name=t.type, encoding="ros2msg", data=definition.encode())
        t.channel_id = w.register_channel(
            topic=t.name, message_encoding="cdr", schema_id=sid,
            metadata={"offered_qos_profiles": qos_profiles_yaml(t.qos),
                      "topic_type_hash": t.type_hash})

    def _add(self, name: str, data: bytes, log_ns: int, pub_ns: int) -> None:
        t = self.topics[name]
        if t.channel_id < 0:
            return
        self._writer.add_message(channel_id=t.channel_id, log_time=log_ns, publish_time=pub_ns,
                                 sequence=t.count, data=data)
        t.count += 1
        self._count += 1
        self._start_ns = log_ns if self._start_ns is None else min(self._start_ns, log_ns)
        self._end_ns = log_ns if self._end_ns is None else max(self._end_ns, log_ns)

    def _add_many(self, name: str, data, size: int, times: np.ndarray) -> None:
        t = self.topics[name]
        if t.channel_id < 0:
            return
        view = memoryview(data).cast("B")
        if not _append_messages(self._writer, t.channel_id, t.count, view, size, times):
            for i, ti in enumerate(times.tolist()):       # another mcap: message by message
                self._add(name, bytes(view[i * size:(i + 1) * size]), ti, ti)
            return
        t.count += len(times)
        self._count += len(times)
        lo, hi = int(times.min()), int(times.max())
        self._start_ns = lo if self._start_ns is None else min(self._start_ns, lo)
        self._end_ns = hi if self._end_ns is None else max(self._end_ns, hi)

    def _close_file(self, finish: bool) -> None:
        try:
            if finish and not self.error:
                self._finish()
        except Exception as exc:
            self._fail(f"recording not finalized: {type(exc).__name__}: {exc}")
        finally:
            self._file.close()

    def _run(self) -> None:
        while True:
            try:
                item = self._q.get(timeout=self.flush_period)
            except queue.Empty:
                item = None
            if item is not None and item[0] == "close":
                self._close_file(finish=True)
                return
            if item is None or time.monotonic() - self._last_flush >= self.flush_period:
                self._guard(self._flush)
            if item is None:
                continue
            if item[0] == "topic":
                self._guard(self._register, item[1], item[2])
            elif item[0] == "many":
                self._guard(self._add_many, *item[1:])
            else:
                self._guard(self._add, *item[1:])

    def _metadata_yaml(self) -> str:
        start = self._start_ns or 0
        dur = (self._end_ns or start) - start
        topics = [(t.name, t.type, t.qos, t.type_hash, t.count) for t in self.topics.values()]
        return metadata_yaml(topics, [(self.mcap_path.name, start, dur, self._count)])

    def _finish(self) -> None:
        text = self._metadata_yaml()
        self._writer.add_metadata("rosbag2", {"serialized_metadata": text, "ROS_DISTRO": "jazzy"})
        self._writer.finish()
        (Path(self.path) / "metadata.yaml").write_text(text)
