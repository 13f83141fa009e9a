"""Velocity updater (Algorithm 4): every branch."""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from hoverform import metrics, updater
from hoverform.config import UpdaterConfig
from hoverform.errors import ConfigError
from hoverform.formation import triangle

F = triangle()
OFFS = np.vstack([np.zeros((1, 2)), F.offsets])


def _gains(**kw):
    cfg = UpdaterConfig(**kw)
    return cfg, updater.gains(cfg, F.k2_signs())


def test_ekc_zero_in_formation_and_signs():
    pos = OFFS.copy()
    assert np.allclose(updater.ekc(pos, OFFS), 0.0)
    pos[1, 0] += 0.02                       # V1 (ahead) drifts further ahead: D grows, E < 0
    assert updater.ekc(pos, OFFS)[1] == pytest.approx(-0.02)


@pytest.mark.parametrize("n", [2, 4, 17, 1025])
def test_ekc_is_the_norms_difference_as_numpy_gives_it(n):
    """E_kc = |r_k| - |p_k - p_c|, against np.linalg.norm (the same bits with NumPy 2's norm;
    asserted to rounding, which another NumPy's norm may do differently)."""
    rng = np.random.default_rng(n)
    pos, offsets = rng.normal(0, 3, (n, 2)), np.vstack([[0.0, 0.0], rng.normal(0, 2, (n - 1, 2))])
    want = np.linalg.norm(offsets, axis=1) - np.linalg.norm(pos - pos[0], axis=1)
    np.testing.assert_allclose(updater.ekc(pos, offsets), want, rtol=1e-15, atol=1e-14)


def test_along_track_sees_a_slide_that_ekc_misses():
    pos = OFFS.copy()
    # V2 slides perpendicular to its offset r2 = (-0.1732, 0.3): distance to V_c unchanged to 1st order
    r2 = OFFS[2] / np.linalg.norm(OFFS[2])
    pos[2] += 0.03 * np.array([-r2[1], r2[0]])
    assert abs(updater.ekc(pos, OFFS)[2]) < 2e-3
    assert abs(updater.along_track(pos, OFFS, 0.0)[2]) > 0.02


def test_track_branch_ekc_mode():
    cfg, g = _gains(error="ekc")
    E = np.array([0.0, 0.02, -0.01, 0.0])
    mode, f = updater.update(E, 0.03, cfg, g)
    assert mode == updater.TRACK
    # K2 = +10 for V1 (ahead), -10 for V2, V3 (behind); V_c keeps its speed
    assert np.allclose(f, [1.0, 1.2, 1.1, 1.0])


def test_slow_branch_keeps_the_shape_correction():
    cfg, g = _gains(error="ekc")
    E = np.array([0.0, 0.15, 0.0, 0.0])
    mode, f = updater.update(E, 0.15, cfg, g)
    assert mode == updater.SLOW
    K1 = np.array([cfg.K1_c, 2.8, 2.9, 3.1])
    shape = np.clip(1 + np.array([0, 10, -10, -10]) * E, cfg.factor_min, cfg.factor_max)
    assert np.allclose(f, (1 - K1 * cfg.t2) * shape)
    assert np.all(f < 1.5) and np.all(f > 0)


def test_slow_branch_as_line_8_without_the_shape_term():
    cfg, g = _gains(error="ekc", slow_shape=False)
    mode, f = updater.update(np.array([0.0, 0.15, 0.0, 0.0]), 0.15, cfg, g)
    assert mode == updater.SLOW
    assert np.allclose(f, 1 - np.array([cfg.K1_c, 2.8, 2.9, 3.1]) * cfg.t2)


def test_thresholds_act_on_the_safety_error_not_the_shaping_error():
    cfg, g = _gains()
    E = np.zeros(4)                                    # no along-track error at all ...
    assert updater.update(E, 0.41, cfg, g)[0] == updater.OFF      # ... but a member 0.41 m off its slot
    assert updater.update(E, 0.2, cfg, g)[0] == updater.SLOW
    assert updater.update(E, 0.09, cfg, g)[0] == updater.TRACK


def test_off_branch():
    cfg, g = _gains()
    mode, f = updater.update(np.array([0.0, 0.0, 0.0, 0.0]), 0.41, cfg, g)
    assert mode == updater.OFF and np.all(f == 0)


def test_disabled_updater_passes_references_through():
    cfg, g = _gains(enabled=False)
    mode, f = updater.update(np.array([0.0, 0.9, 0.0, 0.0]), 0.9, cfg, g)
    assert mode == updater.TRACK and np.all(f == 1)


def test_factors_are_bounded():
    cfg, g = _gains(error="along_track")
    mode, f = updater.update(np.array([0.0, 0.09, -0.09, 0.0]), 0.09, cfg, g)
    assert f[1] == cfg.factor_max and f[2] == cfg.factor_min
    cfg, g = _gains(error="ekc", factor_min=0.0, factor_max=None)    # Algorithm 4 unclipped, no negative speed
    mode, f = updater.update(np.array([0.0, 0.09, 0.2, 0.0]), 0.09, cfg, g)
    assert f[1] == pytest.approx(1.9) and f[2] == 0.0


@given(st.lists(st.floats(-0.6, 0.6), min_size=2, max_size=2), st.floats(0.0, np.pi), st.floats(-np.pi, np.pi))
def test_safety_error_bounds_ekc(shift, ang, psi):
    """E_m (the vector error) is never below |E_kc|: every thesis stop is kept."""
    c, s = np.cos(psi), np.sin(psi)
    R = np.array([[c, -s], [s, c]])
    pos = OFFS @ R.T
    pos[2] += np.asarray(shift) * np.array([np.cos(ang), np.sin(ang)])
    verr = metrics.vector_error(pos, psi, OFFS)
    assert updater.safety_error(verr) >= np.abs(updater.ekc(pos, OFFS)[1:]).max() - 1e-12


def test_gain_validation():
    with pytest.raises(ConfigError, match="t2"):
        UpdaterConfig(t1=0.1, t2=0.1)
    with pytest.raises(ConfigError, match="K1"):
        UpdaterConfig(K1=(2.8, 12.0, 3.1))         # K1 t2 >= 1
    with pytest.raises(ConfigError, match="K2"):
        updater.gains(UpdaterConfig(error="ekc", K2=(10.0, 10.0, -10.0)), F.k2_signs())  # V2 is behind
    with pytest.raises(ConfigError, match="K2"):
        updater.gains(UpdaterConfig(K2=(10.0, -10.0)), F.k2_signs())
    g = updater.gains(UpdaterConfig(K1=(2.0,), K1_c=3.0), np.ones(5))
    assert np.allclose(g.K1, [3.0, 2, 2, 2, 2, 2])
