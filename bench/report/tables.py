"""The report's tables as rows of formatted cells (ours beside the thesis's)."""

from __future__ import annotations

from functools import partial

import pandas as pd

from . import fmt, thesis
from .studies import Group, Study

#: (label, record key, formatter) of the run figures the study tables show
TIME = [("mean solve time (s)", "solve_time_mean_s", fmt.num),
        ("median solve time (s)", "solve_time_median_s", fmt.num),
        ("p95 solve time (s)", "solve_time_p95_s", fmt.num),
        ("max solve time (s)", "solve_time_max_s", fmt.num),
        ("steps over Ts", "rt_violations", fmt.integer)]
ERRORS = [("max position error (m)", "pos_err_max_m", fmt.num),
          ("mean position error (m)", "pos_err_mean_m", fmt.num),
          ("max formation error (m)", "formation_err_max_m", fmt.num),
          ("mean formation error (m)", "formation_err_mean_m", fmt.num),
          ("max E_kc (m)", "ekc_max_m", fmt.num),
          ("mean E_kc (m)", "ekc_mean_m", fmt.num)]

#: Table 4-3's rows (label, the thesis's key, our key), then the rows only we have (no thesis key):
#: the thesis's "position error in formation" is its E_kc, so it is compared with our E_kc
TABLE_4_3_ROWS = [("status", None, "status", fmt.text),
                  ("max computation time (s)", "solve_time_max_s", "solve_time_max_s", fmt.num),
                  ("mean computation time (s)", "solve_time_mean_s", "solve_time_mean_s", fmt.num),
                  ("max position error in formation, E_kc (m)", "pos_err_max_m", "ekc_max_m", fmt.num),
                  ("mean position error in formation, E_kc (m)", "pos_err_mean_m", "ekc_mean_m", fmt.num),
                  ("max vector formation error (m)", None, "formation_err_max_m", fmt.num),
                  ("mean vector formation error (m)", None, "formation_err_mean_m", fmt.num),
                  ("max lateral error |d - d_ref| (m)", None, "pos_err_max_m", fmt.num),
                  ("median computation time (s)", None, "solve_time_median_s", fmt.num),
                  ("p95 computation time (s)", None, "solve_time_p95_s", fmt.num),
                  ("steps over Ts", None, "rt_violations", fmt.integer),
                  ("runs", None, "runs", fmt.integer)]


def cells(g: Group, spec) -> dict:
    return {label: f(g.figures.get(key)) for label, key, f in spec}


def _base(study: Study, g: Group, name: str) -> dict:
    return {name: study.label(g), "runs": fmt.integer(g.figures["runs"]),
            "status": fmt.text(g.figures.get("status"))}


# ---------------------------------------------------------------- provenance
def machines(df: pd.DataFrame) -> list[str]:
    """Distinct machines of the records: 'cpu, N cores, M GB (host)'."""
    def col(*names):
        for n in names:
            if n in df.columns:
                return df[n]
        machine = df["machine"] if "machine" in df.columns else None
        if machine is not None:
            key = names[0].replace("machine_", "")
            return machine.map(lambda m: m.get(key) if isinstance(m, dict) else None)
        return pd.Series(None, df.index)

    parts = pd.DataFrame({
        "cpu": col("cpu_model", "machine_cpu", "cpu"),
        "cores": col("cpu_cores", "machine_cores", "cores"),
        "mem": col("memory_gb", "machine_memory_gb"),
        "host": col("hostname", "machine_hostname")})
    out = []
    for _, r in parts.astype(object).drop_duplicates().iterrows():
        desc = fmt.text(r["cpu"])
        if not fmt.missing(r["cores"]):
            desc += f", {fmt.integer(r['cores'])} cores"
        if not fmt.missing(r["mem"]):
            desc += f", {fmt.num(r['mem'], 1)} GB"
        if not fmt.missing(r["host"]):
            desc += f" ({r['host']})"
        out.append(desc)
    return out


def distinct(df: pd.DataFrame, column: str) -> list[str]:
    if column not in df.columns:
        return []
    return sorted({str(v) for v in df[column].dropna()})


# ---------------------------------------------------------------- Table 3-1
def thesis_table_3_1() -> list[dict]:
    rows = [{"": "states", "time domain": "8", "spatial domain": "5"}]
    for key, (label, _, _) in thesis.TABLE_3_1.items():
        rows.append({"": label, "time domain": thesis.formula("time", key, 1, 1)[1],
                     "spatial domain": thesis.formula("spatial", key, 1, 1)[1]})
    return rows


def size_rows(df: pd.DataFrame) -> list[dict]:
    """Ours against Table 3-1's formula (m = n_vehicles, n = n_points) per formulation and size."""
    keys = ["formulation", "n_vehicles", "n_points"]
    df = df.dropna(subset=[k for k in keys if k in df.columns])
    shapes = "formation_kind" in df.columns and df["formation_kind"].nunique() > 1
    keys += ["formation_kind"] if shapes else []
    rows = []
    for values, g in df.groupby(keys, sort=True):
        form, m, n = values[:3]
        row = {"formulation": form, "m": fmt.integer(m), "n": fmt.integer(n)}
        if shapes:
            row["formation"] = values[3]
        row["states"] = _mean_int(g, "n_states")
        row["thesis states"] = str(thesis.STATES.get(form, fmt.DASH))
        for key, (label, _, _) in thesis.TABLE_3_1.items():
            row[label] = _mean_int(g, key)
            ref = thesis.formula(form, key, int(m), int(n))
            row[f"thesis {label}"] = f"{ref[0]} ({ref[1]})" if ref else fmt.DASH
        row["constraints"] = _mean_int(g, "nlp_constraints")
        row["nonzeros"] = _mean_int(g, "nlp_nonzeros")
        rows.append(row)
    return rows


def _mean_int(g: pd.DataFrame, key: str) -> str:
    return fmt.integer(pd.to_numeric(g[key], errors="coerce").mean()) if key in g else fmt.DASH


# ---------------------------------------------------------------- Table 4-3
def offset_rows(study: Study) -> list[dict]:
    """Table 4-3's layout: a row per figure; thesis and ours side by side per offset."""
    columns = []
    for offset in ("exact", "approximated"):
        if offset in thesis.TABLE_4_3:
            columns.append((f"thesis: {thesis.OFFSET_NAMES[offset]}", None, offset))
        for g in study.groups:
            if str(g.key["offset"]) == offset:
                columns.append((f"ours: {study.label(g)}", g, offset))
    for g in study.groups:          # offsets the thesis does not have
        if str(g.key["offset"]) not in thesis.TABLE_4_3:
            columns.append((f"ours: {study.label(g)}", g, g.key["offset"]))
    rows = []
    for label, thesis_key, key, f in TABLE_4_3_ROWS:
        row = {"": label}
        for title, g, offset in columns:
            if g is None:
                value = thesis.TABLE_4_3[offset].get(thesis_key) if thesis_key else None
            else:
                value = g.figures.get(key)
            row[title] = f(value)
        rows.append(row)
    return rows


# ---------------------------------------------------------------- studies
SUCCESS_LABEL = "success rate (%)"
SHGEOM_LABEL = "solve time shgeom (× best)"


def comparison_cells(c) -> dict:
    """qpbenchmark's figures of one group (a :class:`studies.Comparison` or None)."""
    success = None if c is None or c.success is None else 100 * c.success
    return {SUCCESS_LABEL: fmt.num(success, 1), SHGEOM_LABEL: fmt.sig(None if c is None else c.shgeom_ratio)}


def _with_comparison(cells_: dict, after: str, c) -> dict:
    """``cells_`` with the comparison cells inserted after the column ``after``."""
    out = {}
    for k, v in cells_.items():
        out[k] = v
        if k == after:
            out.update(comparison_cells(c))
    return out


def solver_rows(study: Study, comparison: dict | None = None) -> list[dict]:
    """One row per solver; ``comparison``: group index -> :class:`studies.Comparison`
    (success rate and shifted geometric mean beside the median)."""
    comparison = comparison or {}
    rows = [{**_base(study, g, "solver"),
             **_with_comparison(cells(g, TIME), "median solve time (s)", comparison.get(i)),
             "solver failures": fmt.integer(g.figures.get("solver_failures")),
             "solver unconverged": fmt.integer(g.figures.get("solver_unconverged")),
             **cells(g, ERRORS[:1] + ERRORS[2:3]),
             "mean objective": fmt.num(g.figures.get("objective_mean"), 6)} for i, g in enumerate(study.groups)]
    for offset, ref in thesis.TABLE_4_3.items():
        rows.append({"solver": f"SNOPT, {thesis.OFFSET_NAMES[offset]} (thesis, Table 4-3)",
                     "mean solve time (s)": fmt.num(ref["solve_time_mean_s"]),
                     "max solve time (s)": fmt.num(ref["solve_time_max_s"]),
                     "max position error (m)": fmt.num(ref["pos_err_max_m"])})
    return rows


def updater_rows(study: Study) -> list[dict]:
    return [{**_base(study, g, "velocity updater"), **cells(g, ERRORS),
             "mean solve time (s)": fmt.num(g.figures.get("solve_time_mean_s")),
             "min separation (m)": fmt.num(g.figures.get("min_separation_m"))} for g in study.groups]


def warm_rows(study: Study) -> list[dict]:
    return [{**_base(study, g, "start"), **cells(g, TIME),
             "mean iterations": fmt.num(g.figures.get("iterations_mean"), 1),
             **cells(g, ERRORS[:1] + ERRORS[2:3])} for g in study.groups]


def case_rows(study: Study, extra) -> list[dict]:
    """Key figures of a test case's groups; ``extra``: more (label, key, formatter)."""
    spec = [("steps", "n_steps", fmt.integer), ("end of V_c (m)", "end_s_m", fmt.num)] + \
        ERRORS[:1] + ERRORS[2:3] + ERRORS[4:5] + \
        [("min separation (m)", "min_separation_m", fmt.num), ("mean solve time (s)", "solve_time_mean_s", fmt.num)] + \
        list(extra)
    return [{**_base(study, g, "run"), **cells(g, spec)} for g in study.groups]


# ---------------------------------------------------------------- every run
RUN_COLUMNS = [("task", "task", fmt.text), ("study", "study", fmt.text), ("scenario", "scenario", fmt.text),
               ("formulation", "formulation", fmt.text), ("solver", "solver", fmt.text),
               ("offset", "offset", fmt.text), ("warm", "warm_start", fmt.yes_no),
               ("updater", "velocity_updater", fmt.yes_no), ("m", "n_vehicles", fmt.integer),
               ("n", "n_points", fmt.integer), ("status", "status", fmt.text),
               ("steps", "n_steps", fmt.integer), ("mean solve (s)", "solve_time_mean_s", fmt.num),
               ("max solve (s)", "solve_time_max_s", fmt.num), ("over Ts", "rt_violations", fmt.integer),
               ("max pos err (m)", "pos_err_max_m", fmt.num),
               ("max form err (m)", "formation_err_max_m", fmt.num),
               ("constraints", "nlp_constraints", fmt.integer)]


def run_rows(df: pd.DataFrame, recordings: dict) -> list[dict]:
    rows = []
    for _, r in df.sort_values(["task", "job_dir"], kind="stable").iterrows():
        row = {"run_id": fmt.text(r.get("run_id"))[:10]}
        row.update({label: f(r.get(key)) for label, key, f in RUN_COLUMNS})
        row["recording"] = recordings.get(r["_job"], fmt.DASH)
        row["code"] = "stale" if bool(r.get("code_stale", False)) else ""
        row["error"] = fmt.text(r.get("error"), 60)
        row["job"] = fmt.text(r.get("job_dir"))
        rows.append(row)
    return rows


# ---------------------------------------------------------------- speed
#: the speed table's figures: (label, record key, formatter); times in ms
SPEED = [("steps", "n_steps", fmt.integer),
         ("solve median (ms)", "solve_time_median_s", fmt.ms),
         ("solve p95 (ms)", "solve_time_p95_s", fmt.ms),
         ("solve max (ms)", "solve_time_max_s", fmt.ms),
         ("solve mean (ms)", "solve_time_mean_s", fmt.ms),
         ("step median (ms)", "step_time_median_s", fmt.ms),
         ("step max (ms)", "step_time_max_s", fmt.ms),
         ("steps over Ts", "rt_violations", fmt.integer)]
SPEED_AFTER = [("iterations (mean)", "iterations_mean", partial(fmt.num, digits=1)),
               ("objective (mean)", "objective_mean", partial(fmt.num, digits=6)),
               ("max formation error (m)", "formation_err_max_m", fmt.num),
               ("max position error (m)", "pos_err_max_m", fmt.num)]
RATIO_LABEL = "× faster than IPOPT"


def speed_rows(study: Study, ratios: dict, context: bool = True, comparison: dict | None = None) -> list[dict]:
    """One row per solver (``ratios``: group index -> IPOPT median / this median;
    ``comparison``: group index -> :class:`studies.Comparison`, shown beside the
    median), then (``context``) the thesis's SNOPT figures as a row from other hardware."""
    comparison = comparison or {}
    rows = []
    for i, g in enumerate(study.groups):
        row = {"solver": fmt.text(g.key["solver"])}
        if study.others:
            row["configuration"] = study.label(g, with_column=False)
        row.update({"runs": fmt.integer(g.figures["runs"]), "status": fmt.text(g.figures.get("status"))})
        row.update(_with_comparison(cells(g, SPEED), "solve median (ms)", comparison.get(i)))
        row[RATIO_LABEL] = fmt.sig(ratios.get(i))
        row.update(cells(g, SPEED_AFTER))
        rows.append(row)
    if not context:
        return rows
    ref = thesis.TABLE_4_3["approximated"]
    rows.append({"solver": f"SNOPT, {thesis.OFFSET_NAMES['approximated']} (thesis Table 4-3; "
                           f"other hardware: {thesis.SPEED_MACHINE})",
                 "solve max (ms)": fmt.ms(ref["solve_time_max_s"]),
                 "solve mean (ms)": fmt.ms(ref["solve_time_mean_s"]),
                 "max position error (m)": fmt.num(ref["pos_err_max_m"])})
    return rows


def breakdown(g: Group) -> dict:
    """Mean times of one step (s): params, solve, extract, the rest of the loop
    (step time - the three; None without a step time) and the step."""
    f = g.figures
    parts = {k: f.get(f"t_{k}_mean_s") for k in ("params", "solve", "extract")}
    step = f.get("step_time_mean_s")
    known = [v for v in parts.values() if not fmt.missing(v)]
    rest = None if fmt.missing(step) or len(known) < 3 else max(float(step) - sum(known), 0.0)
    return {**parts, "rest": rest, "step": step}


def breakdown_rows(study: Study) -> list[dict]:
    rows = []
    for g in study.groups:
        b = breakdown(g)
        share = (None if fmt.missing(b["step"]) or fmt.missing(b["solve"]) or not b["step"]
                 else 100 * float(b["solve"]) / float(b["step"]))
        label, config = fmt.text(g.key["solver"]), study.label(g, with_column=False)
        rows.append({"solver": f"{label} ({config})" if config else label,
                     "status": fmt.text(g.figures.get("status")),
                     "parameters (ms)": fmt.ms(b["params"]), "solve (ms)": fmt.ms(b["solve"]),
                     "extract (ms)": fmt.ms(b["extract"]), "rest of the loop (ms)": fmt.ms(b["rest"]),
                     "whole step (ms)": fmt.ms(b["step"]),
                     "solve share of the step": fmt.DASH if share is None else f"{fmt.sig(share, 2)} %",
                     "max formation error (m)": fmt.num(g.figures.get("formation_err_max_m"))})
    return rows


def realtime_rows(entries, solvers) -> tuple[list[dict], list]:
    """Scenario x solver: steps over Ts and max solve time of each of ``solvers``;
    ``entries``: (scenario, Study or None: not measured). Returns (rows,
    [(scenario label, solver, rt_violations or None: not measured)])."""
    rows, verdicts = [], []
    for scenario, st in entries:
        configs: dict[str, dict] = {}
        for g in (st.groups if st is not None else []):
            configs.setdefault(st.label(g, with_column=False), {})[str(g.key["solver"])] = g
        for config, by_solver in (configs or {"": {}}).items():
            label = f"{scenario} ({config})" if config else scenario
            row = {"scenario": label}
            for solver in solvers:
                g = by_solver.get(solver)
                f = g.figures if g is not None else {}
                row[f"{solver}: status"] = fmt.text(f.get("status"))
                row[f"{solver}: steps over Ts"] = fmt.integer(f.get("rt_violations"))
                row[f"{solver}: max solve (ms)"] = fmt.ms(f.get("solve_time_max_s"))
                row[f"{solver}: max formation error (m)"] = fmt.num(f.get("formation_err_max_m"))
                viol = f.get("rt_violations")
                verdicts.append((label, solver, None if fmt.missing(viol) else int(viol)))
            rows.append(row)
    return rows, verdicts


# ---------------------------------------------------------------- scaling
def _under_ts(f: dict) -> bool | None:
    """Every step under Ts: no solve over Ts and, where recorded, no controller step over Ts."""
    viol, step_max, ts = f.get("rt_violations"), f.get("step_time_max_s"), f.get("sample_time_s")
    if fmt.missing(viol):
        return None
    if int(viol) > 0:
        return False
    if fmt.missing(step_max) or fmt.missing(ts):
        return True
    return float(step_max) <= float(ts)


def scaling_rows(all_series) -> list[dict]:
    """One row per formation size and series, ascending in size."""
    rows = []
    for s in all_series:
        for n, p in zip(s.sizes, s.points):
            f = p.figures
            rows.append((n, s.label, {
                "members": str(n), "vehicles": fmt.integer(f.get("n_vehicles")),
                "solver, formulation": fmt.text(s.label), "runs": fmt.integer(f["runs"]),
                "status": fmt.text(f.get("status")), "reached end": fmt.yes_no(f.get("reached_end")),
                "steps": fmt.integer(f.get("n_steps")),
                "max formation error (m)": fmt.num(f.get("formation_err_max_m")),
                "solve median (ms)": fmt.ms(f.get("solve_time_median_s")),
                "solve max (ms)": fmt.ms(f.get("solve_time_max_s")),
                "step median (ms)": fmt.ms(f.get("step_time_median_s")),
                "step max (ms)": fmt.ms(f.get("step_time_max_s")),
                "all steps under Ts": fmt.yes_no(_under_ts(f))}))
    return [r for _, _, r in sorted(rows, key=lambda t: (t[0], t[1]))]


NLP_GROWTH = [("variables", "nlp_variables"), ("constraints", "nlp_constraints"),
              ("nonzeros", "nlp_nonzeros"), ("dynamic equations", "n_dynamic_eqs"),
              ("initial conditions", "n_initial_conditions"), ("bounds", "nlp_bounds")]


def nlp_growth_rows(all_series) -> list[dict]:
    """NLP size per formation size and series (formulation, n), ascending in size."""
    rows = []
    for s in all_series:
        for n, p in zip(s.sizes, s.points):
            row = {"members": str(n), "vehicles": fmt.integer(p.figures.get("n_vehicles")),
                   "formulation": fmt.text(s.label)}
            row.update({label: fmt.integer(p.figures.get(key)) for label, key in NLP_GROWTH})
            rows.append((n, s.label, row))
    return [r for _, _, r in sorted(rows, key=lambda t: (t[0], t[1]))]
