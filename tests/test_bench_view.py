"""bench.view on a tiny real sweep: one merged recording, a subtree and a name per
selected run, one blueprint, filters, one-line errors."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from rerun.chunk import RrdReader

from bench import app, records, rerun_log
from bench.view import main

ROOT = Path(__file__).resolve().parent.parent
JOBS = {"solver-ipopt_mpc.n_points-3", "solver-sqp_mpc.n_points-3",
        "solver-ipopt_mpc.n_points-4", "solver-sqp_mpc.n_points-4"}


@pytest.fixture(scope="module")
def sweep(tmp_path_factory):
    d = tmp_path_factory.mktemp("view") / "sweep"
    with pytest.raises(SystemExit) as ex:
        app.main(["solver=ipopt,sqp", "mpc.n_points=3,4", "max_steps=3", f"hydra.sweep.dir={d}"])
    assert ex.value.code == 0
    assert {p.name for p in d.iterdir() if p.is_dir()} == JOBS
    return d


def _texts(chunks, suffix: str) -> dict[str, list[str]]:
    """entity path -> the texts of its ``:<suffix>`` columns."""
    out: dict[str, list[str]] = {}
    for c in chunks:
        batch = c.to_record_batch()
        for name in batch.schema.names:
            if name.endswith(suffix):
                out.setdefault(c.entity_path, []).extend(
                    t for row in batch.column(name).to_pylist() for t in (row or []))
    return out


def read_back(path: Path) -> dict:
    """What a merged file holds: its recordings, entities, run names, recording
    name and blueprint view names, read with rerun's own reader."""
    reader = RrdReader(path)
    recs, bps = reader.recordings(), reader.blueprints()
    chunks = reader.store(store=recs[0]).stream().to_chunks()
    entities = {c.entity_path.lstrip("/") for c in chunks}
    runs = sorted({e.split("/")[1] for e in entities if e.startswith("runs/")})
    texts = _texts(chunks, ":text")
    names = {r: texts[f"/runs/{r}/meta/name"][-1] for r in runs}
    overrides = {r: texts[f"/runs/{r}/meta/overrides"][-1] for r in runs}
    views = [n for ns in _texts(reader.store(store=bps[0]).stream().to_chunks(), ":display_name").values()
             for n in ns] if bps else []
    return {"recordings": recs, "blueprints": bps, "entities": entities, "runs": runs, "names": names,
            "overrides": overrides,
            "recording_name": _texts(chunks, "RecordingInfo:name").get("/__properties", []), "views": views,
            "complete": {r: texts.get(f"/runs/{r}/meta/complete", []) for r in runs}}


def test_save_merges_every_run_under_its_name(sweep, tmp_path, capsys):
    out = tmp_path / "all.rrd"
    assert main([str(sweep), "--save", str(out)]) == 0
    assert "4 run(s)" in capsys.readouterr().out
    got = read_back(out)
    assert len(got["recordings"]) == 1 and got["recordings"][0].application_id == "hoverform-view"
    assert len(got["blueprints"]) == 1
    assert set(got["runs"]) == JOBS
    # named by the overrides that set a run apart; all of them logged beside; the shared ones name the recording
    assert got["names"]["solver-sqp_mpc.n_points-4"] == "solver=sqp mpc.n_points=4"
    assert got["overrides"]["solver-sqp_mpc.n_points-4"] == "solver=sqp mpc.n_points=4 max_steps=3"
    assert got["recording_name"] == [f"sweep {sweep.name}: max_steps=3"]
    for job in JOBS:
        # each run's own entities, under its prefix, as bench.rerun_log wrote them
        for entity in ("world/craft/pose", "world/path", "plots/solve_time", "plots/formation_err",
                       "events/mode", "meta/summary"):
            assert f"runs/{job}/{entity}" in got["entities"], (job, entity)
        assert got["complete"][job] == ["complete"]
        name = got["names"][job]
        assert name in got["views"] and f"{name}: trails" in got["views"]
    assert "solve time, every run" in got["views"]
    assert not any(e.startswith(("world/", "plots/")) for e in got["entities"])   # nothing left unprefixed


def test_filters_select_runs(sweep, tmp_path):
    one = tmp_path / "one.rrd"
    assert main([str(sweep), "solver=sqp", "n_points=3", "--save", str(one)]) == 0
    got = read_back(one)
    assert got["runs"] == ["solver-sqp_mpc.n_points-3"]
    assert got["names"] == {"solver-sqp_mpc.n_points-3": "solver=sqp mpc.n_points=3 max_steps=3"}   # alone: all
    both = tmp_path / "both.rrd"
    assert main([str(sweep), "n_points=4", "solver=ipopt,sqp", "warm_start=true", "--save", str(both)]) == 0
    got = read_back(both)
    assert got["runs"] == ["solver-ipopt_mpc.n_points-4", "solver-sqp_mpc.n_points-4"]
    assert got["names"] == {"solver-ipopt_mpc.n_points-4": "solver=ipopt", "solver-sqp_mpc.n_points-4": "solver=sqp"}
    assert got["recording_name"] == [
        f"sweep {sweep.name} (n_points=4 solver=ipopt,sqp warm_start=true): mpc.n_points=4 max_steps=3"]


@pytest.mark.parametrize("argv, words", [
    (["solver=fatrop"], ["solver=fatrop", "matches no run", "ipopt, sqp"]),
    (["nope=1"], ["unknown filter key 'nope'"]),
    (["n_points=9"], ["n_points=9", "3, 4"]),
    (["solver"], ["bad filter 'solver'"]),
    (["warm_start=false"], ["warm_start=false", "matches no run"]),
])
def test_bad_filter_is_one_line_exit_2(sweep, tmp_path, capsys, argv, words):
    out = tmp_path / "x.rrd"
    assert main([str(sweep), *argv, "--save", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error:") and len(err.splitlines()) == 1, err
    for w in words:
        assert w in err, (w, err)
    assert not out.exists()


def test_filters_that_match_apart_but_not_together(sweep, tmp_path, capsys, monkeypatch):
    # drop one job: solver=sqp and n_points=3 each still match, but not together
    import bench.view as view
    real = view.rec.collect
    monkeypatch.setattr(view.rec, "collect", lambda d: real(d).query("job_dir != 'solver-sqp_mpc.n_points-3'"))
    assert main([str(sweep), "solver=sqp", "n_points=3", "--save", str(tmp_path / "x.rrd")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "solver=sqp n_points=3 all together" in err


def test_missing_sweep_and_no_recordings(sweep, tmp_path, capsys):
    assert main([str(tmp_path / "nope"), "--save", str(tmp_path / "x.rrd")]) == 2
    assert "nope" in capsys.readouterr().err
    bare = tmp_path / "bare"
    job = bare / "only"
    job.mkdir(parents=True)
    rec = records.read_result(sweep / "solver-sqp_mpc.n_points-3")
    records.write_result(job, {**rec, "job_dir": "only"})
    assert main([str(bare), "--save", str(tmp_path / "x.rrd")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "run.rrd" in err


def test_a_recording_cut_short_is_still_shown(sweep, tmp_path):
    cut = tmp_path / "cut"
    for job in ("solver-ipopt_mpc.n_points-3", "solver-sqp_mpc.n_points-3"):
        (cut / job).mkdir(parents=True)
        for f in (records.RESULT_FILE, records.RRD_FILE):
            (cut / job / f).write_bytes((sweep / job / f).read_bytes())
    rrd = cut / "solver-sqp_mpc.n_points-3" / records.RRD_FILE
    data = rrd.read_bytes()
    rrd.write_bytes(data[: int(len(data) * 0.6)])
    out = tmp_path / "cut.rrd"
    assert main([str(cut), "--save", str(out)]) == 0
    got = read_back(out)
    assert got["runs"] == ["solver-ipopt_mpc.n_points-3", "solver-sqp_mpc.n_points-3"]
    # no .hydra: the folder name; the state is bench.rerun_log's, whatever rerun's reader recovered
    state = rerun_log.recording_status(rrd)
    assert state != rerun_log.COMPLETE
    assert got["names"]["solver-sqp_mpc.n_points-3"] == f"solver-sqp_mpc.n_points-3 [{state}]"
    assert got["complete"]["solver-sqp_mpc.n_points-3"] == [state]
    assert got["complete"]["solver-ipopt_mpc.n_points-3"] == ["complete"]
    assert "runs/solver-sqp_mpc.n_points-3/world/path" in got["entities"]


def test_an_unreadable_recording_is_left_out(sweep, tmp_path):
    d = tmp_path / "junk"
    for job in ("solver-ipopt_mpc.n_points-3", "solver-sqp_mpc.n_points-3"):
        (d / job).mkdir(parents=True)
        (d / job / records.RESULT_FILE).write_bytes((sweep / job / records.RESULT_FILE).read_bytes())
        (d / job / records.RRD_FILE).write_bytes((sweep / job / records.RRD_FILE).read_bytes())
    (d / "solver-sqp_mpc.n_points-3" / records.RRD_FILE).write_bytes(b"not a recording at all")
    out = tmp_path / "junk.rrd"
    with pytest.warns(RuntimeWarning, match="left out"):
        assert main([str(d), "--save", str(out)]) == 0
    assert read_back(out)["runs"] == ["solver-ipopt_mpc.n_points-3"]
    (d / "solver-ipopt_mpc.n_points-3" / records.RRD_FILE).write_bytes(b"nor this")
    with pytest.warns(RuntimeWarning):
        assert main([str(d), "--save", str(tmp_path / "none.rrd")]) == 2


def test_cli_entry_point(sweep, tmp_path):
    out = tmp_path / "cli.rrd"
    res = subprocess.run([sys.executable, "-m", "bench.view", str(sweep), "solver=ipopt", "--save", str(out)],
                         capture_output=True, text=True, cwd=ROOT)
    assert res.returncode == 0, res.stderr
    assert len(read_back(out)["runs"]) == 2
    bad = subprocess.run([sys.executable, "-m", "bench.view", str(sweep), "scenario=nowhere"],
                         capture_output=True, text=True, cwd=ROOT)
    assert bad.returncode == 2 and bad.stderr.strip().count("\n") == 0
    assert "scenario=nowhere" in bad.stderr
