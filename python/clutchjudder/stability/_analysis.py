"""The judder-propensity analysis of one parameter set, in one call (the CLI's)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .._fields import is_number
from ..errors import ParameterError
from ._criterion import paper_criterion
from ._linearisation import (
    MAX_SLIP_SPEED,
    along_engagement,
    equivalent_damping,
    ideal_slip_amplification,
    linearise,
)
from ._maps import (
    Sensitivity,
    clamp_load_sensitivity,
    map_slip_load,
    map_slope_damping,
    release_time_sensitivity,
)
from ._plots import plot_engagement_stability, plot_friction_curves, plot_maps, plot_sensitivity

if TYPE_CHECKING:

    from ..parameters import ClutchParameters

# The paper's initial slip speed at the mean radius: 1000 rpm at R = 0.1 m [m/s] (MODEL.md 3, 5).


# The default clamp load of :func:`analyse` is this fraction of the largest load at which the
# friction torque stays below the engine's torque cap at every slip speed (see below).
UNCAPPED_LOAD_FRACTION = 0.9


def default_clamp_load(params: ClutchParameters) -> float:
    """The clamp load [N] at which :func:`analyse` (and ``clutchjudder stability``) looks.

    At the full clamp load (``clutch.max_clamp_load``, 6000 N in the paper) the friction torque
    n R mu(v) F_n is far above the engine's torque cap M_e at every slip speed, so the
    linearised friction is "capped" (M_f = M_e, its slope does not act) and the criterion of
    Eq. 1-2 decides nothing. Judder is decided while the load rises through the range where
    the friction torque is below the cap: this returns ``UNCAPPED_LOAD_FRACTION`` (0.9) of
    the largest such load over the whole slip range 0 to R |omega_fly - omega_disc| at the
    start, M_e / (n R max mu(v)), rounded down to 10 N, and ``clutch.max_clamp_load`` if
    that is smaller (2420 N for the paper's lining A, 1490 N for D).
    """
    p = params
    R, nf = p.clutch.mean_radius, p.clutch.friction_faces
    v_top = R * abs(p.initial.flywheel_speed - p.initial.driven_speed)
    mu_max = float(np.max(p.lining.mu(np.linspace(0.0, v_top, 2001))))
    full = float(p.clutch.max_clamp_load)
    if not (mu_max > 0 and math.isfinite(p.engine.torque_cap)):
        return full
    fn = UNCAPPED_LOAD_FRACTION * p.engine.torque_cap / (nf * R * mu_max)
    return min(full, math.floor(fn / 10.0) * 10.0 if fn >= 10.0 else fn)


# ==== one call for the CLI =================================================================
def analyse(params: ClutchParameters, clamp_load: float | None = None,
            damping: float | None = None, slip_speeds: Sequence[float] | None = None,
            out_dir: str | Path | None = None, sensitivities: bool = True,
            output_rate_hz: float = 1000.0, dpi: float = 120, progress=None) -> dict[str, Any]:
    """The judder-propensity analysis of one parameter set, as a JSON-ready dict.

    Eq. 1-2 at ``clamp_load`` [N] (default :func:`default_clamp_load`: below the engine's
    torque cap, where the friction slope acts) with ``damping`` c
    [N s/m] (default: the driveline's c_eq), the linearised driveline at ``slip_speeds``
    [m/s], the growth rate along the simulated engagement and, with ``out_dir``, the figures
    (criterion, maps, engagement stability, sensitivities) and ``stability.json`` written
    there. ``progress(label, i, n)`` is called as the steps finish.
    """
    from ..plotting import check_dpi, save_figure
    from ..simulate import simulate

    if out_dir is not None:
        check_dpi(dpi)  # before the runs, not after them
    for i, v in enumerate(slip_speeds or ()):
        if not (is_number(v) and 0 <= v <= MAX_SLIP_SPEED):
            raise ParameterError(f"slip_speeds[{i}]", v,
                                 f"must be a number from 0 to {MAX_SLIP_SPEED:g} m/s", "m/s")
    p = params
    fn = default_clamp_load(p) if clamp_load is None else float(clamp_load)
    c_eq = equivalent_damping(p)
    c = c_eq if damping is None else float(damping)
    v_top = p.clutch.mean_radius * abs(p.initial.flywheel_speed - p.initial.driven_speed)
    speeds = list(slip_speeds) if slip_speeds is not None else \
        [x for x in (0.25, 0.5, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 8.0, 10.0) if x <= v_top] or [v_top]
    step = [0]
    n_steps = 3 + (2 if sensitivities else 0) + (1 if out_dir else 0)

    def tick(label: str) -> None:
        step[0] += 1
        if progress is not None:
            progress(label, step[0], n_steps)

    crit = paper_criterion(p.lining, c, fn, np.linspace(0.0, v_top, 2001))
    points = [linearise(p, v, fn) for v in speeds]
    uncapped = [linearise(p, v, fn, torque_cap=False) for v in speeds]
    tick("criterion and operating points")
    r = simulate(p, output_rate_hz=output_rate_hz)
    es = along_engagement(r)
    tick("growth along the engagement")
    maps = [map_slip_load(p), map_slope_damping(p, clamp_load=fn)]
    tick("stability maps")
    sens: list[Sensitivity] = []
    if sensitivities:
        sens.append(release_time_sensitivity(p, output_rate_hz=output_rate_hz))
        tick("release-time sensitivity")
        sens.append(clamp_load_sensitivity(p, output_rate_hz=output_rate_hz))
        tick("clamp-load sensitivity")
    report: dict[str, Any] = {
        "parameters": p.name, "lining": p.lining.name, "stiffness_reading": p.stiffness_reading,
        "clamp_load_N": fn, "damping_N_s_per_m": c, "equivalent_damping_N_s_per_m": c_eq,
        "criterion": crit.to_dict(),
        "operating_points": [{**x.to_dict(), "growth_rate_without_cap": u.growth_rate}
                             for x, u in zip(points, uncapped, strict=True)],
        "engagement": {**es.summary(), "metrics": r.metrics},
        "ideal_slip_amplification": ideal_slip_amplification(p),
        "sensitivities": [s.to_dict() for s in sens],
        "maps": [{"kind": m.kind, "info": m.info,
                  "growth_range_per_s": [float(np.nanmin(m.growth)), float(np.nanmax(m.growth))]}
                 for m in maps],
        "figures": [],
    }
    if out_dir is not None:
        import json

        from .._common import json_ready as _json_ready

        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        figs = {"criterion.png": plot_friction_curves([p.lining], v_top, fn, c),
                "stability_engagement.png": plot_engagement_stability([(p.lining.name, r, es)]),
                "stability_maps.png": plot_maps(maps)}
        if sens:
            figs["sensitivity.png"] = plot_sensitivity(sens)
        for name, f in figs.items():
            save_figure(f, out / name, dpi=dpi)
            report["figures"].append(name)
        (out / "stability.json").write_text(json.dumps(_json_ready(report), indent=2,
                                                       allow_nan=False) + "\n")
        tick(f"figures written to {out}")
    report["_objects"] = {"criterion": crit, "points": points, "uncapped": uncapped,
                          "result": r, "engagement": es,
                          "maps": maps, "sensitivities": sens}
    return report
