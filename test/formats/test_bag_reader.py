"""Reading rosbag2 bags (``ullt_ros.formats.bag_reader``) and the QoS / type hashes that
``BagWriter`` records. Real files only: bags written by ``rosbags.rosbag2.Writer`` in every
storage and compression mode, and by our ``BagWriter`` (complete, killed, damaged).
WingKinematics messages are serialized with rosbags' typestore, registered with
msg_defs/msg/WingKinematics.msg, and checked with the project's own decoder."""
from __future__ import annotations

import json
import math
import random
import shutil
import sys
import time
from pathlib import Path

import pytest
import yaml
from rosbags.interfaces import QosReliability
from rosbags.rosbag2 import CompressionFormat, CompressionMode, Reader, StoragePlugin, Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from ullt_ros.formats.bag_reader import BagReadError, read_bag, reindex
from ullt_ros.formats.cdr import decode_kinematics
from ullt_ros.formats.messages import KINEMATICS_TYPE
from ullt_ros.formats.recording import SENSOR_QOS, BagWriter, type_description_hash

REPO = Path(__file__).resolve().parents[2]
BOOL = "std_msgs/msg/Bool"
T0 = 1_700_000_000 * 10**9
N = 60


@pytest.fixture(scope="module")
def typestore():
    ts = get_typestore(Stores.ROS2_JAZZY)
    ts.register(get_types_from_msg((REPO / "msg_defs/msg/WingKinematics.msg").read_text(),
                                   KINEMATICS_TYPE))
    return ts


def kinematics_cdr(ts, ns: int, heave: float) -> bytes:
    t = ts.types
    msg = t[KINEMATICS_TYPE](
        header=t["std_msgs/msg/Header"](
            stamp=t["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9),
            frame_id="wing"),
        freestream_speed=1.0, heave=heave, pitch=0.1, flap=0.0, heave_rate=math.nan,
        pitch_rate=math.nan, flap_rate=math.nan, heave_accel=math.nan, pitch_accel=math.nan,
        flap_accel=math.nan, pitch_pivot=0.25)
    return bytes(ts.serialize_cdr(msg, KINEMATICS_TYPE))


def bool_cdr(v: bool) -> bytes:
    return b"\x00\x01\x00\x00" + (b"\x01" if v else b"\x00")


def stamp(i: int) -> int:
    return T0 + i * 5_000_000                       # 200 samples/s


def write_rosbags(ts, path: Path, storage: StoragePlugin, mode: CompressionMode,
                  extra: dict | None = None) -> dict:
    """A bag with N WingKinematics on /wk and N Bools on /flag (half a step later);
    ``extra``: index -> data written on /wk instead. Returns topic -> [(log ns, bytes)]."""
    written = {"/wk": [], "/flag": []}
    w = Writer(path, version=9, storage_plugin=storage)
    w.set_compression(mode, CompressionFormat.ZSTD)
    with w:
        wk = w.add_connection("/wk", KINEMATICS_TYPE, typestore=ts)
        flag = w.add_connection("/flag", BOOL, typestore=ts)
        for i in range(N):
            data = (extra or {}).get(i) or kinematics_cdr(ts, stamp(i), 0.001 * i)
            w.write(wk, stamp(i), data)
            written["/wk"].append((stamp(i), data))
            w.write(flag, stamp(i) + 2_500_000, bool_cdr(i % 2 == 0))
            written["/flag"].append((stamp(i) + 2_500_000, bool_cdr(i % 2 == 0)))
    return written


# ------------------------------------------------------------------------------------------
# any rosbag2 bag
# ------------------------------------------------------------------------------------------
@pytest.mark.parametrize("mode", [CompressionMode.NONE, CompressionMode.FILE,
                                  CompressionMode.MESSAGE], ids=["none", "file", "message"])
@pytest.mark.parametrize("storage", [StoragePlugin.MCAP, StoragePlugin.SQLITE3],
                         ids=["mcap", "sqlite3"])
def test_reads_every_storage_and_compression(typestore, tmp_path, storage, mode):
    bag = tmp_path / "bag"
    written = write_rosbags(typestore, bag, storage, mode)
    c = read_bag(bag)
    assert c.problems == []
    assert c.storage == storage.name.lower()
    assert c.compression == ("none" if mode == CompressionMode.NONE
                             else f"{mode.name.lower()}:zstd")
    assert c.topics == {"/wk": (KINEMATICS_TYPE, N), "/flag": (BOOL, N)}
    assert [r.log_time_ns for r in c.records] == sorted(r.log_time_ns for r in c.records)
    assert len(c.records) == 2 * N
    wk = [r for r in c.records if r.topic == "/wk"]
    assert all(r.type_name == KINEMATICS_TYPE for r in wk)
    assert [(r.log_time_ns, r.data) for r in wk] == written["/wk"]        # byte for byte
    assert [(r.log_time_ns, r.data) for r in c.records if r.topic == "/flag"] \
        == written["/flag"]
    for i, r in enumerate(wk):                       # what the project's decoder sees
        k = decode_kinematics(r.data)
        assert k.header.stamp.sec * 10**9 + k.header.stamp.nanosec == r.log_time_ns
        assert k.header.frame_id == "wing" and k.heave == 0.001 * i and k.pitch_pivot == 0.25
    # filters
    only = read_bag(bag, topics=["/wk"])
    assert [r.data for r in only.records] == [d for _, d in written["/wk"]]
    assert only.topics == c.topics
    assert [r.topic for r in read_bag(bag, types=[BOOL]).records] == ["/flag"] * N


@pytest.mark.parametrize("storage", [StoragePlugin.MCAP, StoragePlugin.SQLITE3],
                         ids=["mcap", "sqlite3"])
def test_reads_a_bare_storage_file(typestore, tmp_path, storage):
    bag = tmp_path / "bag"
    written = write_rosbags(typestore, bag, storage, CompressionMode.NONE)
    (f,) = [p for p in bag.iterdir() if p.name != "metadata.yaml"]
    bare = tmp_path / f.name
    shutil.move(f, bare)
    c = read_bag(bare)
    assert c.problems == [] and c.storage == storage.name.lower()
    assert [(r.log_time_ns, r.data) for r in c.records if r.topic == "/wk"] == written["/wk"]
    assert c.topics["/wk"] == (KINEMATICS_TYPE, N)


def test_undecodable_message_does_not_stop_reading(typestore, tmp_path):
    junk = b"\xde\xad" + random.Random(11).randbytes(61)
    written = write_rosbags(typestore, tmp_path / "bag", StoragePlugin.MCAP,
                            CompressionMode.NONE, extra={N // 2: junk})
    c = read_bag(tmp_path / "bag", topics=["/wk"])
    assert c.problems == []
    assert [(r.log_time_ns, r.data) for r in c.records] == written["/wk"]
    assert c.records[N // 2].data == junk
    with pytest.raises(ValueError):                  # decoding is the caller's
        decode_kinematics(junk)
    assert decode_kinematics(c.records[N // 2 + 1].data).heave == 0.001 * (N // 2 + 1)


def test_not_a_bag(tmp_path):
    with pytest.raises(BagReadError, match="no such"):
        read_bag(tmp_path / "missing")
    (tmp_path / "empty").mkdir()
    with pytest.raises(BagReadError, match="no metadata.yaml"):
        read_bag(tmp_path / "empty")
    (tmp_path / "notes.txt").write_text("hello")
    with pytest.raises(BagReadError, match="not a rosbag2 bag"):
        read_bag(tmp_path / "notes.txt")


@pytest.mark.parametrize("data", [b"garbage", bytes(range(256)) * 20])
def test_a_file_without_the_mcap_magic_is_not_an_mcap_file(ours, tmp_path, data):
    """Text or random bytes named .mcap: "not an MCAP file" (before: "truncated: the file ends
    before the MCAP footer", or the mcap library's InvalidMagic, as a read that stopped). In a
    bag folder: that file is a problem of the read, the folder's other files are read."""
    f = tmp_path / "x.mcap"
    f.write_bytes(data)
    with pytest.raises(BagReadError, match="not an MCAP file"):
        read_bag(f)
    folder = tmp_path / "bag"
    shutil.copytree(ours[0], folder)
    meta = folder / "metadata.yaml"
    info = yaml.safe_load(meta.read_text())
    info["rosbag2_bagfile_information"]["relative_file_paths"].append("bad_1.mcap")
    meta.write_text(yaml.safe_dump(info))
    (folder / "bad_1.mcap").write_bytes(data)
    c = read_bag(folder)
    assert [p for p in c.problems if "not an MCAP file" in p and "bad_1.mcap" in p], c.problems
    assert len(c.records) == len(ours[3].records)


# ------------------------------------------------------------------------------------------
# our BagWriter: damaged and killed recordings
# ------------------------------------------------------------------------------------------
def write_ours(ts, folder: Path, n: int = 400, close: bool = True) -> BagWriter:
    w = BagWriter(str(folder), chunk_size=4096, flush_period=0.05)
    w.add_topic("/wk", KINEMATICS_TYPE, SENSOR_QOS)
    w.add_topic("/flag", BOOL)
    for i in range(n):
        w.write("/wk", kinematics_cdr(ts, stamp(i), 0.001 * i), stamp(i))
        w.write("/flag", bool_cdr(True), stamp(i) + 1)
    if close:
        w.close()
        assert w.ok, w.error
    return w


@pytest.fixture(scope="module")
def ours(typestore, tmp_path_factory):
    """A complete BagWriter bag, what read_bag gives of it and its chunk indexes."""
    from mcap.reader import make_reader
    folder = tmp_path_factory.mktemp("ours") / "bag"
    write_ours(typestore, folder)
    mcap = folder / "bag_0.mcap"
    with open(mcap, "rb") as f:
        chunks = sorted(make_reader(f).get_summary().chunk_indexes,
                        key=lambda c: c.chunk_start_offset)
    full = read_bag(folder)
    assert full.problems == [] and len(full.records) == 800 and len(chunks) > 4
    return folder, mcap.read_bytes(), chunks, full


def _before(full, t_ns):
    return [(r.topic, r.log_time_ns, r.data) for r in full.records if r.log_time_ns <= t_ns]


@pytest.mark.parametrize("damage", ["cut", "flipped", "cut_garbage", "garbage"])
def test_damaged_mcap_keeps_what_was_read(ours, tmp_path, damage):
    _, src, chunks, full = ours
    mid = chunks[len(chunks) // 2]
    cut = mid.chunk_start_offset + mid.chunk_length // 2        # inside a chunk
    payload = mid.chunk_start_offset + mid.chunk_length - 64   # its compressed records
    data = {"cut": src[:cut],
            "flipped": src[:payload] + bytes(b ^ 0xFF for b in src[payload:payload + 32])
            + src[payload + 32:],
            "cut_garbage": src[:cut] + bytes(range(256)) * 20,
            "garbage": src + bytes(range(256)) * 20}[damage]
    f = tmp_path / f"{damage}.mcap"
    f.write_bytes(data)
    c = read_bag(f)
    assert len(c.problems) == 1 and c.problems[0].startswith(f"{f}: "), c.problems
    got = [(r.topic, r.log_time_ns, r.data) for r in c.records]
    if damage == "garbage":
        assert "5120 bytes of unexpected data after the end" in c.problems[0]
        assert got == [(r.topic, r.log_time_ns, r.data) for r in full.records]
        return
    assert "read stopped after" in c.problems[0]
    detail = c.problems[0].split("read stopped after", 1)[1].split(":", 1)[1].strip()
    assert detail, c.problems[0]
    if damage == "cut":
        assert "truncated" in detail
    prev = chunks[len(chunks) // 2 - 1]
    assert got == _before(full, prev.message_end_time)          # every complete chunk before


@pytest.mark.parametrize("how", ["copy_while_open", "cut_mid_chunk"])
def test_killed_recorder_reindex(typestore, ours, tmp_path, how):
    """A recorder killed before close(): no metadata.yaml, no MCAP summary or footer."""
    _, src, chunks, full = ours
    killed = tmp_path / "killed"
    if how == "copy_while_open":                     # what the disk holds at a SIGKILL
        w = write_ours(typestore, tmp_path / "live", close=False)
        time.sleep(0.5)                              # > flush_period: every chunk on disk
        killed.mkdir()
        shutil.copy(w.mcap_path, killed / "killed_0.mcap")
        w.close()
        expected = [(r.topic, r.log_time_ns, r.data) for r in full.records]
    else:                                            # killed while writing the last chunk
        last = chunks[-1]
        killed.mkdir()
        (killed / "killed_0.mcap").write_bytes(src[:last.chunk_start_offset
                                                   + last.chunk_length // 2])
        expected = _before(full, chunks[-2].message_end_time)
    mcap = killed / "killed_0.mcap"
    damaged = mcap.read_bytes()
    c = read_bag(killed)
    assert [(r.topic, r.log_time_ns, r.data) for r in c.records] == expected
    assert len(c.problems) == 1 and str(mcap) in c.problems[0] and "truncated" in c.problems[0]

    meta = reindex(killed)
    assert meta == killed / "metadata.yaml"
    assert (killed / "killed_0.mcap.orig").read_bytes() == damaged     # original kept
    info = yaml.safe_load(meta.read_text())["rosbag2_bagfile_information"]
    assert info["version"] == 9 and info["storage_identifier"] == "mcap"
    assert info["relative_file_paths"] == ["killed_0.mcap"]
    assert info["message_count"] == len(expected)
    assert info["starting_time"]["nanoseconds_since_epoch"] == expected[0][1]
    assert info["duration"]["nanoseconds"] == expected[-1][1] - expected[0][1]
    topics = {t["topic_metadata"]["name"]: t for t in info["topics_with_message_count"]}
    assert topics["/wk"]["message_count"] == sum(e[0] == "/wk" for e in expected)
    assert topics["/wk"]["topic_metadata"]["offered_qos_profiles"][0]["reliability"] \
        == "best_effort"
    assert topics["/wk"]["topic_metadata"]["type_description_hash"] \
        == type_description_hash(KINEMATICS_TYPE)
    with Reader(killed) as r:                        # rosbags opens the repaired bag
        assert r.message_count == len(expected)
        got = sorted(((conn.topic, t, bytes(d)) for conn, t, d in r.messages()),
                     key=lambda x: x[1])
    assert got == sorted(expected, key=lambda x: x[1])
    again = read_bag(killed)
    assert again.problems == []
    assert [(r.topic, r.log_time_ns, r.data) for r in again.records] == expected

    with pytest.raises(FileExistsError, match="force=True"):
        reindex(killed)
    assert reindex(killed, force=True) == meta
    assert yaml.safe_load(meta.read_text())["rosbag2_bagfile_information"] == info


# ------------------------------------------------------------------------------------------
# BagWriter: offered QoS and type-description hashes
# ------------------------------------------------------------------------------------------
def venv_hash(type_name: str) -> str:
    pkg, _, name = type_name.split("/")
    doc = json.loads((Path(sys.prefix) / "share" / pkg / "msg" / f"{name}.json").read_text())
    return next(h["hash_string"] for h in doc["type_hashes"] if h["type_name"] == type_name)


def _check_qos_and_hashes(folder: Path, expected: dict) -> dict:
    """metadata.yaml, the MCAP channels and rosbags agree on ``expected`` (topic -> type,
    reliability); returns the metadata topics."""
    from mcap.reader import make_reader
    info = yaml.safe_load((folder / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    topics = {t["topic_metadata"]["name"]: t["topic_metadata"]
              for t in info["topics_with_message_count"]}
    with open(folder / f"{folder.name}_0.mcap", "rb") as f:
        channels = {c.topic: c for c in make_reader(f).get_summary().channels.values()}
    with Reader(folder) as r:
        conns = {c.topic: c for c in r.connections}
        assert sum(1 for _ in r.messages()) == info["message_count"]
    for topic, (type_name, reliability) in expected.items():
        h = topics[topic]["type_description_hash"]
        assert h.startswith("RIHS01_") and len(h) == 7 + 64 and h == venv_hash(type_name)
        assert channels[topic].metadata["topic_type_hash"] == h
        assert topics[topic]["offered_qos_profiles"][0]["reliability"] == reliability
        assert yaml.safe_load(channels[topic].metadata["offered_qos_profiles"]) \
            == topics[topic]["offered_qos_profiles"]
        assert conns[topic].ext.offered_qos_profiles[0].reliability \
            == QosReliability[reliability.upper()]
    return topics


def test_bagwriter_records_qos_dicts_and_type_hashes(typestore, tmp_path):
    folder = tmp_path / "bag"
    reliable = dict(SENSOR_QOS, reliability="reliable", durability="transient_local", depth=7)
    w = BagWriter(str(folder))
    w.add_topic("/wk", KINEMATICS_TYPE, reliable)
    w.add_topic("/flag", BOOL, [SENSOR_QOS, reliable])          # two publishers
    w.add_topic("/js", "sensor_msgs/msg/JointState")            # default: reliable
    w.write("/wk", kinematics_cdr(typestore, T0, 0.0), T0)
    w.write("/flag", bool_cdr(True), T0 + 1)
    w.close()
    assert w.ok, w.error
    topics = _check_qos_and_hashes(folder, {"/wk": (KINEMATICS_TYPE, "reliable"),
                                            "/flag": (BOOL, "best_effort"),
                                            "/js": ("sensor_msgs/msg/JointState", "reliable")})
    assert topics["/wk"]["offered_qos_profiles"] == [reliable]
    assert [q["reliability"] for q in topics["/flag"]["offered_qos_profiles"]] \
        == ["best_effort", "reliable"]
    assert typestore.hash_rihs01(KINEMATICS_TYPE) == venv_hash(KINEMATICS_TYPE)


@pytest.mark.ros
def test_bagwriter_records_rclpy_qos_profiles(tmp_path):
    """The node passes rclpy QoSProfile objects (its publishers') as they are."""
    from rclpy.duration import Duration
    from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy,
                           qos_profile_sensor_data)
    pub = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL,
                     deadline=Duration(seconds=1, nanoseconds=5))
    folder = tmp_path / "bag"
    w = BagWriter(str(folder))
    w.add_topic("/loads", "ullt_msgs/msg/WingLoads", pub)
    w.add_topic("/wk", KINEMATICS_TYPE, [qos_profile_sensor_data])
    w.close()
    assert w.ok, w.error
    topics = _check_qos_and_hashes(folder, {"/loads": ("ullt_msgs/msg/WingLoads", "reliable"),
                                            "/wk": (KINEMATICS_TYPE, "best_effort")})
    q = topics["/loads"]["offered_qos_profiles"][0]
    assert q["history"] == "keep_last" and q["depth"] == 10
    assert q["durability"] == "transient_local"
    assert q["deadline"] == {"sec": 1, "nsec": 5}
    assert q["lifespan"] == {"sec": 0, "nsec": 0}
    assert q["avoid_ros_namespace_conventions"] is False
