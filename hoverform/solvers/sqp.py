"""CasADi sqpmethod with a sparse QP back end and a Gauss-Newton Hessian.

The cost of both OCPs is a sum of squares of residuals that are linear in the
variables, so its Hessian is constant and positive semidefinite. By default
the SQP uses it as the Hessian of the Lagrangian (constrained Gauss-Newton:
the constraint curvature is dropped), which keeps every QP convex; the exact
Hessian (``solver.options.hessian: exact``) is indefinite here and needs
regularisation. ``solver.options.qpsol``: any CasADi conic plug-in that loads
here (qrqp default; osqp, proxqp, daqp, qpoases, highs).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca

from ..config import check_choice
from .base import NLP, CasadiNlpsol, Options, check_mapping
from .qp import QP_OPTIONS, check_conic

HESSIANS = ("gauss-newton", "exact")
REGULARISATION = 1e-4  # on the Gauss-Newton Hessian's diagonal: damps the steps (Levenberg-Marquardt), keeps the optimum


def gauss_newton_hessian(nlp: NLP) -> ca.Function:
    """hess_lag(x, p, lam_f, lam_g) = lam_f * d2f/dx2 + eps I (constraint curvature dropped)."""
    Sym = type(nlp.x)
    lam_f, lam_g = Sym.sym("lam_f"), Sym.sym("lam_g", nlp.ng)
    H = ca.hessian(nlp.f, nlp.x)[0]
    H = lam_f * H + REGULARISATION * Sym.eye(nlp.nx)
    return ca.Function("nlp_hess_l", [nlp.x, nlp.p, lam_f, lam_g], [H],
                       ["x", "p", "lam_f", "lam_g"], ["hess_gamma_x_x"])


@dataclass(frozen=True)
class SqpOptions(Options):
    qpsol: str = "qrqp"                                   # the CasADi conic plug-in of the QPs
    hessian: str = "gauss-newton"                         # or exact
    qpsol_options: dict = field(default_factory=dict)     # the QP plug-in's own, over QP_OPTIONS
    sqpmethod: dict = field(default_factory=dict)         # sqpmethod's own, over ours

    def __post_init__(self):
        check_conic("solver.options.qpsol", self.qpsol)
        check_choice("solver.options.hessian", self.hessian, HESSIANS)
        check_mapping("solver.options.qpsol_options", self.qpsol_options)
        check_mapping("solver.options.sqpmethod", self.sqpmethod)


class Sqp(CasadiNlpsol):
    name, plugin = "sqp", "sqpmethod"
    acceptable = ("Search_Direction_Becomes_Too_Small", "Maximum_Iterations_Exceeded")
    Options = SqpOptions

    def nlpsol_options(self) -> dict:
        o = self.options
        qp, hess = o.qpsol, o.hessian
        qp_opts = dict(QP_OPTIONS[qp])
        qp_opts.update(o.qpsol_options)
        opts = {"qpsol": qp, "qpsol_options": qp_opts, "max_iter": self.cfg.max_iter,
                "tol_pr": self.cfg.tol, "tol_du": self.cfg.tol, "print_header": False,
                "print_iteration": False, "print_time": False, "print_status": False,
                "error_on_fail": False}
        if hess == "gauss-newton":
            opts["hess_lag"] = gauss_newton_hessian(self.nlp)
        else:
            opts.update(hessian_approximation="exact", convexify_strategy="regularize", convexify_margin=1e-7)
        opts.update(o.sqpmethod)
        return opts
