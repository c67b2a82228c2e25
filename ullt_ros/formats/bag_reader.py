"""Read any rosbag2 bag as raw CDR messages; give a killed recording back its metadata.

``read_bag`` reads what a ROS 2 Jazzy user records: a bag folder (``metadata.yaml``) with MCAP
or sqlite3 (``.db3``) storage, uncompressed or zstd-compressed per file or per message, or a
bare ``.mcap`` / ``.db3`` file, through ``rosbags.rosbag2.Reader``. An MCAP that rosbags
refuses or cannot finish (no summary or footer after a kill, truncated, bad CRC, garbage,
bytes after the end) is read again with the streaming ``mcap`` reader, which returns every
message before the damage; what happened is told in ``BagContents.problems``. Messages are
returned as recorded (CDR with its 4-byte encapsulation header): decoding is the caller's.

``reindex`` writes the ``metadata.yaml`` of a bag folder whose recorder was killed (as
``ros2 bag reindex`` does) and first rewrites an MCAP without a valid end into a complete one.
No ROS package is imported here.
"""
from __future__ import annotations

import os
import zlib
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path

from typing import TYPE_CHECKING

import yaml

if TYPE_CHECKING:                  # mcap, rosbags and zstandard are imported where used
    from mcap.writer import Writer

from ullt_ros.formats.recording import metadata_yaml

__all__ = ["BagRecord", "BagContents", "BagReadError", "read_bag", "reindex"]

_MAGIC = b"\x89MCAP0\r\n"
_DATA_END = b"\x0f" + (4).to_bytes(8, "little")      # opcode and length of a Data End record


class BagReadError(RuntimeError):
    """The path is no bag: missing, no storage file in the folder, not MCAP or sqlite3."""


@dataclass
class BagRecord:
    topic: str
    type_name: str            # e.g. ullt_msgs/msg/WingKinematics
    log_time_ns: int
    data: bytes               # serialized CDR message, encapsulation header included


@dataclass
class BagContents:
    records: list[BagRecord] = field(default_factory=list)   # in log-time order
    problems: list[str] = field(default_factory=list)        # what could not be read
    storage: str = ""                                        # "mcap" or "sqlite3"
    compression: str = "none"                                # "none", "file:zstd", "message:zstd"
    topics: dict[str, tuple[str, int]] = field(default_factory=dict)  # name -> (type, count)


_Want = Callable[[str, str], bool]


def read_bag(path, topics: Iterable[str] | None = None,
             types: Iterable[str] | None = None) -> BagContents:
    """The messages of a bag folder or bag file, optionally only of the given topic names
    and/or type names (``pkg/msg/Name``).

    ``topics`` of the result counts every topic of the bag (as its index reports it, or as
    read from a damaged file). Raises ``BagReadError`` only when ``path`` is no bag at all;
    a damaged bag gives what was read and ``problems``.
    """
    p = Path(path)
    names, kinds = set(topics or ()), set(types or ())

    def want(topic: str, type_name: str) -> bool:
        return (not names or topic in names) and (not kinds or type_name in kinds)

    if not p.exists():
        raise BagReadError(f"{p}: no such bag folder or bag file")
    if p.is_dir() and not (p / "metadata.yaml").is_file():
        # a recorder that was killed writes no metadata.yaml: read its storage files
        files = sorted([*p.glob("*.mcap"), *p.glob("*.db3")])
        if not files:
            raise BagReadError(f"{p}: no metadata.yaml and no .mcap or .db3 file in the bag "
                               f"folder")
        parts = [_read(f, want) for f in files]
    else:
        parts = [_read(p, want)]
    out = BagContents(storage=parts[0].storage, compression=parts[0].compression)
    for part in parts:
        out.records += part.records
        out.problems += part.problems
        for name, (type_name, n) in part.topics.items():
            out.topics[name] = (type_name, out.topics.get(name, ("", 0))[1] + n)
    out.records.sort(key=lambda r: r.log_time_ns)           # stable: file order on ties
    return out


def _read(p: Path, want: _Want) -> BagContents:
    """One bag folder with metadata.yaml, or one storage file."""
    from rosbags.rosbag2 import Reader
    info, problems = _metadata(p) if p.is_dir() else ({}, [])
    mode, fmt = info.get("compression_mode") or "", info.get("compression_format") or ""
    if p.is_dir():
        storage = str(info.get("storage_identifier", "mcap"))
    elif p.suffix == ".db3":
        storage = "sqlite3"
    elif _is_mcap(p):
        storage = "mcap"
        if p.suffix == ".zstd":
            mode, fmt = "file", "zstd"
        elif not _has_magic(p):
            raise BagReadError(f"{p}: not an MCAP file (it does not start with the MCAP magic)")
    else:
        raise BagReadError(f"{p}: not a rosbag2 bag (expected a bag folder, an .mcap or a "
                           f".db3 file)")
    part = BagContents(storage=storage, compression=_compression(mode, fmt), problems=problems)
    try:
        with Reader(p) as reader:
            part.compression = _compression(reader.compression_mode, reader.compression_format)
            part.topics = {name: (t.msgtype or "", t.msgcount)
                           for name, t in reader.topics.items()}
            conns = [c for c in reader.connections if want(c.topic, c.msgtype)]
            if conns:
                for conn, log_ns, data in reader.messages(conns):
                    part.records.append(BagRecord(conn.topic, conn.msgtype, log_ns, bytes(data)))
        # rosbags reads through the index and checks chunk CRCs only: check the rest
        damage = [] if storage != "mcap" or mode == "file" else \
            [m for f in _mcap_files(p, info) if (m := _mcap_damage(f))]
        if not damage:
            return part
        error = None
    except Exception as exc:                  # refused or failed: damaged, summary-less, ...
        error, damage = exc, []
    files = _mcap_files(p, info) if storage == "mcap" else []
    if not files:
        part.problems.append(f"{p}: read stopped after {len(part.records)} messages: "
                             f"{type(error).__name__}: {error}")
        return part
    # MCAP: read again sequentially, up to the damage
    part.records, part.topics, n_problems = [], {}, len(part.problems)
    for f in files:
        _stream_mcap(f, mode == "message", want, part)
    if len(part.problems) == n_problems:      # the damage did not stop the sequential read
        part.problems += damage
    return part


def _metadata(folder: Path) -> tuple[dict, list[str]]:
    meta = folder / "metadata.yaml"
    try:
        return yaml.safe_load(meta.read_text())["rosbag2_bagfile_information"] or {}, []
    except Exception as exc:
        return {}, [(f"{meta}: unreadable metadata ({type(exc).__name__}: {exc}); the .mcap "
                     f"files of the folder were read instead")]


def _mcap_files(p: Path, info: dict) -> list[Path]:
    if p.is_file():
        return [p]
    files = [p / Path(f).name for f in info.get("relative_file_paths") or []]
    return [f for f in files if f.is_file()] or sorted(p.glob("*.mcap"))


def _is_mcap(p: Path) -> bool:
    return p.suffix == ".mcap" or p.name.endswith(".mcap.zstd") or _has_magic(p)


def _has_magic(p: Path) -> bool:
    with open(p, "rb") as f:
        return f.read(8) == _MAGIC


def _compression(mode, fmt) -> str:
    mode = (mode or "").lower()
    return f"{mode}:{fmt or 'zstd'}" if mode and mode != "none" else "none"


def _describe(exc: Exception, at_end: bool) -> str:
    from mcap.exceptions import EndOfFile
    if at_end or isinstance(exc, EndOfFile):
        return ("truncated: the file ends before the MCAP footer (recorder killed, disk full "
                "or incomplete copy)")
    return f"{type(exc).__name__}: {str(exc) or 'corrupt file'}"


def _mcap_damage(f: Path) -> str:
    """What is wrong with the complete MCAP ``f`` (data section or summary CRC mismatch),
    or "" (CRCs match or are not recorded)."""
    size = f.stat().st_size
    with open(f, "rb") as s:
        s.seek(size - 37)                     # footer: opcode, length, summary start,
        footer = s.read(29)                   # summary offset start, summary CRC; magic
        summary_start = int.from_bytes(footer[9:17], "little")
        summary_crc = int.from_bytes(footer[25:29], "little")
        data_end = (summary_start or size - 37) - 13          # the Data End record
        s.seek(data_end)
        rec = s.read(13)
        data_crc = int.from_bytes(rec[9:], "little") if rec[:9] == _DATA_END else 0
        if data_crc and _crc(s, 0, data_end) != data_crc:
            return f"{f}: data section CRC mismatch: the file is damaged"
        if summary_start and summary_crc and _crc(s, summary_start, size - 12) != summary_crc:
            return f"{f}: summary CRC mismatch: the index at the end of the file is damaged"
    return ""


def _crc(s, start: int, stop: int) -> int:
    s.seek(start)
    crc, left = 0, stop - start
    while left > 0 and (block := s.read(min(1 << 20, left))):
        crc, left = zlib.crc32(block, crc), left - len(block)
    return crc


def _stream_mcap(f: Path, message_zstd: bool, want: _Want, part: BagContents) -> None:
    """Every message of ``f`` up to the first damage, with the streaming mcap reader."""
    import zstandard
    from mcap.records import Channel, Message, Schema
    from mcap.stream_reader import StreamReader
    schemas: dict[int, str] = {}
    channels: dict[int, tuple[str, str]] = {}
    n = 0
    size = f.stat().st_size
    if f.suffix != ".zstd" and not _has_magic(f):
        part.problems.append(f"{f}: not an MCAP file (it does not start with the MCAP magic); "
                             f"nothing was read from it")
        return
    with open(f, "rb") as raw:
        stream = zstandard.ZstdDecompressor().stream_reader(raw) if f.suffix == ".zstd" else raw
        try:
            for rec in StreamReader(stream, validate_crcs=True).records:
                if isinstance(rec, Schema):
                    schemas[rec.id] = rec.name
                elif isinstance(rec, Channel):
                    channels[rec.id] = (rec.topic, schemas.get(rec.schema_id, ""))
                    part.topics.setdefault(rec.topic, (channels[rec.id][1], 0))
                elif isinstance(rec, Message):
                    topic, type_name = channels.get(rec.channel_id, ("", ""))
                    n += 1
                    part.topics[topic] = (type_name, part.topics.get(topic, ("", 0))[1] + 1)
                    if want(topic, type_name):
                        data = (zstandard.ZstdDecompressor().decompressobj().decompress(rec.data)
                                if message_zstd else rec.data)
                        part.records.append(BagRecord(topic, type_name, rec.log_time, data))
        except Exception as exc:              # truncated chunk, bad CRC, garbage: keep the rest
            pos = raw.tell()
            part.problems.append(f"{f}: read stopped after {n} messages (at byte {pos} of "
                                 f"{size}): {_describe(exc, pos >= size)}")
            return
        end = stream.tell()
        extra = 0
        while chunk := stream.read(1 << 20):
            extra += len(chunk)
    if extra:
        part.problems.append(f"{f}: {extra} bytes of unexpected data after the end of the MCAP "
                             f"(offset {end}); they were not read")


# -- reindex ----------------------------------------------------------------------------------
@dataclass
class _Scan:
    """What one MCAP file holds, read to its end or its first damage (``error``)."""
    channels: dict = field(default_factory=dict)     # id -> (topic, type, qos list, type hash)
    counts: dict = field(default_factory=dict)       # channel id -> messages
    start: int | None = None
    end: int | None = None
    ros_distro: str = ""
    error: str = ""

    @property
    def count(self) -> int:
        return sum(self.counts.values())


def reindex(bag_dir, force: bool = False) -> Path:
    """Write ``metadata.yaml`` (rosbag2 version 9) of a bag folder from its MCAP files, as
    ``ros2 bag reindex`` does; returns its path.

    For a recording that never finished (killed recorder: no MCAP summary or footer), each
    MCAP without a valid end is first rewritten into a complete MCAP holding every message
    before the damage (zstd chunks, same schemas, channels, times and sequence numbers); the
    original file is kept beside it as ``<name>.mcap.orig``. Afterwards the folder opens with
    ``rosbags.rosbag2.Reader`` and ``ros2 bag play``. An existing metadata.yaml is an error
    unless ``force``.
    """
    folder = Path(bag_dir)
    meta = folder / "metadata.yaml"
    if not folder.is_dir():
        raise BagReadError(f"{folder}: no such bag folder")
    if meta.exists() and not force:
        raise FileExistsError(f"{meta} exists; not overwritten (reindex(..., force=True) "
                              f"rewrites it)")
    files = sorted(folder.glob("*.mcap"))
    if not files:
        raise BagReadError(f"{folder}: no .mcap file to reindex (only MCAP bags are supported)")
    topics: dict[tuple[str, str], list] = {}
    entries, distro = [], ""
    for f in files:
        scan = _scan_mcap(f)
        if scan.error:
            scan = _repair(f)
        for cid, (topic, type_name, qos, type_hash) in scan.channels.items():
            t = topics.setdefault((topic, type_name), [topic, type_name, qos, type_hash, 0])
            t[4] += scan.counts.get(cid, 0)
        start = scan.start or 0
        entries.append((f.name, start, (scan.end or start) - start, scan.count))
        distro = distro or scan.ros_distro
    text = metadata_yaml([tuple(t) for t in topics.values()], entries,
                         ros_distro=distro or os.environ.get("ROS_DISTRO") or "jazzy")
    tmp = meta.with_name("metadata.yaml.tmp")
    tmp.write_text(text)
    tmp.replace(meta)
    return meta


def _repair(f: Path) -> _Scan:
    from mcap.writer import CompressionType, Writer
    backup, tmp = f.with_name(f.name + ".orig"), f.with_name(f.name + ".tmp")
    if backup.exists():
        raise FileExistsError(f"{backup} exists; move it away to repair {f}")
    with open(tmp, "wb") as out:
        writer = Writer(out, compression=CompressionType.ZSTD, enable_data_crcs=True)
        scan = _scan_mcap(f, writer)
        if scan.error.startswith("no MCAP header"):
            out.close()
            tmp.unlink()
            raise BagReadError(f"{f}: not an MCAP file ({scan.error})")
        writer.finish()
    f.rename(backup)
    tmp.replace(f)
    return scan


def _scan_mcap(f: Path, writer: Writer | None = None) -> _Scan:
    """Read ``f`` with the streaming reader; with ``writer``, copy what was read into it."""
    from mcap.records import Attachment, Channel, Header, Message, Metadata, Schema
    from mcap.stream_reader import StreamReader
    scan = _Scan(error="no MCAP header")
    schema_names: dict[int, str] = {}
    schema_ids: dict[int, int] = {0: 0}               # this file's id -> writer's id
    channel_ids: dict[int, int] = {}
    with open(f, "rb") as stream:
        try:
            for rec in StreamReader(stream, validate_crcs=True).records:
                if isinstance(rec, Header):
                    scan.error = ""
                    if writer is not None:
                        writer.start(profile=rec.profile, library=rec.library or "ullt_ros")
                elif isinstance(rec, Schema) and rec.id not in schema_names:
                    schema_names[rec.id] = rec.name
                    if writer is not None:
                        schema_ids[rec.id] = writer.register_schema(rec.name, rec.encoding,
                                                                    rec.data)
                elif isinstance(rec, Channel) and rec.id not in scan.channels:
                    qos = yaml.safe_load(rec.metadata.get("offered_qos_profiles") or "[]")
                    scan.channels[rec.id] = (rec.topic, schema_names.get(rec.schema_id, ""),
                                             qos if isinstance(qos, list) else [],
                                             rec.metadata.get("topic_type_hash", ""))
                    if writer is not None:
                        channel_ids[rec.id] = writer.register_channel(
                            rec.topic, rec.message_encoding, schema_ids.get(rec.schema_id, 0),
                            dict(rec.metadata))
                elif isinstance(rec, Message) and rec.channel_id in scan.channels:
                    scan.counts[rec.channel_id] = scan.counts.get(rec.channel_id, 0) + 1
                    scan.start = rec.log_time if scan.start is None else min(scan.start,
                                                                             rec.log_time)
                    scan.end = rec.log_time if scan.end is None else max(scan.end, rec.log_time)
                    if writer is not None:
                        writer.add_message(channel_ids[rec.channel_id], rec.log_time, rec.data,
                                           rec.publish_time, rec.sequence)
                elif isinstance(rec, Metadata):
                    if rec.name == "rosbag2":
                        scan.ros_distro = rec.metadata.get("ROS_DISTRO", "")
                    if writer is not None:
                        writer.add_metadata(rec.name, dict(rec.metadata))
                elif isinstance(rec, Attachment) and writer is not None:
                    writer.add_attachment(rec.create_time, rec.log_time, rec.name,
                                          rec.media_type, rec.data)
            if stream.read(1):
                scan.error = "unexpected data after the end of the MCAP"
        except Exception as exc:
            scan.error = scan.error or _describe(exc, stream.tell() >= f.stat().st_size)
    return scan
