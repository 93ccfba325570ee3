"""Input checks shared by the data loader, the model dataclasses and the public functions.

Every check raises :class:`ParameterError` with a message that names the parameter, the value
it got and what was expected, so that bad input never surfaces as a traceback from deep inside
numpy or scipy, nor as a silently wrong result.
"""
from __future__ import annotations

import dataclasses
import functools
import math
import numbers

__all__ = ["ParameterError", "CONDITIONS", "shown", "with_unit", "require", "checked",
           "field_condition", "check_dataclass", "check_kwargs"]


class ParameterError(ValueError):
    """A parameter or design value is missing, malformed or physically impossible."""


#: Largest sample count (Monte Carlo draws, joints) a study may ask for: 10 000 runs take about
#: a second; this bound keeps a mistyped count from allocating memory for hours of work.
MAX_COUNT = 200_000

#: The conditions a value can be checked against, with the words used in error messages.
CONDITIONS = {
    "positive": ("a finite number > 0", lambda v: v > 0),
    "nonnegative": ("a finite number >= 0", lambda v: v >= 0),
    "finite": ("a finite number", lambda v: True),
    "fraction": ("a finite number in (0, 1]", lambda v: 0 < v <= 1),
    "open_fraction": ("a finite number in (0, 1)", lambda v: 0 < v < 1),
    "above_one": ("a finite number > 1", lambda v: v > 1),
    "friction": ("a friction coefficient in [0, 1)", lambda v: 0 <= v < 1),
    "count": (f"a whole number in [1, {MAX_COUNT:,}]",
              lambda v: v == int(v) and 1 <= v <= MAX_COUNT),
    "seed": ("a whole number in [0, 2**63)", lambda v: v == int(v) and 0 <= v < 2 ** 63),
}
#: Conditions whose values are whole numbers: checked fields with them hold ints.
INTEGER_CONDITIONS = ("count", "seed")


#: Longest text of a value an error message shows whole.
SHOWN_CHARS = 40


def shown(value) -> str:
    """A value as an error message shows it: its repr, or for a huge number its magnitude.

    >>> shown(10 ** 400)
    '1.000e+400 (a whole number of 401 digits)'
    """
    if isinstance(value, float) and type(value) is not float:
        value = float(value)               # numpy's float64 as the number, not np.float64(…)
    text = repr(value)
    if len(text) <= SHOWN_CHARS:
        return text
    if isinstance(value, int) and not isinstance(value, bool):
        digits = str(abs(value))
        sign = "-" if value < 0 else ""
        return (f"{sign}{digits[0]}.{digits[1:4]}e+{len(digits) - 1} "
                f"(a whole number of {len(digits)} digits)")
    return text[:SHOWN_CHARS] + f"... ({len(text)} characters)"


def with_unit(value, unit: str) -> str:
    """``value unit`` for a message; a dimensionless unit ('' or '1') is left out."""
    return shown(value) + ("" if unit in ("", "1") else f" {unit}")


def require(name: str, value, condition: str = "positive", where: str = "") -> float:
    """Return ``value`` as a float if it satisfies ``condition``, else raise ParameterError.

    Parameters
    ----------
    name : str
        Name of the parameter, used in the message.
    value : object
        The value to check. Booleans are rejected: ``True`` is not a resistance.
    condition : {'positive', 'nonnegative', 'finite', 'fraction', 'above_one', 'friction'}
        What the value must satisfy.
    where : str, optional
        Context prefix for the message (a file name, a function name).
    """
    if condition not in CONDITIONS:
        raise ValueError(f"unknown condition {condition!r}; expected one of {sorted(CONDITIONS)}")
    expected, test = CONDITIONS[condition]
    # a float (numpy's too) or an int passes at once; the abstract check is slow, and the
    # sensitivity study checks half a million values
    if not (type(value) is int or isinstance(value, float)) and (
            isinstance(value, bool) or not isinstance(value, numbers.Real)):
        raise ParameterError(f"{_prefix(where)}{name} = {shown(value)}: expected {expected}, "
                             f"got a {type(value).__name__}")
    try:
        ok = math.isfinite(value) and test(value)
    except OverflowError:          # an integer too large for a float
        ok = False
    if not ok:
        raise ParameterError(f"{_prefix(where)}{name} = {shown(value)}: expected {expected}")
    return int(value) if condition in INTEGER_CONDITIONS else float(value)


def _prefix(where: str) -> str:
    return f"{where}: " if where else ""


def checked(condition: str, *, default=dataclasses.MISSING, sane: tuple | None = None):
    """A dataclass field whose value must satisfy ``condition`` (one of :data:`CONDITIONS`).

    The condition is written here, once, next to the field: :func:`check_dataclass` applies it
    when the dataclass is built, and the data loader applies the same condition to the entry of
    ``data/`` that feeds the field (naming the file and the key). ``sane`` is a range
    ``(lo, hi)`` outside which a value is almost surely a unit mistake (controller gains).
    """
    if condition not in CONDITIONS:
        raise ValueError(f"unknown condition {condition!r}; expected one of {sorted(CONDITIONS)}")
    metadata = {"condition": condition}
    if sane is not None:
        metadata["sane"] = tuple(sane)
    return dataclasses.field(default=default, metadata=metadata)


def field_condition(cls, name: str) -> tuple[str, tuple | None]:
    """The condition and sane range of the field ``name`` of the dataclass ``cls``."""
    for f in dataclasses.fields(cls):
        if f.name == name:
            if "condition" not in f.metadata:
                raise ValueError(f"{cls.__name__}.{name} has no condition (use checks.checked)")
            return f.metadata["condition"], f.metadata.get("sane")
    raise ValueError(f"{cls.__name__} has no field {name!r}")


def check_value(name: str, value, condition: str, sane: tuple | None, where: str) -> float:
    """:func:`require` plus the sane range: the whole check of one field's value."""
    value = require(name, value, condition, where)
    if sane is not None and not sane[0] <= value <= sane[1]:
        raise ParameterError(f"{_prefix(where)}{name} = {shown(value)} is outside the sane range "
                             f"[{sane[0]:g}, {sane[1]:g}]; check its unit")
    return value


def check_dataclass(obj) -> None:
    """Check every field of a (frozen) dataclass instance against its declared condition.

    The condition is the one the field was declared with (:func:`checked`). Meant to be called
    from ``__post_init__``; checked fields are converted to float in place, so
    ``MotorParams(R=1, ...)`` stores ``1.0``.
    """
    where = type(obj).__name__
    for name, condition, sane in _checked_fields(type(obj)):
        object.__setattr__(obj, name, check_value(name, getattr(obj, name), condition, sane,
                                                  where))


@functools.cache
def _checked_fields(cls) -> tuple:
    """``(name, condition, sane)`` of each checked field of the dataclass ``cls``."""
    return tuple((f.name, f.metadata["condition"], f.metadata.get("sane"))
                 for f in dataclasses.fields(cls) if "condition" in f.metadata)


def check_kwargs(function: str, given: dict, allowed) -> None:
    """Raise TypeError naming the unknown keyword arguments (misspelt options must not pass)."""
    unknown = sorted(set(given) - set(allowed))
    if unknown:
        raise TypeError(f"{function}() got unknown keyword argument(s) {unknown}; "
                        f"expected some of {sorted(allowed)}")
