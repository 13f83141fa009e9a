"""Velocity updater (thesis Algorithm 4, bounded slow-down form of eq. 3-6).

A pure function of the formation errors and the reference speeds: it knows
neither the OCP nor the plant. Craft 0 is V_c, 1..n the members.

    D_kc = |p_k - p_c|,  E_kc = |r_k| - D_kc
    E_m  = max_k |p_k - (p_c + Rot(psi_r(s_c)) r_k)|     (the vector error)
    E_m >= t1          -> OFF: every craft is commanded to stop
    t2 <= E_m < t1     -> SLOW: u_rf,i = (1 - K1_i t2) (1 + K2_i E_i) u_r,i for every craft
    otherwise          -> TRACK: u_rf,k = (1 + K2_k E_k) u_r,k, V_c keeps u_r (K2 of V_c is 0)

Safety (t1, t2) decides on the vector error, which sees a member displaced in
any direction; the thesis's E_m = max |E_kc| cannot see one that slides
perpendicular to r_k. Since | |r_k| - D_kc | <= |p_k - p_c - Rot r_k| (triangle
inequality), this E_m is the larger of the two, so every stop the thesis would
make is made here too.

The shaping error E_k (``cfg.error``) is E_kc (``ekc``, the thesis's, with K2
signed + ahead of V_c and - behind) or the distance of each member behind its
slot along the formation's heading (``along_track``, one positive K2 for all).

Two settings of the config depart from Algorithm 4 where the closed loop needs
it, each stated: ``slow_shape`` keeps the shape correction on in the slow-down
band (line 8 drops it; the thesis's own line start begins at E_m = 0.3464 m >
t2 and is driven into formation by K2, which line 8 would not do), and
``factor_min``/``factor_max`` clip the speed factors (the thesis warns that a
large error can ask for a negative speed; ``factor_min = 0`` is just that floor).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .config import UpdaterConfig
from .errors import ConfigError
from .formation import slot_gaps
from .metrics import gap_length

TRACK, SLOW, OFF = "track", "slow", "off"


@dataclass(frozen=True)
class Gains:
    """Per-craft gains: K1 (n + 1,) with V_c first, K2 (n + 1,) with 0 for V_c."""

    K1: np.ndarray
    K2: np.ndarray


def gains(cfg: UpdaterConfig, k2_signs: np.ndarray) -> Gains:
    """Expand the config's gains over a formation whose members have ``k2_signs`` (+1 F, -1 B, 0 C).

    With ``error = along_track`` every member's error means "behind its slot",
    so a scalar K2 is positive for all members.
    """
    n = len(k2_signs)
    if cfg.error == "along_track":
        k2_signs = np.ones(n)
    K1m = np.resize(np.asarray(cfg.K1, float), n)
    if isinstance(cfg.K2, tuple):
        K2m = np.asarray(cfg.K2, float)
        if len(K2m) != n:
            raise ConfigError("velocity_updater.K2", cfg.K2, f"needs one gain per member ({n})")
        wrong = (k2_signs * K2m < 0)
        if wrong.any():
            k = int(np.argmax(wrong))
            side = "ahead of" if k2_signs[k] > 0 else "behind"
            if cfg.error == "along_track":      # every member's error means "behind its slot"
                raise ConfigError("velocity_updater.K2", cfg.K2, f"member {k + 1}'s K2 must be >= 0 with "
                                  "velocity_updater.error=along_track (signed gains go with error=ekc)")
            raise ConfigError("velocity_updater.K2", cfg.K2,
                              f"member {k + 1} is {side} V_c, so its K2 must be {'>=' if k2_signs[k] > 0 else '<='} 0")
    else:
        K2m = cfg.K2 * k2_signs
    return Gains(K1=np.r_[cfg.K1_c, K1m], K2=np.r_[0.0, K2m])


def along_track(pos: np.ndarray, offsets: np.ndarray, psi_c: float) -> np.ndarray:
    """How far each craft is behind its slot p_c + Rot(psi_c) r_k, along the formation's heading (m)."""
    return behind(slot_gaps(pos, psi_c, offsets), psi_c)


def behind(gaps: np.ndarray, psi_c: float) -> np.ndarray:
    """``along_track`` from the slot gaps slot_k - p_k (``formation.slot_gaps``, (n, 2), m)."""
    return gaps @ np.array([math.cos(psi_c), math.sin(psi_c)])      # np.cos's, np.sin's bits


def ekc(pos: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """E_kc = |r_k| - |p_k - p_c| for every craft (0 for V_c); pos (n + 1, 2) inertial (the norms
    by ``metrics.gap_length``: np.linalg.norm's bits)."""
    return gap_length(np.asarray(offsets, dtype=float)) - gap_length(pos - pos[0])


def safety_error(verr: np.ndarray) -> float:
    """E_m (m): the largest vector formation error of the members (verr (n + 1,), V_c first)."""
    return float(verr[1:].max()) if len(verr) > 1 else 0.0


def update(E: np.ndarray, Em: float, cfg: UpdaterConfig, g: Gains) -> tuple[str, np.ndarray]:
    """(mode, speed factors u_rf / u_r per craft) from shaping errors E (n + 1,), E[0] = 0,
    and the safety error E_m (m, :func:`safety_error`)."""
    if not cfg.enabled:
        return TRACK, np.ones_like(E, dtype=float)
    if Em >= cfg.t1:
        return OFF, np.zeros_like(E, dtype=float)
    shape = np.maximum(1.0 + g.K2 * E, cfg.factor_min)          # np.clip, without its wrapper
    if cfg.factor_max is not None:
        shape = np.minimum(shape, cfg.factor_max)
    if Em >= cfg.t2:
        return SLOW, (1.0 - g.K1 * cfg.t2) * (shape if cfg.slow_shape else np.ones_like(E, dtype=float))
    return TRACK, shape
