"""Documented, validated dataclass fields: every parameter carries its unit and source."""

from __future__ import annotations

import dataclasses
import math
from typing import Any

from .errors import ParameterError

# Checks a field may request; each maps to (predicate, description of what is allowed).
_CHECKS = {
    "positive": (lambda x: x > 0, "must be finite and > 0"),
    "nonnegative": (lambda x: x >= 0, "must be finite and >= 0"),
    "negative": (lambda x: x < 0, "must be finite and < 0"),
    "finite": (lambda x: True, "must be finite"),
}


def quantity(default: Any, unit: str, source: str, doc: str, check: str = "finite") -> Any:
    """A dataclass field with its unit, source (paper table/equation or "assumed") and check."""
    return dataclasses.field(
        default=default, metadata={"unit": unit, "source": source, "doc": doc, "check": check}
    )


def check_number(name: str, value: Any, check: str, unit: str = "") -> float:
    """Return ``value`` as float or raise :class:`ParameterError` naming ``name``."""
    predicate, allowed = _CHECKS[check]
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        try:
            value = float(value)
        except (TypeError, ValueError):
            raise ParameterError(name, value, f"must be a number ({allowed})", unit) from None
    x = float(value)
    if not math.isfinite(x) or not predicate(x):
        raise ParameterError(name, value, allowed, unit)
    return x


def validate_fields(obj: Any, prefix: str) -> None:
    """Check every numeric field of a dataclass instance against its declared check."""
    for f in dataclasses.fields(obj):
        check = f.metadata.get("check")
        if check is None:
            continue
        value = getattr(obj, f.name)
        x = check_number(f"{prefix}.{f.name}", value, check, f.metadata.get("unit", ""))
        if x != value or type(value) is not float:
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
