"""Run-time faults: injected solver faults, domain exits, SIGKILL, damaged files, no code in results.

The ``fault`` solver plug-in (hoverform/solvers/fault.py) and the pieces of the
fault-injection suite ``python -m bench.faults`` (the whole quick suite runs
under ``-m slow``).
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

import hoverform
from bench import faults, records
from bench import config as bench_config
from bench.rerun_log import RerunObserver, read_text, recording_status
from hoverform.config import SolverConfig, from_dict
from hoverform.solvers import REGISTRY, make
from hoverform.solvers.base import NLP
from hoverform.solvers.fault import Fault, schedule
from hoverform.solvers.sqp import Sqp

ROOT = Path(__file__).resolve().parent.parent


def run_faulty(tmp_path, steps=12, **solver):
    """A short nominal run with the fault solver around IPOPT, logged to run.rrd."""
    opts = {"inner": "ipopt", **solver.pop("options", {})}
    cfg = from_dict({"solver": {"name": "fault", "options": opts, **solver}, "max_steps": steps})
    rrd = tmp_path / "run.rrd"
    result = hoverform.run(cfg, observer=RerunObserver(rrd))
    vc = result.steps[result.steps.craft == 0].set_index("step")
    return result, vc, rrd


def _tiny_nlp() -> NLP:
    x, p = ca.SX.sym("x", 2), ca.SX.sym("p")
    return NLP(x=x, p=p, f=ca.sumsqr(x - p), g=x[0] + x[1], lbx=np.full(2, -10.0), ubx=np.full(2, 10.0),
               lbg=np.array([-5.0]), ubg=np.array([5.0]))


# --------------------------------------------------------------------------- the plug-in


def test_fault_is_a_registered_plugin_wrapping_sqp_by_default():
    assert REGISTRY["fault"] == "hoverform.solvers.fault:Fault"
    solver = make(SolverConfig(name="fault"))
    assert isinstance(solver, Fault) and isinstance(solver.inner, Sqp) and solver.mode == "fail"
    cfg, _ = bench_config.translate(_composed("solver=fault"))
    assert cfg.solver.name == "fault" and cfg.solver.options["inner"] == "sqp"
    assert isinstance(make(cfg.solver).inner, Sqp)


def _composed(*overrides):
    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf

    with initialize_config_dir(config_dir=str(bench_config.CONF_DIR), version_base="1.3"):
        return OmegaConf.to_container(compose(bench_config.CONFIG_NAME, overrides=list(overrides)), resolve=True)


@pytest.mark.parametrize("mode", ["fail", "nan"])
def test_injections_follow_the_seeded_schedule(mode):
    opts = {"fail_at": [2], "rate": 0.3, "seed": 4, "mode": mode}
    solver = make(SolverConfig(name="fault", options=opts))
    solver.build(_tiny_nlp())
    p = 1.0 + 0.01 * np.arange(30)                     # new parameters: a new step
    results = [solver.solve(p[k:k + 1], np.zeros(2)) for k in range(30)]
    want = schedule(30, [2], 0.3, 4)
    assert [k for k, _ in solver.injected] == want and 2 in want and 3 < len(want) < 20
    for k, r in enumerate(results):
        if k in want:
            assert r.status.startswith(f"injected {mode} at step {k}")
            if mode == "nan":      # claims success, returns garbage
                assert r.success and not r.finite
            else:
                assert not r.success and r.iterations == 0
        else:
            assert r.success and r.finite and np.allclose(r.x, [p[k], p[k]], atol=1e-6)
    # a re-solve with the same parameters is the same step and shares its fate
    again = solver.solve(p[29:30], np.zeros(2))
    assert solver.step == 29 and solver.calls == 31 and (again.success and again.finite) == (29 not in want)
    solver.solve(p[:1], np.zeros(2))
    assert solver.step == 30
    # the same seed gives the same faults; another seed others
    assert schedule(30, [2], 0.3, 4) == want != schedule(30, [2], 0.3, 5)


def test_a_nan_mode_read_as_a_float_means_nan():
    assert make(SolverConfig(name="fault", options={"mode": float("nan")})).mode == "nan"


class _Clock:
    """A fake perf_counter that only sleep() advances."""

    def __init__(self):
        self.now, self.slept = 100.0, []

    def perf_counter(self):
        return self.now

    def sleep(self, dt):
        self.slept.append(dt)
        self.now += dt


class _Inner:
    """A stand-in inner solver that reports a fixed solve time."""

    def __init__(self, solve_time):
        self.solve_time, self.calls = solve_time, 0

    def build(self, nlp):
        pass

    def solve(self, p, x0):
        from hoverform.solvers.base import SolveResult

        self.calls += 1
        return SolveResult(x=np.asarray(x0, float) + 1, f=2.0, success=True, status="Solve_Succeeded",
                           iterations=7, solve_time=self.solve_time)


@pytest.mark.parametrize("factor,inner_time", [(1.5, 0.020), (2.0, 0.004), (1.0, 0.010)])
def test_slowdown_sleeps_factor_minus_one_times_the_inner_solve(monkeypatch, factor, inner_time):
    from hoverform.solvers import fault

    clock = _Clock()
    monkeypatch.setattr(fault.time, "perf_counter", clock.perf_counter)
    monkeypatch.setattr(fault.time, "sleep", clock.sleep)
    solver = make(SolverConfig(name="fault", label="sqp", options={"mode": "slowdown", "factor": factor}))
    solver.inner = _Inner(inner_time)
    assert solver.cfg.id == "sqp" and solver.rate == 1.0          # stands in for sqp; every step by default
    results = [solver.solve(np.array([k]), np.zeros(2)) for k in range(4)]
    assert solver.inner.calls == 4 and [k for k, _ in solver.injected] == [0, 1, 2, 3]
    assert sum(clock.slept) == pytest.approx(4 * (factor - 1) * inner_time)
    for k, r in enumerate(results):
        assert r.solve_time == pytest.approx(factor * inner_time)      # the reported time includes the sleep
        assert r.success and r.iterations == 7 and np.array_equal(r.x, [1.0, 1.0]) and r.f == 2.0
        assert r.status == f"injected slowdown at step {k} (Solve_Succeeded)"


def test_slowdown_options_are_checked_and_unknown_ones_refused():
    assert make(SolverConfig(name="fault", options={"mode": "slowdown"})).factor == 1.5
    assert make(SolverConfig(name="fault", options={"mode": "slowdown", "rate": 0.0})).rate == 0.0
    assert make(SolverConfig(name="fault", options={"mode": "fail", "rate": None})).rate == 0.0
    assert schedule(5, (), None, 0, "slowdown") == [0, 1, 2, 3, 4] and schedule(5, (), None) == []
    for opts, field in [({"mode": "slowdown", "factor": 0.5}, "solver.options.factor"),
                        ({"mode": "slowdown", "factor": "fast"}, "solver.options.factor"),
                        ({"mode": "slowdown", "slowness": 2}, "solver.options.slowness"),
                        ({"mode": "slower"}, "solver.options.mode")]:
        with pytest.raises(hoverform.ConfigError) as exc:
            make(SolverConfig(name="fault", options=opts))
        assert exc.value.field == field


def test_the_slowdown_config_stands_in_for_sqp():
    container = _composed("solver=fault_slowdown")
    sqp = _composed("solver=sqp")["solver"]
    cfg, _ = bench_config.translate(container)
    assert cfg.solver.id == "sqp" and cfg.solver.options["mode"] == "slowdown"
    assert cfg.solver.options["factor"] == 1.5 and cfg.solver.options["inner"] == "sqp"
    assert cfg.solver.options["inner_options"] == sqp["options"]               # only the sleep differs
    assert {k: v for k, v in container["solver"].items() if k not in ("name", "label", "options")} == \
        {k: v for k, v in sqp.items() if k not in ("name", "label", "options")}
    solver = make(cfg.solver)
    assert isinstance(solver.inner, Sqp) and solver.rate == 1.0


def test_injected_failures_fall_back_and_are_counted_and_logged(tmp_path):
    result, vc, rrd = run_faulty(tmp_path, options={"fail_at": [5, 9]})
    s = result.summary
    assert s["status"] == "ok" and s["n_steps"] == 12
    assert s["solver_failures"] == 2 and s["solver_fallbacks"] == 2
    assert list(vc.index[~vc.solver_ok.astype(bool)]) == [5, 9]
    assert list(vc.index[vc["plan"] == "fallback"]) == [5, 9]
    assert np.isfinite(result.steps[["tau1", "tau2"]].to_numpy()).all()
    events = read_text(rrd, "events")
    failures = [e for e in events if e.startswith("solver_failure")]
    assert len(failures) == 2 and failures[0].endswith(": injected fail at step 5; fallback")
    assert failures[1].endswith(": injected fail at step 9; fallback")
    assert recording_status(rrd) == "complete"
    summary = json.loads(read_text(rrd, "meta/summary")[-1])
    assert summary["solver_failures"] == 2 and summary["solver_fallbacks"] == 2


def test_a_nan_solution_never_reaches_the_plant(tmp_path):
    result, vc, rrd = run_faulty(tmp_path, steps=10, options={"fail_at": [3, 4], "mode": "nan"})
    assert result.summary["solver_failures"] == 2 and result.summary["solver_fallbacks"] == 2
    assert list(vc.index[vc["plan"] == "fallback"]) == [3, 4]
    assert np.isfinite(result.steps[["x", "y", "u", "v", "tau1", "tau2"]].to_numpy()).all()
    assert sum("injected nan" in e for e in read_text(rrd, "events")) == 2


def test_a_solve_past_the_time_cap_is_a_failure(tmp_path):
    cap = 0.5
    result, vc, rrd = run_faulty(tmp_path, steps=8, time_cap=cap, options={"fail_at": [3], "mode": "slow"})
    over = vc.solve_time > cap
    assert over[3] and vc.solve_time[3] >= 1.5 * cap and not vc.solver_ok[3] and vc["plan"][3] == "fallback"
    assert result.summary["solver_failures"] == int(over.sum()) == int((~vc.solver_ok.astype(bool)).sum())
    assert any(e.startswith("solver_failure") and ": time cap 0.5 s exceeded (injected slow at step 3" in e
               for e in read_text(rrd, "events"))


def test_max_failures_in_a_row_brake_and_end_the_run_with_everything_saved(tmp_path):
    result, vc, rrd = run_faulty(tmp_path, steps=20, max_failures=3, options={"fail_at": [4, 5, 6, 7]})
    s = result.summary
    assert s["status"] == "failed" and "4 step(s) in a row" in s["error"] and "braked" in s["error"]
    assert s["n_steps"] == 8 and list(vc.index) == list(range(8))
    assert list(vc["plan"][4:]) == ["fallback"] * 3 + ["braking"]
    assert s["solver_failures"] == 4 and s["solver_fallbacks"] == 3
    last = result.steps[result.steps.step == 7]
    assert (last.tau1 == hoverform.RunConfig().vehicle.tau1_min).all()
    events = read_text(rrd, "events")
    assert any(e.startswith("solver_failure") and e.endswith(": injected fail at step 7; braking") for e in events)
    assert any(e.startswith("run failed: solver failed 4 step(s)") for e in events)
    assert recording_status(rrd) == "complete"


def test_a_failure_with_no_plan_to_fall_back_on_brakes_at_once(tmp_path):
    result, vc, _ = run_faulty(tmp_path, options={"fail_at": [0]})
    assert result.summary["status"] == "failed" and result.summary["n_steps"] == 1
    assert list(vc["plan"]) == ["braking"] and result.summary["solver_fallbacks"] == 0


# --------------------------------------------------------------------------- the path's domain


@pytest.mark.parametrize("impulse, step, reason", [
    ({"craft": 1, "at_s": 0.0, "direction": "back", "magnitude": 50.0}, 1, "before_start"),
    ({"craft": 1, "at_s": 9.4, "direction": "forward", "magnitude": 80.0}, None, "after_end"),
])
def test_a_craft_leaving_the_path_domain_ends_the_run_failed(tmp_path, impulse, step, reason):
    # (a coarser, faster loop than the default: fewer steps to the end of the path)
    cfg = from_dict({"solver": {"name": "ipopt"}, "scenario": {"impulses": [impulse]}, "max_steps": 400,
                     "mpc": {"sample_time": 0.4}, "reference": {"u_ref": 0.45}})
    rrd = tmp_path / "run.rrd"
    result = hoverform.run(cfg, observer=RerunObserver(rrd))
    s = result.summary
    assert s["status"] == "failed" and re.fullmatch(rf"craft 1 at \(.+\) left the path's domain: {reason}",
                                                    s["error"])
    domain = [e for e in result.events if e["kind"] == "domain"]
    assert domain == [{"step": s["n_steps"], "t": domain[0]["t"], "kind": "domain", "craft": 1, "detail": reason}]
    if step is not None:
        assert s["n_steps"] == step
    # every step before the exit is saved, and no projection was made up
    assert sorted(result.steps.step.unique()) == list(range(s["n_steps"]))
    assert np.isfinite(result.steps[["s", "d"]].to_numpy()).all()
    assert any(e.startswith("run failed: craft 1 at") and reason in e for e in read_text(rrd, "events"))


# --------------------------------------------------------------------------- SIGKILL, damaged files


def test_a_sigkilled_job_leaves_no_corrupt_record_an_unfinished_recording_and_resumes(tmp_path):
    tally = faults.Tally()
    faults.check_kill_resume(tmp_path, tally, quick=True)
    assert tally.problems == [] and tally.killed == 1
    assert faults.count_lost(tally) == 0


@pytest.fixture(scope="module")
def small_sweep(tmp_path_factory):
    sweep = tmp_path_factory.mktemp("faults") / "small"
    overrides = ["solver=fault", "solver.options.inner=ipopt", "solver.options.inner_options=null",
                 "solver.options.fail_at=[2]", "mpc.n_points=3,4", "max_steps=6"]
    tally = faults.Tally()
    faults._sweep(overrides, sweep, tally, sweep.parent / "log.txt")
    assert tally.problems == []
    return overrides, sweep


def test_the_suite_checks_a_fault_job_from_its_files(small_sweep, tmp_path):
    _, sweep = small_sweep
    job = sweep / "mpc.n_points-3"
    assert faults.check_fault_job(job, faults._job_opts(job)) == (1, [])
    # a record that does not count the injected fault is caught
    bad = tmp_path / job.name
    bad.mkdir()
    for f in (records.STEPS_FILE, records.RRD_FILE, records.CONFIG_FILE):
        (bad / f).write_bytes((job / f).read_bytes())
    rec = json.loads((job / records.RESULT_FILE).read_text())
    records.write_result(bad, {**rec, "solver_failures": 0})
    n, problems = faults.check_fault_job(bad, faults._job_opts(bad))
    assert n == 1 and any("solver_failures 0" in p for p in problems)


def test_damaged_files_are_skipped_with_warnings_and_resume_restores_the_record(small_sweep, tmp_path):
    overrides, sweep = small_sweep
    work = tmp_path / "copy"
    import shutil

    shutil.copytree(sweep, work)
    tally = faults.Tally()
    faults.check_damage(tmp_path, tally, overrides, work)
    assert tally.problems == []
    assert faults.count_lost(tally) == 0


def test_job_folders_hold_only_json_parquet_rerun_and_text(small_sweep):
    _, sweep = small_sweep
    allowed = {records.RESULT_FILE, records.STEPS_FILE, records.RRD_FILE, records.CONFIG_FILE,
               records.TRACEBACK_FILE, "bench.log", ".hydra/config.yaml", ".hydra/hydra.yaml",
               ".hydra/overrides.yaml"}
    for job in (sweep / "mpc.n_points-3", sweep / "mpc.n_points-4"):
        files = {p.relative_to(job).as_posix() for p in job.rglob("*") if p.is_file()}
        assert {records.RESULT_FILE, records.STEPS_FILE, records.RRD_FILE, records.CONFIG_FILE} <= files <= allowed
        assert (job / records.STEPS_FILE).read_bytes()[:4] == b"PAR1"
        assert isinstance(json.loads((job / records.RESULT_FILE).read_text()), dict)
    sweep_files = {p.name for p in sweep.iterdir() if p.is_file()}
    assert sweep_files == {records.SUMMARY_PARQUET, records.SUMMARY_CSV, records.MULTIRUN_FILE}


#: code that would run code when it loads a file
UNSAFE = {
    "pickle": re.compile(r"\b(c?pickle|cloudpickle|dill|shelve|marshal)\b\s*(\.|$)|^\s*(import|from)\s+(c?pickle|"
                         r"cloudpickle|dill|shelve|marshal)\b"),
    "joblib.load": re.compile(r"\bjoblib\s*\.\s*load\b"),
    "pandas read_pickle": re.compile(r"\bread_pickle\s*\("),
    "np.load(allow_pickle=True)": re.compile(r"\ballow_pickle\s*=\s*True"),
    "yaml.load without SafeLoader": re.compile(r"\byaml\s*\.\s*(load|load_all)\s*\((?![^)]*SafeLoader)"),
    "yaml unsafe": re.compile(r"\byaml\s*\.\s*(unsafe_load|full_load|UnsafeLoader|FullLoader)\b"),
    "eval(": re.compile(r"(?<![\w.])eval\s*\("),
    "exec(": re.compile(r"(?<![\w.])exec\s*\("),
    "torch.load": re.compile(r"\btorch\s*\.\s*load\s*\("),
}


def _code_lines(path: Path):
    """(line number, code) of a Python file, comments and docstrings blanked."""
    import tokenize

    keep: dict[int, list[str]] = {}
    with path.open("rb") as f:
        for tok in tokenize.tokenize(f.readline):
            if tok.type in (tokenize.COMMENT, tokenize.STRING, tokenize.ENCODING, tokenize.NL, tokenize.NEWLINE):
                continue
            keep.setdefault(tok.start[0], []).append(tok.string)
    return [(n, " ".join(parts).replace(" . ", ".").replace(" (", "(")) for n, parts in sorted(keep.items())]


def test_nothing_that_loads_results_can_run_code():
    hits = []
    files = sorted((ROOT / "bench").rglob("*.py")) + sorted((ROOT / "hoverform").rglob("*.py"))
    assert len(files) > 20
    for path in files:
        for n, line in _code_lines(path):
            for what, rx in UNSAFE.items():
                if rx.search(line):
                    hits.append(f"{path.relative_to(ROOT)}:{n}: {what}: {line}")
    assert hits == []
    # the patterns do catch what they are for
    for bad in ("import pickle", "pickle . loads ( b )", "joblib . load ( p )", "np . load ( p , allow_pickle = True )",
                "yaml . load ( t )", "yaml . unsafe_load ( t )", "eval ( s )", "df = pd . read_pickle ( p )"):
        assert any(rx.search(bad.replace(" . ", ".").replace(" (", "(")) for rx in UNSAFE.values()), bad
    assert not any(rx.search("yaml.safe_load(t)") or rx.search("yaml.load(t, Loader=yaml.SafeLoader)")
                   for rx in UNSAFE.values())


# --------------------------------------------------------------------------- the whole suite


@pytest.mark.slow
def test_the_quick_fault_suite_loses_nothing(capsys):
    assert faults.main(["--quick"]) == 0
    last = capsys.readouterr().out.strip().splitlines()[-1]
    m = re.fullmatch(r"bad inputs tried: (\d+), faults injected: (\d+), runs killed: (\d+), records lost: 0", last)
    assert m and int(m[1]) == len(faults.CLI_INPUTS) and int(m[2]) > 10 and int(m[3]) == 1



def test_a_failed_warm_solve_is_solved_again_from_the_cold_guess():
    """The second attempt starts from the cold guess, not from the point that just failed;
    its success is a rescue, and its iterations add to the step's."""
    from hoverform import mpc as mpc_mod
    from hoverform.config import RunConfig, SolverConfig
    from hoverform.run import build, initial_state

    su = build(RunConfig(solver=SolverConfig(name="ipopt")))
    ctl, starts = su.controller, []

    class WarmFails(type(ctl.solver)):
        fail_next = False

        def solve(self, p, x0):
            starts.append(np.array(x0, copy=True))
            res = super().solve(p, x0)
            if self.fail_next:
                self.fail_next = False
                res.success, res.status = False, "injected warm failure"
            return res

    ctl.solver = WarmFails(ctl.solver.cfg)
    ctl.solver.build(ctl.ocp.nlp)
    x = initial_state(su)
    pr = su.path.project(x[:, :2], su.refs.start_coords()[0], 0.5)
    coords = np.stack([pr.s, pr.d, x[:, 2] - su.path.heading(pr.s)], axis=1)
    first = ctl.control(0.0, x, coords, np.ones(len(x)))
    assert first.ok and not first.rescued and len(starts) == 1
    ctl.solver.fail_next = True
    plan = ctl.control(0.2, x, coords, np.ones(len(x)))
    cold = ctl.cold_guess(None, np.zeros((len(x), ctl.ocp.N)))
    assert len(starts) == 3 and not np.array_equal(starts[1], cold) and np.array_equal(starts[2], cold)
    assert plan.ok and plan.rescued and plan.mode == mpc_mod.SOLVED
    assert "injected warm failure; cold start: " in plan.status
