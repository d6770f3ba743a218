"""Prescribed signals of time: a sum of constant, step, ramp, sine and table terms.

A signal drives a clutch's normal force [N], a torque source [N m] or an engine map's
throttle [-]; its unit is the unit of what it drives (written "signal" in the field tables).
Each term is 0 before it starts. In TOML a signal is a bare number (a constant), one table
with ``kind = "ramp"`` (etc.), or an array of such tables (their sum).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from .._fields import as_float, is_number, quantity
from ..errors import ParameterError
from ._base import Checked, check_keys

MAX_TERMS = 64  # terms of one signal
MAX_TABLE_POINTS = 10_000  # (time, value) points of a table term
SIGNAL_UNIT = "signal"  # the unit of a value, height or amplitude: that of what the signal drives


class Term(Checked):
    """One term of a :class:`Signal`."""

    kind: ClassVar[str] = ""
    _prefix = "signal"

    def at(self, t: Any) -> np.ndarray:  # pragma: no cover - every term overrides it
        """The term's value at time(s) t [s]."""
        raise NotImplementedError

    def native(self) -> dict[str, Any]:
        """The term as the native spec's dict (``{"kind": ..., ...}``)."""
        return {"kind": self.kind, **{k: v for k, v in self._items()}}

    def to_dict(self) -> dict[str, Any]:
        return self.native()

    def _items(self) -> list[tuple[str, Any]]:
        return [(f.name, getattr(self, f.name)) for f in dataclasses.fields(self)]


@dataclass(frozen=True)
class Constant(Term):
    """``value`` at every time."""

    kind: ClassVar[str] = "constant"
    value: float = quantity(0.0, SIGNAL_UNIT, "user", "the constant value")

    def at(self, t: Any) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        return np.full_like(t, self.value)


@dataclass(frozen=True)
class Step(Term):
    """0 before ``time``, ``height`` from ``time`` on."""

    kind: ClassVar[str] = "step"
    time: float = quantity(0.0, "s", "user", "time of the step")
    height: float = quantity(0.0, SIGNAL_UNIT, "user", "height of the step")

    def at(self, t: Any) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        return np.where(t >= self.time, self.height, 0.0)


@dataclass(frozen=True)
class Ramp(Term):
    """0 before ``start``, linear to ``height`` at ``end``, ``height`` after."""

    kind: ClassVar[str] = "ramp"
    start: float = quantity(0.0, "s", "user", "time the ramp starts")
    end: float = quantity(1.0, "s", "user", "time the ramp reaches its height (> start)")
    height: float = quantity(0.0, SIGNAL_UNIT, "user", "height reached at the end")

    def _check(self) -> None:
        if not self.end > self.start:
            raise ParameterError(f"{self._prefix}.end", self.end,
                                 f"must be > start = {self.start} s", "s")

    def at(self, t: Any) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        frac = np.clip((t - self.start) / (self.end - self.start), 0.0, 1.0)
        return self.height * frac


@dataclass(frozen=True)
class Sine(Term):
    """``amplitude sin(2 pi frequency (t - start) + phase)`` from ``start``, 0 before."""

    kind: ClassVar[str] = "sine"
    amplitude: float = quantity(0.0, SIGNAL_UNIT, "user", "amplitude")
    frequency: float = quantity(1.0, "Hz", "user", "frequency", "nonnegative")
    phase: float = quantity(0.0, "rad", "user", "phase at the start")
    start: float = quantity(0.0, "s", "user", "time the sine starts")

    def at(self, t: Any) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        s = self.amplitude * np.sin(2.0 * math.pi * self.frequency * (t - self.start) + self.phase)
        return np.where(t >= self.start, s, 0.0)


@dataclass(frozen=True)
class Table(Term):
    """(time, value) points, times strictly increasing: linear between them, held beyond."""

    kind: ClassVar[str] = "table"
    points: tuple[tuple[float, float], ...] = field(default=((0.0, 0.0), (1.0, 0.0)), metadata={
        "unit": f"(s, {SIGNAL_UNIT})", "source": "user",
        "doc": "(time, value) points, linear between them, the end values held beyond"})

    def _check(self) -> None:
        name = f"{self._prefix}.points"
        pts = self.points
        if isinstance(pts, np.ndarray):
            pts = pts.tolist()
        what = f"a list of 1 to {MAX_TABLE_POINTS} (time, value) number pairs"
        if not isinstance(pts, (list, tuple)) or not 1 <= len(pts) <= MAX_TABLE_POINTS:
            raise ParameterError(name, pts, f"must be {what}")
        out: list[tuple[float, float]] = []
        for i, p in enumerate(pts):
            if not (isinstance(p, (list, tuple, np.ndarray)) and len(p) == 2 and all(map(is_number, p))):
                raise ParameterError(f"{name}[{i}]", p, f"must be a (time, value) pair of numbers; {what}")
            a, b = as_float(p[0]), as_float(p[1])
            if not (math.isfinite(a) and math.isfinite(b)):
                raise ParameterError(f"{name}[{i}]", p, "must be finite")
            if out and not a > out[-1][0]:
                raise ParameterError(f"{name}[{i}]", p,
                                     f"times must be strictly increasing (previous {out[-1][0]} s)")
            out.append((a, b))
        object.__setattr__(self, "points", tuple(out))

    def at(self, t: Any) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        x = np.array([p[0] for p in self.points])
        y = np.array([p[1] for p in self.points])
        return np.interp(t, x, y)

    def native(self) -> dict[str, Any]:
        return {"kind": "table", "time": [p[0] for p in self.points],
                "value": [p[1] for p in self.points]}

    def to_dict(self) -> dict[str, Any]:
        return {"kind": "table", "points": [list(p) for p in self.points]}


TERMS: dict[str, type[Term]] = {c.kind: c for c in (Constant, Step, Ramp, Sine, Table)}


def term_from_dict(d: Any, prefix: str = "signal") -> Term:
    """A term from its table (``kind`` and the term's fields); a bare number is a Constant."""
    if is_number(d):
        return Constant(d)
    if not isinstance(d, Mapping):
        raise ParameterError(prefix, d, "must be a number or a table with kind = "
                                        f"one of {sorted(TERMS)}")
    kind = d.get("kind")
    if kind not in TERMS:
        raise ParameterError(f"{prefix}.kind", kind, f"must be one of {sorted(TERMS)}")
    cls = TERMS[kind]
    names = {f.name for f in dataclasses.fields(cls)}
    check_keys(prefix, d, names | {"kind"})
    kwargs = {k: v for k, v in d.items() if k != "kind"}
    try:
        return cls(**kwargs)
    except ParameterError as e:
        from ._base import renamed

        raise renamed(e, "signal", prefix) from None


@dataclass(frozen=True)
class Signal:
    """A prescribed signal: the sum of its ``terms`` (at most 64).

    ``Signal(terms=(Ramp(0.0, 1.0, 5000.0),))``, or ``Signal.of(3000.0)`` for a constant.
    """

    terms: tuple[Term, ...] = ()

    def __post_init__(self) -> None:
        terms = self.terms
        if isinstance(terms, Term):
            terms = (terms,)
        if not isinstance(terms, (list, tuple)):
            raise ParameterError("signal.terms", terms, "must be a list of signal terms")
        if len(terms) > MAX_TERMS:
            raise ParameterError("signal.terms", f"{len(terms)} terms", f"at most {MAX_TERMS} terms")
        for i, term in enumerate(terms):
            if not isinstance(term, Term):
                raise ParameterError(f"signal.terms[{i}]", term,
                                     "must be a Constant, Step, Ramp, Sine or Table")
        object.__setattr__(self, "terms", tuple(terms))

    @classmethod
    def of(cls, value: Any) -> Signal:
        """A Signal from a Signal, a term, a number (constant) or a list of terms."""
        if isinstance(value, Signal):
            return value
        if isinstance(value, Term):
            return cls((value,))
        if is_number(value):
            return cls((Constant(value),))
        if isinstance(value, (list, tuple)):
            return cls(tuple(value))
        raise ParameterError("signal", value, "must be a Signal, a term or a number")

    def value(self, t: Any) -> np.ndarray:
        """The signal at time(s) ``t`` [s] (vectorised)."""
        t = np.asarray(t, dtype=float)
        out = np.zeros_like(t)
        for term in self.terms:
            out = out + term.at(t)
        return out

    def native(self) -> list[dict[str, Any]]:
        """The list of term dicts of the native spec."""
        return [t.native() for t in self.terms]

    def to_dict(self) -> Any:
        """The TOML form: a number for one constant, a table for one term, else a list of tables."""
        if len(self.terms) == 1 and isinstance(self.terms[0], Constant):
            return self.terms[0].value
        if len(self.terms) == 1:
            return self.terms[0].to_dict()
        return [t.to_dict() for t in self.terms]

    @classmethod
    def from_dict(cls, d: Any, prefix: str = "signal") -> Signal:
        if isinstance(d, (list, tuple)):
            if len(d) > MAX_TERMS:
                raise ParameterError(prefix, f"{len(d)} terms", f"at most {MAX_TERMS} terms")
            return cls(tuple(term_from_dict(x, f"{prefix}[{i}]") for i, x in enumerate(d)))
        return cls((term_from_dict(d, prefix),))

    def describe(self, prefix: str, source: str, unit: str) -> list[dict[str, Any]]:
        rows = []
        for i, term in enumerate(self.terms):
            for r in term.describe(f"{prefix}.terms.{i}", source):
                r["unit"] = r["unit"].replace(SIGNAL_UNIT, unit)
                r["doc"] = f"{term.kind} term: {r['doc']}"
                rows.append(r)
        return rows
