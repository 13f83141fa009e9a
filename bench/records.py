"""The result contract of a sweep: file names, record keys, atomic writes, resume.

This module is the single place that knows how a sweep is laid out on disk::

    <sweep_dir>/
        multirun.yaml            Hydra's composed sweep config
        summary.parquet          one row per job (rebuilt from the job folders)
        summary.csv              the same, as CSV
        <job>/                   one folder per job (name: override choices, no '=')
            config.yaml          the resolved bench config of the job
            steps.parquet        RunResult.steps: one row per (step, craft)
            run.rrd              the rerun recording (bench.rerun_log), if log_rerun
            traceback.txt        only for failed jobs: the full Python traceback
            result.json          the flat record; written last, atomically

``result.json`` is one flat JSON object; :data:`REQUIRED_KEYS` lists the keys
every record has and the JSON types each may take (``None`` is JSON null: NaN
and inf are written as null). Records also hold every scalar of the library's
``RunResult.summary`` (status, error, n_steps, solve_time_*, ekc_*, ...), so a
record may carry more keys than listed. A record is *complete* when it parses,
has this module's :data:`SCHEMA_VERSION` and every required key with a valid
type; anything else (truncated, foreign, older schema) is skipped with a warning.

``code_hash`` (:data:`OPTIONAL_KEYS`, :func:`code_hash`) says which hoverform
source made a record. Resume (:func:`resume_state`) reruns a job whose record
has the same ``run_id`` but other code (or none: a record from before code
hashes), unless told to reuse stale records (``reuse=stale``); the summary's
``code_stale`` column marks the records whose code differs from the rest
(:func:`code_stale`).

No pickle anywhere: JSON, YAML, Parquet and CSV only.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import platform
import socket
import subprocess
import tempfile
import warnings
from dataclasses import dataclass
from functools import lru_cache
from importlib import metadata
from pathlib import Path

import numpy as np
import pandas as pd

from bench.worker import Worker

SCHEMA_VERSION = 1

RESULT_FILE = "result.json"
STEPS_FILE = "steps.parquet"
CONFIG_FILE = "config.yaml"
RRD_FILE = "run.rrd"
TRACEBACK_FILE = "traceback.txt"
SUMMARY_PARQUET = "summary.parquet"
SUMMARY_CSV = "summary.csv"
MULTIRUN_FILE = "multirun.yaml"

#: the values ``status`` may take
STATUSES = ("ok", "off", "failed")
#: statuses of a run that ended on its own (``off``: the velocity updater switched the system off)
FINISHED = ("ok", "off")

_S, _I, _F, _B, _N = (str,), (int,), (int, float), (bool,), (type(None),)

#: key -> the Python types its JSON value may take (bool is never accepted as a number)
REQUIRED_KEYS: dict[str, tuple] = {
    # identity
    "schema_version": _I,
    "run_id": _S,               # hash of the resolved run config (+ task, seed)
    "task": _S,                 # run | size
    "study": _S + _N,           # experiment study the job belongs to (null outside experiments)
    "experiment": _S + _N,
    "scenario": _S,
    "solver": _S,
    "formulation": _S,          # spatial | time
    "decomposition": _S,
    "nodes": _S,                # lgl | cgl | lgr
    "n_points": _I,
    "horizon_m": _F,
    "sample_time_s": _F,
    "offset": _S,               # exact | approximated
    "warm_start": _B,
    "velocity_updater": _B,
    "vehicle": _S,
    "formation_kind": _S,
    "formation_size": _I,
    "n_vehicles": _I,           # members + V_c
    "max_steps": _I,
    "seed": _I + _N,
    # outcome
    "status": _S,               # ok | off | failed
    "error": _S + _N,           # "ExceptionType: message" (one line) when failed
    # figures (null where they do not apply, e.g. a failed run or task=size)
    "n_steps": _I,
    "solve_time_mean_s": _F + _N,
    "solve_time_median_s": _F + _N,
    "solve_time_p95_s": _F + _N,
    "solve_time_max_s": _F + _N,
    "rt_violations": _I + _N,
    "solver_failures": _I + _N,
    "pos_err_max_m": _F + _N,
    "pos_err_mean_m": _F + _N,
    "formation_err_max_m": _F + _N,
    "formation_err_mean_m": _F + _N,
    "min_separation_m": _F + _N,
    "nlp_variables": _I + _N,
    "nlp_constraints": _I + _N,
    # provenance
    "job_dir": _S,              # the job folder's name, relative to the sweep dir
    "started_at": _S,           # ISO 8601, UTC
    "wall_time_s": _F,          # the whole job: build, run and writes
    "git_sha": _S + _N,
    "git_dirty": _B + _N,
    "version_python": _S,
    "version_casadi": _S + _N,
    "version_numpy": _S + _N,
    "version_pandas": _S + _N,
    "version_hydra_core": _S + _N,
    "version_rerun_sdk": _S + _N,
    "version_hoverform": _S + _N,
    "hostname": _S,
    "cpu_model": _S + _N,
    "cpu_cores": _I + _N,
    "memory_gb": _F + _N,
}

#: keys a record may lack (older records); when present, of these types
OPTIONAL_KEYS: dict[str, tuple] = {
    "code_hash": _S,            # sha256 of the hoverform source that made it (code_hash())
    "mpc_name": _S,             # the controller presets (mpc.name, velocity_updater.name)
    "updater_name": _S,
    "mass_scale": _F,           # plant mismatch: m, and du, dv, dr, times these
    "drag_scale": _F,
    "position_noise_m": _F,     # std of the measured x, y
    "first_step_over_bound": _I + _N,   # first step with a member's vector error over 5 cm (null: never)
}

#: figures that are null in a record that has no closed-loop result
FIGURE_KEYS = tuple(k for k in REQUIRED_KEYS
                    if k.startswith(("solve_time_", "pos_err_", "formation_err_", "nlp_"))
                    or k in ("rt_violations", "solver_failures", "min_separation_m"))


# --------------------------------------------------------------------------- values


def json_safe(value):
    """A JSON-safe scalar: numpy scalars to Python, NaN/inf to None; sequences to JSON text."""
    if value is None or isinstance(value, (bool, str)):
        return value
    if hasattr(value, "item") and getattr(value, "ndim", 0) == 0:   # numpy scalar / 0-d array
        value = value.item()
        if isinstance(value, (bool, str)) or value is None:
            return value
    if isinstance(value, int):
        return value
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if hasattr(value, "tolist"):                                    # numpy arrays
        value = value.tolist()
    if isinstance(value, (list, tuple, dict)):
        return json.dumps(_nested_safe(value), sort_keys=True)
    return str(value)


def _nested_safe(value):
    if isinstance(value, dict):
        return {str(k): _nested_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_nested_safe(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if hasattr(value, "item") and getattr(value, "ndim", 0) == 0:
        return _nested_safe(value.item())
    return value


def flat_safe(d: dict) -> dict:
    """Every value of ``d`` through :func:`json_safe` (keys as str)."""
    return {str(k): json_safe(v) for k, v in d.items()}


def config_hash(obj) -> str:
    """A stable short hash of a JSON-able object (the run_id of a resolved config)."""
    text = json.dumps(obj, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def check_record(record: dict) -> str | None:
    """Why ``record`` breaks the contract, or None when it holds."""
    if not isinstance(record, dict):
        return "not a JSON object"
    if record.get("schema_version") != SCHEMA_VERSION:
        return f"schema_version {record.get('schema_version')!r}, expected {SCHEMA_VERSION}"
    for key, types in REQUIRED_KEYS.items():
        if key not in record:
            return f"missing key {key!r}"
        v = record[key]
        if isinstance(v, bool) and bool not in types:
            return f"key {key!r} is a bool, expected {'/'.join(t.__name__ for t in types)}"
        if not isinstance(v, types):
            return f"key {key!r} has type {type(v).__name__}, expected {'/'.join(t.__name__ for t in types)}"
    for key, types in OPTIONAL_KEYS.items():
        if key in record and (isinstance(record[key], bool) or not isinstance(record[key], types)):
            return f"key {key!r} has type {type(record[key]).__name__}, expected {'/'.join(t.__name__ for t in types)}"
    if record["status"] not in STATUSES:
        return f"status {record['status']!r} is not one of {', '.join(STATUSES)}"
    if record["status"] == "failed" and not record.get("error"):
        return "a failed record must say why (error)"
    return None


# --------------------------------------------------------------------------- atomic files


def _fsync_dir(path: Path) -> None:
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _temp_beside(path: Path) -> Path:
    """A new empty temporary file in ``path``'s folder (made if missing), with the
    permissions a plain new file would get."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    os.chmod(tmp, 0o666 & ~_umask())
    return Path(tmp)


def _commit(tmp: Path, path: Path) -> None:
    """fsync ``tmp``, ``os.replace`` it onto ``path`` and fsync the folder."""
    fd = os.open(tmp, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)
    os.replace(tmp, path)
    _fsync_dir(path.parent)


def atomic_write(path: Path, write) -> Path:
    """Write ``path`` via ``write(tmp_path)`` to a temporary file in the same folder,
    fsync it, then ``os.replace`` it into place: readers see the old file or the
    whole new one, never a part."""
    path = Path(path)
    tmp = _temp_beside(path)
    try:
        write(tmp)
        _commit(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def atomic_write_text(path: Path, text: str) -> Path:
    return atomic_write(path, lambda p: p.write_text(text, encoding="utf-8"))


def write_result(job_dir, record: dict) -> Path:
    """Write ``record`` as ``<job_dir>/result.json`` atomically (tmp + fsync + os.replace).

    The record is made JSON-safe first (NaN -> null); it must satisfy the contract
    (ValueError otherwise: a bug in the writer, never written half-right).
    """
    rec = flat_safe(record)
    rec.setdefault("schema_version", SCHEMA_VERSION)
    why = check_record(rec)
    if why:
        raise ValueError(f"record breaks the result contract: {why}")
    text = json.dumps(rec, indent=1, sort_keys=True, allow_nan=False) + "\n"
    return atomic_write_text(Path(job_dir) / RESULT_FILE, text)


def write_steps(job_dir, steps: pd.DataFrame) -> Path:
    """``<job_dir>/steps.parquet`` (atomically)."""
    return atomic_write(Path(job_dir) / STEPS_FILE, lambda p: steps.to_parquet(p, index=False))


class StepsWriter:
    """``<job_dir>/steps.parquet`` as the run goes (a hoverform StepSink): each block of
    steps is one row group of a temporary file beside it, written on a thread of its own
    (``bench.worker``) while the loop goes on; ``close`` waits for it, fsyncs and moves the
    file into place (readers see no file or the whole one); ``abort`` removes it."""

    def __init__(self, job_dir, columns=()):
        self.path, self.columns = Path(job_dir) / STEPS_FILE, list(columns)
        self.tmp, self.writer = _temp_beside(self.path), None
        self._worker = Worker("steps")

    def write(self, columns: dict) -> None:
        """Hand one block (arrays the caller no longer changes) to the thread; the block before
        it is waited for, and its error raised here."""
        self._worker.submit(self._write, columns)

    def _write(self, columns: dict) -> None:
        import pyarrow as pa
        import pyarrow.parquet as pq

        table = pa.Table.from_pydict({c: _arrow(v) for c, v in columns.items()})   # numbers: no copy
        if self.writer is None:     # dictionary pages for the text columns only: for floats pyarrow
            text = [f.name for f in table.schema if pa.types.is_string(f.type)]    # tries and drops them (4x)
            self.writer = pq.ParquetWriter(self.tmp, table.schema, use_dictionary=text)
        self.writer.write_table(table.cast(self.writer.schema))

    def close(self) -> None:
        self._worker.close()
        if self.writer is None:         # no step at all: the empty table
            self._write({c: [] for c in self.columns})
        self.writer.close()
        _commit(self.tmp, self.path)

    def abort(self) -> None:
        try:
            self._worker.close()
        except Exception as exc:        # the run's own error is the one raised
            warnings.warn(f"{self.tmp.name}: a block of steps was not written ({exc})", RuntimeWarning, stacklevel=2)
        if self.writer is not None:
            self.writer.close()
        self.tmp.unlink(missing_ok=True)


def _arrow(values):
    """A block's column for arrow: numbers as they are; text (a step's one word repeated per
    craft) built from its runs of equal values, not string by string (5x faster)."""
    import pyarrow as pa

    v = np.asarray(values)
    if v.dtype.kind != "U" or not len(v):
        return v
    starts = np.r_[0, np.flatnonzero(v[1:] != v[:-1]) + 1]
    runs = np.repeat(np.arange(len(starts), dtype=np.int32), np.diff(np.r_[starts, len(v)]))
    return pa.DictionaryArray.from_arrays(runs, pa.array(v[starts].tolist(), pa.string())).cast(pa.string())


def write_config(job_dir, yaml_text: str) -> Path:
    """``<job_dir>/config.yaml`` (atomically)."""
    return atomic_write_text(Path(job_dir) / CONFIG_FILE, yaml_text)


def write_traceback(job_dir, text: str) -> Path:
    return atomic_write_text(Path(job_dir) / TRACEBACK_FILE, text)


# --------------------------------------------------------------------------- reading


def read_result(path) -> dict | None:
    """The record in ``path`` (a result.json or its job folder), or None with a
    warning when the file is missing a part (truncated), is not ours (foreign),
    or breaks the contract (invalid)."""
    path = Path(path)
    if path.is_dir():
        path = path / RESULT_FILE
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        return None
    except (OSError, UnicodeDecodeError) as exc:
        warnings.warn(f"{path}: unreadable result ({exc}); skipped", stacklevel=2)
        return None
    try:
        record = json.loads(text)
    except json.JSONDecodeError as exc:
        warnings.warn(f"{path}: not valid JSON (truncated?) ({exc}); skipped", stacklevel=2)
        return None
    why = check_record(record)
    if why:
        warnings.warn(f"{path}: not a bench result record ({why}); skipped", stacklevel=2)
        return None
    return record


#: what :func:`resume_state` finds in a job folder
RESUME_STATES = ("complete", "missing", "invalid", "changed", "stale", "failed")


def resume_state(job_dir, run_id: str | None = None, *, accept_failed: bool = True,
                 code: str | None = None) -> str:
    """What resume makes of ``job_dir``: ``complete`` (keep its record), else why
    the job runs again: ``missing`` (no result.json), ``invalid`` (truncated,
    foreign, older schema), ``changed`` (another ``run_id``), ``stale`` (``code``
    given, and the record was made by other hoverform code or says none),
    ``failed`` (a failed record and ``accept_failed=False``)."""
    path = Path(job_dir) / RESULT_FILE
    if not path.is_file():
        return "missing"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        record = read_result(path)
    if record is None:
        return "invalid"
    if run_id is not None and record["run_id"] != run_id:
        return "changed"
    if code is not None and record.get("code_hash") != code:
        return "stale"
    return "complete" if accept_failed or record["status"] in FINISHED else "failed"


def is_complete(job_dir, run_id: str | None = None, *, accept_failed: bool = True,
                code: str | None = None) -> bool:
    """True when ``job_dir`` holds a valid result.json (for ``run_id``, if given;
    made by the hoverform source of hash ``code``, if given).

    ``accept_failed=False`` treats failed records as not complete (to retry them).
    """
    return resume_state(job_dir, run_id, accept_failed=accept_failed, code=code) == "complete"


def code_stale(df: pd.DataFrame) -> pd.Series:
    """Per record: True when its ``code_hash`` differs from the rest's (the most
    common one; a tie goes to the newest record's) or is missing (a record from
    before code hashes, of unknown code)."""
    if "code_hash" not in df.columns or not len(df):
        return pd.Series(True, index=df.index, dtype=bool)
    codes = df["code_hash"].where(df["code_hash"].map(lambda v: isinstance(v, str)))
    counts = codes.value_counts()
    if counts.empty:
        return pd.Series(True, index=df.index, dtype=bool)
    top = counts[counts == counts.max()].index
    if len(top) > 1 and "started_at" in df.columns:
        newest = df[codes.isin(top)].sort_values("started_at", kind="stable")
        reference = codes[newest.index[-1]]
    else:
        reference = top[0]
    return (codes != reference).astype(bool)


@dataclass
class SweepRecords:
    """What one sweep dir holds (:func:`read_sweep`): its valid records, each with
    ``job_dir`` set to its folder's name, sorted by it; the warnings of the files
    skipped (truncated, foreign, invalid); and ``orphans``, the job folders with a
    config or a result but no valid record."""

    path: Path
    records: list
    warnings: list
    orphans: list

    def frame(self) -> pd.DataFrame:
        """One row per record, the required columns first; column ``code_stale``:
        see :func:`code_stale`. No record: an empty frame with the required columns."""
        if not self.records:
            return pd.DataFrame(columns=list(REQUIRED_KEYS))
        df = pd.DataFrame(self.records)
        df["code_stale"] = code_stale(df)
        first = [k for k in REQUIRED_KEYS if k in df.columns]
        return df[first + sorted(c for c in df.columns if c not in REQUIRED_KEYS)].reset_index(drop=True)


def read_sweep(sweep_dir) -> SweepRecords:
    """The one reader of a sweep dir's ``*/result.json`` (a missing dir holds nothing);
    every file goes through :func:`read_result`, its warnings kept, not raised."""
    path = Path(sweep_dir)
    recs = []
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        for file in sorted(path.glob(f"*/{RESULT_FILE}")):
            record = read_result(file)
            if record is not None:
                record["job_dir"] = file.parent.name
                recs.append(record)
    seen = {r["job_dir"] for r in recs}
    orphans = sorted(p.name for p in path.iterdir() if p.is_dir() and p.name not in seen
                     and ((p / CONFIG_FILE).exists() or (p / RESULT_FILE).exists())) if path.is_dir() else []
    return SweepRecords(path, recs, [" ".join(str(w.message).split()) for w in caught], orphans)


def collect(sweep_dir) -> pd.DataFrame:
    """One row per valid ``<sweep_dir>/*/result.json``, sorted by job folder
    (:func:`read_sweep`); each skipped file is warned about."""
    sweep = read_sweep(sweep_dir)
    for message in sweep.warnings:
        warnings.warn(message, stacklevel=2)
    return sweep.frame()


def write_summary(sweep_dir) -> pd.DataFrame:
    """Rebuild ``summary.parquet`` and ``summary.csv`` of ``sweep_dir`` from its job
    folders (never from in-memory state); both written atomically. Returns the frame."""
    sweep_dir = Path(sweep_dir)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        df = collect(sweep_dir)
    atomic_write(sweep_dir / SUMMARY_PARQUET, lambda p: df.to_parquet(p, index=False))
    atomic_write(sweep_dir / SUMMARY_CSV, lambda p: df.to_csv(p, index=False))
    return df


# --------------------------------------------------------------------------- provenance


def _version(dist: str) -> str | None:
    try:
        return metadata.version(dist)
    except metadata.PackageNotFoundError:
        mod = {"hoverform": "hoverform", "casadi": "casadi"}.get(dist)
        if mod:
            try:
                return str(__import__(mod).__version__)
            except (ImportError, AttributeError):
                return None
        return None


def _cpu_model() -> str | None:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith(("model name", "hardware", "processor\t: ")) and ":" in line:
                value = line.split(":", 1)[1].strip()
                if value and not value.isdigit():
                    return value
    except OSError:
        pass
    return platform.processor() or None


def _memory_gb() -> float | None:
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemTotal:"):
                return round(int(line.split()[1]) / 1024**2, 2)
    except (OSError, ValueError, IndexError):
        pass
    return None


def _git(*args: str) -> str | None:
    root = Path(__file__).resolve().parent.parent
    try:
        out = subprocess.run(["git", *args], cwd=root, capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() if out.returncode == 0 else None


@lru_cache(maxsize=1)
def code_hash() -> str:
    """Hash of the source of the imported ``hoverform`` package: sha256 over its
    ``*.py`` files (sorted by path relative to the package; each path, its size
    and its bytes), first 16 hex digits. Same source, same hash, wherever it is
    installed; computed once per process (the code that process runs)."""
    import hoverform

    root = Path(hoverform.__file__).resolve().parent
    h = hashlib.sha256()
    for rel in sorted(p.relative_to(root).as_posix() for p in root.rglob("*.py")):
        data = (root / rel).read_bytes()
        h.update(f"{rel}\0{len(data)}\0".encode())
        h.update(data)
    return h.hexdigest()[:16]


@lru_cache(maxsize=1)
def provenance() -> dict:
    """Where and with what a record was made: git commit, package versions, machine."""
    sha = _git("rev-parse", "HEAD")
    status = _git("status", "--porcelain", "--untracked-files=no") if sha else None
    return {
        "git_sha": sha,
        "git_dirty": (bool(status) if status is not None else None),
        "version_python": platform.python_version(),
        "version_casadi": _version("casadi"),
        "version_numpy": _version("numpy"),
        "version_pandas": _version("pandas"),
        "version_hydra_core": _version("hydra-core"),
        "version_rerun_sdk": _version("rerun-sdk"),
        "version_hoverform": _version("hoverform"),
        "hostname": socket.gethostname(),
        "cpu_model": _cpu_model(),
        "cpu_cores": os.cpu_count(),
        "memory_gb": _memory_gb(),
    }
