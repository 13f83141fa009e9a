"""The tracked figures of a sweep (bench.track): what is tracked (``SPECS``: kind, unit,
which way is better, tolerance), read from the records of one sweep dir
(:func:`load_sweep`, through :func:`bench.records.read_sweep`), with the per-step
solve-time samples and ratios to the same-run reference solver. See bench.track.
"""

from __future__ import annotations



import math
import re
from collections import Counter
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path

from bench import records


#: the solver every other solver's solve times are measured against (same sweep, same config)
REFERENCE_SOLVER = "ipopt"

DETERMINISTIC, ACCURACY, ITERATIONS, TIMING = "deterministic", "accuracy", "iterations", "timing"
KINDS = (DETERMINISTIC, ACCURACY, ITERATIONS, TIMING)
#: the status of a job of the baseline that has no valid record in the sweep
MISSING = "missing"


@dataclass(frozen=True)
class Spec:
    """A tracked figure: the record key it comes from, its kind, unit, which way is
    better, and its own tolerance (with the reason for it) where the kind's does not fit."""

    figure: str
    kind: str
    unit: str
    better: str                 # equal (deterministic) | smaller | larger
    source: str | None = None   # timing: the record key (and steps column) of the solve time
    tolerance: dict | None = None


_MWU = {"test": "mannwhitneyu"}

#: the tolerance of each kind (a Spec's own tolerance wins), with its reason
KIND_TOLERANCES: dict = {
    ACCURACY: {"abs": 0.002, "rel": 0.2, "reason": (
        "2 mm + 20 %: a doubled formation error fails, a re-run passes (the loop is deterministic "
        "here; the margin is for other machines and library versions)")},
    ITERATIONS: {"abs": 1.0, "rel": 0.2, "reason": (
        "1 iteration + 20 %: deterministic here, a band for other machines and library versions")},
    TIMING: {"factor": 1.25, "alpha": 0.01, **_MWU, "reason": (
        "asv's rule: a change counts only past a factor AND a significant Mann-Whitney U test. "
        "Ratios of per-step minima over 3 interleaved repetitions against the same-run ipopt; "
        "single-run median ratios of one job moved 0.57 -> 0.36 and 0.684 -> 1.31 between sweeps "
        "of the same code on a loaded 2-core machine (issue 11), so no threshold alone is safe. "
        "1.25x: half-way (geometric) between no change and the 1.5x slowdown the injector must "
        "catch; alpha 0.01: one-sided, per figure")},
}

SPECS: tuple[Spec, ...] = (
    Spec("status", DETERMINISTIC, "", "equal"),
    Spec("reached_end", DETERMINISTIC, "", "equal"),
    Spec("n_steps", DETERMINISTIC, "steps", "equal"),
    Spec("nlp_variables", DETERMINISTIC, "count", "equal"),
    Spec("nlp_constraints", DETERMINISTIC, "count", "equal"),
    Spec("nlp_nonzeros", DETERMINISTIC, "count", "equal"),
    Spec("pos_err_max_m", ACCURACY, "m", "smaller"),
    Spec("pos_err_mean_m", ACCURACY, "m", "smaller"),
    Spec("formation_err_max_m", ACCURACY, "m", "smaller"),
    Spec("formation_err_mean_m", ACCURACY, "m", "smaller"),
    Spec("ekc_max_m", ACCURACY, "m", "smaller"),
    Spec("converge_length_m", ACCURACY, "m", "smaller", tolerance={"abs": 0.1, "rel": 0.2, "reason": (
        "moves in whole steps (~0.05 m per step): two steps + 20 %")}),
    Spec("min_separation_m", ACCURACY, "m", "larger", tolerance={"abs": 0.002, "rel": 0.05, "reason": (
        "a safety margin: 2 mm + 5 % closer fails")}),
    Spec("iterations_mean", ITERATIONS, "iterations", "smaller"),
    Spec("solver_failures", ITERATIONS, "solves", "smaller", tolerance={"abs": 0, "rel": 0, "reason": (
        "any new solver failure fails")}),
    Spec("solve_time_median_ratio", TIMING, f"x {REFERENCE_SOLVER}", "smaller", "solve_time_median_s"),
    Spec("solve_time_max_ratio", TIMING, f"x {REFERENCE_SOLVER}", "smaller", "solve_time_max_s",
         tolerance={"factor": 2.0, "alpha": 0.01, **_MWU, "reason": (
             "one solve decides a max: single-run max ratios moved 1.6 -> 4.0 between sweeps of the same "
             "code; 2x, and the same per-step test as the median (a max that rose while the per-step "
             "distribution did not move is one noisy solve)")}),
)
SPEC = {s.figure: s for s in SPECS}

#: tolerances written into a new baseline: per kind, then per figure (which wins)
DEFAULT_TOLERANCES: dict = {**KIND_TOLERANCES, "figures": {s.figure: s.tolerance for s in SPECS if s.tolerance}}

#: record keys that identify a job's configuration apart from its solver (fallback
#: pairing when a job folder has no readable config.yaml)
_PAIR_KEYS = ("task", "study", "experiment", "scenario", "formulation", "decomposition", "nodes",
              "n_points", "horizon_m", "sample_time_s", "offset", "warm_start", "velocity_updater",
              "vehicle", "formation_kind", "formation_size", "n_vehicles", "max_steps", "seed")
_MACHINE_KEYS = ("hostname", "cpu_model", "cpu_cores", "memory_gb")


class TrackError(Exception):
    """A problem that stops tracking (one line; exit code 2)."""


# --------------------------------------------------------------------------- figures


@dataclass
class Figure:
    """One tracked figure of one job of one sweep (timing: with the job's per-step samples)."""

    job: str
    figure: str
    value: object               # str | bool | int | float | None
    samples: list | None = None  # timing: per-step min solve time / the ipopt job's, per step

    @property
    def name(self) -> str:
        return f"{self.job}/{self.figure}"

    @property
    def spec(self) -> Spec:
        return SPEC[self.figure]


class Sweep(records.SweepRecords):
    """A sweep as the tracker reads it (:func:`load_sweep`): records.read_sweep's
    records, each also carrying ``job`` (the tracked job it belongs to: the folder
    without ``_rep-<r>``, named after its solver id)."""

    @property
    def groups(self) -> dict:
        """tracked job -> its records (the repetitions), by repetition."""
        out: dict[str, list] = {}
        for r in self.records:
            out.setdefault(r["job"], []).append(r)
        return {j: sorted(rs, key=lambda r: (_rep(r) or 0, r["job_dir"])) for j, rs in out.items()}

    @property
    def jobs(self) -> dict:
        """tracked job -> the record its non-timing figures come from (the lowest
        repetition, or the lowest failed one)."""
        out = {}
        for job, rs in self.groups.items():
            failed = [r for r in rs if r.get("status") not in records.FINISHED]
            out[job] = (failed or rs)[0]
        return out


def _rep(record: dict) -> int | None:
    rep = record.get("rep")
    return rep if isinstance(rep, int) and not isinstance(rep, bool) else None


def _solver_choice(job_dir: Path) -> str | None:
    """The ``solver=`` choice of a job, from Hydra's ``.hydra/overrides.yaml`` (None: none, unreadable)."""
    import yaml

    try:
        overrides = yaml.safe_load((job_dir / ".hydra" / "overrides.yaml").read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, yaml.YAMLError):
        return None
    if not isinstance(overrides, list):
        return None
    for o in overrides:
        if isinstance(o, str) and o.startswith("solver="):
            return o.split("=", 1)[1]
    return None


def job_name(sweep_dir: Path, record: dict, stand_in: bool = True) -> str:
    """The tracked job of a record: its folder without ``_rep-<r>``; with ``stand_in``,
    a ``solver-<choice>`` part naming a config whose results name (``solver.label``)
    differs says ``solver-<label>`` instead."""
    name = record["job_dir"]
    rep = _rep(record)
    if rep is not None and name.endswith(f"_rep-{rep}"):
        name = name[:-len(f"_rep-{rep}")]
    choice = _solver_choice(Path(sweep_dir) / record["job_dir"]) if stand_in else None
    solver = record.get("solver")
    if choice and isinstance(solver, str) and solver and choice != solver:
        name = re.sub(rf"(^|_)solver-{re.escape(choice)}(?=_|$)", lambda m: f"{m.group(1)}solver-{solver}", name)
    return name


def _name_jobs(sweep_dir: Path, recs: list) -> list[str]:
    """Warnings; sets ``job`` on every record. Two folders of one repetition that would
    share a name (e.g. sqp and its stand-in in one sweep) keep their folder names."""
    msgs = []
    for r in recs:
        r["job"] = job_name(sweep_dir, r)
    seen: dict[tuple, list] = {}
    for r in recs:
        seen.setdefault((r["job"], _rep(r)), []).append(r)
    for (job, _), rs in seen.items():
        if len(rs) > 1:
            msgs.append(f"{', '.join(r['job_dir'] for r in rs)} would all be tracked as {job}; "
                        f"kept under their folder names")
            for r in rs:
                r["job"] = job_name(sweep_dir, r, stand_in=False)
                if sum(1 for x in recs if (x["job"], _rep(x)) == (r["job"], _rep(r))) > 1:
                    r["job"] = r["job_dir"]
    return msgs


def load_sweep(path) -> Sweep:
    """The records of ``path`` (TrackError if it is not a dir or holds no valid record),
    read by :func:`bench.records.read_sweep`: a truncated, foreign or invalid file is
    skipped with a warning (kept in :attr:`Sweep.warnings`) and its job counts as missing."""
    path = Path(path)
    if not path.is_dir():
        raise TrackError(f"sweep dir not found: {path}")
    sw = records.read_sweep(path)
    if not sw.records:
        raise TrackError(f"no valid result record in {path}" + (f" ({sw.warnings[0]})" if sw.warnings else ""))
    return Sweep(path, sw.records, sw.warnings + _name_jobs(path, sw.records), sw.orphans)


def _number(v) -> float | None:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        return None
    return float(v) if math.isfinite(v) else None


def _config_key(sweep_dir: Path, record: dict) -> str | None:
    """A hash of the job's config.yaml without its solver section and repetition (None: unreadable)."""
    import yaml

    try:
        cfg = yaml.safe_load((sweep_dir / record["job_dir"] / records.CONFIG_FILE).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, yaml.YAMLError):
        return None
    if not isinstance(cfg, dict):
        return None
    cfg.pop("solver", None)
    cfg.pop("rep", None)
    return records.config_hash(cfg)


def _pair_key(sweep_dir: Path, record: dict) -> tuple:
    key = _config_key(sweep_dir, record)
    return ("config", key) if key is not None else ("record",) + tuple(record.get(k) for k in _PAIR_KEYS)


def references(sweep: Sweep) -> dict:
    """job -> the record of its reference (same-run IPOPT) job, for every non-reference
    job that has exactly one (jobs: tracked jobs; their representative records)."""
    jobs = sweep.jobs
    by_key: dict[tuple, list] = {}
    keys = {}
    for job, r in jobs.items():
        keys[job] = k = _pair_key(sweep.path, r)
        if r["solver"] == REFERENCE_SOLVER:
            by_key.setdefault(k, []).append(r)
    out = {}
    for job, r in jobs.items():
        refs = by_key.get(keys[job], [])
        if r["solver"] != REFERENCE_SOLVER and len(refs) == 1:
            out[job] = refs[0]
    return out


# --------------------------------------------------------------------------- per-step solve times


def step_times(sweep_dir: Path, record: dict):
    """The per-step solve times of one record's run (pandas Series indexed by step;
    None when its steps.parquet is missing or unreadable)."""
    import pandas as pd

    try:
        steps = pd.read_parquet(Path(sweep_dir) / record["job_dir"] / records.STEPS_FILE,
                                columns=["step", "craft", "solve_time"])
    except Exception:  # noqa: BLE001 - a missing or damaged file: fall back to the record's figures
        return None
    steps = steps[steps.craft == 0]
    t = pd.to_numeric(steps.solve_time, errors="coerce").astype(float)
    t.index = steps.step.astype(int).to_numpy()
    t = t[~t.index.duplicated(keep="first")]
    return t if len(t) else None


def min_over_reps(series: list):
    """Per step index, the minimum over the repetitions' solve times (NaN ignored)."""
    import pandas as pd

    return pd.concat(series, axis=1).min(axis=1, skipna=True).sort_index()


def _group_times(sweep: Sweep, rs: list):
    times = [step_times(sweep.path, r) for r in rs]
    times = [t for t in times if t is not None]
    return min_over_reps(times) if times else None


def timing(sweep: Sweep, rs: list, refs: list) -> tuple[dict, list | None]:
    """({figure: value}, per-step samples) of a tracked job (its records ``rs``) against its
    IPOPT job (``refs``). From steps.parquet: per-step minima over the repetitions, then
    median and max over steps; samples: per-step minimum over the IPOPT job's at the same
    step. Without readable steps: the record figures' minimum over the repetitions, no samples."""
    import numpy as np

    now, base = _group_times(sweep, rs), _group_times(sweep, refs)
    values = {}
    if now is not None and base is not None:
        n, b = now[np.isfinite(now)], base[np.isfinite(base)]
        stats = {"solve_time_median_s": (n.median(), b.median()), "solve_time_max_s": (n.max(), b.max())}
        for s in SPECS:
            if s.kind == TIMING:
                x, y = (_number(float(v)) if len(n) and len(b) else None for v in stats[s.source])
                values[s.figure] = x / y if (x is not None and y) else None
        both = now.index.intersection(base.index)
        ratio = now[both] / base[both]
        ok = np.isfinite(ratio.to_numpy()) & (now[both].to_numpy() > 0) & (base[both].to_numpy() > 0)
        return values, [float(v) for v in ratio.to_numpy()[ok]] or None
    for s in SPECS:
        if s.kind == TIMING:
            x = [v for v in (_number(r.get(s.source)) for r in rs) if v is not None]
            y = [v for v in (_number(r.get(s.source)) for r in refs) if v is not None]
            values[s.figure] = min(x) / min(y) if (x and y and min(y)) else None
    return values, None


def figures(sweep: Sweep) -> list[Figure]:
    """The tracked figures of every tracked job of ``sweep`` (None where they do not apply)."""
    refs = references(sweep)
    groups = sweep.groups
    out = []
    for job, r in sweep.jobs.items():
        times, samples = None, None
        for s in SPECS:
            if s.kind != DETERMINISTIC and r.get("task") != "run":
                continue                # task=size: no closed loop, only the NLP's figures
            if s.kind == TIMING:
                if r["solver"] == REFERENCE_SOLVER:
                    continue
                ref = refs.get(job)
                if ref is None:
                    out.append(Figure(job, s.figure, None))
                    continue
                if times is None:
                    times, samples = timing(sweep, groups[job], groups[ref["job"]])
                out.append(Figure(job, s.figure, times.get(s.figure), samples))
                continue
            if s.figure in r:
                value = r[s.figure]
                if s.kind != DETERMINISTIC:
                    value = _number(value)
            else:
                continue
            out.append(Figure(job, s.figure, value))
    return out


def missing_figures(sweep: Sweep, baseline: dict | None) -> list[Figure]:
    """``status: missing`` for every job of the baseline without a valid record in the sweep."""
    if baseline is None:
        return []
    have = set(sweep.jobs)
    jobs = sorted({f["job"] for f in baseline["figures"].values()} - have)
    return [Figure(j, "status", MISSING) for j in jobs]


# --------------------------------------------------------------------------- provenance


def _common(values):
    values = [v for v in values if v is not None]
    return Counter(values).most_common(1)[0][0] if values else None


def provenance(sweep: Sweep) -> dict:
    """The sweep's git sha, date (its first job's start) and machine, from its records."""
    recs = sweep.records
    shas = {r.get("git_sha") for r in recs if r.get("git_sha")}
    started = sorted(r["started_at"] for r in recs if r.get("started_at"))
    return {
        "git_sha": _common(r.get("git_sha") for r in recs),
        "git_dirty": any(bool(r.get("git_dirty")) for r in recs) or len(shas) > 1,
        "date": started[0] if started else _now(),
        "machine": {k: _common(r.get(k) for r in recs) for k in _MACHINE_KEYS},
        "sweep": str(sweep.path),
        "sweep_key": records.config_hash(sorted(recs, key=lambda r: r["job_dir"])),
    }


def _now() -> str:
    return datetime.now(timezone.utc).isoformat(timespec="seconds")
