"""MLflow tracking (bench/mlflow.py): the Hydra callback, the importer, a real store.

Every test writes to a real MLflow store (SQLite in a temp dir) and reads it back
with MlflowClient.search_runs. Skipped when MLflow is not installed (extra ``mlflow``)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

mlflow = pytest.importorskip("mlflow")

from mlflow import MlflowClient  # noqa: E402

from bench import app, records  # noqa: E402
from bench import mlflow as bml  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
ARTIFACTS = {records.CONFIG_FILE, records.RESULT_FILE, records.STEPS_FILE, records.RRD_FILE}


def run_main(argv) -> int:
    with pytest.raises(SystemExit) as ex:
        app.main(argv)
    return ex.value.code


@pytest.fixture(scope="module")
def store(tmp_path_factory) -> str:
    """One SQLite store for the module (a new database takes a few seconds to migrate)."""
    uri = f"sqlite:///{tmp_path_factory.mktemp('store') / 'mlflow.db'}"
    bml.Store(uri).check()
    return uri


def sweep_runs(uri: str, sweep: Path, experiment: str = bml.DEFAULT_EXPERIMENT) -> list:
    client = MlflowClient(uri)
    exp = client.get_experiment_by_name(experiment)
    if exp is None:
        return []
    return list(client.search_runs([exp.experiment_id],
                                   filter_string=f"tags.`{bml.TAG_SWEEP_KEY}` = '{bml.sweep_key(sweep)}'"))


def split(runs):
    parents = [r for r in runs if r.data.tags.get(bml.TAG_KIND) == "sweep"]
    children = sorted((r for r in runs if r.data.tags.get(bml.TAG_KIND) == "job"), key=lambda r: r.info.run_name)
    return parents, children


@pytest.fixture(scope="module")
def sweep(store, tmp_path_factory) -> Path:
    """``python -m bench solver=ipopt,sqp hydra/callbacks=mlflow`` (in process, basic launcher)."""
    sweep = tmp_path_factory.mktemp("sweep") / "s"
    assert run_main(["solver=ipopt,sqp", "max_steps=3", "hydra/callbacks=mlflow",
                     f"mlflow.tracking_uri={store}", f"hydra.sweep.dir={sweep}"]) == 0
    return sweep


def test_a_sweep_is_a_parent_run_with_one_finished_child_per_job(store, sweep):
    parents, children = split(sweep_runs(store, sweep))
    assert len(parents) == 1 and len(children) == 2
    parent = parents[0]
    assert parent.info.status == "FINISHED" and parent.info.run_name == "s"
    assert parent.data.tags["overrides"] == "solver=ipopt,sqp max_steps=3"     # mlflow.* overrides left out
    assert [c.info.run_name for c in children] == ["solver-ipopt", "solver-sqp"]
    for c in children:
        rec = records.read_result(sweep / c.info.run_name)
        assert c.info.status == "FINISHED"
        assert c.data.tags[bml.TAG_PARENT] == parent.info.run_id
        assert c.data.tags["status"] == rec["status"] == "ok"
        assert c.data.tags["git_sha"] == rec["git_sha"] and rec["git_sha"]
        assert c.data.tags["overrides"] == f"solver={rec['solver']} max_steps=3"
        assert c.data.tags[bml.TAG_RUN_ID] == rec["run_id"]
        assert c.data.tags[bml.TAG_STARTED] == rec["started_at"]
        assert "study" not in c.data.tags and "experiment" not in c.data.tags      # null outside experiments


def test_params_are_the_resolved_config_flattened_to_dotted_keys(store, sweep):
    from omegaconf import OmegaConf

    _, children = split(sweep_runs(store, sweep))
    for c in children:
        cfg = OmegaConf.to_container(OmegaConf.load(sweep / c.info.run_name / records.CONFIG_FILE))
        cfg.pop("mlflow")
        flat = bml.flatten(cfg)
        assert set(c.data.params) == set(flat) and len(flat) > 50
        assert c.data.params["mpc.n_points"] == "7" and c.data.params["max_steps"] == "3"
        assert c.data.params["solver.name"] == c.info.run_name.removeprefix("solver-")
        assert json.loads(c.data.params["velocity_updater.K1"]) == cfg["velocity_updater"]["K1"]
        assert c.data.params["solver.time_cap"] == "null" and c.data.params["log_rerun"] == "true"


def test_metrics_are_every_numeric_figure_and_per_step_histories(store, sweep):
    import pandas as pd

    client = MlflowClient(store)
    _, children = split(sweep_runs(store, sweep))
    for c in children:
        job = sweep / c.info.run_name
        rec = json.loads((job / records.RESULT_FILE).read_text())
        numeric = {k: v for k, v in rec.items()
                   if isinstance(v, (int, float)) and not isinstance(v, bool) and k != "schema_version"}
        figures = {k: v for k, v in c.data.metrics.items() if not k.startswith("step/")}
        assert figures == pytest.approx(numeric) and "formation_err_max_m" in figures
        steps = pd.read_parquet(job / records.STEPS_FILE)
        for name, column in (("step/solve_time_s", "solve_time"), ("step/step_time_s", "t_step")):
            hist = sorted((m.step, m.value) for m in client.get_metric_history(c.info.run_id, name))
            per_step = steps[steps.craft == 0].sort_values("step")
            assert hist == list(zip(per_step.step, per_step[column]))
        form = sorted((m.step, m.value) for m in client.get_metric_history(c.info.run_id, "step/formation_err_m"))
        assert [s for s, _ in form] == [0, 1, 2]
        assert max(v for _, v in form) == pytest.approx(rec["formation_err_max_m"])
        assert {a.path for a in client.list_artifacts(c.info.run_id)} == ARTIFACTS


def test_importing_a_sweep_twice_creates_its_runs_once(store, sweep, capsys):
    logged = len(sweep_runs(store, sweep))
    assert bml.main([str(sweep), "--tracking-uri", store]) == 0            # the callback logged it already
    assert "0 new, 2 already in the store" in capsys.readouterr().out
    assert len(sweep_runs(store, sweep)) == logged == 3

    for attempt in range(2):                                               # into another experiment: from files
        assert bml.main([str(sweep), "--tracking-uri", store, "--experiment-name", "imported"]) == 0
        out = capsys.readouterr().out
        assert ("2 new, 0 already" if attempt == 0 else "0 new, 2 already") in out, out
    parents, children = split(sweep_runs(store, sweep, "imported"))
    assert len(parents) == 1 and len(children) == 2
    assert all(c.info.status == "FINISHED" and c.data.tags[bml.TAG_PARENT] == parents[0].info.run_id
               for c in children)
    logged_children = split(sweep_runs(store, sweep))[1]
    for a, b in zip(logged_children, children):        # the import holds what the callback logged
        assert a.data.params == b.data.params and a.data.metrics == b.data.metrics
        assert {k: a.data.tags.get(k) for k in ("status", "git_sha", "overrides", bml.TAG_KEY)} == \
               {k: b.data.tags.get(k) for k in ("status", "git_sha", "overrides", bml.TAG_KEY)}


def test_a_failed_job_is_a_failed_run_and_study_is_tagged(store, tmp_path):
    sweep = tmp_path / "broken"
    assert run_main(["solver=ipopt", "+solver.options.ipopt.bogus_option=1", "max_steps=2", "study=demo",
                     "hydra/callbacks=mlflow", f"mlflow.tracking_uri={store}", f"hydra.sweep.dir={sweep}"]) == 0
    _, children = split(sweep_runs(store, sweep))
    assert len(children) == 1
    c = children[0]
    rec = records.read_result(sweep / c.info.run_name)
    assert rec["status"] == "failed"
    assert c.info.status == "FAILED" and c.data.tags["status"] == "failed"
    assert c.data.tags["error"] == rec["error"] and "bogus_option" in rec["error"]
    assert c.data.tags["study"] == "demo"
    paths = {a.path for a in MlflowClient(store).list_artifacts(c.info.run_id)}
    assert {records.RESULT_FILE, records.CONFIG_FILE, records.TRACEBACK_FILE} <= paths


def test_a_job_killed_mid_way_never_shows_finished_and_resume_marks_it_killed(store, tmp_path, monkeypatch):
    sweep = tmp_path / "killed"
    argv = ["solver=ipopt", "max_steps=2", "log_rerun=false", "hydra/callbacks=mlflow",
            f"mlflow.tracking_uri={store}", f"hydra.sweep.dir={sweep}"]

    def killed(cfg):           # dies mid-job: Ctrl-C, past every except Exception
        raise KeyboardInterrupt

    with monkeypatch.context() as m:
        m.setattr(app, "job", killed)
        assert run_main(argv) == 130
    parents, children = split(sweep_runs(store, sweep))
    assert [r.info.status for r in parents + children] == ["RUNNING", "RUNNING"]
    assert children[0].data.tags["status"] == "running"

    assert bml.main([str(sweep), "--tracking-uri", store]) == 0            # no record: the import kills it
    assert [r.info.status for r in split(sweep_runs(store, sweep))[1]] == ["KILLED"]

    assert run_main(argv) == 0                                             # resume: a new attempt
    parents2, children = split(sweep_runs(store, sweep))
    assert [p.info.run_id for p in parents2] == [parents[0].info.run_id]   # the same parent, ended now
    assert parents2[0].info.status == "FINISHED"
    assert sorted(c.info.status for c in children) == ["FINISHED", "KILLED"]
    assert bml.main([str(sweep), "--tracking-uri", store]) == 0
    assert len(sweep_runs(store, sweep)) == 3


def test_joblib_workers_log_to_one_sqlite_store_at_once(store, tmp_path):
    sweep = tmp_path / "joblib"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    env.pop(bml.ENV_URI, None)
    proc = subprocess.run(
        [sys.executable, "-m", "bench", "solver=ipopt,sqp", "max_steps=3", "log_rerun=false",
         "hydra/callbacks=mlflow", "hydra/launcher=joblib", "hydra.launcher.n_jobs=2",
         f"hydra.sweep.dir={sweep}"],
        cwd=ROOT, env={**env, bml.ENV_URI: store}, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "bench.mlflow: warning" not in proc.stderr, proc.stderr[-2000:]
    parents, children = split(sweep_runs(store, sweep))
    assert len(parents) == 1 and parents[0].info.status == "FINISHED"
    assert [c.info.status for c in children] == ["FINISHED", "FINISHED"]
    assert {c.data.tags[bml.TAG_PARENT] for c in children} == {parents[0].info.run_id}
    pids = {records.read_result(sweep / c.info.run_name)["run_id"] for c in children}
    assert len(pids) == 2


def test_long_param_values_are_cut_to_mlflows_limit(store, tmp_path):
    limit = bml._limits()[0]
    config = {"short": 1, "nested": {"long": "x" * (limit * 2), "list": list(range(limit))}, "hydra": {"a": 1}}
    params, cut = bml.params_of(config)
    assert set(params) == {"short", "nested.long", "nested.list"} and sorted(cut) == ["nested.list", "nested.long"]
    assert all(len(v) <= limit for v in params.values()) and params["short"] == "1"
    assert params["nested.long"].endswith(f"({limit * 2} chars, sha {bml._hash('x' * limit * 2)})")
    s = bml.Store(store)
    exp = s.experiment_id("limits")
    job = tmp_path / "job"
    job.mkdir()
    run_id = bml.create_job_run(s, exp, job, "rid", config, None, None)
    run = MlflowClient(store).get_run(run_id)
    assert run.data.params == params and run.info.status == "RUNNING"
    assert set(run.data.tags[bml.TAG_TRUNCATED].split(",")) == {"nested.long", "nested.list"}


def test_tracking_uri_precedence_and_embedded_default(monkeypatch, tmp_path):
    monkeypatch.chdir(tmp_path)
    monkeypatch.delenv(bml.ENV_URI, raising=False)
    assert bml.tracking_uri() == f"sqlite:///{tmp_path / 'results' / 'mlflow.db'}"
    assert bml.artifact_root(bml.tracking_uri()) == tmp_path / "results" / "mlartifacts"
    monkeypatch.setenv(bml.ENV_URI, "http://127.0.0.1:5000")
    assert bml.tracking_uri() == "http://127.0.0.1:5000" and bml.artifact_root("http://127.0.0.1:5000") is None
    assert bml.tracking_uri("sqlite:///x.db") == f"sqlite:///{tmp_path / 'x.db'}"


def test_a_store_that_cannot_be_opened_stops_the_sweep_before_any_job(tmp_path, capsys):
    sweep = tmp_path / "never"
    code = run_main(["solver=ipopt", "max_steps=2", "hydra/callbacks=mlflow", "mlflow.tracking_uri=bogus://nowhere",
                     f"hydra.sweep.dir={sweep}"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and err[0].startswith("bench: error: hydra/callbacks=mlflow:")
    assert "bogus://nowhere" in err[0] and not sweep.exists()
    assert bml.main([str(tmp_path / "missing")]) == 2


def test_writes_that_find_the_database_locked_are_retried_and_other_errors_are_not(monkeypatch):
    calls = []

    def locked_twice():
        calls.append(1)
        if len(calls) < 3:
            raise RuntimeError("(sqlite3.OperationalError) database is locked")
        return "written"

    def broken():
        calls.append(1)
        raise ValueError("INVALID_PARAMETER_VALUE")

    monkeypatch.setattr(bml.time, "sleep", lambda s: None)
    assert bml._retry(locked_twice) == "written" and len(calls) == 3
    calls.clear()
    with pytest.raises(ValueError):
        bml._retry(broken)
    assert len(calls) == 1
