"""Pick a study's records and group them by identity (never by folder names).

A record's identity is its configuration columns (:data:`IDENTITY`); records
of one identity are repeats (other seeds, or the same job in two sweeps) and are
aggregated: ``*_max*`` figures by max, ``min_*`` by min, the rest by mean, with
``runs`` counting them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

IDENTITY = ("task", "scenario", "formulation", "decomposition", "solver", "nodes", "n_points",
            "horizon_m", "sample_time_s", "offset", "warm_start", "velocity_updater", "vehicle",
            "formation_kind", "formation_size", "n_vehicles", "n_members", "max_steps",
            "mpc_name", "updater_name", "mass_scale", "drag_scale", "position_noise_m")
#: identity columns of a closed-loop run that a label mentions when they vary
LABEL_SKIP = ("task", "n_members")


@dataclass
class Group:
    """One identity: its key values, the aggregated figures and its records."""

    key: dict
    figures: dict
    rows: pd.DataFrame

    @property
    def jobs(self) -> list:
        return list(self.rows.sort_values("job_dir", kind="stable")["_job"])

    def label(self, columns) -> str:
        return ", ".join(show(c, self.key[c]) for c in columns if c in self.key)


#: how a label shows the values of boolean identity columns
BOOL_NAMES = {"warm_start": ("cold start", "warm start"),
              "velocity_updater": ("updater off", "updater on")}


def show(column: str, v) -> str:
    """``column=value`` for a label; booleans by name (``warm start``, ``updater off``)."""
    if isinstance(v, (bool, np.bool_)):
        off, on = BOOL_NAMES.get(column, (f"{column}=off", f"{column}=on"))
        return on if v else off
    if isinstance(v, (float, np.floating)) and float(v).is_integer():
        v = int(v)
    return f"{column}={v}"


def text(values: pd.Series | pd.DataFrame):
    """Values as str for keys and comparisons; a missing value (a key older records lack)
    is the text "nan", never a missing key (pandas 3 keeps NaN through astype(str))."""
    return values.astype(object).where(values.notna(), "nan").astype(str)


def identity(df: pd.DataFrame) -> list[str]:
    return [c for c in IDENTITY if c in df.columns]


def varying(df: pd.DataFrame, exclude=()) -> list[str]:
    """Identity columns whose value differs between the rows of ``df``."""
    return [c for c in identity(df) if c not in exclude and c not in LABEL_SKIP
            and text(df[c]).nunique(dropna=False) > 1]


def runs(df: pd.DataFrame, scenario: str | None = None) -> pd.DataFrame:
    """Closed-loop records (task 'run' or no task), of ``scenario`` if given."""
    if df.empty:
        return df
    keep = df["task"].fillna("run").eq("run") if "task" in df.columns else pd.Series(True, df.index)
    if scenario is not None:
        keep &= df.get("scenario", pd.Series(None, df.index)).eq(scenario)
    return df[keep]


def sizes(df: pd.DataFrame) -> pd.DataFrame:
    return df[df["task"].eq("size")] if "task" in df.columns else df.iloc[:0]


def _is_number(v) -> bool:
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, (bool, np.bool_))


def _agg(col: str, values: pd.Series):
    if values.dropna().empty:
        return None
    if pd.api.types.is_bool_dtype(values) or values.map(type).eq(bool).all():
        return bool(values.dropna().all())
    if values.dtype == object and values.dropna().map(_is_number).all():
        values = pd.to_numeric(values, errors="coerce")     # numbers beside nulls of other sweeps
    if not pd.api.types.is_numeric_dtype(values):
        vals = values.dropna().astype(str)
        return vals.iloc[0] if vals.nunique() == 1 else ", ".join(
            f"{v}×{n}" for v, n in vals.value_counts().items())
    if "max" in col:
        return values.max()
    if col.startswith("min_") or "_min" in col:
        return values.min()
    return values.mean()


def group(df: pd.DataFrame, by: list[str] | None = None) -> list[Group]:
    """Groups of ``df`` by the identity columns ``by`` (default: all of them)."""
    by = identity(df) if by is None else [c for c in by if c in df.columns]
    if df.empty:
        return []
    keyed = df.assign(**{f"_k_{c}": text(df[c]) for c in by})
    out = []
    for _, rows in keyed.groupby([f"_k_{c}" for c in by] or [pd.Series(0, df.index)], sort=True):
        rows = rows.drop(columns=[f"_k_{c}" for c in by])
        key = {c: rows[c].iloc[0] for c in by}
        figures = {c: _agg(c, rows[c]) for c in rows.columns if not c.startswith("_")}
        figures["runs"] = len(rows)
        out.append(Group(key, figures, rows))
    return out


@dataclass
class Study:
    """Records of one scenario grouped by identity, with the studied column first."""

    column: str
    groups: list[Group]
    others: list[str]          # other identity columns that vary (part of each label)

    def label(self, g: Group, with_column: bool = True) -> str:
        cols = ([self.column] if with_column else []) + self.others
        return g.label(cols)


def matched(sel: pd.DataFrame, column: str) -> pd.DataFrame:
    """The rows of ``sel`` whose other identity values occur with at least two
    values of ``column``: a like-for-like comparison (runs of other studies that
    changed something else as well drop out)."""
    others = [c for c in identity(sel) if c not in (column, "scenario", "task")]
    if not others:
        return sel
    key = text(sel[others]).agg("|".join, axis=1)
    counts = text(sel[column]).groupby(key).nunique()
    return sel[key.map(counts).ge(2)]


def study(df: pd.DataFrame, scenario: str, column: str) -> Study | None:
    """The ``scenario`` runs that differ in ``column`` like for like (see
    :func:`matched`), grouped by identity; None when there are none."""
    sel = runs(df, scenario)
    if sel.empty or column not in sel.columns:
        return None
    sel = matched(sel, column)
    if sel.empty:
        return None
    others = varying(sel, exclude=(column, "scenario"))
    return Study(column, group(sel, [column] + others), others)


def cases(df: pd.DataFrame, scenario: str) -> Study | None:
    """The ``scenario`` runs grouped by identity (None without any)."""
    sel = runs(df, scenario)
    if sel.empty:
        return None
    others = varying(sel, exclude=("scenario",))
    return Study("scenario", group(sel, ["scenario"] + others), others)


# ---------------------------------------------------------------- speed
#: the scenarios the speed section never shows (scaling runs have their own section)
SPEED_EXCLUDE = ("scaling",)
#: the solver every speed ratio is taken against
REFERENCE_SOLVER = "ipopt"


def _scenario_order(names) -> list[str]:
    first = ["nominal", "disturbance", "line_start", "failure"]
    return [s for s in first if s in names] + sorted(s for s in names if s not in first)


def speed(df: pd.DataFrame) -> list[Study]:
    """Per scenario (scaling aside), the closed-loop runs that differ only in the
    solver (:func:`study` on ``solver``), nominal first; empty without any."""
    sel = runs(df)
    if sel.empty or "scenario" not in sel.columns or "solver" not in sel.columns:
        return []
    out = []
    for scenario in _scenario_order(set(sel["scenario"].dropna().astype(str)) - set(SPEED_EXCLUDE)):
        st = study(df, scenario, "solver")
        if st is not None:
            out.append(st)
    return out


def ratio_to(df: pd.DataFrame, g: Group, key: str = "solve_time_median_s",
             reference: str = REFERENCE_SOLVER) -> float | None:
    """``reference``'s ``key`` over this group's, per record against the reference
    run of the same sweep with the same identity but the solver (mean over the
    group's records that have one), else None."""
    ref = runs(df)
    ref = ref[ref["solver"].astype(str).eq(reference)] if "solver" in ref.columns else ref.iloc[:0]
    if ref.empty or key not in ref.columns:
        return None
    cols = [c for c in identity(df) if c != "solver"]
    ref_key = text(ref[cols]).agg("|".join, axis=1) + "|" + ref["_sweep"].astype(str)
    ratios = []
    for _, r in g.rows.iterrows():
        mine = pd.to_numeric(pd.Series([r.get(key)]), errors="coerce").iloc[0]
        if not np.isfinite(mine) or mine <= 0:
            continue
        k = "|".join(str(r[c]) for c in cols) + "|" + str(r["_sweep"])
        theirs = pd.to_numeric(ref.loc[ref_key.eq(k), key], errors="coerce").dropna()
        if len(theirs):
            ratios.append(float(theirs.median()) / float(mine))
    return float(np.mean(ratios)) if ratios else None


# ---------------------------------------------------------------- scaling
#: identity columns that measure the formation's size (the x axis of the scaling study)
SIZE_COLUMNS = ("formation_size", "n_vehicles", "n_members")


def members(df: pd.DataFrame) -> pd.Series:
    """Formation members per row: ``n_members``, else ``formation_size``, else
    ``n_vehicles`` - 1 (V_c is not a member)."""
    out = pd.Series(np.nan, index=df.index, dtype=float)
    for col, shift in (("n_members", 0), ("formation_size", 0), ("n_vehicles", -1)):
        if col in df.columns:
            out = out.fillna(pd.to_numeric(df[col], errors="coerce") + shift)
    return out


@dataclass
class Series:
    """One solver and formulation (and whatever else varies) over formation sizes."""

    label: str
    key: dict
    points: list[Group]            # one per size, ascending
    sizes: list[int]               # members of each point

    def values(self, key: str) -> np.ndarray:
        return np.array([_float(p.figures.get(key)) for p in self.points])


def _float(v) -> float:
    try:
        return float(v) if v is not None else float("nan")
    except (TypeError, ValueError):
        return float("nan")


def series(sel: pd.DataFrame, by: list[str]) -> list[Series]:
    """``sel`` split by ``by`` plus the other identity columns that vary (not the
    size columns, the scenario, the task or the step budget ``max_steps``), each
    split a :class:`Series` of one point per formation size (repeats aggregated),
    ascending in members."""
    if sel.empty:
        return []
    sel = sel.assign(_members=members(sel))
    sel = sel[sel["_members"].notna()]
    others = varying(sel, exclude=tuple(by) + SIZE_COLUMNS + ("scenario", "task", "max_steps"))
    out = []
    for head in group(sel, by + others):
        points = group(head.rows, ["_members"])       # repeats and step budgets of one size together
        points.sort(key=lambda p: float(p.rows["_members"].iloc[0]))
        label = ", ".join([str(head.key[c]) if c in ("solver", "formulation") else show(c, head.key[c])
                           for c in by] + [show(c, head.key[c]) for c in others])
        out.append(Series(label, head.key, points, [int(p.rows["_members"].iloc[0]) for p in points]))
    return out


def scaling(df: pd.DataFrame) -> list[Series]:
    """The closed-loop runs of the ``scaling`` scenario, one series per solver and
    formulation (a run is a budget of ``max_steps``: not part of the series key)."""
    return series(runs(df, "scaling"), ["solver", "formulation"])


def size_series(df: pd.DataFrame) -> list[Series]:
    """The ``task=size`` records, one series per formulation (and number of
    collocation points etc. where they vary; the NLP does not depend on the solver
    or the scenario)."""
    sel = sizes(df)
    sel = sel.drop(columns=[c for c in ("solver", "scenario", "offset", "warm_start", "velocity_updater")
                            if c in sel.columns])
    return series(sel, ["formulation"])


def fastest(all_series: list[Series], key: str = "solve_time_median_s") -> Series | None:
    """The series with the lowest ``key`` at the largest size that more than one
    series measured; when no size is shared, the one lowest at its own largest size."""
    measured = [s for s in all_series if np.isfinite(s.values(key)).any()]
    if not measured:
        return None
    counts: dict[int, int] = {}
    for s in measured:
        for n, v in zip(s.sizes, s.values(key)):
            if np.isfinite(v):
                counts[n] = counts.get(n, 0) + 1
    shared = [n for n, c in counts.items() if c > 1]
    if shared:
        at = max(shared)
        best = {s.label: v for s in measured for n, v in zip(s.sizes, s.values(key)) if n == at and np.isfinite(v)}
        return next(s for s in measured if s.label == min(best, key=best.get))
    return min(measured, key=lambda s: s.values(key)[np.isfinite(s.values(key))][-1])


#: a growth exponent is fitted over this many formation sizes at least (fewer: left out)
MIN_FIT_SIZES = 5


def growth(s: Series, key: str = "solve_time_median_s", min_size: int = 16) -> tuple[float, list[int]] | None:
    """The exponent b of ``key`` ~ members^b fitted on log-log over the sizes >=
    ``min_size`` (with the sizes used), or None with fewer than MIN_FIT_SIZES such sizes."""
    n = np.array(s.sizes, dtype=float)
    y = s.values(key)
    ok = (n >= min_size) & np.isfinite(y) & (y > 0)
    if len(np.unique(n[ok])) < MIN_FIT_SIZES:
        return None
    slope = np.polyfit(np.log(n[ok]), np.log(y[ok]), 1)[0]
    return float(slope), [int(v) for v in n[ok]]


# ---------------------------------------------------------------- solver comparison (qpbenchmark)
#: The shift of the shifted geometric mean of solve times, in seconds. qpbenchmark
#: (github.com/qpsolvers/qpbenchmark) computes its runtime figure with
#: ``shgeom(v, sh) = exp(mean(log(v + sh))) - sh`` (qpbenchmark/shgeom.py, which
#: refuses sh < 1) and ``shift=10.0`` on runtimes in seconds
#: (qpbenchmark/report.py, ``build_shgeom_df(metric="runtime", shift=10.0, ...)``;
#: the report says "The shift is sh = 10"), counts an unsolved problem at the time
#: limit, and divides every solver's mean by the best one's
#: (results.py, ``get_shgeom_for_metric_and_settings``). We keep their definition
#: and their shift. Against solve times of milliseconds a 10 s shift dominates:
#: the figure is then close to the ratio of arithmetic means (failures counted at
#: the time limit), not of geometric means.
SHGEOM_SHIFT_S = 10.0


def shifted_geometric_mean(values, shift: float = SHGEOM_SHIFT_S) -> float:
    """qpbenchmark's shifted geometric mean ``exp(mean(log(v + shift))) - shift``
    of nonnegative ``values`` (NaN when there are none)."""
    v = np.asarray(values, dtype=float)
    if v.size == 0:
        return float("nan")
    if (v < 0).any() or not np.isfinite(v).all():
        raise ValueError("the shifted geometric mean takes finite nonnegative values")
    if shift < 1.0:
        raise ValueError(f"shift {shift} < 1 (qpbenchmark refuses it too)")
    return float(np.exp(np.mean(np.log(v + shift))) - shift)


def controller_steps(steps: pd.DataFrame) -> pd.DataFrame:
    """One row per control step (the V_c row, craft 0, as hoverform.metrics counts them)."""
    if "craft" in steps.columns:
        steps = steps[steps["craft"] == 0]
    return steps.drop_duplicates("step") if "step" in steps.columns else steps


def step_success(steps: pd.DataFrame) -> pd.Series:
    """Per control step: solved and converged. ``solver_result`` where the steps
    table has it (converged, or a failed RTI QP rescued by the full NLP; braking
    after OFF is no solve and counts as none), else ``solver_ok`` alone (older records)."""
    ok = steps["solver_ok"].fillna(False).astype(bool) if "solver_ok" in steps.columns \
        else pd.Series(True, index=steps.index)
    if "solver_result" in steps.columns:
        res = steps["solver_result"]
        ok &= res.isin(("converged", "rescued", "none")) | res.isna()     # NaN: a record without the column
    return ok


def penalised_solve_times(steps: pd.DataFrame, time_limit: float) -> np.ndarray:
    """Solve time of every step, a step that was not a success counted at
    ``time_limit`` (or its own time, if longer), as qpbenchmark counts an
    unsolved problem at its time limit."""
    t = pd.to_numeric(steps["solve_time"], errors="coerce").to_numpy(dtype=float)
    ok = step_success(steps).to_numpy()
    t = np.where(np.isfinite(t), np.maximum(t, 0.0), time_limit)
    return np.where(ok, t, np.maximum(t, time_limit))


def _record_success(rows: pd.DataFrame) -> float | None:
    """Success share from the records' counts: steps minus ``solver_failures``
    minus ``solver_unconverged`` (solved but stopped short of convergence; 0
    where the record predates it), over steps."""
    if "n_steps" not in rows.columns or "solver_failures" not in rows.columns:
        return None
    n = pd.to_numeric(rows["n_steps"], errors="coerce")
    fail = pd.to_numeric(rows["solver_failures"], errors="coerce")
    unconv = pd.to_numeric(rows["solver_unconverged"], errors="coerce").fillna(0) \
        if "solver_unconverged" in rows.columns else 0
    good = (n - fail - unconv).clip(lower=0)
    keep = n.gt(0) & fail.notna()
    if not keep.any():
        return None
    return float(good[keep].sum() / n[keep].sum())


@dataclass
class Comparison:
    """qpbenchmark's two figures for one group: success share of its steps and
    the shifted geometric mean of its solve times over the best group's."""

    success: float | None = None          # share in [0, 1]
    shgeom_s: float | None = None         # shifted geometric mean (s)
    shgeom_ratio: float | None = None     # over the best of its scenario and configuration


def compare(st: Study, steps_of) -> dict[int, Comparison]:
    """qpbenchmark's success rate and normalised shifted geometric mean of the
    solve time, per group of ``st`` (keyed by group index). ``steps_of(job)``:
    the job's steps table or None. The steps of a group's records are pooled;
    success falls back to the records' counts where no steps table is readable.
    The ratio is taken against the lowest mean among the groups of the same
    configuration (the study's other varying columns), so per scenario."""
    out: dict[int, Comparison] = {}
    for i, g in enumerate(st.groups):
        parts = []
        for job, ts in zip(g.rows["_job"], pd.to_numeric(g.rows["sample_time_s"], errors="coerce")):
            steps = steps_of(job)
            if steps is not None and len(steps) and "solve_time" in steps.columns:
                parts.append((controller_steps(steps), float(ts)))
        c = Comparison()
        if parts:
            ok = np.concatenate([step_success(s).to_numpy() for s, _ in parts])
            c.success = float(ok.mean()) if len(ok) else None
            if all(np.isfinite(ts) for _, ts in parts):
                c.shgeom_s = shifted_geometric_mean(
                    np.concatenate([penalised_solve_times(s, ts) for s, ts in parts]))
        else:
            c.success = _record_success(g.rows)
        out[i] = c
    best: dict[str, float] = {}
    for i, g in enumerate(st.groups):
        v = out[i].shgeom_s
        if v is not None and np.isfinite(v):
            key = st.label(g, with_column=False)
            best[key] = min(best.get(key, np.inf), v)
    for i, g in enumerate(st.groups):
        v, b = out[i].shgeom_s, best.get(st.label(g, with_column=False))
        if v is not None and b is not None and b > 0:
            out[i].shgeom_ratio = v / b
    return out
