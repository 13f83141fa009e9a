"""The reference is kinematically consistent with the rigid sweep (spec erratum 10).

A "perfect tracker" replays every member's reference through the kinematics:
it moves along its reference path (d = d_ref(s_k), heading along that path) at
its reference speed, while V_c's arc length sigma advances at V_c's profile
speed. The member must stay in its slot
p_c(sigma) + Rot(psi_r(sigma)) r_k to within 1 mm at every sample time.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from hoverform import reference, scenarios
from hoverform.config import FormationConfig, ReferenceConfig, ScenarioConfig
from hoverform.dubins import shortest_path
from hoverform.path import Path
from hoverform.vehicle import VehicleParams

TS = 0.2         # s, the sample time at which the slot error is checked


def build(form_cfg: FormationConfig, sc: ScenarioConfig, ref_cfg: ReferenceConfig = ReferenceConfig()):
    form = scenarios.formation(form_cfg)
    if sc.fit_formation:
        sc = scenarios.fit(sc, form)
    dub = shortest_path(sc.start, sc.goal, sc.radius)
    path = Path.from_dubins(dub, sc.lead_in, sc.lead_out).extended(1.0 + form.extent_ahead)
    vp = VehicleParams()       # the default craft's drag sets the braking and kink ramps, as in a run
    return reference.build(path, form, ref_cfg, lead_in=sc.lead_in, dubins_length=dub.length,
                           lead_out=sc.lead_out, drag_per_m=vp.du / vp.m), path


GAUSS = np.polynomial.legendre.leggauss(3)   # per table cell: exact for its smooth integrand to ~1e-12


def replay(refs: reference.References, path: Path, t_end: float | None = None):
    """Worst slot error (m) per member at every sample time, and V_c's arc length covered.

    The tracker moves along its reference curve c_k(s) = f(s) + d_ref(s) n(s) at its
    slot's speed, so the distance it has covered on that curve is, with V_c's arc
    length sigma as the clock, l_k(sigma) = int slot_speed_k / u_c dsigma. It is where
    the curve's own length from its start, L_k(s) = int |dc_k/ds| ds, equals l_k. Both
    are quadratures over cells whose edges are every point where their integrands jump
    (V_c's switch points in sigma, every table node in s), not an adaptive ODE solve,
    which can step over such a jump unseen (RK45: 1 mm at a 256-member wedge's switch
    points, where a fine fixed step gives 3 um).
    """
    prof = refs.profile
    craft = np.arange(1, len(refs.offsets))

    def braking(_t, y):
        return y[0] - prof.s_brake
    braking.terminal = True

    T = t_end or 4.0 * (prof.s_end - prof.s_start) / prof.u_start
    sol = solve_ivp(lambda _t, y: prof.speed(y), (0.0, T), [prof.s_start], rtol=1e-10, atol=1e-10,
                    max_step=TS, t_eval=np.arange(0.0, T, TS), events=braking)
    sigma = sol.y[0]
    # distance each slot covers, by V_c's arc length (midpoint rule: exact where it is constant)
    sw = path.switch_points[(path.switch_points > sigma[0]) & (path.switch_points < sigma[-1])]
    edges = np.union1d(np.linspace(sigma[0], sigma[-1], 20001), sw)
    mid = 0.5 * (edges[1:] + edges[:-1])
    g = np.array([refs.slot_speed(m)[1:] for m in mid]) / prof.speed(mid)[:, None]
    ell_edges = np.vstack([np.zeros(len(craft)), np.cumsum(g * np.diff(edges)[:, None], axis=0)])
    s = np.empty((len(craft), len(sigma)))
    x_g, w_g = GAUSS
    for i, k in enumerate(craft):
        ell = np.interp(sigma, edges, ell_edges[:, i])
        own = refs.craft_nodes(k)[0]
        nodes = np.unique(own[own <= min(refs.s_lo[k] + refs.grid * (refs.M - 1), path.length)])
        lo, hi = nodes[:-1], nodes[1:]
        half = 0.5 * (hi - lo)
        q = (0.5 * (hi + lo))[:, None] + half[:, None] * x_g[None, :]         # (cells, 3)
        h = np.minimum(1e-7, 0.1 * half[:, None])                              # inside the cell
        d, dp, dm = (refs.d_exact_at(v.reshape(1, -1), [k]).reshape(q.shape) for v in (q, q + h, q - h))
        speed = np.hypot(1.0 - path.curvature(q) * d, (dp - dm) / (2 * h))   # |dc/ds| in path coordinates
        L = np.r_[0.0, np.cumsum((speed * w_g).sum(axis=1) * half)]
        s[i] = np.interp(ell, L, nodes)
    p = path.to_world(s.T, refs.d_exact_at(s, craft).T)          # (steps, n, 2)
    psi = path.heading(sigma)
    c, sn = np.cos(psi)[:, None], np.sin(psi)[:, None]
    a, b = refs.offsets[1:, 0], refs.offsets[1:, 1]
    slot = path.position(sigma)[:, None, :] + np.stack([c * a - sn * b, sn * a + c * b], axis=-1)
    return np.linalg.norm(p - slot, axis=-1).max(axis=0), float(sigma[-1] - prof.s_start)


THESIS_PATH = [
    FormationConfig("triangle", 3, 0.6),
    FormationConfig("line", 3, 0.6),
    FormationConfig("wedge", 5, 0.6),
    FormationConfig("grid", 9, 0.6),
    FormationConfig("column", 3, 0.6),
]


@pytest.mark.parametrize("fc", THESIS_PATH, ids=lambda f: f"{f.kind}{f.size}")
def test_perfect_tracker_stays_in_its_slot_on_the_thesis_path(fc):
    refs, path = build(fc, scenarios.nominal())
    worst, covered = replay(refs, path)
    assert covered > 9.0          # the whole U-turn, both curves
    assert worst.max() < 1e-3, f"worst slot error {worst.max():.2e} m (member {worst.argmax() + 1})"


SCALING = [FormationConfig(kind, n, 0.6) for kind in ("line", "wedge", "grid", "column") for n in (2, 16)]


@pytest.mark.parametrize("fc", SCALING, ids=lambda f: f"{f.kind}{f.size}")
def test_perfect_tracker_stays_in_its_slot_on_the_scaling_path(fc):
    refs, path = build(fc, scenarios.scaling())
    worst, _ = replay(refs, path)
    assert worst.max() < 1e-3, f"worst slot error {worst.max():.2e} m (member {worst.argmax() + 1})"


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["line", "wedge", "grid", "column"])
@pytest.mark.parametrize("n", [64, 256, 1024])
def test_perfect_tracker_large_formations(kind, n):
    refs, path = build(FormationConfig(kind, n, 0.6), scenarios.scaling())
    worst, _ = replay(refs, path)
    assert worst.max() < 1e-3, f"worst slot error {worst.max():.2e} m (member {worst.argmax() + 1})"


def test_thesis_speed_formula_is_not_consistent_for_members_ahead():
    """The check can fail: Algorithm 3's speeds put V1 of the triangle (ahead of V_c) off its slot."""
    refs, path = build(FormationConfig("triangle", 3, 0.6), scenarios.nominal(), ReferenceConfig(speed="thesis"))
    worst, _ = replay(refs, path)
    assert worst.max() > 2e-3


def test_slot_speed_ratio_analytic():
    # a member abreast on the inside of a left turn (b > 0) slows by (1 - kappa b)
    assert reference.slot_speed_ratio(0.5, 0.0, 0.3) == pytest.approx(0.85)
    # ahead of V_c in a turn it moves faster than V_c: sqrt(1 + (kappa a)^2)
    assert reference.slot_speed_ratio(0.5, 0.4, 0.0) == pytest.approx(np.sqrt(1.04))
    assert reference.slot_speed_ratio(0.0, 3.0, -2.0) == pytest.approx(1.0)
