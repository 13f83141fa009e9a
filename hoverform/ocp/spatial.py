"""Spatial-domain OCP (thesis eq. 3-5) by pseudospectral collocation (Appendix B).

For every craft i over s in [s_i0, s_i0 + H], with N nodes tau in [-1, 1]:

    min  sum_j w_j H/2 [ K_d (d_ij - dref_ij)^2 + K_u (u_ij - uref_ij)^2 + K_U |U'_ij|^2
                         + K_dd (d'_ij - dref'_ij)^2 ]
    s.t. xi_i0 = measured state
         w_ij (2/H) (X_i D^T)_j = q_ij f_time(...)   (multiplied form, hoverform.spatial)
                                  at j = 1..N-1, and at j = 0 too if ``mpc.collocates_initial``
         w_ij >= sdot_min q_ij,  q_ij >= Q_MIN (progress, domain),  |e_ij| <= pi for j >= 1
         tau1 in [tau1_min, tau1_max], |tau2| <= tau2_max

Initial node (``mpc.collocate_initial``): B-8 collocates the dynamics at node 0
as well as fixing xi(s_0) = xi_0. At low progress speed the spatial dynamics
are stiff (du/ds = (du/dt)/s'), so that residual ties the first input to the
polynomial's slope at a point whose state is already fixed, and the plan
under-acts (measured: one craft at u_0 = 0.05 m/s asked for 0.15 m/s gets
tau1 = 0.26 N with it, 0.77 N without). Without it (the default, measured in
the report's transcription study) the N node states carry N - 1 collocation
conditions plus the initial condition, as Radau IIA and Gauss collocation do;
the input at node 0 is then the input polynomial's value at s_0.

Heading bound: near s' = sdot_min one metre of path takes a long time, and
after a hard push the plan could spin the craft in place (measured: e up to
9 rad at the nodes, found by the safety property test). |e| <= pi at the free
nodes rules that out. It is never active in the thesis cases, but IPOPT's
barrier sees every finite bound: its plans move within the solver's tolerance
(first thrust of the thesis configuration 1.0999 -> 1.0979 N).

The last term (beyond the thesis; ``K_dd = 0`` gives eq. 3-5 exactly) weighs the
lateral rate d' = dd/ds against the reference's: it damps the lateral motion,
which the thesis's cost leaves to the horizon alone (with the MVWT craft and a
0.5 m horizon that closed loop is oscillatory), and adds no steady-state bias
since d' = dref' on the reference.

Decision variables per craft: z_i = [xi_j (5), U_j (2)] for j = 0..N-1 (node-major).
Parameters per craft: p_i = [xi0 (5), kappa (N), dref (N), uref (N)] (per-step data).
The cost and constraints separate by craft: the NLP is block-diagonal. It is
built once from one per-craft block, mapped over the craft (SX for small
formations, MX ``map`` for large ones so that building stays linear).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..collocation import Collocation
from ..config import MpcConfig
from ..solvers.base import NLP, Blocks
from ..spatial import N_XI, Q_MIN, residual
from ..vehicle import VehicleParams

NZ = N_XI + 2          # per node: u, v, r, d, e, tau1, tau2
E_INDEX = 4            # the heading error e in a node's state
E_MAX = np.pi          # rad: a plan never turns the craft a full half-turn off the path (spins where s' ~ sdot_min)
MX_ABOVE = 128         # craft count from which the NLP is an MX map (SX solves 3-4x faster)


@dataclass
class SpatialOCP:
    """The built NLP and the layout that packs per-step data into it."""

    nlp: NLP
    n_craft: int
    coll: Collocation
    horizon: float

    @property
    def N(self) -> int:
        return self.coll.n

    def params(self, xi0: np.ndarray, kappa: np.ndarray, dref: np.ndarray, uref: np.ndarray) -> np.ndarray:
        """Parameter vector from per-craft arrays xi0 (n, 5) and (n, N) node data."""
        return np.hstack([xi0, kappa, dref, uref]).ravel()

    def unpack(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """z -> (xi (n, N, 5), U (n, N, 2))."""
        Z = np.asarray(z).reshape(self.n_craft, self.N, NZ)
        return Z[..., :N_XI], Z[..., N_XI:]

    def pack(self, xi: np.ndarray, U: np.ndarray) -> np.ndarray:
        return np.concatenate([xi, U], axis=-1).ravel()


def craft_block(vp: VehicleParams, coll: Collocation, H: float, mpc: MpcConfig) -> ca.Function:
    """Objective and constraints of one craft as a CasADi Function (SX)."""
    N = coll.n
    Z = ca.SX.sym("z", NZ, N)
    P = ca.SX.sym("p", N_XI + 3 * N)
    X, U = Z[:N_XI, :], Z[N_XI:, :]
    xi0 = P[:N_XI]
    kap, dref, uref = (P[N_XI + k * N:N_XI + (k + 1) * N] for k in range(3))
    Dh = ca.DM(coll.derivative_matrix(H))
    dX = ca.mtimes(X, Dh.T)
    dU = ca.mtimes(U, Dh.T) / ca.DM(input_scale(vp, mpc))     # the input-rate term's units: input_scale
    wq = coll.quadrature_weights(H)
    ddref = ca.mtimes(Dh, dref)
    J = 0
    res, prog, qs = [], [], []
    colloc = collocated_nodes(N, mpc.collocates_initial)
    for j in range(N):
        J += wq[j] * (mpc.K_d * (X[3, j] - dref[j]) ** 2 + mpc.K_u * (X[0, j] - uref[j]) ** 2
                      + mpc.K_U * ca.sumsqr(dU[:, j]) + mpc.K_dd * (dX[3, j] - ddref[j]) ** 2)
        r_j, w_j, q_j = residual(X[:, j], dX[:, j], U[:, j], kap[j], vp)
        if j in colloc:
            res.append(r_j)
        prog.append(w_j - mpc.sdot_min * q_j)
        qs.append(q_j)
    g = ca.vertcat(X[:, 0] - xi0, *res, *prog, *qs)
    return ca.Function("craft_block", [ca.vec(Z), P], [J, g], ["z", "p"], ["J", "g"])


REFERENCE_ACTUATORS = (4.5, 0.55)   # tau1 range (N) and tau2_max (N m) of the MVWT craft, for which K_U is tuned


def input_scale(vp: VehicleParams, mpc: MpcConfig) -> np.ndarray:
    """(2, 1) divisors of (tau1, tau2) in the input-rate cost term.

    ``si``: none (K_U weighs dU/ds in N/m and N m/m, as eq. 3-5 reads);
    ``actuator`` (the rule by which the weights follow the craft): each input
    relative to the actuators the weights were tuned on (REFERENCE_ACTUATORS,
    the MVWT's), i.e. K_U is scaled by (4.5 N / tau1 range)^2 and
    (0.55 N m / tau2_max)^2. The MVWT presets get eq. 3-5 exactly; the 58 g
    craft, with 150 times weaker fans, the same relative smoothness.
    """
    if mpc.input_scale == "si":
        return np.ones((2, 1))
    t1, t2 = REFERENCE_ACTUATORS
    return np.array([[(vp.tau1_max - vp.tau1_min) / t1], [vp.tau2_max / t2]])


def collocated_nodes(N: int, initial: bool) -> range:
    """Indices of the nodes where the dynamics are imposed."""
    return range(0 if initial else 1, N)


def block_bounds(vp: VehicleParams, N: int, collocate_initial: bool) -> tuple[np.ndarray, ...]:
    """(lbz, ubz, lbg, ubg) of one craft block."""
    nc = len(collocated_nodes(N, collocate_initial))
    lbz = np.tile(np.r_[[-np.inf] * N_XI, vp.tau1_min, -vp.tau2_max], (N, 1))
    ubz = np.tile(np.r_[[np.inf] * N_XI, vp.tau1_max, vp.tau2_max], (N, 1))
    lbz[1:, E_INDEX], ubz[1:, E_INDEX] = -E_MAX, E_MAX     # node 0 is the measurement
    lbz, ubz = lbz.ravel(), ubz.ravel()
    lbg = np.r_[np.zeros(N_XI + N_XI * nc + N), np.full(N, Q_MIN)]
    ubg = np.r_[np.zeros(N_XI + N_XI * nc), np.full(2 * N, np.inf)]
    return lbz, ubz, lbg, ubg


def build(n_craft: int, vp: VehicleParams, coll: Collocation, mpc: MpcConfig, *, use_mx: bool | None = None) -> SpatialOCP:
    """The block-diagonal NLP of ``n_craft`` craft (members + V_c)."""
    H, N = mpc.horizon, coll.n
    blk = craft_block(vp, coll, H, mpc)
    nz, npar = NZ * N, N_XI + 3 * N
    mx = n_craft >= MX_ABOVE if use_mx is None else use_mx
    Sym = ca.MX if mx else ca.SX
    Zs, Ps = Sym.sym("z", nz, n_craft), Sym.sym("p", npar, n_craft)
    if mx:
        Jv, Gv = blk.map(n_craft, "serial")(Zs, Ps)
    else:
        outs = [blk(Zs[:, i], Ps[:, i]) for i in range(n_craft)]
        Jv = ca.hcat([o[0] for o in outs])
        Gv = ca.hcat([o[1] for o in outs])
    lbz, ubz, lbg, ubg = block_bounds(vp, N, mpc.collocates_initial)
    nlp = NLP(x=ca.vec(Zs), p=ca.vec(Ps), f=ca.sum2(Jv), g=ca.vec(Gv),
              lbx=np.tile(lbz, n_craft), ubx=np.tile(ubz, n_craft),
              lbg=np.tile(lbg, n_craft), ubg=np.tile(ubg, n_craft),
              blocks=Blocks(blk, n_craft, lbz, ubz, lbg, ubg))
    nlp.sizes = sizes(blk, n_craft, N, lbz, ubz, lbg, len(collocated_nodes(N, mpc.collocates_initial)))
    return SpatialOCP(nlp=nlp, n_craft=n_craft, coll=coll, horizon=H)


def sizes(blk: ca.Function, n_craft: int, N: int, lbz, ubz, lbg, n_colloc: int) -> dict:
    """NLP size from the built block (exact: the NLP is n_craft copies of it)."""
    jac = blk.sparsity_jac(0, 1)  # dg/dz of one block
    return {
        "nlp_variables": n_craft * NZ * N,
        "nlp_constraints": n_craft * len(lbg),
        "nlp_nonzeros": n_craft * int(jac.nnz()),
        "nlp_bounds": n_craft * int(np.isfinite(lbz).sum() + np.isfinite(ubz).sum()),
        "n_states": N_XI,
        "n_dynamic_eqs": n_craft * N_XI * n_colloc,
        "n_initial_conditions": n_craft * N_XI,
        "n_path_constraints": n_craft * 2 * N,
    }
