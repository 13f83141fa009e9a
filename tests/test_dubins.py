"""Dubins paths: the thesis case, hand-worked cases, optimality and closure."""

import math

import numpy as np
import pytest
from hypothesis import assume, example, given, settings
from hypothesis import strategies as st

from hoverform.dubins import WORDS, DubinsPath, Segment, all_paths, shortest_path, wrap_angle
from hoverform.errors import ArgumentError

PI = math.pi


def seg_lengths(path):
    return [seg.length for seg in path.segments]


def pose_error(a, b):
    return max(abs(a[0] - b[0]), abs(a[1] - b[1]), abs(float(wrap_angle(a[2] - b[2]))))


# --- hand-worked cases ----------------------------------------------------

def test_thesis_case_is_lsl_with_two_quarter_circles():
    path = shortest_path((0.0, 0.0, 0.0), (0.0, 7.0, PI), 2.0)
    assert path.word == "LSL"
    assert [s.kind for s in path.segments] == ["L", "S", "L"]
    assert seg_lengths(path) == pytest.approx([PI, 3.0, PI], abs=1e-12)
    assert [s.curvature for s in path.segments] == [0.5, 0.0, 0.5]
    assert path.length == pytest.approx(2 * PI + 3.0, abs=1e-12)
    assert round(path.length, 3) == 9.283
    # turning points by hand: (2, 2) heading pi/2 after the first quarter, (2, 5) after the straight
    assert pose_error(path.sample(PI), (2.0, 2.0, PI / 2)) < 1e-12
    assert pose_error(path.sample(PI + 3.0), (2.0, 5.0, PI / 2)) < 1e-12


def test_goal_straight_ahead_is_a_single_straight():
    path = shortest_path((1.0, 2.0, 0.3), (1.0 + 5 * math.cos(0.3), 2.0 + 5 * math.sin(0.3), 0.3), 1.0)
    assert path.word in ("LSL", "RSR")
    assert len(path.segments) == 3
    assert seg_lengths(path) == pytest.approx([0.0, 5.0, 0.0], abs=1e-9)
    assert path.length == pytest.approx(5.0, abs=1e-9)


def test_pure_left_quarter_circle():
    radius = 1.5
    path = shortest_path((0.0, 0.0, 0.0), (radius, radius, PI / 2), radius)
    assert path.length == pytest.approx(PI / 2 * radius, abs=1e-9)
    turning = [s for s in path.segments if s.length > 1e-9]
    assert len(turning) == 1 and turning[0].kind == "L"
    assert turning[0].curvature == pytest.approx(1 / radius)
    assert len(path.segments) == 3  # zero-length pieces are kept


@pytest.mark.parametrize("turn", [PI / 2, PI, 1.5 * PI, 0.3])
def test_goal_on_the_start_circle_is_one_turn(turn):
    # the goal lies on the start's own turning circle: LSL (RSR) is one arc
    radius = 1.5
    left_goal = (radius * math.sin(turn), radius * (1 - math.cos(turn)), turn)
    right_goal = (left_goal[0], -left_goal[1], -turn)
    lsl = all_paths((0.0, 0.0, 0.0), left_goal, radius)["LSL"]
    rsr = all_paths((0.0, 0.0, 0.0), right_goal, radius)["RSR"]
    for path in (lsl, rsr):
        assert path.length == pytest.approx(turn * radius, abs=1e-9)
        assert sorted(seg_lengths(path)) == pytest.approx([0.0, 0.0, turn * radius], abs=1e-9)


def test_close_reversed_goal_needs_ccc_worked_by_hand():
    # R = 1, goal 0.5 m to the left facing back: right circles centred at (0, -1)
    # and (0, 1.5), 2.5 m apart; the middle (left) circle touches both, so the
    # angle it skips is theta = 2 asin(2.5 / 4); middle arc 2 pi - theta and,
    # by symmetry, equal outer arcs with -t + p - q = -pi.
    path = shortest_path((0.0, 0.0, 0.0), (0.0, 0.5, PI), 1.0)
    theta = 2 * math.asin(2.5 / 4)
    middle = 2 * PI - theta
    outer = (middle - PI) / 2
    assert path.word == "RLR"
    assert seg_lengths(path) == pytest.approx([outer, middle, outer], abs=1e-9)


def test_goal_close_behind_facing_back_is_ccc():
    path = shortest_path((0.0, 0.0, 0.0), (-0.5, 0.0, PI), 1.0)
    assert path.word in ("LRL", "RLR")
    csc = [p.length for w, p in all_paths((0.0, 0.0, 0.0), (-0.5, 0.0, PI), 1.0).items() if "S" in w]
    assert path.length < min(csc)


@pytest.mark.parametrize(
    "goal, word",
    [
        ((0.0, 7.0, PI), "LSL"),
        ((0.0, -7.0, -PI), "RSR"),
        ((5.0, 5.0, 0.0), "LSR"),
        ((5.0, -5.0, 0.0), "RSL"),
        ((0.0, -1.0, PI), "LRL"),
        ((0.0, 1.0, PI), "RLR"),
    ],
)
def test_every_word_is_the_shortest_somewhere(goal, word):
    path = shortest_path((0.0, 0.0, 0.0), goal, 2.0)
    assert path.word == word
    others = [p.length for w, p in all_paths((0.0, 0.0, 0.0), goal, 2.0).items() if w != word]
    assert path.length < min(others) - 1e-6  # a strict winner, not a tie


def test_mirror_swaps_left_and_right():
    path = shortest_path((0.0, 0.0, 0.0), (3.0, 1.0, 2.0), 1.0)
    mirrored = shortest_path((0.0, 0.0, 0.0), (3.0, -1.0, -2.0), 1.0)
    swap = str.maketrans("LR", "RL")
    assert mirrored.word == path.word.translate(swap)
    assert seg_lengths(mirrored) == pytest.approx(seg_lengths(path), abs=1e-12)


# --- sampling -------------------------------------------------------------

def test_sample_endpoints_and_vectorised():
    path = shortest_path((1.0, -2.0, 0.4), (-3.0, 4.0, -2.5), 1.3)
    assert pose_error(path.sample(0.0), (1.0, -2.0, 0.4)) < 1e-12
    assert pose_error(path.sample(path.length), (-3.0, 4.0, -2.5)) < 1e-9
    s = np.linspace(0.0, path.length, 7)
    x, y, h = path.sample(s)
    assert x.shape == y.shape == h.shape == (7,)
    for k, sk in enumerate(s):
        assert pose_error(path.sample(float(sk)), (x[k], y[k], h[k])) < 1e-12
    assert isinstance(path.sample(0.5)[0], float)


def test_sample_heading_is_wrapped():
    path = shortest_path((0.0, 0.0, 0.0), (0.0, 7.0, PI), 2.0)
    _, _, h = path.sample(np.linspace(0.0, path.length, 200))
    assert np.all((h > -PI) & (h <= PI))
    assert path.sample(path.length)[2] == pytest.approx(PI)


@pytest.mark.parametrize("s", [-1e-9, 9.3, float("nan")])
def test_sample_outside_raises(s):
    path = shortest_path((0.0, 0.0, 0.0), (0.0, 7.0, PI), 2.0)
    with pytest.raises(ValueError, match="s="):
        path.sample(s)
    with pytest.raises(ValueError, match="s="):
        path.sample(np.array([1.0, s]))


def assert_heading_continuous(path, n=2000):
    s = np.linspace(0.0, path.length, n)
    _, _, h = path.sample(s)
    step = s[1] - s[0]
    jumps = np.abs(wrap_angle(np.diff(h)))
    assert np.all(jumps <= step / path.radius + 1e-9)


def test_heading_continuous_along_every_word():
    for path in all_paths((0.0, 0.0, 0.0), (0.5, 1.5, 2.0), 1.0).values():
        assert_heading_continuous(path)


# --- an independent check: CSC words by the tangent construction (Appendix A) ----

def _circles(start, goal, radius, word):
    """(turn sign at the start, at the goal, the centres' gap, its length) of a CSC word."""
    side = {"L": 1.0, "R": -1.0}
    s0, s1 = side[word[0]], side[word[2]]
    c0 = np.array(start[:2]) + s0 * radius * np.array([-math.sin(start[2]), math.cos(start[2])])
    c1 = np.array(goal[:2]) + s1 * radius * np.array([-math.sin(goal[2]), math.cos(goal[2])])
    gap = c1 - c0
    return s0, s1, gap, float(np.hypot(*gap))


def degenerate(start, goal, radius, word):
    """A CSC word whose tangent is ill-posed: coincident circles (any direction is a tangent:
    the library turns once, the construction may go round the circle) or touching ones of
    opposite turns (the word exists or not by rounding)."""
    s0, s1, _, dist = _circles(start, goal, radius, word)
    return dist <= 1e-6 * radius if s0 == s1 else abs(dist - 2 * radius) <= 1e-6 * radius


def csc_by_tangents(start, goal, radius, word):
    """Lengths of a CSC word from the circles and their common tangent."""
    s0, s1, gap, dist = _circles(start, goal, radius, word)
    if s0 == s1:
        straight, psi = dist, math.atan2(gap[1], gap[0])
    else:
        if dist < 2 * radius:
            return None
        straight = math.sqrt(dist**2 - 4 * radius**2)
        psi = math.atan2(gap[1], gap[0]) + s0 * math.atan2(2 * radius, straight)
    turn0 = (s0 * (psi - start[2])) % (2 * PI)
    turn1 = (s1 * (goal[2] - psi)) % (2 * PI)
    return [turn0 * radius, straight, turn1 * radius]


poses = st.tuples(
    st.floats(-10, 10), st.floats(-10, 10), st.floats(-2 * PI, 2 * PI)
)
radii = st.floats(0.1, 5.0)


def distinct(start, goal):
    return math.hypot(goal[0] - start[0], goal[1] - start[1]) > 1e-6


@settings(max_examples=200, deadline=None)
@given(poses, poses, radii)
def test_random_poses(start, goal, radius):
    assume(distinct(start, goal))
    paths = all_paths(start, goal, radius)
    best = shortest_path(start, goal, radius)
    assert best.word in paths and set(paths) <= set(WORDS)
    assert {"LSL", "RSR"} <= set(paths)  # always feasible
    assert best.length >= math.hypot(goal[0] - start[0], goal[1] - start[1]) - 1e-9
    assert all(best.length <= p.length + 1e-9 for p in paths.values())
    for word, path in paths.items():
        assert len(path.segments) == 3 and path.word == word
        assert [s.kind for s in path.segments] == list(word)
        assert pose_error(path.sample(path.length), goal) < 1e-9
        assert pose_error(path.sample(0.0), start) < 1e-12
        assert all(s.length >= 0.0 for s in path.segments)
        assert all(s.length < 2 * PI * radius for s in path.segments if s.kind != "S")


@settings(max_examples=200, deadline=None)
@given(poses, poses, radii)
@example(start=(0.0, 0.0, 0.0), goal=(7.62939453125e-06, 0.0, 7.62939453125e-06), radius=3.0)     # touching
@example(start=(0.0, 0.0, 0.0), goal=(2.2888067178428224e-05, 0.0, 7.62939453125e-06), radius=3.0)  # coincident
def test_csc_words_match_the_tangent_construction(start, goal, radius):
    assume(distinct(start, goal))
    paths = all_paths(start, goal, radius)
    for word in ("LSL", "RSR", "LSR", "RSL"):
        if degenerate(start, goal, radius, word):
            continue
        expected = csc_by_tangents(start, goal, radius, word)
        if expected is None:
            assert word not in paths
            continue
        assert word in paths
        got = seg_lengths(paths[word])
        # a turn of ~2 pi and one of ~0 are the same rounding: compare on the circle
        for g, e in zip(got, expected):
            full = 2 * PI * radius
            diff = abs(g - e) % full
            assert min(diff, full - diff) < 1e-7


@settings(max_examples=50, deadline=None)
@given(poses, poses, radii)
def test_heading_continuous_random(start, goal, radius):
    assume(distinct(start, goal))
    assert_heading_continuous(shortest_path(start, goal, radius), n=500)


# --- bad input ------------------------------------------------------------

@pytest.mark.parametrize("radius", [0.0, -1.0, float("nan"), float("inf"), True, "2"])
def test_bad_radius(radius):
    with pytest.raises(ArgumentError) as err:
        shortest_path((0.0, 0.0, 0.0), (1.0, 0.0, 0.0), radius)
    assert err.value.field == "radius"


@pytest.mark.parametrize("pose", [(0.0, 0.0), (0.0, 0.0, float("nan")), (0.0, float("inf"), 0.0), "abc", None, (0, 0, "x")])
@pytest.mark.parametrize("which", ["start", "goal"])
def test_bad_pose(pose, which):
    args = {"start": (5.0, 5.0, 0.0), "goal": (1.0, 0.0, 0.0)}
    args[which] = pose
    with pytest.raises(ArgumentError) as err:
        all_paths(args["start"], args["goal"], 1.0)
    assert err.value.field.split("[")[0] == which   # the pose, or its bad element


@pytest.mark.parametrize("goal", [(1.0, 2.0, 0.5), (1.0, 2.0, 0.5 + 2 * PI)])
def test_start_equal_to_goal(goal):
    with pytest.raises(ArgumentError) as err:
        shortest_path((1.0, 2.0, 0.5), goal, 1.0)
    assert err.value.field == "goal"


def test_same_place_other_heading_is_a_loop():
    path = shortest_path((0.0, 0.0, 0.0), (0.0, 0.0, PI / 2), 1.0)
    assert pose_error(path.sample(path.length), (0.0, 0.0, PI / 2)) < 1e-9
    assert path.length > 0


def test_segment_checks_its_curvature_sign():
    with pytest.raises(ArgumentError):
        Segment("L", 1.0, -0.5)
    with pytest.raises(ArgumentError):
        Segment("S", -1.0, 0.0)
    assert isinstance(shortest_path((0, 0, 0), (1, 0, 0), 1.0), DubinsPath)


@pytest.mark.parametrize("n", [1, 4, 16, 17])
def test_a_few_angles_wrapped_in_floats_are_numpys(n, monkeypatch):
    """wrap_angle of up to FEW angles, in floats, gives np.mod's bits, at +-pi, its multiples,
    -0.0 and NaN too; 17 angles take NumPy's path both times."""
    import hoverform.dubins as D

    rng = np.random.default_rng(n)
    edge = np.array([math.pi, -math.pi, 3 * math.pi, -0.0, 0.0, np.nan, 2 * math.pi, 1e-300])
    for _ in range(30):
        a = np.where(rng.random(n) < 0.3, rng.choice(edge, n), rng.normal(0, 10, n))
        few = wrap_angle(a)
        monkeypatch.setattr(D, "FEW", 0)
        whole = wrap_angle(a)
        monkeypatch.undo()
        assert np.array_equal(few, whole, equal_nan=True)
        assert np.array_equal(np.signbit(few), np.signbit(whole))
