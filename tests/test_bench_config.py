"""conf/ -> hoverform.RunConfig translation, sweep planning and up-front validation."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from bench import app, plan
from bench import config as bench_config
from hoverform.errors import ConfigError
from hoverform import scenarios
from hoverform.config import FormationConfig, RunConfig
from hoverform.solvers.ipopt import Ipopt
from hoverform.vehicle import PRESETS

ROOT = Path(__file__).resolve().parent.parent


def composed(*overrides: str) -> dict:
    with initialize_config_dir(config_dir=str(bench_config.CONF_DIR), version_base="1.3"):
        cfg = compose(bench_config.CONFIG_NAME, overrides=list(overrides))
    return OmegaConf.to_container(cfg, resolve=True)


def translated(*overrides: str):
    return bench_config.translate(composed(*overrides))


def test_default_config_is_hoverforms_defaults():
    cfg, bench = translated()
    ref = RunConfig()
    for name in ("scenario", "vehicle", "formation", "reference", "mpc", "velocity_updater", "plant"):
        assert getattr(cfg, name) == getattr(ref, name), name
    assert cfg.max_steps == ref.max_steps
    s, r = cfg.solver, ref.solver
    assert (s.name, s.max_iter, s.tol, s.max_failures) == (r.name, r.max_iter, r.tol, r.max_failures)
    # conf spells out the (empty) raw IPOPT options; the plug-in sees the same thing
    assert Ipopt(s).nlpsol_options() == Ipopt(r).nlpsol_options()
    assert bench == bench_config.BenchConfig() and bench.as_dict() == {
        "task": "run", "viewer": False, "redo": False, "retry_failed": False, "reuse": "current",
        "log_rerun": True, "seed": 0, "study": None, "experiment": None, "rep": None}
    assert set(bench.as_dict()) == set(bench_config.BENCH_KEYS)


def test_mpc_thesis_is_table_4_2():
    cfg, _ = translated("mpc=thesis")
    m = cfg.mpc
    assert (m.n_points, m.horizon, m.sample_time, m.K_d, m.K_dd) == (5, 0.5, 0.2, 1.0, 0.0)
    assert m.K_u == pytest.approx(1 / 12) and m.K_U == pytest.approx(1 / 100)


@pytest.mark.parametrize("name", sorted(scenarios.CASES))
def test_scenario_group_matches_the_librarys_cases(name):
    cfg, _ = translated(f"scenario={name}")
    assert cfg.scenario == scenarios.get(name)


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_vehicle_group_matches_the_presets(name):
    cfg, _ = translated(f"vehicle={name}")
    assert cfg.vehicle == PRESETS[name]


@pytest.mark.parametrize("kind", ["triangle", "line", "wedge", "grid", "column"])
def test_formation_group(kind):
    cfg, _ = translated(f"formation={kind}")
    assert cfg.formation.kind == kind and isinstance(cfg.formation, FormationConfig)


def test_solver_group_and_field_overrides():
    cfg, _ = translated("solver=sqp", "mpc.n_points=7", "mpc.horizon=1.0", "reference.offset=exact",
                        "mpc.warm_start=false", "velocity_updater.enabled=false", "mpc.sample_time=0.1",
                        "mpc.nodes=cgl", "vehicle.m=6.0", "scenario.radius=3.0", "formation=line",
                        "formation.size=8", "mpc.formulation=time", "task=size", "seed=7")
    assert cfg.solver.name == "sqp" and cfg.solver.options["qpsol"] == "qrqp"
    assert (cfg.mpc.n_points, cfg.mpc.horizon, cfg.mpc.warm_start, cfg.mpc.sample_time) == (7, 1.0, False, 0.1)
    assert cfg.mpc.nodes == "cgl" and cfg.mpc.formulation == "time"
    assert cfg.reference.offset == "exact" and not cfg.velocity_updater.enabled
    assert cfg.vehicle.m == 6.0 and cfg.scenario.radius == 3.0
    assert (cfg.formation.kind, cfg.formation.size) == ("line", 8)
    assert bench_config.translate(composed("task=size", "seed=7"))[1].task == "size"


@pytest.mark.parametrize("override, field", [
    ("mpc.horizon=-1", "mpc.horizon"),
    ("reference.offset=roughly", "reference.offset"),
    ("+mpc.bogus=1", "mpc.bogus"),
    ("task=train", "task"),
    ("redo=maybe", "redo"),
    ("reuse=always", "reuse"),
    ("solver.name=nope", "solver.name"),
    ("+foo=1", "foo"),
])
def test_translate_names_the_bad_field(override, field):
    with pytest.raises(ConfigError) as err:
        translated(override)
    assert err.value.field == field and "\n" not in str(err.value)


@pytest.mark.parametrize("override, key", [("mpc.n_points=abc", "mpc.n_points"), ("mpc.horizon=null", "mpc.horizon"),
                                           ("vehicle.m=[5.15]", "vehicle.m"), ("solver.max_iter=2.5", "solver.max_iter")])
def test_the_library_dataclasses_are_the_schema_a_wrong_type_is_refused_when_composed(override, key):
    """conf/<group>/*.yaml start from the group's hoverform dataclass (bench.config.SCHEMAS):
    Hydra refuses a value of the wrong type while it composes, naming the key."""
    from hydra.errors import ConfigCompositionException

    with pytest.raises(ConfigCompositionException) as err:
        composed(override)
    assert key in str(err.value)
    with pytest.raises(plan.BadConfig) as bad:      # the CLI: one line naming it
        plan_of(override)
    assert key in str(bad.value) and "\n" not in str(bad.value)


def test_group_yamls_state_only_what_differs_from_the_dataclass():
    """Every YAML of a schema'd group starts from the schema; the defaults come from the library."""
    import yaml

    for group, cls in bench_config.SCHEMAS.items():
        for path in sorted((bench_config.CONF_DIR / group).glob("*.yaml")):
            data = yaml.safe_load(path.read_text()) or {}
            assert data.get("defaults", [None])[0] in (f"/schema/{group}@_here_",
                                                       *[p.stem for p in path.parent.glob("*.yaml")]), path
    cfg = composed("mpc=default")
    from hoverform.config import MpcConfig
    assert cfg["mpc"]["K_u"] == MpcConfig().K_u and cfg["mpc"]["horizon"] == MpcConfig().horizon


def plan_of(*overrides: str, sweep_dir: str = "/tmp/bench-plan-test"):
    with plan.hydra_session() as hydra:
        return plan.prepare(hydra, [*overrides, f"hydra.sweep.dir={sweep_dir}"])


def test_default_sweep_is_the_solver_comparison():
    sw = plan_of()
    assert [j.name for j in sw.jobs] == ["solver-ipopt", "solver-sqp"]
    assert sw.sweep_dir == Path("/tmp/bench-plan-test") and not sw.parallel
    assert [j.overrides for j in plan_of("solver=sqp").jobs] == [["solver=sqp"]]


def test_any_field_sweeps_and_names_have_no_equals_sign():
    sw = plan_of("solver=ipopt,sqp", "mpc.n_points=3,5", "mpc.horizon=0.3,1.0", "reference.offset=exact",
                 "max_steps=3")
    assert len(sw.jobs) == 8 and len({j.name for j in sw.jobs}) == 8
    assert all("=" not in j.name and "/" not in j.name for j in sw.jobs)
    assert sw.jobs[0].name == "solver-ipopt_mpc.n_points-3_mpc.horizon-0.3"
    assert len(set(sw.run_ids)) == 8
    # stable: the same sweep plans the same folders
    assert [j.name for j in plan_of("solver=ipopt,sqp", "mpc.n_points=3,5", "mpc.horizon=0.3,1.0",
                                     "reference.offset=exact", "max_steps=3").jobs] == [j.name for j in sw.jobs]


def test_thesis_experiment_expands_every_study_into_one_sweep():
    sw = plan_of("+experiment=thesis")
    by_study: dict = {}
    for j in sw.jobs:
        by_study.setdefault(j.study, []).append(j)
    assert {k: len(v) for k, v in by_study.items()} == {
        "solvers": 2, "offset": 2, "warm_start": 2, "updater": 2, "cases": 3, "thesis_config": 6,
        "transcription_b8": 6, "transcription": 10, "size": 14}
    assert len({j.name for j in sw.jobs}) == len(sw.jobs) == 47
    assert all(j.name.startswith(f"study-{j.study}_") and "=" not in j.name for j in sw.jobs)
    size = by_study["size"]
    assert {dict(j.pairs)["formation.size"] for j in size} == {"1", "2", "4", "8", "16", "32", "64"}
    assert {dict(j.pairs)["mpc.formulation"] for j in size} == {"spatial", "time"}
    assert all(dict(j.pairs)["task"] == "size" and dict(j.pairs)["formation.kind"] == "line" for j in size)
    assert {dict(j.pairs)["scenario"] for j in by_study["cases"]} == {"disturbance", "line_start", "failure"}
    # command-line overrides apply to every study and win over a study's own value
    sw2 = plan_of("+experiment=smoke", "max_steps=50", "mpc.formulation=spatial")
    assert [j.name for j in sw2.jobs] == [
        "study-solvers_solver-ipopt", "study-solvers_solver-sqp", "study-cases_scenario-disturbance",
        "study-cases_scenario-failure", "study-size_formation.size-1", "study-size_formation.size-4"]
    assert all("max_steps=50" in j.overrides and "mpc.formulation=spatial" in j.overrides for j in sw2.jobs)


def test_joblib_launcher_is_planned_as_parallel():
    assert plan_of("hydra/launcher=joblib").parallel


@pytest.mark.parametrize("overrides, field", [
    (["mpc.horizon=0.5,-1"], "mpc.horizon"),
    (["mpc.foo=1"], "mpc.foo"),
    (["solver=ipopt,nope"], "solver/nope"),
    (["+experiment=thesis", "formation.size=5"], "formation.size"),
])
def test_main_rejects_bad_sweeps_before_any_run(tmp_path, capsys, overrides, field):
    out = tmp_path / "sweep"
    with pytest.raises(SystemExit) as ex:
        app.main([*overrides, f"hydra.sweep.dir={out}"])
    assert ex.value.code == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("bench: error:") and field in err and "\n" not in err
    assert not out.exists()


def test_bad_override_exits_2_with_one_line_and_no_folder(tmp_path):
    out = tmp_path / "sweep"
    proc = subprocess.run([sys.executable, "-m", "bench", "solver=ipopt,sqp", "mpc.horizon=-1",
                           f"hydra.sweep.dir={out}"], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr and proc.stdout == ""
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "mpc.horizon" in lines[0], proc.stderr
    assert not out.exists()
