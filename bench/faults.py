"""The fault-injection suite: ``python -m bench.faults [--quick] [--keep DIR] [--table]``.

In a temporary directory (``--keep DIR`` to keep the files) it

1. feeds every bad input of :data:`BAD_INPUTS` (the table of
   ``docs/validation.md``) to the CLI (``bench.app.main``, in this process):
   each must exit 2 with ONE line naming the field, and write no folder;
2. runs sweeps with the ``fault`` solver (``hoverform/solvers/fault.py``)
   injecting failures, NaN solutions and time-cap overruns at random (seeded)
   and chosen steps, and checks each job's record, steps table and rerun
   recording against the injection schedule (:func:`hoverform.solvers.fault.schedule`);
3. kills a sweep (``python -m bench`` in a subprocess) with SIGKILL while a job
   is running, checks that no ``result.json`` is corrupt and that the killed
   job's recording is flagged ``unfinished``, and resumes the sweep;
4. damages a finished sweep (truncated and foreign ``result.json``, garbage and
   truncated recordings, a truncated steps table, a stale temp file) and checks
   that the readers (``bench.records``, ``bench.report``, ``bench.track`` if
   present) skip the bad files with a warning and that a resumed sweep restores
   the damaged record;

then prints ``bad inputs tried: N, faults injected: N, runs killed: N, records
lost: N``. Records lost: finished jobs whose ``result.json`` is missing or
corrupt after everything. Exit code 1 when a record was lost, a bad input was
not rejected cleanly, or any other check failed (each is listed above the
summary); 0 otherwise. ``--quick`` (about a minute) runs fewer and shorter jobs.
``--table`` prints the bad-input table of docs/validation.md and exits.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd

from bench import records

ROOT = Path(__file__).resolve().parent.parent
NAN = float("nan")
TEST_FILE = "tests/test_validation.py"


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


# --------------------------------------------------------------------------- report


@dataclass
class Tally:
    bad_inputs: int = 0
    faults: int = 0
    killed: int = 0
    lost: int = 0
    problems: list = field(default_factory=list)
    finished: dict = field(default_factory=dict)      # sweep dir -> job names that finished

    def check(self, ok: bool, what: str) -> bool:
        if not ok:
            self.problems.append(what)
            print(f"  PROBLEM: {what}", flush=True)
        return ok

    def line(self) -> str:
        return (f"bad inputs tried: {self.bad_inputs}, faults injected: {self.faults}, "
                f"runs killed: {self.killed}, records lost: {self.lost}")


def _say(text: str) -> None:
    print(f"bench.faults: {text}", flush=True)


# --------------------------------------------------------------------------- 1. bad inputs


def check_bad_inputs(tmp: Path, tally: Tally, rows=CLI_INPUTS) -> None:
    """Every row at the CLI: exit 2, one line naming the field, no folder."""
    from hoverform.errors import ConfigError

    for i, row in enumerate(rows):
        ok, text = cli_verdict(row, tmp / f"bad-{i}")
        tally.bad_inputs += 1
        tally.check(ok, f"bad input {row.id} ({' '.join(row.overrides)}): {text}")
        if row.run is not None:
            exc = library_error(row)
            tally.check(isinstance(exc, ConfigError) and exc.field == row.field and "\n" not in str(exc),
                        f"bad input {row.id} (library): {type(exc).__name__}: {exc}")


# --------------------------------------------------------------------------- 2. injected faults


def _jobs(overrides: list[str], sweep_dir: Path) -> list[str]:
    from bench import plan

    with plan.hydra_session() as hydra:
        return [j.name for j in plan.prepare(hydra, [*overrides, f"hydra.sweep.dir={sweep_dir}"]).jobs]


def _sweep(overrides: list[str], sweep_dir: Path, tally: Tally, log: Path) -> None:
    code, out, err = run_cli([*overrides, f"hydra.sweep.dir={sweep_dir}"])
    with log.open("a") as f:
        f.write(f"$ python -m bench {' '.join(overrides)}\n{out}{err}\n")
    tally.check(code == 0, f"sweep {' '.join(overrides)} exited {code}: {err.strip()[-300:]}")


def check_fault_job(job: Path, opts: dict) -> tuple[int, list[str]]:
    """(faults injected, problems) of one finished job of a fault sweep, from its
    files only: the record, steps.parquet and run.rrd against the schedule."""
    from bench import rerun_log
    from hoverform.solvers.fault import schedule

    problems = []
    rec = records.read_result(job)
    if rec is None:
        return 0, [f"{job.name}: no valid result.json"]
    steps = pd.read_parquet(job / records.STEPS_FILE)
    vc = steps[steps.craft == 0].sort_values("step")
    n = int((vc["mode"] != "off").sum())       # steps that solved: all until the updater switches OFF
    expected = schedule(n, opts.get("fail_at", ()), opts.get("rate", 0.0), opts.get("seed", 0))
    failed = set(vc.step[~vc.solver_ok.astype(bool)].astype(int))
    if not set(expected) <= failed:
        problems.append(f"{job.name}: injected steps {sorted(set(expected) - failed)} not counted as failures")
    if rec["solver_failures"] != len(failed):
        problems.append(f"{job.name}: record solver_failures {rec['solver_failures']} != {len(failed)} failed steps")
    fallbacks = int((vc["plan"] == "fallback").sum())
    if rec.get("solver_fallbacks") != fallbacks:
        problems.append(f"{job.name}: record solver_fallbacks {rec.get('solver_fallbacks')} != {fallbacks}")
    texts = rerun_log.read_text(job / records.RRD_FILE, "events")
    logged = [t for t in texts if t.startswith("solver_failure") and "injected" in t]
    if len(logged) != len(expected):
        problems.append(f"{job.name}: {len(logged)} injected faults in run.rrd, {len(expected)} expected")
    if rerun_log.recording_status(job / records.RRD_FILE) != rerun_log.COMPLETE:
        problems.append(f"{job.name}: recording {rerun_log.recording_status(job / records.RRD_FILE)}")
    braked = bool(len(vc)) and vc["plan"].iloc[-1] == "braking"
    if braked and rec["status"] != "failed":
        problems.append(f"{job.name}: braked but status {rec['status']}")
    if rec["status"] == "failed" and not any(t.startswith("run failed") for t in texts):
        problems.append(f"{job.name}: failed run without its error in run.rrd")
    return len(expected), problems


def _job_opts(job: Path) -> dict:
    from omegaconf import OmegaConf

    cfg = OmegaConf.to_container(OmegaConf.load(job / records.CONFIG_FILE), resolve=True)
    return cfg["solver"]["options"]


def check_faults(tmp: Path, tally: Tally, quick: bool) -> list[tuple[list[str], Path]]:
    """Sweeps with the fault solver; returns the (overrides, sweep dir) of each."""
    steps = 25 if quick else 60
    seeds = "0,1" if quick else "0,1,2,3,4"
    base = ["solver=fault", "solver.options.inner=ipopt", "solver.options.inner_options=null",
            f"max_steps={steps}"]
    sweeps = [
        (base + ["solver.options.rate=0.1", f"solver.options.seed={seeds}", "solver.options.mode=fail,nan",
                 "solver.options.fail_at=[1]"], tmp / "faults-random"),
        (base + ["solver.options.mode=slow", "solver.options.fail_at=[3,7]", "+solver.time_cap=0.5"],
         tmp / "faults-slow"),
        (base + ["solver.options.mode=fail", "solver.options.fail_at=[4,5,6,7]", "solver.max_failures=3"],
         tmp / "faults-braking"),
    ]
    if not quick:
        sweeps.append((base + ["solver.options.inner=sqp", "solver.options.inner_options.qpsol=qrqp",
                               "solver.options.rate=0.2", "solver.options.seed=7", "mpc.warm_start=false"],
                       tmp / "faults-cold"))
    for overrides, sweep in sweeps:
        _say(f"faults: python -m bench {' '.join(overrides)}")
        names = _jobs(overrides, sweep)
        _sweep(overrides, sweep, tally, tmp / "sweeps.log")
        tally.finished[sweep] = names
        for name in names:
            job = sweep / name
            try:
                n, problems = check_fault_job(job, _job_opts(job))
            except Exception as exc:  # noqa: BLE001 - a missing or unreadable file is a finding
                n, problems = 0, [f"{name}: {type(exc).__name__}: {exc}"]
            tally.faults += n
            for p in problems:
                tally.check(False, p)
    return sweeps


# --------------------------------------------------------------------------- 3. SIGKILL and resume


def _bench_cmd(overrides: list[str]) -> list[str]:
    return [sys.executable, "-m", "bench", *overrides]


def _env() -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    return env


def kill_mid_job(overrides: list[str], sweep: Path, timeout: float = 180.0) -> Path | None:
    """Start ``python -m bench OVERRIDES`` and SIGKILL it while a job is running (after
    at least one finished). Returns the killed job's folder (None: it ended first)."""
    proc = subprocess.Popen(_bench_cmd(overrides), cwd=ROOT, env=_env(), stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, start_new_session=True)
    victim = None
    try:
        deadline = time.monotonic() + timeout
        while proc.poll() is None and time.monotonic() < deadline:
            done = list(sweep.glob(f"*/{records.RESULT_FILE}"))
            running = [p.parent for p in sweep.glob(f"*/{records.RRD_FILE}")
                       if not (p.parent / records.RESULT_FILE).exists() and p.stat().st_size > 4096]
            if done and running:
                victim = running[0]
                os.killpg(proc.pid, signal.SIGKILL)
                break
            time.sleep(0.01)
    finally:
        if proc.poll() is None and victim is None:
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    return victim if proc.returncode == -signal.SIGKILL else None


def check_kill_resume(tmp: Path, tally: Tally, quick: bool) -> None:
    """SIGKILL a sweep mid-job (twice unless quick), check the files, resume it."""
    from bench import rerun_log

    sweep = tmp / "killed"
    overrides = ["solver=ipopt", "mpc.n_points=3,4,5" if quick else "mpc.n_points=3,4,5,6",
                 "max_steps=40" if quick else "max_steps=80", f"hydra.sweep.dir={sweep}"]
    names = _jobs(overrides[:-1], sweep)
    tally.finished[sweep] = names
    for attempt in range(1 if quick else 2):
        before = {p.parent.name: p.stat().st_mtime_ns for p in sweep.glob(f"*/{records.RESULT_FILE}")}
        _say(f"kill: python -m bench {' '.join(overrides)} (SIGKILL mid-job)")
        victim = kill_mid_job(overrides, sweep)
        if not tally.check(victim is not None, "the sweep ended before it could be killed mid-job"):
            continue
        tally.killed += 1
        for p in sweep.glob(f"*/{records.RESULT_FILE}"):
            tally.check(records.read_result(p) is not None, f"{p}: corrupt result.json after SIGKILL")
        tally.check(not (victim / records.RESULT_FILE).exists(), f"{victim.name}: killed job has a result.json")
        status = rerun_log.recording_status(victim / records.RRD_FILE)
        tally.check(status == rerun_log.UNFINISHED, f"{victim.name}: killed job's recording is {status!r}")
        if attempt == 0 and not quick:
            continue      # kill the resumed sweep once more before letting it finish
        _say("kill: resume")
        proc = subprocess.run(_bench_cmd(overrides), cwd=ROOT, env=_env(), capture_output=True, text=True,
                              timeout=600)
        tally.check(proc.returncode == 0, f"resume exited {proc.returncode}: {proc.stderr.strip()[-300:]}")
        for name, mtime in before.items():
            p = sweep / name / records.RESULT_FILE
            tally.check(p.exists() and p.stat().st_mtime_ns == mtime, f"{name}: finished job was redone")
        for name in names:
            tally.check(rerun_log.is_complete(sweep / name / records.RRD_FILE),
                        f"{name}: recording not complete after resume")


# --------------------------------------------------------------------------- 4. damaged files


def check_damage(tmp: Path, tally: Tally, overrides: list[str], sweep: Path) -> None:
    """Damage the finished sweep ``sweep`` (of ``overrides``, 2 jobs or more): the readers
    skip the bad files with warnings, and running the sweep again restores the record."""
    from bench import rerun_log

    names = tally.finished.setdefault(sweep, _jobs(overrides, sweep))
    truncated_rec, damaged_aux = sweep / names[0], sweep / names[-1]
    text = (truncated_rec / records.RESULT_FILE).read_text()
    (truncated_rec / records.RESULT_FILE).write_text(text[: len(text) // 2])
    rrd = (damaged_aux / records.RRD_FILE).read_bytes()
    (damaged_aux / records.RRD_FILE).write_bytes(rrd[: len(rrd) // 2])
    steps = (damaged_aux / records.STEPS_FILE).read_bytes()
    (damaged_aux / records.STEPS_FILE).write_bytes(steps[: len(steps) // 3])
    for name, files in {
        "zz-foreign": {records.RESULT_FILE: json.dumps({"hello": "world", "schema_version": 99})},
        "zz-not-json": {records.RESULT_FILE: "\x00\x01 not json {", records.RRD_FILE: "garbage, not a recording"},
        "zz-list": {records.RESULT_FILE: "[1, 2, 3]"},
        "zz-stale-tmp": {f".{records.RESULT_FILE}.abc123.tmp": text},
    }.items():
        (sweep / name).mkdir()
        for fname, content in files.items():
            (sweep / name / fname).write_text(content)
    bad = {truncated_rec.name, "zz-foreign", "zz-not-json", "zz-list"}

    _say(f"damage: {len(bad)} bad result.json, 2 bad recordings, 1 truncated steps table in {sweep.name}")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        df = records.collect(sweep)
    warned = " ".join(str(w.message) for w in caught)
    tally.check(set(df.job_dir) == set(names) - {truncated_rec.name},
                f"records.collect kept {sorted(df.job_dir)}")
    for name in bad:
        tally.check(name in warned, f"records.collect did not warn about {name}")
    tally.check("zz-stale-tmp" not in warned and "zz-stale-tmp" not in set(df.job_dir),
                "a stale temp file was taken for a record")
    for path, want in ((damaged_aux / records.RRD_FILE, (rerun_log.UNFINISHED, rerun_log.UNREADABLE)),
                       (sweep / "zz-not-json" / records.RRD_FILE, (rerun_log.UNREADABLE,))):
        status = rerun_log.recording_status(path)
        tally.check(status.startswith(want), f"{path}: recording_status {status!r}")

    from bench.report.build import build

    out = tmp / "report"
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            md = build([sweep], out).read_text()
        warned = " ".join(str(w.message) for w in caught)
        for name in bad:
            tally.check(name in warned, f"bench.report did not warn about {name}")
        tally.check("## Skipped files" in md, "REPORT.md has no skipped-files section")
        from bench.report import load

        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            got = load.steps(load.load([sweep]), damaged_aux)
        tally.check(got is None and any("unreadable steps" in str(w.message) for w in caught),
                    "bench.report read a truncated steps table without a warning")
    except Exception as exc:  # noqa: BLE001 - the report must not break on bad files
        tally.check(False, f"bench.report failed on a damaged sweep: {type(exc).__name__}: {exc}")
    check_track(sweep, tally, bad, tmp / "track")

    _say("damage: resume the damaged sweep")
    _sweep(overrides, sweep, tally, tmp / "sweeps.log")
    tally.check(records.read_result(truncated_rec) is not None, f"{truncated_rec.name}: record not restored")


def check_track(sweep: Path, tally: Tally, bad: set, out: Path) -> None:
    """``python -m bench.track SWEEP`` (when bench.track exists) on the damaged sweep: it
    must warn about each bad file and go on (baseline and outputs under ``out``)."""
    if not (ROOT / "bench" / "track.py").is_file():
        return
    from bench import track

    err = io.StringIO()
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(err), \
            warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            code = track.main([str(sweep), "--out", str(out), "--baseline", str(out / "baseline.json"),
                               "--update-baseline"])
        except Exception as exc:  # noqa: BLE001 - the tracker must not break on bad files
            code = f"{type(exc).__name__}: {exc}"
    said = err.getvalue() + " ".join(str(w.message) for w in caught)
    tally.check(code == 0, f"bench.track on a damaged sweep: {code}; {said.strip()[-300:]}")
    for name in bad:
        tally.check(name in said, f"bench.track did not warn about {name}")


# --------------------------------------------------------------------------- records lost


def count_lost(tally: Tally) -> int:
    """Finished jobs (every planned job of every sweep, once the sweep completed)
    whose result.json is missing or corrupt now."""
    lost = 0
    for sweep, names in tally.finished.items():
        for name in names:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                if records.read_result(sweep / name) is None:
                    lost += 1
                    print(f"  LOST: {sweep.name}/{name}", flush=True)
    return lost


def run_suite(tmp: Path, quick: bool = True) -> Tally:
    tally = Tally()
    t0 = time.perf_counter()
    _say(f"bad inputs: {len(CLI_INPUTS)} through the CLI validation")
    check_bad_inputs(tmp, tally)
    sweeps = check_faults(tmp, tally, quick)
    check_kill_resume(tmp, tally, quick)
    check_damage(tmp, tally, *sweeps[0])
    if not quick:
        _say("bad inputs: one through a real `python -m bench` process")
        row = next(b for b in CLI_INPUTS if b.id == "horizon-nan")
        out = tmp / "bad-subprocess"
        proc = subprocess.run(_bench_cmd([*row.overrides, f"hydra.sweep.dir={out}"]), cwd=ROOT, env=_env(),
                              capture_output=True, text=True, timeout=300)
        tally.bad_inputs += 1
        lines = proc.stderr.strip().splitlines()
        tally.check(proc.returncode == 2 and len(lines) == 1 and row.field in lines[0] and not out.exists(),
                    f"python -m bench {' '.join(row.overrides)}: exit {proc.returncode}, {proc.stderr!r}")
    tally.lost = count_lost(tally)
    _say(f"done in {time.perf_counter() - t0:.0f}s")
    return tally


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m bench.faults", description=__doc__.split("\n\n")[0])
    p.add_argument("--quick", action="store_true", help="fewer, shorter jobs (about a minute)")
    p.add_argument("--keep", type=Path, default=None, help="work in DIR (kept) instead of a temp dir")
    p.add_argument("--table", action="store_true", help="print the bad-input table (docs/validation.md)")
    args = p.parse_args(argv)
    if args.table:
        sys.stdout.write(markdown_table())
        return 0
    if args.keep is not None:
        args.keep.mkdir(parents=True, exist_ok=True)
        if any(args.keep.iterdir()):
            print(f"error: {args.keep} is not empty", file=sys.stderr)
            return 2
        tally = run_suite(args.keep.resolve(), args.quick)
    else:
        with tempfile.TemporaryDirectory(prefix="bench-faults-") as tmp:
            tally = run_suite(Path(tmp), args.quick)
    if tally.problems:
        print(f"{len(tally.problems)} problem(s):", *(f"  - {p}" for p in tally.problems), sep="\n")
    print(tally.line(), flush=True)
    return 1 if tally.problems or tally.lost else 0


if __name__ == "__main__":
    sys.exit(main())
