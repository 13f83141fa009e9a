"""Does bench.track cry wolf? The benchmark of issue 11's regression alerts.

::

    python -m bench.track_noise [--runs N] [--slow-runs N] [--baseline FILE]
                                [--make-baseline K] [--work DIR] [--no-load] [OVERRIDE ...]

runs, alternately, ``N`` *unchanged* passes and ``N`` *slowed* passes of the
nightly study followed by ``python -m bench.track`` against the baseline
(default ``results/perf/baseline.json``), each while a CPU-bound process
(``while True: pass``, pinned to one core) runs beside it:

- unchanged: ``python -m bench +experiment=nightly``: bench.track must find no
  regression;
- slowed: the same with ``solver=ipopt,fault_slowdown,rti_daqp``
  (``conf/solver/fault_slowdown.yaml``: sqp slowed 1.5x by the fault plug-in,
  standing in for sqp): bench.track must report a regression naming
  ``solver-sqp``.

``--make-baseline K`` first rewrites the baseline as the nightly CI should have
it: one quiet nightly sweep gives the figures, ``K`` more under the CPU-bound
process calibrate each timing figure's noise (``bench.track --update-baseline
--calibrate``); the passes that follow are new sweeps, not those.

Each pass prints its verdict, the regressions and the timing figures past their
factor that the Mann-Whitney test did not confirm, and the largest ratio
now/baseline over the timing figures (so the margin to the factor is visible);
the running counts follow every pass and end the output::

    unchanged: 0/10 runs with a regression
    slowed:    10/10 runs with a regression naming sqp (10/10 naming only sqp)

Sweeps, track outputs and ``passes.jsonl`` (one line per pass) go to ``--work``
(default ``/tmp/bench_track_noise``). Extra ``OVERRIDE``s go to every sweep. Exit
code 0 when both targets hold (no regression unchanged, every slowed pass names
sqp), 1 otherwise. ~8 min per pass on 2 cores (the nightly repeats each job 3x):
a benchmark, not a test.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SLOWED = ["solver=ipopt,fault_slowdown,rti_daqp"]
STAND_IN = "solver-sqp"
HOG = "import os, sys\ntry:\n    os.sched_setaffinity(0, {int(sys.argv[1])})\nexcept (AttributeError, OSError):\n    pass\nwhile True:\n    pass\n"


def _hog() -> subprocess.Popen:
    """A CPU-bound process on one core (the last one this process may use)."""
    try:
        cpu = max(os.sched_getaffinity(0))
    except AttributeError:
        cpu = 0
    return subprocess.Popen([sys.executable, "-c", HOG, str(cpu)], stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)


def _rows(text: str, header: str) -> list[str]:
    """Figure names of the table that follows the line containing ``header``."""
    lines = text.splitlines()
    for i, line in enumerate(lines):
        if line.startswith("bench.track:") and header in line:
            names = []
            for row in lines[i + 3:]:
                if not row.strip() or row.startswith("bench.track"):
                    break
                names.append(row.split()[0])
            return names
    return []


def _worst_ratio(latest: Path, baseline: dict) -> tuple[float | None, str | None]:
    """The largest now/baseline over the timing figures (and its name)."""
    try:
        entries = json.loads(latest.read_text())
    except (OSError, json.JSONDecodeError):
        return None, None
    best = (None, None)
    for e in entries:
        b = baseline["figures"].get(e["name"])
        if b is None or b.get("kind") != "timing" or not b.get("value"):
            continue
        r = e["value"] / b["value"]
        if best[0] is None or r > best[0]:
            best = (r, e["name"])
    return best


def _loadavg() -> float | None:
    try:
        return os.getloadavg()[0]
    except (AttributeError, OSError):
        return None


def one_pass(kind: str, index: int, work: Path, baseline: Path, overrides: list, load: bool) -> dict:
    sweep, out = work / f"{kind}-{index}", work / f"perf-{kind}-{index}"
    cmd = [sys.executable, "-m", "bench", "+experiment=nightly", *(SLOWED if kind == "slowed" else []),
           *overrides, f"hydra.sweep.dir={sweep}"]
    load_before = _loadavg()
    hog = _hog() if load else None
    t0 = time.time()
    try:
        with open(work / f"{kind}-{index}.log", "w") as log:
            code = subprocess.run(cmd, cwd=ROOT, stdout=log, stderr=subprocess.STDOUT).returncode
        track = subprocess.run([sys.executable, "-m", "bench.track", str(sweep), "--baseline", str(baseline),
                                "--out", str(out)], cwd=ROOT, capture_output=True, text=True)
    finally:
        if hog is not None:
            hog.kill()
            hog.wait()
    load_after = _loadavg()
    (work / f"{kind}-{index}.track.txt").write_text(track.stdout + track.stderr)
    regressions = _rows(track.stdout, "regressions against")
    noise = _rows(track.stdout, "not significantly slower")
    ratio, name = _worst_ratio(out / "latest.json", json.loads(baseline.read_text()))
    return {"kind": kind, "index": index, "sweep_exit": code, "track_exit": track.returncode,
            "regressions": regressions, "not_significant": noise, "worst_timing_ratio": ratio,
            "worst_timing_figure": name, "minutes": round((time.time() - t0) / 60, 1),
            "sweep": str(sweep), "load": load, "loadavg_1min": [load_before, load_after]}


def make_baseline(k: int, work: Path, baseline: Path, overrides: list, load: bool) -> int:
    """One quiet nightly sweep and ``k`` loaded ones, then the calibrated baseline from them."""
    sweeps = []
    for i in range(k + 1):
        sweep = work / ("base" if i == 0 else f"calibration-{i}")
        hog = _hog() if (load and i > 0) else None
        try:
            with open(work / f"{sweep.name}.log", "w") as log:
                code = subprocess.run([sys.executable, "-m", "bench", "+experiment=nightly", *overrides,
                                       f"hydra.sweep.dir={sweep}"], cwd=ROOT, stdout=log,
                                      stderr=subprocess.STDOUT).returncode
        finally:
            if hog is not None:
                hog.kill()
                hog.wait()
        print(f"[baseline] {sweep.name}: sweep exited {code}", flush=True)
        if code != 0:
            return code
        sweeps.append(str(sweep))
    cmd = [sys.executable, "-m", "bench.track", sweeps[0], "--baseline", str(baseline), "--out",
           str(work / "perf-base"), "--update-baseline"] + (["--calibrate", *sweeps[1:]] if k else [])
    done = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
    print(done.stdout + done.stderr, end="", flush=True)
    return done.returncode


def tally(results: list) -> tuple[str, bool]:
    clean = [r for r in results if r["kind"] == "unchanged"]
    slow = [r for r in results if r["kind"] == "slowed"]
    flagged = sum(1 for r in clean if r["track_exit"] != 0)
    named = sum(1 for r in slow if r["track_exit"] == 1 and any(STAND_IN in f for f in r["regressions"]))
    only = sum(1 for r in slow if r["track_exit"] == 1 and r["regressions"]
               and all(STAND_IN in f for f in r["regressions"]))
    text = (f"unchanged: {flagged}/{len(clean)} runs with a regression\n"
            f"slowed:    {named}/{len(slow)} runs with a regression naming sqp "
            f"({only}/{len(slow)} naming only sqp)")
    return text, flagged == 0 and named == len(slow)


def _ok(r: dict) -> str:
    if r["sweep_exit"] != 0:
        return f"sweep exited {r['sweep_exit']}"
    return {0: "no regression", 1: f"{len(r['regressions'])} regressions"}.get(r["track_exit"],
                                                                              f"track exited {r['track_exit']}")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m bench.track_noise", description=__doc__.split("\n\n")[0])
    p.add_argument("--runs", type=int, default=10, help="unchanged passes (default 10)")
    p.add_argument("--slow-runs", type=int, default=None, help="slowed passes (default: --runs)")
    p.add_argument("--baseline", type=Path, default=ROOT / "results" / "perf" / "baseline.json")
    p.add_argument("--work", type=Path, default=Path("/tmp/bench_track_noise"))
    p.add_argument("--make-baseline", type=int, default=None, metavar="K",
                   help="first rewrite --baseline from one quiet and K loaded nightly sweeps (calibrated noise)")
    p.add_argument("--no-load", dest="load", action="store_false", help="no CPU-bound process beside the passes")
    p.add_argument("overrides", nargs="*", metavar="OVERRIDE")
    args = p.parse_args(argv)
    slow_runs = args.runs if args.slow_runs is None else args.slow_runs
    work = args.work.resolve()
    work.mkdir(parents=True, exist_ok=True)
    if args.make_baseline is not None:
        if args.make_baseline < 0:
            print(f"bench.track_noise: error: --make-baseline {args.make_baseline} must be >= 0", file=sys.stderr)
            return 2
        code = make_baseline(args.make_baseline, work, args.baseline.resolve(), args.overrides, args.load)
        if code != 0:
            print(f"bench.track_noise: error: making the baseline failed (exit {code})", file=sys.stderr)
            return 2
    if not args.baseline.is_file():
        print(f"bench.track_noise: error: no baseline at {args.baseline}", file=sys.stderr)
        return 2
    plan = []
    for i in range(max(args.runs, slow_runs)):
        plan += [("unchanged", i + 1)] if i < args.runs else []
        plan += [("slowed", i + 1)] if i < slow_runs else []
    results = []
    for kind, i in plan:
        r = one_pass(kind, i, work, args.baseline.resolve(), args.overrides, args.load)
        results.append(r)
        with open(work / "passes.jsonl", "a") as f:
            f.write(json.dumps(r) + "\n")
        worst = (f"; largest timing now/baseline {r['worst_timing_ratio']:.3f} ({r['worst_timing_figure']})"
                 if r["worst_timing_ratio"] is not None else "")
        la = "/".join(f"{x:.1f}" for x in r["loadavg_1min"] if x is not None)
        print(f"[{kind} {i}] {_ok(r)} ({r['minutes']} min, load average {la} before/after){worst}")
        for name in r["regressions"]:
            print(f"    regression: {name}")
        for name in r["not_significant"]:
            print(f"    past its factor, not significant: {name}")
        print("  " + tally(results)[0].replace("\n", "\n  "), flush=True)
    text, ok = tally(results)
    print(text)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
