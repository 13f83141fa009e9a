"""The thesis's test cases (Chapter 4) and the scaling generator (spec 9).

Every case runs on the thesis path (R = 2 m, Dubins (0, 0, 0) -> (0, 7, pi),
LSL, 0.72 m lead-in and lead-out); they differ in start and events. Impulse
positions are V_c's path length; directions are relative to the path heading.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from .config import Failure, FormationConfig, Impulse, ScenarioConfig
from .errors import ArgumentError, ConfigError
from .formation import Formation, make, triangle

IMPULSE = 1.0  # N s: a 0.19 m/s velocity change on the 5.15 kg MVWT craft (drives every member past 5 cm)


def nominal(**kw) -> ScenarioConfig:
    """Start in formation on the reference at the minimum speed; run to the end."""
    return ScenarioConfig(name="nominal", **kw)


def disturbance(magnitude: float = IMPULSE, **kw) -> ScenarioConfig:
    """Impulses (4-2-1; erratum 9: the 4.3 m impulse acts on V1)."""
    imp = (Impulse(1, 4.3, "back", magnitude), Impulse(1, 8.2, "left", magnitude),
           Impulse(2, 2.05, "right", magnitude), Impulse(3, 6.3, "forward", magnitude))
    return ScenarioConfig(name="disturbance", impulses=imp, **kw)


def line_start(**kw) -> ScenarioConfig:
    """All craft abreast at s = 0.6196 m: V1 at d = 0, V2 at +0.3, V3 at -0.3 (4-2-2)."""
    return ScenarioConfig(name="line_start", initial="line", **kw)


def failure(**kw) -> ScenarioConfig:
    """V2 stops dead at 5.55 m and can no longer actuate (4-2-3)."""
    return ScenarioConfig(name="failure", failures=(Failure(2, 5.55),), **kw)


def scaling(**kw) -> ScenarioConfig:
    """The nominal case for any formation (size set by FormationConfig), path fitted to it."""
    return ScenarioConfig(name="scaling", fit_formation=True, **kw)


def fit(sc: ScenarioConfig, form: Formation) -> ScenarioConfig:
    """The thesis's U-turn scaled to a formation: radius >= 5 x its largest member
    distance from V_c (so 1 - d kappa >= 0.8, and a column's front member does not
    cut across the turn), goal 2R + 3 m across; the lead-in holds the whole
    formation plus a 0.5 m runway (every member starts on the straight), the
    lead-out its extent ahead plus 0.5 m."""
    R = max(sc.radius, 5.0 * float(form.distances.max()))
    return replace(sc, radius=R, goal=(sc.start[0], sc.start[1] + 2 * R + 3.0, sc.start[2] + np.pi),
                   lead_in=max(sc.lead_in, form.extent_behind + form.extent_ahead + 0.5),
                   lead_out=max(sc.lead_out, form.extent_ahead + 0.5), fit_formation=False)


CASES = {"nominal": nominal, "disturbance": disturbance, "line_start": line_start,
         "failure": failure, "scaling": scaling}


def get(name: str, **kw) -> ScenarioConfig:
    if name not in CASES:
        raise ConfigError("scenario.name", name, f"unknown scenario; known: {', '.join(CASES)}")
    return CASES[name](**kw)


def formation(cfg: FormationConfig) -> Formation:
    """The Formation of a FormationConfig (the thesis triangle when kind is triangle)."""
    try:
        return triangle(cfg.spacing) if cfg.kind == "triangle" else make(cfg.kind, cfg.size, cfg.spacing)
    except ArgumentError as exc:    # the config's field (members at one offset, the triangle's side: the spacing)
        field = "spacing" if exc.field in ("offsets", "side") else exc.field
        raise ConfigError(f"formation.{field}", getattr(cfg, field, exc.value), exc.why) from None


__all__ = ["get", "fit", "CASES", "formation"]
