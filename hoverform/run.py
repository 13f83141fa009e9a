"""One closed-loop run: ``run(RunConfig) -> RunResult``. Only this module knows the order.

scenario -> Dubins path + runways -> formation -> reference tables
controller = OCP (spatial or time) + solver plug-in, built once
every Ts: plant state -> path coordinates -> velocity updater -> solve -> plant
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass

import numpy as np
import pandas as pd

from . import metrics, reference, scenarios, updater
from .collocation import collocation
from .config import RunConfig
from .dubins import shortest_path, wrap_angle
from .errors import ConfigError
from .formation import Formation
from .mpc import BRAKING, SOLVED, SpatialMPC, TemporalMPC, braking
from .ocp import spatial as ocp_spatial
from .ocp import temporal as ocp_temporal
from .path import STATUS_REASON, Path
from .plant import Plant
from .result import STEP_COLUMNS, Observer, RunResult, StepData
from .solvers import make as make_solver
from .spatial import Q_MIN
from .vehicle import UNSUPPORTED

STOPPED = 0.01      # m/s: below this every craft counts as stopped after OFF
STOP_TIMEOUT = 20.0  # s of braking after OFF before the run is ended anyway
MAX_PATH_LENGTH = 2000.0  # m: a longer path is taken for a typo (its reference tables would not fit in memory)


@dataclass
class Setup:
    """Everything built once before the loop."""

    cfg: RunConfig
    path: Path
    formation: Formation
    refs: reference.References
    offsets: np.ndarray          # (n + 1, 2), V_c first
    gains: updater.Gains
    controller: SpatialMPC | TemporalMPC


def plan_path(cfg: RunConfig) -> tuple[Path, float, Formation]:
    """The modified Dubins path (extended by a margin for the horizon) and the formation."""
    form = scenarios.formation(cfg.formation)
    sc = scenarios.fit(cfg.scenario, form) if cfg.scenario.fit_formation else cfg.scenario
    dub = shortest_path(sc.start, sc.goal, sc.radius)
    margin = cfg.mpc.horizon + form.extent_ahead + 0.5
    path = Path.from_dubins(dub, sc.lead_in, sc.lead_out).extended(margin)
    return path, dub.length, form


def check_feasible(cfg: RunConfig, refs: reference.References) -> None:
    """Domain and actuator checks that need the references (one-line ConfigErrors)."""
    qk = 1.0 - refs.d_exact * refs.kappa
    if qk.min() <= Q_MIN:
        k = int(np.argmin(qk.min(axis=1)))
        raise ConfigError("formation.spacing", cfg.formation.spacing,
                          f"member {k} comes within {Q_MIN:.0%} of a curve's centre (1 - d kappa = "
                          f"{qk.min():.3g}); widen scenario.radius or shrink the formation")
    try:
        cfg.vehicle.check_speed(float(refs.u_r.max()), "reference.u_ref")
    except ConfigError as exc:      # name the configured value; the fastest reference speed goes in the message
        raise ConfigError("reference.u_ref", cfg.reference.u_ref,
                          f"the fastest reference speed ({exc.value:.3g} m/s) {exc.why}") from None


def check_length(cfg: RunConfig, sc, path: Path, dub_len: float) -> None:
    """A path over MAX_PATH_LENGTH is a ConfigError naming what made it long (not a MemoryError)."""
    if path.length <= MAX_PATH_LENGTH:
        return
    far = np.hypot(sc.goal[0] - sc.start[0], sc.goal[1] - sc.start[1]) >= dub_len / 2
    dubins = "scenario.goal" if far else "scenario.radius"
    parts = {"mpc.horizon": (path.length - sc.lead_in - dub_len - sc.lead_out, cfg.mpc.horizon),
             "scenario.lead_in": (sc.lead_in, sc.lead_in), "scenario.lead_out": (sc.lead_out, sc.lead_out),
             dubins: (dub_len, sc.radius if dubins == "scenario.radius" else sc.goal)}
    name = max(parts, key=lambda k: parts[k][0])
    raise ConfigError(name, parts[name][1], f"makes the path {path.length:.4g} m long; the limit is "
                      f"{MAX_PATH_LENGTH:g} m (hoverform.run.MAX_PATH_LENGTH)")


def validate(cfg: RunConfig) -> tuple[Path, Formation, reference.References, updater.Gains]:
    """Every check that needs no NLP: path, formation, references, gains, solver name.

    Raises ConfigError (one line naming the field) on the first bad value; cheap
    enough to run for every job of a sweep before any job starts.
    """
    if not isinstance(cfg, RunConfig):
        raise ConfigError("config", type(cfg).__name__, "run() takes a hoverform.RunConfig")
    path, dub_len, form = plan_path(cfg)
    mpc = cfg.mpc
    sc = scenarios.fit(cfg.scenario, form) if cfg.scenario.fit_formation else cfg.scenario
    check_length(cfg, sc, path, dub_len)
    try:
        refs = reference.build(path, form, cfg.reference, lead_in=sc.lead_in, dubins_length=dub_len,
                               lead_out=sc.lead_out, drag_per_m=cfg.vehicle.du / cfg.vehicle.m)
    except ConfigError as exc:      # a craft's reference leaves the path's domain: name the config field
        if exc.field != "formation.offsets":
            raise
        raise ConfigError("formation.spacing", cfg.formation.spacing,
                          f"{exc.why}; widen scenario.radius or shrink the formation") from None
    check_feasible(cfg, refs)
    for key, evs in (("impulses", sc.impulses), ("failures", sc.failures)):
        for ev in evs:
            if ev.craft > form.n:
                raise ConfigError(f"scenario.{key}.craft", ev.craft, f"the formation has {form.n} members")
    if mpc.formulation == "time" and mpc.decomposition != "central":
        raise ConfigError("mpc.decomposition", mpc.decomposition,
                          "the time-domain baseline couples craft through its formation term: central only")
    collocation(mpc.nodes, mpc.n_points)
    make_solver(cfg.solver)
    families, why = UNSUPPORTED.get(cfg.vehicle.name, ((), ""))
    if mpc.nodes in families:
        warnings.warn(f"vehicle {cfg.vehicle.name} is unsupported with mpc.nodes={mpc.nodes}: {why}", stacklevel=2)
    return path, form, refs, updater.gains(cfg.velocity_updater, form.k2_signs())


def build(cfg: RunConfig) -> Setup:
    """Validate, then build the OCP and the solver (once)."""
    path, form, refs, g = validate(cfg)
    mpc = cfg.mpc
    n = form.n + 1
    coll = collocation(mpc.nodes, mpc.n_points)
    solver = make_solver(cfg.solver)
    if mpc.formulation == "spatial":
        n_ocp = 1 if mpc.decomposition == "per_vehicle" else n
        ocp = ocp_spatial.build(n_ocp, cfg.vehicle, coll, mpc)
        ctrl = SpatialMPC(ocp, solver, refs, path, mpc, cfg.vehicle, cfg.solver.max_failures, n_craft=n)
    else:
        T = mpc.time_horizon or mpc.horizon / cfg.reference.u_ref
        ocp = ocp_temporal.build(n, cfg.vehicle, coll, mpc, T)
        ctrl = TemporalMPC(ocp, solver, refs, mpc, cfg.vehicle, cfg.solver.max_failures)
    return Setup(cfg, path, form, refs, refs.offsets, g, ctrl)


def nlp_sizes(cfg: RunConfig) -> dict:
    """Sizes of the NLP a run would solve, without running it (Table 3-1 study)."""
    path, dub_len, form = plan_path(cfg)
    n, mpc = form.n + 1, cfg.mpc
    coll = collocation(mpc.nodes, mpc.n_points)
    if mpc.formulation == "spatial":
        nlp = ocp_spatial.build(n, cfg.vehicle, coll, mpc).nlp
    else:
        nlp = ocp_temporal.build(n, cfg.vehicle, coll, mpc, mpc.time_horizon or mpc.horizon / cfg.reference.u_ref).nlp
    return {**nlp.sizes, "n_vehicles": n, "n_members": form.n}


def initial_state(su: Setup) -> np.ndarray:
    """Plant state (n + 1, 6) at the start: on the reference, or abreast (line start)."""
    cfg, path, refs = su.cfg, su.path, su.refs
    if cfg.scenario.initial == "line":
        n = len(su.offsets)
        s = np.full(n, cfg.scenario.line_start_s)
        d = np.r_[0.0, su.formation.offsets[:, 1]]
    else:
        s, d = refs.start_coords()
    xy = path.to_world(s, d)
    x = np.zeros((len(s), 6))
    x[:, :2], x[:, 2] = xy, path.heading(s)
    if cfg.scenario.initial == "formation":     # along each slot's velocity (the rigid sweep's tangent)
        sig = refs.profile.s_start
        k = float(path.curvature(sig))
        a, b = su.offsets[:, 0], su.offsets[:, 1]
        x[:, 2] = float(path.heading(sig)) + np.arctan2(k * a, 1.0 - k * b)
    x[:, 3] = refs.u_r_at(s[:, None])[:, 0]
    if cfg.scenario.initial == "line":
        x[:, 3] = x[0, 3]          # abreast, all at V_c's speed
    return x


def _window(cfg: RunConfig) -> float:
    return max(0.5, 3.0 * cfg.reference.u_ref * cfg.mpc.sample_time)


def run(cfg: RunConfig, observer: Observer | None = None, seed: int | None = 0) -> RunResult:
    """Run one closed loop to the end of the path (or OFF, or failure).

    ``seed`` seeds the plant's measurement noise (``plant.position_noise``).
    The controller sees measured positions; every figure uses the true state.
    """
    t_wall = time.perf_counter()
    su = build(cfg)
    Ts, sc = cfg.mpc.sample_time, cfg.scenario
    plant = Plant(cfg.plant.vehicle(cfg.vehicle), initial_state(su), cfg.plant.substeps,
                  cfg.plant.position_noise, seed)
    noisy = cfg.plant.position_noise > 0
    n = len(su.offsets)
    info = run_info(su)
    if observer:
        observer.on_start(info)
    rows, events = [], []
    pending = sorted([("impulse", e) for e in sc.impulses] + [("failure", f) for f in sc.failures],
                     key=lambda kv: kv[1].at_s)
    s_guess = su.refs.start_coords()[0] if sc.initial == "formation" else np.full(n, sc.line_start_s)
    status, error, off_since = "failed", None, None
    try:
        for step in range(cfg.max_steps):
            t = step * Ts
            t_step0 = time.perf_counter()
            state, meas = plant.state, plant.measure()
            pr = su.path.project(meas[:, :2], s_guess, _window(cfg))
            if not pr.ok.all():
                k = int(np.argmax(~pr.ok))
                raise DomainExit(k, STATUS_REASON[int(pr.status[k])], state[k, :2])
            s_guess = pr.s
            s_c = float(pr.s[0])
            step_events = []
            while pending and pending[0][1].at_s <= s_c:
                kind, ev = pending.pop(0)
                psi_k = float(su.path.heading(pr.s[ev.craft]))
                if kind == "impulse":
                    plant.impulse(ev.craft, psi_k, ev.direction, ev.magnitude)
                    detail = f"{ev.direction} {ev.magnitude} N s"
                else:
                    plant.fail(ev.craft)
                    detail = "stopped dead, no actuation"
                step_events.append({"step": step, "t": t, "kind": kind, "craft": ev.craft, "detail": detail})
            if step_events:
                state = plant.state
                meas = np.c_[meas[:, :2], state[:, 2:]] if noisy else state
            coords = np.stack([pr.s, pr.d, wrap_angle(state[:, 2] - su.path.heading(pr.s))], axis=1)
            psi_c = float(su.path.heading(s_c))
            E = updater.ekc(state[:, :2], su.offsets)                       # true: the figures
            verr = metrics.vector_error(state[:, :2], psi_c, su.offsets)
            true_coords = coords
            if noisy:        # the updater sees what the controller sees
                pm = meas[:, :2]
                tr = su.path.project(state[:, :2], pr.s, _window(cfg))
                true_coords = np.stack([tr.s, tr.d, coords[:, 2]], axis=1)
                E_m = updater.ekc(pm, su.offsets)
                verr_m = metrics.vector_error(pm, psi_c, su.offsets)
            else:
                pm, E_m, verr_m = state[:, :2], E, verr
            E_upd = E_m if cfg.velocity_updater.error == "ekc" else updater.along_track(pm, su.offsets, psi_c)
            Em = updater.safety_error(verr_m)
            u_r = su.refs.u_r_at(su.refs.slot_s_at(s_c)[:, None])[:, 0]    # each slot's speed
            if cfg.mpc.formulation == "spatial":
                mode, factor = updater.update(E_upd, Em, cfg.velocity_updater, su.gains)
            elif cfg.velocity_updater.enabled and Em >= cfg.velocity_updater.t1:
                mode, factor = updater.OFF, np.zeros(n)      # time is the reference: only the safety stop
            else:
                mode, factor = updater.TRACK, np.ones(n)
            if mode == updater.OFF or off_since is not None:
                if off_since is None:
                    off_since = t
                    step_events.append({"step": step, "t": t, "kind": "off", "craft": -1,
                                        "detail": f"E_m = {Em:.3f} m >= t1"})
                mode = updater.OFF
                plan = None
                inputs = braking(state, cfg.vehicle)
            else:
                if step == 0:     # the first plan is computed before the start, as on a real craft
                    t0 = time.perf_counter()
                    su.controller.control(t, meas, coords, factor)
                    info["prepare_time_s"] = time.perf_counter() - t0
                plan = su.controller.control(t, meas, coords, factor)
                inputs = plan.inputs
                if not plan.ok:
                    step_events.append({"step": step, "t": t, "kind": "solver_failure", "craft": -1,
                                        "detail": f"{plan.status}; {plan.mode}"})
                if mode == updater.SLOW and (not rows or rows[-1]["mode"][0] != updater.SLOW):
                    step_events.append({"step": step, "t": t, "kind": "slow_down", "craft": -1,
                                        "detail": f"E_m = {Em:.3f} m >= t2"})
            # measurement to inputs: the controller's whole step (less the untimed first plan)
            t_step = time.perf_counter() - t_step0 - (info.get("prepare_time_s", 0.0) if step == 0 else 0.0)
            stalled = plan.stalled if plan is not None and plan.stalled is not None else np.zeros(n, bool)
            data = _step_data(su, step, t, s_c, state, true_coords, inputs, u_r, factor, E, verr, plan, mode,
                              step_events)
            rows.append(_rows(data, stalled, plan, t_step))
            events += step_events
            if observer:
                observer.on_step(data)
            if plan is not None and plan.mode == BRAKING:
                error = (f"solver failed {su.controller.failures} step(s) in a row with no plan to fall back on "
                         f"({plan.status}); braked")
                break
            if off_since is not None and (np.all(np.abs(state[plant.failed == False, 3:5]) < STOPPED)
                                          or t - off_since > STOP_TIMEOUT):
                status = "off"
                break
            if s_c >= su.refs.profile.s_end and off_since is None:
                status = "ok"
                break
            plant.step(inputs, Ts)
            if not np.all(np.isfinite(plant.state)):
                error = "plant state became non-finite"
                break
        else:   # a step budget, not a fault: reached_end says whether the path was done; switched off stays off
            status = "off" if off_since is not None else "ok"
    except DomainExit as exc:
        error = str(exc)
        events.append({"step": len(rows), "t": len(rows) * Ts, "kind": "domain", "craft": exc.craft,
                       "detail": exc.reason})
    except BaseException as exc:
        if observer:
            observer.on_end(None, exc)
        raise
    result = _result(su, rows, events, status, error, info, time.perf_counter() - t_wall)
    if observer:
        observer.on_end(result, None)
    return result


class DomainExit(Exception):
    """A craft left the domain of the path coordinates (before start, after end, curve centre)."""

    def __init__(self, craft: int, reason: str, xy):
        self.craft, self.reason = craft, reason
        super().__init__(f"craft {craft} at ({xy[0]:.3f}, {xy[1]:.3f}) left the path's domain: {reason}")


def run_info(su: Setup) -> dict:
    nlp = su.controller.ocp.nlp
    n_ocp = su.controller.ocp.n_craft
    scale = len(su.offsets) // n_ocp
    sizes = {k: v * scale if k.startswith(("nlp_", "n_dyn", "n_init", "n_path")) else v
             for k, v in nlp.sizes.items()}
    return {
        "craft_names": ["Vc", *su.formation.names],
        "offsets": su.offsets.tolist(),
        "path_xy": su.path.sample(max(200, int(su.path.length / 0.02))),
        "switch_points": su.path.switch_points.tolist(),
        "reference_xy": su.refs.reference_xy(),
        "nlp": {**sizes, "nlp_blocks": scale},
        "vehicle": vars(su.cfg.vehicle).copy(),
        "s_end": su.refs.profile.s_end,
        "n_points": su.cfg.mpc.n_points,
    }


def _step_data(su, step, t, s_c, state, coords, inputs, u_r, factor, E, verr, plan, mode, events) -> StepData:
    s = coords[:, 0]
    d_ref = su.refs.d_ref_at(s[:, None])[:, 0]
    lat = coords[:, 1] - su.refs.d_exact_at(s[:, None])[:, 0]
    N = su.cfg.mpc.n_points
    return StepData(
        step=step, t=t, s_c=s_c, state=state.copy(), path_coords=coords, inputs=inputs,
        d_ref=d_ref, u_r=u_r, u_rf=u_r * factor, lat_err=lat, ekc=E, formation_err=verr,
        horizon_xy=plan.horizon_xy if plan is not None else np.repeat(state[:, None, :2], N, 1),
        solve_time=plan.solve_time if plan else 0.0, iterations=plan.iterations if plan else 0,
        solver_ok=plan.ok if plan else True, objective=plan.objective if plan else float("nan"),
        mode=mode, timing=plan.timing if plan else {}, events=events,
        solver_result=("rescued" if plan.rescued else plan.result) if plan else "none")


def _rows(d: StepData, stalled: np.ndarray, plan, t_step: float) -> dict:
    """Column arrays of one step (one entry per craft)."""
    n = len(d.state)
    tm = d.timing
    rep = lambda v: np.full(n, v)  # noqa: E731
    return {
        "step": rep(d.step), "t": rep(d.t), "craft": np.arange(n), "virtual": np.arange(n) == 0,
        "s": d.path_coords[:, 0], "d": d.path_coords[:, 1], "e_psi": d.path_coords[:, 2],
        "x": d.state[:, 0], "y": d.state[:, 1], "psi": d.state[:, 2],
        "u": d.state[:, 3], "v": d.state[:, 4], "r": d.state[:, 5],
        "tau1": d.inputs[:, 0], "tau2": d.inputs[:, 1],
        "d_ref": d.d_ref, "u_r": d.u_r, "u_rf": d.u_rf, "lat_err": d.lat_err, "ekc": d.ekc,
        "formation_err": d.formation_err,
        "solve_time": rep(d.solve_time), "iterations": rep(d.iterations), "solver_ok": rep(d.solver_ok),
        "solver_result": rep(d.solver_result),
        "objective": rep(d.objective), "t_params": rep(tm.get("t_params", 0.0)),
        "t_solve": rep(tm.get("t_solve", 0.0)), "t_extract": rep(tm.get("t_extract", 0.0)),
        "t_step": rep(t_step),
        "mode": rep(d.mode if plan is None or plan.mode == SOLVED else plan.mode),
        "stalled": stalled.copy(),
    }


def _result(su: Setup, rows, events, status, error, info, wall) -> RunResult:
    cols = list(STEP_COLUMNS) + ["stalled"]
    steps = (pd.DataFrame({c: np.concatenate([r[c] for r in rows]) for c in cols}) if rows
             else pd.DataFrame({c: [] for c in cols}))
    cfg = su.cfg
    summary = metrics.summarize(steps, cfg.mpc.sample_time) if rows else {"n_steps": 0}
    members = steps[~steps.virtual.astype(bool)] if rows else steps
    summary["min_separation_m"] = _min_sep(members)
    summary.update({k: v for k, v in info["nlp"].items()})
    at = [e.at_s for e in cfg.scenario.impulses]
    if at and rows:
        per = steps[steps.craft == 0]
        err = members.groupby("step").formation_err.max().to_numpy()
        summary["recovery_lengths_m"] = metrics.recoveries(per.s.to_numpy(), err, at)
    summary.update({
        "status": status if error is None else "failed", "error": error,
        "reached_end": bool(rows) and status == "ok" and rows[-1]["s"][0] >= su.refs.profile.s_end,
        "all_stopped": bool(rows) and bool(np.all(np.abs(steps[steps.step == steps.step.max()][["u", "v"]].to_numpy()) < STOPPED)),
        "n_vehicles": len(su.offsets), "n_members": su.formation.n,
        "stalled_steps": int(steps.stalled.sum()) if rows else 0,
        "solver_fallbacks": int((steps[steps.craft == 0]["mode"] == "fallback").sum()) if rows else 0,
        "wall_time_s": wall,
        "prepare_time_s": info.get("prepare_time_s", float("nan")),
    })
    return RunResult(summary=summary, steps=steps, events=events, info=info)


def _min_sep(members: pd.DataFrame) -> float:
    if members.empty or members.craft.nunique() < 2:
        return float("nan")
    best = np.inf
    for _, g in members.groupby("step"):
        best = min(best, metrics.min_separation(g[["x", "y"]].to_numpy()))
    return float(best)
