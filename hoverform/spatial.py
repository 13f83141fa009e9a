"""Spatial-domain (path-length) dynamics of one craft (thesis 3-4-3, spec 5).

State xi = (u, v, r, d, e_psi): body surge/sway (m/s), yaw rate (rad/s), lateral
offset from the path (m, + left, path frame) and heading error psi - psi_r(s).
The independent variable is the path's arc length s (m).

    s'      = w / q,   w = u cos e - v sin e,   q = 1 - d kappa
    dxi/ds  = f_time(xi, U) / s'

The model is singular where s' -> 0 (at rest, or a stalled craft). The OCP
never divides: it imposes the *multiplied* form ``w dxi/ds = q f_time`` (with
``w de/ds = q r - kappa w``) together with ``w >= sdot_min q`` and
``q >= Q_MIN``, so the residual stays finite everywhere and s' > 0 is a
constraint, not an assumption. Craft that are measured below ``sdot_min`` are
handled by the controller (spec 5, ``hoverform.mpc``).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from .vehicle import VehicleParams, body_accel

N_XI = 5
Q_MIN = 0.1  # lower bound on 1 - d kappa: keeps every craft off the curve's centre


def progress_speed(xi, kappa, lib=np):
    """s' = (u cos e - v sin e) / (1 - d kappa) in m/s (spec erratum 5)."""
    u, v, _, d, e = xi[0], xi[1], xi[2], xi[3], xi[4]
    return (u * lib.cos(e) - v * lib.sin(e)) / (1 - d * kappa)


def rates(xi, U, kappa, p: VehicleParams, lib=np):
    """d xi / ds (division form): for simulation and tests, valid where s' > 0."""
    u, v, r, e = xi[0], xi[1], xi[2], xi[4]
    sd = progress_speed(xi, kappa, lib)
    du, dv, dr = body_accel(u, v, r, U[0], U[1], p)
    dd = u * lib.sin(e) + v * lib.cos(e)
    out = (du / sd, dv / sd, dr / sd, dd / sd, r / sd - kappa)
    return ca.vertcat(*out) if lib is ca else np.array(out)


def residual(xi, dxi_ds, U, kappa, p: VehicleParams):
    """Multiplied-form collocation residual (5,), zero iff the dynamics hold and s' != 0."""
    u, v, r, d, e = (xi[i] for i in range(N_XI))
    w = u * ca.cos(e) - v * ca.sin(e)
    q = 1 - d * kappa
    du, dv, dr = body_accel(u, v, r, U[0], U[1], p)
    dd = u * ca.sin(e) + v * ca.cos(e)
    rhs = ca.vertcat(q * du, q * dv, q * dr, q * dd, q * r - kappa * w)
    return w * dxi_ds - rhs, w, q
