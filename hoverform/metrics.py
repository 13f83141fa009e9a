"""Per-step and per-run figures (spec 8). Errors in m, times in s.

Craft 0 is V_c (virtual: excluded from errors and separations).
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from .dubins import FEW
from .formation import slot_gaps
from .result import PER_STEP_COLUMNS

BOUND = 0.05  # m, the thesis's formation bound
KDTREE_ABOVE = 64   # craft: above this, the least separation comes from a k-d tree
PAIRS_ALL = 2048    # members: up to this, Separation finds its pairs among all pairs (SciPy's import costs more)


def vector_error(pos: np.ndarray, psi_c: float, offsets: np.ndarray) -> np.ndarray:
    """|p_k - (p_c + Rot(psi_r(s_c)) r_k)| per craft (0 for V_c); pos (n + 1, 2) inertial."""
    return gap_length(slot_gaps(pos, psi_c, offsets))


def gap_length(gaps: np.ndarray) -> np.ndarray:
    """The vector errors |slot_k - p_k| (m) from ``formation.slot_gaps`` (n, 2) (as np.linalg.norm)."""
    if len(gaps) <= FEW:        # in floats, the same operations
        return np.array([math.sqrt(gx * gx + gy * gy) for gx, gy in gaps.tolist()])
    gx, gy = gaps[:, 0], gaps[:, 1]
    return np.sqrt(gx * gx + gy * gy)


def min_separation(pos: np.ndarray) -> float:
    """Smallest distance between any two real craft (rows of pos, V_c excluded by the caller):
    all pairs for a few craft, a k-d tree's nearest neighbours for many."""
    n = len(pos)
    if n < 2:
        return float("nan")
    if n > KDTREE_ABOVE:
        from scipy.spatial import cKDTree

        return float(cKDTree(pos).query(pos, k=2)[0][:, 1].min())
    return _least_distance(pos)


def _least_distance(pos: np.ndarray) -> float:
    """The least distance between two rows of pos (n >= 2, 2) over all pairs (sqrt is monotone:
    that of the least square, np.linalg.norm's bits)."""
    return math.sqrt(min(float(d2.min()) for _, d2 in _squared_distances(pos)))


class Separation:
    """The least separation of the real craft, step after step, from the pairs whose slots lie close.

    The slots are one rigid motion of the offsets r_k (V_c's pose), so with e_k = |p_k - slot_k|
    (the vector error) |p_i - p_j| >= |r_i - r_j| - e_i - e_j. The pair of nearest slots (r0 apart)
    is within r0 + 2 E (E = max e_k), so no pair whose slots lie more than r0 + 4 E apart can be the
    closest: only those are measured, exactly. With E above r0 / 4 (the pairs kept are those within 2 r0),
    or for a few craft, it is :func:`min_separation`. The pairs are found on construction: among
    all pairs up to PAIRS_ALL members (about 20 ms at 1024, where importing SciPy's k-d tree takes 0.17 s),
    by a k-d tree beyond.
    """

    def __init__(self, offsets: np.ndarray):
        self.offsets = np.asarray(offsets, dtype=float)[1:]      # the members' r_k (V_c excluded), m
        # (r0, i, j, |r_i - r_j|) by slot distance
        self._pairs = self._slot_pairs() if len(self.offsets) > KDTREE_ABOVE else None

    def _slot_pairs(self):
        r = self.offsets
        if len(r) <= PAIRS_ALL:
            r0 = _least_distance(r)
            ij = (np.concatenate([np.argwhere(d2 <= 4.0 * r0 * r0) + [i, 0] for i, d2 in _squared_distances(r)])
                  if r0 > 0 else np.zeros((0, 2), int))
            ij = ij[ij[:, 0] < ij[:, 1]]
        else:
            from scipy.spatial import cKDTree

            tree = cKDTree(r)
            r0 = float(tree.query(r, k=2)[0][:, 1].min())
            ij = tree.query_pairs(2.0 * r0, output_type="ndarray") if r0 > 0 else np.zeros((0, 2), int)
        rho = np.linalg.norm(r[ij[:, 0]] - r[ij[:, 1]], axis=1)
        order = np.argsort(rho, kind="stable")
        return r0, ij[order, 0], ij[order, 1], rho[order]

    def __call__(self, pos: np.ndarray, err: np.ndarray) -> float:
        """Least distance between the members at ``pos`` (n, 2), their vector errors ``err`` (n,), m."""
        n = len(pos)
        if n <= KDTREE_ABOVE or n != len(self.offsets):
            return min_separation(pos)
        r0, i, j, rho = self._pairs
        reach = r0 + 4.0 * float(err.max()) + 1e-9 * (1.0 + r0)     # (rounding of the rigid motion)
        if not reach <= 2.0 * r0:          # (NaN too) the nearest pair may lie beyond the pairs kept
            return min_separation(pos)
        k = int(np.searchsorted(rho, reach, side="right"))
        i, j, x, y = i[:k], j[:k], pos[:, 0], pos[:, 1]
        dx, dy = x.take(i) - x.take(j), y.take(i) - y.take(j)
        return math.sqrt(float((dx * dx + dy * dy).min()))      # sqrt is monotone: that of the least


def _squared_distances(r: np.ndarray, rows: int = 256):
    """(i, |r[i + a] - r[j]|^2 (m^2), inf where i + a == j) of points r (n, 2), ``rows`` rows at a
    time: memory O(rows n)."""
    x, y = r[:, 0], r[:, 1]
    for i in range(0, len(r), rows):
        dx, dy = x[i:i + rows, None] - x, y[i:i + rows, None] - y
        d2 = dx * dx + dy * dy
        a = np.arange(len(d2))
        d2[a, a + i] = np.inf
        yield i, d2


def settle_length(s: np.ndarray, err: np.ndarray, bound: float = BOUND) -> float:
    """Path length from s[0] until err stays below bound for good (NaN if it never does)."""
    above = np.nonzero(err >= bound)[0]
    if len(above) == 0:
        return 0.0
    last = above[-1]
    return float(s[last + 1] - s[0]) if last + 1 < len(s) else float("nan")


def recoveries(s_c: np.ndarray, err: np.ndarray, at: list[float], bound: float = BOUND) -> list[float]:
    """For each impulse position (V_c's s), the path length until the error is back below bound.

    Measured within the stretch up to the next impulse; 0 if the error never left the bound.
    """
    out = []
    marks = sorted(at) + [np.inf]
    for a, nxt in zip(marks[:-1], marks[1:]):
        w = (s_c >= a) & (s_c < nxt)
        out.append(settle_length(s_c[w], err[w], bound) if w.any() else float("nan"))
    return out


def _stats(x: np.ndarray, prefix: str) -> dict:
    x = x[np.isfinite(x)]
    if len(x) == 0:
        return {f"{prefix}_{k}": float("nan") for k in ("mean_s", "median_s", "p95_s", "max_s")}
    return {f"{prefix}_mean_s": float(x.mean()), f"{prefix}_median_s": float(np.median(x)),
            f"{prefix}_p95_s": float(np.percentile(x, 95)), f"{prefix}_max_s": float(x.max())}


#: the V_c row's columns a per-step row keeps (the solver's and the loop's figures of the step)
STEP_SCALARS = ("step", "t", "s", "solve_time", "t_step", "solver_ok", "solver_result", "iterations",
                "objective", "t_params", "t_solve", "t_extract", "plan")


def reduce_step(columns: dict, separation: Separation | None = None) -> dict:
    """One step's record (``hoverform.loop``: per-craft arrays, V_c first, then the members, and
    one value of each ``PER_STEP_COLUMNS``) reduced to the
    scalars the run's figures need: V_c's STEP_SCALARS and, over the members, the max
    and sum of |lat_err|, formation_err and |ekc|, their count, their least separation
    (``separation``'s, the formation's :class:`Separation`, else :func:`min_separation`)
    and the stalled craft (all craft)."""
    out = {k: columns[k] for k in STEP_SCALARS}
    out["s"] = columns["s"][0]
    lat, verr, ekc = np.abs(columns["lat_err"][1:]), columns["formation_err"][1:], np.abs(columns["ekc"][1:])
    n = len(lat)
    for name, x in (("lat", lat), ("verr", verr), ("ekc", ekc)):
        out[f"{name}_max"] = float(x.max()) if n else 0.0
        out[f"{name}_sum"] = float(x.sum())
    out["members"] = n
    pos = np.stack([columns["x"][1:], columns["y"][1:]], axis=1)
    out["min_sep"] = min_separation(pos) if separation is None else separation(pos, verr)
    out["stalled"] = int(np.count_nonzero(columns["stalled"]))
    return out


def reduce_steps(steps: pd.DataFrame) -> pd.DataFrame:
    """:func:`reduce_step` of every step of a whole step table (one row per step)."""
    cols = [c for c in steps.columns]
    rows = [reduce_step({c: g[c].iloc[0] if c in PER_STEP_COLUMNS else g[c].to_numpy() for c in cols})
            for _, g in steps.sort_values(["step", "craft"]).groupby("step")]
    return pd.DataFrame(rows)


def summarize(per_step: pd.DataFrame, sample_time: float) -> dict:
    """One flat dict of run figures from the per-step rows (:func:`reduce_step`)."""
    out = {"n_steps": int(len(per_step))}
    if not len(per_step):
        return out
    st = per_step.solve_time.to_numpy()
    out.update(_stats(st, "solve_time"))
    out.update(_stats(per_step.t_step.to_numpy(), "step_time"))
    out["rt_violations"] = int((st > sample_time).sum())
    out["rt_violation_share"] = float(out["rt_violations"] / max(len(st), 1))
    res = per_step.solver_result   # a solve stopped at its limit is not a success, nor a failure: counted apart
    out["solver_failures"] = int((res == "failed").sum())
    out["solver_unconverged"] = int((res == "unconverged").sum())
    out["solver_rescues"] = int((res == "rescued").sum())
    out["iterations_mean"] = float(per_step.iterations.mean())
    out["iterations_max"] = int(per_step.iterations.max())
    obj = per_step.objective.to_numpy(float)
    out["objective_mean"] = float(np.mean(obj[~np.isnan(obj)])) if (~np.isnan(obj)).any() else float("nan")
    for col in ("t_params", "t_solve", "t_extract"):
        out[f"{col}_mean_s"] = float(per_step[col].mean())
    out["t_overhead_mean_s"] = out["t_params_mean_s"] + out["t_extract_mean_s"]
    count = per_step.members.sum()
    for name, key in (("lat", "pos_err"), ("verr", "formation_err"), ("ekc", "ekc")):
        out[f"{key}_max_m"] = float(per_step[f"{name}_max"].max()) if count else 0.0
        out[f"{key}_mean_m"] = float(per_step[f"{name}_sum"].sum() / count) if count else 0.0
    out["end_s_m"] = float(per_step.s.iloc[-1])
    out["sim_time_s"] = float(per_step.t.iloc[-1] + sample_time)
    if count:
        s_c = per_step.s.to_numpy()
        out["converge_length_m"] = settle_length(s_c, per_step.ekc_max.to_numpy())
        worst = per_step.verr_max.to_numpy()
        out["converge_length_vector_m"] = settle_length(s_c, worst)
        over = np.flatnonzero(worst > BOUND)
        out["first_step_over_bound"] = int(per_step.step.iloc[over[0]]) if len(over) else None
    sep = per_step.min_sep.to_numpy(float)
    out["min_separation_m"] = float(np.nanmin(sep)) if np.isfinite(sep).any() else float("nan")
    out["stalled_steps"] = int(per_step.stalled.sum())
    out["solver_fallbacks"] = int((per_step.plan == "fallback").sum())
    return out
