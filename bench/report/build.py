"""Assemble REPORT.md and its figures from the files of one or more sweeps."""

from __future__ import annotations

from dataclasses import dataclass
from functools import partial
from pathlib import Path

import pandas as pd

from bench import records as rec
from bench import rerun_log

from . import figures, fmt, load, studies, tables, thesis, tradeoff

REPORT_FILE = "REPORT.md"
FIG_DIR = "figures"
CASES = ("disturbance", "line_start", "failure")
STOPPED_MPS = 0.01   # |u|, |v| below this at the last step: the craft has stopped


@dataclass
class Ctx:
    sweep: load.Records
    out: Path

    @property
    def df(self) -> pd.DataFrame:
        return self.sweep.records

    def image(self, path: Path | None, caption: str) -> str:
        if path is None:
            return f"*{caption}: no step data to plot.*"
        return f"![{caption}]({path.relative_to(self.out).as_posix()})"

    def fig(self, name: str) -> Path:
        return self.out / FIG_DIR / f"{name}.png"

    def steps_of(self, group: studies.Group):
        """(job, steps) of the group's first job with readable steps, else (None, None)."""
        for job in group.jobs:
            steps = load.steps(self.sweep, job)
            if steps is not None and len(steps):
                return job, steps
        return None, None


def _skip(what: str) -> str:
    return f"*Skipped: {what}.*"


def _machines_line(rows: pd.DataFrame) -> str:
    ours = "; ".join(tables.machines(rows)) or fmt.DASH
    solvers = ", ".join(tables.distinct(rows, "solver")) or fmt.DASH
    return f"Ours: {ours} (solver: {solvers}). Thesis: {thesis.MACHINE}."


def _rows_of(study: studies.Study) -> pd.DataFrame:
    return pd.concat([g.rows for g in study.groups], ignore_index=True)


# ---------------------------------------------------------------- sections
def header(ctx: Ctx) -> str:
    df = ctx.df
    tasks = df["task"].fillna("run").value_counts() if "task" in df.columns else pd.Series(dtype=int)
    shas = [s[:10] for s in tables.distinct(df, "git_sha")]
    lines = ["# hoverform benchmark report", "",
             "Regenerated from the sweep files only (`result.json`, `steps.parquet`, `run.rrd`); "
             "thesis figures (Siddaramappa 2015) beside ours.", "",
             f"- sweeps: {', '.join(f'`{d}`' for d in ctx.sweep.dirs)}",
             f"- records: {len(df)} ({', '.join(f'{n} {t}' for t, n in tasks.items())}); "
             f"skipped files: {len(ctx.sweep.warnings)}",
             f"- machines: {'; '.join(tables.machines(df)) or fmt.DASH}",
             f"- thesis machine: {thesis.MACHINE}",
             f"- git: {', '.join(shas) or fmt.DASH}"]
    stale = df[df["code_stale"]] if "code_stale" in df.columns else df.iloc[:0]
    if len(stale):
        unknown = (stale["code_hash"].map(lambda v: not isinstance(v, str)) if "code_hash" in stale.columns
                   else pd.Series(True, index=stale.index))
        lines.append(f"- **code: {len(stale)} of {len(df)} records are stale**: "
                     + "; ".join(part for part in (
                         f"{(~unknown).sum()} from other hoverform code than the rest (`code_hash`)" if (~unknown).any() else "",
                         f"{unknown.sum()} of unknown code (no `code_hash`: recorded before code hashes)" if unknown.any() else "")
                         if part)
                     + f" ({', '.join(f'`{j}`' for j in stale['job_dir'][:20])}{', ...' if len(stale) > 20 else ''}); "
                     "marked `stale` in Every run")
    return "\n".join(lines)


def section_sizes(ctx: Ctx) -> str:
    out = ["## 1. NLP size of both formulations (Table 3-1, Fig. 3-13)", ""]
    df = studies.sizes(ctx.df)
    out += ["Thesis Table 3-1 (m vehicles, n collocation points):", "",
            fmt.table(tables.thesis_table_3_1()), ""]
    if df.empty:
        return "\n".join(out + [_skip("no `task=size` records")])
    out += [f"Ours, counted from the built NLPs ({len(df)} records), beside the thesis's formula:", "",
            fmt.table(tables.size_rows(df)), "",
            ctx.image(figures.sizes(df, ctx.fig("fig_3_13_constraints")),
                      "constraints vs number of vehicles (log-log)")]
    return "\n".join(out)


def section_offset(ctx: Ctx) -> str:
    out = ["## 2. Exact vs approximated offset (Table 4-3, nominal)", ""]
    st = studies.study(ctx.df, "nominal", "offset")
    if st is None:
        return "\n".join(out + [_skip("no nominal runs differing only in the offset")])
    g0 = st.groups[0].rows.iloc[0] if st.groups else None
    cap = ("" if g0 is None else
           f"Ours: N = {g0.get('n_points')} {g0.get('nodes')} points, H = {g0.get('horizon_m')} m, "
           f"Ts = {g0.get('sample_time_s')} s, solver {g0.get('solver')}, the {g0.get('vehicle', 'mvwt')} craft and "
           "the library's weights (README, departures); the thesis: SNOPT, Table 4-2, its own craft. ")
    out += [_machines_line(_rows_of(st)), "", fmt.table(tables.offset_rows(st)), "",
            cap + "The thesis's *position error in formation* is compared with our E_kc (the same "
            "measure: |r_k| - |p_k - p_c|) and beside it the stricter vector formation error of spec 8; "
            "our lateral error |d - d_ref| (to the exact reference) is listed apart."]
    return "\n".join(out)


def _over_path_figure(ctx: Ctx, st: studies.Study, column: str, how: str, ylabel: str, title: str,
                      name: str, hline=None, log: bool = False, label=None, outside: bool = False) -> str:
    lines = []
    for g in st.groups:
        _, steps = ctx.steps_of(g)
        if steps is not None:
            lines.append((label(g) if label else st.label(g), figures.per_step(steps, column, how)))
    return ctx.image(figures.over_path(lines, ylabel, title, ctx.fig(name), hline, log, outside), title)


def _ts_line(rows: pd.DataFrame):
    ts = tables.distinct(rows, "sample_time_s")
    return (float(ts[0]), f"Ts = {ts[0]} s") if len(ts) == 1 else None


@dataclass(frozen=True)
class StudySpec:
    """One nominal-case study: the column it varies, its table, its figure over s."""

    title: str
    column: str
    what: str                 # "the solver": for the skip line
    claim: str                # the thesis's finding
    rows: object              # tables.*_rows(study) -> list[dict]
    column_plotted: str       # steps column of the figure
    how: str                  # "vc": V_c's value; "max": max |value| over members
    ylabel: str
    fig_title: str
    fig_name: str
    bound: bool = False       # draw the 5 cm bound (else Ts)
    log: bool = False
    comparison: bool = False  # rows(study, comparison): qpbenchmark's success rate and shgeom


STUDIES = (
    StudySpec("## 3. Solver comparison (4-1-2, nominal)", "solver", "the solver", thesis.SOLVERS,
              tables.solver_rows, "solve_time", "vc", "solve time (s)", "solve time per step",
              "solver_solve_time", log=True, comparison=True),
    StudySpec("## 4. Velocity updater on/off (4-1-3, nominal)", "velocity_updater", "the velocity updater",
              thesis.UPDATER, tables.updater_rows, "formation_err", "max", "max formation error (m)",
              "formation error (max over members)", "updater_formation_err", bound=True),
    StudySpec("## 5. Warm vs cold start (4-1-4, nominal)", "warm_start", "warm/cold start", thesis.WARM,
              tables.warm_rows, "solve_time", "vc", "solve time (s)", "solve time per step",
              "warm_solve_time", log=True),
)


#: what the two qpbenchmark columns of the solver tables mean
COMPARISON_NOTE = (
    f"*{tables.SUCCESS_LABEL}*: the share of control steps the solver solved and converged "
    "(`solver_ok` and `solver_result` of steps.parquet; `solver_ok` alone where a record has no "
    "`solver_result`; from the records' `solver_failures` and `solver_unconverged` where there is no "
    f"steps table). *{tables.SHGEOM_LABEL}*: the shifted geometric mean of the per-step solve times, "
    "exp(mean(log(t + sh))) - sh, over the lowest one among the runs of the same scenario and configuration, "
    f"as qpbenchmark reports it (shift sh = {studies.SHGEOM_SHIFT_S:g} s, theirs; a step that was not a "
    "success counts at the sample time Ts, or its own time if longer, as qpbenchmark counts an unsolved "
    "problem at its time limit). 1 is the best; with sh = 10 s against millisecond solves the figure is "
    "close to the ratio of mean solve times.")


def _comparison(ctx: Ctx, st: studies.Study) -> dict:
    return studies.compare(st, partial(load.steps, ctx.sweep))


def section_study(ctx: Ctx, spec: StudySpec) -> str:
    out = [spec.title, ""]
    st = studies.study(ctx.df, "nominal", spec.column)
    if st is None:
        return "\n".join(out + [_skip(f"no nominal runs differing only in {spec.what}")])
    rows = _rows_of(st)
    hline = (thesis.ERROR_BOUND_M, "5 cm bound") if spec.bound else _ts_line(rows)
    table = spec.rows(st, _comparison(ctx, st)) if spec.comparison else spec.rows(st)
    out += [_machines_line(rows), f"Thesis {spec.claim}", ""]
    out += [COMPARISON_NOTE, ""] if spec.comparison else []
    out += [fmt.table(table), "",
            _over_path_figure(ctx, st, spec.column_plotted, spec.how, spec.ylabel, spec.fig_title,
                              spec.fig_name, hline, spec.log)]
    return "\n".join(out)


# ---------------------------------------------------------------- test cases
CASE_EXTRA = {
    "disturbance": [("recovery lengths (m)", "recovery_lengths_m", fmt.numbers)],
    "line_start": [("converge length, E_kc (m)", "converge_length_m", fmt.num),
                   ("converge length, vector (m)", "converge_length_vector_m", fmt.num)],
    "failure": [("all stopped", "all_stopped", fmt.yes_no), ("reached end", "reached_end", fmt.yes_no)],
}


def _stopped(g: studies.Group, steps) -> bool | None:
    if "all_stopped" in g.figures and g.figures["all_stopped"] is not None:
        return bool(g.figures["all_stopped"])
    if steps is None or not {"u", "v"} <= set(steps.columns):
        return None
    last = steps[steps["step"] == steps["step"].max()]
    return bool((last[["u", "v"]].abs() < STOPPED_MPS).all().all())


def case_notes(scenario: str, st: studies.Study, ctx: Ctx) -> list[str]:
    """The sentence per group that sets our figure beside the thesis's."""
    notes = []
    for g in st.groups:
        f, others = g.figures, st.label(g, with_column=False)
        label = f"{scenario} ({others})" if others else scenario
        if scenario == "line_start":
            notes.append(f"- {label}: path length to get inside 5 cm: ours "
                         f"{fmt.num(f.get('converge_length_m'))} m (E_kc), "
                         f"{fmt.num(f.get('converge_length_vector_m'))} m (vector error); "
                         f"thesis {thesis.LINE_START_CONVERGE_M:.4f} m.")
        elif scenario == "failure":
            _, steps = ctx.steps_of(g)
            worst = max((v for v in (f.get("formation_err_max_m"), f.get("ekc_max_m"))
                         if not fmt.missing(v)), default=None)
            exceeds = fmt.DASH if worst is None else fmt.yes_no(worst > thesis.ERROR_BOUND_M)
            notes.append(f"- {label}: all craft stopped: {fmt.yes_no(_stopped(g, steps))}; max error "
                         f"{fmt.num(worst)} m, exceeds 5 cm: {exceeds}. Thesis {thesis.FAILURE}")
        elif scenario == "disturbance":
            notes.append(f"- {label}: max formation error {fmt.num(f.get('formation_err_max_m'))} m, "
                         f"recovery lengths {fmt.numbers(f.get('recovery_lengths_m'))} m. "
                         f"Thesis {thesis.DISTURBANCE}")
    return notes


def _case_figures(ctx: Ctx, scenario: str, g: studies.Group, st: studies.Study) -> list[str]:
    job, steps = ctx.steps_of(g)
    if steps is None:
        return [_skip(f"no readable steps.parquet for {scenario}")]
    events = load.scenario_events(job)
    others = st.label(g, with_column=False)
    title = f"{scenario} ({others})" if others else scenario
    name = f"case_{scenario}"
    plots = [
        (figures.case_xy(steps, events, title, ctx.fig(f"{name}_xy")), "x-y paths"),
        (figures.case_members(steps, "lat_err", "lateral error d - d_ref (m)", f"{title}: lateral error",
                              ctx.fig(f"{name}_lat_err"), events), "lateral error"),
        (figures.case_members(steps, "formation_err", "formation error (m)", f"{title}: formation error",
                              ctx.fig(f"{name}_formation_err"), events, thesis.ERROR_BOUND_M, True),
         "formation error"),
        (figures.case_members(steps, "ekc", "|E_kc| (m)", f"{title}: |E_kc|", ctx.fig(f"{name}_ekc"),
                              events, thesis.ERROR_BOUND_M, True), "E_kc"),
        (figures.case_speed(steps, title, ctx.fig(f"{name}_speed"), events), "surge speed vs u_rf"),
        (figures.case_inputs(steps, title, ctx.fig(f"{name}_inputs"), events), "inputs tau1, tau2"),
    ]
    return [f"Figures: run `{job.name}`.", ""] + [ctx.image(p, c) for p, c in plots]


def section_cases(ctx: Ctx) -> str:
    out = ["## 6. Test cases (4-2, Figs 4-18 .. 4-23)"]
    for scenario in CASES:
        out += ["", f"### {scenario}", ""]
        st = studies.cases(ctx.df, scenario)
        if st is None:
            out.append(_skip(f"no {scenario} runs"))
            continue
        out += [_machines_line(_rows_of(st)), "",
                fmt.table(tables.case_rows(st, CASE_EXTRA[scenario])), ""]
        out += case_notes(scenario, st, ctx) + [""]
        out += _case_figures(ctx, scenario, _plotted(st), st)
    return "\n".join(out)


def _plotted(st: studies.Study) -> studies.Group:
    """The group whose run is drawn: a finished one first, then the first by identity."""
    finished = [g for g in st.groups if str(g.figures.get("status")) in rec.FINISHED]
    return (finished or st.groups)[0]


# ---------------------------------------------------------------- speed
#: the speed targets: the fastest solver's median and max solve time (s), IPOPT's
#: median over the fastest one's, and the solvers that must never exceed Ts
FAST_MEDIAN_S = 0.5e-3
FAST_MAX_S = 5e-3
IPOPT_FACTOR = 10.0
DEFAULT_SOLVERS = ("ipopt", "sqp", "rti_daqp")
#: the scenarios the real-time target covers (more when the sweep has them)
RT_SCENARIOS = ("nominal",) + CASES


def _scenario(st: studies.Study) -> str:
    return str(st.groups[0].rows["scenario"].iloc[0])


def _solver_label(st: studies.Study, g: studies.Group) -> str:
    """The solver's name (the record's ``solver``), with the other varying columns."""
    config = st.label(g, with_column=False)
    return f"{g.key['solver']} ({config})" if config else str(g.key["solver"])


def _fastest_group(st: studies.Study) -> tuple[int, studies.Group] | None:
    """(index, group) of the lowest median solve time among the finished runs."""
    ok = [(i, g) for i, g in enumerate(st.groups) if str(g.figures.get("status")) in rec.FINISHED
          and not fmt.missing(g.figures.get("solve_time_median_s"))]
    return min(ok, key=lambda t: float(t[1].figures["solve_time_median_s"])) if ok else None


def _met(ok: bool | None) -> str:
    return fmt.DASH if ok is None else ("yes" if ok else "**no**")


def _speed_targets(st: studies.Study, ratios: dict) -> list[dict]:
    scenario = _scenario(st)
    best = _fastest_group(st)
    if best is None:
        return [{"target": "fastest solver", "scenario": scenario, "measured": "no finished run", "met": fmt.DASH}]
    i, g = best
    name = _solver_label(st, g)
    med, mx = g.figures.get("solve_time_median_s"), g.figures.get("solve_time_max_s")
    ratio = ratios.get(i)
    return [
        {"target": f"fastest solver's median solve ≤ {fmt.ms(FAST_MEDIAN_S)} ms", "scenario": scenario,
         "measured": f"{name}: {fmt.ms(med)} ms", "met": _met(float(med) <= FAST_MEDIAN_S)},
        {"target": f"fastest solver's max solve ≤ {fmt.ms(FAST_MAX_S)} ms", "scenario": scenario,
         "measured": f"{name}: {fmt.ms(mx)} ms",
         "met": _met(None if fmt.missing(mx) else float(mx) <= FAST_MAX_S)},
        {"target": f"IPOPT ≥ {IPOPT_FACTOR:g}× slower in median", "scenario": scenario,
         "measured": f"{fmt.sig(ratio)}× ({name} against the same sweep's ipopt)" if ratio is not None
         else "no ipopt run of the same configuration",
         "met": _met(None if ratio is None else ratio >= IPOPT_FACTOR)},
    ]


def _realtime_verdict(verdicts) -> dict:
    over = [f"{sc} / {so}: {n}" for sc, so, n in verdicts if n]
    unmeasured = [f"{sc} / {so}" for sc, so, n in verdicts if n is None]
    measured = f"{len(over)} of {len(verdicts)} scenario/solver pairs over Ts" + (
        f" ({'; '.join(over)})" if over else "") + (
        f"; not measured: {'; '.join(unmeasured)}" if unmeasured else "")
    return {"target": f"zero steps over Ts for {', '.join(DEFAULT_SOLVERS)} in every scenario",
            "scenario": "all", "measured": measured,
            "met": _met(False if over else (None if unmeasured else True))}


def _budget_note(st: studies.Study) -> list[str]:
    cut = [g for g in st.groups if str(g.figures.get("status")) == "ok" and g.figures.get("reached_end") is False]
    if not cut:
        return []
    budgets = ", ".join(tables.distinct(pd.concat([g.rows for g in cut]), "max_steps"))
    who = "All runs" if len(cut) == len(st.groups) else "Runs of " + ", ".join(_solver_label(st, g) for g in cut)
    return [f"{who} stopped at the `max_steps` budget ({budgets}) before the end of the path: their "
            "figures cover those steps only.", ""]


def _primary(speed: list[studies.Study]) -> studies.Study:
    """The study of the breakdown and the per-step figure: nominal, else the one with most solvers."""
    for st in speed:
        if _scenario(st) == "nominal":
            return st
    return max(speed, key=lambda st: len(st.groups))


def section_speed(ctx: Ctx) -> str:
    out = ["## 7. Speed: every solver on the same scenarios", ""]
    speed = studies.speed(ctx.df)
    if not speed:
        return "\n".join(out + [_skip("no runs of one scenario that differ only in the solver "
                                      "(e.g. `+experiment=speed`)")])
    rows = pd.concat([_rows_of(st) for st in speed], ignore_index=True)
    out += [_machines_line(rows), "",
            "Times in ms. *solve*: the solver call; *step*: the whole controller step (parameters, "
            "solve, extraction and the loop's Python: projection, velocity updater, metrics), — in "
            "records without it. *steps over Ts*: solves longer than the sample time "
            f"({', '.join(f'{t} s' for t in tables.distinct(rows, 'sample_time_s'))}). "
            f"*{tables.RATIO_LABEL}*: the median solve time of the same sweep's ipopt run with the same "
            "configuration over this solver's. The SNOPT row (nominal) is the thesis's Table 4-3, "
            "measured on other hardware (mean and max only).", "", COMPARISON_NOTE, ""]
    targets, per_scenario = [], []
    for st in speed:
        ratios = {i: studies.ratio_to(ctx.df, g) for i, g in enumerate(st.groups)}
        targets += _speed_targets(st, ratios)
        scenario = _scenario(st)
        per_scenario += [f"### {scenario}", "",
                         fmt.table(tables.speed_rows(st, ratios, context=scenario == "nominal",
                                                     comparison=_comparison(ctx, st))), ""]
        per_scenario += _budget_note(st)
    by_scenario = {_scenario(st): st for st in speed}
    entries = [(sc, by_scenario.get(sc)) for sc in RT_SCENARIOS] + \
        [(sc, st) for sc, st in by_scenario.items() if sc not in RT_SCENARIOS]
    rt_rows, verdicts = tables.realtime_rows(entries, DEFAULT_SOLVERS)
    targets.append(_realtime_verdict(verdicts))
    out += ["Targets beside the measured figures:", "", fmt.table(targets), ""] + per_scenario
    out += ["### Real time: default solvers in every scenario", "",
            f"Steps over Ts and max solve time of {', '.join(DEFAULT_SOLVERS)} (— : not in the sweep).", "",
            fmt.table(rt_rows), ""]
    main = _primary(speed)
    scenario = _scenario(main)
    parts = [(_solver_label(main, g), tables.breakdown(g)) for g in main.groups]
    out += [f"### Time breakdown of a step ({scenario})", "",
            "Means per step: building the parameters, the solve, extracting the plan, and the rest "
            "of the loop (step time minus the three: projection, velocity updater, metrics).", "",
            fmt.table(tables.breakdown_rows(main)), "",
            ctx.image(figures.time_breakdown(parts, ctx.fig("speed_breakdown")), "time breakdown of a step"),
            "", _over_path_figure(ctx, main, "solve_time", "vc", "solve time (s)",
                                  f"solve time per step ({scenario}), every solver", "speed_solve_time",
                                  _ts_line(_rows_of(main)), log=True,
                                  label=partial(_solver_label, main), outside=True)]
    return "\n".join(out)


# ---------------------------------------------------------------- scaling
#: the growth exponent is fitted over formations of at least this many members
FIT_MIN_MEMBERS = 16
#: up to this exponent the solve time "grows at most linearly" (measurement noise)
LINEAR_EXPONENT = 1.1
SIZE_PANELS = (("variables", "nlp_variables"), ("constraints", "nlp_constraints"),
               ("nonzeros", "nlp_nonzeros"))


def growth_statement(all_series) -> str:
    fitted = [s for s in all_series if studies.growth(s, min_size=FIT_MIN_MEMBERS) is not None]
    best = studies.fastest(fitted) or studies.fastest(all_series)
    if best is None:
        return "Growth: no solve times to fit."
    fit = studies.growth(best, min_size=FIT_MIN_MEMBERS)
    if fit is None:
        return (f"Growth: not fitted; the fastest solver ({best.label}) has fewer than "
                f"{studies.MIN_FIT_SIZES} formation sizes of {FIT_MIN_MEMBERS} members or more.")
    b, used = fit
    verdict = (f"grows at most linearly (exponent ≤ {LINEAR_EXPONENT:g})" if b <= LINEAR_EXPONENT
               else f"does not grow at most linearly (exponent > {LINEAR_EXPONENT:g})")
    return (f"Growth: the fastest solver's ({best.label}) median solve time goes as members^{b:.2f} "
            f"(log-log fit over {', '.join(map(str, sorted(set(used))))} members): it {verdict}.")


def _exponent_rows(all_series) -> list[dict]:
    rows = []
    for s in all_series:
        rows.append({"solver, formulation": s.label, "sizes (members)": ", ".join(map(str, s.sizes)),
                     f"exponent of median solve (≥ {FIT_MIN_MEMBERS} members)":
                         _fmt_fit(studies.growth(s, min_size=FIT_MIN_MEMBERS)),
                     f"exponent of median step (≥ {FIT_MIN_MEMBERS} members)":
                         _fmt_fit(studies.growth(s, "step_time_median_s", FIT_MIN_MEMBERS))})
    return rows


def _formulation_comparison(all_series) -> list[str]:
    """Spatial vs time-domain OCP with the same solver, per size: time, iterations,
    time per iteration and NLP structure (the thesis claims the spatial one is cheaper)."""
    by = {}
    for s in all_series:
        for n, p in zip(s.sizes, s.points):
            f = p.figures
            by.setdefault((str(f.get("solver")), n), {})[str(f.get("formulation"))] = f
    rows, ratios = [], []
    for (solver, n), pair in sorted(by.items(), key=lambda kv: (kv[0][0], kv[0][1])):
        if "spatial" not in pair or "time" not in pair:
            continue
        row = {"solver": solver, "members": str(n)}
        for form in ("spatial", "time"):
            f = pair[form]
            t, it = f.get("solve_time_median_s"), f.get("iterations_mean")
            per = t / it if isinstance(t, (int, float)) and isinstance(it, (int, float)) and it else None
            row.update({f"{form}: status": fmt.text(f.get("status")),
                        f"{form}: max formation error (m)": fmt.num(f.get("formation_err_max_m")),
                        f"{form}: solve median (ms)": fmt.ms(t), f"{form}: iterations": fmt.num(it),
                        f"{form}: ms per iteration": fmt.ms(per),
                        f"{form}: constraints": fmt.integer(f.get("nlp_constraints")),
                        f"{form}: nonzeros": fmt.integer(f.get("nlp_nonzeros"))})
            if form == "time" and isinstance(t, (int, float)):
                ts = pair["spatial"].get("solve_time_median_s")
                if isinstance(ts, (int, float)) and t > 0:
                    ratios.append((solver, n, ts / t))
        rows.append(row)
    if not rows:
        return []
    faster = [r for r in ratios if r[2] > 1]
    verdict = (f"The time-domain OCP solves faster than the spatial one in {len(faster)} of {len(ratios)} "
               "pairs (against the thesis's claim, Fig. 3-13)" if faster else
               f"The spatial OCP solves faster than the time-domain one in all {len(ratios)} pairs (as the thesis claims)")
    return ["### Spatial vs time-domain OCP (same solver, same formation)", "",
            verdict + ". Per pair: the median solve time, the mean iterations and the time per iteration, and "
            "the NLP's structure. The spatial OCP has fewer states (5 vs 6 per node) but its multiplied-form "
            "dynamics and progress constraints add rows and nonzeros, and its path-length dynamics are "
            "stiffer at low speed, which costs iterations; the time-domain OCP here is trajectory tracking "
            "with the same collocation.", "", fmt.table(rows), ""]


def _fmt_fit(fit) -> str:
    return fmt.DASH if fit is None else f"{fit[0]:.2f}"


def section_scaling(ctx: Ctx) -> str:
    out = ["## 8. Scaling: step time and NLP size vs formation size", ""]
    runs, sizes = studies.scaling(ctx.df), studies.size_series(ctx.df)
    if not runs and not sizes:
        return "\n".join(out + [_skip("no runs of the scaling scenario and no `task=size` records "
                                      "(e.g. `+experiment=scaling`)")])
    out += ["### Time per step", ""]
    if not runs:
        out += [_skip("no closed-loop runs of the scaling scenario"), ""]
    else:
        rows = pd.concat([p.rows for s in runs for p in s.points], ignore_index=True)
        ts = tables.distinct(rows, "sample_time_s")
        failed = int(rows["status"].astype(str).eq("failed").sum())
        out += [_machines_line(rows), "",
                "A scaling run flies the U-turn fitted to the formation for at most `max_steps` steps "
                "(*reached end* says whether the whole path was flown; its max formation error is over "
                "everything flown)"
                + (f" ({failed} run(s) failed: see their status)." if failed else "."),
                "Times in ms; *all steps under Ts*: no solve and no controller step longer than the "
                "sample time.", "",
                fmt.table(tables.scaling_rows(runs)), "",
                growth_statement(runs), "",
                f"Exponents are fitted over at least {studies.MIN_FIT_SIZES} sizes of "
                f"{FIT_MIN_MEMBERS} members or more (a dash: fewer were run).", "",
                fmt.table(_exponent_rows(runs)), "",
                *_formulation_comparison(runs),
                ctx.image(figures.scaling(runs, float(ts[0]) if len(ts) == 1 else None, studies.fastest(runs),
                                          ctx.fig("scaling_time")),
                          "time per step vs formation size (log-log)"), ""]
    out += ["### NLP size", ""]
    if not sizes:
        out.append(_skip("no `task=size` records"))
    else:
        out += ["Counted from the built NLPs (`task=size`), both formulations.", "",
                fmt.table(tables.nlp_growth_rows(sizes)), "",
                ctx.image(figures.nlp_growth(sizes, SIZE_PANELS, ctx.fig("scaling_nlp_size")),
                          "NLP variables, constraints and nonzeros vs formation size (log-log)")]
    return "\n".join(out)


# ---------------------------------------------------------------- every run
def section_runs(ctx: Ctx) -> str:
    recordings = {}
    for job in ctx.df["_job"]:
        status = rerun_log.recording_status(Path(job) / rec.RRD_FILE)
        recordings[job] = fmt.DASH if status == rerun_log.MISSING else fmt.text(status, 40)
    return "\n".join(["## Every run", "",
                      "One row per record; `recording`: the state of its `run.rrd` "
                      "(`unfinished`: the run was cut off before it ended); `code`: `stale` when "
                      "the record comes from other hoverform code than the rest.", "",
                      fmt.table(tables.run_rows(ctx.df, recordings))])


def section_skipped(ctx: Ctx) -> str:
    if not ctx.sweep.warnings:
        return "## Skipped files\n\nNone."
    return "\n".join(["## Skipped files", ""] + [f"- {fmt.text(w)}" for w in ctx.sweep.warnings])


#: the thesis experiment's configuration studies, each row a record (study name -> heading)
CONFIG_STUDIES = {"thesis_config": "The thesis's own configuration (`mpc=thesis velocity_updater=thesis`)",
                  "transcription_b8": "Transcription: dynamics collocated at node 0 too (B-8 as written)",
                  "transcription": "Transcription: node 0 only carries the initial state (default), every node family"}
CONFIG_COLUMNS = [("scenario", "scenario", fmt.text), ("solver", "solver", fmt.text), ("nodes", "nodes", fmt.text),
                  ("N", "n_points", fmt.integer), ("status", "status", fmt.text),
                  ("reached end", "reached_end", fmt.yes_no),
                  ("max formation error (m)", "formation_err_max_m", fmt.num), ("max E_kc (m)", "ekc_max_m", fmt.num),
                  ("max lateral error (m)", "pos_err_max_m", fmt.num),
                  ("converge length (m)", "converge_length_vector_m", fmt.num),
                  ("solver failures", "solver_failures", fmt.integer),
                  ("solver unconverged", "solver_unconverged", fmt.integer),
                  ("solve median (ms)", "solve_time_median_s", fmt.ms), ("solve max (ms)", "solve_time_max_s", fmt.ms),
                  ("steps over Ts", "rt_violations", fmt.integer)]


def section_configurations(ctx: Ctx) -> str:
    """Shown only when the sweeps hold these studies (an empty string otherwise)."""
    out = ["## Configurations beside the defaults (thesis weights and updater, transcription)", ""]
    if "study" not in ctx.df.columns:
        return ""
    found = False
    for study, title in CONFIG_STUDIES.items():
        rows = ctx.df[ctx.df["study"].astype(str) == study]
        if rows.empty:
            continue
        found = True
        rows = rows.sort_values([c for c in ("scenario", "solver", "nodes") if c in rows.columns], kind="stable")
        out += [f"### {title}", "", _machines_line(rows), "",
                fmt.table([{label: f(r.get(key)) for label, key, f in CONFIG_COLUMNS} for _, r in rows.iterrows()]), ""]
    return "\n".join(out) if found else ""


def section_tradeoff(ctx: Ctx) -> str:
    """Shown only when the sweeps hold the trade-off experiment's studies."""
    pts = tradeoff.points(ctx.df)
    robust = tradeoff.robustness_groups(ctx.df)
    if not pts and not robust:
        return ""
    out = ["## 9. Trade-off: collocation points, horizon, node family and solver", ""]
    if pts:
        rows = tradeoff.of_studies(ctx.df, tradeoff.MAP_STUDIES)
        fronts = tradeoff.by_scenario(pts)
        out += [_machines_line(rows), "",
                "One point per configuration (solver, node family, N, H) and scenario (`+experiment=tradeoff`: "
                "the lgl family on the full N × H grid, cgl and lgr on a sub-grid; see its config). Accuracy is the "
                "max vector formation error over the run, time the median controller step (measurement to "
                "inputs). " + tradeoff.outcome_counts(pts), "",
                ctx.image(tradeoff.pareto_figure(pts, ctx.fig("tradeoff_pareto")),
                          "max formation error vs median step time, Pareto front, thesis's choice and default"), ""]
        for scenario, (_, fr) in fronts.items():
            if fr:
                out += [f"### Pareto-optimal configurations, {scenario}", "",
                        fmt.table(tradeoff.point_rows(fr)), ""]
        out += ["### Best configuration per solver under the 5 cm bound", "",
                "Within the bound: the nominal case completes inside 5 cm with every step under Ts, and the "
                "disturbance case completes.", "", *tradeoff.best_lines(pts), "",
                "### The thesis's choice and the default against the front", "", *tradeoff.choice_lines(pts), "",
                "### Heatmaps over (N, H), lgl", "",
                "Cells: the value, or the status of a run that did not complete; `*` unconverged solves, "
                "`!` steps over Ts.", ""]
        for solver in sorted({p.solver for p in pts}):
            out += [ctx.image(tradeoff.heatmap_figure(pts, solver, ctx.fig(f"tradeoff_heat_{solver}")),
                              f"{solver}: error and time over N and H"), ""]
        out += ["### What the map says", "", " ".join(tradeoff.summary_lines(pts)), ""]
    if robust:
        rows = pd.concat([g.rows for g in robust], ignore_index=True)
        out += ["### Robustness to model mismatch", "", _machines_line(rows), "",
                "The nominal case with the plant's mass and drag scaled against the controller's model, and "
                "Gaussian noise on the measured positions (seeded); the errors are of the true state.", "",
                *tradeoff.worst_lines(robust), "",
                fmt.table(tradeoff.robustness_rows(robust)), "",
                ctx.image(tradeoff.robustness_figure(robust, ctx.fig("tradeoff_robustness")),
                          "max formation error vs plant mass and drag scale")]
    return "\n".join(out)


BODY = (section_sizes, section_offset,
        *(partial(section_study, spec=spec) for spec in STUDIES),
        section_cases, section_configurations, section_speed, section_scaling, section_tradeoff, section_runs)


def build(dirs, out: Path | None = None) -> Path:
    """Write ``REPORT.md`` (and ``figures/*.png``) into ``out`` (default: the first
    sweep dir); returns its path. Raises :class:`load.NoRecords` without records."""
    dirs = [Path(d) for d in dirs]
    sweep = load.load(dirs)
    if sweep.records.empty:
        raise load.NoRecords(f"no valid {rec.RESULT_FILE} records under {', '.join(map(str, dirs))}")
    sweep.records["code_stale"] = rec.code_stale(sweep.records)     # over every sweep of the report
    ctx = Ctx(sweep, Path(out) if out is not None else dirs[0])
    ctx.out.mkdir(parents=True, exist_ok=True)
    body = [section(ctx) for section in BODY]
    # header and skipped files last: files skipped while building count too
    parts = [p for p in (header(ctx), *body, section_skipped(ctx)) if p]
    path = ctx.out / REPORT_FILE
    rec.atomic_write_text(path, "\n\n".join(parts) + "\n")
    return path
