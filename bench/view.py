"""Open the runs of a sweep side by side in one rerun viewer.

    python -m bench.view SWEEP [key=value ...] [--save FILE.rrd]

Every selected job's ``run.rrd`` (see :mod:`bench.rerun_log`) is copied, chunk
by chunk, into ONE recording (application ``hoverform-view``), each run under
its own entity subtree ``runs/<job folder>/...``, and sent with one blueprint:
a column per run (the formation now, the trails so far, the formation error of
every member), then the solve time of every run in one plot and the event logs
in tabs. Each run is named by its overrides (the job's
``.hydra/overrides.yaml``, else its folder name): those that set it apart from
the other selected runs (``solver=sqp``), with ``[unfinished]`` or
``[partial: ...]`` after it when :func:`bench.rerun_log.recording_status` says
its file is not complete. The name titles its views and is logged at
``runs/<job>/meta/name``, all its overrides at ``runs/<job>/meta/overrides``,
the state at ``runs/<job>/meta/complete``. A
recording that cannot be read at all is left out with a warning (an error when
none can be read). The merged
recording is named after the sweep, the filters and the overrides the runs share.

A viewer shows one recording at a time, so putting the runs side by side needs
them in the same recording; their own ``run.rrd`` files are left as they are.

Filters ``key=value`` keep the jobs whose record (``result.json``, read with
:func:`bench.records.collect`) has that value: ``solver=sqp``,
``scenario=nominal``, ``n_points=5``, ``warm_start=false``; ``key=a,b`` keeps
either value; several filters must all hold. A key no record has, a filter that
matches no run, or a selection without any readable recording is a one-line
error (exit 2).

``--save FILE.rrd`` writes the merged recording to a file and opens no viewer
(``rerun FILE.rrd`` opens it later). Without it a viewer is spawned.

rerun-sdk API used: ``rerun.chunk.RrdReader`` (the same reader as
:mod:`bench.rerun_log`), ``Chunk.with_entity_path``,
``RecordingStream.send_chunks``, ``send_recording_name``, ``send_blueprint`` and
``spawn``, the blueprint classes of ``rerun.blueprint``; checked on 0.46.1.
"""

from __future__ import annotations

import argparse
import sys
import warnings
from dataclasses import dataclass
from pathlib import Path

import pandas as pd
import yaml

from bench import records as rec
from bench import rerun_log

APPLICATION_ID = "hoverform-view"
RUNS = "runs"
#: record columns a filter may not use (provenance and bookkeeping, not a choice of the job)
_NOT_FILTERS = ("schema_version",)


class ViewError(ValueError):
    """Bad input to bench.view: the message is one line naming the bad value."""


@dataclass(frozen=True)
class Run:
    """One selected job: its folder, its name, its overrides and its entity subtree."""

    job: Path
    name: str            # the overrides that set it apart from the other selected runs
    overrides: tuple     # all its overrides (empty without .hydra/overrides.yaml)
    prefix: str          # entity path of its subtree, without leading '/'
    status: str          # the record's status
    recording: str       # bench.rerun_log.recording_status of its run.rrd


# --------------------------------------------------------------------------- selection


def parse_filters(items) -> dict[str, list[str]]:
    """``["solver=ipopt,sqp", "n_points=5"]`` -> ``{"solver": ["ipopt", "sqp"], "n_points": ["5"]}``."""
    out: dict[str, list[str]] = {}
    for item in items:
        key, sep, value = str(item).partition("=")
        key = key.strip()
        if not sep or not key or value.strip() == "":
            raise ViewError(f"bad filter {item!r}: expected key=value")
        out.setdefault(key, []).extend(v.strip() for v in value.split(","))
    return out


def _scalar(text: str):
    """The YAML value of a filter value: '5' -> 5, 'false' -> False, 'sqp' -> 'sqp'."""
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError:
        return text


def _matches(values: pd.Series, wanted: list[str]) -> pd.Series:
    """Rows whose value equals one of ``wanted`` (as YAML scalars, or as text)."""
    keep = pd.Series(False, index=values.index)
    for text in wanted:
        target = _scalar(text)
        for i, v in values.items():
            if keep[i] or v is None or (isinstance(v, float) and v != v):
                continue
            if isinstance(target, bool) or isinstance(v, bool):
                hit = isinstance(target, bool) and isinstance(v, bool) and v == target
            elif isinstance(target, (int, float)) and isinstance(v, (int, float)):
                hit = float(v) == float(target)
            else:
                hit = str(v) == text
            keep[i] = hit
    return keep


def select(df: pd.DataFrame, filters: dict[str, list[str]], where: str = "the sweep") -> pd.DataFrame:
    """The records of ``df`` that pass every filter; ViewError naming the first
    unknown key or the first filter that matches no record."""
    keys = [c for c in df.columns if not str(c).startswith("_") and c not in _NOT_FILTERS]
    for key in filters:
        if key not in keys:
            raise ViewError(f"unknown filter key {key!r}: the records of {where} have no such key")
    keep = pd.Series(True, index=df.index)
    for key, wanted in filters.items():
        hit = _matches(df[key], wanted)
        if not hit.any():
            have = sorted({str(v) for v in df[key].dropna()})
            raise ViewError(f"{key}={','.join(wanted)} matches no run of {where} "
                            f"({key}: {', '.join(have) or 'no value'})")
        keep &= hit
    if not keep.any():
        shown = " ".join(f"{k}={','.join(v)}" for k, v in filters.items())
        raise ViewError(f"no run of {where} matches {shown} all together")
    return df[keep]


def overrides_of(job: Path) -> list[str]:
    """The job's command-line overrides (``.hydra/overrides.yaml``) without Hydra's
    own keys; empty when the file is absent or unreadable."""
    try:
        items = yaml.safe_load((job / ".hydra" / "overrides.yaml").read_text(encoding="utf-8"))
    except (OSError, yaml.YAMLError):
        return []
    if not isinstance(items, list):
        return []
    return [str(o) for o in items if not str(o).lstrip("+~").startswith(("hydra.", "hydra/"))]


def common_overrides(lists) -> list[str]:
    """The overrides every one of ``lists`` has (none for fewer than two), in the first's order."""
    lists = [list(x) for x in lists]
    if len(lists) < 2:
        return []
    return [o for o in lists[0] if all(o in x for x in lists[1:])]


def runs_of(sweep_dir: Path, filters: dict[str, list[str]]) -> list[Run]:
    """The selected jobs of ``sweep_dir`` that have a ``run.rrd``, in job order."""
    sweep_dir = Path(sweep_dir)
    if not sweep_dir.is_dir():
        raise ViewError(f"no sweep directory {str(sweep_dir)!r}")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")          # skipped files are the report's business
        df = rec.collect(sweep_dir)
    if df.empty:
        raise ViewError(f"no valid {rec.RESULT_FILE} under {str(sweep_dir)!r}")
    sel = select(df, filters, repr(str(sweep_dir)))
    from rerun import escape_entity_path_part

    jobs = [sweep_dir / str(j) for j in sel["job_dir"] if (sweep_dir / str(j) / rec.RRD_FILE).is_file()]
    statuses = dict(zip(sel["job_dir"].astype(str), sel["status"].astype(str)))
    lists = {job: overrides_of(job) for job in jobs}
    common = common_overrides(lists.values())
    out = []
    for job in jobs:
        state = rerun_log.recording_status(job / rec.RRD_FILE)
        own = " ".join(o for o in lists[job] if o not in common) or " ".join(lists[job]) or job.name
        name = own + ("" if state == rerun_log.COMPLETE else f" [{state}]")
        out.append(Run(job, name, tuple(lists[job]),
                       f"{RUNS}/{escape_entity_path_part(job.name)}", statuses[job.name], state))
    if not out:
        raise ViewError(f"none of the {len(sel)} selected run(s) of {str(sweep_dir)!r} has a "
                        f"{rec.RRD_FILE} (log_rerun=false?)")
    return out


# --------------------------------------------------------------------------- recording


def _run_chunks(path: Path):
    """The chunks of the first recording in ``path``, without rerun's own
    ``/__...`` entities (recording properties); a file cut short (no footer) is
    read up to where it ends."""
    from rerun.chunk import RrdReader

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            reader = RrdReader(path)
            recordings = reader.recordings()
            if not recordings:
                raise ViewError(f"{path}: no recording in the file")
            footer = not any("footer" in str(w.message) for w in caught)
            stream = reader.store(store=recordings[0]).stream() if footer else \
                reader.stream(store=recordings[0])
            chunks = stream.to_chunks()
        except ViewError:
            raise
        except Exception as exc:
            raise ViewError(f"{path}: unreadable recording ({' '.join(str(exc).split())})") from None
    # rerun's own entities stay out; the end mark is ours to give (see merged_stream)
    return [c for c in chunks if not c.entity_path.lstrip("/").startswith("__")
            and c.entity_path.lstrip("/") != rerun_log.COMPLETE_ENTITY]


def blueprint(runs: list[Run]):
    """One layout for all the runs: a column each (formation now, trails so far,
    formation error), the solve times of every run together, the event logs."""
    import rerun.blueprint as rrb

    forever = rrb.VisibleTimeRange("step", start=rrb.TimeRangeBoundary.infinite(),
                                   end=rrb.TimeRangeBoundary.cursor_relative())
    columns = []
    for r in runs:
        world = f"{r.prefix}/world"
        columns.append(rrb.Vertical(
            rrb.Spatial2DView(name=r.name, origin=world,
                              contents=[f"+ {world}/**", f"- {world}/craft/trail"]),
            rrb.Spatial2DView(name=f"{r.name}: trails", origin=world,
                              contents=[f"{world}/path", f"{world}/reference", f"{world}/switch_points",
                                        f"{world}/craft/trail"], time_ranges=forever),
            rrb.TimeSeriesView(name=f"{r.name}: formation error", origin=f"{r.prefix}/plots/formation_err"),
            name=r.name))
    together = rrb.Horizontal(
        rrb.TimeSeriesView(name="solve time, every run", origin="/",
                           contents=[f"{r.prefix}/plots/solve_time" for r in runs]),
        rrb.Tabs(*[rrb.TextLogView(name=f"{r.name}: events", origin=f"{r.prefix}/events") for r in runs]))
    return rrb.Blueprint(rrb.Vertical(rrb.Horizontal(*columns), together, row_shares=[3, 1]),
                         collapse_panels=False)


def recording_name(sweep_dir: Path, filters: dict[str, list[str]], runs: list[Run]) -> str:
    """``sweep NAME (filters): the overrides every run shares``."""
    shown = " ".join(f"{k}={','.join(v)}" for k, v in filters.items())
    common = common_overrides(r.overrides for r in runs)
    return f"sweep {Path(sweep_dir).name}" + (f" ({shown})" if shown else "") + (
        f": {' '.join(common)}" if common else "")


def merged_stream(sweep_dir: Path, runs: list[Run], filters: dict[str, list[str]], sinks):
    """(stream, runs shown): a recording stream that has sent every readable run's
    chunks under its prefix, the run names and the blueprint to the sinks that
    ``sinks(stream)`` sets. A run whose file cannot be read is left out with a
    warning; ViewError when none can be read."""
    import rerun as rr

    loaded = []
    for r in runs:
        try:
            loaded.append((r, _run_chunks(r.job / rec.RRD_FILE)))
        except ViewError as exc:
            warnings.warn(f"{exc}; left out", RuntimeWarning, stacklevel=2)
    if not loaded:
        raise ViewError(f"no readable {rec.RRD_FILE} among the {len(runs)} selected run(s) of "
                        f"{str(sweep_dir)!r}")
    shown = [r for r, _ in loaded]
    stream = rr.RecordingStream(APPLICATION_ID)
    sinks(stream)
    stream.send_recording_name(recording_name(sweep_dir, filters, shown))
    stream.send_blueprint(blueprint(shown), make_active=True, make_default=True)
    for r, chunks in loaded:
        stream.send_chunks([c.with_entity_path(f"/{r.prefix}{c.entity_path}") for c in chunks])
        stream.log(f"{r.prefix}/meta/name", rr.TextDocument(r.name), static=True)
        stream.log(f"{r.prefix}/meta/overrides", rr.TextDocument(" ".join(r.overrides) or r.job.name),
                   static=True)
        # the state bench.rerun_log gives the file (a reader may read past a cut)
        stream.log(f"{r.prefix}/{rerun_log.COMPLETE_ENTITY}", rr.TextDocument(r.recording), static=True)
    return stream, shown


def save(sweep_dir: Path, filters: dict[str, list[str]], path: Path) -> list[Run]:
    """Write the merged recording of the selected runs to ``path``; the runs."""
    import rerun as rr

    runs = runs_of(sweep_dir, filters)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    stream, shown = merged_stream(sweep_dir, runs, filters, lambda s: s.set_sinks(rr.FileSink(str(path))))
    stream.flush()
    stream.disconnect()
    return shown


def show(sweep_dir: Path, filters: dict[str, list[str]], port: int = 9876) -> list[Run]:
    """Spawn a viewer and stream the merged recording of the selected runs to it."""
    runs = runs_of(sweep_dir, filters)
    stream, shown = merged_stream(sweep_dir, runs, filters, lambda s: s.spawn(port=port))
    stream.flush()
    return shown


# --------------------------------------------------------------------------- CLI


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m bench.view",
        description="Open the runs of a sweep side by side in one rerun viewer.")
    parser.add_argument("sweep", type=Path, help="a sweep dir (hydra.sweep.dir of python -m bench)")
    parser.add_argument("filters", nargs="*", metavar="key=value",
                        help="keep the jobs whose record has this value (solver=sqp, n_points=5, ...)")
    parser.add_argument("--save", type=Path, metavar="FILE.rrd",
                        help="write the merged recording to FILE.rrd instead of opening a viewer")
    parser.add_argument("--port", type=int, default=9876, help="viewer port (default 9876)")
    args = parser.parse_args(argv)
    try:
        filters = parse_filters(args.filters)
        if args.save is not None:
            runs = save(args.sweep, filters, args.save)
            print(f"bench.view: {len(runs)} run(s) -> {args.save}: " + "; ".join(r.name for r in runs))
        else:
            runs = show(args.sweep, filters, args.port)
            print(f"bench.view: {len(runs)} run(s) sent to the viewer: " + "; ".join(r.name for r in runs))
    except ViewError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except Exception as exc:        # no viewer binary or display, a write that failed
        hint = "" if args.save is not None else " (no viewer here? --save FILE.rrd writes the file instead)"
        print(f"error: {type(exc).__name__}: {' '.join(str(exc).split())}{hint}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
