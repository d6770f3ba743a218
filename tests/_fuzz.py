"""Randomised engagements for the fuzz tests: the paper preset with +-50 % on every inertia,
stiffness, the clamp load, the release time and each lining coefficient (issue 10's fuzz)."""

from __future__ import annotations

import numpy as np

import clutchjudder as cj

_SCALED = (
    "inertias.flywheel", "inertias.disc", "inertias.hub", "inertias.gearbox",
    "inertias.differential", "inertias.wheels", "inertias.vehicle",
    "compliances.input_shaft.stiffness", "compliances.propeller_shaft.stiffness",
    "compliances.half_shafts.stiffness", "compliances.tyres.stiffness",
    "damper.stiffness_drive_1", "damper.stiffness_drive_2",
    "damper.stiffness_coast_1", "damper.stiffness_coast_2",
    "clutch.max_clamp_load", "engagement.release_time",
)


def random_engagement(rng: np.random.Generator, lining: str = "B", t_end: float = 9.0,
                      spread: float = 0.5, **fixed) -> cj.ClutchParameters:
    """One engagement with every scaled parameter times U(1 - spread, 1 + spread)."""
    base = cj.paper_parameters(lining)
    kw = {name: float(base.get(name) * rng.uniform(1 - spread, 1 + spread)) for name in _SCALED}
    coeffs = np.asarray(base.lining.coefficients) * rng.uniform(1 - spread, 1 + spread,
                                                                len(base.lining.coefficients))
    kw["lining"] = cj.FrictionMaterial(name=f"{lining} randomised", coefficients=tuple(coeffs),
                                       source="fuzz sample")
    kw["solver.t_end"] = t_end
    kw.update(fixed)
    return base.replace(**kw)


def random_engagements(n: int, seed: int, **kw) -> list[cj.ClutchParameters]:
    """n engagements from one seed; samples the parameter checks reject are drawn again."""
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < n:
        try:
            out.append(random_engagement(rng, **kw))
        except cj.ParameterError:
            continue
    return out
