"""A planar path of straights and arcs, parametrised by arc length s (m).

Frames: positions and headings are inertial (x, y in m, heading in rad); path
coordinates (s, d) are arc length along the path and signed lateral offset,
positive to the left, p = f(s) + d n(s) with the unit left normal
n(s) = (-sin psi_r(s), cos psi_r(s)).

Boundary convention: at a segment boundary, ``curvature(s)`` is that of the
segment starting there; at s = length, that of the last segment. Heading is
continuous (unwrapped), so the boundary side does not matter for it.

Projection tolerance: ``tol = TOL * max(1, length)`` m. Distances within tol
are ties; a point within tol of the centre of the arc it projects to has no
unique projection; a point more than tol behind the start (ahead of the end)
is outside the path's domain.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass

import numpy as np

from .dubins import FEW, DubinsPath, Segment, advance, advance1
from .checks import check_pose, check_real
from .errors import ArgumentError, PathDomainError

TOL = 1e-9
"""Relative tolerance of the projection (times max(1, path length), in m)."""
TIE_PROBES = 9
"""Points probed between two equally near candidates to tell one minimum from two."""
FOOT_MARGIN = 1e-6
"""m (plus 10 tol): how far inside its window a foot point must lie to be the windowed answer
without a search (``Path._feet``)."""
FOOT_CENTRE = 0.01
"""Points nearer an arc's centre than this fraction of its radius are searched (``Path._feet``)."""
NEAREST_BLOCK = 16
"""Consecutive points of a whole-path search whose nearest segment is found at once where it can be
(``Path._nearest_segments``)."""

OK, BEFORE_START, AFTER_END, NOT_UNIQUE = 0, 1, 2, 3
STATUS_REASON = {BEFORE_START: "before_start", AFTER_END: "after_end", NOT_UNIQUE: "not_unique"}


@dataclass(frozen=True)
class Projection:
    """Path coordinates of n points: ``s`` (m), ``d`` (m, left positive) and
    ``status`` (OK, BEFORE_START, AFTER_END, NOT_UNIQUE); arrays of shape (n,).
    Where status is not OK, (s, d) is the nearest path point found and its
    offset, not path coordinates: p = f(s) + d n(s) holds only where OK.
    ``psi`` is the path's heading psi_r(s) at s (rad, as ``Path.heading``), which
    the search has in hand."""

    s: np.ndarray
    d: np.ndarray
    status: np.ndarray
    psi: np.ndarray

    @property
    def ok(self) -> np.ndarray:
        """True where (s, d) are the point's unique path coordinates."""
        return self.status == OK


def _tidy(segments) -> tuple[Segment, ...]:
    """Drop zero-length segments and merge neighbours of equal curvature."""
    tidy: list[Segment] = []
    for seg in segments:
        if not isinstance(seg, Segment):
            raise ArgumentError("segments", seg, "must be a Segment")
        if seg.length == 0.0:
            continue
        if tidy and tidy[-1].curvature == seg.curvature:
            seg = Segment(seg.kind, tidy.pop().length + seg.length, seg.curvature)
        tidy.append(seg)
    if not tidy:
        raise ArgumentError("segments", tuple(segments), "need at least one segment of positive length")
    return tuple(tidy)


class Path:
    """A path from ``start_pose`` (x, y, heading; inertial, m and rad) through
    ``segments``; zero-length segments are dropped and neighbouring segments of
    equal curvature merged."""

    def __init__(self, start_pose, segments):
        self.start_pose = check_pose("start_pose", start_pose)
        self.segments = _tidy(segments)
        self._kappa = np.array([seg.curvature for seg in self.segments])
        self._kappa.flags.writeable = False
        self._lengths = np.array([seg.length for seg in self.segments])
        self.switch_points = np.concatenate(([0.0], np.cumsum(self._lengths)))
        self.switch_points.flags.writeable = False
        self.length = float(self.switch_points[-1])
        self.tol = TOL * max(1.0, self.length)
        self._foot_margin = FOOT_MARGIN + 10.0 * self.tol   # m: how far inside its window a foot must lie
        poses = [self.start_pose]
        for seg in self.segments[:-1]:
            poses.append(tuple(float(v) for v in advance(*poses[-1], seg.curvature, seg.length)))
        self._x0, self._y0, self._psi0 = (np.array(c) for c in zip(*poses))
        self._x1, self._y1, _ = advance(self._x0, self._y0, self._psi0, self._kappa, self._lengths)   # segment ends
        # the same as floats, for the search of a few points (``_search_few``)
        self._segment_floats = [tuple(float(v[i]) for v in (self.switch_points, self._lengths, self._kappa,
                                                            self._x0, self._y0, self._psi0))
                                for i in range(len(self._kappa))]
        self._switch_inner = [float(v) for v in self.switch_points[1:-1]]
        # per segment, the constants of its foot point (``_feet``): one row per quantity
        self._foot_rows = [_foot_constants(*seg) for seg in self._segment_floats]
        self._foot_table = np.array(self._foot_rows).T.copy()
        self._segment_ends = [(float(x), float(y)) for x, y in zip(self._x1, self._y1)]

    @classmethod
    def from_dubins(cls, dubins: DubinsPath, lead_in: float, lead_out: float) -> "Path":
        """The modified path (spec 3.2): ``lead_in`` m of straight ending at the
        Dubins start, the Dubins segments, ``lead_out`` m of straight after the goal."""
        lead_in = check_real("lead_in", lead_in, nonneg=True)
        lead_out = check_real("lead_out", lead_out, nonneg=True)
        x, y, psi = dubins.start
        start = (x - lead_in * math.cos(psi), y - lead_in * math.sin(psi), psi)
        segments = (Segment("S", lead_in, 0.0), *dubins.segments, Segment("S", lead_out, 0.0))
        return cls(start, segments)

    def __repr__(self) -> str:
        word = "".join(seg.kind for seg in self.segments)
        return f"Path({word}, length={self.length:.6g} m, start_pose={self.start_pose})"

    # --- evaluation -----------------------------------------------------

    def _locate(self, s):
        """Checked s as an array and the index of the segment holding each s."""
        s_arr = np.asarray(s, dtype=float)
        if not np.all((s_arr >= 0.0) & (s_arr <= self.length)):
            raise ValueError(f"s={s!r} outside the path's arc length [0, {self.length}] m")
        idx = np.searchsorted(self.switch_points[1:-1], s_arr, side="right")
        return s_arr, idx

    def _eval(self, idx, t):
        """(x, y, heading) at local arc length t (m) of segment(s) idx."""
        return advance(self._x0[idx], self._y0[idx], self._psi0[idx], self._kappa[idx], t)

    def pose(self, s):
        """(x, y, psi) at arc length s (m); psi is continuous (unwrapped), rad."""
        s_arr, idx = self._locate(s)
        return self._eval(idx, s_arr - self.switch_points[idx])

    def position(self, s) -> np.ndarray:
        """Inertial position f(s), shape s.shape + (2,), m."""
        x, y, _ = self.pose(s)
        return np.stack([x, y], axis=-1)

    def heading(self, s):
        """Path heading psi_r(s) in rad, continuous along the path (not wrapped)."""
        return self.pose(s)[2]

    def curvature(self, s, side: str = "right"):
        """Signed curvature kappa(s) in 1/m (> 0 turning left); at a switch point the
        value of the segment after it (``side="right"``) or before it (``"left"``)."""
        return self._kappa[self.segment_index(s, side)]

    def segment_index(self, s, side: str = "right"):
        """Index of the segment holding arc length s (m); at a switch point the segment after
        it (``side="right"``) or before it (``"left"``)."""
        s_arr = self._locate(s)[0]
        return np.searchsorted(self.switch_points[1:-1], s_arr, side=side)

    @property
    def segment_curvatures(self) -> np.ndarray:
        """Signed curvature (1/m) of each segment, in order (read-only)."""
        return self._kappa

    def normal(self, s) -> np.ndarray:
        """Unit left normal n(s) = (-sin psi, cos psi), shape s.shape + (2,)."""
        psi = self.heading(s)
        return np.stack([-np.sin(psi), np.cos(psi)], axis=-1)

    def to_world(self, s, d) -> np.ndarray:
        """Inertial position f(s) + d n(s) of path coordinates (s, d), shape (..., 2), m."""
        x, y, psi = self.pose(s)
        d = np.asarray(d, dtype=float)
        return np.stack([x - d * np.sin(psi), y + d * np.cos(psi)], axis=-1)

    def sample(self, n: int) -> np.ndarray:
        """n >= 2 evenly spaced positions from start to end, shape (n, 2), m."""
        if int(n) < 2:
            raise ValueError(f"n={n!r}: need at least 2 samples")
        return self.position(np.linspace(0.0, self.length, int(n)))

    def extended(self, extra: float) -> "Path":
        """A new path with ``extra`` m of straight appended after the end."""
        extra = check_real("extra", extra, nonneg=True)
        return Path(self.start_pose, (*self.segments, Segment("S", extra, 0.0)))

    # --- projection -----------------------------------------------------

    def _candidates(self, p, lo_s, hi_s):
        """Nearest-point candidates of points p (2, n: x and y rows) on every segment
        restricted to [lo_s, hi_s] (n,), as arrays (m, n), one row per candidate: arc length s,
        distance, slip (|along-track offset| of p from the candidate, 0 at a
        true foot point) and at_centre (p at the centre of the candidate's arc)."""
        s0s, lengths = self.switch_points[:-1], self._lengths
        empties = (lo_s[:, None] - s0s > lengths) | (hi_s[:, None] - s0s < 0.0)     # (n, segments)
        # a segment no point searches (windowed tracking) gives no candidate; one is kept if all are
        searched = np.flatnonzero(~empties.all(axis=0)) if not empties.all() else np.arange(1)
        ts, centres, seg = [], [], []      # per candidate: local arc length, at_centre, segment
        for i in searched:
            t, c = self._segment_candidates(i, p, lo_s, hi_s)
            ts += t
            centres += c
            seg += [i] * len(t)
        seg = np.array(seg)[:, None]
        empty = empties.T[seg[:, 0]]                 # (m, n): one row per candidate
        s, dist, slip = self._measure(p, seg, np.stack(ts), empty)
        return s, dist, slip, np.stack(centres) & ~empty

    def _candidates_whole(self, p, dist):
        """``_candidates`` on the whole path, computed only where a nearest point can be: for
        each point, on the segments within 2 tol of its nearest (dist: ``_segment_distances(p)``). The
        other candidates are left out: none of them is within tol of the nearest, so ``_search``
        picks the same one, bit for bit, as from every candidate. Each point's candidates keep
        their order (segment, then row) at the top of its column; the rows below are empty."""
        n = p.shape[1]
        kept = dist <= dist.min(axis=0) + 2.0 * self.tol       # (segments, n): dist, ``_segment_distances``
        # [0, length] for every point: a segment's end candidates are the same for all of them
        lo_s, hi_s = np.zeros(1), np.full(1, self.length)
        found, row = [], np.zeros(n, int)       # each point's candidates fill its column from the top
        for i in np.flatnonzero(kept.any(axis=1)):
            at = np.flatnonzero(kept[i])
            q = p[:, at]
            t, c = self._segment_candidates(i, q, lo_s, hi_s)
            for r in range(len(t)):
                found.append((row[at] * n + at, *(v[0] for v in self._measure(q, i, t[r][None, :], False)), c[r]))
                row[at] += 1
        m = int(row.max())     # rows below a column's candidates: none (distance inf)
        out = np.zeros((m, n)), np.full((m, n), np.inf), np.full((m, n), np.inf), np.zeros((m, n), bool)
        for flat, *values in found:
            for table, v in zip(out, values):
                table.ravel()[flat] = v
        return out

    def _segment_candidates(self, i, p, lo_s, hi_s):
        """Candidate local arc lengths on segment i of points p (2, n) within [lo_s, hi_s] (n,) or
        (1,) (a list of rows (n,) or (1,), NaN where a point has none) and their at_centre rows (n,)."""
        s0, length, kappa = self.switch_points[i], self._lengths[i], self._kappa[i]
        lo = np.minimum(np.maximum(lo_s - s0, 0.0), length)
        hi = np.minimum(np.maximum(hi_s - s0, 0.0), length)
        x0, y0, psi0 = self._x0[i], self._y0[i], self._psi0[i]
        if kappa == 0.0:
            along = (p[0] - x0) * math.cos(psi0) + (p[1] - y0) * math.sin(psi0)
            return [np.minimum(np.maximum(along, lo), hi)], [np.zeros(p.shape[1], bool)]
        return _arc_candidates(p, x0, y0, psi0, kappa, lo, hi, self.tol)

    def _measure(self, p, seg, t, empty):
        """Arc length s, distance to p (2, n) and slip of candidates at local arc length t (m, n or 1) on
        segment(s) seg (an index, or one per row (m, 1)); NaN t (no candidate) and ``empty``
        rows get distance inf."""
        missing = np.isnan(t)                        # a candidate outside [lo, hi] (t is never inf)
        t = np.where(missing, 0.0, t)
        x, y, psi = advance(self._x0[seg], self._y0[seg], self._psi0[seg], self._kappa[seg], t)
        ex, ey = p[0] - x, p[1] - y
        return (np.minimum(self.switch_points[seg] + t, self.length),
                np.where(missing | empty, np.inf, np.hypot(ex, ey)), np.abs(ex * np.cos(psi) + ey * np.sin(psi)))

    def _segment_distances(self, p):
        """Distance (m) from each point p (2, n) to each whole segment, shape (segments, n),
        without trigonometry: straights by the clamped foot point; arcs by the circle where p
        lies within the arc's sweep about its centre, else by the nearer end."""
        out = np.empty((len(self._kappa), p.shape[1]))
        px, py = p
        for i, kappa in enumerate(self._kappa):
            x0, y0, psi0, length = self._x0[i], self._y0[i], self._psi0[i], self._lengths[i]
            if kappa == 0.0:
                c, s = math.cos(psi0), math.sin(psi0)
                ex, ey = px - x0, py - y0
                t = np.minimum(np.maximum(ex * c + ey * s, 0.0), length)
                out[i] = _norm(ex - t * c, ey - t * s)
                continue
            x1, y1 = self._x1[i], self._y1[i]
            cx, cy = x0 - math.sin(psi0) / kappa, y0 + math.cos(psi0) / kappa
            vx, vy = px - cx, py - cy
            sign, sweep = math.copysign(1.0, kappa), abs(kappa) * length
            past_start = sign * ((x0 - cx) * vy - (y0 - cy) * vx) >= 0.0    # p's angle is at or past the start's
            before_end = sign * (vx * (y1 - cy) - vy * (x1 - cx)) >= 0.0    # ... and at or before the end's
            inside = (sweep >= 2.0 * math.pi or (past_start & before_end if sweep <= math.pi
                                                  else past_start | before_end))
            out[i] = np.where(inside, np.abs(_norm(vx, vy) - 1.0 / abs(kappa)),
                              np.minimum(_norm(px - x0, py - y0), _norm(px - x1, py - y1)))
        return out

    def _distance_rises(self, p, s_a, s_b, level):
        """True where the distance to p exceeds ``level`` somewhere strictly
        between arc lengths s_a and s_b (two separate nearest points, not one)."""
        frac = np.linspace(0.0, 1.0, TIE_PROBES + 2)[1:-1]
        probes = s_a[:, None] + (s_b - s_a)[:, None] * frac[None, :]
        xy = self.position(np.clip(probes, 0.0, self.length))
        dist = np.hypot(xy[..., 0] - p[:, None, 0], xy[..., 1] - p[:, None, 1])
        return np.max(dist, axis=1) > level

    def _search(self, p, lo_s, hi_s) -> Projection:
        """Nearest point of each p on the path restricted to [lo_s, hi_s].

        Of the candidates within tol of the nearest distance, the one with the
        least slip is kept (near a switch point a clamped end of one segment
        and the foot point on the next are equally near; the foot is right).
        Two near candidates are two nearest points (NOT_UNIQUE) only if the
        distance rises by more than tol between them. On the whole path, a point
        nearest to one segment's inside is given its foot there (``_whole_feet``).
        """
        xy = np.ascontiguousarray(p.T)       # x and y rows: NumPy's fast loops want contiguous operands
        n = len(p)
        if not (np.all(lo_s <= 0.0) and np.all(hi_s >= self.length)):
            s, dist, status = self._choose(p, *self._candidates(xy, lo_s, hi_s))
            return self._coords(p, xy, s, dist, status)
        s, d, psi = self._whole_feet(xy, *self._nearest_segments(xy))
        rest = np.flatnonzero(np.isnan(s))      # not one segment's foot: the candidates
        if rest.size == n:
            s, dist, status = self._choose(p, *self._candidates_whole(xy, self._segment_distances(xy)))
            return self._coords(p, xy, s, dist, status)
        status = np.full(n, OK)                 # a foot lies inside its segment: neither end's status
        if rest.size:
            q = np.ascontiguousarray(xy[:, rest])
            chosen = self._choose(p[rest], *self._candidates_whole(q, self._segment_distances(q)))
            found = self._coords(p[rest], q, *chosen)
            s[rest], d[rest], status[rest], psi[rest] = found.s, found.d, found.status, found.psi
        return Projection(s, d, status, psi)

    def _coords(self, p, xy, s, dist, status) -> Projection:
        """The projection of points p (n, 2) (xy: their x and y rows) at their chosen arc lengths s:
        d and psi from the pose at s; BEFORE_START and AFTER_END where they lie beyond an end."""
        x, y, psi = self.pose(s)
        ex, ey = xy[0] - x, xy[1] - y
        cos, sin = np.cos(psi), np.sin(psi)
        along = ex * cos + ey * sin
        status[(s <= self.tol) & (along < -self.tol)] = BEFORE_START
        status[(s >= self.length - self.tol) & (along > self.tol)] = AFTER_END
        d = -ex * sin + ey * cos
        return Projection(s, np.where(np.isfinite(dist), d, np.nan), status, psi)

    def _choose(self, p, s_all, dist_all, slip_all, centre_all):
        """(s, distance, status OK or NOT_UNIQUE) of points p (n, 2) from their candidates (m, n)."""
        dist = np.min(dist_all, axis=0)
        near = dist_all <= dist + self.tol
        best = np.argmin(np.where(near, slip_all, np.inf), axis=0)
        s = s_all[best, np.arange(len(p))]
        status = np.full(len(p), OK)
        status[np.any(near & centre_all, axis=0)] = NOT_UNIQUE
        far_apart = near & (np.abs(s_all - s) > self.tol)
        for j in np.flatnonzero(far_apart.any(axis=1)):   # candidates that are a second near point
            check = np.flatnonzero(far_apart[j] & (status == OK))
            if check.size:
                rises = self._distance_rises(p[check], s[check], s_all[j, check], dist[check] + self.tol)
                status[check[rises]] = NOT_UNIQUE
        return s, dist, status

    def _nearest(self, seg_dist) -> tuple[np.ndarray, np.ndarray]:
        """(index of the nearest segment, whether every other one is more than 2 tol farther) of
        points from their distances to every segment (``_segment_distances``, (segments, n))."""
        best, nearest = seg_dist[0].copy(), np.zeros(seg_dist.shape[1], np.intp)   # np.argmin over axis 0,
        for i in range(1, len(seg_dist)):                              # row by row: a strided reduction is 5x slower
            nearest[seg_dist[i] < best] = i
            np.minimum(best, seg_dist[i], out=best)
        return nearest, (seg_dist <= best + 2.0 * self.tol).sum(axis=0) == 1

    def _nearest_segments(self, xy) -> tuple[np.ndarray, np.ndarray]:
        """``_nearest`` of points xy (2, n), the same arrays, with the distances to every segment
        computed at only the first point of each NEAREST_BLOCK consecutive points where that
        suffices: a distance to a segment moves by at most as far as the point does, so if all the
        block's points lie within r of its first, and the first's nearest segment is nearer than
        every other by more than 2 r + 4 tol, that segment is nearest, and alone, at all of them
        (the points of a swept reference, in order: most blocks). The other blocks: every distance."""
        n, m = xy.shape[1], NEAREST_BLOCK
        if len(self._kappa) == 1:
            return np.zeros(n, np.intp), np.ones(n, bool)
        if n < 4 * m:
            return self._nearest(self._segment_distances(xy))
        first = np.ascontiguousarray(xy[:, ::m])                     # (2, blocks)
        blocks = first.shape[1]
        pad = np.repeat(first[:, -1:], blocks * m - n, axis=1)       # the last block filled with its first point
        block = np.concatenate((xy, pad), axis=1).reshape(2, blocks, m)
        dx, dy = block[0] - first[0][:, None], block[1] - first[1][:, None]
        r = np.sqrt((dx * dx + dy * dy).max(axis=1))
        dist = self._segment_distances(first)
        two = np.partition(dist, 1, axis=0)
        sure = two[1] - two[0] > 2.0 * r + 4.0 * self.tol
        nearest, one = np.repeat(np.argmin(dist, axis=0), m)[:n], np.repeat(sure, m)[:n]
        at = np.flatnonzero(~one)
        if at.size:
            nearest[at], one[at] = self._nearest(self._segment_distances(np.ascontiguousarray(xy[:, at])))
        return nearest, one

    def _whole_feet(self, xy, nearest, one) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The whole-path search's (s, d, psi) of points xy (2, n) nearest to one segment only
        (``one``: every other one more than 2 tol farther, so ``_candidates_whole`` keeps none of
        them; ``nearest``: that segment) at its foot there, FOOT_MARGIN (+ 10 tol) inside the
        segment, on a straight or an arc of at most a half turn, the point not within FOOT_CENTRE
        radii of the arc's centre; NaN elsewhere. There the segment's ends are the only other
        candidates, and the foot is chosen over them as in ``_feet``. The same arithmetic as the
        candidates' and the pose's: the same s, d and psi, bit for bit."""
        n = xy.shape[1]
        s, d, psi = np.full(n, np.nan), np.full(n, np.nan), np.full(n, np.nan)
        margin = self._foot_margin
        for i in range(len(self._kappa)):
            s0, length, kappa, x0, y0, psi0, cos0, sin0, cx, cy, phi0, sign, rho = self._foot_rows[i]
            if abs(kappa) * length > math.pi:
                continue
            at = np.flatnonzero(one & (nearest == i))
            if not at.size:
                continue
            px, py = xy[0, at], xy[1, at]
            if kappa == 0.0:
                t = (px - x0) * cos0 + (py - y0) * sin0
                foot = (t >= margin) & (t <= length - margin)
            else:
                rx, ry = px - cx, py - cy
                t = np.mod(sign * (np.arctan2(ry, rx) - phi0), 2.0 * math.pi) * rho    # from 0: lo + turn rho
                foot = (t >= margin) & (t <= length - margin) & (rx * rx + ry * ry > (FOOT_CENTRE * rho) ** 2)
            at, px, py = at[foot], px[foot], py[foot]
            s_i = np.minimum(self.switch_points[i] + t[foot], self.length)   # inside segment i: ``pose``'s
            x, y, psi_i = advance(x0, y0, psi0, kappa, s_i - s0)
            ex, ey = px - x, py - y
            s[at], d[at], psi[at] = s_i, -ex * np.sin(psi_i) + ey * np.cos(psi_i), psi_i
        return s, d, psi

    def _search_few(self, p, lo_s, hi_s) -> Projection:
        """``_search`` on windows for a few points (tracking a small formation), one point at a time
        in floats: NumPy's cost per call, not arithmetic, dominates there. The same candidates in
        the same order, the same choice and statuses, bit for bit (np.arctan2 and np.hypot kept:
        they differ from math's in the last bit)."""
        n = len(p)
        s, d, status, psi = np.empty(n), np.empty(n), np.full(n, OK), np.empty(n)
        for k in range(n):
            s[k], d[k], status[k], psi[k] = self._search_point(p[k], float(lo_s[k]), float(hi_s[k]))
        return Projection(s, d, status, psi)

    def _search_point(self, pk, lo_s: float, hi_s: float) -> tuple[float, float, int, float]:
        """(s, d, status, psi) of one point pk (2,) on the path restricted to [lo_s, hi_s] (``_search``)."""
        px, py = float(pk[0]), float(pk[1])
        tol, cands = self.tol, []     # (s, distance, slip, at_centre), in _candidates' order
        for s0, length, kappa, x0, y0, psi0 in self._segment_floats:
            if lo_s - s0 > length or hi_s - s0 < 0.0:
                continue           # the window misses the segment: its candidates are inf away
            lo, hi = min(max(lo_s - s0, 0.0), length), min(max(hi_s - s0, 0.0), length)
            if kappa == 0.0:
                along = (px - x0) * math.cos(psi0) + (py - y0) * math.sin(psi0)
                ts, centre = [min(max(along, lo), hi)], False
            else:
                rho, sign = 1.0 / abs(kappa), math.copysign(1.0, kappa)
                rx, ry = px - (x0 - math.sin(psi0) / kappa), py - (y0 + math.cos(psi0) / kappa)
                phi_lo = psi0 - sign * 0.5 * math.pi + kappa * lo
                first = lo + float(np.mod(sign * (np.arctan2(ry, rx) - phi_lo), 2.0 * math.pi)) * rho
                second = first + 2.0 * math.pi * rho
                ts = [t for t in (first, second) if t <= hi] + [lo, hi]
                centre = bool(np.hypot(rx, ry) <= tol) and hi > lo
            for t in ts:
                x, y, psi = advance1(x0, y0, psi0, kappa, t)
                ex, ey = px - x, py - y
                cands.append((min(s0 + t, self.length), float(np.hypot(ex, ey)),
                              abs(ex * math.cos(psi) + ey * math.sin(psi)), centre))
        if not cands:
            return 0.0, math.nan, OK, math.nan   # nothing in the window: searched again on the whole path
        dist = min(c[1] for c in cands)
        near = [c for c in cands if c[1] <= dist + tol]
        s = min(near, key=lambda c: c[2])[0]   # the least slip; the first of equals
        status = NOT_UNIQUE if any(c[3] for c in near) else OK
        for c in near:                         # a second near point (``_search``)
            if status == OK and abs(c[0] - s) > tol and self._distance_rises(
                    np.array([[px, py]]), np.array([s]), np.array([c[0]]), dist + tol)[0]:
                status = NOT_UNIQUE
        i = bisect.bisect_right(self._switch_inner, s)
        s0, _, kappa, x0, y0, psi0 = self._segment_floats[i]
        x, y, psi = advance1(x0, y0, psi0, kappa, s - s0)
        ex, ey = px - x, py - y
        cos, sin = math.cos(psi), math.sin(psi)
        along = ex * cos + ey * sin
        if s <= tol and along < -tol:
            status = BEFORE_START
        if s >= self.length - tol and along > tol:
            status = AFTER_END
        return s, (-ex * sin + ey * cos) if math.isfinite(dist) else math.nan, status, psi

    def project(self, xy, s_guess=None, window=None) -> Projection:
        """Path coordinates of points ``xy`` (n, 2) or (2,), inertial, m.

        Exact nearest point per segment (straights: clamped orthogonal
        projection; arcs: angle about the centre clamped to the sweep), nearest
        over segments. With ``s_guess`` (n,) and ``window`` (m) only
        [s_guess - window, s_guess + window] is searched and ambiguity is judged
        there; where the windowed answer lies on a window edge that is not a
        path end, the whole path is searched instead. Returns arrays of shape
        (n,) (shape () for a single point).
        """
        p = np.asarray(xy, dtype=float)
        single = p.ndim == 1
        if p.ndim < 2:
            p = p.reshape(1, -1)      # np.atleast_2d's
        if p.ndim != 2 or p.shape[1] != 2:
            raise ValueError(f"xy of shape {np.shape(xy)}: expected (n, 2) or (2,)")
        if not np.isfinite(p).all():
            raise ValueError("xy contains NaN or inf")
        n = len(p)
        if (s_guess is None) != (window is None):
            raise ValueError("give both s_guess and window, or neither")
        if window is None:
            result = self._search(p, np.zeros(n), np.full(n, self.length))
        else:
            result = self._windowed(p, s_guess, window)
        if single:
            return Projection(result.s[0], result.d[0], result.status[0], result.psi[0])
        return result

    def project_swept(self, xy, sigma, offsets) -> Projection:
        """``project`` of points swept rigidly along the path: xy (m, n, 2), inertial, the points
        f(sigma) + Rot(psi_r(sigma)) r of each offset r of ``offsets`` (m, 2; m ahead and left) at
        the arc lengths ``sigma`` (n,); arrays (m, n).

        Where a point's nearest segment (``_nearest_segments``) is the one its sigma lies on, and
        its foot lies inside it as ``_whole_feet`` asks, the foot is in closed form: on a straight
        s = sigma + a and d = b; on an arc of curvature kappa, with u = |kappa| a and v = 1 - kappa b,
        s = sigma + atan2(u, v) / |kappa| and d = (1 - hypot(u, v)) / kappa, the same all along
        the arc. Elsewhere (near switch points, mostly) the whole-path search. The same values as
        ``project`` to rounding, not bit for bit: no trigonometry per point."""
        m, n = len(offsets), len(sigma)
        flat = np.ascontiguousarray(np.reshape(xy, (-1, 2)).T)          # x and y rows
        nearest, one = self._nearest_segments(flat)
        seg = np.searchsorted(self.switch_points[1:-1], sigma, side="right")    # sigma's segment
        shift, d_form, formed = self._swept_feet(np.asarray(offsets, float))   # (m, segments) each
        s0, length = self.switch_points[seg], self._lengths[seg]
        s = sigma + shift[:, seg]
        t = s - s0
        margin = self._foot_margin
        closed = (one.reshape(m, n) & (nearest.reshape(m, n) == seg) & formed[:, seg]
                  & (t >= margin) & (t <= length - margin))
        d = d_form[:, seg]
        psi = self._psi0[seg] + self._kappa[seg] * t
        status = np.full((m, n), OK)
        open_ = ~closed
        rest = np.flatnonzero(open_)        # in C order, as flat's columns and boolean indexing
        if rest.size:
            found = self._search(flat[:, rest].T, np.zeros(rest.size), np.full(rest.size, self.length))
            for mine, theirs in zip((s, d, status, psi), (found.s, found.d, found.status, found.psi)):
                mine[open_] = theirs
        return Projection(s, d, status, psi)

    def _swept_feet(self, offsets):
        """(arc-length shift, d, closed form holds) of each offset (m, 2) on each segment, (m, segments):
        ``project_swept``'s feet; on arcs of at most a half turn, the point not within FOOT_CENTRE
        radii of the centre nor beyond it (1 - kappa b > 0)."""
        a, b = offsets[:, :1], offsets[:, 1:]
        kappa = self._kappa[None, :]
        arc = kappa != 0.0
        k_abs = np.where(arc, np.abs(kappa), 1.0)
        u, v = k_abs * a, 1.0 - kappa * b
        r = np.hypot(u, v)
        shift = np.where(arc, np.arctan2(u, v) / k_abs, a)
        d = np.where(arc, (1.0 - r) / np.where(arc, kappa, 1.0), b)
        formed = ~arc | ((v > 0.0) & (r > FOOT_CENTRE) & (np.abs(kappa) * self._lengths <= math.pi))
        return shift, d, formed

    def _windowed(self, p, s_guess, window) -> Projection:
        """Search [s_guess - window, s_guess + window]: by the foot point where that is the answer
        (``_feet``), else by the search; points whose searched answer is on a window edge inside
        the path are searched again on the whole path."""
        n = len(p)
        g = (s_guess if isinstance(s_guess, np.ndarray) and s_guess.shape == (n,) and s_guess.dtype == float
             else np.broadcast_to(np.asarray(s_guess, dtype=float), (n,)))
        w = float(window)
        few = 0 < n <= FEW      # point by point in floats: NumPy's cost per call, not arithmetic, dominates there
        guess = g.tolist() if few else g
        if not (all(map(math.isfinite, guess)) if few else np.isfinite(g).all()):
            raise ValueError(f"s_guess={s_guess!r} must be finite")
        if not (math.isfinite(w) and w > 0.0):
            raise ValueError(f"window={window!r} must be finite and > 0 (m)")
        if few:
            found = [self._foot_point(x, y, c - w, c + w) for (x, y), c in zip(p.tolist(), guess)]
            cols = np.array([f or (0.0, 0.0, NOT_UNIQUE, 0.0) for f in found]).T       # s, d, status, psi
            feet = Projection(cols[0], cols[1], cols[2].astype(int), cols[3])
            if None not in found:
                return feet
            rest = np.array([k for k, f in enumerate(found) if f is None])
        else:
            feet = self._feet(np.ascontiguousarray(p.T), g - w, g + w)
            rest = np.flatnonzero(feet.status != OK)     # not a foot point: searched
        if rest.size == 0:
            return feet
        searched = self._searched_windows(p[rest], g[rest] - w, g[rest] + w)
        if rest.size == n:
            return searched
        s, d, status, psi = feet.s.copy(), feet.d.copy(), feet.status.copy(), feet.psi.copy()
        s[rest], d[rest], status[rest], psi[rest] = searched.s, searched.d, searched.status, searched.psi
        return Projection(s, d, status, psi)

    def _searched_windows(self, p, lo, hi) -> Projection:
        """The search on windows [lo, hi]; answers on a window edge inside the path, and windows
        that hold nothing, searched again on the whole path."""
        result = self._search_few(p, lo, hi) if len(p) <= FEW else self._search(p, lo, hi)
        s = result.s
        on_edge = ((np.abs(s - lo) <= self.tol) & (lo > self.tol)) | (
            (np.abs(s - hi) <= self.tol) & (hi < self.length - self.tol)
        )
        redo = np.flatnonzero(on_edge | np.isnan(result.d))
        if redo.size == 0:
            return result
        wide = self._search(p[redo], np.zeros(redo.size), np.full(redo.size, self.length))
        s, d, status, psi = result.s.copy(), result.d.copy(), result.status.copy(), result.psi.copy()
        s[redo], d[redo], status[redo], psi[redo] = wide.s, wide.d, wide.status, wide.psi
        return Projection(s, d, status, psi)

    def _feet(self, xy, lo_s, hi_s) -> Projection:
        """The windowed search's answer (status OK) for points xy (2, n) whose window [lo_s, hi_s]
        lies inside one segment, less than a half turn of an arc, and holds the point's foot on
        that segment's line or circle by more than FOOT_MARGIN (+ 10 tol) from its ends, the point
        not within FOOT_CENTRE radii of the arc's centre; elsewhere status NOT_UNIQUE (not decided here).

        There the foot is the search's answer: the window's two ends are its only other candidates,
        farther (or tied within tol, and then the foot has the least slip: an end's is at least
        FOOT_CENTRE FOOT_MARGIN, the foot's is rounding), and the distance rises monotonically
        from the foot to them (no second nearest point). The foot's arc length and
        the path coordinates at it are computed as the search computes them, so the answer is the
        same bit for bit, with no search: no candidates, no choice among them."""
        inner = self.switch_points[1:-1]
        seg = np.searchsorted(inner, lo_s, side="right")
        one = seg == np.searchsorted(inner, hi_s, side="right")
        s0, length, kappa, x0, y0, psi0, cos0, sin0, cx, cy, phi0, sign, rho = self._foot_table.take(seg, axis=1)
        lo = np.minimum(np.maximum(lo_s - s0, 0.0), length)     # as ``_segment_candidates``
        hi = np.minimum(np.maximum(hi_s - s0, 0.0), length)
        px, py = xy
        straight = kappa == 0.0
        rx, ry = px - cx, py - cy          # about the arc's centre (0 on a straight: not used)
        turn = np.mod(sign * (np.arctan2(ry, rx) - (phi0 + kappa * lo)), 2.0 * math.pi)   # as ``_arc_candidates``
        t = np.where(straight, (px - x0) * cos0 + (py - y0) * sin0, lo + turn * rho)
        margin = self._foot_margin
        foot = (one & (t - lo >= margin) & (hi - t >= margin) & (np.abs(kappa) * (hi - lo) <= math.pi)
                & (straight | (rx * rx + ry * ry > (FOOT_CENTRE * rho) ** 2)))
        t = np.where(foot, t, 0.0)
        s = np.minimum(s0 + t, self.length)         # as ``_measure``; then the pose at s, as ``pose``
        x, y, psi = advance(x0, y0, psi0, kappa, s - s0)
        ex, ey = px - x, py - y
        d = -ex * np.sin(psi) + ey * np.cos(psi)
        return Projection(s, d, np.where(foot, OK, NOT_UNIQUE), psi)

    def _foot_point(self, px: float, py: float, lo_s: float, hi_s: float) -> tuple[float, float, int, float] | None:
        """``_feet`` of one point in floats, (s, d, OK, psi) the same bit for bit, or None; the
        window may also reach into other segments here, if each of them lies farther from the point
        than 2 tol beyond the foot (``_distance_to_segment``): their candidates are not near."""
        j = bisect.bisect_right(self._switch_inner, 0.5 * (lo_s + hi_s))    # the window centre's segment
        s0, length, kappa, x0, y0, psi0, cos0, sin0, cx, cy, phi0, sign, rho = self._foot_rows[j]
        lo, hi = min(max(lo_s - s0, 0.0), length), min(max(hi_s - s0, 0.0), length)
        if kappa == 0.0:
            t = (px - x0) * cos0 + (py - y0) * sin0
            gap = abs((py - y0) * cos0 - (px - x0) * sin0)
        else:
            rx, ry = px - cx, py - cy
            r2 = rx * rx + ry * ry
            if abs(kappa) * (hi - lo) > math.pi or r2 <= (FOOT_CENTRE * rho) ** 2:
                return None
            t = lo + (sign * (math.atan2(ry, rx) - (phi0 + kappa * lo))) % (2.0 * math.pi) * rho    # np.mod's, np.arctan2's bits
            gap = abs(math.sqrt(r2) - rho)
        margin = self._foot_margin
        if t - lo < margin or hi - t < margin:
            return None
        for i in range(bisect.bisect_right(self._switch_inner, lo_s), bisect.bisect_right(self._switch_inner, hi_s) + 1):
            if i != j and self._distance_to_segment(i, px, py) <= gap + 2.0 * self.tol:
                return None
        s = min(s0 + t, self.length)
        x, y, psi = advance1(x0, y0, psi0, kappa, s - s0)
        ex, ey = px - x, py - y
        return s, -ex * math.sin(psi) + ey * math.cos(psi), OK, psi

    def _distance_to_segment(self, i: int, px: float, py: float) -> float:
        """``_segment_distances`` of one point and segment i, in floats (m)."""
        _, length, kappa, x0, y0, _, c, s, cx, cy, _, sign, rho = self._foot_rows[i]
        if kappa == 0.0:
            ex, ey = px - x0, py - y0
            t = min(max(ex * c + ey * s, 0.0), length)
            return math.hypot(ex - t * c, ey - t * s)
        x1, y1 = self._segment_ends[i]
        vx, vy = px - cx, py - cy
        sweep = abs(kappa) * length
        past_start = sign * ((x0 - cx) * vy - (y0 - cy) * vx) >= 0.0
        before_end = sign * (vx * (y1 - cy) - vy * (x1 - cx)) >= 0.0
        inside = sweep >= 2.0 * math.pi or ((past_start and before_end) if sweep <= math.pi
                                            else (past_start or before_end))
        if inside:
            return abs(math.hypot(vx, vy) - rho)
        return min(math.hypot(px - x0, py - y0), math.hypot(px - x1, py - y1))

    def to_path_coords(self, x: float, y: float, s_guess=None, window=None) -> tuple[float, float]:
        """(s, d) in m of the inertial point (x, y) (scalars; optional scalar
        s_guess and window as in ``project``); raises PathDomainError (reason
        before_start, after_end or not_unique) when there is none."""
        guess = None if s_guess is None else np.array([float(s_guess)])
        proj = self.project(np.array([[x, y]], dtype=float), guess, window)
        code = int(proj.status[0])
        if code != OK:
            raise PathDomainError(STATUS_REASON[code], (x, y), f"path of length {self.length:.6g} m")
        return float(proj.s[0]), float(proj.d[0])


def _foot_constants(s0, length, kappa, x0, y0, psi0) -> tuple[float, ...]:
    """One segment's row of ``Path._foot_table``: (s0, length, kappa, x0, y0, psi0, cos psi0,
    sin psi0, and for an arc its centre cx, cy, the centre angle at its start less pi/2 turned,
    the turn's sign and radius; 0 for those on a straight), computed as the search computes them."""
    if kappa == 0.0:
        return s0, length, kappa, x0, y0, psi0, math.cos(psi0), math.sin(psi0), 0.0, 0.0, 0.0, 0.0, 0.0
    sign = math.copysign(1.0, kappa)
    return (s0, length, kappa, x0, y0, psi0, math.cos(psi0), math.sin(psi0), x0 - math.sin(psi0) / kappa,
            y0 + math.cos(psi0) / kappa, psi0 - sign * 0.5 * math.pi, sign, 1.0 / abs(kappa))


def _norm(x, y):
    """sqrt(x^2 + y^2): hypot's speed is that of a scalar loop; no overflow at path scales."""
    return np.sqrt(x * x + y * y)


def _arc_candidates(p, x0, y0, psi0, kappa, lo, hi, tol):
    """Candidate local arc lengths on one arc for points p (2, n), within [lo, hi]:
    the first point at the angle of p about the centre (NaN if outside), a
    second one a full turn later (NaN if outside), and both ends; with the
    flag of points within tol of the arc's centre (every arc point equally near).
    A first or second candidate that no point has (a second turn on an arc of less
    than one, or a short window) is left out: it would never be the nearest."""
    rho = 1.0 / abs(kappa)
    sign = math.copysign(1.0, kappa)
    cx, cy = x0 - math.sin(psi0) / kappa, y0 + math.cos(psi0) / kappa
    rx, ry = p[0] - cx, p[1] - cy
    phi_lo = psi0 - sign * 0.5 * math.pi + kappa * lo  # angle about the centre at lo
    turn = np.mod(sign * (np.arctan2(ry, rx) - phi_lo), 2.0 * math.pi)
    first = lo + turn * rho
    second = first + 2.0 * math.pi * rho
    at_centre = (np.hypot(rx, ry) <= tol) & (hi > lo)
    ts = [np.where(t <= hi, t, np.nan) for t in (first, second) if (t <= hi).any()] + [lo, hi]
    return ts, [at_centre] * len(ts)
