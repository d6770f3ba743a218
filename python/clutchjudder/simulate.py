"""Run one clutch engagement natively: ``simulate(params) -> Result``.

``params`` is the paper's :class:`ClutchParameters` or any
:class:`~clutchjudder.driveline.Driveline`; a driveline in the paper's form runs on the
paper's fixed-size core (its results are those of its parameters, bit for bit), any other on
the general core (:mod:`clutchjudder.driveline_simulate`).
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING, Any, overload

import numpy as np

from . import _core
from ._common import output_times
from .errors import IntegrationError
from .parameters import SOLVER_METHODS, ClutchParameters, SolverOptions
from .result import Result

if TYPE_CHECKING:
    from .driveline import Driveline
    from .driveline_result import DrivelineResult

CORES = ("auto", "paper", "general")


def failure_message(params: ClutchParameters, flag_name: str, message: str) -> str:
    """The core's failure text, with what only Python knows: the lining's name."""
    if flag_name == "NEGATIVE_FRICTION":
        return f"lining {params.lining.name!r}: {message}"
    return message


@overload
def simulate(params: ClutchParameters, *, t_end: float | None = None,
             output_rate_hz: float | None = None, rtol: float | None = None,
             atol: float | None = None, solver: SolverOptions | None = None,
             core: str = "auto") -> Result: ...
@overload
def simulate(params: Driveline, *, t_end: float | None = None,
             output_rate_hz: float | None = None, rtol: float | None = None,
             atol: float | None = None, solver: SolverOptions | None = None,
             core: str = "auto") -> Result | DrivelineResult: ...
def simulate(
    params: ClutchParameters | Driveline,
    *,
    t_end: float | None = None,
    output_rate_hz: float | None = None,
    rtol: float | None = None,
    atol: float | None = None,
    solver: SolverOptions | None = None,
    core: str = "auto",
) -> Result | DrivelineResult:
    """Simulate one engagement with the C++ core (GIL released while it runs).

    ``params``: the paper's parameters or any driveline. ``solver`` replaces the solver
    options (``params.solver`` for parameters; the defaults for a driveline); the keyword
    arguments then override them: ``t_end`` [s], ``output_rate_hz`` [Hz], ``rtol`` [-] and
    ``atol`` [rad, rad/s]. ``core``: "auto" (the paper's fixed-size core for the paper's
    chain, the general core for any other driveline), "paper" or "general" (a driveline in
    the paper's form on the general core: the check of one against the other).
    Returns a :class:`Result` (the paper's chain) or a
    :class:`~clutchjudder.driveline_result.DrivelineResult`. Raises
    :class:`IntegrationError` (with the partial result) when the integrator fails, and
    :class:`ParameterError` on bad input.
    """
    from .driveline import Driveline
    from .errors import ParameterError

    if core not in CORES:
        raise ParameterError("core", core, f"must be one of {CORES}")
    if solver is not None and not isinstance(solver, SolverOptions):
        raise ParameterError("solver", solver, "must be a SolverOptions")
    if isinstance(params, Driveline):
        paper = params.to_parameters() if core != "general" else None
        if paper is None:
            if core == "paper":
                raise ParameterError("core", core, f"driveline {params.name!r} is not in the "
                                     "paper's form (7 bodies flywheel..vehicle, one clutch)")
            from .driveline_simulate import simulate_driveline

            s = solver if solver is not None else SolverOptions()
            given: dict[str, Any] = dict(t_end=t_end, output_rate_hz=output_rate_hz, rtol=rtol,
                                         atol=atol)
            overrides = {k: v for k, v in given.items() if v is not None}
            if overrides:
                s = dataclasses.replace(s, **overrides)
            return simulate_driveline(params, s)
        params = paper if solver is None else paper.replace(solver=solver)
    elif not isinstance(params, ClutchParameters):
        raise TypeError(f"params must be ClutchParameters or a Driveline, not {type(params).__name__}")
    elif core == "general":
        from .driveline import Driveline as _D

        return simulate(_D.from_parameters(params), t_end=t_end, output_rate_hz=output_rate_hz,
                        rtol=rtol, atol=atol, solver=solver or params.solver, core="general")
    elif solver is not None:
        params = params.replace(solver=solver)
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
