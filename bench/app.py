"""The bench app: ``python -m bench [overrides]`` (Hydra, config in ``conf/``).

How a sweep runs
----------------
1. Compose the primary config (``conf/config.yaml``, ``hydra.mode: MULTIRUN``)
   with the command-line overrides.
2. Plan the jobs. Without an experiment: the cartesian product of
   ``hydra.sweeper.params`` (the default solver list) and the command-line
   overrides, key by key as Hydra's basic sweeper does (a command-line value
   for the same key wins). With ``+experiment=NAME``: the union, over the
   experiment's ``experiment.studies`` ({study: {key: values}}), of each study's
   cartesian product with the command-line overrides (these apply to every study
   and win over a study's value for the same key; ``hydra.sweeper.params`` does
   not apply). Every job of an experiment carries ``study=<name>``. With
   ``experiment.repeat: R`` (default 1) every job runs R times, interleaved:
   first repetition 1 of every job, then repetition 2, ...; a repetition
   carries ``rep=<r>`` (kept in its record) and its folder ends in ``_rep-<r>``.
3. Validate every job before anything runs: compose it with Hydra, resolve it,
   translate it to ``hoverform.RunConfig`` (``hoverform.config.from_dict``) and
   check the bench-only keys and the solver plug-in. The first bad job ends the
   command with a one-line message naming the field, exit code 2, and no folder
   is created.
4. Launch all jobs in ONE call of the configured Hydra launcher (basic by
   default; ``hydra/launcher=joblib`` for throughput) under one sweep dir. Each
   job's folder (``hydra.sweep.subdir``, set by bench) is named after the
   job's override choices: ``solver-sqp``, ``study-cases_scenario-failure``.
   Hydra's ``.hydra/`` folder is kept in each job folder.

bench drives the launcher itself instead of Hydra's sweeper because a custom
sweeper has to be a ``hydra_plugins`` package; the planning and validation here
are a few functions, and any Hydra launcher works unchanged (they all take a
list of override lists). Hydra's own commands (``--help``, ``--cfg``,
``--info``, shell completion) go through Hydra unchanged.

Each job (:func:`job`) writes ``config.yaml``, ``steps.parquet``, ``run.rrd``
and last, atomically, ``result.json`` (see :mod:`bench.records`), then rebuilds
the sweep's ``summary.parquet``/``summary.csv`` from the job folders. A job that
raises writes a ``failed`` record and the sweep goes on. A job whose folder holds
a complete record for the same ``run_id`` and made by the same hoverform source
(``code_hash``) is skipped (resume) unless ``redo=true``; a record from other
code runs again unless ``reuse=stale``; ``retry_failed=true`` runs failed ones
again.

Exit codes: 0 when the sweep ran (failed jobs included: their records say so),
2 for a bad config (or a launcher that cannot start) before any run, 1 when the
launcher itself broke mid-sweep, 130 on Ctrl-C (resume with the same command
and ``hydra.sweep.dir``).
"""

from __future__ import annotations

import itertools
import os
import random
import sys
import time
import traceback
from collections import OrderedDict
from contextlib import contextmanager
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path

import numpy as np
from omegaconf import DictConfig, OmegaConf, open_dict

from bench import records
from bench.progress import Fanout, Progress
from hoverform.config import RunConfig, from_dict, to_dict
from hoverform.errors import ConfigError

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


def check_bench(bench: dict) -> dict:
    """Validate (and default) the bench-only keys; ConfigError names the field."""
    out = dict(bench)
    defaults = {"task": "run", "viewer": False, "redo": False, "retry_failed": False,
                "reuse": "current", "log_rerun": True, "seed": 0}
    for k, v in defaults.items():
        if out.get(k) is None and k != "seed":
            out[k] = v
    if out["task"] not in TASKS:
        raise ConfigError("task", out["task"], f"must be one of {', '.join(TASKS)}")
    for k in ("viewer", "redo", "retry_failed", "log_rerun"):
        if not isinstance(out[k], bool):
            raise ConfigError(k, out[k], "must be true or false")
    if out["reuse"] not in REUSE:
        raise ConfigError("reuse", out["reuse"], f"must be one of {', '.join(REUSE)}")
    seed = out.get("seed")
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int) or seed < 0):
        raise ConfigError("seed", seed, "must be a non-negative integer or null")
    if out.get("study") is not None and not isinstance(out["study"], str):
        raise ConfigError("study", out["study"], "must be a study name")
    rep = out.get("rep")
    if rep is not None and (isinstance(rep, bool) or not isinstance(rep, int) or rep < 1):
        raise ConfigError("rep", rep, "must be a repetition number >= 1 or null")
    exp = out.get("experiment")
    if exp is not None:
        if not isinstance(exp, dict):
            raise ConfigError("experiment", exp, "must be a mapping {name, description, studies}")
        unknown = sorted(set(exp) - {"name", "description", "studies", "repeat"})
        if unknown:
            raise ConfigError(f"experiment.{unknown[0]}", exp[unknown[0]],
                              "unknown field (name, description, studies, repeat)")
        _repeat(exp.get("repeat"))
        studies = exp.get("studies") or {}
        if not isinstance(studies, dict):
            raise ConfigError("experiment.studies", studies, "must be a mapping {study: {key: values}}")
        for name, params in studies.items():
            if params is not None and not isinstance(params, dict):
                raise ConfigError(f"experiment.studies.{name}", params, "must be a mapping {key: values}")
    return out


def translate(container: dict, check: bool = True) -> tuple[RunConfig, dict]:
    """Resolved bench config (plain dict) -> (hoverform RunConfig, bench keys).

    Raises ConfigError (one line, naming the field) for anything invalid,
    including a solver plug-in that is unknown or not installed here, or one of
    its options. ``check=False`` skips ``hoverform.validate`` (the job: its run
    validates once, and the sweep validated every job before launch).
    """
    run, bench = split_config(container)
    bench = check_bench(bench)
    cfg = from_dict(run)
    from hoverform import validate

    if check and bench["task"] == "run":
        validate(cfg)    # path, formation, references, gains, solver plug-in and its options
    return cfg, bench


def run_id(cfg: RunConfig, bench: dict) -> str:
    """Hash of everything that determines a job's result."""
    return records.config_hash({"run": to_dict(cfg), "task": bench["task"], "seed": bench.get("seed")})


# --------------------------------------------------------------------------- planning


@dataclass
class Job:
    name: str                          # folder under the sweep dir
    pairs: list                        # [(key, value string)] task overrides
    study: str | None = None

    @property
    def overrides(self) -> list[str]:
        return [f"{k}={v}" for k, v in self.pairs]


def _value_str(value) -> str:
    """A YAML value of experiment.studies as an override value (lists sweep)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if value is None:
        return "null"
    if isinstance(value, (list, tuple)):
        return ",".join(_value_str(v) for v in value)
    return str(value)


def _expand(parsed) -> list[list[tuple[str, str]]]:
    """Cartesian product of parsed overrides, key by key (later keys win, in place)."""
    final: OrderedDict[str, list] = OrderedDict()
    for o in parsed:
        key = o.get_key_element()
        if o.is_sweep_override():
            if not o.is_discrete_sweep():
                raise BadConfig(f"{key}: only comma lists, choice() and range() can be swept here")
            final[key] = [(key, v) for v in o.sweep_string_iterator()]
        else:
            final[key] = [(key, o.get_value_element_as_str())]
    return [list(x) for x in itertools.product(*final.values())]


def _safe(text: str) -> str:
    out = "".join(c if (c.isalnum() or c in "._-") else "_" for c in text.strip("'\""))
    return out.strip("_") or "_"


def job_name(pairs, name_keys) -> str:
    """Folder name of a job: ``key-value`` of its ``name_keys``, joined by ``_``."""
    items = [f"{_safe(k.lstrip('+~'))}-{_safe(v.lower() if v in ('True', 'False') else v)}"
             for k, v in pairs if k in name_keys]
    name = "_".join(items) or "job"
    if len(name) > MAX_NAME:
        name = name[:MAX_NAME - 9] + "_" + records.config_hash(name)[:8]
    return name


def _repeat(value) -> int:
    """``experiment.repeat`` as a count (null: 1); ConfigError otherwise."""
    if value is None:
        return 1
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise ConfigError("experiment.repeat", value, "must be an integer >= 1")
    return value


def plan(cfg: DictConfig, parser) -> list[Job]:
    """The jobs of the sweep ``cfg`` (composed in MULTIRUN mode), in launch order."""
    cli = list(OmegaConf.to_container(cfg.hydra.overrides.task, resolve=False))
    cli_parsed = parser.parse_overrides(cli)
    cli_sweeps = {o.get_key_element() for o in cli_parsed if o.is_sweep_override()}
    experiment = cfg.get("experiment")
    groups: list[tuple[str | None, list[str]]] = []
    if experiment is not None and experiment.get("studies"):
        studies = OmegaConf.to_container(experiment.studies, resolve=True)
        for study, params in studies.items():
            params = params or {}
            groups.append((str(study), [f"study={study}"]
                           + [f"{k}={_value_str(v)}" for k, v in params.items()]))
    else:
        params = cfg.hydra.sweeper.get("params") or {}
        groups.append((None, [f"{k}={v}" for k, v in params.items()]))

    jobs, seen, names = [], set(), {}
    for study, own in groups:
        own_parsed = parser.parse_overrides(own)
        keys = {o.get_key_element() for o in own_parsed} | cli_sweeps
        expanded = _expand(own_parsed + cli_parsed)
        values: dict[str, set] = {}
        for pairs in expanded:
            for k, v in pairs:
                values.setdefault(k, set()).add(v)
        # name a job after the keys that vary in its (sub-)sweep, and its study;
        # a sweep of one job is named after all its sweep keys
        varying = {k for k in keys if len(values.get(k, ())) > 1}
        name_keys = (varying | {"study"}) if varying else keys
        for pairs in expanded:
            key = tuple(sorted(pairs))
            if key in seen:
                continue
            seen.add(key)
            name = job_name(pairs, name_keys & keys)
            if name in names:
                name = f"{name}_{records.config_hash(list(key))[:8]}"
            names[name] = pairs
            jobs.append(Job(name=name, pairs=pairs, study=study))
    repeat = _repeat(experiment.get("repeat")) if experiment is not None else 1
    if repeat > 1:      # interleaved: repetition r of every job before repetition r + 1 of any
        jobs = [Job(name=f"{j.name}_rep-{r}", pairs=j.pairs + [("rep", str(r))], study=j.study)
                for r in range(1, repeat + 1) for j in jobs]
    return jobs


def _quote(text: str) -> str:
    return "'" + text.replace("\\", "\\\\").replace("'", "\\'") + "'"


def _launch_overrides(j: Job, sweep_dir: Path, n_jobs: int, parallel: bool) -> list[str]:
    return j.overrides + [f"hydra.sweep.dir={_quote(str(sweep_dir))}", f"hydra.sweep.subdir={j.name}"]


def _env_overrides(n_jobs: int, parallel: bool) -> list[str]:
    """Hydra overrides that every job gets (via the master config): the job count
    and whether jobs run in parallel, as environment variables of the job."""
    return [f"++hydra.job.env_set.{ENV_N_JOBS}={n_jobs}", f"++hydra.job.env_set.{ENV_PARALLEL}={int(parallel)}"]


# --------------------------------------------------------------------------- errors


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


def _fail(message: str) -> None:
    sys.stderr.write(f"bench: error: {message}\n")
    sys.stderr.flush()
    raise SystemExit(2)


# --------------------------------------------------------------------------- the job


def _label(overrides) -> str:
    shown = [o for o in overrides if not o.lstrip("+").startswith(("experiment=", "study="))]
    return " ".join(shown)


def _rerun_observer(path: Path, viewer: bool):
    from bench.rerun_log import RerunObserver

    return RerunObserver(path, viewer=viewer)


def _identity(cfg: RunConfig, bench: dict, rid: str) -> dict:
    m = cfg.mpc
    exp = bench.get("experiment") or {}
    return {
        "schema_version": records.SCHEMA_VERSION, "run_id": rid, "task": bench["task"],
        "study": bench.get("study"), "experiment": exp.get("name"), "rep": bench.get("rep"),
        "scenario": cfg.scenario.name, "solver": cfg.solver.id,
        "formulation": m.formulation, "decomposition": m.decomposition, "nodes": m.nodes,
        "n_points": m.n_points, "horizon_m": float(m.horizon), "sample_time_s": float(m.sample_time),
        "offset": cfg.reference.offset, "warm_start": m.warm_start,
        "velocity_updater": cfg.velocity_updater.enabled, "vehicle": cfg.vehicle.name,
        "formation_kind": cfg.formation.kind, "formation_size": cfg.formation.size,
        "n_vehicles": cfg.formation.size + 1, "max_steps": cfg.max_steps, "seed": bench.get("seed"),
        "mpc_name": m.name, "updater_name": cfg.velocity_updater.name,
        "mass_scale": float(cfg.plant.mass_scale), "drag_scale": float(cfg.plant.drag_scale),
        "position_noise_m": float(cfg.plant.position_noise),
    }


#: record keys that the library's summary may not overwrite
_PROTECTED = set(records.REQUIRED_KEYS) - set(records.FIGURE_KEYS) - {"n_vehicles", "n_steps", "status", "error"}


def _merge(record: dict, figures: dict) -> dict:
    """Copy the library's flat figures into ``record``; a figure whose key bench owns
    (e.g. the run's own ``wall_time_s``) is kept as ``run_<key>``."""
    for k, v in records.flat_safe(figures).items():
        record[f"run_{k}" if k in _PROTECTED else k] = v
    return record


def _conform(record: dict) -> dict:
    """Lossless type fixes (integral floats for integer keys, numbers for floats)."""
    for key, types in records.REQUIRED_KEYS.items():
        v = record.get(key)
        if int in types and float not in types and isinstance(v, float) and v.is_integer():
            record[key] = int(v)
    return record


def _status(summary: dict) -> tuple[str, str | None]:
    status = summary.get("status", "ok")
    error = summary.get("error")
    if status in records.STATUSES:
        if status == "failed" and not error:
            error = "run ended with status failed"
        return status, (str(error) if error else None)
    return "failed", f"run ended with status {status!r}" + (f": {error}" if error else "")


def _code_to_match(bench: dict) -> str | None:
    """The code hash a record must have to be reused: this source's, or None (any) with reuse=stale."""
    return None if bench.get("reuse") == "stale" else records.code_hash()


def job(cfg: DictConfig) -> dict:
    """One Hydra job: run (or size) one config, write its folder. Never raises for
    a failing run: the record says ``failed`` and why."""
    from hydra.core.hydra_config import HydraConfig
    from hydra.types import RunMode

    hc = HydraConfig.get()
    job_dir = Path(hc.runtime.output_dir)
    sweep = hc.mode == RunMode.MULTIRUN
    sweep_dir = Path(hc.sweep.dir).resolve() if sweep else None
    n_jobs = os.environ.get(ENV_N_JOBS, "?") if sweep else "1"
    index = (hc.job.num + 1) if sweep and hc.job.get("num") is not None else 1
    prefix = f"[job {index}/{n_jobs}]" + (f" {cfg.study}:" if cfg.get("study") else "")
    label = _label(list(hc.overrides.task))
    prefix = f"{prefix} {label}".rstrip()
    parallel = os.environ.get(ENV_PARALLEL) == "1"
    out = sys.stdout

    t0 = time.perf_counter()
    started_at = datetime.now(timezone.utc).isoformat(timespec="seconds")
    container = OmegaConf.to_container(cfg, resolve=True)
    try:
        run_cfg, bench = translate(container, check=False)    # the run validates (once)
        rid, bad = run_id(run_cfg, bench), None
    except Exception as exc:  # noqa: BLE001 - validated before launch; recorded if it happens anyway
        run_cfg, bad = RunConfig(), exc
        bench = {"task": "run", "viewer": False, "redo": True, "retry_failed": False, "reuse": "current",
                 "log_rerun": False, "seed": None, "study": container.get("study"), "experiment": None}
        rid = records.config_hash(container)
    name = job_dir.name if sweep else str(job_dir)

    code = records.code_hash()
    state = "missing" if bench["redo"] else records.resume_state(
        job_dir, rid, accept_failed=not bench["retry_failed"], code=_code_to_match(bench))
    if state == "complete":
        kept = records.read_result(job_dir).get("code_hash")
        out.write(f"{prefix}  complete ({rid}), skipped"
                  + (f" (reuse=stale: its code {kept or 'unknown'}, now {code})" if kept != code else "") + "\n")
        out.flush()
        if sweep_dir is not None:
            records.write_summary(sweep_dir)
        return {"status": "skipped", "run_id": rid, "job_dir": name}
    if state == "stale":
        kept = records.read_result(job_dir).get("code_hash")
        out.write(f"{prefix}  record from other hoverform code ({kept or 'no code_hash'}, now {code}): "
                  f"run again (reuse=stale keeps it)\n")
        out.flush()

    job_dir.mkdir(parents=True, exist_ok=True)
    for stale in (records.RESULT_FILE, records.STEPS_FILE, records.RRD_FILE, records.TRACEBACK_FILE):
        (job_dir / stale).unlink(missing_ok=True)

    seed = bench.get("seed")
    if seed is not None:
        random.seed(seed)
        np.random.seed(seed % 2**32)

    record = _identity(run_cfg, bench, rid)
    if bad is not None:     # identity of what could not be translated: the names it asked for
        for key in ("scenario", "solver"):
            group = container.get(key)
            if isinstance(group, dict) and isinstance(group.get("name"), str):
                record[key] = group["name"]
    record.update({"status": "ok", "error": None, "n_steps": 0, "job_dir": name, "started_at": started_at})
    record.update({k: None for k in records.FIGURE_KEYS})
    progress = Progress(prefix, out, tty=False if parallel else None, max_steps=run_cfg.max_steps)
    fan = None
    try:
        records.write_config(job_dir, OmegaConf.to_yaml(OmegaConf.create(container)))
        if bad is not None:
            raise bad
        if bench["task"] == "size":
            from hoverform.run import nlp_sizes

            sizes = nlp_sizes(run_cfg)
            _merge(record, sizes)
            record["n_steps"] = 0
            progress.message("nlp: " + ", ".join(f"{k.removeprefix('nlp_')} {sizes[k]}" for k in
                                                 ("nlp_variables", "nlp_constraints", "nlp_nonzeros") if k in sizes))
        else:
            from hoverform.result import STEP_COLUMNS
            from hoverform.run import run

            rerun = _rerun_observer(job_dir / records.RRD_FILE, bench["viewer"]) if bench["log_rerun"] else None
            fan = _Ended(Fanout(progress, rerun))
            # steps.parquet is streamed in row groups (memory flat in the steps), in place once the run ends
            result = run(run_cfg, observer=fan, seed=seed, sink=records.StepsWriter(job_dir, STEP_COLUMNS))
            if not fan.ended:
                fan.on_end(result, None)
            _merge(record, result.summary)
            record["status"], record["error"] = _status(result.summary)
    except Exception as exc:  # noqa: BLE001 - a failing job must not stop the sweep
        if fan is not None and not fan.ended:
            try:
                fan.on_end(None, exc)
            except Exception:  # noqa: BLE001 - the run's own error is the one to report
                pass
        record.update({k: None for k in records.FIGURE_KEYS})
        record.update(status="failed", error=f"{type(exc).__name__}: {one_line(exc)}",
                      n_steps=progress.steps)
        records.write_traceback(job_dir, traceback.format_exc())
        if fan is None:
            progress.message(f"failed: {record['error']}")
    record.update(records.provenance())
    record["code_hash"] = code
    record["wall_time_s"] = time.perf_counter() - t0
    record = _conform(record)
    try:
        records.write_result(job_dir, record)
    except ValueError as exc:       # the library returned something the contract cannot hold
        minimal = {k: record.get(k) for k in records.REQUIRED_KEYS}
        minimal.update({k: None for k in records.FIGURE_KEYS}, status="failed",
                       error=f"bench could not record the result: {one_line(exc)}")
        records.write_result(job_dir, minimal)
        record = minimal
    if sweep_dir is not None:
        records.write_summary(sweep_dir)
    return {"status": record["status"], "run_id": rid, "job_dir": name}


class _Ended:
    """Wraps an observer and remembers whether on_end was called."""

    def __init__(self, inner):
        self.inner, self.ended = inner, False

    def on_start(self, info):
        self.inner.on_start(info)

    def on_step(self, data):
        self.inner.on_step(data)

    def on_end(self, result, error):
        self.ended = True
        self.inner.on_end(result, error)


# --------------------------------------------------------------------------- main


def _validate(hydra, master: DictConfig, jobs: list[Job], launch: list[list[str]]) -> list[str]:
    """Compose (with the overrides it will be launched with), resolve and translate
    every job; BadConfig on the first bad one. Returns the run_id of each job."""
    from hydra.core.hydra_config import HydraConfig

    ids = []
    for i, j in enumerate(jobs):
        where = f"job {i + 1}/{len(jobs)} ({_label(j.overrides) or 'defaults'})" if len(jobs) > 1 else ""
        try:
            jc = hydra.config_loader.load_sweep_config(master, launch[i])
            HydraConfig.instance().set_config(jc)
            with open_dict(jc):
                del jc["hydra"]
            container = OmegaConf.to_container(jc, resolve=True)
            cfg, bench = translate(container)
        except (ConfigError, BadConfig) as exc:
            raise BadConfig((f"{where}: " if where else "") + one_line(exc)) from None
        except Exception as exc:  # noqa: BLE001 - Hydra/OmegaConf composition errors
            if os.environ.get("HYDRA_FULL_ERROR") == "1":
                raise
            raise BadConfig((f"{where}: " if where else "") + one_line(exc)) from None
        ids.append(run_id(cfg, bench))
    return ids


@dataclass
class PlannedSweep:
    """A planned and validated sweep, ready to launch."""

    master: DictConfig                 # the composed MULTIRUN config
    jobs: list                         # [Job]
    launch: list                       # override list of each job as launched
    run_ids: list                      # run_id of each job
    sweep_dir: Path
    parallel: bool                     # a launcher other than the basic one


def prepare(hydra, overrides: list[str], config_name: str = CONFIG_NAME,
            with_log_configuration: bool = False) -> PlannedSweep:
    """Compose, plan and validate the sweep of ``overrides`` (BadConfig if anything is wrong).
    Nothing is written."""
    from hydra.core.override_parser.overrides_parser import OverridesParser
    from hydra.types import RunMode

    try:
        master = hydra.compose_config(config_name=config_name, overrides=list(overrides),
                                      run_mode=RunMode.MULTIRUN, with_log_configuration=with_log_configuration)
        sweeper_target = str(master.hydra.sweeper.get("_target_", ""))
        if not sweeper_target.endswith("BasicSweeper"):
            raise BadConfig(f"hydra/sweeper={sweeper_target}: bench plans sweeps itself; use the basic sweeper")
        parser = OverridesParser.create(config_loader=hydra.config_loader)
        jobs = plan(master, parser)
        sweep_dir = Path(str(master.hydra.sweep.dir)).expanduser().resolve()
        launcher_target = str(master.hydra.launcher.get("_target_", ""))
        parallel = not launcher_target.endswith("BasicLauncher")
        with open_dict(master.hydra):
            master.hydra.overrides.hydra = (list(master.hydra.overrides.hydra)
                                            + _env_overrides(len(jobs), parallel))
        launch = [_launch_overrides(j, sweep_dir, len(jobs), parallel) for j in jobs]
        ids = _validate(hydra, master, jobs, launch)
    except BadConfig:
        raise
    except Exception as exc:  # noqa: BLE001 - composition errors: one line
        if os.environ.get("HYDRA_FULL_ERROR") == "1":
            raise
        text, keys = one_line(exc), [o.split("=", 1)[0].lstrip("+~") for o in overrides if "=" in o]
        if not any(k in text for k in keys if not k.startswith("hydra")):    # e.g. Hydra's "Got int" for mpc=3
            text += f" (overrides: {' '.join(o for o in overrides if not o.startswith('hydra.'))})"
        raise BadConfig(text) from None
    return PlannedSweep(master, jobs, launch, ids, sweep_dir, parallel)


@contextmanager
def hydra_session(config_dir: Path | str = CONF_DIR, extra_dir: str | None = None):
    """A Hydra instance on ``config_dir`` (GlobalHydra is cleared on exit)."""
    from hydra import version
    from hydra._internal.hydra import Hydra
    from hydra._internal.utils import create_config_search_path
    from hydra.core.global_hydra import GlobalHydra

    version.setbase("1.3")
    search_path = create_config_search_path(f"file://{Path(config_dir).resolve()}")
    if extra_dir is not None:
        from hydra.core.config_search_path import SearchPathQuery

        search_path.prepend(provider="command-line", path=f"file://{os.path.abspath(extra_dir)}",
                            anchor=SearchPathQuery(provider="schema"))
    GlobalHydra.instance().clear()
    hydra = Hydra.create_main_hydra2(task_name="bench", config_search_path=search_path)
    try:
        yield hydra
    finally:
        GlobalHydra.instance().clear()


def _sweep(hydra, args, config_name: str) -> int:
    from hydra._internal.callbacks import Callbacks
    from hydra.core.plugins import Plugins
    from hydra.core.utils import JobStatus
    from hydra.types import HydraContext

    try:
        sw = prepare(hydra, args.overrides, config_name, with_log_configuration=True)
    except BadConfig as exc:
        _fail(str(exc))
    master, jobs, launch, ids, sweep_dir = sw.master, sw.jobs, sw.launch, sw.run_ids, sw.sweep_dir

    n = len(jobs)
    reuse = master.get("reuse") or "current"
    code = records.code_hash() if reuse != "stale" else None
    states = [records.resume_state(sweep_dir / j.name, rid, code=code) for j, rid in zip(jobs, ids)]
    done, stale = states.count("complete"), states.count("stale")
    redo = bool(master.get("redo"))
    exp = master.get("experiment")
    what = f"experiment {exp.name}" if exp is not None and exp.get("studies") else "sweep"
    notes = ([f"{done} already complete{', redone' if redo else ''}"] if done else []) + (
        [f"{stale} from other hoverform code (now {records.code_hash()}), {'redone' if redo else 'run again'}"]
        if stale else [])
    print(f"bench: {what}: {n} job{'s' * (n != 1)} -> {sweep_dir}"
          + (f" ({'; '.join(notes)})" if notes else ""), flush=True)

    callbacks = Callbacks(master)
    try:
        launcher = Plugins.instance().instantiate_launcher(
            hydra_context=HydraContext(config_loader=hydra.config_loader, callbacks=callbacks),
            task_function=job, config=master)
    except Exception as exc:  # noqa: BLE001 - e.g. no Slurm here: one line, before any folder
        if os.environ.get("HYDRA_FULL_ERROR") == "1":
            raise
        _fail(f"hydra/launcher: {master.hydra.launcher.get('_target_')} cannot start here: "
              f"{type(exc).__name__}: {one_line(exc)}")
    sweep_dir.mkdir(parents=True, exist_ok=True)
    OmegaConf.save(master, sweep_dir / records.MULTIRUN_FILE)
    callbacks.on_multirun_start(config=master, config_name=config_name)
    batch = master.hydra.sweeper.get("max_batch_size") or n
    t0 = time.perf_counter()
    returns = []
    try:
        for start in range(0, n, batch):
            returns.extend(launcher.launch(launch[start:start + batch], initial_job_idx=start))
    except KeyboardInterrupt:
        records.write_summary(sweep_dir)
        sys.stderr.write(f"\nbench: interrupted; to resume, run the same command with "
                         f"hydra.sweep.dir={sweep_dir}\n")
        return 130
    except Exception as exc:  # noqa: BLE001 - the launcher itself broke (jobs never raise)
        if os.environ.get("HYDRA_FULL_ERROR") == "1":
            raise
        records.write_summary(sweep_dir)
        sys.stderr.write(f"bench: error: the launcher {master.hydra.launcher.get('_target_')} failed: "
                         f"{type(exc).__name__}: {one_line(exc)}\n")
        return 1
    callbacks.on_multirun_end(config=master, config_name=config_name)

    df = records.write_summary(sweep_dir)
    skipped = crashed = 0
    for j, r in zip(jobs, returns):
        if r.status == JobStatus.FAILED:
            crashed += 1
            sys.stderr.write(f"bench: job {j.name} crashed: {one_line(r._return_value)}\n")
        elif isinstance(r.return_value, dict) and r.return_value.get("status") == "skipped":
            skipped += 1
    counts = df["status"].value_counts().to_dict() if len(df) else {}
    tally = ", ".join(f"{counts[s]} {s}" for s in records.STATUSES if counts.get(s))
    print(f"bench: {n} jobs in {time.perf_counter() - t0:.1f}s"
          + (f" ({skipped} skipped)" if skipped else "")
          + (f", {crashed} crashed" if crashed else "")
          + f": {tally or 'no records'} -> {sweep_dir / records.SUMMARY_PARQUET}", flush=True)
    return 0


def _single(hydra, args, config_name: str) -> int:
    """hydra.mode=RUN: one job in hydra.run.dir, validated first."""
    from hydra.types import RunMode

    try:
        cfg = hydra.compose_config(config_name=config_name, overrides=args.overrides, run_mode=RunMode.RUN)
        with open_dict(cfg):
            del cfg["hydra"]
        translate(OmegaConf.to_container(cfg, resolve=True))
    except Exception as exc:  # noqa: BLE001 - one line, exit 2
        if os.environ.get("HYDRA_FULL_ERROR") == "1":
            raise
        _fail(one_line(exc))
    hydra.run(config_name=config_name, task_function=job, overrides=args.overrides)
    return 0


def main(argv: list[str] | None = None) -> None:
    """``python -m bench [overrides]``: plan, validate and launch a sweep (exits)."""
    from hydra import version
    from hydra._internal.utils import _run_hydra, get_args_parser
    from hydra.types import RunMode

    version.setbase("1.3")
    parser = get_args_parser()
    args = parser.parse_args(sys.argv[1:] if argv is None else argv)
    hydra_command = (args.help or args.hydra_help or args.cfg or args.info or args.shell_completion
                     or args.resolve or getattr(args, "experimental_rerun", None))
    if hydra_command:
        _run_hydra(args=args, args_parser=parser, task_function=job,
                   config_path=str(CONF_DIR), config_name=CONFIG_NAME)
        return
    config_name = args.config_name or CONFIG_NAME
    config_dir = Path(args.config_path).resolve() if args.config_path else CONF_DIR
    with hydra_session(config_dir, args.config_dir) as hydra:
        mode = hydra.get_mode(config_name=config_name, overrides=args.overrides)
        if args.run or (mode == RunMode.RUN and not args.multirun):
            code = _single(hydra, args, config_name)
        else:
            code = _sweep(hydra, args, config_name)
    sys.exit(code)
