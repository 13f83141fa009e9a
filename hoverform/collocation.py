"""Pseudospectral collocation nodes, quadrature weights and differentiation
matrices on the reference interval tau in [-1, 1] (thesis Appendix B, spec 6).

Families (every one starts at tau = -1, nodes ascending):

- ``"lgl"`` Legendre-Gauss-Lobatto: -1, the roots of P'_{N-1}, 1; weights
  2 / (N (N-1) P_{N-1}(tau)^2); quadrature exact to degree 2N-3.
- ``"cgl"`` Chebyshev-Gauss-Lobatto: tau_k = -cos(pi k / (N-1)); Clenshaw-Curtis
  weights; exact to degree N-1 (N for odd N).
- ``"lgr"`` Legendre-Gauss-Radau: -1 and the other roots of P_{N-1} + P_N;
  w_0 = 2/N^2, w_j = (1 - tau_j) / (N P_{N-1}(tau_j))^2; exact to degree 2N-2.

Two textbook transcriptions leave the initial point out of the collocation
points: the initial state is node 0 (weight 0, no dynamics there) and the
other N - 1 nodes are the collocation points:

- ``"lg"`` Legendre-Gauss: -1 and the N - 1 roots of P_{N-1} (the end point is
  not a node); exact to degree 2N-3.
- ``"radau"`` Radau IIA (flipped Radau): -1 and the N - 1 flipped LGR points,
  which end at +1; exact to degree 2N-4 (N >= 3).

A horizon of H metres of path starting at s0 maps to tau by
s = s0 + (tau + 1) H / 2 (spec 12, erratum 8), so d/ds = (2/H) d/dtau and
integral ds = (H/2) integral dtau. (The thesis's Table B-1 lists Legendre-Gauss
points, the roots of P_N, not these nodes; spec 12, erratum 7.)
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import casadi as ca
import numpy as np

from .checks import check_choice, check_int, check_real
from .errors import ArgumentError

FAMILIES = ("lgl", "cgl", "lgr", "lg", "radau")
#: families whose node 0 (tau = -1) only carries the initial state: never a collocation point
INITIAL_NOT_COLLOCATED = ("lg", "radau")
MIN_POINTS, MAX_POINTS = 2, 40
MANY_POINTS = 512      # interpolation_matrix: from here on its products are built node by node (faster)
MAX_SHIFT_POINTS = 12  # interpolation_function compiled up to here (N^3 instructions: N = 12, 6 400)
_NEWTON_MAX_ITER = 100


def _readonly(a) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.flags.writeable = False
    return a


def _check_horizon(H) -> float:
    return check_real("H", H, positive=True)


def barycentric_weights(x: np.ndarray) -> np.ndarray:
    """Barycentric weights lambda_j = 1 / prod_{k != j} (x_j - x_k) of distinct nodes x."""
    x = np.asarray(x, dtype=float)
    diff = x[:, None] - x[None, :]
    np.fill_diagonal(diff, 1.0)
    return 1.0 / np.prod(diff, axis=1)


def differentiation_matrix(x: np.ndarray) -> np.ndarray:
    """D[i, j] = L_j'(x_i) for the Lagrange basis through distinct nodes x.

    Off-diagonal (lambda_j / lambda_i) / (x_i - x_j); diagonal by negative row
    sums, so that D @ 1 = 0 to rounding.
    """
    x = np.asarray(x, dtype=float)
    lam = barycentric_weights(x)
    diff = x[:, None] - x[None, :]
    np.fill_diagonal(diff, 1.0)
    D = (lam[None, :] / lam[:, None]) / diff
    np.fill_diagonal(D, 0.0)
    np.fill_diagonal(D, -D.sum(axis=1))
    return D


def _legendre(n: int, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(P_{n-1}(x), P_n(x)) by the three-term recurrence; n >= 1."""
    p_prev, p = np.ones_like(x), x.copy()
    for k in range(1, n):
        p_prev, p = p, ((2 * k + 1) * x * p - k * p_prev) / (k + 1)
    return p_prev, p


def _newton(x: np.ndarray, step) -> np.ndarray:
    """Iterate x <- x - step(x) until the update stalls at rounding level."""
    for _ in range(_NEWTON_MAX_ITER):
        dx = step(x)
        x = x - dx
        if np.max(np.abs(dx), initial=0.0) <= 4.0 * np.finfo(float).eps:
            break
    return x


def _lgl(n: int) -> tuple[np.ndarray, np.ndarray]:
    m = n - 1  # polynomial degree: interior nodes are the roots of P'_m
    x0 = -np.cos(np.pi * np.arange(n) / m)
    interior = x0[1:-1]
    if interior.size:
        # Zeros of (x P_m - P_{m-1}) = -(1 - x^2) P'_m / m; its derivative is (m + 1) P_m.
        def step(x):
            p_prev, p = _legendre(m, x)
            return (x * p - p_prev) / ((m + 1) * p)

        interior = _newton(interior, step)
    x = np.concatenate(([-1.0], interior, [1.0]))
    _, p = _legendre(m, x)
    w = 2.0 / (m * (m + 1) * p**2)
    return x, w


def _cgl(n: int) -> tuple[np.ndarray, np.ndarray]:
    m = n - 1
    theta = np.pi * np.arange(n) / m
    x = -np.cos(theta)
    # Clenshaw-Curtis weights (Trefethen, Spectral Methods in MATLAB, clencurt).
    w = np.zeros(n)
    v = np.ones(n - 2)
    th = theta[1:-1]
    if m % 2 == 0:
        w[0] = w[-1] = 1.0 / (m * m - 1)
        for k in range(1, m // 2):
            v -= 2.0 * np.cos(2 * k * th) / (4 * k * k - 1)
        v -= np.cos(m * th) / (m * m - 1)
    else:
        w[0] = w[-1] = 1.0 / (m * m)
        for k in range(1, (m - 1) // 2 + 1):
            v -= 2.0 * np.cos(2 * k * th) / (4 * k * k - 1)
    w[1:-1] = 2.0 * v / m
    x[0], x[-1] = -1.0, 1.0
    if n % 2 == 1:
        x[n // 2] = 0.0
    return x, w


def _lgr(n: int) -> tuple[np.ndarray, np.ndarray]:
    x0 = -np.cos(2.0 * np.pi * np.arange(n) / (2 * n - 1))
    free = x0[1:]

    # Zeros of P_{n-1} + P_n (other than -1); Newton step in the form of
    # von Winckel's lgrnodes, using (1 - x^2) P_k' = k (P_{k-1} - x P_k).
    def step(x):
        p_prev, p = _legendre(n, x)
        return ((1.0 - x) / n) * (p_prev + p) / (p_prev - p)

    free = _newton(free, step)
    x = np.concatenate(([-1.0], free))
    p_prev, _ = _legendre(n, x[1:])
    w = np.empty(n)
    w[0] = 2.0 / (n * n)
    w[1:] = (1.0 - x[1:]) / (n * p_prev) ** 2
    return x, w


def _lg(n: int) -> tuple[np.ndarray, np.ndarray]:
    x, w = np.polynomial.legendre.leggauss(n - 1)
    return np.concatenate(([-1.0], x)), np.concatenate(([0.0], w))


def _radau(n: int) -> tuple[np.ndarray, np.ndarray]:
    x, w = _lgr(n - 1)
    return np.concatenate(([-1.0], -x[::-1])), np.concatenate(([0.0], w[::-1]))


_BUILDERS = {"lgl": _lgl, "cgl": _cgl, "lgr": _lgr, "lg": _lg, "radau": _radau}


@dataclass(frozen=True, eq=False)
class Collocation:
    """N collocation nodes on tau in [-1, 1] with their quadrature weights and
    differentiation matrix (dimensionless; map to a horizon with ``nodes``,
    ``derivative_matrix`` and ``quadrature_weights``). Arrays are read-only.

    ``D @ f(tau) = f'(tau)`` exactly (to rounding) for polynomials of degree <= N-1.
    """

    family: str
    tau: np.ndarray
    weights: np.ndarray
    D: np.ndarray

    def __post_init__(self):
        tau, w, D = (_readonly(a) for a in (self.tau, self.weights, self.D))
        n = tau.shape[0] if tau.ndim == 1 else -1
        if n < MIN_POINTS or w.shape != (n,) or D.shape != (n, n):
            raise ArgumentError("tau", tau.shape, "tau (N,), weights (N,) and D (N, N) need N >= 2")
        if not (np.all(np.isfinite(tau)) and np.all(np.diff(tau) > 0)):
            raise ArgumentError("tau", self.family, "must be finite and strictly ascending")
        object.__setattr__(self, "tau", tau)
        object.__setattr__(self, "weights", w)
        object.__setattr__(self, "D", D)

    @functools.cached_property
    def _barycentric(self) -> tuple[np.ndarray, np.ndarray]:
        """(lambda_j, for each j the indices k != j in order): interpolation_matrix's constants."""
        n = self.n
        return barycentric_weights(self.tau), np.array([[k for k in range(n) if k != j] for j in range(n)])

    @property
    def n(self) -> int:
        """Number of nodes N."""
        return int(self.tau.shape[0])

    @property
    def quadrature_degree(self) -> int:
        """Highest polynomial degree the weights integrate exactly on [-1, 1]."""
        n = self.n
        if self.family == "lgl":
            return 2 * n - 3
        if self.family == "lgr":
            return 2 * n - 2
        if self.family == "lg":
            return 2 * n - 3
        if self.family == "radau":
            return 2 * n - 4
        return n - 1 if n % 2 == 0 else n

    def nodes(self, s0: float, H: float) -> np.ndarray:
        """Path coordinates (m) of the nodes on [s0, s0 + H]: s0 + (tau + 1) H / 2."""
        H = _check_horizon(H)
        return float(s0) + (self.tau + 1.0) * (H / 2.0)

    def derivative_matrix(self, H: float) -> np.ndarray:
        """d/ds on a horizon of H metres: (2 / H) D, in 1/m."""
        H = _check_horizon(H)
        return (2.0 / H) * self.D

    def quadrature_weights(self, H: float) -> np.ndarray:
        """Weights (m) for integral over [s0, s0 + H] ds: weights * H / 2."""
        H = _check_horizon(H)
        return self.weights * (H / 2.0)

    def interpolation_matrix(self, tau_new) -> np.ndarray:
        """(M, N) matrix B with B[i, j] = L_j(tau_new[i]), so that B @ f(tau) is the
        interpolating polynomial at tau_new (also outside [-1, 1], e.g. to shift a
        warm start). Uses the first barycentric form lambda_j prod_{k != j}(t - tau_k);
        a point equal to a node gets that node's unit row exactly.
        """
        t = np.atleast_1d(np.asarray(tau_new, dtype=float))
        if t.ndim != 1:
            raise ArgumentError("tau_new", t.shape, "must be a scalar or a 1-D array of points")
        if not np.all(np.isfinite(t)):
            raise ArgumentError("tau_new", tau_new, "must be finite")
        lam, others = self._barycentric
        diff = t[:, None] - self.tau[None, :]
        if len(t) < MANY_POINTS:
            B = lam * np.prod(diff[:, others], axis=2)      # (M, N): prod over k != j, in order
        else:       # the same products, node by node on contiguous rows: 2-3x faster for many points
            dT, P = diff.T.copy(), np.ones((self.n, len(t)))
            for k in range(self.n):
                P[:k] *= dT[k]
                P[k + 1:] *= dT[k]
            B = (P * lam[:, None]).T.copy()
        hit = diff == 0.0
        rows = hit.any(axis=1)
        B[rows] = hit[rows].astype(float)
        return B

    def interpolation_function(self, *widths: int) -> ca.Function:
        """SX function (tau_new (N,), Z_1 (w_1, N), ...) -> (Z_1 B', ...), B = interpolation_matrix(tau_new)
        with the same products in the same order (a point on a node gets that node's values exactly):
        each Z's column j holds w values at node j, so Z B' holds them at the N points tau_new."""
        lam, others = self._barycentric
        n, tau = self.n, self.tau.tolist()
        t = ca.SX.sym("tau_new", n)
        B = ca.SX(n, n)
        for i in range(n):
            d = [t[i] - tau[k] for k in range(n)]
            hit = d[0] == 0
            for k in range(1, n):
                hit = ca.logic_or(hit, d[k] == 0)
            for j in range(n):
                prod = d[others[j][0]]
                for k in others[j][1:]:
                    prod = prod * d[k]
                B[i, j] = ca.if_else(hit, d[j] == 0, lam[j] * prod)
        Z = [ca.SX.sym(f"Z{m}", w, n) for m, w in enumerate(widths)]
        return ca.Function("interpolation", [t, *Z], [ca.mtimes(z, B.T) for z in Z])


@functools.lru_cache(maxsize=None)
def _build(family: str, n: int) -> Collocation:
    x, w = _BUILDERS[family](n)
    return Collocation(family=family, tau=x, weights=w, D=differentiation_matrix(x))


def collocation(family: str = "lgl", n: int = 5) -> Collocation:
    """The cached ``Collocation`` of ``family`` ("lgl", "cgl", "lgr") with n nodes, 2 <= n <= 40."""
    check_choice("family", family, FAMILIES)
    lo = 3 if family == "radau" else MIN_POINTS
    n = check_int("n", n)
    if not lo <= n <= MAX_POINTS:
        raise ArgumentError("n", n, f"must be in [{lo}, {MAX_POINTS}] for family {family}")
    return _build(family, n)
