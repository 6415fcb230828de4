"""The exception tree of orthosis.

Every error the package raises derives from :class:`OrthosisError`; each subclass also derives
from the builtin that fits, so ``except ValueError`` keeps working for callers who do not know
orthosis (the pattern of python-can's ``CanTimeoutError(CanError, TimeoutError)``). The native
module ``orthosis._core`` raises these classes too.
"""

from __future__ import annotations

__all__ = [
    "ConfigError",
    "FrameError",
    "LogError",
    "NumericalError",
    "OrthosisError",
    "ParameterError",
    "PlausibilityError",
    "SampleTimeError",
    "ShapeError",
]


class OrthosisError(Exception):
    """Base class of every orthosis error."""


class ParameterError(OrthosisError, ValueError):
    """A physically impossible or non-finite parameter (negative mass, zero length, NaN...)."""


class ShapeError(OrthosisError, ValueError):
    """An array argument has the wrong shape."""


class NumericalError(OrthosisError, ArithmeticError):
    """A non-finite input or an undefined result (e.g. the CoP of a zero normal force)."""


class ConfigError(OrthosisError, ValueError):
    """An invalid option, scenario, override or configuration file."""


class FrameError(OrthosisError, ValueError):
    """A CAN frame that cannot be encoded or decoded (wrong ID, length, CRC, range)."""


class LogError(OrthosisError, OSError):
    """A recording or log file that is missing, truncated or corrupt."""


class SampleTimeError(OrthosisError, ValueError):
    """A sample time that does not increase, or jumps (``Estimator.step``/``run``, recordings)."""


class PlausibilityError(OrthosisError, ValueError):
    """Input values outside their physical range (angles in degrees, forces in kg, ...)."""


def check_finite_fields(
    section: str, obj: object, names: tuple[str, ...] | None = None, *, zero_ok: bool = False
) -> None:
    """Raise :class:`ConfigError` unless each named attribute of ``obj`` is finite and > 0.

    ``names`` defaults to every ``float`` field of the dataclass ``obj``; ``zero_ok`` accepts 0
    too (>= 0). The message names ``section.name`` and the value, as a settings file spells it.
    """
    import dataclasses
    import math

    if names is None:
        fields = dataclasses.fields(obj)  # type: ignore[arg-type]
        names = tuple(f.name for f in fields if f.type in ("float", float))
    for name in names:
        value = getattr(obj, name)
        if not (math.isfinite(value) and (value >= 0.0 if zero_ok else value > 0.0)):
            bound = ">= 0" if zero_ok else "> 0"
            raise ConfigError(f"{section}.{name} must be finite and {bound}, got {value}")
