"""The trade-off map (``+experiment=tradeoff``): accuracy against time over N, H, node family
and solver, and robustness to plant mismatch. Tables, figures and the section's text.

A *configuration* is (solver, nodes, N, H); a *point* is one configuration on one scenario,
aggregated over its repeats by identity (:func:`studies.group`). Accuracy is the max vector
formation error, time the median controller step. Runs that failed or were switched off are
points too (drawn apart, never on the front), as are runs with unconverged solves or steps
over Ts (marked).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.figure import Figure
from matplotlib.ticker import FuncFormatter, NullFormatter

from . import fmt, studies

MAP_STUDIES = ("map", "family")                       # the N x H x family x solver studies
ROBUSTNESS_STUDIES = ("robustness", "robustness_thesis")
CONFIG = ("solver", "nodes", "n_points", "horizon_m")
SCENARIOS = ("nominal", "disturbance")
THESIS_CHOICE = {"nodes": "lgl", "n_points": 5, "horizon_m": 0.5}     # Table 4-2
DEFAULT_CHOICE = {"nodes": "lgl", "n_points": 7, "horizon_m": 0.5}    # hoverform.config.MpcConfig
BOUND = 0.05
ERR, TIME = "formation_err_max_m", "step_time_median_s"


@dataclass
class Point:
    """One configuration on one scenario (figures aggregated over its repeats)."""

    solver: str
    nodes: str
    N: int
    H: float
    scenario: str
    f: dict

    @property
    def status(self) -> str:
        return str(self.f.get("status"))

    @property
    def ok(self) -> bool:
        return self.status == "ok"

    @property
    def err(self) -> float:
        return _float(self.f.get(ERR))

    @property
    def time(self) -> float:
        return _float(self.f.get(TIME))

    @property
    def unconverged(self) -> bool:
        return (_float(self.f.get("solver_unconverged")) or 0) > 0

    @property
    def over_ts(self) -> bool:
        return (_float(self.f.get("rt_violations")) or 0) > 0

    def config(self) -> tuple:
        return (self.solver, self.nodes, self.N, self.H)

    def name(self, solver: bool = True) -> str:
        s = f"{self.nodes} N={self.N} H={self.H:g} m"
        return f"{self.solver} {s}" if solver else s

    def is_choice(self, choice: dict) -> bool:
        return (self.nodes, self.N, self.H) == (choice["nodes"], choice["n_points"], choice["horizon_m"])


def _float(v) -> float:
    try:
        return float(v)
    except (TypeError, ValueError):
        return float("nan")


def of_studies(df: pd.DataFrame, names) -> pd.DataFrame:
    """The closed-loop records of the studies ``names`` (by the record's ``study``)."""
    if df.empty or "study" not in df.columns:
        return df.iloc[:0]
    return studies.runs(df[df["study"].astype(str).isin(names)])


def points(df: pd.DataFrame) -> list[Point]:
    """Every (configuration, scenario) of the map studies, over the repeats of each."""
    sel = of_studies(df, MAP_STUDIES)
    if sel.empty:
        return []
    out = []
    for g in studies.group(sel, [*CONFIG, "scenario"]):
        k = g.key
        out.append(Point(str(k["solver"]), str(k["nodes"]), int(k["n_points"]), float(k["horizon_m"]),
                         str(k["scenario"]), g.figures))
    return sorted(out, key=lambda p: (p.scenario, p.solver, p.nodes, p.N, p.H))


def front(pts: list[Point]) -> list[Point]:
    """The Pareto-optimal completed points (no other completed point is as fast and as
    accurate and better in one), fastest first."""
    ok = [p for p in pts if p.ok and np.isfinite(p.err) and np.isfinite(p.time)]
    ok.sort(key=lambda p: (p.time, p.err))
    out, best = [], np.inf
    for p in ok:
        if p.err < best:
            out.append(p)
            best = p.err
    return out


def by_scenario(pts: list[Point]) -> dict[str, tuple[list[Point], list[Point]]]:
    """{scenario: (its points, its front)} for the scenarios that have points, in SCENARIOS order."""
    out = {}
    for scenario in SCENARIOS:
        sp = [p for p in pts if p.scenario == scenario]
        if sp:
            out[scenario] = (sp, front(sp))
    return out


def distance_to_front(p: Point, fr: list[Point]) -> tuple[float, float]:
    """(error ratio, time ratio) of ``p`` to the front: its error over the front's best error
    at no more time, and its time over the front's least time at no more error (1, 1: on it)."""
    faster = [q.err for q in fr if q.time <= p.time]
    better = [q.time for q in fr if q.err <= p.err]
    e = p.err / min(faster) if faster and min(faster) > 0 else float("nan")
    t = p.time / min(better) if better and min(better) > 0 else float("nan")
    return e, t


# ---------------------------------------------------------------- tables
POINT_COLUMNS = [("solver", lambda p: p.solver), ("nodes", lambda p: p.nodes), ("N", lambda p: str(p.N)),
                 ("H (m)", lambda p: f"{p.H:g}"), ("status", lambda p: p.status),
                 ("max formation error (m)", lambda p: fmt.num(p.err)),
                 ("step median (ms)", lambda p: fmt.ms(p.time)),
                 ("step max (ms)", lambda p: fmt.ms(p.f.get("step_time_max_s"))),
                 ("solve median (ms)", lambda p: fmt.ms(p.f.get("solve_time_median_s"))),
                 ("steps over Ts", lambda p: fmt.integer(p.f.get("rt_violations"))),
                 ("solver unconverged", lambda p: fmt.integer(p.f.get("solver_unconverged"))),
                 ("solver failures", lambda p: fmt.integer(p.f.get("solver_failures"))),
                 ("runs", lambda p: fmt.integer(p.f.get("runs")))]


def point_rows(pts: list[Point]) -> list[dict]:
    return [{label: f(p) for label, f in POINT_COLUMNS} for p in pts]


def _by_config(pts: list[Point]) -> dict[tuple, dict[str, Point]]:
    out: dict[tuple, dict[str, Point]] = {}
    for p in pts:
        out.setdefault(p.config(), {})[p.scenario] = p
    return out


def within_bound(pts: list[Point]) -> list[tuple[Point, Point | None]]:
    """(nominal, disturbance) of the configurations that meet the bound: nominal ok with a max
    formation error <= 5 cm and no step over Ts, and the disturbance case completed (ok)."""
    out = []
    for cfg, by in _by_config(pts).items():
        nom, dist = by.get("nominal"), by.get("disturbance")
        if nom is None or not nom.ok or not nom.err <= BOUND or nom.over_ts:
            continue
        if dist is not None and not dist.ok:
            continue
        out.append((nom, dist))
    return out


def best_lines(pts: list[Point]) -> list[str]:
    """One line per solver: its fastest configuration within the bound, and its most accurate."""
    lines = []
    ok = within_bound(pts)
    for solver in sorted({p.solver for p in pts}):
        mine = [(n, d) for n, d in ok if n.solver == solver]
        tried = len({p.config() for p in pts if p.solver == solver})
        if not mine:
            lines.append(f"- **{solver}**: none of its {tried} configurations meets the bound.")
            continue
        fast = min(mine, key=lambda nd: nd[0].time)
        acc = min(mine, key=lambda nd: nd[0].err)
        lines.append(f"- **{solver}** ({len(mine)} of {tried} configurations within the bound): fastest "
                     f"{_describe(*fast)}; most accurate {_describe(*acc)}.")
    return lines


def _describe(nom: Point, dist: Point | None) -> str:
    d = (f", disturbance {fmt.num(dist.err)} m at {fmt.ms(dist.time)} ms ({dist.status})"
         if dist is not None else "")
    return (f"{nom.name(solver=False)}: nominal {fmt.num(nom.err)} m at {fmt.ms(nom.time)} ms "
            f"(max {fmt.ms(nom.f.get('step_time_max_s'))} ms, {nom.status}){d}")


def choice_lines(pts: list[Point]) -> list[str]:
    """Where the thesis's choice and the default sit against the front, per scenario and solver."""
    out = []
    for scenario, (sp, fr) in by_scenario(pts).items():
        for label, choice in (("thesis's choice (lgl, N = 5, H = 0.5 m)", THESIS_CHOICE),
                              ("default (lgl, N = 7, H = 0.5 m)", DEFAULT_CHOICE)):
            parts = []
            for p in (q for q in sp if q.is_choice(choice)):
                if not p.ok:
                    parts.append(f"{p.solver} {p.status}")
                    continue
                e, t = distance_to_front(p, fr)
                where = ("on the front" if p in fr else
                         f"{_ratio(e)} the front's error at its time, {_ratio(t)} the front's time at its error")
                parts.append(f"{p.solver} {fmt.num(p.err)} m at {fmt.ms(p.time)} ms ({where})")
            if parts:
                out.append(f"- {scenario}, {label}: " + "; ".join(parts) + ".")
    return out


def _ratio(r: float) -> str:
    return fmt.DASH if not np.isfinite(r) else f"{r:.2f}×"


def outcome_counts(pts: list[Point]) -> str:
    by = pd.Series([p.status for p in pts]).value_counts()
    flags = sum(p.unconverged for p in pts), sum(p.over_ts for p in pts)
    return (f"{len(pts)} points ({', '.join(f'{n} {s}' for s, n in by.items())}); "
            f"{flags[0]} with unconverged solves, {flags[1]} with steps over Ts.")


def summary_lines(pts: list[Point]) -> list[str]:
    """What the map says, in numbers (the section's paragraph)."""
    out = []
    nom = [p for p in pts if p.scenario == "nominal"]
    for H in sorted({p.H for p in nom}):
        at = [p for p in nom if p.H == H]
        bad = [p for p in at if not _meets(p)]
        out.append(f"Nominal, H = {H:g} m: {len(at) - len(bad)} of {len(at)} configurations meet the bound"
                   + (f" (misses at N = {', '.join(map(str, sorted({p.N for p in bad})))})." if bad else "."))
    ok = within_bound(pts)
    if ok:
        fastest = min(ok, key=lambda nd: nd[0].time)[0]
        accurate = min(ok, key=lambda nd: nd[0].err)[0]
        out.append(f"Within the bound the fastest configuration is {fastest.name()} "
                   f"({fmt.num(fastest.err)} m at {fmt.ms(fastest.time)} ms per step) and the most accurate "
                   f"{accurate.name()} ({fmt.num(accurate.err)} m at {fmt.ms(accurate.time)} ms).")
    spacing = spacing_line(pts)
    if spacing:
        out.append(spacing)
    out += verdict_lines(pts)
    for solver in sorted({p.solver for p in pts}):
        nom = [p for p in pts if p.solver == solver and p.scenario == "nominal" and p.ok and p.nodes == "lgl"]
        if len(nom) >= 4:
            n_corr = _spearman([p.N for p in nom], [p.time for p in nom])
            h_corr = _spearman([p.H for p in nom], [p.err for p in nom])
            out.append(f"{solver} (lgl, nominal): rank correlation of step time with N {n_corr:+.2f}, "
                       f"of error with H {h_corr:+.2f}.")
    return out


def _meets(p: Point) -> bool:
    return p.ok and p.err <= BOUND


def spacing_line(pts: list[Point]) -> str:
    """The node spacing H / (N - 1) up to which every nominal configuration (all solvers and
    families) meets the bound, and the spacing of the closest one that does not."""
    nom = [p for p in pts if p.scenario == "nominal"]
    if not nom:
        return ""
    gap = lambda p: p.H / (p.N - 1)  # noqa: E731
    bad = sorted(gap(p) for p in nom if not _meets(p))
    good = [gap(p) for p in nom if _meets(p)]
    if not bad:
        return f"Every nominal configuration meets the bound (node spacing up to {max(good):.3g} m)."
    below = [g for g in good if g < bad[0]]
    above = [g for g in good if g >= bad[0]]
    return (f"In the nominal case every configuration with a node spacing H / (N - 1) below {bad[0]:.3g} m meets "
            f"the bound ({len(below)} of {len(below)}); at or above it {len(above)} of {len(above) + len(bad)} do.")


def verdict_lines(pts: list[Point]) -> list[str]:
    """Does the map support the thesis's choice, and what should a user pick."""
    out = []
    for scenario, (sp, fr) in by_scenario(pts).items():
        mine = [p for p in sp if p.is_choice(THESIS_CHOICE)]
        if not mine or not fr:
            continue
        on = [p.solver for p in mine if p in fr]
        out.append(f"In the {scenario} case the thesis's choice is on the front for "
                   f"{', '.join(on) if on else 'no solver'} (of {len(mine)}).")
    ok = within_bound(pts)
    if ok:
        nlp = [nd for nd in ok if nd[0].solver != "rti_daqp"]
        pick = min(ok, key=lambda nd: nd[0].time)[0]
        line = (f"A user who needs the bound at the least time per step picks {pick.name()}; ")
        if nlp:
            best_nlp = min(nlp, key=lambda nd: nd[0].time)[0]
            line += f"with a full NLP solver, {best_nlp.name()}."
        out.append(line)
    return out


def _spearman(a, b) -> float:
    return float(pd.Series(a).rank().corr(pd.Series(b).rank()))


# ---------------------------------------------------------------- figures
SOLVER_MARKERS = {"ipopt": "o", "sqp": "s", "rti_daqp": "^"}
FAMILY_COLORS = {"lgl": "C0", "cgl": "C1", "lgr": "C2"}


def pareto_figure(pts: list[Point], path: Path) -> Path | None:
    """Error vs median step time, one panel per scenario: completed points by solver (marker)
    and family (colour), red edge: steps over Ts, orange edge: unconverged solves; off and
    failed points as crosses at their error (failed without one: on the top edge); the front,
    the thesis's choice (star) and the default (diamond)."""
    if not pts:
        return None
    scen = by_scenario(pts)
    fig = Figure(figsize=(6.2 * len(scen), 5.4), layout="constrained")
    axes = np.atleast_1d(fig.subplots(1, len(scen)))
    for ax, (scenario, (sp, fr)) in zip(axes, scen.items()):
        top = max([p.err for p in sp if np.isfinite(p.err)] + [BOUND]) * 1.5
        for p in sp:
            m, c = SOLVER_MARKERS.get(p.solver, "o"), FAMILY_COLORS.get(p.nodes, "C7")
            edge = "red" if p.over_ts else "orange" if p.unconverged else c
            if p.ok:
                ax.scatter(p.time, p.err, marker=m, s=28, facecolor=c, edgecolor=edge, lw=1.2, alpha=0.8, zorder=3)
            else:
                y = p.err if np.isfinite(p.err) else top
                ax.scatter(p.time if np.isfinite(p.time) else np.nan, y, marker="x", s=36,
                           color="k" if p.status == "off" else "red", zorder=3)
        if fr:
            ax.step([p.time for p in fr], [p.err for p in fr], where="post", color="k", lw=1.0, zorder=2)
        for choice, mk, label in ((THESIS_CHOICE, "*", "thesis's choice (lgl, N=5, H=0.5)"),
                                  (DEFAULT_CHOICE, "D", "default (lgl, N=7, H=0.5)")):
            cp = [p for p in sp if p.is_choice(choice) and np.isfinite(p.err) and np.isfinite(p.time)]
            ax.scatter([p.time for p in cp], [p.err for p in cp], marker=mk, s=150 if mk == "*" else 70,
                       facecolor="none", edgecolor="k", lw=1.4, zorder=4, label=label)
        ax.axhline(BOUND, color="r", ls="--", lw=0.9, label="5 cm bound")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{1e3 * v:g}"))
        ax.xaxis.set_minor_formatter(NullFormatter())
        ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
        ax.yaxis.set_minor_formatter(NullFormatter())
        ax.set_xlabel("median controller step time (ms)")
        ax.set_ylabel("max vector formation error (m)")
        ax.set_title(f"{scenario}: {sum(p.ok for p in sp)} completed, "
                     f"{sum(p.status == 'off' for p in sp)} off, {sum(p.status == 'failed' for p in sp)} failed")
        ax.grid(True, alpha=0.3, which="both")
        for s, mk in SOLVER_MARKERS.items():
            ax.scatter([], [], marker=mk, facecolor="0.6", edgecolor="0.6", label=s)
        for fam, c in FAMILY_COLORS.items():
            ax.scatter([], [], marker="o", facecolor=c, edgecolor=c, label=fam)
        ax.scatter([], [], marker="o", facecolor="w", edgecolor="red", label="steps over Ts")
        ax.scatter([], [], marker="o", facecolor="w", edgecolor="orange", label="unconverged solves")
        ax.scatter([], [], marker="x", color="k", label="off")
        ax.scatter([], [], marker="x", color="red", label="failed")
        ax.plot([], [], color="k", lw=1.0, label="Pareto front (completed)")
        ax.legend(fontsize=7, ncols=4, loc="upper center", bbox_to_anchor=(0.5, -0.12))
    return _save(fig, path)


def heatmap_figure(pts: list[Point], solver: str, path: Path) -> Path | None:
    """lgl over (N, H) for one solver: nominal error, disturbance error, nominal step time;
    cells say off / failed, '*' marks unconverged solves, '!' steps over Ts."""
    sp = [p for p in pts if p.solver == solver and p.nodes == "lgl"]
    if not sp:
        return None
    Ns, Hs = sorted({p.N for p in sp}), sorted({p.H for p in sp})
    panels = [(s, ERR, f"{s}: max formation error (m)") for s in SCENARIOS if any(p.scenario == s for p in sp)]
    panels.append(("nominal", TIME, "nominal: median step time (ms)"))
    fig = Figure(figsize=(4.6 * len(panels), 4.0), layout="constrained")
    axes = np.atleast_1d(fig.subplots(1, len(panels)))
    for ax, (scenario, key, title) in zip(axes, panels):
        grid = np.full((len(Hs), len(Ns)), np.nan)
        text = [["" for _ in Ns] for _ in Hs]
        for p in (q for q in sp if q.scenario == scenario):
            i, j = Hs.index(p.H), Ns.index(p.N)
            v = p.err if key == ERR else p.time * 1e3
            flags = ("*" if p.unconverged else "") + ("!" if p.over_ts else "")
            if p.ok:
                grid[i, j] = v
                text[i][j] = (f"{v:.3f}" if key == ERR else f"{v:.2g}") + flags
            else:
                grid[i, j] = v if np.isfinite(v) else np.nan
                text[i][j] = p.status + flags
        finite = grid[np.isfinite(grid) & (grid > 0)]
        if finite.size:
            from matplotlib.colors import LogNorm
            im = ax.imshow(grid, origin="lower", cmap="viridis", aspect="auto",
                           norm=LogNorm(vmin=finite.min(), vmax=max(finite.max(), finite.min() * 1.01)))
            fig.colorbar(im, ax=ax, shrink=0.85)
        for i in range(len(Hs)):
            for j in range(len(Ns)):
                bad = text[i][j].startswith(("off", "failed"))
                ax.text(j, i, text[i][j], ha="center", va="center", fontsize=6.5,
                        color="red" if bad else "w", fontweight="bold" if bad else None)
        ax.set_xticks(range(len(Ns)), [str(n) for n in Ns])
        ax.set_yticks(range(len(Hs)), [f"{h:g}" for h in Hs])
        ax.set_xlabel("collocation points N")
        ax.set_ylabel("horizon H (m)")
        ax.set_title(f"{solver}, {title}", fontsize=9)
    return _save(fig, path)


def _save(fig: Figure, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110, bbox_inches="tight")
    return path


# ---------------------------------------------------------------- robustness
ROBUST_COLUMNS = [("controller", lambda g: f"mpc={g.key['mpc_name']}, updater={g.key['updater_name']}"),
                  ("mass scale", lambda g: f"{float(g.key['mass_scale']):g}"),
                  ("drag scale", lambda g: f"{float(g.key['drag_scale']):g}"),
                  ("position noise (mm)", lambda g: f"{1e3 * float(g.key['position_noise_m']):g}"),
                  ("status", lambda g: fmt.text(g.figures.get("status"))),
                  ("max formation error (m)", lambda g: fmt.num(g.figures.get(ERR))),
                  ("first step over 5 cm", lambda g: fmt.integer(g.figures.get("first_step_over_bound"))
                   if not fmt.missing(g.figures.get("first_step_over_bound")) else "never"),
                  ("step median (ms)", lambda g: fmt.ms(g.figures.get(TIME))),
                  ("steps over Ts", lambda g: fmt.integer(g.figures.get("rt_violations"))),
                  ("solver unconverged", lambda g: fmt.integer(g.figures.get("solver_unconverged"))),
                  ("solver failures", lambda g: fmt.integer(g.figures.get("solver_failures")))]
ROBUST_KEY = ("mpc_name", "updater_name", "mass_scale", "drag_scale", "position_noise_m", "scenario", "solver")


def robustness_groups(df: pd.DataFrame) -> list[studies.Group]:
    sel = of_studies(df, ROBUSTNESS_STUDIES)
    if sel.empty or not set(ROBUST_KEY) <= set(sel.columns):
        return []
    gs = studies.group(sel, list(ROBUST_KEY))
    return sorted(gs, key=lambda g: (str(g.key["mpc_name"]), float(g.key["mass_scale"]),
                                     float(g.key["drag_scale"]), float(g.key["position_noise_m"])))


def robustness_rows(gs) -> list[dict]:
    return [{label: f(g) for label, f in ROBUST_COLUMNS} for g in gs]


def worst_lines(gs) -> list[str]:
    out = []
    for name in sorted({str(g.key["mpc_name"]) for g in gs}):
        mine = [g for g in gs if str(g.key["mpc_name"]) == name]
        bad = [g for g in mine if g.figures.get("status") != "ok"]
        worst = max(mine, key=lambda g: _float(g.figures.get(ERR)) if np.isfinite(_float(g.figures.get(ERR)))
                    else np.inf)
        over = [g for g in mine if not _float(g.figures.get(ERR)) <= BOUND]
        out.append(f"- mpc={name}: worst {fmt.num(worst.figures.get(ERR))} m ({worst.figures.get('status')}) at "
                   f"mass {float(worst.key['mass_scale']):g}, drag {float(worst.key['drag_scale']):g}, noise "
                   f"{1e3 * float(worst.key['position_noise_m']):g} mm; {len(over)} of {len(mine)} runs leave "
                   f"5 cm; {len(bad)} do not complete.")
    return out


def robustness_figure(gs, path: Path) -> Path | None:
    """Max formation error against the mass scale, one line per drag scale, per controller;
    solid: no noise, dashed: the largest noise; crosses: runs that did not complete."""
    if not gs:
        return None
    names = sorted({str(g.key["mpc_name"]) for g in gs})
    noises = sorted({float(g.key["position_noise_m"]) for g in gs})
    fig = Figure(figsize=(6.0 * len(names), 4.6), layout="constrained")
    axes = np.atleast_1d(fig.subplots(1, len(names), sharey=True))
    for ax, name in zip(axes, names):
        mine = [g for g in gs if str(g.key["mpc_name"]) == name]
        for k, drag in enumerate(sorted({float(g.key["drag_scale"]) for g in mine})):
            for noise, ls in ((noises[0], "-"), (noises[-1], "--")):
                line = sorted((g for g in mine if float(g.key["drag_scale"]) == drag
                               and float(g.key["position_noise_m"]) == noise), key=lambda g: float(g.key["mass_scale"]))
                x = [float(g.key["mass_scale"]) for g in line]
                y = [_float(g.figures.get(ERR)) for g in line]
                ax.plot(x, y, ls + "o", color=f"C{k}", ms=4,
                        label=f"drag ×{drag:g}, noise {1e3 * noise:g} mm")
                for g, xi, yi in zip(line, x, y):
                    if g.figures.get("status") != "ok":
                        ax.scatter([xi], [yi], marker="x", s=60, color="red", zorder=4)
        ax.axhline(BOUND, color="r", ls=":", lw=0.9, label="5 cm bound")
        ax.set_xlabel("plant mass / model mass")
        ax.set_ylabel("max vector formation error (m)")
        ax.set_title(f"mpc={name}: nominal case, plant mismatch")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7)
    return _save(fig, path)
