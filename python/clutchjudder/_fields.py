"""Documented, validated dataclass fields: every parameter carries its unit and source."""

from __future__ import annotations

import dataclasses
import math
import numbers
from typing import Any

from .errors import ParameterError

# Checks a field may request; each maps to (predicate, description of what is allowed).
_CHECKS = {
    "positive": (lambda x: x > 0, "must be finite and > 0"),
    "nonnegative": (lambda x: x >= 0, "must be finite and >= 0"),
    "negative": (lambda x: x < 0, "must be finite and < 0"),
    "finite": (lambda x: True, "must be finite"),
}


def quantity(default: Any, unit: str, source: str, doc: str, check: str = "finite",
             integer: bool = False, bounds: tuple[float, float] | None = None) -> Any:
    """A dataclass field with its unit, source (paper table/equation or "assumed") and check.

    ``integer``: the value must be integral (stored as int); ``bounds``: the closed range
    (lo, hi) it must lie in, on top of ``check``.
    """
    return dataclasses.field(
        default=default, metadata={"unit": unit, "source": source, "doc": doc, "check": check,
                                   "integer": integer, "bounds": bounds}
    )


def is_number(value: Any) -> bool:
    """True for a real number (int, float or NumPy's); False for bool, str and the rest.

    Strings are not numbers here: a TOML ``"5"`` is a mistake to report, not to guess at,
    and ``True`` for a float field is almost always a misplaced value.
    """
    t = type(value)
    if t is float or t is int:  # the common case, without the slow ABC check
        return True
    return isinstance(value, numbers.Real) and t is not bool


def as_float(value: Any) -> float:
    """A real number as float; an int too large for a float (TOML allows any) is +-inf."""
    try:
        return float(value)
    except OverflowError:
        return math.inf if value > 0 else -math.inf


def check_number(name: str, value: Any, check: str, unit: str = "", integer: bool = False,
                 bounds: tuple[float, float] | None = None) -> float | int:
    """Return ``value`` as float (int if ``integer``) or raise :class:`ParameterError`."""
    predicate, allowed = _CHECKS[check]
    if integer:
        allowed = "must be an integer" + (f" from {int(bounds[0])} to {int(bounds[1])}" if bounds
                                         else allowed.removeprefix("must be finite and"))
    elif bounds:
        allowed = f"{allowed} and in [{bounds[0]:g}, {bounds[1]:g}]"
    if not is_number(value):
        kind = "a string" if isinstance(value, str) else \
            "a boolean" if isinstance(value, bool) else type(value).__name__
        raise ParameterError(name, value, f"must be a number, not {kind} ({allowed})", unit)
    x = as_float(value)
    if not math.isfinite(x) or not predicate(x):
        raise ParameterError(name, value, allowed, unit)
    if integer and not x.is_integer():
        raise ParameterError(name, value, allowed, unit)
    if bounds and not bounds[0] <= x <= bounds[1]:
        raise ParameterError(name, value, allowed, unit)
    return int(x) if integer else x


def validate_fields(obj: Any, prefix: str) -> None:
    """Check every numeric field of a dataclass instance against its declared check."""
    for f in dataclasses.fields(obj):
        check = f.metadata.get("check")
        if check is None:
            continue
        value = getattr(obj, f.name)
        integer = f.metadata.get("integer", False)
        x = check_number(f"{prefix}.{f.name}", value, check, f.metadata.get("unit", ""),
                         integer, f.metadata.get("bounds"))
        if x != value or type(value) is not type(x):
            object.__setattr__(obj, f.name, x)


def describe_fields(obj: Any, prefix: str) -> list[dict[str, Any]]:
    """Rows of (name, value, unit, source, doc) for a dataclass's documented fields."""
    rows = []
    for f in dataclasses.fields(obj):
        if "unit" in f.metadata:
            rows.append(
                {
                    "name": f"{prefix}.{f.name}",
                    "value": getattr(obj, f.name),
                    "unit": f.metadata["unit"],
                    "source": f.metadata["source"],
                    "doc": f.metadata["doc"],
                }
            )
    return rows
