"""The MPC controllers: an OCP + a solver plug-in, built once, one verb ``control``.

``SpatialMPC`` (the thesis's controller) and ``TemporalMPC`` (the time-domain
baseline) turn a measurement into inputs for every craft. Per-step data goes in
as NLP parameters; the initial guess is the previous solution shifted along the
horizon (``warm``) or the same fixed guess every step (``cold``, thesis 4-1-4).

Faults: when a warm-started solve fails, the step is solved once more from the
cold guess (a failed warm point is a bad place to start again: measured after
hard pushes, IPOPT from the failed RTI's point needed 180-1360 iterations, from
the cold guess 25-30, to an equal or lower cost). When the one QP of a real-time
iteration fails (e.g. infeasible after a hard push), that second solve is of the
full NLP (IPOPT, built on first need). A solve that still fails, or returns NaN/inf,
falls back to the shifted previous plan; after ``max_failures`` consecutive
failures the controller brakes (zero thrust, yaw-rate damping). Nothing
non-finite ever reaches the plant. A solve stopped at its iteration or time
limit is ``unconverged``: its point is used when it is feasible, and it is
counted apart from the failures.
"""

from __future__ import annotations

import functools
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from . import codegen
from .collocation import MAX_SHIFT_POINTS
from .config import MpcConfig, SolverConfig
from .ocp.spatial import NZ, SpatialOCP
from .ocp.temporal import TemporalOCP
from .formation import rotate
from .path import Path
from .reference import References
from .solvers import make as make_solver
from .solvers.base import SolveResult, Solver
from .spatial import N_XI
from .vehicle import VehicleParams

SOLVED, FALLBACK, BRAKING = "solved", "fallback", "braking"
CONVERGED, UNCONVERGED, FAILED = "converged", "unconverged", "failed"   # Plan.result


@dataclass
class Plan:
    """Inputs (n, 2) to apply for one sample time and what the solve reported."""

    inputs: np.ndarray
    horizon: Callable[[], np.ndarray]    # makes horizon_xy (for the record, not on the control path)
    ok: bool
    mode: str
    iterations: int
    solve_time: float
    objective: float
    status: str = ""
    timing: dict = field(default_factory=dict)
    result: str = CONVERGED     # converged | unconverged (stopped at a limit) | failed
    rescued: bool = False       # the first solve failed; the second (cold start, or the full NLP for an RTI) solved the step
    stalled: np.ndarray | None = None   # craft lifted to the minimum progress speed (spatial)
    reference: dict | None = None       # (spatial) the tables now, read with the parameters: d_ref and d_exact
                                        # at each craft's measured s ("s"), u_r at its slot, (n,) each

    @functools.cached_property
    def horizon_xy(self) -> np.ndarray:
        """Predicted positions (n, N, 2), inertial, m (the measured ones held where there is no plan)."""
        return self.horizon()


def braking(state: np.ndarray, vp: VehicleParams) -> np.ndarray:
    """Controlled braking: no thrust, torque damping the yaw rate (within bounds)."""
    tau2 = np.clip(-2.0 * vp.Iz * state[:, 5] / 0.2, -vp.tau2_max, vp.tau2_max)
    return np.stack([np.full(len(state), vp.tau1_min), tau2], axis=1)


NUMPY_OPS = (np.minimum, np.maximum, np.sin, np.cos)
SX_OPS = (ca.fmin, ca.fmax, ca.sin, ca.cos)
E_CLIP = 1.2        # rad: the measured heading error the spatial model is given at most


def looked_up(N: int) -> tuple[slice, slice, slice]:
    """The columns of ``SpatialMPC.look_up`` (the N nodes, s now, the slot's N nodes, the slot
    now) that kappa, d_ref and u_r are read at: the nodes; the nodes and now; the slot's."""
    return slice(0, N), slice(0, N + 1), slice(N + 1, 2 * N + 2)


def lifted_surge(u, v, d, e, kappa0, sdot_min: float, ops=NUMPY_OPS):
    """(u_0, e_0, stalled): the node-0 surge speed u (m/s) and heading error e (rad) of a craft
    measured at (u, v, d, e) on a path of curvature kappa0 (1/m). e is clipped to +-E_CLIP; a
    stalled craft (progress s' < 2 sdot_min) has u lifted to give s' = 2 sdot_min, so that the
    spatial model stays defined. In the arithmetic ``ops`` (min, max, sin, cos): NumPy on arrays,
    CasADi on SX (the compiled step data), the same operations in the same order."""
    fmin, fmax, sin, cos = ops
    e = fmin(fmax(e, -E_CLIP), E_CLIP)
    q = fmax(1 - d * kappa0, 0.2)
    floor = (2 * sdot_min * q + v * sin(e)) / cos(e)
    return fmax(u, floor), e, u < floor


class _MPC:
    """Warm start, fallback and timing shared by both formulations."""

    def __init__(self, ocp, solver: Solver, mpc: MpcConfig, vp: VehicleParams, max_failures: int,
                 n_craft: int | None = None):
        self.ocp, self.solver, self.mpc, self.vp = ocp, solver, mpc, vp
        self.n_craft = n_craft or ocp.n_craft
        self.max_failures = max_failures
        self.time_cap = solver.cfg.time_cap
        self.failures = 0
        self.u_lo, self.u_hi = np.array([vp.tau1_min, -vp.tau2_max]), np.array([vp.tau1_max, vp.tau2_max])   # (2,) input box
        self.prev = None            # (t0 or s0 per craft, the plan (n, N, per node: states, inputs))
        self.rescue = None          # full-NLP solver of the same OCP, for a failed RTI step
        fn = self._compiled_warm(ocp, solver, mpc)
        if fn is not None:
            codegen.prepare(fn, self.n_craft)
        solver.build(ocp.nlp)
        self.warm = codegen.batched(fn, self.n_craft, reuse=True) if fn is not None else None   # used up in its step

    @classmethod
    def prepare(cls, ocp, solver: Solver, mpc: MpcConfig, n_craft: int) -> None:
        """Start compiling, in the background, what a controller of ``ocp`` with ``solver`` waits
        for when it is made (the solver's code, then the warm start's): made later in the same
        process, with the same solver, it finds them compiling or compiled."""
        solver.prepare(ocp.nlp)
        fn = cls._compiled_warm(ocp, solver, mpc)
        if fn is not None:
            codegen.prepare(fn, n_craft)

    @classmethod
    def _compiled_warm(cls, ocp, solver: Solver, mpc: MpcConfig) -> ca.Function | None:
        """The warm start compiled on all craft (beside the solver's own functions), where the
        solver compiles those (the real-time iterations' ``codegen``) and N is small; else None."""
        fast = getattr(solver.options, "codegen", False) and ocp.N <= MAX_SHIFT_POINTS
        return cls.warm_function(ocp, mpc) if fast else None

    @staticmethod
    def warm_function(ocp, mpc: MpcConfig) -> ca.Function:
        """SX function of one craft that the controller runs compiled on all craft at once: here
        the warm start's interpolation (tau_new (N,), the previous plan (per node, N)) -> the plan
        at tau_new (``Collocation.interpolation_function``)."""
        N = ocp.N
        return ocp.coll.interpolation_function(ocp.nlp.x.numel() // (ocp.n_craft * N))

    def _finish(self, res, t_params, node_pos, fallback, state) -> Plan:
        t1 = time.perf_counter()
        if self.time_cap is not None and res.solve_time > self.time_cap:
            res.success, res.status = False, f"time cap {self.time_cap} s exceeded ({res.status})"
        ok = res.success and res.finite
        result = UNCONVERGED if res.limit else CONVERGED if ok else FAILED
        if ok:
            Z = np.asarray(res.x).reshape(self.n_craft, self.ocp.N, -1)
            xs, Us = self.unpack(Z)
            self.prev = (node_pos[:, 0].copy(), Z)
            self.failures = 0
            mode, inputs = SOLVED, Us[:, 0, :]        # finite (res.finite); _clip makes a new array
        else:
            self.failures += 1
            if fallback is not None and self.failures <= self.max_failures:
                xs, Us = self.unpack(fallback)
                mode, inputs = FALLBACK, Us[:, 0, :].copy()
            else:
                xs, Us = None, None
                mode, inputs = BRAKING, braking(state, self.vp)
        inputs = self._clip(inputs, finite=ok)
        # made when drawn, later: of the solved plan (never written) or a copy of the fallback (of a kept buffer)
        hxy = (functools.partial(self.horizon_xy, node_pos, xs if ok else xs.copy()) if xs is not None
               else functools.partial(np.repeat, state[:, None, :2].copy(), self.ocp.N, 1))
        t2 = time.perf_counter()
        return Plan(inputs=inputs, horizon=hxy, ok=ok, mode=mode, iterations=res.iterations,
                    solve_time=res.solve_time, objective=res.f if math.isfinite(res.f) else float("nan"),
                    status=res.status, result=result, rescued=res.rescued,
                    timing={"t_params": t_params, "t_solve": res.solve_time, "t_extract": t2 - t1})

    def _solve(self, p: np.ndarray, x0: np.ndarray, cold: Callable[[], np.ndarray] | None = None) -> SolveResult:
        """One solve (or one per block). A failure is solved once more from ``cold()`` (None: ``x0``
        is the cold guess already), as the full NLP when the solver is a real-time iteration.
        The cold guess is only made when it is needed, off the hot path."""
        res = self._solve_once(self.solver, p, x0)
        if res.success and res.finite:
            return res
        again = None
        if self.solver.one_qp:
            if self.rescue is None:
                self.rescue = make_solver(SolverConfig(name="ipopt", max_iter=self.solver.cfg.max_iter))
                self.rescue.build(self.ocp.nlp)
            again, what = self._solve_once(self.rescue, p, x0 if cold is None else cold()), "full NLP"
        elif cold is not None:
            again, what = self._solve_once(self.solver, p, cold()), "cold start"
        if again is None:
            return res
        again.solve_time += res.solve_time
        again.iterations += res.iterations
        again.status = f"{res.status}; {what}: {again.status}"
        again.rescued = again.success and again.finite
        return again

    def _solve_once(self, solver: Solver, p: np.ndarray, x0: np.ndarray) -> SolveResult:
        """One solve of the whole NLP, or (decomposed) one solve per craft block, merged."""
        k = self.n_craft // self.ocp.n_craft
        if k == 1:
            return solver.solve(p, x0)
        parts = [solver.solve(pi, xi) for pi, xi in zip(np.split(p, k), np.split(x0, k))]
        return SolveResult(x=np.concatenate([r.x for r in parts]), f=sum(r.f for r in parts),
                           success=all(r.success for r in parts),
                           status=next((r.status for r in parts if not r.success), parts[0].status),
                           iterations=max(r.iterations for r in parts),
                           solve_time=sum(r.solve_time for r in parts), limit=any(r.limit for r in parts))

    def unpack(self, z: np.ndarray):
        n, N = self.n_craft, self.ocp.N
        Z = np.asarray(z).reshape(n, N, -1)
        return Z[..., :-2], Z[..., -2:]

    def _clip(self, U: np.ndarray, finite: bool = False) -> np.ndarray:
        """U (n, 2) within the input bounds, as a new array; non-finite entries as 0 unless ``finite``."""
        if not finite:
            U = np.where(np.isfinite(U), U, 0.0)
        return np.minimum(np.maximum(U, self.u_lo), self.u_hi)    # each column clipped: np.clip's min(max(.))

    def _shifted(self, node_pos: np.ndarray, span: float, interpolate=None):
        """Previous solution re-evaluated on the new nodes (held beyond its end): (states, inputs);
        by ``interpolate`` (the compiled interpolation function) where given, else by
        ``interpolation_matrix``."""
        if self.prev is None:
            return None
        p0, Z = self.prev
        tau_new = np.minimum(np.maximum(2.0 * (node_pos - p0[:, None]) / span - 1.0, -1.0), 1.0)   # np.clip's min(max(.))
        if interpolate is not None and np.isfinite(tau_new).all():
            Z = interpolate(tau_new, Z)[0].reshape(Z.shape)
        else:       # interpolation_matrix also names a non-finite tau_new
            N = self.ocp.N
            Z = self.ocp.coll.interpolation_matrix(tau_new.ravel()).reshape(-1, N, N) @ Z    # (n, N, N) @ (n, N, nz)
        return self.unpack(Z)


class SpatialMPC(_MPC):
    """The thesis's path-length MPC over all craft (members + V_c)."""

    def __init__(self, ocp: SpatialOCP, solver: Solver, refs: References, path: Path, mpc: MpcConfig,
                 vp: VehicleParams, max_failures: int = 3, n_craft: int | None = None):
        super().__init__(ocp, solver, mpc, vp, max_failures, n_craft)
        self.refs, self.path = refs, path
        self.s_max = path.length
        self.node_gaps = (ocp.coll.tau + 1.0) * mpc.horizon / 2.0      # the nodes' arc lengths ahead of the craft (m)
        self._no_plan = np.zeros((self.n_craft, NZ * ocp.N))     # step_data's plan before the first

    @staticmethod
    def warm_function(ocp, mpc: MpcConfig) -> ca.Function:
        """SX function of one craft that ``step_data`` runs compiled on all craft at once:
        (measured state (6,), path coordinates s, d, e (3,), the look-up's columns (``look_up``,
        2 N + 2) and their fractions, speed factor, the previous plan's s_0 and plan (NZ, N), and
        kappa, d_ref and u_r at the nodes either side of the columns each is read at (``looked_up``;
        ``References.brackets``: lo, then hi)) -> (NLP parameters (N_XI + 3 N,), warm guess
        (NZ N,), stalled, d_ref now and u_r at the slot now): the arithmetic of ``step_data``'s
        NumPy path, the same operations in the same order."""
        N, H, M = ocp.N, mpc.horizon, 2 * ocp.N + 2
        state, coords, factor, p0 = ca.SX.sym("state", 6), ca.SX.sym("coords", 3), ca.SX.sym("factor"), ca.SX.sym("p0")
        cols, f = ca.SX.sym("cols", M), ca.SX.sym("f", M)
        kb, db, ub = (ca.SX.sym(k, len(range(M)[at]), 2) for k, at in zip(("kappa", "d_ref", "u_r"), looked_up(N)))
        plan = ca.SX.sym("plan", NZ, N)

        def lerp(b, at):         # References.interpolate's: b's columns lo, hi at the columns ``at``
            return ca.vertcat(*[b[i, 0] * (1.0 - f[j]) + b[i, 1] * f[j] for i, j in enumerate(range(M)[at])])

        kap, dref, ur = (lerp(b, at) for b, at in zip((kb, db, ub), looked_up(N)))
        u0, e, stalled = lifted_surge(state[3], state[4], coords[1], coords[2], kap[0], mpc.sdot_min, SX_OPS)
        xi0 = ca.vertcat(u0, state[4], state[5], coords[1], e)
        tau = ca.fmin(ca.fmax(2.0 * (cols[:N] - p0) / H - 1.0, -1.0), 1.0)      # as _shifted
        shifted = ocp.coll.interpolation_function(NZ)(tau, plan)
        guess = ca.horzcat(ca.vertcat(xi0, shifted[N_XI:, 0]), shifted[:, 1:])
        return ca.Function("spatial_step_data", [state, coords, cols, f, factor, p0, plan, kb, db, ub],
                           [ca.vertcat(xi0, kap, dref[:N], ur[:N] * factor), ca.vec(guess), stalled,
                            ca.vertcat(dref[N], ur[N])])

    def initial_xi(self, state: np.ndarray, coords: np.ndarray, kappa0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Measured xi = (u, v, r, d, e) (n, 5), u and e as ``lifted_surge`` gives them, and
        whether each craft was lifted (stalled, flagged in the result)."""
        xi = np.empty((len(state), 5))
        xi[:, 1:3], xi[:, 3] = state[:, 4:6], coords[:, 1]                   # v, r, d
        xi[:, 0], xi[:, 4], stalled = lifted_surge(state[:, 3], state[:, 4], coords[:, 1], coords[:, 2], kappa0,
                                                   self.mpc.sdot_min)
        return xi, stalled

    def step_data(self, state, coords, w, cols, factor) -> tuple[np.ndarray, np.ndarray | None, np.ndarray, np.ndarray]:
        """(NLP parameters (n, N_XI + 3 N), the warm guess: the previous plan shifted to the nodes
        with node 0 the measurement (n, N NZ, packed) or None, stalled (n,), d_ref now and u_r at
        the slot now (n, 2)) from the measured state (n, 6), path coordinates (n, 3), the look-up ``w`` of
        ``control``'s columns ``cols`` (n, 2 N + 2) and the speed factors (n,): in one compiled
        call where the controller has it (``warm``), else in NumPy (which names non-finite nodes)."""
        refs, N = self.refs, self.ocp.N
        if self.warm is not None and np.isfinite(cols).all():
            p0, before = self.prev if self.prev is not None else (cols[:, 0], self._no_plan)
            k, f = w
            P, guess, stalled, now = self.warm(state, coords, cols, f, factor, p0, before,
                                               *refs.brackets(k, "kappa", "d_ref", "u_r", cols=looked_up(N)))
            return P, (guess if self.prev is not None else None), stalled[:, 0] != 0.0, now.copy()
        kap, dref, ur = (refs.interpolate(name, w, at) for name, at in zip(("kappa", "d_ref", "u_r"), looked_up(N)))
        xi0, stalled = self.initial_xi(state, coords, kap[:, 0])
        P = self.ocp.params(xi0, kap, dref[:, :N], ur[:, :N] * factor[:, None]).reshape(len(state), -1)
        shifted = self._shifted(cols[:, :N], self.mpc.horizon)
        if shifted is not None:
            shifted[0][:, 0, :] = xi0
        guess = self.ocp.pack(*shifted).reshape(len(state), -1) if shifted is not None else None
        return P, guess, stalled, np.stack([dref[:, N], ur[:, N]], axis=1)

    def control(self, t: float, state: np.ndarray, coords: np.ndarray, factor: np.ndarray) -> Plan:
        t_start = time.perf_counter()
        refs, N = self.refs, self.ocp.N
        cols, w = self.look_up(coords)
        P, guess, self.stalled, now = self.step_data(state, coords, w, cols, factor)
        d_exact = now[:, 0] if refs.d_ref is refs.d_exact else refs.interpolate("d_exact", w, slice(N, N + 1))[:, 0]
        reference = {"s": coords[:, 0], "d_ref": now[:, 0], "u_r": now[:, 1], "d_exact": d_exact}
        warm = self.mpc.warm_start and guess is not None
        cold = lambda: self.cold_guess(P[:, :N_XI], P[:, N_XI + 2 * N:])      # noqa: E731 (xi0, uref)
        x0 = guess.ravel() if warm else cold()
        t_params = time.perf_counter() - t_start
        res = self._solve(P.ravel(), x0, cold if warm else None)
        plan = self._finish(res, t_params, cols[:, :N], guess, state)
        plan.stalled, plan.reference = self.stalled.copy(), reference
        return plan

    def look_up(self, coords: np.ndarray) -> tuple[np.ndarray, tuple]:
        """(columns (n, 2 N + 2), their ``References.weights``): one look-up of the tables for the
        step, by columns: the nodes' arc lengths and the craft's s now (kappa, d_ref), its slot's
        nodes and the slot now (u_r: speeds are read along each slot's own horizon, ``slot_s_at``);
        the values now are the record's (``Plan.reference``). coords: path coordinates (n, 3)."""
        s_now, slot = coords[:, :1], self.refs.slot_s_at(coords[0, 0])[:, None]
        s_nodes = np.minimum(s_now + self.node_gaps, self.s_max)
        cols = np.concatenate([s_nodes, s_now, slot + (s_nodes - s_now), slot], axis=1)
        return cols, self.refs.weights(cols)

    def cold_guess(self, xi0: np.ndarray, uref: np.ndarray) -> np.ndarray:
        """The same fixed guess every step: cruise on the reference (u_ref, on the path)."""
        n, N = uref.shape
        xi = np.zeros((n, N, 5))
        xi[..., 0] = self.refs.cfg.u_ref
        U = np.zeros((n, N, 2))
        U[..., 0] = self.vp.du * self.refs.cfg.u_ref
        return self.ocp.pack(xi, U)

    def horizon_xy(self, s_nodes, xs):
        return self.path.to_world(s_nodes, xs[..., 3])


class TimeReference:
    """The formation's reference in time: V_c runs its speed profile from rest."""

    def __init__(self, refs: References, dt: float = 0.01):
        prof, path = refs.profile, refs.path
        t, sig = [0.0], [prof.s_start]
        while sig[-1] < path.length - 1e-9 and len(t) < 10_000_000:
            u = float(prof.speed(sig[-1]))
            sig.append(min(sig[-1] + u * dt, path.length))   # explicit Euler on a fine grid
            t.append(t[-1] + dt)
        self.t, self.sigma = np.array(t), np.array(sig)
        psi = path.heading(self.sigma)
        base = path.position(self.sigma)
        self.rel = rotate(refs.offsets[:, None, :], psi[None, :])             # (n, M, 2)
        self.pos = base[None] + self.rel
        s_k = np.stack([np.interp(self.sigma, refs.sigma, sk) for sk in refs.s_of_sigma])
        self.u = refs.u_r_at(s_k)

    def at(self, t_nodes: np.ndarray):
        """(pos (n, N, 2), rel (n, N, 2), u (n, N)) at times t_nodes (N,)."""
        i = np.clip(np.searchsorted(self.t, t_nodes), 0, len(self.t) - 1)
        return self.pos[:, i], self.rel[:, i], self.u[:, i]


class TemporalMPC(_MPC):
    """The time-domain trajectory-tracking baseline (no velocity updater: time is the reference)."""

    def __init__(self, ocp: TemporalOCP, solver: Solver, refs: References, mpc: MpcConfig,
                 vp: VehicleParams, max_failures: int = 3):
        super().__init__(ocp, solver, mpc, vp, max_failures)
        self.ref = TimeReference(refs)
        self.stalled = np.zeros(self.n_craft, bool)

    def control(self, t: float, state: np.ndarray, coords: np.ndarray, factor: np.ndarray) -> Plan:
        t_start = time.perf_counter()
        T, coll = self.ocp.horizon, self.ocp.coll
        t_nodes = t + (coll.tau + 1.0) * T / 2.0
        pos, rel, u = self.ref.at(t_nodes)
        x0 = state
        p = self.ocp.params(x0, pos[..., 0], pos[..., 1], u, rel[..., 0], rel[..., 1])
        n = self.n_craft
        tn = np.broadcast_to(t_nodes, (n, coll.n))
        shifted = self._shifted(tn, T, self.warm)
        if shifted is not None:
            shifted[0][:, 0, :] = x0
        fallback = self.ocp.pack(*shifted) if shifted is not None else None      # the warm guess, packed
        warm = self.mpc.warm_start and fallback is not None
        guess = fallback if warm else self.cold_guess(x0, u)
        t_params = time.perf_counter() - t_start
        res = self._solve(p, guess, (lambda: self.cold_guess(x0, u)) if warm else None)
        plan = self._finish(res, t_params, tn, fallback, state)
        plan.stalled = self.stalled.copy()
        return plan

    def cold_guess(self, x0: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Hold the measured state over the horizon, thrust for the reference speed u (n, N)."""
        xs = np.repeat(x0[:, None, :], self.ocp.N, axis=1)
        Us = np.zeros((self.n_craft, self.ocp.N, 2))
        Us[..., 0] = self.vp.du * u
        return self.ocp.pack(xs, Us)

    def horizon_xy(self, t_nodes, xs):
        return xs[..., :2]
