"""The paper's criterion (Eq. 1-2), its damping units and the constants of the analysis."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from ..errors import ParameterError
from ..friction import FrictionMaterial
from ..topology import COMPLIANCES

if TYPE_CHECKING:

    from ..parameters import ClutchParameters

# The paper's initial slip speed at the mean radius: 1000 rpm at R = 0.1 m [m/s] (MODEL.md 3, 5).


PAPER_SLIP_SPEED = 0.1 * 1000.0 * 2.0 * math.pi / 60.0
FRICTION_STATES = ("slipping", "capped", "band", "open", "stuck")
# The stuck disc of the exact stick-slip model (clutch.friction_model = "stick-slip") enters
# the linear analysis as a viscous joint this stiff [N m s/rad]: its real root is then about
# -1e8 1/s and the locked modes are exact to about 1e-6 relative.
STUCK_DAMPING = 1e7
ELEMENTS = ("interface", *COMPLIANCES)  # where a damping can act (interface: flywheel-disc)
_IMAG_TOL = 1e-7  # |Im| / |lambda| below which a root counts as real
_GROWTH_TOL = 1e-9  # growth rates [1/s] within this of 0 are neutral (round-off of eig)


def _lining(lining: FrictionMaterial | str) -> FrictionMaterial:
    return FrictionMaterial.paper(lining) if isinstance(lining, str) else lining


def _faces_r2(params: ClutchParameters) -> float:
    return params.clutch.friction_faces * params.clutch.mean_radius ** 2


def torsional_to_translational(c_torsional: float, params: ClutchParameters) -> float:
    """A torsional damping across the friction interface [N m s/rad] as the equivalent
    translational damping per face at the mean radius, c = c_t / (n R^2) [N s/m]."""
    return float(c_torsional) / _faces_r2(params)


def translational_to_torsional(c: float, params: ClutchParameters) -> float:
    """The inverse of :func:`torsional_to_translational`: c_t = n R^2 c [N m s/rad]."""
    return float(c) * _faces_r2(params)


# ==== the paper's criterion (Eq. 1-2) =====================================================
@dataclass(frozen=True, eq=False)
class Criterion:
    """Eq. 1-2 over a range of slip speeds, for one lining, damping and clamp load.

    ``slip_speed`` v [m/s]; ``dmu_dv`` [s/m]; ``damping`` c [N s/m] (equivalent translational
    damping per face at the friction radius, see the module docstring); ``clamp_load`` F_n
    [N]; ``critical_slope`` -c / F_n [s/m]; ``margin`` dmu/dv + c / F_n [s/m] (>= 0 stable,
    Eq. 1; < 0 self-excited judder, Eq. 2); ``unstable`` the mask margin < 0;
    ``unstable_ranges`` [(v_start, v_end)] in m/s, the ends located as roots of the margin.
    """

    lining: str
    slip_speed: np.ndarray
    dmu_dv: np.ndarray
    damping: float
    clamp_load: float
    critical_slope: float
    margin: np.ndarray
    unstable: np.ndarray
    unstable_ranges: list[tuple[float, float]]

    @property
    def unstable_fraction(self) -> float:
        """Fraction of the slip-speed range that is unstable (by length) [-]."""
        v = self.slip_speed
        span = v[-1] - v[0]
        return float(sum(b - a for a, b in self.unstable_ranges) / span) if span > 0 else 0.0

    def to_dict(self) -> dict[str, Any]:
        return {"lining": self.lining, "damping_N_s_per_m": self.damping,
                "clamp_load_N": self.clamp_load, "critical_slope_s_per_m": self.critical_slope,
                "unstable_ranges_m_per_s": [list(r) for r in self.unstable_ranges],
                "unstable_fraction": self.unstable_fraction,
                "min_margin_s_per_m": float(self.margin.min()),
                "v_range_m_per_s": [float(self.slip_speed[0]), float(self.slip_speed[-1])]}


def paper_criterion(lining: FrictionMaterial | str, damping: float = 0.0,
                    clamp_load: float = 6000.0,
                    slip_speed: Sequence[float] | np.ndarray | None = None) -> Criterion:
    """The paper's stability criterion (Eq. 1-2) over a slip-speed range.

    ``lining``: a :class:`FrictionMaterial` or a paper name; ``damping``: c [N s/m], the
    equivalent translational damping per face at the friction radius (a torsional damping
    c_t [N m s/rad] across the interface is c_t / (n R^2), :func:`torsional_to_translational`;
    driveline damping is referred there by :func:`equivalent_damping`); ``clamp_load``: F_n
    [N] (> 0); ``slip_speed``: the v grid [m/s], by default 0 to the paper's initial slip
    speed (R = 0.1 m at 1000 rpm, 10.47 m/s) in 2001 points.
    """
    mat = _lining(lining)
    if not (math.isfinite(clamp_load) and clamp_load > 0):
        raise ParameterError("clamp_load", clamp_load, "must be finite and > 0", "N")
    if not (math.isfinite(damping) and damping >= 0):
        raise ParameterError("damping", damping, "must be finite and >= 0", "N s/m")
    v = np.linspace(0.0, PAPER_SLIP_SPEED, 2001) if slip_speed is None else \
        np.asarray(slip_speed, dtype=float)
    if v.ndim != 1 or v.size < 2 or not np.all(np.diff(v) > 0) or v[0] < 0:
        raise ParameterError("slip_speed", "array", "must be >= 2 increasing speeds >= 0", "m/s")
    slope = np.asarray(mat.dmu_dv(v), dtype=float)
    crit = -damping / clamp_load + 0.0  # + 0.0: no negative zero
    margin = slope + damping / clamp_load
    unstable = margin < 0

    def margin_at(x: float) -> float:
        return float(mat.dmu_dv(x)) + damping / clamp_load

    ranges: list[tuple[float, float]] = []
    start = v[0] if unstable[0] else None
    for i in range(1, v.size):
        if unstable[i] != unstable[i - 1]:
            x = _bisect(margin_at, v[i - 1], v[i])
            if unstable[i]:
                start = x
            else:
                assert start is not None  # an unstable run ends only after it began
                ranges.append((float(start), float(x)))
                start = None
    if start is not None:
        ranges.append((float(start), float(v[-1])))
    return Criterion(lining=mat.name, slip_speed=v, dmu_dv=slope, damping=float(damping),
                     clamp_load=float(clamp_load), critical_slope=crit, margin=margin,
                     unstable=unstable, unstable_ranges=ranges)


def _bisect(f, a: float, b: float, tol: float = 1e-12) -> float:
    fa = f(a)
    for _ in range(200):
        if b - a <= tol * max(1.0, abs(b)):
            break
        m = 0.5 * (a + b)
        fm = f(m)
        if (fm < 0) == (fa < 0):
            a, fa = m, fm
        else:
            b = m
    return 0.5 * (a + b)
