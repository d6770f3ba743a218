"""Monte-Carlo tolerance sweeps: many engagements with scattered parameters, natively.

A :class:`SweepSpec` is a base parameter set (a paper preset or a user TOML file) plus a
distribution over any parameter by its dotted name (``"clutch.max_clamp_load"``, an element
of a tuple as ``"lining.coefficients[3]"``, or the lining itself by name), optionally
correlated through a Gaussian copula, and a design (random, full-factorial, Latin
hypercube, Sobol, Saltelli). :func:`sweep` simulates every sample with the native batch
runner (:func:`clutchjudder.batch.run_batch`) on a pool of threads or on a Dask cluster and
returns a :class:`SweepResult`: one row per sample with its index, inputs, status, integrator
flag, message, step count and metrics, written to Parquet in chunk files as they complete.

Reproducibility: sample ``i`` of a random design is drawn from
``numpy.random.SeedSequence(entropy=seed, spawn_key=(i,))``, and a quasi-random design is
generated whole from the seed and indexed into, so the same spec gives the same table
whatever the thread count, chunk size, backend or number of workers, and whatever
interruptions and resumptions happened on the way.

Example::

    from clutchjudder.sweep import SweepSpec, Normal, Uniform, Choice, sweep
    spec = SweepSpec(
        {"clutch.max_clamp_load": Normal(5800.0, 200.0),
         "engagement.release_time": Uniform(2.0, 5.0),
         "lining": Choice(["A", "B", "C", "D"])},
        n=1000, seed=1)
    result = sweep(spec, threads=2, out="sweep_out")
    df = result.to_pandas()
"""

from __future__ import annotations

import dataclasses
import difflib
import itertools
import json
import logging
import math
import os
import re
import reprlib
import sys
import time
import uuid
import warnings
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
from scipy import special

from .._common import INDEXED_NAME
from ..errors import ParameterError
from ..parameters import ClutchParameters, paper_parameters

__all__ = [
    "DESIGNS", "MAX_CHUNK_SIZE", "MAX_DESIGN_VALUES", "MAX_LEVELS", "MAX_SAMPLES", "MAX_SPEC_BYTES",
    "MAX_THREADS", "STATUSES", "Choice", "CorrelatedGroup", "Distribution", "LogNormal", "Normal",
    "SweepError", "SweepResult", "SweepSpec", "SweepSpecError", "SweepWarning", "TruncNormal",
    "Uniform", "apply_values", "distribution_from_dict", "load_sweep_spec", "sweep",
]

DESIGNS: tuple[str, ...] = ("random", "factorial", "lhs", "sobol", "saltelli")
#: Row status: simulated ("ok"), the integrator failed ("failed"), the sampled values are not a valid
#: parameter set ("invalid", a ParameterError) or the batch runner raised ("error").
STATUSES: tuple[str, ...] = ("ok", "failed", "invalid", "error")
FORMAT = "clutchjudder-sweep/2"  # /2: fingerprints in sweep.json and chunks
META_FILE = "sweep.json"
CHUNK_DIR = "chunks"
LOCK_FILE = "sweep.lock"
REJECTED_DIR = "rejected"
_CHUNK_RE = re.compile(r"^part-(\d{12})-(\d{12})\.parquet$")
_FP_KEY = b"clutchjudder.fingerprint"
_RANGE_KEY = b"clutchjudder.range"
_INDEXED = INDEXED_NAME
_U_MIN = 2.0**-54  # unit samples are kept in [_U_MIN, 1 - _U_MIN]: ppf(0) may be infinite
_LOG = logging.getLogger(__name__)

# ---- limits on every size that comes from a spec or the command line -----------------------
#: Rows of one sweep (n, or the product of a factorial design's levels, or Saltelli's
#: N (2d + 2)). 1e9 samples at ~1 ms each are ~12 CPU-days.
MAX_SAMPLES = 10**9
#: Levels of one factor of a factorial design.
MAX_LEVELS = 10_000
#: Values (rows x parameters) of a design generated whole (Latin hypercube, Saltelli):
#: ~32 bytes per value while it is generated, so 2**25 values are ~1 GiB.
MAX_DESIGN_VALUES = 2**25
_DESIGN_BYTES_PER_VALUE = 32
#: Samples per chunk: ~2 KB per sample while a chunk is prepared, plus its native results.
MAX_CHUNK_SIZE = 100_000
#: Threads of the native batch runner.
MAX_THREADS = 1024
#: Size of a sweep spec file or a base parameter file [bytes].
MAX_SPEC_BYTES = 2**20
_MAX_NAME = 200  # a longer parameter name is unknown (and too long to suggest a close match)
_MAX_SEED = 2**128
_SHORT = reprlib.Repr()
_SHORT.maxlevel, _SHORT.maxstring, _SHORT.maxother, _SHORT.maxlist, _SHORT.maxdict = 3, 80, 80, 8, 8


class SweepSpecError(ParameterError):
    """A sweep specification is invalid. Raised before any sample is simulated.

    A :class:`~clutchjudder.ParameterError` (so a ``ValueError``): ``field`` names the
    offending part of the spec (``"n"``, ``"parameters.clutch.max_clamp_load"``, ...).
    """

    def __init__(self, field: str, value: Any, allowed: str, unit: str = ""):
        # the value as given can be huge or nested thousands deep: never repr it whole
        super().__init__(field, None, allowed, unit)
        self.value = value
        self.args = (f"{field} = {_SHORT.repr(value)}{' ' + unit if unit else ''}: {allowed}",)


class SweepError(RuntimeError):
    """A sweep cannot start or continue (for example its output folder holds another sweep,
    or another process is writing into it)."""


class SweepWarning(UserWarning):
    """Something in a sweep's output folder was repaired: a stale lock taken over, a damaged
    or foreign chunk file moved aside to be redone."""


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
        for f in dataclasses.fields(self):  # type: ignore[arg-type]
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
        return self.mean + self.std * special.ndtri(u)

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
        if special.ndtr(b) - special.ndtr(a) < 1e-12 and special.ndtr(-a) - special.ndtr(-b) < 1e-12:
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
        return self.median * np.exp(self.sigma * special.ndtri(u))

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


def distribution_from_dict(d: Mapping[str, Any], where: str = "distribution") -> Distribution:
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


# ---- parameter names -----------------------------------------------------------------------
def _leaf_names(obj: Any, prefix: str = "") -> list[str]:
    out = []
    for f in dataclasses.fields(obj):
        if not f.init or f.name.startswith("_"):
            continue
        name = f"{prefix}{f.name}"
        v = getattr(obj, f.name)
        if dataclasses.is_dataclass(v) and name != "lining":
            out.extend(_leaf_names(v, name + "."))
        else:
            out.append(name)
        if name == "lining":
            out.extend(f"lining.coefficients[{i}]" for i in range(len(v.coefficients)))
    return out


def _resolve(base: ClutchParameters, name: str) -> Any:
    """The base value of a swept name; a :class:`SweepSpecError` if it names nothing."""
    where = f"parameters.{name}"
    if len(name) > _MAX_NAME:
        raise SweepSpecError(f"parameters.{name[:40]}...", name, f"unknown parameter (names are "
                             f"at most {_MAX_NAME} characters; see `clutchjudder params`)")
    m = _INDEXED.match(name)
    path = m["path"] if m else name
    try:
        value = base.get(path)
    except (ParameterError, TypeError, ValueError, KeyError, AttributeError):
        close = difflib.get_close_matches(name, _leaf_names(base), n=3, cutoff=0.6)
        hint = f"; did you mean {', '.join(close)}?" if close else \
            " (names are dotted, as in 'clutch.max_clamp_load'; see `clutchjudder params`)"
        raise SweepSpecError(where, name, f"unknown parameter{hint}") from None
    if m:
        if not isinstance(value, tuple):
            raise SweepSpecError(where, name, f"'{path}' is not a sequence; drop the [index]")
        i = int(m["i"])
        if i >= len(value):
            raise SweepSpecError(where, name, f"index out of range: '{path}' has {len(value)} "
                                 "elements")
        return value[i]
    if dataclasses.is_dataclass(value) and path != "lining":
        fields = [f.name for f in dataclasses.fields(value) if f.init]
        raise SweepSpecError(where, name, f"is a group, not a parameter; name one of its fields "
                             f"{fields}")
    if isinstance(value, tuple):
        raise SweepSpecError(where, name, f"is a sequence of {len(value)} values; sweep one "
                             f"element as '{name}[i]'")
    return value


def apply_values(base: ClutchParameters, values: Mapping[str, Any]) -> ClutchParameters:
    """``base`` with the swept ``values`` (dotted name, or ``path[i]`` for a tuple element)
    set; raises :class:`~clutchjudder.ParameterError` for an invalid value."""
    changes: dict[str, Any] = {}
    tuples: dict[str, list[Any]] = {}
    for name, v in values.items():
        if isinstance(v, np.generic):
            v = v.item()
        m = _INDEXED.match(name)
        if m:
            lst = tuples.setdefault(m["path"], list(base.get(m["path"])))
            lst[int(m["i"])] = v
        else:
            changes[name] = v
    for path, lst in tuples.items():
        changes[path] = tuple(lst)
    return base.replace(**changes) if changes else base


# ---- the specification ---------------------------------------------------------------------
def _check_fixed(base: ClutchParameters, name: str, v: Any) -> None:
    """A ``base.set`` value must have its parameter's type: a number for a number (not a
    string or a boolean), true/false for a switch, text for text, a list for a tuple."""
    where = f"base.set.{name}"
    current = _resolve(base, name) if name != "lining" else base.lining
    if name == "lining":
        if not isinstance(v, str):
            raise SweepSpecError(where, v, "must be a lining name")
        return
    if isinstance(current, bool):
        ok, what = isinstance(v, bool), "true or false"
    elif isinstance(current, (int, float)):
        ok, what = isinstance(v, (int, float)) and not isinstance(v, bool), "a number"
    elif isinstance(current, str):
        ok, what = isinstance(v, str), "a string"
    else:
        ok, what = True, ""
    if not ok:
        raise SweepSpecError(where, v, f"must be {what}")


def _read_limited(path: Path, where: str) -> bytes:
    """The bytes of a regular file of at most :data:`MAX_SPEC_BYTES` (a device such as
    /dev/zero, a folder or a huge file is refused before it is read)."""
    try:
        st = path.stat()
    except FileNotFoundError:
        raise SweepSpecError(where, str(path), "file not found") from None
    except OSError as e:
        raise SweepSpecError(where, str(path), f"cannot be read: {e.strerror or e}") from None
    import stat

    if not stat.S_ISREG(st.st_mode):
        raise SweepSpecError(where, str(path), "is not a regular file")
    if st.st_size > MAX_SPEC_BYTES:
        raise SweepSpecError(where, str(path), f"is {st.st_size} bytes; at most {MAX_SPEC_BYTES} "
                             "are allowed")
    try:
        with open(path, "rb") as fh:
            data = fh.read(MAX_SPEC_BYTES + 1)
    except OSError as e:
        raise SweepSpecError(where, str(path), f"cannot be read: {e.strerror or e}") from None
    if len(data) > MAX_SPEC_BYTES:  # grew while read
        raise SweepSpecError(where, str(path), f"is larger than {MAX_SPEC_BYTES} bytes")
    return data


def _base_from_dict(d: Any, root: Path | None) -> ClutchParameters:
    if d is None:
        return paper_parameters()
    if isinstance(d, ClutchParameters):
        return d
    if not isinstance(d, Mapping):
        raise SweepSpecError("base", d, "must be a table (preset/lining/stiffness_reading, or "
                             "file, and an optional 'set' table)")
    allowed = {"preset", "lining", "stiffness_reading", "file", "parameters", "set"}
    extra = sorted(set(d) - allowed)
    if extra:
        raise SweepSpecError(f"base.{extra[0]}", d[extra[0]], f"unknown key; allowed: {sorted(allowed)}")
    sources = [k for k in ("preset", "file", "parameters") if k in d]
    if len(sources) > 1:
        raise SweepSpecError("base", dict(d), f"give one of preset, file or parameters, not {sources}")
    for key in ("preset", "lining", "stiffness_reading", "file"):
        if key in d and not isinstance(d[key], str):
            raise SweepSpecError(f"base.{key}", d[key], "must be a string")
    for key, what in (("parameters", "a table of parameter groups"),
                      ("set", "a table of dotted name = value")):
        if key in d and not isinstance(d[key], Mapping):
            raise SweepSpecError(f"base.{key}", d[key], f"must be {what}")
    source = "base." + (sources[0] if sources else "preset")
    try:
        if "file" in d:
            import tomllib

            from ..fileio import load_parameters

            path = Path(d["file"])
            if not path.is_absolute() and root is not None:
                path = root / path
            _read_limited(path, "base.file")
            try:
                base = load_parameters(path)
            except FileNotFoundError:
                raise SweepSpecError("base.file", str(d["file"]), f"file not found: {path}") from None
            except (tomllib.TOMLDecodeError, UnicodeDecodeError) as e:
                raise SweepSpecError("base.file", str(d["file"]), f"not valid TOML: {e}") from None
            if "stiffness_reading" in d:
                raise SweepSpecError("base.stiffness_reading", d["stiffness_reading"],
                                     "applies to the paper preset; a parameter file sets its own")
            if "lining" in d:
                base = base.replace(lining=d["lining"])
        elif "parameters" in d:
            base = ClutchParameters.from_dict(d["parameters"])
        else:
            preset = d.get("preset", "paper")
            if preset != "paper":
                raise SweepSpecError("base.preset", preset, "must be 'paper'")
            base = paper_parameters(d.get("lining", "A"), d.get("stiffness_reading", "paper-7hz"))
        fixed = d.get("set", {})
        source = "base.set"
        for name, v in fixed.items():
            _check_fixed(base, name, v)
        return apply_values(base, fixed)
    except SweepSpecError:
        raise
    except ParameterError as e:
        raise SweepSpecError(f"base.{e.field}", e.value, e.allowed, e.unit) from None
    except RecursionError:
        raise SweepSpecError(source, "...", "is nested too deeply") from None
    except (TypeError, ValueError, KeyError, AttributeError) as e:  # a wrongly shaped table
        raise SweepSpecError(source, e.args[0] if e.args else None,
                             f"is malformed ({type(e).__name__}: {e})") from None


@dataclass(frozen=True)
class SweepSpec:
    """What to sweep: distributions over parameters of a base set, a design and a seed.

    - ``parameters``: dotted name -> :class:`Distribution` (or its dict form). Names are
      those of :meth:`ClutchParameters.replace`; ``"lining"`` takes a :class:`Choice` of
      paper lining names; an element of a tuple is ``"lining.coefficients[i]"`` (Eq. 8,
      highest power first: ``[3]`` is c4, ``[2]`` is c3, the slope dmu/dv at v = 0).
    - ``n``: number of samples (for ``"saltelli"``: the base sample count N, giving
      N (2d + 2) rows, or N (d + 2) without ``second_order``; for ``"factorial"``: the
      product of the levels, may be left out).
    - ``seed``: a non-negative integer; the same seed gives the same samples.
    - ``design``: ``"random"`` (independent samples, or a Gaussian copula for the
      ``correlated`` groups), ``"factorial"`` (every combination of ``levels``),
      ``"lhs"`` (Latin hypercube), ``"sobol"`` (scrambled Sobol' points) or ``"saltelli"``
      (SALib's Saltelli sequence, for Sobol indices).
    - ``base``: a :class:`ClutchParameters` (default: the paper's, lining A).
    - ``correlated``: :class:`CorrelatedGroup` items (random, lhs and sobol designs).
    - ``levels``: levels per continuous factor of a factorial design (an int, or a mapping
      name -> int); the levels are the medians of equal-probability bins.
    - ``report``: defaults for ``sweep-report``: ``metric``, ``threshold``, ``above``
      (default true), ``confidence``, ``method`` ("wilson" or "clopper-pearson").

    Every check runs here, before any work: unknown names, a distribution that can sample
    outside a parameter's valid range (the ends of a finite support and every choice are
    tried on the base set), n < 1, a bad correlation matrix.
    """

    parameters: Mapping[str, Distribution]
    n: int | None = None
    seed: int = 0
    design: str = "random"
    base: ClutchParameters | None = None
    correlated: Sequence[CorrelatedGroup] = ()
    levels: int | Mapping[str, int] = 3
    second_order: bool = True
    name: str = "sweep"
    report: Mapping[str, Any] = field(default_factory=dict)
    _cache: dict[str, Any] = field(default_factory=dict, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        put = lambda k, v: object.__setattr__(self, k, v)  # noqa: E731
        if not isinstance(self.name, str) or not self.name:
            raise SweepSpecError("name", self.name, "must be a non-empty string")
        if not isinstance(self.design, str) or self.design not in DESIGNS:
            raise SweepSpecError("design", self.design, f"must be one of {list(DESIGNS)}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)) or \
                not 0 <= self.seed < _MAX_SEED:
            raise SweepSpecError("seed", self.seed, "must be an integer >= 0 and < 2**128")
        put("seed", int(self.seed))
        put("base", paper_parameters() if self.base is None else self.base)
        if not isinstance(self.base, ClutchParameters):
            raise SweepSpecError("base", self.base, "must be ClutchParameters")
        if not isinstance(self.parameters, Mapping) or not self.parameters:
            raise SweepSpecError("parameters", self.parameters,
                                 "must map at least one dotted parameter name to a distribution")
        params = {}
        for name, dist in self.parameters.items():
            if not isinstance(name, str):
                raise SweepSpecError("parameters", name, "names must be strings")
            params[name] = distribution_from_dict(dist, f"parameters.{name}")
        put("parameters", params)
        self._check_names()
        if not isinstance(self.second_order, bool):
            raise SweepSpecError("second_order", self.second_order, "must be true or false")
        self._check_levels()
        self._check_correlated()
        self._check_n()
        self._check_report()
        self._check_bounds()

    # ---- checks ----------------------------------------------------------------------------
    def _check_names(self) -> None:
        names = list(self.parameters)
        for name, dist in self.parameters.items():
            value = _resolve(self.base, name)
            if name == "lining" and (not isinstance(dist, Choice) or dist.numeric):
                raise SweepSpecError(f"parameters.{name}", dist.describe(),
                                     "the lining is swept as a choice of lining names "
                                     "(sweep 'lining.coefficients[i]' for mu-v scatter)")
            if name != "lining" and isinstance(value, bool):
                raise SweepSpecError(f"parameters.{name}", dist.describe(),
                                     "is true/false; it cannot be swept (set it in base.set)")
            elif name != "lining" and isinstance(value, (int, float)) and not dist.numeric:
                raise SweepSpecError(f"parameters.{name}", dist.describe(),
                                     "is a number; its choices must be numbers")
            elif isinstance(value, str) and dist.numeric:
                raise SweepSpecError(f"parameters.{name}", dist.describe(),
                                     f"is text ({value!r}); sweep it as a choice of strings")
        for a in names:
            pa = _INDEXED.match(a)["path"] if _INDEXED.match(a) else a
            for b in names:
                pb = _INDEXED.match(b)["path"] if _INDEXED.match(b) else b
                if a != b and (pb.startswith(pa + ".") or (pa == pb and not _INDEXED.match(a))):
                    raise SweepSpecError(f"parameters.{b}", b, f"overlaps 'parameters.{a}'; "
                                         "sweep one or the other")

    def _check_levels(self) -> None:
        lv = self.levels
        bad = lambda v: isinstance(v, bool) or not isinstance(v, (int, np.integer)) or \
            not 1 <= v <= MAX_LEVELS  # noqa: E731
        if isinstance(lv, Mapping):
            for k, v in lv.items():
                if k not in self.parameters:
                    raise SweepSpecError(f"levels.{k}", v, "names no swept parameter")
                if bad(v):
                    raise SweepSpecError(f"levels.{k}", v, f"must be an integer in [1, {MAX_LEVELS}]")
            object.__setattr__(self, "levels", {k: int(v) for k, v in lv.items()})
        elif bad(lv):
            raise SweepSpecError("levels", lv, f"must be an integer in [1, {MAX_LEVELS}] or a table "
                                 "name = levels")
        else:
            object.__setattr__(self, "levels", int(lv))

    def _check_correlated(self) -> None:
        groups = []
        seen: dict[str, int] = {}
        if not isinstance(self.correlated, (list, tuple)):
            raise SweepSpecError("correlated", self.correlated,
                                 "must be a list of tables {names, correlation}")
        for g in self.correlated:
            if isinstance(g, Mapping):
                extra = sorted(set(g) - {"names", "correlation"})
                if extra:
                    raise SweepSpecError(f"correlated.{extra[0]}", g[extra[0]],
                                         "unknown key; allowed: names, correlation")
                g = CorrelatedGroup(g.get("names", ()), g.get("correlation", ()))
            if not isinstance(g, CorrelatedGroup):
                raise SweepSpecError("correlated", g, "must be CorrelatedGroup items")
            for nm in g.names:
                if nm not in self.parameters:
                    raise SweepSpecError("correlated.names", nm, "names no swept parameter; "
                                         "give it a distribution under [parameters]")
                if nm in seen:
                    raise SweepSpecError("correlated.names", nm, "is in two correlated groups")
                seen[nm] = len(groups)
            groups.append(g)
        object.__setattr__(self, "correlated", tuple(groups))
        if groups and self.design in ("factorial", "saltelli"):
            raise SweepSpecError("correlated", [g.to_dict() for g in groups],
                                 f"correlated groups need a random, lhs or sobol design, not "
                                 f"'{self.design}'" + (" (Sobol indices assume independent inputs)"
                                                       if self.design == "saltelli" else ""))

    def _check_n(self) -> None:
        n = self.n
        allowed = f"must be an integer >= 1 and <= {MAX_SAMPLES:,}"
        if n is not None and (isinstance(n, bool) or not isinstance(n, (int, np.integer))):
            raise SweepSpecError("n", n, allowed)
        if self.design == "factorial":
            # the level counts, not the levels: nothing is allocated for a huge design
            counts = [len(d.values) if isinstance(d, Choice) else self._level_count(nm)
                      for nm, d in self.parameters.items()]
            total = math.prod(counts)
            if total > MAX_SAMPLES:
                raise SweepSpecError("levels", self.levels, f"give {total:.3g} samples (the product "
                                     f"of the levels {counts}); at most {MAX_SAMPLES:,} are allowed")
            if n is not None and n != total:
                raise SweepSpecError("n", n, f"a full-factorial design has {total} samples (the "
                                     "product of the levels); leave n out or set it to that")
            object.__setattr__(self, "n", total)
            return
        if n is None or not 1 <= n <= MAX_SAMPLES:
            raise SweepSpecError("n", n, allowed)
        object.__setattr__(self, "n", int(n))
        if self.n_samples > MAX_SAMPLES:  # saltelli: N (2d + 2) rows
            raise SweepSpecError("n", n, f"gives {self.n_samples:.3g} rows ({self.design}); at most "
                                 f"{MAX_SAMPLES:,} are allowed")
        if self.design in ("lhs", "saltelli"):
            # generated whole (a Latin hypercube's strata and Saltelli's matrices need every row)
            values = self.n_samples * len(self.parameters)
            if values > MAX_DESIGN_VALUES:
                est = values * _DESIGN_BYTES_PER_VALUE / 2**30
                raise SweepSpecError("n", n, f"a {self.design} design is generated whole: "
                                     f"{self.n_samples} rows x {len(self.parameters)} parameters "
                                     f"would need about {est:.3g} GiB; at most {MAX_DESIGN_VALUES} "
                                     "values (about 1 GiB) are allowed; use the sobol or random "
                                     "design (generated chunk by chunk) for more")
        if self.design == "saltelli":
            try:
                import SALib  # noqa: F401
            except ImportError:
                raise SweepSpecError("design", "saltelli", "needs SALib: pip install SALib") from None
        if self.design in ("sobol", "saltelli") and n & (n - 1):
            warnings.warn(f"sweep {self.name!r}: Sobol' points keep their balance properties only "
                          f"for n a power of 2 (n = {n})", stacklevel=3)

    def _check_report(self) -> None:
        if self.report is not None and not isinstance(self.report, Mapping):
            raise SweepSpecError("report", self.report, "must be a table (metric, threshold, above, "
                                 "confidence, method)")
        rep = dict(self.report or {})
        allowed = {"metric", "threshold", "above", "confidence", "method"}
        extra = sorted(set(rep) - allowed)
        if extra:
            raise SweepSpecError(f"report.{extra[0]}", rep[extra[0]],
                                 f"unknown key; allowed: {sorted(allowed)}")
        if "metric" in rep:
            # checked here, not when the report is written after the whole sweep has run
            known = [*_metric_names(), "steps"]
            m = rep["metric"]
            if not isinstance(m, str) or m not in known:
                close = difflib.get_close_matches(m, known, n=3, cutoff=0.6) \
                    if isinstance(m, str) and len(m) <= _MAX_NAME else []
                hint = f"; did you mean {', '.join(close)}?" if close else f"; one of {known}"
                raise SweepSpecError("report.metric", m, f"must be a metric name{hint}")
        if "threshold" in rep:
            rep["threshold"] = _number("report.threshold", rep["threshold"])
        if "above" in rep and not isinstance(rep["above"], bool):
            raise SweepSpecError("report.above", rep["above"], "must be true or false")
        if "confidence" in rep:
            c = _number("report.confidence", rep["confidence"])
            if not 0 < c < 1:
                raise SweepSpecError("report.confidence", c, "must be in (0, 1)")
            rep["confidence"] = c
        if "method" in rep and rep["method"] not in ("wilson", "clopper-pearson"):
            raise SweepSpecError("report.method", rep["method"], "must be wilson or clopper-pearson")
        object.__setattr__(self, "report", rep)

    def _check_bounds(self) -> None:
        for name, dist in self.parameters.items():
            values = dist.check_values()
            if self.design == "factorial" and not isinstance(dist, Choice):
                # the outer levels: the others lie between them (a quantile function is
                # monotonic), and a parameter's valid range given the base is an interval
                lv = self._levels_of(name, dist)
                values = values + [lv[0], lv[-1]]
            for v in values:
                try:
                    apply_values(self.base, {name: v})
                except (ParameterError, TypeError, ValueError) as e:
                    shown = f"{v:g}" if isinstance(v, float) else repr(v)
                    raise SweepSpecError(
                        f"parameters.{name}", dist.describe(),
                        f"can sample {shown}, which is not a valid value: {e}") from None

    # ---- sizes and names -------------------------------------------------------------------
    @property
    def names(self) -> tuple[str, ...]:
        """The swept parameter names, in the spec's order (the input columns)."""
        return tuple(self.parameters)

    @property
    def n_samples(self) -> int:
        """Number of rows the sweep produces."""
        if self.design == "saltelli":
            d = len(self.parameters)
            return self.n * (2 * d + 2 if self.second_order else d + 2)
        return self.n

    def _level_count(self, name: str) -> int:
        return self.levels.get(name, 3) if isinstance(self.levels, Mapping) else self.levels

    def _levels_of(self, name: str, dist: Distribution) -> list[Any]:
        return dist.levels(self._level_count(name))

    def _factorial_levels(self) -> list[list[Any]]:
        if "levels" not in self._cache:
            self._cache["levels"] = [self._levels_of(nm, d) for nm, d in self.parameters.items()]
        return self._cache["levels"]

    # ---- sampling --------------------------------------------------------------------------
    def unit_sample(self, start: int = 0, stop: int | None = None) -> np.ndarray:
        """Rows ``start:stop`` of the design in the unit cube, after the copula
        (probabilities fed to each marginal's ppf), shape (stop - start, d)."""
        stop = self.n_samples if stop is None else stop
        if not 0 <= start <= stop <= self.n_samples:
            raise IndexError(f"sample range {start}:{stop} outside 0:{self.n_samples}")
        d = len(self.parameters)
        if self.design == "factorial":
            raise ValueError("a factorial design has levels, not unit samples")
        if self.design == "random":
            u = np.empty((stop - start, d))
            for j, i in enumerate(range(start, stop)):
                rng = np.random.default_rng(np.random.SeedSequence(entropy=self.seed, spawn_key=(i,)))
                u[j] = rng.random(d)
        elif self.design == "sobol":
            from scipy.stats import qmc

            eng = qmc.Sobol(d, scramble=True, rng=np.random.default_rng(np.random.SeedSequence(self.seed)))
            if start:
                eng.fast_forward(start)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                u = eng.random(stop - start)
        else:
            u = self._whole_design()[start:stop].copy()
        u = np.clip(u, _U_MIN, 1.0 - _U_MIN)
        index = {nm: j for j, nm in enumerate(self.parameters)}
        for g in self.correlated:
            cols = [index[nm] for nm in g.names]
            z = special.ndtri(u[:, cols])
            chol = g.cholesky
            # z @ chol.T, spelled out element by element: a BLAS product may round differently
            # with the number of rows, and a sample must not depend on the chunk it is in
            zc = np.zeros_like(z)
            for i in range(len(cols)):
                for j in range(i + 1):
                    zc[:, i] += chol[i, j] * z[:, j]
            u[:, cols] = np.clip(special.ndtr(zc), _U_MIN, 1.0 - _U_MIN)
        return u

    def _whole_design(self) -> np.ndarray:
        if "design" not in self._cache:
            d = len(self.parameters)
            rng = np.random.default_rng(np.random.SeedSequence(self.seed))
            if self.design == "lhs":
                from scipy.stats import qmc

                u = qmc.LatinHypercube(d, rng=rng).random(self.n)
            else:  # saltelli
                from SALib.sample import sobol as salib_sobol

                problem = {"num_vars": d, "names": list(self.parameters), "bounds": [[0.0, 1.0]] * d}
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    u = salib_sobol.sample(problem, self.n, calc_second_order=self.second_order,
                                           scramble=True, seed=rng)
            self._cache["design"] = np.ascontiguousarray(u, dtype=float)
        return self._cache["design"]

    def sample(self, start: int = 0, stop: int | None = None) -> dict[str, np.ndarray]:
        """The swept values of rows ``start:stop``: name -> array (float64, or object for
        string choices). Deterministic: the same rows whatever the range asked for."""
        stop = self.n_samples if stop is None else stop
        if self.design == "factorial":
            if not 0 <= start <= stop <= self.n_samples:
                raise IndexError(f"sample range {start}:{stop} outside 0:{self.n_samples}")
            levels = self._factorial_levels()
            digits = np.unravel_index(np.arange(start, stop), [len(lv) for lv in levels])
            out = {}
            for (nm, dist), lv, dg in zip(self.parameters.items(), levels, digits, strict=True):
                arr = np.array(lv, dtype=float if dist.numeric else object)
                out[nm] = arr[dg]
            return out
        u = self.unit_sample(start, stop)
        return {nm: np.asarray(dist.ppf(u[:, j])) for j, (nm, dist) in enumerate(self.parameters.items())}

    def sample_parameters(self, index: int) -> ClutchParameters:
        """The parameter set of one sample (raises ParameterError if it is invalid)."""
        cols = self.sample(index, index + 1)
        return apply_values(self.base, {nm: c[0] for nm, c in cols.items()})

    # ---- (de)serialisation -----------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict (``from_dict`` reads it back; the base is stored in full)."""
        out: dict[str, Any] = {"name": self.name, "design": self.design, "n": self.n,
                               "seed": self.seed}
        if self.design == "factorial":
            out["levels"] = dict(self.levels) if isinstance(self.levels, Mapping) else self.levels
        if self.design == "saltelli":
            out["second_order"] = self.second_order
        out["base"] = {"parameters": self.base.to_dict()}
        out["parameters"] = {nm: d.to_dict() for nm, d in self.parameters.items()}
        if self.correlated:
            out["correlated"] = [g.to_dict() for g in self.correlated]
        if self.report:
            out["report"] = dict(self.report)
        return out

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], root: str | Path | None = None) -> SweepSpec:
        """A spec from its dict/TOML form; ``root`` is the folder a ``base.file`` is relative to."""
        if not isinstance(d, Mapping):
            raise SweepSpecError("spec", d, "must be a table")
        allowed = {"name", "n", "seed", "design", "levels", "second_order", "base", "parameters",
                   "correlated", "report"}
        extra = sorted(set(d) - allowed)
        if extra:
            raise SweepSpecError(extra[0], d[extra[0]], f"unknown key; allowed: {sorted(allowed)}")
        if "parameters" not in d:
            raise SweepSpecError("parameters", None, "the spec needs a [parameters] table")
        params = d["parameters"]
        if not isinstance(params, Mapping):
            raise SweepSpecError("parameters", params, "must be a table of dotted name = distribution")
        base = _base_from_dict(d.get("base"), Path(root) if root is not None else None)
        correlated = d.get("correlated", ())
        if isinstance(correlated, Mapping):
            correlated = [correlated]
        kwargs = {k: d[k] for k in ("name", "n", "seed", "design", "levels", "second_order", "report")
                  if k in d}
        if isinstance(correlated, list):
            correlated = tuple(correlated)
        return cls(parameters=dict(params), base=base, correlated=correlated, **kwargs)

    @classmethod
    def from_toml(cls, path: str | Path) -> SweepSpec:
        """Read a spec from a TOML file (see ``examples/``)."""
        import tomllib

        path = Path(path)
        if path.is_dir():
            raise IsADirectoryError(f"{path} is a directory")
        if not path.exists():
            raise FileNotFoundError(f"{path} not found")
        data = _read_limited(path, "spec")
        try:
            table = tomllib.loads(data.decode("utf-8"))
        except UnicodeDecodeError:
            raise SweepSpecError("spec", str(path), "is not UTF-8 text (a TOML file)") from None
        except RecursionError:
            raise SweepSpecError("spec", str(path), "is nested too deeply (arrays or inline "
                                 "tables hundreds of levels deep)") from None
        table.setdefault("name", path.stem)
        try:
            return cls.from_dict(table, root=path.parent)
        except RecursionError:
            raise SweepSpecError("spec", str(path), "is nested too deeply") from None

    def fingerprint(self) -> str:
        """Canonical JSON of the spec: two specs with the same fingerprint give the same table."""
        return json.dumps(self.to_dict(), sort_keys=True, allow_nan=True)


def load_sweep_spec(path: str | Path) -> SweepSpec:
    """Read a sweep specification from a TOML file."""
    return SweepSpec.from_toml(path)


# ---- simulating a chunk (runs locally or on a Dask worker) ---------------------------------
def _metric_names() -> tuple[str, ...]:
    from ..batch import METRIC_NAMES

    return tuple(METRIC_NAMES)


def _batch(params: list[ClutchParameters], threads: int) -> dict[str, Any]:
    """run_batch on ``params``; if it raises, bisect so only the samples that make it raise
    are recorded as errors (a failure never loses other samples)."""
    from ..batch import run_batch

    try:
        out = run_batch(params, threads=threads)
        return {"metrics": {k: np.asarray(v, dtype=float) for k, v in out.metrics.items()},
                "ok": np.asarray(out.ok, dtype=bool), "flag": [str(x) for x in out.flag_name],
                "message": [str(x) for x in out.message], "steps": np.asarray(out.steps, dtype=np.int64),
                "error": [False] * len(params)}
    except Exception as e:  # noqa: BLE001 - recorded per sample, never stops the sweep
        if len(params) > 1:
            h = len(params) // 2
            a, b = _batch(params[:h], threads), _batch(params[h:], threads)
            return {"metrics": {k: np.concatenate([a["metrics"][k], b["metrics"][k]]) for k in a["metrics"]},
                    "ok": np.concatenate([a["ok"], b["ok"]]), "flag": a["flag"] + b["flag"],
                    "message": a["message"] + b["message"], "steps": np.concatenate([a["steps"], b["steps"]]),
                    "error": a["error"] + b["error"]}
        return {"metrics": {k: np.full(1, np.nan) for k in _metric_names()}, "ok": np.zeros(1, bool),
                "flag": [type(e).__name__], "message": [f"the batch runner raised: {e}"],
                "steps": np.zeros(1, np.int64), "error": [True]}


def simulate_chunk(base: ClutchParameters | Mapping[str, Any], values: Mapping[str, Sequence[Any]],
                   count: int, threads: int | None = None) -> dict[str, Any]:
    """Simulate ``count`` samples: ``base`` with ``values[name][j]`` set for sample ``j``.

    Returns the columns status, flag, message, steps and the metrics (NaN where the sample
    did not simulate). A sample whose values are invalid is ``"invalid"`` (with the
    ParameterError's text), an integrator failure ``"failed"`` (with its flag name and message).
    ``base`` may be a :meth:`ClutchParameters.to_dict` dict (as sent to Dask workers).
    """
    return _run_prepared(_prepare_chunk(base, values, count), threads)


def _prepare_chunk(base: ClutchParameters | Mapping[str, Any], values: Mapping[str, Sequence[Any]],
                   count: int) -> dict[str, Any]:
    """The parameter sets of a chunk (Python, holds the GIL); invalid ones recorded."""
    if not isinstance(base, ClutchParameters):
        base = ClutchParameters.from_dict(base)
    names = list(values)
    out: dict[str, Any] = {
        "status": ["invalid"] * count, "flag": ["ParameterError"] * count, "message": [""] * count,
        "steps": np.zeros(count, dtype=np.int64),
        "metrics": {k: np.full(count, np.nan) for k in _metric_names()}, "params": [], "where": []}
    for j in range(count):
        try:
            p = apply_values(base, {nm: values[nm][j] for nm in names})
        except (ParameterError, TypeError, ValueError) as e:
            out["flag"][j] = type(e).__name__
            out["message"][j] = str(e)
            continue
        out["params"].append(p)
        out["where"].append(j)
    return out


def _run_prepared(prep: dict[str, Any], threads: int | None) -> dict[str, Any]:
    """Run the valid parameter sets of a prepared chunk natively and fill in their rows."""
    params, where = prep.pop("params"), prep.pop("where")
    status, flag, message, metrics = prep["status"], prep["flag"], prep["message"], prep["metrics"]
    if params:
        out = _batch(params, threads or _default_threads())
        w = np.array(where)
        for k, arr in out["metrics"].items():
            if k in metrics:
                metrics[k][w] = arr
        prep["steps"][w] = out["steps"]
        for j, ok, fl, msg, err in zip(where, out["ok"], out["flag"], out["message"], out["error"],
                                       strict=True):
            status[j] = "ok" if ok else ("error" if err else "failed")
            flag[j], message[j] = fl, ("" if ok else msg)
    return prep


def _dask_chunk(base_dict: dict[str, Any], values: dict[str, list[Any]], count: int,
                threads: int | None) -> dict[str, Any]:
    """The Dask task: one chunk on a worker, with the worker's thread count by default."""
    if threads is None:
        try:
            from distributed import get_worker

            threads = int(get_worker().state.nthreads)
        except Exception:  # noqa: BLE001 - not on a worker
            threads = 1
    return simulate_chunk(base_dict, values, count, threads)


def _default_threads() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


def default_chunk_size(n_samples: int) -> int:
    """Samples per chunk file when none is given: about n/64, between 64 and 1024 (a chunk
    much smaller than that leaves threads idle at its end)."""
    return int(min(1024, max(64, math.ceil(n_samples / 64))))


# ---- the output folder ---------------------------------------------------------------------
def _require_pyarrow():
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        raise SweepError("sweep results are written with pyarrow: pip install pyarrow") from None
    return pa, pq


def _schema(spec: SweepSpec, metric_names: Sequence[str]):
    pa, _ = _require_pyarrow()
    cols = [pa.field("index", pa.int64())]
    for nm, d in spec.parameters.items():
        cols.append(pa.field(nm, pa.float64() if d.numeric else pa.string()))
    cols += [pa.field("status", pa.string()), pa.field("flag", pa.string()),
             pa.field("message", pa.string()), pa.field("steps", pa.int64())]
    cols += [pa.field(m, pa.float64()) for m in metric_names]
    return pa.schema(cols)


def _chunk_table(schema, start: int, stop: int, values: Mapping[str, np.ndarray],
                 res: Mapping[str, Any]):
    pa, _ = _require_pyarrow()
    data: dict[str, Any] = {"index": np.arange(start, stop, dtype=np.int64)}
    for nm, v in values.items():
        data[nm] = v.astype(float) if v.dtype != object else [str(x) for x in v]
    data.update(status=res["status"], flag=res["flag"], message=res["message"], steps=res["steps"])
    for f in schema:
        if f.name not in data:
            data[f.name] = res["metrics"].get(f.name, np.full(stop - start, np.nan))
    return pa.Table.from_pydict({f.name: data[f.name] for f in schema}, schema=schema)


def _chunk_path(root: Path, start: int, stop: int) -> Path:
    return root / CHUNK_DIR / f"part-{start:012d}-{stop:012d}.parquet"


def _rows_fingerprint(spec_dict: Mapping[str, Any], metric_names: Sequence[str]) -> str:
    """sha256 of what fixes a sweep's rows: its spec but the name and the report table (and a
    random design's n: sample i depends on i alone), the metric columns and the format.
    Stored in sweep.json and in every chunk file."""
    import hashlib

    d = json.loads(json.dumps(dict(spec_dict), allow_nan=True))
    loose = {"name", "report"} | ({"n"} if d.get("design") == "random" else set())
    key = {"format": FORMAT, "spec": {k: v for k, v in d.items() if k not in loose},
           "metrics": list(metric_names)}
    return hashlib.sha256(json.dumps(key, sort_keys=True, allow_nan=True).encode()).hexdigest()


def _fsync_dir(folder: Path) -> None:
    """Make a rename in ``folder`` durable (best effort: not every platform can)."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _write_chunk(root: Path, start: int, stop: int, table, fingerprint: str) -> None:
    """Write a chunk atomically: a temporary file in the same folder, fsync, rename. A reader
    or a resume sees the whole chunk or none of it."""
    _, pq = _require_pyarrow()
    final = _chunk_path(root, start, stop)
    tmp = final.with_name(f".tmp-{uuid.uuid4().hex}.parquet")
    table = table.replace_schema_metadata({_FP_KEY: fingerprint, _RANGE_KEY: f"{start}-{stop}"})
    try:
        pq.write_table(table, tmp, compression="zstd")
        fd = os.open(tmp, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
        os.replace(tmp, final)
    except OSError as e:
        tmp.unlink(missing_ok=True)
        raise SweepError(f"cannot write {final}: {e.strerror or e}") from None
    _fsync_dir(final.parent)


def _check_chunk(path: Path, start: int, stop: int, fingerprint: str, schema,
                 n_samples: int) -> str | None:
    """Why a chunk file cannot be used (None if it can): its footer, fingerprint, columns,
    row count and index column, which must be exactly start, ..., stop - 1."""
    pa, pq = _require_pyarrow()
    if not 0 <= start < stop <= n_samples:
        return f"its range {start}-{stop} is not inside the sweep's 0-{n_samples}"
    try:
        with pq.ParquetFile(path) as pf:
            meta = pf.schema_arrow.metadata or {}
            if _FP_KEY not in meta:
                return "has no sweep fingerprint (not written by this sweep)"
            if meta[_FP_KEY] != fingerprint.encode():
                return "was written by another sweep spec (its fingerprint differs)"
            if not pf.schema_arrow.equals(schema):
                return "has other columns than this sweep"
            if pf.metadata.num_rows != stop - start:
                return f"holds {pf.metadata.num_rows} rows, not {stop - start}"
            index = pf.read(columns=["index"]).column("index").to_numpy()
    except (OSError, ValueError, pa.ArrowException) as e:
        return f"is unreadable ({type(e).__name__}: {e})"
    if not np.array_equal(index, np.arange(start, stop)):
        return f"its index column is not {start}..{stop - 1}"
    return None


def _set_aside(root: Path, path: Path, reason: str) -> None:
    """Move a chunk that cannot be used to root/rejected/ (kept for a look, never read)."""
    folder = root / REJECTED_DIR
    folder.mkdir(exist_ok=True)
    dest = folder / f"{path.stem}.{uuid.uuid4().hex[:8]}{path.suffix}"
    os.replace(path, dest)
    warnings.warn(f"{path} {reason}; moved to {dest}, its samples are run again",
                  SweepWarning, stacklevel=5)


def _scan_chunks(root: Path, fingerprint: str, schema, n_samples: int, *, repair: bool,
                 cache: dict | None = None) -> list[tuple[int, int]]:
    """The verified chunk ranges in ``root``, sorted and disjoint.

    With ``repair`` (the lock holder, on resume): leftover temporary files are removed, a
    bad chunk (unreadable, empty, truncated, wrong rows or index, another spec's) and one
    that overlaps a kept chunk are moved aside with a :class:`SweepWarning`. Without it (a
    reader): a :class:`SweepError` naming the file. ``cache`` remembers files already
    verified (by inode, size and mtime) so a reader checks each file once.
    """
    folder = root / CHUNK_DIR
    if not folder.is_dir():
        return []
    found = []
    for p in folder.iterdir():
        m = _CHUNK_RE.match(p.name)
        if m:
            found.append((int(m[1]), -int(m[2]), p))  # the longest first at equal starts
        elif repair and p.name.startswith(".tmp-"):
            p.unlink(missing_ok=True)  # a write that was interrupted
    if repair:
        for p in root.glob(f".tmp-*-{META_FILE}"):
            p.unlink(missing_ok=True)
    found.sort()
    kept: list[tuple[int, int, Path]] = []
    for a, neg_b, p in found:
        b = -neg_b
        try:
            st = p.stat()
        except FileNotFoundError:  # moved aside by a resume since it was listed
            continue
        sig = (p.name, st.st_ino, st.st_size, st.st_mtime_ns)
        reason = None if cache is not None and cache.get(sig) else \
            _check_chunk(p, a, b, fingerprint, schema, n_samples)
        if reason is None and kept and a < kept[-1][1]:
            reason = f"overlaps {kept[-1][2].name} (written with another chunk size?)"
        if reason is not None:
            if not repair:
                raise SweepError(f"{p} {reason}; resume the sweep (--resume) to redo it")
            _set_aside(root, p, reason)
            continue
        if cache is not None:
            cache[sig] = True
        kept.append((a, b, p))
    return [(a, b) for a, b, _ in kept]


def _todo(done: list[tuple[int, int]], n: int, chunk: int) -> Iterator[tuple[int, int]]:
    """The ranges still to run, cut at multiples of ``chunk``; generated as they are
    needed (a sweep of 1e9 samples does not hold 1e6 ranges)."""
    pos = 0
    for a, b in [*done, (n, n)]:
        s = pos
        while s < a:
            e = min(a, (s // chunk + 1) * chunk)
            yield s, e
            s = e
        pos = max(pos, b)


def _write_meta(root: Path, spec: SweepSpec, metric_names: Sequence[str], fingerprint: str) -> None:
    from .. import __version__

    meta = {"format": FORMAT, "spec": spec.to_dict(), "fingerprint": fingerprint,
            "n_samples": spec.n_samples, "inputs": list(spec.names), "metrics": list(metric_names),
            "clutchjudder": __version__, "created": time.strftime("%Y-%m-%dT%H:%M:%S%z")}
    tmp = root / f".tmp-{uuid.uuid4().hex}-{META_FILE}"
    try:
        with open(tmp, "w") as fh:
            fh.write(json.dumps(meta, indent=1, allow_nan=True) + "\n")
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, root / META_FILE)
    except OSError as e:
        tmp.unlink(missing_ok=True)
        raise SweepError(f"cannot write {root / META_FILE}: {e.strerror or e}") from None
    _fsync_dir(root)


def _read_meta(root: Path) -> dict[str, Any]:
    path = Path(root) / META_FILE
    try:
        if path.stat().st_size > MAX_SPEC_BYTES + 2**20:
            raise SweepError(f"{path} is too large to be a sweep's {META_FILE}")
        meta = json.loads(path.read_text())
    except FileNotFoundError:
        raise SweepError(f"{root}: no {META_FILE}; not a sweep output folder") from None
    except (OSError, ValueError, RecursionError) as e:
        raise SweepError(f"{path} is unreadable ({type(e).__name__}: {e})") from None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        got = meta.get("format") if isinstance(meta, dict) else None
        hint = " (written by an older clutchjudder without chunk fingerprints: run the sweep " \
            "again into a new folder)" if got == "clutchjudder-sweep/1" else ""
        raise SweepError(f"{path}: unknown sweep format {got!r}{hint}")
    for key in ("spec", "fingerprint", "metrics"):
        if key not in meta:
            raise SweepError(f"{path} has no {key!r}; not a complete {META_FILE}")
    return meta


def _meta_spec(root: Path, meta: Mapping[str, Any]) -> SweepSpec:
    """The spec stored in ``sweep.json``, checked against the fingerprint stored beside it."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # its warnings were shown when the sweep started
            spec = SweepSpec.from_dict(meta["spec"])
    except (ParameterError, TypeError, ValueError) as e:
        raise SweepError(f"{root / META_FILE}: its spec is invalid ({e})") from None
    if _rows_fingerprint(spec.to_dict(), meta["metrics"]) != meta["fingerprint"]:
        raise SweepError(f"{root / META_FILE}: its fingerprint does not match its spec (edited, "
                         "or written by another clutchjudder version)")
    return spec


def _prepare_out(root: Path, spec: SweepSpec, resume: bool, metric_names: Sequence[str],
                 fingerprint: str, schema) -> list[tuple[int, int]]:
    """Check (or write) sweep.json and verify the chunks; runs under the folder's lock."""
    if (root / META_FILE).exists():
        if not resume:
            raise SweepError(f"{root} already holds a sweep; resume it (resume=True, --resume) or "
                             "write to a new folder")
        stored = _read_meta(root)
        old = _meta_spec(root, stored)
        if list(stored["metrics"]) != list(metric_names):
            raise SweepError(f"{root} was written with other metrics {stored['metrics']}")
        if stored["fingerprint"] != fingerprint:
            raise SweepError(f"{root} holds a different sweep (its {META_FILE} spec differs); it "
                             "cannot be resumed with this spec")
        if spec.design == "random" and spec.n < old.n:
            raise SweepError(f"{root} holds {old.n} samples of this sweep; a resumed random sweep "
                             f"may grow but not shrink (n = {spec.n})")
        if stored["spec"] != json.loads(json.dumps(spec.to_dict(), allow_nan=True)):
            _write_meta(root, spec, metric_names, fingerprint)  # a new name, report or n
    else:
        if any(_CHUNK_RE.match(p.name) for p in (root / CHUNK_DIR).iterdir()):
            raise SweepError(f"{root / CHUNK_DIR} holds chunk files but there is no {META_FILE}")
        _write_meta(root, spec, metric_names, fingerprint)
    return _scan_chunks(root, fingerprint, schema, spec.n_samples, repair=True)


# ---- the folder lock -----------------------------------------------------------------------
def _pid_alive(pid: int) -> bool:
    """Whether process ``pid`` runs on this host (a zombie, killed but not reaped, does not)."""
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's process
        return True
    except (OverflowError, ValueError):
        return False
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        return True
    return state not in ("Z", "X")


def _lock_owner(text: str) -> dict[str, Any] | None:
    try:
        info = json.loads(text)
    except ValueError:
        return None
    if not isinstance(info, dict) or not isinstance(info.get("pid"), int) or \
            isinstance(info.get("pid"), bool) or not isinstance(info.get("host"), str):
        return None
    return info


def _describe_owner(info: Mapping[str, Any] | None) -> str:
    if info is None:
        return "another process"
    return f"pid {info['pid']} on {info['host']}, started {info.get('started', '?')}"


class _FolderLock:
    """An exclusive lock on a sweep folder, held for the whole run.

    ``fcntl.flock`` on ``root/sweep.lock`` decides who wins (the kernel lets one process
    have it and drops it when that process dies, however it dies); the file records the
    owner's pid, host and start time for the message a second sweep gets, and so that a
    lock file left by a dead process is reported when it is taken over. Where flock is not
    available the recorded pid alone decides.
    """

    def __init__(self, path: Path, fd: int):
        self.path, self.fd = path, fd

    @classmethod
    def acquire(cls, root: Path) -> _FolderLock:
        path = root / LOCK_FILE
        host = _hostname()
        for _ in range(100):
            try:
                fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
            except OSError as e:
                raise SweepError(f"cannot write to the output folder {root}: "
                                 f"{e.strerror or e}") from None
            flocked = True
            try:
                import fcntl

                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except (BlockingIOError, PermissionError):
                os.close(fd)
                raise SweepError(cls._held_message(root, path)) from None
            except (ImportError, OSError):  # no flock here: the recorded pid decides
                flocked = False
            # the previous owner unlinks the file on release: if it did so between our open
            # and our flock, we hold a lock on a file nobody else will open; start again
            try:
                same = os.stat(path).st_ino == os.fstat(fd).st_ino
            except FileNotFoundError:
                same = False
            if not same:
                os.close(fd)
                continue
            lock = cls(path, fd)
            try:
                lock._take_over(root, host, flocked)
                lock._write_owner(host)
            except BaseException:
                os.close(fd)
                raise
            return lock
        raise SweepError(f"could not lock {path}: it keeps being replaced")

    @staticmethod
    def _held_message(root: Path, path: Path) -> str:
        # the winner writes its pid just after it locks: wait briefly for it, so the message
        # names the process that holds the lock rather than a dead one before it
        info = None
        for _ in range(20):
            try:
                info = _lock_owner(path.read_text())
            except OSError:
                info = None
            if info is not None and (info.get("host") != _hostname() or _pid_alive(info["pid"])):
                break
            time.sleep(0.025)
        return (f"{root} is locked by another sweep ({_describe_owner(info)}; lock file {path}); "
                "wait for it to finish or write to another folder")

    def _take_over(self, root: Path, host: str, flocked: bool) -> None:
        text = os.pread(self.fd, 4096, 0).decode("utf-8", "replace")
        if not text.strip():
            return
        info = _lock_owner(text)
        if info is None:
            warnings.warn(f"{self.path} was unreadable; taking the lock over", SweepWarning,
                          stacklevel=4)
            return
        if info["host"] != host:
            # a process on another machine: flock may not reach across a network file system
            # and its pid cannot be checked from here
            raise SweepError(f"{root} is locked by a sweep on another host "
                             f"({_describe_owner(info)}); if it is no longer running, delete "
                             f"{self.path}")
        if _pid_alive(info["pid"]) and info["pid"] != os.getpid():
            if not flocked:
                raise SweepError(f"{root} is locked by another sweep ({_describe_owner(info)}; "
                                 f"lock file {self.path}); wait for it to finish or write to "
                                 "another folder")
            warnings.warn(f"{self.path} names pid {info['pid']}, which runs but does not hold the "
                          "lock (its pid was reused); taking the lock over", SweepWarning,
                          stacklevel=4)
        else:
            warnings.warn(f"taking over the stale lock {self.path} of {_describe_owner(info)}, "
                          "which is no longer running", SweepWarning, stacklevel=4)

    def _write_owner(self, host: str) -> None:
        info = {"pid": os.getpid(), "host": host, "started": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
                "started_unix": time.time()}
        data = (json.dumps(info) + "\n").encode()
        os.ftruncate(self.fd, 0)
        os.pwrite(self.fd, data, 0)
        os.fsync(self.fd)

    def release(self) -> None:
        """Remove the lock file, then drop the lock (a process waiting on the old file sees
        it was replaced and opens the new one)."""
        try:
            if os.stat(self.path).st_ino == os.fstat(self.fd).st_ino:
                os.unlink(self.path)
        except OSError:
            pass
        finally:
            os.close(self.fd)


def _hostname() -> str:
    import socket

    return socket.gethostname()


def _open_out(out: str | Path) -> Path:
    """The output folder, created; a one-line :class:`SweepError` if it cannot be."""
    root = Path(out)
    if root.exists() and not root.is_dir():
        raise SweepError(f"the output folder {root} is a file, not a folder")
    try:
        root.mkdir(parents=True, exist_ok=True)
        (root / CHUNK_DIR).mkdir(exist_ok=True)
    except OSError as e:
        raise SweepError(f"cannot create the output folder {root}: {e.strerror or e}") from None
    if not os.access(root, os.W_OK) or not os.access(root / CHUNK_DIR, os.W_OK):
        raise SweepError(f"cannot write to the output folder {root}")
    return root


# ---- progress ------------------------------------------------------------------------------
class _NoBar:
    def update(self, n: int = 1) -> None:
        pass

    def close(self) -> None:
        pass


def _progress_bar(total: int, initial: int, enabled: bool | None, desc: str):
    if enabled is None:
        enabled = sys.stderr.isatty()
    if not enabled:
        return _NoBar()
    try:
        from tqdm import tqdm
    except ImportError:  # pragma: no cover
        warnings.warn("install tqdm for a progress bar", stacklevel=3)
        return _NoBar()
    return tqdm(total=total, initial=initial, unit="sample", desc=desc, smoothing=0.05,
                dynamic_ncols=True, file=sys.stderr)


# ---- the runner ----------------------------------------------------------------------------
def _as_spec(spec: SweepSpec | Mapping[str, Any] | str | Path) -> SweepSpec:
    if isinstance(spec, SweepSpec):
        return spec
    if isinstance(spec, Mapping):
        return SweepSpec.from_dict(spec)
    if isinstance(spec, (str, Path)):
        return SweepSpec.from_toml(spec)
    raise TypeError(f"spec must be a SweepSpec, a dict or a TOML path, not {type(spec).__name__}")


def _bounded_int(name: str, v: Any, high: int, low: int = 1) -> int | None:
    if v is None:
        return None
    if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or not low <= v <= high:
        raise ParameterError(name, v, f"must be an integer >= {low} and <= {high:,}")
    return int(v)


def sweep(
    spec: SweepSpec | Mapping[str, Any] | str | Path,
    *,
    threads: int | None = None,
    backend: str = "threads",
    out: str | Path | None = None,
    client: Any = None,
    chunk_size: int | None = None,
    resume: bool = False,
    progress: bool | None = None,
    callback: Callable[[int, int], Any] | None = None,
    retries: int = 3,
) -> SweepResult:
    """Run a sweep and return its :class:`SweepResult`.

    - ``spec``: a :class:`SweepSpec`, its dict form or the path of a TOML file.
    - ``threads``: threads of the native batch runner (default: the CPUs available; with
      ``backend="dask"``, each worker's thread count).
    - ``backend``: ``"threads"`` (this process) or ``"dask"`` (chunks sent to a
      ``dask.distributed`` cluster: the ``client`` given, or a 2-worker ``LocalCluster`` of
      processes on 127.0.0.1 started and closed here).
    - ``out``: a folder to write ``sweep.json`` and one Parquet file per finished chunk
      (an interrupted sweep loses at most the chunks in flight). Without it the table is
      kept in memory; with it, memory stays flat whatever the sample count and the result
      reads the folder on demand.
    - ``resume``: continue the sweep in ``out``: finished chunks are kept, the rest is run.
      The spec must be the one in ``out`` (its name and ``report`` table may differ; a
      random design may also have a larger ``n``, which extends the sweep).
    - ``chunk_size``: samples per chunk (default :func:`default_chunk_size`). Neither it nor
      ``threads`` nor the backend change the table.
    - ``progress``: a tqdm bar on stderr (samples/s, time left); default: when stderr is a
      terminal. ``callback(done, total)`` is called after every finished chunk.
    - ``retries``: how often Dask retries a chunk whose task raised.

    The output folder is locked for the whole run (``sweep.lock``, see :class:`_FolderLock`):
    a second sweep into it fails at once with a :class:`SweepError`. On resume every chunk
    file is verified (footer, fingerprint, columns, rows, index); a bad one is moved to
    ``rejected/`` with a :class:`SweepWarning` and run again.
    """
    spec = _as_spec(spec)
    if backend not in ("threads", "dask"):
        raise ValueError(f"backend must be 'threads' or 'dask', not {backend!r}")
    threads = _bounded_int("threads", threads, MAX_THREADS)
    chunk = _bounded_int("chunk_size", chunk_size, MAX_CHUNK_SIZE) or default_chunk_size(spec.n_samples)
    retries = _bounded_int("retries", retries, 100, low=0)
    if client is not None and backend != "dask":
        raise ValueError("a client is used with backend='dask'")
    if resume and out is None:
        raise ValueError("resume needs the output folder of the sweep (out=...)")
    metric_names = _metric_names()
    schema = _schema(spec, metric_names)
    fingerprint = _rows_fingerprint(spec.to_dict(), metric_names)
    root = _open_out(out) if out is not None else None
    lock = _FolderLock.acquire(root) if root is not None else None
    try:
        done = _prepare_out(root, spec, resume, metric_names, fingerprint, schema) \
            if root is not None else []
        n_done = sum(b - a for a, b in done)
        elapsed, table = _run(spec, _todo(done, spec.n_samples, chunk), n_done, root, schema,
                              fingerprint, backend, threads, client, retries, progress, callback)
    finally:
        if lock is not None:
            lock.release()
    return SweepResult(spec, path=root, table=table, elapsed_s=elapsed,
                       n_run=spec.n_samples - n_done, fingerprint=fingerprint,
                       metric_names=metric_names)


def _run(spec: SweepSpec, todo: Iterator[tuple[int, int]], n_done: int, root: Path | None,
         schema, fingerprint: str, backend: str, threads: int | None, client: Any, retries: int,
         progress: bool | None, callback: Callable[[int, int], Any] | None):
    """Run the ranges ``todo``; returns the wall time [s] and, without a folder, the table."""
    memory: dict[int, Any] = {}
    bar = _progress_bar(spec.n_samples, n_done, progress, spec.name)
    state = {"done": n_done}

    def finish(start: int, stop: int, values: Mapping[str, np.ndarray], res: Mapping[str, Any]) -> None:
        table = _chunk_table(schema, start, stop, values, res)
        if root is not None:
            _write_chunk(root, start, stop, table, fingerprint)
        else:
            memory[start] = table
        state["done"] += stop - start
        bar.update(stop - start)
        if callback is not None:
            callback(state["done"], spec.n_samples)

    t0 = time.perf_counter()
    try:
        if backend == "threads":
            _run_threads(spec, todo, finish, threads or _default_threads())
        else:
            _run_dask(spec, todo, finish, client, threads, retries)
    finally:
        bar.close()
    elapsed = time.perf_counter() - t0
    table = None
    if root is None:
        pa, _ = _require_pyarrow()
        table = pa.concat_tables([memory[k] for k in sorted(memory)]) if memory else schema.empty_table()
    return elapsed, table


def _run_threads(spec: SweepSpec, todo: Iterator[tuple[int, int]], finish: Callable,
                 threads: int) -> None:
    """Chunks one after another; the next chunk is sampled and prepared while the native
    runner (GIL released) works on the current one."""
    from concurrent.futures import ThreadPoolExecutor

    ex = ThreadPoolExecutor(1, thread_name_prefix="clutchjudder-sweep")
    try:
        pending = None
        for start, stop in todo:
            values = spec.sample(start, stop)
            prep = _prepare_chunk(spec.base, values, stop - start)
            fut = ex.submit(_run_prepared, prep, threads)
            if pending is not None:
                finish(*pending[0], pending[1], pending[2].result())
            pending = ((start, stop), values, fut)
        if pending is not None:
            finish(*pending[0], pending[1], pending[2].result())
    finally:
        ex.shutdown(wait=True, cancel_futures=True)


def _error_result(count: int, exc: BaseException) -> dict[str, Any]:
    return {"status": ["error"] * count, "flag": [type(exc).__name__] * count,
            "message": [f"the task failed on the cluster: {exc}"] * count,
            "steps": np.zeros(count, np.int64),
            "metrics": {k: np.full(count, np.nan) for k in _metric_names()}}


def _start_local_cluster():
    import distributed

    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                       host="127.0.0.1", dashboard_address=None,
                                       silence_logs=logging.ERROR)
    return distributed.Client(cluster), cluster


def _run_dask(spec: SweepSpec, todo: Iterator[tuple[int, int]], finish: Callable, client: Any,
              threads: int | None, retries: int) -> None:
    """Chunks as tasks on a Dask cluster, a bounded number in flight. A chunk whose task
    fails after its retries (or whose worker keeps dying) is split in two and resubmitted,
    down to single samples, which are then recorded as errors."""
    try:
        import distributed
    except ImportError:
        raise SweepError("the dask backend needs dask.distributed: pip install 'clutchjudder[dask]' "
                         "(or dask distributed)") from None
    first = next(todo, None)
    if first is None:  # nothing to run: no cluster started
        return
    todo = itertools.chain([first], todo)
    own = None
    if client is None:
        client, cluster = _start_local_cluster()
        own = (client, cluster)
    futures: dict[Any, tuple[int, int, dict[str, np.ndarray]]] = {}
    try:
        base_dict = spec.base.to_dict()
        token = uuid.uuid4().hex[:12]
        n_threads = sum(client.nthreads().values()) or 1
        max_in_flight = max(2, 2 * n_threads)
        ac = distributed.as_completed()

        def submit(start: int, stop: int, values: dict[str, np.ndarray] | None = None) -> None:
            if values is None:
                values = spec.sample(start, stop)
            payload = {nm: v.tolist() for nm, v in values.items()}
            fut = client.submit(_dask_chunk, base_dict, payload, stop - start, threads,
                                key=f"clutchjudder-sweep-{token}-{start}-{stop}", retries=retries,
                                pure=False)
            futures[fut] = (start, stop, values)
            ac.add(fut)

        def fill() -> None:
            while len(futures) < max_in_flight:
                nxt = next(todo, None)
                if nxt is None:
                    return
                submit(*nxt)

        fill()
        for fut in ac:
            start, stop, values = futures.pop(fut)
            try:
                res = fut.result()
            except Exception as e:  # noqa: BLE001 - a chunk that fails never stops the sweep
                if stop - start > 1:
                    mid = (start + stop) // 2
                    _LOG.warning("chunk %d-%d failed on the cluster (%s); splitting it", start, stop, e)
                    submit(start, mid, {k: v[: mid - start] for k, v in values.items()})
                    submit(mid, stop, {k: v[mid - start:] for k, v in values.items()})
                    continue
                res = _error_result(1, e)
            finally:
                fut.release()
            finish(start, stop, values, res)
            fill()
    finally:
        if futures:
            try:
                client.cancel(list(futures))
            except Exception:  # noqa: BLE001 - best effort on the way out
                pass
        if own is not None:
            own[0].close()
            own[1].close()


# ---- results -------------------------------------------------------------------------------
class SweepResult:
    """The table of a sweep: one row per sample, ordered by index.

    Columns: ``index``, one per swept parameter (its dotted name), ``status`` (one of
    :data:`STATUSES`), ``flag`` (``SUCCESS``, the solver's flag name, ``ParameterError``...),
    ``message`` (the reason a sample failed, '' when ok), ``steps`` (integrator steps) and the
    metrics of :attr:`Result.metrics` as float64 (NaN where a sample failed; booleans as
    0/1). Backed by the output folder when the sweep had one (read on demand).
    """

    def __init__(self, spec: SweepSpec, *, path: Path | None = None, table: Any = None,
                 elapsed_s: float | None = None, n_run: int | None = None,
                 fingerprint: str | None = None, metric_names: Sequence[str] | None = None):
        self.spec = spec
        self.path = Path(path) if path is not None else None
        self._table = table
        self.elapsed_s = elapsed_s
        self.n_run = n_run
        self._metric_names = tuple(metric_names) if metric_names is not None else None
        self._fingerprint = fingerprint
        self._verified: dict[tuple, bool] = {}  # chunk files checked once (by inode, size, mtime)

    @classmethod
    def load(cls, path: str | Path) -> SweepResult:
        """The result stored in a sweep's output folder (complete or not).

        ``sweep.json`` must match its fingerprint and every chunk file must be a whole chunk
        of this spec: otherwise a :class:`SweepError` names the file (resuming the sweep
        moves a bad chunk aside and runs it again).
        """
        root = Path(path)
        meta = _read_meta(root)
        res = cls(_meta_spec(root, meta), path=root, fingerprint=meta["fingerprint"],
                  metric_names=meta["metrics"])
        res._ranges()  # verify every chunk now, not at the first read
        return res

    @property
    def names(self) -> tuple[str, ...]:
        return self.spec.names

    @property
    def metric_names(self) -> tuple[str, ...]:
        if self._metric_names is None:
            if self.path is not None:
                self._metric_names = tuple(_read_meta(self.path)["metrics"])
            else:
                self._metric_names = tuple(f.name for f in self._table.schema)[len(self.spec.names) + 5:]
        return self._metric_names

    def _ranges(self) -> list[tuple[int, int]]:
        """The verified chunk ranges of the folder (read again: a sweep may be running)."""
        if self._fingerprint is None:
            self._fingerprint = _rows_fingerprint(self.spec.to_dict(), self.metric_names)
        return _scan_chunks(self.path, self._fingerprint, _schema(self.spec, self.metric_names),
                            self.spec.n_samples, repair=False, cache=self._verified)

    @property
    def n_done(self) -> int:
        if self.path is None:
            return self._table.num_rows
        return sum(b - a for a, b in self._ranges())

    @property
    def complete(self) -> bool:
        return self.n_done == self.spec.n_samples

    def table(self, columns: Sequence[str] | None = None):
        """The rows as a ``pyarrow.Table`` (optionally only some columns), by index."""
        pa, pq = _require_pyarrow()
        if self.path is None:
            return self._table if columns is None else self._table.select(list(columns))
        files = [_chunk_path(self.path, a, b) for a, b in self._ranges()]
        cols = None if columns is None else list(columns)
        if not files:
            return _schema(self.spec, self.metric_names).empty_table() if cols is None else \
                _schema(self.spec, self.metric_names).empty_table().select(cols)
        return pa.concat_tables([pq.read_table(f, columns=cols) for f in files])

    def to_pandas(self, columns: Sequence[str] | None = None):
        """The rows as a pandas DataFrame indexed by sample index."""
        cols = None if columns is None else ["index", *[c for c in columns if c != "index"]]
        return self.table(cols).to_pandas().set_index("index")

    def status_counts(self) -> dict[str, int]:
        """Rows per status (every status of :data:`STATUSES`, zero included)."""
        st = self.table(["status"]).column("status").to_pylist()
        return {s: st.count(s) for s in STATUSES}

    def failures(self):
        """The rows that did not simulate, as a DataFrame (status, flag, message, inputs)."""
        df = self.to_pandas([*self.names, "status", "flag", "message"])
        return df[df["status"] != "ok"]

    def metric(self, name: str) -> np.ndarray:
        """One metric column as a float64 array, by sample index."""
        return self.table([name]).column(name).to_numpy()

    def probability(self, metric: str, threshold: float, **kwargs: Any):
        """Share of samples with ``metric`` above ``threshold``, with a confidence interval
        (see :func:`clutchjudder.sweep_analysis.probability`)."""
        from ..sweep_analysis import probability

        return probability(self, metric, threshold, **kwargs)

    def report(self, out: str | Path | None = None, **kwargs: Any) -> Path:
        """Write figures and a Markdown summary (see :func:`clutchjudder.sweep_analysis.write_report`)."""
        from ..sweep_analysis import write_report

        return write_report(self, out=out, **kwargs)

    def __len__(self) -> int:
        return self.n_done

    def __repr__(self) -> str:
        where = f" in {self.path}" if self.path is not None else ""
        return (f"<SweepResult {self.spec.name!r}: {self.n_done}/{self.spec.n_samples} samples, "
                f"design {self.spec.design}{where}>")
