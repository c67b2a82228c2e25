"""The Rerun view (``formats.rerun_view``): WingLoads / WingModel decoding, full-rate column
logging, the spanwise plots and the blueprint, read back from real .rrd files with the
``rerun`` CLI (``rrd verify``, ``rrd print``). No ROS process; rclpy only to cross-check the
decoder against rmw's serialization (marked ``ros``)."""
from __future__ import annotations

import math
import re

import numpy as np
import pytest

from ullt_ros.formats.messages import invalid_loads_bytes, loads_bytes, model_bytes
from ullt_ros.formats.rerun_view import (ENTITIES, SERIES, SPANWISE, RerunLog, _nice,
                                         decode_loads, decode_model)
from ullt_ros.ros.testing import rerun_cli

T0 = 1_700_000_000 * 10**9
RATE = 1000.0
FREQ = 10.0                      # heave [Hz] at U = 1 m/s, chord 0.1 m: k = 3.1


@pytest.fixture(scope="module")
def estimates():
    """Real estimates of a 10 Hz heave sampled at 1 kHz (warming up, then valid)."""
    from ullt_ros.estimation.estimator import LoadEstimator
    from ullt_ros.estimation.sample import Sample
    from ullt_ros.ros import params as P
    est = LoadEstimator(P.estimator_config(dict(P.defaults(), default_speed=1.0)))
    out = []
    for i in range(600):
        t = i / RATE
        h = 0.005 * math.cos(2 * math.pi * FREQ * t)
        out.append(est.push(Sample(T0 + i * 1_000_000, h, 0.0, 0.0, 1.0, (math.nan,) * 3,
                                   (math.nan,) * 3, math.nan, "wing")))
    assert any(e.valid for e in out) and not out[0].valid
    return out


def _print(path, verbose: bool = False) -> str:
    p = rerun_cli("rrd", "print", *(["-vvv"] if verbose else []), path)
    assert p.returncode == 0, p.stderr[-2000:]
    return p.stdout


def _rows(out: str, entity: str, component: str) -> int:
    return sum(int(n) for n in re.findall(
        rf"with (\d+) rows .* - /{entity} - data columns: \[{component}\]", out))


def _series(verbose: str, entity: str) -> list[tuple[str, float]]:
    """(time, value) rows of a Scalars entity in ``rrd print -vvv`` output."""
    rows, inside = [], False
    for line in verbose.splitlines():
        if line.startswith("Chunk("):
            inside = f" - /{entity} - " in line
        elif inside:
            m = re.search(r"┆ (\S+T[\d:.]+) +┆ \[([-+\deE.naninf]+)\]", line)
            if m:
                rows.append((m.group(1), float(m.group(2))))
    return rows


# ------------------------------------------------------------------------------------------
# decoding what the node publishes
# ------------------------------------------------------------------------------------------
def test_decode_loads_gives_the_estimate(estimates):
    for e in estimates[::37] + [estimates[-1]]:
        f = decode_loads(loads_bytes(e, "wing_frame"))
        assert f.stamp_ns == e.stamp_ns and f.status == int(e.status) and f.valid == e.valid
        for name in ("CL", "CM", "CT", "CP", "lift", "moment", "speed", "k"):
            a, b = getattr(f, name), getattr(e, name)
            assert a == b or (math.isnan(a) and math.isnan(b)), name
        for name in ("cl", "cm", "lesp"):
            np.testing.assert_array_equal(getattr(f, name), np.asarray(getattr(e, name)))
        np.testing.assert_array_equal(f.lev_flags, np.asarray(e.lev_flags, bool))
        assert f.lev_warning == e.lev_warning
    f = decode_loads(invalid_loads_bytes(T0 + 5, "", 16, "harmonic"))
    assert f.stamp_ns == T0 + 5 and f.status == 16 and not f.valid
    assert f.cl.size == 0 and f.lev_flags.size == 0 and math.isnan(f.CL)
    with pytest.raises(ValueError):
        decode_loads(b"\x01\x00\x00\x00" + bytes(40))


def test_decode_model_gives_stations_and_lesp_critical(estimates):
    info = estimates[0].info
    m = decode_model(model_bytes(info, T0, "wing"))
    np.testing.assert_array_equal(m.stations, np.asarray(info.stations))
    assert (m.lesp_critical, m.mean_chord) == (info.lesp_critical, info.mean_chord)


@pytest.mark.ros
def test_decoders_match_rmw_serialization():
    from rclpy.serialization import serialize_message
    from ullt_msgs.msg import WingLoads, WingModel
    rng = np.random.default_rng(3)
    for frame, n, amp in (("", 1, 0), ("w", 7, 7), ("a_longer_frame_id", 32, 0), ("xyz", 5, 5)):
        m = WingLoads()
        m.header.stamp.sec, m.header.stamp.nanosec = 1_700_000_123, 456_789
        m.header.frame_id = frame
        m.lift_coefficient, m.moment_coefficient, m.thrust_coefficient = rng.normal(size=3)
        m.power_coefficient, m.lift, m.pitching_moment = rng.normal(size=3)
        m.cl, m.cm, m.lesp = (rng.normal(size=n) for _ in range(3))
        m.chordwise_force, m.suction = rng.normal(size=n), rng.normal(size=n)
        m.lesp_amplitude = rng.normal(size=amp)
        m.lev_flags = [bool(x) for x in rng.integers(0, 2, n)]
        m.lev_warning, m.status, m.valid = True, 40, False
        f = decode_loads(serialize_message(m))
        assert f.stamp_ns == 1_700_000_123 * 10**9 + 456_789
        assert (f.CL, f.CM, f.CT, f.CP, f.lift, f.moment) == (
            m.lift_coefficient, m.moment_coefficient, m.thrust_coefficient,
            m.power_coefficient, m.lift, m.pitching_moment)
        np.testing.assert_array_equal(f.lesp, np.asarray(m.lesp))
        assert list(f.lev_flags) == list(m.lev_flags)
        assert (f.lev_warning, f.status, f.valid) == (True, 40, False)
        wm = WingModel()
        wm.header.frame_id, wm.planform = frame, "tapered" * (n % 3)
        wm.lesp_critical, wm.span_stations, wm.mean_chord = 0.21, np.linspace(-1, 1, n), 0.07
        d = decode_model(serialize_message(wm))
        assert (d.lesp_critical, d.mean_chord) == (0.21, 0.07)
        assert np.array_equal(d.stations, np.linspace(-1, 1, n))


def test_nice_full_scales():
    assert [_nice(x) for x in (0.3, 1.0, 1.01, 4.2, 7.0, 0.0012)] == \
        [0.5, 1.0, 2.0, 5.0, 10.0, 0.002]


# ------------------------------------------------------------------------------------------
# what an .rrd holds
# ------------------------------------------------------------------------------------------
def test_every_sample_is_logged_so_a_wingbeat_is_not_aliased(tmp_path):
    """A 30 Hz sinusoid at 1 kHz: all its samples are in the .rrd, values and stamps exact
    (a 10 Hz sampler showed one phase of it: a flat line)."""
    st = np.linspace(-1, 1, 8)
    path = tmp_path / "beat.rrd"
    rr = RerunLog("save", path=str(path), stations=st, lesp_critical=0.16)
    n = 300
    cl = [math.sin(2 * math.pi * 30 * i / RATE) for i in range(n)]
    for i in range(n):
        rr.log(100.0 + i / RATE, CL=cl[i], CM=0.0, CT=0.01, CP=0.2, lift=1.0, moment=0.1,
               cl=np.full(8, cl[i]), cm=np.zeros(8), lesp=0.1 * np.ones(8),
               lev_flags=np.zeros(8, bool), lev_warning=False, lesp_critical=0.16,
               stamp_ns=100 * 10**9 + i * 1_000_000)
    rr.close()
    assert rerun_cli("rrd", "verify", path).returncode == 0
    series = _series(_print(path, verbose=True), "loads/CL")
    assert len(series) == n
    assert [v for _, v in series] == pytest.approx(cl, abs=1e-15)
    assert series[1][0].endswith("00:01:40.001") and series[-1][0].endswith("00:01:40.299")
    assert max(v for _, v in series) > 0.99 and min(v for _, v in series) < -0.99


def test_loads_bytes_logged_as_columns(tmp_path, estimates):
    """``log_loads`` of what the node publishes (valid and invalid layouts mixed, as the
    output process gets them): one row per message in every time series, one spanwise line
    per valid one, all entities present, the blueprint pins the stamp timeline."""
    info = estimates[0].info
    datas = [invalid_loads_bytes(T0 - 1000, "wing", 16, "harmonic")]
    datas += [loads_bytes(e, "wing") for e in estimates]
    path = tmp_path / "loads.rrd"
    rr = RerunLog("save", path=str(path), batch_rows=256)
    rr.log_model(model_bytes(info, T0, "wing"))
    rr.log_loads(datas[:100])
    rr.log_loads(datas[100:])
    assert rr.count == len(datas)
    rr.close()
    assert rerun_cli("rrd", "verify", path).returncode == 0, "rrd verify failed"
    out = _print(path)
    missing = [e for e in ENTITIES if f" - /{e} - " not in out]
    assert not missing, missing
    assert _rows(out, "lev/warning", "Scalars:scalars") == len(datas)
    assert _rows(out, "lesp/critical", "Scalars:scalars") == len(datas)
    with_arrays = [e for e in estimates if np.all(np.isfinite(e.lesp)) and len(e.cl)]
    # snapshots: every sample while k is unknown, then >= 64 per 10 Hz cycle (640 of 1000)
    lines = _rows(out, "spanwise/cl", "LineStrips2D:strips")
    assert 0.64 * len(with_arrays) - 2 <= lines <= len(with_arrays), (lines, len(with_arrays))
    for q in SPANWISE:
        assert _rows(out, q, "LineStrips2D:strips") == lines, q
    assert _rows(out, "spanwise/lesp/lev", "Points2D:positions") == lines
    valid_cl = [e for e in estimates if math.isfinite(e.CL)]
    assert _rows(out, "loads/CL", "Scalars:scalars") == len(valid_cl)
    # one chunk per entity per batch (with the footer, the writer keeps an index entry per chunk)
    chunks = len(re.findall(r" - /loads/CM - data columns: \[Scalars:scalars\]", out))
    assert chunks <= math.ceil(len(datas) / 256) + 2
    verbose = _print(path, verbose=True)
    panel = verbose[verbose.index(" - /time_panel - "):]
    assert re.search(r"\[stamp\]", panel[:20000]), "time panel not pinned to 'stamp'"
    assert "LESP_crit" in verbose and "y/s = -1" in verbose


def test_without_footer_the_rrd_is_complete_and_optimize_adds_the_footer(tmp_path, estimates):
    """``footer=False`` (the live node's default: the footer's chunk index grows in memory
    with the file): the same rows as with the footer; Rerun's full verify says the footer is
    missing, its stream verify passes, and ``rerun rrd optimize`` writes a file with the
    footer and the same rows."""
    info = estimates[0].info
    datas = [loads_bytes(e, "wing") for e in estimates]
    paths = {}
    for footer in (True, False):
        paths[footer] = tmp_path / f"footer_{footer}.rrd"
        rr = RerunLog("save", path=str(paths[footer]), batch_rows=256, footer=footer)
        rr.log_model(model_bytes(info, T0, "wing"))
        rr.log_loads(datas)
        rr.close()
    assert rerun_cli("rrd", "verify", paths[True]).returncode == 0
    full = rerun_cli("rrd", "verify", paths[False])
    assert full.returncode != 0 and "footer" in (full.stdout + full.stderr).lower()
    assert rerun_cli("rrd", "verify", "--check-footers", "false", paths[False]).returncode == 0
    indexed = tmp_path / "indexed.rrd"
    assert rerun_cli("rrd", "optimize", paths[False], "-o", indexed).returncode == 0
    assert rerun_cli("rrd", "verify", indexed).returncode == 0
    for path in (paths[False], indexed):
        out = _print(path)
        for entity, column in (("lev/warning", "Scalars:scalars"),
                               ("spanwise/cl", "LineStrips2D:strips")):
            assert _rows(out, entity, column) == _rows(_print(paths[True]), entity, column)
    assert _rows(_print(indexed), "lev/warning", "Scalars:scalars") == len(datas)


def test_spanwise_snapshots_follow_the_wingbeat(tmp_path):
    """At least SNAPSHOTS_PER_CYCLE per cycle of f = k U / (pi cbar); every sample while the
    frequency is unknown."""
    from ullt_ros.formats.rerun_view import SNAPSHOTS_PER_CYCLE
    st = np.linspace(-1, 1, 4)
    path = tmp_path / "snap.rrd"
    rr = RerunLog("save", path=str(path))
    rr.set_model(st, 0.2, mean_chord=0.1)
    f = 1.27                                          # k 0.4 at U 1 m/s, cbar 0.1 m
    for i in range(3000):                             # 1 s unknown, then 2 s at f
        k = math.nan if i < 1000 else f * math.pi * 0.1 / 1.0
        rr.log(10.0 + i / RATE, CL=0.1, CM=0.0, lift=0.0, moment=0.0, cl=np.ones(4),
               cm=np.ones(4), lesp=np.full(4, 0.1), lev_flags=np.zeros(4, bool),
               lev_warning=False, lesp_critical=0.2, speed=1.0, k=k)
    rr.close()
    out = _print(path)
    lines = _rows(out, "spanwise/cm", "LineStrips2D:strips")
    expected = 1000 + 2.0 * f * SNAPSHOTS_PER_CYCLE
    assert abs(lines - expected) <= 3, (lines, expected)
    assert _rows(out, "loads/CM", "Scalars:scalars") == 3000


def test_full_scale_grows_and_is_logged_with_the_lines(tmp_path):
    st = np.linspace(-1, 1, 5)
    path = tmp_path / "scale.rrd"
    rr = RerunLog("save", path=str(path), stations=st, lesp_critical=0.2, batch_rows=10)
    for i, a in enumerate([0.3] * 10 + [1.5] * 10 + [0.1] * 10):
        rr.log(10.0 + i * 1e-3, CL=a, CM=0.0, lift=0.0, moment=0.0, cl=np.full(5, a),
               cm=np.zeros(5), lesp=np.full(5, 0.5 * a), lev_flags=np.full(5, a > 1),
               lev_warning=a > 1, lesp_critical=0.2)
    assert rr._full["spanwise/cl"] == 2.0            # 1.5 x 1.1 -> 2; never shrinks
    assert rr._full["spanwise/lesp"] == 1.0          # 0.75 x 1.1 -> 1
    rr.close()
    verbose = _print(path, verbose=True)
    assert "C_l = +0.5" in verbose and "C_l = +2" in verbose    # the first, then the grown
    assert "+LESP_crit 0.2" in verbose


def test_rerunlog_series_and_entities_are_consistent():
    assert set(SERIES) | set(SPANWISE) <= set(ENTITIES)
    assert {"loads/CT", "loads/CP", "lesp/critical", "spanwise/lesp/lev"} <= set(ENTITIES)
    rr = RerunLog("off")
    assert not rr.due(0.0)
    rr.log_loads([b"ignored when off"])
    rr.close()


def test_line_strips_built_as_arrow_are_reruns_own(tmp_path):
    """The spanwise strips handed to Rerun as one Arrow array are what Rerun makes of the same
    (k, n, 2) points itself (the type it checks before taking an array as is, every value)."""
    import rerun as rr
    log = RerunLog("save", path=str(tmp_path / "x.rrd"))
    try:
        for k, n in ((1, 2), (5, 32), (64, 7)):
            pts = np.random.default_rng(k).standard_normal((k, n, 2))
            ours = log._strips(pts)
            theirs = rr.components.LineStrip2DBatch(pts).as_arrow_array()
            assert ours.type == theirs.type and ours.equals(theirs), (k, n)
    finally:
        log.close()
