"""Time-domain baseline OCP (thesis 3-6-2, spec 6): trajectory tracking in time.

Per craft: state (x, y, psi, u, v, r) over t in [t0, t0 + T], T comparable to
the spatial look-ahead (H / u_ref by default), N collocation nodes, tracking the
time-parametrised reference p_ref(t) of the formation, plus the formation term
that couples each member to V_c (craft 0):

    min sum_j w_j T/2 [ K_p |p_ij - pref_ij|^2 + K_u (u_ij - uref_ij)^2 + K_U |dU/dt|^2
                        + K_p |(p_ij - p_0j) - rel_ij|^2  (members only) ]
    s.t. (2/T) X D^T = f_time(X, U) at nodes 1..N-1 (and 0 if ``mpc.collocates_initial``,
         the default in time: left free, node 0's input is only smoothed),
         x_i(t0) = measured, input bounds.

Variables per craft z_i = [x_j (6), U_j (2)] node-major; parameters
p_i = [x0 (6), xref (N), yref (N), uref (N), relx (N), rely (N)].
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..collocation import Collocation
from ..config import MpcConfig
from ..solvers.base import NLP
from ..vehicle import N_STATES, VehicleParams, rates_ca
from .spatial import input_scale

NZ = N_STATES + 2
MX_ABOVE = 128


@dataclass
class TemporalOCP:
    nlp: NLP
    n_craft: int
    coll: Collocation
    horizon: float  # s

    @property
    def N(self) -> int:
        return self.coll.n

    def params(self, x0, xref, yref, uref, relx, rely) -> np.ndarray:
        return np.hstack([x0, xref, yref, uref, relx, rely]).ravel()

    def unpack(self, z):
        Z = np.asarray(z).reshape(self.n_craft, self.N, NZ)
        return Z[..., :N_STATES], Z[..., N_STATES:]

    def pack(self, x, U):
        return np.concatenate([x, U], axis=-1).ravel()


def craft_block(vp: VehicleParams, coll: Collocation, T: float, mpc: MpcConfig) -> ca.Function:
    """(z_i, p_i, z_0, member) -> (J_i, g_i); member in {0, 1} switches the formation term."""
    N = coll.n
    Z, Z0 = ca.SX.sym("z", NZ, N), ca.SX.sym("z0", NZ, N)
    P = ca.SX.sym("p", N_STATES + 5 * N)
    member = ca.SX.sym("member")
    X, U = Z[:N_STATES, :], Z[N_STATES:, :]
    x0 = P[:N_STATES]
    xref, yref, uref, relx, rely = (P[N_STATES + k * N:N_STATES + (k + 1) * N] for k in range(5))
    Dh = ca.DM(coll.derivative_matrix(T))
    dX, dU = ca.mtimes(X, Dh.T), ca.mtimes(U, Dh.T) / ca.DM(input_scale(vp, mpc))
    wq = coll.quadrature_weights(T)
    J, dyn = 0, []
    for j in range(N):
        ex, ey = X[0, j] - xref[j], X[1, j] - yref[j]
        fx = X[0, j] - Z0[0, j] - relx[j]
        fy = X[1, j] - Z0[1, j] - rely[j]
        J += wq[j] * (mpc.K_p * (ex ** 2 + ey ** 2) + mpc.K_u * (X[3, j] - uref[j]) ** 2
                      + mpc.K_U * ca.sumsqr(dU[:, j]) + member * mpc.K_p * (fx ** 2 + fy ** 2))
        if j > 0 or mpc.collocates_initial:
            dyn.append(dX[:, j] - rates_ca(X[:, j], U[:, j], vp))
    g = ca.vertcat(X[:, 0] - x0, *dyn)
    return ca.Function("craft_block_t", [ca.vec(Z), P, ca.vec(Z0), member], [J, g])


def build(n_craft: int, vp: VehicleParams, coll: Collocation, mpc: MpcConfig, T: float,
          *, use_mx: bool | None = None) -> TemporalOCP:
    N = coll.n
    blk = craft_block(vp, coll, T, mpc)
    nz, npar = NZ * N, N_STATES + 5 * N
    mx = n_craft >= MX_ABOVE if use_mx is None else use_mx
    Sym = ca.MX if mx else ca.SX
    Zs, Ps = Sym.sym("z", nz, n_craft), Sym.sym("p", npar, n_craft)
    member = np.r_[0.0, np.ones(n_craft - 1)]
    if mx:
        Jv, Gv = blk.map(n_craft, "serial")(Zs, Ps, ca.repmat(Zs[:, 0], 1, n_craft), ca.DM(member).T)
    else:
        outs = [blk(Zs[:, i], Ps[:, i], Zs[:, 0], member[i]) for i in range(n_craft)]
        Jv, Gv = ca.hcat([o[0] for o in outs]), ca.hcat([o[1] for o in outs])
    lbz = np.tile(np.r_[[-np.inf] * N_STATES, vp.tau1_min, -vp.tau2_max], N)
    ubz = np.tile(np.r_[[np.inf] * N_STATES, vp.tau1_max, vp.tau2_max], N)
    n_colloc = N if mpc.collocates_initial else N - 1
    ng = N_STATES * (n_colloc + 1)
    nlp = NLP(x=ca.vec(Zs), p=ca.vec(Ps), f=ca.sum2(Jv), g=ca.vec(Gv),
              lbx=np.tile(lbz, n_craft), ubx=np.tile(ubz, n_craft),
              lbg=np.zeros(ng * n_craft), ubg=np.zeros(ng * n_craft))
    jac = blk.sparsity_jac(0, 1)
    nlp.sizes = {
        "nlp_variables": n_craft * nz,
        "nlp_constraints": n_craft * ng,
        "nlp_nonzeros": n_craft * int(jac.nnz()),
        "nlp_bounds": n_craft * int(np.isfinite(lbz).sum() + np.isfinite(ubz).sum()),
        "n_states": N_STATES,
        "n_dynamic_eqs": n_craft * N_STATES * n_colloc,
        "n_initial_conditions": n_craft * N_STATES,
        "n_path_constraints": 0,
    }
    return TemporalOCP(nlp=nlp, n_craft=n_craft, coll=coll, horizon=T)
