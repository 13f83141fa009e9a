"""The fault-injection suite: ``python -m bench.faults [--quick] [--keep DIR] [--table]``.

In a temporary directory (``--keep DIR`` to keep the files) it

1. feeds every bad input of :data:`bench.bad_inputs.BAD_INPUTS` (the table of
   ``docs/validation.md``) to the CLI (``bench.app.main``, in this process):
   each must exit 2 with ONE line naming the field, and write no folder;
2. runs sweeps with the ``fault`` solver (``hoverform/solvers/fault.py``)
   injecting failures, NaN solutions and time-cap overruns at random (seeded)
   and chosen steps, and checks each job's record, steps table and rerun
   recording against the injection schedule (:func:`hoverform.solvers.fault.schedule`);
3. kills a sweep (``python -m bench`` in a subprocess) with SIGKILL while a job
   is running, checks that no ``result.json`` is corrupt and that the killed
   job's recording is flagged ``unfinished``, and resumes the sweep;
4. damages a finished sweep (truncated and foreign ``result.json``, garbage and
   truncated recordings, a truncated steps table, a stale temp file) and checks
   that the readers (``bench.records``, ``bench.report``, ``bench.track`` if
   present) skip the bad files with a warning and that a resumed sweep restores
   the damaged record;

then prints ``bad inputs tried: N, faults injected: N, runs killed: N, records
lost: N``. Records lost: finished jobs whose ``result.json`` is missing or
corrupt after everything. Exit code 1 when a record was lost, a bad input was
not rejected cleanly, or any other check failed (each is listed above the
summary); 0 otherwise. ``--quick`` (about a minute) runs fewer and shorter jobs.
``--table`` prints the bad-input table of docs/validation.md and exits.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd

from bench import records
from bench.bad_inputs import CLI_INPUTS, cli_verdict, library_error, markdown_table, run_cli

ROOT = Path(__file__).resolve().parent.parent


# --------------------------------------------------------------------------- report


@dataclass
class Tally:
    bad_inputs: int = 0
    faults: int = 0
    killed: int = 0
    lost: int = 0
    problems: list = field(default_factory=list)
    finished: dict = field(default_factory=dict)      # sweep dir -> job names that finished

    def check(self, ok: bool, what: str) -> bool:
        if not ok:
            self.problems.append(what)
            print(f"  PROBLEM: {what}", flush=True)
        return ok

    def line(self) -> str:
        return (f"bad inputs tried: {self.bad_inputs}, faults injected: {self.faults}, "
                f"runs killed: {self.killed}, records lost: {self.lost}")


def _say(text: str) -> None:
    print(f"bench.faults: {text}", flush=True)


# --------------------------------------------------------------------------- 1. bad inputs


def check_bad_inputs(tmp: Path, tally: Tally, rows=CLI_INPUTS) -> None:
    """Every row at the CLI: exit 2, one line naming the field, no folder."""
    from hoverform.errors import ConfigError

    for i, row in enumerate(rows):
        ok, text = cli_verdict(row, tmp / f"bad-{i}")
        tally.bad_inputs += 1
        tally.check(ok, f"bad input {row.id} ({' '.join(row.overrides)}): {text}")
        if row.run is not None:
            exc = library_error(row)
            tally.check(isinstance(exc, ConfigError) and exc.field == row.field and "\n" not in str(exc),
                        f"bad input {row.id} (library): {type(exc).__name__}: {exc}")


# --------------------------------------------------------------------------- 2. injected faults


def _jobs(overrides: list[str], sweep_dir: Path) -> list[str]:
    from bench import plan

    with plan.hydra_session() as session:
        return [j.name for j in plan.prepare(session, [*overrides, f"hydra.sweep.dir={sweep_dir}"]).jobs]


def _sweep(overrides: list[str], sweep_dir: Path, tally: Tally, log: Path) -> None:
    code, out, err = run_cli([*overrides, f"hydra.sweep.dir={sweep_dir}"])
    with log.open("a") as f:
        f.write(f"$ python -m bench {' '.join(overrides)}\n{out}{err}\n")
    tally.check(code == 0, f"sweep {' '.join(overrides)} exited {code}: {err.strip()[-300:]}")


def check_fault_job(job: Path, opts: dict) -> tuple[int, list[str]]:
    """(faults injected, problems) of one finished job of a fault sweep, from its
    files only: the record, steps.parquet and run.rrd against the schedule."""
    from bench import rerun_log
    from hoverform.solvers.fault import schedule

    problems = []
    rec = records.read_result(job)
    if rec is None:
        return 0, [f"{job.name}: no valid result.json"]
    steps = pd.read_parquet(job / records.STEPS_FILE)
    vc = steps[steps.craft == 0].sort_values("step")
    n = int((vc["mode"] != "off").sum())       # steps that solved: all until the updater switches OFF
    expected = schedule(n, opts.get("fail_at", ()), opts.get("rate", 0.0), opts.get("seed", 0))
    failed = set(vc.step[~vc.solver_ok.astype(bool)].astype(int))
    if not set(expected) <= failed:
        problems.append(f"{job.name}: injected steps {sorted(set(expected) - failed)} not counted as failures")
    if rec["solver_failures"] != len(failed):
        problems.append(f"{job.name}: record solver_failures {rec['solver_failures']} != {len(failed)} failed steps")
    fallbacks = int((vc["plan"] == "fallback").sum())
    if rec.get("solver_fallbacks") != fallbacks:
        problems.append(f"{job.name}: record solver_fallbacks {rec.get('solver_fallbacks')} != {fallbacks}")
    texts = rerun_log.read_text(job / records.RRD_FILE, "events")
    logged = [t for t in texts if t.startswith("solver_failure") and "injected" in t]
    if len(logged) != len(expected):
        problems.append(f"{job.name}: {len(logged)} injected faults in run.rrd, {len(expected)} expected")
    if rerun_log.recording_status(job / records.RRD_FILE) != rerun_log.COMPLETE:
        problems.append(f"{job.name}: recording {rerun_log.recording_status(job / records.RRD_FILE)}")
    braked = bool(len(vc)) and vc["plan"].iloc[-1] == "braking"
    if braked and rec["status"] != "failed":
        problems.append(f"{job.name}: braked but status {rec['status']}")
    if rec["status"] == "failed" and not any(t.startswith("run failed") for t in texts):
        problems.append(f"{job.name}: failed run without its error in run.rrd")
    return len(expected), problems


def _job_opts(job: Path) -> dict:
    from omegaconf import OmegaConf

    cfg = OmegaConf.to_container(OmegaConf.load(job / records.CONFIG_FILE), resolve=True)
    return cfg["solver"]["options"]


def check_faults(tmp: Path, tally: Tally, quick: bool) -> list[tuple[list[str], Path]]:
    """Sweeps with the fault solver; returns the (overrides, sweep dir) of each."""
    steps = 25 if quick else 60
    seeds = "0,1" if quick else "0,1,2,3,4"
    base = ["solver=fault", "solver.options.inner=ipopt", "solver.options.inner_options=null",
            f"max_steps={steps}"]
    sweeps = [
        (base + ["solver.options.rate=0.1", f"solver.options.seed={seeds}", "solver.options.mode=fail,nan",
                 "solver.options.fail_at=[1]"], tmp / "faults-random"),
        (base + ["solver.options.mode=slow", "solver.options.fail_at=[3,7]", "+solver.time_cap=0.5"],
         tmp / "faults-slow"),
        (base + ["solver.options.mode=fail", "solver.options.fail_at=[4,5,6,7]", "solver.max_failures=3"],
         tmp / "faults-braking"),
    ]
    if not quick:
        sweeps.append((base + ["solver.options.inner=sqp", "solver.options.inner_options.qpsol=qrqp",
                               "solver.options.rate=0.2", "solver.options.seed=7", "mpc.warm_start=false"],
                       tmp / "faults-cold"))
    for overrides, sweep in sweeps:
        _say(f"faults: python -m bench {' '.join(overrides)}")
        names = _jobs(overrides, sweep)
        _sweep(overrides, sweep, tally, tmp / "sweeps.log")
        tally.finished[sweep] = names
        for name in names:
            job = sweep / name
            try:
                n, problems = check_fault_job(job, _job_opts(job))
            except Exception as exc:  # noqa: BLE001 - a missing or unreadable file is a finding
                n, problems = 0, [f"{name}: {type(exc).__name__}: {exc}"]
            tally.faults += n
            for p in problems:
                tally.check(False, p)
    return sweeps


# --------------------------------------------------------------------------- 3. SIGKILL and resume


def _bench_cmd(overrides: list[str]) -> list[str]:
    return [sys.executable, "-m", "bench", *overrides]


def _env() -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    return env


def kill_mid_job(overrides: list[str], sweep: Path, timeout: float = 180.0) -> Path | None:
    """Start ``python -m bench OVERRIDES`` and SIGKILL it while a job is running (after
    at least one finished). Returns the killed job's folder (None: it ended first)."""
    proc = subprocess.Popen(_bench_cmd(overrides), cwd=ROOT, env=_env(), stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, start_new_session=True)
    victim = None
    try:
        deadline = time.monotonic() + timeout
        while proc.poll() is None and time.monotonic() < deadline:
            done = list(sweep.glob(f"*/{records.RESULT_FILE}"))
            running = [p.parent for p in sweep.glob(f"*/{records.RRD_FILE}")
                       if not (p.parent / records.RESULT_FILE).exists() and p.stat().st_size > 4096]
            if done and running:
                victim = running[0]
                os.killpg(proc.pid, signal.SIGKILL)
                break
            time.sleep(0.01)
    finally:
        if proc.poll() is None and victim is None:
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    return victim if proc.returncode == -signal.SIGKILL else None


def check_kill_resume(tmp: Path, tally: Tally, quick: bool) -> None:
    """SIGKILL a sweep mid-job (twice unless quick), check the files, resume it."""
    from bench import rerun_log

    sweep = tmp / "killed"
    overrides = ["solver=ipopt", "mpc.n_points=3,4,5" if quick else "mpc.n_points=3,4,5,6",
                 "max_steps=40" if quick else "max_steps=80", f"hydra.sweep.dir={sweep}"]
    names = _jobs(overrides[:-1], sweep)
    tally.finished[sweep] = names
    for attempt in range(1 if quick else 2):
        before = {p.parent.name: p.stat().st_mtime_ns for p in sweep.glob(f"*/{records.RESULT_FILE}")}
        _say(f"kill: python -m bench {' '.join(overrides)} (SIGKILL mid-job)")
        victim = kill_mid_job(overrides, sweep)
        if not tally.check(victim is not None, "the sweep ended before it could be killed mid-job"):
            continue
        tally.killed += 1
        for p in sweep.glob(f"*/{records.RESULT_FILE}"):
            tally.check(records.read_result(p) is not None, f"{p}: corrupt result.json after SIGKILL")
        tally.check(not (victim / records.RESULT_FILE).exists(), f"{victim.name}: killed job has a result.json")
        status = rerun_log.recording_status(victim / records.RRD_FILE)
        tally.check(status == rerun_log.UNFINISHED, f"{victim.name}: killed job's recording is {status!r}")
        if attempt == 0 and not quick:
            continue      # kill the resumed sweep once more before letting it finish
        _say("kill: resume")
        proc = subprocess.run(_bench_cmd(overrides), cwd=ROOT, env=_env(), capture_output=True, text=True,
                              timeout=600)
        tally.check(proc.returncode == 0, f"resume exited {proc.returncode}: {proc.stderr.strip()[-300:]}")
        for name, mtime in before.items():
            p = sweep / name / records.RESULT_FILE
            tally.check(p.exists() and p.stat().st_mtime_ns == mtime, f"{name}: finished job was redone")
        for name in names:
            tally.check(rerun_log.is_complete(sweep / name / records.RRD_FILE),
                        f"{name}: recording not complete after resume")


# --------------------------------------------------------------------------- 4. damaged files


def check_damage(tmp: Path, tally: Tally, overrides: list[str], sweep: Path) -> None:
    """Damage the finished sweep ``sweep`` (of ``overrides``, 2 jobs or more): the readers
    skip the bad files with warnings, and running the sweep again restores the record."""
    from bench import rerun_log

    names = tally.finished.setdefault(sweep, _jobs(overrides, sweep))
    truncated_rec, damaged_aux = sweep / names[0], sweep / names[-1]
    text = (truncated_rec / records.RESULT_FILE).read_text()
    (truncated_rec / records.RESULT_FILE).write_text(text[: len(text) // 2])
    rrd = (damaged_aux / records.RRD_FILE).read_bytes()
    (damaged_aux / records.RRD_FILE).write_bytes(rrd[: len(rrd) // 2])
    steps = (damaged_aux / records.STEPS_FILE).read_bytes()
    (damaged_aux / records.STEPS_FILE).write_bytes(steps[: len(steps) // 3])
    for name, files in {
        "zz-foreign": {records.RESULT_FILE: json.dumps({"hello": "world", "schema_version": 99})},
        "zz-not-json": {records.RESULT_FILE: "\x00\x01 not json {", records.RRD_FILE: "garbage, not a recording"},
        "zz-list": {records.RESULT_FILE: "[1, 2, 3]"},
        "zz-stale-tmp": {f".{records.RESULT_FILE}.abc123.tmp": text},
    }.items():
        (sweep / name).mkdir()
        for fname, content in files.items():
            (sweep / name / fname).write_text(content)
    bad = {truncated_rec.name, "zz-foreign", "zz-not-json", "zz-list"}

    _say(f"damage: {len(bad)} bad result.json, 2 bad recordings, 1 truncated steps table in {sweep.name}")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        df = records.collect(sweep)
    warned = " ".join(str(w.message) for w in caught)
    tally.check(set(df.job_dir) == set(names) - {truncated_rec.name},
                f"records.collect kept {sorted(df.job_dir)}")
    for name in bad:
        tally.check(name in warned, f"records.collect did not warn about {name}")
    tally.check("zz-stale-tmp" not in warned and "zz-stale-tmp" not in set(df.job_dir),
                "a stale temp file was taken for a record")
    for path, want in ((damaged_aux / records.RRD_FILE, (rerun_log.UNFINISHED, rerun_log.UNREADABLE)),
                       (sweep / "zz-not-json" / records.RRD_FILE, (rerun_log.UNREADABLE,))):
        status = rerun_log.recording_status(path)
        tally.check(status.startswith(want), f"{path}: recording_status {status!r}")

    from bench.report.build import build

    out = tmp / "report"
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            md = build([sweep], out).read_text()
        warned = " ".join(str(w.message) for w in caught)
        for name in bad:
            tally.check(name in warned, f"bench.report did not warn about {name}")
        tally.check("## Skipped files" in md, "REPORT.md has no skipped-files section")
        from bench.report import load

        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            got = load.steps(load.load([sweep]), damaged_aux)
        tally.check(got is None and any("unreadable steps" in str(w.message) for w in caught),
                    "bench.report read a truncated steps table without a warning")
    except Exception as exc:  # noqa: BLE001 - the report must not break on bad files
        tally.check(False, f"bench.report failed on a damaged sweep: {type(exc).__name__}: {exc}")
    check_track(sweep, tally, bad, tmp / "track")

    _say("damage: resume the damaged sweep")
    _sweep(overrides, sweep, tally, tmp / "sweeps.log")
    tally.check(records.read_result(truncated_rec) is not None, f"{truncated_rec.name}: record not restored")


def check_track(sweep: Path, tally: Tally, bad: set, out: Path) -> None:
    """``python -m bench.track SWEEP`` (when bench.track exists) on the damaged sweep: it
    must warn about each bad file and go on (baseline and outputs under ``out``)."""
    if not (ROOT / "bench" / "track.py").is_file():
        return
    from bench import track

    err = io.StringIO()
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(err), \
            warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            code = track.main([str(sweep), "--out", str(out), "--baseline", str(out / "baseline.json"),
                               "--update-baseline"])
        except Exception as exc:  # noqa: BLE001 - the tracker must not break on bad files
            code = f"{type(exc).__name__}: {exc}"
    said = err.getvalue() + " ".join(str(w.message) for w in caught)
    tally.check(code == 0, f"bench.track on a damaged sweep: {code}; {said.strip()[-300:]}")
    for name in bad:
        tally.check(name in said, f"bench.track did not warn about {name}")


# --------------------------------------------------------------------------- records lost


def count_lost(tally: Tally) -> int:
    """Finished jobs (every planned job of every sweep, once the sweep completed)
    whose result.json is missing or corrupt now."""
    lost = 0
    for sweep, names in tally.finished.items():
        for name in names:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                if records.read_result(sweep / name) is None:
                    lost += 1
                    print(f"  LOST: {sweep.name}/{name}", flush=True)
    return lost


def run_suite(tmp: Path, quick: bool = True) -> Tally:
    tally = Tally()
    t0 = time.perf_counter()
    _say(f"bad inputs: {len(CLI_INPUTS)} through the CLI validation")
    check_bad_inputs(tmp, tally)
    sweeps = check_faults(tmp, tally, quick)
    check_kill_resume(tmp, tally, quick)
    check_damage(tmp, tally, *sweeps[0])
    if not quick:
        _say("bad inputs: one through a real `python -m bench` process")
        row = next(b for b in CLI_INPUTS if b.id == "horizon-nan")
        out = tmp / "bad-subprocess"
        proc = subprocess.run(_bench_cmd([*row.overrides, f"hydra.sweep.dir={out}"]), cwd=ROOT, env=_env(),
                              capture_output=True, text=True, timeout=300)
        tally.bad_inputs += 1
        lines = proc.stderr.strip().splitlines()
        tally.check(proc.returncode == 2 and len(lines) == 1 and row.field in lines[0] and not out.exists(),
                    f"python -m bench {' '.join(row.overrides)}: exit {proc.returncode}, {proc.stderr!r}")
    tally.lost = count_lost(tally)
    _say(f"done in {time.perf_counter() - t0:.0f}s")
    return tally


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m bench.faults", description=__doc__.split("\n\n")[0])
    p.add_argument("--quick", action="store_true", help="fewer, shorter jobs (about a minute)")
    p.add_argument("--keep", type=Path, default=None, help="work in DIR (kept) instead of a temp dir")
    p.add_argument("--table", action="store_true", help="print the bad-input table (docs/validation.md)")
    args = p.parse_args(argv)
    if args.table:
        sys.stdout.write(markdown_table())
        return 0
    if args.keep is not None:
        args.keep.mkdir(parents=True, exist_ok=True)
        if any(args.keep.iterdir()):
            print(f"error: {args.keep} is not empty", file=sys.stderr)
            return 2
        tally = run_suite(args.keep.resolve(), args.quick)
    else:
        with tempfile.TemporaryDirectory(prefix="bench-faults-") as tmp:
            tally = run_suite(Path(tmp), args.quick)
    if tally.problems:
        print(f"{len(tally.problems)} problem(s):", *(f"  - {p}" for p in tally.problems), sep="\n")
    print(tally.line(), flush=True)
    return 1 if tally.problems or tally.lost else 0


if __name__ == "__main__":
    sys.exit(main())
