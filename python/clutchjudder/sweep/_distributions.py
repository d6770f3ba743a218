"""Distributions of the swept parameters, and correlated groups (a Gaussian copula)."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from ._base import MAX_LEVELS, SweepSpecError, _special


# ---- distributions -------------------------------------------------------------------------
def _number(where: str, x: Any, check: str = "finite") -> float:
    if isinstance(x, bool) or not isinstance(x, (int, float, np.integer, np.floating)):
        raise SweepSpecError(where, x, "must be a number")
    v = float(x)
    ok = {"finite": math.isfinite(v), "positive": math.isfinite(v) and v > 0,
          "notnan": not math.isnan(v)}[check]
    if not ok:
        raise SweepSpecError(where, x, {"finite": "must be finite", "positive": "must be finite "
                                        "and > 0", "notnan": "must be a number"}[check])
    return v


class Distribution:
    """A marginal distribution of one swept parameter, defined by its quantile function."""

    kind: ClassVar[str] = ""
    numeric: bool = True
    # Every distribution is a dataclass; declared here so dataclasses.fields() accepts one (type only).
    __dataclass_fields__: ClassVar[dict[str, dataclasses.Field[Any]]]

    def ppf(self, u: np.ndarray) -> np.ndarray:
        """Values at the probabilities ``u`` in (0, 1)."""
        raise NotImplementedError

    def check_values(self) -> list[Any]:
        """Values the distribution can produce that must be valid for the parameter: the
        ends of a finite support, every choice, and the median."""
        raise NotImplementedError

    def levels(self, k: int) -> list[Any]:
        """``k`` levels for a full-factorial design: the medians of ``k`` equal-probability
        bins (a :class:`Choice` uses its values)."""
        return [float(x) for x in self.ppf((np.arange(k) + 0.5) / k)]

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {"dist": self.kind}
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if isinstance(v, float) and math.isinf(v):
                continue  # an open end: omitted (infinite by default)
            out[f.name] = list(v) if isinstance(v, tuple) else v
        return out

    def describe(self) -> str:
        parts = [f"{k}={v:g}" if isinstance(v, float) else f"{k}={v}"
                 for k, v in self.to_dict().items() if k != "dist" and v is not None]
        return f"{self.kind}({', '.join(parts)})"


@dataclass(frozen=True)
class Normal(Distribution):
    """Normal with ``mean`` and standard deviation ``std``. Unbounded: a sample outside the
    parameter's valid range is recorded as an ``invalid`` row (use :class:`TruncNormal` to
    stay inside it)."""

    kind: ClassVar[str] = "normal"
    mean: float
    std: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "mean", _number("normal.mean", self.mean))
        object.__setattr__(self, "std", _number("normal.std", self.std, "positive"))

    def ppf(self, u: np.ndarray) -> np.ndarray:
        return self.mean + self.std * _special().ndtri(u)

    def check_values(self) -> list[Any]:
        return [self.mean]


@dataclass(frozen=True)
class TruncNormal(Distribution):
    """Normal with ``mean`` and ``std`` truncated to [``low``, ``high``] (either may be
    infinite)."""

    kind: ClassVar[str] = "truncnormal"
    mean: float
    std: float
    low: float = -math.inf
    high: float = math.inf

    def __post_init__(self) -> None:
        object.__setattr__(self, "mean", _number("truncnormal.mean", self.mean))
        object.__setattr__(self, "std", _number("truncnormal.std", self.std, "positive"))
        low = -math.inf if self.low is None else _number("truncnormal.low", self.low, "notnan")
        high = math.inf if self.high is None else _number("truncnormal.high", self.high, "notnan")
        object.__setattr__(self, "low", low)
        object.__setattr__(self, "high", high)
        if not low < high:
            raise SweepSpecError("truncnormal.low", low, f"must be < high = {high}")
        a, b = (low - self.mean) / self.std, (high - self.mean) / self.std
        ndtr = _special().ndtr
        if ndtr(b) - ndtr(a) < 1e-12 and ndtr(-a) - ndtr(-b) < 1e-12:
            raise SweepSpecError("truncnormal.low", low, f"[low, high] = [{low}, {high}] holds no "
                                 f"probability of normal(mean={self.mean}, std={self.std})")

    def ppf(self, u: np.ndarray) -> np.ndarray:
        from scipy import stats  # imported here: scipy.stats is slow to import

        a, b = (self.low - self.mean) / self.std, (self.high - self.mean) / self.std
        x = stats.truncnorm.ppf(u, a, b, loc=self.mean, scale=self.std)
        return np.clip(x, self.low, self.high)

    def check_values(self) -> list[Any]:
        ends = [x for x in (self.low, self.high) if math.isfinite(x)]
        return [*ends, float(self.ppf(np.array([0.5]))[0])]


@dataclass(frozen=True)
class Uniform(Distribution):
    """Uniform on [``low``, ``high``]."""

    kind: ClassVar[str] = "uniform"
    low: float
    high: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "low", _number("uniform.low", self.low))
        object.__setattr__(self, "high", _number("uniform.high", self.high))
        if not self.low < self.high:
            raise SweepSpecError("uniform.low", self.low, f"must be < high = {self.high}")

    def ppf(self, u: np.ndarray) -> np.ndarray:
        return self.low + (self.high - self.low) * np.asarray(u, dtype=float)

    def check_values(self) -> list[Any]:
        return [self.low, self.high, 0.5 * (self.low + self.high)]


@dataclass(frozen=True)
class LogNormal(Distribution):
    """Log-normal: ``median * exp(sigma * Z)``, Z standard normal (``sigma`` is the standard
    deviation of the logarithm; for small sigma it is the coefficient of variation).
    Support (0, inf)."""

    kind: ClassVar[str] = "lognormal"
    median: float
    sigma: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "median", _number("lognormal.median", self.median, "positive"))
        object.__setattr__(self, "sigma", _number("lognormal.sigma", self.sigma, "positive"))

    def ppf(self, u: np.ndarray) -> np.ndarray:
        return self.median * np.exp(self.sigma * _special().ndtri(u))

    def check_values(self) -> list[Any]:
        return [self.median]


@dataclass(frozen=True)
class Choice(Distribution):
    """Discrete choice among ``values`` (numbers, or strings such as lining names), with
    optional ``weights`` (equal by default)."""

    kind: ClassVar[str] = "choice"
    values: tuple[Any, ...]
    weights: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        if isinstance(self.values, (str, bytes, Mapping)) or not isinstance(self.values, Iterable):
            raise SweepSpecError("choice.values", self.values, "must be a list of values")
        values = tuple(self.values)
        if not values:
            raise SweepSpecError("choice.values", values, "must hold at least one value")
        if len(values) > MAX_LEVELS:
            raise SweepSpecError("choice.values", values, f"holds {len(values)} values; at most "
                                 f"{MAX_LEVELS} are allowed")
        if all(isinstance(v, str) for v in values):
            numeric = False
        elif all(isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool)
                 for v in values):
            numeric = True
            values = tuple(_number("choice.values", v) for v in values)
        else:
            raise SweepSpecError("choice.values", values, "must be all numbers or all strings")
        if len(set(values)) != len(values):
            raise SweepSpecError("choice.values", values, "must not repeat a value")
        object.__setattr__(self, "values", values)
        object.__setattr__(self, "numeric", numeric)
        if self.weights is not None:
            if isinstance(self.weights, (str, bytes, Mapping)) or not isinstance(self.weights, Iterable):
                raise SweepSpecError("choice.weights", self.weights, "must be a list of numbers > 0")
            w = tuple(_number("choice.weights", x, "positive") for x in self.weights)
            if len(w) != len(values):
                raise SweepSpecError("choice.weights", self.weights,
                                     f"must hold one weight per value ({len(values)})")
            object.__setattr__(self, "weights", w)

    def _cdf(self) -> np.ndarray:
        w = np.ones(len(self.values)) if self.weights is None else np.array(self.weights)
        c = np.cumsum(w) / w.sum()
        c[-1] = 1.0
        return c

    def ppf(self, u: np.ndarray) -> np.ndarray:
        idx = np.minimum(np.searchsorted(self._cdf(), u, side="right"), len(self.values) - 1)
        if self.numeric:
            return np.array(self.values, dtype=float)[idx]
        return np.array(self.values, dtype=object)[idx]

    def check_values(self) -> list[Any]:
        return list(self.values)

    def levels(self, k: int) -> list[Any]:
        return list(self.values)

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {"dist": self.kind, "values": list(self.values)}
        if self.weights is not None:
            out["weights"] = list(self.weights)
        return out

    def describe(self) -> str:
        vals = ", ".join(f"{v:g}" if isinstance(v, float) else str(v) for v in self.values)
        w = "" if self.weights is None else f", weights {list(self.weights)}"
        return f"choice({vals}{w})"


_DISTS: dict[str, type[Distribution]] = {
    "normal": Normal, "truncnormal": TruncNormal, "truncated_normal": TruncNormal,
    "truncated-normal": TruncNormal, "uniform": Uniform, "lognormal": LogNormal,
    "log-normal": LogNormal, "log_normal": LogNormal, "choice": Choice, "discrete": Choice,
}


def distribution_from_dict(d: Mapping[str, Any] | Distribution, where: str = "distribution") -> Distribution:
    """A distribution from its TOML/JSON table: ``{"dist": "normal", "mean": .., "std": ..}``.

    ``dist`` is one of normal, truncnormal (low, high optional), uniform, lognormal (median,
    sigma) or choice (values, weights optional).
    """
    if isinstance(d, Distribution):
        return d
    if not isinstance(d, Mapping):
        raise SweepSpecError(where, d, "must be a table with a 'dist' key")
    kind = d.get("dist")
    if not isinstance(kind, str) or kind not in _DISTS:
        raise SweepSpecError(f"{where}.dist", kind,
                             "must be one of normal, truncnormal, uniform, lognormal, choice")
    cls = _DISTS[kind]
    names = [f.name for f in dataclasses.fields(cls)]
    extra = sorted(set(d) - {"dist", *names})
    if extra:
        raise SweepSpecError(f"{where}.{extra[0]}", d[extra[0]],
                             f"unknown key for a {cls.kind} distribution; allowed: {names}")
    required = [f.name for f in dataclasses.fields(cls)
                if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING]
    missing = [k for k in required if k not in d]
    if missing:
        raise SweepSpecError(f"{where}.{missing[0]}", None,
                             f"a {cls.kind} distribution needs {required}")
    try:
        return cls(**{k: v for k, v in d.items() if k != "dist"})
    except SweepSpecError as e:  # name the distribution's place in the spec
        sub = e.field.split(".", 1)[-1]
        raise SweepSpecError(f"{where}.{sub}", e.value, e.allowed) from None


@dataclass(frozen=True)
class CorrelatedGroup:
    """Parameters sampled together through a Gaussian copula with the given rank-free
    correlation matrix (of the underlying normal variables); each keeps its own marginal."""

    names: tuple[str, ...]
    correlation: tuple[tuple[float, ...], ...]

    def __post_init__(self) -> None:
        if isinstance(self.names, str):
            names: tuple[Any, ...] = (self.names,)
        elif isinstance(self.names, (list, tuple)):
            names = tuple(self.names)
        else:
            raise SweepSpecError("correlated.names", self.names, "must be a list of parameter names")
        if not all(isinstance(nm, str) for nm in names):
            raise SweepSpecError("correlated.names", names, "must be a list of parameter names")
        if len(names) < 2:
            raise SweepSpecError("correlated.names", names, "must name at least two parameters")
        if len(set(names)) != len(names):
            raise SweepSpecError("correlated.names", names, "must not repeat a parameter")
        k = len(names)
        rows = self.correlation
        # entry by entry: numpy would take "0.5" and true as numbers
        if not isinstance(rows, (list, tuple, np.ndarray)) or len(rows) != k or not all(
                isinstance(r, (list, tuple, np.ndarray)) and len(r) == k for r in rows):
            raise SweepSpecError("correlated.correlation", rows,
                                 f"must be a {k} x {k} matrix of numbers (one row per name)")
        c = np.array([[_number("correlated.correlation", x, "notnan") for x in r] for r in rows])
        if not np.isfinite(c).all() or not np.allclose(c, c.T, atol=1e-12, rtol=0):
            raise SweepSpecError("correlated.correlation", self.correlation,
                                 "must be finite and symmetric")
        if not np.all(np.diag(c) == 1.0) or np.abs(c).max() > 1.0:
            raise SweepSpecError("correlated.correlation", self.correlation,
                                 "must have ones on the diagonal and entries in [-1, 1]")
        try:
            np.linalg.cholesky(c)
        except np.linalg.LinAlgError:
            raise SweepSpecError("correlated.correlation", self.correlation,
                                 "must be positive definite") from None
        object.__setattr__(self, "names", names)
        object.__setattr__(self, "correlation", tuple(tuple(map(float, r)) for r in c))

    @property
    def cholesky(self) -> np.ndarray:
        return np.linalg.cholesky(np.array(self.correlation))

    def to_dict(self) -> dict[str, Any]:
        return {"names": list(self.names), "correlation": [list(r) for r in self.correlation]}
