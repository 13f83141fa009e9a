"""QP back ends of the real-time iteration (hoverform.solvers.rti), behind one small protocol.

Every step hands a back end ``n`` QPs of one structure (one per block of the
NLP, or the whole NLP as one):

    min_dz  1/2 dz' H dz + q' dz   s.t.   bl <= [dz; J dz] <= bu,

the box on dz first, then the linearised constraints (rows ``eq`` are
equalities; ``J`` as each block's nonzeros in CasADi's order, (n, nnz)). A
back end says whether it solves each block's QP as dense matrices (``dense``),
and whether it solves block by block (``per_block``) or wants the whole NLP as
one sparse QP (assembled from the blocks' linearisations
where the NLP has blocks: one small compiled function mapped, not the whole
NLP's). It keeps its own warm start, and reads
its own keys of the iteration's options (hoverform.solvers.rti.RtiOptions).
A back end may have a first ``step`` (DAQP's :class:`EqualityStep`): an SX
function of a block's QP that the iteration computes in the linearisation's
own compiled call and hands to ``solve`` as ``first``.

:data:`QP_OPTIONS` is the one table of CasADi ``conic`` plug-in options, shared
by the ``conic`` back end and the ``sqp`` plug-in's QPs.
"""

from __future__ import annotations

import functools
from abc import ABC, abstractmethod
from dataclasses import dataclass

import casadi as ca
import numpy as np

from .. import codegen
from ..errors import ConfigError

#: options of the CasADi conic plug-ins (quiet, and a failed QP reported, not raised)
QP_OPTIONS = {
    "daqp": {"error_on_fail": False},
    "qrqp": {"print_iter": False, "print_header": False, "error_on_fail": False},
    "proxqp": {"error_on_fail": False},
    "osqp": {"osqp": {"verbose": False, "eps_abs": 1e-8, "eps_rel": 1e-8, "polish": True}, "error_on_fail": False},
    "qpoases": {"printLevel": "none", "error_on_fail": False, "sparse": True},
    "highs": {"error_on_fail": False},
}
#: statuses of a QP stopped at its iteration limit, by back end
LIMIT_STATUSES = ("maximum iterations reached", "max_iter_reached", "MAX_ITER", "iteration limit")
QP_TOL = 1e-5   # max violation of the linearised constraints for a conic QP to count as solved


def check_conic(name: str, plugin) -> str:
    """``plugin`` if it is one of QP_OPTIONS that this CasADi has, else a ConfigError naming ``name``."""
    if plugin not in QP_OPTIONS or not ca.has_conic(plugin):
        raise ConfigError(name, plugin, "QP solver not available here; try one of "
                          + ", ".join(q for q in QP_OPTIONS if ca.has_conic(q)))
    return plugin


def to_csc(M: ca.DM | ca.Sparsity, values=None):
    """A CasADi (CCS) matrix or pattern as scipy CSC, with ``values`` in CasADi's nonzero order.
    (SciPy is imported by the sparse back ends that need it: a DAQP run does without it.)"""
    import scipy.sparse as sp

    S = M if isinstance(M, ca.Sparsity) else M.sparsity()
    data = np.asarray(values if values is not None else M.nonzeros(), float)
    return sp.csc_matrix((data, np.asarray(S.row()), np.asarray(S.colind())), shape=(S.size1(), S.size2()))


@dataclass
class QpResult:
    """The step's QPs: ``dz`` (n, nz), NaN rows where a block's QP failed."""

    dz: np.ndarray
    ok: bool
    status: str
    iterations: int     # the most any block took
    limit: bool = False
    clock: float = float("nan")   # s: the back end's own clocks summed over blocks (DAQP: setup + solve)
    first: bool = False           # every block's dz is the ``first`` step's, as handed to solve


class QpBackend(ABC):
    """One QP solver behind the real-time iteration."""

    name = ""
    dense = True         # each block's QP as dense matrices (a block of at most rti.MAX_DENSE variables)
    per_block = True     # False: the whole NLP as one sparse QP
    inf = 1e20           # what stands for an infinite bound
    step = None          # a first step the caller may compute with its linearisation (EqualityStep)

    def __init__(self, options):
        self.options = options       # RtiOptions

    @abstractmethod
    def setup(self, H: ca.DM, J: ca.Sparsity, eq: np.ndarray, n: int) -> None:
        """Create the QPs once: the constant Hessian H, J's pattern, the equality rows, n blocks."""

    @abstractmethod
    def solve(self, q: np.ndarray, J: np.ndarray, bl: np.ndarray, bu: np.ndarray, first=None) -> QpResult:
        """Solve the step's n QPs (q (n, nz), J's nonzeros (n, nnz), bl and bu (n, nz + ng));
        ``first``: the outputs of ``step.function`` on them, where the caller computed them."""

    def clip(self, b: np.ndarray) -> np.ndarray:
        """Bounds within +-inf, this back end's stand-in for infinity (np.clip, without its wrapper's cost)."""
        return np.minimum(np.maximum(b, -self.inf), self.inf)


class EqualityStep:
    """Every block's QP under its equalities alone, by one SX function (``function``: (q, J's
    nonzeros, bl, bu, W, H_fF) -> (dz, viol), the last two ``consts``): per block the minimiser
    and its largest violation of any bound, inequality or equality. Called, it runs compiled on
    all blocks (``codegen.LANES`` at a time in SIMD lanes, ``codegen.batched``: compiled on the first call);
    the real-time iteration composes ``function`` into its linearisation instead.

    Equalities on one variable each (the initial state: dz_c = b / J_rc) fix it; on the free
    variables f the QP left, min 1/2 dz_f' H_ff dz_f + g' dz_f s.t. A dz_f = b' (A = J_eq,f;
    g = q_f + H_fF dz_F, b' = b - J_eq,F dz_F), is solved in the range space: with
    W = H_ff^-1 (inverted by its diagonal blocks, as sparse as H),
    (A W A') lam = b' + A W g and dz_f = W (A' lam - g), A W A' by an LDL' factorisation.
    The function reads only J's structural nonzeros, and H by W and H_fF as inputs, so one
    compiled library serves every weighting of one problem structure. Its length grows as the
    cube of the equalities (N = 7 collocation points: 20 000 instructions, compiled in ~10 s;
    N = 11: 75 000, ~25 s, 93 us a block against 674 for daqp.solve, 4 blocks in lanes): past
    MAX_ROWS rows the compile alone would take minutes, and :meth:`make` gives None (DAQP on
    every block)."""

    MAX_ROWS = 64      # equality rows left after the elimination (N = 13: 60 rows, 122 000 instructions)

    @classmethod
    def make(cls, H: np.ndarray, J: ca.Sparsity, eq: np.ndarray, n: int, compile: bool = True):
        """The step, or None where H_ff is not positive definite or the step is too long to compile."""
        try:
            return cls(H, J, eq, n, compile)
        except (np.linalg.LinAlgError, _TooLong):
            return None

    def __init__(self, H: np.ndarray, J: ca.Sparsity, eq: np.ndarray, n: int, compile: bool = True):
        nz, ng = J.size2(), J.size1()
        rows, cols = (np.asarray(v) for v in J.get_triplet())     # of J's nonzeros, in CasADi's order
        per_row = np.bincount(rows, minlength=ng)
        eq_rows = np.flatnonzero(eq)
        fix = [r for r in eq_rows if per_row[r] == 1]
        col_of = dict(zip(rows.tolist(), cols.tolist()))
        fix_cols = [col_of[r] for r in fix]
        if len(set(fix_cols)) < len(fix):       # two rows on one variable: no elimination
            fix, fix_cols = [], []
        self.fix_rows, self.fix_cols = np.array(fix, int), np.array(fix_cols, int)
        self.rest = np.setdiff1d(eq_rows, self.fix_rows)
        self.free = np.setdiff1d(np.arange(nz), self.fix_cols)
        self.W = _block_inverse(H[np.ix_(self.free, self.free)])      # LinAlgError: H_ff not positive definite
        self.H_fF = H[np.ix_(self.free, self.fix_cols)]
        if len(self.rest) > self.MAX_ROWS:
            raise _TooLong(len(self.rest))
        self.n, self.compile = n, compile
        self.function = self._function(J, eq)
        self.consts = (np.array(self.W.nonzeros()), self.H_fF.T.ravel())   # column-major

    @functools.cached_property
    def fn(self):
        """``function`` on the n blocks, compiled (lanes) or CasADi's map."""
        return codegen.batched(self.function, self.n, shared=(4, 5), compile=self.compile, opt="-O1")

    def _function(self, J_sp: ca.Sparsity, eq: np.ndarray) -> ca.Function:
        nz, ng = J_sp.size2(), J_sp.size1()
        q, Jnz = ca.SX.sym("q", nz), ca.SX.sym("J", J_sp.nnz())
        bl, bu = ca.SX.sym("bl", nz + ng), ca.SX.sym("bu", nz + ng)
        W, H_fF = ca.SX.sym("W", self.W.sparsity()), ca.SX.sym("H_fF", len(self.free), len(self.fix_cols))
        J = ca.SX(J_sp, Jnz)
        free, fixc, rest = self.free.tolist(), self.fix_cols.tolist(), self.rest.tolist()
        dF = ca.vertcat(*[bl[nz + r] / J[int(r), c] for r, c in zip(self.fix_rows, fixc)])
        b = bl[[nz + r for r in rest]]
        g = q[free]
        if fixc:
            b, g = b - ca.mtimes(J[rest, fixc], dF), g + ca.mtimes(H_fF, dF)
        A = J[rest, free]
        AW = ca.mtimes(A, W)
        D, LT, perm = ca.ldl(ca.mtimes(AW, A.T))
        lam = ca.ldl_solve(b + ca.mtimes(AW, g), D, LT, perm)
        dz = ca.SX.zeros(nz)
        dz[free] = ca.mtimes(W, ca.mtimes(A.T, lam) - g)
        if fixc:
            dz[fixc] = dF
        Jdz = ca.mtimes(J, dz)
        eq_r, in_r = np.flatnonzero(eq).tolist(), np.flatnonzero(~eq).tolist()
        viol = ca.vertcat(bl[:nz] - dz, dz - bu[:nz], bl[[nz + i for i in in_r]] - Jdz[in_r],
                          Jdz[in_r] - bu[[nz + i for i in in_r]], ca.fabs(Jdz[eq_r] - bl[[nz + i for i in eq_r]]))
        return ca.Function("rti_eq_step", [q, Jnz, bl, bu, W, H_fF], [dz, ca.mmax(viol)])

    def __call__(self, q, J, bl, bu) -> tuple[np.ndarray, np.ndarray]:
        """(dz (n, nz), viol (n,)) for the blocks' QPs (q (n, nz), J's nonzeros (n, nnz), bl, bu; +-inf allowed)."""
        dz, viol = self.fn(q, J, bl, bu, *self.consts)
        return dz, viol[:, 0]


class _TooLong(Exception):
    """The equality step has more rows than EqualityStep.MAX_ROWS."""


def _block_inverse(H: np.ndarray) -> ca.DM:
    """H^-1 of a symmetric positive definite H, block by block of its coupled variables (as
    sparse as H's blocks are); LinAlgError where a block is not positive definite."""
    label = _components(H != 0)
    W = np.zeros_like(H)
    for c in np.unique(label):
        i = np.flatnonzero(label == c)
        Linv = np.linalg.inv(np.linalg.cholesky(H[np.ix_(i, i)]))
        W[np.ix_(i, i)] = Linv.T @ Linv
    r, c = np.nonzero(label[:, None] == label[None, :])
    return ca.DM.triplet(r.tolist(), c.tolist(), W[r, c].tolist(), *H.shape)


def _components(A: np.ndarray) -> np.ndarray:
    """Per node of the graph of a symmetric boolean adjacency A (n, n): the least node of its
    connected component (labels spread to neighbours until none changes; n is a block's
    variables, a few dozen)."""
    n = len(A)
    label = np.arange(n)
    while True:
        new = np.minimum(label, np.where(A, label[None, :], n).min(axis=1, initial=n))
        if np.array_equal(new, label):
            return label
        label = new


class Daqp(QpBackend):
    """DAQP's dual active-set method on each block's dense QP, warm-started from its last
    multipliers (``daqp``: settings for daqp.solve, e.g. primal_tol).

    With ``equality_step`` (the default) every block is first solved at once under its
    equalities alone (:class:`EqualityStep`). Where that step meets its equalities, every
    bound and every inequality to DAQP's primal_tol it is the QP's unique solution (no
    inequality binds: DAQP returns the same point), and DAQP solves only the other blocks."""

    name, inf = "daqp", 1e30
    ITERATION_LIMIT = -4   # DAQP's exit flag for a QP stopped at its iteration limit
    PRIMAL_TOL = 1e-6      # DAQP's default primal_tol

    def setup(self, H, J, eq, n):
        try:
            import daqp
        except ImportError:
            raise ConfigError("solver.options.qp", self.name, "its package is not installed (daqp)") from None
        self.daqp = daqp
        self.H = np.ascontiguousarray(H.full())
        nz, ng = J.size2(), J.size1()
        self.sense = np.r_[np.zeros(nz), np.where(eq, 5, 0)].astype(np.int32)
        self.lam = {}                # block: DAQP's multipliers there, for blocks DAQP solved last
        self.settings = dict(self.options.daqp)
        self.tol = float(self.settings.get("primal_tol", self.PRIMAL_TOL))
        self.shape = (ng, nz)
        self.at = tuple(np.asarray(v) for v in J.get_triplet())     # (rows, columns) of J's nonzeros
        # None where H is not positive definite (DAQP alone will say so) or the step is too long
        self.step = EqualityStep.make(self.H, J, eq, n, self.options.codegen) if self.options.equality_step else None

    def dense_J(self, J: np.ndarray) -> np.ndarray:
        """J's nonzeros (n, nnz) as dense (n, ng, nz) matrices."""
        D = np.zeros((len(J), *self.shape))
        D[:, self.at[0], self.at[1]] = J
        return D

    def equality_step(self, q, J, bl, bu) -> tuple[np.ndarray, np.ndarray]:
        """(dz, solved): each QP's minimiser under its equalities alone (n, nz), and whether it
        meets its equalities, every bound and every inequality to primal_tol (then it is the
        QP's solution). The LDL' of A W A' squares A's conditioning: the equalities hold to
        ~1e-9 here (DAQP's: ~1e-14), and a block whose residual passes primal_tol goes to DAQP
        like one whose inequality binds."""
        return self._gate(*self.step(q, J, bl, bu))

    def _gate(self, dz, viol) -> tuple[np.ndarray, np.ndarray]:
        """(dz, solved): the largest violation within tol (NaN and +inf fail ``<=``; -inf, nothing
        bounded, passes), and dz finite (a NaN in dz may not reach viol: C's fmax drops it)."""
        return dz, (viol <= self.tol) & np.isfinite(dz).all(axis=1)

    def solve(self, q, J, bl, bu, first=None):
        if self.step is not None:       # infinite bounds are fine there; DAQP's are clipped
            dz, solved = self._gate(*first) if first is not None else self.equality_step(q, J, bl, bu)
        else:
            dz, solved = np.empty_like(q), np.zeros(len(q), bool)
        for i in [i for i in self.lam if solved[i]]:
            del self.lam[i]             # no inequality active: DAQP, if needed next, starts from its equalities
        if solved.all():
            return QpResult(dz, True, "qp solved", 1, clock=0.0, first=True)
        flags, iters, clock = [], int(solved.any()), 0.0
        rest = np.flatnonzero(~solved)      # not empty: all solved returned above
        Jd, lo, hi = self.dense_J(J[rest]), self.clip(bl[rest]), self.clip(bu[rest])
        for j, i in enumerate(rest):
            kw = {"dual_start": self.lam[i]} if i in self.lam else {}
            x, _, flag, info = self.daqp.solve(self.H, q[i], Jd[j], hi[j], lo[j], self.sense, **kw, **self.settings)
            flags.append(flag)
            iters = max(iters, int(info.get("iterations", 0)))
            clock += info.get("setup_time", 0.0) + info.get("solve_time", 0.0)
            if flag == 1:
                dz[i], self.lam[i] = x, np.asarray(info["lam"])
            else:
                dz[i] = np.nan
                self.lam.pop(i, None)
        bad = sorted({f for f in flags if f != 1})
        return QpResult(dz, not bad, "qp solved" if not bad else f"daqp exit flags {bad}", iters,
                        self.ITERATION_LIMIT in flags, float(clock))


class Conic(QpBackend):
    """A CasADi ``conic`` plug-in (``conic``: daqp default, qrqp, proxqp, osqp, qpoases,
    highs; ``qp_options``) mapped over the blocks in one call (``threads`` > 1: a thread
    map), warm-started from the last multipliers. A block counts as solved when its step
    satisfies the linearised constraints to QP_TOL."""

    name, dense = "conic", False

    def setup(self, H, J, eq, n):
        plugin = self.options.conic     # checked by RtiOptions
        qp = ca.conic("rti_qp", plugin, {"h": H.sparsity(), "a": J}, {**QP_OPTIONS[plugin], **self.options.qp_options})
        nz, ng = J.size2(), J.size1()
        A = ca.MX.sym("a", J)
        q, lbx, ubx = (ca.MX.sym(k, nz) for k in ("q", "lbx", "ubx"))
        lba, uba, lam_a, lam_x = ca.MX.sym("lba", ng), ca.MX.sym("uba", ng), ca.MX.sym("lam_a", ng), ca.MX.sym("lam_x", nz)
        sol = qp(h=ca.DM(H), g=q, a=A, lba=lba, uba=uba, lbx=lbx, ubx=ubx, lam_a0=lam_a, lam_x0=lam_x)
        Adz = ca.mtimes(A, sol["x"])
        viol = ca.mmax(ca.vertcat(ca.fmax(lba - Adz, 0), ca.fmax(Adz - uba, 0), ca.fmax(lbx - sol["x"], 0),
                                  ca.fmax(sol["x"] - ubx, 0)))
        one = ca.Function("rti_qp_block", [q, A, lbx, ubx, lba, uba, lam_x, lam_a],
                          [sol["x"], sol["lam_x"], sol["lam_a"], viol])
        threads = self.options.threads
        self.qp = one.map(n, "thread", threads) if threads > 1 else one.map(n)
        self.J_sp = ca.horzcat(*[J] * n) if n > 1 else J
        self.nz, self.lam_x, self.lam_a = nz, np.zeros((nz, n)), np.zeros((ng, n))

    def solve(self, q, J, bl, bu, first=None):
        nz = self.nz
        A = ca.DM(self.J_sp, np.ascontiguousarray(J).ravel())
        dz, self.lam_x, self.lam_a, viol = self.qp(q.T, A, bl[:, :nz].T, bu[:, :nz].T, bl[:, nz:].T, bu[:, nz:].T,
                                                    self.lam_x, self.lam_a)
        dz, viol = np.asarray(dz).T.copy(), np.asarray(viol).ravel()
        bad = ~(np.isfinite(viol) & (viol < QP_TOL) & np.isfinite(dz).all(axis=1))
        dz[bad] = np.nan
        if bad.any():
            self.lam_x, self.lam_a = np.zeros_like(np.asarray(self.lam_x)), np.zeros_like(np.asarray(self.lam_a))
        v = float(np.max(np.where(np.isfinite(viol), viol, np.inf)))
        return QpResult(dz, not bad.any(), "qp solved" if not bad.any() else f"qp failed (violation {v:.3g})", 1)


class Osqp(QpBackend):
    """OSQP on the whole NLP's sparse QP: set up once, then q, bounds and J's values
    updated and warm-started (``osqp``: OSQP settings)."""

    name, dense, per_block = "osqp", False, False

    def setup(self, H, J, eq, n):
        import osqp
        import scipy.sparse as sp

        nx = J.size2()
        # A = [I; J]: where J's nonzeros land in A's CSC data, found once
        probe = to_csc(J, np.arange(1, J.nnz() + 1))
        A = sp.vstack([sp.eye(nx, format="csc") * -1.0, probe], format="csc")
        self.slot = np.nonzero(A.data > 0)[0][np.argsort(A.data[A.data > 0])]
        self.A_data = np.where(A.data < 0, 1.0, 0.0)
        A.data = self.A_data.copy()
        A.data[self.slot] = 1.0
        settings = {"verbose": False, "eps_abs": 1e-4, "eps_rel": 1e-4, "max_iter": 20000,
                    "polishing": False, "warm_starting": True, "adaptive_rho": True}
        settings.update(self.options.osqp)
        self.qp = osqp.OSQP()
        self.qp.setup(sp.triu(to_csc(H), format="csc"), np.zeros(nx), A, -np.ones(A.shape[0]),
                      np.ones(A.shape[0]), **settings)

    def solve(self, q, J, bl, bu, first=None):
        self.A_data[self.slot] = J[0]
        self.qp.update(q=q[0], l=self.clip(bl[0]), u=self.clip(bu[0]), Ax=self.A_data)
        res = self.qp.solve(raise_error=False)   # status checked here
        ok = res.info.status_val == 1 and res.x is not None and bool(np.all(np.isfinite(res.x)))
        dz = np.asarray(res.x)[None, :] if ok else np.full_like(q, np.nan)
        return QpResult(dz, ok, res.info.status, int(res.info.iter), res.info.status in LIMIT_STATUSES)


class Qpsolvers(QpBackend):
    """Any back end of qpsolvers by name (``qpsolvers``: default clarabel; ``qp_options``)
    on the whole NLP's sparse QP."""

    name, dense, per_block = "qpsolvers", False, False

    def setup(self, H, J, eq, n):
        import qpsolvers

        self.backend = self.options.qpsolvers
        if self.backend not in qpsolvers.available_solvers:
            raise ConfigError("solver.options.qpsolvers", self.backend,
                              f"not installed; qpsolvers has {', '.join(qpsolvers.available_solvers)}")
        self.H, self.J_probe = to_csc(H), to_csc(J, np.zeros(J.nnz()))
        self.eq, self.ineq, self.nz = np.nonzero(eq)[0], np.nonzero(~eq)[0], J.size2()

    def solve(self, q, J, bl, bu, first=None):
        import qpsolvers
        import scipy.sparse as sp

        nz, lo, hi = self.nz, self.clip(bl[0]), self.clip(bu[0])
        M = self.J_probe.copy()
        M.data = J[0]
        M = M.tocsr()
        lg, ug = lo[nz:], hi[nz:]
        Ji, li, ui = M[self.ineq], lg[self.ineq], ug[self.ineq]
        fin_hi, fin_lo = ui < self.inf, li > -self.inf
        G = sp.vstack([Ji[fin_hi], -Ji[fin_lo]], format="csc")
        prob = qpsolvers.Problem(self.H, q[0], G, np.r_[ui[fin_hi], -li[fin_lo]], M[self.eq].tocsc(),
                                 lg[self.eq], lo[:nz], hi[:nz])
        sol = qpsolvers.solve_problem(prob, solver=self.backend, **self.options.qp_options)
        ok = bool(sol.found) and sol.x is not None and bool(np.all(np.isfinite(sol.x)))
        extras = sol.extras if isinstance(sol.extras, dict) else {}
        dz = np.asarray(sol.x)[None, :] if ok else np.full_like(q, np.nan)
        return QpResult(dz, ok, "found" if ok else "not found", int(extras.get("iter", 0) or 0))


class Cvxpy(QpBackend):
    """A cvxpy problem built once with parameters (DPP), so only data change per step
    (``cvxpy``: its solver, default CLARABEL), on the whole NLP."""

    name, dense, per_block = "cvxpy", False, False

    def setup(self, H, J, eq, n):
        import cvxpy as cp
        import scipy.sparse as sp

        nx, ng = J.size2(), J.size1()
        self.dz, self.q = cp.Variable(nx), cp.Parameter(nx)
        self.Jnz = cp.Parameter(J.nnz())
        self.lo, self.hi = cp.Parameter(nx + ng), cp.Parameter(nx + ng)
        # J dz as a sum over J's nonzeros: parameter x (selection of dz), DPP-affine
        rows, cols = (np.asarray(v) for v in J.get_triplet())
        S_row = sp.csc_matrix((np.ones(len(rows)), (rows, np.arange(len(rows)))), shape=(ng, len(rows)))
        S_col = sp.csc_matrix((np.ones(len(cols)), (np.arange(len(cols)), cols)), shape=(len(cols), nx))
        Jdz = S_row @ cp.multiply(self.Jnz, S_col @ self.dz)
        L = np.linalg.cholesky(H.full()).T
        obj = 0.5 * cp.sum_squares(L @ self.dz) + self.q @ self.dz
        self.prob = cp.Problem(cp.Minimize(obj), [self.dz >= self.lo[:nx], self.dz <= self.hi[:nx],
                                                  Jdz >= self.lo[nx:], Jdz <= self.hi[nx:]])
        self.backend = self.options.cvxpy

    def solve(self, q, J, bl, bu, first=None):
        self.q.value, self.Jnz.value = q[0], J[0]
        self.lo.value, self.hi.value = self.clip(bl[0]), self.clip(bu[0])
        try:
            self.prob.solve(solver=self.backend, warm_start=True)
        except Exception as exc:   # noqa: BLE001 - cvxpy raises SolverError on a failed solve
            return QpResult(np.full_like(q, np.nan), False, f"{type(exc).__name__}: {exc}", 0)
        ok = self.prob.status == "optimal" and self.dz.value is not None
        iters = self.prob.solver_stats.num_iters if self.prob.solver_stats else 0
        dz = np.asarray(self.dz.value)[None, :] if ok else np.full_like(q, np.nan)
        return QpResult(dz, ok, self.prob.status, int(iters or 0))


BACKENDS = {b.name: b for b in (Daqp, Conic, Osqp, Qpsolvers, Cvxpy)}
