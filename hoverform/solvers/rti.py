"""Real-time iteration (Diehl 2001): one QP per step around the guess; the QP back end is an option.

At the guess z (the shifted previous plan) every block of the NLP
(``NLP.blocks``: the spatial OCP is one block per craft; an NLP without blocks,
like the coupled time-domain OCP, is one block) is linearised by one call of a
compiled C function on all blocks (``codegen.batched``),

    min_dz  1/2 dz' H dz + grad f(z)' dz
    s.t.    lbz - z <= dz <= ubz - z,   lbg - g(z) <= J(z) dz <= ubg - g(z),

with H the cost's Hessian (constant: the cost is a sum of squares of residuals
linear in the variables, the Gauss-Newton choice) + REGULARISATION I, and z + dz
is the plan; its cost is the QP model's, exact for this quadratic cost. The
linearisation gives the QP's data in the back end's form (its bounds too). Where
the back end has a first step (DAQP's equality step), the same call also gives
that step and its cost on every block, so a step whose every block passes the
gate is one compiled call; the cost is one more compiled function for blocks
the back end then solves itself. A back end that solves the whole NLP as one QP
(osqp, qpsolvers, cvxpy) gets the blocks' QPs assembled into one
(block-diagonal H and J). The
first call iterates (``init_iter`` QPs from the cold guess: a plain SQP) so that
the iteration starts on a solution; every later call takes one QP.

Options: :class:`RtiOptions` (the back end ``qp`` and the back ends' own keys).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from .. import codegen
from ..config import check_bool, check_int, check_name
from ..errors import ConfigError
from .base import NLP, Options, SolveResult, Solver, check_mapping
from .qp import BACKENDS, check_conic

REGULARISATION = 1e-8   # on H's diagonal: the cost sees the inputs only through their rates
STEP_TOL = 1e-9         # max |dz| of a first plan that has converged
MAX_DENSE = 600         # variables of one dense block at most


@dataclass(frozen=True)
class RtiOptions(Options):
    """The iteration's options, then each QP back end's own (read by that back end only)."""

    qp: str | None = None         # the QP back end (hoverform.solvers.qp.BACKENDS); None: the plug-in's
    codegen: bool = True          # linearisation, model cost, equality step compiled (cached; else the VM)
    init_iter: int = 30           # QPs of the first (untimed) plan, from the cold guess
    blocks: bool = True           # false: the whole NLP as one QP
    daqp: dict = field(default_factory=dict)         # daqp: DAQP settings, e.g. primal_tol
    equality_step: bool = True    # daqp: all blocks first under their equalities alone, compiled (EqualityStep)
    conic: str = "daqp"           # conic: the CasADi conic plug-in
    qp_options: dict = field(default_factory=dict)   # conic, qpsolvers: that QP solver's own options
    threads: int = 1              # conic: > 1 maps the blocks' QPs over that many threads
    osqp: dict = field(default_factory=dict)         # osqp: OSQP settings
    qpsolvers: str = "clarabel"   # qpsolvers: its solver by name
    cvxpy: str = "CLARABEL"       # cvxpy: its solver by name

    def __post_init__(self):
        if self.qp is not None and self.qp not in BACKENDS:
            raise ConfigError("solver.options.qp", self.qp, f"unknown QP back end; known: {', '.join(BACKENDS)}")
        check_bool("solver.options.codegen", self.codegen)
        check_int("solver.options.init_iter", self.init_iter, lo=1)
        check_bool("solver.options.blocks", self.blocks)
        check_bool("solver.options.equality_step", self.equality_step)
        check_int("solver.options.threads", self.threads, lo=1)
        for key in ("daqp", "qp_options", "osqp"):
            check_mapping(f"solver.options.{key}", getattr(self, key))
        for key in ("qpsolvers", "cvxpy"):
            check_name(f"solver.options.{key}", getattr(self, key))
        check_conic("solver.options.conic", self.conic)


class RealTimeIteration(Solver):
    """Linearise every block once per step and solve one QP each (the back end: ``qp``)."""

    name = "rti_daqp"
    qp_default = "daqp"
    one_qp = True
    Options = RtiOptions
    _prepared: NLP | None = None     # the NLP that ``prepare`` made this iteration's functions for

    def build(self, nlp: NLP) -> None:
        if self._prepared is not nlp:
            self.prepare(nlp)
        (lin, lin_shared), (cost, cost_shared) = self._compiled
        # the linearisation's outputs are used up within its step: one buffer kept for every call
        self.lin = codegen.batched(lin, self.n, lin_shared, self.options.codegen, reuse=True)
        self.cost = codegen.batched(cost, self.n, cost_shared, self.options.codegen)
        self.started = False

    def prepare(self, nlp: NLP) -> None:
        """Everything of :meth:`build` but loading the compiled code: the QP back end set up, the
        linearisation and the model cost made, and their compilers started."""
        self.nlp = nlp
        o = self.options
        self.qp = BACKENDS[o.qp or self.qp_default](o)
        b = nlp.blocks if o.blocks else None
        # a whole-QP back end on an NLP of blocks: the blocks linearised, their QPs assembled into one
        self.assemble = b is not None and not self.qp.per_block
        if b is not None:
            z, p = ca.SX.sym("z", len(b.lbz)), ca.SX.sym("p", b.fn.size1_in(1))
            f, g = b.fn(z, p)
            n, lbz, ubz, lbg, ubg = b.n, b.lbz, b.ubz, b.lbg, b.ubg
        else:
            z, p, f, g = nlp.x, nlp.p, nlp.f, nlp.g
            n, lbz, ubz, lbg, ubg = 1, nlp.lbx, nlp.ubx, nlp.lbg, nlp.ubg
        if self.qp.dense and z.numel() > MAX_DENSE:
            raise ConfigError("solver.name", self.name,
                              f"solves dense QPs per block; this NLP has no blocks and {z.numel()} variables "
                              f"(the time-domain OCP couples the craft): use ipopt, sqp or rti")
        self.n, self.nz, self.np_, self.ng = n, z.numel(), p.numel(), g.numel()
        J = ca.jacobian(g, z)
        self.J_sp = J.sparsity()
        H = ca.Function("H", [z, p], [ca.hessian(f, z)[0]])(np.zeros(self.nz), np.zeros(self.np_))
        H = H + REGULARISATION * ca.DM.eye(self.nz)
        eq = np.asarray(lbg) == np.asarray(ubg)
        if self.assemble:       # [dz of every block; J dz of every block], H and J block-diagonal
            self.qp.setup(ca.diagcat(*[H] * n), ca.diagcat(*[ca.DM(self.J_sp, 1.0)] * n).sparsity(), np.tile(eq, n), 1)
        else:
            self.qp.setup(H, self.J_sp, eq, n)
        # the plan's cost from the QP model, per block: f + grad'dz + 1/2 dz'H dz (H's nonzeros shared)
        f0, grad, dz = ca.SX.sym("f"), ca.SX.sym("grad", self.nz), ca.SX.sym("dz", self.nz)
        Hs = ca.SX.sym("H", H.sparsity())
        model = lambda f0, grad, dz: f0 + ca.dot(grad, dz) + 0.5 * ca.bilin(Hs, dz, dz)     # noqa: E731
        cost = ca.Function("rti_cost", [f0, grad, dz, Hs], [model(f0, grad, dz)])
        # the QP's data in the back end's form, per block: bounds on [dz; J dz] with lo, hi shared;
        # with the back end's first step (DAQP's equality step) and that step's cost, in the same call
        lo, hi = ca.SX.sym("lo", self.nz + self.ng), ca.SX.sym("hi", self.nz + self.ng)
        at, grad = ca.vertcat(z, g), ca.gradient(f, z)
        ins, outs = [z, p, lo, hi], [J, grad, f, lo - at, hi - at]
        self.first = None if self.assemble else self.qp.step
        if self.first is not None:
            consts = [ca.SX.sym(f"c{i}", self.first.function.sparsity_in(4 + i)) for i in range(2)]
            dz, viol = self.first.function(grad, ca.vertcat(*J.nonzeros()), lo - at, hi - at, *consts)
            ins, outs = ins + [*consts, Hs], outs + [dz, viol, model(f, grad, dz)]
        lin = ca.Function("rti_lin", ins, outs, {"cse": True})     # the model's sin and cos once each: 52 -> 14 a block
        self._compiled = [(lin, tuple(range(2, len(ins)))), (cost, (3,))]
        for fn, shared in self._compiled:      # both compilers started at once, each beside the other
            codegen.prepare(fn, n, shared, o.codegen)
        self.H_nz = np.array(H.nonzeros())
        self.consts = (np.r_[lbz, lbg], np.r_[ubz, ubg]) + ((*self.first.consts, self.H_nz) if self.first else ())
        self._prepared = nlp

    def qp_at(self, X: np.ndarray, P: np.ndarray):
        """The blocks' QPs at the guess X (n, nz) and parameters P (n, np): (q, J's nonzeros, bl, bu)
        in the back end's form (bounds on [dz; J dz], unclipped; assembled into one QP for a
        whole-QP back end) and the cost f (n,), per block; arrays of their own (the linearisation
        writes every call into one buffer)."""
        return tuple(np.array(a) for a in self._qp(self.lin(X, P, *self.consts)))

    def _qp(self, lin: list):
        """``qp_at``'s QPs from the linearisation's outputs."""
        J, grad, f, bl, bu = lin[:5]
        if self.assemble:       # one QP: every block's dz, then every block's J dz; J's nonzeros block by block
            nz = self.nz
            bl, bu = (np.r_[b[:, :nz].ravel(), b[:, nz:].ravel()][None, :] for b in (bl, bu))
            return grad.reshape(1, -1), J.reshape(1, -1), bl, bu, f.reshape(self.n)
        return grad, J, bl, bu, f.reshape(self.n)

    def model_cost(self, f, grad, dz) -> float:
        """f(z + dz) from the QP model, summed over the blocks: f + grad'dz + 1/2 dz'H dz (exact for
        a quadratic cost); f per block, grad and dz per block or assembled."""
        n = len(f)
        return float(self.cost(f, grad.reshape(n, -1), dz.reshape(n, -1), self.H_nz)[0].sum())

    def solve(self, p, x0) -> SolveResult:
        """One QP per block; the first call iterates (``init_iter`` QPs) to a solution."""
        t0 = time.perf_counter()
        X = np.asarray(x0, float).reshape(self.n, self.nz)      # never written in place: X + dz is new
        P = np.asarray(p, float).reshape(self.n, self.np_)
        n_iter = 1 if self.started else self.options.init_iter
        cost, iters, limit, res = float("nan"), 0, n_iter > 1, None
        for _ in range(n_iter):
            lin = self.lin(X, P, *self.consts)
            grad, J, bl, bu, f = self._qp(lin)
            first = (lin[5], lin[6][:, 0]) if self.first is not None else None     # (dz, viol) per block
            res = self.qp.solve(grad, J, bl, bu, first)
            iters += res.iterations
            X = X + res.dz.reshape(X.shape)
            if not res.ok or not (res.first or np.all(np.isfinite(res.dz))):    # the first step's: gated finite
                break
            cost = float(lin[7].sum()) if res.first else self.model_cost(f, grad, res.dz)
            if n_iter > 1 and np.max(np.abs(res.dz)) < STEP_TOL:
                limit = False          # the first plan converged
                break
        ok = bool(res.ok and np.isfinite(X).all())
        self.started = self.started or ok
        return SolveResult(x=X.ravel(), f=cost if ok else float("nan"), success=ok, status=res.status,
                           iterations=iters, solve_time=time.perf_counter() - t0, limit=bool(limit or res.limit),
                           finite=ok and math.isfinite(cost))


class RtiConic(RealTimeIteration):
    """``rti``: a CasADi conic plug-in per block, mapped (``conic``: daqp default)."""
    name, qp_default = "rti", "conic"


class RtiOsqp(RealTimeIteration):
    name, qp_default = "rti_osqp", "osqp"


class RtiQpsolvers(RealTimeIteration):
    name, qp_default = "rti_qpsolvers", "qpsolvers"


class RtiCvxpy(RealTimeIteration):
    name, qp_default = "rti_cvxpy", "cvxpy"
