"""Planning a sweep: compose with Hydra, expand the jobs, validate every one before launch.

See bench.app for how a sweep runs (steps 1-3 happen here).
"""

from __future__ import annotations

import itertools
import os
from collections import OrderedDict
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

from omegaconf import DictConfig, OmegaConf, open_dict

from bench import records
from bench.config import (CONF_DIR, CONFIG_NAME, ENV_N_JOBS, ENV_PARALLEL, MAX_NAME, BadConfig, _repeat,
                             one_line, run_id, translate)
from hoverform.errors import ConfigError

# --------------------------------------------------------------------------- planning


@dataclass
class Job:
    name: str                          # folder under the sweep dir
    pairs: list                        # [(key, value string)] task overrides
    study: str | None = None

    @property
    def overrides(self) -> list[str]:
        return [f"{k}={v}" for k, v in self.pairs]


def _value_str(value) -> str:
    """A YAML value of experiment.studies as an override value (lists sweep)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if value is None:
        return "null"
    if isinstance(value, (list, tuple)):
        return ",".join(_value_str(v) for v in value)
    return str(value)


def _expand(parsed) -> list[list[tuple[str, str]]]:
    """Cartesian product of parsed overrides, key by key (later keys win, in place)."""
    final: OrderedDict[str, list] = OrderedDict()
    for o in parsed:
        key = o.get_key_element()
        if o.is_sweep_override():
            if not o.is_discrete_sweep():
                raise BadConfig(f"{key}: only comma lists, choice() and range() can be swept here")
            final[key] = [(key, v) for v in o.sweep_string_iterator()]
        else:
            final[key] = [(key, o.get_value_element_as_str())]
    return [list(x) for x in itertools.product(*final.values())]


def _safe(text: str) -> str:
    out = "".join(c if (c.isalnum() or c in "._-") else "_" for c in text.strip("'\""))
    return out.strip("_") or "_"


def job_name(pairs, name_keys) -> str:
    """Folder name of a job: ``key-value`` of its ``name_keys``, joined by ``_``."""
    items = [f"{_safe(k.lstrip('+~'))}-{_safe(v.lower() if v in ('True', 'False') else v)}"
             for k, v in pairs if k in name_keys]
    name = "_".join(items) or "job"
    if len(name) > MAX_NAME:
        name = name[:MAX_NAME - 9] + "_" + records.config_hash(name)[:8]
    return name


def _label(overrides) -> str:
    shown = [o for o in overrides if not o.lstrip("+").startswith(("experiment=", "study="))]
    return " ".join(shown)


def plan(cfg: DictConfig, parser) -> list[Job]:
    """The jobs of the sweep ``cfg`` (composed in MULTIRUN mode), in launch order."""
    cli = list(OmegaConf.to_container(cfg.hydra.overrides.task, resolve=False))
    cli_parsed = parser.parse_overrides(cli)
    cli_sweeps = {o.get_key_element() for o in cli_parsed if o.is_sweep_override()}
    experiment = cfg.get("experiment")
    groups: list[tuple[str | None, list[str]]] = []
    if experiment is not None and experiment.get("studies"):
        studies = OmegaConf.to_container(experiment.studies, resolve=True)
        for study, params in studies.items():
            params = params or {}
            groups.append((str(study), [f"study={study}"]
                           + [f"{k}={_value_str(v)}" for k, v in params.items()]))
    else:
        params = cfg.hydra.sweeper.get("params") or {}
        groups.append((None, [f"{k}={v}" for k, v in params.items()]))

    jobs, seen, names = [], set(), {}
    for study, own in groups:
        own_parsed = parser.parse_overrides(own)
        keys = {o.get_key_element() for o in own_parsed} | cli_sweeps
        expanded = _expand(own_parsed + cli_parsed)
        values: dict[str, set] = {}
        for pairs in expanded:
            for k, v in pairs:
                values.setdefault(k, set()).add(v)
        # name a job after the keys that vary in its (sub-)sweep, and its study;
        # a sweep of one job is named after all its sweep keys
        varying = {k for k in keys if len(values.get(k, ())) > 1}
        name_keys = (varying | {"study"}) if varying else keys
        for pairs in expanded:
            key = tuple(sorted(pairs))
            if key in seen:
                continue
            seen.add(key)
            name = job_name(pairs, name_keys & keys)
            if name in names:
                name = f"{name}_{records.config_hash(list(key))[:8]}"
            names[name] = pairs
            jobs.append(Job(name=name, pairs=pairs, study=study))
    repeat = _repeat(experiment.get("repeat")) if experiment is not None else 1
    if repeat > 1:      # interleaved: repetition r of every job before repetition r + 1 of any
        jobs = [Job(name=f"{j.name}_rep-{r}", pairs=j.pairs + [("rep", str(r))], study=j.study)
                for r in range(1, repeat + 1) for j in jobs]
    return jobs


def _quote(text: str) -> str:
    return "'" + text.replace("\\", "\\\\").replace("'", "\\'") + "'"


def _launch_overrides(j: Job, sweep_dir: Path) -> list[str]:
    return j.overrides + [f"hydra.sweep.dir={_quote(str(sweep_dir))}", f"hydra.sweep.subdir={j.name}"]


def _env_overrides(n_jobs: int, parallel: bool) -> list[str]:
    """Hydra overrides that every job gets (via the master config): the job count
    and whether jobs run in parallel, as environment variables of the job."""
    return [f"++hydra.job.env_set.{ENV_N_JOBS}={n_jobs}", f"++hydra.job.env_set.{ENV_PARALLEL}={int(parallel)}"]


def _validate(hydra, master: DictConfig, jobs: list[Job], launch: list[list[str]]) -> list[str]:
    """Compose (with the overrides it will be launched with), resolve and translate
    every job; BadConfig on the first bad one. Returns the run_id of each job."""
    from hydra.core.hydra_config import HydraConfig

    ids = []
    for i, j in enumerate(jobs):
        where = f"job {i + 1}/{len(jobs)} ({_label(j.overrides) or 'defaults'})" if len(jobs) > 1 else ""
        try:
            jc = hydra.config_loader.load_sweep_config(master, launch[i])
            HydraConfig.instance().set_config(jc)
            with open_dict(jc):
                del jc["hydra"]
            container = OmegaConf.to_container(jc, resolve=True)
            cfg, bench = translate(container)
        except (ConfigError, BadConfig) as exc:
            raise BadConfig((f"{where}: " if where else "") + one_line(exc)) from None
        except Exception as exc:  # noqa: BLE001 - Hydra/OmegaConf composition errors
            if os.environ.get("HYDRA_FULL_ERROR") == "1":
                raise
            raise BadConfig((f"{where}: " if where else "") + one_line(exc)) from None
        ids.append(run_id(cfg, bench))
    return ids


@dataclass
class PlannedSweep:
    """A planned and validated sweep, ready to launch."""

    master: DictConfig                 # the composed MULTIRUN config
    jobs: list                         # [Job]
    launch: list                       # override list of each job as launched
    run_ids: list                      # run_id of each job
    sweep_dir: Path
    parallel: bool                     # a launcher other than the basic one


def prepare(hydra, overrides: list[str], config_name: str = CONFIG_NAME,
            with_log_configuration: bool = False) -> PlannedSweep:
    """Compose, plan and validate the sweep of ``overrides`` (BadConfig if anything is wrong).
    Nothing is written."""
    from hydra.core.override_parser.overrides_parser import OverridesParser
    from hydra.types import RunMode

    try:
        master = hydra.compose_config(config_name=config_name, overrides=list(overrides),
                                      run_mode=RunMode.MULTIRUN, with_log_configuration=with_log_configuration)
        sweeper_target = str(master.hydra.sweeper.get("_target_", ""))
        if not sweeper_target.endswith("BasicSweeper"):
            raise BadConfig(f"hydra/sweeper={sweeper_target}: bench plans sweeps itself; use the basic sweeper")
        parser = OverridesParser.create(config_loader=hydra.config_loader)
        jobs = plan(master, parser)
        sweep_dir = Path(str(master.hydra.sweep.dir)).expanduser().resolve()
        launcher_target = str(master.hydra.launcher.get("_target_", ""))
        parallel = not launcher_target.endswith("BasicLauncher")
        with open_dict(master.hydra):
            master.hydra.overrides.hydra = (list(master.hydra.overrides.hydra)
                                            + _env_overrides(len(jobs), parallel))
        launch = [_launch_overrides(j, sweep_dir) for j in jobs]
        ids = _validate(hydra, master, jobs, launch)
    except BadConfig:
        raise
    except Exception as exc:  # noqa: BLE001 - composition errors: one line
        if os.environ.get("HYDRA_FULL_ERROR") == "1":
            raise
        text, keys = one_line(exc), [o.split("=", 1)[0].lstrip("+~") for o in overrides if "=" in o]
        if not any(k in text for k in keys if not k.startswith("hydra")):    # e.g. Hydra's "Got int" for mpc=3
            text += f" (overrides: {' '.join(o for o in overrides if not o.startswith('hydra.'))})"
        raise BadConfig(text) from None
    return PlannedSweep(master, jobs, launch, ids, sweep_dir, parallel)


@contextmanager
def hydra_session(config_dir: Path | str = CONF_DIR, extra_dir: str | None = None):
    """A Hydra instance on ``config_dir`` (GlobalHydra is cleared on exit)."""
    from hydra import version
    from hydra._internal.hydra import Hydra
    from hydra._internal.utils import create_config_search_path
    from hydra.core.global_hydra import GlobalHydra

    version.setbase("1.3")
    search_path = create_config_search_path(f"file://{Path(config_dir).resolve()}")
    if extra_dir is not None:
        from hydra.core.config_search_path import SearchPathQuery

        search_path.prepend(provider="command-line", path=f"file://{os.path.abspath(extra_dir)}",
                            anchor=SearchPathQuery(provider="schema"))
    GlobalHydra.instance().clear()
    hydra = Hydra.create_main_hydra2(task_name="bench", config_search_path=search_path)
    try:
        yield hydra
    finally:
        GlobalHydra.instance().clear()
