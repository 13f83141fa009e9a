"""Reference lateral offsets and speed profiles of every craft (spec 4).

Craft 0 is the virtual vehicle V_c (d_ref = 0 on the path); craft k >= 1 are the
members, whose reference path is V_c's path swept rigidly:
p_k(sigma) = f(sigma) + Rot(psi_r(sigma)) r_k, sigma V_c's arc length.
Projected on the path this gives the member's own arc length s_k(sigma) and its
reference offset d_ref,k. Tables are kept per craft on a uniform grid of the
craft's *own* arc length, so that a whole formation is looked up at once.

- offset ``exact``: the true projection (kinks where the path switches).
- offset ``approximated`` (thesis 4-1-1): the exact values at the knots only
  (V_c's switch points and the member's own), C1 cubic in between.
- speed ``rigid`` (default; spec erratum 10): the slot's own speed
  u_r,k = u_c(sigma) |dp_k/dsigma| = u_c sqrt((1 - kappa(sigma) b)^2 + (kappa(sigma) a)^2),
  kappa(sigma) V_c's curvature, tabulated against the member's own arc length
  s_k(sigma) and read at the member's slot (``slot_s_at``): a craft that rides
  d_ref(s_k) at its slot's speed stays in its slot (the tables are kinematically
  consistent with the sweep; the jumps at V_c's switch points are kept, not
  smoothed, since smoothing them moves the slot).
- speed ``thesis`` (Algorithm 3, corrected, an approximation): u_r,k =
  u_c(sigma) (1 - kappa(s_k) d_ref,k) at the knots, cubic in between; a jump
  at a knot is spread over ``transition`` m of V_c's path. Exact only for a
  member abreast of V_c away from switches.
V_c's profile u_c ramps from ``start_speed`` to ``u_ref`` on the lead-in runway
and back down on the lead-out (never to rest: the spatial model is singular at
zero progress speed, spec 5). Units: m, m/s.
"""

from __future__ import annotations

import bisect
import functools
import shutil
import threading
import warnings
from dataclasses import dataclass, replace
from pathlib import Path as FilePath

import numpy as np

from . import disk, threads
from .config import ReferenceConfig
from .errors import ArgumentError
from .formation import Formation, rotate
from .path import OK, Path

GRID = 0.002      # m, finest table resolution along each craft's own arc length
MAX_CELLS = 8000  # table cells per craft at most: long (scaled) paths get a coarser grid
REFERENCE_STEP = 10  # every 10th sample of each reference path is kept for plots and logs
# the tables are made on threads (hoverform.threads). Since the rigid sweep is projected in closed
# form (Path.project_swept) their NumPy calls are short and two threads gain little: a 1024-member
# grid's validation 1.58-1.62 s on 2 cores, 1.67-1.89 s on one (it was 1.8x when the projection was
# a whole-path search per point)
BAND = 8
"""Craft projected in one call when the tables are made: long enough NumPy loops for the threads
to run side by side (each point's projection is its own: the same values in any band)."""
DISK_MIN = 1_000_000
"""Tables of at least this many craft x samples (from about 130 members on the scaling path: a
second or more to make) are kept on disk too (:mod:`hoverform.disk`): a later process (a
sweep's workers, the next run) maps them instead of making them again."""
DISK_BYTES = 2 * 1024 ** 3
"""Reference tables kept on disk at most (bytes); the least recently used go first."""


def _read_only(*arrays: np.ndarray) -> None:
    """Tables may be shared by several runs (``build``): nothing writes to them."""
    for a in arrays:
        a.flags.writeable = False


def smoothstep(xk: np.ndarray, yk: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Piecewise cubic through knots (xk, yk) with zero slope at each knot (C1).

    Outside the knots the end values are held.
    """
    x = np.asarray(x, float)
    i = np.clip(np.searchsorted(xk, x, side="right") - 1, 0, len(xk) - 2)
    h = xk[i + 1] - xk[i]
    t = np.clip((x - xk[i]) / np.where(h > 0, h, 1.0), 0.0, 1.0)
    return yk[i] + (yk[i + 1] - yk[i]) * t * t * (3.0 - 2.0 * t)


def interp_sided(x: np.ndarray, xp: np.ndarray, fp: np.ndarray, left: np.ndarray) -> np.ndarray:
    """np.interp for a non-decreasing xp that repeats an abscissa at a jump: at such an
    x, the value before the jump where ``left`` and after it elsewhere. Row by row for 2-D
    operands (x, left (rows, n); xp, fp (rows, m))."""
    one = np.ndim(x) == 1
    x, xp, fp, left = np.atleast_2d(x, xp, fp, left)
    j = np.empty(x.shape, np.intp)
    for r in range(len(x)):       # np.searchsorted is 1-D
        j[r] = np.searchsorted(xp[r], x[r], side="right")
        j[r, left[r]] = np.searchsorted(xp[r], x[r, left[r]], side="left")
    j = np.clip(j - 1, 0, xp.shape[1] - 2)
    x0, x1 = np.take_along_axis(xp, j, 1), np.take_along_axis(xp, j + 1, 1)
    f0, f1 = np.take_along_axis(fp, j, 1), np.take_along_axis(fp, j + 1, 1)
    dx = x1 - x0
    t = np.clip(np.where(dx > 0.0, (x - x0) / np.where(dx > 0.0, dx, 1.0), 0.0), 0.0, 1.0)
    out = f0 + t * (f1 - f0)
    return out[0] if one else out


def slot_speed_ratio(kappa_c, a: float, b: float):
    """|dp_k/dsigma| of the slot p_k = f(sigma) + Rot(psi_r(sigma)) (a, b), for V_c's
    curvature kappa_c (1/m): sqrt((1 - kappa_c b)^2 + (kappa_c a)^2), dimensionless."""
    kappa_c = np.asarray(kappa_c, float)
    return np.hypot(1.0 - kappa_c * b, kappa_c * a)


@dataclass(frozen=True)
class Profile:
    """V_c's run along the path: start, cruise knots and end (m of V_c's arc length)."""

    s_start: float      # where V_c starts (behind it, every member is on the path)
    s_cruise: float     # end of the lead-in runway: u_ref reached
    s_brake: float      # start of the lead-out runway
    s_end: float        # end of the run
    u_ref: float
    u_start: float
    dips: tuple = ()    # (sigma, u_min, half-length) of each slow-down at a curvature switch

    def speed(self, sigma):
        """V_c's reference surge speed (m/s) at its arc length sigma."""
        xk = np.array([self.s_start, self.s_cruise, self.s_brake, self.s_end])
        yk = np.array([self.u_start, self.u_ref, self.u_ref, self.u_start])
        u = smoothstep(xk, yk, sigma)
        for at, u_min, L in self.dips:
            t = np.clip(np.abs(np.asarray(sigma, float) - at) / L, 0.0, 1.0)
            u = np.minimum(u, u_min + (self.u_ref - u_min) * t * t * (3.0 - 2.0 * t))
        return u


class References:
    """Per-craft tables of d_ref (exact and approximated), u_r and kappa vs own arc length
    (kappa as the path segment of each node; the nodes themselves are not stored)."""

    def __init__(self, path: Path, formation: Formation, profile: Profile, cfg: ReferenceConfig,
                 sigma_knots: np.ndarray):
        self.path, self.formation, self.profile, self.cfg = path, formation, profile, cfg
        offsets = np.vstack([np.zeros((1, 2)), formation.offsets])   # craft 0 = V_c
        self.offsets = offsets
        self.grid = max(GRID, path.length / MAX_CELLS)
        uniform = np.arange(0.0, path.length - formation.extent_ahead - 0.01, self.grid)
        sw = path.switch_points[(path.switch_points > 0.0) & (path.switch_points < uniform[-1])]
        # V_c's switch points are samples: there every slot's velocity jumps (a kink of its path)
        sigma = np.union1d(uniform, sw)
        n_craft = len(offsets)
        pos, psi = path.position(sigma), path.heading(sigma)
        self.sigma = sigma
        self.s_of_sigma = np.empty((n_craft, len(sigma)))
        d_of_sigma = np.empty((n_craft, len(sigma)))       # lateral offsets: make the tables, not kept
        valid = np.empty((n_craft, len(sigma)), bool)

        def project(band):    # the references of craft BAND band .. BAND (band + 1) - 1 on the path, in one call
            crafts = slice(BAND * band, min(n_craft, BAND * (band + 1)))
            ref = pos + rotate(offsets[crafts, None, :], psi)       # (craft, sigma, 2): V_c's heading's cos, sin once
            pr = path.project_swept(ref, sigma, offsets[crafts])
            self.s_of_sigma[crafts], d_of_sigma[crafts], valid[crafts] = pr.s, pr.d, pr.status == OK

        threads.each(project, -(-n_craft // BAND))
        start = int(np.searchsorted(sigma, profile.s_start - 1e-12))
        # V_c starts on a table point, so that every member starts exactly in its slot
        self.profile = profile = replace(profile, s_start=float(sigma[start]))
        bad = ~valid[:, start:].all(axis=1)
        if bad.any():
            k = int(np.argmax(bad))
            raise ArgumentError("offsets", tuple(float(v) for v in offsets[k]),
                              f"member {k}'s reference leaves the path's domain "
                              f"(too far from the path for its curvature, or past its ends)")
        self._tabulate(sigma_knots, start, d_of_sigma)
        self._start = self.s_of_sigma[:, start].copy(), d_of_sigma[:, start].copy()
        self._reference_sd = [(s[v][::REFERENCE_STEP].copy(), d[v][::REFERENCE_STEP].copy())   # not views
                              for s, d, v in zip(self.s_of_sigma, d_of_sigma, valid)]
        self._count_breaks()
        self._freeze()

    def _freeze(self) -> None:
        """Make every table read-only: they may be shared by several runs (``build``)."""
        _read_only(self.sigma, self.s_of_sigma, self.offsets, self.s_lo, self.breaks, self.breaks_below,
                   self._flat_breaks, self._around, self.d_exact, self.u_r, self.segment, *self._start,
                   *(a for sd in self._reference_sd for a in sd), *(a for kn in self._approx_knots for a in kn),
                   *(() if self._d_approx is None else (self._d_approx,)))

    _ARRAYS = ("sigma", "s_of_sigma", "offsets", "breaks", "breaks_below", "_flat_breaks", "_around", "d_exact", "u_r",
               "segment")

    def to_arrays(self) -> tuple[dict, dict]:
        """(named arrays, JSON-able scalars) that :meth:`from_arrays` makes these tables from."""
        arrays = {name: getattr(self, name) for name in self._ARRAYS}
        arrays["start_s"], arrays["start_d"] = self._start
        for name, pairs in (("reference", self._reference_sd), ("knots", self._approx_knots)):
            arrays[f"{name}_s"] = np.concatenate([s for s, _ in pairs])
            arrays[f"{name}_d"] = np.concatenate([d for _, d in pairs])
            arrays[f"{name}_n"] = np.array([len(s) for s, _ in pairs])
        if self._d_approx is not None:
            arrays["d_approx"] = self._d_approx
        start = int(np.searchsorted(self.sigma, self.profile.s_start))
        return arrays, {"grid": self.grid, "M": self.M, "start": start, "s_start": self.profile.s_start}

    @classmethod
    def from_arrays(cls, path: Path, formation: Formation, profile: Profile, cfg: ReferenceConfig,
                    arrays: dict, meta: dict) -> "References":
        """The tables :meth:`to_arrays` gave, for the same path, formation, profile and cfg."""
        self = cls.__new__(cls)
        self.path, self.formation, self.cfg = path, formation, cfg
        self.profile = replace(profile, s_start=meta["s_start"])
        self.grid, self.M = meta["grid"], meta["M"]
        for name in cls._ARRAYS:
            setattr(self, name, arrays[name])
        self.s_lo = self.s_of_sigma[:, meta["start"]]
        self._start = arrays["start_s"], arrays["start_d"]
        self._reference_sd, self._approx_knots = (
            list(zip(*(np.split(arrays[f"{name}_{x}"], np.cumsum(arrays[f"{name}_n"])[:-1]) for x in "sd")))
            for name in ("reference", "knots"))
        self._d_approx = arrays.get("d_approx")
        self.d_ref = self.d_exact if cfg.offset == "exact" else self.d_approx
        self._freeze()
        return self

    # -- tables ------------------------------------------------------------------
    def _tabulate(self, sigma_knots: np.ndarray, start: int, d_of_sigma: np.ndarray) -> None:
        """Every table at each craft's nodes: a uniform grid of its own arc length plus,
        twice each (the values just before and just after), its breaks: where it crosses
        V_c's switch points in time (its path kinks, u_r jumps) and its own switch points
        (kappa jumps). Linear interpolation between nodes is then exact at every kink."""
        path, prof, T = self.path, self.profile, self.cfg.transition
        sig = self.sigma[start:]
        u_c = prof.speed(sig)
        at_switch = np.flatnonzero(np.isin(sig, path.switch_points))
        n_craft = len(self.offsets)
        s_lo = self.s_of_sigma[:, start]
        s_hi = self.s_of_sigma[:, -1]
        M = int(np.ceil((s_hi - s_lo).max() / self.grid)) + 1
        self.s_lo, self.M = s_lo, M
        s_top = s_lo + self.grid * (M - 1)          # each craft's last uniform node
        def own_s(rows):     # the crafts' own arc lengths along V_c's samples, made monotone
            return np.maximum.accumulate(self.s_of_sigma[rows, start:], axis=-1)

        breaks = [np.unique(np.r_[own_s(k)[at_switch], path.switch_points[
            (path.switch_points > s_lo[k]) & (path.switch_points < s_top[k])]]) for k in range(n_craft)]
        nb = max(len(b) for b in breaks)
        pad = float(s_top.max()) + 1.0               # past every (clipped) query: never counted, never read
        self.breaks = np.full((n_craft, 2 * nb), pad)
        for k, b in enumerate(breaks):
            self.breaks[k, :2 * len(b)] = np.repeat(b, 2)
        self._flat_breaks = (self.breaks + self._row_shift(np.arange(n_craft))[:, None]).ravel()
        # (-inf, breaks, +inf) per craft: the breaks either side of a look-up at [r, before] and [r, before + 1]
        self._around = np.c_[np.full(n_craft, -np.inf), self.breaks, np.full(n_craft, np.inf)]
        n_nodes = M + 2 * nb
        self.d_exact = np.empty((n_craft, n_nodes))
        self._d_approx = None
        self.u_r = np.empty((n_craft, n_nodes))
        # kappa at the nodes as the path segment each lies on (the side a break names): 1 byte, not 8
        self.segment = np.empty((n_craft, n_nodes), np.min_scalar_type(len(path.segments)))
        seg_sig, seg_sw = path.segment_index(sig), path.segment_index(sig[at_switch], side="left")   # V_c's
        rigid = self.cfg.speed == "rigid"

        def tabulate(band):     # the rows of every table of craft BAND band ..; their approximations' knots
            rows = slice(BAND * band, min(n_craft, BAND * (band + 1)))
            sk, dk = own_s(rows), d_of_sigma[rows, start:]
            xk, left = self._nodes(rows)
            x_in = np.clip(xk, 0.0, path.length)
            seg = path.segment_index(x_in)
            seg[left] = path.segment_index(x_in[left], side="left")
            self.segment[rows] = seg
            if rigid:
                # the slot's speed jumps at V_c's switch points: both sides are samples there
                a, b = self.offsets[rows, :1], self.offsets[rows, 1:]
                ratio = slot_speed_ratio(path.segment_curvatures[None, :], a, b)     # per segment of V_c's
                xp = np.insert(sk, at_switch, sk[:, at_switch], axis=1)
                fp = np.insert(u_c * ratio[:, seg_sig], at_switch, u_c[at_switch] * ratio[:, seg_sw], axis=1)
                self.u_r[rows] = interp_sided(xk, xp, fp, left)
            out = []
            for i, k in enumerate(range(rows.start, rows.stop)):
                knots = self._knots(sig, sk[i], sigma_knots)
                if not rigid:
                    g_sig = 1.0 - path.curvature(np.clip(sk[i], 0, path.length)) * dk[i]
                    self.u_r[k] = np.interp(xk[i], sk[i], self._speed_at_knots(sig, g_sig, u_c, knots, T))
                self.d_exact[k] = np.interp(xk[i], sk[i], dk[i])
                out.append((np.interp(knots, sig, sk[i]), np.interp(knots, sig, dk[i])))
            return out

        self._approx_knots = [kn for band in threads.each(tabulate, -(-n_craft // BAND)) for kn in band]
        self.d_ref = self.d_exact if self.cfg.offset == "exact" else self.d_approx

    @property
    def d_approx(self) -> np.ndarray:
        """The approximated offset (thesis 3-3-3: smoothstep between the knots) at every
        craft's nodes; made on first use (reference.offset=approximated, or a comparison)."""
        if self._d_approx is None:
            self._d_approx = np.empty_like(self.d_exact)

            def approximate(k):
                s_kn, d_kn = self._approx_knots[k]
                self._d_approx[k] = smoothstep(s_kn, d_kn, self.craft_nodes(k)[0])

            threads.each(approximate, len(self._approx_knots))
            _read_only(self._d_approx)
        return self._d_approx

    @property
    def kappa(self) -> np.ndarray:
        """Path curvature (1/m) at every craft's nodes (n_craft, nodes), made on access from
        ``segment``; look-ups (``kappa_at``, ``tables_at``) read the segments instead."""
        return self.path.segment_curvatures[self.segment]

    def craft_nodes(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        """Craft k's table nodes (m of its own arc length, sorted) and, per node, whether it is
        the first of a break's two (its value is the one before the break). Made on demand:
        the uniform grid s_lo + grid i merged with the (sorted) breaks, a uniform node first
        where the two are equal."""
        x, first = self._nodes(slice(k, k + 1))
        return x[0], first[0]

    def _nodes(self, rows: slice) -> tuple[np.ndarray, np.ndarray]:
        """``craft_nodes`` of the craft ``rows``, (rows, nodes) each."""
        uniform = self.s_lo[rows, None] + self.grid * np.arange(self.M)
        breaks = self.breaks[rows]
        n, m, nb = len(breaks), self.M, breaks.shape[1]
        at = np.empty((n, nb), np.intp)
        for r in range(n):         # the breaks' places: np.searchsorted is 1-D
            at[r] = np.searchsorted(uniform[r], breaks[r], side="right")
        at += np.arange(nb) + (m + nb) * np.arange(n)[:, None]        # flat, in rows of m + nb nodes
        x, first = np.empty(n * (m + nb)), np.zeros(n * (m + nb), bool)
        x[at], first[at[:, ::2]] = breaks, True
        rest = np.ones(len(x), bool)
        rest[at] = False
        x[rest] = uniform.ravel()
        return x.reshape(n, m + nb), first.reshape(n, m + nb)

    def _row_shift(self, rows: np.ndarray) -> np.ndarray:
        """Offset that puts each craft's breaks in its own band of one sorted array (every
        node and pad lies below 2 L + 2, L the path's length)."""
        return rows * 4.0 * (self.path.length + 2.0)

    def _knots(self, sig, sk, sigma_knots) -> np.ndarray:
        """V_c's switch points and the points where the member crosses a switch (as sigma)."""
        own = np.interp(self.path.switch_points, sk, sig, left=np.nan, right=np.nan)
        kn = np.concatenate([[sig[0], sig[-1]], sigma_knots, own[np.isfinite(own)]])
        kn = np.unique(np.clip(kn, sig[0], sig[-1]))
        keep = np.concatenate([[True], np.diff(kn) > 1e-6])
        return kn[keep]

    def _speed_at_knots(self, sig, g_sig, u_c, knots, T) -> np.ndarray:
        """u_c * g at knots, cubic between; a jump of g at a knot is spread over T.

        One-sided values are read two grid cells away from the knot, beyond the
        cell in which the sampled jump lies.
        """
        eps = 2 * self.grid
        xs, ys = [], []
        for kn in knots:
            gl = np.interp(kn - eps, sig, g_sig)
            gr = np.interp(kn + eps, sig, g_sig)
            if abs(gr - gl) > 1e-9 and sig[0] < kn < sig[-1]:
                xs += [kn - T / 2, kn + T / 2]
                ys += [gl, gr]
            else:
                xs.append(kn)
                ys.append(gr)
        xs, ys = np.array(xs), np.array(ys)
        order = np.argsort(xs, kind="stable")
        xs, ys = xs[order], ys[order]
        xs = np.clip(xs, sig[0], sig[-1])
        keep = np.concatenate([[True], np.diff(xs) > 1e-9])
        g = smoothstep(xs[keep], ys[keep], sig)
        return u_c * g

    # -- look-up -------------------------------------------------------------------
    def weights(self, s, craft: np.ndarray | None = None):
        """(flat index of the node below s in a table, fraction) of a look-up at own arc lengths s
        (n_craft, ...), the same for every table: held constant past the tables' ends. The node
        below s is the uniform one below it plus the breaks before it (``_tabulate``), found
        without a search: ``breaks_below`` counts them at each uniform node, and only a look-up
        in a cell that holds a break (or one that rounding put beside its cell) searches the
        craft's breaks (``_searched``). Flat indices, on flat operands: ``take`` gathers 3x
        faster than [row, node], and NumPy's loops over (n, 1) against (n, k) are short."""
        s = np.asarray(s, float)
        lo, top, rows, first_cell, first_node = self._rows(craft, s[0].size if s.ndim > 1 else 1)
        x = np.minimum(np.maximum(s.reshape(-1), lo), top)        # np.clip, without its wrapper's cost
        i = np.minimum(((x - lo) / self.grid).astype(int), self.M - 2)
        x0, x1 = lo + self.grid * i, lo + self.grid * (i + 1)      # the uniform nodes either side
        cell = first_cell + i
        before = self._flat("breaks_below").take(cell)
        k, f = first_node + i + before, (x - x0) / (x1 - x0)
        odd = self._broken.take(cell) | (x < x0) | (x > x1)
        if odd.any():
            at = np.flatnonzero(odd)
            k[at], f[at] = self._searched(x[at], rows[at], i[at], x0[at], x1[at])
        return k.reshape(s.shape), f.reshape(s.shape)

    def _searched(self, x, rows, i, x0, x1):
        """``weights`` of flat look-ups x (clipped) by a search of each craft's breaks: the node
        below x is the larger of the uniform node below it (x0, of index i) and the break
        before x, the next one the smaller of the uniform node x1 and the break after x."""
        before = (np.searchsorted(self._flat_breaks, x + self._row_shift(rows), side="left")
                  - rows * self.breaks.shape[1])
        a = rows * self._around.shape[1] + before      # (-inf, breaks, +inf): the breaks either side
        around = self._flat("_around")
        x0, x1 = np.maximum(x0, around.take(a)), np.minimum(x1, around.take(a + 1))
        dx = x1 - x0
        f = np.where(dx > 0.0, (x - x0) / np.where(dx > 0.0, dx, 1.0), 0.0)
        return rows * self.d_exact.shape[1] + i + before, f

    def _rows(self, craft, cols: int):
        """(s_lo, last uniform node, craft, the craft's first cell in ``breaks_below`` and first node
        in a table) of every flat look-up, for ``cols`` look-ups a craft of rows ``craft``; kept for
        every craft (craft None), the look-up of every step."""
        every = self.__dict__.setdefault("_rows_every", {})      # cols -> the rows of every craft
        if craft is None and cols in every:
            return every[cols]
        rows = np.repeat(np.arange(len(self.s_lo)) if craft is None else np.asarray(craft), cols)
        lo = self.s_lo[rows]
        out = lo, lo + self.grid * (self.M - 1), rows, rows * self.M, rows * self.d_exact.shape[1]
        if craft is None:
            every[cols] = out
        return out

    def _count_breaks(self) -> None:
        """``breaks_below`` (n_craft, M): how many of a craft's breaks lie below each of its
        uniform nodes, s_lo + grid i as ``weights`` computes them."""
        self.breaks_below = np.empty((len(self.s_lo), self.M), np.min_scalar_type(self.breaks.shape[1]))
        uniform = self.grid * np.arange(self.M)
        for k, lo in enumerate(self.s_lo):
            self.breaks_below[k] = np.searchsorted(self.breaks[k], lo + uniform, side="left")

    @functools.cached_property
    def _broken(self) -> np.ndarray:
        """Per flat cell of ``breaks_below``: whether the craft has a break inside it (the count
        at its upper node differs; a row's last entry, never a cell a look-up is in, is False)."""
        below = self._flat("breaks_below")
        return np.append(below[1:] != below[:-1], False)

    def _flat(self, name: str) -> np.ndarray:
        """Table ``name`` as one flat array (a view; kept)."""
        flat = self.__dict__.setdefault("_flats", {})
        if name not in flat:
            flat[name] = np.ascontiguousarray(getattr(self, name)).reshape(-1)
        return flat[name]

    def interpolate(self, name: str, weights, cols: slice | None = None) -> np.ndarray:
        """Table ``name`` linearly interpolated with ``weights`` (:meth:`weights`); ``cols``: only
        those columns of look-ups of shape (n_craft, m)."""
        k, f = weights if cols is None else (weights[0][:, cols], weights[1][:, cols])
        if name == "kappa":
            seg, kappas = self._flat("segment"), self.path.segment_curvatures
            return kappas.take(seg.take(k)) * (1.0 - f) + kappas.take(seg.take(k + 1)) * f
        table = self._flat(name)
        return table.take(k) * (1.0 - f) + table.take(k + 1) * f

    def brackets(self, k: np.ndarray, *names: str, cols: tuple) -> list[np.ndarray]:
        """Each table of ``names`` at the nodes k and k + 1 either side of look-ups (``weights``'
        flat indices k, (n, m)): ``interpolate``'s operands (lo (1 - f) + hi f), per table an
        array (n, 2, m_j) of (lo; hi) at its columns ``cols[j]`` (slices); kappa
        through each node's segment (the curvature of the segment the node starts)."""
        n, m = k.shape
        at = np.concatenate((k, k + 1), axis=1).reshape(n, 2, m)        # (k; k + 1), m-long rows
        out = []
        for j, name in enumerate(names):
            a = at[:, :, cols[j]]
            if name == "kappa":
                out.append(self.path.segment_curvatures.take(self._flat("segment").take(a)))
            else:
                out.append(self._flat(name).take(a))
        return out

    def _lookup(self, name: str, s: np.ndarray, craft: np.ndarray | None = None) -> np.ndarray:
        """Per-craft table ``name`` linearly interpolated at own arc lengths s (n_craft, ...)."""
        return self.interpolate(name, self.weights(s, craft))

    def tables_at(self, s, *names: str, craft=None) -> tuple[np.ndarray, ...]:
        """Several tables (``d_ref``, ``d_exact``, ``u_r``, ``kappa``) at the same own arc
        lengths s, found once: the same values as their ``*_at`` methods."""
        w = self.weights(s, craft)
        return tuple(self.interpolate(name, w) for name in names)

    def d_ref_at(self, s, craft=None):
        """Reference lateral offset (m, + left) of each craft at its own arc lengths s."""
        return self._lookup("d_ref", s, craft)

    def d_exact_at(self, s, craft=None):
        return self._lookup("d_exact", s, craft)

    def u_r_at(self, s, craft=None):
        """Reference surge speed (m/s) of each craft at its own arc lengths s."""
        return self._lookup("u_r", s, craft)

    def slot_s_at(self, sigma: float) -> np.ndarray:
        """Own arc length (m) of every craft's slot when V_c is at its arc length sigma (n_craft,).

        The reference speed of a craft is read at its slot, not at its own
        position: a member behind its slot while V_c accelerates would
        otherwise be given the slower speed of a point V_c has already passed.
        """
        sig = self._sigma_floats
        x = min(max(float(sigma), sig[0]), sig[-1])
        i = min(bisect.bisect_right(sig, x) - 1, len(sig) - 2)      # np.searchsorted(side="right")'s
        f = (x - sig[i]) / (sig[i + 1] - sig[i])
        return self.s_of_sigma[:, i] * (1 - f) + self.s_of_sigma[:, i + 1] * f

    @functools.cached_property
    def _sigma_floats(self) -> list[float]:
        """``sigma`` as floats, for the look-up of one sigma without NumPy's cost per call."""
        return self.sigma.tolist()

    def slot_speed(self, sigma: float) -> np.ndarray:
        """Reference speed (m/s) of every craft's slot when V_c is at sigma (n_craft,).

        ``rigid``: exactly u_c(sigma) |dp_k/dsigma| (no table, so no smearing of the
        jumps at V_c's switch points); ``thesis``: the table at the slot. The
        controller reads the tables (``u_r_at`` at ``slot_s_at``), which equal this
        to rounding except inside the one table cell where a switch's jump lies.
        """
        if self.cfg.speed != "rigid":
            return self.u_r_at(self.slot_s_at(sigma)[:, None])[:, 0]
        k = float(self.path.curvature(sigma))
        return float(self.profile.speed(sigma)) * slot_speed_ratio(k, self.offsets[:, 0], self.offsets[:, 1])

    def kappa_at(self, s, craft=None):
        return self._lookup("kappa", s, craft)

    def start_coords(self) -> tuple[np.ndarray, np.ndarray]:
        """(s, d) of every craft at V_c's start, on its reference."""
        s, d = self._start
        return s.copy(), d.copy()

    def reference_xy(self) -> list[np.ndarray]:
        """World-frame reference path of each craft (every REFERENCE_STEP-th valid sample of
        V_c's), (M, 2) each, for plots and logs."""
        return [self.path.to_world(s, d) for s, d in self._reference_sd]


BRAKE_SHARE = 0.7   # of the drag-limited deceleration that the braking ramp may ask for


def brake_length(cfg: ReferenceConfig, drag_per_m: float | None, speed_ratio: float = 1.0) -> float:
    """Shortest braking ramp (m) from u_ref to start_speed for a craft that brakes by drag alone.

    With no thrust, du/dt = -(du/m) u, so du/ds = -(du/m) per metre of path at any
    speed; the ramp's steepest slope, 1.5 (speed_ratio u_ref - u_start) / L for the
    smoothstep (``speed_ratio``: the fastest member's slot speed over V_c's), may use
    only BRAKE_SHARE of it. None: no limit.
    """
    if drag_per_m is None:
        return 0.0
    if not drag_per_m > 0.0:     # du/m underflows to 0 for a du near the least float: no ramp is long enough
        return float("inf")
    return 1.5 * (speed_ratio * cfg.u_ref - cfg.start_speed) / (BRAKE_SHARE * drag_per_m)


def kink_dips(path: Path, formation: Formation, cfg: ReferenceConfig, drag_per_m: float | None,
              span: tuple[float, float]) -> tuple:
    """V_c's slow-downs at the curvature switches of its path (``reference.kink_speed``).

    Where V_c's curvature jumps by dkappa, every slot's velocity jumps by
    u_c |dkappa| |r_k| (the rigid sweep's velocity is (1 - kappa b) T + kappa a N):
    a kink no craft can follow at speed. V_c slows to kink_speed / (|dkappa| max|r_k|)
    there, so that no slot's velocity jumps by more than kink_speed (m/s); the
    ramps down and up take the drag-limited braking length (:func:`brake_length`).
    """
    if cfg.kink_speed is None:
        return ()
    r_max = float(formation.distances.max())
    out = []
    for at in path.switch_points:
        if not span[0] < at < span[1]:
            continue
        dk = abs(float(path.curvature(at + 1e-6)) - float(path.curvature(at - 1e-6)))
        if dk * r_max * cfg.u_ref <= cfg.kink_speed:
            continue
        u_min = max(cfg.start_speed, cfg.kink_speed / (dk * r_max))
        L = max(cfg.transition, brake_length(replace(cfg, start_speed=u_min), drag_per_m))
        out.append((float(at), u_min, L))
    return tuple(out)


_LAST: list = []     # [(inputs, References)]: the tables built last (``build``)
_WRITING: list = []  # the thread writing the large tables built last to disk (not daemonic: exit waits for it)
_CODE: list = []     # the digest of the modules that make the tables (``_disk_entry``)
_SOURCES = ("reference.py", "path.py", "dubins.py", "formation.py", "disk.py")


def build(path: Path, formation: Formation, cfg: ReferenceConfig, *, lead_in: float,
          dubins_length: float, lead_out: float, drag_per_m: float | None = None) -> References:
    """References for ``formation`` on the modified ``path`` (lead_in + Dubins + lead_out + margin).

    V_c brakes on the lead-out runway, or earlier (on the Dubins path's end) when
    the craft's drag, ``drag_per_m`` = du/m in 1/s (per m of path at any speed),
    cannot brake it that quickly (:func:`brake_length`).

    The tables built last are returned again for the same inputs (by value; their
    arrays are read-only): a sweep validates every job before it starts, and a job
    run in the same process then does not build them a second time. :func:`forget`
    lets them go. Large tables (``DISK_MIN``) are kept on disk as well, under a digest of
    the inputs, of the code that makes them and of NumPy's version, and mapped back by
    any later process: the same tables, bit for bit. They are written on a thread of their
    own (NumPy writes without the GIL) while the caller goes on; :func:`forget` waits for it.
    """
    key = _key(path, formation, cfg, lead_in, dubins_length, lead_out, drag_per_m)
    if _LAST and _LAST[0][0] == key:
        return _LAST[0][1]
    forget()            # the old tables are not held while the new ones are made
    prof, knots = _profile(path, formation, cfg, lead_in=lead_in, dubins_length=dubins_length, lead_out=lead_out,
                           drag_per_m=drag_per_m)
    entry = _disk_entry(key)
    refs = _from_disk(entry, path, formation, prof, cfg)
    if refs is None:
        refs = References(path, formation, prof, cfg, knots)
        if len(refs.offsets) * len(refs.sigma) >= DISK_MIN:     # written while the caller goes on (its build)
            _WRITING.append(threading.Thread(target=_to_disk, args=(refs, entry), name="hoverform-tables"))
            _WRITING[-1].start()
    _LAST.append((key, refs))
    return refs


def to_make(path: Path, formation: Formation, cfg: ReferenceConfig, *, lead_in: float, dubins_length: float,
            lead_out: float, drag_per_m: float | None = None) -> bool:
    """Whether :func:`build` of these inputs would make large tables (``DISK_MIN``): neither kept
    in memory nor on disk, a second or more of work (an estimate of their size, before they exist)."""
    key = _key(path, formation, cfg, lead_in, dubins_length, lead_out, drag_per_m)
    samples = (path.length - formation.extent_ahead) / max(GRID, path.length / MAX_CELLS)
    return ((formation.n + 1) * samples >= DISK_MIN and not (_LAST and _LAST[0][0] == key)
            and not (_disk_entry(key) / disk.META).exists())


def _key(path, formation, cfg, lead_in, dubins_length, lead_out, drag_per_m) -> tuple:
    """What the tables of :func:`build` are made of (its inputs and this module's resolutions)."""
    return (path.start_pose, path.segments, formation, cfg, float(lead_in), float(dubins_length),
            float(lead_out), None if drag_per_m is None else float(drag_per_m), GRID, MAX_CELLS, REFERENCE_STEP)


def forget() -> None:
    """Drop the tables that :func:`build` keeps in memory (e.g. before other processes run
    the jobs; they find large tables on disk: a write still going on is waited for)."""
    while _WRITING:
        _WRITING.pop().join()
    _LAST.clear()


def _disk_entry(key) -> FilePath:
    """Where the tables of ``key`` (``build``'s inputs) are kept on disk."""
    if not _CODE:
        here = FilePath(__file__).parent
        _CODE.append(disk.digest(*((here / f).read_bytes() for f in _SOURCES), np.__version__))
    # a Formation by its whole value (its repr abbreviates large offset arrays)
    parts = [(f.offsets.shape, f.offsets.tobytes(), f.names) if isinstance(f, Formation) else f for f in key]
    return disk.cache_dir() / "tables" / disk.digest(*parts, _CODE[0])


def _from_disk(entry: FilePath, path, formation, profile, cfg) -> References | None:
    """The tables kept in ``entry``, or None (absent; unreadable: warned, made again)."""
    if not (entry / disk.META).exists():
        return None
    try:
        return References.from_arrays(path, formation, profile, cfg, *disk.load(entry))
    except (OSError, ValueError, KeyError, TypeError) as exc:
        warnings.warn(f"hoverform: reference tables {entry} unreadable ({type(exc).__name__}: {exc}); "
                      f"making them again", RuntimeWarning, stacklevel=3)
        shutil.rmtree(entry, ignore_errors=True)
        return None


def _to_disk(refs: References, entry: FilePath) -> None:
    """Keep ``refs`` in ``entry`` (then at most DISK_BYTES of tables); a failure only warns."""
    try:
        disk.save(entry, *refs.to_arrays())
        disk.prune(entry.parent, DISK_BYTES, keep=entry)
    except OSError as exc:
        warnings.warn(f"hoverform: could not keep the reference tables on disk ({exc})", RuntimeWarning,
                      stacklevel=3)


def _profile(path: Path, formation: Formation, cfg: ReferenceConfig, *, lead_in: float,
             dubins_length: float, lead_out: float, drag_per_m: float | None = None) -> tuple[Profile, np.ndarray]:
    """V_c's speed profile and the approximation's knots on V_c's arc length (its switch points)."""
    s_start = formation.extent_behind + 0.02
    if s_start >= lead_in:
        raise ArgumentError("lead_in", lead_in,
                          f"must exceed the formation's extent behind V_c ({formation.extent_behind:.3g} m)")
    s_end = lead_in + dubins_length + lead_out
    k_max = float(np.abs(path.curvature(np.linspace(0.0, path.length, 4001))).max())
    ratio = max(1.0, float(np.max([slot_speed_ratio(k, *formation.offsets.T) for k in (-k_max, k_max)])))
    L = brake_length(cfg, drag_per_m, ratio)
    s_brake = max(lead_in + 0.5 * dubins_length, min(lead_in + dubins_length, s_end - L))
    prof = Profile(s_start=s_start, s_cruise=lead_in, s_brake=s_brake,
                   s_end=s_end, u_ref=cfg.u_ref, u_start=cfg.start_speed,
                   dips=kink_dips(path, formation, cfg, drag_per_m, (s_start, s_end)))
    sw = path.switch_points
    return prof, sw[(sw > 0) & (sw < prof.s_end + 1e-9)]
