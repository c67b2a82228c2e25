"""Samples and estimates as columns: what ``LoadEstimator.push_block`` takes and returns.

A ``SampleBlock`` holds consecutive kinematics samples of one source (one ``frame_id``), one
row per sample, in the units of ``Sample``; an ``EstimateBlock`` holds one row per sample
with the numbers of its ``LoadEstimate`` (the rows of refused samples are marked, NaN,
status -1). ``push_block`` gives, row for row and bit for bit, what ``push`` of each sample in turn
gives (``test/estimation/test_block.py``); it is the replay's path, where thousands of samples
are at hand at once (docs/estimation.md §5.7).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ullt_ros.estimation.sample import Sample

__all__ = ["SampleBlock", "EstimateBlock", "ESTIMATE_SCALARS", "ESTIMATE_SPANS"]

#: the float scalars of a ``LoadEstimate`` kept per row, and its per-section arrays (in the
#: order of WingLoads' arrays, ``formats.cdr.LOADS_ARRAYS``, which its encoders rely on)
ESTIMATE_SCALARS = ("t", "CL", "CM", "lift", "moment", "speed", "k", "frequency", "CT", "CS",
                    "CT_loss", "CP", "thrust", "power")
ESTIMATE_SPANS = ("cl", "cm", "lesp", "ct", "cs", "lesp_amplitude")


@dataclass
class SampleBlock:
    """Consecutive samples of one source as columns (SI units, radians; REP 103).

    ``stamp_ns`` int64 [ns]; ``heave`` [m] (of the axis ``pivot``), ``pitch``, ``flap`` [rad];
    ``speed`` U [m/s]; ``rates``, ``accels`` (n, 3) (heave, pitch, flap) derivatives; NaN in
    ``speed``, ``pivot``, ``rates`` and ``accels`` means "not given", as in ``Sample``.
    ``samples``: the ``Sample`` objects the rows came from, if any (``sample(i)`` then returns
    them as they were, e.g. with None rather than NaN)."""
    stamp_ns: np.ndarray
    heave: np.ndarray
    pitch: np.ndarray
    flap: np.ndarray
    speed: np.ndarray
    rates: np.ndarray
    accels: np.ndarray
    pivot: np.ndarray
    frame_id: str = ""
    samples: list[Sample] | None = field(default=None, repr=False)

    def __len__(self) -> int:
        return int(self.stamp_ns.size)

    @classmethod
    def of(cls, samples: list[Sample]) -> "SampleBlock":
        """The block of ``samples`` (all of one ``frame_id``)."""
        if any(s.frame_id != samples[0].frame_id for s in samples):
            raise ValueError("the samples of a block share one frame_id")
        nan3 = (math.nan,) * 3

        def col(get):
            return np.array([get(s) for s in samples], dtype=float)
        return cls(np.array([s.stamp_ns for s in samples], dtype=np.int64),
                   col(lambda s: s.heave), col(lambda s: s.pitch), col(lambda s: s.flap),
                   col(lambda s: math.nan if s.speed is None else s.speed),
                   col(lambda s: nan3 if s.rates is None else s.rates).reshape(-1, 3),
                   col(lambda s: nan3 if s.accels is None else s.accels).reshape(-1, 3),
                   col(lambda s: math.nan if s.pivot is None else s.pivot),
                   samples[0].frame_id if samples else "", list(samples))

    def select(self, rows) -> "SampleBlock":
        """The block of ``rows`` (indexes or a mask) only."""
        samples = None if self.samples is None else \
            [self.samples[i] for i in np.arange(len(self))[rows]]
        return SampleBlock(self.stamp_ns[rows], self.heave[rows], self.pitch[rows],
                           self.flap[rows], self.speed[rows], self.rates[rows],
                           self.accels[rows], self.pivot[rows], self.frame_id, samples)

    def sample(self, i: int) -> Sample:
        """Row ``i`` as a ``Sample`` (Python floats: what a decoder of the message gives)."""
        if self.samples is not None:
            return self.samples[i]
        r = self.rates[i].tolist()
        a = self.accels[i].tolist()
        return Sample(int(self.stamp_ns[i]), float(self.heave[i]), float(self.pitch[i]),
                      float(self.flap[i]), float(self.speed[i]), (r[0], r[1], r[2]),
                      (a[0], a[1], a[2]), float(self.pivot[i]), self.frame_id)


@dataclass
class EstimateBlock:
    """The estimates of a ``SampleBlock``, one row per sample: the fields of ``LoadEstimate``
    but its ``harmonics`` and ``info`` (``ESTIMATE_SCALARS`` (n,), ``ESTIMATE_SPANS`` (n,
    stations), ``stamp_ns``, ``status``, ``lev_warning``, ``lev_flags``), ``accepted`` (False:
    the sample was refused, its row is NaN with status -1, ``reasons[i]`` says why) and
    ``has_amplitude`` (the harmonic mode's LESP amplitude is set: a valid harmonic estimate).
    ``drifting[i]``: the channels whose given rates drifted, for rows made IMPLAUSIBLE by
    them (``LoadEstimator.rates_drifting``); ``vectorized``: the rows evaluated as arrays
    (the others went through ``push``)."""
    stamp_ns: np.ndarray
    status: np.ndarray
    lev_warning: np.ndarray
    lev_flags: np.ndarray
    accepted: np.ndarray
    has_amplitude: np.ndarray
    scalars: dict[str, np.ndarray]
    spans: dict[str, np.ndarray]
    reasons: dict[int, str] = field(default_factory=dict)
    drifting: dict[int, tuple] = field(default_factory=dict)
    vectorized: int = 0

    @classmethod
    def empty(cls, n: int, n_st: int) -> "EstimateBlock":
        return cls(np.zeros(n, np.int64), np.full(n, -1, np.int64), np.zeros(n, bool),
                   np.zeros((n, n_st), bool), np.zeros(n, bool), np.zeros(n, bool),
                   {k: np.full(n, np.nan) for k in ESTIMATE_SCALARS},
                   {k: np.full((n, n_st), np.nan) for k in ESTIMATE_SPANS})

    def __len__(self) -> int:
        return int(self.stamp_ns.size)

    def __getattr__(self, name: str) -> np.ndarray:
        """A column by its ``LoadEstimate`` name (``block.CL``, ``block.cl``)."""
        for d in ("scalars", "spans"):
            cols = self.__dict__.get(d)
            if cols is not None and name in cols:
                return cols[name]
        raise AttributeError(name)

    def put(self, i: int, e) -> None:
        """Row ``i`` from a ``LoadEstimate``."""
        self.accepted[i] = True
        self.stamp_ns[i] = e.stamp_ns
        self.status[i] = int(e.status)
        self.lev_warning[i] = e.lev_warning
        self.lev_flags[i] = e.lev_flags
        for k, col in self.scalars.items():
            col[i] = getattr(e, k)
        for k, col in self.spans.items():
            v = getattr(e, k)
            if v is not None:
                col[i] = v
        self.has_amplitude[i] = e.lesp_amplitude is not None

    def reject(self, i: int, reason: str) -> None:
        self.reasons[i] = reason
