"""The tracker's baseline file (bench.track): checked on load, made from a sweep (and its
calibration sweeps), written atomically; its tolerances per kind and per figure."""

from __future__ import annotations



import json
import math
import re
from pathlib import Path

from bench import records
from bench.perf_figures import (ACCURACY, DEFAULT_TOLERANCES, DETERMINISTIC, ITERATIONS, SPEC, TIMING, Figure, Sweep,
                                 TrackError, _now, _number)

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
