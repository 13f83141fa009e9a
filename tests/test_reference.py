"""Reference offsets and speeds (spec 4) on the thesis path."""

import numpy as np
import pytest

from hoverform import scenarios
from hoverform.config import FormationConfig, RunConfig
from hoverform.reference import smoothstep
from hoverform.run import plan_path, validate

R = 2.0


@pytest.fixture(scope="module")
def refs():
    return validate(RunConfig()).refs


def test_smoothstep_is_c1_through_knots():
    xk, yk = np.array([0.0, 1.0, 3.0]), np.array([0.0, 1.0, -1.0])
    assert np.allclose(smoothstep(xk, yk, xk), yk)
    h = 1e-6
    for x in xk[1:-1]:
        slope = (smoothstep(xk, yk, x + h) - smoothstep(xk, yk, x - h)) / (2 * h)
        assert abs(slope) < 1e-5
    assert smoothstep(xk, yk, -1.0) == 0.0 and smoothstep(xk, yk, 5.0) == -1.0


def test_virtual_vehicle_is_on_the_path(refs):
    s = np.linspace(1.0, 9.0, 50)
    assert np.allclose(refs.d_ref_at(s[None], [0]), 0.0)
    assert np.allclose(refs.d_exact_at(s[None], [0]), 0.0)


def test_tables_at_one_look_up_gives_each_tables_own_values(refs):
    """tables_at finds the nodes once for several tables: the values of the single look-ups,
    past the tables' ends too, on a (craft, nodes) grid and for a subset of craft."""
    rng = np.random.default_rng(3)
    s = rng.uniform(-1.0, 12.0, (4, 7))
    kap, dref, ur, dex = refs.tables_at(s, "kappa", "d_ref", "u_r", "d_exact")
    np.testing.assert_array_equal(kap, refs.kappa_at(s))
    np.testing.assert_array_equal(dref, refs.d_ref_at(s))
    np.testing.assert_array_equal(ur, refs.u_r_at(s))
    np.testing.assert_array_equal(dex, refs.d_exact_at(s))
    (sub,) = refs.tables_at(s[[2, 0]], "u_r", craft=[2, 0])
    np.testing.assert_array_equal(sub, refs.u_r_at(s)[[2, 0]])


def test_slots_are_the_craft_samples_interpolated_in_sigma(refs):
    """slot_s_at(sigma): each craft's own arc length at V_c's sample sigma exactly, the straight
    line between two samples in between (to rounding), held past the samples' ends."""
    sig, S = refs.sigma, refs.s_of_sigma
    for i in (0, 1, len(sig) // 2, len(sig) - 2, len(sig) - 1):
        assert np.array_equal(refs.slot_s_at(sig[i]), S[:, i])
    i = len(sig) // 3
    mid = 0.25 * sig[i] + 0.75 * sig[i + 1]
    np.testing.assert_allclose(refs.slot_s_at(mid), 0.25 * S[:, i] + 0.75 * S[:, i + 1], rtol=0, atol=1e-12)
    assert np.array_equal(refs.slot_s_at(sig[0] - 5.0), S[:, 0])
    assert np.array_equal(refs.slot_s_at(sig[-1] + 5.0), S[:, -1])


def test_member_offsets_on_straights_and_arcs(refs):
    """On the middle straight each member sits at its lateral offset b; on an arc
    a member at (a, b) is at R - sqrt((R - b)^2 + a^2) (left turn, rigid sweep)."""
    offs = refs.offsets
    for k in (1, 2, 3):
        a, b = offs[k]
        # V_c in the middle of the straight (switches at 3.86 and 6.86)
        s_k = np.interp(5.36, refs.sigma, refs.s_of_sigma[k])
        assert refs.d_exact_at(np.array([[s_k]]), [k])[0, 0] == pytest.approx(b, abs=1e-6)
        # V_c in the middle of the first arc (0.72 .. 3.86)
        s_k = np.interp(2.3, refs.sigma, refs.s_of_sigma[k])
        want = R - np.hypot(R - b, a)
        assert refs.d_exact_at(np.array([[s_k]]), [k])[0, 0] == pytest.approx(want, abs=1e-6)


def test_approximated_offset_matches_exact_at_knots_and_is_smooth(refs):
    k = 1
    s = np.linspace(refs.s_lo[k] + 0.01, 10.0, 4000)
    d_ex = refs.d_exact_at(s[None], [k])[0]
    d_ap = refs._lookup("d_approx", s[None], [k])[0]
    assert np.abs(d_ap - d_ex).max() < 0.03          # the kink is within the member's extent
    slope = np.diff(d_ap) / np.diff(s)
    assert np.abs(np.diff(slope)).max() < 0.05         # no kinks: C1 up to the table's resolution
    slope_ex = np.diff(d_ex) / np.diff(s)
    assert np.abs(np.diff(slope_ex)).max() > 0.1       # while the exact offset has kinks


def test_speeds_follow_the_rigid_rule_on_arcs(refs):
    """u_r,k = u_ref (1 - kappa d_ref,k) on the arc (Algorithm 3 corrected)."""
    u_ref = refs.cfg.u_ref
    for k in (0, 1, 2, 3):
        s_k = np.interp(2.3, refs.sigma, refs.s_of_sigma[k])
        d = refs.d_exact_at(np.array([[s_k]]), [k])[0, 0]
        assert refs.u_r_at(np.array([[s_k]]), [k])[0, 0] == pytest.approx(u_ref * (1 - 0.5 * d), rel=1e-3)
    # the inside member (V2, left of a left turn) slows, the outside one (V3) speeds up
    s2 = np.interp(2.3, refs.sigma, refs.s_of_sigma[2])
    s3 = np.interp(2.3, refs.sigma, refs.s_of_sigma[3])
    assert refs.u_r_at(np.array([[s2]]), [2])[0, 0] < u_ref < refs.u_r_at(np.array([[s3]]), [3])[0, 0]


def test_speed_profile_ramps_between_start_and_cruise(refs):
    p = refs.profile
    assert p.speed(p.s_start) == pytest.approx(p.u_start)
    assert p.speed(p.s_cruise) == pytest.approx(p.u_ref)
    assert p.speed(p.s_end) == pytest.approx(p.u_start)
    sig = np.linspace(p.s_start, p.s_cruise, 100)
    assert np.all(np.diff(p.speed(sig)) >= 0)


def test_thesis_switch_points():
    path, dub_len, _ = plan_path(RunConfig())
    assert dub_len == pytest.approx(np.pi * 2 + 3.0, abs=1e-9)
    sw = path.switch_points
    assert np.allclose(sw[1:4], [0.72, 0.72 + np.pi, 0.72 + np.pi + 3.0], atol=1e-9)


def test_fit_formation_widens_the_path_for_a_large_grid():
    cfg = RunConfig(scenario=scenarios.scaling(), formation=FormationConfig(kind="grid", size=64, spacing=0.6))
    refs = validate(cfg).refs
    assert np.max(np.abs(refs.d_exact * refs.kappa)) < 0.5
    with pytest.raises(Exception, match="formation"):
        validate(RunConfig(formation=FormationConfig(kind="grid", size=64, spacing=0.6)))


@pytest.fixture(scope="module")
def coarse(request):
    """The default run's references on a 5 cm table (as long scaling paths get them)."""
    from hoverform import reference
    mp = pytest.MonkeyPatch()
    mp.setattr(reference, "GRID", 0.05)
    try:
        yield validate(RunConfig())
    finally:
        mp.undo()


def _slot_sd(path, refs, k, sigma):
    """Exact (s, d) of member k's slot when V_c is at sigma (the rigid sweep, projected)."""
    a, b = refs.offsets[k]
    psi = path.heading(sigma)
    c, s = np.cos(psi), np.sin(psi)
    pr = path.project(path.position(sigma) + np.stack([c * a - s * b, s * a + c * b], axis=-1))
    return pr.s, pr.d


def test_coarse_tables_are_exact_to_second_order_at_every_kink(coarse):
    """Near the point where a member crosses V_c's switch its reference path has a kink:
    the table's nodes include it, so a 5 cm table stays within its second-order error
    there (measured 0.16-0.30 mm, as far from the kinks); interpolating across the kink
    cut its corner instead (measured 0.5-2.1 mm)."""
    path, refs = coarse.path, coarse.refs
    assert refs.grid == pytest.approx(0.05)
    for sw in path.switch_points[1:-1]:
        if not refs.sigma[0] < sw < refs.profile.s_end:
            continue
        sig = sw + np.linspace(-0.1, 0.1, 401)
        for k in range(1, len(refs.offsets)):
            s, d = _slot_sd(path, refs, k, sig)
            err = np.abs(refs.d_exact_at(s[None], [k])[0] - d).max()
            assert err < 5e-4, f"member {k} at V_c's switch {sw:.3f}: {err:.2e} m"


def test_reference_speed_jumps_exactly_where_the_slot_kinks(coarse):
    """u_r just before and just after a member's kink: V_c's speed times the slot's
    speed ratio for V_c's curvature before and after its switch (no smearing over a cell)."""
    from hoverform.reference import slot_speed_ratio
    path, refs = coarse.path, coarse.refs
    for sw in path.switch_points[1:-1]:
        if not refs.profile.s_cruise < sw < refs.profile.s_brake:
            continue
        for k in range(1, len(refs.offsets)):
            s_kink = float(_slot_sd(path, refs, k, np.array([sw]))[0][0])
            before, after = refs.u_r_at(np.array([[s_kink - 1e-6, s_kink + 1e-6]]), [k])[0]
            u_c = float(refs.profile.speed(sw))
            kl, kr = path.curvature(sw, side="left"), path.curvature(sw)
            assert before == pytest.approx(u_c * slot_speed_ratio(kl, *refs.offsets[k]), abs=1e-6)
            assert after == pytest.approx(u_c * slot_speed_ratio(kr, *refs.offsets[k]), abs=1e-6)


def test_curvature_table_switches_at_the_members_own_switch_points(coarse):
    path, refs = coarse.path, coarse.refs
    for sw in path.switch_points[1:-1]:
        for k in range(len(refs.offsets)):
            if not refs.s_lo[k] + 0.1 < sw < refs.s_lo[k] + refs.grid * (refs.M - 1) - 0.1:
                continue
            before, after = refs.kappa_at(np.array([[sw - 1e-9, sw + 1e-9]]), [k])[0]
            assert before == path.curvature(sw, side="left") and after == path.curvature(sw)


def test_look_up_without_a_node_table_is_the_interpolation_between_the_craft_nodes(coarse):
    """The look-up finds its two nodes from the uniform grid and the breaks, without a
    stored node table: at random lengths, at every node and one ulp either side of it
    (but within 1e-9 m of a break, where either side is right), the values are the
    linear interpolation between the bracketing nodes of ``craft_nodes`` (found here
    by a plain search), and kappa is the path's curvature."""
    path, refs = coarse.path, coarse.refs
    rng = np.random.default_rng(7)
    for k in range(len(refs.offsets)):
        nodes, first = refs.craft_nodes(k)
        real = nodes <= refs.s_lo[k] + refs.grid * (refs.M - 1)          # the padding breaks are never read
        nodes, first = nodes[real], first[real]
        assert np.all(np.diff(nodes) >= 0.0) and np.all(nodes[:-1][first[:-1]] == nodes[1:][first[:-1]])
        s = np.r_[rng.uniform(nodes[0], nodes[-1], 500), nodes, np.nextafter(nodes, -np.inf),
                  np.nextafter(nodes, np.inf)]
        s = np.clip(s, nodes[0], nodes[-1])
        j = np.clip(np.searchsorted(nodes, s, side="right") - 1, 0, len(nodes) - 2)
        brk = nodes[:-1][first[:-1]]       # at a break either side is right (within the look-up's rounding)
        at_break = np.abs(s[:, None] - brk[None, :]).min(axis=1, initial=np.inf) < 1e-9
        x0, x1 = nodes[j], nodes[j + 1]
        f = np.where(x1 > x0, (s - x0) / np.where(x1 > x0, x1 - x0, 1.0), 0.0)
        want = refs.d_exact[k, j] * (1 - f) + refs.d_exact[k, j + 1] * f
        got = refs.d_exact_at(s[None], [k])[0]
        np.testing.assert_allclose(got[~at_break], want[~at_break], rtol=0, atol=1e-12)
        kap = refs.kappa_at(s[None], [k])[0]
        inside = ~at_break & (s > 0.0) & (s < path.length)
        np.testing.assert_allclose(kap[inside], path.curvature(s[inside]), rtol=1e-14, atol=0)
        sides = np.where(first, path.curvature(np.clip(nodes, 0, path.length), side="left"),
                         path.curvature(np.clip(nodes, 0, path.length)))
        np.testing.assert_array_equal(refs.kappa[k, :len(nodes)], sides)


def test_breaks_counted_at_the_uniform_nodes_give_the_searched_look_up(coarse):
    """``breaks_below`` is each craft's count of breaks below each uniform node (brute force),
    and the look-up that reads it equals, index and bits, the one that searches the breaks for
    every query (``_searched``): at random lengths, past both ends, at the uniform nodes and
    the breaks and one ulp either side of them."""
    refs = coarse.refs
    n, M = len(refs.s_lo), refs.M
    for k in range(n):
        uniform = refs.s_lo[k] + refs.grid * np.arange(M)
        np.testing.assert_array_equal(refs.breaks_below[k], (refs.breaks[k][None, :] < uniform[:, None]).sum(axis=1))
    rng = np.random.default_rng(3)
    top = refs.s_lo + refs.grid * (M - 1)
    nodes = refs.s_lo[:, None] + refs.grid * rng.integers(0, M, (n, 40))
    brk = refs.breaks[:, rng.integers(0, refs.breaks.shape[1], 40)]
    s = np.concatenate([refs.s_lo[:, None] + rng.uniform(-0.1, 1.1, (n, 200)) * (top - refs.s_lo)[:, None],
                        nodes, np.nextafter(nodes, -np.inf), np.nextafter(nodes, np.inf),
                        brk, np.nextafter(brk, -np.inf), np.nextafter(brk, np.inf)], axis=1)
    k, f = refs.weights(s)
    lo, top_, rows = refs._rows(None, s.shape[1])[:3]
    x = np.clip(s.ravel(), lo, top_)
    i = np.minimum(((x - lo) / refs.grid).astype(int), M - 2)
    k_all, f_all = refs._searched(x, rows, i, lo + refs.grid * i, lo + refs.grid * (i + 1))
    np.testing.assert_array_equal(k.ravel(), k_all)
    np.testing.assert_array_equal(f.ravel().view(np.int64), f_all.view(np.int64))
    assert 0 < np.count_nonzero(refs.breaks_below[rows, i + 1] != refs.breaks_below[rows, i]) < len(x)   # both ways


def test_the_last_tables_are_reused_for_equal_inputs_only_and_are_read_only():
    """validate twice with equal configs (new objects) builds the tables once; a change
    that moves the reference (u_ref) builds new ones; nothing can write to shared tables."""
    from dataclasses import replace

    from hoverform import reference
    from hoverform.config import ReferenceConfig

    reference.forget()
    a = validate(RunConfig()).refs
    assert validate(RunConfig()).refs is a
    b = validate(RunConfig(reference=ReferenceConfig(u_ref=0.2))).refs
    assert b is not a and b.u_r.max() < a.u_r.max()
    assert validate(RunConfig()).refs is not a                      # only the last is kept
    c = validate(replace(RunConfig(), max_steps=10)).refs           # the run's budget is not the tables'
    for table in (c.d_exact, c.u_r, c.segment, c.s_of_sigma, c.d_approx, c.breaks):
        with pytest.raises(ValueError, match="read-only"):
            table[0, 0] = 1.0
    reference.forget()
    assert validate(RunConfig()).refs is not c


def test_tables_made_on_threads_equal_the_tables_made_in_one(monkeypatch):
    """Craft by craft on 3 threads or on 1 (hoverform.threads): the same tables, bit for bit,
    the approximation's knots in craft order included."""
    from hoverform import reference
    from hoverform.config import ReferenceConfig

    cfg = RunConfig(scenario=scenarios.get("scaling"), formation=FormationConfig(kind="wedge", size=15, spacing=0.6),
                    reference=ReferenceConfig(offset="approximated"))
    made = []
    for threads in (1, 3):
        monkeypatch.setattr(reference.threads, "THREADS", threads)
        reference.forget()
        made.append(validate(cfg).refs)
    one, many = made
    for name in ("s_of_sigma", "d_exact", "d_approx", "u_r", "segment", "breaks"):
        np.testing.assert_array_equal(getattr(one, name), getattr(many, name), err_msg=name)
    reference.forget()


def test_sided_interpolation_takes_the_side_asked_at_a_jump_row_by_row():
    from hoverform.reference import interp_sided
    xp = np.array([0.0, 1.0, 1.0, 2.0])            # a jump at 1: 10 before, 20 after
    fp = np.array([0.0, 10.0, 20.0, 30.0])
    x = np.array([0.5, 1.0, 1.0, 1.5, 2.5])
    left = np.array([False, True, False, False, False])
    one = interp_sided(x, xp, fp, left)
    np.testing.assert_array_equal(one, [5.0, 10.0, 20.0, 25.0, 30.0])
    rows = interp_sided(np.stack([x, x + 1.0]), np.stack([xp, xp + 1.0]), np.stack([fp, -fp]), np.stack([left, left]))
    np.testing.assert_array_equal(rows, [one, -one])      # each row on its own abscissae
