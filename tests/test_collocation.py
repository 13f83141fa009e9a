"""Collocation nodes, weights, differentiation and interpolation (spec 6, 12.7-8)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.polynomial import Polynomial
from numpy.polynomial import legendre as L

from hoverform.collocation import FAMILIES, INITIAL_NOT_COLLOCATED, Collocation, collocation
from hoverform.errors import ArgumentError

SMALL_N = range(2, 13)
MIN_N = {"lgl": 2, "cgl": 2, "lgr": 2, "lg": 2, "radau": 3}
CASES = [(f, n) for f in FAMILIES for n in SMALL_N if n >= MIN_N[f]]
coef = st.floats(min_value=-1.0, max_value=1.0, allow_nan=False)


def _exact_monomial_integral(k: int) -> float:
    return 2.0 / (k + 1) if k % 2 == 0 else 0.0


# ---- nodes ---------------------------------------------------------------------------


@pytest.mark.parametrize("family", FAMILIES)
@pytest.mark.parametrize("n", [2, 3, 4, 5, 12, 25, 40])
def test_nodes_ascending_start_at_minus_one(family, n):
    if n < MIN_N[family]:
        with pytest.raises(ArgumentError, match="n="):
            collocation(family, n)
        return
    c = collocation(family, n)
    assert c.n == n and c.family == family
    assert c.tau[0] == -1.0
    assert np.all(np.diff(c.tau) > 0)
    assert c.tau[-1] <= 1.0
    if family in ("lgl", "cgl"):
        assert c.tau[-1] == 1.0
        np.testing.assert_allclose(c.tau, -c.tau[::-1], atol=1e-15)
        np.testing.assert_allclose(c.weights, c.weights[::-1], rtol=1e-13)
    elif family == "radau":
        assert c.tau[-1] == pytest.approx(1.0, abs=1e-15)
    else:
        assert c.tau[-1] < 1.0
    if family in INITIAL_NOT_COLLOCATED:      # node 0 only carries the initial state
        assert c.weights[0] == 0.0 and np.all(c.weights[1:] > 0)
    else:
        assert np.all(c.weights > 0)
    assert c.weights.sum() == pytest.approx(2.0, rel=1e-13)


@pytest.mark.parametrize("n", range(2, 41))
def test_nodes_match_numpy_roots(n):
    lgl = collocation("lgl", n).tau
    interior = np.sort(L.legroots(L.legder([0] * (n - 1) + [1]))) if n > 2 else np.array([])
    np.testing.assert_allclose(lgl, np.concatenate(([-1.0], interior, [1.0])), atol=1e-13)
    lgr = collocation("lgr", n).tau
    roots = np.sort(L.legroots([0] * (n - 1) + [1, 1]))
    np.testing.assert_allclose(lgr, roots, atol=1e-13)
    cgl = collocation("cgl", n).tau
    np.testing.assert_allclose(cgl, -np.cos(np.pi * np.arange(n) / (n - 1)), atol=1e-15)


def test_lgl5_nodes_and_weights():
    c = collocation("lgl", 5)
    r = math.sqrt(3.0 / 7.0)
    np.testing.assert_allclose(c.tau, [-1.0, -r, 0.0, r, 1.0], atol=1e-15)
    np.testing.assert_allclose(c.weights, [1 / 10, 49 / 90, 32 / 45, 49 / 90, 1 / 10], rtol=1e-14)


def test_lgl_weight_formula():
    for n in SMALL_N:
        c = collocation("lgl", n)
        p = L.legval(c.tau, [0] * (n - 1) + [1])
        np.testing.assert_allclose(c.weights, 2.0 / (n * (n - 1) * p**2), rtol=1e-13)


def test_lgr_first_weight():
    for n in SMALL_N:
        assert collocation("lgr", n).weights[0] == pytest.approx(2.0 / n**2, rel=1e-14)


def test_lgr2_closed_form():
    c = collocation("lgr", 2)
    np.testing.assert_allclose(c.tau, [-1.0, 1.0 / 3.0], atol=1e-15)
    np.testing.assert_allclose(c.weights, [0.5, 1.5], rtol=1e-14)


def test_cgl_small():
    c3 = collocation("cgl", 3)
    np.testing.assert_array_equal(c3.tau, [-1.0, 0.0, 1.0])
    np.testing.assert_allclose(c3.weights, [1 / 3, 4 / 3, 1 / 3], rtol=1e-14)  # Simpson
    c5 = collocation("cgl", 5)
    h = math.cos(math.pi / 4)
    np.testing.assert_allclose(c5.tau, [-1.0, -h, 0.0, h, 1.0], atol=1e-15)
    np.testing.assert_allclose(c5.tau, [-math.cos(math.pi * k / 4) for k in range(5)], atol=1e-15)
    np.testing.assert_array_equal(collocation("cgl", 2).weights, [1.0, 1.0])  # trapezoid


@pytest.mark.parametrize("n", [3, 5, 8])
def test_erratum_7_the_lgl_nodes_are_lobatto_points(n):
    """The library's LGL nodes are -1, 1 and the roots of P'_{N-1} (Table B-1 lists the roots
    of P_N instead): P'_{N-1} vanishes at every interior node."""
    tau = collocation("lgl", n).tau
    dP = L.legder([0] * (n - 1) + [1])
    assert tau[0] == -1.0 and tau[-1] == 1.0
    np.testing.assert_allclose(L.legval(tau[1:-1], dP), 0.0, atol=1e-12)


@pytest.mark.parametrize("n", [3, 4, 7])
def test_erratum_7_the_cgl_nodes_are_chebyshev_extrema(n):
    """CGL nodes are the extrema of T_{N-1} (T' = 0 inside, |T| = 1 everywhere), not the roots of T_N
    that Table B-2's formula gives."""
    tau = collocation("cgl", n).tau
    T = np.polynomial.chebyshev.Chebyshev.basis(n - 1)
    np.testing.assert_allclose(np.abs(T(tau)), 1.0, atol=1e-12)
    np.testing.assert_allclose(T.deriv()(tau[1:-1]), 0.0, atol=1e-10)


# ---- differentiation -------------------------------------------------------------------


@pytest.mark.parametrize("family,n", CASES)
def test_D_exact_on_monomials(family, n):
    c = collocation(family, n)
    for k in range(n):
        f = c.tau**k
        df = k * c.tau ** (k - 1) if k else np.zeros(n)
        np.testing.assert_allclose(c.D @ f, df, atol=1e-11 * max(1, k))


@pytest.mark.parametrize("family,n", CASES)
def test_D_not_exact_beyond_degree(family, n):
    c = collocation(family, n)
    p = Polynomial([0] * n + [1])  # degree N: not representable
    assert np.max(np.abs(c.D @ p(c.tau) - p.deriv()(c.tau))) > 1e-3


@settings(max_examples=60, deadline=None)
@given(family=st.sampled_from(FAMILIES), n=st.integers(3, 12), data=st.data())
def test_D_exact_on_random_polynomials(family, n, data):
    c = collocation(family, n)
    p = Polynomial(data.draw(st.lists(coef, min_size=n, max_size=n)))
    np.testing.assert_allclose(c.D @ p(c.tau), p.deriv()(c.tau), atol=1e-10)


def test_D_rows_sum_to_zero():
    for family in FAMILIES:
        for n in (3, 5, 20, 40):
            assert np.max(np.abs(collocation(family, n).D.sum(axis=1))) < 1e-11


def test_D_lgl_n2():
    c = collocation("lgl", 2)
    np.testing.assert_allclose(c.D, [[-0.5, 0.5], [-0.5, 0.5]], atol=1e-15)


# ---- quadrature ------------------------------------------------------------------------


@pytest.mark.parametrize("family,n", CASES)
def test_quadrature_exact_to_degree_and_not_beyond(family, n):
    c = collocation(family, n)
    q = c.quadrature_degree
    expected = {"lgl": 2 * n - 3, "lgr": 2 * n - 2, "cgl": n - 1 if n % 2 == 0 else n, "lg": 2 * n - 3,
                "radau": 2 * n - 4}[family]
    assert q == expected and q >= n - 2
    for k in range(q + 1):
        assert c.weights @ c.tau**k == pytest.approx(_exact_monomial_integral(k), abs=1e-13)
    # One degree beyond: P_{q+1} integrates to 0 on [-1, 1]; the rule misses it clearly.
    beyond = c.weights @ L.legval(c.tau, [0] * (q + 1) + [1])
    assert abs(beyond) > 1e-3


@settings(max_examples=40, deadline=None)
@given(family=st.sampled_from(FAMILIES), n=st.integers(3, 12), data=st.data())
def test_quadrature_exact_on_random_polynomials(family, n, data):
    c = collocation(family, n)
    q = c.quadrature_degree
    p = Polynomial(data.draw(st.lists(coef, min_size=q + 1, max_size=q + 1)))
    P = p.integ()
    assert c.weights @ p(c.tau) == pytest.approx(P(1.0) - P(-1.0), abs=1e-12)


# ---- mapping to a horizon of H metres ----------------------------------------------------


@settings(max_examples=60, deadline=None)
@given(
    family=st.sampled_from(FAMILIES),
    n=st.integers(3, 10),
    s0=st.floats(-10.0, 10.0),
    H=st.floats(0.05, 5.0),
    data=st.data(),
)
def test_horizon_map_derivative_and_integral(family, n, s0, H, data):
    c = collocation(family, n)
    s = c.nodes(s0, H)
    assert s[0] == pytest.approx(s0, abs=1e-12)
    if family not in ("lgr", "lg"):      # their last node is not the end point
        assert s[-1] == pytest.approx(s0 + H, abs=1e-12)
    # Polynomial in s of degree <= N-1 (written about the horizon centre for conditioning).
    coeffs = data.draw(st.lists(coef, min_size=n, max_size=n))
    p = Polynomial(coeffs, domain=[s0, s0 + H])
    np.testing.assert_allclose(c.derivative_matrix(H) @ p(s), p.deriv()(s), atol=1e-9 * (1 + 1 / H))
    # And the weights integrate it over [s0, s0 + H].
    P = p.integ()
    assert c.quadrature_weights(H) @ p(s) == pytest.approx(P(s0 + H) - P(s0), abs=1e-10 * (1 + H))


def test_horizon_map_thesis_defaults():
    c = collocation()  # LGL, N = 5
    s = c.nodes(2.0, 0.5)
    np.testing.assert_allclose(s, 2.0 + (c.tau + 1.0) * 0.25)
    np.testing.assert_allclose(c.derivative_matrix(0.5), 4.0 * c.D)
    np.testing.assert_allclose(c.quadrature_weights(0.5).sum(), 0.5)
    # tau = 2 (s - s0) / (sf - s0) - 1 inverts the map (erratum 8).
    np.testing.assert_allclose(2.0 * (s - 2.0) / 0.5 - 1.0, c.tau, atol=1e-15)


# ---- interpolation ---------------------------------------------------------------------


@settings(max_examples=60, deadline=None)
@given(
    family=st.sampled_from(FAMILIES),
    n=st.integers(3, 12),
    data=st.data(),
)
def test_interpolation_reproduces_polynomials(family, n, data):
    c = collocation(family, n)
    p = Polynomial(data.draw(st.lists(coef, min_size=n, max_size=n)))
    t = np.array(data.draw(st.lists(st.floats(-1.5, 1.5), min_size=1, max_size=8)))
    B = c.interpolation_matrix(t)
    assert B.shape == (t.size, n)
    np.testing.assert_allclose(B @ p(c.tau), p(t), atol=1e-9)
    np.testing.assert_allclose(B.sum(axis=1), 1.0, atol=1e-9)


@pytest.mark.parametrize("family", FAMILIES)
def test_interpolation_identity_at_nodes_and_scalar(family):
    c = collocation(family, 7)
    np.testing.assert_array_equal(c.interpolation_matrix(c.tau), np.eye(7))
    assert c.interpolation_matrix(0.25).shape == (1, 7)


@pytest.mark.parametrize("family", FAMILIES)
def test_interpolation_of_many_points_is_that_of_few(family, monkeypatch):
    """Many points take the node-by-node products (the same products: equal here bit for bit, to
    rounding whatever NumPy's reduction order); a point that is a node still gets its unit row."""
    from hoverform import collocation as col

    c = collocation(family, 7)
    t = np.r_[np.random.default_rng(5).uniform(-1.5, 1.5, 600), c.tau]
    many = c.interpolation_matrix(t)
    monkeypatch.setattr(col, "MANY_POINTS", 10**9)
    np.testing.assert_allclose(many, c.interpolation_matrix(t), rtol=1e-13, atol=0)
    np.testing.assert_array_equal(many[-7:], np.eye(7))


def test_interpolation_shift_warm_start():
    # Shift a solution by a fraction of the horizon: evaluate at the shifted nodes.
    c = collocation("lgl", 8)
    H, ds = 0.5, 0.06
    s = c.nodes(0.0, H)
    f = lambda x: np.sin(3 * x) + x**2  # noqa: E731
    t_new = 2.0 * (c.nodes(ds, H) - 0.0) / H - 1.0
    np.testing.assert_allclose(c.interpolation_matrix(t_new) @ f(s), f(s + ds), atol=1e-5)


@pytest.mark.parametrize("family,n", [(f, n) for f in FAMILIES for n in (3, 7)] + [("cgl", 12)])
def test_the_interpolation_function_is_the_interpolation_matrix(family, n):
    """Its basis is interpolation_matrix's bit for bit (points on nodes, outside [-1, 1], inside),
    and Z B' holds each row of Z at the new points."""
    c = collocation(family, n)
    f = c.interpolation_function(n, 2)
    t = np.r_[c.tau[:2], c.tau[:-2] + 0.03, 1.4, -1.2][:n]
    basis, _ = f(t, np.eye(n), np.zeros((2, n)))
    np.testing.assert_array_equal(np.asarray(basis), c.interpolation_matrix(t).T)
    Z = np.random.default_rng(n).normal(size=(2, n))
    np.testing.assert_allclose(np.asarray(f(t, np.eye(n), Z)[1]), Z @ c.interpolation_matrix(t).T, rtol=0, atol=1e-12)


def test_interpolation_high_n_inside_interval():
    c = collocation("cgl", 40)
    t = np.linspace(-1, 1, 101)
    np.testing.assert_allclose(c.interpolation_matrix(t) @ np.exp(c.tau), np.exp(t), atol=1e-12)


# ---- caching, immutability, bad input ---------------------------------------------------


def test_cached_and_read_only():
    c = collocation("lgl", 5)
    assert collocation("lgl", 5) is c
    assert collocation(n=5) is c
    assert isinstance(c, Collocation)
    for a in (c.tau, c.weights, c.D):
        with pytest.raises(ValueError):
            a[0] = 3.0


@pytest.mark.parametrize("family", ["gauss", "LGL", "", None, 5])
def test_bad_family(family):
    with pytest.raises(ArgumentError) as e:
        collocation(family, 5)
    assert e.value.field == "family"
    assert "family=" in str(e.value) and "\n" not in str(e.value)


@pytest.mark.parametrize("n", [1, 0, -3, 41, 2.5, True, "5", None])
def test_bad_n_points(n):
    with pytest.raises(ArgumentError) as e:
        collocation("lgl", n)
    assert e.value.field == "n"


def test_integral_float_n_accepted():
    assert collocation("cgl", 6.0) is collocation("cgl", 6)


@pytest.mark.parametrize("H", [0.0, -1.0, float("nan"), float("inf"), "0.5"])
def test_bad_horizon(H):
    c = collocation()
    for method in (c.derivative_matrix, c.quadrature_weights, lambda h: c.nodes(0.0, h)):
        with pytest.raises(ArgumentError) as e:
            method(H)
        assert e.value.field == "H"


def test_bad_interpolation_points():
    c = collocation()
    with pytest.raises(ArgumentError):
        c.interpolation_matrix([0.0, float("nan")])
    with pytest.raises(ArgumentError):
        c.interpolation_matrix(np.zeros((2, 2)))


def test_direct_construction_validates():
    with pytest.raises(ArgumentError):
        Collocation("lgl", np.array([1.0, -1.0]), np.ones(2), np.zeros((2, 2)))
    with pytest.raises(ArgumentError):
        Collocation("lgl", np.array([-1.0, 1.0]), np.ones(3), np.zeros((2, 2)))
