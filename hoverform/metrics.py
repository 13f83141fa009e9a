"""Per-step and per-run figures (spec 8). Errors in m, times in s.

Craft 0 is V_c (virtual: excluded from errors and separations).
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from .formation import slots

BOUND = 0.05  # m, the thesis's formation bound


def vector_error(pos: np.ndarray, psi_c: float, offsets: np.ndarray) -> np.ndarray:
    """|p_k - (p_c + Rot(psi_r(s_c)) r_k)| per craft (0 for V_c); pos (n + 1, 2) inertial."""
    return np.linalg.norm(pos - slots(pos[0], psi_c, offsets), axis=1)


def min_separation(pos: np.ndarray) -> float:
    """Smallest distance between any two real craft (rows of pos, V_c excluded by the caller)."""
    n = len(pos)
    if n < 2:
        return float("nan")
    best = np.inf
    for i in range(0, n, 256):                      # chunks keep memory O(256 n)
        d = np.linalg.norm(pos[i:i + 256, None, :] - pos[None, :, :], axis=-1)
        idx = np.arange(i, min(i + 256, n))
        d[np.arange(len(idx)), idx] = np.inf
        best = min(best, float(d.min()))
    return best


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


def summarize(steps: pd.DataFrame, sample_time: float) -> dict:
    """One flat dict of run figures from the per-step, per-craft table."""
    per_step = steps[steps.craft == 0].set_index("step")
    members = steps[~steps.virtual]
    out = {"n_steps": int(len(per_step))}
    st = per_step.solve_time.to_numpy()
    out.update(_stats(st, "solve_time"))
    out.update(_stats(per_step.t_step.to_numpy(), "step_time"))
    out["rt_violations"] = int((st > sample_time).sum())
    out["rt_violation_share"] = float(out["rt_violations"] / max(len(st), 1))
    res = per_step.solver_result if "solver_result" in per_step else None
    if res is None:
        out["solver_failures"] = int((~per_step.solver_ok).sum())
        out["solver_unconverged"] = 0
        out["solver_rescues"] = 0
    else:     # a solve stopped at its limit is not a success, nor a failure: counted apart
        out["solver_failures"] = int((res == "failed").sum())
        out["solver_unconverged"] = int((res == "unconverged").sum())
        out["solver_rescues"] = int((res == "rescued").sum())
    out["iterations_mean"] = float(per_step.iterations.mean()) if len(per_step) else float("nan")
    out["iterations_max"] = int(per_step.iterations.max()) if len(per_step) else 0
    out["objective_mean"] = float(np.nanmean(per_step.objective)) if len(per_step) else float("nan")
    for col in ("t_params", "t_solve", "t_extract"):
        out[f"{col}_mean_s"] = float(per_step[col].mean()) if len(per_step) else float("nan")
    out["t_overhead_mean_s"] = out["t_params_mean_s"] + out["t_extract_mean_s"]
    lat = members.lat_err.abs()
    out["pos_err_max_m"] = float(lat.max()) if len(lat) else 0.0
    out["pos_err_mean_m"] = float(lat.mean()) if len(lat) else 0.0
    out["formation_err_max_m"] = float(members.formation_err.max()) if len(members) else 0.0
    out["formation_err_mean_m"] = float(members.formation_err.mean()) if len(members) else 0.0
    out["ekc_max_m"] = float(members.ekc.abs().max()) if len(members) else 0.0
    out["ekc_mean_m"] = float(members.ekc.abs().mean()) if len(members) else 0.0
    out["end_s_m"] = float(per_step.s.iloc[-1]) if len(per_step) else float("nan")
    out["sim_time_s"] = float(per_step.t.iloc[-1] + sample_time) if len(per_step) else 0.0
    if len(members):
        by_step = members.groupby("step")
        s_c = per_step.s.to_numpy()
        out["converge_length_m"] = settle_length(s_c, by_step.ekc.apply(lambda e: e.abs().max()).to_numpy())
        worst = by_step.formation_err.max()
        out["converge_length_vector_m"] = settle_length(s_c, worst.to_numpy())
        over = worst.index[worst.to_numpy() > BOUND]
        out["first_step_over_bound"] = int(over[0]) if len(over) else None
    return out
