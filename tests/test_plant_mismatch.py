"""Model mismatch (plant.mass_scale, drag_scale, position_noise): the plant, not the controller."""

import numpy as np
import pytest

import hoverform
from hoverform import scenarios
from hoverform.config import PlantConfig, RunConfig, SolverConfig
from hoverform.errors import ConfigError
from hoverform.plant import Plant
from hoverform.vehicle import VehicleParams, rk4_step

VP = VehicleParams()


@pytest.mark.parametrize("key, bad", [("mass_scale", 0.0), ("drag_scale", -1.0), ("mass_scale", float("nan")),
                                      ("position_noise", -0.01), ("position_noise", "loud")])
def test_bad_mismatch_is_named(key, bad):
    with pytest.raises(ConfigError, match=f"plant.{key}"):
        PlantConfig(**{key: bad})


def test_scaled_vehicle_keeps_the_rest():
    p = PlantConfig(mass_scale=1.2, drag_scale=0.8).vehicle(VP)
    assert p.m == pytest.approx(1.2 * VP.m)
    assert (p.du, p.dv, p.dr) == pytest.approx((0.8 * VP.du, 0.8 * VP.dv, 0.8 * VP.dr))
    assert (p.Iz, p.tau1_max, p.tau2_max) == (VP.Iz, VP.tau1_max, VP.tau2_max)
    assert PlantConfig().vehicle(VP) is VP


@pytest.mark.parametrize("drag", [0.8, 1.0, 1.2])
def test_terminal_speed_follows_the_plant_drag(drag):
    """Surge under constant thrust tends to tau1 / du of the plant (analytic: u_inf = tau1 / (drag du))."""
    pv = PlantConfig(drag_scale=drag).vehicle(VP)
    x = np.zeros((1, 6))
    for _ in range(200):           # 40 s, time constant m / du ~ 1.1 s
        x = rk4_step(x, np.array([[1.35, 0.0]]), pv, 0.2)
    assert x[0, 3] == pytest.approx(1.35 / (drag * VP.du), rel=1e-6)


def test_an_impulse_moves_a_heavier_plant_less():
    st = np.zeros((2, 6))
    light, heavy = (Plant(PlantConfig(mass_scale=k).vehicle(VP), st) for k in (1.0, 2.0))
    for p in (light, heavy):
        p.impulse(1, 0.0, "left", 0.515)
    assert light.state[1, 4] == pytest.approx(0.1) and heavy.state[1, 4] == pytest.approx(0.05)


def test_measurement_noise_is_seeded_and_spares_the_state():
    st = np.zeros((3, 6))
    st[:, 3] = 0.3
    a, b = Plant(VP, st, position_noise=0.01, seed=7), Plant(VP, st, position_noise=0.01, seed=7)
    draws = np.array([a.measure() for _ in range(4000)])
    assert np.array_equal(draws[0], b.measure())                    # seeded
    assert np.all(draws[:, 0] == st[0])                             # V_c is virtual: measured exactly
    assert np.all(draws[:, 1:, 2:] == st[1:, 2:])                   # only x, y are noisy
    assert draws[:, 1:, :2].std() == pytest.approx(0.01, rel=0.05)
    assert abs(draws[:, 1:, :2].mean()) < 1e-3
    assert np.array_equal(a.state, st)                              # the true state is untouched
    assert Plant(VP, st).measure() is not None and np.array_equal(Plant(VP, st).measure(), st)


@pytest.fixture(scope="module")
def mismatched():
    plant = PlantConfig(mass_scale=1.2, drag_scale=0.8, position_noise=0.005)
    cfg = RunConfig(scenario=scenarios.get("nominal"), solver=SolverConfig(name="sqp"), plant=plant, max_steps=60)
    return cfg, hoverform.run(cfg, seed=3)


def test_recorded_trajectory_is_the_true_mismatched_plant(mismatched):
    """Step k+1's recorded state is RK4 of step k's under the recorded inputs with the *plant's*
    vehicle: rows hold the true state (not the measured one) and the mismatch is applied."""
    cfg, r = mismatched
    st = r.steps.sort_values(["step", "craft"])
    cols = ["x", "y", "psi", "u", "v", "r"]
    X = st[cols].to_numpy().reshape(-1, 4, 6)
    U = st[["tau1", "tau2"]].to_numpy().reshape(-1, 4, 2)
    plant_v, nominal_v = cfg.plant.vehicle(cfg.vehicle), cfg.vehicle
    pred = np.array([rk4_step(X[k], U[k], plant_v, 0.2, cfg.plant.substeps) for k in range(len(X) - 1)])
    nom = np.array([rk4_step(X[k], U[k], nominal_v, 0.2, cfg.plant.substeps) for k in range(len(X) - 1)])
    pred[..., 2], nom[..., 2] = np.unwrap(pred[..., 2]), np.unwrap(nom[..., 2])
    assert np.abs(pred - X[1:]).max() < 1e-9
    assert np.abs(nom - X[1:]).max() > 1e-4           # the nominal model would not reproduce it


def test_noise_is_reproducible_by_seed_and_changes_with_it(mismatched):
    cfg, r = mismatched
    again, other = hoverform.run(cfg, seed=3), hoverform.run(cfg, seed=4)
    assert np.array_equal(again.steps[["x", "y", "tau1"]].to_numpy(), r.steps[["x", "y", "tau1"]].to_numpy())
    assert not np.array_equal(other.steps[["tau1"]].to_numpy(), r.steps[["tau1"]].to_numpy())


def test_figures_are_of_the_true_state(mismatched):
    """formation_err, ekc and the path coordinates in the rows are those of the recorded (true)
    positions, not of the measured ones (which are 5 mm off)."""
    from hoverform import metrics, updater
    from hoverform.run import build

    cfg, r = mismatched
    path, st = build(cfg).path, r.steps
    s_c = st[st.craft == 0].set_index("step").s
    offsets = np.array(r.info["offsets"])
    for k in (0, 20, 59):
        g = st[st.step == k].sort_values("craft")
        xy = g[["x", "y"]].to_numpy()
        err = metrics.vector_error(xy, float(path.heading(s_c[k])), offsets)
        assert np.allclose(err, g.formation_err.to_numpy(), atol=1e-9)
        assert np.allclose(updater.ekc(xy, offsets), g.ekc.to_numpy(), atol=1e-9)
        pr = path.project(xy)
        assert np.allclose(pr.s, g.s.to_numpy(), atol=1e-9) and np.allclose(pr.d, g.d.to_numpy(), atol=1e-9)
