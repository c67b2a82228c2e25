"""Recording (rosbag2 MCAP bag folder) and the Rerun .rrd of ``loads_node``, over real DDS.

The live run is ``support.live_recording.live_run`` (shared with the replay tests).
"""
from __future__ import annotations

import math
import os
import re
import signal
from pathlib import Path

import numpy as np
import pytest
import yaml

from ullt_ros.formats.cdr import decode_kinematics
from support.live_recording import DATA_SECONDS, KILL_AFTER, live_run
from ullt_ros.ros.testing import (CHORD, DEPTH, FREQ, H0, K, KIN_FIELDS, LOADS_FIELDS, PAPER, RATE,  # noqa: F401
                                  REPO, RERUN, U, Proc, fields_equal, node_argv,
                                  node_in_this_process, rerun_cli,
                                  ros_env, sim_argv, stamp_ns)



@pytest.fixture(scope="module")
def live(tmp_path_factory):
    return live_run(tmp_path_factory)


def _bag_messages(mcap_path, topic):
    from mcap_ros2.reader import read_ros2_messages
    return [m.ros_msg for m in read_ros2_messages(str(mcap_path), topics=[topic])]


def _mcap(bag: Path) -> Path:
    files = sorted(bag.glob("*.mcap"))
    assert len(files) == 1, f"expected one .mcap in {bag}: {files}"
    return files[0]


# ------------------------------------------------------------------------------------------
# the SIGTERM-ed, recorded node
# ------------------------------------------------------------------------------------------
def test_sigterm_mid_run_exits_zero_and_closes_bag(live):
    """SIGTERM while the sim still streams: exit 0, bag finalized. (A SIGTERM landing in a
    kinematics callback makes ``publish`` raise "publisher's context is invalid"; the spin
    loop, ``ros.spin.spin_node``, takes that as the shutdown, where it once exited 1.)"""
    assert live.sim_alive_at_sigterm, "the sim had stopped before the SIGTERM"
    assert live.rc["node"] == 0, live.logs["loads_node"][-3000:]
    assert "bag closed" in live.logs["loads_node"]
    assert (live.bag / "metadata.yaml").is_file()
    from mcap.reader import make_reader
    with open(_mcap(live.bag), "rb") as f:
        r = make_reader(f)
        assert r.get_summary() is not None, "no MCAP summary: bag not finalized"
        n = sum(1 for _ in r.iter_messages())
    assert n > 0


def test_metadata_yaml_matches_mcap(live):
    from mcap.reader import make_reader
    meta = yaml.safe_load((live.bag / "metadata.yaml").read_text())
    info = meta["rosbag2_bagfile_information"]
    assert info["version"] == 9
    assert info["storage_identifier"] == "mcap"
    mcap_file = _mcap(live.bag)
    assert info["relative_file_paths"] == [mcap_file.name]
    with open(mcap_file, "rb") as f:
        r = make_reader(f)
        header, summary = r.get_header(), r.get_summary()
        assert header.profile == "ros2"
        assert summary is not None
        counts = {summary.channels[cid].topic: n
                  for cid, n in summary.statistics.channel_message_counts.items()}
        by_type = {summary.channels[cid].topic: summary.schemas[summary.channels[cid].schema_id]
                   for cid in summary.channels}
        for ch in summary.channels.values():
            assert ch.message_encoding == "cdr"
        compressions = {ci.compression for ci in summary.chunk_indexes}
        assert compressions == {"zstd"}, compressions
        actual = {}
        for _, ch, _m in r.iter_messages():
            actual[ch.topic] = actual.get(ch.topic, 0) + 1
        rosbag2 = [m for m in r.iter_metadata() if m.name == "rosbag2"]
    assert all(counts[t] == actual.get(t, 0) for t in counts), (counts, actual)
    topics = {t["topic_metadata"]["name"]: t for t in info["topics_with_message_count"]}
    expected_types = {"/loads_node/kinematics": "ullt_msgs/msg/WingKinematics",
                      "/loads_node/loads": "ullt_msgs/msg/WingLoads",
                      "/loads_node/wrench": "geometry_msgs/msg/WrenchStamped",
                      "/loads_node/lev_warning": "std_msgs/msg/Bool",
                      "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray"}
    for name, typ in expected_types.items():
        assert topics[name]["topic_metadata"]["type"] == typ
        assert topics[name]["topic_metadata"]["serialization_format"] == "cdr"
        assert topics[name]["message_count"] == actual.get(name, 0), name
        schema = by_type[name]
        assert schema.name == typ and schema.encoding == "ros2msg"
        if typ != "std_msgs/msg/Bool":
            assert "MSG: std_msgs/Header" in schema.data.decode(), typ
    assert set(topics) == set(counts)
    assert info["message_count"] == sum(actual.values())
    assert info["files"][0]["message_count"] == sum(actual.values())
    for name in ("/loads_node/kinematics", "/loads_node/loads", "/loads_node/wrench",
                 "/diagnostics"):
        assert actual.get(name, 0) > 0, name
    assert rosbag2 and "serialized_metadata" in rosbag2[0].metadata


def test_probe_loads_wrench_are_in_bag(live):
    from rclpy.serialization import deserialize_message
    from geometry_msgs.msg import WrenchStamped
    from ullt_msgs.msg import WingLoads
    mcap_file = _mcap(live.bag)
    bag = {stamp_ns(m.header.stamp): m for m in _bag_messages(mcap_file, "/loads_node/loads")}
    probe = [deserialize_message(d, WingLoads) for d in live.probe["/loads_node/loads"]]
    assert len(probe) > 0.8 * RATE * DATA_SECONDS
    missing = [stamp_ns(m.header.stamp) for m in probe if stamp_ns(m.header.stamp) not in bag]
    assert not missing, f"{len(missing)} of {len(probe)} received loads not in the bag"
    diffs = {}
    for m in probe:
        b = bag[stamp_ns(m.header.stamp)]
        assert b.header.frame_id == m.header.frame_id
        for f in fields_equal(m, b, LOADS_FIELDS):
            diffs[f] = diffs.get(f, 0) + 1
    assert not diffs, f"fields differing between live and bag: {diffs}"
    assert sum(m.valid for m in probe) > RATE, "too few valid loads received"
    # wrench
    bag_w = {stamp_ns(m.header.stamp): m for m in _bag_messages(mcap_file, "/loads_node/wrench")}
    probe_w = [deserialize_message(d, WrenchStamped) for d in live.probe["/loads_node/wrench"]]
    assert probe_w
    for m in probe_w:
        b = bag_w[stamp_ns(m.header.stamp)]
        assert (b.wrench.force.z, b.wrench.torque.y) == (m.wrench.force.z, m.wrench.torque.y)
    # lev warnings: the probe's sequence is a contiguous part of the recorded one
    from std_msgs.msg import Bool
    probe_lev = [deserialize_message(d, Bool).data for d in live.probe["/loads_node/lev_warning"]]
    bag_lev = [m.data for m in _bag_messages(mcap_file, "/loads_node/lev_warning")]
    assert probe_lev and len(probe_lev) <= len(bag_lev)
    assert any(bag_lev[i:i + len(probe_lev)] == probe_lev
               for i in range(len(bag_lev) - len(probe_lev) + 1))


def test_sim_kinematics_are_in_bag(live):
    from rclpy.serialization import deserialize_message
    from ullt_msgs.msg import WingKinematics
    mcap_file = _mcap(live.bag)
    kin = _bag_messages(mcap_file, "/loads_node/kinematics")
    loads = {stamp_ns(m.header.stamp) for m in _bag_messages(mcap_file, "/loads_node/loads")}
    t = np.array([stamp_ns(m.header.stamp) for m in kin])
    assert t.size > 0.8 * RATE * DATA_SECONDS
    dt = np.diff(t)
    assert np.all(np.abs(dt - 1e9 / RATE) < 1e3), "recorded kinematics are not contiguous"
    # every sample received was answered (the last one may be cut by the SIGTERM)
    unanswered = [s for s in t[:-1] if s not in loads]
    assert not unanswered, f"{len(unanswered)} recorded kinematics without recorded loads"
    # what the probe received from the sim, over the recorded span, is in the bag exactly
    by_stamp = {stamp_ns(m.header.stamp): m for m in kin}
    probe = [deserialize_message(d, WingKinematics) for d in live.probe["/loads_node/kinematics"]]
    inside = [m for m in probe if t[0] <= stamp_ns(m.header.stamp) <= t[-1]]
    assert len(inside) > 0.5 * t.size
    for m in inside:
        b = by_stamp.get(stamp_ns(m.header.stamp))
        assert b is not None, f"sim sample {stamp_ns(m.header.stamp)} not in the bag"
        assert b.header.frame_id == m.header.frame_id
        assert not fields_equal(m, b, KIN_FIELDS)
    # and it is the commanded motion: h = h0 cos(omega (t - t0))
    h = np.array([m.heave for m in kin])
    ts = (t - t[0]) * 1e-9
    w = 2 * math.pi * FREQ
    A = np.column_stack([np.cos(w * ts), np.sin(w * ts)])
    c, *_ = np.linalg.lstsq(A, h, rcond=None)
    assert abs(math.hypot(*c) - H0) < 1e-9
    assert np.max(np.abs(A @ c - h)) < 1e-9


# ------------------------------------------------------------------------------------------
# Rerun
# ------------------------------------------------------------------------------------------
def test_rerun_save_rrd_verifies_and_has_entities(live, tmp_path):
    """The node's .rrd (rerun_footer false, the default): closed after SIGTERM, a complete
    stream without the footer, which the README's ``rerun rrd optimize`` adds."""
    from ullt_ros.formats.rerun_view import ENTITIES
    assert live.rrd.is_file() and live.rrd.stat().st_size > 0
    assert ".rrd closed: " in live.logs["loads_node"], live.logs["loads_node"][-3000:]
    v = rerun_cli("rrd", "verify", "--check-footers", "false", live.rrd)
    assert v.returncode == 0, v.stdout + v.stderr
    assert rerun_cli("rrd", "verify", live.rrd).returncode != 0      # no footer written
    indexed = tmp_path / "indexed.rrd"
    o = rerun_cli("rrd", "optimize", live.rrd, "-o", indexed)
    assert o.returncode == 0, o.stderr[-2000:]
    v = rerun_cli("rrd", "verify", indexed)
    assert v.returncode == 0, v.stdout + v.stderr
    p = rerun_cli("rrd", "print", live.rrd)
    assert p.returncode == 0, p.stderr[-2000:]
    out = p.stdout
    missing = [e for e in ENTITIES if f" - /{e} - " not in out]
    assert not missing, f"entities missing from rrd print: {missing}"
    # every sample, not a decimated sampler: one /lev/warning row per loads message recorded
    rows = sum(int(n) for n in re.findall(
        r"with (\d+) rows .* - /lev/warning - data columns: \[Scalars:scalars\]", out))
    n_loads = len(_bag_messages(_mcap(live.bag), "/loads_node/loads"))
    assert rows == n_loads > 0.8 * RATE * DATA_SECONDS, (rows, n_loads)


# ------------------------------------------------------------------------------------------
# SIGKILL and unwritable path
# ------------------------------------------------------------------------------------------
def test_sigkill_leaves_recoverable_bag(live):
    from mcap.stream_reader import StreamReader
    from mcap.records import Message
    from ullt_ros.formats.bag_reader import read_bag
    assert live.rc["kill"] == -signal.SIGKILL
    assert not (live.kill_bag / "metadata.yaml").exists()
    mcap_file = _mcap(live.kill_bag)
    contents = read_bag(live.kill_bag, types=["ullt_msgs/msg/WingKinematics"])
    records, problems = contents.records, contents.problems
    assert records, "nothing recovered from the killed recording"
    assert problems and str(mcap_file) in problems[0], problems
    t = np.array([stamp_ns(decode_kinematics(r.data).header.stamp) for r in records])
    assert np.all(np.abs(np.diff(t) - 1e9 / RATE) < 1e3), "recovered samples not contiguous"
    lost = (live.kill_last_out_ns - t[-1]) * 1e-9
    assert lost <= 2.0, f"lost {lost:.2f} s of kinematics at the SIGKILL (flush period 1 s)"
    assert t.size > RATE * (KILL_AFTER - 2.0)
    # nothing lost at the start: the bag holds the sample of the first loads loads_kill sent
    from rclpy.serialization import deserialize_message
    from ullt_msgs.msg import WingLoads
    first_out = stamp_ns(deserialize_message(live.probe["/loads_kill/loads"][0], WingLoads)
                         .header.stamp)
    assert t[0] <= first_out, (t[0] - first_out) * 1e-9
    # the plain StreamReader reads the same messages, then stops with an error
    n, err = 0, None
    try:
        with open(mcap_file, "rb") as f:
            for rec in StreamReader(f).records:
                n += isinstance(rec, Message)
    except Exception as exc:
        err = exc
    assert err is not None, "a killed recording has no footer: the reader must notice"
    assert n >= t.size


def test_unwritable_record_path_keeps_publishing(live):
    from rclpy.serialization import deserialize_message
    from ullt_msgs.msg import WingLoads
    log = live.logs["loads_bad"]
    assert "cannot record" in log and str(live.bad_path) in log, log[-2000:]
    assert "ready:" in log
    loads = [deserialize_message(d, WingLoads) for d in live.probe["/loads_bad/loads"]]
    assert len(loads) > 0.8 * RATE * DATA_SECONDS
    valid = [m for m in loads if m.valid]
    assert len(valid) > RATE, "no valid loads from the node that cannot record"
    assert all(math.isfinite(m.lift_coefficient) and len(m.cl) == 32 for m in valid)
    assert "loads_bad" in live.diag, f"no /diagnostics from loads_bad: {list(live.diag)}"
    level, values, message = live.diag["loads_bad"]
    assert level == 2, (level, message)                       # DiagnosticStatus.ERROR
    assert "cannot record" in values.get("recording", ""), values
    assert "cannot record" in message
    assert not live.bad_path.exists()


def test_recording_node_diagnostics_report_the_bag(live):
    level, values, message = live.diag["loads_node"]
    assert values["recording"] == str(live.bag)
    assert int(values["recorded_messages"]) > 0
    assert level in (0, 1), message


# ------------------------------------------------------------------------------------------
# BagWriter unit tests (no ROS processes)
# ------------------------------------------------------------------------------------------
def _bool_cdr(v: bool) -> bytes:
    return b"\x00\x01\x00\x00" + (b"\x01" if v else b"\x00")


def test_bagwriter_counts_and_metadata(tmp_path):
    from mcap.reader import make_reader
    from mcap_ros2.reader import read_ros2_messages
    from ullt_ros.formats.recording import BagWriter, SENSOR_QOS
    w = BagWriter(str(tmp_path / "b"), chunk_size=1024)
    w.add_topic("/a", "std_msgs/msg/Bool")
    w.add_topic("/b", "std_msgs/msg/Bool", SENSOR_QOS)
    w.add_topic("/empty", "std_msgs/msg/Bool")
    for i in range(500):
        w.write("/a", _bool_cdr(i % 2 == 0), 1_000_000_000 + i * 1000)
    for i in range(7):
        w.write("/b", _bool_cdr(True), 2_000_000_000 + i)
    w.close()
    assert w.ok, w.error
    assert w.message_count == 507
    info = yaml.safe_load((tmp_path / "b" / "metadata.yaml").read_text())
    info = info["rosbag2_bagfile_information"]
    counts = {t["topic_metadata"]["name"]: t["message_count"]
              for t in info["topics_with_message_count"]}
    assert counts == {"/a": 500, "/b": 7, "/empty": 0}
    assert info["message_count"] == 507
    assert info["starting_time"]["nanoseconds_since_epoch"] == 1_000_000_000
    assert info["duration"]["nanoseconds"] == 2_000_000_006 - 1_000_000_000
    qos_b = [t for t in info["topics_with_message_count"]
             if t["topic_metadata"]["name"] == "/b"][0]["topic_metadata"]["offered_qos_profiles"]
    assert qos_b[0]["reliability"] == "best_effort"
    with open(tmp_path / "b" / "b_0.mcap", "rb") as f:
        r = make_reader(f)
        s = r.get_summary()
        assert len(s.chunk_indexes) > 1                      # small chunks
        mcounts = {s.channels[c].topic: n for c, n in s.statistics.channel_message_counts.items()}
    assert mcounts.get("/a") == 500 and mcounts.get("/b") == 7
    data = [m.ros_msg.data for m in read_ros2_messages(str(tmp_path / "b" / "b_0.mcap"),
                                                       topics=["/a"])]
    assert data == [i % 2 == 0 for i in range(500)]


def test_bagwriter_close_twice_and_write_after_close(tmp_path):
    from ullt_ros.formats.recording import BagWriter
    w = BagWriter(str(tmp_path / "b"))
    w.add_topic("/a", "std_msgs/msg/Bool")
    w.write("/a", _bool_cdr(True), 5)
    w.close()
    meta = (tmp_path / "b" / "metadata.yaml").read_text()
    size = (tmp_path / "b" / "b_0.mcap").stat().st_size
    w.close()
    w.write("/a", _bool_cdr(False), 6)
    w.close()
    assert w.ok and w.message_count == 1
    assert (tmp_path / "b" / "metadata.yaml").read_text() == meta
    assert (tmp_path / "b" / "b_0.mcap").stat().st_size == size


def test_bagwriter_refuses_non_empty_folder(tmp_path):
    from ullt_ros.formats.recording import BagWriter
    folder = tmp_path / "b"
    folder.mkdir()
    (folder / "keep.txt").write_text("precious")
    w = BagWriter(str(folder))                  # must not raise
    assert not w.ok and "not empty" in w.error and str(folder) in w.error
    w.add_topic("/a", "std_msgs/msg/Bool")
    w.write("/a", _bool_cdr(True), 1)
    w.close()
    w.close()
    assert sorted(p.name for p in folder.iterdir()) == ["keep.txt"]
    assert (folder / "keep.txt").read_text() == "precious"
    # an existing empty folder is fine
    empty = tmp_path / "e"
    empty.mkdir()
    w = BagWriter(str(empty))
    w.add_topic("/a", "std_msgs/msg/Bool")
    w.write("/a", _bool_cdr(True), 1)
    w.close()
    assert w.ok and (empty / "metadata.yaml").is_file()


def test_bagwriter_unwritable_paths(tmp_path):
    from ullt_ros.formats.recording import BagWriter
    (tmp_path / "afile").write_text("x")
    w = BagWriter(str(tmp_path / "afile" / "bag"))
    assert not w.ok and "cannot record" in w.error
    w.write("/a", b"", 1)
    w.close()
    if os.geteuid() == 0:
        return                                  # root writes into read-only folders
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        w = BagWriter(str(ro / "bag"))
        assert not w.ok and "cannot record" in w.error
        w.close()
    finally:
        ro.chmod(0o700)


def test_bagwriter_undeclared_topic_does_not_kill_recording(tmp_path):
    """A write to a topic never declared with add_topic must not stop the writer thread.

    BUG (ullt_ros/recording.py, BagWriter._run): ``self.topics[name]`` raises KeyError, which
    is not an OSError, so the writer thread dies silently: every later message is lost,
    close() writes neither the MCAP summary nor metadata.yaml, and ``ok`` stays True."""
    from ullt_ros.formats.recording import BagWriter
    w = BagWriter(str(tmp_path / "b"))
    w.add_topic("/a", "std_msgs/msg/Bool")
    w.write("/a", _bool_cdr(True), 1)
    w.write("/undeclared", _bool_cdr(True), 2)
    w.write("/a", _bool_cdr(False), 3)
    w.close()
    complete = (tmp_path / "b" / "metadata.yaml").is_file()
    assert complete or not w.ok, "bag left incomplete while BagWriter.ok is True"
    if complete:
        assert w.message_count == 2


def test_message_definition_nested_types():
    from ullt_ros.formats.recording import message_definition
    text = message_definition("ullt_msgs/msg/WingLoads")
    assert text.startswith("# Unsteady lifting-line")
    assert "=" * 80 + "\nMSG: std_msgs/Header\n" in text
    assert "MSG: builtin_interfaces/Time" in text
    d = message_definition("diagnostic_msgs/msg/DiagnosticArray")
    for dep in ("std_msgs/Header", "diagnostic_msgs/DiagnosticStatus", "diagnostic_msgs/KeyValue"):
        assert f"MSG: {dep}\n" in d
    with pytest.raises(FileNotFoundError):
        message_definition("ullt_msgs/msg/NoSuchMessage")


# ------------------------------------------------------------------------------------------
# RerunLog unit tests
# ------------------------------------------------------------------------------------------
def _log_samples(rr, n, dt, st):
    n_st = st.size
    for i in range(n):
        t = 100.0 + i * dt
        lesp = 0.2 * np.cos(st) * math.sin(t)
        rr.log(t, CL=math.sin(t), CM=0.1 * math.cos(t), lift=2.0, moment=0.1, cl=np.ones(n_st),
               cm=np.zeros(n_st), lesp=lesp, lev_flags=np.abs(lesp) > 0.16,
               lev_warning=bool(np.any(np.abs(lesp) > 0.16)), lesp_critical=0.16)


def test_rerunlog_save_logs_every_sample(tmp_path):
    from ullt_ros.formats.rerun_view import ENTITIES, RerunLog
    st = np.linspace(-1, 1, 8)
    path = tmp_path / "unit.rrd"
    rr = RerunLog("save", path=str(path), rate=10.0, stations=st)
    _log_samples(rr, 1000, 1e-3, st)             # 1 s of 1 kHz stamps
    assert rr.count == 1000
    rr.close()
    rr.close()
    assert rr.rec is None and rr.batches == 2    # saving: series and spanwise, once each
    v = rerun_cli("rrd", "verify", path)
    assert v.returncode == 0, v.stdout + v.stderr
    out = rerun_cli("rrd", "print", path).stdout
    assert all(f"/{e} " in out for e in ENTITIES), out[-2000:]


def test_rerunlog_off_and_bad_mode():
    from ullt_ros.formats.rerun_view import RerunLog
    rr = RerunLog("off")
    assert not rr.due(0.0)
    _log_samples(rr, 10, 0.1, np.linspace(-1, 1, 4))
    assert rr.count == 0
    rr.close()
    with pytest.raises(ValueError):
        RerunLog("bogus")
    with pytest.raises(ValueError):
        RerunLog("save", path="")


@pytest.mark.timeout(120)
def test_sim_time_without_clock_records_one_clock(tmp_path):
    """use_sim_time with no /clock: the samples' stamps are the log times, and so are the
    messages without a stamp (model, diagnostics): the newest sample stamp, 0 before any
    (before: the system time, so one bag held two clocks 57 years apart). A real node in
    this process, its bag read back."""
    from rclpy.serialization import serialize_message
    from ullt_ros.formats.bag_reader import read_bag
    from ullt_ros.ros.kinematics_sim import kinematics_msg

    with node_in_this_process("-p", "use_sim_time:=true", "-p", "record:=true",
                               "-p", f"record_path:={tmp_path / 'b'}") as node:
        for i in range(200):                     # sim stamps from 1 s, 1 kHz
            t = 1_000_000_000 + i * 1_000_000
            m = kinematics_msg(t, (0.005 * math.sin(2 * math.pi * 0.127 * t * 1e-9), 0.0, 0.0),
                               speed=0.1)
            node._on_kinematics(serialize_message(m))
        node._diag_tick()
    recs = read_bag(tmp_path / "b").records
    by = {}
    for r in recs:
        by.setdefault(r.topic, []).append(r.log_time_ns)
    assert len(by["/loads_node/kinematics"]) == 200
    assert by["/loads_node/model"] == [0]                    # before the first sample
    assert by["/diagnostics"] == [1_199_000_000]             # the newest sample's stamp
    assert max(r.log_time_ns for r in recs) == 1_199_000_000
    info = yaml.safe_load((tmp_path / "b" / "metadata.yaml").read_text())
    assert info["rosbag2_bagfile_information"]["duration"]["nanoseconds"] == 1_199_000_000


@pytest.mark.timeout(120)
def test_input_qos_unknown_at_start_is_recorded_as_none(tmp_path):
    """No publisher of the kinematics is known when the recording starts: the bag says so
    (no offered QoS profile), where it used to record a made-up reliable depth-10 one."""
    with node_in_this_process("-p", "record:=true", "-p", f"record_path:={tmp_path / 'b'}",
                               "-r", "__ns:=/qos_unknown") as node:
        assert node.count_publishers(node.topics["kinematics"]) == 0
    info = yaml.safe_load((tmp_path / "b" / "metadata.yaml").read_text())
    kin = [t for t in info["rosbag2_bagfile_information"]["topics_with_message_count"]
           if t["topic_metadata"]["name"] == "/qos_unknown/loads_node/kinematics"]
    assert len(kin) == 1
    assert kin[0]["topic_metadata"]["offered_qos_profiles"] in ([], "", None), kin[0]
