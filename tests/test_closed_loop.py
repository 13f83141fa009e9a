"""The closed loop on the thesis's cases: physics and tolerances, not copied numbers.

Each case takes a few seconds (the whole file about a minute).
"""

import numpy as np
import pytest

import hoverform
from hoverform import scenarios
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from hoverform.config import (Impulse, MpcConfig, PlantConfig, ReferenceConfig, RunConfig, SolverConfig,
                              UpdaterConfig)

BOUND = 0.05  # m, the thesis's formation bound


def run(scenario="nominal", solver="sqp", **kw):
    return hoverform.run(RunConfig(scenario=scenarios.get(scenario), solver=SolverConfig(name=solver), **kw))


def _finite(result):
    num = result.steps.select_dtypes("number").drop(columns=["objective"])
    return np.isfinite(num.to_numpy()).all()


@pytest.fixture(scope="module", params=["ipopt", "sqp"])
def nominal(request):
    return request.param, run("nominal", request.param)


def test_nominal_reaches_the_end_inside_the_bound(nominal):
    name, r = nominal
    s = r.summary
    assert s["status"] == "ok" and s["reached_end"], s["error"]
    assert s["solver_failures"] == 0 and s["solver_unconverged"] == 0
    assert s["formation_err_max_m"] < 0.020          # the vector error (issue target; thesis 0.0311 m)
    assert s["ekc_max_m"] < BOUND                    # the thesis's E_kc
    assert s["pos_err_max_m"] < BOUND                # lateral error to each member's own reference
    assert s["min_separation_m"] > 0.5              # 0.6 m triangle stays a triangle
    assert _finite(r)


def test_nominal_records_every_step_and_craft(nominal):
    _, r = nominal
    st = r.steps
    assert set(st.craft.unique()) == {0, 1, 2, 3}
    assert len(st) == 4 * r.summary["n_steps"]
    s_c = st[st.craft == 0].s.to_numpy()
    assert np.all(np.diff(s_c) > 0)                   # V_c always progresses
    assert (st.tau1 >= 0).all() and (st.tau1 <= 4.5 + 1e-9).all() and (st.tau2.abs() <= 0.55 + 1e-9).all()
    assert r.summary["nlp_variables"] == 4 * 7 * 7


def test_line_start_converges_into_the_bound():
    r = run("line_start")
    s = r.summary
    assert s["status"] == "ok" and s["reached_end"]
    assert s["converge_length_vector_m"] <= 0.6314     # the thesis (E_kc) as the target; measured 0.555 m
    assert s["converge_length_m"] <= 0.6314            # E_kc, as the thesis measures it
    late = r.steps[(r.steps.craft > 0) & (r.steps.step > r.steps.step.max() / 3)]
    assert late.ekc.abs().max() < BOUND


def test_disturbance_impulses_are_rejected():
    r = run("disturbance")
    s = r.summary
    assert s["status"] == "ok" and s["reached_end"]
    assert len([e for e in r.events if e["kind"] == "impulse"]) == 4
    rec = s["recovery_lengths_m"]
    assert len(rec) == 4 and all(np.isfinite(rec)) and max(rec) < 1.5
    end = r.steps[(r.steps.craft > 0) & (r.steps.step == r.steps.step.max())]
    assert end.formation_err.max() < BOUND


def test_failure_stops_everyone_by_t2_t1_logic():
    r = run("failure")
    s = r.summary
    assert s["status"] == "off" and s["error"] is None
    kinds = [e["kind"] for e in r.events]
    assert kinds.index("failure") < kinds.index("slow_down") < kinds.index("off")
    assert s["all_stopped"]
    _thresholds_fire_on_time(r, UpdaterConfig())
    # after OFF the others brake: every craft still moving slows down from step to step
    off = next(e["step"] for e in r.events if e["kind"] == "off")
    after = r.steps[(r.steps.step >= off) & (r.steps.craft != 2)]
    speed = after.pivot(index="step", columns="craft", values="u").to_numpy()
    assert np.all(np.diff(speed, axis=0) <= 1e-9)
    assert _finite(r)


def _thresholds_fire_on_time(r, cfg: UpdaterConfig):
    """slow_down fires at the first step whose E_m (max vector error) reaches t2, off at the first
    that reaches t1 (the updater acts on the error measured at that step)."""
    m = r.steps[r.steps.craft > 0]
    Em = m.groupby("step").formation_err.max()
    ev = {e["kind"]: e["step"] for e in reversed(r.events)}
    for kind, t in (("off", cfg.t1), ("slow_down", cfg.t2)):
        over = Em.index[Em.to_numpy() >= t]
        if kind == "slow_down" and "off" in ev:
            over = over[over < ev["off"]]
        if len(over):
            assert ev.get(kind) == int(over[0]), (kind, ev, over[:3])
        else:
            assert kind not in ev


def test_max_steps_is_a_budget():
    r = run("nominal", max_steps=5)
    assert r.summary["status"] == "ok" and not r.summary["reached_end"] and r.summary["n_steps"] == 5


@pytest.mark.parametrize("solver", ["ipopt", "sqp"])
def test_table_4_3_exact_vs_approximated(solver):
    ex = run("nominal", solver, reference=ReferenceConfig(offset="exact")).summary
    ap = run("nominal", solver, reference=ReferenceConfig(offset="approximated")).summary
    for s in (ex, ap):
        assert s["status"] == "ok" and s["formation_err_max_m"] < BOUND and s["pos_err_max_m"] < BOUND


def test_cold_start_is_accurate_but_slower():
    cold = run("nominal", "ipopt", mpc=MpcConfig(warm_start=False)).summary
    warm = run("nominal", "ipopt").summary
    assert cold["status"] == "ok" and cold["formation_err_max_m"] < BOUND
    assert cold["iterations_mean"] > warm["iterations_mean"]


def test_without_the_updater_the_formation_error_integrates():
    off = run("nominal", velocity_updater=UpdaterConfig(enabled=False)).summary
    on = run("nominal").summary
    # the rigid-sweep references leave less to integrate than the thesis's (measured 0.032 vs 0.016 m)
    assert off["formation_err_max_m"] > 1.5 * on["formation_err_max_m"]


def test_time_domain_baseline_flies_the_nominal_case_in_formation():
    r = run("nominal", "ipopt", mpc=MpcConfig(formulation="time")).summary
    assert r["status"] == "ok" and r["reached_end"] and r["solver_failures"] == 0
    assert r["formation_err_max_m"] < BOUND and r["pos_err_max_m"] < BOUND     # measured 0.0090 m
    assert r["nlp_variables"] == 4 * 7 * 8


@pytest.mark.slow
def test_time_domain_baseline_holds_a_16_member_grid_through_the_turns():
    """With node 0 uncollocated its input is free but for smoothing: a member of the
    16-member grid then oscillated in yaw on the scaling path (measured 0.247 m;
    collocated, the time-domain default: 0.0074 m). ~20 s."""
    from hoverform.config import FormationConfig
    cfg = RunConfig(scenario=scenarios.get("scaling"), formation=FormationConfig("grid", 16, 0.6),
                    solver=SolverConfig(name="ipopt"), mpc=MpcConfig(formulation="time"), max_steps=4000)
    r = hoverform.run(cfg).summary
    assert r["status"] == "ok" and r["reached_end"], r["error"]
    assert r["formation_err_max_m"] < BOUND


@settings(max_examples=6, deadline=None, suppress_health_check=list(HealthCheck))
@given(craft=st.integers(1, 3), direction=st.sampled_from(["left", "right", "back", "forward"]),
       magnitude=st.floats(0.5, 6.0))
@example(craft=2, direction="left", magnitude=1.59375)    # found: a plan spun the craft (e up to 9 rad)
@example(craft=2, direction="right", magnitude=2.6777366070961977)   # found: 4 failed solves in a row
def test_a_push_past_t1_always_switches_the_formation_off(craft, direction, magnitude):
    """Safety sees every direction: whenever E_m (the vector error) reaches t1 the run goes off,
    never failed, and every step is recorded with finite values."""
    sc = scenarios.nominal(impulses=(Impulse(craft, 1.2, direction, magnitude),))
    r = hoverform.run(RunConfig(scenario=sc, solver=SolverConfig(name="rti_daqp"), max_steps=70))
    s = r.summary
    assert s["status"] in ("ok", "off") and s["error"] is None
    _thresholds_fire_on_time(r, UpdaterConfig())
    m = r.steps[r.steps.craft > 0]
    assert (m.formation_err.max() >= UpdaterConfig().t1) == (s["status"] == "off")
    assert _finite(r)


def test_a_hard_sideways_push_goes_off_not_failed():
    """The issue's case: 3 N s and 5 N s lateral on V2 (the along-track error cannot see them)."""
    for mag in (3.0, 5.0):
        sc = scenarios.nominal(impulses=(Impulse(2, 3.0, "left", mag),))
        r = hoverform.run(RunConfig(scenario=sc, solver=SolverConfig(name="rti_daqp")))
        assert r.summary["status"] == "off" or r.summary["formation_err_max_m"] < UpdaterConfig().t1
        assert r.summary["error"] is None
        _thresholds_fire_on_time(r, UpdaterConfig())


def test_an_iteration_limit_is_unconverged_not_a_failure():
    s = hoverform.run(RunConfig(solver=SolverConfig(name="sqp", max_iter=1), max_steps=8)).summary
    assert s["solver_unconverged"] > 0 and s["solver_failures"] == 0


def test_the_compiled_step_data_is_the_numpy_one():
    """The tables' values, the NLP parameters and the stalled flags made in one compiled call on
    all craft (``SpatialMPC.warm``) are those of the NumPy path bit for bit (the same operations),
    the warm guess (the previous plan interpolated, node 0 measured) to rounding
    (interpolation_matrix's products are BLAS's). The craft cover a stall (u lifted), a heading
    error past the clip and nodes held beyond the plan's end; a non-finite node is named, not
    shifted."""
    from hoverform.errors import ArgumentError
    from hoverform.loop import ClosedLoop
    from hoverform.plant import Plant
    from hoverform.run import build, initial_state

    cfg = RunConfig(solver=SolverConfig(name="rti_daqp"), max_steps=5)
    su = build(cfg)
    ClosedLoop(su, Plant(cfg.plant.vehicle(cfg.vehicle), initial_state(su), cfg.plant.substeps, 0.0, 0)).run()
    mpc = su.controller
    assert mpc.warm is not None and mpc.prev is not None
    n = mpc.n_craft
    rng = np.random.default_rng(3)
    state = np.c_[rng.normal(size=(n, 3)), rng.uniform(0.1, 0.3, n), rng.normal(0, 0.05, (n, 2))]
    state[1, 3] = 0.001                                           # stalled: lifted to 2 sdot_min
    coords = np.c_[mpc.prev[0] + 0.07, rng.normal(0, 0.02, n), rng.normal(0, 0.3, n)]
    coords[2, 2] = 1.5                                            # past the clip
    coords[3, 0] += 2 * cfg.mpc.horizon                           # beyond the plan: held at its end
    factor = rng.uniform(0.5, 1.5, n)
    cols, w = mpc.look_up(coords)
    P, guess, stalled, now = mpc.step_data(state, coords, w, cols, factor)
    fast, mpc.warm = mpc.warm, None
    P0, guess0, stalled0, now0 = mpc.step_data(state, coords, w, cols, factor)
    (xs, Us), (xs0, Us0) = mpc.unpack(guess.copy()), mpc.unpack(guess0)
    assert np.array_equal(P, P0) and np.array_equal(stalled, stalled0) and np.array_equal(now, now0)
    assert stalled[1] and not stalled[0] and P[2, 4] == 1.2
    assert np.array_equal(now[:, 0], mpc.refs.d_ref_at(coords[:, :1])[:, 0])
    np.testing.assert_allclose(xs, xs0, rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(Us, Us0, rtol=1e-13, atol=1e-13)
    assert np.array_equal(xs[:, 0], P[:, :5])                    # node 0 is the measurement
    mpc.warm = fast
    cols[1, 2] = np.nan
    with pytest.raises(ArgumentError, match="tau_new"):
        mpc.step_data(state, coords, w, cols, factor)


@pytest.mark.parametrize("kw", [dict(reference=ReferenceConfig(offset="approximated"), mpc=MpcConfig(nodes="lg")),
                                dict(plant=PlantConfig(position_noise=0.005))], ids=["approximated-lg", "noise"])
def test_the_record_reads_the_plans_tables_as_its_own(monkeypatch, kw):
    """The record takes d_ref and d_exact at each craft's s and u_r at its slot from the plan
    (``Plan.reference``, read with the controller's parameters) where the plan read them at the
    record's s: the same bits as its own look-up. With noise the plan's s are measured and the
    record's true: it reads d_ref itself, and the test could tell (d_ref would differ)."""
    from hoverform import mpc

    cfg = RunConfig(solver=SolverConfig(name="rti_daqp"), max_steps=40, **kw)
    a = hoverform.run(cfg).steps
    control = mpc.SpatialMPC.control

    def without(self, *args):
        plan = control(self, *args)
        plan.reference = None
        return plan

    monkeypatch.setattr(mpc.SpatialMPC, "control", without)
    b = hoverform.run(cfg).steps
    for col in ("d_ref", "lat_err", "u_r", "u_rf", "s", "x"):
        np.testing.assert_array_equal(a[col].to_numpy().view(np.int64), b[col].to_numpy().view(np.int64), err_msg=col)
    if "reference" in kw:        # the two tables differ: the test tells them apart
        assert (a.d_ref != a.d - a.lat_err).mean() > 0.5


# --- a first run compiles its controller's code beside its large reference tables ------

def test_a_prepared_validation_compiles_before_the_tables_and_its_build_takes_its_solver(monkeypatch):
    """``validate(prepare=True)`` makes the OCP and solver and starts their compilers before the
    tables (where large ones are to be made: ``reference.to_make``, forced here); the first build
    takes that solver, a second one makes its own; the closed loop is the one of a plain run."""
    from hoverform import codegen, reference
    from hoverform.run import build, validate
    cfg = RunConfig(solver=SolverConfig(name="rti_daqp"), max_steps=40)
    order = []
    prepare, make_tables = codegen.prepare, reference.References.__init__

    def spy_prepare(fn, *a, **k):
        order.append(fn.name())
        return prepare(fn, *a, **k)

    def spy_tables(self, *a, **k):
        order.append("tables")
        return make_tables(self, *a, **k)

    monkeypatch.setattr(codegen, "prepare", spy_prepare)
    monkeypatch.setattr(reference.References, "__init__", spy_tables)
    monkeypatch.setattr(reference, "to_make", lambda *a, **k: True)
    reference.forget()
    plain = validate(cfg)
    assert plain.prepared is None and order == ["tables"]      # a sweep's validation: no OCP, no compiler
    reference.forget()
    order.clear()
    ck = validate(cfg, prepare=True)
    assert order.index("rti_lin") < order.index("tables") and order.index("spatial_step_data") < order.index("tables")
    ocp, solver = ck.prepared
    su = build(ck)
    assert su.controller.solver is solver and su.controller.ocp is ocp and ck.prepared is None
    assert build(ck).controller.solver is not solver             # a solver serves one controller
    one, two = validate(cfg, prepare=True), validate(cfg, prepare=True)
    assert one.prepared is not None and two.prepared == one.prepared        # the second is handed the first's
    solver2 = two.prepared[1]
    assert build(two).controller.solver is solver2        # the first build to ask takes them
    assert build(one).controller.solver is not solver2    # the other makes its own
    timings = ["solve_time", "t_params", "t_solve", "t_extract", "t_step"]
    first = hoverform.run(validate(cfg, prepare=True)).steps.drop(columns=timings)
    again = hoverform.run(plain).steps.drop(columns=timings)
    assert first.equals(again) and len(first) == 4 * 40
