"""Path: the thesis's modified path, evaluation, and projection to (s, d)."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hoverform.dubins import Segment, shortest_path, wrap_angle
from hoverform.errors import ArgumentError, PathDomainError
from hoverform import path as path_module
from hoverform.path import AFTER_END, BEFORE_START, NOT_UNIQUE, OK, Path, Projection

PI = math.pi
R = 2.0
LEAD = 0.72


@pytest.fixture(scope="module")
def thesis():
    return thesis_path()


def thesis_path():
    return Path.from_dubins(shortest_path((0.0, 0.0, 0.0), (0.0, 7.0, PI), R), LEAD, LEAD)


def u_turn(gap=1.0, leg=10.0):
    """Two parallel legs ``gap`` m apart joined by a left half circle:
    y = 0 heading +x for s in [0, leg], back along y = gap after the turn."""
    return Path(
        (0.0, 0.0, 0.0),
        (Segment("S", leg, 0.0), Segment("L", PI * gap / 2, 2.0 / gap), Segment("S", leg, 0.0)),
    )


# --- construction and evaluation -----------------------------------------

def test_thesis_switch_points(thesis):
    sp = thesis.switch_points
    assert sp[1:-1] == pytest.approx([0.72, 3.86, 6.86, 10.00], abs=0.01)
    assert sp == pytest.approx([0, LEAD, LEAD + PI, LEAD + PI + 3, LEAD + 2 * PI + 3, 2 * LEAD + 2 * PI + 3], abs=1e-12)
    assert thesis.length == pytest.approx(2 * LEAD + 2 * PI + 3.0, abs=1e-12)
    assert [s.kind for s in thesis.segments] == ["S", "L", "S", "L", "S"]


def test_thesis_path_starts_behind_the_dubins_start(thesis):
    assert thesis.start_pose == pytest.approx((-LEAD, 0.0, 0.0))
    assert thesis.position(0.0) == pytest.approx([-LEAD, 0.0])
    assert thesis.position(LEAD) == pytest.approx([0.0, 0.0], abs=1e-12)
    assert thesis.position(thesis.length) == pytest.approx([-LEAD, 7.0], abs=1e-12)
    # corners worked by hand: end of the first quarter circle and of the straight
    assert thesis.position(LEAD + PI) == pytest.approx([2.0, 2.0], abs=1e-12)
    assert thesis.position(LEAD + PI + 3) == pytest.approx([2.0, 5.0], abs=1e-12)


def test_path_agrees_with_its_dubins_path():
    dubins = shortest_path((1.0, -2.0, 0.4), (-3.0, 4.0, -2.5), 1.3)
    path = Path.from_dubins(dubins, 0.5, 0.25)
    s = np.linspace(0.0, dubins.length, 50)
    x, y, h = dubins.sample(s)
    px, py, ph = path.pose(s + 0.5)
    assert px == pytest.approx(x, abs=1e-12) and py == pytest.approx(y, abs=1e-12)
    assert np.abs(wrap_angle(ph - h)).max() < 1e-12


def test_heading_goes_from_0_to_pi_continuously(thesis):
    s = np.linspace(0.0, thesis.length, 4001)
    psi = thesis.heading(s)
    assert psi[0] == 0.0 and psi[-1] == pytest.approx(PI, abs=1e-12)
    step = np.diff(psi)
    assert np.all(step >= 0.0)
    assert np.all(step <= (s[1] - s[0]) / R + 1e-12)


def test_curvature_on_arcs_and_straights(thesis):
    sp = thesis.switch_points
    mids = 0.5 * (sp[:-1] + sp[1:])
    assert thesis.curvature(mids) == pytest.approx([0.0, 0.5, 0.0, 0.5, 0.0])
    # at a boundary: the segment that starts there; the end belongs to the last one
    assert thesis.curvature(sp) == pytest.approx([0.0, 0.5, 0.0, 0.5, 0.0, 0.0])
    assert thesis.curvature(float(sp[1])) == 0.5


def test_curvature_matches_heading_rate(thesis):
    s = np.linspace(0.0, thesis.length, 1001)[1:-1]
    h = 1e-6
    rate = (thesis.heading(s + h) - thesis.heading(s - h)) / (2 * h)
    near_switch = np.min(np.abs(s[:, None] - thesis.switch_points[None, :]), axis=1) < 2 * h
    assert rate[~near_switch] == pytest.approx(thesis.curvature(s)[~near_switch], abs=1e-6)


def test_normal_is_the_left_unit_normal(thesis):
    s = np.linspace(0.01, thesis.length - 0.01, 300)
    h = 1e-6
    tangent = (thesis.position(s + h) - thesis.position(s - h)) / (2 * h)
    n = thesis.normal(s)
    assert np.linalg.norm(n, axis=1) == pytest.approx(1.0)
    assert np.abs(np.sum(n * tangent, axis=1)).max() < 1e-6
    cross = tangent[:, 0] * n[:, 1] - tangent[:, 1] * n[:, 0]
    assert np.all(cross > 0.99)  # n is to the left of the direction of travel
    assert thesis.normal(0.0) == pytest.approx([0.0, 1.0])


def test_shapes_and_scalars(thesis):
    s = np.linspace(0.0, thesis.length, 12).reshape(3, 4)
    assert thesis.position(s).shape == (3, 4, 2)
    assert thesis.normal(s).shape == (3, 4, 2)
    assert thesis.heading(s).shape == (3, 4)
    assert thesis.to_world(s, 0.1).shape == (3, 4, 2)
    assert thesis.position(1.0).shape == (2,)
    assert np.ndim(thesis.heading(1.0)) == 0
    x, y, psi = thesis.pose(s)
    assert x.shape == y.shape == psi.shape == (3, 4)


@pytest.mark.parametrize("s", [-1e-12, 10.7233, float("nan")])
def test_outside_the_path_raises(thesis, s):
    for f in (thesis.position, thesis.heading, thesis.curvature, thesis.normal, thesis.pose):
        with pytest.raises(ValueError, match="s="):
            f(s)
    with pytest.raises(ValueError):
        thesis.to_world(np.array([1.0, s]), 0.0)


def test_exact_endpoints_allowed(thesis):
    thesis.position(0.0)
    thesis.position(thesis.length)
    thesis.to_world(thesis.length, 0.3)


def test_to_world(thesis):
    # on the first arc at s = 0.72 + pi/2 the craft heads pi/4; 0.5 m left is towards the centre (0, 2)
    p = thesis.to_world(LEAD + PI / 2, 0.5)
    on_arc = np.array([2 * math.sin(PI / 4), 2 - 2 * math.cos(PI / 4)])
    toward_centre = (np.array([0.0, 2.0]) - on_arc) / 2.0
    assert p == pytest.approx(on_arc + 0.5 * toward_centre, abs=1e-12)


def test_zero_length_segments_dropped_and_equal_neighbours_merged():
    path = Path.from_dubins(shortest_path((0.0, 0.0, 0.0), (5.0, 0.0, 0.0), 1.0), 0.0, 2.0)
    assert [s.kind for s in path.segments] == ["S"]
    assert path.length == pytest.approx(7.0)
    assert path.switch_points == pytest.approx([0.0, 7.0])
    path = Path((0, 0, 0), (Segment("L", 1.0, 0.5), Segment("S", 0.0, 0.0), Segment("L", 2.0, 0.5)))
    assert len(path.segments) == 1 and path.segments[0].length == 3.0


def test_extended(thesis):
    longer = thesis.extended(3.0)
    assert longer.length == pytest.approx(thesis.length + 3.0)
    assert len(longer.segments) == len(thesis.segments)  # the last straight continues
    assert longer.switch_points[:-1] == pytest.approx(thesis.switch_points[:-1])
    s = np.linspace(0.0, thesis.length, 50)
    assert longer.position(s) == pytest.approx(thesis.position(s), abs=1e-12)
    assert longer.position(longer.length) == pytest.approx([-LEAD - 3.0, 7.0], abs=1e-12)
    assert thesis.length == pytest.approx(2 * LEAD + 2 * PI + 3.0)  # unchanged
    arc_end = Path((0, 0, 0), (Segment("L", 1.0, 1.0),)).extended(2.0)
    assert [s.kind for s in arc_end.segments] == ["L", "S"]
    assert arc_end.heading(arc_end.length) == pytest.approx(1.0)


def test_sample(thesis):
    pts = thesis.sample(101)
    assert pts.shape == (101, 2)
    assert pts[0] == pytest.approx([-LEAD, 0.0]) and pts[-1] == pytest.approx([-LEAD, 7.0])
    gaps = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    assert gaps.max() <= thesis.length / 100 + 1e-12  # chords never exceed the arc length
    with pytest.raises(ValueError):
        thesis.sample(1)


def test_bad_construction():
    with pytest.raises(ArgumentError) as err:
        Path((0.0, float("nan"), 0.0), (Segment("S", 1.0, 0.0),))
    assert err.value.field.split("[")[0] == "start_pose"
    with pytest.raises(ArgumentError) as err:
        Path((0.0, 0.0, 0.0), (Segment("S", 0.0, 0.0),))
    assert err.value.field == "segments"
    dubins = shortest_path((0.0, 0.0, 0.0), (0.0, 7.0, PI), R)
    with pytest.raises(ArgumentError) as err:
        Path.from_dubins(dubins, -0.1, 0.72)
    assert err.value.field == "lead_in"
    with pytest.raises(ArgumentError) as err:
        Path.from_dubins(dubins, 0.72, float("inf"))
    assert err.value.field == "lead_out"


# --- projection -----------------------------------------------------------

@settings(max_examples=300, deadline=None)
@given(st.floats(0.0, 1.0, exclude_min=True, exclude_max=True), st.floats(-0.9 * R, 0.9 * R))
def test_round_trip(frac, d):
    path = THESIS
    s = frac * path.length
    proj = path.project(path.to_world(s, d)[None, :])
    assert proj.status[0] == OK
    assert proj.s[0] == pytest.approx(s, abs=1e-9)
    assert proj.d[0] == pytest.approx(d, abs=1e-9)


THESIS = thesis_path()


def test_round_trip_many_at_once(thesis):
    rng = np.random.default_rng(7)
    s = rng.uniform(0.0, thesis.length, 5000)
    d = rng.uniform(-0.9 * R, 0.9 * R, 5000)
    proj = thesis.project(thesis.to_world(s, d))
    assert np.all(proj.status == OK)
    assert np.abs(proj.s - s).max() < 1e-9 and np.abs(proj.d - d).max() < 1e-9
    assert np.abs(proj.psi - thesis.heading(s)).max() < 1e-9
    back = thesis.to_world(proj.s, proj.d)
    assert np.abs(back - thesis.to_world(s, d)).max() < 1e-9


def test_exact_projection_agrees_with_brute_force(thesis):
    n_dense = 200_001
    dense_s = np.linspace(0.0, thesis.length, n_dense)
    dense = thesis.position(dense_s)
    ds = dense_s[1]
    rng = np.random.default_rng(3)
    pts = rng.uniform([-3.0, -2.5], [4.5, 9.5], size=(300, 2))
    proj = thesis.project(pts)
    foot = thesis.position(proj.s)
    exact = np.linalg.norm(pts - foot, axis=1)
    for k, p in enumerate(pts):
        dist = np.hypot(dense[:, 0] - p[0], dense[:, 1] - p[1])
        j = int(np.argmin(dist))
        assert exact[k] <= dist[j] + 1e-12  # the exact answer is never beaten by a sample
        assert dist[j] <= exact[k] + ds  # and a sample lies within the resolution of it
        if proj.status[k] == OK:
            assert abs(proj.s[k] - dense_s[j]) < 1e-3
            assert abs(proj.d[k]) == pytest.approx(exact[k], abs=1e-9)
    assert np.any(proj.status == OK) and np.any(proj.status == BEFORE_START)


def test_ok_points_satisfy_the_frenet_map(thesis):
    rng = np.random.default_rng(11)
    pts = rng.uniform([-3.0, -2.5], [4.5, 9.5], size=(2000, 2))
    proj = thesis.project(pts)
    ok = proj.status == OK
    assert ok.sum() > 1000
    assert np.abs(thesis.to_world(proj.s[ok], proj.d[ok]) - pts[ok]).max() < 1e-9
    assert np.all(1.0 - proj.d[ok] * thesis.curvature(proj.s[ok]) > 0.0)  # never past a centre


def test_d_sign_is_positive_to_the_left(thesis):
    assert thesis.to_path_coords(-0.3, 0.4) == pytest.approx((0.42, 0.4))
    assert thesis.to_path_coords(-0.3, -0.4) == pytest.approx((0.42, -0.4))
    # on the middle straight (heading +y) left is -x
    s, d = thesis.to_path_coords(1.5, 3.5)
    assert (s, d) == pytest.approx((LEAD + PI + 1.5, 0.5))


def test_before_start_and_after_end(thesis):
    proj = thesis.project(np.array([[-1.0, 0.1], [-1.0, 6.9], [-0.72, 0.3], [-0.72, 6.5]]))
    assert list(proj.status) == [BEFORE_START, AFTER_END, OK, OK]
    assert proj.s[0] == 0.0 and proj.s[1] == pytest.approx(thesis.length)
    assert proj.s[2:] == pytest.approx([0.0, thesis.length])
    with pytest.raises(PathDomainError) as err:
        thesis.to_path_coords(-1.0, 0.1)
    assert err.value.reason == "before_start"
    with pytest.raises(PathDomainError) as err:
        thesis.to_path_coords(-1.0, 6.9)
    assert err.value.reason == "after_end"


def test_arc_centres_are_not_unique(thesis):
    # the Dubins start is at (0, 0) heading 0 with R = 2: the first arc is centred
    # at (0, 2); the second, entered at (2, 5) heading +y, at (0, 5)
    proj = thesis.project(np.array([[0.0, 2.0], [0.0, 5.0]]))
    assert list(proj.status) == [NOT_UNIQUE, NOT_UNIQUE]
    with pytest.raises(PathDomainError) as err:
        thesis.to_path_coords(0.0, 2.0)
    assert err.value.reason == "not_unique"
    # a micrometre away the answer is unique again (on the arc, 45 degrees in)
    off = 1e-6 * np.array([math.cos(-PI / 4), math.sin(-PI / 4)])
    s, d = thesis.to_path_coords(*(np.array([0.0, 2.0]) + off))
    assert s == pytest.approx(LEAD + PI / 2, abs=1e-6)
    assert d == pytest.approx(R - 1e-6, abs=1e-9)


def test_centre_of_a_lone_arc_is_not_unique():
    # every point of the arc, its two ends included, is 1 m from the centre (0, 1)
    arc = Path((0.0, 0.0, 0.0), (Segment("L", PI / 2, 1.0),))
    assert arc.project(np.array([0.0, 1.0])).status == NOT_UNIQUE
    s, d = arc.to_path_coords(1e-6 * math.cos(-PI / 4), 1.0 + 1e-6 * math.sin(-PI / 4))
    assert (s, d) == pytest.approx((PI / 4, 1.0 - 1e-6), abs=1e-9)


@pytest.mark.parametrize("offset", [0.0, 1e-7, -1e-7, 1e-5, -1e-5, 1e-3, -1e-3])
@pytest.mark.parametrize("d", [1.9, 0.5, -0.5, -3.0])
def test_points_beside_a_switch_point_are_unique(thesis, offset, d):
    # near a straight/arc boundary both segments offer almost equally near points;
    # they are one nearest point, not two
    for switch in thesis.switch_points[1:-1]:
        s = switch + offset
        proj = thesis.project(thesis.to_world(s, d)[None, :])
        assert proj.status[0] == OK
        assert proj.s[0] == pytest.approx(s, abs=1e-9) and proj.d[0] == pytest.approx(d, abs=1e-9)


def test_equidistant_legs_are_not_unique():
    path = u_turn()
    proj = path.project(np.array([[5.0, 0.5], [5.0, 0.4], [5.0, 0.6]]))
    assert list(proj.status) == [NOT_UNIQUE, OK, OK]
    assert proj.s[1] == pytest.approx(5.0) and proj.d[1] == pytest.approx(0.4)
    far = 10.0 + PI / 2 + 5.0  # the upper leg runs back, so x = 5 is 5 m into it
    assert proj.s[2] == pytest.approx(far) and proj.d[2] == pytest.approx(0.4)


def test_single_point_projection(thesis):
    proj = thesis.project(np.array([-0.3, 0.4]))
    assert isinstance(proj, Projection)
    assert np.ndim(proj.s) == 0 and proj.status == OK
    assert float(proj.s) == pytest.approx(0.42)


def test_bad_projection_input(thesis):
    with pytest.raises(ValueError):
        thesis.project(np.array([[0.0, float("nan")]]))
    with pytest.raises(ValueError):
        thesis.project(np.zeros((3, 3)))
    with pytest.raises(ValueError):
        thesis.project(np.zeros((1, 2)), s_guess=np.zeros(1))
    with pytest.raises(ValueError):
        thesis.project(np.zeros((1, 2)), s_guess=np.zeros(1), window=0.0)


# --- windowed projection --------------------------------------------------

def test_window_picks_the_local_leg():
    path = u_turn()
    pts = np.array([[5.0, 0.6], [3.0, 0.5]])  # globally nearer the upper leg / on the mid line
    glob = path.project(pts)
    assert glob.s[0] == pytest.approx(10.0 + PI / 2 + 5.0) and glob.status[1] == NOT_UNIQUE
    local = path.project(pts, s_guess=np.array([5.2, 2.9]), window=1.0)
    assert list(local.status) == [OK, OK]
    assert local.s == pytest.approx([5.0, 3.0])
    assert local.d == pytest.approx([0.6, 0.5])
    assert path.to_path_coords(5.0, 0.6, s_guess=5.2, window=1.0) == pytest.approx((5.0, 0.6))


def test_window_edge_falls_back_to_the_whole_path():
    path = u_turn()
    # the guess is 3 m off with a 1 m window: the windowed answer would sit on the
    # window edge at s = 7, so the whole path is searched
    proj = path.project(np.array([[4.0, 0.2]]), s_guess=np.array([8.0]), window=1.0)
    assert proj.status[0] == OK and proj.s[0] == pytest.approx(4.0) and proj.d[0] == pytest.approx(0.2)
    # a window entirely off the path behaves the same way
    proj = path.project(np.array([[4.0, 0.2]]), s_guess=np.array([-50.0]), window=1.0)
    assert proj.s[0] == pytest.approx(4.0) and proj.psi[0] == path.heading(proj.s[0])   # the whole search's heading


def test_window_at_the_path_start_still_reports_before_start(thesis):
    proj = thesis.project(np.array([[-1.0, 0.1]]), s_guess=np.array([0.1]), window=0.5)
    assert proj.status[0] == BEFORE_START


def test_windowed_equals_global_where_unambiguous(thesis):
    rng = np.random.default_rng(5)
    s = rng.uniform(0.0, thesis.length, 1000)
    d = rng.uniform(-0.9 * R, 0.9 * R, 1000)
    pts = thesis.to_world(s, d)
    local = thesis.project(pts, s_guess=s + rng.uniform(-0.3, 0.3, 1000), window=0.5)
    assert np.all(local.status == OK)
    assert np.abs(local.s - s).max() < 1e-9 and np.abs(local.d - d).max() < 1e-9
    assert np.array_equal(local.psi, thesis.heading(local.s))


# --- the whole-path search skips the segments no nearest point lies on ------

def _loop_path():
    """Arcs of every sweep class: under a half turn, over one, and over a full turn."""
    return Path((0.0, 0.0, 0.3), (Segment("L", 2.0, 0.5), Segment("S", 1.0, 0.0), Segment("R", 9.0, -0.8),
                                  Segment("L", 14.0, 0.5), Segment("S", 2.0, 0.0)))


def _points_around(path, n, seed):
    """n random points (n, 2) in the path's bounding box widened by 3 m."""
    lo, hi = path.sample(400).min(axis=0) - 3.0, path.sample(400).max(axis=0) + 3.0
    return np.random.default_rng(seed).uniform(lo, hi, size=(n, 2))


@pytest.mark.parametrize("path", [THESIS, u_turn(), _loop_path()], ids=["thesis", "u_turn", "loops"])
def test_segment_distances_agree_with_dense_samples(path):
    pts = _points_around(path, 400, 17)
    cheap = path._segment_distances(np.ascontiguousarray(pts.T))
    for i, (s0, s1) in enumerate(zip(path.switch_points[:-1], path.switch_points[1:])):
        dense = path.position(np.linspace(s0, s1, 20_001))
        brute = np.min(np.hypot(dense[:, None, 0] - pts[:, 0], dense[:, None, 1] - pts[:, 1]), axis=0)
        step = (s1 - s0) / 20_000
        assert np.all(cheap[i] <= brute + 1e-12) and np.all(brute <= cheap[i] + step)


@pytest.mark.parametrize("path", [THESIS, u_turn(), _loop_path()], ids=["thesis", "u_turn", "loops"])
def test_whole_path_search_equals_the_search_over_every_candidate(path, monkeypatch):
    rng = np.random.default_rng(23)
    n = 3000
    s = rng.uniform(-0.5, path.length + 0.5, n)
    pts = path.to_world(np.clip(s, 0.0, path.length), rng.normal(0.0, rng.choice([0.05, 1.0, 3.0], n)))
    pts[:40] = path.to_world(path.switch_points[rng.integers(0, len(path.switch_points), 40)],
                             rng.normal(0.0, 1.0, 40))                    # beside switch points: ties
    centres = [(x0 - math.sin(h) / k, y0 + math.cos(h) / k)
               for x0, y0, h, k in zip(path._x0, path._y0, path._psi0, path.segment_curvatures) if k]
    pts[40:60] = np.array(centres)[rng.integers(0, len(centres), 20)] + rng.normal(0.0, 1e-12, (20, 2))
    with_feet = path.project(pts)
    xy = np.ascontiguousarray(pts.T)
    feet = path._whole_feet(xy, *path._nearest(path._segment_distances(xy)))[0]
    assert 0.1 < np.isfinite(feet).mean() < 0.99 and not np.isfinite(feet[40:60]).any()   # arcs past a half turn: none
    monkeypatch.setattr(Path, "_whole_feet", lambda self, xy, nearest, one: (np.full(xy.shape[1], np.nan),) * 3)
    pruned = path.project(pts)
    monkeypatch.setattr(Path, "_candidates_whole",
                        lambda self, xy, dist: self._candidates(xy, np.zeros(xy.shape[1]), np.full(xy.shape[1], self.length)))
    every = path.project(pts)
    for got in (pruned, with_feet):      # candidates pruned, and the feet of one segment taken without them
        assert np.array_equal(got.s, every.s) and np.array_equal(got.d, every.d, equal_nan=True)
        assert np.array_equal(got.status, every.status) and np.array_equal(got.psi, every.psi, equal_nan=True)
    assert {OK, NOT_UNIQUE} <= set(pruned.status.tolist())


@pytest.mark.parametrize("path", [THESIS, u_turn(), _loop_path()], ids=["thesis", "u_turn", "loops"])
def test_nearest_segments_by_blocks_are_those_of_every_distance(path, monkeypatch):
    sigma = np.linspace(0.0, path.length, 3001)          # swept references, in order, as the tables project them
    heading = path.heading(sigma)
    swept = [path.position(sigma) + b * np.c_[-np.sin(heading), np.cos(heading)] for b in (-2.0, -0.4, 0.0, 0.7, 2.5)]
    ties = path.to_world(np.repeat(path.switch_points[1:-1], 3), np.tile([-0.5, 0.3, 1.1], len(path.segments) - 1))
    pts = np.concatenate(swept + [_points_around(path, 500, 47), ties])     # and points in no order, and ties
    xy = np.ascontiguousarray(pts.T)
    every = path._nearest(path._segment_distances(xy))
    columns = []
    inner = Path._segment_distances

    def counted(self, q):
        columns.append(q.shape[1])
        return inner(self, q)

    monkeypatch.setattr(Path, "_segment_distances", counted)
    nearest, one = path._nearest_segments(xy)
    assert np.array_equal(nearest, every[0]) and np.array_equal(one, every[1])
    blocks = -(-len(pts) // path_module.NEAREST_BLOCK)
    assert columns[0] == blocks and 0 < sum(columns[1:]) < len(pts) / 2   # most blocks decided at their first point
    assert every[1].any() and not every[1].all()                             # ties too
    few = xy[:, :20]                                   # too few points for blocks: every distance
    assert all(np.array_equal(a, b) for a, b in zip(path._nearest_segments(few), path._nearest(inner(path, few))))


@pytest.mark.parametrize("path", [THESIS, u_turn(), _loop_path()], ids=["thesis", "u_turn", "loops"])
def test_swept_points_in_closed_form_are_the_projection(path, monkeypatch):
    """``project_swept`` against ``project`` of the same points: the closed form where it holds,
    the search elsewhere (near switch points, arcs past a half turn, offsets beyond a centre)."""
    from hoverform.formation import rotate
    sigma = np.linspace(0.0, path.length, 2001)
    offsets = np.array([[0.0, 0.0], [0.35, 0.0], [-0.4, 0.3], [1.2, -0.8], [-2.0, 1.9], [0.1, 2.5], [0.0, -3.0]])
    xy = path.position(sigma) + rotate(offsets[:, None, :], path.heading(sigma))
    searched = []
    inner = Path._search

    def counted(self, p, lo, hi):
        searched.append(len(p))
        return inner(self, p, lo, hi)

    monkeypatch.setattr(Path, "_search", counted)
    swept = path.project_swept(xy, sigma, offsets)
    monkeypatch.setattr(Path, "_search", inner)
    every = path.project(xy.reshape(-1, 2))
    assert np.array_equal(swept.status.ravel(), every.status)
    ok = every.status == OK
    for name in ("s", "d", "psi"):
        got, want = getattr(swept, name).ravel(), getattr(every, name)
        assert np.allclose(got[ok], want[ok], rtol=0.0, atol=1e-12), name
    n = xy.size // 2
    assert 0 < sum(searched) < (n / 2 if path is THESIS else n)     # in closed form: most of the thesis path's
    assert {OK} < set(every.status.tolist())             # and points with no unique foot (searched)


# --- a few points on windows are searched point by point, the same bit for bit ------

@pytest.mark.parametrize("path", [THESIS, u_turn(), _loop_path()], ids=["thesis", "u_turn", "loops"])
def test_windowed_search_of_a_few_points_equals_the_vectorised_search(path):
    rng = np.random.default_rng(29)
    centres = [(x0 - math.sin(h) / k, y0 + math.cos(h) / k)
               for x0, y0, h, k in zip(path._x0, path._y0, path._psi0, path.segment_curvatures) if k]
    seen = set()
    for trial in range(600):
        n = int(rng.integers(1, 6))
        s = rng.uniform(-0.3, path.length + 0.3, n)
        xy = path.to_world(np.clip(s, 0.0, path.length), rng.normal(0.0, rng.choice([1e-9, 0.05, 1.0, 3.0]), n))
        if trial % 20 == 0:
            xy[0] = centres[trial // 20 % len(centres)]          # every arc point equally near
        if trial % 20 == 1:
            xy[0] = path.to_world(path.switch_points[trial % len(path.switch_points)], 0.7)   # ties at a switch
        if trial % 20 in (2, 3):             # behind the start, past the end
            end = 0.0 if trial % 20 == 2 else path.length
            psi = float(path.heading(end))
            xy[0] = path.position(end) + (1.0 if end else -1.0) * 0.3 * np.array([math.cos(psi), math.sin(psi)])
            s[0] = end
        g = np.clip(s + rng.normal(0.0, 0.2, n), 0.0, path.length)
        w = float(rng.choice([0.05, 0.4, 2.0, 20.0]))
        few, vec = path._search_few(xy, g - w, g + w), path._search(xy, g - w, g + w)
        found = np.isfinite(vec.d)          # else nothing lies in the window: searched again on the whole path
        assert np.array_equal(np.isfinite(few.d), found)
        assert np.array_equal(few.s[found], vec.s[found]) and np.array_equal(few.d[found], vec.d[found])
        assert np.array_equal(few.status[found], vec.status[found])
        assert np.array_equal(few.psi[found], vec.psi[found])
        assert np.array_equal(vec.psi[found], path.heading(vec.s[found]))    # the heading at s, as Path.heading
        seen |= set(vec.status[found].tolist())
    assert {OK, BEFORE_START, AFTER_END, NOT_UNIQUE} <= seen


# --- a window inside one segment that holds the foot point needs no search ------

@pytest.mark.parametrize("path", [THESIS, u_turn(), _loop_path()], ids=["thesis", "u_turn", "loops"])
def test_a_foot_point_in_its_window_is_the_windowed_search_bit_for_bit(path):
    rng = np.random.default_rng(31)
    n = 4000
    s = rng.uniform(-0.3, path.length + 0.3, n)
    xy = path.to_world(np.clip(s, 0.0, path.length), rng.normal(0.0, rng.choice([1e-9, 0.05, 1.0, 3.0], n)))
    xy[:40] = path.to_world(path.switch_points[rng.integers(0, len(path.switch_points), 40)], rng.normal(0.0, 1.0, 40))
    centres = [(x0 - math.sin(h) / k, y0 + math.cos(h) / k)
               for x0, y0, h, k in zip(path._x0, path._y0, path._psi0, path.segment_curvatures) if k]
    xy[40:60] = np.array(centres)[rng.integers(0, len(centres), 20)] + rng.normal(0.0, 1e-3, (20, 2))
    g = np.clip(s + rng.normal(0.0, 0.2, n), 0.0, path.length)
    w = rng.choice([0.05, 0.4, 2.0, 20.0], n)
    feet = path._feet(np.ascontiguousarray(xy.T), g - w, g + w)
    searched = path._search(xy, g - w, g + w)
    hit = feet.status == OK
    assert 0.1 < hit.mean() < 0.9        # windows that hold their foot, and windows too short or too long
    for name in ("s", "d", "status", "psi"):
        assert np.array_equal(getattr(feet, name)[hit], getattr(searched, name)[hit]), name
    assert not hit[40:60].any()          # near an arc's centre: searched
    # point by point, in floats: also windows that reach into farther segments
    one = [path._foot_point(*xy[k].tolist(), float(g[k] - w[k]), float(g[k] + w[k])) for k in range(n)]
    by_point = np.array([o is not None for o in one])
    assert by_point[hit].all() and by_point.sum() > hit.sum() and not by_point[40:60].any()
    for k in np.flatnonzero(by_point):
        assert one[k] == (searched.s[k], searched.d[k], OK, searched.psi[k])


@pytest.mark.parametrize("path", [THESIS, u_turn(), _loop_path()], ids=["thesis", "u_turn", "loops"])
def test_the_distance_to_one_segment_in_floats_is_the_vectorised_one(path):
    pts = _points_around(path, 300, 41)
    every = path._segment_distances(np.ascontiguousarray(pts.T))
    one = np.array([[path._distance_to_segment(i, *p.tolist()) for p in pts] for i in range(len(path.segments))])
    assert np.allclose(one, every, rtol=0.0, atol=1e-12)


@pytest.mark.parametrize("path", [THESIS, u_turn(), _loop_path()], ids=["thesis", "u_turn", "loops"])
def test_windowed_projection_is_the_same_with_and_without_foot_points(path, monkeypatch):
    rng = np.random.default_rng(37)
    for n in (0, 3, 40):              # none, point by point, and vectorised
        for _ in range(40):
            s = rng.uniform(-0.3, path.length + 0.3, n)
            xy = path.to_world(np.clip(s, 0.0, path.length), rng.normal(0.0, 1.0, n))
            g, w = np.clip(s + rng.normal(0.0, 0.3, n), 0.0, path.length), float(rng.choice([0.1, 0.5, 3.0]))
            with_feet = path.project(xy, g, w)
            with monkeypatch.context() as m:
                m.setattr(Path, "_feet", lambda self, xy, lo, hi: Projection(
                    lo, lo, np.full(len(lo), NOT_UNIQUE), lo))
                without = path.project(xy, g, w)
            for name in ("s", "d", "status", "psi"):
                assert np.array_equal(getattr(with_feet, name), getattr(without, name), equal_nan=True), name
