"""OCP transcriptions: sizes from the built NLPs, dynamics held at the solution, solvers agree."""

import casadi as ca
import numpy as np
import pytest

from hoverform.collocation import collocation
from hoverform.config import MpcConfig, RunConfig, SolverConfig, FormationConfig
from hoverform.errors import ConfigError
from hoverform.ocp import spatial as osp
from hoverform.ocp import temporal as otp
from hoverform.run import nlp_sizes
from hoverform.solvers import REGISTRY, make
from hoverform.vehicle import VehicleParams

VP = VehicleParams()


@pytest.mark.parametrize("m", [1, 4, 17])
@pytest.mark.parametrize("n", [3, 5])
@pytest.mark.parametrize("initial", [True, False])
def test_table_3_1_counts_from_the_built_nlps(m, n, initial):
    """5mn/5m (spatial) and 6mn/6m (time: the thesis's 8 states less the 2 formation
    states, kept as a cost term here) variables, dynamic equations, initial conditions;
    with the initial node not collocated, one node fewer of dynamic equations."""
    coll = collocation("lgl", n)
    cfg = MpcConfig(n_points=n, collocate_initial=initial)
    sp = osp.build(m, VP, coll, cfg).nlp
    tm = otp.build(m, VP, coll, cfg, 1.5).nlp
    nc = n if initial else n - 1
    assert sp.nx == m * n * 7 and sp.sizes["n_dynamic_eqs"] == 5 * m * nc
    assert sp.sizes["n_initial_conditions"] == 5 * m
    assert sp.ng == sp.sizes["nlp_constraints"] == m * (5 + 5 * nc + 2 * n)
    assert tm.nx == m * n * 8 and tm.sizes["n_dynamic_eqs"] == 6 * m * nc
    assert tm.ng == m * (6 + 6 * nc)
    jac = ca.Function("j", [sp.x, sp.p], [ca.jacobian(sp.g, sp.x)])
    assert jac.sparsity_out(0).nnz() == sp.sizes["nlp_nonzeros"]


def test_nlp_sizes_without_running():
    s = nlp_sizes(RunConfig(formation=FormationConfig(kind="line", size=3)))
    assert s["n_vehicles"] == 4 and s["nlp_variables"] == 4 * 7 * 7


def _one_craft(n=7, H=0.5, initial=False):
    coll = collocation("lgl", n)
    ocp = osp.build(1, VP, coll, MpcConfig(n_points=n, horizon=H, collocate_initial=initial))
    xi0 = np.array([[0.25, 0.0, 0.0, 0.05, 0.05]])
    p = ocp.params(xi0, np.full((1, n), 0.5), np.zeros((1, n)), np.full((1, n), 0.3))
    xi = np.zeros((1, n, 5)); xi[..., 0] = 0.3
    U = np.zeros((1, n, 2)); U[..., 0] = 1.35
    return ocp, p, ocp.pack(xi, U), coll


@pytest.mark.parametrize("initial", [True, False])
@pytest.mark.parametrize("name", ["ipopt", "sqp"])
def test_solution_satisfies_the_spatial_dynamics(name, initial):
    from hoverform import spatial
    ocp, p, x0, coll = _one_craft(initial=initial)
    solver = make(SolverConfig(name=name))
    solver.build(ocp.nlp)
    res = solver.solve(p, x0)
    assert res.success, res.status
    xi, U = ocp.unpack(res.x)
    dxi = coll.derivative_matrix(0.5) @ xi[0]
    held = [np.allclose(dxi[j], spatial.rates(xi[0, j], U[0, j], 0.5, VP), atol=1e-5) for j in range(coll.n)]
    assert all(held[1:])
    if initial:
        assert held[0]
    assert np.allclose(xi[0, 0], [0.25, 0.0, 0.0, 0.05, 0.05], atol=1e-8)
    assert np.all(U[0, :, 0] >= -1e-8) and np.all(np.abs(U[0, :, 1]) <= VP.tau2_max + 1e-8)


def test_nlp_solvers_agree():
    ocp, p, x0, _ = _one_craft()
    out = {}
    for name in ("ipopt", "sqp", "fatrop"):
        s = make(SolverConfig(name=name, tol=1e-8))
        s.build(ocp.nlp)
        out[name] = s.solve(p, x0)
    assert out["ipopt"].f == pytest.approx(out["sqp"].f, rel=1e-4, abs=1e-9)
    assert np.abs(out["ipopt"].x - out["sqp"].x).max() < 1e-3
    assert out["fatrop"].success and np.abs(out["ipopt"].x - out["fatrop"].x).max() < 1e-3


def test_unknown_solver_and_bad_qp():
    with pytest.raises(ConfigError, match="solver.name"):
        make(SolverConfig(name="snopt"))
    with pytest.raises(ConfigError, match="qpsol"):      # when made, before any build
        make(SolverConfig(name="sqp", options={"qpsol": "nope"}))
    assert {"ipopt", "sqp"} <= set(REGISTRY)


def test_initial_node_residual_makes_a_slow_craft_under_act():
    """The issue's measured lead: one craft at u_0 = 0.05 m/s asked for 0.15 m/s (thesis weights).
    With the B-8 residual at node 0 the first thrust is far weaker and the plan ends far slower."""
    out = {}
    for initial in (True, False):
        coll = collocation("lgl", 5)
        mpc = MpcConfig(n_points=5, K_u=1 / 12, K_U=0.01, K_dd=0.0, collocate_initial=initial, input_scale="si")
        ocp = osp.build(1, VP, coll, mpc)
        xi0 = np.array([[0.05, 0.0, 0.0, 0.0, 0.0]])
        p = ocp.params(xi0, np.zeros((1, 5)), np.zeros((1, 5)), np.full((1, 5), 0.15))
        xi = np.zeros((1, 5, 5)); xi[..., 0] = 0.05
        U = np.zeros((1, 5, 2)); U[..., 0] = 0.2
        s = make(SolverConfig(name="ipopt", tol=1e-9))
        s.build(ocp.nlp)
        r = s.solve(p, ocp.pack(xi, U))
        assert r.success
        xs, Us = ocp.unpack(r.x)
        out[initial] = (Us[0, 0, 0], xs[0, -1, 0])
    (tau_b8, u_b8), (tau_free, u_free) = out[True], out[False]
    assert tau_free > 2 * tau_b8 and u_free > u_b8 + 0.05


def test_plans_keep_the_heading_error_within_a_half_turn():
    """Box bounds |e| <= pi on nodes 1..N-1 (none on node 0, the measurement): near
    s' = sdot_min a plan could otherwise spin the craft in place (measured: e up to 9 rad)."""
    ocp, *_ = _one_craft()
    lb = ocp.nlp.lbx.reshape(-1, osp.NZ)[:, osp.E_INDEX]
    ub = ocp.nlp.ubx.reshape(-1, osp.NZ)[:, osp.E_INDEX]
    assert np.isinf(lb[0]) and np.isinf(ub[0])
    assert np.all(lb[1:] == -np.pi) and np.all(ub[1:] == np.pi)


def test_each_formulation_has_its_measured_initial_node_by_default():
    assert not MpcConfig().collocates_initial                          # space: not collocated
    assert MpcConfig(formulation="time").collocates_initial             # time: collocated
    assert not MpcConfig(formulation="time", nodes="radau").collocates_initial   # no node-0 point
    assert MpcConfig(collocate_initial=True).collocates_initial          # a stated choice wins
    assert not MpcConfig(formulation="time", collocate_initial=False).collocates_initial
