"""Formation offsets, classification (corrected Algorithm 1) and generators (spec 4, 12.1)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hoverform import formation as F
from hoverform.errors import ArgumentError
from hoverform.formation import Formation

GENERATORS = ("line", "column", "wedge", "grid")
SIZES = (1, 2, 3, 7, 64, 1000)


def _min_pairwise(p: np.ndarray) -> float:
    if len(p) < 2:
        return math.inf
    d = np.hypot(p[:, None, 0] - p[None, :, 0], p[:, None, 1] - p[None, :, 1])
    np.fill_diagonal(d, np.inf)
    return float(d.min())


def _at(deg: float, r: float = 1.0) -> Formation:
    t = math.radians(deg)
    return Formation(np.array([[r * math.cos(t), r * math.sin(t)]]))


# ---- thesis triangle -------------------------------------------------------------------


def test_thesis_triangle_offsets_and_classes():
    f = F.triangle()
    np.testing.assert_allclose(f.offsets, [[0.3464, 0.0], [-0.1732, 0.3], [-0.1732, -0.3]], atol=1e-4)
    assert f.names == ("V1", "V2", "V3")
    assert f.classify() == [("F", "C"), ("B", "L"), ("B", "R")]
    np.testing.assert_array_equal(f.k2_signs(), [1.0, -1.0, -1.0])
    np.testing.assert_allclose(f.distances, 0.6 / math.sqrt(3.0), rtol=1e-14)  # centroid
    assert f.extent_ahead == pytest.approx(0.3464, abs=1e-4)
    assert f.extent_behind == pytest.approx(0.1732, abs=1e-4)
    assert f.extent_lateral == pytest.approx(0.3)
    # Equilateral: every side 0.6 m.
    p = f.offsets
    for i, j in ((0, 1), (1, 2), (0, 2)):
        assert np.hypot(*(p[i] - p[j])) == pytest.approx(0.6, rel=1e-14)
    assert F.make("triangle", 3, 0.6) == f


@pytest.mark.parametrize("psi", [0.0, 1.0, -2.5])
def test_thesis_line_start_errors(psi):
    # Spec 9: line start errors 0.3464 m for V1 and 0.0464 m for V2, V3, by the updater's own E_kc,
    # with the abreast craft anywhere and at any heading (E_kc only sees distances to V_c).
    from hoverform import updater
    f = F.triangle()
    offsets = np.vstack([np.zeros((1, 2)), f.offsets])
    abreast = np.array([[0.0, 0.0], [0.0, 0.0], [0.0, 0.3], [0.0, -0.3]])
    c, s = math.cos(psi), math.sin(psi)
    pos = np.array([3.0, -1.0]) + abreast @ np.array([[c, s], [-s, c]])
    E = updater.ekc(pos, offsets)
    np.testing.assert_allclose(E, [0.0, 0.3464, 0.0464, 0.0464], atol=1e-4)


# ---- classification ----------------------------------------------------------------------

COMPASS = {
    0: ("F", "C"),
    45: ("F", "L"),
    90: ("C", "L"),
    135: ("B", "L"),
    180: ("B", "C"),
    225: ("B", "R"),
    270: ("C", "R"),
    315: ("F", "R"),
}


@pytest.mark.parametrize("deg,expected", sorted(COMPASS.items()))
def test_classify_compass(deg, expected):
    assert _at(deg).classify() == [expected]


def test_classify_exact_axes():
    f = Formation(np.array([[2.0, 0.0], [0.0, 2.0], [-2.0, 0.0], [0.0, -2.0], [0.0, 0.0]]))
    assert f.classify() == [("F", "C"), ("C", "L"), ("B", "C"), ("C", "R"), ("C", "C")]
    np.testing.assert_array_equal(f.k2_signs(), [1.0, 0.0, -1.0, 0.0, 0.0])


def test_erratum_350_degrees_is_front():
    # Thesis test "angle > 3pi/2 AND angle < pi/2" is never true; corrected: OR.
    assert _at(350.0).classify() == [("F", "R")]
    assert _at(10.0).classify() == [("F", "L")]
    assert _at(-10.0).classify() == [("F", "R")]


def test_classify_near_boundaries():
    eps = 1e-9
    assert _at(90.0 - math.degrees(eps)).classify() == [("F", "L")]
    assert _at(90.0 + math.degrees(eps)).classify() == [("B", "L")]
    # Rounding-level offsets from the axis count as abreast / on the axis.
    assert Formation(np.array([[1e-17, 0.3]])).classify() == [("C", "L")]
    assert Formation(np.array([[1.0, -1e-16]])).classify() == [("F", "C")]


@settings(max_examples=200, deadline=None)
@given(a=st.floats(-10, 10), b=st.floats(-10, 10))
def test_classify_matches_signs(a, b):
    if math.hypot(a, b) < 1e-3:
        return
    (fb, lr), = Formation(np.array([[a, b]])).classify()
    th = math.atan2(b, a)
    # Away from the boundaries the classes are the signs of a and b.
    if abs(math.cos(th)) > 1e-9:
        assert fb == ("F" if a > 0 else "B")
    if abs(math.sin(th)) > 1e-9:
        assert lr == ("L" if b > 0 else "R")


def test_k2_signs_generators():
    np.testing.assert_array_equal(F.line(4, 1.0).k2_signs(), 0.0)
    np.testing.assert_array_equal(F.column(4, 1.0).k2_signs(), [1.0, 1.0, -1.0, -1.0])
    w = F.wedge(5, 1.0)
    assert w.k2_signs()[0] == 1.0 and w.k2_signs()[-1] == -1.0


# ---- rotation ----------------------------------------------------------------------------


def test_rotate_to():
    f = Formation(np.array([[1.0, 0.0], [0.0, 2.0]]))
    np.testing.assert_allclose(f.rotate_to(math.pi / 2), [[0.0, 1.0], [-2.0, 0.0]], atol=1e-15)
    np.testing.assert_allclose(f.rotate_to(0.0), f.offsets)
    np.testing.assert_allclose(f.rotate_to(math.pi), -f.offsets, atol=1e-15)
    t = F.triangle()
    np.testing.assert_allclose(np.hypot(*t.rotate_to(0.7).T), t.distances, rtol=1e-14)
    with pytest.raises(ArgumentError):
        f.rotate_to(float("nan"))


# ---- generators --------------------------------------------------------------------------


@pytest.mark.parametrize("kind", GENERATORS)
@pytest.mark.parametrize("n", SIZES)
def test_generator_invariants(kind, n):
    spacing = 0.6
    f = F.make(kind, n, spacing)
    assert isinstance(f, Formation) and f.n == n and len(f.names) == n
    assert f.names[0] == "V1" and f.names[-1] == f"V{n}"
    p = f.offsets
    assert np.all(np.isfinite(p))
    assert len({tuple(r) for r in np.round(p, 9)}) == n
    assert _min_pairwise(p) >= spacing * (1 - 1e-9)
    assert f.distances.min() > 1e-3 * spacing  # nobody at V_c
    assert f.extent_ahead >= 0 and f.extent_behind >= 0 and f.extent_lateral >= 0


@pytest.mark.parametrize("n", SIZES)
def test_line_and_column_shape(n):
    s = 0.5
    ln = F.line(n, s)
    assert np.all(ln.offsets[:, 0] == 0.0)
    assert np.all(np.diff(ln.offsets[:, 1]) == pytest.approx(-s))  # V1 leftmost
    shift = 0.0 if n % 2 == 0 else s / 2  # odd n: shifted left by spacing/2
    assert ln.offsets[:, 1].mean() == pytest.approx(shift, abs=1e-9)
    co = F.column(n, s)
    assert np.all(co.offsets[:, 1] == 0.0)
    assert np.all(np.diff(co.offsets[:, 0]) == pytest.approx(-s))  # V1 in front
    assert co.offsets[:, 0].mean() == pytest.approx(shift, abs=1e-9)
    assert co.extent_ahead == pytest.approx((n - 1) / 2 * s + shift)
    assert co.extent_lateral == 0.0


@pytest.mark.parametrize("n", [2, 3, 7, 64])
def test_wedge_shape(n):
    s = 1.0
    p = F.wedge(n, s).offsets
    apex = p[0]
    assert np.argmax(p[:, 0]) == 0  # apex ahead
    rel = p[1:] - apex
    # Every other member on a 45 degree arm behind the apex: |db| == -da.
    np.testing.assert_allclose(np.abs(rel[:, 1]), -rel[:, 0], atol=1e-12)
    assert np.all(rel[0::2, 1] > 0) and np.all(rel[1::2, 1] < 0)  # V2 left, V3 right, ...
    if n % 2 == 1:  # symmetric: apex on the centreline, centroid at V_c
        assert apex[1] == pytest.approx(0.0, abs=1e-12)
    np.testing.assert_allclose(p.mean(axis=0), 0.0, atol=1e-9)


@pytest.mark.parametrize("n", [2, 3, 5, 7, 9, 10, 64])
def test_grid_shape(n):
    s = 0.4
    f = F.grid(n, s)
    p = f.offsets
    cols = math.ceil(math.sqrt(n))
    rows = math.ceil(n / cols)
    assert rows * cols >= n and cols - rows in (0, 1)
    a_levels = np.unique(np.round(p[:, 0], 9))
    assert len(a_levels) == rows
    # Front row first, each row filled left to right.
    assert np.all(np.diff(p[:, 0]) <= 1e-12)
    first = p[:cols] if n >= cols else p
    assert np.all(np.diff(first[:, 1]) < 0)
    full = rows * cols == n and rows % 2 == 1 and cols % 2 == 1
    centroid = p.mean(axis=0)
    if full:  # a member would sit at V_c: whole layout shifted spacing/2 ahead
        np.testing.assert_allclose(centroid, [s / 2, 0.0], atol=1e-9)
    else:
        np.testing.assert_allclose(centroid, 0.0, atol=1e-9)


def test_single_member_not_at_origin():
    for kind in GENERATORS:
        f = F.make(kind, 1, 2.0)
        assert f.distances[0] == pytest.approx(1.0)


def test_make_accepts_integral_float_size():
    assert F.make("line", 4.0, 1.0) == F.line(4, 1.0)


# ---- Formation validation --------------------------------------------------------------------


def test_formation_defaults_and_names():
    f = Formation([[1.0, 0.0], [-1.0, 0.0]], names=("lead", "tail"))
    assert f.names == ("lead", "tail") and f.n == 2
    assert Formation([[1.0, 0.0]]).names == ("V1",)
    with pytest.raises(ValueError):
        f.offsets[0, 0] = 5.0  # read-only
    assert hash(Formation([[1.0, 0.0]])) == hash(Formation(np.array([[1.0, 0.0]])))


def test_extents_when_all_on_one_side():
    f = Formation([[1.0, 0.5], [2.0, -0.7]])
    assert f.extent_ahead == 2.0 and f.extent_behind == 0.0 and f.extent_lateral == 0.7
    g = Formation([[-1.0, 0.5], [-2.0, 0.2]])
    assert g.extent_ahead == 0.0 and g.extent_behind == 2.0


@pytest.mark.parametrize(
    "offsets",
    [
        [[0.0, 0.0], [1.0, 1.0], [0.0, 5e-7]],  # two members at the same offset
        [[1.0, 1.0], [1.0, 1.0]],
        [[float("nan"), 0.0]],
        [[float("inf"), 0.0]],
        np.zeros((0, 2)),
        [1.0, 2.0],
        [[1.0, 2.0, 3.0]],
        [["a", "b"]],
    ],
)
def test_bad_offsets(offsets):
    with pytest.raises(ArgumentError) as e:
        Formation(offsets)
    assert e.value.field == "offsets"
    assert "\n" not in str(e.value)


def test_close_pair_detection_large():
    p = F.grid(5000, 0.5).offsets.copy()
    Formation(p)  # fine
    p[4321] = p[17] + [3e-7, -4e-7]
    with pytest.raises(ArgumentError, match="members 18 and 4322"):
        Formation(p)


def test_bad_names():
    with pytest.raises(ArgumentError) as e:
        Formation([[1.0, 0.0], [2.0, 0.0]], names=("a",))
    assert e.value.field == "names"
    with pytest.raises(ArgumentError):
        Formation([[1.0, 0.0], [2.0, 0.0]], names=("a", "a"))


@pytest.mark.parametrize(
    "args,field",
    [
        (("hexagon", 3, 0.6), "kind"),
        ((None, 3, 0.6), "kind"),
        (("triangle", 4, 0.6), "size"),
        (("line", 0, 0.6), "size"),
        (("grid", -2, 0.6), "size"),
        (("grid", 2.5, 0.6), "size"),
        (("wedge", True, 0.6), "size"),
        (("line", 3, 0.0), "spacing"),
        (("line", 3, -1.0), "spacing"),
        (("column", 3, float("nan")), "spacing"),
        (("column", 3, float("inf")), "spacing"),
        (("triangle", 3, 0.0), "spacing"),
        (("grid", 3, "1"), "spacing"),
    ],
)
def test_make_bad_input(args, field):
    with pytest.raises(ArgumentError) as e:
        F.make(*args)
    assert e.value.field == field
    assert field in str(e.value) and "\n" not in str(e.value)


def test_generator_bad_input():
    with pytest.raises(ArgumentError, match="side"):
        F.triangle(-0.6)
    with pytest.raises(ArgumentError, match="size"):
        F.wedge(0, 1.0)


@pytest.mark.parametrize("n", [1, 4, 16, 17])
def test_slot_gaps_and_their_lengths_in_floats_are_numpys(n, monkeypatch):
    """A few craft's slot gaps and vector errors, computed in floats, are NumPy's bit for bit
    (the same operations); 17 craft take NumPy's path both times."""
    from hoverform import formation, metrics

    rng = np.random.default_rng(n)
    for _ in range(50):
        pos, offsets = rng.normal(0, 3, (n, 2)), rng.normal(0, 1, (n, 2))
        psi = float(rng.uniform(-7, 7))
        probe = rng.normal(0, 1, (n, 2))
        gaps, lengths = formation.slot_gaps(pos, psi, offsets), metrics.gap_length(probe)
        monkeypatch.setattr(formation, "FEW", 0)
        monkeypatch.setattr(metrics, "FEW", 0)
        assert np.array_equal(gaps, formation.slot_gaps(pos, psi, offsets))
        assert np.array_equal(lengths, metrics.gap_length(probe))
        assert np.array_equal(gaps, formation.slots(pos[0], psi, offsets) - pos)
        monkeypatch.undo()
