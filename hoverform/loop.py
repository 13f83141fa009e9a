"""The closed loop: every Ts, measure -> events -> update -> control -> record.

The plant (hoverform.plant), the controller (hoverform.mpc) and the velocity
updater (hoverform.updater) are kept apart, as do-mpc keeps simulator,
controller and estimator; :class:`ClosedLoop` owns only their order and the
run's end: the end of the path (``ok``), a formation switched off and stopped
(``off``), or a failure (``failed``: a craft left the path's domain, the
solver failed with no plan to fall back on, the plant diverged). The
controller and the updater see the *measured* positions; every figure is
computed from the true state.
"""

from __future__ import annotations

import functools
import time
from dataclasses import dataclass

import numpy as np
import pandas as pd

from . import metrics, updater
from .dubins import wrap_angle
from .formation import slot_gaps
from .mpc import BRAKING, Plan, braking
from .path import STATUS_REASON
from .plant import Plant
from .result import PER_STEP_COLUMNS, STEP_COLUMNS, Observer, RunResult, StepData, StepSink

STOPPED = 0.01      # m/s: below this every craft counts as stopped after OFF
STOP_TIMEOUT = 20.0  # s of braking after OFF before the run is ended anyway
SINK_ROWS = 10_000   # (step, craft) rows buffered before a block goes to the sink (~3 MB; the block
                     # and its parquet conversion cost ~4x that: 1024 members plateau 40 MB lower than at 50 000)


class DomainExit(Exception):
    """A craft left the domain of the path coordinates (before start, after end, curve centre)."""

    def __init__(self, craft: int, reason: str, xy):
        self.craft, self.reason = craft, reason
        super().__init__(f"craft {craft} at ({xy[0]:.3f}, {xy[1]:.3f}) left the path's domain: {reason}")


@dataclass
class Measured:
    """What one step knows before it acts (arrays over craft, V_c first)."""

    step: int
    t: float                 # s
    state: np.ndarray        # (n, 6) true plant state
    meas: np.ndarray         # (n, 6) as measured (noisy x, y)
    s: np.ndarray            # measured arc lengths (n,)
    d: np.ndarray            # measured lateral offsets (n,)
    psi_r: np.ndarray        # the path's heading psi_r(s) at the measured s (n,), rad
    e_psi: np.ndarray | None = None   # heading error psi - psi_r(s) (n,), rad: set once the events have acted

    @property
    def s_c(self) -> float:
        return float(self.s[0])


@dataclass
class Errors:
    """The formation's errors at one step as measured: what the updater decides on."""

    shaping: np.ndarray      # the updater's E (E_kc or along-track)
    safety: float            # E_m: the largest vector error (t1 and t2 act on it)
    vector: np.ndarray       # |p_k - slot_k| per craft


@dataclass
class Truth:
    """The step's figures, from the true state (made once the inputs are known: not in the step's time)."""

    coords: np.ndarray       # (n, 3) path coordinates s, d (m) and e_psi (rad)
    ekc: np.ndarray          # |r_k| - |p_k - p_c| (m)
    vector: np.ndarray       # |p_k - slot_k| (m)


class ClosedLoop:
    """One run of ``setup`` (hoverform.run.Setup) on ``plant``; :meth:`run` steps it to its end."""

    def __init__(self, setup, plant: Plant, observer: Observer | None = None, sink: StepSink | None = None):
        self.su, self.plant, self.observer, self.sink = setup, plant, observer, sink
        cfg = setup.cfg
        self.cfg, self.Ts = cfg, cfg.mpc.sample_time
        self.window = max(0.5, 3.0 * cfg.reference.u_ref * cfg.mpc.sample_time)   # m, projection search
        self.noisy = cfg.plant.position_noise > 0
        sc = cfg.scenario
        self.pending = sorted([("impulse", e) for e in sc.impulses] + [("failure", f) for f in sc.failures],
                              key=lambda kv: kv[1].at_s)
        n = len(setup.offsets)
        self.s_guess = setup.refs.start_coords()[0] if sc.initial == "formation" else np.full(n, sc.line_start_s)
        self.blocks = [StepBlock(n)]    # the step table not yet handed to the sink (all of it without one)
        self.per_step = []      # metrics.reduce_step of every step: the run's figures come from these
        self.separation = metrics.Separation(setup.offsets)
        self.events, self.off_since, self.last_mode, self.last = [], None, None, None
        self.info = run_info(setup)

    # -- the phases of one step ---------------------------------------------------
    def measure(self, step: int) -> Measured:
        """The plant's state and its measurement, projected on the path (DomainExit off it)."""
        state, meas = self.plant.state, self.plant.measure()
        pr = self.su.path.project(meas[:, :2], self.s_guess, self.window)
        if pr.status.any():             # a status other than OK (0)
            k = int(np.argmax(~pr.ok))
            raise DomainExit(k, STATUS_REASON[int(pr.status[k])], state[k, :2])
        self.s_guess = pr.s
        return Measured(step, step * self.Ts, state, meas, pr.s, pr.d, pr.psi)

    def fire_events(self, m: Measured) -> list[dict]:
        """The scenario's impulses and failures whose V_c arc length has come (acting on the plant now)."""
        out = []
        while self.pending and self.pending[0][1].at_s <= m.s_c:
            kind, ev = self.pending.pop(0)
            psi_k = float(m.psi_r[ev.craft])
            if kind == "impulse":
                self.plant.impulse(ev.craft, psi_k, ev.direction, ev.magnitude)
                detail = f"{ev.direction} {ev.magnitude} N s"
            else:
                self.plant.fail(ev.craft)
                detail = "stopped dead, no actuation"
            out.append({"step": m.step, "t": m.t, "kind": kind, "craft": ev.craft, "detail": detail})
        if out:
            m.state = self.plant.state
            m.meas = np.c_[m.meas[:, :2], m.state[:, 2:]] if self.noisy else m.state
        return out

    def errors(self, m: Measured, psi_c: float) -> Errors:
        """The formation's errors from the measured positions (the updater sees what the controller sees)."""
        su, cfg = self.su, self.cfg
        pm = m.meas[:, :2]
        gaps = slot_gaps(pm, psi_c, su.offsets)       # once for both
        verr = metrics.gap_length(gaps)
        shaping = (updater.ekc(pm, su.offsets) if cfg.velocity_updater.error == "ekc"
                   else updater.behind(gaps, psi_c))
        return Errors(shaping, updater.safety_error(verr), verr)

    def truth(self, m: Measured, psi_c: float, err: Errors, coords: np.ndarray) -> Truth:
        """The figures from the true state; without noise the measured ones (``coords``: the
        controller's path coordinates) are the true ones."""
        su = self.su
        true_xy = m.state[:, :2]
        if not self.noisy:
            E = err.shaping if self.cfg.velocity_updater.error == "ekc" else updater.ekc(true_xy, su.offsets)
            return Truth(coords, E, err.vector)
        tr = su.path.project(true_xy, m.s, self.window)
        return Truth(np.stack([tr.s, tr.d, m.e_psi], axis=1), updater.ekc(true_xy, su.offsets),
                     metrics.vector_error(true_xy, psi_c, su.offsets))

    def update(self, err: Errors) -> tuple[str, np.ndarray]:
        """(mode, speed factor per craft): Algorithm 4 in space; in time only the safety stop."""
        cfg, n = self.cfg, len(self.su.offsets)
        if cfg.mpc.formulation == "spatial":
            return updater.update(err.shaping, err.safety, cfg.velocity_updater, self.su.gains)
        if cfg.velocity_updater.enabled and err.safety >= cfg.velocity_updater.t1:
            return updater.OFF, np.zeros(n)      # time is the reference: only the safety stop
        return updater.TRACK, np.ones(n)

    def control(self, m: Measured, coords: np.ndarray, mode: str, factor: np.ndarray, err: Errors,
                events: list) -> tuple[str, Plan | None, np.ndarray]:
        """(mode, plan, inputs): brake once OFF (for good), else the controller's plan
        (``coords``: the measured path coordinates s, d, e_psi, (n, 3))."""
        if mode == updater.OFF or self.off_since is not None:
            if self.off_since is None:
                self.off_since = m.t
                events.append({"step": m.step, "t": m.t, "kind": "off", "craft": -1,
                               "detail": f"E_m = {err.safety:.3f} m >= t1"})
            return updater.OFF, None, braking(m.state, self.cfg.vehicle)
        ctrl = self.su.controller
        if m.step == 0:     # the first plan is computed before the start, as on a real craft
            t0 = time.perf_counter()
            ctrl.control(m.t, m.meas, coords, factor)
            self.info["prepare_time_s"] = time.perf_counter() - t0
        plan = ctrl.control(m.t, m.meas, coords, factor)
        if not plan.ok:
            events.append({"step": m.step, "t": m.t, "kind": "solver_failure", "craft": -1,
                           "detail": f"{plan.status}; {plan.mode}"})
        if mode == updater.SLOW and self.last_mode != updater.SLOW:
            events.append({"step": m.step, "t": m.t, "kind": "slow_down", "craft": -1,
                           "detail": f"E_m = {err.safety:.3f} m >= t2"})
        return mode, plan, plan.inputs

    def record(self, data: StepData, plan: Plan | None, t_step: float) -> None:
        stalled = plan.stalled if plan is not None and plan.stalled is not None else np.zeros(len(data.state), bool)
        row = _rows(data, stalled, t_step)
        block = self.blocks[-1]
        block.add(row)
        self.per_step.append(metrics.reduce_step(row, self.separation))
        self.last = row
        if block.full:
            if self.sink is not None:
                self.flush()
            else:
                self.blocks.append(StepBlock(block.n))
        self.events += data.events
        self.last_mode = data.mode
        if self.observer:
            self.observer.on_step(data)

    def flush(self) -> None:
        """Hand the buffered steps to the sink as one block of columns."""
        block = self.blocks[-1]
        if block.k:
            self.sink.write(block.columns())
            self.blocks = [StepBlock(block.n)]

    # -- the loop --------------------------------------------------------------------
    def step(self, step: int) -> tuple[str | None, str | None]:
        """One sample time; (status, error) once the run has ended, else (None, None)."""
        t_step0 = time.perf_counter()
        m = self.measure(step)
        events = self.fire_events(m)
        m.e_psi = wrap_angle(m.state[:, 2] - m.psi_r)
        psi_c = float(m.psi_r[0])       # V_c's (m.s_c = m.s[0])
        coords = np.empty((len(m.s), 3))          # np.stack([s, d, e_psi], axis=1), without its cost
        coords[:, 0], coords[:, 1], coords[:, 2] = m.s, m.d, m.e_psi
        err = self.errors(m, psi_c)
        mode, factor = self.update(err)
        mode, plan, inputs = self.control(m, coords, mode, factor, err, events)
        # measurement to inputs: the controller's whole step (less the untimed first plan)
        t_step = time.perf_counter() - t_step0 - (self.info.get("prepare_time_s", 0.0) if step == 0 else 0.0)
        truth = self.truth(m, psi_c, err, coords)
        self.record(_step_data(self.su, m, truth, inputs, factor, plan, mode, events), plan, t_step)
        if plan is not None and plan.mode == BRAKING:
            return "failed", (f"solver failed {self.su.controller.failures} step(s) in a row with no plan to "
                              f"fall back on ({plan.status}); braked")
        if self.off_since is not None and (np.all(np.abs(m.state[~self.plant.failed, 3:5]) < STOPPED)
                                           or m.t - self.off_since > STOP_TIMEOUT):
            return "off", None
        if m.s_c >= self.su.refs.profile.s_end and self.off_since is None:
            return "ok", None
        self.plant.step(inputs, self.Ts)
        if not np.all(np.isfinite(self.plant.state)):
            return "failed", "plant state became non-finite"
        return None, None

    def run(self) -> RunResult:
        t_wall = time.perf_counter()
        if self.observer:
            self.observer.on_start(self.info)
        status, error = None, None
        try:
            for step in range(self.cfg.max_steps):
                status, error = self.step(step)
                if status is not None:
                    break
            else:   # a step budget, not a fault: reached_end says whether the path was done; OFF stays off
                status = "off" if self.off_since is not None else "ok"
        except DomainExit as exc:
            status, error = "failed", str(exc)
            n = len(self.per_step)
            self.events.append({"step": n, "t": n * self.Ts, "kind": "domain", "craft": exc.craft, "detail": exc.reason})
        except BaseException as exc:
            if self.sink is not None:
                self.sink.abort()
            if self.observer:
                self.observer.on_end(None, exc)
            raise
        if self.sink is not None:
            self.flush()
            self.sink.close()
        result = self.result(status, error, time.perf_counter() - t_wall)
        if self.observer:
            self.observer.on_end(result, None)
        return result

    def result(self, status: str, error: str | None, wall: float) -> RunResult:
        """The run's figures (from the per-step rows), its steps (unless streamed) and events."""
        su, cfg, rows = self.su, self.cfg, self.per_step
        blocks = [b.columns() for b in self.blocks if b.k]
        steps = pd.DataFrame({c: np.concatenate([b[c] for b in blocks]) for c in STEP_COLUMNS} if blocks
                             else {c: [] for c in STEP_COLUMNS})
        per = pd.DataFrame(rows)
        summary = metrics.summarize(per, cfg.mpc.sample_time) if rows else {"n_steps": 0}
        summary.setdefault("min_separation_m", float("nan"))
        summary.update(self.info["nlp"])
        at = [e.at_s for e in cfg.scenario.impulses]
        if at and rows:
            summary["recovery_lengths_m"] = metrics.recoveries(per.s.to_numpy(), per.verr_max.to_numpy(), at)
        last = self.last
        summary.update({
            "status": status if error is None else "failed", "error": error,
            "reached_end": bool(rows) and status == "ok" and last["s"][0] >= su.refs.profile.s_end,
            "all_stopped": bool(rows) and bool(np.all(np.abs(np.c_[last["u"], last["v"]]) < STOPPED)),
            "n_vehicles": len(su.offsets), "n_members": su.formation.n,
            "stalled_steps": summary.get("stalled_steps", 0), "solver_fallbacks": summary.get("solver_fallbacks", 0),
            "wall_time_s": wall,
            "prepare_time_s": self.info.get("prepare_time_s", float("nan")),
        })
        return RunResult(summary=summary, steps=steps, events=self.events, info=self.info)


def run_info(su) -> dict:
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


def _step_data(su, m: Measured, truth: Truth, inputs, factor, plan: Plan | None, mode: str,
               events: list) -> StepData:
    """The step's record (after its inputs are known: what only the record needs is computed here).
    The tables now are the plan's (``Plan.reference``) where it read them at these s: the same
    values, read while the tables' rows were in the cache (at 1024 members 0.5-1 ms a step less)."""
    coords = truth.coords
    s, ref = coords[:, 0], plan.reference if plan is not None else None
    if ref is None:
        u_r = su.refs.u_r_at(su.refs.slot_s_at(m.s_c)[:, None])[:, 0]    # each slot's reference speed
    else:
        u_r = ref["u_r"]
    if ref is not None and np.array_equal(ref["s"], s):     # not with noise: the record's s are the true ones
        d_ref, d_exact = ref["d_ref"], ref["d_exact"]
    else:
        d_ref, d_exact = (v[:, 0] for v in su.refs.tables_at(s[:, None], "d_ref", "d_exact"))
    lat = coords[:, 1] - d_exact
    N = su.cfg.mpc.n_points
    return StepData(
        step=m.step, t=m.t, s_c=m.s_c, state=m.state.copy(), path_coords=coords, inputs=inputs,
        d_ref=d_ref, u_r=u_r, u_rf=u_r * factor, lat_err=lat, ekc=truth.ekc, formation_err=truth.vector,
        horizon=plan.horizon if plan is not None else functools.partial(np.repeat, m.state[:, None, :2].copy(), N, 1),
        solve_time=plan.solve_time if plan else 0.0, iterations=plan.iterations if plan else 0,
        solver_ok=plan.ok if plan else True, objective=plan.objective if plan else float("nan"),
        mode=mode, plan=plan.mode if plan else "none", timing=plan.timing if plan else {}, events=events,
        solver_result=("rescued" if plan.rescued else plan.result) if plan else "none")


def _rows(d: StepData, stalled: np.ndarray, t_step: float) -> dict:
    """One step's columns: an array over craft, or one value for the step (``PER_STEP_COLUMNS``,
    repeated over its craft by :class:`StepBlock`; ``craft`` and ``virtual`` are made there)."""
    tm = d.timing
    return {
        "step": d.step, "t": d.t,
        "s": d.path_coords[:, 0], "d": d.path_coords[:, 1], "e_psi": d.path_coords[:, 2],
        "x": d.state[:, 0], "y": d.state[:, 1], "psi": d.state[:, 2],
        "u": d.state[:, 3], "v": d.state[:, 4], "r": d.state[:, 5],
        "tau1": d.inputs[:, 0], "tau2": d.inputs[:, 1],
        "d_ref": d.d_ref, "u_r": d.u_r, "u_rf": d.u_rf, "lat_err": d.lat_err, "ekc": d.ekc,
        "formation_err": d.formation_err,
        "solve_time": d.solve_time, "iterations": d.iterations, "solver_ok": d.solver_ok,
        "solver_result": d.solver_result,
        "objective": d.objective, "t_params": tm.get("t_params", 0.0),
        "t_solve": tm.get("t_solve", 0.0), "t_extract": tm.get("t_extract", 0.0),
        "t_step": t_step, "mode": d.mode, "plan": d.plan,
        "stalled": stalled,
    }


class StepBlock:
    """Whole steps of the step table in one block of columns, made for SINK_ROWS (step, craft)
    rows of n craft and filled step by step: each step's per-craft values are copied in, so no
    step keeps its own arrays alive (and the controller's next temporaries reuse memory still
    in the caches: the 4-craft step median 0.256-0.284 -> 0.249-0.259 ms with the rows
    dropped instead, alternating runs); the one-value columns are held once a step."""

    FLOATS = ("s", "d", "e_psi", "x", "y", "psi", "u", "v", "r", "tau1", "tau2", "d_ref", "u_r", "u_rf",
              "lat_err", "ekc", "formation_err")

    def __init__(self, n: int):
        self.n, self.steps, self.k = n, -(-SINK_ROWS // n), 0      # craft, steps it holds, steps in it
        self.floats = np.empty((len(self.FLOATS), self.steps * n))
        self.stalled = np.empty(self.steps * n, bool)
        self.per_step = {c: [] for c in PER_STEP_COLUMNS}

    @property
    def full(self) -> bool:
        return self.k == self.steps

    def add(self, row: dict) -> None:
        """One step's columns (:func:`_rows`)."""
        a, b = self.k * self.n, (self.k + 1) * self.n
        for i, c in enumerate(self.FLOATS):
            self.floats[i, a:b] = row[c]
        self.stalled[a:b] = row["stalled"]
        for c, v in self.per_step.items():
            v.append(row[c])
        self.k += 1

    def columns(self) -> dict:
        """The block as columns of its own, one entry per (step, craft)."""
        m, n = self.k * self.n, self.n
        craft = np.tile(np.arange(n), self.k)
        out = {"craft": craft, "virtual": craft == 0, "stalled": self.stalled[:m].copy()}
        out.update({c: self.floats[i, :m].copy() for i, c in enumerate(self.FLOATS)})
        out.update({c: np.repeat(np.array(v), n) for c, v in self.per_step.items()})
        return {c: out[c] for c in STEP_COLUMNS}
