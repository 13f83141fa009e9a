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
    base = np.arange(24.0).reshape(4, 6)
    obj = {"a": base, "view": base[:, 2], "b": np.arange(5, dtype=np.uint8), "c": [np.ones(3), 2.5, "x"],
           "same": base}
    disk.save(obj, tmp_path / "o.tables")
    back = disk.load(tmp_path / "o.tables")
    np.testing.assert_array_equal(back["a"], base)
    np.testing.assert_array_equal(back["view"], base[:, 2])
    assert back["b"].dtype == np.uint8 and back["c"][1:] == [2.5, "x"] and back["same"] is back["a"]
    assert not back["a"].flags.writeable and not back["b"].flags.writeable     # on the read-only map
    assert back["a"].ctypes.data % disk.ALIGN == 0


def test_a_damaged_file_is_refused(tmp_path):
    disk.save({"a": np.zeros(1000)}, tmp_path / "o.tables")
    data = (tmp_path / "o.tables").read_bytes()
    (tmp_path / "o.tables").write_bytes(data[:-100])
    with pytest.raises(ValueError, match="truncated"):
        disk.load(tmp_path / "o.tables")
    (tmp_path / "o.tables").write_bytes(b"not ours" + data[8:])
    with pytest.raises(ValueError, match="not a hoverform cache file"):
        disk.load(tmp_path / "o.tables")


def test_prune_removes_the_least_recently_used_first(tmp_path):
    for k, name in enumerate("abc"):
        disk.save({"x": np.zeros(1000)}, tmp_path / f"{name}.tables")
        os.utime(tmp_path / f"{name}.tables", (1000 + k, 1000 + k))
    disk.load(tmp_path / "a.tables")                    # used last
    size = (tmp_path / "a.tables").stat().st_size
    disk.prune(tmp_path, 2 * size, keep=tmp_path / "c.tables")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.tables", "c.tables"]


CFG = RunConfig(scenario=scenarios.get("scaling"), formation=FormationConfig(kind="wedge", size=7, spacing=0.6),
                reference=ReferenceConfig(offset="approximated"))
TABLES = ("sigma", "s_of_sigma", "d_exact", "d_approx", "d_ref", "u_r", "segment", "breaks", "s_lo", "_around")


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("HOVERFORM_CACHE", str(tmp_path))
    monkeypatch.setattr(reference, "DISK_MIN", 0)      # every table is large enough
    reference.forget()
    yield tmp_path / "tables"
    reference.forget()


def test_tables_found_on_disk_are_the_tables_made_bit_for_bit(cache, monkeypatch):
    made = validate(CFG).refs
    files = list(cache.glob("*.tables"))
    assert len(files) == 1
    reference.forget()                                  # as a new process

    def no_build(*a, **k):
        raise AssertionError("made again")
    monkeypatch.setattr(reference, "_build", no_build)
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
    assert len(list(cache.glob("*.tables"))) == 2
    monkeypatch.setattr(reference, "DISK_MIN", 10 ** 12)
    validate(RunConfig())
    assert len(list(cache.glob("*.tables"))) == 2


def test_a_damaged_cache_file_warns_and_the_tables_are_made_again(cache):
    made = validate(CFG).refs
    (file,) = cache.glob("*.tables")
    file.write_bytes(file.read_bytes()[:5000])
    reference.forget()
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
    assert refs.d_ref.shape[0] == 8
    reference.forget()
