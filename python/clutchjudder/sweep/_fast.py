"""The sweep's fast path: a chunk of a parameter-set base run by
:func:`clutchjudder.batch.run_batch_overrides` (each sample's native model built in C++ from
arrays) instead of one :class:`ClutchParameters` built in Python per sample.

The object path marks a sample whose values the parameter set refuses ``"invalid"`` with the
ParameterError's text, while run_batch_overrides raises one error for the whole call. So the
samples the object path could refuse are found here first, per sample and vectorised, with
the checks ClutchParameters runs on the fields concerned (each field's own check, the cushion
within the plate travel, mu >= 0 over the sample's slip range on the same grid); those
suspects (few) take the object path, which gives their text, and the rest are run at once.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .._common import INDEXED_NAME
from ..batch import _MU_NAMES, OVERRIDE_FIELDS, OverrideBatchResult, field_mask, run_batch_overrides
from ..parameters import ClutchParameters

# ClutchParameters._check_friction_positive's grid: 2001 points from 0 to the slip range's top
_MU_GRID_POINTS = 2001
# samples per block of the mu check: the (block, 2001) grid stays about 0.5 MB, in cache
_MU_BLOCK = 32


@dataclass(frozen=True)
class FastChunk:
    """A chunk for run_batch_overrides: ``values[name]`` (float64) of the samples ``where``
    (their indices in the chunk); ``suspects``: the indices the object path must build, as
    one of its checks may refuse them; ``given``: the values as given (an int stays an int
    in the object path's texts)."""

    base: ClutchParameters
    given: Mapping[str, Sequence[Any] | np.ndarray]
    values: dict[str, np.ndarray]
    where: np.ndarray
    suspects: np.ndarray

    def run(self, threads: int) -> OverrideBatchResult:
        """run_batch_overrides on the samples ``where`` (raises what it raises)."""
        return run_batch_overrides(self.base, {k: v[self.where] for k, v in self.values.items()},
                                   threads=threads)


def plan_fast_chunk(base: Any, values: Mapping[str, Sequence[Any] | np.ndarray], count: int,
                    solver: Any = None, launches: Any = None,
                    schedule: Any = None) -> FastChunk | None:
    """The chunk as a :class:`FastChunk`, or None when only the object path can run it: a
    base that is not a parameter set, a solver, launches or a schedule given, a name that
    run_batch_overrides does not take (a lining coefficient needs a polynomial base lining
    that has it), values that are not ``count`` plain real numbers (no booleans, strings or
    objects), or a table lining whose slip range a swept name moves (its mu check is not
    repeated here)."""
    if not isinstance(base, ClutchParameters) or solver is not None or launches is not None \
            or schedule is not None or not values or count < 1:
        return None
    lining = base.lining
    cols: dict[str, np.ndarray] = {}
    for name, raw in values.items():
        if name not in OVERRIDE_FIELDS:
            return None
        if name.startswith("lining."):
            m = INDEXED_NAME.match(name)
            if lining.is_table or m is None or int(m["i"]) >= len(lining.coefficients):
                return None
        elif lining.is_table and name in _MU_NAMES:
            return None
        v = np.asarray(raw)
        if v.ndim != 1 or len(v) != count or v.dtype.kind not in "fiu":
            return None
        cols[name] = v.astype(np.float64)
    suspect = _suspects(base, cols, count)
    return FastChunk(base, values, cols, np.flatnonzero(~suspect), np.flatnonzero(suspect))


def _suspects(base: ClutchParameters, cols: dict[str, np.ndarray], n: int) -> np.ndarray:
    """(n,) bool: the samples one of ClutchParameters' checks may refuse (the base is valid,
    so only the checks that read a swept field can)."""
    bad = np.zeros(n, dtype=bool)
    for name, v in cols.items():
        bad |= ~_field_ok(base, name, v)

    def value(name: str) -> Any:
        return cols[name] if name in cols else base.get(name)

    if "clutch.cushion_travel" in cols or "engagement.plate_travel" in cols:
        bad |= np.asarray(value("clutch.cushion_travel") > value("engagement.plate_travel"))
    if any(name.startswith("lining.") or name in _MU_NAMES for name in cols):
        # (a table lining never gets here: plan_fast_chunk leaves it to the object path)
        bad |= _negative_mu(base, cols, n, value)
    return bad


def _field_ok(base: ClutchParameters, name: str, v: np.ndarray) -> np.ndarray:
    """(n,) bool: ``v`` passes the field's own check (batch.field_mask, what
    run_batch_overrides checks too)."""
    return field_mask(base, name, v)[0]


def _negative_mu(base: ClutchParameters, cols: dict[str, np.ndarray], n: int,
                 value: Any) -> np.ndarray:
    """(n,) bool: mu(v) < 0 (or not a number) somewhere on a sample's grid, computed as
    ClutchParameters._check_friction_positive computes it for one parameter set (its slip
    range's top, np.linspace's points, np.polyval's Horner sum), so the same samples are
    refused."""
    with np.errstate(all="ignore"):
        slip = np.abs(value("initial.flywheel_speed") - value("initial.driven_speed"))
        top = np.broadcast_to(value("clutch.mean_radius") * np.maximum(slip, value("clutch.karnopp_band"))
                              * 1.05, (n,))
        coeffs = [np.broadcast_to(cols.get(f"lining.coefficients[{i}]", c), (n,))
                  for i, c in enumerate(base.lining.coefficients)]
        steps = np.arange(_MU_GRID_POINTS, dtype=np.float64)
        out = np.zeros(n, dtype=bool)
        for b in range(0, n, _MU_BLOCK):
            t = top[b:b + _MU_BLOCK, None]
            step = t / (_MU_GRID_POINTS - 1)
            v = steps * step  # np.linspace(0, t, 2001): i * step ...
            tiny = (step == 0)[:, 0]
            if tiny.any():  # ... or, where the step underflows to 0, i / 2000 * t ...
                v[tiny] = steps / (_MU_GRID_POINTS - 1) * t[tiny]
            v[:, -1:] = t  # ... and the end point exactly
            mu = np.zeros_like(v)
            for c in coeffs:  # np.polyval: y = y * x + p, from the highest power (in place)
                mu *= v
                mu += c[b:b + _MU_BLOCK, None]
            out[b:b + _MU_BLOCK] = ~(mu >= 0).all(axis=1)
    return out
