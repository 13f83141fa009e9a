"""The simulated craft: time-domain dynamics integrated with RK4 sub-steps.

Disturbances (velocity impulses), failures and measurement noise are injected
here only: the controller sees them through ``measure()``. Frames: state (x, y, psi) is
inertial, (u, v, r) body. Craft 0 is the virtual vehicle V_c (never disturbed).
"""

from __future__ import annotations

import numpy as np

from . import codegen
from .vehicle import DYNAMICS_PARAMS, VehicleParams, rk4_function, rk4_step

DIRECTION_ANGLE = {"forward": 0.0, "back": np.pi, "left": np.pi / 2, "right": -np.pi / 2}


class Plant:
    """n_craft hovercraft; ``step(inputs, dt)`` advances all of them under zero-order hold.

    The RK4 sub-steps (``vehicle.rk4_step``) run compiled on all craft at once (``compiled``, the
    default, for two craft or more: ``rk4_function`` in SIMD lanes, ``codegen.LaneFunction``),
    else (and where it does not compile) in NumPy. A plant starts its compiler when it is made
    and waits for it at its first step, so that a first run compiles it beside its first
    control step. The two give the same bits wherever the C library's sine and cosine give
    NumPy's (measured on an AVX2 x86-64: the closed loops bit for bit)."""

    def __init__(self, vehicle: VehicleParams, state: np.ndarray, substeps: int = 10,
                 position_noise: float = 0.0, seed: int | None = 0, compiled: bool = True):
        self.vehicle, self.substeps = vehicle, substeps
        self.state = np.array(state, float)
        self.failed = np.zeros(len(self.state), bool)
        self.position_noise = position_noise
        self.rng = np.random.default_rng(seed)
        n = len(self.state)
        self._fn = rk4_function() if compiled and n >= 2 and codegen.compiler() is not None else None
        if self._fn is not None:
            codegen.prepare(self._fn, n, shared=(2, 3))      # compiled in the background
        self._rk4 = None    # the compiled sub-step, loaded at the first step
        self._params = np.array([getattr(vehicle, k) for k in DYNAMICS_PARAMS], float)
        self._h = (np.nan, None)        # (dt, its sub-step as the compiled step reads it): kept while dt holds

    @property
    def compiled(self) -> bool:
        """Whether the plant steps compiled (it waits for its compiler, the first time)."""
        if self._fn is not None:
            self._rk4 = codegen.LaneFunction.make(self._fn, len(self.state), shared=(2, 3), fallback="NumPy")
            self._fn = None
        return self._rk4 is not None

    def measure(self) -> np.ndarray:
        """The measured state: x, y of every member with Gaussian noise (m); V_c (craft 0) exact."""
        if self.position_noise == 0.0:
            return self.state
        meas = self.state.copy()
        meas[1:, :2] += self.rng.normal(0.0, self.position_noise, size=(len(meas) - 1, 2))
        return meas

    def step(self, inputs: np.ndarray, dt: float) -> np.ndarray:
        U = np.array(inputs, float)
        U[self.failed] = 0.0
        if self.compiled:
            if self._h[0] != dt:
                self._h = (dt, np.array([dt / self.substeps]))     # rk4_step's h
            x = self.state
            for _ in range(self.substeps):
                x = self._rk4(x, U, self._h[1], self._params)[0]
        else:
            x = rk4_step(self.state, U, self.vehicle, dt, self.substeps)
        x[self.failed, 3:] = 0.0      # a failed craft is stopped dead
        self.state = x
        return x

    def impulse(self, craft: int, path_heading: float, direction: str, magnitude: float) -> None:
        """Add a velocity change magnitude/m (m/s) along ``direction`` relative to the path heading."""
        ang = path_heading + DIRECTION_ANGLE[direction]
        dv_world = magnitude / self.vehicle.m * np.array([np.cos(ang), np.sin(ang)])
        psi = self.state[craft, 2]
        c, s = np.cos(psi), np.sin(psi)
        self.state[craft, 3] += c * dv_world[0] + s * dv_world[1]    # to body frame
        self.state[craft, 4] += -s * dv_world[0] + c * dv_world[1]

    def fail(self, craft: int) -> None:
        """The craft stops dead and can no longer actuate."""
        self.failed[craft] = True
        self.state[craft, 3:] = 0.0
