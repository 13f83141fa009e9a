"""The dataclasses of one closed-loop run, validated on construction.

Every bad value raises :class:`hoverform.errors.ConfigError` naming the field
(dotted, as in the Hydra config: ``mpc.horizon``) and the value. Constructors
store and check parameters; they hold no other logic.
Units: SI (m, s, kg, N, N m); angles in radians.
"""

from __future__ import annotations

import math
from dataclasses import MISSING, dataclass, field, fields, is_dataclass, replace
from functools import partial

import numpy as np

from . import checks
from .collocation import FAMILIES as NODE_FAMILIES
from .collocation import MAX_POINTS
from .errors import ConfigError
from .formation import KINDS as FORMATION_KINDS
from .vehicle import VehicleParams

OFFSETS = ("exact", "approximated")
SPEEDS = ("rigid", "thesis")
FORMULATIONS = ("spatial", "time")
DECOMPOSITIONS = ("central", "per_vehicle")
INPUT_SCALES = ("si", "actuator")
INITIAL = ("formation", "line")
DIRECTIONS = ("back", "forward", "left", "right")
UPDATER_ERRORS = ("ekc", "along_track")


check_real = partial(checks.check_real, error=ConfigError)
check_int = partial(checks.check_int, error=ConfigError)
check_choice = partial(checks.check_choice, error=ConfigError)
check_name = partial(checks.check_name, error=ConfigError)
check_bool = partial(checks.check_bool, error=ConfigError)
check_pose = partial(checks.check_pose, error=ConfigError)


@dataclass(frozen=True)
class Impulse:
    """A velocity impulse on one craft's plant when V_c passes ``at_s`` (m).

    ``magnitude`` in N s; ``direction`` relative to the craft's path heading:
    ``back`` opposes the motion, ``forward`` pushes along it, ``left``/``right``
    push *towards* that side (a push "from the right" is ``left``).
    """

    craft: int
    at_s: float
    direction: str
    magnitude: float = 0.5

    def __post_init__(self):
        check_int("scenario.impulses.craft", self.craft, lo=1)
        check_real("scenario.impulses.at_s", self.at_s, nonneg=True)
        check_choice("scenario.impulses.direction", self.direction, DIRECTIONS)
        check_real("scenario.impulses.magnitude", self.magnitude, positive=True)


@dataclass(frozen=True)
class Failure:
    """Member ``craft`` (1-based) stops dead and can no longer actuate when V_c passes ``at_s``."""

    craft: int
    at_s: float

    def __post_init__(self):
        check_int("scenario.failures.craft", self.craft, lo=1)
        check_real("scenario.failures.at_s", self.at_s, nonneg=True)


@dataclass(frozen=True)
class ScenarioConfig:
    """Path, start and events. Defaults: the thesis path (LSL, R = 2 m).

    ``fit_formation``: widen the radius and runways to fit the formation
    (``hoverform.scenarios.fit``), for the scaling study of large formations.
    """

    name: str = "nominal"
    start: tuple = (0.0, 0.0, 0.0)
    goal: tuple = (0.0, 7.0, math.pi)
    radius: float = 2.0
    lead_in: float = 0.72
    lead_out: float = 0.72
    initial: str = "formation"
    line_start_s: float = 0.6196
    impulses: tuple = ()
    failures: tuple = ()
    fit_formation: bool = False

    def __post_init__(self):
        if not isinstance(self.name, str) or not self.name:
            raise ConfigError("scenario.name", self.name, "must be a scenario name")
        object.__setattr__(self, "start", check_pose("scenario.start", self.start))
        object.__setattr__(self, "goal", check_pose("scenario.goal", self.goal))
        check_real("scenario.radius", self.radius, positive=True, lo=0.02)   # arcs resolved by the 2 mm reference grid
        check_real("scenario.lead_in", self.lead_in, positive=True)
        check_real("scenario.lead_out", self.lead_out, positive=True)
        check_choice("scenario.initial", self.initial, INITIAL)
        check_real("scenario.line_start_s", self.line_start_s, nonneg=True)
        check_bool("scenario.fit_formation", self.fit_formation)
        if self.start == self.goal:
            raise ConfigError("scenario.goal", self.goal, "equals scenario.start: no path to plan")
        for key in ("impulses", "failures"):
            if not isinstance(getattr(self, key), (list, tuple)):
                raise ConfigError(f"scenario.{key}", getattr(self, key), "must be a list of events")
        object.__setattr__(self, "impulses", tuple(_as(Impulse, i, "scenario.impulses") for i in self.impulses))
        object.__setattr__(self, "failures", tuple(_as(Failure, f, "scenario.failures") for f in self.failures))


@dataclass(frozen=True)
class FormationConfig:
    """Formation shape: ``triangle`` (thesis: 3 members, 0.6 m sides) or a generator."""

    kind: str = "triangle"
    size: int = 3
    spacing: float = 0.6

    def __post_init__(self):
        check_choice("formation.kind", self.kind, FORMATION_KINDS)
        check_int("formation.size", self.size, lo=1, hi=100_000)
        check_real("formation.spacing", self.spacing, positive=True)
        if self.kind == "triangle" and self.size != 3:
            raise ConfigError("formation.size", self.size, "the triangle has 3 members; use line, wedge, grid or column")


@dataclass(frozen=True)
class ReferenceConfig:
    """Reference offsets and speeds (m/s). ``start_speed``: the documented minimum
    speed every craft starts from and V_c brakes to, since the spatial model is
    singular at rest (spec 5). ``speed``: ``rigid`` (the slot's speed along the
    rigid sweep, spec erratum 10) or ``thesis`` (Algorithm 3's u_ref (1 - kappa d),
    an approximation; ``transition`` m spread its jumps). ``kink_speed`` (m/s, None:
    off): V_c slows at its path's curvature switches so that no slot's velocity
    jumps by more (hoverform.reference.kink_dips)."""

    offset: str = "exact"
    speed: str = "rigid"
    kink_speed: float | None = 0.06
    u_ref: float = 0.3
    start_speed: float = 0.05
    transition: float = 0.2

    def __post_init__(self):
        check_choice("reference.offset", self.offset, OFFSETS)
        check_choice("reference.speed", self.speed, SPEEDS)
        if self.kink_speed is not None:
            check_real("reference.kink_speed", self.kink_speed, positive=True)
        check_real("reference.u_ref", self.u_ref, positive=True)
        check_real("reference.start_speed", self.start_speed, positive=True)
        check_real("reference.transition", self.transition, positive=True)
        if self.start_speed >= self.u_ref:
            raise ConfigError("reference.start_speed", self.start_speed, f"must be below reference.u_ref={self.u_ref}")


@dataclass(frozen=True)
class MpcConfig:
    """Controller settings. ``horizon`` in m (spatial) and ``time_horizon`` in s
    (time formulation; None: horizon / u_ref).

    Defaults: Table 4-2 where it fits the MVWT craft (K_d = 1, H = 0.5 m,
    Ts = 0.2 s); K_u, K_U, K_dd and N retuned for it (README, departures: with
    the thesis's K_u = 1/12, K_U = 1/100, N = 5 the nominal case stays inside
    2.5 cm but disturbances and the line start recover more slowly).
    ``name``: the preset's name (a label for results; not a setting).
    """

    name: str = "default"
    formulation: str = "spatial"
    nodes: str = "lgl"
    n_points: int = 7
    horizon: float = 0.5
    time_horizon: float | None = None
    sample_time: float = 0.2
    warm_start: bool = True
    K_d: float = 1.0
    K_u: float = 0.6
    K_U: float = 1e-4
    K_dd: float = 0.1
    K_p: float = 1.0
    sdot_min: float = 0.01
    decomposition: str = "central"
    collocate_initial: bool | None = None
    input_scale: str = "actuator"

    def __post_init__(self):
        check_name("mpc.name", self.name)
        check_choice("mpc.formulation", self.formulation, FORMULATIONS)
        check_choice("mpc.nodes", self.nodes, NODE_FAMILIES)
        check_int("mpc.n_points", self.n_points, lo=2, hi=MAX_POINTS)
        check_real("mpc.horizon", self.horizon, positive=True)
        if self.time_horizon is not None:
            check_real("mpc.time_horizon", self.time_horizon, positive=True)
        check_real("mpc.sample_time", self.sample_time, positive=True)
        check_bool("mpc.warm_start", self.warm_start)
        if self.collocate_initial is not None:
            check_bool("mpc.collocate_initial", self.collocate_initial)
        if self.collocate_initial and self.nodes in ("lg", "radau"):
            raise ConfigError("mpc.collocate_initial", True, f"mpc.nodes={self.nodes} has no collocation point "
                              "at the initial node (its node 0 only carries the initial state)")
        check_choice("mpc.input_scale", self.input_scale, INPUT_SCALES)
        for name in ("K_d", "K_u", "K_U", "K_dd", "K_p"):
            check_real(f"mpc.{name}", getattr(self, name), nonneg=True)
        check_real("mpc.sdot_min", self.sdot_min, positive=True)
        check_choice("mpc.decomposition", self.decomposition, DECOMPOSITIONS)

    @property
    def collocates_initial(self) -> bool:
        """Whether node 0 carries a collocation residual: ``collocate_initial``, or, when
        that is None, each formulation's measured choice: not in space (its stiff dynamics at
        low progress speed tie the first input to the slope at a fixed state, issue 9), but
        in time (left free, the applied input is only smoothed: a 16-member grid then
        oscillates, 0.247 m against 0.007 m) where the family has a node-0 point."""
        if self.collocate_initial is not None:
            return self.collocate_initial
        return self.formulation == "time" and self.nodes not in ("lg", "radau")


@dataclass(frozen=True)
class UpdaterConfig:
    """Velocity updater (Algorithm 4; Table 4-2 defaults).

    ``K1``: slow-down gains of the members (a tuple is assigned in order and
    repeats over larger formations; a scalar applies to all), ``K1_c`` V_c's.
    ``K2``: a magnitude, signed + for members ahead of V_c and - for members
    behind (0 abreast), or a per-member tuple taken as given (signs checked).
    ``error``: the shaping error, ``ekc`` (the thesis's E_kc) or ``along_track``
    (see hoverform.updater); t1 and t2 always act on the vector error.
    ``slow_shape``: keep the K2 shape term in the slow-down band (a stated
    departure from line 8 of Algorithm 4). ``factor_min``/``factor_max``
    (None: unbounded): clip of the speed factors.
    """

    name: str = "default"
    enabled: bool = True
    error: str = "along_track"
    t1: float = 0.4
    t2: float = 0.1
    K1: tuple | float = (2.8, 2.9, 3.1)
    K1_c: float = 3.5    # line start (V_c slows to 0.65 in the slow band): 0.555 m to 5 cm; 3.0: 0.679 m
    K2: tuple | float = 10.0
    slow_shape: bool = True
    factor_min: float = 0.5
    factor_max: float | None = 1.5

    def __post_init__(self):
        check_name("velocity_updater.name", self.name)
        check_bool("velocity_updater.enabled", self.enabled)
        check_choice("velocity_updater.error", self.error, UPDATER_ERRORS)
        check_real("velocity_updater.t1", self.t1, positive=True)
        check_real("velocity_updater.t2", self.t2, positive=True)
        if self.t2 >= self.t1:
            raise ConfigError("velocity_updater.t2", self.t2, f"must be below velocity_updater.t1={self.t1}")
        for name in ("K1", "K2"):
            v = getattr(self, name)
            if isinstance(v, (list, tuple)):
                if not v:
                    raise ConfigError(f"velocity_updater.{name}", v, "must not be empty")
                object.__setattr__(self, name, tuple(check_real(f"velocity_updater.{name}", k) for k in v))
            else:
                check_real(f"velocity_updater.{name}", v)
        check_real("velocity_updater.K1_c", self.K1_c)
        for name, k in [("K1", k) for k in np.atleast_1d(self.K1)] + [("K1_c", self.K1_c)]:
            if not 0 < k * self.t2 < 1:
                raise ConfigError(f"velocity_updater.{name}", float(k), f"K1*t2 must lie in (0, 1) with t2={self.t2}")
        check_bool("velocity_updater.slow_shape", self.slow_shape)
        check_real("velocity_updater.factor_min", self.factor_min, nonneg=True, hi=1.0)
        if self.factor_max is not None:
            check_real("velocity_updater.factor_max", self.factor_max, lo=1.0)
        if not isinstance(self.K2, tuple) and self.K2 < 0:
            raise ConfigError("velocity_updater.K2", self.K2, "a scalar K2 is a magnitude (>= 0); signs follow the formation")


@dataclass(frozen=True)
class SolverConfig:
    """A solver plug-in by name with its options (passed to the plug-in).

    ``time_cap`` (s, None: none): a solve that takes longer counts as a failed
    step (the controller falls back). ``max_failures``: consecutive failed
    steps survived on the shifted previous plan before the controller brakes.
    ``label``: the name results use for this set-up (default: ``name``), e.g.
    ``sqp_daqp`` for the sqp plug-in on the daqp QP back end.
    """

    name: str = "ipopt"
    max_iter: int = 200
    tol: float = 1e-6
    options: dict = field(default_factory=dict)
    max_failures: int = 3
    time_cap: float | None = None
    label: str = ""

    @property
    def id(self) -> str:
        """The solver's name in results: the label, or the plug-in name."""
        return self.label or self.name

    def __post_init__(self):
        if not isinstance(self.name, str) or not self.name:
            raise ConfigError("solver.name", self.name, "must be a solver name")
        check_int("solver.max_iter", self.max_iter, lo=1)
        check_real("solver.tol", self.tol, positive=True)
        check_int("solver.max_failures", self.max_failures, lo=1)
        if self.time_cap is not None:
            check_real("solver.time_cap", self.time_cap, positive=True)
        if not isinstance(self.options, dict):
            raise ConfigError("solver.options", self.options, "must be a mapping")
        if not isinstance(self.label, str):
            raise ConfigError("solver.label", self.label, "must be a string")


@dataclass(frozen=True)
class PlantConfig:
    """The simulated craft: RK4 with ``substeps`` per sample time, and model mismatch.

    The controller keeps the nominal vehicle model; the plant's mass m is
    ``mass_scale`` times it and its drag (du, dv, dr) ``drag_scale`` times it.
    ``position_noise`` (m) is the standard deviation of the measured x, y of each
    member (V_c is virtual and measured exactly); figures are computed from the
    true state. The noise is seeded from the run's ``seed``.
    """

    substeps: int = 10
    mass_scale: float = 1.0
    drag_scale: float = 1.0
    position_noise: float = 0.0

    def __post_init__(self):
        check_int("plant.substeps", self.substeps, lo=1, hi=10_000)
        for k in ("mass_scale", "drag_scale"):
            object.__setattr__(self, k, check_real(f"plant.{k}", getattr(self, k), positive=True, hi=100.0))
        object.__setattr__(self, "position_noise",
                           check_real("plant.position_noise", self.position_noise, nonneg=True, hi=10.0))

    def vehicle(self, nominal: VehicleParams) -> VehicleParams:
        """The plant's craft: the nominal one with mass and drag scaled."""
        if self.mass_scale == 1.0 and self.drag_scale == 1.0:
            return nominal
        g = self.drag_scale
        return replace(nominal, m=nominal.m * self.mass_scale, du=nominal.du * g, dv=nominal.dv * g,
                       dr=nominal.dr * g)


@dataclass(frozen=True)
class RunConfig:
    """Everything one closed-loop run needs. ``max_steps`` bounds the run."""

    scenario: ScenarioConfig = field(default_factory=ScenarioConfig)
    vehicle: VehicleParams = field(default_factory=VehicleParams)
    formation: FormationConfig = field(default_factory=FormationConfig)
    reference: ReferenceConfig = field(default_factory=ReferenceConfig)
    mpc: MpcConfig = field(default_factory=MpcConfig)
    velocity_updater: UpdaterConfig = field(default_factory=UpdaterConfig)
    solver: SolverConfig = field(default_factory=SolverConfig)
    plant: PlantConfig = field(default_factory=PlantConfig)
    max_steps: int = 2000

    def __post_init__(self):
        for f in fields(self):
            if f.name == "max_steps":
                continue
            v = getattr(self, f.name)
            if isinstance(v, dict):
                object.__setattr__(self, f.name, _as(f.default_factory, v, f.name))
            elif not isinstance(v, f.default_factory):
                raise ConfigError(f.name, v, f"must be a {f.default_factory.__name__}")
        check_int("max_steps", self.max_steps, lo=1)


def _as(cls, value, name: str | None = None):
    """Build dataclass ``cls`` from a mapping, naming unknown keys in the error."""
    if isinstance(value, cls):
        return value
    if not isinstance(value, dict):
        raise ConfigError(name or cls.__name__, value, f"must be a mapping for {cls.__name__}")
    known = {f.name for f in fields(cls)}
    extra = sorted(set(value) - known, key=str)
    if extra:
        raise ConfigError(f"{name or cls.__name__}.{extra[0]}", value[extra[0]], "unknown field")
    missing = [f.name for f in fields(cls) if f.name not in value and f.default is MISSING
               and f.default_factory is MISSING]
    if missing:
        raise ConfigError(f"{name or cls.__name__}.{missing[0]}", None, "is required")
    return cls(**value)


def from_dict(d: dict) -> RunConfig:
    """Build a RunConfig from plain nested dicts (as bench composes them)."""
    if not isinstance(d, dict):
        raise ConfigError("config", d, "must be a mapping")
    return _as(RunConfig, d)


def to_dict(obj) -> dict:
    """Plain nested dict of a config dataclass (tuples become lists)."""
    if is_dataclass(obj):
        return {f.name: to_dict(getattr(obj, f.name)) for f in fields(obj)}
    if isinstance(obj, (list, tuple)):
        return [to_dict(v) for v in obj]
    if isinstance(obj, dict):
        return {k: to_dict(v) for k, v in obj.items()}
    return obj
