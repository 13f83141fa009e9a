"""Log one closed-loop run to a rerun recording (``run.rrd``), and read it back.

:class:`RerunObserver` implements the Observer protocol of
:mod:`hoverform.result`. Each observer owns its own ``rr.RecordingStream`` (never
the global one: several runs may share a process) that writes to a file and,
with ``viewer=True``, also streams to a spawned viewer.

Timelines: ``step`` (sequence) and ``sim_time`` (duration, s).
Per-craft data are batches: instance i of an entity is craft i (0 = V_c), with
names, colours and sizes logged once (static). Entities (inertial frame, m):

- ``world/path`` V_c's path, ``world/reference`` the reference path of every
  craft, ``world/switch_points`` (static);
- ``world/craft/pose`` (Points2D), ``world/craft/heading`` (Arrows2D),
  ``world/craft/trail`` (only the newest driven segment of each craft: O(1) per
  step; the "trails" view of the default blueprint accumulates them),
  ``world/craft/horizon`` (predicted positions, LineStrips2D),
  ``world/formation`` (closed polygon through the members);
- ``plots/solve_time``, ``plots/iterations``, ``plots/objective``, ``plots/s_c``,
  ``plots/solver_ok``, ``plots/timing/<key>``; one series per craft in
  ``plots/lat_err``, ``plots/formation_err``, ``plots/ekc``, ``plots/speed/u``,
  ``plots/speed/u_r``, ``plots/speed/u_rf``, ``plots/inputs/tau1``,
  ``plots/inputs/tau2``;
- ``events`` (TextLog of the run's events and errors), ``events/mode`` (the
  updater mode whenever it changes);
- ``meta/run`` (static JSON of the run's scalar info), ``meta/summary`` (static
  JSON of ``RunResult.summary``), ``meta/complete`` (static: ``complete`` or
  ``partial: <error>``, logged last). A recording without ``meta/complete``
  was killed before the run ended.

Readers: :func:`read_entities`, :func:`recording_status`, :func:`is_complete`.
"""

from __future__ import annotations

import functools
import json
import math
import time
import uuid
import warnings
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb
from rerun.chunk import RrdReader

from bench.worker import Worker

COMPLETE = "complete"
PARTIAL = "partial"
UNFINISHED = "unfinished"
MISSING = "missing"
UNREADABLE = "unreadable"
COMPLETE_ENTITY = "meta/complete"

_PALETTE = (
    (31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189),
    (140, 86, 75), (227, 119, 194), (188, 189, 34), (23, 190, 207),
)
_VC_COLOR = (60, 60, 60)
BATCH = 64      # steps kept at most before they go to the recording, one send_columns call an entity
LAG = 2.0       # s (wall time): a batch goes sooner when its first step is this old (a live viewer's lag)
THREAD_CRAFT = 256   # craft from which a step's horizons are made on the observer's thread: for 4 craft
                     # the handing over cost the controller's step more (2.1-2.2 -> 2.4-3.1 ms) than it saved
_WARN_KINDS = {"failure", "off", "solver_failure", "fallback", "braking", "stalled", "domain"}


class RecordingError(ValueError):
    """An .rrd file that cannot be read (missing, truncated, foreign)."""


def craft_color(i: int) -> tuple[int, int, int]:
    """Display colour of craft ``i`` (0 = V_c)."""
    return _VC_COLOR if i == 0 else _PALETTE[(i - 1) % len(_PALETTE)]


class RerunObserver:
    """Observer writing one run to ``path`` (and a viewer when ``viewer``).

    Per-craft data are logged as one batch per entity (instance i = craft i,
    V_c first); up to BATCH steps, or LAG s of them, are kept and sent as columns,
    one ``send_columns`` call per entity (a viewer sees them that late); names,
    colours and sizes are logged once, static. Text (events, the updater's mode)
    is logged as it comes.
    ``heading_length``: length (m) of the heading arrows; ``flush_timeout`` (s) bounds the final flush (a
    viewer that went away). The stream is opened on construction; :meth:`on_end`
    closes it, is idempotent, and marks the recording complete or partial.
    """

    def __init__(self, path: Path, viewer: bool = False, application_id: str = "hoverform",
                 *, heading_length: float = 0.15, viewer_port: int = 9876,
                 flush_timeout: float = 60.0):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.recording_id = str(uuid.uuid4())
        self.heading_length = float(heading_length)
        self.flush_timeout = float(flush_timeout)
        self.closed = False
        self._names: list[str] | None = None
        self._prev_xy: np.ndarray | None = None
        self._mode: str | None = None
        self._order: list[int] | None = None
        self._kept: list = []        # a step: (StepData, state, previous positions or None, horizon's future or None)
        self._since = 0.0            # time.monotonic() of the batch's first step
        self._worker = Worker("rerun")   # the horizons (bench.worker)
        self.rec = rr.RecordingStream(application_id, recording_id=self.recording_id)
        self.rec.set_sinks(*self._sinks(viewer, viewer_port))
        self.rec.send_blueprint(_blueprint(), make_active=True, make_default=True)

    def _sinks(self, viewer: bool, port: int) -> list:
        sinks = [rr.FileSink(str(self.path))]
        if viewer:
            try:
                rr.spawn(port=port, connect=False)
                sinks.append(rr.GrpcSink(f"rerun+http://127.0.0.1:{port}/proxy"))
            except Exception as exc:  # no viewer binary or display: keep the file
                warnings.warn(f"rerun viewer not started ({exc}); logging to {self.path} only",
                              RuntimeWarning, stacklevel=3)
        return sinks

    # -- Observer protocol -----------------------------------------------------
    def on_start(self, info: dict) -> None:
        """Log the static scene: paths, references, switch points, run info."""
        if self.closed:
            return
        info = info or {}
        refs = info.get("reference_xy")
        refs = [] if refs is None else list(refs)
        names = info.get("craft_names")
        if names is None and refs:
            names = _default_names(len(refs))
        if names is not None:
            self._set_names(list(names))
            self._order = _polygon_order(info.get("offsets"), len(self._names))
        self._log_paths(info, refs)
        self.rec.log("meta/run", rr.TextDocument(_json_scalars(info)), static=True)

    def on_step(self, data) -> None:
        """Keep one control step for its batch (the step's arrays, not copies: the loop makes new
        ones every step); events and the updater's mode are logged now."""
        if self.closed:
            return
        state = np.asarray(data.state, dtype=float)
        n = state.shape[0]
        if self._kept and n != self._kept[0][1].shape[0]:       # a batch holds one number of craft
            self._send()
        names = self._names_for(n)
        self.rec.set_time("step", sequence=int(data.step))
        self.rec.set_time("sim_time", duration=float(data.t))
        self._log_events(data, names)
        prev = self._prev_xy if self._prev_xy is not None and self._prev_xy.shape == (n, 2) else None
        # path to world, NumPy's work: off the loop's thread for many craft, where it lets go of the GIL
        horizon = self._worker.submit(_horizon, data) if n >= THREAD_CRAFT else None
        self._kept.append((data, state, prev, horizon))
        self._prev_xy = state[:, :2]
        if not self._since:
            self._since = time.monotonic()
        if len(self._kept) >= BATCH or time.monotonic() - self._since >= LAG:
            self._send()

    def _send(self) -> None:
        """The kept steps to the recording: one ``send_columns`` an entity for the whole batch,
        every step's instances a row on both timelines (what one ``log`` a step gives), the
        per-step arrays stacked and converted once. (On a thread of its own it took the GIL from
        the controller: the steps it overlapped took 5-11 ms longer at 1024 members; only the
        horizons, NumPy's work, are made there.)"""
        batch, order = self._kept, self._order
        self._kept, self._since = [], 0.0
        if not batch:
            return
        data = [d for d, _, _, _ in batch]
        X = np.stack([x for _, x, _, _ in batch])               # (B, n, 6)
        B, n = X.shape[:2]
        xy = X[:, :, :2]
        every = list(range(B))
        send = functools.partial(self._send_entity, np.array([d.step for d in data], dtype=np.int64),
                                 np.array([d.t for d in data], dtype=float))
        send("world/craft/pose", rr.Points2D, every, n, positions=xy.reshape(-1, 2))
        heading = self.heading_length * np.stack([np.cos(X[:, :, 2]), np.sin(X[:, :, 2])], axis=-1)
        send("world/craft/heading", rr.Arrows2D, every, n, origins=xy.reshape(-1, 2), vectors=heading.reshape(-1, 2))
        trail = [k for k, (_, _, prev, _) in enumerate(batch) if prev is not None]
        if trail:
            seg = np.stack([np.stack([batch[k][2], xy[k]], axis=1) for k in trail])   # (B', n, 2, 2)
            send("world/craft/trail", rr.LineStrips2D, trail, n, strips=_strips(seg.reshape(-1, 2, 2)))
        hor = [_horizon(d) if h is None else h.result() for d, _, _, h in batch]
        kept = [k for k, h in enumerate(hor) if h.ndim == 3 and h.shape[-1] == 2 and h.shape[1] >= 2]
        shapes = {hor[k].shape for k in kept}
        if len(shapes) == 1:
            H = np.stack([hor[k] for k in kept])
            send("world/craft/horizon", rr.LineStrips2D, kept, H.shape[1], strips=_strips(H.reshape(-1, *H.shape[2:])))
        else:                                                   # horizons of several lengths: one strip set a step
            for k in kept:
                send("world/craft/horizon", rr.LineStrips2D, [k], len(hor[k]), strips=_strips(hor[k]))
        ring = order if order and len(order) == n - 1 else list(range(1, n))
        if len(ring) >= 2:
            send("world/formation", rr.LineStrips2D, every, 1, strips=_strips(xy[:, np.array(ring + ring[:1])]))
        self._send_scalars(send, data, X)

    def _send_scalars(self, send, data: list, X: np.ndarray) -> None:
        B, n = X.shape[:2]
        every = list(range(B))
        for entity in ("solve_time", "iterations", "objective", "s_c", "solver_ok"):
            values = np.array([float(getattr(d, entity)) for d in data])
            send(f"plots/{entity}", rr.Scalars, every, 1, scalars=_clean(values))
        keys = list(dict.fromkeys(k for d in data for k in (d.timing or {})))
        for key in keys:
            rows = [k for k, d in enumerate(data) if key in (d.timing or {})]
            send(f"plots/timing/{key}", rr.Scalars, rows, 1,
                 scalars=_clean(np.array([data[k].timing[key] for k in rows], dtype=float)))
        inputs = np.stack([np.asarray(d.inputs, dtype=float).reshape(n, -1) for d in data])
        values = {"lat_err": [d.lat_err for d in data], "formation_err": [d.formation_err for d in data],
                  "ekc": [d.ekc for d in data], "speed/u": X[:, :, 3], "speed/u_r": [d.u_r for d in data],
                  "speed/u_rf": [d.u_rf for d in data], "inputs/tau1": inputs[:, :, 0], "inputs/tau2": inputs[:, :, 1]}
        for entity in _PER_CRAFT:
            v = np.asarray(values[entity], dtype=float).reshape(B, -1)
            send(f"plots/{entity}", rr.Scalars, every, v.shape[1], scalars=_clean(v.reshape(-1)))

    def _send_entity(self, steps: np.ndarray, t: np.ndarray, entity: str, archetype, rows: list, per_row: int,
                     **fields) -> None:
        """``rows`` (indices into the batch's ``steps`` and ``t``) of ``entity``, ``per_row``
        instances each: ``fields`` hold all rows' instances one after the other (arrays or arrow arrays).
        The archetype's batches are partitioned once, into the rows: its ``columns`` first makes
        one partition an instance (2.5 of 2.6 ms for 64 steps of 1025 scalars), then the same columns."""
        lengths = np.full(len(rows), per_row)
        rr.send_columns(entity, indexes=[rr.TimeColumn("step", sequence=steps[rows]),
                                         rr.TimeColumn("sim_time", duration=t[rows])],
                        columns=[b.partition(lengths) for b in archetype.from_fields(**fields).as_component_batches()],
                        recording=self.rec)

    def on_end(self, result=None, error: BaseException | None = None) -> None:
        """Mark the recording complete (or partial: <error>), flush and close."""
        if self.closed:
            return
        self.closed = True
        try:
            self._send_last(error)
            if error is not None:
                self.rec.log("events", rr.TextLog(f"run failed: {_one_line(error)}",
                                                  level=rr.TextLogLevel.ERROR))
            summary = getattr(result, "summary", None)
            if isinstance(summary, dict):
                self.rec.log("meta/summary", rr.TextDocument(_json_scalars(summary)), static=True)
                if error is None and summary.get("error"):      # a run that ended failed (domain exit, braked)
                    self.rec.log("events", rr.TextLog(f"run {summary.get('status', 'failed')}: {summary['error']}",
                                                      level=rr.TextLogLevel.ERROR))
            mark = COMPLETE if error is None else f"{PARTIAL}: {_one_line(error)}"
            self.rec.log(COMPLETE_ENTITY, rr.TextDocument(mark), static=True)
        finally:
            self._shutdown()

    close = on_end

    def _send_last(self, error: BaseException | None) -> None:
        """The steps still kept, then the horizons' thread ended. At the end of a failed run a
        batch that cannot be logged is warned of: the run's own error is the one marked."""
        try:
            try:
                self._send()
            finally:
                self._worker.close()
        except Exception as exc:
            if error is None:
                raise
            warnings.warn(f"rerun: the last steps of a failed run not logged ({_one_line(exc)})",
                          RuntimeWarning, stacklevel=3)

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        self.on_end(None, exc)
        return False

    def _shutdown(self) -> None:
        """Flush and close every sink; a viewer that went away must not lose the file."""
        try:
            self.rec.flush(timeout_sec=self.flush_timeout)
        except Exception as exc:
            warnings.warn(f"rerun flush incomplete ({_one_line(exc)})", RuntimeWarning, stacklevel=3)
        finally:
            self.rec.disconnect()

    # -- static styling and scene ------------------------------------------------
    def _names_for(self, n: int) -> list[str]:
        if self._names is None or len(self._names) != n:
            self._set_names(_default_names(n))
        return self._names

    def _set_names(self, names: list) -> None:
        """Fix the craft names; log names, colours and sizes of every batch once."""
        self._names = [str(n) for n in names]
        n = len(self._names)
        colors = [craft_color(i) for i in range(n)]
        log = self.rec.log
        log("world/craft/pose", rr.Points2D.from_fields(colors=colors, radii=[0.04] * n,
                                                        labels=self._names), static=True)
        log("world/craft/heading", rr.Arrows2D.from_fields(colors=colors), static=True)
        log("world/craft/trail", rr.LineStrips2D.from_fields(colors=colors, radii=[0.004] * n), static=True)
        log("world/craft/horizon", rr.LineStrips2D.from_fields(colors=colors, radii=[0.002] * n),
            static=True)
        log("world/formation", rr.LineStrips2D.from_fields(colors=[(120, 120, 120)], radii=[0.003]),
            static=True)
        for entity in _PER_CRAFT:
            log(f"plots/{entity}", rr.SeriesLines(names=self._names, colors=colors), static=True)

    def _log_paths(self, info: dict, refs: list) -> None:
        path_xy = _finite_rows(info.get("path_xy"))
        if len(path_xy) >= 2:
            self.rec.log("world/path", rr.LineStrips2D([path_xy], colors=[_VC_COLOR], radii=[0.005]),
                         static=True)
        refs = [_finite_rows(r) for r in refs]
        keep = [i for i, r in enumerate(refs) if len(r) >= 2]
        if keep:
            names = self._names or _default_names(len(refs))
            self.rec.log("world/reference", rr.LineStrips2D(
                [refs[i] for i in keep], colors=[craft_color(i) for i in keep], radii=[0.003],
                labels=[names[i] if i < len(names) else f"craft{i}" for i in keep]), static=True)
        switch = _switch_points(info, path_xy)
        if len(switch):
            self.rec.log("world/switch_points", rr.Points2D(
                switch, radii=[0.03], colors=[(200, 0, 0)],
                labels=[f"switch {k}" for k in range(len(switch))]), static=True)

    # -- per step ------------------------------------------------------------------
    def _log_events(self, data, names: list[str]) -> None:
        mode = str(data.mode)
        if mode != self._mode:
            level = rr.TextLogLevel.INFO if mode == "track" else rr.TextLogLevel.WARN
            self.rec.log("events/mode", rr.TextLog(f"updater mode: {mode}", level=level))
            self._mode = mode
        for ev in data.events or []:
            ev = ev if isinstance(ev, dict) else {"kind": "event", "detail": str(ev)}
            kind = str(ev.get("kind", "event"))
            craft = ev.get("craft")
            who = names[craft] if isinstance(craft, (int, np.integer)) and 0 <= craft < len(names) else craft
            text = kind + (f" [{who}]" if who is not None else "") + (
                f": {ev['detail']}" if ev.get("detail") not in (None, "") else "")
            level = rr.TextLogLevel.WARN if kind in _WARN_KINDS else rr.TextLogLevel.INFO
            self.rec.log("events", rr.TextLog(text, level=level))


#: per-craft scalar batches under ``plots/`` (one series per craft, V_c first).
_PER_CRAFT = ("lat_err", "formation_err", "ekc", "speed/u", "speed/u_r", "speed/u_rf",
              "inputs/tau1", "inputs/tau2")


def _blueprint() -> rrb.Blueprint:
    """Default layout: the formation now, the trails so far, the plots, the events."""
    forever = rrb.VisibleTimeRange("step", start=rrb.TimeRangeBoundary.infinite(),
                                   end=rrb.TimeRangeBoundary.cursor_relative())
    trails = ["world/path", "world/reference", "world/switch_points", "world/craft/trail"]
    scene = rrb.Vertical(
        rrb.Spatial2DView(name="formation", origin="world",
                          contents=["+ world/**", "- world/craft/trail"]),
        rrb.Spatial2DView(name="trails", origin="world", contents=trails, time_ranges=forever),
    )
    plots = rrb.Tabs(*[rrb.TimeSeriesView(name=p, origin=f"plots/{p}") for p in
                       ("lat_err", "formation_err", "ekc", "speed", "inputs", "solve_time")])
    return rrb.Blueprint(rrb.Horizontal(scene, rrb.Vertical(plots, rrb.TextLogView(origin="events"))))


def _default_names(n: int) -> list[str]:
    return ["Vc"] + [f"V{i}" for i in range(1, n)]


# -- helpers ---------------------------------------------------------------------
def _one_line(error: BaseException) -> str:
    text = f"{type(error).__name__}: {error}".strip()
    return " ".join(text.split())


@functools.cache
def _strip_type():
    return rr.components.LineStrip2DBatch(np.zeros((1, 2, 2))).as_arrow_array().type


def _strips(points: np.ndarray):
    """(n, m, 2) points as n line strips of m points, one arrow array: rerun's own conversion of
    an array of strips is a Python loop over them (0.84 ms for 1025 horizons, this 0.06 ms)."""
    import pyarrow as pa

    n, m = points.shape[:2]
    T = _strip_type()
    flat = pa.array(np.ascontiguousarray(points, dtype=np.float32).reshape(-1))
    inner = pa.FixedSizeListArray.from_arrays(flat, type=T.value_type)
    return pa.ListArray.from_arrays(pa.array(np.arange(0, n * m + 1, m, dtype=np.int32)), inner, type=T)


def _horizon(data) -> np.ndarray:
    """The step's horizon in the world frame; the plan's arrays it was made from are let go
    (a kept batch at 1024 members: 22 MB less)."""
    h = np.asarray(data.horizon_xy, dtype=float)
    data.horizon = h
    return h


def _clean(values):
    """Float array (or float) with non-finite values replaced by NaN (rerun shows gaps)."""
    arr = np.asarray(values, dtype=float)
    if not np.isfinite(arr).all():
        arr = np.where(np.isfinite(arr), arr, np.nan)
    return arr if arr.ndim else float(arr)


def _finite_rows(points) -> np.ndarray:
    if points is None:
        return np.zeros((0, 2))
    arr = np.asarray(points, dtype=float).reshape(-1, 2)
    return arr[np.all(np.isfinite(arr), axis=1)]


def _switch_points(info: dict, path_xy: np.ndarray) -> np.ndarray:
    """Switch points as (K, 2) positions. ``switch_xy``: positions; ``switch_points``
    or ``switch_s``: positions (K, 2) or V_c arc lengths (K,) located on ``path_xy``
    (at ``path_s``, default: its cumulative chord length)."""
    for key in ("switch_xy", "switch_points", "switch_s"):
        if info.get(key) is not None:
            value = np.asarray(info[key], dtype=float)
            break
    else:
        return np.zeros((0, 2))
    if value.ndim == 2 and value.shape[-1] == 2:
        return _finite_rows(value)
    if len(path_xy) < 2:
        return np.zeros((0, 2))
    s = info.get("path_s")
    if s is None or len(s) != len(path_xy):
        s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(path_xy, axis=0).T))])
    s = np.asarray(s, dtype=float)
    q = value.ravel()
    q = q[np.isfinite(q)]
    return np.column_stack([np.interp(q, s, path_xy[:, 0]), np.interp(q, s, path_xy[:, 1])])


def _polygon_order(offsets, n_craft: int) -> list[int] | None:
    """Members (1..n) sorted by the angle of their body-frame offset: a simple ring.

    ``offsets``: (n_craft, 2) with V_c's zero row first, or (n_craft - 1, 2) members only.
    """
    if offsets is None:
        return None
    off = np.asarray(offsets, dtype=float).reshape(-1, 2)
    if len(off) == n_craft:
        off = off[1:]
    if len(off) != n_craft - 1:
        return None
    angle = np.mod(np.arctan2(off[:, 1], off[:, 0]), 2 * math.pi)
    return [int(k) + 1 for k in np.argsort(angle, kind="stable")]


def _json_scalars(d: dict) -> str:
    """JSON of the scalar, string and short-list items of ``d`` (arrays left out)."""
    out = {}
    for key, value in d.items():
        if isinstance(value, np.generic):
            value = value.item()
        if isinstance(value, float) and not math.isfinite(value):
            value = None
        if value is None or isinstance(value, (bool, int, float, str)):
            out[str(key)] = value
        elif isinstance(value, (list, tuple)) and len(value) <= 64 and all(
                isinstance(v, (bool, int, float, str)) for v in value):
            out[str(key)] = list(value)
        elif isinstance(value, dict):
            out[str(key)] = json.loads(_json_scalars(value))
    return json.dumps(out, indent=1, sort_keys=True)


# -- reading -----------------------------------------------------------------------
# Whether a recording is whole is decided here, from the file's framing, not by
# the reader: rerun's readers grew lenient (0.46 reads a file cut in half up to
# its last whole message, with a log line only). The framing is the same in every
# rerun-sdk we support (0.38 to 0.46; CI runs tests/test_bench_rerun.py on both
# ends): a stream header (b"RRF2", 4 version bytes, 4 option bytes); messages of
# a 16-byte header (kind, length: little-endian u64) and ``length`` bytes, the
# last one the end-of-stream marker (kind 0, carrying the footer's manifest);
# then the 32-byte stream footer (offset and length of that manifest, u64 each;
# a u32 checksum; b"RRF2FOOT"; a u32 version), which every supported writer
# writes on close. A file may hold several such streams one after another.
_STREAM_MAGIC = b"RRF2"
_STREAM_HEADER = 12
_MSG_HEADER = 16
_MSG_END = 0
_FOOTER_MAGIC = b"RRF2FOOT"
_STREAM_FOOTER = 32


class _Framing:
    """What :func:`_check_framing` found: ``error`` (the file is broken: cut
    inside a message or its footer, or not a recording), else ``ended`` (every
    stream has its end marker and footer; False: cut at a message boundary)."""

    def __init__(self, error: str | None = None, ended: bool = False):
        self.error, self.ended = error, ended


def _check_framing(path: Path) -> _Framing:
    """Walk the message frames of ``path`` without decoding them (see above)."""
    data = Path(path).read_bytes()
    if not data:
        return _Framing("empty file")
    off, ended = 0, False
    while off < len(data):
        if len(data) - off < _STREAM_HEADER or data[off:off + 4] != _STREAM_MAGIC:
            what = "not a rerun recording" if off == 0 else f"garbage after the stream end at byte {off}"
            return _Framing(f"{what} (no RRF2 stream header)")
        off += _STREAM_HEADER
        ended = False
        while off < len(data):
            if len(data) - off < _MSG_HEADER:
                return _Framing(f"truncated: {len(data) - off} bytes of a message header at byte {off}")
            kind = int.from_bytes(data[off:off + 8], "little")
            length = int.from_bytes(data[off + 8:off + 16], "little")
            start, off = off + _MSG_HEADER, off + _MSG_HEADER + length
            if off > len(data):
                return _Framing(f"truncated: a message of {length} bytes at byte {start - _MSG_HEADER} "
                                f"runs {off - len(data)} bytes past the end")
            if kind == _MSG_END:
                ended = True
                break
        if not ended:
            return _Framing(ended=False)                    # cut at a message boundary: no end marker
        rest = data[off:off + _STREAM_FOOTER]
        if len(rest) == _STREAM_FOOTER and rest[20:28] == _FOOTER_MAGIC:
            if (int.from_bytes(rest[0:8], "little"), int.from_bytes(rest[8:16], "little")) != (start, length):
                return _Framing(f"the stream footer at byte {off} does not point at the end marker")
            off += _STREAM_FOOTER
        elif not rest or rest[:4] == _STREAM_MAGIC:          # every rerun we support writes one
            return _Framing(f"truncated: no stream footer after the end marker at byte {off}")
        elif len(rest) < _STREAM_FOOTER:
            return _Framing(f"truncated: {len(rest)} of the {_STREAM_FOOTER} bytes of the stream footer")
        else:
            return _Framing(f"garbage after the stream end at byte {off}")
    return _Framing(ended=ended)


def _reader(path: Path, framing: _Framing | None = None) -> RrdReader:
    """Open ``path``, a whole recording (see :func:`_check_framing`), else raise
    :class:`RecordingError`."""
    path = Path(path)
    if not path.is_file():
        raise RecordingError(f"{path}: no such recording")
    framing = framing or _check_framing(path)
    if framing.error:
        raise RecordingError(f"{path}: {framing.error}")
    if not framing.ended:
        raise RecordingError(f"{path}: truncated: no end-of-stream marker (killed while writing?)")
    try:
        reader = RrdReader(path)
    except Exception as exc:
        raise RecordingError(f"{path}: {' '.join(str(exc).split())}") from None
    return reader


def _chunks(reader: RrdReader, content=None) -> list:
    try:
        stream = reader.store().stream()           # the footer's manifest: checked to be there
        if content is not None:
            stream = stream.filter(content=content)
        return stream.to_chunks()
    except Exception as exc:
        raise RecordingError(f"{reader.path}: {' '.join(str(exc).split())}") from None


def read_entities(path: Path) -> set[str]:
    """Entity paths (without the leading ``/``) of the first recording in ``path``.

    Raises :class:`RecordingError` when the file is missing, not a rerun
    recording, truncated (no end-of-stream marker, a message or the footer cut
    off) or unreadable, whatever the installed rerun reader would accept.
    """
    return {c.entity_path.lstrip("/") for c in _chunks(_reader(path))
            if not c.entity_path.lstrip("/").startswith("__")}


def _texts(reader: RrdReader, entity: str) -> list[str]:
    texts = []
    for chunk in _chunks(reader, content=f"/{entity.lstrip('/')}"):
        batch = chunk.to_record_batch()
        for name in batch.schema.names:
            if name.endswith(":text"):
                texts += [t for row in batch.column(name).to_pylist() for t in (row or [])]
    return texts


def read_text(path: Path, entity: str) -> list[str]:
    """All texts logged at ``entity`` (TextDocument or TextLog), in file order.

    Raises :class:`RecordingError` as :func:`read_entities` does.
    """
    return _texts(_reader(path), entity)


def recording_status(path: Path) -> str:
    """``complete``, ``partial: <error>``, ``unfinished`` (no end mark: killed or
    never closed), ``missing`` or ``unreadable: <reason>``. Never raises.

    Ours to decide, whatever the reader accepts: a file whose framing is broken
    (cut inside a message or its footer, not a recording) is ``unreadable``; one
    cut at a message boundary (no end-of-stream marker) is ``unfinished``; else
    the last ``meta/complete`` mark says it, and without one it is ``unfinished``.
    """
    path = Path(path)
    if not path.is_file():
        return MISSING
    try:
        framing = _check_framing(path)
        if framing.error:
            return f"{UNREADABLE}: {framing.error}"
        if not framing.ended:
            return UNFINISHED
        marks = _texts(_reader(path, framing), COMPLETE_ENTITY)
    except (RecordingError, OSError) as exc:
        return f"{UNREADABLE}: {str(exc).split(': ', 1)[-1]}"
    return marks[-1] if marks else UNFINISHED


def is_complete(path: Path) -> bool:
    """True when ``path`` is a whole, properly closed recording of a run that ended without error."""
    return recording_status(path) == COMPLETE
