"""Vehicle, spatial model and plant: cross-checks that could fail."""

import numpy as np
import pytest

from hoverform import spatial
from hoverform.dubins import Segment
from hoverform.errors import ConfigError
from hoverform.path import Path
from hoverform.plant import Plant
from hoverform.vehicle import PRESETS, VehicleParams, dynamics, rates_np, rk4_step

VP = VehicleParams()


def test_casadi_and_numpy_dynamics_agree():
    f = dynamics(VP)
    rng = np.random.default_rng(0)
    for _ in range(20):
        x, U = rng.normal(size=6), rng.normal(size=2)
        assert np.allclose(np.asarray(f(x, U)).ravel(), rates_np(x, U, VP), atol=1e-12)


def test_cruise_is_a_steady_state():
    """Thrust du*u holds surge speed u on a straight with no sway or yaw (eq. 2-7)."""
    x = np.array([0.0, 0.0, 0.3, 0.3, 0.0, 0.0])
    dx = rates_np(x, np.array([VP.cruise_thrust(0.3), 0.0]), VP)
    assert np.allclose(dx[3:], 0.0)
    assert np.allclose(dx[:2], 0.3 * np.array([np.cos(0.3), np.sin(0.3)]))


def test_rk4_converges_at_fourth_order():
    x0 = np.array([0.0, 0.0, 0.1, 0.3, 0.02, 0.1])
    U = np.array([2.0, 0.05])
    ref = rk4_step(x0, U, VP, 2.0, 4000)
    e1 = np.abs(rk4_step(x0, U, VP, 2.0, 20) - ref).max()
    e2 = np.abs(rk4_step(x0, U, VP, 2.0, 40) - ref).max()
    assert 12 < e1 / e2 < 20  # 2^4 = 16


def _spatial_rk4(xi, U, kappa, s_len, n=2000):
    h = s_len / n
    for _ in range(n):
        k1 = spatial.rates(xi, U, kappa, VP)
        k2 = spatial.rates(xi + h / 2 * k1, U, kappa, VP)
        k3 = spatial.rates(xi + h / 2 * k2, U, kappa, VP)
        k4 = spatial.rates(xi + h * k3, U, kappa, VP)
        xi = xi + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return xi


@pytest.mark.parametrize("kappa", [0.0, 0.5, -0.5])
def test_spatial_and_time_models_agree_in_xy(kappa):
    """The same craft, same inputs, integrated in s (spatial) and in t: same x-y at the same s."""
    seg = Segment("S", 5.0, 0.0) if kappa == 0 else Segment("L" if kappa > 0 else "R", 5.0, kappa)
    path = Path((0.0, 0.0, 0.0), [seg])
    U = np.array([1.5, 0.02])
    s0, d0, e0 = 0.5, 0.05, 0.05
    xy0 = path.to_world(s0, d0)
    x = np.array([xy0[0], xy0[1], path.heading(s0) + e0, 0.3, 0.01, 0.0])
    xi = np.array([0.3, 0.01, 0.0, d0, e0])
    s_len = 1.0
    xi_end = _spatial_rk4(xi, U, kappa, s_len)
    target = path.to_world(s0 + s_len, xi_end[3])
    # time domain: integrate until the craft's path coordinate reaches s0 + s_len
    dt, traj = 1e-3, [x]
    while path.project(traj[-1][:2]).s < s0 + s_len:
        traj.append(rk4_step(traj[-1], U, VP, dt, 1))
    a, b = traj[-2], traj[-1]
    sa, sb = path.project(a[:2]).s, path.project(b[:2]).s
    w = (s0 + s_len - sa) / (sb - sa)
    xy = (1 - w) * a[:2] + w * b[:2]
    assert np.linalg.norm(xy - target) < 1e-4
    psi = (1 - w) * a[2] + w * b[2]
    assert abs(psi - (path.heading(s0 + s_len) + xi_end[4])) < 1e-3
    assert np.allclose([(1 - w) * a[3] + w * b[3]], [xi_end[0]], atol=1e-4)


def test_multiplied_residual_vanishes_on_true_derivative():
    import casadi as ca
    xi = np.array([0.3, 0.01, 0.05, 0.1, 0.02])
    U = np.array([1.2, 0.03])
    dxi = spatial.rates(xi, U, 0.5, VP)
    res, w, q = spatial.residual(ca.DM(xi), ca.DM(dxi), ca.DM(U), 0.5, VP)
    assert np.allclose(np.asarray(res).ravel(), 0.0, atol=1e-12)
    assert float(w) / float(q) == pytest.approx(spatial.progress_speed(xi, 0.5))


def test_progress_speed_erratum_parentheses():
    """s' = (u cos e - v sin e)/(1 - d kappa), not u cos e - v sin e/(1 - d kappa)."""
    xi = np.array([0.3, 0.1, 0.0, 0.2, 0.3])
    want = (0.3 * np.cos(0.3) - 0.1 * np.sin(0.3)) / (1 - 0.2 * 0.5)
    assert spatial.progress_speed(xi, 0.5) == pytest.approx(want)


def test_plant_impulse_and_failure():
    st = np.zeros((2, 6))
    st[:, 3] = 0.3
    plant = Plant(VP, st)
    plant.impulse(1, 0.0, "left", 0.515)      # 0.1 m/s to the left of a craft heading along +x
    assert plant.state[1, 4] == pytest.approx(0.1)
    plant.impulse(1, 0.0, "back", 0.515)
    assert plant.state[1, 3] == pytest.approx(0.2)
    plant.fail(0)
    x = plant.step(np.array([[4.5, 0.5], [1.35, 0.0]]), 0.2)
    assert np.all(x[0, 3:] == 0.0) and np.all(x[0, :2] == 0.0)
    assert x[1, 0] > 0.0


@pytest.mark.parametrize("n, substeps, preset", [(2, 10, "mvwt"), (5, 10, "micro"), (9, 3, "mvwt_heavy"),
                                                (4, 1, "mvwt")])
def test_the_compiled_plant_steps_as_numpy_rk4(n, substeps, preset):
    """The plant's compiled RK4 (all craft in SIMD lanes, the vehicle and h as inputs) against
    rk4_step in NumPy, over steps with inputs that change, a failed craft and a changed dt:
    the same to rounding (the same bits where libm's sine and cosine are NumPy's)."""
    vp = PRESETS[preset]
    rng = np.random.default_rng(n)
    x0 = np.c_[rng.normal(size=(n, 2)), rng.uniform(-3, 3, n), rng.uniform(0, 0.4, n), rng.normal(0, 0.05, (n, 2))]
    fast, slow = Plant(vp, x0, substeps), Plant(vp, x0, substeps, compiled=False)
    assert fast.compiled and not slow.compiled
    for k in range(6):
        if k == 3:
            fast.fail(1), slow.fail(1)
        U = np.c_[rng.uniform(0, vp.tau1_max, n), rng.uniform(-vp.tau2_max, vp.tau2_max, n)]
        dt = 0.2 if k < 4 else 0.05
        a, b = fast.step(U, dt), slow.step(U, dt)
        assert np.allclose(a, b, rtol=1e-13, atol=1e-13), (k, np.abs(a - b).max())
        assert np.all(a[1, 3:] == 0.0) if k >= 3 else a[1, 3] != 0.0
    assert not np.allclose(fast.state, x0)      # it moved


def test_a_plant_of_one_craft_or_without_a_compiler_steps_in_numpy(monkeypatch):
    from hoverform import codegen

    assert not Plant(VP, np.zeros((1, 6))).compiled
    assert Plant(VP, np.zeros((2, 6))).compiled
    monkeypatch.setattr(codegen, "compiler", lambda: None)
    plant = Plant(VP, np.c_[np.zeros((2, 3)), np.full(2, 0.3), np.zeros((2, 2))])
    assert not plant.compiled
    assert plant.step(np.array([[1.35, 0.0], [1.35, 0.0]]), 0.2)[0, 0] == pytest.approx(0.06, rel=1e-3)


def test_a_compile_started_and_never_waited_for_is_finished_into_the_cache_at_exit(tmp_path):
    """A plant made and never stepped leaves no compiler running: at exit its library is put in
    the cache (whole, no part files), where the next process finds it."""
    import os
    import subprocess
    import sys

    code = ("import numpy as np; from hoverform.plant import Plant; from hoverform.vehicle import VehicleParams; "
            "Plant(VehicleParams(), np.zeros((3, 6)))")
    env = {**os.environ, "HOVERFORM_CACHE": str(tmp_path)}
    run = subprocess.run([sys.executable, "-W", "error::ResourceWarning", "-c", code], env=env,
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 0 and "ResourceWarning" not in run.stderr, run.stderr
    files = [p.name for p in tmp_path.rglob("*") if p.is_file()]
    assert any(f.startswith("rk4_lanes") and f.endswith(".so") for f in files), files
    assert not any(".tmp." in f or f.endswith(".o") for f in files), files


def test_vehicle_validation():
    with pytest.raises(ConfigError, match="vehicle.m"):
        VehicleParams(m=-1.0)
    with pytest.raises(ConfigError, match="vehicle.Iz"):
        VehicleParams(Iz=float("nan"))
    with pytest.raises(ConfigError, match="vehicle.tau1_max"):
        VehicleParams(tau1_min=2.0, tau1_max=1.0)
    with pytest.raises(ConfigError, match="reference.u_ref"):
        VP.check_speed(1.0)
    assert set(PRESETS) >= {"mvwt", "mvwt_heavy", "micro"}
