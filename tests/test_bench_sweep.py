"""Sweeps end to end: job folders, failing jobs, task=size, resume after a kill, progress."""

from __future__ import annotations

import io
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import pandas as pd
import pytest

from bench import app, records
from bench import config as bench_config
from bench.progress import Fanout, Progress

ROOT = Path(__file__).resolve().parent.parent

MINI = """\
# @package _global_
max_steps: 3
experiment:
  name: mini
  studies:
    broken:                      # passes validation; IPOPT rejects the option when the run builds it
      solver: ipopt
      +solver.options.ipopt.bogus_option: 1
    fine:
      solver: ipopt
      mpc.n_points: 3,4
    size:
      task: size
      formation.kind: line
      formation.size: 1,2
      mpc.formulation: spatial,time
"""


def run_main(argv) -> int:
    with pytest.raises(SystemExit) as ex:
        app.main(argv)
    return ex.value.code


def read(job_dir: Path) -> dict:
    rec = records.read_result(job_dir)
    assert rec is not None, job_dir
    return rec


@pytest.fixture(scope="module")
def mini_sweep(tmp_path_factory):
    conf = tmp_path_factory.mktemp("conf")
    (conf / "experiment").mkdir()
    (conf / "experiment" / "mini.yaml").write_text(MINI)
    sweep = tmp_path_factory.mktemp("sweep") / "mini"
    code = run_main(["-cd", str(conf), "+experiment=mini", f"hydra.sweep.dir={sweep}"])
    return code, sweep


def test_a_failing_job_is_recorded_and_the_sweep_goes_on(mini_sweep):
    code, sweep = mini_sweep
    assert code == 0
    names = sorted(p.name for p in sweep.iterdir() if p.is_dir())
    assert names == ["study-broken_solver-ipopt_solver.options.ipopt.bogus_option-1",
                     "study-fine_mpc.n_points-3", "study-fine_mpc.n_points-4",
                     "study-size_formation.size-1_mpc.formulation-spatial",
                     "study-size_formation.size-1_mpc.formulation-time",
                     "study-size_formation.size-2_mpc.formulation-spatial",
                     "study-size_formation.size-2_mpc.formulation-time"]
    broken = sweep / names[0]
    rec = read(broken)
    assert rec["status"] == "failed" and rec["study"] == "broken" and rec["experiment"] == "mini"
    assert rec["error"].startswith("RuntimeError:") and "bogus_option" in rec["error"]
    assert "\n" not in rec["error"]
    assert "Traceback" in (broken / records.TRACEBACK_FILE).read_text()
    assert all(rec[k] is None for k in records.FIGURE_KEYS)

    for name in names[1:3]:
        rec = read(sweep / name)
        assert rec["n_steps"] == 3 and "bogus" not in str(rec["error"])
        assert rec["n_points"] == int(name[-1]) and rec["solver"] == "ipopt"
        steps = pd.read_parquet(sweep / name / records.STEPS_FILE)
        assert len(steps) == 3 * rec["n_vehicles"] and {"step", "craft", "solve_time"} <= set(steps.columns)
        assert (sweep / name / records.RRD_FILE).stat().st_size > 0
        assert (sweep / name / records.CONFIG_FILE).is_file() and (sweep / name / ".hydra").is_dir()

    summary = pd.read_parquet(sweep / records.SUMMARY_PARQUET)
    assert sorted(summary.job_dir) == names
    assert len(pd.read_csv(sweep / records.SUMMARY_CSV)) == len(names)
    assert (sweep / records.MULTIRUN_FILE).is_file()


def test_records_hold_every_required_key_with_its_type(mini_sweep):
    _, sweep = mini_sweep
    for path in sweep.glob(f"*/{records.RESULT_FILE}"):
        rec = json.loads(path.read_text())
        assert records.check_record(rec) is None, path
        for key, types in records.REQUIRED_KEYS.items():
            assert isinstance(rec[key], types) and not (isinstance(rec[key], bool) and bool not in types), key
        assert rec["job_dir"] == path.parent.name and rec["wall_time_s"] > 0
        assert rec["schema_version"] == records.SCHEMA_VERSION and len(rec["run_id"]) == 16


def test_resolved_config_yaml_is_the_jobs_config(mini_sweep):
    _, sweep = mini_sweep
    from omegaconf import OmegaConf

    cfg = OmegaConf.load(sweep / "study-fine_mpc.n_points-4" / records.CONFIG_FILE)
    assert cfg.mpc.n_points == 4 and cfg.max_steps == 3 and cfg.study == "fine" and "hydra" not in cfg
    rc, bench = bench_config.translate(OmegaConf.to_container(cfg))
    assert bench_config.run_id(rc, bench) == read(sweep / "study-fine_mpc.n_points-4")["run_id"]


def test_task_size_writes_nlp_sizes_without_a_closed_loop(mini_sweep):
    _, sweep = mini_sweep
    spatial = read(sweep / "study-size_formation.size-2_mpc.formulation-spatial")
    time_ = read(sweep / "study-size_formation.size-2_mpc.formulation-time")
    for rec in (spatial, time_):
        assert rec["status"] == "ok" and rec["task"] == "size" and rec["n_steps"] == 0
        assert rec["n_vehicles"] == 3 and rec["formation_kind"] == "line"
        for k in ("nlp_variables", "nlp_constraints", "nlp_nonzeros", "nlp_bounds", "n_dynamic_eqs",
                  "n_initial_conditions"):
            assert isinstance(rec[k], int) and rec[k] > 0, k
        assert not (sweep / rec["job_dir"] / records.STEPS_FILE).exists()
    n, m = spatial["n_points"], spatial["n_vehicles"]
    assert spatial["n_dynamic_eqs"] == 5 * m * (n - 1) and time_["n_dynamic_eqs"] == 6 * m * n  # node 0 collocated in time only
    assert spatial["formulation"] == "spatial" and time_["formulation"] == "time"


def test_resume_skips_complete_jobs_reruns_changed_ones_and_redo(tmp_path, capsys):
    sweep = tmp_path / "s"
    base = ["solver=ipopt", "max_steps=2", "log_rerun=false", f"hydra.sweep.dir={sweep}"]
    assert run_main(base) == 0
    job = sweep / "solver-ipopt"
    first = read(job)
    mtime = (job / records.RESULT_FILE).stat().st_mtime_ns
    capsys.readouterr()

    assert run_main(base) == 0
    assert "skipped" in capsys.readouterr().out
    assert (job / records.RESULT_FILE).stat().st_mtime_ns == mtime

    assert run_main(base + ["redo=true"]) == 0
    assert (job / records.RESULT_FILE).stat().st_mtime_ns != mtime
    assert read(job)["run_id"] == first["run_id"]          # redo is not part of the run's identity

    assert run_main([o if o != "max_steps=2" else "max_steps=1" for o in base]) == 0
    changed = read(job)
    assert changed["run_id"] != first["run_id"] and changed["max_steps"] == 1 and changed["n_steps"] == 1


def test_a_sweep_rerun_after_a_library_change_reruns_its_jobs_unless_reuse_stale(tmp_path, capsys, monkeypatch):
    """A library change, as resume sees it: the installed hoverform source hashes
    to another code_hash (records.code_hash is what resume compares; the test
    records.test_code_hash_follows_the_source_not_its_location shows a real edit
    changes it)."""
    sweep = tmp_path / "s"
    base = ["solver=ipopt", "mpc.n_points=3,4", "max_steps=2", "log_rerun=false", f"hydra.sweep.dir={sweep}"]
    assert run_main(base) == 0
    jobs = [sweep / "mpc.n_points-3", sweep / "mpc.n_points-4"]
    first = [read(j) for j in jobs]
    assert {r["code_hash"] for r in first} == {records.code_hash()}
    mtimes = [(j / records.RESULT_FILE).stat().st_mtime_ns for j in jobs]
    capsys.readouterr()

    monkeypatch.setattr(records, "code_hash", lambda: "c0de0000c0de0000")      # the library changed
    assert run_main(base) == 0
    out = capsys.readouterr().out
    assert "(2 from other hoverform code (now c0de0000c0de0000), run again)" in out
    assert out.count(f"record from other hoverform code ({first[0]['code_hash']}, now c0de0000c0de0000)") == 2
    for j, old, mtime in zip(jobs, first, mtimes):
        rerun = read(j)
        assert rerun["code_hash"] == "c0de0000c0de0000" and rerun["run_id"] == old["run_id"]
        assert (j / records.RESULT_FILE).stat().st_mtime_ns != mtime
    assert not pd.read_csv(sweep / records.SUMMARY_CSV).code_stale.any()

    monkeypatch.setattr(records, "code_hash", lambda: "c0de1111c0de1111")      # changed again
    mtimes = [(j / records.RESULT_FILE).stat().st_mtime_ns for j in jobs]
    assert run_main(base + ["reuse=stale"]) == 0
    out = capsys.readouterr().out
    assert "(2 already complete)" in out and out.count("skipped (reuse=stale: its code c0de0000c0de0000") == 2
    assert [(j / records.RESULT_FILE).stat().st_mtime_ns for j in jobs] == mtimes
    assert {read(j)["code_hash"] for j in jobs} == {"c0de0000c0de0000"}       # kept as they were

    # one job lost its record: it runs with the code of now, the other is kept and marked
    (jobs[1] / records.RESULT_FILE).unlink()
    assert run_main(base + ["reuse=stale"]) == 0
    assert read(jobs[1])["code_hash"] == "c0de1111c0de1111"
    summary = pd.read_csv(sweep / records.SUMMARY_CSV).set_index("job_dir")
    assert summary.code_stale.to_dict() == {"mpc.n_points-3": True, "mpc.n_points-4": False}
    capsys.readouterr()

    assert run_main(base + ["reuse=never"]) == 2
    assert "reuse" in capsys.readouterr().err


def test_a_killed_sweep_resumes_without_losing_or_redoing_finished_jobs(tmp_path):
    sweep = tmp_path / "killed"
    cmd = [sys.executable, "-m", "bench", "solver=ipopt", "mpc.n_points=3,4,5", "max_steps=25",
           "log_rerun=false", f"hydra.sweep.dir={sweep}"]
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        deadline = time.monotonic() + 120
        while not list(sweep.glob(f"*/{records.RESULT_FILE}")):
            assert proc.poll() is None, proc.stdout.read()
            assert time.monotonic() < deadline, "no job finished in time"
            time.sleep(0.01)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            os.kill(proc.pid, signal.SIGKILL)
            proc.wait()
        proc.stdout.close()
    assert proc.returncode == -signal.SIGKILL
    done = {p.parent.name: (p.stat().st_mtime_ns, json.loads(p.read_text())["run_id"])
            for p in sweep.glob(f"*/{records.RESULT_FILE}")}
    assert 1 <= len(done) < 3, done

    again = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert again.returncode == 0, again.stdout + again.stderr
    for name, (mtime, rid) in done.items():
        p = sweep / name / records.RESULT_FILE
        assert p.stat().st_mtime_ns == mtime and json.loads(p.read_text())["run_id"] == rid
    skipped = [line for line in again.stdout.splitlines() if line.endswith(", skipped")]
    assert len(skipped) == len(done) and all(any(f"mpc.n_points={n[-1]} " in line for line in skipped)
                                             for n in done)
    summary = pd.read_parquet(sweep / records.SUMMARY_PARQUET)
    assert sorted(summary.job_dir) == sorted(["mpc.n_points-3", "mpc.n_points-4", "mpc.n_points-5"])
    assert all(records.is_complete(sweep / n) for n in summary.job_dir)
    assert "[job 3/3]" in again.stdout


def _step(k: int):
    return SimpleNamespace(t=0.2 * k, s_c=0.1 * k, solve_time=0.01, mode="track")


class _Tty(io.StringIO):
    def isatty(self):
        return True


def test_progress_rewrites_one_line_on_a_tty_and_prints_plain_lines_otherwise():
    tty = _Tty()
    p = Progress("[job 2/8] solver=sqp", tty, refresh_s=0.0, max_steps=5)
    p.on_start({"s_end": 10.0})
    for k in range(5):
        p.on_step(_step(k))
    p.on_end(SimpleNamespace(summary={"status": "ok"}), None)
    text = tty.getvalue()
    assert text.count("\n") == 1 and text.endswith("\n") and text.count("\r") == 7
    assert "[job 2/8] solver=sqp" in text and "step 5/5" in text and "/10.00m" in text and "ok: 5 steps" in text

    log = io.StringIO()
    p = Progress("[job 1/1]", log, tty=False, interval_s=3600)
    p.on_start({})
    for k in range(100):
        p.on_step(_step(k))
    p.on_end(None, RuntimeError("solver exploded\nsecond line"))
    lines = log.getvalue().splitlines()
    assert len(lines) == 3 and "\r" not in log.getvalue()
    assert lines[-1] == lines[-1].strip() and "failed after 100 steps" in lines[-1]
    assert "RuntimeError: solver exploded second line" in lines[-1]


def test_fanout_reaches_every_observer_on_end():
    seen = []

    class Obs:
        def __init__(self, name, fail=False):
            self.name, self.fail = name, fail

        def on_start(self, info):
            seen.append((self.name, "start"))

        def on_step(self, data):
            seen.append((self.name, "step"))

        def on_end(self, result, error):
            seen.append((self.name, "end"))
            if self.fail:
                raise OSError("disk full")

    fan = Fanout(Obs("a", fail=True), None, Obs("b"))
    fan.on_start({})
    fan.on_step(None)
    with pytest.raises(OSError):
        fan.on_end(None, None)
    assert seen == [("a", "start"), ("b", "start"), ("a", "step"), ("b", "step"), ("a", "end"), ("b", "end")]


def test_hydras_own_commands_go_to_hydra_and_run_nothing(tmp_path, capsys, monkeypatch):
    """--cfg prints the composed job config through hydra.main; no sweep folder is made."""
    import sys

    monkeypatch.setattr(sys, "argv", ["bench"])
    monkeypatch.chdir(tmp_path)
    app.main(["--cfg", "job", "solver=sqp", "mpc.n_points=5", f"hydra.sweep.dir={tmp_path / 'sweep'}"])
    out = capsys.readouterr().out
    assert "n_points: 5" in out and "name: sqp" in out
    assert not (tmp_path / "sweep").exists() and not (tmp_path / "results").exists()
    assert run_main(["--bogus"]) == 2          # not a Hydra flag: argparse's one-line usage error
