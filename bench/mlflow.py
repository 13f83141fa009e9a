"""MLflow tracking of bench sweeps (optional extra: ``pip install -e ".[mlflow]"``).

The result files stay the source of truth; MLflow is a view of them::

    python -m bench solver=ipopt,sqp hydra/callbacks=mlflow     # log while the sweep runs
    python -m bench.mlflow results/<sweep> [more sweeps]         # import sweeps that exist
    mlflow ui --backend-store-uri sqlite:///results/mlflow.db    # browse them

What a job's run holds
----------------------
- params: the resolved job config (``config.yaml``) flattened to dotted keys
  (``mpc.n_points``); lists and mappings as JSON text. A value longer than
  MLflow's limit is cut with a ``...(N chars, sha H)`` (H: 8 hex digits of the value's hash) suffix and its key
  is listed in the ``bench.truncated_params`` tag (the whole config is the
  ``config.yaml`` artifact).
- metrics: every numeric figure of ``result.json`` (booleans and null figures are
  not numbers), plus per-step histories from ``steps.parquet`` indexed by step:
  ``step/solve_time_s``, ``step/step_time_s`` and ``step/formation_err_m`` (the max
  over the members), the same per-step series as :func:`hoverform.metrics.summarize`.
- tags: ``status`` (ok | off | failed; ``running`` while the job runs), ``study``,
  ``experiment``, ``git_sha``, ``overrides`` (the job's command-line overrides),
  ``error`` for a failed job, and the ``bench.*`` keys below.
- artifacts: ``config.yaml``, ``result.json``, ``steps.parquet``, ``run.rrd``
  (and ``traceback.txt`` of a failed job).

A sweep is a parent run (tag ``bench.kind=sweep``) and its jobs are child runs
(``mlflow.parentRunId``). The callback creates a job's run RUNNING when the job
starts and ends it only when the job's ``result.json`` is written: FINISHED for
status ok/off, FAILED for failed. A job killed mid-way stays RUNNING; the next
resume of the sweep (or an import) marks that run KILLED.

Idempotence: a job's run carries ``bench.key``, a hash of the job folder's
absolute path and the record's ``run_id``, and ``bench.started_at`` (from the
record). Before creating a run the store is searched for it: a finished run of
the same key and start is left as it is, a RUNNING one is completed from the
files. Importing a sweep twice, or importing a sweep that the callback logged,
creates nothing new.

Store: ``mlflow.tracking_uri=...`` (config) or else ``MLFLOW_TRACKING_URI`` (env)
or else the embedded ``sqlite:///results/mlflow.db`` (relative to the working
directory), whose artifacts go under ``mlartifacts/`` beside the database file
(``results/mlartifacts``). Several joblib workers write to one SQLite file at
once: the store is created in the main process before any job starts, and
writes that find the database locked are retried.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import numbers
import os
import random
import re
import sys
import time
import warnings
from datetime import datetime
from pathlib import Path
from typing import Any

from bench import records

DEFAULT_URI = "sqlite:///results/mlflow.db"
ENV_URI = "MLFLOW_TRACKING_URI"
ARTIFACTS_DIR = "mlartifacts"
DEFAULT_EXPERIMENT = "bench"
INSTALL_HINT = 'pip install -e ".[mlflow]"'

TAG_KIND = "bench.kind"              # sweep | job
TAG_KEY = "bench.key"                # hash of (absolute job folder, run_id): searched before creating
TAG_SWEEP = "bench.sweep_dir"
TAG_SWEEP_KEY = "bench.sweep_key"    # hash of the absolute sweep folder
TAG_JOB = "bench.job_dir"
TAG_RUN_ID = "bench.run_id"
TAG_STARTED = "bench.started_at"     # the record's started_at: which attempt of the job this is
TAG_TRUNCATED = "bench.truncated_params"
TAG_PARENT = "mlflow.parentRunId"

#: job files logged as artifacts, when present
ARTIFACTS = (records.CONFIG_FILE, records.RESULT_FILE, records.STEPS_FILE, records.RRD_FILE,
             records.TRACEBACK_FILE)
#: config keys that are not params (Hydra's own node; the tracker's settings, which may hold credentials)
NOT_PARAMS = ("hydra", "mlflow")
#: record keys that are numbers but not figures
NOT_METRICS = ("schema_version",)

RETRY_SECONDS = 120.0


class TrackingError(Exception):
    """The tracker cannot be used (not installed, bad URI, unreachable): one line."""


def require_mlflow():
    """The mlflow module, or TrackingError naming the extra to install."""
    try:
        import mlflow
    except ImportError as exc:
        raise TrackingError(f"MLflow is not installed ({exc}); install the extra: {INSTALL_HINT}") from None
    return mlflow


# --------------------------------------------------------------------------- the store


def tracking_uri(explicit: str | None = None) -> str:
    """``explicit`` (``mlflow.tracking_uri``), else ``$MLFLOW_TRACKING_URI``, else the
    embedded :data:`DEFAULT_URI`. A relative SQLite path is made absolute (workers of
    any launcher, and any working directory, then write the same file)."""
    uri = explicit or os.environ.get(ENV_URI) or DEFAULT_URI
    path = _sqlite_path(uri)
    if path is not None and not path.is_absolute():
        uri = "sqlite:///" + str(path.resolve())
    return uri


def _sqlite_path(uri: str) -> Path | None:
    if not uri.startswith("sqlite:///"):
        return None
    rest = uri[len("sqlite:///"):].split("?", 1)[0]
    if not rest or rest == ":memory:":
        return None
    return Path(rest)


def artifact_root(uri: str) -> Path | None:
    """Where the artifacts of an embedded SQLite store go: ``mlartifacts/`` beside the
    database file. None for any other store (a server decides for itself)."""
    path = _sqlite_path(uri)
    return None if path is None else path.parent / ARTIFACTS_DIR


def _transient(exc: BaseException) -> bool:
    text = f"{type(exc).__name__}: {exc}".lower()
    return "database is locked" in text or "database table is locked" in text or "busy" in text


def _retry(fn, *args, **kwargs):
    """``fn(*args, **kwargs)``, retried with jittered backoff while SQLite says the
    database is locked (several workers writing at once), for up to RETRY_SECONDS."""
    deadline, delay = time.monotonic() + RETRY_SECONDS, 0.05
    while True:
        try:
            return fn(*args, **kwargs)
        except Exception as exc:  # noqa: BLE001 - only transient lock errors are retried
            if not _transient(exc) or time.monotonic() > deadline:
                raise
            time.sleep(delay * random.uniform(0.5, 1.5))
            delay = min(delay * 2, 2.0)


def _one_line(exc: BaseException, limit: int = 300) -> str:
    lines = [ln.strip() for ln in str(exc).splitlines() if ln.strip()]
    text = f"{type(exc).__name__}: {lines[0] if lines else ''}".rstrip(": ")
    return text if len(text) <= limit else text[:limit - 3] + "..."


class Store:
    """An MLflow tracking store (MlflowClient) with the searches bench needs."""

    def __init__(self, uri: str | None = None):
        require_mlflow()
        import logging

        from mlflow import MlflowClient

        for name in ("alembic", "mlflow.store.db.utils"):      # migration chatter on a new database
            logging.getLogger(name).setLevel(logging.WARNING)
        self.uri = tracking_uri(uri)
        path = _sqlite_path(self.uri)
        if path is not None:
            path.parent.mkdir(parents=True, exist_ok=True)
        try:
            self.client = MlflowClient(tracking_uri=self.uri)
        except Exception as exc:  # noqa: BLE001 - e.g. an unknown URI scheme: one line
            raise TrackingError(f"MLflow store {self.uri}: {_one_line(exc)}") from None
        self._experiments: dict[str, str] = {}

    def check(self) -> None:
        """Open the store now (creates and migrates a new SQLite file; reaches a
        server): TrackingError with one line if it cannot be used."""
        try:
            _retry(self.client.search_experiments, max_results=1)
        except Exception as exc:  # noqa: BLE001 - any store problem: one line
            raise TrackingError(f"MLflow store {self.uri}: {_one_line(exc)}") from None

    def experiment_id(self, name: str) -> str:
        """The id of experiment ``name``, created if missing (artifacts under
        ``mlartifacts/<name>`` for the embedded store)."""
        if name in self._experiments:
            return self._experiments[name]
        exp = _retry(self.client.get_experiment_by_name, name)
        if exp is None:
            root = artifact_root(self.uri)
            location = (root / _safe_name(name)).resolve().as_uri() if root is not None else None
            try:
                eid = _retry(self.client.create_experiment, name, artifact_location=location)
            except Exception:  # noqa: BLE001 - another worker created it first
                exp = _retry(self.client.get_experiment_by_name, name)
                if exp is None:
                    raise
                eid = exp.experiment_id
        else:
            if exp.lifecycle_stage == "deleted":
                raise TrackingError(f"MLflow experiment {name!r} is deleted in {self.uri}: restore it "
                                    f"(mlflow experiments restore) or pick another mlflow.experiment_name")
            eid = exp.experiment_id
        self._experiments[name] = eid
        return eid

    def search(self, experiment_id: str, **tags: str) -> list:
        """Active runs of the experiment whose tags have these values, oldest first."""
        where = " and ".join(f"tags.`{k}` = '{v}'" for k, v in tags.items())
        out, token = [], None
        while True:
            page = _retry(self.client.search_runs, [experiment_id], filter_string=where,
                          max_results=1000, order_by=["attributes.start_time ASC"], page_token=token)
            out.extend(page)
            token = page.token
            if not token:
                return out

    def log_batch(self, run_id: str, metrics=(), params=(), tags=()) -> None:
        """log_batch within MLflow's per-call limits (metrics, params and tags in chunks)."""
        from mlflow.utils import validation

        per_params = getattr(validation, "MAX_PARAMS_TAGS_PER_BATCH", 100)
        per_metrics = getattr(validation, "MAX_METRICS_PER_BATCH", 1000)
        metrics, params, tags = list(metrics), list(params), list(tags)
        for i in range(0, len(params), per_params):
            _retry(self.client.log_batch, run_id, params=params[i:i + per_params])
        for i in range(0, len(tags), per_params):
            _retry(self.client.log_batch, run_id, tags=tags[i:i + per_params])
        for i in range(0, len(metrics), per_metrics):
            _retry(self.client.log_batch, run_id, metrics=metrics[i:i + per_metrics])

    def set_tags(self, run_id: str, tags: dict) -> None:
        from mlflow.entities import RunTag

        self.log_batch(run_id, tags=[RunTag(k, v) for k, v in _tags(tags).items()])

    def terminate(self, run_id: str, status: str, end_time: int | None = None) -> None:
        _retry(self.client.set_terminated, run_id, status=status, end_time=end_time)


# --------------------------------------------------------------------------- values


def _limits() -> tuple[int, int, int]:
    """(param value, tag value, key) length limits of the installed MLflow."""
    try:
        from mlflow.utils import validation as v
    except ImportError:
        return 500, 5000, 250
    return (getattr(v, "MAX_PARAM_VAL_LENGTH", 500), getattr(v, "MAX_TAG_VAL_LENGTH", 5000),
            getattr(v, "MAX_ENTITY_KEY_LENGTH", 250))


def _hash(text: str) -> str:
    return hashlib.sha256(text.encode()).hexdigest()[:8]


def truncate(value: str, limit: int) -> str:
    """``value`` cut to ``limit`` characters, with a suffix that says it was cut."""
    if len(value) <= limit:
        return value
    suffix = f"...({len(value)} chars, sha {_hash(value)})"
    return value[:max(limit - len(suffix), 0)] + suffix


_BAD_KEY = re.compile(r"[^\w.\- /]")


def safe_key(key: str) -> str:
    """An MLflow param/metric/tag name: characters outside ``[\\w.- /]`` become ``_``,
    and a name past the length limit is cut with a hash."""
    key = _BAD_KEY.sub("_", str(key)) or "_"
    limit = _limits()[2]
    return key if len(key) <= limit else key[:limit - 9] + "_" + _hash(key)


def _safe_name(name: str) -> str:
    return re.sub(r"[^\w.-]", "_", name) or "_"


def _text(value) -> str:
    return value if isinstance(value, str) else json.dumps(value, sort_keys=True, default=str)


def flatten(config: dict, prefix: str = "") -> dict[str, Any]:
    """A nested mapping as ``{dotted.key: leaf}``; lists and empty mappings are leaves."""
    out: dict[str, Any] = {}
    for k, v in config.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict) and v:
            out.update(flatten(v, key + "."))
        else:
            out[key] = v
    return out


def params_of(config: dict) -> tuple[dict[str, str], list[str]]:
    """(params, keys whose value was cut) of a resolved job config."""
    limit = _limits()[0]
    params, cut = {}, []
    for k, v in flatten({k: v for k, v in config.items() if k not in NOT_PARAMS}).items():
        text = _text(v)
        if len(text) > limit:
            cut.append(k)
        params[safe_key(k)] = truncate(text, limit)
    return params, cut


def _number(v) -> float | None:
    """``v`` as a float when it is a number (not a bool, not null/NaN)."""
    if v is None or isinstance(v, (bool, str)) or type(v).__name__ == "bool_" or not isinstance(v, numbers.Real):
        return None
    x = float(v)
    return None if math.isnan(x) else x


def metrics_of(record: dict, timestamp: int) -> list:
    """Every numeric figure of a record as an MLflow Metric (step 0)."""
    from mlflow.entities import Metric

    out = []
    for k, v in record.items():
        x = _number(v)
        if x is not None and k not in NOT_METRICS:
            out.append(Metric(safe_key(k), x, timestamp, 0))
    return out


def histories_of(steps, timestamp: int) -> list:
    """Per-step Metrics from a steps table: solve time and step time of each step
    (the rows of craft 0 carry the step's figures) and the max formation error
    over the members."""
    from mlflow.entities import Metric

    out = []
    per_step = steps[steps["craft"] == 0].sort_values("step")
    members = steps[~steps["virtual"].astype(bool)]
    series = {
        "step/solve_time_s": per_step.set_index("step")["solve_time"],
        "step/step_time_s": per_step.set_index("step")["t_step"],
        "step/formation_err_m": members.groupby("step")["formation_err"].max(),
    }
    for name, s in series.items():
        for step, value in s.items():
            out.append(Metric(name, float(value), timestamp, int(step)))
    return out


def _tags(tags: dict) -> dict[str, str]:
    limit = _limits()[1]
    return {safe_key(k) if not k.startswith("mlflow.") else k: truncate(str(v), limit)
            for k, v in tags.items() if v is not None}


def _ms(iso: str | None) -> int | None:
    if not iso:
        return None
    try:
        return int(datetime.fromisoformat(iso).timestamp() * 1000)
    except (TypeError, ValueError):
        return None


def job_key(job_dir: Path, run_id: str) -> str:
    return records.config_hash([str(Path(job_dir).resolve()), str(run_id)])


def sweep_key(sweep_dir: Path) -> str:
    return records.config_hash(str(Path(sweep_dir).resolve()))


def _read_yaml(path: Path):
    from omegaconf import OmegaConf

    try:
        return OmegaConf.to_container(OmegaConf.load(path), resolve=False)
    except Exception:  # noqa: BLE001 - a damaged or missing file: no params, the record still counts
        return None


def _shown(overrides) -> str:
    """Overrides as the ``overrides`` tag: space-separated, without the tracker's own
    settings (``mlflow.*``: a server URI may hold credentials)."""
    return " ".join(str(o) for o in overrides if not str(o).lstrip("+~").startswith("mlflow."))


def job_overrides(job_dir: Path) -> str | None:
    """The job's command-line overrides, from Hydra's ``.hydra/overrides.yaml``."""
    ov = _read_yaml(Path(job_dir) / ".hydra" / "overrides.yaml")
    return _shown(ov) if isinstance(ov, list) else None


def experiment_name(explicit: str | None, bench_experiment) -> str:
    """``mlflow.experiment_name`` if set, else the bench experiment's name
    (``+experiment=NAME``), else :data:`DEFAULT_EXPERIMENT`."""
    if explicit:
        return str(explicit)
    if isinstance(bench_experiment, dict) and bench_experiment.get("name"):
        return str(bench_experiment["name"])
    if isinstance(bench_experiment, str) and bench_experiment:
        return bench_experiment
    return DEFAULT_EXPERIMENT


# --------------------------------------------------------------------------- runs


def create_job_run(store: Store, exp_id: str, job_dir: Path, rid: str, config: dict | None,
                   overrides: str | None, parent_id: str | None, start_time: int | None = None):
    """A new RUNNING run for a job, with its params and identity tags."""
    from mlflow.entities import Param

    job_dir = Path(job_dir).resolve()
    params, cut = params_of(config or {})
    tags = {TAG_KIND: "job", TAG_KEY: job_key(job_dir, rid), TAG_SWEEP: str(job_dir.parent),
            TAG_SWEEP_KEY: sweep_key(job_dir.parent), TAG_JOB: job_dir.name, TAG_RUN_ID: rid,
            "overrides": overrides, "status": "running", TAG_PARENT: parent_id,
            TAG_TRUNCATED: ",".join(cut) if cut else None, "mlflow.source.name": "bench"}
    run = _retry(store.client.create_run, exp_id, start_time=start_time, tags=_tags(tags),
                 run_name=job_dir.name)
    store.log_batch(run.info.run_id, params=[Param(k, v) for k, v in params.items()])
    return run.info.run_id


def log_record(store: Store, run_id: str, job_dir: Path, record: dict | None, error: str | None = None) -> str:
    """Fill a job's run from its files and end it: FINISHED (status ok/off) or
    FAILED (failed, or no valid record). Returns the MLflow status."""
    job_dir = Path(job_dir)
    if record is None:
        store.set_tags(run_id, {"status": "failed", "error": error or "no valid result.json"})
        for name in ARTIFACTS:
            if (job_dir / name).is_file():
                _retry(store.client.log_artifact, run_id, str(job_dir / name))
        store.terminate(run_id, "FAILED")
        return "FAILED"
    ts = _ms(record.get("started_at")) or int(time.time() * 1000)
    metrics = metrics_of(record, ts)
    tags = {"status": record.get("status"), "study": record.get("study"), "experiment": record.get("experiment"),
            "git_sha": record.get("git_sha"), "mlflow.source.git.commit": record.get("git_sha"),
            "error": record.get("error"), TAG_STARTED: record.get("started_at")}
    steps_file = job_dir / records.STEPS_FILE
    if steps_file.is_file():
        try:
            import pandas as pd

            metrics += histories_of(pd.read_parquet(steps_file), ts)
        except Exception as exc:  # noqa: BLE001 - a damaged steps file: the record's figures still count
            tags["bench.steps_error"] = _one_line(exc)
    store.set_tags(run_id, tags)
    store.log_batch(run_id, metrics=metrics)
    for name in ARTIFACTS:
        if (job_dir / name).is_file():
            _retry(store.client.log_artifact, run_id, str(job_dir / name))
    status = "FINISHED" if record.get("status") in records.FINISHED else "FAILED"
    wall = _number(record.get("wall_time_s"))
    end = ts + int(wall * 1000) if wall is not None and _ms(record.get("started_at")) else None
    store.terminate(run_id, status, end_time=end)
    return status


def kill_running(store: Store, exp_id: str, key: str) -> int:
    """Mark the RUNNING runs of job ``key`` KILLED (attempts that died); their count."""
    n = 0
    for r in store.search(exp_id, **{TAG_KEY: key}):
        if r.info.status == "RUNNING":
            store.set_tags(r.info.run_id, {"status": "killed"})
            store.terminate(r.info.run_id, "KILLED")
            n += 1
    return n


def sync_job(store: Store, exp_id: str, job_dir: Path, record: dict, parent_id: str | None) -> str:
    """Make the store hold the run of a job's record (the import of one job).

    Returns ``exists`` (a finished run of this key and start is there: nothing
    written), ``completed`` (a RUNNING run of the key was filled and ended) or
    ``created``."""
    job_dir = Path(job_dir).resolve()
    key = job_key(job_dir, record["run_id"])
    runs = store.search(exp_id, **{TAG_KEY: key})
    started = record.get("started_at")
    for r in runs:
        if r.data.tags.get(TAG_STARTED) == started and r.info.status in ("FINISHED", "FAILED"):
            return "exists"
    running = [r for r in runs if r.info.status == "RUNNING"]
    if running:
        for r in running[:-1]:
            store.set_tags(r.info.run_id, {"status": "killed"})
            store.terminate(r.info.run_id, "KILLED")
        log_record(store, running[-1].info.run_id, job_dir, record)
        return "completed"
    config = _read_yaml(job_dir / records.CONFIG_FILE)
    run_id = create_job_run(store, exp_id, job_dir, record["run_id"], config if isinstance(config, dict) else None,
                            job_overrides(job_dir), parent_id, start_time=_ms(started))
    log_record(store, run_id, job_dir, record)
    return "created"


def sweep_run(store: Store, exp_id: str, sweep_dir: Path, overrides: str | None = None,
              start_time: int | None = None) -> tuple[str, bool]:
    """(run id, created) of the parent run of a sweep, created RUNNING if missing."""
    sweep_dir = Path(sweep_dir).resolve()
    found = store.search(exp_id, **{TAG_KIND: "sweep", TAG_SWEEP_KEY: sweep_key(sweep_dir)})
    if found:
        return found[0].info.run_id, False
    tags = {TAG_KIND: "sweep", TAG_SWEEP: str(sweep_dir), TAG_SWEEP_KEY: sweep_key(sweep_dir),
            "overrides": overrides, "mlflow.source.name": "bench"}
    run = _retry(store.client.create_run, exp_id, start_time=start_time, tags=_tags(tags), run_name=sweep_dir.name)
    return run.info.run_id, True


def _sweep_overrides(sweep_dir: Path) -> str | None:
    multirun = _read_yaml(Path(sweep_dir) / records.MULTIRUN_FILE)
    try:
        return _shown(multirun["hydra"]["overrides"]["task"])
    except (TypeError, KeyError):
        return None


def import_sweep(store: Store, sweep_dir, experiment: str | None = None) -> dict:
    """Import a sweep that exists, from its files (:func:`bench.records.collect`).

    Idempotent: jobs already in the store are left as they are. RUNNING runs of
    this sweep's jobs that have no valid record (killed jobs) are marked KILLED,
    so do not import a sweep while it runs. Returns counts and the experiment."""
    sweep_dir = Path(sweep_dir).resolve()
    if not sweep_dir.is_dir():
        raise TrackingError(f"{sweep_dir}: not a folder")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        df = records.collect(sweep_dir)
    rows = [{k: (None if isinstance(v, float) and math.isnan(v) else v) for k, v in row.items()}
            for row in df.to_dict("records")]
    exp_rec = next((r.get("experiment") for r in rows if r.get("experiment")), None)
    name = experiment_name(experiment, exp_rec)
    exp_id = store.experiment_id(name)
    starts = [t for t in (_ms(r.get("started_at")) for r in rows) if t is not None]
    parent_id, parent_new = sweep_run(store, exp_id, sweep_dir, _sweep_overrides(sweep_dir),
                                      start_time=min(starts) if starts else None)
    counts = {"jobs": len(rows), "created": 0, "exists": 0, "completed": 0, "killed": 0,
              "skipped_files": len(caught), "experiment": name, "parent": parent_id}
    keys = set()
    for r in rows:
        job_dir = sweep_dir / str(r["job_dir"])
        keys.add(job_key(job_dir, r["run_id"]))
        counts[sync_job(store, exp_id, job_dir, r, parent_id)] += 1
    for run in store.search(exp_id, **{TAG_KIND: "job", TAG_SWEEP_KEY: sweep_key(sweep_dir)}):
        if run.info.status == "RUNNING" and run.data.tags.get(TAG_KEY) not in keys:
            store.set_tags(run.info.run_id, {"status": "killed"})
            store.terminate(run.info.run_id, "KILLED")
            counts["killed"] += 1
    if parent_new:
        store.terminate(parent_id, "FINISHED")
    return counts


# --------------------------------------------------------------------------- the Hydra callback


def _callback_base():
    try:
        from hydra.experimental.callback import Callback
    except ImportError:     # pragma: no cover - hydra-core is a dependency
        return object
    return Callback


class MLflowCallback(_callback_base()):
    """Hydra callback (``hydra/callbacks=mlflow``): each job an MLflow run, the sweep
    its parent. Runs where the job runs (in the workers of a parallel launcher).

    Tracking problems never stop a sweep nor touch its files: they print one
    ``bench.mlflow: warning:`` line, and ``python -m bench.mlflow SWEEP`` catches
    up later. A store that cannot be opened at all ends the command before any
    job (exit 2)."""

    def __init__(self, tracking_uri: str | None = None, experiment_name: str | None = None):
        self.experiment = experiment_name
        try:
            store = Store(tracking_uri)
            store.check()       # creates/migrates the SQLite file here, before workers write to it
        except TrackingError as exc:
            sys.stderr.write(f"bench: error: hydra/callbacks=mlflow: {exc}\n")
            sys.stderr.flush()
            raise SystemExit(2) from None
        self.uri = store.uri
        self._store: Store | None = store
        self._parents: dict[str, str] = {}
        self._open: dict[str, str] = {}

    def __getstate__(self):     # sent to workers: settings and the parent runs, not the client
        state = dict(self.__dict__)
        state["_store"] = None
        state["_open"] = {}
        return state

    @property
    def store(self) -> Store:
        if self._store is None:
            self._store = Store(self.uri)
        return self._store

    # -- helpers

    def _warn(self, what: str, exc: BaseException) -> None:
        sys.stderr.write(f"bench.mlflow: warning: {what}: {_one_line(exc)} (the result files are intact; "
                         f"python -m bench.mlflow SWEEP_DIR imports them later)\n")
        sys.stderr.flush()

    def _exp_id(self, config) -> str:
        exp = config.get("experiment") if hasattr(config, "get") else None
        from omegaconf import DictConfig, OmegaConf

        if isinstance(exp, DictConfig):
            exp = OmegaConf.to_container(exp, resolve=True)
        return self.store.experiment_id(experiment_name(self.experiment, exp))

    def _parent(self, exp_id: str, sweep_dir: Path) -> str | None:
        key = str(sweep_dir)
        if key not in self._parents:
            found = self.store.search(exp_id, **{TAG_KIND: "sweep", TAG_SWEEP_KEY: sweep_key(sweep_dir)})
            if not found:
                return None
            self._parents[key] = found[0].info.run_id
        return self._parents[key]

    @staticmethod
    def _job(config):
        """(job dir, sweep dir or None, task config dict, overrides) of a job config."""
        from hydra.types import RunMode
        from omegaconf import OmegaConf

        hc = config.hydra
        job_dir = Path(str(hc.runtime.output_dir)).resolve()
        sweep_dir = Path(str(hc.sweep.dir)).resolve() if hc.mode == RunMode.MULTIRUN else None
        task = OmegaConf.to_container(config, resolve=True)
        task.pop("hydra", None)
        overrides = _shown(OmegaConf.to_container(hc.overrides.task))
        return job_dir, sweep_dir, task, overrides

    # -- Hydra's hooks

    def on_multirun_start(self, config, **kwargs) -> None:
        try:
            from omegaconf import OmegaConf

            sweep_dir = Path(str(config.hydra.sweep.dir)).resolve()
            exp_id = self._exp_id(config)
            overrides = _shown(OmegaConf.to_container(config.hydra.overrides.task))
            parent_id, created = sweep_run(self.store, exp_id, sweep_dir, overrides)
            if not created:     # a resumed sweep: its parent runs again
                _retry(self.store.client.update_run, parent_id, status="RUNNING")
                self.store.set_tags(parent_id, {"overrides": overrides})
            self._parents[str(sweep_dir)] = parent_id
        except Exception as exc:  # noqa: BLE001 - tracking never stops a sweep
            self._warn("could not start the sweep's run", exc)

    def on_multirun_end(self, config, **kwargs) -> None:
        try:
            sweep_dir = Path(str(config.hydra.sweep.dir)).resolve()
            parent_id = self._parent(self._exp_id(config), sweep_dir)
            if parent_id is not None:
                self.store.terminate(parent_id, "FINISHED")
        except Exception as exc:  # noqa: BLE001
            self._warn("could not end the sweep's run", exc)

    def on_job_start(self, config, **kwargs) -> None:
        try:
            from bench import config as bench_config

            job_dir, sweep_dir, task, overrides = self._job(config)
            try:
                cfg, bench = bench_config.translate(task, check=False)     # validated before launch
                rid = bench_config.run_id(cfg, bench)
            except Exception:  # noqa: BLE001 - the job records it as failed; same id as bench.job.job
                bench, rid = bench_config.BenchConfig(redo=True), records.config_hash(task)
            if not bench.redo and records.is_complete(job_dir, rid, accept_failed=not bench.retry_failed):
                return          # bench.job.job skips it: on_job_end imports it if it is not in the store
            exp_id = self._exp_id(config)
            key = job_key(job_dir, rid)
            kill_running(self.store, exp_id, key)
            parent_id = self._parent(exp_id, sweep_dir) if sweep_dir is not None else None
            self._open[str(job_dir)] = create_job_run(self.store, exp_id, job_dir, rid, task, overrides, parent_id)
        except Exception as exc:  # noqa: BLE001
            self._warn("could not start the job's run", exc)

    def on_job_end(self, config, job_return=None, **kwargs) -> None:
        try:
            job_dir, sweep_dir, _, _ = self._job(config)
            run_id = self._open.pop(str(job_dir), None)
            record = records.read_result(job_dir)
            exp_id = self._exp_id(config)
            if run_id is None:              # skipped (complete) job: import it if it is not there
                if record is not None:
                    parent_id = self._parent(exp_id, sweep_dir) if sweep_dir is not None else None
                    sync_job(self.store, exp_id, job_dir, record, parent_id)
                return
            error = None
            if job_return is not None and getattr(job_return, "status", None) is not None \
                    and job_return.status.name == "FAILED":
                try:
                    job_return.return_value       # re-raises what the job raised
                    raised = RuntimeError("job failed")
                except BaseException as exc:  # noqa: BLE001 - recorded, not raised
                    raised = exc
                error = f"the job raised: {_one_line(raised)}"
                record = None
            log_record(self.store, run_id, job_dir, record, error)
        except Exception as exc:  # noqa: BLE001
            self._warn("could not log the job's run", exc)


# --------------------------------------------------------------------------- CLI


def main(argv: list[str] | None = None) -> int:
    """``python -m bench.mlflow SWEEP_DIR...``: import sweeps into MLflow (idempotent)."""
    parser = argparse.ArgumentParser(
        prog="python -m bench.mlflow",
        description="Import bench sweeps that exist into MLflow, from their files. Importing a sweep "
                    "again creates no duplicate runs.")
    parser.add_argument("sweeps", nargs="+", metavar="SWEEP_DIR", help="sweep folders (hydra.sweep.dir)")
    parser.add_argument("--tracking-uri", default=None,
                        help=f"MLflow store (default: ${ENV_URI}, else {DEFAULT_URI})")
    parser.add_argument("--experiment-name", default=None,
                        help=f"MLflow experiment (default: the sweep's bench experiment, else {DEFAULT_EXPERIMENT!r})")
    args = parser.parse_args(argv)
    for s in args.sweeps:
        if not Path(s).is_dir():
            sys.stderr.write(f"bench.mlflow: error: {s}: not a sweep folder\n")
            return 2
    try:
        store = Store(args.tracking_uri)
        store.check()
    except TrackingError as exc:
        sys.stderr.write(f"bench.mlflow: error: {exc}\n")
        return 2
    for s in args.sweeps:
        try:
            c = import_sweep(store, s, args.experiment_name)
        except TrackingError as exc:
            sys.stderr.write(f"bench.mlflow: error: {exc}\n")
            return 2
        extra = [f"{c[k]} {label}" for k, label in (("completed", "completed"), ("killed", "marked killed"),
                                                    ("skipped_files", "unreadable records skipped")) if c[k]]
        print(f"bench.mlflow: {Path(s).resolve()}: {c['jobs']} jobs: {c['created']} new, "
              f"{c['exists']} already in the store" + "".join(f", {e}" for e in extra)
              + f" -> {store.uri} (experiment {c['experiment']})", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
