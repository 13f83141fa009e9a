"""Read a sweep's files: the records (``result.json``) and a job's ``steps.parquet``.

Records come through :mod:`bench.records` (the result contract); files that
break it (truncated, foreign, older schema) are skipped with a warning, which
is kept in :attr:`Records.warnings` for the report and re-issued as a
:class:`ReportWarning`. Nothing here imports the controller.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

import pandas as pd
import pyarrow.parquet as pq

from bench import records as rec

#: the columns of steps.parquet the report reads (those present are read): hoverform.result.STEP_COLUMNS
#: but r, plan and the timing split (not imported: the report never loads the controller)
STEP_READ = ("step", "t", "craft", "virtual", "s", "d", "e_psi", "x", "y", "psi", "u", "v",
             "tau1", "tau2", "d_ref", "u_r", "u_rf", "lat_err", "ekc", "formation_err",
             "solve_time", "iterations", "solver_ok", "solver_result", "objective", "mode", "stalled")


class ReportWarning(UserWarning):
    """A sweep file the report skipped (truncated, foreign, unreadable)."""


class NoRecords(ValueError):
    """No sweep directory given holds a valid record."""


@dataclass
class Records:
    """The valid records of one or more sweep dirs (each read by
    :func:`bench.records.read_sweep`) and what was skipped.

    ``records``: one row per record, plus ``_job`` (the job folder, a Path) and
    ``_sweep`` (its sweep dir).
    """

    dirs: list[Path]
    records: pd.DataFrame
    warnings: list[str] = field(default_factory=list)


def _warn(sweep: Records, message: str) -> None:
    sweep.warnings.append(message)
    warnings.warn(message, ReportWarning, stacklevel=3)


def load(dirs) -> Records:
    """Collect the records of every sweep dir in ``dirs`` (each must exist)."""
    dirs = [Path(d) for d in dirs]
    sweep = Records(dirs, pd.DataFrame())
    frames = []
    for d in dirs:
        one = rec.read_sweep(d)
        for message in one.warnings:
            _warn(sweep, message)
        df = one.frame()
        if len(df):
            df = df.copy()
            df["_sweep"] = d
            df["_job"] = [d / j for j in df["job_dir"]]
            frames.append(df)
    if frames:
        sweep.records = pd.concat(frames, ignore_index=True, sort=False)
    return sweep


def steps(sweep: Records, job: Path) -> pd.DataFrame | None:
    """The readable columns of ``job``'s steps.parquet, or None (warned once) when
    the file is missing, truncated or foreign."""
    try:
        path = Path(job) / rec.STEPS_FILE
        st = path.stat()
        return _read_steps(path, st.st_mtime_ns, st.st_size)
    except FileNotFoundError:
        return None
    except Exception as exc:
        message = f"{Path(job) / rec.STEPS_FILE}: unreadable steps ({' '.join(str(exc).split())}); skipped"
        if message not in sweep.warnings:
            _warn(sweep, message)
        return None


@lru_cache(maxsize=64)
def _read_steps(path: Path, mtime_ns: int, size: int) -> pd.DataFrame:
    """(cached on the file's identity: path, mtime, size)"""
    present = set(pq.read_schema(path).names)
    if not {"step", "craft", "s"} <= present:
        raise ValueError("not a steps table (no step, craft, s columns)")
    df = pd.read_parquet(path, columns=[c for c in STEP_READ if c in present])
    return df.sort_values(["step", "craft"], kind="stable").reset_index(drop=True)


def scenario_events(job: Path) -> list[tuple[str, int, float]]:
    """(kind, craft, V_c arc length) of the impulses and failures in ``job``'s
    config.yaml; empty when the file or the keys are absent."""
    import yaml

    try:
        cfg = yaml.safe_load((Path(job) / rec.CONFIG_FILE).read_text(encoding="utf-8"))
        scenario = cfg.get("scenario") or {}
    except Exception:
        return []
    out = []
    for kind, key in (("impulse", "impulses"), ("failure", "failures")):
        for ev in scenario.get(key) or []:
            if isinstance(ev, dict) and isinstance(ev.get("at_s"), (int, float)):
                out.append((kind, int(ev.get("craft", 0)), float(ev["at_s"])))
    return out
