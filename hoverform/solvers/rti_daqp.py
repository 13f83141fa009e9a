"""Real-time iteration with DAQP, one small dense QP per block: the fast path.

The linearisation of every block (g, dense J, grad f, f) is one compiled C
function mapped over the blocks and called through ctypes on NumPy buffers
(``hoverform.codegen.cfunction``); each block's QP (7N variables for the
spatial OCP) is solved by DAQP's dual active-set method, warm-started from the
block's previous multipliers. The cost is quadratic, so f(z + dz) is exact from
the QP's value; the Hessian is the cost's (Gauss-Newton), regularised by 1e-8.
An NLP without ``blocks`` (the coupled time-domain OCP) is one block.
Options: ``codegen`` (default true), ``init_iter`` (QPs at the first call),
``daqp`` (settings passed to daqp.solve, e.g. ``primal_tol``).
"""

from __future__ import annotations

import time

import casadi as ca
import numpy as np

from .. import codegen
from ..errors import ConfigError
from .base import NLP, SolveResult, Solver

BIG = 1e30            # DAQP's infinity
REGULARISATION = 1e-8
MAX_DENSE = 600       # variables of one dense block at most (an NLP without blocks is one block)


ITERATION_LIMIT = -4  # DAQP's exit flag for a QP stopped at its iteration limit


class RtiDaqp(Solver):
    name = "rti_daqp"
    one_qp = True

    def build(self, nlp: NLP) -> None:
        try:
            import daqp
        except ImportError:
            raise ConfigError("solver.name", self.name, "its package is not installed (daqp)") from None
        self.daqp = daqp
        self.nlp = nlp
        b = nlp.blocks
        if b is not None:
            z, p = ca.SX.sym("z", len(b.lbz)), ca.SX.sym("p", b.fn.size1_in(1))
            f, g = b.fn(z, p)
            n, lbz, ubz, lbg, ubg = b.n, b.lbz, b.ubz, b.lbg, b.ubg
        else:
            z, p, f, g = nlp.x, nlp.p, nlp.f, nlp.g
            n, lbz, ubz, lbg, ubg = 1, nlp.lbx, nlp.ubx, nlp.lbg, nlp.ubg
        if not isinstance(z, ca.SX) or z.numel() > MAX_DENSE:
            raise ConfigError("solver.name", self.name,
                              f"solves dense QPs per block; this NLP has no blocks and {z.numel()} variables "
                              f"(the time-domain OCP couples the craft): use ipopt, sqp or rti")
        self.n, self.nz, self.np_, self.ng = n, z.numel(), p.numel(), g.numel()
        lin = ca.Function("rti_daqp_lin", [z, p], [g, ca.densify(ca.jacobian(g, z)), ca.gradient(f, z), f])
        H = ca.Function("H", [z, p], [ca.hessian(f, z)[0]])(np.zeros(self.nz), np.zeros(self.np_))
        self.H = np.ascontiguousarray(H.full() + REGULARISATION * np.eye(self.nz))
        lin_n = lin.map(n)
        self.clin = codegen.cfunction(lin_n) if self.cfg.options.get("codegen", True) else None
        self.lin = lin_n
        self.ub = np.r_[np.minimum(ubz, BIG), np.minimum(ubg, BIG)]
        self.lb = np.r_[np.maximum(lbz, -BIG), np.maximum(lbg, -BIG)]
        self.sense = np.r_[np.zeros(self.nz), np.where(lbg == ubg, 5, 0)].astype(np.int32)
        self.lam = [None] * n
        self.settings = dict(self.cfg.options.get("daqp", {}))
        self.started = False

    def _linearise(self, X: np.ndarray, P: np.ndarray):
        """Per-block (g (n, ng), J (n, ng, nz), grad (n, nz), f (n,)) at X (n, nz)."""
        n, nz, ng = self.n, self.nz, self.ng
        if self.clin is not None:
            g, J, grad, f = self.clin(X, P)     # C-order (n, nz) = CasADi's column-major (nz, n)
        else:
            g, J, grad, f = (o.full().ravel(order="F") for o in self.lin(X.T, P.T))
        return g.reshape(n, ng), J.reshape(n, nz, ng).transpose(0, 2, 1), grad.reshape(n, nz), f

    def _qp_step(self, X, P):
        g, J, grad, f = self._linearise(X, P)
        x_lo = self.lb[None, : self.nz] - X
        x_hi = self.ub[None, : self.nz] - X
        bu = np.concatenate([x_hi, self.ub[None, self.nz:] - g], axis=1)
        bl = np.concatenate([x_lo, self.lb[None, self.nz:] - g], axis=1)
        dz = np.empty_like(X)
        fval, flags, iters = 0.0, [], 0
        for i in range(self.n):
            kw = {"dual_start": self.lam[i]} if self.lam[i] is not None else {}
            x, fv, flag, info = self.daqp.solve(self.H, grad[i], np.ascontiguousarray(J[i]), bu[i], bl[i],
                                                self.sense, **kw, **self.settings)
            flags.append(flag)
            iters = max(iters, int(info.get("iterations", 0)))
            if flag == 1:
                dz[i] = x
                fval += fv
                self.lam[i] = np.asarray(info["lam"])
            else:
                dz[i] = np.nan
                self.lam[i] = None
        return dz, float(np.sum(f)) + fval, flags, iters

    def solve(self, p, x0, lam_x0=None, lam_g0=None) -> SolveResult:
        """One QP per block; the first call iterates (``init_iter`` QPs) to a solution."""
        t0 = time.perf_counter()
        X = np.asarray(x0, float).reshape(self.n, self.nz).copy()
        P = np.asarray(p, float).reshape(self.n, self.np_)
        n_iter = 1 if self.started else int(self.cfg.options.get("init_iter", 30))
        f, flags, iters, limit = float("nan"), [], 0, n_iter > 1
        for _ in range(n_iter):
            dz, f, flags, it = self._qp_step(X, P)
            iters += it
            X = X + dz
            if not np.all(np.isfinite(dz)):
                break
            if np.max(np.abs(dz)) < 1e-9:
                limit = False          # the first plan converged
                break
        ok = all(fl == 1 for fl in flags) and bool(np.all(np.isfinite(X)))
        self.started = self.started or ok
        bad = sorted({fl for fl in flags if fl != 1})
        return SolveResult(x=X.ravel(), f=f if ok else float("nan"), success=ok,
                           status="qp solved" if ok else f"daqp exit flags {bad}",
                           iterations=iters, solve_time=time.perf_counter() - t0,
                           limit=bool(limit or ITERATION_LIMIT in flags))
