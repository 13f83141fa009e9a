"""Fault injection: a solver plug-in that wraps another and makes chosen solves go wrong.

The harness's chaos tool (``solver=fault``). It sits behind the same interface
as every plug-in, builds and calls the wrapped one (``inner``), and on the
solves it picks it injects one kind of fault:

- ``fail``: the solve reports failure (the inner solver is not called);
- ``nan``: the inner solver runs, then its solution and objective are replaced
  by NaN while its success flag is kept (a solver that claims success but
  returns garbage);
- ``slow``: the inner solver runs, then the call sleeps until 1.5 x
  ``solver.time_cap`` has passed (the reported solve time includes the sleep),
  so the controller's time cap rejects it.
- ``slowdown``: the regression injector. The inner solver runs, then the call
  sleeps ``(factor - 1)`` x the inner solve time, so the reported solve time is
  ``factor`` x the inner one; the result is the inner one (success kept). With
  ``solver.label`` set to the wrapped solver's name (``label: sqp``) the job
  stands in for it in the results, and bench.track names its figures after it
  (``conf/solver/fault_slowdown.yaml``: sqp slowed 1.5x).

Options (``solver.options``; every other key is a ConfigError):

- ``inner`` (str, default ``sqp``): the wrapped plug-in, any name of
  ``hoverform.solvers.REGISTRY``; ``inner_options`` (mapping): its
  ``solver.options``. ``max_iter``, ``tol``, ``max_failures`` and ``time_cap``
  are passed on unchanged.
- ``fail_at`` (list of int >= 0): steps that always get a fault.
- ``rate`` (0..1; default, or null: 0, and 1 for mode ``slowdown``, which so
  slows every step): probability of a fault on every other step, drawn from
  ``numpy.random.default_rng(seed)``, one draw per step.
- ``seed`` (int >= 0, default 0), ``mode`` (``fail``, ``nan``, ``slow``,
  ``slowdown``; a float NaN, which is what YAML and Hydra make of a bare
  ``nan``, means ``nan``).
- ``factor`` (real >= 1, default 1.5): mode ``slowdown``'s factor on the solve
  time (ignored by the other modes).

Steps are counted from 0 over the run, by the solve calls: consecutive calls
with the same parameters are one step (a re-solve, such as the plan the run
prepares before the start, shares the first step's fate); a call with new
parameters starts the next step. With the central decomposition this is the
``step`` column of the steps table while the controller is solving; with
``per_vehicle`` every block's solve is a step of its own. :func:`schedule`
gives the steps that a set of options injects, so a test can predict the
count; :attr:`Fault.injected` records what was injected. Every injected
result's status starts with ``injected <mode>``, which the run's
``solver_failure`` events (and so the rerun log) carry.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace

import numpy as np

from ..config import SolverConfig, check_choice, check_int, check_real
from ..errors import ConfigError
from .base import NLP, Options, SolveResult, Solver

MODES = ("fail", "nan", "slow", "slowdown")
SLOW_FACTOR = 1.5   # mode slow: a call lasts this many time caps
SLOWDOWN_FACTOR = 1.5   # mode slowdown: the default factor on the inner solve time


def schedule(n_steps: int, fail_at=(), rate: float | None = 0.0, seed: int = 0, mode: str = "fail") -> list[int]:
    """The steps (0-based, ascending) among the first ``n_steps`` that get a fault
    (``rate`` None: the mode's default, 1 for ``slowdown``, else 0)."""
    if rate is None:
        rate = 1.0 if mode == "slowdown" else 0.0
    draws = np.random.default_rng(seed).random(n_steps)
    chosen = set(int(k) for k in fail_at)
    return [k for k in range(n_steps) if k in chosen or draws[k] < rate]


def _fail_at(value) -> tuple[int, ...]:
    if isinstance(value, (str, bytes, dict)) or not hasattr(value, "__iter__"):
        raise ConfigError("solver.options.fail_at", value, "must be a list of steps (integers >= 0)")
    return tuple(sorted({check_int("solver.options.fail_at", k, lo=0) for k in value}))


@dataclass(frozen=True)
class FaultOptions(Options):
    inner: str = "sqp"                  # the wrapped plug-in
    inner_options: dict = field(default_factory=dict)   # its solver.options
    fail_at: tuple = ()                 # steps that always get a fault
    rate: float | None = None           # None: 1 for mode slowdown, else 0
    seed: int = 0
    mode: str = "fail"
    factor: float | None = None         # mode slowdown (None: SLOWDOWN_FACTOR)

    def __post_init__(self):
        if not isinstance(self.inner, str) or not self.inner:
            raise ConfigError("solver.options.inner", self.inner, "must be a solver name")
        inner_options = self.inner_options or {}
        if not isinstance(inner_options, dict):
            raise ConfigError("solver.options.inner_options", inner_options, "must be a mapping")
        mode = self.mode
        if isinstance(mode, float) and math.isnan(mode):    # YAML and Hydra read a bare nan as a float
            mode = "nan"
        mode = check_choice("solver.options.mode", mode, MODES)
        rate = (1.0 if mode == "slowdown" else 0.0) if self.rate is None else self.rate
        factor = SLOWDOWN_FACTOR if self.factor is None else self.factor
        for key, value in (("inner_options", inner_options), ("fail_at", _fail_at(self.fail_at or ())),
                           ("seed", check_int("solver.options.seed", self.seed, lo=0)), ("mode", mode),
                           ("rate", check_real("solver.options.rate", rate, lo=0.0, hi=1.0)),
                           ("factor", check_real("solver.options.factor", factor, lo=1.0))):
            object.__setattr__(self, key, value)


class Fault(Solver):
    """Wraps the plug-in ``options.inner`` and injects faults on chosen or random steps."""

    name = "fault"
    Options = FaultOptions

    def __init__(self, cfg: SolverConfig):
        super().__init__(cfg)
        o = self.options
        self.fail_at, self.seed, self.mode, self.rate, self.factor = o.fail_at, o.seed, o.mode, o.rate, o.factor
        inner, inner_options = o.inner, o.inner_options
        if self.mode == "slow" and cfg.time_cap is None:
            raise ConfigError("solver.time_cap", None, "solver.options.mode=slow needs a time cap to run past")
        from . import make      # late: this module is itself loaded through make

        try:
            self.inner = make(replace(cfg, name=inner, options=inner_options))
        except ConfigError as exc:
            if exc.field == "solver.name":
                raise ConfigError("solver.options.inner", exc.value, exc.why) from None
            raise
        self._chosen = set(self.fail_at)
        self._rng = np.random.default_rng(self.seed)
        self.calls = 0                  # solve calls so far
        self.step = -1                  # the step of the last call
        self._last_p: np.ndarray | None = None
        self._faulty = False
        self.injected: list[tuple[int, str]] = []     # (step, mode), once per step

    @property
    def one_qp(self) -> bool:
        """A wrapped real-time iteration keeps its full-NLP rescue."""
        return getattr(self.inner, "one_qp", False)

    def build(self, nlp: NLP) -> None:
        self.nlp = nlp
        self.inner.build(nlp)

    def prepare(self, nlp: NLP) -> None:
        self.inner.prepare(nlp)

    def _inject(self, p) -> bool:
        """Whether this call gets a fault: decided once per step (a call with new parameters)."""
        self.calls += 1
        p = np.array(p, dtype=float).ravel()
        if self._last_p is None or p.shape != self._last_p.shape or not np.array_equal(p, self._last_p, True):
            self.step += 1
            draw = self._rng.random()        # one draw per step, as schedule() does
            self._faulty = self.step in self._chosen or draw < self.rate
            if self._faulty:
                self.injected.append((self.step, self.mode))
        self._last_p = p
        return self._faulty

    def solve(self, p, x0) -> SolveResult:
        if not self._inject(p):
            return self.inner.solve(p, x0)
        tag = f"injected {self.mode} at step {self.step}"
        t0 = time.perf_counter()
        if self.mode == "fail":
            return SolveResult(x=np.asarray(x0, float).copy(), f=float("nan"), success=False, status=tag,
                               iterations=0, solve_time=time.perf_counter() - t0)
        res = self.inner.solve(p, x0)
        if self.mode == "nan":
            return SolveResult(x=np.full(np.shape(res.x), np.nan), f=float("nan"), success=res.success,
                               status=f"{tag} ({res.status})", iterations=res.iterations,
                               solve_time=res.solve_time)
        if self.mode == "slowdown":
            return self._slowdown(res, tag)
        until = t0 + SLOW_FACTOR * self.cfg.time_cap
        while (left := until - time.perf_counter()) > 0:
            time.sleep(left)
        return SolveResult(x=res.x, f=res.f, success=res.success, status=f"{tag} ({res.status})",
                           iterations=res.iterations, solve_time=time.perf_counter() - t0, limit=res.limit)

    def _slowdown(self, res: SolveResult, tag: str) -> SolveResult:
        """Sleep (factor - 1) x the inner solve time; report the inner time plus the sleep."""
        t0 = time.perf_counter()
        until = t0 + (self.factor - 1.0) * max(float(res.solve_time), 0.0)
        while (left := until - time.perf_counter()) > 0:
            time.sleep(left)
        return replace(res, status=f"{tag} ({res.status})", solve_time=res.solve_time + (time.perf_counter() - t0))
