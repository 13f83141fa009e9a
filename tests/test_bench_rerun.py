"""bench.rerun_log: a synthetic run logged to .rrd and read back."""

from __future__ import annotations

import numpy as np
import pytest

from bench.rerun_log import (RecordingError, RerunObserver, is_complete, read_entities,
                             read_text, recording_status)
from hoverform.result import RunResult, StepData

NAMES = ["Vc", "V1", "V2", "V3"]
OFFSETS = np.array([[0.3464, 0.0], [-0.1732, 0.3], [-0.1732, -0.3]])
N = 5


def _info() -> dict:
    s = np.linspace(0.0, 3.0, 31)
    path = np.column_stack([s, np.zeros_like(s)])
    refs = [path] + [path + off for off in OFFSETS]
    return {"path_xy": path, "reference_xy": refs, "craft_names": NAMES, "offsets": OFFSETS,
            "switch_s": [0.72, 2.0], "scenario": "nominal", "n_points": N}


def _step(k: int) -> StepData:
    n = len(NAMES)
    x0 = 0.1 * k
    pos = np.vstack([[x0, 0.0], [x0, 0.0] + OFFSETS])
    state = np.column_stack([pos, np.zeros(n), np.full(n, 0.3), np.zeros(n), np.zeros(n)])
    horizon = pos[:, None, :] + np.linspace(0, 0.5, N)[None, :, None] * np.array([1.0, 0.0])
    events = [{"kind": "impulse", "craft": 1, "detail": "back 0.5 N s"}] if k == 2 else []
    return StepData(
        step=k, t=0.2 * k, s_c=0.72 + x0, state=state,
        path_coords=np.column_stack([np.full(n, x0), [0, 0, 0.3, -0.3], np.zeros(n)]),
        inputs=np.column_stack([np.full(n, 1.35), np.full(n, 0.01)]),
        d_ref=np.array([0, 0, 0.3, -0.3]), u_r=np.full(n, 0.3), u_rf=np.full(n, 0.31),
        lat_err=np.full(n, 0.001 * k), ekc=np.full(n, 0.002), formation_err=np.full(n, 0.003),
        horizon=horizon, solve_time=0.05 + 0.01 * k, iterations=7, solver_ok=True,
        objective=0.1, mode="track" if k < 3 else "slow",
        timing={"t_params": 1e-4, "t_solve": 0.05, "t_extract": 1e-4}, events=events)


def _run(path, error=None, steps=4):
    obs = RerunObserver(path)
    obs.on_start(_info())
    for k in range(steps):
        obs.on_step(_step(k))
    result = None if error else RunResult(summary={"n_steps": steps, "pos_err_max_m": 0.01},
                                          steps=None, events=[])
    obs.on_end(result, error)
    obs.on_end(result, error)   # idempotent
    return path


def _temporal_entities(path) -> set[str]:
    from rerun.chunk import RrdReader
    return {c.entity_path.lstrip("/") for c in RrdReader(path).stream().to_chunks()
            if "step" in c.timeline_names}


def test_entities_and_complete_marker(tmp_path):
    path = _run(tmp_path / "run.rrd")
    ents = read_entities(path)
    expected = {"world/path", "world/reference", "world/switch_points", "world/formation",
                "world/craft/pose", "world/craft/heading", "world/craft/trail",
                "world/craft/horizon", "events", "events/mode",
                "plots/solve_time", "plots/lat_err", "plots/formation_err", "plots/ekc",
                "plots/speed/u", "plots/speed/u_rf", "plots/inputs/tau1", "plots/inputs/tau2",
                "plots/iterations", "plots/timing/t_solve",
                "meta/complete", "meta/run", "meta/summary"}
    assert expected <= ents, expected - ents
    assert is_complete(path)
    assert recording_status(path) == "complete"
    assert any("impulse [V1]" in t for t in read_text(path, "events"))
    assert read_text(path, "events/mode") == ["updater mode: track", "updater mode: slow"]


def test_values_on_timelines(tmp_path):
    from rerun.chunk import RrdReader
    path = _run(tmp_path / "run.rrd")
    chunks = [c for c in RrdReader(path).stream().to_chunks()]
    by_entity = {}
    for c in chunks:
        by_entity.setdefault(c.entity_path, []).append(c)
    solve = [c.to_record_batch().to_pydict() for c in by_entity["/plots/solve_time"]]
    values = sorted(v for d in solve for row in d["Scalars:scalars"] for v in row)
    assert values == pytest.approx([0.05, 0.06, 0.07, 0.08])
    temporal = [c for c in by_entity["/world/craft/pose"] if not c.is_static]
    assert {"step", "sim_time"} <= set(temporal[0].timeline_names)
    poses = [row for c in temporal for row in c.to_record_batch().to_pydict()["Points2D:positions"]]
    assert len(poses) == 4 and all(len(row) == len(NAMES) for row in poses)
    assert poses[-1][1] == pytest.approx([0.3 + 0.3464, 0.0])
    static = [c for c in by_entity["/world/craft/pose"] if c.is_static][0].to_record_batch().to_pydict()
    assert static["Points2D:labels"][0] == NAMES
    horizon = [row for c in by_entity["/world/craft/horizon"] if not c.is_static
               for row in c.to_record_batch().to_pydict()["LineStrips2D:strips"]]
    assert len(horizon) == 4 and len(horizon[0]) == len(NAMES) and len(horizon[0][2]) == N
    trail = [row for c in by_entity["/world/craft/trail"] if not c.is_static
             for row in c.to_record_batch().to_pydict()["LineStrips2D:strips"]]
    assert len(trail) == 3 and all(len(seg) == 2 for seg in trail[0])   # newest segment only
    lat = [row for c in by_entity["/plots/lat_err"] if not c.is_static
           for row in c.to_record_batch().to_pydict()["Scalars:scalars"]]
    assert len(lat) == 4 and all(len(row) == len(NAMES) for row in lat)
    ring = [row for c in by_entity["/world/formation"] if not c.is_static
            for row in c.to_record_batch().to_pydict()["LineStrips2D:strips"]][0][0]
    assert len(ring) == 4 and ring[0] == ring[-1]


def test_error_marks_partial(tmp_path):
    path = _run(tmp_path / "run.rrd", error=RuntimeError("solver\nexploded"), steps=2)
    assert not is_complete(path)
    assert recording_status(path) == "partial: RuntimeError: solver exploded"
    assert any("run failed" in t for t in read_text(path, "events"))


def test_truncated_and_missing_files_not_complete(tmp_path):
    path = _run(tmp_path / "run.rrd")
    data = path.read_bytes()
    for cut in (len(data) // 2, len(data) - 1, 10, 0):
        bad = tmp_path / f"cut{cut}.rrd"
        bad.write_bytes(data[:cut])
        assert is_complete(bad) is False
        assert recording_status(bad).startswith(("unreadable", "unfinished"))
    assert recording_status(tmp_path / "absent.rrd") == "missing"
    assert not is_complete(tmp_path / "absent.rrd")
    with pytest.raises(RecordingError):
        read_entities(tmp_path / f"cut{len(data) // 2}.rrd")


def test_completeness_is_ours_whatever_the_reader_accepts(tmp_path):
    """Cut anywhere (inside a message, at a message boundary, in the footer),
    a recording is never complete and never read: decided by the file's framing,
    not by the installed rerun reader (0.46 reads a cut file up to its last
    whole message, with a log line only)."""
    path = _run(tmp_path / "run.rrd")
    data = path.read_bytes()
    cuts = sorted(set(range(1, len(data), max(1, len(data) // 40))) | set(range(len(data) - 40, len(data))))
    bad = tmp_path / "cut.rrd"
    for cut in cuts:
        bad.write_bytes(data[:cut])
        status = recording_status(bad)
        assert status.startswith(("unreadable", "unfinished")), (cut, status)
        with pytest.raises(RecordingError):
            read_entities(bad)
        with pytest.raises(RecordingError):
            read_text(bad, "meta/complete")
    bad.write_bytes(data + b"trailing garbage after the footer")
    assert recording_status(bad).startswith("unreadable") and not is_complete(bad)
    bad.write_bytes(b"not an rrd file at all, but long enough")
    assert recording_status(bad) == "unreadable: not a rerun recording (no RRF2 stream header)"
    bad.write_bytes(data)                      # the whole file, byte for byte, is complete again
    assert is_complete(bad)


def test_unclosed_recording_is_unfinished(tmp_path):
    path = tmp_path / "run.rrd"
    obs = RerunObserver(path)
    obs.on_start(_info())
    obs.on_step(_step(0))
    obs.rec.flush()
    obs.rec.disconnect()         # closed without on_end: as if the run was cut off
    assert recording_status(path) == "unfinished"
    assert not is_complete(path)


def test_two_observers_in_one_process(tmp_path):
    a, b = RerunObserver(tmp_path / "a.rrd"), RerunObserver(tmp_path / "b.rrd")
    a.on_start(_info())
    b.on_start(_info())
    a.on_step(_step(0))
    a.on_end(None, None)
    b.on_end(None, ValueError("stopped"))
    assert is_complete(tmp_path / "a.rrd")
    assert recording_status(tmp_path / "b.rrd").startswith("partial")
    assert "world/craft/horizon" in _temporal_entities(tmp_path / "a.rrd")
    assert "world/craft/horizon" not in _temporal_entities(tmp_path / "b.rrd")   # streams apart


def test_steps_without_start_and_viewer_failure(tmp_path, monkeypatch):
    import bench.rerun_log as rl

    def no_viewer(**kw):
        raise FileNotFoundError("rerun executable not found")

    monkeypatch.setattr(rl.rr, "spawn", no_viewer)
    with pytest.warns(RuntimeWarning, match="viewer not started"):
        obs = RerunObserver(tmp_path / "v.rrd", viewer=True)
    with obs:
        obs.on_step(_step(1))
        obs.on_step(_step(2))
    assert is_complete(tmp_path / "v.rrd")
    assert {"world/craft/trail", "world/craft/pose"} <= read_entities(tmp_path / "v.rrd")


@pytest.mark.parametrize("shape", [(1025, 7, 2), (1, 2, 2), (3, 5, 2)])
def test_strips_are_reruns_own_conversion(shape):
    """The horizons' and trails' strips built as one arrow array: the array rerun makes itself."""
    import rerun as rr

    from bench.rerun_log import _strips

    pts = np.random.default_rng(len(shape)).normal(size=shape)
    pts[0, 0, 0] = np.nan
    ours, theirs = _strips(pts), rr.components.LineStrip2DBatch(pts).as_arrow_array()
    assert ours.type == theirs.type and ours.offsets.equals(theirs.offsets)
    np.testing.assert_array_equal(ours.values.flatten().to_numpy(), theirs.values.flatten().to_numpy())  # NaN too
    kept = rr.LineStrips2D.from_fields(strips=ours).strips.as_arrow_array()      # taken as it is
    assert kept.type == ours.type and kept.offsets.equals(ours.offsets)


def test_steps_sent_in_batches_are_every_step_on_both_timelines(tmp_path):
    """More steps than a batch (BATCH kept, then one send_columns an entity): every step's row is
    there once, on its step and sim_time, whole batches and the last partial one alike."""
    from rerun.chunk import RrdReader

    from bench.rerun_log import BATCH

    steps = 2 * BATCH + 3
    path = _run(tmp_path / "run.rrd", steps=steps)
    rows = {}
    for c in RrdReader(path).stream().to_chunks():
        if c.entity_path == "/plots/solve_time" and not c.is_static:
            d = c.to_record_batch().to_pydict()
            for k, t, v in zip(d["step"], d["sim_time"], d["Scalars:scalars"]):
                rows[k] = (t, v)
    assert sorted(rows) == list(range(steps))
    for k, (t, v) in rows.items():
        assert v == pytest.approx([0.05 + 0.01 * k])
        assert t.total_seconds() == pytest.approx(0.2 * k)          # sim_time of the same step
    assert is_complete(path)


def test_a_horizon_that_fails_on_the_observers_thread_is_raised_and_the_recording_marked_partial(tmp_path):
    """Many craft: horizons are made on the observer's thread. One that raises is raised on the
    loop's thread when its batch is sent; the run's end then marks the recording partial."""
    from bench.rerun_log import BATCH, THREAD_CRAFT

    n = THREAD_CRAFT
    obs = RerunObserver(tmp_path / "run.rrd")

    def step(k):
        d = _step(k)
        grow = lambda a: np.resize(a, (n,) + np.shape(a)[1:])       # noqa: E731
        for f in ("state", "path_coords", "inputs", "d_ref", "u_r", "u_rf", "lat_err", "ekc", "formation_err"):
            setattr(d, f, grow(getattr(d, f)))
        d.horizon = (lambda: 1 / 0) if k == 3 else grow(d.horizon)
        return d

    with pytest.raises(ZeroDivisionError):
        for k in range(BATCH + 1):
            obs.on_step(step(k))
    with pytest.warns(RuntimeWarning, match="not logged"):
        obs.on_end(None, ZeroDivisionError("division by zero"))
    assert recording_status(tmp_path / "run.rrd").startswith("partial")
