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
import re
import sys
from dataclasses import dataclass, field
from pathlib import Path

from bench import records
from bench.baseline import (TESTS, load_baseline, make_baseline,
                            tolerance, upgrade_tolerances, write_baseline)
from bench.perf_figures import (DEFAULT_TOLERANCES, KINDS, MISSING, REFERENCE_SOLVER, SPEC, TIMING, Figure,
                                Sweep, TrackError, _now, _number, figures, load_sweep, missing_figures,
                                provenance, references)

LATEST_FILE = "latest.json"
HISTORY_FILE = "history.jsonl"
PLOTS_DIR = "plots"
DEFAULT_OUT = Path("results/perf")
DEFAULT_BASELINE = DEFAULT_OUT / "baseline.json"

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
