"""Offline load estimation from a kinematics CSV: ``python -m ullt_ros.cli.estimate``
(console script ``ullt_estimate``). No ROS needed.

Input CSV (header row): ``t`` [s], ``heave`` [m], ``pitch`` [rad], ``flap`` [rad], optional
``U`` [m/s] and optional ``heave_rate``, ``pitch_rate``, ``flap_rate``, ``heave_accel``,
``pitch_accel``, ``flap_accel`` (names stripped of spaces; UTF-8, with or without a byte-order
mark). A missing motion column means zero; an unknown column is named in a warning (a misspelt
one would otherwise read as zero). Output: one row per input
sample, ``t, CL, CM, lift, moment, lev_warning``, then ``cl_i, cm_i, lesp_i`` per station i,
then ``status`` (0 = valid; bits of ``estimator.Status``), under a ``#`` comment header.
Malformed or rejected rows are reported on stderr with their line number and skipped.
"""
from __future__ import annotations

import csv
import math
import sys

from ullt_ros.core.conventions import CONVENTIONS, LESP_CRITICAL_PAPER
from ullt_ros.estimation.estimator import MODES, EstimatorConfig, LoadEstimator, RejectedSample
from ullt_ros.cli.solve import _Parser, _positive, add_wing_options, wing_from_args

MOTION_COLUMNS = ("heave", "pitch", "flap")
RATE_COLUMNS = ("heave_rate", "pitch_rate", "flap_rate")
ACCEL_COLUMNS = ("heave_accel", "pitch_accel", "flap_accel")
KNOWN_COLUMNS = frozenset(("t", "U") + MOTION_COLUMNS + RATE_COLUMNS + ACCEL_COLUMNS)


def build_parser():
    p = _Parser(prog="ullt_estimate", description=(
        "Unsteady lifting-line loads and LEV warnings for every sample of a kinematics CSV."))
    p.add_argument("csv", help="input CSV with a header row (t, heave, pitch, flap[, U, rates])")
    add_wing_options(p)
    p.set_defaults(stations=16)
    p.add_argument("--chord", type=_positive("--chord"), default=0.1,
                   help="mean chord cbar [m] (default 0.1)")
    p.add_argument("--density", type=_positive("--density"), default=1000.0,
                   help="fluid density [kg/m^3] (default 1000, water)")
    p.add_argument("--speed", type=_positive("--speed"), default=0.1,
                   help="freestream speed [m/s] when the CSV has no U column (default 0.1)")
    p.add_argument("--mode", choices=MODES, default="harmonic")
    p.add_argument("--lesp-critical", type=_positive("--lesp-critical"),
                   default=LESP_CRITICAL_PAPER, help=f"default {LESP_CRITICAL_PAPER}")
    p.add_argument("-o", "--output", default="-", help="output CSV (default stdout)")
    return p


def _float(row, name, line):
    text = row.get(name)
    if text is None or text.strip() == "":
        return None
    try:
        return float(text)
    except ValueError:
        raise ValueError(f"line {line}: column {name!r} is not a number: {text!r}") from None


def _triple(row, cols, names, line) -> tuple[float, float, float] | None:
    """(heave, pitch, flap) derivatives of a row: None if no column is given, NaN per gap."""
    v = [_float(row, c, line) if c in cols else None for c in names]
    if all(x is None for x in v):
        return None
    a, b, c = (math.nan if x is None else x for x in v)
    return (a, b, c)


def run(args, out, err) -> tuple[int, int]:
    """Estimate every row; returns (rows written, rows skipped)."""
    wing = wing_from_args(args, mean_chord=args.chord)
    cfg = EstimatorConfig(wing, density=args.density, speed=args.speed, pivot=args.pivot,
                          xm=args.xm, lesp_critical=args.lesp_critical,
                          n_stations=args.stations, mode=args.mode, n_terms=args.terms)
    est = LoadEstimator(cfg)
    st = est.table.stations
    # (utf-8-sig: a spreadsheet's "CSV UTF-8" starts with a byte-order mark; skipinitialspace
    # and strip: "t, heave" names the column "heave", not " heave", which would read as zeros)
    with open(args.csv, newline="", encoding="utf-8-sig") as f:
        reader = csv.DictReader(f, skipinitialspace=True)
        if reader.fieldnames is not None:
            reader.fieldnames = [name.strip() for name in reader.fieldnames]
        if reader.fieldnames is None or "t" not in reader.fieldnames:
            raise SystemExit(f"ullt_estimate: error: {args.csv}: no header row with a 't' column")
        cols = set(reader.fieldnames)
        unknown = sorted(cols - KNOWN_COLUMNS)
        if unknown:                      # a misspelt motion column would silently read as 0
            err.write(f"ullt_estimate: warning: ignoring unknown column(s) "
                      f"{', '.join(repr(c) for c in unknown)} (known: "
                      f"{', '.join(sorted(KNOWN_COLUMNS))})\n")
        out.write(f"# ullt_estimate: {wing.planform} AR {wing.aspect_ratio:g}, "
                  f"cbar {args.chord:g} m, "
                  f"span {wing.span:g} m, rho {args.density:g} kg/m^3, mode {args.mode}, "
                  f"LESP_crit {args.lesp_critical:g}, x_p {args.pivot:g}, x_m {args.xm:g}, "
                  f"U {'from CSV' if 'U' in cols else f'{args.speed:g} m/s'}\n")
        out.write("# stations y/s: " + " ".join(f"{y:.6f}" for y in st) + "\n")
        out.write(f"# conventions: {CONVENTIONS}\n")
        out.write("# lift [N], moment [N m] about x_m; "
                  "status 0 = valid, else estimator.Status bits\n")
        header = ["t", "CL", "CM", "lift", "moment", "lev_warning"]
        for i in range(st.size):
            header += [f"cl_{i}", f"cm_{i}", f"lesp_{i}"]
        w = csv.writer(out, lineterminator="\n")
        w.writerow(header + ["status"])
        written = skipped = 0
        for row in reader:
            line = reader.line_num
            try:
                if None in row or any(v is None for v in row.values()):
                    raise ValueError(f"line {line}: wrong number of fields")
                t = _float(row, "t", line)
                if t is None:
                    raise ValueError(f"line {line}: no time")
                kin = [(_float(row, c, line) or 0.0) if c in cols else 0.0 for c in MOTION_COLUMNS]
                U = _float(row, "U", line) if "U" in cols else None
                e = est.update(t, kin[0], kin[1], kin[2], speed=U,
                               rates=_triple(row, cols, RATE_COLUMNS, line),
                               accels=_triple(row, cols, ACCEL_COLUMNS, line))
            except (ValueError, RejectedSample) as exc:
                skipped += 1
                err.write(f"ullt_estimate: skipped {args.csv}:{line}: {exc}\n")
                continue
            rec = [repr(e.t), f"{e.CL:.9g}", f"{e.CM:.9g}", f"{e.lift:.9g}", f"{e.moment:.9g}",
                   int(e.lev_warning)]
            for a, b, c in zip(e.cl, e.cm, e.lesp):
                rec += [f"{a:.9g}", f"{b:.9g}", f"{c:.9g}"]
            w.writerow(rec + [int(e.status)])
            written += 1
    return written, skipped


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        out = sys.stdout if args.output == "-" else open(args.output, "w", newline="")
    except OSError as exc:
        print(f"ullt_estimate: error: cannot write {args.output}: {exc}", file=sys.stderr)
        return 2
    try:
        written, skipped = run(args, out, sys.stderr)
    except (OSError, UnicodeDecodeError) as exc:     # missing, a folder, unreadable, binary
        print(f"ullt_estimate: error: {args.csv}: {exc}", file=sys.stderr)
        return 2
    finally:
        if out is not sys.stdout:
            out.close()
    print(f"ullt_estimate: {written} rows written, {skipped} skipped", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
