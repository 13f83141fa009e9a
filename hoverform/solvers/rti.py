"""Real-time iteration (Diehl 2001): one QP per step around the initial guess.

At the guess z (the shifted previous solution) the NLP is linearised once,

    min_dz  1/2 dz' H dz + grad f(z)' dz
    s.t.    lbg - g(z) <= J(z) dz <= ubg - g(z),   lbx - z <= dz <= ubx - z,

with H the cost's Hessian (constant: the cost is a sum of squares of linear
residuals; the Gauss-Newton choice), and z + dz is returned. The QP back ends
are small subclasses: OSQP directly (``rti_osqp``), any qpsolvers back end
(``rti_qpsolvers``), a cvxpy DPP problem built once (``rti_cvxpy``).
``solver.options.codegen`` (default true) compiles the linearisation to C
(hoverform.codegen), cached on disk.
"""

from __future__ import annotations

import time
from abc import abstractmethod

import casadi as ca
import numpy as np
import scipy.sparse as sp

from .. import codegen
from .base import NLP, SolveResult, Solver

BIG = 1e20  # stands for an infinite bound in the QP back ends
#: QP back-end statuses of a QP stopped at its iteration limit
QP_LIMIT_STATUSES = ("maximum iterations reached", "max_iter_reached", "MAX_ITER", "iteration limit")


def to_csc(M: ca.DM | ca.Sparsity, values=None) -> sp.csc_matrix:
    """A CasADi (CCS) matrix or pattern as scipy CSC, with ``values`` in CasADi's nonzero order."""
    S = M if isinstance(M, ca.Sparsity) else M.sparsity()
    data = np.asarray(values if values is not None else M.nonzeros(), float)
    return sp.csc_matrix((data, np.asarray(S.row()), np.asarray(S.colind())), shape=(S.size1(), S.size2()))


class RTI(Solver):
    """Linearise once, solve one convex QP (subclasses provide the QP)."""

    name = "rti"
    one_qp = True

    def build(self, nlp: NLP) -> None:
        self.nlp = nlp
        x, p = nlp.x, nlp.p
        J = ca.jacobian(nlp.g, x)
        lin = ca.Function("rti_lin", [x, p], [nlp.g, J, ca.gradient(nlp.f, x), nlp.f])
        if self.cfg.options.get("codegen", True):
            lin = codegen.compiled(lin)
        self.lin = lin
        self.J_sp = J.sparsity()
        H = ca.Function("H", [x, p], [ca.hessian(nlp.f, x)[0]])(np.zeros(nlp.nx), np.zeros(nlp.p.numel()))
        self.H = to_csc(H)
        self.H_triu = sp.triu(self.H, format="csc")
        self.lbx, self.ubx = np.clip(nlp.lbx, -BIG, BIG), np.clip(nlp.ubx, -BIG, BIG)
        self.lbg, self.ubg = np.clip(nlp.lbg, -BIG, BIG), np.clip(nlp.ubg, -BIG, BIG)
        self.started = False
        self.setup_qp()

    def linearise(self, x0, p):
        g, J, grad, f = self.lin(x0, p)
        return (np.asarray(g).ravel(), np.asarray(J.nonzeros()), np.asarray(grad).ravel(), float(f))

    def solve(self, p, x0, lam_x0=None, lam_g0=None) -> SolveResult:
        """One QP at x0; the very first call iterates to convergence (a plain SQP from
        the cold guess, ``solver.options.init_iter``) so that RTI starts on a solution."""
        t0 = time.perf_counter()
        x = np.asarray(x0, float)
        n_iter = 1 if self.started else int(self.cfg.options.get("init_iter", 30))
        ok, status, iters, limit = False, "not run", 0, n_iter > 1
        for _ in range(n_iter):
            g, Jnz, grad, _ = self.linearise(x, p)
            dz, ok, status, it = self.solve_qp(grad, Jnz, self.lbg - g, self.ubg - g, self.lbx - x, self.ubx - x)
            iters += it
            if dz is None:
                x = np.full_like(x, np.nan)
                break
            x = x + dz
            if np.max(np.abs(dz)) < 1e-9:
                limit = False          # the first plan converged
                break
        self.started = self.started or ok
        f = float(self.lin(x, p)[3]) if np.all(np.isfinite(x)) else float("nan")
        limit = limit or status in QP_LIMIT_STATUSES
        return SolveResult(x=x, f=f, success=ok, status=status, iterations=iters,
                           solve_time=time.perf_counter() - t0, limit=bool(limit))

    # -- the QP back end ---------------------------------------------------------
    @abstractmethod
    def setup_qp(self) -> None:
        """Create the back end's QP once (H, the pattern of J, the bounds' sizes)."""

    @abstractmethod
    def solve_qp(self, q, Jnz, lg, ug, lx, ux):
        """Solve the step's QP; return (dz or None, ok, status, iterations)."""


class RtiOsqp(RTI):
    """RTI on OSQP directly: set up once, then update q, bounds and A's values, warm-started."""

    name = "rti_osqp"

    def setup_qp(self) -> None:
        import osqp

        nx = self.nlp.nx
        # A = [J; I]: find where J's nonzeros land in A's CSC data, once.
        J_probe = to_csc(self.J_sp, np.arange(1, self.J_sp.nnz() + 1))
        A = sp.vstack([J_probe, sp.eye(nx, format="csc") * -1.0], format="csc")
        self.slot = np.nonzero(A.data > 0)[0][np.argsort(A.data[A.data > 0])]
        self.A_data = np.where(A.data < 0, 1.0, 0.0)
        A.data = self.A_data.copy()
        A.data[self.slot] = 1.0
        settings = {"verbose": False, "eps_abs": 1e-4, "eps_rel": 1e-4, "max_iter": 20000,
                    "polish": False, "warm_starting": True, "adaptive_rho": True}
        settings.update(self.cfg.options.get("osqp", {}))
        self.qp = osqp.OSQP()
        l = np.r_[self.lbg, self.lbx]
        self.qp.setup(self.H_triu, np.zeros(nx), A, l, np.r_[self.ubg, self.ubx], **settings)

    def solve_qp(self, q, Jnz, lg, ug, lx, ux):
        self.A_data[self.slot] = Jnz
        self.qp.update(q=q, l=np.r_[lg, lx], u=np.r_[ug, ux], Ax=self.A_data)
        res = self.qp.solve(raise_error=False)   # status checked below
        ok = res.info.status_val == 1
        return (res.x if res.x is not None and np.all(np.isfinite(res.x)) else None, ok,
                res.info.status, int(res.info.iter))


class RtiQpsolvers(RTI):
    """RTI through qpsolvers: any installed back end by name (``solver.options.qp``)."""

    name = "rti_qpsolvers"

    def setup_qp(self) -> None:
        import qpsolvers

        from ..errors import ConfigError

        self.backend = self.cfg.options.get("qp", "clarabel")
        if self.backend not in qpsolvers.available_solvers:
            raise ConfigError("solver.options.qp", self.backend,
                              f"not installed; qpsolvers has {', '.join(qpsolvers.available_solvers)}")
        self.eq = np.nonzero(self.lbg == self.ubg)[0]
        self.ineq = np.nonzero(self.lbg != self.ubg)[0]
        self.J_probe = to_csc(self.J_sp, np.zeros(self.J_sp.nnz()))

    def solve_qp(self, q, Jnz, lg, ug, lx, ux):
        import qpsolvers

        J = self.J_probe.copy()
        J.data = Jnz
        J = J.tocsr()
        Ji = J[self.ineq]
        lo, hi = lg[self.ineq], ug[self.ineq]
        fin_hi, fin_lo = hi < BIG, lo > -BIG
        G = sp.vstack([Ji[fin_hi], -Ji[fin_lo]], format="csc")
        h = np.r_[hi[fin_hi], -lo[fin_lo]]
        prob = qpsolvers.Problem(self.H, q, G, h, J[self.eq].tocsc(), lg[self.eq], lx, ux)
        sol = qpsolvers.solve_problem(prob, solver=self.backend, **self.cfg.options.get("qp_options", {}))
        ok = bool(sol.found) and sol.x is not None and bool(np.all(np.isfinite(sol.x)))
        extras = sol.extras if isinstance(sol.extras, dict) else {}
        return (sol.x if ok else None), ok, "found" if ok else "not found", int(extras.get("iter", 0) or 0)


class RtiCvxpy(RTI):
    """RTI on a cvxpy problem built once with parameters (DPP): only data change per step."""

    name = "rti_cvxpy"

    def setup_qp(self) -> None:
        import cvxpy as cp

        nx = self.nlp.nx
        J = to_csc(self.J_sp, np.zeros(self.J_sp.nnz()))
        self.dz = cp.Variable(nx)
        self.q = cp.Parameter(nx)
        self.Jnz = cp.Parameter(self.J_sp.nnz())
        self.lg, self.ug = cp.Parameter(self.nlp.ng), cp.Parameter(self.nlp.ng)
        self.lx, self.ux = cp.Parameter(nx), cp.Parameter(nx)
        # J dz as a sum over J's nonzeros: parameter x (selection of dz): DPP-affine
        rows, cols = J.tocoo().row, J.tocoo().col
        order = np.lexsort((J.tocoo().row, J.tocoo().col))      # CasADi's CCS order = (col, row)
        rows, cols = rows[order], cols[order]
        S_row = sp.csc_matrix((np.ones(len(rows)), (rows, np.arange(len(rows)))), shape=(self.nlp.ng, len(rows)))
        S_col = sp.csc_matrix((np.ones(len(cols)), (np.arange(len(cols)), cols)), shape=(len(cols), nx))
        Jdz = S_row @ cp.multiply(self.Jnz, S_col @ self.dz)
        L = np.linalg.cholesky(self.H.toarray() + 1e-12 * np.eye(nx)).T
        obj = 0.5 * cp.sum_squares(L @ self.dz) + self.q @ self.dz
        self.prob = cp.Problem(cp.Minimize(obj), [Jdz >= self.lg, Jdz <= self.ug, self.dz >= self.lx, self.dz <= self.ux])
        self.backend = self.cfg.options.get("qp", "CLARABEL")

    def solve_qp(self, q, Jnz, lg, ug, lx, ux):
        self.q.value, self.Jnz.value = q, Jnz
        self.lg.value, self.ug.value, self.lx.value, self.ux.value = lg, ug, lx, ux
        try:
            self.prob.solve(solver=self.backend, warm_start=True)
        except Exception as exc:   # cvxpy raises SolverError on a failed solve
            return None, False, f"{type(exc).__name__}: {exc}", 0
        ok = self.prob.status == "optimal" and self.dz.value is not None
        iters = self.prob.solver_stats.num_iters if self.prob.solver_stats else 0
        return (np.asarray(self.dz.value) if ok else None), ok, self.prob.status, int(iters or 0)
