"""Dubins paths: shortest forward-only paths with a minimum turning radius.

Frame: inertial (x, y in m, heading in rad, counter-clockwise from the x axis).
A path is a word of three segments (L left turn, S straight, R right turn); the
six words LSL, RSR, LSR, RSL, LRL, RLR follow the normalised-distance formulas
of Shkel & Lumelsky (2001) / LaValle (2006, 15.3.1): with d = D/R the distance
of the goal in radii, alpha and beta the start and goal headings relative to
the start-goal line, each word gives its segment lengths (t, p, q) in radii
(radians for turns).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .checks import check_pose, check_real
from .errors import ArgumentError

TWO_PI = 2.0 * math.pi
_EPS = float(np.finfo(float).eps)   # numpy.sinc's stand-in for 0
WORDS = ("LSL", "RSR", "LSR", "RSL", "LRL", "RLR")
ANGLE_SNAP = 1e-10
"""rad: a turn within this of 0 or 2 pi (rounding) is a zero turn."""
TIE_TOL = 1e-12
"""Relative length difference below which two words are equally short."""
SAME_POSE_TOL = 1e-12
"""m and rad: start and goal closer than this are the same pose."""


@dataclass(frozen=True)
class Segment:
    """One piece of a path: ``kind`` 'L', 'S' or 'R'; ``length`` in m;
    ``curvature`` signed in 1/m (+1/R left, -1/R right, 0 straight)."""

    kind: str
    length: float
    curvature: float

    def __post_init__(self):
        if self.kind not in ("L", "S", "R"):
            raise ArgumentError("kind", self.kind, "must be 'L', 'S' or 'R'")
        if not (math.isfinite(self.length) and self.length >= 0.0):
            raise ArgumentError("length", self.length, "must be finite and >= 0")
        k = self.curvature
        sign_ok = {"L": k > 0.0, "S": k == 0.0, "R": k < 0.0}[self.kind]
        if not (math.isfinite(k) and sign_ok):
            raise ArgumentError("curvature", k, f"does not fit kind {self.kind!r}")


FEW = 16
"""Values up to which the geometry (a windowed projection's points, slot rotations, wrapped
angles) is computed point by point in floats: NumPy's cost per call, not arithmetic, dominates."""


def wrap_angle(a):
    """Angle(s) in rad wrapped to (-pi, pi]; a few (a 1-D array of up to FEW) in floats, np.mod's bits."""
    x = np.asarray(a, dtype=float)
    if x.ndim == 1 and len(x) <= FEW:
        return np.array([math.pi - (math.pi - v) % TWO_PI for v in x.tolist()])
    return math.pi - np.mod(math.pi - x, TWO_PI)


def _sinc(u):
    """sin(pi u) / (pi u), 1 at 0: numpy.sinc for float64, without its per-call dtype look-up."""
    x = math.pi * np.asanyarray(u, dtype=float)
    y = np.where(x, x, _EPS)
    return np.sin(y) / y


def advance(x, y, heading, curvature, length):
    """Pose (x, y, heading) after ``length`` m at constant ``curvature`` (1/m).

    Inertial frame; the heading is not wrapped. Exact for arcs and straights
    (chord form, no division by the curvature); broadcasts over arrays.
    """
    half_turn = 0.5 * curvature * length
    chord = length * _sinc(half_turn / math.pi)
    mid = heading + half_turn
    return x + chord * np.cos(mid), y + chord * np.sin(mid), heading + 2.0 * half_turn


def advance1(x: float, y: float, heading: float, curvature: float, length: float) -> tuple[float, float, float]:
    """``advance`` for one pose in floats (math, no NumPy call): the same result, bit for bit."""
    half_turn = 0.5 * curvature * length
    u = math.pi * (half_turn / math.pi)
    u = u if u else _EPS
    chord = length * (math.sin(u) / u)
    mid = heading + half_turn
    return x + chord * math.cos(mid), y + chord * math.sin(mid), heading + 2.0 * half_turn


def _mod2pi(a: float) -> float:
    """a in [0, 2 pi); values within ANGLE_SNAP of 2 pi become 0."""
    m = a % TWO_PI
    return 0.0 if m > TWO_PI - ANGLE_SNAP or m < ANGLE_SNAP else m


@dataclass(frozen=True)
class DubinsPath:
    """A Dubins path from ``start`` to ``goal`` (poses (x, y, heading), inertial
    frame, m and rad) with turning radius ``radius`` (m) and three segments."""

    start: tuple
    goal: tuple
    radius: float
    word: str
    segments: tuple

    @property
    def length(self) -> float:
        """Total arc length in m."""
        return float(sum(seg.length for seg in self.segments))

    def _segment_starts(self):
        poses, ends = [tuple(self.start)], [0.0]
        for seg in self.segments:
            poses.append(advance(*poses[-1], seg.curvature, seg.length))
            ends.append(ends[-1] + seg.length)
        return poses[:-1], np.array(ends)

    def sample(self, s):
        """Pose (x, y, heading) at arc length ``s`` in m (scalar or array).

        The heading is wrapped to (-pi, pi]. ``s`` outside [0, length] raises
        ValueError.
        """
        s_arr = np.asarray(s, dtype=float)
        total = self.length
        if not np.all((s_arr >= 0.0) & (s_arr <= total)):
            raise ValueError(f"s={s!r} outside the path's arc length [0, {total}] m")
        poses, ends = self._segment_starts()
        idx = np.clip(np.searchsorted(ends, s_arr, side="right") - 1, 0, len(self.segments) - 1)
        x0, y0, h0 = (np.array([p[i] for p in poses], dtype=float)[idx] for i in range(3))
        kappa = np.array([seg.curvature for seg in self.segments])[idx]
        x, y, h = advance(x0, y0, h0, kappa, s_arr - ends[idx])
        h = wrap_angle(h)
        if s_arr.ndim == 0:
            return float(x), float(y), float(h)
        return x, y, h


# Each word: (alpha, beta, d, sin/cos of alpha and beta) -> (t, p, q) in radii or None.

def _lsl(a, b, d, sa, ca, sb, cb):
    cx, cy = d + sa - sb, cb - ca  # from the start's left circle centre to the goal's
    p = math.hypot(cx, cy)
    if p <= ANGLE_SNAP:  # coincident circles: a single turn
        return 0.0, 0.0, _mod2pi(b - a)
    phi = math.atan2(cy, cx)
    return _mod2pi(phi - a), p, _mod2pi(b - phi)


def _rsr(a, b, d, sa, ca, sb, cb):
    cx, cy = d - sa + sb, ca - cb
    p = math.hypot(cx, cy)
    if p <= ANGLE_SNAP:
        return 0.0, 0.0, _mod2pi(a - b)
    phi = math.atan2(cy, cx)
    return _mod2pi(a - phi), p, _mod2pi(phi - b)


def _lsr(a, b, d, sa, ca, sb, cb):
    p_sq = -2.0 + d * d + 2.0 * math.cos(a - b) + 2.0 * d * (sa + sb)
    if p_sq < -ANGLE_SNAP:
        return None
    p = math.sqrt(max(p_sq, 0.0))
    phi = math.atan2(-ca - cb, d + sa + sb) - math.atan2(-2.0, p)
    return _mod2pi(phi - a), p, _mod2pi(phi - b)


def _rsl(a, b, d, sa, ca, sb, cb):
    p_sq = -2.0 + d * d + 2.0 * math.cos(a - b) - 2.0 * d * (sa + sb)
    if p_sq < -ANGLE_SNAP:
        return None
    p = math.sqrt(max(p_sq, 0.0))
    phi = math.atan2(ca + cb, d - sa - sb) - math.atan2(2.0, p)
    return _mod2pi(a - phi), p, _mod2pi(b - phi)


def _rlr(a, b, d, sa, ca, sb, cb):
    c = (6.0 - d * d + 2.0 * math.cos(a - b) + 2.0 * d * (sa - sb)) / 8.0
    if abs(c) > 1.0 + ANGLE_SNAP:
        return None
    p = _mod2pi(TWO_PI - math.acos(min(1.0, max(-1.0, c))))
    t = _mod2pi(a - math.atan2(ca - cb, d - sa + sb) + 0.5 * p)
    return t, p, _mod2pi(a - b - t + p)


def _lrl(a, b, d, sa, ca, sb, cb):
    c = (6.0 - d * d + 2.0 * math.cos(a - b) + 2.0 * d * (sb - sa)) / 8.0
    if abs(c) > 1.0 + ANGLE_SNAP:
        return None
    p = _mod2pi(TWO_PI - math.acos(min(1.0, max(-1.0, c))))
    t = _mod2pi(-a - math.atan2(ca - cb, d + sa - sb) + 0.5 * p)
    return t, p, _mod2pi(b - a - t + p)


_SOLVERS = {"LSL": _lsl, "RSR": _rsr, "LSR": _lsr, "RSL": _rsl, "LRL": _lrl, "RLR": _rlr}
_SIGN = {"L": 1.0, "S": 0.0, "R": -1.0}


def _segments(word: str, tpq, radius: float) -> tuple[Segment, ...]:
    return tuple(
        Segment(kind, float(v * radius), _SIGN[kind] / radius if kind != "S" else 0.0)
        for kind, v in zip(word, tpq)
    )


def _check_inputs(start, goal, radius):
    r = check_real("radius", radius, positive=True)
    q0, q1 = check_pose("start", start), check_pose("goal", goal)
    gap = math.hypot(q1[0] - q0[0], q1[1] - q0[1])
    turn = abs(float(wrap_angle(q1[2] - q0[2])))
    if gap <= SAME_POSE_TOL and min(turn, TWO_PI - turn) <= SAME_POSE_TOL:
        raise ArgumentError("goal", goal, "equals start: no path to plan")
    return q0, q1, r


def all_paths(start, goal, radius) -> dict[str, DubinsPath]:
    """Every feasible Dubins word from ``start`` to ``goal`` (poses, m and rad)
    with turning radius ``radius`` (m), keyed by word."""
    q0, q1, r = _check_inputs(start, goal, radius)
    dx, dy = (q1[0] - q0[0]) / r, (q1[1] - q0[1]) / r
    theta = math.atan2(dy, dx) if (dx or dy) else 0.0
    a, b = _mod2pi(q0[2] - theta), _mod2pi(q1[2] - theta)
    args = (a, b, math.hypot(dx, dy), math.sin(a), math.cos(a), math.sin(b), math.cos(b))
    paths = {}
    for word, solve in _SOLVERS.items():
        tpq = solve(*args)
        if tpq is not None:
            paths[word] = DubinsPath(q0, q1, r, word, _segments(word, tpq, r))
    return paths


def shortest_path(start, goal, radius) -> DubinsPath:
    """The shortest feasible Dubins word from ``start`` to ``goal`` (poses, m
    and rad) with turning radius ``radius`` (m). Lengths within TIE_TOL
    (relative) are ties, won by the word first in WORDS order."""
    paths = all_paths(start, goal, radius)
    best = min(path.length for path in paths.values())
    return next(p for p in paths.values() if p.length <= best + TIE_TOL * max(1.0, best))
