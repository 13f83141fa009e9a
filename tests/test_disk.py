"""hoverform.disk and the reference tables kept on disk: mapped back bit for bit, read-only;
a damaged or unwritable cache only warns."""

import os
import warnings

import numpy as np
import pytest

from hoverform import disk, reference, scenarios
from hoverform.config import FormationConfig, ReferenceConfig, RunConfig
from hoverform.run import validate


def test_save_and_load_map_every_array_back_read_only(tmp_path):
    arrays = {"a": np.arange(24.0).reshape(4, 6)[:, 2], "b": np.arange(5, dtype=np.uint8), "c": np.zeros((0, 3))}
    disk.save(tmp_path / "e", arrays, {"x": 0.1 + 0.2, "n": 3, "s": "word"})
    back, meta = disk.load(tmp_path / "e")
    assert meta == {"x": 0.1 + 0.2, "n": 3, "s": "word"}         # floats exactly
    assert set(back) == set(arrays)
    for name, a in arrays.items():
        np.testing.assert_array_equal(back[name], a)
        assert back[name].dtype == a.dtype and type(back[name]) is np.ndarray
        assert not back[name].flags.writeable                   # on the read-only map
    assert [p.name for p in tmp_path.iterdir()] == ["e"]           # no temporary folder left


def test_an_entry_written_twice_keeps_the_first_and_a_damaged_one_is_refused(tmp_path):
    disk.save(tmp_path / "e", {"a": np.zeros(1000)}, {})
    disk.save(tmp_path / "e", {"a": np.ones(1000)}, {})           # another process, same entry
    assert disk.load(tmp_path / "e")[0]["a"].sum() == 0 and len(list(tmp_path.iterdir())) == 1
    data = (tmp_path / "e" / "a.npy").read_bytes()
    (tmp_path / "e" / "a.npy").write_bytes(data[:-100])
    with pytest.raises(ValueError):
        disk.load(tmp_path / "e")
    (tmp_path / "e" / disk.META).write_text("{not json")
    with pytest.raises(ValueError):
        disk.load(tmp_path / "e")


def test_prune_removes_the_least_recently_used_first(tmp_path):
    for k, name in enumerate("abc"):
        disk.save(tmp_path / name, {"x": np.zeros(1000)}, {})
        os.utime(tmp_path / name / disk.META, (1000 + k, 1000 + k))
    disk.load(tmp_path / "a")                            # used last
    (tmp_path / ".d.tmp").mkdir()                        # a dead writer's folder, an hour old
    os.utime(tmp_path / ".d.tmp", (1000, 1000))
    size = sum(f.stat().st_size for f in (tmp_path / "a").iterdir())
    disk.prune(tmp_path, 2 * size, keep=tmp_path / "c")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a", "c"]


CFG = RunConfig(scenario=scenarios.get("scaling"), formation=FormationConfig(kind="wedge", size=7, spacing=0.6),
                reference=ReferenceConfig(offset="approximated"))
TABLES = ("sigma", "s_of_sigma", "d_exact", "d_approx", "d_ref", "u_r", "segment", "breaks", "breaks_below", "s_lo",
          "_around")


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("HOVERFORM_CACHE", str(tmp_path))
    monkeypatch.setattr(reference, "DISK_MIN", 0)      # every table is large enough
    reference.forget()
    yield tmp_path / "tables"
    reference.forget()


def test_tables_found_on_disk_are_the_tables_made_bit_for_bit(cache, monkeypatch):
    made = validate(CFG).refs
    reference.forget()                                  # as a new process (the tables' write waited for)
    assert len(list(cache.iterdir())) == 1

    def no_build(*a, **k):
        raise AssertionError("made again")
    monkeypatch.setattr(reference.References, "__init__", no_build)
    found = validate(CFG).refs
    assert found is not made
    for name in TABLES:
        np.testing.assert_array_equal(getattr(found, name), getattr(made, name), err_msg=name)
        assert not getattr(found, name).flags.writeable, name
    assert found.start_coords()[0].tolist() == made.start_coords()[0].tolist()
    for (s1, d1), (s2, d2) in zip(found._reference_sd, made._reference_sd):
        np.testing.assert_array_equal(s1, s2)
        np.testing.assert_array_equal(d1, d2)
    np.testing.assert_array_equal(found.tables_at(found.s_lo[:, None] + 1.0, "d_ref", "u_r", "kappa")[2],
                                  made.tables_at(made.s_lo[:, None] + 1.0, "d_ref", "u_r", "kappa")[2])


def test_other_inputs_are_other_files_and_small_tables_stay_in_memory(cache, monkeypatch):
    validate(CFG)
    validate(RunConfig(scenario=CFG.scenario, formation=CFG.formation, reference=ReferenceConfig(u_ref=0.2)))
    reference.forget()                                  # its write waited for
    assert len(list(cache.iterdir())) == 2
    monkeypatch.setattr(reference, "DISK_MIN", 10 ** 12)
    validate(RunConfig())
    assert len(list(cache.iterdir())) == 2


def test_a_damaged_cache_file_warns_and_the_tables_are_made_again(cache):
    made = validate(CFG).refs
    reference.forget()
    (entry,) = cache.iterdir()
    table = entry / "u_r.npy"
    table.write_bytes(table.read_bytes()[:5000])
    with pytest.warns(RuntimeWarning, match="unreadable"):
        again = validate(CFG).refs
    np.testing.assert_array_equal(again.d_ref, made.d_ref)
    reference.forget()
    with warnings.catch_warnings():
        warnings.simplefilter("error")                  # rewritten whole: read back without a word
        validate(CFG)


def test_an_unwritable_cache_warns_and_the_run_goes_on(tmp_path, monkeypatch):
    (tmp_path / "file").write_text("a file, not a folder")
    monkeypatch.setenv("HOVERFORM_CACHE", str(tmp_path / "file"))
    monkeypatch.setattr(reference, "DISK_MIN", 0)
    reference.forget()
    with pytest.warns(RuntimeWarning, match="could not keep the reference tables on disk"):
        refs = validate(CFG).refs
        reference.forget()                              # the write (on its own thread) waited for
    assert refs.d_ref.shape[0] == 8
    reference.forget()


def test_tables_to_make_are_large_ones_neither_in_memory_nor_on_disk(cache, monkeypatch):
    from hoverform.run import _plan
    path, dub, form, sc = _plan(CFG)
    kw = dict(lead_in=sc.lead_in, dubins_length=dub, lead_out=sc.lead_out, drag_per_m=CFG.vehicle.du / CFG.vehicle.m)
    assert reference.to_make(path, form, CFG.reference, **kw)
    validate(CFG)
    assert not reference.to_make(path, form, CFG.reference, **kw)          # in memory
    reference.forget()
    assert not reference.to_make(path, form, CFG.reference, **kw)          # on disk
    other = ReferenceConfig(u_ref=0.2)
    assert reference.to_make(path, form, other, **kw)
    monkeypatch.setattr(reference, "DISK_MIN", 10 ** 12)                   # small: made in a moment
    assert not reference.to_make(path, form, other, **kw)
