"""IPOPT (interior point, MUMPS) through casadi.nlpsol."""

from __future__ import annotations

from dataclasses import dataclass, field

from .base import CasadiNlpsol, Options, check_mapping


@dataclass(frozen=True)
class IpoptOptions(Options):
    ipopt: dict = field(default_factory=dict)     # IPOPT's own options, over ours

    def __post_init__(self):
        check_mapping("solver.options.ipopt", self.ipopt)


class Ipopt(CasadiNlpsol):
    name, plugin = "ipopt", "ipopt"
    Options = IpoptOptions

    def nlpsol_options(self) -> dict:
        ip = {"print_level": 0, "sb": "yes", "max_iter": self.cfg.max_iter, "tol": self.cfg.tol,
              "acceptable_tol": 10 * self.cfg.tol, "mu_strategy": "adaptive"}
        if self.cfg.time_cap is not None:
            ip["max_wall_time"] = self.cfg.time_cap
        ip.update(self.options.ipopt)
        return {"ipopt": ip, "print_time": False, "error_on_fail": False}
