"""The bad inputs of ``docs/validation.md``: each a config (or CLI overrides) that must be
refused with one line naming the field; how the library and the CLI are asked, and the
table the doc holds (``python -m bench.faults --table``). The fault suite (bench.faults)
feeds them to the CLI; tests/test_validation.py to both.
"""

from __future__ import annotations

import contextlib
import io
import json
from dataclasses import dataclass, field
from pathlib import Path

NAN = float("nan")

# --------------------------------------------------------------------------- the bad inputs


@dataclass(frozen=True)
class BadInput:
    """One bad input: its CLI overrides, the same as a ``hoverform.config.from_dict``
    dict (None: CLI only), and the field its one-line error names."""

    id: str
    what: str
    overrides: tuple
    run: dict | None
    field: str
    cli_field: str | None = None          # what the CLI line names, when it differs (Hydra's own errors)
    registry: dict = field(default_factory=dict)   # solver plug-ins registered for this row only

    @property
    def expected_cli(self) -> str:
        return self.cli_field or self.field


def _b(id, what, overrides, run, fld, **kw) -> BadInput:
    return BadInput(id, what, tuple((overrides or "").split()), run, fld, **kw)


#: a plug-in whose package is not installed (module path that does not exist)
GHOST = {"ghost": "hoverform_ghost_backend.solver:Ghost"}

#: every bad input the harness must reject before any run (docs/validation.md)
BAD_INPUTS: tuple[BadInput, ...] = (
    _b("radius-zero", "turning radius <= 0", "scenario.radius=0", {"scenario": {"radius": 0}}, "scenario.radius"),
    _b("radius-nan", "turning radius NaN", "scenario.radius=nan", {"scenario": {"radius": NAN}}, "scenario.radius"),
    _b("radius-tiny", "turning radius below the 2 mm reference grid's reach", "scenario.radius=0.001",
       {"scenario": {"radius": 0.001}}, "scenario.radius"),
    _b("radius-huge", "turning radius so large the path exceeds 2 km", "scenario.radius=1e12",
       {"scenario": {"radius": 1e12}}, "scenario.radius"),
    _b("horizon-neg", "horizon <= 0", "mpc.horizon=-0.5", {"mpc": {"horizon": -0.5}}, "mpc.horizon"),
    _b("horizon-nan", "horizon NaN", "mpc.horizon=nan", {"mpc": {"horizon": NAN}}, "mpc.horizon"),
    _b("horizon-huge", "horizon so long the path exceeds 2 km", "mpc.horizon=1e9", {"mpc": {"horizon": 1e9}},
       "mpc.horizon"),
    _b("time-horizon-zero", "time horizon <= 0 (time formulation)", "mpc.time_horizon=0",
       {"mpc": {"time_horizon": 0}}, "mpc.time_horizon"),
    _b("sample-time-zero", "sample time <= 0", "mpc.sample_time=0", {"mpc": {"sample_time": 0}}, "mpc.sample_time"),
    _b("sample-time-nan", "sample time NaN", "mpc.sample_time=nan", {"mpc": {"sample_time": NAN}},
       "mpc.sample_time"),
    _b("speed-zero", "cruise speed <= 0", "reference.u_ref=0", {"reference": {"u_ref": 0}}, "reference.u_ref"),
    _b("speed-nan", "cruise speed NaN", "reference.u_ref=nan", {"reference": {"u_ref": NAN}}, "reference.u_ref"),
    _b("start-speed-neg", "start speed <= 0", "reference.start_speed=-0.05", {"reference": {"start_speed": -0.05}},
       "reference.start_speed"),
    _b("start-speed-above", "start speed above the cruise speed", "reference.start_speed=0.5",
       {"reference": {"start_speed": 0.5}}, "reference.start_speed"),
    _b("sdot-min-zero", "minimum progress speed <= 0", "mpc.sdot_min=0", {"mpc": {"sdot_min": 0}}, "mpc.sdot_min"),
    _b("mass-zero", "mass <= 0", "vehicle.m=0", {"vehicle": {"m": 0}}, "vehicle.m"),
    _b("mass-nan", "mass NaN", "vehicle.m=nan", {"vehicle": {"m": NAN}}, "vehicle.m"),
    _b("inertia-neg", "yaw inertia <= 0", "vehicle.Iz=-0.047", {"vehicle": {"Iz": -0.047}}, "vehicle.Iz"),
    _b("damping-zero", "damping <= 0", "vehicle.du=0", {"vehicle": {"du": 0}}, "vehicle.du"),
    _b("start-is-goal", "start equal to goal", "scenario.goal=[0.0,0.0,0.0]", {"scenario": {"goal": [0.0, 0.0, 0.0]}},
       "scenario.goal"),
    _b("goal-far", "goal so far the path exceeds 2 km", "scenario.goal=[100000.0,0.0,0.0]",
       {"scenario": {"goal": [1e5, 0.0, 0.0]}}, "scenario.goal"),
    _b("points-few", "fewer than 2 collocation points", "mpc.n_points=1", {"mpc": {"n_points": 1}}, "mpc.n_points"),
    _b("points-many", "absurdly many collocation points (> 40)", "mpc.n_points=1000", {"mpc": {"n_points": 1000}},
       "mpc.n_points"),
    _b("t2-ge-t1", "t2 >= t1", "velocity_updater.t2=0.4", {"velocity_updater": {"t2": 0.4}}, "velocity_updater.t2"),
    _b("K1-t2", "K1 t2 >= 1 (a member's gain)", "velocity_updater.K1=[2.8,12.0,3.1]",
       {"velocity_updater": {"K1": [2.8, 12.0, 3.1]}}, "velocity_updater.K1"),
    _b("K1c-t2", "K1_c t2 >= 1 (V_c's gain)", "velocity_updater.K1_c=10", {"velocity_updater": {"K1_c": 10}},
       "velocity_updater.K1_c"),
    _b("K2-ahead", "K2 < 0 for a member ahead of V_c (error=ekc)",
       "velocity_updater.error=ekc velocity_updater.K2=[-10,-10,-10]",
       {"velocity_updater": {"error": "ekc", "K2": [-10, -10, -10]}}, "velocity_updater.K2"),
    _b("K2-behind", "K2 > 0 for a member behind V_c (error=ekc)",
       "velocity_updater.error=ekc velocity_updater.K2=[10,10,-10]",
       {"velocity_updater": {"error": "ekc", "K2": [10, 10, -10]}}, "velocity_updater.K2"),
    _b("K2-along-track", "signed K2 with error=along_track (every K2 >= 0)", "velocity_updater.K2=[10,-10,-10]",
       {"velocity_updater": {"K2": [10, -10, -10]}}, "velocity_updater.K2"),
    _b("K2-scalar-neg", "scalar K2 < 0 (a magnitude)", "velocity_updater.K2=-10", {"velocity_updater": {"K2": -10}},
       "velocity_updater.K2"),
    _b("K2-count", "K2 list of the wrong length", "velocity_updater.K2=[10,-10]",
       {"velocity_updater": {"error": "ekc", "K2": [10, -10]}}, "velocity_updater.K2"),
    _b("same-offset", "two members at the same offset", "formation.spacing=1e-9", {"formation": {"spacing": 1e-9}},
       "formation.spacing"),
    _b("near-centre", "member within 10 % of a curve's centre (1 - d kappa <= 0.1)", "scenario.radius=0.33",
       {"scenario": {"radius": 0.33}}, "formation.spacing"),
    _b("past-centre", "member past a curve's centre (1 - d kappa <= 0)", "formation=line formation.size=9",
       {"formation": {"kind": "line", "size": 9}}, "formation.spacing"),
    _b("triangle-size", "a triangle of other than 3 members", "formation.size=5", {"formation": {"size": 5}},
       "formation.size"),
    _b("tau1-inverted", "inverted thrust bounds (tau1_min >= tau1_max)", "vehicle.tau1_min=5",
       {"vehicle": {"tau1_min": 5}}, "vehicle.tau1_max"),
    _b("tau1-neg", "negative minimum thrust", "vehicle.tau1_min=-1", {"vehicle": {"tau1_min": -1}},
       "vehicle.tau1_min"),
    _b("tau2-neg", "torque bound <= 0", "vehicle.tau2_max=-0.55", {"vehicle": {"tau2_max": -0.55}},
       "vehicle.tau2_max"),
    _b("cruise-thrust", "a cruise speed the thrust cannot hold", "reference.u_ref=1.0", {"reference": {"u_ref": 1.0}},
       "reference.u_ref"),
    _b("solver-unknown", "unknown solver name", "solver.name=snopt", {"solver": {"name": "snopt"}}, "solver.name"),
    _b("solver-group", "unknown solver config group", "solver=snopt", None, "solver", cli_field="solver/snopt"),
    _b("solver-missing-package", "a solver whose package is not installed", "solver.name=ghost",
       {"solver": {"name": "ghost"}}, "solver.name", registry=GHOST),
    _b("fault-inner", "fault solver wrapping an unknown solver", "solver=fault solver.options.inner=snopt",
       {"solver": {"name": "fault", "options": {"inner": "snopt"}}}, "solver.options.inner"),
    _b("fault-mode", "fault solver with an unknown mode", "solver=fault solver.options.mode=explode",
       {"solver": {"name": "fault", "options": {"mode": "explode"}}}, "solver.options.mode"),
    _b("fault-rate", "fault rate outside [0, 1]", "solver=fault solver.options.rate=2",
       {"solver": {"name": "fault", "options": {"rate": 2}}}, "solver.options.rate"),
    _b("fault-slow-no-cap", "fault mode slow without a time cap", "solver=fault solver.options.mode=slow",
       {"solver": {"name": "fault", "options": {"mode": "slow"}}}, "solver.time_cap"),
    _b("fault-option", "unknown fault solver option", "solver=fault +solver.options.bogus=1",
       {"solver": {"name": "fault", "options": {"bogus": 1}}}, "solver.options.bogus"),
    _b("time-cap-neg", "time cap <= 0", "+solver.time_cap=-1", {"solver": {"time_cap": -1}}, "solver.time_cap"),
    _b("max-failures-zero", "max_failures < 1", "solver.max_failures=0", {"solver": {"max_failures": 0}},
       "solver.max_failures"),
    _b("decomposition", "per-vehicle decomposition of the time formulation",
       "mpc.formulation=time mpc.decomposition=per_vehicle",
       {"mpc": {"formulation": "time", "decomposition": "per_vehicle"}}, "mpc.decomposition"),
    _b("substeps-zero", "plant substeps < 1", "plant.substeps=0", {"plant": {"substeps": 0}}, "plant.substeps"),
    _b("event-craft", "an impulse on a craft the formation lacks",
       "scenario.impulses=[{craft:7,at_s:1.0,direction:back}]",
       {"scenario": {"impulses": [{"craft": 7, "at_s": 1.0, "direction": "back"}]}}, "scenario.impulses.craft"),
    _b("event-direction", "an impulse in an unknown direction",
       "scenario.impulses=[{craft:1,at_s:1.0,direction:up}]",
       {"scenario": {"impulses": [{"craft": 1, "at_s": 1.0, "direction": "up"}]}}, "scenario.impulses.direction"),
    _b("type-str-number", "YAML type: text for a number", "mpc.horizon=long", {"mpc": {"horizon": "long"}},
       "mpc.horizon"),
    _b("type-float-int", "YAML type: fraction for an integer", "mpc.n_points=5.5", {"mpc": {"n_points": 5.5}},
       "mpc.n_points"),
    _b("type-bool", "YAML type: text for a boolean", "mpc.warm_start=maybe", {"mpc": {"warm_start": "maybe"}},
       "mpc.warm_start"),
    _b("type-list-number", "YAML type: list for a number", "vehicle.m=[5.15]", {"vehicle": {"m": [5.15]}},
       "vehicle.m"),
    _b("type-null-number", "YAML type: null for a number", "mpc.horizon=null", {"mpc": {"horizon": None}},
       "mpc.horizon"),
    _b("type-events", "YAML type: number for a list of events", "scenario.impulses=5",
       {"scenario": {"impulses": 5}}, "scenario.impulses"),
    _b("type-event-keys", "YAML type: an event without its keys", "scenario.failures=[{craft:1}]",
       {"scenario": {"failures": [{"craft": 1}]}}, "scenario.failures.at_s"),
    _b("type-pose", "YAML type: a pose of 2 numbers", "scenario.start=[0,0]", {"scenario": {"start": [0, 0]}},
       "scenario.start"),
    _b("type-options", "YAML type: number for solver options", "solver.options=3", {"solver": {"options": 3}},
       "solver.options"),
    _b("type-name", "YAML type: list for a name", "scenario.name=[1]", {"scenario": {"name": [1]}},
       "scenario.name"),
    _b("type-gains", "YAML type: mapping for gains", "velocity_updater.K1={a:1}",
       {"velocity_updater": {"K1": {"a": 1}}}, "velocity_updater.K1"),
    _b("type-group", "YAML type: number for a whole group", "mpc=3", {"mpc": 3}, "mpc"),
    _b("unknown-field", "unknown field", "+mpc.bogus=1", {"mpc": {"bogus": 1}}, "mpc.bogus"),
    _b("bench-key", "bench key of the wrong type", "log_rerun=maybe", None, "log_rerun"),
)
CLI_INPUTS = tuple(b for b in BAD_INPUTS if b.overrides)
LIB_INPUTS = tuple(b for b in BAD_INPUTS if b.run is not None)


@contextlib.contextmanager
def registered(plugins: dict):
    """Solver plug-ins added to ``hoverform.solvers.REGISTRY`` for the duration."""
    from hoverform.solvers import REGISTRY

    saved = {k: REGISTRY[k] for k in plugins if k in REGISTRY}
    REGISTRY.update(plugins)
    try:
        yield
    finally:
        for k in plugins:
            REGISTRY.pop(k, None)
        REGISTRY.update(saved)


def library_error(row: BadInput):
    """The exception ``from_dict`` + ``hoverform.validate`` raise for ``row.run`` (None if none)."""
    import hoverform
    from hoverform.config import from_dict

    with registered(row.registry):
        try:
            hoverform.validate(from_dict(row.run))
        except Exception as exc:  # noqa: BLE001 - the caller judges the type
            return exc
    return None


def run_cli(argv: list[str]) -> tuple[int, str, str]:
    """``python -m bench ARGV`` in this process: (exit code, stdout, stderr)."""
    from bench import app

    out, err = io.StringIO(), io.StringIO()
    code = 0
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            app.main(list(argv))
        except SystemExit as exc:
            code = exc.code if isinstance(exc.code, int) else 1
    return code, out.getvalue(), err.getvalue()


def cli_verdict(row: BadInput, sweep_dir: Path) -> tuple[bool, str]:
    """(rejected cleanly, the error line or what went wrong) of ``row`` at the CLI."""
    with registered(row.registry):
        code, out, err = run_cli([*row.overrides, f"hydra.sweep.dir={sweep_dir}"])
    lines = err.strip().splitlines()
    line = lines[0] if lines else ""
    problems = []
    if code != 2:
        problems.append(f"exit code {code}")
    if len(lines) != 1 or not line.startswith("bench: error:"):
        problems.append(f"{len(lines)} stderr lines")
    if row.expected_cli not in line:
        problems.append(f"does not name {row.expected_cli}")
    if "Traceback" in err or out.strip():
        problems.append("printed more than the error")
    if sweep_dir.exists():
        problems.append("wrote a sweep folder")
    return (not problems), (line if not problems else f"{'; '.join(problems)}: {err.strip()[:300]!r}")


def markdown_table() -> str:
    """The table of docs/validation.md (library messages; the CLI prints them after
    ``bench: error: job 1/2 (<overrides>): ``)."""
    head = ["| bad input | example override | error (`ConfigError`) | tests |", "|---|---|---|---|"]
    rows = []
    for b in BAD_INPUTS:
        if b.run is not None:
            exc = library_error(b)
            msg = str(exc) if exc is not None else "(accepted!)"
        else:
            code, _, err = run_cli([*b.overrides, "hydra.sweep.dir=/nonexistent/bench-faults-table"])
            msg = err.strip().removeprefix("bench: error: ") + " (CLI only)"
        over = " ".join(b.overrides) if b.overrides else f"`from_dict({json.dumps(b.run)})`"
        over = f"`{over}`" if b.overrides else over
        tests = []
        if b.run is not None:
            tests.append(f"`test_library_rejects[{b.id}]`")
        if b.overrides:
            tests.append(f"`test_cli_rejects[{b.id}]`")
        msg = msg.replace("|", "\\|")
        rows.append(f"| {b.what} | {over} | `{msg}` | {', '.join(tests)} |")
    return "\n".join(head + rows) + "\n"
