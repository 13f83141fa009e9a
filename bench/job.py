"""One Hydra job (:func:`job`): run (or size) one config and write its folder.

It writes ``config.yaml``, ``steps.parquet`` (streamed), ``run.rrd`` and last,
atomically, ``result.json`` (see :mod:`bench.records`), then rebuilds the
sweep's summary from the job folders. It never raises for a failing run.
"""

from __future__ import annotations

import os
import random
import sys
import time
import traceback
from datetime import datetime, timezone
from pathlib import Path

import numpy as np
from omegaconf import DictConfig, OmegaConf

from bench import records
from bench.progress import Fanout, Progress
from bench.plan import _label
from bench.config import ENV_N_JOBS, ENV_PARALLEL, BenchConfig, one_line, run_id, translate
from hoverform.config import RunConfig

# --------------------------------------------------------------------------- the job


def _rerun_observer(path: Path, viewer: bool):
    from bench.rerun_log import RerunObserver

    return RerunObserver(path, viewer=viewer)


def _identity(cfg: RunConfig, bench: BenchConfig, rid: str) -> dict:
    m = cfg.mpc
    exp = bench.experiment or {}
    return {
        "schema_version": records.SCHEMA_VERSION, "run_id": rid, "task": bench.task,
        "study": bench.study, "experiment": exp.get("name"), "rep": bench.rep,
        "scenario": cfg.scenario.name, "solver": cfg.solver.id,
        "formulation": m.formulation, "decomposition": m.decomposition, "nodes": m.nodes,
        "n_points": m.n_points, "horizon_m": float(m.horizon), "sample_time_s": float(m.sample_time),
        "offset": cfg.reference.offset, "warm_start": m.warm_start,
        "velocity_updater": cfg.velocity_updater.enabled, "vehicle": cfg.vehicle.name,
        "formation_kind": cfg.formation.kind, "formation_size": cfg.formation.size,
        "n_vehicles": cfg.formation.size + 1, "max_steps": cfg.max_steps, "seed": bench.seed,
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
    return None if bench.reuse == "stale" else records.code_hash()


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
        study = container.get("study")
        bench = BenchConfig(redo=True, log_rerun=False, seed=None, study=study if isinstance(study, str) else None)
        rid = records.config_hash(container)
    name = job_dir.name if sweep else str(job_dir)

    code = records.code_hash()
    state = "missing" if bench.redo else records.resume_state(
        job_dir, rid, accept_failed=not bench.retry_failed, code=_code_to_match(bench))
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

    seed = bench.seed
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
        if bench.task == "size":
            from hoverform.run import nlp_sizes

            sizes = nlp_sizes(run_cfg)
            _merge(record, sizes)
            record["n_steps"] = 0
            progress.message("nlp: " + ", ".join(f"{k.removeprefix('nlp_')} {sizes[k]}" for k in
                                                 ("nlp_variables", "nlp_constraints", "nlp_nonzeros") if k in sizes))
        else:
            from hoverform.result import STEP_COLUMNS
            from hoverform.run import run

            rerun = _rerun_observer(job_dir / records.RRD_FILE, bench.viewer) if bench.log_rerun else None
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
