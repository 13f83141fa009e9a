"""Rigid formations: member offsets from the virtual vehicle V_c (spec 4, thesis 3-2).

Offsets r_k = (a_k, b_k) in metres, in V_c's body frame: a ahead along V_c's
heading, b to the left. ``Formation.rotate_to(psi)`` gives them in the inertial
frame. Classification follows the corrected Algorithm 1 (spec 12, erratum 1):
with theta the angle of r_k in [0, 2 pi), F if theta < pi/2 or theta > 3 pi/2,
B if pi/2 < theta < 3 pi/2, L if 0 < theta < pi, R if pi < theta < 2 pi, C on
the boundaries (and for a member at V_c itself).

Generators (``triangle``, ``line``, ``column``, ``wedge``, ``grid``, ``make``)
never put a member at V_c, because formation errors are measured relative to
V_c: when a centred layout would put one there, the whole layout is shifted by
spacing/2, to the left for ``line`` and ahead for the others (one shift always
clears the origin, because the members' coordinates along the shift direction
differ by multiples of the spacing, or by multiples of spacing/sqrt(2) for the
wedge).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .checks import check_choice, check_int, check_real
from .dubins import FEW
from .errors import ArgumentError

KINDS = ("triangle", "line", "wedge", "grid", "column")
MIN_SEPARATION = 1e-6  # m: two members closer than this are "at the same offset"
ANGLE_TOL = 1e-12  # rad: members this close to a quadrant boundary are 'C'


def _close_pair(p: np.ndarray, tol: float) -> tuple[int, int] | None:
    """Indices (i, j) of two rows of p (n, 2) within ``tol`` of each other, or None.

    Grid hashing with cells no smaller than tol: near pairs share a cell or sit
    in adjacent ones, so only those pairs are measured (about O(n log n)).
    """
    n = p.shape[0]
    if n < 2:
        return None
    lo = p.min(axis=0)
    span = float(np.max(p.max(axis=0) - lo))
    h = max(tol, span / 2.0**20)
    cells = np.floor((p - lo) / h).astype(np.int64) + 1  # in [1, 2^20 + 1]
    stride = np.int64(2**22)
    keys = cells[:, 0] * stride + cells[:, 1]
    order = np.argsort(keys, kind="stable")
    sorted_keys = keys[order]
    for dx, dy in ((0, 0), (0, 1), (1, -1), (1, 0), (1, 1)):
        target = (cells[:, 0] + dx) * stride + (cells[:, 1] + dy)
        left = np.searchsorted(sorted_keys, target, side="left")
        right = np.searchsorted(sorted_keys, target, side="right")
        counts = right - left
        if not counts.any():
            continue
        i = np.repeat(np.arange(n), counts)
        starts = np.repeat(left, counts)
        within = np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts)
        j = order[starts + within]
        keep = i < j if (dx, dy) == (0, 0) else np.ones(i.shape, bool)
        i, j = i[keep], j[keep]
        if i.size:
            dist = np.hypot(*(p[i] - p[j]).T)
            m = int(np.argmin(dist))
            if dist[m] <= tol:
                return int(min(i[m], j[m])), int(max(i[m], j[m]))
    return None


@dataclass(frozen=True, eq=False)
class Formation:
    """n members with body-frame offsets ``offsets`` (n, 2) = (a ahead, b left), metres,
    from the virtual vehicle V_c; ``names`` default to ("V1", ..., "Vn").

    Validated on construction: finite, at least one member, members at least
    1e-6 m apart. ``offsets`` is stored read-only. Equality and hashing are by value.
    """

    offsets: np.ndarray
    names: tuple[str, ...] = ()

    def __post_init__(self):
        try:
            r = np.array(self.offsets, dtype=float)
        except (TypeError, ValueError):
            raise ArgumentError("offsets", self.offsets, "must be an (n, 2) array of real numbers") from None
        if r.ndim != 2 or r.shape[1] != 2:
            raise ArgumentError("offsets", r.shape, "must have shape (n, 2): (a ahead, b left) per member")
        if r.shape[0] < 1:
            raise ArgumentError("offsets", r.shape, "needs at least 1 member")
        if not np.all(np.isfinite(r)):
            k = int(np.flatnonzero(~np.all(np.isfinite(r), axis=1))[0])
            raise ArgumentError("offsets", tuple(r[k].tolist()), f"member {k + 1}'s offset must be finite")
        pair = _close_pair(r, MIN_SEPARATION)
        if pair is not None:
            i, j = pair
            raise ArgumentError("offsets", tuple(r[j].tolist()), f"members {i + 1} and {j + 1} are within {MIN_SEPARATION} m of each other")
        r.flags.writeable = False
        object.__setattr__(self, "offsets", r)
        n = r.shape[0]
        names = tuple(self.names) if self.names else tuple(f"V{k + 1}" for k in range(n))
        if len(names) != n:
            raise ArgumentError("names", self.names, f"needs {n} names, one per member")
        if not all(isinstance(s, str) and s for s in names) or len(set(names)) != n:
            raise ArgumentError("names", self.names, "names must be distinct non-empty strings")
        object.__setattr__(self, "names", names)

    def __eq__(self, other):
        if not isinstance(other, Formation):
            return NotImplemented
        return self.names == other.names and np.array_equal(self.offsets, other.offsets)

    def __hash__(self):
        return hash((self.offsets.shape, self.offsets.tobytes(), self.names))

    @property
    def n(self) -> int:
        """Number of members (V_c not counted)."""
        return int(self.offsets.shape[0])

    @property
    def extent_ahead(self) -> float:
        """How far the formation reaches ahead of V_c (m, >= 0)."""
        return max(0.0, float(self.offsets[:, 0].max()))

    @property
    def extent_behind(self) -> float:
        """How far the formation reaches behind V_c (m, >= 0)."""
        return max(0.0, float(-self.offsets[:, 0].min()))

    @property
    def extent_lateral(self) -> float:
        """Largest lateral distance |b| of a member from V_c (m)."""
        return float(np.abs(self.offsets[:, 1]).max())

    @property
    def distances(self) -> np.ndarray:
        """|r_k|, the nominal distance of each member from V_c (m), shape (n,)."""
        return np.hypot(self.offsets[:, 0], self.offsets[:, 1])

    def classify(self) -> list[tuple[str, str]]:
        """Per member (front/back, left/right) in {'F','B','C'} x {'L','R','C'} (corrected Algorithm 1)."""
        out = []
        half, tol = math.pi / 2.0, ANGLE_TOL
        for a, b in self.offsets:
            if a == 0.0 and b == 0.0:
                out.append(("C", "C"))
                continue
            th = math.atan2(b, a) % (2.0 * math.pi)
            if th < half - tol or th > 3.0 * half + tol:
                fb = "F"
            elif half + tol < th < 3.0 * half - tol:
                fb = "B"
            else:
                fb = "C"
            if tol < th < math.pi - tol:
                lr = "L"
            elif math.pi + tol < th < 2.0 * math.pi - tol:
                lr = "R"
            else:
                lr = "C"
            out.append((fb, lr))
        return out

    def k2_signs(self) -> np.ndarray:
        """Sign of each member's velocity-updater gain K2 (Algorithm 4): +1 F, -1 B, 0 C; float (n,)."""
        return np.array([{"F": 1.0, "B": -1.0, "C": 0.0}[fb] for fb, _ in self.classify()])

    def rotate_to(self, psi: float) -> np.ndarray:
        """Inertial-frame offsets Rot(psi) r_k (m), shape (n, 2), for V_c heading psi (rad)."""
        psi = float(psi)
        if not math.isfinite(psi):
            raise ArgumentError("psi", psi, "heading must be finite")
        return rotate(self.offsets, psi)


def rotate(offsets: np.ndarray, psi) -> np.ndarray:
    """Rot(psi) r: body-frame offsets (..., 2) (x ahead, y left, m) in the inertial frame
    for headings psi (rad), broadcast against offsets[..., 0]; the one copy of the rotation.
    A few offsets (n, 2) at one heading in floats, the same operations."""
    if isinstance(psi, float):
        c, s = math.cos(psi), math.sin(psi)           # np.cos's, np.sin's bits
        if offsets.ndim == 2 and 0 < len(offsets) <= FEW:
            return np.array([(c * a - s * b, s * a + c * b) for a, b in offsets.tolist()])
    else:
        c, s = np.cos(psi), np.sin(psi)
    a, b = offsets[..., 0], offsets[..., 1]
    x, y = c * a - s * b, s * a + c * b
    out = np.empty(x.shape + (2,))       # np.stack(axis=-1)'s, without its cost
    out[..., 0], out[..., 1] = x, y
    return out


def slots(p_c: np.ndarray, psi_c, offsets: np.ndarray) -> np.ndarray:
    """Every craft's slot p_c + Rot(psi_c) r_k (m, inertial), V_c at p_c (2,) heading psi_c."""
    return p_c + rotate(offsets, psi_c)


def slot_gaps(pos: np.ndarray, psi_c, offsets: np.ndarray) -> np.ndarray:
    """slot_k - p_k (m, inertial, (n, 2)) of craft at pos (n, 2), V_c first (pos[0], heading psi_c):
    how far each craft is from its slot."""
    return slots(pos[0], psi_c, offsets) - pos


# ---- generators -----------------------------------------------------------------------------


def _check_size(n) -> int:
    return check_int("size", n, lo=1)


def _check_spacing(spacing) -> float:
    return check_real("spacing", spacing, positive=True)


def _clear_origin(p: np.ndarray, spacing: float, direction: tuple[float, float]) -> np.ndarray:
    """Shift the layout by spacing/2 along ``direction`` if a member sits at V_c."""
    if np.min(np.hypot(p[:, 0], p[:, 1])) <= 1e-9 * spacing:
        p = p + 0.5 * spacing * np.asarray(direction, dtype=float)
    return p


def triangle(side: float = 0.6) -> Formation:
    """Thesis equilateral triangle (side in m) with V_c at its centroid:
    V1 ahead, V2 behind-left, V3 behind-right."""
    side = check_real("side", side, positive=True)
    s3 = math.sqrt(3.0)
    return Formation(np.array([[side / s3, 0.0], [-side / (2 * s3), side / 2], [-side / (2 * s3), -side / 2]]))


def line(n: int, spacing: float) -> Formation:
    """n members abreast (a = 0), ``spacing`` m apart, V1 leftmost, centred laterally on V_c;
    odd n is shifted spacing/2 to the left so that no member sits at V_c."""
    n, spacing = _check_size(n), _check_spacing(spacing)
    b = ((n - 1) / 2.0 - np.arange(n)) * spacing
    p = np.column_stack((np.zeros(n), b))
    return Formation(_clear_origin(p, spacing, (0.0, 1.0)))


def column(n: int, spacing: float) -> Formation:
    """n members in file (b = 0), ``spacing`` m apart, V1 in front, centred on V_c;
    odd n is shifted spacing/2 ahead so that no member sits at V_c."""
    n, spacing = _check_size(n), _check_spacing(spacing)
    a = ((n - 1) / 2.0 - np.arange(n)) * spacing
    p = np.column_stack((a, np.zeros(n)))
    return Formation(_clear_origin(p, spacing, (1.0, 0.0)))


def wedge(n: int, spacing: float) -> Formation:
    """Chevron with V1 at the apex ahead and two arms at 45 deg back-left (V2, V4, ...)
    and back-right (V3, V5, ...), neighbours ``spacing`` m apart along each arm;
    centred on the members' centroid (shifted spacing/2 ahead if a member would sit at V_c)."""
    n, spacing = _check_size(n), _check_spacing(spacing)
    k = np.arange(n)
    j = (k + 1) // 2  # position along the arm (0: apex)
    side = np.where(k == 0, 0.0, np.where(k % 2 == 1, 1.0, -1.0))  # +1 left arm, -1 right arm
    c = spacing / math.sqrt(2.0)
    p = np.column_stack((-j * c, side * j * c))
    p = p - p.mean(axis=0)
    return Formation(_clear_origin(p, spacing, (1.0, 0.0)))


def grid(n: int, spacing: float) -> Formation:
    """n members on a near-square grid of ``spacing`` m: cols = ceil(sqrt(n)),
    rows = ceil(n / cols), filled row by row from the front row, left to right
    within a row (a partial last row is centred laterally); centred on the
    members' centroid (shifted spacing/2 ahead if a member would sit at V_c)."""
    n, spacing = _check_size(n), _check_spacing(spacing)
    cols = math.isqrt(n - 1) + 1  # ceil(sqrt(n))
    k = np.arange(n)
    row, col = k // cols, k % cols
    in_row = np.minimum(cols, n - row * cols)  # members in this member's row
    a = -row * spacing
    b = ((in_row - 1) / 2.0 - col) * spacing
    p = np.column_stack((a, b)).astype(float)
    p = p - p.mean(axis=0)
    return Formation(_clear_origin(p, spacing, (1.0, 0.0)))


def make(kind: str, size: int, spacing: float) -> Formation:
    """Formation of ``kind`` in ("triangle", "line", "wedge", "grid", "column") with
    ``size`` members ``spacing`` m apart (the triangle: 3 members, side = spacing)."""
    check_choice("kind", kind, KINDS)
    size, spacing = _check_size(size), _check_spacing(spacing)
    if kind == "triangle":
        if size != 3:
            raise ArgumentError("size", size, "the triangle has 3 members; use line, wedge, grid or column")
        return triangle(spacing)
    return {"line": line, "column": column, "wedge": wedge, "grid": grid}[kind](size, spacing)
