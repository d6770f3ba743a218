"""Run one engagement of any driveline natively: ``simulate_driveline(driveline) -> DrivelineResult``.

:func:`clutchjudder.simulate` calls this for a :class:`~clutchjudder.driveline.Driveline`
that is not the paper's chain (and for the paper's chain with ``core="general"``, the check
of the general core against the fixed-size one).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from . import _core
from ._common import output_times
from .driveline_result import DrivelineResult
from .errors import IntegrationError, ParameterError
from .parameters import SOLVER_METHODS, SolverOptions

if TYPE_CHECKING:
    from .driveline import Driveline


def native_driveline(driveline: Driveline) -> Any:
    """The native model (``_core.DrivelineModel``) of a driveline; its checks as ParameterError."""
    try:
        return _core.DrivelineModel(driveline.native_spec())
    except ValueError as e:  # the core's own limits (std::invalid_argument)
        raise ParameterError("driveline", driveline.name, str(e)) from None


def simulate_driveline(driveline: Driveline, solver: SolverOptions | None = None,
                       model: Any = None) -> DrivelineResult:
    """Simulate one engagement of ``driveline`` with the general native core.

    ``solver`` (default :class:`~clutchjudder.parameters.SolverOptions`) sets the tolerances,
    output grid, method and limits. Raises :class:`IntegrationError` (with the partial result)
    when the integrator fails.
    """
    s = SolverOptions() if solver is None else solver
    if model is None:
        model = native_driveline(driveline)
    t = output_times(s.t_end, s.output_rate_hz)
    raw = _core.run_driveline(model, model.initial_state(), t, s.rtol, s.atol, int(s.max_steps),
                              int(s.max_events), s.max_step, int(s.max_order),
                              s.stability_limit_detection, SOLVER_METHODS[s.method])
    rows = raw["rows"]
    result = DrivelineResult(driveline, model, s, raw["output"][:rows], raw["events"], raw["stats"])
    if raw["flag"] != 0:  # NON_FINITE_OUTPUT too: the core checks every row it writes
        raise IntegrationError(raw["flag_name"], raw["flag"], raw["t_reached"],
                               f"driveline {driveline.name!r}: {raw['message']}", result, s.method)
    return result
