"""The solver plug-in interface: build once, solve many times with warm start.

A plug-in is one file defining a subclass of :class:`Solver`; it knows the
:class:`NLP` (CasADi symbols and bounds), never a scenario. Register it in
``hoverform.solvers.REGISTRY``. Its parameters (``solver.options``) are an
:class:`Options` dataclass it declares: checked when the plug-in is made (so
before any run), and a key it does not declare is a ConfigError.
"""

from __future__ import annotations

import math
import time
from abc import ABC, abstractmethod
from dataclasses import dataclass, field, fields

import casadi as ca
import numpy as np

from ..config import SolverConfig
from ..errors import ConfigError


FEAS_TOL = 1e-6
#: statuses of a solve that stopped at its iteration or time limit (not converged)
LIMIT_STATUSES = ("Maximum_Iterations_Exceeded", "Maximum_CpuTime_Exceeded", "Maximum_WallTime_Exceeded")


@dataclass
class NLP:
    """min f(x, p) s.t. lbg <= g(x, p) <= ubg, lbx <= x <= ubx; p is per-step data."""

    x: ca.SX | ca.MX
    p: ca.SX | ca.MX
    f: ca.SX | ca.MX
    g: ca.SX | ca.MX
    lbx: np.ndarray
    ubx: np.ndarray
    lbg: np.ndarray
    ubg: np.ndarray
    sizes: dict = field(default_factory=dict)
    blocks: "Blocks | None" = None

    @property
    def nx(self) -> int:
        return int(self.x.numel())

    @property
    def ng(self) -> int:
        return int(self.g.numel())

    def problem(self) -> dict:
        return {"x": self.x, "p": self.p, "f": self.f, "g": self.g}


@dataclass
class Blocks:
    """Optional structure: the NLP is ``n`` independent copies of one block.

    ``fn(z_i, p_i) -> (f_i, g_i)``; x and p are the blocks' variables and
    parameters stacked block by block; bounds are those of one block.
    Solvers may exploit it (solve n small problems) or ignore it.
    """

    fn: ca.Function
    n: int
    lbz: np.ndarray
    ubz: np.ndarray
    lbg: np.ndarray
    ubg: np.ndarray


@dataclass
class SolveResult:
    """Outcome of one solve. ``solve_time``: wall clock (s) around the solver call.

    ``success``: the point is usable (converged, or stopped at a feasible point);
    ``limit``: the solver stopped at its iteration or time limit, so the point is
    not converged even when usable (counted as ``solver_unconverged``).
    """

    x: np.ndarray
    f: float
    success: bool
    status: str
    iterations: int
    solve_time: float
    limit: bool = False
    rescued: bool = False     # set by the controller: a failed solve solved again (cold start, or full NLP for an RTI)
    finite: bool | None = None    # x and f are finite; None: found from them here (a solver that knows gives it)

    def __post_init__(self):
        if self.finite is None:
            self.finite = bool(np.isfinite(self.x).all() and math.isfinite(self.f))


def check_mapping(name: str, value) -> dict:
    """An option that is passed on to a solver as it is (a mapping of its own options)."""
    if not isinstance(value, dict):
        raise ConfigError(name, value, "must be a mapping of that solver's own options")
    return dict(value)


@dataclass(frozen=True)
class Options:
    """A plug-in's ``solver.options``: a subclass declares each one as a field with its
    default, and checks its values in ``__post_init__`` (ConfigError naming the key)."""

    @classmethod
    def parse(cls, given: dict, plugin: str) -> "Options":
        """The options of ``given``; a key that is not a field is a one-line ConfigError."""
        names = [f.name for f in fields(cls)]
        for key, value in given.items():
            if key not in names:
                raise ConfigError(f"solver.options.{key}", value, f"unknown option of the {plugin} solver "
                                  f"(known: {', '.join(names) or 'none'})")
        return cls(**given)


class Solver(ABC):
    """Build once (:meth:`build`), then :meth:`solve` per step. ``options``: the plug-in's
    :class:`Options` (the class attribute ``Options`` declares them)."""

    name = "base"
    Options = Options

    def __init__(self, cfg: SolverConfig):
        self.cfg = cfg
        self.options = self.Options.parse(cfg.options, cfg.name)
        self.nlp: NLP | None = None

    @abstractmethod
    def build(self, nlp: NLP) -> None:
        """Create the solver for ``nlp`` (called once per run)."""

    def prepare(self, nlp: NLP) -> None:
        """Start, in the background, what :meth:`build` of ``nlp`` would wait for (compiled code),
        so that other work runs beside it; the build of the same NLP then finishes it. Nothing
        by default."""

    #: True for plug-ins that solve one QP per step (real-time iteration): when that QP
    #: fails, the controller solves the full NLP of the same step before it falls back
    one_qp = False

    @abstractmethod
    def solve(self, p: np.ndarray, x0: np.ndarray) -> SolveResult:
        """Solve for parameters ``p`` from the initial guess ``x0`` (a plug-in keeps its own
        multipliers for a warm start, if it uses them)."""


class CasadiNlpsol(Solver):
    """Shared body of the plug-ins that wrap ``casadi.nlpsol``.

    A solve counts as a success when the plug-in says so, or when it stopped
    with a status in ``acceptable`` at a point that satisfies the constraints
    to ``FEAS_TOL`` (e.g. an SQP whose step became too small at the solution).
    """

    plugin = ""
    acceptable: tuple = ()

    def nlpsol_options(self) -> dict:  # pragma: no cover - overridden
        return {}

    def build(self, nlp: NLP) -> None:
        self.nlp = nlp
        opts = self.nlpsol_options()
        self.fn = ca.nlpsol(f"{self.name}_nlp", self.plugin, nlp.problem(), opts)
        self.g_fn = ca.Function("g", [nlp.x, nlp.p], [nlp.g])

    def violation(self, x, p) -> float:
        """Largest bound or constraint violation at x (inf if not finite)."""
        nlp = self.nlp
        g = np.asarray(self.g_fn(x, p)).ravel()
        v = max(np.max(nlp.lbg - g, initial=0.0), np.max(g - nlp.ubg, initial=0.0),
                np.max(nlp.lbx - x, initial=0.0), np.max(x - nlp.ubx, initial=0.0))
        return float(v) if np.isfinite(v) else float("inf")

    def solve(self, p, x0) -> SolveResult:
        nlp = self.nlp
        args = dict(x0=x0, p=p, lbx=nlp.lbx, ubx=nlp.ubx, lbg=nlp.lbg, ubg=nlp.ubg)
        t0 = time.perf_counter()
        out = self.fn(**args)
        dt = time.perf_counter() - t0
        try:
            st = self.fn.stats()
        except RuntimeError as exc:   # CasADi cannot always report (e.g. a QP that failed to start)
            st = {"success": False, "return_status": f"stats unavailable: {str(exc).splitlines()[-1]}"}
        x = np.asarray(out["x"]).ravel()
        status = str(st.get("return_status", ""))
        success = bool(st.get("success", False)) or (
            status in self.acceptable and self.violation(x, p) < FEAS_TOL)
        return SolveResult(
            x=x, f=float(out["f"]), success=success, status=status,
            iterations=int(st.get("iter_count", -1)), solve_time=dt, limit=status in LIMIT_STATUSES)
