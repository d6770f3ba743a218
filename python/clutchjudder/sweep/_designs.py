"""The sweep designs: rows of the unit cube (random, Sobol', Latin hypercube, Saltelli), the
Gaussian copula of correlated groups, and the rows of a full factorial. Each row depends only
on the seed and its index, never on the chunk it is drawn in."""

from __future__ import annotations

import warnings
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from ._base import _U_MIN, _special
from ._distributions import CorrelatedGroup, Distribution


def random_rows(seed: int, d: int, start: int, stop: int) -> np.ndarray:
    """Independent uniform rows start:stop, each from its own spawned stream (seed, index)."""
    u = np.empty((stop - start, d))
    for j, i in enumerate(range(start, stop)):
        rng = np.random.default_rng(np.random.SeedSequence(entropy=seed, spawn_key=(i,)))
        u[j] = rng.random(d)
    return u


def sobol_rows(seed: int, d: int, start: int, stop: int) -> np.ndarray:
    """Rows start:stop of a scrambled Sobol' sequence (fast-forwarded to start)."""
    from scipy.stats import qmc

    eng = qmc.Sobol(d, scramble=True, rng=np.random.default_rng(np.random.SeedSequence(seed)))
    if start:
        eng.fast_forward(start)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # balance warnings for n not a power of 2: said at load
        return eng.random(stop - start)


def whole_design(design: str, seed: int, n: int, names: Sequence[str], second_order: bool) -> np.ndarray:
    """A design that exists only whole: a Latin hypercube of n rows, or Saltelli's n (2d + 2)
    (second order) or n (d + 2) rows for Sobol' indices."""
    d = len(names)
    rng = np.random.default_rng(np.random.SeedSequence(seed))
    if design == "lhs":
        from scipy.stats import qmc

        u = qmc.LatinHypercube(d, rng=rng).random(n)
    elif design == "saltelli":
        from SALib.sample import sobol as salib_sobol

        problem = {"num_vars": d, "names": list(names), "bounds": [[0.0, 1.0]] * d}
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            u = salib_sobol.sample(problem, n, calc_second_order=second_order, scramble=True, seed=rng)
    else:
        raise ValueError(f"design {design!r} is not drawn whole")
    return np.ascontiguousarray(u, dtype=float)


def correlate(u: np.ndarray, names: Sequence[str], groups: Sequence[CorrelatedGroup]) -> np.ndarray:
    """Unit rows clipped to [_U_MIN, 1 - _U_MIN], with each correlated group's columns through
    its Gaussian copula (normal scores times the Cholesky factor, back to probabilities)."""
    u = np.clip(u, _U_MIN, 1.0 - _U_MIN)
    index = {nm: j for j, nm in enumerate(names)}
    for g in groups:
        cols = [index[nm] for nm in g.names]
        z = _special().ndtri(u[:, cols])
        chol = g.cholesky
        # z @ chol.T, spelled out element by element: a BLAS product may round differently
        # with the number of rows, and a sample must not depend on the chunk it is in
        zc = np.zeros_like(z)
        for i in range(len(cols)):
            for j in range(i + 1):
                zc[:, i] += chol[i, j] * z[:, j]
        u[:, cols] = np.clip(_special().ndtr(zc), _U_MIN, 1.0 - _U_MIN)
    return u


def factorial_rows(parameters: Mapping[str, Distribution], levels: Sequence[Sequence[Any]],
                   start: int, stop: int) -> dict[str, np.ndarray]:
    """Rows start:stop of the full factorial of the levels, the last parameter fastest."""
    digits = np.unravel_index(np.arange(start, stop), [len(lv) for lv in levels])
    out = {}
    for (nm, dist), lv, dg in zip(parameters.items(), levels, digits, strict=True):
        arr = np.array(lv, dtype=float if dist.numeric else object)
        out[nm] = arr[dg]
    return out
