"""The offline estimator ``python -m ullt_ros.cli.estimate`` (console script ``ullt_estimate``):
CSV in, per-sample loads out, against the in-process ``LoadEstimator``."""
import csv
import io
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from ullt_ros import Wing, default_stations
from ullt_ros.core.conventions import CONVENTIONS
from ullt_ros.estimation.estimator import EstimatorConfig, LoadEstimator

PY = sys.executable
REPO = Path(__file__).resolve().parents[2]
CHORD, U = 0.1, 0.1           # CLI defaults
N_ST = 16                     # CLI default stations
RATE_COLS = ("heave_rate", "pitch_rate", "flap_rate")
ACCEL_COLS = ("heave_accel", "pitch_accel", "flap_accel")


def run(*args):
    return subprocess.run([PY, "-m", "ullt_ros.cli.estimate"] + [str(a) for a in args],
                          capture_output=True, text=True, timeout=120, cwd=REPO,
                          env={**os.environ, "PYTHONWARNINGS": "ignore"})


def kinematics(n_cycles=6, n_per=100, k=0.4, h0=0.2 * CHORD, a0=0.05, speed=U):
    """Rows (t, heave, pitch, U, rates, accels) of heave + pitch at reduced frequency k."""
    om = 2 * speed * k / CHORD
    rows = []
    for i in range(n_cycles * n_per):
        t = i * 2 * math.pi / om / n_per
        c, s = math.cos(om * t), math.sin(om * t)
        c2, s2 = math.cos(om * t + 1.0), math.sin(om * t + 1.0)
        rows.append(dict(t=t, heave=h0 * c, pitch=a0 * c2, U=speed,
                         rates=(-h0 * om * s, -a0 * om * s2, 0.0),
                         accels=(-h0 * om * om * c, -a0 * om * om * c2, 0.0)))
    return rows


def write_csv(path, rows, with_u_and_rates=False):
    cols = ["t", "heave", "pitch"]
    if with_u_and_rates:
        cols += ["U", *RATE_COLS, *ACCEL_COLS]
    with open(path, "w") as f:
        f.write(",".join(cols) + "\n")
        for r in rows:
            vals = [r["t"], r["heave"], r["pitch"]]
            if with_u_and_rates:
                vals += [r["U"], *r["rates"], *r["accels"]]
            f.write(",".join(repr(float(v)) for v in vals) + "\n")
    return cols


def read_output(path):
    text = Path(path).read_text()
    comments = [ln for ln in text.splitlines() if ln.startswith("#")]
    body = [ln for ln in text.splitlines() if not ln.startswith("#")]
    table = list(csv.reader(io.StringIO("\n".join(body))))
    return comments, table[0], [[float(v) for v in row] for row in table[1:]]


def inprocess(rows, mode="harmonic", give=False):
    cfg = EstimatorConfig(Wing.rectangular(3.0, CHORD), speed=U, mode=mode, n_stations=N_ST)
    est = LoadEstimator(cfg)
    out = []
    for r in rows:
        out.append(est.update(r["t"], r["heave"], r["pitch"], 0.0,
                              speed=r["U"] if give else None,
                              rates=r["rates"] if give else None,
                              accels=r["accels"] if give else None))
    return out


def expected_header():
    h = ["t", "CL", "CM", "lift", "moment", "lev_warning"]
    for i in range(N_ST):
        h += [f"cl_{i}", f"cm_{i}", f"lesp_{i}"]
    return h + ["status"]


def close(a, b):
    """Equal within the CLI's 9 significant digits (NaN equals NaN)."""
    if math.isnan(b):
        return math.isnan(a)
    return abs(a - b) <= 2e-8 * abs(b) + 1e-14


def check_rows(data, est, header):
    assert len(data) == len(est)
    col = {name: i for i, name in enumerate(header)}
    for row, e in zip(data, est):
        assert row[col["t"]] == e.t
        assert int(row[col["status"]]) == int(e.status)
        assert int(row[col["lev_warning"]]) == int(e.lev_warning)
        for name in ("CL", "CM", "lift", "moment"):
            assert close(row[col[name]], getattr(e, name)), name
        for i in (0, N_ST // 2, N_ST - 1):
            assert close(row[col[f"cl_{i}"]], e.cl[i])
            assert close(row[col[f"cm_{i}"]], e.cm[i])
            assert close(row[col[f"lesp_{i}"]], e.lesp[i])


# ------------------------------------------------------------------ good input
@pytest.fixture(scope="module")
def harmonic_run(tmp_path_factory):
    d = tmp_path_factory.mktemp("harm")
    rows = kinematics()
    src, dst = d / "kin.csv", d / "loads.csv"
    write_csv(src, rows)
    r = run(src, "-o", dst)
    return rows, r, dst


def test_output_header_and_rows(harmonic_run):
    rows, r, dst = harmonic_run
    assert r.returncode == 0, r.stderr
    comments, header, data = read_output(dst)
    assert header == expected_header()
    st_line = [c for c in comments if c.startswith("# stations y/s:")]
    assert len(st_line) == 1
    st = np.array([float(v) for v in st_line[0].split(":", 1)[1].split()])
    assert np.allclose(st, default_stations(N_ST), atol=1e-6)
    assert f"# conventions: {CONVENTIONS}" in comments
    assert any("rectangular AR 3" in c and "mode harmonic" in c for c in comments)
    assert len(data) == len(rows)
    assert all(len(row) == len(header) for row in data)
    assert f"{len(rows)} rows written, 0 skipped" in r.stderr


def test_harmonic_matches_inprocess(harmonic_run):
    rows, r, dst = harmonic_run
    _, header, data = read_output(dst)
    est = inprocess(rows)
    check_rows(data, est, header)
    # locked, valid steady state over the last cycle
    tail = data[-100:]
    assert all(int(row[-1]) == 0 for row in tail)
    assert np.ptp([row[1] for row in tail]) > 0.1


def test_state_space_with_speed_and_rate_columns(tmp_path):
    rows = kinematics(n_cycles=3, speed=0.12)
    src, dst = tmp_path / "kin.csv", tmp_path / "loads.csv"
    write_csv(src, rows, with_u_and_rates=True)
    r = run(src, "-o", dst, "--mode", "state_space")
    assert r.returncode == 0, r.stderr
    comments, header, data = read_output(dst)
    assert any("mode state_space" in c and "U from CSV" in c for c in comments)
    assert header == expected_header()
    est = inprocess(rows, mode="state_space", give=True)
    # exact rates, a motion under way: valid once the start-up transient has decayed, then
    # for good (the last two of three cycles)
    first = next(i for i, e in enumerate(est) if e.valid)
    assert first < len(est) // 3 and all(e.valid for e in est[first:])
    check_rows(data, est, header)
    # lift uses the CSV speed
    qS = 0.5 * 1000.0 * 0.12 ** 2 * Wing.rectangular(3.0, CHORD).area
    assert data[-1][3] == pytest.approx(qS * data[-1][1], rel=1e-7)


# ------------------------------------------------------------------ bad rows
def test_bad_rows_reported_and_skipped(tmp_path):
    rows = kinematics(n_cycles=3)
    src, dst = tmp_path / "kin.csv", tmp_path / "loads.csv"
    lines = ["t,heave,pitch"] + [f"{r['t']!r},{r['heave']!r},{r['pitch']!r}" for r in rows]
    # file line numbers (header = line 1, data row i = line i + 2) of the inserted bad rows
    bad = {}
    inserts = [(50, lambda prev: f"{prev['t']!r},0.001,0.0", "repeated stamp"),
               (120, lambda prev: f"{prev['t'] + 1e-3!r},abc,0.0", "not a number"),
               (200, lambda prev: f"{prev['t'] + 1e-3!r},0.0", "wrong number of fields"),
               (240, lambda prev: f"{prev['t'] - 1.0!r},0.0,0.0", "older than the last"),
               (260, lambda prev: f"{prev['t'] + 1e-3!r},nan,0.0", "not finite")]
    for idx, make, _what in sorted(inserts, reverse=True):
        lines.insert(idx + 1, make(rows[idx - 1]))        # right after data row idx - 1
    for n, ln in enumerate(lines, start=1):
        for idx, make, what in inserts:
            if ln == make(rows[idx - 1]):
                bad[n] = what
    assert len(bad) == len(inserts)
    src.write_text("\n".join(lines) + "\n")
    r = run(src, "-o", dst)
    assert r.returncode == 0, r.stderr
    skipped = [ln for ln in r.stderr.splitlines() if "skipped" in ln and ":" in ln
               and "rows written" not in ln]
    assert len(skipped) == len(bad)
    for ln, (n, what) in zip(skipped, sorted(bad.items())):
        assert f"{src}:{n}:" in ln, ln
        assert what in ln, ln
    assert f"{len(rows)} rows written, {len(bad)} skipped" in r.stderr
    _, header, data = read_output(dst)
    assert len(data) == len(rows)
    check_rows(data, inprocess(rows), header)


def test_bad_row_line_number_after_blank_line(tmp_path):
    """A blank line is skipped by the CSV reader; the reported line numbers must still be the
    file's. FAILS with the current CLI (real bug): it numbers records, not lines, so every
    report after a blank line is one line early (csv.DictReader skips blank rows; use
    reader.line_num)."""
    src, dst = tmp_path / "kin.csv", tmp_path / "loads.csv"
    src.write_text("t,heave,pitch\n0.0,0,0\n\n0.1,abc,0\n0.2,0,0\n")
    r = run(src, "-o", dst)
    assert r.returncode == 0, r.stderr
    skipped = [ln for ln in r.stderr.splitlines() if "skipped" in ln and "rows written" not in ln]
    assert len(skipped) == 1
    assert f"{src}:4:" in skipped[0], skipped[0]


# ------------------------------------------------------------------ bad options
@pytest.mark.parametrize("opts", [("--chord", "-0.1"), ("--mode", "bogus")],
                         ids=["negative-chord", "unknown-mode"])
def test_bad_options_exit_2_one_line(tmp_path, opts):
    src = tmp_path / "kin.csv"
    write_csv(src, kinematics(n_cycles=1, n_per=10))
    r = run(src, *opts)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    assert lines[0].startswith("ullt_estimate: error:") and opts[0] in lines[0]
    assert r.stdout == ""


def test_missing_file(tmp_path):
    missing = tmp_path / "nope.csv"
    r = run(missing, "-o", tmp_path / "out.csv")
    assert r.returncode != 0
    assert "Traceback" not in r.stderr
    assert str(missing) in r.stderr and "No such file" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1


def test_spaced_header_and_byte_order_mark_read_the_columns(tmp_path):
    """ "t, heave, pitch" (spaces after the commas) and a UTF-8 byte-order mark (a
    spreadsheet's "CSV UTF-8"): the same loads as the plain file (before: the motion columns
    were " heave", " pitch", read as missing, so every load was 0 and valid; the BOM gave
    "no header row with a 't' column")."""
    rows = kinematics(n_cycles=3)
    plain = tmp_path / "plain.csv"
    write_csv(plain, rows)
    text = plain.read_text()
    spaced = tmp_path / "spaced.csv"
    spaced.write_text(text.replace(",", ", "))
    bom = tmp_path / "bom.csv"
    bom.write_bytes(b"\xef\xbb\xbf" + text.encode())
    outs = {}
    for f in (plain, spaced, bom):
        r = run(f, "-o", tmp_path / f"out_{f.stem}.csv")
        assert r.returncode == 0 and "warning" not in r.stderr, r.stderr
        outs[f.stem] = read_output(tmp_path / f"out_{f.stem}.csv")
    _, header, plain_rows = outs["plain"]
    for name in ("spaced", "bom"):
        assert outs[name][1] == header
        assert np.array_equal(np.array(outs[name][2]), np.array(plain_rows), equal_nan=True)
    cl = np.array(plain_rows)[:, header.index("CL")]
    assert np.nanmax(np.abs(cl)) > 0.01                         # not all zeros


def test_unknown_column_is_named(tmp_path):
    """A misspelt motion column ("pich") reads as zero pitch: a warning names it."""
    f = tmp_path / "typo.csv"
    f.write_text("t,heave,pich\n0.0,0.0,0.01\n0.01,0.0,0.01\n")
    r = run(f, "-o", tmp_path / "o.csv")
    assert r.returncode == 0
    assert "ignoring unknown column(s) 'pich'" in r.stderr and "pitch" in r.stderr


@pytest.mark.parametrize("what", ["folder", "binary"])
def test_unreadable_input_one_line_exit_2(tmp_path, what):
    if what == "folder":
        f = tmp_path / "a_folder"
        f.mkdir()
    else:
        f = tmp_path / "bin.csv"
        f.write_bytes(b"t,heave\n\xff\xfe\x00\x01\n")
    r = run(f, "-o", tmp_path / "o.csv")
    assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("ullt_estimate: error:") and str(f) in lines[0]
