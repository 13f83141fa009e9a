"""The result contract of bench.records: required keys, atomic writes, reading, collecting."""

from __future__ import annotations

import json
import math
import os
import sys
import warnings
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from bench import records
from bench.records import REQUIRED_KEYS, SCHEMA_VERSION


def make_record(job_dir: str = "solver-ipopt", **kw) -> dict:
    """A valid record with a value of the right type for every required key."""
    rec = {}
    for key, types in REQUIRED_KEYS.items():
        t = types[0]
        rec[key] = {str: "x", int: 1, float: 1.5, bool: True}[t] if t is not bool else True
    rec.update(schema_version=SCHEMA_VERSION, status="ok", error=None, job_dir=job_dir,
               run_id="0123456789abcdef", started_at="2026-01-01T00:00:00+00:00")
    rec.update(kw)
    return rec


def test_required_keys_cover_the_contract():
    for key in ("run_id", "scenario", "solver", "nodes", "n_points", "horizon_m", "offset", "warm_start",
                "velocity_updater", "n_vehicles", "status", "error", "n_steps", "solve_time_mean_s",
                "solve_time_median_s", "solve_time_p95_s", "solve_time_max_s", "rt_violations",
                "solver_failures", "pos_err_max_m", "pos_err_mean_m", "formation_err_max_m",
                "formation_err_mean_m", "min_separation_m", "nlp_variables", "nlp_constraints", "git_sha",
                "version_casadi", "version_numpy", "version_pandas", "version_hydra_core", "version_rerun_sdk",
                "version_python", "hostname", "cpu_model", "cpu_cores", "memory_gb", "schema_version",
                "formulation", "decomposition", "task", "formation_kind", "sample_time_s", "job_dir",
                "started_at", "wall_time_s"):
        assert key in REQUIRED_KEYS, key
    for types in REQUIRED_KEYS.values():
        assert all(t in (str, int, float, bool, type(None)) for t in types)


def test_write_then_read_roundtrip_is_json_safe(tmp_path):
    rec = make_record(solve_time_max_s=float("nan"), pos_err_max_m=np.float64(0.25),
                      nlp_variables=np.int64(140), extra_list=[1.0, float("inf")], extra_nan=np.nan)
    path = records.write_result(tmp_path, rec)
    assert path == tmp_path / records.RESULT_FILE
    text = path.read_text()
    assert "NaN" not in text and "Infinity" not in text
    back = records.read_result(path)
    assert back is not None and records.check_record(back) is None
    assert back["solve_time_max_s"] is None and back["extra_nan"] is None
    assert back["pos_err_max_m"] == 0.25 and isinstance(back["nlp_variables"], int)
    assert json.loads(back["extra_list"]) == [1.0, None]
    assert records.is_complete(tmp_path) and records.is_complete(tmp_path, "0123456789abcdef")
    assert not records.is_complete(tmp_path, "another-run-id")
    assert records.read_result(tmp_path) == back      # a job folder works too


def test_write_result_refuses_a_record_that_breaks_the_contract(tmp_path):
    bad = make_record()
    del bad["solver"]
    with pytest.raises(ValueError, match="solver"):
        records.write_result(tmp_path, bad)
    with pytest.raises(ValueError, match="status"):
        records.write_result(tmp_path, make_record(status="weird"))
    with pytest.raises(ValueError, match="error"):
        records.write_result(tmp_path, make_record(status="failed", error=None))
    with pytest.raises(ValueError, match="n_points"):
        records.write_result(tmp_path, make_record(n_points=True))       # a bool is not a number
    assert not (tmp_path / records.RESULT_FILE).exists()


def test_interrupted_atomic_write_leaves_no_partial_file(tmp_path):
    records.write_result(tmp_path, make_record(run_id="old"))
    before = (tmp_path / records.RESULT_FILE).read_text()

    def half_then_die(p: Path):
        p.write_text(before[: len(before) // 2])
        raise KeyboardInterrupt("killed mid-write")

    with pytest.raises(KeyboardInterrupt):
        records.atomic_write(tmp_path / records.RESULT_FILE, half_then_die)
    assert (tmp_path / records.RESULT_FILE).read_text() == before       # old record intact
    assert [p.name for p in tmp_path.iterdir()] == [records.RESULT_FILE]  # no temp file left

    fresh = tmp_path / "fresh"
    with pytest.raises(KeyboardInterrupt):
        records.atomic_write(fresh / records.RESULT_FILE, half_then_die)
    assert not (fresh / records.RESULT_FILE).exists() and list(fresh.iterdir()) == []


def test_a_temp_file_left_by_a_killed_writer_is_not_a_result(tmp_path):
    job = tmp_path / "job-a"
    job.mkdir()
    (job / f".{records.RESULT_FILE}.abc.tmp").write_text('{"schema_version": 1, "run_')
    assert not records.is_complete(job)
    assert records.collect(tmp_path).empty


def test_read_result_warns_and_returns_none_for_truncated_foreign_invalid(tmp_path):
    good = json.dumps(make_record())
    cases = {
        "truncated": good[: len(good) // 3],
        "foreign": json.dumps({"loss": 0.1, "epoch": 3}),
        "old_schema": json.dumps(make_record(schema_version=SCHEMA_VERSION + 99)),
        "wrong_type": json.dumps(make_record(n_steps="many")),
        "not_an_object": json.dumps([1, 2, 3]),
    }
    for name, text in cases.items():
        p = tmp_path / name / records.RESULT_FILE
        p.parent.mkdir()
        p.write_text(text)
        with pytest.warns(UserWarning, match=name if name == "truncated" else "result"):
            assert records.read_result(p) is None, name
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert records.read_result(tmp_path / "missing" / records.RESULT_FILE) is None


def test_collect_skips_foreign_files_and_write_summary_rebuilds_from_disk(tmp_path):
    for name, status in (("b-job", "failed"), ("a-job", "ok"), ("c-job", "off")):
        records.write_result(tmp_path / name, make_record(name, status=status,
                                                          error="boom" if status == "failed" else None))
    (tmp_path / "foreign").mkdir()
    (tmp_path / "foreign" / records.RESULT_FILE).write_text(json.dumps({"hello": "world"}))
    (tmp_path / "broken").mkdir()
    (tmp_path / "broken" / records.RESULT_FILE).write_text("{")
    (tmp_path / "notes.txt").write_text("not a job")
    with pytest.warns(UserWarning):
        df = records.collect(tmp_path)
    assert list(df.job_dir) == ["a-job", "b-job", "c-job"]
    assert list(df.columns[: len(REQUIRED_KEYS)]) == list(REQUIRED_KEYS)

    out = records.write_summary(tmp_path)
    assert len(out) == 3
    pq = pd.read_parquet(tmp_path / records.SUMMARY_PARQUET)
    csv = pd.read_csv(tmp_path / records.SUMMARY_CSV)
    assert list(pq.job_dir) == list(csv.job_dir) == ["a-job", "b-job", "c-job"]
    assert list(pq.status) == ["ok", "failed", "off"]

    # the summary follows the folders, not memory: remove one job and rebuild
    (tmp_path / "c-job" / records.RESULT_FILE).unlink()
    assert list(records.write_summary(tmp_path).job_dir) == ["a-job", "b-job"]


def test_empty_sweep_summary_has_the_required_columns(tmp_path):
    df = records.write_summary(tmp_path)
    assert df.empty and list(df.columns) == list(REQUIRED_KEYS)
    assert pd.read_parquet(tmp_path / records.SUMMARY_PARQUET).empty


def test_is_complete_can_treat_failed_records_as_not_done(tmp_path):
    records.write_result(tmp_path, make_record(status="failed", error="RuntimeError: boom"))
    assert records.is_complete(tmp_path)
    assert not records.is_complete(tmp_path, accept_failed=False)


def test_json_safe_and_hash():
    assert records.json_safe(np.float32(2.5)) == 2.5 and records.json_safe(np.bool_(True)) is True
    assert records.json_safe(float("-inf")) is None and records.json_safe(np.array(3)) == 3
    assert records.json_safe({"a": (1, 2)}) == '{"a": [1, 2]}'
    assert records.config_hash({"a": 1, "b": [1, 2]}) == records.config_hash({"b": [1, 2], "a": 1})
    assert records.config_hash({"a": 1}) != records.config_hash({"a": 2})


def test_provenance_has_the_machine_and_versions():
    p = records.provenance()
    assert p["version_python"].count(".") == 2 and p["hostname"]
    assert p["version_numpy"] == np.__version__ and p["version_pandas"] == pd.__version__
    assert p["cpu_cores"] == os.cpu_count()
    assert p["memory_gb"] is None or (isinstance(p["memory_gb"], float) and p["memory_gb"] > 0)
    assert p["git_sha"] is None or len(p["git_sha"]) == 40
    assert not any(isinstance(v, float) and math.isnan(v) for v in p.values())


# --------------------------------------------------------------------------- code hash


def _hash_of_copy(monkeypatch, pkg: Path) -> str:
    """records.code_hash() as computed for a hoverform package whose files are in ``pkg``."""
    import types

    fake = types.ModuleType("hoverform")
    fake.__file__ = str(pkg / "__init__.py")
    monkeypatch.setitem(sys.modules, "hoverform", fake)
    try:
        return records.code_hash.__wrapped__()      # uncached: the source as it is now
    finally:
        monkeypatch.undo()


def test_code_hash_follows_the_source_not_its_location(tmp_path, monkeypatch):
    import shutil

    import hoverform

    src = Path(hoverform.__file__).resolve().parent
    here = records.code_hash()
    assert len(here) == 16 and int(here, 16) >= 0 and records.code_hash() == here
    a = tmp_path / "a" / "hoverform"
    shutil.copytree(src, a, ignore=shutil.ignore_patterns("__pycache__"))
    assert _hash_of_copy(monkeypatch, a) == here                 # same files, another place
    (a / "__pycache__").mkdir(exist_ok=True)
    (a / "__pycache__" / "junk.cpython-311.pyc").write_bytes(b"\0compiled")
    (a / "notes.txt").write_text("not source")
    assert _hash_of_copy(monkeypatch, a) == here                 # only *.py counts
    with (a / "metrics.py").open("a") as f:
        f.write("# a comment: still another source\n")
    edited = _hash_of_copy(monkeypatch, a)
    assert edited != here
    (a / "solvers" / "ipopt.py").rename(a / "solvers" / "ipopt2.py")
    assert _hash_of_copy(monkeypatch, a) not in (here, edited)   # a renamed file counts too


def test_resume_state_reruns_records_of_other_code(tmp_path):
    now = "aaaaaaaaaaaaaaaa"
    cases = {"same": make_record(code_hash=now), "other": make_record(code_hash="bbbbbbbbbbbbbbbb"),
             "older_schema": make_record()}                          # from before code hashes
    for name, record in cases.items():
        records.write_result(tmp_path / name, record)
    rid = "0123456789abcdef"
    assert records.resume_state(tmp_path / "same", rid, code=now) == "complete"
    assert records.resume_state(tmp_path / "other", rid, code=now) == "stale"
    assert records.resume_state(tmp_path / "older_schema", rid, code=now) == "stale"
    assert records.resume_state(tmp_path / "other", "another-run-id", code=now) == "changed"
    assert records.resume_state(tmp_path / "nothing", rid, code=now) == "missing"
    for name in cases:                                              # code=None: reuse=stale keeps them
        assert records.is_complete(tmp_path / name, rid) and records.resume_state(tmp_path / name, rid) == "complete"
    assert not records.is_complete(tmp_path / "other", rid, code=now)
    with pytest.raises(ValueError, match="code_hash"):
        records.write_result(tmp_path / "bad", make_record(code_hash=7))


def test_summary_marks_records_of_other_code(tmp_path):
    stamps = iter(f"2026-01-01T00:00:0{i}+00:00" for i in range(9))
    for name, code in (("a", "c1"), ("b", "c1"), ("c", "c2"), ("d", None)):
        rec = make_record(name, started_at=next(stamps))
        if code:
            rec["code_hash"] = code
        records.write_result(tmp_path / name, rec)
    df = records.write_summary(tmp_path)
    assert dict(zip(df.job_dir, df.code_stale)) == {"a": False, "b": False, "c": True, "d": True}
    csv = pd.read_csv(tmp_path / records.SUMMARY_CSV)
    pq = pd.read_parquet(tmp_path / records.SUMMARY_PARQUET)
    assert list(csv.code_stale) == list(pq.code_stale) == [False, False, True, True]
    # a tie: the newest record's code is the reference
    records.write_result(tmp_path / "e", make_record("e", code_hash="c2", started_at=next(stamps)))
    df = records.write_summary(tmp_path)
    assert dict(zip(df.job_dir, df.code_stale)) == {"a": True, "b": True, "c": False, "d": True, "e": False}
    (tmp_path / "c" / records.RESULT_FILE).unlink()
    (tmp_path / "e" / records.RESULT_FILE).unlink()
    (tmp_path / "d" / records.RESULT_FILE).unlink()
    assert not records.write_summary(tmp_path).code_stale.any()       # one code: nothing marked
