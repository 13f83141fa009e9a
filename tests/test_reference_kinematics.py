"""The reference is kinematically consistent with the rigid sweep (spec erratum 10).

A "perfect tracker" replays every member's reference through the kinematics:
its own arc length s_k advances at the reference speed along its reference
path (d = d_ref(s_k), heading along that path), while V_c's arc length sigma
advances at V_c's profile speed. The member must stay in its slot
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


def replay(refs: reference.References, path: Path, t_end: float | None = None):
    """Worst slot error (m) per member at every sample time, and V_c's arc length covered.

    The tracker's arc lengths (V_c's sigma and every member's s_k) are integrated
    with an adaptive Runge-Kutta method (scipy's RK45, tight tolerances): the
    references have kinks at switch points, which a fixed step would smear.
    """
    prof = refs.profile
    s0, _ = refs.start_coords()
    craft = np.arange(1, len(refs.offsets))
    h = 1e-7   # m: central difference of the reference curve's world position (d_ref is linear per table cell)

    def world(sk):
        return path.to_world(sk, refs.d_exact_at(sk[:, None], craft)[:, 0])

    def rates(_t, y):
        sg, sk = y[:1], y[1:]
        # along its reference curve at u_r: ds_k/dt = u_r / |dp/ds_k|
        dp = np.linalg.norm(world(sk + h) - world(sk - h), axis=1) / (2 * h)
        # the reference speed as the controller reads it: at the member's slot (References.slot_s_at)
        u = refs.slot_speed(float(sg[0]))[1:]
        return np.r_[prof.speed(sg), u / dp]

    def braking(_t, y):
        return y[0] - prof.s_brake
    braking.terminal = True

    T = t_end or 4.0 * (prof.s_end - prof.s_start) / prof.u_start
    sol = solve_ivp(rates, (0.0, T), np.r_[prof.s_start, s0[1:]], method="RK45", rtol=1e-9, atol=1e-9,
                    max_step=TS, t_eval=np.arange(0.0, T, TS), events=braking)
    sigma, s = sol.y[0], sol.y[1:]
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
