"""Hovercraft parameters and time-domain dynamics (thesis eq. 2-7, spec 2).

State x = (x, y, psi, u, v, r): inertial position (m) and heading (rad), body
surge/sway velocities (m/s) and yaw rate (rad/s). Input U = (tau1, tau2):
thrust (N, >= 0) and yaw torque (N m). Sway is not actuated.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from types import SimpleNamespace

import casadi as ca
import numpy as np

from .errors import ConfigError

N_STATES, N_INPUTS = 6, 2


@dataclass(frozen=True)
class VehicleParams:
    """Rigid-body and actuator parameters of one craft (SI units).

    Default: the Caltech MVWT lab hovercraft (Cremean et al. 2002; Aguiar,
    Cremean and Hespanha): two 4.5 N ducted fans at a 0.123 m arm.
    """

    name: str = "mvwt"
    m: float = 5.15
    Iz: float = 0.047
    du: float = 4.5
    dv: float = 4.5
    dr: float = 0.41
    tau1_min: float = 0.0
    tau1_max: float = 4.5
    tau2_max: float = 0.55
    source: str = "Caltech MVWT (Cremean et al. 2002; Aguiar, Cremean, Hespanha)"

    def __post_init__(self):
        for k in ("name", "source"):
            if not isinstance(getattr(self, k), str):
                raise ConfigError(f"vehicle.{k}", getattr(self, k), "must be a string")
        for k in ("m", "Iz", "du", "dv", "dr", "tau1_max", "tau2_max"):
            v = getattr(self, k)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
                raise ConfigError(f"vehicle.{k}", v, "must be a finite number > 0")
        if (isinstance(self.tau1_min, bool) or not isinstance(self.tau1_min, (int, float))
                or not math.isfinite(self.tau1_min) or self.tau1_min < 0):
            raise ConfigError("vehicle.tau1_min", self.tau1_min, "must be >= 0 (the craft cannot push backwards)")
        if self.tau1_min >= self.tau1_max:
            raise ConfigError("vehicle.tau1_max", self.tau1_max, f"must exceed vehicle.tau1_min={self.tau1_min}")

    def cruise_thrust(self, speed: float) -> float:
        """Thrust (N) that holds surge ``speed`` (m/s) on a straight."""
        return self.du * speed

    def check_speed(self, speed: float, field: str = "reference.u_ref") -> None:
        """Raise ConfigError if the thrust bound cannot hold ``speed`` with a 20 % margin."""
        if self.cruise_thrust(speed) > 0.8 * self.tau1_max:
            raise ConfigError(field, speed, f"needs {self.cruise_thrust(speed):.3g} N of thrust; "
                              f"vehicle.tau1_max={self.tau1_max} leaves no 20 % margin")


PRESETS = {
    "mvwt": VehicleParams(),
    "mvwt_heavy": VehicleParams(name="mvwt_heavy", m=5.5, Iz=0.05,
                                source="MVWT with payload, m = 5.5 kg (Aguiar, Cremean, Hespanha)"),
    "micro": VehicleParams(name="micro", m=0.0583, Iz=8.8e-5, du=2.71e-2, dv=2.71e-2, dr=4.62e-5,
                           tau1_max=0.03, tau2_max=4e-4,
                           source="58 g micro hovercraft (published set quoted in the spec)"),
}

#: preset -> (node families it does not fly inside the 5 cm bound on the thesis path, why);
#: measured by ``python -m bench +experiment=presets`` (README, departures)
UNSUPPORTED = {
    "micro": (("lgl", "cgl", "lg", "radau"),
              "the 58 g craft flies every formation kind inside 5 cm only with mpc.nodes=lgr (2.5-4.6 cm); "
              "with lgl it is 6-66 cm off (column and grid end off) and with cgl up to 9.4 cm: its yaw is 17 times slower "
              "(Iz/dr = 1.9 s) and its fans 150 times weaker than the MVWT's"),
}


def body_accel(u, v, r, tau1, tau2, p: VehicleParams) -> tuple:
    """Body-frame accelerations (du/dt, dv/dt, dr/dt) of eq. 2-7 (m/s^2, rad/s^2): the one
    copy of the body dynamics, on NumPy arrays or CasADi symbols alike."""
    return (v * r - p.du / p.m * u + tau1 / p.m,
            -u * r - p.dv / p.m * v,
            -p.dr / p.Iz * r + tau2 / p.Iz)


def rates_np(x: np.ndarray, U: np.ndarray, p: VehicleParams) -> np.ndarray:
    """Time derivative of states ``x`` (..., 6) under inputs ``U`` (..., 2); NumPy, vectorised."""
    psi, u, v, r = x[..., 2], x[..., 3], x[..., 4], x[..., 5]
    c, s = np.cos(psi), np.sin(psi)
    out = np.empty(x.shape)          # filled column by column (np.moveaxis and np.stack cost more than the sums)
    out[..., 0], out[..., 1], out[..., 2] = u * c - v * s, u * s + v * c, r
    out[..., 3], out[..., 4], out[..., 5] = body_accel(u, v, r, U[..., 0], U[..., 1], p)
    return out


def rates_ca(x, U, p):
    """The same dynamics on CasADi symbols (column vectors 6x1, 2x1); ``p`` a VehicleParams or
    symbols of its numbers (``rk4_function``)."""
    psi, u, v, r = x[2], x[3], x[4], x[5]
    c, s = ca.cos(psi), ca.sin(psi)
    return ca.vertcat(u * c - v * s, u * s + v * c, r, *body_accel(u, v, r, U[0], U[1], p))


def dynamics(p: VehicleParams) -> ca.Function:
    """CasADi Function ``f(x[6], U[2]) -> dx/dt[6]``."""
    x, U = ca.SX.sym("x", N_STATES), ca.SX.sym("U", N_INPUTS)
    return ca.Function("hovercraft", [x, U], [rates_ca(x, U, p)], ["x", "U"], ["xdot"])


def rk4_step(x, U, p: VehicleParams, dt: float, substeps: int = 10, rates=rates_np):
    """Integrate ``x`` (..., 6) over ``dt`` s with inputs held (zero-order hold), RK4; on NumPy
    arrays, or (``rates=rates_ca``) on CasADi symbols of one craft."""
    h = dt / substeps
    for _ in range(substeps):
        k1 = rates(x, U, p)
        k2 = rates(x + 0.5 * h * k1, U, p)
        k3 = rates(x + 0.5 * h * k2, U, p)
        k4 = rates(x + h * k3, U, p)
        x = x + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x


#: the VehicleParams numbers the dynamics read, in ``rk4_function``'s order
DYNAMICS_PARAMS = ("m", "Iz", "du", "dv", "dr")


def rk4_function() -> ca.Function:
    """One RK4 sub-step of ``rk4_step`` for one craft as an SX function (x (6), U (2), h (s),
    the vehicle's ``DYNAMICS_PARAMS``) -> x after h: the vehicle and h are inputs, so one
    compiled library serves every vehicle and step; the same operations in the same order."""
    x, U, h = ca.SX.sym("x", N_STATES), ca.SX.sym("U", N_INPUTS), ca.SX.sym("h")
    p = ca.SX.sym("p", len(DYNAMICS_PARAMS))
    sym = SimpleNamespace(**{k: p[i] for i, k in enumerate(DYNAMICS_PARAMS)})
    return ca.Function("rk4", [x, U, h, p], [rk4_step(x, U, sym, h, 1, rates_ca)])
