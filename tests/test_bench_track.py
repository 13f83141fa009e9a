"""bench.track: tracked figures, latest.json, history, baselines, regressions, plots.

Synthetic sweeps (records written with bench.records.write_result) stand in for
real runs; one tiny real sweep checks that the library's records carry every
figure bench.track tracks.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml

from bench import baseline, perf_figures, records, track

ROOT = Path(__file__).resolve().parent.parent

TIMES = {"ipopt": (0.020, 0.080), "sqp": (0.010, 0.160)}     # median, max solve time (s)


def record(job: str, solver: str = "ipopt", scenario: str = "nominal", task: str = "run", **over) -> dict:
    """A complete result record of a closed-loop (or task=size) job."""
    median, worst = TIMES.get(solver, (0.015, 0.1))
    run = task == "run"
    r = {
        "schema_version": records.SCHEMA_VERSION, "run_id": records.config_hash([job]), "task": task,
        "study": None, "experiment": None, "scenario": scenario, "solver": solver,
        "formulation": "spatial", "decomposition": "central", "nodes": "lgl", "n_points": 7,
        "horizon_m": 0.5, "sample_time_s": 0.2, "offset": "approximated", "warm_start": True,
        "velocity_updater": True, "vehicle": "mvwt", "formation_kind": "triangle", "formation_size": 3,
        "n_vehicles": 4, "max_steps": 2000, "seed": 0, "status": "ok", "error": None,
        "n_steps": 204 if run else 0,
        "solve_time_mean_s": median * 1.2 if run else None, "solve_time_median_s": median if run else None,
        "solve_time_p95_s": worst / 2 if run else None, "solve_time_max_s": worst if run else None,
        "rt_violations": 0 if run else None, "solver_failures": 0 if run else None,
        "pos_err_max_m": 0.0167 if run else None, "pos_err_mean_m": 0.0029 if run else None,
        "formation_err_max_m": 0.0306 if run else None, "formation_err_mean_m": 0.0068 if run else None,
        "min_separation_m": 0.577 if run else None,
        "nlp_variables": 196, "nlp_constraints": 216, "nlp_nonzeros": 1728,
        "job_dir": job, "started_at": "2026-12-01T00:00:00+00:00", "wall_time_s": 5.0,
        "git_sha": "0123456789abcdef", "git_dirty": False, "version_python": "3.11.7",
        "version_casadi": "3.8.2", "version_numpy": "2.4", "version_pandas": "3.1",
        "version_hydra_core": "1.3.8", "version_rerun_sdk": "0.41", "version_hoverform": "0.1.0",
        "hostname": "testhost", "cpu_model": "Test CPU", "cpu_cores": 2, "memory_gb": 8.0,
    }
    if run:
        r.update(reached_end=True, iterations_mean=8.5 if solver == "ipopt" else 15.1, ekc_max_m=0.0278,
                 converge_length_m=0.0)
    r.update(over)
    return r


JOBS = {
    "scenario-nominal_solver-ipopt": dict(solver="ipopt"),
    "scenario-nominal_solver-sqp": dict(solver="sqp"),
    "scenario-failure_solver-ipopt": dict(solver="ipopt", scenario="failure", status="off", n_steps=124),
    "scenario-failure_solver-sqp": dict(solver="sqp", scenario="failure", status="off", n_steps=124),
    "size_solver-ipopt": dict(solver="ipopt", task="size", formation_kind="line"),
}


def write_sweep(path: Path, jobs=JOBS, **changes) -> Path:
    """A sweep dir with one folder per job; ``changes``: {job: {key: value}}."""
    for job, kw in jobs.items():
        rec = record(job, **kw)
        rec.update(changes.get(job, {}))
        (path / job).mkdir(parents=True, exist_ok=True)
        records.write_config(path / job, yaml.safe_dump({      # as bench writes it: the resolved config
            "scenario": {"name": rec["scenario"]}, "formation": {"kind": rec["formation_kind"]},
            "solver": {"name": rec["solver"]}, "task": rec["task"]}))
        records.write_result(path / job, rec)
    return path


def edit(sweep: Path, job: str, **values) -> None:
    path = sweep / job / records.RESULT_FILE
    rec = json.loads(path.read_text())
    rec.update(values)
    records.write_result(sweep / job, rec)


@pytest.fixture
def sweep(tmp_path):
    return write_sweep(tmp_path / "sweep")


@pytest.fixture
def perf(tmp_path):
    return tmp_path / "perf"


def run(sweep: Path, perf: Path, *args) -> int:
    return track.main([str(sweep), "--out", str(perf), "--baseline", str(perf / "baseline.json"), *args])


@pytest.fixture
def baselined(sweep, perf, capsys):
    assert run(sweep, perf, "--update-baseline") == 0
    capsys.readouterr()
    return sweep


def copy(sweep: Path, tmp_path: Path) -> Path:
    return Path(shutil.copytree(sweep, tmp_path / "copy"))


# --------------------------------------------------------------------------- comparison


def test_an_unchanged_sweep_passes(baselined, perf, capsys):
    assert run(baselined, perf) == 0
    out = capsys.readouterr().out
    assert "no regression" in out


def test_a_regression_injected_into_a_copy_is_caught_and_named(baselined, perf, tmp_path, capsys):
    bad = copy(baselined, tmp_path)
    edit(bad, "scenario-nominal_solver-sqp", formation_err_max_m=2 * 0.0306)
    assert run(bad, perf) == 1
    out = capsys.readouterr().out
    assert "1 regressions" in out
    header = next(line for line in out.splitlines() if line.startswith("figure"))
    assert header.split() == ["figure", "baseline", "now", "limit"]
    row = next(line for line in out.splitlines() if "formation_err_max_m" in line)
    assert row.split()[:3] == ["scenario-nominal_solver-sqp/formation_err_max_m", "0.0306", "0.0612"]
    assert "<= 0.03872" in row          # 0.0306 + 0.002 + 0.2 * 0.0306


def test_small_accuracy_changes_pass_and_big_improvements_are_noted(baselined, perf, tmp_path, capsys):
    ok = copy(baselined, tmp_path)
    edit(ok, "scenario-nominal_solver-ipopt", formation_err_max_m=0.0306 * 1.1, pos_err_max_m=0.001)
    assert run(ok, perf) == 0
    out = capsys.readouterr().out
    assert "better than the baseline" in out and "scenario-nominal_solver-ipopt/pos_err_max_m" in out


def test_larger_is_better_figures_regress_downwards(baselined, perf, tmp_path, capsys):
    bad = copy(baselined, tmp_path)
    edit(bad, "scenario-nominal_solver-ipopt", min_separation_m=0.3)
    assert run(bad, perf) == 1
    assert "scenario-nominal_solver-ipopt/min_separation_m" in capsys.readouterr().out


@pytest.mark.parametrize("key,value", [("nlp_variables", 197), ("n_steps", 205), ("status", "off"),
                                       ("reached_end", False), ("nlp_nonzeros", 1729)])
def test_deterministic_figures_must_match_exactly(baselined, perf, tmp_path, capsys, key, value):
    bad = copy(baselined, tmp_path)
    edit(bad, "scenario-nominal_solver-sqp", **{key: value})
    assert run(bad, perf, "--only", "deterministic") == 1
    assert f"scenario-nominal_solver-sqp/{key}" in capsys.readouterr().out


def test_iterations_are_compared_within_a_band(baselined, perf, tmp_path, capsys):
    near, far = copy(baselined, tmp_path), write_sweep(tmp_path / "far")
    edit(near, "scenario-nominal_solver-sqp", iterations_mean=15.1 * 1.15)
    assert run(near, perf) == 0
    edit(far, "scenario-nominal_solver-sqp", iterations_mean=15.1 * 1.5)
    capsys.readouterr()
    assert run(far, perf) == 1
    assert "scenario-nominal_solver-sqp/iterations_mean" in capsys.readouterr().out


def test_a_failed_job_regresses_its_status_and_its_figures(baselined, perf, tmp_path, capsys):
    bad = copy(baselined, tmp_path)
    rec = json.loads((bad / "scenario-nominal_solver-sqp" / "result.json").read_text())
    rec.update({k: None for k in records.FIGURE_KEYS}, status="failed", error="RuntimeError: boom", n_steps=17)
    records.write_result(bad / "scenario-nominal_solver-sqp", rec)
    assert run(bad, perf) == 1
    out = capsys.readouterr().out
    assert "scenario-nominal_solver-sqp/status" in out and "failed" in out
    assert "scenario-nominal_solver-sqp/formation_err_max_m" in out          # now n/a


@pytest.mark.parametrize("damage", ["deleted", "truncated", "foreign"])
def test_a_missing_or_unreadable_record_is_a_missing_job(baselined, perf, tmp_path, capsys, damage):
    bad = copy(baselined, tmp_path)
    path = bad / "scenario-failure_solver-sqp" / records.RESULT_FILE
    if damage == "deleted":
        path.unlink()
    elif damage == "truncated":
        path.write_text(path.read_text()[:200])
    else:
        path.write_text(json.dumps({"name": "someone else's file", "value": 3}))
    assert run(bad, perf) == 1
    captured = capsys.readouterr()
    row = next(line for line in captured.out.splitlines() if line.startswith("scenario-failure_solver-sqp/"))
    assert row.split() == ["scenario-failure_solver-sqp/status", "off", "missing", "=", "off"]
    assert "scenario-failure_solver-sqp" in captured.err                      # warned about the file/folder
    if damage != "deleted":
        assert "skipped" in captured.err


def test_timing_is_a_same_run_ratio_against_ipopt(baselined, perf, tmp_path, capsys):
    figs = {f.name: f.value for f in track.figures(track.load_sweep(baselined))}
    assert figs["scenario-nominal_solver-sqp/solve_time_median_ratio"] == pytest.approx(0.5)
    assert figs["scenario-nominal_solver-sqp/solve_time_max_ratio"] == pytest.approx(2.0)
    assert not any(n.startswith("scenario-nominal_solver-ipopt/solve_time") for n in figs)
    assert [n for n in figs if n.startswith("size_")] == [f"size_solver-ipopt/{k}" for k in (
        "status", "n_steps", "nlp_variables", "nlp_constraints", "nlp_nonzeros")]     # task=size: no loop

    # a machine twice as fast: every raw time halves, nothing regresses
    fast = copy(baselined, tmp_path)
    for job in JOBS:
        rec = json.loads((fast / job / "result.json").read_text())
        if rec["task"] == "run":
            edit(fast, job, solve_time_median_s=rec["solve_time_median_s"] / 2,
                 solve_time_max_s=rec["solve_time_max_s"] / 2)
    assert run(fast, perf) == 0

    # sqp alone gets 3x slower: caught by the timing figures only
    slow = write_sweep(tmp_path / "slow")
    edit(slow, "scenario-nominal_solver-sqp", solve_time_median_s=0.030)
    capsys.readouterr()
    assert run(slow, perf, "--no-timing") == 0
    assert run(slow, perf, "--only", "timing") == 1
    out = capsys.readouterr().out
    row = next(line for line in out.splitlines() if "scenario-nominal_solver-sqp/solve_time_median_ratio" in line)
    assert "<= 0.625 (1.25x; no per-step samples: factor only)" in row          # 1.25 x 0.5: no steps.parquet here


def test_jobs_pair_with_the_ipopt_job_of_the_same_config(tmp_path):
    jobs = {f"n{n}_solver-{s}": dict(solver=s) for n in (5, 7) for s in ("ipopt", "sqp")}
    sweep = write_sweep(tmp_path / "sweep", jobs)
    for job in jobs:                     # two configs that differ in a key the record does not carry
        n, solver = job.split("_solver-")
        records.write_config(sweep / job, yaml.safe_dump({"mpc": {"K_d": float(n[1:])},
                                                          "solver": {"name": solver}}))
    edit(sweep, "n7_solver-ipopt", solve_time_median_s=0.040)
    refs = track.references(track.load_sweep(sweep))
    assert refs["n5_solver-sqp"]["job_dir"] == "n5_solver-ipopt"
    assert refs["n7_solver-sqp"]["job_dir"] == "n7_solver-ipopt"
    figs = {f.name: f.value for f in track.figures(track.load_sweep(sweep))}
    assert figs["n7_solver-sqp/solve_time_median_ratio"] == pytest.approx(0.25)
    # without configs the two ipopt jobs look alike: no ratio rather than a wrong one
    for job in jobs:
        (sweep / job / records.CONFIG_FILE).unlink()
    assert track.references(track.load_sweep(sweep)) == {}


def test_new_figures_are_reported_not_compared(baselined, perf, tmp_path, capsys):
    more = copy(baselined, tmp_path)
    write_sweep(more, {"scenario-line_start_solver-ipopt": dict(scenario="line_start")})
    assert run(more, perf) == 0
    assert "not in the baseline" in capsys.readouterr().out


# --------------------------------------------------------------------------- baseline


def test_a_missing_baseline_is_a_one_line_error(sweep, perf, capsys):
    assert run(sweep, perf) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert err.startswith("bench.track: error: no baseline at") and "--update-baseline" in err


@pytest.mark.parametrize("text,why", [('{"format": "bench.track baseline", "vers', "not valid JSON"),
                                      ('[1, 2]', "not a JSON object"),
                                      ('{"format": "other"}', "format"),
                                      ("", "not valid JSON")])
def test_a_corrupt_baseline_is_a_one_line_error(baselined, perf, capsys, text, why):
    (perf / "baseline.json").write_text(text)
    assert run(baselined, perf) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("bench.track: error: baseline") and why in err


def test_a_baseline_with_bad_tolerances_is_refused(baselined, perf, capsys):
    data = json.loads((perf / "baseline.json").read_text())
    data["tolerances"]["accuracy"]["rel"] = -1
    (perf / "baseline.json").write_text(json.dumps(data))
    assert run(baselined, perf) == 2
    assert "tolerances.accuracy.rel" in capsys.readouterr().err


def test_update_baseline_writes_every_figure_and_keeps_the_tolerances(sweep, perf, tmp_path, capsys):
    assert run(sweep, perf, "--update-baseline") == 0
    data = json.loads((perf / "baseline.json").read_text())
    assert data["format"] == baseline.BASELINE_FORMAT and data["tolerances"] == track.DEFAULT_TOLERANCES
    assert data["git_sha"] == "0123456789abcdef" and data["machine"]["hostname"] == "testhost"
    assert data["figures"]["scenario-failure_solver-sqp/status"]["value"] == "off"
    assert data["figures"]["size_solver-ipopt/nlp_nonzeros"]["value"] == 1728
    data["tolerances"]["accuracy"] = {"abs": 0.5, "rel": 0.0}
    (perf / "baseline.json").write_text(json.dumps(data))

    changed = write_sweep(tmp_path / "changed")
    edit(changed, "scenario-nominal_solver-sqp", formation_err_max_m=0.3)
    assert run(changed, perf) == 0                                # within the loosened tolerance
    assert run(changed, perf, "--update-baseline") == 0
    data = json.loads((perf / "baseline.json").read_text())
    assert data["tolerances"]["accuracy"] == {"abs": 0.5, "rel": 0.0}
    assert data["figures"]["scenario-nominal_solver-sqp/formation_err_max_m"]["value"] == 0.3
    assert run(changed, perf) == 0


def test_update_baseline_replaces_a_corrupt_one(sweep, perf, capsys):
    perf.mkdir()
    (perf / "baseline.json").write_text("{oops")
    assert run(sweep, perf, "--update-baseline") == 0
    assert "default tolerances" in capsys.readouterr().err
    assert run(sweep, perf) == 0


def test_a_sweep_without_records_is_an_error(tmp_path, perf, capsys):
    assert run(tmp_path / "nowhere", perf) == 2
    assert "sweep dir not found" in capsys.readouterr().err
    (tmp_path / "empty" / "job").mkdir(parents=True)
    assert run(tmp_path / "empty", perf) == 2
    assert "no valid result record" in capsys.readouterr().err


def test_bad_kinds_are_refused(sweep, perf, capsys):
    with pytest.raises(SystemExit) as ex:
        run(sweep, perf, "--only", "accuracy,speed")
    assert ex.value.code == 2 and "unknown kind 'speed'" in capsys.readouterr().err


# --------------------------------------------------------------------------- outputs


def test_latest_json_has_the_github_action_benchmark_format(baselined, perf):
    entries = json.loads((perf / "latest.json").read_text())
    assert isinstance(entries, list) and entries
    for e in entries:
        assert set(e) == {"name", "unit", "value", "extra"}
        assert isinstance(e["name"], str) and isinstance(e["unit"], str) and e["unit"]
        assert isinstance(e["value"], (int, float)) and not isinstance(e["value"], bool)
        assert isinstance(e["extra"], str)
    names = [e["name"] for e in entries]
    assert len(names) == len(set(names))
    assert "scenario-nominal_solver-sqp/formation_err_max_m" in names
    assert "scenario-nominal_solver-sqp/solve_time_median_ratio" in names
    assert not any(n.endswith(("/status", "/reached_end")) for n in names)     # not numbers
    assert not any(n.endswith("_s") for n in names)                           # no raw seconds


def test_history_appends_one_line_per_figure_per_run(sweep, perf, tmp_path):
    assert run(sweep, perf, "--update-baseline") == 0
    hist = perf / "history.jsonl"
    first = hist.read_text().splitlines()
    n = len(track.figures(track.load_sweep(sweep)))
    assert len(first) == n
    row = json.loads(first[0])
    assert {"name", "value", "git_sha", "date", "machine", "kind", "unit"} <= set(row)
    assert row["git_sha"] == "0123456789abcdef" and row["machine"]["hostname"] == "testhost"
    assert row["date"] == "2026-12-01T00:00:00+00:00"

    assert run(sweep, perf) == 0                                  # the same sweep: not again
    assert hist.read_text().splitlines() == first
    other = write_sweep(tmp_path / "other")
    edit(other, "scenario-nominal_solver-ipopt", started_at="2026-12-02T00:00:00+00:00", git_sha="fedcba")
    assert run(other, perf) == 0
    lines = hist.read_text().splitlines()
    assert lines[:n] == first and len(lines) == 2 * n
    assert {json.loads(x)["git_sha"] for x in lines[n:]} == {"0123456789abcdef"}       # the sweep's most common sha


def test_history_includes_missing_jobs_and_survives_a_damaged_line(baselined, perf, tmp_path, capsys):
    hist = perf / "history.jsonl"
    hist.write_text(hist.read_text() + "{half a line\n")
    bad = copy(baselined, tmp_path)
    (bad / "scenario-nominal_solver-sqp" / "result.json").unlink()
    assert run(bad, perf) == 1
    rows = track.read_history(hist)
    assert "not a JSON line" in capsys.readouterr().err
    assert any(r["name"] == "scenario-nominal_solver-sqp/status" and r["value"] == "missing" for r in rows)


def test_plot_writes_a_png_per_figure(baselined, perf, tmp_path):
    second = write_sweep(tmp_path / "second")
    edit(second, "scenario-nominal_solver-sqp", formation_err_max_m=0.031, started_at="2026-12-02T00:00:00+00:00")
    assert run(second, perf, "--plot") == 0
    pngs = sorted((perf / "plots").glob("*.png"))
    names = {p.stem for p in pngs}
    assert {"formation_err_max_m", "status", "solve_time_median_ratio", "nlp_variables"} <= names
    for p in pngs:
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_track_never_imports_the_controller():
    code = "import sys, bench.track; sys.exit(int(any(m.split('.')[0] in ('hoverform', 'casadi') for m in sys.modules)))"
    assert subprocess.run([sys.executable, "-c", code], cwd=ROOT).returncode == 0


# --------------------------------------------------------------------------- the repository's files


def test_the_committed_baselines_are_valid():
    for name in ("baseline.json", "baseline_ci.json"):
        data = track.load_baseline(ROOT / "results" / "perf" / name)
        assert any(f["figure"] == "status" for f in data["figures"].values())


def test_the_experiments_plan_the_tracked_studies(tmp_path):
    from bench import plan

    with plan.hydra_session() as hydra:
        nightly = plan.prepare(hydra, ["+experiment=nightly", f"hydra.sweep.dir={tmp_path / 'n'}"])
    with plan.hydra_session() as hydra:
        smoke = plan.prepare(hydra, ["+experiment=ci_smoke", f"hydra.sweep.dir={tmp_path / 's'}"])
    pairs = [dict(j.pairs) for j in nightly.jobs]
    cases = {(p["scenario"], p["solver"]) for p in pairs if p["study"] == "cases"}
    solvers = {"ipopt", "sqp", "rti_daqp"}
    assert cases == {(s, v) for s in ("nominal", "disturbance", "line_start", "failure") for v in solvers}
    scaling = [p for p in pairs if p["study"] == "scaling"]
    assert {p["formation.size"] for p in scaling} == {"4", "9"} and {p["solver"] for p in scaling} == solvers
    assert {dict(j.pairs).get("solver") for j in smoke.jobs} >= {"ipopt", "sqp"}
    assert not (tmp_path / "n").exists()
    # timing jobs are repeated, interleaved: repetition 1 of every job, then 2, then 3
    assert len(nightly.jobs) == 3 * 18 and all("rep" not in dict(j.pairs) for j in smoke.jobs)
    reps = [int(p["rep"]) for p in pairs]
    assert reps == sorted(reps) and reps.count(1) == reps.count(2) == reps.count(3) == 18
    assert all(j.name.endswith(f"_rep-{r}") for j, r in zip(nightly.jobs, reps))
    strip = [[(k, v) for k, v in j.pairs if k != "rep"] for j in nightly.jobs]
    assert strip[:18] == strip[18:36] == strip[36:]
    assert [j.name.removesuffix("_rep-1") for j in nightly.jobs[:18]] == \
        [j.name.removesuffix("_rep-2") for j in nightly.jobs[18:36]]


def test_a_bad_repeat_count_is_refused():
    from bench import config as bench_config
    from hoverform.errors import ConfigError

    assert bench_config._repeat(None) == 1 and bench_config._repeat(3) == 3
    for bad in (0, -1, 1.5, "3", True):
        with pytest.raises(ConfigError) as exc:
            bench_config._repeat(bad)
        assert exc.value.field == "experiment.repeat"
    with pytest.raises(ConfigError) as exc:
        bench_config.check_bench({"task": "run", "rep": 0})
    assert exc.value.field == "rep"


def test_the_workflows_run_the_documented_commands():
    nightly = yaml.safe_load((ROOT / ".github" / "workflows" / "nightly.yml").read_text())
    ci = yaml.safe_load((ROOT / ".github" / "workflows" / "ci.yml").read_text())
    on = nightly.get("on", nightly.get(True))                     # YAML 1.1 reads a bare `on` as true
    assert "schedule" in on and "workflow_dispatch" in on
    steps = [s for job in nightly["jobs"].values() for s in job["steps"]]
    runs = "\n".join(s.get("run", "") for s in steps)
    for command in ("pip install -e .", "python -m bench +experiment=nightly hydra.sweep.dir=results/nightly",
                    "python -m bench.track results/nightly --plot", "python -m bench.report results/nightly"):
        assert command in runs
    bench = next(s for s in steps if str(s.get("uses", "")).startswith("benchmark-action/github-action-benchmark"))
    assert bench["with"]["tool"] == "customSmallerIsBetter"
    assert bench["with"]["output-file-path"] == "results/perf/latest.json"
    ci_on = ci.get("on", ci.get(True))
    assert "push" in ci_on and "pull_request" in ci_on
    ci_runs = "\n".join(s.get("run", "") for job in ci["jobs"].values() for s in job["steps"])
    assert 'pip install -e ".[test]" && python -m pytest' in ci_runs
    smoke = [line for line in (ROOT / ".ci" / "run").read_text().splitlines()
             if line.startswith(("python -m bench ", "python -m bench.track "))]
    assert len(smoke) == 2 and all(line in ci_runs for line in smoke)          # the same smoke as .ci/run
    assert "--no-timing" in smoke[1] and "results/perf/baseline_ci.json" in smoke[1]


# --------------------------------------------------------------------------- a real sweep


def test_real_records_carry_every_tracked_figure(tmp_path, capsys):
    """A tiny real sweep (3 closed-loop steps per solver, and the NLP sizes): each tracked
    figure is in the library's records, and the sweep tracks against itself."""
    from bench import app

    sweep = tmp_path / "real"
    with pytest.raises(SystemExit) as ex:
        app.main(["solver=ipopt,sqp", "max_steps=3", "log_rerun=false", f"hydra.sweep.dir={sweep}"])
    assert ex.value.code == 0
    tracked = track.load_sweep(sweep)
    assert len(tracked.records) == 2
    for rec in tracked.records:
        assert rec["status"] == "ok"
        missing = [s.figure for s in perf_figures.SPECS if s.kind != track.TIMING and s.figure not in rec]
        assert not missing, f"{rec['job_dir']}: the records no longer carry {missing}"
    figs = {f.name: f.value for f in track.figures(tracked)}
    assert figs["solver-sqp/solve_time_median_ratio"] > 0
    perf = tmp_path / "perf"
    assert run(sweep, perf, "--update-baseline") == 0
    assert run(sweep, perf) == 0


# --------------------------------------------------------------------------- repetitions, per-step samples, the test


def write_steps(job_dir: Path, times) -> None:
    """steps.parquet with the per-step solve times ``times`` on craft 0 (members: a value
    that must never be read)."""
    times = np.asarray(times, float)
    n = len(times)
    steps = pd.DataFrame({"step": np.repeat(np.arange(n), 2), "craft": np.tile([0, 1], n),
                          "solve_time": np.repeat(times, 2)})
    steps.loc[steps.craft == 1, "solve_time"] = 99.0
    records.write_steps(job_dir, steps)


def rep_sweep(path: Path, times: dict, status: dict | None = None, folder: dict | None = None) -> Path:
    """A sweep of repeated jobs: ``times`` {solver: [per-step times of rep 1, of rep 2, ...]}."""
    for solver, reps in times.items():
        for r, t in enumerate(reps, 1):
            name = f"scenario-nominal_solver-{(folder or {}).get(solver, solver)}_rep-{r}"
            d = path / name
            d.mkdir(parents=True)
            rec = record(name, solver=solver, rep=r, solve_time_median_s=float(np.median(t)),
                         solve_time_max_s=float(np.max(t)), n_steps=len(t))
            rec.update((status or {}).get((solver, r), {}))
            records.write_config(d, yaml.safe_dump({"scenario": {"name": "nominal"}, "rep": r,
                                                    "solver": {"name": solver}, "task": "run"}))
            write_steps(d, t)
            records.write_result(d, rec)
    return path


def _noisy(t, r, n_reps=3, k=3.0):
    """Repetition ``r`` of ``t``: a burst of load (x ``k``) on its own share of the steps."""
    x = np.array(t, float)
    share = len(x) // n_reps
    x[r * share:(r + 1) * share] *= k
    return x


RNG = np.random.default_rng(7)
IPOPT_T = 0.020 + 0.010 * RNG.random(120)
SQP_T = 0.012 + 0.012 * RNG.random(120)


def test_min_over_reps_is_per_step_and_ignores_gaps():
    a = pd.Series([3.0, 1.0, 2.0], index=[0, 1, 2])
    b = pd.Series([1.0, 5.0, np.nan, 0.5], index=[0, 1, 2, 3])
    assert perf_figures.min_over_reps([a, b]).tolist() == [1.0, 1.0, 2.0, 0.5]


def test_repetitions_are_one_job_timed_by_the_per_step_minimum(tmp_path):
    sweep = rep_sweep(tmp_path / "s", {"ipopt": [_noisy(IPOPT_T, r) for r in range(3)],
                                       "sqp": [_noisy(SQP_T, (r + 1) % 3) for r in range(3)]})
    tracked = track.load_sweep(sweep)
    assert set(tracked.groups) == {"scenario-nominal_solver-ipopt", "scenario-nominal_solver-sqp"}
    figs = {f.name: f for f in track.figures(tracked)}
    med, mx = figs["scenario-nominal_solver-sqp/solve_time_median_ratio"], figs["scenario-nominal_solver-sqp/solve_time_max_ratio"]
    # every step is clean in two repetitions out of three: the minimum removes the bursts
    assert med.value == pytest.approx(np.median(SQP_T) / np.median(IPOPT_T))
    assert mx.value == pytest.approx(SQP_T.max() / IPOPT_T.max())
    assert med.samples == pytest.approx(list(SQP_T / IPOPT_T)) and med.samples is mx.samples
    # the other figures: from the lowest repetition, a failed one wins
    failed = rep_sweep(tmp_path / "f", {"ipopt": [IPOPT_T] * 3, "sqp": [SQP_T] * 3},
                       status={("sqp", 2): dict(status="failed", error="RuntimeError: x")})
    figs = {f.name: f.value for f in track.figures(track.load_sweep(failed))}
    assert figs["scenario-nominal_solver-sqp/status"] == "failed" and figs["scenario-nominal_solver-ipopt/status"] == "ok"


def test_mann_whitney_flags_a_shift_and_not_noise():
    rng = np.random.default_rng(3)
    base = rng.lognormal(0.0, 0.3, 200)
    noise = rng.lognormal(0.0, 0.05, 200)
    assert track.significance(list(1.5 * base * noise), list(base)) < 1e-6        # 1.5x: flagged
    assert track.significance(list(base * noise), list(base)) > 0.05               # same, with noise: not
    again = rng.lognormal(0.0, 0.3, 200)                                           # a fresh draw of the same
    assert track.significance(list(again), list(base)) > 0.01
    assert track.significance(list(base / 1.5), list(base)) > 0.99                 # one-sided: faster never
    with pytest.raises(track.TrackError):
        track.significance([1.0], [1.0], "ttest")


@pytest.fixture
def rep_baselined(tmp_path, perf, capsys):
    sweep = rep_sweep(tmp_path / "base", {"ipopt": [_noisy(IPOPT_T, r) for r in range(3)],
                                          "sqp": [_noisy(SQP_T, r) for r in range(3)]})
    assert run(sweep, perf, "--update-baseline") == 0
    capsys.readouterr()
    return sweep


def test_a_timing_regression_needs_the_factor_and_the_test(rep_baselined, perf, tmp_path, capsys):
    rng = np.random.default_rng(11)

    def now(name, sqp, ipopt=IPOPT_T):
        return rep_sweep(tmp_path / name, {"ipopt": [_noisy(ipopt * rng.lognormal(0, 0.03, 120), r) for r in range(3)],
                                           "sqp": [_noisy(sqp * rng.lognormal(0, 0.03, 120), r) for r in range(3)]})

    assert run(now("same", SQP_T), perf) == 0                      # unchanged, with noise and bursts
    assert "no regression" in capsys.readouterr().out
    assert run(now("machine", 2 * SQP_T, 2 * IPOPT_T), perf) == 0  # a machine twice as slow
    capsys.readouterr()
    assert run(now("bit", 1.15 * SQP_T), perf) == 0               # significant, but under the factor
    capsys.readouterr()

    assert run(now("slow", 1.5 * SQP_T), perf) == 1                # sqp 1.5x slower: both
    out = capsys.readouterr().out
    row = next(line for line in out.splitlines() if "scenario-nominal_solver-sqp/solve_time_median_ratio" in line)
    assert "(1.25x) or p >= 0.01: mannwhitneyu p" in row and "1 regressions" in out

    spike = SQP_T.copy()
    spike[60] *= 20                                                # one step slow in every repetition
    sweep = rep_sweep(tmp_path / "spike", {"ipopt": [IPOPT_T] * 3, "sqp": [spike] * 3})
    figs = {f.name: f.value for f in track.figures(track.load_sweep(sweep))}
    base = json.loads((perf / "baseline.json").read_text())["figures"]
    assert figs["scenario-nominal_solver-sqp/solve_time_max_ratio"] > \
        2 * base["scenario-nominal_solver-sqp/solve_time_max_ratio"]["value"]
    assert run(sweep, perf) == 0                                   # past its factor, not significant
    out = capsys.readouterr().out
    assert "not significantly slower per step" in out and "scenario-nominal_solver-sqp/solve_time_max_ratio" in out


def test_the_baseline_stores_samples_and_the_tolerances_with_their_reasons(rep_baselined, perf, tmp_path, capsys):
    data = json.loads((perf / "baseline.json").read_text())
    assert data["version"] == baseline.BASELINE_VERSION == 2
    assert data["tolerances"] == track.DEFAULT_TOLERANCES
    timing = data["tolerances"]["timing"]
    assert set(timing) == {"factor", "alpha", "test", "reason"} and timing["test"] == "mannwhitneyu"
    assert data["tolerances"]["figures"]["solve_time_max_ratio"]["factor"] == 2.0
    assert all(t["reason"] for t in data["tolerances"]["figures"].values())
    assert all(s.tolerance["reason"] for s in perf_figures.SPECS if s.tolerance)
    assert list(data["samples"]) == ["scenario-nominal_solver-sqp"] and data["repetitions"]["scenario-nominal_solver-sqp"] == 3
    stored = data["samples"]["scenario-nominal_solver-sqp"]
    assert stored == sorted(stored) and stored == pytest.approx(sorted(SQP_T / IPOPT_T), rel=1e-3)
    assert all(float(f"{x:.4g}") == x for x in stored)
    text = (perf / "baseline.json").read_text()
    assert any(line.count(",") == 119 for line in text.splitlines())              # a list per line, not a number

    # tolerances edited in the file are kept by --update-baseline; a bad test is refused
    data["tolerances"]["timing"].update(factor=1.4, reason="mine")
    (perf / "baseline.json").write_text(json.dumps(data))
    assert run(rep_baselined, perf, "--update-baseline") == 0
    assert json.loads((perf / "baseline.json").read_text())["tolerances"]["timing"]["factor"] == 1.4
    data["tolerances"]["timing"]["test"] = "ttest"
    (perf / "baseline.json").write_text(json.dumps(data))
    capsys.readouterr()
    assert run(rep_baselined, perf) == 2
    assert "tolerances.timing.test 'ttest'" in capsys.readouterr().err


def test_calibration_sweeps_widen_a_figure_by_its_measured_noise(tmp_path, perf, capsys):
    """A baseline made with --calibrate: sqp ran 1.4x slower against ipopt in a calibration
    sweep of the same code (load), so its factor is 1.25 * 1.4; the samples are pooled."""
    rng = np.random.default_rng(7)

    def sweep(name, sqp):
        return rep_sweep(tmp_path / name, {"ipopt": [_noisy(IPOPT_T * rng.lognormal(0, 0.03, 120), r) for r in range(3)],
                                           "sqp": [_noisy(sqp * rng.lognormal(0, 0.03, 120), r) for r in range(3)]})

    base, loaded = sweep("base", SQP_T), sweep("loaded", 1.4 * SQP_T)
    capsys.readouterr()
    assert track.main([str(base), "--out", str(perf), "--baseline", str(perf / "b.json"), "--update-baseline",
                       "--calibrate", str(loaded)]) == 0
    assert "noise from 1 calibration sweeps" in capsys.readouterr().out
    data = json.loads((perf / "b.json").read_text())
    fig = data["figures"]["scenario-nominal_solver-sqp/solve_time_median_ratio"]
    assert fig["noise"] == pytest.approx(1.4, rel=0.05) and data["calibration"] == [str(loaded)]
    assert len(data["samples"]["scenario-nominal_solver-sqp"]) == 240                 # 120 steps, twice

    def track_(name, sqp):
        return track.main([str(sweep(name, sqp)), "--out", str(perf), "--baseline", str(perf / "b.json")])

    assert track_("again", 1.5 * SQP_T) == 0            # inside 1.25 * 1.4: the load it was calibrated on
    assert track_("slow", 2.2 * SQP_T) == 1             # past it, and significant
    out = capsys.readouterr().out
    assert "(1.25x * noise 1.3" in out and "scenario-nominal_solver-sqp/solve_time_median_ratio" in out
    # without calibration the same 1.5x is a regression (test_a_timing_regression_needs_the_factor_and_the_test)
    data["figures"]["scenario-nominal_solver-sqp/solve_time_median_ratio"]["noise"] = 0.9
    (perf / "b.json").write_text(json.dumps(data))
    assert track_("bad", SQP_T) == 2 and "noise must be a number in [1.0" in capsys.readouterr().err
    assert track.main([str(base), "--calibrate", str(loaded)]) == 2                   # only with --update-baseline
    assert "--calibrate goes with --update-baseline" in capsys.readouterr().err


def test_stored_samples_are_capped_order_statistics():
    xs = list(np.random.default_rng(5).lognormal(0, 1, 1000))
    kept = baseline.store_samples(xs)
    assert len(kept) == baseline.MAX_SAMPLES and kept == sorted(kept)
    assert kept[0] == pytest.approx(min(xs), rel=1e-3) and kept[-1] == pytest.approx(max(xs), rel=1e-3)
    assert np.median(kept) == pytest.approx(np.median(xs), rel=0.01)
    assert baseline.store_samples([0.123456, 2.0]) == [0.1235, 2.0]


def test_a_version_1_baseline_still_loads_and_is_upgraded(sweep, perf, tmp_path, capsys):
    assert run(sweep, perf, "--update-baseline") == 0
    old = json.loads((perf / "baseline.json").read_text())        # a version-1 file: no samples, abs + rel timing
    old.update(version=1, tolerances={**old["tolerances"], "timing": {"abs": 0.1, "rel": 0.75}})
    old.pop("samples")
    baseline.check_baseline(old)
    data = json.loads((perf / "baseline.json").read_text())
    data.update(version=1, tolerances={**data["tolerances"], "timing": {"abs": 0.1, "rel": 0.75}})
    data.pop("samples")
    (perf / "baseline.json").write_text(json.dumps(data))
    capsys.readouterr()
    assert run(sweep, perf) == 0
    assert "no per-step samples (version 1)" in capsys.readouterr().err
    slow = write_sweep(tmp_path / "slow")
    edit(slow, "scenario-nominal_solver-sqp", solve_time_median_s=0.030)
    assert run(slow, perf, "--only", "timing") == 1
    assert "<= 0.975" in capsys.readouterr().out                      # version 1's rule: 0.5 + 0.1 + 0.75 * 0.5
    assert run(sweep, perf, "--update-baseline") == 0
    assert "version 1" in capsys.readouterr().err
    data = json.loads((perf / "baseline.json").read_text())
    assert data["version"] == 2 and data["tolerances"]["timing"] == track.DEFAULT_TOLERANCES["timing"]


def test_a_stand_in_solver_is_tracked_under_the_name_it_stands_in_for(tmp_path, capsys):
    sweep = rep_sweep(tmp_path / "s", {"ipopt": [IPOPT_T] * 2, "sqp": [SQP_T * 1.5] * 2},
                      folder={"sqp": "fault_slowdown"})
    for r in (1, 2):
        hydra = sweep / f"scenario-nominal_solver-fault_slowdown_rep-{r}" / ".hydra"
        hydra.mkdir()
        (hydra / "overrides.yaml").write_text(yaml.safe_dump(["scenario=nominal", "solver=fault_slowdown", f"rep={r}"]))
    tracked = track.load_sweep(sweep)
    assert set(tracked.groups) == {"scenario-nominal_solver-ipopt", "scenario-nominal_solver-sqp"}
    figs = {f.name: f.value for f in track.figures(tracked)}
    assert figs["scenario-nominal_solver-sqp/solve_time_median_ratio"] == pytest.approx(
        1.5 * np.median(SQP_T) / np.median(IPOPT_T))
    # beside the real sqp, the stand-in keeps its folder's name
    rep_sweep(sweep, {"sqp": [SQP_T] * 2})
    tracked = track.load_sweep(sweep)
    assert set(tracked.groups) == {"scenario-nominal_solver-ipopt", "scenario-nominal_solver-sqp",
                                   "scenario-nominal_solver-fault_slowdown"}
    assert any("would all be tracked as scenario-nominal_solver-sqp" in w for w in tracked.warnings)


def test_the_noise_benchmark_reads_track_output_and_counts_runs():
    from bench import track_noise

    out = ("bench.track: 1 timing figures past their factor but not significantly slower per step (noise, not counted):\n"
           "figure  baseline  now  limit\n------  --------  ---  -----\n"
           "study-a_solver-rti_daqp/solve_time_max_ratio  0.004  0.02  <= 0.009 (2x) or p >= 0.01: mannwhitneyu p 0.99\n"
           "bench.track: 2 regressions against baseline b.json (git x, d); compared: timing:\n"
           "figure  baseline  now  limit\n------  --------  ---  -----\n"
           "study-a_solver-sqp/solve_time_median_ratio  0.9  1.8  <= 1.1 (1.25x) or p >= 0.01: mannwhitneyu p 6e-08\n"
           "study-b_solver-sqp/solve_time_max_ratio  1  3  <= 2 (2x) or p >= 0.01: mannwhitneyu p 1e-05\n")
    assert track_noise._rows(out, "regressions against") == ["study-a_solver-sqp/solve_time_median_ratio",
                                                             "study-b_solver-sqp/solve_time_max_ratio"]
    assert track_noise._rows(out, "not significantly slower") == ["study-a_solver-rti_daqp/solve_time_max_ratio"]
    runs = [{"kind": "unchanged", "track_exit": 0, "regressions": []},
            {"kind": "unchanged", "track_exit": 1, "regressions": ["x_solver-sqp/solve_time_median_ratio"]},
            {"kind": "slowed", "track_exit": 1, "regressions": ["x_solver-sqp/solve_time_median_ratio"]},
            {"kind": "slowed", "track_exit": 1, "regressions": ["x_solver-rti_daqp/status"]},
            {"kind": "slowed", "track_exit": 0, "regressions": []}]
    text, ok = track_noise.tally(runs)
    assert not ok and text.splitlines() == ["unchanged: 1/2 runs with a regression",
                                            "slowed:    1/3 runs with a regression naming sqp (1/3 naming only sqp)"]
    assert track_noise.tally(runs[:1] + runs[2:3])[1]
