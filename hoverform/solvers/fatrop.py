"""fatrop (interior point for optimal control) through casadi.nlpsol.

fatrop's speed comes from the stage-wise structure of multiple-shooting OCPs
(``structure_detection: auto``). Our single-interval pseudospectral OCP has
no stages (the differentiation matrix couples all nodes), so the plug-in runs
fatrop as a general sparse NLP solver (``structure_detection: none``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from .base import CasadiNlpsol, Options, check_mapping


@dataclass(frozen=True)
class FatropOptions(Options):
    fatrop: dict = field(default_factory=dict)    # fatrop's own options (without the "fatrop." prefix)

    def __post_init__(self):
        check_mapping("solver.options.fatrop", self.fatrop)


class Fatrop(CasadiNlpsol):
    name, plugin = "fatrop", "fatrop"
    Options = FatropOptions

    def nlpsol_options(self) -> dict:
        opts = {"structure_detection": "none", "print_time": False, "error_on_fail": False,
                "fatrop.print_level": 0, "fatrop.max_iter": self.cfg.max_iter, "fatrop.tol": self.cfg.tol}
        opts.update({f"fatrop.{k}": v for k, v in self.options.fatrop.items()})
        return opts
