"""Solver plug-ins by name. Adding one: a file with a Solver subclass + one line here."""

from __future__ import annotations

import importlib

from ..config import SolverConfig
from ..errors import ConfigError
from .base import NLP, SolveResult, Solver

REGISTRY = {
    "ipopt": "hoverform.solvers.ipopt:Ipopt",
    "sqp": "hoverform.solvers.sqp:Sqp",
    "fatrop": "hoverform.solvers.fatrop:Fatrop",
    "fault": "hoverform.solvers.fault:Fault",
    "rti": "hoverform.solvers.rti:RtiConic",
    "rti_daqp": "hoverform.solvers.rti:RealTimeIteration",
    "rti_osqp": "hoverform.solvers.rti:RtiOsqp",
    "rti_qpsolvers": "hoverform.solvers.rti:RtiQpsolvers",
    "rti_cvxpy": "hoverform.solvers.rti:RtiCvxpy",
}

__all__ = ["NLP", "SolveResult", "Solver", "REGISTRY", "make"]


def make(cfg: SolverConfig) -> Solver:
    """Instantiate the plug-in named ``cfg.name`` (ConfigError if unknown or not installed)."""
    if cfg.name not in REGISTRY:
        raise ConfigError("solver.name", cfg.name, f"unknown solver; known: {', '.join(sorted(REGISTRY))}")
    module, cls = REGISTRY[cfg.name].split(":")
    try:
        mod = importlib.import_module(module)
    except ImportError as exc:
        raise ConfigError("solver.name", cfg.name, f"its package is not installed ({exc.name})") from None
    return getattr(mod, cls)(cfg)
