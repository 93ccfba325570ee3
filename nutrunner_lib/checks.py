"""Input checks shared by the data loader, the model dataclasses and the public functions.

Every check raises :class:`ParameterError` with a message that names the parameter, the value
it got and what was expected, so that bad input never surfaces as a traceback from deep inside
numpy or scipy, nor as a silently wrong result.
"""
from __future__ import annotations

import dataclasses
import math
import numbers

__all__ = ["ParameterError", "require", "check_dataclass", "check_ranges", "check_kwargs"]


class ParameterError(ValueError):
    """A parameter or design value is missing, malformed or physically impossible."""


#: The conditions a value can be checked against, with the words used in error messages.
CONDITIONS = {
    "positive": ("a finite number > 0", lambda v: v > 0),
    "nonnegative": ("a finite number >= 0", lambda v: v >= 0),
    "finite": ("a finite number", lambda v: True),
    "fraction": ("a finite number in (0, 1]", lambda v: 0 < v <= 1),
    "above_one": ("a finite number > 1", lambda v: v > 1),
}


def require(name: str, value, condition: str = "positive", where: str = "") -> float:
    """Return ``value`` as a float if it satisfies ``condition``, else raise ParameterError.

    Parameters
    ----------
    name : str
        Name of the parameter, used in the message.
    value : object
        The value to check. Booleans are rejected: ``True`` is not a resistance.
    condition : {'positive', 'nonnegative', 'finite', 'fraction', 'above_one'}
        What the value must satisfy.
    where : str, optional
        Context prefix for the message (a file name, a function name).
    """
    if condition not in CONDITIONS:
        raise ValueError(f"unknown condition {condition!r}; expected one of {sorted(CONDITIONS)}")
    expected, test = CONDITIONS[condition]
    prefix = f"{where}: " if where else ""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ParameterError(f"{prefix}{name} = {value!r}: expected {expected}, got a "
                             f"{type(value).__name__}")
    value = float(value)
    if not math.isfinite(value) or not test(value):
        raise ParameterError(f"{prefix}{name} = {value!r}: expected {expected}")
    return value


def check_dataclass(obj, conditions: dict[str, str]) -> None:
    """Check every field of a (frozen) dataclass instance against its condition.

    Meant to be called from ``__post_init__``; fields are converted to float in place, so
    ``MotorParams(R=1, ...)`` stores ``1.0``.
    """
    where = type(obj).__name__
    for field in dataclasses.fields(obj):
        condition = conditions.get(field.name)
        if condition is None:
            continue
        value = require(field.name, getattr(obj, field.name), condition, where)
        object.__setattr__(obj, field.name, value)


def check_ranges(obj, ranges: dict[str, tuple[float, float]]) -> None:
    """Raise ValueError if a field of ``obj`` lies outside its sane range ``(lo, hi)``.

    A gain far outside the range that makes sense is almost surely a unit mistake.
    """
    for name, (lo, hi) in ranges.items():
        value = getattr(obj, name)
        if not lo <= value <= hi:
            raise ValueError(f"{type(obj).__name__}: {name} = {value!r} is outside the sane "
                             f"range [{lo}, {hi}]; check its unit")


def check_kwargs(function: str, given: dict, allowed) -> None:
    """Raise TypeError naming the unknown keyword arguments (misspelt options must not pass)."""
    unknown = sorted(set(given) - set(allowed))
    if unknown:
        raise TypeError(f"{function}() got unknown keyword argument(s) {unknown}; "
                        f"expected some of {sorted(allowed)}")
