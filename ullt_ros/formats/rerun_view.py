"""Rerun view of the loads: spanwise C_l, C_m and LESP against y/s (sections over LESP_crit
highlighted, LESP_crit drawn) and time series of C_L, C_M, C_T, C_P, lift, moment, peak |LESP|
against LESP_crit and the LEV warning, on the ``stamp`` timeline (message stamps), which the
blueprint pins.

``RerunLog(mode=...)``: ``off``, ``spawn`` (start a viewer), ``connect`` (gRPC ``address``),
``save`` (an .rrd ``path``). ``log`` / ``log_estimate`` / ``log_loads`` (WingLoads CDR, as
the output process gets them, decoded as columns) / ``log_loads_block`` (a batch of them, back
to back in one buffer) append rows to buffers that go to Rerun with ``send_columns``, one
chunk per entity:

* time series: every sample (a wingbeat is never aliased by a sampler);
* spanwise snapshots: every sample, or, when the estimate gives the wingbeat frequency
  (f = k U / (pi cbar), harmonic mode), at least ``SNAPSHOTS_PER_CYCLE`` per cycle;
* sent every ``1/rate`` seconds of sample time (live modes, ``rate`` = rerun_rate) or, saving,
  every ``SAVE_PERIOD`` (spanwise, at most ``batch_rows`` rows) and ``SAVE_SERIES_PERIOD``
  (time series) seconds: writing the .rrd footer (``footer=True``), Rerun's writer keeps
  about 1 kB per chunk in memory until the file is closed (the footer's chunk index, for
  random access: +0.11 MB/min at 1 kHz, none without the footer;
  ``bench/bench_rerun_memory.py``), so chunks are few and large (``rerun rrd verify`` time
  grows with the rows of a line-strip chunk, hence the spanwise bound); saving, rows wait
  their full period of wall time too. Without the footer the file is a complete stream that
  ``rerun rrd verify --check-footers false`` accepts; ``rerun rrd optimize IN -o OUT`` writes
  it again with one.

Spanwise plots are 2D views: x = y/s in [-1, 1], the value scaled to a "full scale" that is a
round number (1, 2 or 5 x 10^k) above the largest magnitude seen so far; it only grows, and
the labelled grid lines (0 and +- full scale) are logged whenever it does, so what a view
shows at any time reads in the units of that time. (2D views point y down: values are drawn
negated, so positive is up.)
"""
from __future__ import annotations

import math
import struct
import time
import uuid
from dataclasses import dataclass

import numpy as np

__all__ = ["RerunLog", "MODES", "ENTITIES", "SERIES", "SPANWISE", "TIMELINE", "SAVE_PERIOD",
           "LoadsFrame", "ModelFrame", "decode_loads", "decode_model", "blueprint",
           "SNAPSHOTS_PER_CYCLE"]

MODES = ("off", "spawn", "connect", "save")
TIMELINE = "stamp"
SAVE_PERIOD = 4.0                 # s of sample time per spanwise chunk when saving an .rrd
SAVE_SERIES_PERIOD = 10.0         # s of sample time per time-series chunk when saving
SNAPSHOTS_PER_CYCLE = 64          # spanwise snapshots per wingbeat at least (else every sample)

_BLUE, _RED, _GREEN, _ORANGE, _PURPLE, _GREY = ([70, 130, 220], [220, 50, 50], [60, 170, 90],
                                                [240, 150, 40], [150, 90, 200], [150, 150, 150])
#: time series: entity -> (legend name, colour)
SERIES = {
    "loads/CL": ("C_L", _BLUE), "loads/CM": ("C_M", _ORANGE),
    "loads/CT": ("C_T (thrust)", _GREEN), "loads/CP": ("C_P (power)", _PURPLE),
    "loads/lift": ("lift [N]", _BLUE), "loads/moment": ("moment [N m]", _ORANGE),
    "lesp/peak": ("peak |LESP|", _BLUE), "lesp/critical": ("LESP_crit", _RED),
    "lev/warning": ("LEV warning", _GREEN),
}
#: spanwise line plots: entity -> (label, colour)
SPANWISE = {"spanwise/cl": ("C_l", _BLUE), "spanwise/cm": ("C_m", _ORANGE),
            "spanwise/lesp": ("LESP", _GREY)}
ENTITIES = (tuple(SPANWISE) + ("spanwise/lesp/lev", "spanwise/lesp/critical")
            + tuple(f"{q}/grid" for q in SPANWISE) + tuple(SERIES))

_H = 0.45                         # plot half-height of the full scale (2D view units)
_BOUNDS = dict(x_range=[-1.15, 1.15], y_range=[-0.62, 0.62])
_WINDOW = 3.0                     # s of time series shown before the time cursor


def blueprint():
    import rerun.blueprint as rrb
    window = rrb.VisibleTimeRange(TIMELINE,
                                  start=rrb.TimeRangeBoundary.cursor_relative(seconds=-_WINDOW),
                                  end=rrb.TimeRangeBoundary.cursor_relative())

    def series(name, *entities):
        return rrb.TimeSeriesView(origin="/", contents=list(entities), name=name,
                                  time_ranges=window)
    names = {"spanwise/cl": "C_l(y/s)", "spanwise/cm": "C_m(y/s)",
             "spanwise/lesp": "LESP(y/s): red = |LESP| > LESP_crit"}
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(*(rrb.Spatial2DView(origin=q, name=names[q],
                                             visual_bounds=rrb.VisualBounds2D(**_BOUNDS))
                           for q in SPANWISE)),
            rrb.Vertical(
                series("C_L, C_M", "loads/CL", "loads/CM"),
                series("C_T (thrust), C_P (power)", "loads/CT", "loads/CP"),
                series("lift [N], moment [N m]", "loads/lift", "loads/moment"),
                series("peak |LESP| vs LESP_crit, LEV warning", "lesp/**", "lev/**"),
            ),
            column_shares=[2, 3],
        ),
        rrb.TimePanel(timeline=TIMELINE, state="expanded"),
        collapse_panels=True,
    )


# ------------------------------------------------------------------------------------------
# WingLoads / WingModel CDR (the bytes the node publishes) -> what the view needs
# ------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class LoadsFrame:
    stamp_ns: int
    CL: float
    CM: float
    CT: float
    CP: float
    lift: float
    moment: float
    speed: float
    k: float
    cl: np.ndarray
    cm: np.ndarray
    lesp: np.ndarray
    lev_flags: np.ndarray
    lev_warning: bool
    status: int
    valid: bool


_HEAD = struct.Struct("<iII")
_U32 = struct.Struct("<I")
_LOADS_SCALARS = struct.Struct("<12d")
_MODEL_SCALARS = struct.Struct("<8d")


def _align(pos: int, k: int) -> int:
    """CDR alignment of an absolute offset (the body starts after 4 encapsulation bytes)."""
    return 4 + ((pos - 4 + k - 1) & ~(k - 1))


def _string_end(data: bytes, pos: int) -> int:
    pos = _align(pos, 4)
    return pos + 4 + _U32.unpack_from(data, pos)[0]


@dataclass(frozen=True)
class _Layout:
    """Byte offsets in one WingLoads layout (frame_id length and array sizes)."""
    length: int
    scalars: int
    arrays: tuple                 # (offset of the u32 size, offset of the data, size) x 6
    flags: int
    n_flags: int
    lev: int
    status: int

    @staticmethod
    def of(data: bytes) -> "_Layout":
        if len(data) < 16 or data[:2] != b"\x00\x01":
            raise ValueError("not a little-endian CDR message")
        pos = _align(_string_end(data, 12) + 1, 8)        # frame_id, estimator_mode
        scalars = pos
        pos += _LOADS_SCALARS.size
        arrays = []
        for _ in range(6):                                # cl cm lesp chordwise suction amp
            size_at = _align(pos, 4)
            n = _U32.unpack_from(data, size_at)[0]
            pos = size_at + 4
            if n:
                pos = _align(pos, 8)
            arrays.append((size_at, pos, n))
            pos += 8 * n
        pos = _align(pos, 4)
        n_flags = _U32.unpack_from(data, pos)[0]
        flags = pos + 4
        lev = flags + n_flags
        status = _align(lev + 1, 2)
        if status + 3 > len(data):
            raise ValueError("truncated WingLoads")
        return _Layout(len(data), scalars, tuple(arrays), flags, n_flags, lev, status)


def decode_loads(data: bytes) -> LoadsFrame:
    """A serialized ullt_msgs/WingLoads (little-endian CDR) to a ``LoadsFrame``."""
    lay = _Layout.of(data)
    sec, nsec, _ = _HEAD.unpack_from(data, 4)
    s = _LOADS_SCALARS.unpack_from(data, lay.scalars)
    cl, cm, lesp = (np.frombuffer(data, "<f8", n, off) for _, off, n in lay.arrays[:3])
    flags = np.frombuffer(data, np.uint8, lay.n_flags, lay.flags).astype(bool)
    return LoadsFrame(sec * 1_000_000_000 + nsec, s[0], s[1], s[2], s[5], s[6], s[7], s[10],
                      s[11], cl, cm, lesp, flags, bool(data[lay.lev]),
                      struct.unpack_from("<H", data, lay.status)[0], bool(data[lay.status + 2]))


def _decode_block(a: np.ndarray, lay: _Layout) -> dict | None:
    """Columns of WingLoads of one layout, the rows of ``a`` (k, lay.length) uint8 (None if
    they do not share it)."""
    def view(off: int, n: int, dtype: str) -> np.ndarray:
        return np.ascontiguousarray(a[:, off:off + n * np.dtype(dtype).itemsize]).view(dtype)
    for size_at, _, n in lay.arrays:
        if not np.all(view(size_at, 1, "<u4") == n):
            return None
    if not np.all(view(lay.flags - 4, 1, "<u4") == lay.n_flags):
        return None
    head = view(4, 2, "<u4")
    t = head[:, 0].astype(np.int32).astype(np.int64) * 1_000_000_000 + head[:, 1]
    s = view(lay.scalars, 12, "<f8")
    (_, o0, n), (_, o1, _), (_, o2, _) = lay.arrays[:3]
    span = np.stack([view(o, n, "<f8") for o in (o0, o1, o2)]) if n else None
    return dict(t=t, CL=s[:, 0], CM=s[:, 1], CT=s[:, 2], CP=s[:, 5], lift=s[:, 6],
                moment=s[:, 7], speed=s[:, 10], k=s[:, 11], span=span,
                flags=a[:, lay.flags:lay.flags + lay.n_flags] != 0,
                lev=a[:, lay.lev] != 0)


@dataclass(frozen=True)
class ModelFrame:
    stations: np.ndarray          # y/s of the per-section arrays
    lesp_critical: float
    mean_chord: float             # cbar [m]: with U and k, the wingbeat frequency


def decode_model(data: bytes) -> ModelFrame:
    """What the view needs of a serialized ullt_msgs/WingModel."""
    if len(data) < 16 or data[:2] != b"\x00\x01":
        raise ValueError("not a little-endian CDR message")
    pos = _string_end(data, 12)                           # header.frame_id
    pos = _string_end(data, pos + 1)                      # estimator_mode, planform
    pos = _align(pos, 8)
    scalars = _MODEL_SCALARS.unpack_from(data, pos)
    pos = _align(pos + _MODEL_SCALARS.size, 4)
    n = _U32.unpack_from(data, pos)[0]
    pos += 4
    if n:
        pos = _align(pos, 8)
    return ModelFrame(np.frombuffer(data, "<f8", n, pos).copy(), float(scalars[7]),
                      float(scalars[1]))


# ------------------------------------------------------------------------------------------
def _nice(x: float) -> float:
    """The smallest of 1, 2, 5 x 10^k that is >= x (x > 0)."""
    e = math.floor(math.log10(x))
    for m in (1.0, 2.0, 5.0, 10.0):
        if m * 10.0 ** e >= x * (1 - 1e-12):
            return m * 10.0 ** e
    return 10.0 ** (e + 1)                                # pragma: no cover


class _Rows:
    """Rows waiting to be sent: stamps plus ``values`` arrays of shape (capacity, ...)."""

    def __init__(self, capacity: int, **values: tuple):
        self.capacity, self.size, self.wall0 = capacity, 0, 0.0
        self.t = np.zeros(capacity, np.int64)
        self.values = {k: np.zeros((capacity,) + shape, dtype) for k, (shape, dtype)
                       in values.items()}

    def room(self) -> int:
        return self.capacity - self.size

    def put(self, t, **values) -> None:
        if self.size == 0:
            self.wall0 = time.monotonic()
        r = slice(self.size, self.size + len(t))
        self.t[r] = t
        for k, v in values.items():
            self.values[k][r] = v
        self.size += len(t)

    def due(self, period: float) -> bool:
        return self.size == self.capacity or (
            self.size > 0 and (int(self.t[self.size - 1]) - int(self.t[0])) * 1e-9 >= period)

    def take(self):
        """(stamps, {name: values}) of the rows, emptied (copies: Rerun may keep them)."""
        k, self.size = self.size, 0
        return self.t[:k].copy(), {name: v[:k].copy() for name, v in self.values.items()}


class RerunLog:
    """One Rerun recording stream (not the global one), configured by ``mode``."""

    def __init__(self, mode: str = "off", *, path: str = "", address: str = "",
                 rate: float = 10.0, stations=None, lesp_critical: float = math.nan,
                 application_id: str = "ullt_ros", batch_rows: int = 1024,
                 footer: bool = True):
        if mode not in MODES:
            raise ValueError(f"rerun mode must be one of {', '.join(MODES)}")
        if mode == "save" and not path:
            raise ValueError("rerun mode 'save' needs a path")
        self.mode = mode
        period = 1.0 / rate if rate > 0 else math.inf
        # saving: few, large chunks (with the footer, the writer keeps an index entry per
        # chunk until the file is closed: module docstring); the time series are small rows,
        # the spanwise lines large ones
        self.period = max(period, SAVE_PERIOD) if mode == "save" else period
        self.series_period = max(period, SAVE_SERIES_PERIOD) if mode == "save" else period
        self.stations = None if stations is None else np.asarray(stations, dtype=float)
        self.lesp_critical = float(lesp_critical)
        self.count = 0                    # samples logged
        self.batches = 0                  # send_columns rounds
        self.dropped = 0                  # kept for callers: nothing is dropped here
        self.error = ""
        self.rec = None
        self._series = _Rows(max(16 * batch_rows, 16384),
                             scalars=((len(SERIES),), np.float64))
        self._span: _Rows | None = None                  # made for the station count
        self._span_rows = batch_rows
        # full scale of each spanwise plot
        self._full: dict[str, float | None] = {q: None for q in SPANWISE}
        self._grid_key: dict = {}
        self._stations_given = None
        self.mean_chord = math.nan
        self._last_snapshot = -(2 ** 62)                  # ns
        if mode == "off":
            return
        import pyarrow as pa
        import rerun as rr
        self._rr, self._pa = rr, pa
        self._strip_type = rr.components.LineStrip2DBatch([]).as_arrow_array().type
        self.rec = rr.RecordingStream(application_id, recording_id=uuid.uuid4())
        bp = blueprint()
        if mode == "save":
            self.rec.save(path, default_blueprint=bp, write_footer=footer)
        elif mode == "spawn":
            self.rec.spawn(default_blueprint=bp)
        else:
            self.rec.connect_grpc(address or None, default_blueprint=bp)
        self._static()

    def _static(self) -> None:
        rr, rec = self._rr, self.rec
        for name, (label, color) in SERIES.items():
            rec.log(name, rr.SeriesLines(colors=[color], names=[label]), static=True)
        for q, (_, color) in SPANWISE.items():
            rec.log(q, rr.LineStrips2D.from_fields(colors=[color], radii=[-1.5]), static=True)
            rec.log(f"{q}/ticks", rr.Points2D(
                [[-1.0, _H + 0.1], [0.0, _H + 0.1], [1.0, _H + 0.1]], radii=[-1.0],
                colors=[_GREY], labels=["y/s = -1", "0", "+1"], show_labels=True), static=True)
        rec.log("spanwise/lesp/lev", rr.Points2D.from_fields(colors=[_RED], radii=[-4.0]),
                static=True)

    # -- input ------------------------------------------------------------------------------
    def due(self, t: float) -> bool:
        """Whether a sample at stamp t [s] is logged: every one is, while the stream is on."""
        return self.rec is not None

    def set_model(self, stations, lesp_critical: float, mean_chord: float = math.nan) -> None:
        """Span stations (y/s), LESP_crit and mean chord of the samples that follow."""
        self.mean_chord = float(mean_chord)
        st = np.asarray(stations, dtype=float)
        if self.stations is None or st.shape != self.stations.shape \
                or not np.array_equal(st, self.stations):
            self.flush()
            self.stations = st
            self._grid_key.clear()
        self._set_critical(lesp_critical)

    def log(self, t: float, *, CL, CM, lift, moment, cl, cm, lesp, lev_flags, lev_warning,
            lesp_critical, stations=None, CT=math.nan, CP=math.nan, stamp_ns=None,
            speed=math.nan, k=math.nan, mean_chord=None) -> None:
        """Append one sample at stamp t [s] (``stamp_ns``: the exact stamp, if known; U,
        k and the mean chord give the wingbeat the spanwise snapshots follow)."""
        if self.rec is None:
            return
        if stations is not None and stations is not self._stations_given:
            self._stations_given = stations
            self.set_model(stations, lesp_critical,
                           self.mean_chord if mean_chord is None else mean_chord)
        self._set_critical(lesp_critical)
        n = len(cl)
        span = np.array([cl, cm, lesp], dtype=float).reshape(3, 1, n) if n else None
        ns = int(round(t * 1e9)) if stamp_ns is None else int(stamp_ns)
        self._append(dict(t=np.array([ns], np.int64), CL=[CL], CM=[CM], CT=[CT], CP=[CP],
                          lift=[lift], moment=[moment], speed=[speed], k=[k], span=span,
                          flags=np.asarray(lev_flags, bool).reshape(1, -1),
                          lev=[bool(lev_warning)]))

    def log_estimate(self, e) -> None:
        """Log a ``LoadEstimate``; its ``info`` gives the stations and LESP_crit."""
        self.log(e.t, CL=e.CL, CM=e.CM, CT=e.CT, CP=e.CP, lift=e.lift, moment=e.moment,
                 cl=e.cl, cm=e.cm, lesp=e.lesp, lev_flags=e.lev_flags,
                 lev_warning=e.lev_warning, lesp_critical=e.info.lesp_critical,
                 stations=e.info.stations, stamp_ns=e.stamp_ns, speed=e.speed, k=e.k,
                 mean_chord=e.info.mean_chord)

    def log_loads(self, datas) -> None:
        """Log serialized ullt_msgs/WingLoads (what the node publishes): one message or a
        list, decoded as columns (consecutive messages of one length at once)."""
        if self.rec is None:
            return
        datas = [datas] if isinstance(datas, (bytes, bytearray)) else list(datas)
        i = 0
        while i < len(datas):
            j = i + 1
            while j < len(datas) and len(datas[j]) == len(datas[i]):
                j += 1
            self.log_loads_block(b"".join(datas[i:j]), len(datas[i]))
            i = j

    def log_loads_block(self, data, size: int) -> None:
        """Log serialized ullt_msgs/WingLoads of ``size`` bytes each, back to back in the
        bytes-like ``data`` (a batch of the output process), decoded as columns from the
        buffer itself: at once while they share the first one's layout; where one does not
        (the same length, another layout), it alone, then on from the next."""
        if self.rec is None:
            return
        buf = memoryview(data).cast("B")
        k = len(buf) // size if size > 0 else 0
        if k == 0:
            return
        a = np.frombuffer(buf, np.uint8, k * size).reshape(k, size)
        i = 0
        while i < k:
            lay = _Layout.of(bytes(a[i]))
            cols, step = _decode_block(a[i:], lay), k - i
            if cols is None:
                cols, step = _decode_block(a[i:i + 1], lay), 1
            if cols is not None:
                self._append(cols)
            i += step

    def log_model(self, data: bytes) -> None:
        """Take the stations and LESP_crit of a serialized ullt_msgs/WingModel."""
        m = decode_model(data)
        self.set_model(m.stations, m.lesp_critical, m.mean_chord)

    def _set_critical(self, lesp_critical: float) -> None:
        if lesp_critical != self.lesp_critical and not (
                math.isnan(lesp_critical) and math.isnan(self.lesp_critical)):
            self.flush()
            self.lesp_critical = float(lesp_critical)
            self._grid_key.pop("spanwise/lesp", None)

    def _append(self, c: dict) -> None:
        """Append rows given as columns (t, CL ... moment, span (3, k, n) or None, flags,
        lev); each buffer is sent when its period of sample time is covered or it is full."""
        k = len(c["t"])
        span = c["span"]
        if span is not None:
            lesp = span[2]
            peak = np.where(np.all(np.isfinite(lesp), axis=1), np.max(np.abs(lesp), axis=1),
                            np.nan)
        else:
            peak = np.full(k, np.nan)
        scalars = np.column_stack([np.asarray(c[q], float) for q in
                                   ("CL", "CM", "CT", "CP", "lift", "moment")]
                                  + [peak, np.full(k, self.lesp_critical),
                                     np.asarray(c["lev"], float)])
        self.count += k
        self._fill(self._series, self.series_period, self._send_series, c["t"],
                   scalars=scalars)
        if span is None:
            return
        ok = np.isfinite(peak) & self._snapshots(c["t"], c["speed"], c["k"])
        if not ok.any():
            return
        n = span.shape[2]
        if self._span is None or self._span.values["span"].shape[2] != n:
            self._flush_span()
            self._span = _Rows(self._span_rows, span=((3, n), np.float32),
                               flags=((n,), np.bool_))
        self._fill(self._span, self.period, self._send_span, c["t"][ok],
                   span=np.moveaxis(span[:, ok], 0, 1), flags=c["flags"][ok])

    def _snapshots(self, t, speed, k) -> np.ndarray:
        """Rows that get a spanwise snapshot: at least SNAPSHOTS_PER_CYCLE per wingbeat
        (f = k U / (pi cbar)) and every sample while the frequency is unknown (NaN k)."""
        f = np.asarray(k, float) * np.asarray(speed, float) / (math.pi * self.mean_chord)
        period = np.where(np.isfinite(f) & (f > 0), 1e9 / (SNAPSHOTS_PER_CYCLE * f), 0.0)
        keep = np.ones(len(t), bool)
        last = self._last_snapshot
        for i, (ti, p) in enumerate(zip(t.tolist(), period.tolist())):
            if p > 0 and ti // p == last // p:          # still in the last snapshot's slot
                keep[i] = False
            else:
                last = ti
        self._last_snapshot = last
        return keep

    @staticmethod
    def _fill(rows: _Rows, period: float, send, t, **values) -> None:
        i = 0
        while i < len(t):
            m = min(len(t) - i, rows.room())
            rows.put(t[i:i + m], **{k: v[i:i + m] for k, v in values.items()})
            i += m
            if rows.due(period):
                send(*rows.take())

    def tick(self, max_age: float | None = None) -> None:
        """Send buffered rows that have waited ``max_age`` (default: their period) of wall
        time, at most 5 s in the live modes, so a live view keeps up when the input stops
        (saving, the period itself: every chunk sent early is one more the .rrd writer's
        index keeps until the file is closed)."""
        now = time.monotonic()
        cap = math.inf if self.mode == "save" else 5.0
        for rows, period, send in ((self._series, self.series_period, self._send_series),
                                   (self._span, self.period, self._send_span)):
            age = min(period if max_age is None else max_age, cap)
            if rows is not None and rows.size and now - rows.wall0 >= age:
                send(*rows.take())

    # -- output -----------------------------------------------------------------------------
    def flush(self) -> None:
        """Send the buffered rows (one chunk per entity)."""
        if self.rec is None:
            return
        if self._series.size:
            self._send_series(*self._series.take())
        self._flush_span()

    def _flush_span(self) -> None:
        if self._span is not None and self._span.size:
            self._send_span(*self._span.take())

    def _guarded(self, fn, t, v) -> None:
        try:
            fn(t, v)
        except Exception as exc:         # a viewer gone away must not stop the caller
            self.error = f"{type(exc).__name__}: {exc}"
            self.dropped += len(t)
        self.batches += 1

    def _send_series(self, t_ns, v) -> None:
        self._guarded(self._series_columns, t_ns, v)

    def _send_span(self, t_ns, v) -> None:
        self._guarded(self._span_columns, t_ns, v)

    def _series_columns(self, t_ns, v) -> None:
        rr, rec = self._rr, self.rec
        t = t_ns.view("datetime64[ns]")
        for j, name in enumerate(SERIES):
            x = v["scalars"][:, j]
            ok = np.isfinite(x)
            if ok.any():
                rec.send_columns(name, indexes=[rr.TimeColumn(TIMELINE, timestamp=t[ok])],
                                 columns=rr.Scalars.columns(scalars=x[ok]))

    def _span_columns(self, t_ns, v) -> None:
        rr, rec = self._rr, self.rec
        t = t_ns.view("datetime64[ns]")
        span, flags = v["span"], v["flags"]              # (k, 3, n), (k, n)
        n = span.shape[2]
        eta = self.stations if self.stations is not None and self.stations.size == n \
            else np.linspace(-1.0, 1.0, n)
        x = np.broadcast_to(eta.astype(np.float32), flags.shape)
        tc = [rr.TimeColumn(TIMELINE, timestamp=t)]
        ys = {}
        for j, q in enumerate(SPANWISE):
            full = self._scale(q, float(np.max(np.abs(span[:, j]))))
            self._grid(q, full, t[0])
            ys[q] = (-_H / full) * span[:, j]
            rec.send_columns(q, indexes=tc, columns=rr.LineStrips2D.columns(
                strips=self._strips(np.stack([x, ys[q]], axis=-1))))
        pts = np.stack([x[flags], ys["spanwise/lesp"][flags]], axis=-1)
        rec.send_columns("spanwise/lesp/lev", indexes=tc,
                         columns=rr.Points2D.columns(positions=pts).partition(
                             flags.sum(axis=1)))

    def _strips(self, points: np.ndarray):
        """k line strips of n points each, (k, n, 2), as the Arrow array of Rerun's LineStrip2D
        batch: Rerun takes it as is, where from numpy it walks the strips in Python (a third
        of the .rrd's cost a sample)."""
        pa = self._pa
        k, n = points.shape[0], points.shape[1]
        xy = pa.array(np.ascontiguousarray(points, dtype=np.float32).reshape(-1))
        inner = pa.FixedSizeListArray.from_arrays(xy, type=self._strip_type.value_type)
        offsets = pa.array(np.arange(0, (k + 1) * n, n, dtype=np.int32))
        return pa.ListArray.from_arrays(offsets, inner, type=self._strip_type)

    def _scale(self, q: str, peak: float) -> float:
        full = self._full[q]
        need = peak * 1.1
        if q == "spanwise/lesp" and math.isfinite(self.lesp_critical):
            need = max(need, 1.25 * self.lesp_critical)
        if full is None or need > full:
            full = self._full[q] = _nice(need) if need > 0 else 1.0
        return full

    def _grid(self, q: str, full: float, t) -> None:
        """Log the grid of plot ``q`` at time ``t`` if its full scale (or LESP_crit) changed."""
        crit = self.lesp_critical if q == "spanwise/lesp" else None
        key = (full, crit)
        if self._grid_key.get(q) == key:
            return
        self._grid_key[q] = key
        rr, rec = self._rr, self.rec
        rec.set_time(TIMELINE, timestamp=t)
        label = SPANWISE[q][0]
        rec.log(f"{q}/grid", rr.LineStrips2D(
            [[[-1, 0], [1, 0]], [[-1, -_H], [1, -_H]], [[-1, _H], [1, _H]]],
            colors=[_GREY], radii=[-0.5],
            labels=[f"{label} = 0", f"{label} = {full:+g}", f"{label} = {-full:+g}"],
            show_labels=True))
        if crit is not None and math.isfinite(crit):
            y = _H * crit / full
            rec.log("spanwise/lesp/critical", rr.LineStrips2D(
                [[[-1, -y], [1, -y]], [[-1, y], [1, y]]], colors=[_RED], radii=[-0.75],
                labels=[f"+LESP_crit {crit:g}", f"-LESP_crit {crit:g}"], show_labels=True))

    def close(self) -> None:
        """Send what is buffered, flush and close the stream (finalizes an .rrd)."""
        if self.rec is not None:
            try:
                self.flush()
                self.rec.flush()
            finally:
                self.rec.disconnect()
                self.rec = None
