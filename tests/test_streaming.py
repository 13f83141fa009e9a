"""The step table streamed to a sink (memory flat in the steps) and the run's figures
from per-step reductions: both cross-checked against the whole table in memory."""

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import hoverform
from hoverform import loop, metrics, scenarios
from hoverform.config import FormationConfig, RunConfig, SolverConfig
from hoverform.result import STEP_COLUMNS


class ListSink:
    def __init__(self):
        self.blocks, self.closed, self.aborted = [], False, False

    def write(self, columns):
        assert set(columns) == set(STEP_COLUMNS)
        self.blocks.append(pd.DataFrame(columns))

    def close(self):
        self.closed = True

    def abort(self):
        self.aborted = True


def _cfg(**kw):
    return RunConfig(scenario=scenarios.get("disturbance"), solver=SolverConfig(name="rti_daqp"), **kw)


@pytest.fixture(scope="module")
def both():
    """The disturbance case in memory and streamed in blocks of a few steps."""
    whole = hoverform.run(_cfg())
    mp = pytest.MonkeyPatch()
    mp.setattr(loop, "SINK_ROWS", 40)          # 4 craft: a block every 10 steps
    try:
        sink = ListSink()
        streamed = hoverform.run(_cfg(), sink=sink)
        blocks = hoverform.run(_cfg())              # in memory, in many blocks
    finally:
        mp.undo()
    return whole, streamed, sink, blocks


def test_streamed_blocks_are_the_whole_table(both):
    whole, streamed, sink, _ = both
    assert sink.closed and not sink.aborted and len(sink.blocks) > 5
    assert streamed.steps.empty and list(streamed.steps.columns) == list(STEP_COLUMNS)
    got = pd.concat(sink.blocks, ignore_index=True)
    drop = ["solve_time", "t_params", "t_solve", "t_extract", "t_step"]
    pd.testing.assert_frame_equal(got.drop(columns=drop), whole.steps.drop(columns=drop))


def test_a_table_kept_in_many_blocks_is_the_one_of_one_block(both):
    whole, _, _, blocks = both
    drop = ["solve_time", "t_params", "t_solve", "t_extract", "t_step"]
    assert len(whole.steps) > 4 * 40
    pd.testing.assert_frame_equal(blocks.steps.drop(columns=drop), whole.steps.drop(columns=drop))


def test_the_figures_from_per_step_rows_are_those_of_the_whole_table(both):
    """The loop reduces each step as it goes; reducing the whole table afterwards gives the
    same figures (maxima, counts, lengths exactly; means to round-off)."""
    whole, streamed, _, _ = both
    per = metrics.reduce_steps(whole.steps)
    again = metrics.summarize(per, _cfg().mpc.sample_time)
    for key, value in again.items():
        got = whole.summary[key]
        if isinstance(value, float) and np.isnan(value):
            assert np.isnan(got), key
        elif isinstance(value, float):
            assert got == pytest.approx(value, rel=1e-12, abs=0), key
        else:
            assert got == value, key
    for key in ("formation_err_max_m", "ekc_max_m", "min_separation_m", "recovery_lengths_m", "n_steps",
                "converge_length_vector_m", "solver_failures", "reached_end"):
        assert streamed.summary[key] == whole.summary[key], key
    # the figures are physics, not round-off: the disturbance's pushes show
    assert 0.05 < whole.summary["formation_err_max_m"] < 0.2
    m = whole.steps[~whole.steps.virtual]       # independently, from the table with pandas
    assert whole.summary["formation_err_max_m"] == m.formation_err.max()
    assert whole.summary["ekc_max_m"] == m.ekc.abs().max() and whole.summary["pos_err_max_m"] == m.lat_err.abs().max()
    assert whole.summary["formation_err_mean_m"] == pytest.approx(m.formation_err.mean(), rel=1e-12)
    assert whole.summary["ekc_mean_m"] == pytest.approx(m.ekc.abs().mean(), rel=1e-12)
    sep = min(np.min([np.hypot(*(a - b)) for i, a in enumerate(g) for b in g[i + 1:]])
              for _, g in ((k, g[["x", "y"]].to_numpy()) for k, g in m.groupby("step")))
    assert whole.summary["min_separation_m"] == pytest.approx(sep, rel=1e-12)
    assert whole.summary["stalled_steps"] == int(whole.steps.stalled.sum())


def test_a_run_that_raises_aborts_its_sink():
    class Boom:
        def on_start(self, info):
            pass

        def on_step(self, data):
            if data.step == 3:
                raise RuntimeError("observer failed")

        def on_end(self, result, error):
            pass

    sink = ListSink()
    with pytest.raises(RuntimeError, match="observer failed"):
        hoverform.run(RunConfig(max_steps=10), observer=Boom(), sink=sink)
    assert sink.aborted and not sink.closed


def test_steps_writer_writes_row_groups_atomically(tmp_path):
    from bench import records

    frame = pd.DataFrame({"step": np.arange(6), "craft": np.zeros(6, int), "s": np.linspace(0, 1, 6),
                          "mode": ["track"] * 6})
    w = records.StepsWriter(tmp_path, frame.columns)
    w.write({c: frame[c].to_numpy()[:3] for c in frame})
    assert not (tmp_path / records.STEPS_FILE).exists()        # nothing in place before close
    w.write({c: frame[c].to_numpy()[3:] for c in frame})
    w.close()
    import pyarrow.parquet as pq

    assert pq.ParquetFile(tmp_path / records.STEPS_FILE).num_row_groups == 2
    pd.testing.assert_frame_equal(pd.read_parquet(tmp_path / records.STEPS_FILE), frame)
    w2 = records.StepsWriter(tmp_path / "b", frame.columns)
    w2.write({c: frame[c].to_numpy() for c in frame})
    w2.abort()
    assert list((tmp_path / "b").iterdir()) == []              # no part left behind


def test_worker_runs_one_task_at_a_time_and_raises_its_error():
    import threading

    from bench.worker import Worker

    w, seen, gate = Worker("t"), [], threading.Event()
    w.submit(lambda: (gate.wait(5), seen.append(1)))
    later = threading.Timer(0.05, gate.set)
    later.start()
    fut = w.submit(seen.append, 2)           # waits for the first task: order kept, one in flight
    assert seen[:1] == [1] and fut.result(5) is None and seen == [1, 2]
    w.submit(lambda: 1 / 0)
    with pytest.raises(ZeroDivisionError):
        w.submit(seen.append, 3)             # the task before it raised: raised here, this one not run
    w.close()
    assert seen == [1, 2] and w._pool is None


def test_steps_writer_error_on_its_thread_is_raised_and_abort_leaves_nothing(tmp_path, monkeypatch):
    """A block that fails on the writer's thread: the next write (or close) raises it; abort
    then leaves no file behind, with a warning naming the lost block."""
    from bench import records

    cols = {"step": np.arange(3), "s": np.linspace(0, 1, 3)}
    w = records.StepsWriter(tmp_path, cols)
    w.write(cols)
    monkeypatch.setattr(records, "_arrow", lambda v: 1 / 0)
    w.write(cols)
    with pytest.raises(ZeroDivisionError):
        w.write(cols)
    w.write(cols)
    with pytest.warns(RuntimeWarning, match="not written"):
        w.abort()
    assert list(tmp_path.iterdir()) == []


@settings(max_examples=25, deadline=None)
@given(words=st.lists(st.sampled_from(["track", "slow", "off", "", "réglé"]), min_size=1, max_size=12),
       n=st.integers(1, 5))
def test_steps_writer_keeps_text_columns_word_for_word(tmp_path_factory, words, n):
    """Text columns as the loop gives them (a step's word repeated per craft, numpy str) are
    written from their runs: read back the same words, row for row, as plain strings."""
    from bench import records

    d = tmp_path_factory.mktemp("w")
    mode = np.concatenate([np.full(n, w) for w in words])
    cols = {"step": np.repeat(np.arange(len(words)), n), "mode": mode, "plan": mode[::-1].copy()}
    w = records.StepsWriter(d, cols)
    half = len(mode) // 2
    for part in (slice(0, half), slice(half, None)):
        w.write({c: v[part] for c, v in cols.items()})
    w.close()
    back = pd.read_parquet(d / records.STEPS_FILE)
    assert back["mode"].tolist() == mode.tolist() and back["plan"].tolist() == mode[::-1].tolist()
    import pyarrow as pa
    import pyarrow.parquet as pq

    assert pq.read_schema(d / records.STEPS_FILE).field("mode").type == pa.string()    # plain text, as before


@settings(max_examples=30, deadline=None)
@given(n=st.integers(2, 300), seed=st.integers(0, 2**16), dup=st.booleans())
def test_least_separation_k_d_tree_matches_all_pairs(n, seed, dup):
    pos = np.random.default_rng(seed).uniform(-5, 5, (n, 2))
    if dup:
        pos[-1] = pos[0]
    d = np.linalg.norm(pos[:, None] - pos[None], axis=-1)
    d[np.diag_indices(n)] = np.inf
    assert metrics.min_separation(pos) == pytest.approx(d.min(), rel=1e-12, abs=1e-15)


@pytest.mark.slow
def test_a_large_streamed_run_keeps_its_shape():
    """256 members, streamed in blocks: the same figures as in memory."""
    cfg = RunConfig(scenario=scenarios.get("scaling"), formation=FormationConfig(kind="grid", size=256, spacing=0.6),
                    solver=SolverConfig(name="rti_daqp"), max_steps=60)
    sink = ListSink()
    a, b = hoverform.run(cfg), hoverform.run(cfg, sink=sink)
    assert len(sink.blocks) >= 1 and sum(map(len, sink.blocks)) == len(a.steps) == 60 * 257
    assert a.summary["formation_err_max_m"] == b.summary["formation_err_max_m"] < 0.05
    # the least separation from the slot pairs, as from a k-d tree over the whole table
    per = metrics.reduce_steps(a.steps)
    assert a.summary["min_separation_m"] == pytest.approx(float(per.min_sep.min()), rel=1e-12)


@settings(max_examples=40, deadline=None)
@given(n=st.integers(metrics.KDTREE_ABOVE + 1, 260), seed=st.integers(0, 2**16),
       scale=st.sampled_from([0.0, 1e-3, 0.02, 0.1, 0.3, 2.0]), grid=st.booleans())
def test_least_separation_from_the_slots_matches_all_pairs(n, seed, scale, grid):
    """Members a rigid motion of their offsets plus errors of any size: the slot pairs' bound gives
    the least distance of all pairs (from the pairs near in slot while the errors are small)."""
    rng = np.random.default_rng(seed)
    if grid:
        side = int(np.ceil(np.sqrt(n)))
        r = 0.6 * np.stack(np.divmod(np.arange(n), side), axis=1).astype(float) + rng.normal(0, 0.01, (n, 2))
    else:
        r = rng.uniform(-8, 8, (n, 2))
    offsets = np.vstack([[0.0, 0.0], r])
    a = rng.uniform(-np.pi, np.pi)
    rot = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    slot = r @ rot.T + rng.uniform(-50, 50, 2)
    pos = slot + scale * rng.normal(size=(n, 2))
    err = np.linalg.norm(pos - slot, axis=1)
    d = np.linalg.norm(pos[:, None] - pos[None], axis=-1)
    d[np.diag_indices(n)] = np.inf
    sep = metrics.Separation(offsets)
    assert sep(pos, err) == pytest.approx(d.min(), rel=1e-12, abs=1e-15)


def test_least_separation_from_the_slots_measures_only_near_pairs(monkeypatch):
    """Small errors: the answer comes from the slot pairs, not the k-d tree (made to fail here)."""
    n = 400
    r = 0.6 * np.stack(np.divmod(np.arange(n), 20), axis=1).astype(float)
    pos = r + np.random.default_rng(1).normal(0, 0.01, (n, 2))
    err = np.linalg.norm(pos - r, axis=1)
    d = np.linalg.norm(pos[:, None] - pos[None], axis=-1)
    d[np.diag_indices(n)] = np.inf
    sep = metrics.Separation(np.vstack([[0.0, 0.0], r]))
    monkeypatch.setattr(metrics, "min_separation", lambda pos: pytest.fail("k-d tree used"))
    assert sep(pos, err) == pytest.approx(d.min(), rel=1e-12)
    assert len(sep._pairs[1]) < 7 * n          # pairs within 2 spacings only: 6 per member inside the grid


@pytest.mark.parametrize("kind", ["grid", "random", "duplicate"])
def test_the_slot_pairs_among_all_pairs_are_the_k_d_trees(kind, monkeypatch):
    """Separation's pairs found among all pairs (up to PAIRS_ALL members, no SciPy import) are
    the k-d tree's: the same least slot distance and the same pairs, ties of a grid included."""
    rng = np.random.default_rng(3)
    n = 300
    if kind == "grid":
        r = 0.6 * np.stack(np.divmod(np.arange(n), 17), axis=1).astype(float)
    else:
        r = rng.uniform(-5, 5, (n, 2))
        if kind == "duplicate":
            r[7] = r[200]
    offsets = np.vstack([[0.0, 0.0], r])
    r0, i, j, rho = metrics.Separation(offsets)._pairs
    monkeypatch.setattr(metrics, "PAIRS_ALL", 0)
    k0, ki, kj, krho = metrics.Separation(offsets)._pairs
    assert r0 == k0 and (r0 == 0.0) == (kind == "duplicate")
    assert set(zip(i.tolist(), j.tolist())) == set(zip(ki.tolist(), kj.tolist()))
    assert np.array_equal(rho, krho) and np.all(np.diff(rho) >= 0)
    if kind == "grid":
        assert len(i) > 2 * n       # neighbours, diagonals and the next but one
