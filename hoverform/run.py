"""One closed-loop run: ``run(RunConfig) -> RunResult`` = validate -> build -> ClosedLoop.run().

``validate`` returns what it checked and built (``Checked``); ``build`` and ``run`` take it, so
nothing is built twice.

scenario -> Dubins path + runways -> formation -> reference tables
controller = OCP (spatial or time) + solver plug-in, built once
every Ts (hoverform.loop): measure -> events -> update -> control -> record
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

from . import reference, scenarios, updater
from .collocation import collocation
from .config import RunConfig
from .dubins import shortest_path
from .errors import ArgumentError, ConfigError
from .formation import Formation
from .loop import ClosedLoop
from .mpc import SpatialMPC, TemporalMPC
from .ocp import spatial as ocp_spatial
from .ocp import temporal as ocp_temporal
from .path import Path
from .plant import Plant
from .result import Observer, RunResult, StepSink
from .solvers import make as make_solver
from .spatial import Q_MIN
from .vehicle import UNSUPPORTED

MAX_PATH_LENGTH = 2000.0  # m: a longer path is taken for a typo (its reference tables would not fit in memory)


@dataclass
class Checked:
    """A validated run (:func:`validate`): the config and what its checks built, no NLP yet."""

    cfg: RunConfig
    path: Path
    formation: Formation
    refs: reference.References
    gains: updater.Gains
    prepared: tuple | None = None   # (OCP, solver) whose compiled code validation started; the first build takes them

    def take_prepared(self) -> tuple | None:
        """The (OCP, solver) that validation made and started compiling, to the first build that
        asks: any later build (of this validation or of another one of the same config) makes its
        own, since a solver serves one controller."""
        out, self.prepared = self.prepared, None
        if out is None or not (_PREPARED and _PREPARED[-1][1] is out):
            return None             # none, or taken by another build
        _PREPARED.clear()
        return out

    @property
    def offsets(self) -> np.ndarray:
        """(n + 1, 2) slot offsets, V_c first (m, formation frame)."""
        return self.refs.offsets


@dataclass
class Setup(Checked):
    """Everything built once before the loop: the checked run and its controller."""

    controller: SpatialMPC | TemporalMPC | None = None


def plan_path(cfg: RunConfig) -> tuple[Path, float, Formation]:
    """The modified Dubins path (extended by a margin for the horizon), the Dubins
    length (m) and the formation."""
    return _plan(cfg)[:3]


def _plan(cfg: RunConfig):
    """plan_path's results and the scenario fitted to the formation."""
    form = scenarios.formation(cfg.formation)
    sc = scenarios.fit(cfg.scenario, form) if cfg.scenario.fit_formation else cfg.scenario
    try:
        dub = shortest_path(sc.start, sc.goal, sc.radius)
        margin = cfg.mpc.horizon + form.extent_ahead + 0.5
        path = Path.from_dubins(dub, sc.lead_in, sc.lead_out).extended(margin)
    except ArgumentError as exc:     # start, goal, radius, lead_in, lead_out: the scenario's
        raise ConfigError(f"scenario.{exc.field}", getattr(sc, exc.field, exc.value), exc.why) from None
    return path, dub.length, form, sc


def check_feasible(cfg: RunConfig, refs: reference.References) -> None:
    """Domain and actuator checks that need the references (one-line ConfigErrors)."""
    kappas = refs.path.segment_curvatures
    qk = np.array([np.min(1.0 - d * kappas[seg]) for d, seg in zip(refs.d_exact, refs.segment)])   # per craft
    if qk.min() <= Q_MIN:
        k = int(np.argmin(qk))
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


def _collocation(mpc):
    """The OCP's collocation (its family and node count: mpc.nodes, mpc.n_points)."""
    try:
        return collocation(mpc.nodes, mpc.n_points)
    except ArgumentError as exc:
        field = {"family": "nodes", "n": "n_points"}.get(exc.field, exc.field)
        raise ConfigError(f"mpc.{field}", getattr(mpc, field, exc.value), exc.why) from None


def validate(cfg: RunConfig, prepare: bool = False) -> Checked:
    """Every check that needs no NLP: path, formation, references, gains, solver and its
    options. What it built is returned, for :func:`build` (and :func:`run`) to use.

    Raises ConfigError (one line naming the field) on the first bad value; cheap
    enough to run for every job of a sweep before any job starts. ``prepare``: this
    process builds the run next, so where large reference tables are to be made, the
    controller's OCP and solver are made first and their code compiles beside the tables
    (``Checked.prepared``).
    """
    if not isinstance(cfg, RunConfig):
        raise ConfigError("config", type(cfg).__name__, "run() takes a hoverform.RunConfig")
    path, dub_len, form, sc = _plan(cfg)
    mpc = cfg.mpc
    check_length(cfg, sc, path, dub_len)
    tables = dict(lead_in=sc.lead_in, dubins_length=dub_len, lead_out=sc.lead_out,
                  drag_per_m=cfg.vehicle.du / cfg.vehicle.m)
    prepared = None
    if prepare:     # a validation that prepared this config before hands its OCP and solver on (the job after planning)
        prepared = _PREPARED[-1][1] if _PREPARED and _PREPARED[-1][0] == cfg else None
        if prepared is None and reference.to_make(path, form, cfg.reference, **tables):
            prepared = _prepare(cfg, form)
    try:
        refs = reference.build(path, form, cfg.reference, **tables)
    except ArgumentError as exc:    # name the config field
        if exc.field != "offsets":    # lead_in: shorter than the formation's extent behind V_c
            raise ConfigError(f"scenario.{exc.field}", exc.value, exc.why) from None
        raise ConfigError("formation.spacing", cfg.formation.spacing,       # a reference leaves the domain
                          f"{exc.why}; widen scenario.radius or shrink the formation") from None
    check_feasible(cfg, refs)
    for key, evs in (("impulses", sc.impulses), ("failures", sc.failures)):
        for ev in evs:
            if ev.craft > form.n:
                raise ConfigError(f"scenario.{key}.craft", ev.craft, f"the formation has {form.n} members")
    if mpc.formulation == "time" and mpc.decomposition != "central":
        raise ConfigError("mpc.decomposition", mpc.decomposition,
                          "the time-domain baseline couples craft through its formation term: central only")
    _collocation(mpc)
    make_solver(cfg.solver)
    families, why = UNSUPPORTED.get(cfg.vehicle.name, ((), ""))
    if mpc.nodes in families:
        warnings.warn(f"vehicle {cfg.vehicle.name} is unsupported with mpc.nodes={mpc.nodes}: {why}", stacklevel=2)
    if prepared is not None:
        _PREPARED[:] = [(cfg, prepared)]
    return Checked(cfg, path, form, refs, updater.gains(cfg.velocity_updater, form.k2_signs()), prepared)


_PREPARED: list = []    # [(config, (OCP, solver))]: the last prepared validation's, until a build takes them


def _spatial_ocp(cfg: RunConfig, n: int):
    """The spatial OCP of a run of n craft: one craft's, batched, per vehicle; else all of them."""
    mpc = cfg.mpc
    return ocp_spatial.build(1 if mpc.decomposition == "per_vehicle" else n, cfg.vehicle, _collocation(mpc), mpc)


def _prepare(cfg: RunConfig, form: Formation) -> tuple | None:
    """(OCP, solver) of a spatial run, their compilers started (``SpatialMPC.prepare``); None for
    the time formulation, or where a value is bad (its own check names it, in its turn)."""
    if cfg.mpc.formulation != "spatial":
        return None
    try:
        ocp, solver = _spatial_ocp(cfg, form.n + 1), make_solver(cfg.solver)
        SpatialMPC.prepare(ocp, solver, cfg.mpc, form.n + 1)
    except (ArgumentError, ConfigError):
        return None
    return ocp, solver


def build(run: RunConfig | Checked) -> Setup:
    """The OCP and the solver, built once, for a config (validated first, its compiles beside
    its tables) or a validated run."""
    ck = run if isinstance(run, Checked) else validate(run, prepare=True)
    cfg, path, form, refs = ck.cfg, ck.path, ck.formation, ck.refs
    mpc = cfg.mpc
    n = form.n + 1
    if mpc.formulation == "spatial":
        ocp, solver = ck.take_prepared() or (_spatial_ocp(cfg, n), make_solver(cfg.solver))
        ctrl = SpatialMPC(ocp, solver, refs, path, mpc, cfg.vehicle, cfg.solver.max_failures, n_craft=n)
    else:
        T = mpc.time_horizon or mpc.horizon / cfg.reference.u_ref
        ocp = ocp_temporal.build(n, cfg.vehicle, _collocation(mpc), mpc, T)
        ctrl = TemporalMPC(ocp, make_solver(cfg.solver), refs, mpc, cfg.vehicle, cfg.solver.max_failures)
    return Setup(cfg, path, form, refs, ck.gains, controller=ctrl)


def nlp_sizes(cfg: RunConfig) -> dict:
    """Sizes of the NLP a run would solve, without running it (Table 3-1 study)."""
    path, dub_len, form = plan_path(cfg)
    n, mpc = form.n + 1, cfg.mpc
    coll = _collocation(mpc)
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


def run(cfg: RunConfig | Checked, observer: Observer | None = None, seed: int | None = 0,
        sink: StepSink | None = None) -> RunResult:
    """Run one closed loop to the end of the path (or OFF, or failure): hoverform.loop.

    ``cfg``: a config, or what :func:`validate` returned for it (not validated again).
    ``sink``: takes the step table in blocks as the run goes (``RunResult.steps`` is then
    empty), so that memory does not grow with the steps. ``seed`` seeds the plant's measurement noise (``plant.position_noise``).
    The controller sees measured positions; every figure uses the true state.
    """
    su = build(cfg)
    cfg = su.cfg
    plant = Plant(cfg.plant.vehicle(cfg.vehicle), initial_state(su), cfg.plant.substeps,
                  cfg.plant.position_noise, seed)
    return ClosedLoop(su, plant, observer, sink).run()
