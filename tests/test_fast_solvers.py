"""The real-time-iteration plug-ins and code generation: same answers as the NLP solvers."""

import casadi as ca
import numpy as np
import pytest

import hoverform
from hoverform import codegen
from hoverform.collocation import collocation
from hoverform.config import MpcConfig, RunConfig, SolverConfig
from hoverform.ocp import spatial as osp
from hoverform.ocp import temporal as otp
from hoverform.solvers import REGISTRY, make
from hoverform.vehicle import VehicleParams

VP = VehicleParams()
RTI = ["rti_daqp", "rti", "rti_osqp", "rti_qpsolvers", "rti_cvxpy"]
# QP accuracy for the comparison with IPOPT (the run defaults of ADMM are looser)
TIGHT = {"rti_osqp": {"osqp": {"eps_abs": 1e-8, "eps_rel": 1e-8, "max_iter": 200000, "polishing": True}}}


def _problem(n_craft=2, N=5):
    coll = collocation("lgl", N)
    ocp = osp.build(n_craft, VP, coll, MpcConfig(n_points=N))
    xi0 = np.tile([0.25, 0.0, 0.0, 0.04, 0.03], (n_craft, 1))
    xi0[1:, 3] = -0.02
    p = ocp.params(xi0, np.full((n_craft, N), 0.5), np.zeros((n_craft, N)), np.full((n_craft, N), 0.3))
    xi = np.zeros((n_craft, N, 5)); xi[..., 0] = 0.3
    U = np.zeros((n_craft, N, 2)); U[..., 0] = 1.35
    return ocp, p, ocp.pack(xi, U)


@pytest.fixture(scope="module")
def converged():
    ocp, p, x0 = _problem()
    s = make(SolverConfig(name="ipopt", tol=1e-10))
    s.build(ocp.nlp)
    return ocp, p, x0, s.solve(p, x0)


@pytest.mark.parametrize("name", RTI)
def test_rti_first_call_converges_to_the_nlp_solution(name, converged):
    """The first RTI call iterates QPs from the cold guess: it must land on IPOPT's optimum."""
    ocp, p, x0, ref = converged
    s = make(SolverConfig(name=name, options=TIGHT.get(name, {})))
    s.build(ocp.nlp)
    r = s.solve(p, x0)
    assert r.success, r.status
    assert np.abs(r.x - ref.x).max() < 1e-3
    assert r.f == pytest.approx(ref.f, rel=1e-3, abs=1e-8)


@pytest.mark.parametrize("qp", ["daqp", "conic", "osqp", "qpsolvers", "cvxpy"])
def test_every_qp_back_end_is_an_option_of_the_one_iteration(qp, converged):
    """solver=rti_daqp with another ``qp``: the same first plan, whichever back end solves it."""
    ocp, p, x0, ref = converged
    s = make(SolverConfig(name="rti_daqp", options={"qp": qp, **TIGHT.get(f"rti_{qp}", {})}))
    s.build(ocp.nlp)
    r = s.solve(p, x0)
    assert r.success, r.status
    assert np.abs(r.x - ref.x).max() < 1e-3


@pytest.mark.parametrize("qp", ["osqp", "qpsolvers", "cvxpy"])
def test_a_whole_qp_assembled_from_the_blocks_is_the_whole_nlps_qp(qp):
    """The whole-QP back ends get the blocks' linearisations assembled into one QP: the very
    QP of the whole NLP (blocks=false linearises the whole NLP in one function)."""
    ocp, p, x0 = _problem(n_craft=3)
    qps, plans = [], []
    for blocks in (True, False):
        s = make(SolverConfig(name=f"rti_{qp}", options={"blocks": blocks, "codegen": False}))
        s.build(ocp.nlp)
        assert s.assemble == blocks and s.n == (3 if blocks else 1)
        X, P = x0.reshape(s.n, -1), np.asarray(p, float).reshape(s.n, -1)
        qps.append(s.qp_at(X, P))
        plans.append(s.solve(p, x0))
    (q1, J1, bl1, bu1, f1), (q0, J0, bl0, bu0, f0) = qps
    for a, b in ((q1, q0), (J1, J0), (bl1, bl0), (bu1, bu0)):
        assert a.shape == b.shape
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-12)
    assert f1.sum() == pytest.approx(f0.sum(), rel=1e-12)
    assert plans[0].success and plans[1].success
    np.testing.assert_allclose(plans[0].x, plans[1].x, rtol=0, atol=1e-9)
    assert plans[0].f == pytest.approx(plans[1].f, rel=1e-9)


def _daqp_qps(equality_step: bool, n_craft=3):
    """An rti_daqp on the test problem and its QPs at the cold guess, clipped as its back end sees them."""
    ocp, p, x0 = _problem(n_craft=n_craft)
    s = make(SolverConfig(name="rti_daqp", options={"equality_step": equality_step, "codegen": False}))
    s.build(ocp.nlp)
    q, J, bl, bu, _ = s.qp_at(x0.reshape(s.n, -1), np.asarray(p, float).reshape(s.n, -1))
    return s, q, np.array(J), s.qp.clip(bl), s.qp.clip(bu)


def test_the_equality_step_is_daqps_solution_where_no_inequality_binds():
    """Where the minimiser under the equalities alone meets every bound and inequality, it is the
    QP's solution: DAQP's, to its tolerance. Where a bound binds, that block goes to DAQP."""
    s, q, J, bl, bu = _daqp_qps(True)
    nz, Jd = s.nz, s.qp.dense_J(J)
    assert s.qp.step.fix_cols.tolist() == list(range(osp.N_XI))      # the initial state: eliminated, not solved for
    dz, solved = s.qp.equality_step(q, J, bl, bu)
    ref = [s.qp.daqp.solve(s.qp.H, q[i], Jd[i], bu[i], bl[i], s.qp.sense)[0] for i in range(s.n)]
    assert solved.all()
    np.testing.assert_allclose(dz, ref, rtol=0, atol=1e-8)
    eq = s.qp.sense[nz:] == 5
    np.testing.assert_allclose(np.einsum("nij,nj->ni", Jd[:, eq], dz), bl[:, nz:][:, eq], rtol=0, atol=1e-8)
    # block 1's first thrust capped below its free optimum: that bound binds there only
    tau1 = osp.N_XI
    bu[1, tau1] = dz[1, tau1] - 0.05
    dz2, solved2 = s.qp.equality_step(q, J, bl, bu)
    assert solved2.tolist() == [True, False, True]
    res = s.qp.solve(q, J, bl, bu)
    ref1 = s.qp.daqp.solve(s.qp.H, q[1], Jd[1], bu[1], bl[1], s.qp.sense)[0]
    assert res.ok and res.dz[1, tau1] == pytest.approx(bu[1, tau1], abs=1e-9)
    np.testing.assert_allclose(res.dz[1], ref1, rtol=0, atol=1e-12)
    np.testing.assert_allclose(res.dz[[0, 2]], dz[[0, 2]], rtol=0, atol=0)
    s.qp.tol = 1e-15                     # the equalities' residual (~1e-9) now fails the gate: DAQP everywhere
    assert not s.qp.equality_step(q, J, bl, bu)[1].any()
    np.testing.assert_allclose(s.qp.solve(q, J, bl, bu).dz, [ref[0], ref1, ref[2]], rtol=0, atol=1e-12)


def test_with_and_without_the_equality_step_the_same_plans():
    """A closed loop of the thesis case: the same figures with the step as with DAQP alone."""
    runs = [hoverform.run(RunConfig(solver=SolverConfig(name="rti_daqp", options={"equality_step": e}), max_steps=60))
            for e in (True, False)]
    a, b = (r.steps for r in runs)
    assert runs[0].summary["status"] == runs[1].summary["status"]
    for c in ("x", "y", "tau1", "tau2", "formation_err"):
        np.testing.assert_allclose(a[c], b[c], rtol=0, atol=1e-6, err_msg=c)
    assert runs[0].summary["formation_err_max_m"] == pytest.approx(runs[1].summary["formation_err_max_m"], abs=1e-8)


def test_an_unknown_qp_back_end_is_a_one_line_config_error_before_any_build():
    from hoverform.errors import ConfigError

    with pytest.raises(ConfigError, match=r"solver.options.qp.*gurobi.*known: daqp, conic") as e:
        make(SolverConfig(name="rti_daqp", options={"qp": "gurobi"}))
    assert "\n" not in str(e.value)


@pytest.mark.parametrize("name", sorted(REGISTRY))
def test_a_misspelled_option_of_every_plug_in_is_a_config_error_naming_it(name):
    """Each plug-in declares its options (a dataclass); a key it does not declare is refused
    when the plug-in is made (hoverform.validate makes it: before any run), not ignored."""
    from hoverform.errors import ConfigError

    try:
        make(SolverConfig(name=name))
    except ConfigError:
        pytest.skip(f"{name} is not installed here")
    with pytest.raises(ConfigError, match=r"solver.options.init_itr.*unknown option of the .* solver") as e:
        make(SolverConfig(name=name, options={"init_itr": 5}))
    assert "\n" not in str(e.value)


@pytest.mark.parametrize("options, field", [
    ({"init_iter": 0}, "init_iter"), ({"codegen": "yes"}, "codegen"), ({"daqp": 3}, "daqp"),
    ({"conic": "gurobi"}, "conic"), ({"threads": 1.5}, "threads")])
def test_a_bad_rti_option_value_is_a_config_error_naming_it(options, field):
    from hoverform.errors import ConfigError

    with pytest.raises(ConfigError, match=rf"solver.options.{field}"):
        make(SolverConfig(name="rti_daqp", options=options))


def test_sqp_options_are_checked_when_made():
    from hoverform.errors import ConfigError

    with pytest.raises(ConfigError, match=r"solver.options.hessian.*bfgs"):
        make(SolverConfig(name="sqp", options={"hessian": "bfgs"}))
    assert make(SolverConfig(name="sqp", options={"qpsol": "qrqp"})).options.hessian == "gauss-newton"


def test_rti_step_from_the_solution_stays_there(converged):
    ocp, p, x0, ref = converged
    s = make(SolverConfig(name="rti_daqp"))
    s.build(ocp.nlp)
    s.solve(p, x0)
    r = s.solve(p, ref.x)               # one QP at the optimum: a zero step
    assert r.success and not r.limit and np.abs(r.x - ref.x).max() < 1e-6


def test_rti_daqp_handles_the_coupled_time_domain_nlp():
    coll = collocation("lgl", 4)
    ocp = otp.build(2, VP, coll, MpcConfig(n_points=4), 1.5)
    assert ocp.nlp.blocks is None
    x0 = np.tile([0.0, 0.0, 0.0, 0.3, 0.0, 0.0], (2, 1)); x0[1, 1] = 0.3
    t = (coll.tau + 1) * 0.75
    p = ocp.params(x0, np.stack([0.3 * t] * 2), np.stack([np.zeros(4), np.full(4, 0.3)]), np.full((2, 4), 0.3),
                   np.zeros((2, 4)), np.stack([np.zeros(4), np.full(4, 0.3)]))
    guess = ocp.pack(np.repeat(x0[:, None], 4, 1), np.tile([1.35, 0.0], (2, 4, 1)))
    a, b = make(SolverConfig(name="ipopt", tol=1e-10)), make(SolverConfig(name="rti_daqp"))
    a.build(ocp.nlp); b.build(ocp.nlp)
    ra, rb = a.solve(p, guess), b.solve(p, guess)
    assert ra.success and rb.success
    assert np.abs(ra.x - rb.x).max() < 1e-3


@pytest.mark.parametrize("name", ["rti_daqp", "rti"])
def test_rti_closed_loop_matches_sqp_accuracy(name):
    r = hoverform.run(RunConfig(solver=SolverConfig(name=name))).summary
    assert r["status"] == "ok" and r["reached_end"] and r["solver_failures"] == 0
    assert r["formation_err_max_m"] < 0.05 and r["pos_err_max_m"] < 0.05
    assert r["solve_time_max_s"] < 0.2                      # real time on every step


def test_codegen_caches_by_source_and_matches(tmp_path, monkeypatch):
    monkeypatch.setenv("HOVERFORM_CACHE", str(tmp_path))
    x = ca.SX.sym("x", 3)
    f = ca.Function("cg_probe", [x], [ca.sin(x) * x[0], ca.densify(ca.jacobian(x * x[1], x))])
    c = codegen.cfunction(f)
    assert c is not None
    libs = list(tmp_path.glob("cg_probe_*.so"))
    assert len(libs) == 1
    v = np.array([0.3, -1.2, 2.0])
    out = c(v)
    want = [o.full().ravel(order="F") for o in f(v)]
    assert all(np.allclose(a, b) for a, b in zip(out, want))
    codegen.cfunction(f)                                     # cached: no new library
    assert list(tmp_path.glob("cg_probe_*.so")) == libs
    g = ca.Function("cg_probe", [x], [ca.cos(x), ca.densify(ca.jacobian(x * x[1], x))])
    codegen.cfunction(g)                                     # a changed function: a new library
    assert len(list(tmp_path.glob("cg_probe_*.so"))) == 2


def test_codegen_falls_back_without_a_compiler(monkeypatch):
    monkeypatch.setattr(codegen, "compiler", lambda: None)
    monkeypatch.setattr(codegen, "_warned", False)
    x = ca.SX.sym("x")
    f = ca.Function("cg_none", [x], [2 * x])
    with pytest.warns(RuntimeWarning, match="no C compiler"):
        assert codegen.cfunction(f) is None
    assert isinstance(codegen.function(f), codegen.VMFunction)
    assert codegen.function(f)(3.0)[0] == pytest.approx(6.0)
    ocp, p, x0 = _problem(1, 4)
    s = make(SolverConfig(name="rti_daqp"))
    s.build(ocp.nlp)                                         # still works, on CasADi's VM
    for f in (s.lin, s.qp.step.fn):
        assert isinstance(f, codegen.MappedFunction) and isinstance(f.call, codegen.VMFunction)
    assert s.solve(p, x0).success


class _InfeasibleOnce:
    """An RTI plug-in whose QP fails at chosen steps (as DAQP's flag -1 after a hard push)."""

    def __new__(cls, cfg):
        from hoverform.solvers.rti import RealTimeIteration as RtiDaqp

        class Failing(RtiDaqp):
            calls = 0

            def solve(self, p, x0):
                Failing.calls += 1
                if Failing.calls in (6, 7, 8, 9):
                    return hoverform.solvers.SolveResult(x=np.full(len(x0), np.nan), f=float("nan"), success=False,
                                                         status="daqp exit flags [-1]", iterations=3, solve_time=1e-4)
                return super().solve(p, x0)
        return Failing(cfg)


def test_a_failed_rti_qp_is_solved_as_the_full_nlp_before_braking(monkeypatch):
    from hoverform import solvers

    monkeypatch.setitem(solvers.REGISTRY, "rti_failing", "tests.test_fast_solvers:_InfeasibleOnce")
    monkeypatch.syspath_prepend(str(__import__("pathlib").Path(__file__).resolve().parents[1]))
    r = hoverform.run(RunConfig(solver=SolverConfig(name="rti_failing"), max_steps=20))
    s = r.summary
    # four QPs in a row fail (more than max_failures = 3): without the full-NLP rescue the run would brake
    assert s["status"] == "ok" and s["error"] is None
    assert s["solver_rescues"] == 4 and s["solver_failures"] == 0
    per = r.steps[r.steps.craft == 0]
    assert (per.solver_result == "rescued").sum() == 4 and per.solver_ok.all()


def test_the_block_inverse_is_the_inverse_and_as_sparse_as_its_blocks():
    from hoverform.solvers.qp import _block_inverse

    rng = np.random.default_rng(3)
    H = np.diag(rng.uniform(1e-8, 10, 9))
    for block in ([0, 4, 7], [2, 3]):               # two coupled groups, the rest diagonal
        B = rng.normal(size=(len(block), len(block)))
        H[np.ix_(block, block)] = B @ B.T + np.eye(len(block))
    W = _block_inverse(H)
    np.testing.assert_allclose(W.full() @ H, np.eye(9), rtol=0, atol=1e-9)
    assert W.nnz() == 9 + 4 + 4
    H[2, 2] = -1.0
    with pytest.raises(np.linalg.LinAlgError):
        _block_inverse(H)


@pytest.mark.parametrize("seed", range(6))
def test_the_coupled_groups_are_scipys_connected_components(seed):
    """``_components`` (NumPy, so that a DAQP run never imports SciPy) groups the variables as
    SciPy's connected_components does: random sparse graphs, and a chain in shuffled order."""
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import connected_components

    from hoverform.solvers.qp import _components

    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 60))
    A = rng.random((n, n)) < rng.uniform(0.0, 0.08)
    if seed == 5:                   # one long chain: the labels need n - 1 rounds to spread
        order = rng.permutation(n)
        A = np.zeros((n, n), bool)
        A[order[:-1], order[1:]] = True
    A = A | A.T | np.eye(n, dtype=bool)
    mine = _components(A)
    _, theirs = connected_components(csr_matrix(A), directed=False)
    assert np.array_equal(mine[:, None] == mine[None, :], theirs[:, None] == theirs[None, :])


def test_the_linearisations_call_gives_the_equality_step_and_its_cost_as_the_step_alone():
    """rti_daqp computes the back end's equality step and its model cost in the linearisation's
    own call: the same dz and violation as the step called on the QPs, bit for bit, and the
    cost the separate cost function gives; a step in which every block passes the gate uses it."""
    s, q, J, bl, bu = _daqp_qps(True)
    ocp, p, x0 = _problem(n_craft=3)
    X, P = x0.reshape(s.n, -1), np.asarray(p, float).reshape(s.n, -1)
    lin = s.lin(X, P, *s.consts)
    assert s.first is s.qp.step and len(lin) == 8
    dz, viol = s.qp.step(lin[1], lin[0], lin[3], lin[4])
    np.testing.assert_array_equal(lin[5], dz)
    np.testing.assert_array_equal(lin[6][:, 0], viol)
    cost = s.cost(lin[2], lin[1], dz, s.H_nz)[0]
    np.testing.assert_allclose(lin[7], cost, rtol=1e-14, atol=0)
    res = s.qp.solve(lin[1], lin[0], lin[3], lin[4], (lin[5], lin[6][:, 0]))
    assert res.ok and res.first and res.dz is lin[5]
    s.qp.tol = 1e-15                     # no block passes: DAQP's steps, not the first
    res = s.qp.solve(lin[1], lin[0], lin[3], lin[4], (lin[5], lin[6][:, 0]))
    assert res.ok and not res.first and len(s.qp.lam) == s.n
    np.testing.assert_allclose(res.dz, dz, rtol=0, atol=1e-8)


def test_the_equality_step_takes_infinite_bounds_as_their_clipped_stand_ins():
    s, q, J, bl, bu = _daqp_qps(True)
    inf_lo, inf_hi = np.where(bl <= -s.qp.inf, -np.inf, bl), np.where(bu >= s.qp.inf, np.inf, bu)
    assert np.isinf(inf_lo).any() and np.isinf(inf_hi).any()
    (dz1, ok1), (dz2, ok2) = s.qp.equality_step(q, J, bl, bu), s.qp.equality_step(q, J, inf_lo, inf_hi)
    np.testing.assert_array_equal(dz1, dz2)
    assert ok1.all() and ok2.all()
    np.testing.assert_array_equal(s.qp.solve(q, J, inf_lo, inf_hi).dz, dz1)
    s.qp.tol = 1e-15                     # every block to DAQP, which gets the clipped bounds
    a, b = s.qp.solve(q, J, inf_lo, inf_hi), s.qp.solve(q, J, bl, bu)
    assert a.ok and b.ok
    np.testing.assert_allclose(a.dz, b.dz, rtol=0, atol=1e-12)


def test_a_step_too_long_to_compile_leaves_every_block_to_daqp(monkeypatch):
    from hoverform.solvers.qp import EqualityStep

    monkeypatch.setattr(EqualityStep, "MAX_ROWS", 10)
    s, q, J, bl, bu = _daqp_qps(True)
    assert s.qp.step is None
    res = s.qp.solve(q, J, bl, bu)
    assert res.ok and len(s.qp.lam) == s.n            # DAQP solved (and keeps multipliers for) every block


def test_the_compiled_equality_step_is_the_one_on_casadis_vm():
    """The step compiled to C gives what CasADi's VM gives for the same function (to rounding)."""
    from hoverform import codegen
    from hoverform.solvers.qp import EqualityStep

    s, q, J, bl, bu = _daqp_qps(True)
    args = (s.qp.H, s.J_sp, s.qp.sense[s.nz:] == 5, s.n)
    c, vm = EqualityStep(*args, compile=True), EqualityStep(*args, compile=False)
    if not isinstance(c.fn, codegen.LaneFunction):
        pytest.skip("no C compiler")
    (dz1, v1), (dz2, v2) = c(q, J, bl, bu), vm(q, J, bl, bu)
    np.testing.assert_allclose(dz1, dz2, rtol=0, atol=1e-12)
    np.testing.assert_allclose(v1, v2, rtol=0, atol=1e-12)
    assert np.all(v1 < s.qp.tol)


def _lane_probe():
    """An SX function of every instruction the lanes have, on two inputs (x mapped, c shared)."""
    x, c = ca.SX.sym("x", 3), ca.SX.sym("c", 2)
    a, b = x[0], x[1]
    arith = [a + b, a - b, a * b, a / b, -a, a ** 2, 2 * a, 1 / b, ca.fabs(a), ca.fmax(a, b), ca.fmin(a, b),
             ca.if_else(a < b, x[2], a), a < b, a <= b, a == b, a != b, ca.logic_and(a, b), ca.logic_or(a < b, x[2]),
             a + np.inf * c[0], a * 1.5 + c[1], c[0]]
    libm = [ca.sqrt(ca.fabs(a)), ca.sin(a), ca.cos(a), ca.tan(a), ca.exp(a), ca.log(ca.fabs(b)), ca.tanh(a),
            ca.sinh(a), ca.cosh(a), ca.atan(a), ca.asin(a / 10), ca.acos(a / 10), ca.floor(a), ca.ceil(a),
            ca.erf(a), ca.power(ca.fabs(a), b), ca.atan2(a, b), ca.fmod(a, b), ca.hypot(a, b)]
    return ca.Function("lane_probe", [x, c], [ca.vertcat(*arith), ca.vertcat(*libm), ca.jacobian(arith[3] * x, x)])


def test_the_lanes_are_one_simd_register_of_doubles():
    """8 lanes with AVX-512, 4 with AVX or AVX2, 2 with SSE2 or NEON (a flags line of /proc/cpuinfo)."""
    assert codegen.simd_doubles("flags\t\t: fpu sse2 avx avx2 fma avx512f avx512dq") == 8
    assert codegen.simd_doubles("flags\t\t: fpu sse2 ssse3 avx avx2 fma") == 4
    assert codegen.simd_doubles("flags\t\t: fpu sse2 avx") == 4
    assert codegen.simd_doubles("flags\t\t: fpu sse2") == 2
    assert codegen.simd_doubles("Features\t: fp asimd evtstrm") == 2 and codegen.simd_doubles("") == 2
    assert codegen.LANES == codegen.simd_doubles()


@pytest.mark.parametrize("n", [10, 3])
def test_the_lanes_give_the_vms_bits_block_by_block(tmp_path, monkeypatch, n):
    """Every instruction in lanes (this CPU's ``LANES`` blocks at once for n = 10, 2 for n = 3; the last
    group overlapping the one before): bit for bit what CasADi's VM gives block by block, NaN and
    infinity included."""
    monkeypatch.setenv("HOVERFORM_CACHE", str(tmp_path))
    f = _lane_probe()
    lf = codegen.LaneFunction.make(f, n, shared=[1])
    if lf is None:
        pytest.skip("no C compiler")
    assert lf.lanes == (codegen.LANES if n == 10 else 2)
    rng = np.random.default_rng(n)
    X = rng.normal(size=(n, 3)) * 3
    X[1, 0], X[2, 1], X[-1, 0] = np.nan, X[2, 0], -0.0        # fmax/fmin with NaN, a == b, fabs(-0)
    c = np.array([-0.0, -2.5])              # a shared -0 passed on as -0
    out = lf(X, c)
    assert [o.shape for o in out] == [(n, f.nnz_out(i)) for i in range(f.n_out())]
    for k in range(n):
        want = [np.asarray(o.nonzeros()) for o in f.call([X[k], c])]
        for got, w in zip(out, want):
            np.testing.assert_array_equal(got[k], w)
            num = ~np.isnan(w)                    # a NaN's sign bit carries nothing
            np.testing.assert_array_equal(np.signbit(got[k][num]), np.signbit(w[num]))     # -0.0 == 0.0 above
    # (fmax and fmin of +0 and -0 are left open by C: CasADi 3.8's VM keeps the first, 3.6's the second)
    with pytest.raises(ValueError, match=f"needs {3 * n} values, got 6"):
        lf(X[:2], c)


@pytest.mark.parametrize("lanes", [True, False], ids=["lanes", "map"])
def test_reused_outputs_are_one_buffer_and_new_outputs_are_each_calls_own(tmp_path, monkeypatch, lanes):
    """batched(reuse=True) writes every call into the same arrays (valid until the next call);
    without it each call's outputs are arrays of their own, untouched by the next call. Both
    give the same values."""
    monkeypatch.setenv("HOVERFORM_CACHE", str(tmp_path))
    f = _lane_probe()
    if lanes and codegen.compiler() is None:
        pytest.skip("no C compiler")
    if not lanes:
        monkeypatch.setattr(codegen.LaneFunction, "make", classmethod(lambda cls, *a, **k: None))
    kept, new = codegen.batched(f, 5, shared=[1], reuse=True), codegen.batched(f, 5, shared=[1])
    assert isinstance(kept, codegen.LaneFunction if lanes else codegen.MappedFunction)
    rng = np.random.default_rng(4)
    X1, X2, c = rng.normal(size=(5, 3)), rng.normal(size=(5, 3)), np.array([0.5, -1.0])
    a1, b1 = kept(X1, c), new(X1, c)
    want1 = [o.copy() for o in b1]
    a2, b2 = kept(X2, c), new(X2, c)
    assert all(map(np.shares_memory, a1, a2)) and not any(map(np.shares_memory, b1, b2))
    for got, w in zip(b1, want1):
        np.testing.assert_array_equal(got, w)            # the first call's own, after the second
    for got, w in zip(a2, b2):
        np.testing.assert_array_equal(got, w)


def test_a_library_compiled_in_pieces_is_the_library_compiled_whole(tmp_path, monkeypatch):
    """A long function is compiled as several objects at once (one process each), then linked:
    the same bits as the library compiled in one piece, and no object file left behind."""
    f = _lane_probe()
    X, c = np.random.default_rng(2).normal(size=(5, 3)), np.array([0.5, -1.0])
    monkeypatch.setenv("HOVERFORM_CACHE", str(tmp_path / "whole"))
    whole = codegen.LaneFunction.make(f, 5, shared=[1])
    if whole is None:
        pytest.skip("no C compiler")
    monkeypatch.setenv("HOVERFORM_CACHE", str(tmp_path / "pieces"))
    monkeypatch.setattr(codegen, "PART", 10)
    monkeypatch.setattr(codegen.os, "cpu_count", lambda: 3)
    run, cmds = codegen._run, []
    monkeypatch.setattr(codegen, "_run", lambda cmd: cmds.append(cmd) or run(cmd))
    pieces = codegen.LaneFunction.make(f, 5, shared=[1])
    assert isinstance(pieces, codegen.LaneFunction)
    assert [c[-4] for c in cmds[:3]] == ["-DHV_PART=0", "-DHV_PART=1", "-DHV_PART=2"] and len(cmds) == 4
    for a, b in zip(whole(X, c), pieces(X, c)):
        np.testing.assert_array_equal(a, b)
    assert sorted(p.suffix for p in (tmp_path / "pieces").iterdir()) == [".c", ".so"]


def test_an_input_passed_again_is_read_anew_and_outputs_are_new_arrays(tmp_path, monkeypatch):
    """The address of an input passed again is kept, its values are read at each call; a copied
    input (other dtype) gets a new address; each call's outputs are new arrays."""
    monkeypatch.setenv("HOVERFORM_CACHE", str(tmp_path))
    f = _lane_probe()
    lf = codegen.LaneFunction.make(f, 4, shared=[1])
    if lf is None:
        pytest.skip("no C compiler")
    X, c = np.random.default_rng(4).normal(size=(4, 3)), np.array([0.5, 1.0])
    first = lf(X, c)
    X[2, 0] += 1.0                               # the same array, changed in place
    second = lf(X, c)
    want = np.asarray(f.call([X[2], c])[0].nonzeros())
    np.testing.assert_array_equal(second[0][2], want)
    assert not np.array_equal(first[0][2], second[0][2]) and not np.shares_memory(first[0], second[0])
    np.testing.assert_array_equal(lf(np.asfortranarray(X), c.tolist())[0], lf(X, c)[0])    # copied inputs


def test_a_piece_that_fails_to_compile_gives_casadis_map_and_leaves_no_object(tmp_path, monkeypatch):
    monkeypatch.setenv("HOVERFORM_CACHE", str(tmp_path))
    if codegen.compiler() is None:
        pytest.skip("no C compiler")
    f = _lane_probe()
    monkeypatch.setattr(codegen, "PART", 10)
    monkeypatch.setattr(codegen.os, "cpu_count", lambda: 2)
    monkeypatch.setattr(codegen, "_warned", False)
    run = codegen._run

    def second_piece_broken(cmd):
        return run(cmd + ["-include", "/nonexistent.h"] if "-DHV_PART=1" in cmd else cmd)
    monkeypatch.setattr(codegen, "_run", second_piece_broken)
    with pytest.warns(RuntimeWarning, match="failed"):
        g = codegen.batched(f, 4, shared=[1])
    assert isinstance(g, codegen.MappedFunction)      # (CasADi's map, compiled as a library of its own)
    assert not list(tmp_path.glob("lane_probe_lanes4_*.so"))
    assert not [p.name for p in tmp_path.iterdir() if p.suffix == ".o" or ".tmp" in p.name]


def test_a_compiled_library_is_loaded_without_writing_its_source_again(tmp_path, monkeypatch):
    """The library is named by the function and the emitter, not by the source: a second make()
    loads it without calling lanes_source; another function (or lane count) gets its own."""
    monkeypatch.setenv("HOVERFORM_CACHE", str(tmp_path))
    f = _lane_probe()
    if codegen.LaneFunction.make(f, 4, shared=[1]) is None:
        pytest.skip("no C compiler")

    def unwanted(*_):
        raise AssertionError("the source was written again")
    monkeypatch.setattr(codegen, "lanes_source", unwanted)
    again = codegen.LaneFunction.make(f, 4, shared=[1])
    assert isinstance(again, codegen.LaneFunction) and len(list(tmp_path.glob("*.so"))) == 1
    with pytest.raises(AssertionError, match="written again"):
        codegen.LaneFunction.make(f, 4)         # c no longer shared: another library


def test_a_function_the_lanes_lack_goes_to_casadis_map(tmp_path, monkeypatch):
    monkeypatch.setenv("HOVERFORM_CACHE", str(tmp_path))
    x = ca.SX.sym("x", 2)
    f = ca.Function("lane_lacks", [x], [ca.sign(x[0]) * x[1]])     # OP_SIGN: no lanes
    with pytest.raises(codegen.Unsupported):
        codegen.lanes_source(f, 4)
    g = codegen.batched(f, 5)
    assert isinstance(g, codegen.MappedFunction)
    X = np.array([[1, 1], [1, -1], [-1, 1], [2, 3], [0, 1.0]])
    np.testing.assert_array_equal(g(X)[0][:, 0], [1, -1, -1, 3, 0])
    mx = ca.MX.sym("x", 2)
    assert isinstance(codegen.batched(ca.Function("mx_fn", [mx], [2 * mx]), 5), codegen.MappedFunction)


def test_a_prepared_compile_is_the_one_batched_waits_for(tmp_path, monkeypatch):
    """prepare() starts the compiler and returns; batched() then waits for that library (one
    library, no second compile) and gives what the VM gives. A compiler that fails: a warning,
    and the same values from CasADi's map."""
    monkeypatch.setenv("HOVERFORM_CACHE", str(tmp_path))
    f = _lane_probe()
    if codegen.compiler() is None:
        pytest.skip("no C compiler")
    codegen.prepare(f, 4, shared=[1])
    assert len(codegen._started) == 1 and not list(tmp_path.glob("lane_probe_lanes4_*.so"))
    lf = codegen.batched(f, 4, shared=[1])
    assert isinstance(lf, codegen.LaneFunction) and not codegen._started
    assert len(list(tmp_path.glob("lane_probe_lanes4_*.so"))) == 1
    X, c = np.random.default_rng(1).normal(size=(4, 3)), np.array([0.5, 1.0])
    np.testing.assert_array_equal(lf(X, c)[1][2], np.asarray(f.call([X[2], c])[1].nonzeros()))
    monkeypatch.setenv("HOVERFORM_CACHE", str(tmp_path / "other"))
    monkeypatch.setattr(codegen, "compiler", lambda: "false")
    monkeypatch.setattr(codegen, "_warned", False)
    codegen.prepare(f, 4, shared=[1])
    with pytest.warns(RuntimeWarning, match="failed"):
        g = codegen.batched(f, 4, shared=[1])
    assert isinstance(g, codegen.MappedFunction) and not codegen._started
    np.testing.assert_array_equal(g(X, c)[1][2], lf(X, c)[1][2])
