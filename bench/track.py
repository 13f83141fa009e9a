"""Performance tracking of sweeps: tracked figures, history, baselines, regressions.

::

    python -m bench.track SWEEP_DIR [--baseline FILE] [--out DIR] [--plot]
                          [--update-baseline] [--only KINDS | --no-timing]

reads the records of ``SWEEP_DIR`` (``*/result.json``, through
:mod:`bench.records`: truncated or foreign files are skipped with a warning;
nothing here imports the controller) and

1. turns them into *tracked figures*, named ``<job folder>/<figure>``;
2. writes ``<out>/latest.json`` (default out: ``results/perf``), the numeric
   figures in the ``customSmallerIsBetter`` format of github-action-benchmark:
   a JSON list of ``{"name", "unit", "value", "extra"}`` (``extra`` a string);
3. appends them to ``<out>/history.jsonl``: one JSON line per tracked figure per
   run, with the sweep's git sha, date and machine (a sweep whose records are
   unchanged since it was last tracked is not appended again);
4. with ``--plot``, draws the history of every figure to
   ``<out>/plots/<figure>.png`` (one line per job);
5. compares the figures with the baseline (default
   ``results/perf/baseline.json``); a regression prints a table (figure,
   baseline, now, limit) and exits 1. ``--update-baseline`` rewrites the
   baseline from this sweep instead (keeping the tolerances of the old file).

Kinds of figure (``--only`` picks the kinds that are compared; all are written):

- ``deterministic``: must match exactly: ``status`` (``missing`` when a job of
  the baseline has no valid record: it failed to write one, or its file is
  corrupt), ``reached_end``, ``n_steps``, ``nlp_variables``,
  ``nlp_constraints``, ``nlp_nonzeros``. (The closed loop is deterministic:
  two runs of the same code on one machine give identical records apart from
  timings; with a ``solver.time_cap`` set, ``n_steps`` would depend on timing.)
- ``accuracy``: ``pos_err_max_m``, ``pos_err_mean_m``, ``formation_err_max_m``,
  ``formation_err_mean_m``, ``ekc_max_m``, ``converge_length_m`` (smaller is
  better) and ``min_separation_m`` (larger is better), within a tolerance.
- ``iterations``: ``iterations_mean`` and ``solver_failures``, within a band.
- ``timing``: ``solve_time_median_ratio`` and ``solve_time_max_ratio``: a job's
  median (max) solve time over that of the same-run IPOPT job with the same
  configuration otherwise (same ``config.yaml`` but for its ``solver``
  section). Raw seconds are never compared across runs: they depend on the
  machine; a ratio measured in one sweep on one machine mostly does not. The
  IPOPT jobs themselves have no timing figure.

Repetitions (``experiment.repeat``, bench.app): the folders ``<job>_rep-<r>``
of one job are one tracked job ``<job>``. Its solve times are, per step index,
the minimum over the repetitions (of ``steps.parquet``: the noise of a shared
machine only ever adds time), and the timing figures are the median and max
over the steps of those minima, over the same of its IPOPT job. The other
figures come from its lowest repetition (a failed repetition wins: its status
is the job's). A job whose records say ``solver`` X (``solver.label``) while its
folder says ``solver-Y`` (the fault plug-in standing in for X) is named
``solver-X``: the regression injector of ``conf/solver/fault_slowdown.yaml``
produces the figures of sqp.

Tolerances (stated in the baseline file under ``tolerances``, per kind and
optionally per figure, each with its ``reason``; defaults in :data:`SPECS` and
:data:`KIND_TOLERANCES`): ``abs`` + ``rel`` for accuracy and iterations: a
smaller-is-better figure regresses when ``now > base + abs + rel * |base|``, a
larger-is-better one when ``now < base - abs - rel * |base|``. Timing figures
(as asv does it) regress only when BOTH ``now > factor * base`` AND a one-sided
Mann-Whitney U test (``test: mannwhitneyu``, ``scipy.stats.mannwhitneyu``,
``alternative="greater"``) of the job's per-step samples now against those
stored in the baseline gives ``p < alpha``. A job's per-step samples are its
per-step minimum solve times over the same-step minimum of its IPOPT job
(dimensionless; stored in the baseline under ``samples``, 4 significant
digits, at most :data:`MAX_SAMPLES` order statistics); both timing figures of
a job are tested on them (a max that rose while the per-step distribution did
not move is one noisy solve). A timing figure over its factor without a
significant test is listed as such, not as a regression; without samples on
either side (an old baseline, a sweep without steps.parquet) the factor alone
decides and the limit says so. A baseline made with ``--calibrate SWEEP...``
(more nightly sweeps of the same code, run under load) stores each timing
figure's ``noise``: the widest factor by which it differed between those sweeps
and the baseline's own (>= 1); its factor becomes ``factor * noise`` and the
calibration sweeps' per-step samples are pooled with the baseline's (a sub-ms
solver's ratio to IPOPT moves more under load than a 10 ms one's). Version-1 baselines (``abs`` + ``rel`` timing
tolerances, no samples) still load and compare as they used to.

A figure that got better beyond its tolerance passes with a note (the baseline
is stale: regenerate it). A figure that has a value in the baseline and none
now (e.g. its job failed) regresses; a figure not in the baseline is reported
as new and not compared.

Exit codes: 0 (no regression, or baseline written), 1 (regression), 2 (no
such sweep dir, no valid record in it, baseline missing or corrupt, bad
arguments: one line on stderr). latest.json, history and plots are written
before the comparison, so a failing night is still charted.
"""

from __future__ import annotations

import argparse
import json
import math
import re
import sys
from collections import Counter
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path

from bench import records

BASELINE_FORMAT = "bench.track baseline"
BASELINE_VERSION = 2
#: versions this module reads (1: abs + rel timing tolerances, no per-step samples)
BASELINE_VERSIONS = (1, 2)
#: the statistical tests a timing tolerance may name
TESTS = ("mannwhitneyu",)
#: at most this many per-step samples per job are stored in a baseline (evenly spaced order statistics)
MAX_SAMPLES = 400
#: significant digits of a stored per-step sample
SAMPLE_DIGITS = 4
LATEST_FILE = "latest.json"
HISTORY_FILE = "history.jsonl"
PLOTS_DIR = "plots"
DEFAULT_OUT = Path("results/perf")
DEFAULT_BASELINE = DEFAULT_OUT / "baseline.json"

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


# --------------------------------------------------------------------------- outputs


def _fmt(v) -> str:
    if v is None:
        return "n/a"
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def latest(figs: list[Figure], sweep: Sweep, prov: dict) -> list[dict]:
    """The numeric figures in github-action-benchmark's customSmallerIsBetter format."""
    jobs, refs, groups = sweep.jobs, references(sweep), sweep.groups
    out = []
    for f in figs:
        value = _number(f.value)
        if value is None:
            continue
        s, r = f.spec, jobs.get(f.job, {})
        extra = [f"kind {s.kind}", f"{s.better} is better" if s.better != "equal" else "must match exactly",
                 f"status {r.get('status')}", f"solver {r.get('solver')}", f"scenario {r.get('scenario')}"]
        if s.kind == TIMING:
            ref = refs.get(f.job, {})
            n = len(groups.get(f.job, ()))
            extra.append(f"{s.source.removesuffix('_s').replace('_', ' ')} of the per-step minimum over "
                         f"{n} repetition{'s' if n != 1 else ''} vs {REFERENCE_SOLVER} ({ref.get('job')})"
                         + (f"; {len(f.samples)} per-step samples" if f.samples else "; no per-step samples"))
        extra.append(f"git {str(prov['git_sha'] or 'unknown')[:12]}")
        extra.append(f"machine {prov['machine'].get('hostname')} ({prov['machine'].get('cpu_model')}, "
                     f"{prov['machine'].get('cpu_cores')} cores)")
        out.append({"name": f.name, "unit": s.unit or "count", "value": f.value if isinstance(f.value, int) else value,
                    "extra": "; ".join(extra)})
    return out


def write_latest(path: Path, entries: list[dict]) -> Path:
    return records.atomic_write_text(path, json.dumps(entries, indent=1, allow_nan=False) + "\n")


def history_lines(figs: list[Figure], prov: dict, tracked_at: str) -> list[dict]:
    return [{"name": f.name, "job": f.job, "figure": f.figure, "kind": f.spec.kind, "unit": f.spec.unit,
             "value": f.value, "git_sha": prov["git_sha"], "git_dirty": prov["git_dirty"],
             "date": prov["date"], "tracked_at": tracked_at, "machine": prov["machine"],
             "sweep": prov["sweep"], "sweep_key": prov["sweep_key"]} for f in figs]


def read_history(path: Path) -> list[dict]:
    """The lines of a history file (unparsable lines are skipped with a warning)."""
    out = []
    try:
        text = Path(path).read_text(encoding="utf-8")
    except FileNotFoundError:
        return out
    for i, line in enumerate(text.splitlines(), 1):
        if not line.strip():
            continue
        try:
            row = json.loads(line)
        except json.JSONDecodeError:
            _warn(f"{path}:{i}: not a JSON line; skipped")
            continue
        if isinstance(row, dict) and isinstance(row.get("name"), str) and "value" in row:
            out.append(row)
        else:
            _warn(f"{path}:{i}: not a history line; skipped")
    return out


def append_history(path: Path, lines: list[dict]) -> int:
    """Append ``lines`` (atomically: old text + new lines replace the file); 0 when the
    sweep (same records) is already in the history."""
    path = Path(path)
    key = lines[0]["sweep_key"] if lines else None
    if key is None or any(row.get("sweep_key") == key for row in read_history(path)):
        return 0
    try:
        old = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        old = ""
    if old and not old.endswith("\n"):
        old += "\n"
    new = "".join(json.dumps(row, sort_keys=True, allow_nan=False) + "\n" for row in lines)
    records.atomic_write_text(path, old + new)
    return len(lines)


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9._-]+", "_", text).strip("_") or "_"


def plot_history(history: list[dict], out_dir: Path) -> list[Path]:
    """One PNG per figure (``<out_dir>/<figure>.png``): its value over the tracked runs,
    one line per job. Non-numeric figures (status) are drawn as codes (0 ok, 1 off,
    2 failed, 3 missing)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    runs = {}
    for row in history:
        runs.setdefault(row.get("sweep_key"), (str(row.get("date")), str(row.get("git_sha") or "")[:7]))
    order = sorted(runs, key=lambda k: runs[k][0])
    index = {k: i for i, k in enumerate(order)}
    codes = {s: i for i, s in enumerate((*records.STATUSES, MISSING))}
    series: dict[str, dict[str, list]] = {}
    for row in history:
        v = row["value"]
        if row.get("figure") == "status":
            v = codes.get(v)
        v = _number(v)
        if v is None or row.get("sweep_key") not in index:
            continue
        series.setdefault(str(row.get("figure")), {}).setdefault(str(row.get("job")), []).append(
            (index[row["sweep_key"]], v))
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    for figure in sorted(series):
        jobs = series[figure]
        fig, ax = plt.subplots(figsize=(9, 4.5))
        cmap = plt.get_cmap("tab20")
        for i, job in enumerate(sorted(jobs)):
            pts = sorted(jobs[job])
            ax.plot([p[0] for p in pts], [p[1] for p in pts], marker="o", ms=3, lw=1,
                    color=cmap(i % 20), label=job)
        spec = SPEC.get(figure)
        unit = spec.unit if spec else ""
        ax.set_title(f"{figure} ({spec.kind if spec else '?'}; "
                     f"{'must match' if spec and spec.better == 'equal' else (spec.better if spec else '?') + ' is better'})",
                     fontsize=10)
        ax.set_ylabel(unit or ("code: 0 ok, 1 off, 2 failed, 3 missing" if figure == "status" else ""))
        ticks = list(range(len(order)))
        step = max(1, len(ticks) // 12)
        ax.set_xticks(ticks[::step])
        ax.set_xticklabels([f"{runs[k][0][:10]}\n{runs[k][1]}" for k in order][::step], fontsize=7)
        ax.set_xlabel("tracked run (date, git sha)")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=6, loc="center left", bbox_to_anchor=(1.01, 0.5), frameon=False)
        fig.tight_layout()
        path = out_dir / f"{_slug(figure)}.png"
        fig.savefig(path, dpi=100)
        plt.close(fig)
        written.append(path)
    return written


# --------------------------------------------------------------------------- baseline


def _real(where: str, v, lo: float = 0.0, hi: float = math.inf, open_lo=False, open_hi=False) -> None:
    if (isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v)
            or v < lo or v > hi or (open_lo and v == lo) or (open_hi and v == hi)):
        raise TrackError(f"{where} must be a number in {'(' if open_lo else '['}{lo}, {hi}{')' if open_hi else ']'}")


def _check_tol(where: str, tol, kind: str) -> None:
    """A tolerance: {abs, rel} (any kind; timing: version 1's rule) or, for timing,
    {factor, alpha, test}; either with an optional ``reason`` (text)."""
    if not isinstance(tol, dict):
        raise TrackError(f"{where} must be a mapping")
    if "reason" in tol and not isinstance(tol["reason"], str):
        raise TrackError(f"{where}.reason must be text")
    keys = set(tol) - {"reason"}
    if kind == TIMING and keys == {"factor", "alpha", "test"}:
        _real(f"{where}.factor", tol["factor"], lo=1.0)
        _real(f"{where}.alpha", tol["alpha"], lo=0.0, hi=1.0, open_lo=True, open_hi=True)
        if tol["test"] not in TESTS:
            raise TrackError(f"{where}.test {tol['test']!r} is not one of {', '.join(TESTS)}")
        return
    if keys != {"abs", "rel"}:
        raise TrackError(f"{where} must be {{abs, rel}}" + (" or {factor, alpha, test}" if kind == TIMING else ""))
    for k in ("abs", "rel"):
        v = tol[k]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
            raise TrackError(f"{where}.{k} must be a non-negative number")


def check_baseline(data) -> dict:
    """``data`` if it is a valid baseline, else TrackError saying why."""
    if not isinstance(data, dict):
        raise TrackError("not a JSON object")
    if data.get("format") != BASELINE_FORMAT:
        raise TrackError(f"format {data.get('format')!r}, expected {BASELINE_FORMAT!r}")
    if data.get("version") not in BASELINE_VERSIONS:
        raise TrackError(f"version {data.get('version')!r}, expected one of {', '.join(map(str, BASELINE_VERSIONS))}")
    tols = data.get("tolerances")
    if not isinstance(tols, dict):
        raise TrackError("tolerances must be a mapping")
    for kind in (ACCURACY, ITERATIONS, TIMING):
        _check_tol(f"tolerances.{kind}", tols.get(kind), kind)
    per = tols.get("figures", {})
    if not isinstance(per, dict):
        raise TrackError("tolerances.figures must be a mapping {figure: tolerance}")
    for k, v in per.items():
        _check_tol(f"tolerances.figures.{k}", v, SPEC[k].kind if k in SPEC else ACCURACY)
    figs = data.get("figures")
    if not isinstance(figs, dict) or not figs:
        raise TrackError("figures must be a non-empty mapping {name: {job, figure, value}}")
    for name, f in figs.items():
        if (not isinstance(f, dict) or not isinstance(f.get("job"), str) or f.get("figure") not in SPEC
                or "value" not in f or name != f"{f['job']}/{f['figure']}"):
            raise TrackError(f"figure {name!r} is not {{job, figure (a tracked figure), value}}")
        v = f["value"]
        if SPEC[f["figure"]].kind != DETERMINISTIC and v is not None and _number(v) is None:
            raise TrackError(f"figure {name!r}: value {v!r} is not a number")
        if "noise" in f:
            _real(f"figure {name!r}: noise", f["noise"], lo=1.0)
    samples = data.get("samples", {})
    if not isinstance(samples, dict):
        raise TrackError("samples must be a mapping {job: [per-step samples]}")
    for job, xs in samples.items():
        if (not isinstance(xs, list) or not xs
                or any(_number(x) is None or x <= 0 for x in xs)):
            raise TrackError(f"samples of {job!r} must be a non-empty list of positive numbers")
    return data


def load_baseline(path) -> dict:
    """The baseline in ``path``; TrackError (one line) when it is missing or corrupt."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise TrackError(f"no baseline at {path} (create it with: python -m bench.track SWEEP_DIR "
                         f"--baseline {path} --update-baseline)") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise TrackError(f"baseline {path} is unreadable ({exc})") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise TrackError(f"baseline {path} is not valid JSON ({exc}); regenerate it with --update-baseline") from None
    try:
        return check_baseline(data)
    except TrackError as exc:
        raise TrackError(f"baseline {path} is corrupt: {exc}; regenerate it with --update-baseline") from None


def store_samples(xs: list) -> list:
    """Per-step samples as a baseline keeps them: at most MAX_SAMPLES evenly spaced
    order statistics, SAMPLE_DIGITS significant digits."""
    import numpy as np

    xs = np.sort(np.asarray(xs, dtype=float))
    if len(xs) > MAX_SAMPLES:
        xs = xs[np.round(np.linspace(0, len(xs) - 1, MAX_SAMPLES)).astype(int)]
    return [float(f"{x:.{SAMPLE_DIGITS}g}") for x in xs]


def upgrade_tolerances(tols: dict) -> tuple[dict, bool]:
    """(tolerances, changed): version-1 timing tolerances ({abs, rel}) replaced by the
    defaults ({factor, alpha, test}); everything else kept."""
    out = json.loads(json.dumps(tols))
    changed = False
    if "factor" not in out.get(TIMING, {}):
        out[TIMING], changed = DEFAULT_TOLERANCES[TIMING], True
    per = out.setdefault("figures", {})
    for name, tol in list(per.items()):
        if name in SPEC and SPEC[name].kind == TIMING and "factor" not in tol:
            per[name], changed = DEFAULT_TOLERANCES["figures"].get(name, DEFAULT_TOLERANCES[TIMING]), True
    for name, tol in DEFAULT_TOLERANCES["figures"].items():
        if SPEC[name].kind == TIMING and name not in per and changed:
            per[name] = tol
    return out, changed


def timing_noise(figs: list[Figure], calibration: list[list[Figure]]) -> dict:
    """{figure name: noise} of every timing figure: the widest factor by which its value in
    a calibration sweep (the same code, another time, e.g. under load) differs from ``figs``'
    either way (>= 1; 1 without calibration sweeps)."""
    out = {}
    for f in figs:
        if f.spec.kind != TIMING or _number(f.value) is None or f.value <= 0:
            continue
        widest = 1.0
        for cal in calibration:
            v = next((_number(g.value) for g in cal if g.name == f.name), None)
            if v is not None and v > 0:
                widest = max(widest, v / f.value, f.value / v)
        out[f.name] = round(widest, 3)
    return out


def make_baseline(figs: list[Figure], sweep: Sweep, prov: dict, tolerances: dict,
                  calibration: list[tuple[Path, list[Figure]]] = ()) -> dict:
    """The baseline of ``figs`` (from ``sweep``); ``calibration``: (dir, figures) of more
    sweeps of the same code, whose per-step samples are pooled with this one's and whose
    spread sets each timing figure's ``noise``."""
    samples = {}
    for f in figs:
        if f.spec.kind == TIMING and f.samples:
            pooled = list(f.samples)
            for _, cal in calibration:
                g = next((g for g in cal if g.job == f.job and g.spec.kind == TIMING and g.samples), None)
                pooled += list(g.samples) if g is not None else []
            samples[f.job] = store_samples(pooled)
    noise = timing_noise(figs, [cal for _, cal in calibration])
    return {
        "format": BASELINE_FORMAT,
        "version": BASELINE_VERSION,
        "note": ("figures of one sweep, compared by python -m bench.track; regenerate with "
                 "python -m bench.track SWEEP_DIR --baseline THIS_FILE --update-baseline "
                 "(tolerances are kept). Limits: smaller is better: base + abs + rel*|base|; "
                 "larger is better: base - abs - rel*|base|; deterministic: equal; timing: a "
                 "regression when now > factor*base AND the one-sided Mann-Whitney U test of the "
                 "job's per-step samples (per-step min solve time over repetitions / the same "
                 "for the same-run ipopt job) now against `samples` here gives p < alpha, where a "
                 "figure's `noise` (its widest spread over the `calibration` sweeps, >= 1) widens "
                 "its factor to factor*noise."),
        "created_at": _now(),
        "git_sha": prov["git_sha"],
        "git_dirty": prov["git_dirty"],
        "date": prov["date"],
        "machine": prov["machine"],
        "sweep": prov["sweep"],
        "repetitions": {j: len(rs) for j, rs in sorted(sweep.groups.items())},
        "tolerances": tolerances,
        "figures": {f.name: {"job": f.job, "figure": f.figure, "kind": f.spec.kind, "unit": f.spec.unit,
                             "better": f.spec.better, "value": f.value,
                             **({"noise": noise[f.name]} if f.name in noise else {})} for f in figs},
        "samples": samples,
        "calibration": [str(path) for path, _ in calibration],
    }


def write_baseline(path: Path, data: dict) -> Path:
    check_baseline(data)
    text = json.dumps(data, indent=1, sort_keys=True, allow_nan=False)
    # one line per list of samples (not one line per number)
    text = re.sub(r"\[\s*([-+0-9.eE,\s]+?)\s*\]", lambda m: "[" + ", ".join(m.group(1).split()).replace(",,", ",") + "]",
                  text)
    return records.atomic_write_text(Path(path), text + "\n")


def tolerance(baseline: dict, figure: str) -> dict:
    tols = baseline["tolerances"]
    return tols.get("figures", {}).get(figure) or tols[SPEC[figure].kind]


# --------------------------------------------------------------------------- comparison


def significance(now: list, base: list, test: str = "mannwhitneyu") -> float:
    """One-sided p-value that the samples ``now`` are larger than ``base``."""
    from scipy.stats import mannwhitneyu

    if test not in TESTS:
        raise TrackError(f"unknown test {test!r}")
    return float(mannwhitneyu(now, base, alternative="greater").pvalue)


@dataclass
class Row:
    name: str
    baseline: object
    now: object
    limit: str


@dataclass
class Comparison:
    regressions: list       # [Row]
    improvements: list      # [Row] better than the baseline beyond the tolerance
    compared: int
    new: list               # names not in the baseline
    skipped: int            # figures of missing jobs (their status row says it)
    not_significant: list = field(default_factory=list)   # [Row] timing past its factor, test not significant


def _timing_row(name: str, b: dict, f, base, value, tol: dict, baseline: dict, res: Comparison) -> None:
    """Compare one timing figure with a {factor, alpha, test} tolerance, its factor widened
    by the figure's calibrated ``noise``."""
    noise = float(b.get("noise", 1.0))
    factor, alpha = tol["factor"] * noise, tol["alpha"]
    limit = factor * base
    why = f"{_fmt(float(tol['factor']))}x" + (f" * noise {_fmt(noise)}" if noise > 1.0 else "")
    text = f"<= {_fmt(limit)} ({why}) or p >= {_fmt(float(alpha))}"
    if value is None:
        res.regressions.append(Row(name, base, value, text))
        return
    if value <= limit:
        if value < base / factor:
            res.improvements.append(Row(name, base, value, f">= {_fmt(base / factor)} (1/{why})"))
        return
    now_s, base_s = (f.samples if f is not None else None), baseline.get("samples", {}).get(b["job"])
    if not now_s or not base_s:
        res.regressions.append(Row(name, base, value, f"<= {_fmt(limit)} ({why}; "
                                                      f"no per-step samples: factor only)"))
        return
    p = significance(now_s, base_s, tol["test"])
    text = f"{text}: {tol['test']} p {p:.2g}"
    (res.regressions if p < alpha else res.not_significant).append(Row(name, base, value, text))


def compare(figs: list[Figure], baseline: dict, kinds=KINDS) -> Comparison:
    """Every baseline figure of ``kinds`` against ``figs``."""
    now = {f.name: f for f in figs}
    missing_jobs = {f.job for f in figs if f.figure == "status" and f.value == MISSING}
    res = Comparison([], [], 0, sorted(n for n, f in now.items()
                                       if n not in baseline["figures"] and f.spec.kind in kinds), 0)
    for name in sorted(baseline["figures"]):
        b = baseline["figures"][name]
        spec = SPEC[b["figure"]]
        if spec.kind not in kinds:
            continue
        if b["job"] in missing_jobs and b["figure"] != "status":
            res.skipped += 1
            continue
        res.compared += 1
        base = b["value"]
        f = now.get(name)
        value = f.value if f is not None else None
        if spec.better == "equal":
            if not _same(value, base):
                res.regressions.append(Row(name, base, value, f"= {_fmt(base)}"))
            continue
        base, value = _number(base), _number(value)
        if base is None:
            if value is not None:
                res.new.append(name)
            continue
        tol = tolerance(baseline, spec.figure)
        if "factor" in tol:
            _timing_row(name, b, f, base, value, tol, baseline, res)
            continue
        margin = tol["abs"] + tol["rel"] * abs(base)
        if spec.better == "smaller":
            limit, text = base + margin, f"<= {_fmt(base + margin)}"
            worse = value is None or value > limit
            better = value is not None and value < base - margin
        else:
            limit, text = base - margin, f">= {_fmt(base - margin)}"
            worse = value is None or value < limit
            better = value is not None and value > base + margin
        if worse:
            res.regressions.append(Row(name, base, value, text))
        elif better:
            res.improvements.append(Row(name, base, value, text))
    return res



def _same(a, b) -> bool:
    """Exact equality of deterministic values (a bool equals only a bool; 3 equals 3.0)."""
    if isinstance(a, bool) or isinstance(b, bool):
        return type(a) is type(b) and a == b
    return a == b


def table(rows: list[Row]) -> str:
    head = ("figure", "baseline", "now", "limit")
    cells = [head] + [(r.name, _fmt(r.baseline), _fmt(r.now), r.limit) for r in rows]
    widths = [max(len(c[i]) for c in cells) for i in range(4)]
    lines = ["  ".join(c[i].ljust(widths[i]) if i == 0 else c[i].rjust(widths[i]) for i in range(4)).rstrip()
             for c in cells]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)


# --------------------------------------------------------------------------- main


def _warn(message: str) -> None:
    print(f"bench.track: warning: {message}", file=sys.stderr)


def _kinds(text: str) -> tuple:
    kinds = tuple(k.strip() for k in text.split(",") if k.strip())
    bad = [k for k in kinds if k not in KINDS]
    if bad or not kinds:
        raise argparse.ArgumentTypeError(f"unknown kind {bad[0] if bad else text!r} (kinds: {', '.join(KINDS)})")
    return kinds


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m bench.track",
        description="Track a sweep: latest.json (github-action-benchmark), history, plots, "
                    "and a comparison with the baseline (exit 1 on a regression).")
    p.add_argument("sweep_dir", type=Path, metavar="SWEEP_DIR")
    p.add_argument("--baseline", type=Path, default=DEFAULT_BASELINE,
                   help=f"baseline file (default {DEFAULT_BASELINE})")
    p.add_argument("--out", type=Path, default=DEFAULT_OUT,
                   help=f"where latest.json, history.jsonl and plots/ go (default {DEFAULT_OUT})")
    p.add_argument("--update-baseline", action="store_true",
                   help="rewrite the baseline from this sweep (keeps its tolerances) instead of comparing")
    p.add_argument("--calibrate", type=Path, nargs="+", default=[], metavar="SWEEP",
                   help="with --update-baseline: more sweeps of the same code (e.g. under load) whose "
                        "spread widens each timing figure's factor and whose samples are pooled")
    p.add_argument("--plot", action="store_true", help="draw the history of every figure to OUT/plots/*.png")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--only", type=_kinds, default=KINDS, metavar="KINDS",
                   help=f"compare only these kinds (comma list of {', '.join(KINDS)}; default all)")
    g.add_argument("--no-timing", dest="only", action="store_const",
                   const=tuple(k for k in KINDS if k != TIMING),
                   help="compare everything but the timing ratios (noisy on shared machines)")
    return p


def main(argv=None) -> int:
    args = parser().parse_args(argv)
    try:
        return _main(args)
    except TrackError as exc:
        print(f"bench.track: error: {exc}", file=sys.stderr)
        return 2


def _main(args) -> int:
    if args.calibrate and not args.update_baseline:
        raise TrackError("--calibrate goes with --update-baseline (it measures a new baseline's noise)")
    sweep = load_sweep(args.sweep_dir)
    for msg in sweep.warnings:
        _warn(msg)
    baseline, baseline_error = None, None
    try:
        baseline = load_baseline(args.baseline)
    except TrackError as exc:
        baseline_error = exc
    own = figures(sweep)
    figs = own + missing_figures(sweep, baseline)
    for job in sweep.orphans:
        _warn(f"{sweep.path / job}: no valid {records.RESULT_FILE} (the job did not finish?)")
    prov = provenance(sweep)

    out = Path(args.out)
    entries = latest(figs, sweep, prov)
    write_latest(out / LATEST_FILE, entries)
    added = append_history(out / HISTORY_FILE, history_lines(figs, prov, _now()))
    print(f"bench.track: {len(sweep.records)} records, {len(figs)} figures -> {out / LATEST_FILE} "
          f"({len(entries)} entries); history {out / HISTORY_FILE}: "
          + (f"+{added} lines" if added else "this sweep is already in it"))
    if args.plot:
        pngs = plot_history(read_history(out / HISTORY_FILE), out / PLOTS_DIR)
        print(f"bench.track: {len(pngs)} plots -> {out / PLOTS_DIR}")

    if args.update_baseline:
        tols = baseline["tolerances"] if baseline is not None else DEFAULT_TOLERANCES
        if baseline_error is not None and Path(args.baseline).exists():
            _warn(f"{baseline_error}; writing a new one with the default tolerances")
        tols, upgraded = upgrade_tolerances(tols)
        if upgraded:
            _warn("the old baseline's timing tolerances were abs + rel (version 1): "
                  "replaced by the defaults (factor and Mann-Whitney U test)")
        calibration = []
        for path in args.calibrate:
            cal = load_sweep(path)
            if provenance(cal)["git_sha"] != prov["git_sha"]:
                _warn(f"calibration sweep {path} ran other code (git {str(provenance(cal)['git_sha'])[:12]})")
            calibration.append((Path(path), figures(cal)))
        data = make_baseline(own, sweep, prov, tols, calibration)
        write_baseline(args.baseline, data)
        bad = sorted(f"{r['job_dir']} ({r['status']})" for r in sweep.records if r["status"] not in records.FINISHED)
        print(f"bench.track: baseline {args.baseline} written from {sweep.path} "
              f"({len(sweep.jobs)} jobs, {len(sweep.records)} records, per-step samples of "
              f"{len(data['samples'])} timed jobs, git {str(prov['git_sha'])[:12]})")
        if calibration:
            widest = sorted(((v["noise"], n) for n, v in data["figures"].items() if "noise" in v), reverse=True)
            print(f"bench.track: noise from {len(calibration)} calibration sweeps; widest: "
                  + ", ".join(f"{n} {x:.3g}" for x, n in widest[:3]))
        if bad:
            _warn(f"the baseline records jobs that failed: {', '.join(bad)}")
        return 0

    if baseline_error is not None:
        raise baseline_error
    if TIMING in args.only and not baseline.get("samples"):
        _warn(f"baseline {args.baseline} holds no per-step samples (version {baseline.get('version')}): "
              "timing figures are compared on their tolerance alone (regenerate it with --update-baseline)")
    res = compare(figs, baseline, args.only)
    where = (f"baseline {args.baseline} (git {str(baseline.get('git_sha'))[:12]}, {baseline.get('date')}); "
             f"compared: {', '.join(args.only)}")
    if res.new:
        print(f"bench.track: {len(res.new)} figures not in the baseline (not compared): "
              + ", ".join(res.new[:5]) + (" ..." if len(res.new) > 5 else ""))
    if res.improvements:
        print(f"bench.track: {len(res.improvements)} figures better than the baseline beyond tolerance "
              f"(regenerate it with --update-baseline if this is intended):\n" + table(res.improvements))
    if res.not_significant:
        print(f"bench.track: {len(res.not_significant)} timing figures past their factor but not significantly "
              f"slower per step (noise, not counted):\n" + table(res.not_significant))
    if res.regressions:
        print(f"bench.track: {len(res.regressions)} regressions against {where}:\n" + table(res.regressions))
        return 1
    print(f"bench.track: no regression: {res.compared} figures within limits against {where}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
