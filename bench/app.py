"""The bench app: ``python -m bench [overrides]`` (Hydra, config in ``conf/``).

How a sweep runs
----------------
1. Compose the primary config (``conf/config.yaml``, ``hydra.mode: MULTIRUN``)
   with the command-line overrides.
2. Plan the jobs. Without an experiment: the cartesian product of
   ``hydra.sweeper.params`` (the default solver list) and the command-line
   overrides, key by key as Hydra's basic sweeper does (a command-line value
   for the same key wins). With ``+experiment=NAME``: the union, over the
   experiment's ``experiment.studies`` ({study: {key: values}}), of each study's
   cartesian product with the command-line overrides (these apply to every study
   and win over a study's value for the same key; ``hydra.sweeper.params`` does
   not apply). Every job of an experiment carries ``study=<name>``. With
   ``experiment.repeat: R`` (default 1) every job runs R times, interleaved:
   first repetition 1 of every job, then repetition 2, ...; a repetition
   carries ``rep=<r>`` (kept in its record) and its folder ends in ``_rep-<r>``.
3. Validate every job before anything runs: compose it with Hydra, resolve it,
   translate it to ``hoverform.RunConfig`` (``hoverform.config.from_dict``) and
   check the bench-only keys and the solver plug-in. The first bad job ends the
   command with a one-line message naming the field, exit code 2, and no folder
   is created.
4. Launch all jobs in ONE call of the configured Hydra launcher (basic by
   default; ``hydra/launcher=joblib`` for throughput) under one sweep dir. Each
   job's folder (``hydra.sweep.subdir``, set by bench) is named after the
   job's override choices: ``solver-sqp``, ``study-cases_scenario-failure``.
   Hydra's ``.hydra/`` folder is kept in each job folder.

bench drives the launcher itself instead of Hydra's sweeper because a custom
sweeper has to be a ``hydra_plugins`` package; the planning and validation
(:mod:`bench.plan`) are a few functions, and any Hydra launcher works unchanged (they all take a
list of override lists). Only Hydra's public API is used: ``hydra.initialize_config_dir``
and the ConfigLoader it sets up (:class:`bench.plan.Session`), ``hydra.core.utils.run_job``,
the launcher plug-in; Hydra's own commands (``--help``, ``--cfg``, ``--info``, shell
completion) go to ``hydra.main`` unchanged.

Each job (:func:`bench.job.job`) writes ``config.yaml``, ``steps.parquet``, ``run.rrd``
and last, atomically, ``result.json`` (see :mod:`bench.records`), then rebuilds
the sweep's ``summary.parquet``/``summary.csv`` from the job folders. A job that
raises writes a ``failed`` record and the sweep goes on. A job whose folder holds
a complete record for the same ``run_id`` and made by the same hoverform source
(``code_hash``) is skipped (resume) unless ``redo=true``; a record from other
code runs again unless ``reuse=stale``; ``retry_failed=true`` runs failed ones
again.

Exit codes: 0 when the sweep ran (failed jobs included: their records say so),
2 for a bad config (or a launcher that cannot start) before any run, 1 when the
launcher itself broke mid-sweep, 130 on Ctrl-C (resume with the same command
and ``hydra.sweep.dir``).
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

from omegaconf import OmegaConf, open_dict

from bench import records
from bench.job import job
from bench.plan import Callbacks, hydra_session, prepare
from bench.config import CONF_DIR, CONFIG_NAME, BadConfig, one_line, translate


def _fail(message: str) -> None:
    sys.stderr.write(f"bench: error: {message}\n")
    sys.stderr.flush()
    raise SystemExit(2)


# --------------------------------------------------------------------------- main


def _sweep(session, args, config_name: str) -> int:
    from hydra.core.plugins import Plugins
    from hydra.core.utils import JobStatus
    from hydra.types import HydraContext

    try:
        sw = prepare(session, args.overrides, config_name, with_log_configuration=True)
    except BadConfig as exc:
        _fail(str(exc))
    master, jobs, launch, ids, sweep_dir = sw.master, sw.jobs, sw.launch, sw.run_ids, sw.sweep_dir

    n = len(jobs)
    reuse = master.get("reuse") or "current"
    code = records.code_hash() if reuse != "stale" else None
    states = [records.resume_state(sweep_dir / j.name, rid, code=code) for j, rid in zip(jobs, ids)]
    done, stale = states.count("complete"), states.count("stale")
    redo = bool(master.get("redo"))
    exp = master.get("experiment")
    what = f"experiment {exp.name}" if exp is not None and exp.get("studies") else "sweep"
    notes = ([f"{done} already complete{', redone' if redo else ''}"] if done else []) + (
        [f"{stale} from other hoverform code (now {records.code_hash()}), {'redone' if redo else 'run again'}"]
        if stale else [])
    print(f"bench: {what}: {n} job{'s' * (n != 1)} -> {sweep_dir}"
          + (f" ({'; '.join(notes)})" if notes else ""), flush=True)

    callbacks = Callbacks(master)
    try:
        launcher = Plugins.instance().instantiate_launcher(
            hydra_context=HydraContext(config_loader=session.config_loader, callbacks=callbacks),
            task_function=job, config=master)
    except Exception as exc:  # noqa: BLE001 - e.g. no Slurm here: one line, before any folder
        if os.environ.get("HYDRA_FULL_ERROR") == "1":
            raise
        _fail(f"hydra/launcher: {master.hydra.launcher.get('_target_')} cannot start here: "
              f"{type(exc).__name__}: {one_line(exc)}")
    sweep_dir.mkdir(parents=True, exist_ok=True)
    OmegaConf.save(master, sweep_dir / records.MULTIRUN_FILE)
    callbacks.on_multirun_start(config=master, config_name=config_name)
    if sw.parallel:         # the jobs run in other processes (they map large tables from disk): free these
        from hoverform import reference
        reference.forget()
    batch = master.hydra.sweeper.get("max_batch_size") or n
    t0 = time.perf_counter()
    returns = []
    try:
        for start in range(0, n, batch):
            returns.extend(launcher.launch(launch[start:start + batch], initial_job_idx=start))
    except KeyboardInterrupt:
        records.write_summary(sweep_dir)
        sys.stderr.write(f"\nbench: interrupted; to resume, run the same command with "
                         f"hydra.sweep.dir={sweep_dir}\n")
        return 130
    except Exception as exc:  # noqa: BLE001 - the launcher itself broke (jobs never raise)
        if os.environ.get("HYDRA_FULL_ERROR") == "1":
            raise
        records.write_summary(sweep_dir)
        sys.stderr.write(f"bench: error: the launcher {master.hydra.launcher.get('_target_')} failed: "
                         f"{type(exc).__name__}: {one_line(exc)}\n")
        return 1
    callbacks.on_multirun_end(config=master, config_name=config_name)

    df = records.write_summary(sweep_dir)
    skipped = crashed = 0
    for j, r in zip(jobs, returns):
        if r.status == JobStatus.FAILED:
            crashed += 1
            sys.stderr.write(f"bench: job {j.name} crashed: {one_line(_raised(r))}\n")
        elif isinstance(r.return_value, dict) and r.return_value.get("status") == "skipped":
            skipped += 1
    counts = df["status"].value_counts().to_dict() if len(df) else {}
    tally = ", ".join(f"{counts[s]} {s}" for s in records.STATUSES if counts.get(s))
    print(f"bench: {n} jobs in {time.perf_counter() - t0:.1f}s"
          + (f" ({skipped} skipped)" if skipped else "")
          + (f", {crashed} crashed" if crashed else "")
          + f": {tally or 'no records'} -> {sweep_dir / records.SUMMARY_PARQUET}", flush=True)
    return 0


def _raised(job_return) -> BaseException:
    """What a failed job raised (Hydra's JobReturn re-raises it from ``return_value``)."""
    try:
        job_return.return_value
    except BaseException as exc:  # noqa: BLE001 - that is the point
        return exc
    return RuntimeError("job failed")


def _single(session, args, config_name: str) -> int:
    """hydra.mode=RUN: one job in hydra.run.dir, validated first."""
    from hydra.types import RunMode

    try:
        cfg = session.compose_config(config_name=config_name, overrides=args.overrides, run_mode=RunMode.RUN)
        with open_dict(cfg):
            del cfg["hydra"]
        translate(OmegaConf.to_container(cfg, resolve=True), prepare=True)     # the job runs next, here
    except Exception as exc:  # noqa: BLE001 - one line, exit 2
        if os.environ.get("HYDRA_FULL_ERROR") == "1":
            raise
        _fail(one_line(exc))
    session.run(config_name=config_name, task_function=job, overrides=args.overrides)
    return 0


#: Hydra's own commands: with any of them the command line goes to ``hydra.main`` unchanged
HYDRA_COMMANDS = ("--help", "-h", "--hydra-help", "--version", "--cfg", "-c", "--resolve", "--shell-completion",
                  "-sc", "--info", "-i", "--experimental-rerun")


def _parser():
    """Hydra's command line without its own commands (those go to ``hydra.main``)."""
    import argparse

    parser = argparse.ArgumentParser(prog="python -m bench", add_help=False)
    parser.add_argument("overrides", nargs="*")
    parser.add_argument("--run", "-r", action="store_true")
    parser.add_argument("--multirun", "-m", action="store_true")
    for flag, short in (("--config-path", "-cp"), ("--config-name", "-cn"), ("--config-dir", "-cd"),
                        ("--package", "-p")):      # --package: read by --cfg only
        parser.add_argument(flag, short)
    return parser


def main(argv: list[str] | None = None) -> None:
    """``python -m bench [overrides]``: plan, validate and launch a sweep (exits)."""
    import hydra
    from hydra.types import RunMode

    argv = list(sys.argv[1:] if argv is None else argv)
    if any(a.split("=", 1)[0] in HYDRA_COMMANDS for a in argv if a.startswith("-")):
        sys.argv = [sys.argv[0], *argv]
        hydra.main(config_path=str(CONF_DIR), config_name=CONFIG_NAME, version_base="1.3")(job)()
        return
    args = _parser().parse_args(argv)
    config_name = args.config_name or CONFIG_NAME
    config_dir = Path(args.config_path).resolve() if args.config_path else CONF_DIR
    with hydra_session(config_dir, args.config_dir) as session:
        mode = session.get_mode(config_name=config_name, overrides=args.overrides)
        if args.run or (mode == RunMode.RUN and not args.multirun):
            code = _single(session, args, config_name)
        else:
            code = _sweep(session, args, config_name)
    sys.exit(code)
