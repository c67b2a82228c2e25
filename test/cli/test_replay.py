"""Replay analysis (``ullt_ros.cli.replay``) of a bag that ``loads_node`` recorded live.

The recording is the shared live run of test_recording.py (paper wing, heave h0* = 0.5 at
k = 0.4, U = 1 m/s, 200 samples/s, harmonic mode); it is made once per session. Replays run
in-process (``replay.main`` / ``replay.replay``) except the error cases, which run the CLI
``python -m ullt_ros.cli.replay`` as processes (in parallel) to see exit codes and stderr.
"""
from __future__ import annotations

import contextlib
import io
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from support.live_recording import live_run
from ullt_ros.formats.cdr import decode_kinematics, header_stamp
from ullt_ros.ros.testing import (CHORD, H0, K, LOADS_FIELDS, PAPER, RATE, REPO, U, fields_equal,
                                  rerun_cli, stamp_ns)

pytestmark = pytest.mark.ros

H0_STAR = H0 / CHORD


@pytest.fixture(scope="module")
def live(tmp_path_factory):
    return live_run(tmp_path_factory)


@pytest.fixture(scope="module")
def params_file(tmp_path_factory):
    """The node's configuration of the live run: the paper file with default_speed U."""
    doc = yaml.safe_load(PAPER.read_text())
    doc["/**/loads_node"]["ros__parameters"]["default_speed"] = U
    p = tmp_path_factory.mktemp("params") / "live_params.yaml"
    p.write_text(yaml.safe_dump(doc))
    return p


def _main(argv, capsys):
    from ullt_ros.cli import replay
    code = replay.main([str(a) for a in argv])
    out = capsys.readouterr()
    return code, out.out, out.err


@pytest.fixture(scope="module")
def full(live, params_file, tmp_path_factory):
    """One CLI-equivalent replay with every output (loads bag, .rrd, summary.json)."""
    from ullt_ros.cli import replay
    out_dir = tmp_path_factory.mktemp("replay") / "out"
    code = replay.main([str(live.bag), "--params-file", str(params_file), "-o", str(out_dir)])
    summary = json.loads((out_dir / "summary.json").read_text())
    return code, out_dir, summary


def _loads(mcap_or_bag):
    from mcap_ros2.reader import read_ros2_messages
    p = Path(mcap_or_bag)
    f = p if p.is_file() else sorted(p.glob("*.mcap"))[0]
    return {stamp_ns(m.ros_msg.header.stamp): m.ros_msg
            for m in read_ros2_messages(str(f), topics=["/loads_node/loads"])}


def _core(stations):
    from ullt_ros import ULLTSolver, Wing, heave
    sol = ULLTSolver(Wing.rectangular(3.0, CHORD)).solve(K, heave(), stations=stations)
    return abs(sol.CL) * H0_STAR, np.abs(sol.lesp) * H0_STAR


# ------------------------------------------------------------------------------------------
def _raw_loads(bag) -> dict[int, bytes]:
    """stamp [ns] -> the serialized WingLoads bytes as recorded."""
    from ullt_ros.formats.bag_reader import read_bag
    out = {}
    for r in read_bag(bag, topics=["/loads_node/loads"]).records:
        sec, nsec = header_stamp(r.data)
        out[sec * 1_000_000_000 + nsec] = r.data
    return out


def test_replay_reproduces_live_loads_bit_for_bit(full, live):
    """The node and the replay give the same estimates (``push``, ``push_block``): the
    replayed WingLoads bytes are the ones the live node published for the same samples, byte
    for byte."""
    code, out_dir, summary = full
    assert code == 0
    assert (out_dir / "loads_bag" / "metadata.yaml").is_file()
    live_raw = _raw_loads(live.bag)
    replayed = _raw_loads(out_dir / "loads_bag")
    assert len(replayed) == summary["input_messages"]
    common = sorted(set(live_raw) & set(replayed))
    assert len(common) >= len(live_raw) - 1 and len(common) > 0.8 * RATE * 6
    differ = [s for s in common if live_raw[s] != replayed[s]]
    if differ:                                   # name the fields for the failure message
        a, b = _loads(live.bag)[differ[0]], _loads(out_dir / "loads_bag")[differ[0]]
        pytest.fail(f"{len(differ)} of {len(common)} replayed loads differ from the live ones; "
                    f"first at {differ[0]}: fields {fields_equal(a, b, LOADS_FIELDS)}")
    live_loads = _loads(live.bag)
    valid = sum(live_loads[s].valid for s in common)
    assert valid > 2 * RATE
    # most valid estimates came from the estimator's array path (push_block), not push
    assert summary["vectorized_samples"] > 0.5 * valid


def test_replay_rrd_verifies(full):
    from ullt_ros.formats.rerun_view import ENTITIES
    _, out_dir, _ = full
    rrd = out_dir / "replay.rrd"
    assert rrd.is_file()
    v = rerun_cli("rrd", "verify", rrd)
    assert v.returncode == 0, v.stdout + v.stderr
    out = rerun_cli("rrd", "print", rrd).stdout
    assert all(f" - /{e} - " in out for e in ENTITIES)


def test_summary_cycles_match_core(full, live):
    from ullt_ros.estimation.estimator import LoadEstimator  # noqa: F401 (import cost outside timing)
    _, out_dir, s = full
    live_loads = _loads(out_dir / "loads_bag")
    stamps = np.array(sorted(live_loads)) * 1e-9
    valid = np.array([live_loads[k].valid for k in sorted(live_loads)])
    first_valid = stamps[np.argmax(valid)]
    assert valid[np.argmax(valid):].all(), "estimate lost validity after locking"
    cl_ref, lesp_ref = _core(np.array(s["stations"]))
    assert all(c["t_start"] >= first_valid for c in s["cycles"])     # complete cycles only
    assert len(s["cycles"]) >= 2, s["cycles"]
    for c in s["cycles"]:
        assert abs(c["CL_amplitude"] / cl_ref - 1) < 0.01, (c, cl_ref)
        assert abs(c["frequency_hz"] / (K * 2 * U / CHORD / (2 * math.pi)) - 1) < 1e-3
    # LESP peaks: one per station, |LESP| amplitude of the core (h0* scaled)
    assert len(s["lesp_peaks"]) == len(s["stations"]) == 32
    peaks = np.array([p["peak_abs_lesp"] for p in s["lesp_peaks"]])
    assert np.max(np.abs(peaks - lesp_ref)) < 0.02 * lesp_ref.max()
    assert s["lesp_critical"] == 0.16
    # the paper's case: max |LESP| h0* > LESP_crit, so LEV intervals exist
    assert lesp_ref.max() > s["lesp_critical"]
    assert s["lev_intervals"], "no LEV interval although the core predicts LEV"
    assert all(p["lev"] == (p["peak_abs_lesp"] > 0.16) for p in s["lesp_peaks"])


def test_summary_k_uses_the_samples_speed(live, capsys):
    """The per-cycle reduced frequency comes from the samples' speed (U = 1 m/s here), not
    the configured default (the paper file's 0.1 m/s), which gave k = 4.0 before c20369d."""
    code, out, _ = _main([live.bag, "--params-file", PAPER, "--json", "--no-rrd", "--no-bag",
                          "-o", live.base / "k_check"], capsys)
    s = json.loads(out.strip().splitlines()[-1])
    assert s["cycles"]
    assert abs(s["cycles"][-1]["k"] - K) < 1e-3 * K, s["cycles"][-1]["k"]


@pytest.mark.parametrize("factor, expect_lev", [(0.9, True), (1.1, False)])
def test_lesp_critical_option(live, params_file, capsys, factor, expect_lev):
    from ullt_ros.ros import params as P
    from ullt_ros.estimation.estimator import LoadEstimator
    st = LoadEstimator(P.estimator_config(P.defaults())).table.stations
    crit = factor * _core(st)[1].max()
    code, out, err = _main([live.bag, "--params-file", params_file, "--lesp-critical", crit,
                            "--json", "--no-rrd", "--no-bag", "-o", live.base / "crit"], capsys)
    assert code == 0, err
    s = json.loads(out.strip().splitlines()[-1])
    assert s["lesp_critical"] == pytest.approx(crit, rel=1e-12)
    assert bool(s["lev_intervals"]) == expect_lev
    assert any(p["lev"] for p in s["lesp_peaks"]) == expect_lev


def test_start_end_and_mode_options(live, params_file, capsys, full):
    from ullt_ros.formats.bag_reader import read_bag
    _, _, base = full
    recs = read_bag(live.bag, types=["ullt_msgs/msg/WingKinematics"]).records
    t0 = stamp_ns(decode_kinematics(recs[0].data).header.stamp) * 1e-9
    code, out, err = _main([live.bag, "--params-file", params_file, "--start", 1.0, "--end",
                            3.5, "--json", "--no-rrd", "--no-bag", "-o", live.base / "se"],
                           capsys)
    assert code == 0, err
    s = json.loads(out.strip().splitlines()[-1])
    assert s["t_start"] - t0 >= 1.0 - 1e-6 and s["t_end"] - t0 <= 3.5 + 1e-6
    assert abs(s["samples"] - 2.5 * RATE) <= 2
    assert s["input_messages"] == base["input_messages"]
    # the window restarts the estimator: it warms up again
    assert s["valid_samples"] < s["samples"]
    code, out, err = _main([live.bag, "--params-file", params_file, "--mode", "state_space",
                            "--json", "--no-rrd", "--no-bag", "-o", live.base / "ss"], capsys)
    assert code == 0, err
    ss = json.loads(out.strip().splitlines()[-1])
    assert ss["estimator_mode"] == "state_space" and base["estimator_mode"] == "harmonic"
    assert ss["samples"] == base["samples"]
    assert ss["valid_samples"] > base["valid_samples"]       # causal: no fit window
    cl_ref, _ = _core(np.array(ss["stations"]))
    assert ss["cycles"][-1]["CL_amplitude"] != base["cycles"][-1]["CL_amplitude"]
    assert abs(ss["cycles"][-1]["CL_amplitude"] / cl_ref - 1) < 0.02


# ------------------------------------------------------------------------------------------
# JointState input
# ------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def js_bag(tmp_path_factory):
    """A bag written with BagWriter: the same heave as WingKinematics (/wk, accelerations
    NaN) and as JointState (/js), rclpy-serialized."""
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState
    from ullt_ros.core.kinematics import Kinematics
    from ullt_ros.formats.recording import BagWriter
    from ullt_ros.ros.kinematics_sim import kinematics_msg
    path = tmp_path_factory.mktemp("js") / "bag"
    kin = Kinematics.sinusoid(K * 2 * U / CHORD / (2 * math.pi), heave=H0)
    w = BagWriter(str(path))
    w.add_topic("/wk", "ullt_msgs/msg/WingKinematics")
    w.add_topic("/js", "sensor_msgs/msg/JointState")
    t0 = 1_700_000_000 * 10**9
    for n in range(int(5 * RATE)):
        ns = t0 + int(round(n * 1e9 / RATE))
        q, qd, _ = kin.sample(n / RATE)
        m = kinematics_msg(ns, q, qd, speed=U)
        j = JointState()
        j.header = m.header
        j.name = ["flap", "heave", "pitch"]              # any order
        j.position = [q[2], q[0], q[1]]
        j.velocity = [qd[2], qd[0], qd[1]]
        w.write("/wk", serialize_message(m), ns)
        w.write("/js", serialize_message(j), ns)
    w.close()
    assert w.ok, w.error
    return path


@pytest.mark.parametrize("mode", ["harmonic", "state_space"])
def test_joint_states_equal_kinematics(js_bag, mode):
    from ullt_ros.ros import params as P
    from ullt_ros.cli.replay import replay
    from ullt_ros.formats.bag_reader import read_bag
    values = dict(P.defaults(), default_speed=U, estimator_mode=mode)
    contents = read_bag(js_bag)
    records = contents.records
    assert not contents.problems
    a, _ = replay(records, values, kinematics_topic="/wk")
    b, _ = replay(records, values, joint_states_topic="/js")
    assert a["source"] == "WingKinematics" and b["source"] == "JointState"
    assert a["t"].size == b["t"].size == 5 * RATE
    np.testing.assert_array_equal(a["t"], b["t"])
    np.testing.assert_array_equal(a["status"], b["status"])
    assert (a["status"] == 0).sum() > RATE
    for key in ("CL", "CM", "lift", "moment", "lesp"):
        np.testing.assert_allclose(b[key], a[key], rtol=0, atol=1e-9, equal_nan=True,
                                   err_msg=key)


@pytest.mark.parametrize("mode", ["harmonic", "state_space"])
def test_summary_reports_only_complete_cycles(js_bag, mode):
    """Every cycle in the summary is complete (every estimate in it valid), and its mean C_T
    and C_P are the frequency domain's (core.thrust) within 0.1 %. A cycle only partly valid
    (the one in which the harmonic mode's first window completes) is counted in
    ``partial_cycles``, not reported: its mean over the valid part was C_T up to 7 % off."""
    from ullt_ros import ULLTSolver, heave
    from ullt_ros.cli.replay import replay, summarize
    from ullt_ros.core.thrust import thrust_mean
    from ullt_ros.formats.bag_reader import read_bag
    from ullt_ros.ros import params as P
    values = dict(P.defaults(), default_speed=U, estimator_mode=mode)
    res, est = replay(read_bag(js_bag).records, values, kinematics_topic="/wk")
    s = summarize(res, est)
    ref = thrust_mean(ULLTSolver(est.wing), K, heave())
    h2 = (H0 / CHORD) ** 2
    t, valid = res["t"], res["status"] == 0
    assert len(s["cycles"]) >= 2, s["cycles"]
    for c in s["cycles"]:
        inside = (t >= c["t_start"]) & (t < c["t_end"])
        assert valid[inside].all()
        assert c["CT_mean"] == pytest.approx(ref.CT * h2, rel=1e-3)
        assert c["CP_mean"] == pytest.approx(ref.CP * h2, rel=1e-3)
    if mode == "harmonic":                        # valid from mid-cycle, after one window
        assert s["partial_cycles"] >= 1


def test_summary_cycles_of_a_bursty_stream():
    """Samples in pairs 20 us apart every 50 ms: every cycle is complete (the interval that
    decides is the 90th percentile, 50 ms; with the median, 20 us, every cycle was partial
    and none reported); one cycle with a sample missing is partial."""
    from ullt_ros.cli.replay import summarize
    from ullt_ros.estimation.estimator import EstimatorConfig, LoadEstimator
    from ullt_ros import Wing
    est = LoadEstimator(EstimatorConfig(Wing.rectangular(3.0, CHORD), speed=U))
    base = np.arange(0.0, 10.0, 0.05)
    full = None
    for drop, partial in ((None, 0), (102, 1)):
        t = np.sort(np.concatenate([base, base + 20e-6]))
        if drop is not None:
            t = np.delete(t, [drop, drop + 1])       # one pair missing mid-run
        n = t.size
        q = np.zeros((n, 3))
        q[:, 0] = np.sin(2 * math.pi * t)
        res = dict(t=t, status=np.zeros(n, int), q=q, speed=np.full(n, U), CL=q[:, 0],
                   CM=np.cos(2 * math.pi * t), lesp=np.zeros((n, len(est.table.stations))),
                   lev=np.zeros(n, bool), input_messages=n, source="x", rejected={})
        s = summarize(res, est)
        assert s["partial_cycles"] == partial
        full = len(s["cycles"]) if full is None else full     # (crossings 1 s to 9 s: 8)
        assert full >= 7 and len(s["cycles"]) == full - partial


def test_stage_clock_times_every_stage_and_changes_nothing(js_bag, tmp_path):
    """``replay(stages=...)`` (the bench's profile) times the loop's own stages, with the bag
    and .rrd written, and gives the same results as a replay without it."""
    from ullt_ros.ros import params as P
    from ullt_ros.cli.replay import STAGES, replay
    from ullt_ros.formats.bag_reader import read_bag
    values = dict(P.defaults(), default_speed=U, estimator_mode="state_space")
    records = read_bag(js_bag).records
    ns: dict = {}
    a, _ = replay(records, values, kinematics_topic="/wk", out_dir=tmp_path / "o", stages=ns)
    b, _ = replay(records, values, kinematics_topic="/wk")
    assert ns["samples"] == a["t"].size == 5 * RATE and not a["bag_error"] + a["rrd_error"]
    assert set(ns) == set(STAGES) | {"samples"} and all(ns[k] > 0 for k in STAGES), ns
    assert sum(ns[k] for k in STAGES) <= 1.05e9 * (a["loop_seconds"] + a["outputs_seconds"])
    for key in ("t", "CL", "CM", "CT", "lesp", "status"):
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)


def test_joint_states_topic_option(js_bag, capsys, tmp_path):
    code, out, err = _main([js_bag, "--joint-states-topic", "/js", "--default-speed", U,
                            "--json", "--no-rrd", "-o", tmp_path / "o"], capsys)
    assert code == 0, err
    s = json.loads(out.strip().splitlines()[-1])
    assert s["source"] == "JointState" and s["samples"] == 5 * RATE
    assert s["cycles"] and (tmp_path / "o" / "loads_bag" / "metadata.yaml").is_file()



@pytest.mark.parametrize("opt,topic", [("--topic", "/wrong"), ("--joint-states-topic", "/nope"),
                                       ("--topic", "/js")])
def test_a_topic_not_in_the_bag_is_an_error(js_bag, capsys, tmp_path, opt, topic):
    """A --topic (or --joint-states-topic) with no messages of its type: one error naming
    the topics there, exit 2 (before: --topic /wrong silently replayed the JointState
    topic, and --joint-states-topic /nope gave 0 samples with exit 0)."""
    code, out, err = _main([js_bag, opt, topic, "--no-rrd", "--no-bag", "-o", tmp_path / "o"],
                           capsys)
    assert code == 2, (out, err)
    assert f"{opt} {topic}: no " in err and ("/wk" in err or "/js" in err), err


def test_an_empty_time_window_is_an_error(js_bag, capsys, tmp_path):
    code, _, err = _main([js_bag, "--start", 5, "--end", 2, "-o", tmp_path / "o"], capsys)
    assert code == 2 and "--start 5 is after --end 2" in err, err
    code, _, err = _main([js_bag, "--topic", "/wk", "--start", 100, "--no-rrd", "--no-bag",
                          "--no-figures", "-o", tmp_path / "o2"], capsys)
    assert code == 1 and "no sample was used" in err, err


def test_no_outputs_at_all_still_writes_the_summary(js_bag, capsys, tmp_path):
    """--no-bag --no-rrd --no-figures into a folder that does not exist yet (before: a
    FileNotFoundError traceback at summary.json)."""
    out_dir = tmp_path / "new" / "folder"
    code, out, err = _main([js_bag, "--topic", "/wk", "--no-bag", "--no-rrd", "--no-figures",
                            "-o", out_dir], capsys)
    assert code == 0, err
    assert json.loads((out_dir / "summary.json").read_text())["samples"] == 5 * RATE


def test_topic_and_joint_states_topic_are_exclusive(js_bag, capsys, tmp_path):
    """One input per replay: both options are a usage error, exit 2 (before: the JointState
    topic was used and --topic silently ignored)."""
    with pytest.raises(SystemExit) as exc:
        _main([js_bag, "--topic", "/wk", "--joint-states-topic", "/js", "-o", tmp_path], capsys)
    assert exc.value.code == 2
    assert "not allowed with" in capsys.readouterr().err


def test_a_file_that_is_not_mcap_is_an_error(capsys, tmp_path):
    """A text file named .mcap: exit 2, "not an MCAP file", no summary of 0 samples."""
    f = tmp_path / "notes.mcap"
    f.write_text("garbage")
    code, out, err = _main([f, "-o", tmp_path / "o"], capsys)
    assert code == 2 and "not an MCAP file" in err and "truncated" not in err, err
    assert out == ""


@pytest.mark.parametrize("text", ["- a\n- b\n", "loads_node:\n  ros__parameters: 5\n"])
def test_a_parameter_file_that_is_not_a_mapping_is_an_error(js_bag, capsys, tmp_path, text):
    f = tmp_path / "p.yaml"
    f.write_text(text)
    code, _, err = _main([js_bag, "--params-file", f, "-o", tmp_path / "o"], capsys)
    assert code == 2 and "parameter file" in err and "mapping" in err, err

# ------------------------------------------------------------------------------------------
# bad input: the CLI as a process
# ------------------------------------------------------------------------------------------
def _cli_runs(cases: dict, tmp: Path) -> dict:
    """Run ``python -m ullt_ros.cli.replay`` for every case in parallel; name -> (rc, out, err)."""
    procs = {}
    for name, argv in cases.items():
        procs[name] = subprocess.Popen(
            [sys.executable, "-m", "ullt_ros.cli.replay", *map(str, argv), "--no-rrd",
             "-o", str(tmp / f"out_{name}")], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
            text=True, cwd=str(REPO))
    res = {}
    try:
        for name, p in procs.items():
            out, err = p.communicate(timeout=90)
            res[name] = (p.returncode, out, err)
    finally:
        for p in procs.values():
            if p.poll() is None:
                p.kill()
                p.wait(timeout=5)
    return res


@pytest.fixture(scope="module")
def bad_inputs(live, tmp_path_factory):
    from ullt_ros.formats.recording import BagWriter
    tmp = tmp_path_factory.mktemp("bad")
    src = sorted(live.bag.glob("*.mcap"))[0].read_bytes()
    n = len(src)
    files = {"cut": src[: int(0.6 * n)],
             # inside the chunked data section (the summary at the end is not covered by
             # the data CRC the reader checks)
             "flipped": src[: n // 4] + bytes(b ^ 0xFF for b in src[n // 4: n // 4 + 64])
             + src[n // 4 + 64:],
             "cut_garbage": src[: int(0.6 * n)] + bytes(range(256)) * 20,
             "garbage": src + bytes(range(256)) * 20}
    for name, data in files.items():
        (tmp / f"{name}.mcap").write_bytes(data)
    nokin = tmp / "nokin"
    w = BagWriter(str(nokin))
    w.add_topic("/flag", "std_msgs/msg/Bool")
    for i in range(10):
        w.write("/flag", b"\x00\x01\x00\x00\x01", i + 1)
    w.close()
    # as processes (exit code, no traceback): the main cases; in-process (same main()): the rest
    cases = {name: [tmp / f"{name}.mcap"] for name in ("cut", "flipped", "garbage")}
    cases["missing"] = [tmp / "no_such_bag"]
    res = _cli_runs(cases, tmp)
    from ullt_ros.cli import replay
    for name, path in (("cut_garbage", tmp / "cut_garbage.mcap"), ("nokin", nokin)):
        out, err = io.StringIO(), io.StringIO()
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            rc = replay.main([str(path), "--no-rrd", "-o", str(tmp / f"out_{name}")])
        res[name] = (rc, out.getvalue(), err.getvalue())
    return tmp, res


@pytest.mark.parametrize("name", ["cut", "flipped", "cut_garbage"])
def test_corrupt_mcap_clear_error_partial_summary(bad_inputs, name):
    tmp, res = bad_inputs
    rc, out, err = res[name]
    assert "Traceback" not in err, err
    assert rc == 1, (rc, err)
    f = str(tmp / f"{name}.mcap")
    lines = [ln for ln in err.splitlines() if f in ln]
    assert lines and "error" in lines[0] and "read stopped" in lines[0], err
    assert "ullt_replay:" in out and "samples from WingKinematics" in out, out
    samples = int(out.split("ullt_replay: ")[1].split(" samples")[0])
    assert samples > 100


def test_truncated_error_names_the_problem(bad_inputs):
    """BUG (ullt_ros/replay.py, read_bag): ``exc or 'truncated or corrupt file'`` never falls
    back (an exception object is truthy), so a cut file reports ``EndOfFile: ;`` with no
    description of the problem."""
    _, res = bad_inputs
    _, _, err = res["cut"]
    line = [ln for ln in err.splitlines() if "read stopped" in ln][0]
    detail = line.split("read stopped after", 1)[1].split(":", 2)[-1]
    detail = detail.replace("analysing what was read", "").strip(" ;")
    assert detail, f"no description of the problem in: {line!r}"


def test_garbage_after_complete_mcap_is_reported(bad_inputs):
    """Bytes appended after a complete MCAP (footer + magic) are a corrupt file too.

    BUG (ullt_ros/replay.py, read_bag): the StreamReader stops at the footer, the trailing
    bytes are never looked at, and the replay exits 0 without a word."""
    tmp, res = bad_inputs
    rc, out, err = res["garbage"]
    assert "samples from WingKinematics" in out
    assert rc == 1 and str(tmp / "garbage.mcap") in err, (rc, err)


def test_missing_path_exit_2(bad_inputs):
    tmp, res = bad_inputs
    rc, out, err = res["missing"]
    assert rc == 2, (rc, err)
    assert "Traceback" not in err
    assert str(tmp / "no_such_bag") in err and "no such" in err


def test_bag_without_kinematics(bad_inputs):
    _, res = bad_inputs
    rc, out, err = res["nokin"]
    assert rc == 1, (rc, err)
    assert "Traceback" not in err
    assert "no WingKinematics or JointState messages" in err


def test_drifting_given_rates_are_named_and_use_input_rates_false_mends_them(capsys, tmp_path):
    """A bag whose heave rates are 1.5x the derivative of its heave: the state-space replay
    reports no complete cycle and names the heave rate (``rates_drifting``, and a line of the
    summary); with ``use_input_rates: false`` in the parameter file the same bag gives the
    cycles of the bag with no rates, to the bit."""
    from rclpy.serialization import serialize_message
    from ullt_ros.core.kinematics import Kinematics
    from ullt_ros.formats.recording import BagWriter
    from ullt_ros.ros.kinematics_sim import kinematics_msg
    kin = Kinematics.sinusoid(K * 2 * U / CHORD / (2 * math.pi), heave=H0)
    bags = {}
    for name, scale in (("wrong", 1.5), ("none", None)):
        bags[name] = path = tmp_path / name
        w = BagWriter(str(path))
        w.add_topic("/wk", "ullt_msgs/msg/WingKinematics")
        for n in range(int(5 * RATE)):
            ns = 1_700_000_000 * 10**9 + int(round(n * 1e9 / RATE))
            q, qd, _ = kin.sample(n / RATE)
            rates = None if scale is None else tuple(scale * v for v in qd)
            w.write("/wk", serialize_message(kinematics_msg(ns, q, rates, speed=U)), ns)
        w.close()
        assert w.ok, w.error
    doc = {"/**/loads_node": {"ros__parameters": {"estimator_mode": "state_space",
                                                  "use_input_rates": False}}}
    ignore = tmp_path / "ignore_rates.yaml"
    ignore.write_text(yaml.safe_dump(doc))
    common = ["--mode", "state_space", "--no-rrd", "--no-bag", "--no-figures"]
    runs = {}
    for key, bag, extra in (("wrong", bags["wrong"], []), ("none", bags["none"], []),
                            ("ignored", bags["wrong"], ["--params-file", ignore])):
        code, out, err = _main([bag, *common, *extra, "-o", tmp_path / f"o_{key}"], capsys)
        assert code == 0, err
        runs[key] = (out, json.loads((tmp_path / f"o_{key}" / "summary.json").read_text()))
    out, s = runs["wrong"]
    assert not s["cycles"] and s["rates_drifting"]["heave"] > 0.5 * s["samples"], s
    assert "IMPLAUSIBLE with drifting rates: heave" in out and "use_input_rates" in out, out
    (_, ref), (out, s) = runs["none"], runs["ignored"]
    assert ref["cycles"] and s["cycles"] == ref["cycles"] and not s["rates_drifting"]
    assert "IMPLAUSIBLE with drifting rates" not in out
