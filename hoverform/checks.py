"""The value checks, once: each returns the checked value or raises ``error``
(ArgumentError: a function's argument, by default; the config layer passes
ConfigError, naming the config field) with a one-line message."""

from __future__ import annotations

import math
import numbers

from .errors import ArgumentError


def check_real(name: str, value, *, positive=False, nonneg=False, lo=None, hi=None,
               error=ArgumentError) -> float:
    """Return ``value`` as float or raise ``error`` naming ``name``."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise error(name, value, "must be a real number")
    v = float(value)
    if not math.isfinite(v):
        raise error(name, value, "must be finite")
    if positive and v <= 0:
        raise error(name, value, "must be > 0")
    if nonneg and v < 0:
        raise error(name, value, "must be >= 0")
    if lo is not None and v < lo:
        raise error(name, value, f"must be >= {lo}")
    if hi is not None and v > hi:
        raise error(name, value, f"must be <= {hi}")
    return v


def check_int(name: str, value, *, lo=None, hi=None, error=ArgumentError) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        if not isinstance(value, bool) and isinstance(value, numbers.Real) and float(value).is_integer():
            value = int(value)
        else:
            raise error(name, value, "must be an integer")
    if lo is not None and value < lo:
        raise error(name, value, f"must be >= {lo}")
    if hi is not None and value > hi:
        raise error(name, value, f"must be <= {hi}")
    return int(value)


def check_choice(name: str, value, choices, error=ArgumentError) -> str:
    if value not in choices:
        raise error(name, value, f"must be one of {', '.join(map(str, choices))}")
    return value


def check_name(name: str, value, error=ArgumentError) -> str:
    if not isinstance(value, str) or not value:
        raise error(name, value, "must be a non-empty string")
    return value


def check_bool(name: str, value, error=ArgumentError) -> bool:
    if not isinstance(value, bool):
        raise error(name, value, "must be true or false")
    return value


def check_pose(name: str, value, error=ArgumentError) -> tuple[float, float, float]:
    if isinstance(value, (str, bytes, dict)) or not hasattr(value, "__len__") or len(value) != 3:
        raise error(name, value, "must be a pose (x, y, heading)")
    return tuple(check_real(f"{name}[{i}]", v, lo=-1e9, hi=1e9, error=error) for i, v in enumerate(value))
