"""What a closed-loop run returns, and the observer hook that sees it happen.

``RunResult.summary``: one flat dict (the figures of spec 8, no identity or
provenance: bench adds those). ``RunResult.steps``: one row per (step, craft)
(empty when the run streamed them to a :class:`StepSink`),
columns listed in ``STEP_COLUMNS`` (times in s: ``solve_time`` around
the solver call; ``t_params``/``t_solve``/``t_extract`` its breakdown;
``t_step`` the whole control step from measurement to inputs; ``mode`` the velocity
updater's: track, slow, off; ``plan`` where the inputs came from: solved, fallback,
braking, none after OFF). ``RunResult.events``: dicts with keys
``step``, ``t``, ``kind``, ``craft``, ``detail`` (impulse, failure, slow_down,
off, solver_failure, fallback, braking, stalled, domain).
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
import pandas as pd

#: per (step, craft) columns of ``RunResult.steps``; craft 0 is V_c, 1..n the members.
STEP_COLUMNS = (
    "step", "t", "craft", "virtual",
    "s", "d", "e_psi", "x", "y", "psi", "u", "v", "r", "tau1", "tau2",
    "d_ref", "u_r", "u_rf", "lat_err", "ekc", "formation_err",
    "solve_time", "iterations", "solver_ok", "solver_result", "objective",
    "t_params", "t_solve", "t_extract", "t_step", "mode", "plan", "stalled",
)
#: the columns of one value a step (the same in every craft's row): a step's record holds them
#: once (``hoverform.loop``) and the table repeats them over its craft
PER_STEP_COLUMNS = ("step", "t", "solve_time", "iterations", "solver_ok", "solver_result", "objective",
                    "t_params", "t_solve", "t_extract", "t_step", "mode", "plan")
#: ``solver_result``: converged | unconverged (stopped at its iteration or time limit;
#: its point is used when feasible) | failed | rescued (an RTI step whose QP failed,
#: solved as a full NLP) | none (no solve: braking after OFF). ``stalled``: the craft was
#: lifted to the minimum progress speed (spatial).


@dataclass
class StepData:
    """Everything known after one control step (arrays over craft, V_c first).

    ``horizon_xy``: predicted positions (n_craft, N, 2) in the inertial frame, made from
    ``horizon`` (the array itself, or what makes it: only an observer that draws it pays).
    """

    step: int
    t: float
    s_c: float
    state: np.ndarray        # (n_craft, 6): x, y, psi, u, v, r
    path_coords: np.ndarray  # (n_craft, 3): s, d, e_psi
    inputs: np.ndarray       # (n_craft, 2): tau1, tau2 applied over the next Ts
    d_ref: np.ndarray
    u_r: np.ndarray
    u_rf: np.ndarray
    lat_err: np.ndarray
    ekc: np.ndarray
    formation_err: np.ndarray
    horizon: np.ndarray | Callable[[], np.ndarray]
    solve_time: float
    iterations: int
    solver_ok: bool
    objective: float
    mode: str                # updater mode: track, slow, off
    plan: str = "none"       # where the inputs came from: solved, fallback, braking (solver), none (OFF)
    timing: dict = field(default_factory=dict)   # t_params, t_solve, t_extract (s)
    solver_result: str = "none"                  # see STEP_COLUMNS
    events: list = field(default_factory=list)

    @functools.cached_property
    def horizon_xy(self) -> np.ndarray:
        return self.horizon() if callable(self.horizon) else self.horizon


class Observer(Protocol):
    """Receives a run as it happens (bench logs to rerun through this)."""

    def on_start(self, info: dict) -> None: ...
    def on_step(self, data: StepData) -> None: ...
    def on_end(self, result: "RunResult | None", error: BaseException | None) -> None: ...


class StepSink(Protocol):
    """Takes the step table as the run makes it (bench: steps.parquet in row groups), so
    that memory does not grow with the number of steps. ``write`` gets blocks of whole
    steps as columns (``STEP_COLUMNS``, arrays of one length); ``close`` is called once
    after the last block, when the run has ended (``abort`` instead if it raised)."""

    def write(self, columns: dict) -> None: ...
    def close(self) -> None: ...
    def abort(self) -> None: ...


@dataclass
class RunResult:
    summary: dict
    steps: pd.DataFrame
    events: list
    info: dict = field(default_factory=dict)   # reference paths, formation, NLP sizes, vehicle
