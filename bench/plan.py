"""Planning a sweep: compose with Hydra, expand the jobs, validate every one before launch.

See bench.app for how a sweep runs (steps 1-3 happen here).
"""

from __future__ import annotations

import itertools
import os
import warnings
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


def _validate(session: Session, master: DictConfig, jobs: list[Job], launch: list[list[str]],
              prepare: bool = False) -> list[str]:
    """Compose (with the overrides it will be launched with), resolve and translate
    every job; BadConfig on the first bad one. Returns the run_id of each job.
    ``prepare``: the one job runs next in this process (its code compiles beside its tables)."""
    from hydra.core.hydra_config import HydraConfig

    ids = []
    for i, j in enumerate(jobs):
        where = f"job {i + 1}/{len(jobs)} ({_label(j.overrides) or 'defaults'})" if len(jobs) > 1 else ""
        try:
            jc = session.config_loader.load_sweep_config(master, launch[i])
            HydraConfig.instance().set_config(jc)
            with open_dict(jc):
                del jc["hydra"]
            container = OmegaConf.to_container(jc, resolve=True)
            cfg, bench = translate(container, prepare=prepare)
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


def prepare(session: Session, overrides: list[str], config_name: str = CONFIG_NAME,
            with_log_configuration: bool = False) -> PlannedSweep:
    """Compose, plan and validate the sweep of ``overrides`` (BadConfig if anything is wrong).
    Nothing is written."""
    from hydra.core.override_parser.overrides_parser import OverridesParser
    from hydra.types import RunMode

    try:
        master = session.compose_config(config_name=config_name, overrides=list(overrides),
                                      run_mode=RunMode.MULTIRUN, with_log_configuration=with_log_configuration)
        sweeper_target = str(master.hydra.sweeper.get("_target_", ""))
        if not sweeper_target.endswith("BasicSweeper"):
            raise BadConfig(f"hydra/sweeper={sweeper_target}: bench plans sweeps itself; use the basic sweeper")
        parser = OverridesParser.create(config_loader=session.config_loader)
        jobs = plan(master, parser)
        sweep_dir = Path(str(master.hydra.sweep.dir)).expanduser().resolve()
        launcher_target = str(master.hydra.launcher.get("_target_", ""))
        parallel = not launcher_target.endswith("BasicLauncher")
        with open_dict(master.hydra):
            master.hydra.overrides.hydra = (list(master.hydra.overrides.hydra)
                                            + _env_overrides(len(jobs), parallel))
        launch = [_launch_overrides(j, sweep_dir) for j in jobs]
        ids = _validate(session, master, jobs, launch, prepare=len(jobs) == 1 and not parallel)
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


class Callbacks:
    """The config's ``hydra.callbacks``, instantiated and told of the run's events in Hydra's
    order (the ends in reverse); a callback that raises is a warning, as in Hydra, whose own
    class for this is internal."""

    def __init__(self, cfg: DictConfig):
        from hydra.utils import instantiate

        self.callbacks = [instantiate(c) for c in (OmegaConf.select(cfg, "hydra.callbacks") or {}).values()]

    def _notify(self, event: str, reverse: bool = False, **kwargs) -> None:
        for c in reversed(self.callbacks) if reverse else self.callbacks:
            try:
                getattr(c, event)(**kwargs)
            except Exception as exc:  # noqa: BLE001 - Hydra's rule: a broken callback never stops a run
                warnings.warn(f"Callback {type(c).__name__}.{event} raised {type(exc).__name__}: {exc}", stacklevel=2)

    def on_run_start(self, config, **kwargs):
        self._notify("on_run_start", config=config, **kwargs)

    def on_run_end(self, config, **kwargs):
        self._notify("on_run_end", reverse=True, config=config, **kwargs)

    def on_multirun_start(self, config, **kwargs):
        self._notify("on_multirun_start", config=config, **kwargs)

    def on_multirun_end(self, config, **kwargs):
        self._notify("on_multirun_end", reverse=True, config=config, **kwargs)

    def on_job_start(self, config, *, task_function, **kwargs):
        self._notify("on_job_start", config=config, task_function=task_function, **kwargs)

    def on_job_end(self, config, job_return, **kwargs):
        self._notify("on_job_end", reverse=True, config=config, job_return=job_return, **kwargs)


class Session:
    """Hydra on bench's config dir through its public API: the ConfigLoader that
    ``hydra.initialize_config_dir`` sets up, and the verbs bench needs (compose, the run
    mode, one run). ``search``: overrides every composition gets (``hydra.searchpath``)."""

    def __init__(self, config_loader, search: list[str]):
        self.config_loader, self.search = config_loader, search

    def compose_config(self, config_name: str, overrides: list[str], run_mode, with_log_configuration: bool = False,
                       validate_sweep_overrides: bool = True) -> DictConfig:
        from hydra.core.utils import configure_log

        cfg = self.config_loader.load_configuration(config_name=config_name, overrides=self.search + list(overrides),
                                                   run_mode=run_mode, validate_sweep_overrides=validate_sweep_overrides)
        if with_log_configuration:
            configure_log(cfg.hydra.hydra_logging, cfg.hydra.verbose)
        return cfg

    def get_mode(self, config_name: str, overrides: list[str]):
        """``hydra.mode`` of the composed config (None if it does not compose: the sweep says why)."""
        from hydra.types import RunMode

        try:
            cfg = self.compose_config(config_name, overrides, RunMode.MULTIRUN, validate_sweep_overrides=False)
            return cfg.hydra.mode
        except Exception:  # noqa: BLE001 - reported by the composition that follows
            return None

    def run(self, config_name: str, task_function, overrides: list[str]):
        """One job in ``hydra.run.dir`` (Hydra's run mode), its callbacks told; re-raises what it raised."""
        from hydra.core.utils import run_job
        from hydra.types import HydraContext, RunMode

        cfg = self.compose_config(config_name, overrides, RunMode.RUN, with_log_configuration=True)
        with open_dict(cfg):
            cfg.hydra.mode = RunMode.RUN
        callbacks = Callbacks(cfg)
        callbacks.on_run_start(config=cfg, config_name=config_name)
        ret = run_job(hydra_context=HydraContext(config_loader=self.config_loader, callbacks=callbacks),
                      task_function=task_function, config=cfg, job_dir_key="hydra.run.dir", job_subdir_key=None)
        callbacks.on_run_end(config=cfg, config_name=config_name, job_return=ret)
        _ = ret.return_value        # a failed job raises here
        return ret


@contextmanager
def hydra_session(config_dir: Path | str = CONF_DIR, extra_dir: str | None = None):
    """A :class:`Session` on ``config_dir`` (``hydra.initialize_config_dir``; Hydra's global
    state is restored on exit); ``extra_dir`` (``--config-dir``) is searched too."""
    from hydra import initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    search = [f"hydra.searchpath=[{_quote('file://' + os.path.abspath(extra_dir))}]"] if extra_dir else []
    GlobalHydra.instance().clear()
    with initialize_config_dir(config_dir=str(Path(config_dir).resolve()), job_name="bench", version_base="1.3"):
        yield Session(GlobalHydra.instance().config_loader(), search)
