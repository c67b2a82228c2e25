"""The main job on the embedded default: ``python -m ullt_ros.demo`` (console script ``ullt_demo``).

The paper's case: rectangular wing, AR 3, heave at k = 0.4. Prints the ULLT solution and the
LEV verdict for the paper's amplitudes h0* = 0.05, 0.5, 1 with LESP_crit = 0.16.
"""
from __future__ import annotations

import sys

import numpy as np

from . import solve
from .conventions import LESP_CRITICAL_PAPER
from .geometry import Wing
from .motion import heave
from .ullt import ULLTSolver


def paper_lev_table() -> list[tuple[float, float, float, bool]]:
    """(AR, h0*, centre |LESP|, LEV expected) for the paper's rectangular cases at k = 0.4."""
    rows = []
    for ar in (6.0, 3.0, 1.0):
        sol = ULLTSolver(Wing.rectangular(ar)).solve(0.4, heave(), stations=np.array([0.0]))
        for h0 in (0.05, 0.5, 1.0):
            lesp = abs(sol.lesp[0]) * h0
            rows.append((ar, h0, lesp, lesp > LESP_CRITICAL_PAPER))
    return rows


def main(argv=None) -> int:
    solve.main([] if argv is None else argv)
    print(f"Paper's cases, k = 0.4, LESP_crit = {LESP_CRITICAL_PAPER}:")
    print("   AR    h0*   |LESP(y=0)|   LEV expected")
    for ar, h0, lesp, lev in paper_lev_table():
        print(f"  {ar:3g}  {h0:5.2f}   {lesp:10.4f}    {'yes' if lev else 'no'}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
