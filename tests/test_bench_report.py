"""bench.report on a tiny synthetic sweep: sections, thesis figures, figures, skips."""

from __future__ import annotations

import json
import re

import numpy as np
import pandas as pd
import pytest

from bench import records as rec
from bench.report import ReportWarning, build
from bench.report.__main__ import main
from bench.rerun_log import RerunObserver
from hoverform.result import STEP_COLUMNS

OFFSETS = np.array([[0.0, 0.0], [0.3464, 0.0], [-0.1732, 0.3], [-0.1732, -0.3]])


def _record(job: str, **over) -> dict:
    r = {
        "schema_version": rec.SCHEMA_VERSION, "run_id": f"id-{job}", "task": "run", "study": None,
        "experiment": None, "scenario": "nominal", "solver": "ipopt", "formulation": "spatial",
        "decomposition": "central", "nodes": "lgl", "n_points": 5, "horizon_m": 0.5,
        "sample_time_s": 0.2, "offset": "approximated", "warm_start": True, "velocity_updater": True,
        "vehicle": "mvwt", "formation_kind": "triangle", "formation_size": 3, "n_vehicles": 4,
        "max_steps": 2000, "seed": 0, "status": "ok", "error": None, "n_steps": 30,
        "solve_time_mean_s": 0.05, "solve_time_median_s": 0.045, "solve_time_p95_s": 0.09,
        "solve_time_max_s": 0.12, "rt_violations": 0, "solver_failures": 0, "pos_err_max_m": 0.02,
        "pos_err_mean_m": 0.002, "formation_err_max_m": 0.03, "formation_err_mean_m": 0.004,
        "min_separation_m": 0.55, "nlp_variables": 140, "nlp_constraints": 120, "job_dir": job,
        "started_at": "2026-01-01T00:00:00Z", "wall_time_s": 3.0, "git_sha": "abc1234def",
        "git_dirty": False, "version_python": "3.11.7", "version_casadi": "3.6.5",
        "version_numpy": "1.26", "version_pandas": "3.0", "version_hydra_core": "1.3.2",
        "version_rerun_sdk": "0.41.0", "version_hoverform": "0.1.0", "hostname": "benchbox",
        "cpu_model": "Test CPU 9000", "cpu_cores": 8, "memory_gb": 31.3,
        "ekc_max_m": 0.025, "ekc_mean_m": 0.003, "objective_mean": 0.0123,
        "iterations_mean": 6.5, "end_s_m": 10.7, "n_members": 3,
    }
    r.update(over)
    return r


def _steps(n_steps: int = 30, solve: float = 0.05, err: float = 0.01, stop: bool = False) -> pd.DataFrame:
    rows = []
    for k in range(n_steps):
        s_c = 0.7 + 0.06 * k
        speed = 0.0 if stop and k == n_steps - 1 else 0.3
        for c, (a, b) in enumerate(OFFSETS):
            lat = 0.0 if c == 0 else err * np.sin(0.3 * k + c)
            row = dict.fromkeys(STEP_COLUMNS, 0.0)
            row.update(step=k, t=0.2 * k, craft=c, virtual=c == 0, s=s_c + a, d=b + lat, e_psi=0.0,
                       x=s_c + a, y=b + lat, psi=0.0, u=speed, v=0.0, r=0.0, tau1=1.35, tau2=0.01 * c,
                       d_ref=b, u_r=0.3, u_rf=0.3 + 0.01 * c, lat_err=lat, ekc=lat / 2,
                       formation_err=abs(lat), solve_time=solve * (1 + 0.5 * np.sin(k)),
                       iterations=6, solver_ok=True, solver_result="converged", objective=0.01, mode="track")
            rows.append(row)
    return pd.DataFrame(rows)


def _job(sweep, name, steps=None, config=None, **over):
    job = sweep / name
    job.mkdir(parents=True)
    if steps is not None:
        rec.write_steps(job, steps)
    if config is not None:
        rec.write_config(job, config)
    rec.write_result(job, _record(name, **over))
    return job


def _size(sweep, form, m, n=5):
    c = 5 if form == "spatial" else 8
    k = 2 if form == "spatial" else 3
    _job(sweep, f"size_{form}_{m}", task="size", formulation=form, n_vehicles=m, n_members=m - 1,
         formation_size=m - 1, n_points=n,
         scenario="nominal", n_steps=0, nlp_variables=(c + 2) * m * n, nlp_bounds=2 * (c + 2) * m * n,
         n_dynamic_eqs=c * m * n, n_initial_conditions=c * m, nlp_constraints=c * m * n + c * m + k * m,
         nlp_nonzeros=40 * m * n, **{key: None for key in rec.FIGURE_KEYS if not key.startswith("nlp_")})


DISTURBANCE_YAML = """scenario:
  name: disturbance
  impulses:
  - {craft: 1, at_s: 1.5, direction: back, magnitude: 0.5}
  - {craft: 2, at_s: 1.2, direction: left, magnitude: 0.5}
"""


@pytest.fixture(scope="module")
def sweep(tmp_path_factory):
    d = tmp_path_factory.mktemp("thesis") / "sweep"
    for form in ("spatial", "time"):
        for m in (2, 4):
            _size(d, form, m)
    base = _job(d, "base", _steps())
    _job(d, "base_again", _steps(), solve_time_max_s=0.2)          # same identity, other folder
    _job(d, "solver-sqp", _steps(solve=0.03), solver="sqp", solve_time_mean_s=0.03,
         solve_time_max_s=0.07, objective_mean=0.0125)
    _job(d, "offset-exact", _steps(solve=0.08), offset="exact", solve_time_max_s=0.3333,
         solve_time_mean_s=0.0777, pos_err_max_m=0.0301)
    _job(d, "warm-false", _steps(solve=0.4), warm_start=False, solve_time_mean_s=0.4,
         solve_time_max_s=0.7, rt_violations=25)
    _job(d, "updater-false", _steps(err=0.06), velocity_updater=False, formation_err_max_m=0.09)
    _job(d, "case-disturbance", _steps(err=0.04), DISTURBANCE_YAML, scenario="disturbance",
         recovery_lengths_m="[0.4, 0.5]")
    _job(d, "case-line_start", _steps(), scenario="line_start", converge_length_m=0.5871,
         converge_length_vector_m=0.6012)
    _job(d, "case-failure", _steps(err=0.08, stop=True), scenario="failure", status="off",
         all_stopped=True, reached_end=False, formation_err_max_m=0.12, ekc_max_m=0.09)
    # a job of another scenario that changed two things at once: no like-for-like partner
    _job(d, "solver-sqp_cold_off", _steps(), solver="sqp", warm_start=False, velocity_updater=False)
    # recordings: one whole, one cut short
    obs = RerunObserver(base / rec.RRD_FILE)
    obs.on_start({})
    obs.on_end(None, None)
    cut = d / "solver-sqp" / rec.RRD_FILE
    data = (base / rec.RRD_FILE).read_bytes()
    cut.write_bytes(data[: len(data) // 2])
    # broken inputs
    (d / "corrupt").mkdir()
    (d / "corrupt" / rec.RESULT_FILE).write_text('{"schema_version": 1, "run_id": "x", "tas')
    (d / "foreign").mkdir()
    (d / "foreign" / rec.RESULT_FILE).write_text(json.dumps({"hello": "world"}))
    (d / "updater-false" / rec.STEPS_FILE).write_bytes(b"PAR1 this is not a parquet file")
    (d / "notes.txt").write_text("not ours")
    return d


@pytest.fixture(scope="module")
def report(sweep):
    out = sweep.parent / "out"
    with pytest.warns(ReportWarning) as caught:
        path = build([sweep], out)
    return path, path.read_text(), [str(w.message) for w in caught]


def test_sections_and_thesis_figures(report):
    path, md, _ = report
    for heading in ("## 1. NLP size", "## 2. Exact vs approximated offset", "## 3. Solver comparison",
                    "## 4. Velocity updater", "## 5. Warm vs cold", "## 6. Test cases",
                    "### disturbance", "### line_start", "### failure", "## Every run", "## Skipped files"):
        assert heading in md, heading
    for figure in ("0.4901", "0.2589", "0.1246", "0.0748", "0.0315", "0.0311", "0.0020", "0.0021",
                   "0.6314", "8mn", "5mn", "16mn", "10mn", "8m", "5m", "Xeon E5-1620 v3"):
        assert figure in md, figure
    assert "Test CPU 9000, 8 cores, 31.3 GB (benchbox)" in md
    assert "skipped files: 3" in md
    assert "Skipped:" not in md.split("## 7.")[0]


def test_table_values(report):
    _, md, _ = report
    # Table 3-1: spatial m=4, n=5 -> 5mn = 100, ours counted 100
    assert "100 (5mn)" in md and "160 (8mn)" in md and "20 (5m)" in md
    # Table 4-3: ours beside the thesis, exact and approximated
    row = next(line for line in md.splitlines() if line.startswith("| max computation time"))
    assert "0.4901" in row and "0.3333" in row and "0.2589" in row and "0.2000" in row
    runs = next(line for line in md.split("## 3.")[0].splitlines() if line.startswith("| runs"))
    assert re.findall(r"\d+", runs) == ["1", "2"]            # exact: 1 run, approximated: 2
    # repeats of one identity are aggregated (base + base_again), not split by folder
    sec3 = md.split("## 3.")[1].split("## 4.")[0]
    ipopt = next(line for line in sec3.splitlines() if line.startswith("| solver=ipopt "))
    assert "| 2 " in ipopt and "0.2000" in ipopt
    assert "warm_start" not in sec3 and "velocity_updater" not in sec3 and "SNOPT, approximated offset (thesis" in sec3
    # line start and failure notes
    assert "0.5871 m (E_kc)" in md and "thesis 0.6314 m" in md
    assert "all craft stopped: yes" in md and "exceeds 5 cm: yes" in md


def test_figures_written(report):
    path, md, _ = report
    figs = path.parent / "figures"
    names = {p.name for p in figs.glob("*.png")}
    for name in ("fig_3_13_constraints.png", "solver_solve_time.png", "warm_solve_time.png",
                 "case_disturbance_xy.png", "case_line_start_lat_err.png",
                 "case_failure_formation_err.png", "case_failure_speed.png", "case_failure_inputs.png"):
        assert name in names, name
    for p in figs.glob("*.png"):
        assert p.stat().st_size > 1000
        assert f"(figures/{p.name})" in md
    assert all((path.parent / m).is_file() for m in re.findall(r"\]\((figures/[^)]+)\)", md))


def test_bad_files_warned_and_skipped(report):
    _, md, messages = report
    assert any("corrupt" in m and "not valid JSON" in m for m in messages)
    assert any("foreign" in m for m in messages)
    assert any("updater-false" in m and "steps" in m for m in messages)
    skipped = md.split("## Skipped files")[1]
    assert "corrupt" in skipped and "foreign" in skipped
    runs = md.split("## Every run")[1].split("## Skipped files")[0]
    assert "| corrupt" not in runs and "notes" not in runs
    assert "| complete" in runs                                  # run.rrd states
    assert re.search(r"\| (unfinished|unreadable)", runs)


def test_missing_studies_are_skipped(tmp_path):
    d = tmp_path / "only_sizes"
    _size(d, "spatial", 2)
    md = build([d]).read_text()
    assert md.count("*Skipped:") == 9          # offset, solver, updater, warm, 3 cases, speed, scaling runs
    assert "no `task=size` records" not in md
    assert "*Skipped: no runs of one scenario that differ only in the solver" in md
    assert "*Skipped: no closed-loop runs of the scaling scenario.*" in md


def test_records_of_other_code_are_marked_stale(tmp_path):
    d = tmp_path / "mixed"
    for m, code in ((2, "c0de0000c0de0000"), (3, "c0de0000c0de0000"), (4, "c0de1111c0de1111")):
        _size(d, "spatial", m)
        job = d / f"size_spatial_{m}"
        rec.write_result(job, {**rec.read_result(job), "code_hash": code})
    _size(d, "time", 2)                                            # a record from before code hashes
    md = build([d]).read_text()
    assert ("- **code: 2 of 4 records are stale**: 1 from other hoverform code than the rest (`code_hash`); "
            "1 of unknown code (no `code_hash`: recorded before code hashes)") in md
    runs = md.split("## Every run")[1]
    stale = [line for line in runs.splitlines() if re.search(r"\| stale\s*\|", line)]
    assert sorted(re.search(r"size_\w+_\d+", line).group(0) for line in stale) == ["size_spatial_4", "size_time_2"]


def test_cli(sweep, tmp_path, capsys):
    assert main([str(sweep), "--out", str(tmp_path / "cli")]) == 0
    assert (tmp_path / "cli" / "REPORT.md").is_file()
    err = capsys.readouterr().err
    assert "warning:" in err and "corrupt" in err


def test_cli_missing_dir_exits_2(tmp_path, capsys):
    assert main([str(tmp_path / "nope")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error:") and "nope" in err and len(err.splitlines()) == 1


def test_cli_no_records_exits_2(tmp_path, capsys):
    (tmp_path / "empty" / "job").mkdir(parents=True)
    assert main([str(tmp_path / "empty")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: no valid result.json") and len(err.splitlines()) == 1


def test_never_imports_the_controller():
    import subprocess
    import sys
    code = ("import sys, bench.report.build, bench.report.__main__; "
            "bad = [m for m in sys.modules if m.startswith(('hoverform.run', 'hoverform.ocp', "
            "'hoverform.solvers', 'casadi'))]; print(bad); sys.exit(1 if bad else 0)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stdout + out.stderr


# ---------------------------------------------------------------- speed and scaling
STEP_TIMES = ("step_time_mean_s", "step_time_median_s", "step_time_p95_s", "step_time_max_s")


def _speed_job(d, name, solver, median, scenario="nominal", steps=True, step_times=True, **over):
    figures = {"solve_time_median_s": median, "solve_time_mean_s": 1.1 * median,
               "solve_time_p95_s": 1.8 * median, "solve_time_max_s": 2.5 * median,
               "t_params_mean_s": 3e-4, "t_solve_mean_s": 1.1 * median, "t_extract_mean_s": 1e-4,
               "reached_end": False, "max_steps": 30, "study": "solvers", "experiment": "speed"}
    if step_times:
        figures.update({"step_time_mean_s": 1.1 * median + 1.4e-3, "step_time_median_s": median + 1.3e-3,
                        "step_time_p95_s": 1.8 * median + 1.5e-3, "step_time_max_s": 2.5 * median + 9e-3})
    figures.update(over)
    return _job(d, name, _steps(solve=median) if steps else None, solver=solver, scenario=scenario, **figures)


def _scaling_job(d, solver, form, m, median, **over):
    figures = {"solve_time_median_s": median, "solve_time_mean_s": 1.1 * median,
               "solve_time_p95_s": 1.5 * median, "solve_time_max_s": 2 * median,
               "step_time_mean_s": 1.2 * median + 1e-3, "step_time_median_s": median + 1e-3,
               "step_time_max_s": 2 * median + 5e-3, "rt_violations": int(2 * median > 0.2),
               "reached_end": False, "max_steps": 40, "n_steps": 40, "study": "fast", "experiment": "scaling"}
    figures.update(over)
    _job(d, f"scal_{solver}_{form}_{m}", scenario="scaling", solver=solver, formulation=form,
         formation_kind="grid", formation_size=m, n_members=m, n_vehicles=m + 1, **figures)


@pytest.fixture(scope="module")
def perf_report(tmp_path_factory):
    d = tmp_path_factory.mktemp("perf") / "sweep"
    _speed_job(d, "solvers_ipopt", "ipopt", 0.013)
    _speed_job(d, "solvers_sqp", "sqp", 0.020, step_times=False)         # an older record: no step_time_*
    _speed_job(d, "solvers_rti_daqp", "rti_daqp", 0.00045)
    for solver, median, over in (("ipopt", 0.015, 0), ("sqp", 0.035, 2), ("rti_daqp", 0.0006, 0)):
        _speed_job(d, f"cases_failure_{solver}", solver, median, scenario="failure", steps=False,
                   rt_violations=over, study="cases")
    for m in (1, 4, 16, 32, 64):                                          # median ~ m^0.9
        _scaling_job(d, "rti_daqp", "spatial", m, 4e-4 * m ** 0.9)
    for m in (1, 4, 16):
        _scaling_job(d, "ipopt", "spatial", m, 0.01 * m, study="nlp")
        _scaling_job(d, "rti_daqp", "time", m, 6e-4 * m ** 1.5, study="time_domain")
    for form in ("spatial", "time"):
        for m in (1, 4, 16):
            _size(d, form, m + 1)
    out = d.parent / "out"
    path = build([d], out)
    return path, path.read_text()


def test_speed_section(perf_report):
    path, md = perf_report
    sec = md.split("## 7. Speed")[1].split("## 8.")[0]
    head = next(line for line in sec.splitlines() if line.startswith("| solver ") and "faster" in line)
    cols = [c.strip() for c in head.strip("|").split("|")]
    assert "× faster than IPOPT" in cols and "step median (ms)" in cols and "solve p95 (ms)" in cols
    nominal = sec.split("### nominal")[1].split("###")[0]
    row = {ln.split("|")[1].strip(): [c.strip() for c in ln.strip("|").split("|")]
           for ln in nominal.splitlines() if ln.startswith("| ") and "---" not in ln}
    rti = dict(zip(cols, row["rti_daqp"]))
    assert rti["× faster than IPOPT"] == "28.9"                    # 13 ms / 0.45 ms, same sweep
    assert rti["solve median (ms)"] == "0.450" and rti["steps over Ts"] == "0"
    assert dict(zip(cols, row["ipopt"]))["× faster than IPOPT"] == "1.00"
    assert dict(zip(cols, row["sqp"]))["step median (ms)"] == "—"  # no step time recorded
    snopt = next(k for k in row if k.startswith("SNOPT"))
    assert "other hardware" in snopt and "Xeon E5-1620 v3" in snopt
    assert dict(zip(cols, row[snopt]))["solve mean (ms)"] == "74.8"
    assert "SNOPT" not in sec.split("### failure")[1].split("###")[0]       # thesis timings: nominal only
    targets = sec.split("Targets beside")[1].split("###")[0]
    assert re.search(r"median solve ≤ 0\.500 ms +\| nominal +\| rti_daqp: 0\.450 ms +\| yes", targets)
    assert re.search(r"max solve ≤ 5\.00 ms +\| nominal +\| rti_daqp: 1\.12 ms +\| yes", targets)
    assert re.search(r"IPOPT ≥ 10× slower in median +\| nominal +\| 28\.9×", targets)
    assert "failure / sqp: 2" in targets and "**no**" in targets.splitlines()[-2]
    assert "not measured: disturbance / ipopt" in targets            # scenarios the sweep lacks
    rt = sec.split("### Real time")[1].split("###")[0]
    failure = next(ln for ln in rt.splitlines() if ln.startswith("| failure"))
    # per solver: status, steps over Ts, max solve (ms), max formation error (m)
    assert [c.strip() for c in failure.strip("|").split("|")][1:] == [
        "ok", "0", "37.5", "0.0300", "ok", "2", "87.5", "0.0300", "ok", "0", "1.50", "0.0300"]
    breakdown = sec.split("### Time breakdown")[1]
    assert "rest of the loop (ms)" in breakdown and "| sqp " in breakdown
    head = next(ln for ln in breakdown.splitlines() if ln.startswith("| solver "))
    assert "| status " in head and "| max formation error (m) " in head
    assert "All runs stopped at the `max_steps` budget (30)" in nominal
    figs = path.parent / "figures"
    for name in ("speed_breakdown.png", "speed_solve_time.png"):
        assert (figs / name).stat().st_size > 1000 and f"(figures/{name})" in sec


def test_scaling_section(perf_report):
    path, md = perf_report
    sec = md.split("## 8. Scaling")[1].split("## Every run")[0]
    assert "Skipped" not in sec
    # three sizes of 16 members or more: too few to fit a growth exponent (5 needed)
    assert "not fitted" in sec and "fewer than 5 formation sizes" in sec and "rti_daqp, spatial" in sec
    table = sec.split("### Time per step")[1].split("### NLP size")[0]
    row64 = next(ln for ln in table.splitlines() if ln.startswith("| 64 "))
    assert "rti_daqp, spatial" in row64 and "| yes " in row64 and "| ok " in row64
    row16 = [ln for ln in table.splitlines() if ln.startswith("| 16 ")]
    assert len(row16) == 3 and any("ipopt, spatial" in ln and "| no " in ln for ln in row16)
    assert "reached end" in table and "max formation error (m)" in table and "failed" not in table
    nlp = sec.split("### NLP size")[1]
    assert "| 16 " in nlp and "nonzeros" in nlp and "| time" in nlp and "| spatial" in nlp
    figs = path.parent / "figures"
    for name in ("scaling_time.png", "scaling_nlp_size.png"):
        assert (figs / name).stat().st_size > 1000 and f"(figures/{name})" in sec
    # the thesis sections still read the size jobs (Table 3-1)
    assert "425 (5mn)" in md.split("## 2.")[0] and "85 (5m)" in md.split("## 2.")[0]


def test_scaling_superlinear_and_too_few_sizes(tmp_path):
    d = tmp_path / "superlinear"
    for m in (16, 32, 64, 128, 256):
        _scaling_job(d, "rti_daqp", "spatial", m, 1e-5 * m ** 1.6)
    md = build([d]).read_text()
    assert "members^1.60" in md and "does not grow at most linearly" in md
    assert "*Skipped: no `task=size` records.*" in md and "## 7. Speed" in md
    d2 = tmp_path / "small"
    for m in (1, 4, 16):
        _scaling_job(d2, "rti_daqp", "spatial", m, 1e-4 * m)
    md2 = build([d2]).read_text()
    assert "Growth: not fitted" in md2 and "grows at most linearly" not in md2


# ---------------------------------------------------------------- qpbenchmark's figures
def test_shifted_geometric_mean_is_qpbenchmarks():
    from scipy.stats import gmean

    from bench.report.studies import SHGEOM_SHIFT_S, shifted_geometric_mean
    v = np.array([0.001, 0.004, 0.2, 3.0])
    assert SHGEOM_SHIFT_S == 10.0
    assert shifted_geometric_mean(v) == pytest.approx(gmean(v + 10.0) - 10.0, rel=1e-12)
    assert shifted_geometric_mean(v, 1.0) == pytest.approx(gmean(v + 1.0) - 1.0, rel=1e-12)
    assert shifted_geometric_mean([2.5, 2.5]) == pytest.approx(2.5)
    with pytest.raises(ValueError):
        shifted_geometric_mean(v, 0.5)                  # qpbenchmark refuses sh < 1
    with pytest.raises(ValueError):
        shifted_geometric_mean([-1.0, 1.0])


def _expected_shgeom(steps: pd.DataFrame, ts: float) -> float:
    """Independent of the report's code: penalise the steps that are not a success
    at max(t, Ts), then scipy's geometric mean of t + 10 s, minus 10 s."""
    from scipy.stats import gmean
    per = steps[steps["craft"] == 0]
    ok = per["solver_ok"].astype(bool)
    if "solver_result" in per.columns:
        ok &= per["solver_result"].isin(["converged", "rescued", "none"])
    t = np.where(ok, per["solve_time"], np.maximum(per["solve_time"], ts))
    return float(gmean(t + 10.0) - 10.0)


@pytest.fixture(scope="module")
def qp_report(tmp_path_factory):
    d = tmp_path_factory.mktemp("qp") / "sweep"
    fast = _steps(solve=0.004)
    fast["solver_result"] = "converged"
    unconv = _steps(solve=0.002)                        # fastest, but 3 of 30 steps unconverged
    unconv["solver_result"] = np.where(unconv["step"].isin([4, 9, 20]), "unconverged", "converged")
    older = _steps(solve=0.010).drop(columns=["solver_result"])   # an older steps table: no solver_result
    older.loc[older["step"].isin([1, 2, 3, 5, 8, 13]), "solver_ok"] = False
    extra = {"study": "solvers", "experiment": "speed", "max_steps": 30}
    _job(d, "solvers_ipopt", older, solver="ipopt", solve_time_median_s=0.010, solver_failures=6,
         formation_err_max_m=0.0123, **extra)
    _job(d, "solvers_sqp", fast, solver="sqp", solve_time_median_s=0.004, solver_unconverged=0, **extra)
    _job(d, "solvers_rti_daqp", unconv, solver="rti_daqp", solve_time_median_s=0.002,
         solver_unconverged=3, **extra)
    # no steps table: success from the records' counts, no shifted geometric mean
    _job(d, "solvers_osqp", None, solver="rti_osqp", solve_time_median_s=0.003, solver_failures=2,
         solver_unconverged=1, status="failed", error="RuntimeError: boom", **extra)
    path = build([d], d.parent / "out")
    exp = {name: _expected_shgeom(s, 0.2) for name, s in
           (("ipopt", older), ("sqp", fast), ("rti_daqp", unconv))}
    return path.read_text(), exp


def _table(block: str, first: str) -> dict:
    """{first cell: {column: cell}} of the first markdown table in ``block`` whose header starts with ``first``."""
    lines = [ln for ln in block.splitlines() if ln.startswith("|")]
    start = next(i for i, ln in enumerate(lines) if ln.split("|")[1].strip() == first)
    cols = [c.strip() for c in lines[start].strip("|").split("|")]
    rows = {}
    for ln in lines[start + 2:]:
        cells = [c.strip() for c in ln.strip("|").split("|")]
        if len(cells) != len(cols):
            break
        rows[cells[0]] = dict(zip(cols, cells))
    return rows


def test_success_rate_and_shgeom_in_the_solver_tables(qp_report):
    from bench.report import fmt
    md, exp = qp_report
    best = min(exp.values())
    for section, head, key, median in (
            (md.split("## 3. Solver")[1].split("## 4.")[0], "solver", "solver={}", "median solve time (s)"),
            (md.split("## 7. Speed")[1].split("### nominal")[1].split("###")[0], "solver", "{}",
             "solve median (ms)")):
        assert "qpbenchmark" in section or "qpbenchmark" in md.split("## 7. Speed")[1]
        rows = _table(section, head)
        cols = list(next(iter(rows.values())))
        # beside the medians, and every row keeps its status and max formation error
        i = cols.index(median)
        assert cols[i + 1:i + 3] == ["success rate (%)", "solve time shgeom (× best)"]
        assert "status" in cols and "max formation error (m)" in cols
        sqp, rti, ipopt, osqp = (rows[key.format(s)] for s in ("sqp", "rti_daqp", "ipopt", "rti_osqp"))
        assert sqp["success rate (%)"] == "100.0"
        assert rti["success rate (%)"] == "90.0"            # solver_result read where present
        assert ipopt["success rate (%)"] == "80.0"          # solver_ok alone where absent
        assert osqp["success rate (%)"] == "90.0"           # (30 - 2 - 1) / 30 from the record
        assert osqp["solve time shgeom (× best)"] == "—" and osqp["status"] == "failed"
        for name, row in (("sqp", sqp), ("rti_daqp", rti), ("ipopt", ipopt)):
            assert row["solve time shgeom (× best)"] == fmt.sig(exp[name] / best), name
        # the fastest median is not the best shgeom: its unconverged steps count at Ts
        assert sqp["solve time shgeom (× best)"] == "1.00" and rti[median] < sqp[median]
        assert ipopt["max formation error (m)"] == "0.0123"


def test_configuration_studies_are_shown_beside_the_defaults(tmp_path):
    d = tmp_path / "sweep"
    _job(d, "study-thesis_config_scenario-nominal_solver-sqp", study="thesis_config", experiment="thesis",
         scenario="nominal", solver="sqp", formation_err_max_m=0.0251, status="ok")
    _job(d, "study-thesis_config_scenario-disturbance_solver-sqp", study="thesis_config", experiment="thesis",
         scenario="disturbance", solver="sqp", formation_err_max_m=0.5718, status="off", reached_end=False)
    md = build([d]).read_text()
    sec = md.split("## Configurations beside the defaults")[1].split("\n## ")[0]
    assert "mpc=thesis velocity_updater=thesis" in sec and "Transcription" not in sec
    rows = _table(sec, "scenario")
    assert rows["nominal"]["status"] == "ok" and rows["nominal"]["max formation error (m)"] == "0.0251"
    assert rows["disturbance"]["status"] == "off" and rows["disturbance"]["reached end"] == "no"


# ---------------------------------------------------------------- trade-off
def _tradeoff_sweep(d):
    """A 2 x 2 (N, H) lgl map for two solvers on both cases, one failed and one off point, and
    a robustness study of two controllers."""
    grid = {  # (solver, N, H): (nominal error, nominal step median, status)
        ("ipopt", 5, 0.5): (0.020, 0.010, "ok"), ("ipopt", 7, 0.5): (0.015, 0.014, "ok"),
        ("ipopt", 5, 1.0): (0.030, 0.012, "ok"), ("ipopt", 7, 1.0): (0.012, 0.020, "ok"),
        ("rti_daqp", 5, 0.5): (0.025, 0.001, "ok"), ("rti_daqp", 7, 0.5): (0.019, 0.002, "ok"),
        ("rti_daqp", 5, 1.0): (0.600, 0.003, "off"), ("rti_daqp", 7, 1.0): (None, None, "failed"),
    }
    for (solver, N, H), (err, t, status) in grid.items():
        for scenario, k in (("nominal", 1.0), ("disturbance", 5.0)):
            _job(d, f"study-map_n-{N}_h-{H}_{solver}_{scenario}", study="map", experiment="tradeoff",
                 solver=solver, n_points=N, horizon_m=H, scenario=scenario, status=status,
                 formation_err_max_m=None if err is None else err * k, step_time_median_s=t,
                 step_time_max_s=None if t is None else 3 * t, rt_violations=0, solver_unconverged=0,
                 error="solver failed" if status == "failed" else None)
    for name in ("default", "thesis"):
        for mass in (0.8, 1.2):
            for noise in (0.0, 0.01):
                err = 0.01 * mass + (0.03 if name == "thesis" else 0.0) + noise * 3
                _job(d, f"study-robustness_{name}_{mass}_{noise}",
                     study="robustness" if name == "default" else "robustness_thesis", experiment="tradeoff",
                     mpc_name=name, updater_name=name, mass_scale=mass, drag_scale=1.0, position_noise_m=noise,
                     formation_err_max_m=err, first_step_over_bound=None if err <= 0.05 else 40,
                     step_time_median_s=0.01)
    return d


def test_pareto_front_and_distance():
    from bench.report import tradeoff as to

    P = lambda t, e, st="ok": to.Point("s", "lgl", 5, 0.5, "nominal",  # noqa: E731
                                       {"status": st, to.ERR: e, to.TIME: t})
    a, b, c, dom, off = P(1, 0.05), P(2, 0.02), P(4, 0.01), P(3, 0.04), P(0.5, 0.001, "off")
    fr = to.front([a, b, c, dom, off])
    assert fr == [a, b, c]                                  # dominated and off points are not on it
    assert to.distance_to_front(b, fr) == (1.0, 1.0)
    e, t = to.distance_to_front(dom, fr)                    # at t = 3 the front reaches 0.02; 0.04 needs t = 2
    assert e == pytest.approx(2.0) and t == pytest.approx(1.5)


def test_tradeoff_section(tmp_path):
    md = build([_tradeoff_sweep(tmp_path / "sweep")]).read_text()
    sec = md.split("## 9. Trade-off")[1].split("\n## ")[0]
    assert "16 points (12 ok, 2 off, 2 failed)" in sec
    nominal = sec.split("### Pareto-optimal configurations, nominal")[1].split("###")[0]
    rows = _table(nominal, "solver")
    # the front: rti_daqp N=5 H=0.5 (1 ms, 0.025), rti N=7 (2 ms, 0.019), ipopt N=7 H=1.0 (20 ms, 0.012);
    # ipopt N=7 H=0.5 (14 ms, 0.015) too
    fr = [line for line in nominal.splitlines() if line.startswith("| ") and "solver" not in line and "---" not in line]
    assert len(fr) == 4 and rows["rti_daqp"]["status"] == "ok"
    assert "- **rti_daqp** (2 of 4 configurations within the bound): fastest lgl N=5 H=0.5 m: nominal 0.0250 m" in sec
    assert "- **ipopt** (4 of 4 configurations within the bound)" in sec
    assert ("nominal, thesis's choice (lgl, N = 5, H = 0.5 m): ipopt 0.0200 m at 10.0 ms (1.05× the front's "
            "error at its time, 5.00× the front's time at its error); rti_daqp 0.0250 m at 1.00 ms (on the front)") in sec
    assert "figures/tradeoff_pareto.png" in sec and "figures/tradeoff_heat_rti_daqp.png" in sec
    said = sec.split("### What the map says")[1].split("###")[0]
    assert "node spacing H / (N - 1) below 0.167 m meets the bound (4 of 4); at or above it 2 of 4 do." in said
    assert "In the nominal case the thesis's choice is on the front for rti_daqp (of 2)." in said
    assert ("picks rti_daqp lgl N=5 H=0.5 m; with a full NLP solver, ipopt lgl N=5 H=0.5 m." in said)
    assert (tmp_path / "sweep" / "figures" / "tradeoff_heat_ipopt.png").stat().st_size > 0
    rob = sec.split("### Robustness to model mismatch")[1]
    assert "- mpc=thesis: worst 0.0720 m (ok) at mass 1.2, drag 1, noise 10 mm; 2 of 4 runs leave 5 cm" in rob
    assert "- mpc=default: worst 0.0420 m" in rob and "0 of 4 runs leave 5 cm" in rob
    assert re.search(r"\| never\s+\|", rob) and re.search(r"\| 40\s+\|", rob)


def test_no_tradeoff_section_without_its_studies(report):
    assert "Trade-off" not in report[1]
