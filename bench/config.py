"""A composed bench config (plain dict) -> the run's hoverform.RunConfig and bench's own keys.

The config dataclasses of hoverform are the run's schema: :func:`register_schemas`
(run on import) stores each group's dataclass in Hydra's ConfigStore as
``schema/<group>``, and every YAML of the group starts from it (``defaults:
[/schema/<group>@_here_, _self_]``) and states only what differs, so a wrong type or an unknown
key is refused when Hydra composes. bench keeps its own top-level keys
(``BENCH_KEYS``), checks them here, and passes the rest to
``hoverform.config.from_dict``. ``one_line`` turns any error into the one line
the CLI prints.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from pathlib import Path

from bench import records
from hoverform.config import (FormationConfig, MpcConfig, PlantConfig, ReferenceConfig, RunConfig, ScenarioConfig,
                              SolverConfig, check_bool, check_choice, from_dict, to_dict)
from hoverform.errors import ConfigError
from hoverform.vehicle import VehicleParams

#: the config groups whose YAMLs start from the library's dataclass (velocity_updater
#: does not: its gains are a number or a list, a union OmegaConf cannot type)
SCHEMAS = {"scenario": ScenarioConfig, "formation": FormationConfig, "reference": ReferenceConfig,
           "mpc": MpcConfig, "solver": SolverConfig, "plant": PlantConfig, "vehicle": VehicleParams}


def register_schemas() -> None:
    """Store each group's dataclass in Hydra's ConfigStore as ``schema/<group>`` (a YAML of
    the group starts from it: ``defaults: [/schema/<group>@_here_, _self_]``)."""
    from hydra.core.config_store import ConfigStore
    from omegaconf import OmegaConf

    cs = ConfigStore.instance()
    for group, cls in SCHEMAS.items():
        node = OmegaConf.structured(cls)
        OmegaConf.set_readonly(node, False)     # the dataclasses are frozen; a YAML overrides them
        cs.store(group="schema", name=group, node=node)


register_schemas()

CONF_DIR = Path(__file__).resolve().parent.parent / "conf"
CONFIG_NAME = "config"

#: top-level keys that bench keeps for itself (never passed to hoverform)
BENCH_KEYS = ("task", "viewer", "redo", "retry_failed", "reuse", "log_rerun", "seed", "study", "experiment", "rep")
#: top-level keys of the tracker callbacks (hydra/callbacks=mlflow: bench/mlflow.py); not part of a run
TRACKER_KEYS = ("mlflow",)
TASKS = ("run", "size")
#: reuse=current: resume keeps only records of this hoverform source; stale: of any
REUSE = ("current", "stale")
#: top-level keys of hoverform.RunConfig
RUN_KEYS = tuple(f.name for f in RunConfig.__dataclass_fields__.values())

ENV_N_JOBS = "BENCH_N_JOBS"
ENV_PARALLEL = "BENCH_PARALLEL"
MAX_NAME = 120


class BadConfig(Exception):
    """A configuration problem found before any run (one line; exit code 2)."""


# --------------------------------------------------------------------------- translation


def split_config(container: dict) -> tuple[dict, dict]:
    """(run dict for hoverform, bench-only dict) of a resolved bench config."""
    extra = sorted(set(container) - set(RUN_KEYS) - set(BENCH_KEYS) - set(TRACKER_KEYS))
    if extra:
        raise ConfigError(extra[0], container[extra[0]],
                          f"unknown field (run fields: {', '.join(RUN_KEYS)}; bench fields: {', '.join(BENCH_KEYS)})")
    run = {k: v for k, v in container.items() if k in RUN_KEYS}
    bench = {k: container.get(k) for k in BENCH_KEYS}
    return run, bench


@dataclass(frozen=True)
class BenchConfig:
    """bench's own top-level keys (``BENCH_KEYS``, never passed to hoverform), checked on
    construction (ConfigError names the key); conf/config.yaml documents each."""

    task: str = "run"                 # run: the closed loop; size: only build the NLP and count it
    viewer: bool = False              # spawn a rerun viewer for each run
    redo: bool = False                # ignore existing complete results
    retry_failed: bool = False        # on resume, run failed jobs again
    reuse: str = "current"            # on resume, keep records of this hoverform source only; stale: of any
    log_rerun: bool = True            # write run.rrd
    seed: int | None = 0              # seeds Python's and NumPy's global generators before each job
    study: str | None = None          # set by bench for the jobs of an experiment
    experiment: dict | None = None    # {name, description, studies, repeat}
    rep: int | None = None            # set by bench for the repetitions of an experiment

    def __post_init__(self):
        check_choice("task", self.task, TASKS)
        for k in ("viewer", "redo", "retry_failed", "log_rerun"):
            check_bool(k, getattr(self, k))
        check_choice("reuse", self.reuse, REUSE)
        seed = self.seed
        if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int) or seed < 0):
            raise ConfigError("seed", seed, "must be a non-negative integer or null")
        if self.study is not None and not isinstance(self.study, str):
            raise ConfigError("study", self.study, "must be a study name")
        rep = self.rep
        if rep is not None and (isinstance(rep, bool) or not isinstance(rep, int) or rep < 1):
            raise ConfigError("rep", rep, "must be a repetition number >= 1 or null")
        if self.experiment is not None:
            _check_experiment(self.experiment)

    def as_dict(self) -> dict:
        return {f.name: getattr(self, f.name) for f in fields(self)}


def _check_experiment(exp) -> None:
    if not isinstance(exp, dict):
        raise ConfigError("experiment", exp, "must be a mapping {name, description, studies}")
    unknown = sorted(set(exp) - {"name", "description", "studies", "repeat"})
    if unknown:
        raise ConfigError(f"experiment.{unknown[0]}", exp[unknown[0]], "unknown field (name, description, studies, repeat)")
    _repeat(exp.get("repeat"))
    studies = exp.get("studies") or {}
    if not isinstance(studies, dict):
        raise ConfigError("experiment.studies", studies, "must be a mapping {study: {key: values}}")
    for name, params in studies.items():
        if params is not None and not isinstance(params, dict):
            raise ConfigError(f"experiment.studies.{name}", params, "must be a mapping {key: values}")


def check_bench(bench: dict) -> BenchConfig:
    """The bench-only keys of a resolved config (a null is the default, but seed's null
    means unseeded) as a BenchConfig; ConfigError names the key."""
    given = {k: v for k, v in bench.items() if v is not None or k == "seed"}
    return BenchConfig(**given)


def translate(container: dict, check: bool = True, prepare: bool = False) -> tuple[RunConfig, BenchConfig]:
    """Resolved bench config (plain dict) -> (hoverform RunConfig, BenchConfig).

    Raises ConfigError (one line, naming the field) for anything invalid,
    including a solver plug-in that is unknown or not installed here, or one of
    its options. ``check=False`` skips ``hoverform.validate`` (the job: its run
    validates once, and the sweep validated every job before launch). ``prepare``:
    the job runs next in this process (``hoverform.validate``'s prepare: its code
    compiles beside the tables).
    """
    run, bench = split_config(container)
    bench = check_bench(bench)
    cfg = from_dict(run)
    from hoverform import validate

    if check and bench.task == "run":
        validate(cfg, prepare=prepare)    # path, formation, references, gains, solver plug-in and its options
    return cfg, bench


def _repeat(value) -> int:
    """``experiment.repeat`` as a count (null: 1); ConfigError otherwise."""
    if value is None:
        return 1
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise ConfigError("experiment.repeat", value, "must be an integer >= 1")
    return value


def run_id(cfg: RunConfig, bench: BenchConfig) -> str:
    """Hash of everything that determines a job's result."""
    return records.config_hash({"run": to_dict(cfg), "task": bench.task, "seed": bench.seed})


def one_line(exc: BaseException, limit: int = 400) -> str:
    """An exception as one line: the meaningful lines of its message (and cause)."""
    lines: list[str] = []
    options: list[str] = []
    for e in (exc, exc.__cause__):
        if e is None:
            continue
        for raw in str(e).splitlines():
            line = raw.strip()
            if line.startswith("Config search path"):
                break
            if raw.startswith("\t") and lines and lines[-1].startswith("Available options"):
                options.append(line)
                continue
            if (not line or line.startswith(("full_key:", "object_type=", "reference_type=", "See https://"))
                    or line in lines):
                continue
            lines.append(line.rstrip("."))
    if options:
        i = next(k for k, line in enumerate(lines) if line.startswith("Available options"))
        lines[i] = f"{lines[i].rstrip(':')}: {', '.join(options)}"
    text = "; ".join(lines) or type(exc).__name__
    override = getattr(exc, "override", None)
    if isinstance(override, str) and override not in text:
        text = f"bad override {override!r}: {text}"
    return text if len(text) <= limit else text[:limit - 3] + "..."
