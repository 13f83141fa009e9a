"""Real-time iteration on CasADi's QP solvers (``conic``), block by block when it can.

The step (linearise at the guess, solve the QP, add the step) is one CasADi
graph, called once per control step: no Python between the linearisation and
the QP. When the NLP is block-diagonal (``NLP.blocks``: the spatial OCP is one
block per craft) the step is built for one block and ``map``-ped over the
blocks, so a formation of n craft solves n small QPs in one call: cost linear
in n, and ``solver.options.threads`` > 1 spreads them over threads. Otherwise
(the time-domain OCP couples craft) one QP covers the whole NLP.

Options: ``qp`` (daqp default; qrqp, proxqp, osqp, qpoases, highs),
``qp_options``, ``codegen`` (compile the linearisation to C, default true),
``threads``, ``init_iter`` (QPs at the first call, from the cold guess).
The Hessian is the cost's (constant, Gauss-Newton); see hoverform.solvers.rti.
"""

from __future__ import annotations

import time

import casadi as ca
import numpy as np

from .. import codegen
from ..errors import ConfigError
from .base import NLP, SolveResult, Solver

QP_OPTIONS = {
    "daqp": {"error_on_fail": False},
    "qrqp": {"print_iter": False, "print_header": False, "error_on_fail": False},
    "proxqp": {"error_on_fail": False},
    "osqp": {"osqp": {"verbose": False, "eps_abs": 1e-8, "eps_rel": 1e-8, "polish": True}, "error_on_fail": False},
    "qpoases": {"printLevel": "none", "error_on_fail": False, "sparse": True},
    "highs": {"error_on_fail": False},
}
REGULARISATION = 1e-8  # on the Hessian's diagonal (the cost sees the inputs through their rates only)
QP_TOL = 1e-5  # max violation of the linearised constraints for a QP to count as solved


def step_function(x, p, f, g, lbx, ubx, lbg, ubg, qp: str, qp_opts: dict, use_codegen: bool) -> ca.Function:
    """rti_step(x0, p, lam_g0, lam_x0) -> (x0 + dz, lam_g, lam_x, f(x0 + dz), qp_violation, |dz|_inf)."""
    J = ca.jacobian(g, x)
    H = ca.Function("H", [x, p], [ca.hessian(f, x)[0]])(np.zeros(x.numel()), np.zeros(p.numel()))
    H = H + REGULARISATION * ca.DM.eye(x.numel())     # strictly convex: dual active-set QPs need it
    lin = ca.Function("rti_lin", [x, p], [g, J, ca.gradient(f, x), f])
    if use_codegen:
        lin = codegen.compiled(lin)
    solver = ca.conic("rti_qp", qp, {"h": H.sparsity(), "a": J.sparsity()}, qp_opts)
    X0, P = ca.MX.sym("x0", x.numel()), ca.MX.sym("p", p.numel())
    LG, LX = ca.MX.sym("lam_g", g.numel()), ca.MX.sym("lam_x", x.numel())
    gv, Jv, grad, _ = lin(X0, P)
    lba, uba = ca.DM(lbg) - gv, ca.DM(ubg) - gv
    sol = solver(h=ca.DM(H), g=grad, a=Jv, lba=lba, uba=uba, lbx=ca.DM(lbx) - X0, ubx=ca.DM(ubx) - X0,
                 lam_a0=LG, lam_x0=LX)
    dz = sol["x"]
    Adz = ca.mtimes(Jv, dz)
    viol = ca.mmax(ca.vertcat(ca.fmax(lba - Adz, 0), ca.fmax(Adz - uba, 0)))
    x1 = X0 + dz
    return ca.Function("rti_step", [X0, P, LG, LX],
                       [x1, sol["lam_a"], sol["lam_x"], lin(x1, P)[3], viol, ca.mmax(ca.fabs(dz))],
                       ["x0", "p", "lam_g0", "lam_x0"], ["x", "lam_g", "lam_x", "f", "viol", "step"])


class RtiConic(Solver):
    name = "rti"
    one_qp = True

    def build(self, nlp: NLP) -> None:
        self.nlp = nlp
        o = self.cfg.options
        qp = o.get("qp", "daqp")
        if qp not in QP_OPTIONS or not ca.has_conic(qp):
            raise ConfigError("solver.options.qp", qp, "QP solver not available here; try one of "
                              + ", ".join(q for q in QP_OPTIONS if ca.has_conic(q)))
        qp_opts = {**QP_OPTIONS[qp], **o.get("qp_options", {})}
        cg = bool(o.get("codegen", True))
        b = nlp.blocks
        if b is not None and o.get("blocks", True):
            z, pb = ca.SX.sym("z", len(b.lbz)), ca.SX.sym("p", b.fn.size1_in(1))
            fz, gz = b.fn(z, pb)
            step = step_function(z, pb, fz, gz, b.lbz, b.ubz, b.lbg, b.ubg, qp, qp_opts, cg)
            threads = int(o.get("threads", 1))
            self.step = step.map(b.n, "thread", threads) if threads > 1 else step.map(b.n)
            self.shape = (b.n, len(b.lbz), b.fn.size1_in(1), len(b.lbg))
        else:
            step = step_function(nlp.x, nlp.p, nlp.f, nlp.g, nlp.lbx, nlp.ubx, nlp.lbg, nlp.ubg, qp, qp_opts, cg)
            self.step = step
            self.shape = (1, nlp.nx, nlp.p.numel(), nlp.ng)
        n, nz, npar, ng = self.shape
        self.lam_g, self.lam_x = np.zeros((ng, n)), np.zeros((nz, n))
        self.started = False

    def solve(self, p, x0, lam_x0=None, lam_g0=None) -> SolveResult:
        """One QP per call; the first call iterates (up to ``init_iter`` QPs) to a solution."""
        t0 = time.perf_counter()
        n, nz, npar, ng = self.shape
        X = np.asarray(x0, float).reshape(n, nz).T
        P = np.asarray(p, float).reshape(n, npar).T
        n_iter = 1 if self.started else int(self.cfg.options.get("init_iter", 30))
        limit = n_iter > 1
        for k in range(n_iter):
            X, self.lam_g, self.lam_x, f, viol, stepn = self.step(X, P, self.lam_g, self.lam_x)
            if float(ca.mmax(stepn)) < 1e-9:
                limit = False          # the first plan converged
                break
        x = np.asarray(X).T.ravel()
        v = float(ca.mmax(viol))
        ok = bool(np.isfinite(v) and v < QP_TOL and np.all(np.isfinite(x)))
        self.started = self.started or ok
        if not ok:
            self.lam_g, self.lam_x = np.zeros((ng, n)), np.zeros((nz, n))
        return SolveResult(x=x, f=float(ca.sum2(f)), success=ok,
                           status="qp solved" if ok else f"qp failed (violation {v:.3g})",
                           iterations=k + 1, solve_time=time.perf_counter() - t0, limit=limit)
