"""The exceptions hoverform raises on purpose.

- ``ConfigError``: a bad configuration value (one line, names the config field,
  dotted as in the Hydra config, and the value); raised by the config layer
  (hoverform.config, hoverform.run, hoverform.scenarios, the solver options).
- ``ArgumentError``: a bad argument of a library function (one line, names the
  argument and the value); the geometry and numerics modules raise it about
  their own arguments, never about a config field.
- ``PathDomainError``: a point has no (or no unique) path coordinates.
All derive from ``HoverformError`` so that callers can catch the library's own
errors in one place.
"""

from __future__ import annotations


class HoverformError(Exception):
    """Base class of every error the library raises on purpose."""


class _NamedValueError(HoverformError, ValueError):
    """``name=value: why``, always one line."""

    def __init__(self, field: str, value, why: str):
        self.field, self.value, self.why = field, value, why
        shown = str(field) if str(field).isprintable() else str(field).encode("unicode_escape").decode()
        super().__init__(f"{shown}={value!r}: {' '.join(str(why).split())}")


class ConfigError(_NamedValueError):
    """A configuration value is invalid; the message names the field and value."""


class ArgumentError(_NamedValueError):
    """An argument of a library function is invalid; ``field`` is the argument's name."""


class PathDomainError(HoverformError):
    """A point cannot be expressed in path coordinates (s, d).

    ``reason`` is one of ``"before_start"``, ``"after_end"``, ``"not_unique"``.
    """

    def __init__(self, reason: str, point, detail: str = ""):
        self.reason, self.point = reason, point
        msg = f"point {tuple(round(float(c), 6) for c in point)} has no path coordinates: {reason}"
        super().__init__(msg + (f" ({detail})" if detail else ""))
