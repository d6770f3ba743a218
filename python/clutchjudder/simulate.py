"""Run one clutch engagement natively: ``simulate(params) -> Result``."""

from __future__ import annotations

import math

import numpy as np

from . import _core
from .errors import IntegrationError
from .parameters import SOLVER_METHODS, ClutchParameters
from .result import Result


def output_times(t_end: float, rate_hz: float) -> np.ndarray:
    """The output grid 0, 1/rate, ... up to and including t_end [s]."""
    n = int(math.floor(t_end * rate_hz + 1e-9))
    t = np.arange(n + 1) / rate_hz
    if t[-1] < t_end * (1 - 1e-12):
        t = np.append(t, t_end)
    return t


def failure_message(params: ClutchParameters, flag_name: str, message: str) -> str:
    """The core's failure text, with what only Python knows: the lining's name."""
    if flag_name == "NEGATIVE_FRICTION":
        return f"lining {params.lining.name!r}: {message}"
    return message


def simulate(
    params: ClutchParameters,
    *,
    t_end: float | None = None,
    output_rate_hz: float | None = None,
    rtol: float | None = None,
    atol: float | None = None,
) -> Result:
    """Simulate one engagement with the C++ core (GIL released while it runs).

    Keyword arguments override ``params.solver``: ``t_end`` [s], ``output_rate_hz`` [Hz],
    ``rtol`` [-] and ``atol`` [rad, rad/s]. Raises :class:`IntegrationError` (with the
    partial result) when the integrator fails, and :class:`ParameterError` on bad input.
    """
    if not isinstance(params, ClutchParameters):
        raise TypeError(f"params must be ClutchParameters, not {type(params).__name__}")
    overrides = {k: v for k, v in dict(t_end=t_end, output_rate_hz=output_rate_hz,
                                       rtol=rtol, atol=atol).items() if v is not None}
    if overrides:
        params = params.replace(**{f"solver.{k}": v for k, v in overrides.items()})
    s = params.solver
    model = params.to_native()
    t = output_times(s.t_end, s.output_rate_hz)
    raw = _core.run(model, params.initial_state(), t, s.rtol, s.atol, int(s.max_steps),
                    int(s.max_events), s.max_step, int(s.max_order), s.stability_limit_detection,
                    SOLVER_METHODS[s.method])
    rows = raw["rows"]
    result = Result(params, model, raw["output"][:rows], raw["events"], raw["stats"])
    if raw["flag"] != 0:
        raise IntegrationError(raw["flag_name"], raw["flag"], raw["t_reached"],
                               failure_message(params, raw["flag_name"], raw["message"]),
                               result, s.method)
    if not np.isfinite(result.data).all():
        raise IntegrationError("NON_FINITE_OUTPUT", -1, float(result.t[-1]),
                               "the solution holds non-finite values", result, s.method)
    return result
