"""Judder propensity: the paper's criterion (Eq. 1-2), a linearised stability analysis of the
slipping driveline, stability maps and sensitivities (MODEL.md 7, beyond the paper).

Units and the dimension of Eq. 1-2
----------------------------------
The paper writes the driveline as stable when ``dmu/dv >= -c / F_n`` (Eq. 1) and self-excited
at its lowest mode when ``dmu/dv < -c / F_n`` (Eq. 2). ``dmu/dv`` is in s/m (mu is
dimensionless, v = R |omega| the slip speed at the mean friction radius, m/s) and F_n in N, so
the ``c`` of Eq. 1-2 must be a *translational* damping in N s/m. It is made consistent here as
follows, and every function says which ``c`` it takes:

- Each of the ``n`` friction faces (``clutch.friction_faces``, 2) carries the friction force
  ``mu(v) F_n`` at radius R. Linearised about a slip speed, that force is a viscous element
  ``F_n dmu/dv`` [N s/m] on the sliding velocity; over the n faces at radius R it is the
  torsional element ``c_f = n R^2 F_n dmu/dv`` [N m s/rad] between flywheel and disc (MODEL.md
  7; it is exactly the native core's dM_f/domega).
- ``c`` [N s/m] is an *equivalent translational damping per face at the friction radius*: a
  torsional damper ``c_t`` [N m s/rad] across the friction interface is ``c = c_t / (n R^2)``
  (:func:`torsional_to_translational`). With that, c + F_n dmu/dv is the total interface
  damping per face and Eq. 1-2 hold exactly for a damper across the interface.
- Damping elsewhere in the driveline (the damper spring, the shafts; ``*.damping`` in
  N m s/rad) is referred to the interface through the judder mode: ``c_eq = phi^T C phi /
  (n R^2 (phi_fly - phi_disc)^2)`` [N s/m], with phi the lowest mode of the slipping chain
  (mass-normalised, the flywheel free so phi_fly = 0). :func:`equivalent_damping` computes it.
  To first order in the damping, the judder mode's growth rate is then
  ``-1/2 n R^2 phi_disc^2 F_n (dmu/dv + c_eq / F_n)``, so Eq. 2 with c = c_eq is the
  light-damping stability boundary of the judder mode; the linearised analysis below gives
  the exact one.

Linearised analysis (:func:`linearise`, :func:`along_engagement`)
------------------------------------------------------------------
About an operating point (slip speed v [m/s], clamp load F_n [N], damper stage) the
7-body chain of MODEL.md 6 is linear: the damper spring at one stage's stiffness, the shafts,
their viscous damping, and the friction element c_f between flywheel and disc (0 when the
friction torque is capped by the engine torque, the Karnopp slope ``s = min(M_e, n R mu(R
omega0) F_n) / omega0`` inside the band). The state is the 7 speeds and the 5 twists; the
rigid rotation of the whole chain (angular momentum, conserved) is projected out, leaving
11 roots: 5 oscillatory pairs and one real "slip root" (flywheel against the driven side;
positive when dmu/dv < 0: the slip speed itself diverges, which is not an oscillation). The
*judder mode* is the lowest oscillatory pair (6.96 Hz with the paper-7hz reading); its growth
rate Re(lambda) [1/s] and damped frequency Im(lambda) / 2 pi [Hz] are reported. Along a
simulated engagement the operating point is taken from every output sample (v, F_n, the
damper stage of the actual twist, cap and band), and the accumulated amplification is
exp(integral of the growth rate dt) over the slip window, cushion contact to lock-up.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .._fields import is_number
from ..errors import ParameterError
from ..friction import FrictionMaterial
from ..topology import BODIES, COMPLIANCES

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from ..parameters import ClutchParameters
    from ..result import Result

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


# ==== the linearised chain =================================================================
class _Chain:
    """State matrices of the linearised 7-body chain, linear in the element parameters.

    State z = [w_0..w_6, q_1..q_5] (speeds [rad/s], twists of damper and shafts [rad]).
    A(z) = A0 + c_f Ac + k_damper Ak + sum_e c_e Ae; the rigid rotation (momentum p = J.w,
    conserved) is projected out with an orthonormal basis N of {p = 0}: A_r = N^T A N (11 x 11).
    """

    def __init__(self, params: ClutchParameters):
        self.params = params
        J = params.inertias.as_array()
        self.J = J
        n = J.size
        D = np.zeros((n - 2, n))  # element j joins body j+1 (upstream) and j+2
        for j in range(n - 2):
            D[j, j + 1] = 1.0
            D[j, j + 2] = -1.0
        self.D = D
        c = params.compliances
        shafts = (c.input_shaft, c.propeller_shaft, c.half_shafts, c.tyres)
        self.k_shafts = np.array([s.stiffness for s in shafts])
        self.c_elements = np.array([params.damper.damping, *(s.damping for s in shafts)])
        e = np.zeros(n)
        e[0], e[1] = 1.0, -1.0
        self.e = e
        m = D.shape[0]
        Jinv = 1.0 / J
        size = n + m
        # momentum p = J.w: its nullspace holds every non-rigid motion (and is invariant).
        row = np.concatenate([J, np.zeros(m)])
        q, _ = np.linalg.qr(np.column_stack([row / np.linalg.norm(row), np.eye(size)]))
        self.N = q[:, 1:size]  # orthonormal complement of the momentum row
        self.n, self.m = n, m

        def proj(A: np.ndarray) -> np.ndarray:
            return self.N.T @ A @ self.N

        A0 = np.zeros((size, size))
        A0[n:, :n] = D
        Kd0 = np.concatenate([[0.0], self.k_shafts])
        A0[:n, n:] = -Jinv[:, None] * (D.T * Kd0)
        self.A0 = proj(A0)
        Ac = np.zeros((size, size))
        Ac[:n, :n] = -Jinv[:, None] * np.outer(e, e)
        self.Ac = proj(Ac)  # per unit of interface damping (friction c_f or c_interface)
        Ak = np.zeros((size, size))
        Ak[:n, n] = -Jinv * D[0]
        self.Ak = proj(Ak)  # per unit damper stiffness
        self.Ae = []
        for j in range(m):  # per unit damping of element j (damper, shafts)
            A = np.zeros((size, size))
            A[:n, :n] = -Jinv[:, None] * np.outer(D[j], D[j])
            self.Ae.append(proj(A))
        self.Ce = sum(cj * Aj for cj, Aj in zip(self.c_elements, self.Ae, strict=True))

    def stack(self, c_interface: np.ndarray, k_damper: np.ndarray,
              extra: dict[int, np.ndarray] | None = None) -> np.ndarray:
        """(N, 11, 11) reduced state matrices for N operating points."""
        ci = np.atleast_1d(np.asarray(c_interface, dtype=float))
        kd = np.broadcast_to(np.asarray(k_damper, dtype=float), ci.shape)
        A = self.A0 + self.Ce + ci[:, None, None] * self.Ac + kd[:, None, None] * self.Ak
        for j, cj in (extra or {}).items():
            A = A + np.broadcast_to(np.asarray(cj, dtype=float), ci.shape)[:, None, None] \
                * self.Ae[j]
        return A

    def roots(self, A: np.ndarray) -> dict[str, np.ndarray]:
        """Eigen-analysis of a stack of reduced matrices: the oscillatory pairs sorted by
        frequency (the judder mode first), the slip root and the largest growth."""
        lam, vec = np.linalg.eig(A)
        z = np.einsum("ij,kjl->kil", self.N, vec)  # eigenvectors in the full state
        # a root is real when its imaginary part is round-off: relative to itself, and to
        # the largest root (eig's absolute error), which the stuck joint makes large
        scale = np.abs(lam).max(axis=1, keepdims=True)
        tol = np.maximum(_IMAG_TOL * np.abs(lam), 1e-12 * scale)
        osc = lam.imag > tol
        real = np.abs(lam.imag) <= tol
        rows = np.arange(lam.shape[0])
        order = np.argsort(np.where(osc, lam.imag, np.inf), axis=1, kind="stable")
        pairs = (self.n + self.m - 1) // 2
        sorted_lam = np.take_along_axis(lam, order[:, :pairs], axis=1)
        sorted_osc = np.take_along_axis(osc, order[:, :pairs], axis=1)
        modes = np.where(sorted_osc, sorted_lam, np.nan + 0j)
        shape = z[rows, : self.n, order[:, 0]]
        # slip root: the real root whose speed eigenvector has the largest slip share
        w = z[:, : self.n, :]
        slip_share = np.abs(w[:, 0, :] - w[:, 1, :]) / (np.linalg.norm(w, axis=1) + 1e-300)
        slip_share = np.where(real, slip_share, -1.0)
        ks = np.argmax(slip_share, axis=1)
        slip_root = np.where(real[rows, ks], lam[rows, ks].real, np.nan)
        return {
            "eigenvalues": lam,
            "modes": modes,  # (N, pairs) oscillatory roots by frequency, NaN where fewer
            "judder": modes[:, 0],
            "judder_shape": shape,
            "slip_root": slip_root,
            "unstable_oscillatory": (osc & (lam.real > _GROWTH_TOL)).sum(axis=1),
            "max_oscillatory_growth": np.where(osc, lam.real, -np.inf).max(axis=1),
        }

    def roots_unique(self, c_interface: np.ndarray, k_damper: np.ndarray) -> dict[str, np.ndarray]:
        """:meth:`roots` of many operating points, each distinct (c, k) pair solved once."""
        key = np.column_stack([np.asarray(c_interface, float),
                               np.broadcast_to(np.asarray(k_damper, float), np.shape(c_interface))])
        uniq, inverse = np.unique(key, axis=0, return_inverse=True)
        out = self.roots(self.stack(uniq[:, 0], uniq[:, 1]))
        return {k: v[inverse.ravel()] for k, v in out.items()}


def _damper_stiffness_at(params: ClutchParameters, twist: np.ndarray) -> np.ndarray:
    d = params.damper
    th = np.asarray(twist, dtype=float)
    return np.where(th > d.break_angle_drive, d.stiffness_drive_2,
           np.where(th >= 0, d.stiffness_drive_1,
           np.where(th >= d.break_angle_coast, d.stiffness_coast_1, d.stiffness_coast_2)))


def _undamped_judder_mode(params: ClutchParameters, damper_stage: str) -> tuple[np.ndarray, float]:
    """Mass-normalised lowest mode of the slipping chain over all 7 bodies (flywheel 0)."""
    from ..modes import modes

    m = modes(params, "slipping", damper_stage)
    phi = np.concatenate([[0.0], m.mode_shapes[m.rigid_body_modes]])
    return phi, float(m.frequencies_hz[m.rigid_body_modes])


def equivalent_damping(params: ClutchParameters, damper_stage: str = "drive-2",
                       interface_damping: float = 0.0,
                       element_damping: dict[str, float] | None = None) -> float:
    """The driveline's viscous damping referred to the friction interface through the judder
    mode, as the c of Eq. 1-2 [N s/m] (module docstring):
    c_eq = (phi^T C phi + c_int phi_disc^2) / (n R^2 phi_disc^2).

    ``params``' damper and shaft damping [N m s/rad] are used, with ``element_damping``
    (element name -> N m s/rad) replacing some of them and ``interface_damping`` [N m s/rad]
    a torsional damper across the friction faces (not in the simulator; analysis only).
    """
    phi, _ = _undamped_judder_mode(params, damper_stage)
    chain = _Chain(params)
    c = chain.c_elements.copy()
    for name, value in (element_damping or {}).items():
        if name not in COMPLIANCES:
            raise ParameterError("element", name, f"must be one of {COMPLIANCES}")
        c[COMPLIANCES.index(name)] = value
    dphi = chain.D @ phi
    modal = float(np.sum(c * dphi ** 2)) + interface_damping * phi[1] ** 2
    return modal / (_faces_r2(params) * phi[1] ** 2)


def friction_damping(params: ClutchParameters, slip_speed: float | np.ndarray,
                     clamp_load: float | np.ndarray, dmu_dv: float | np.ndarray | None = None,
                     torque_cap: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """The friction interface as a viscous element [N m s/rad] and its state.

    Slipping (v > R omega0): c_f = n R^2 F_n dmu/dv (``dmu_dv`` [s/m] overrides the lining's
    slope at v); capped (n R mu(v) F_n >= M_e, when ``torque_cap``): 0; inside the Karnopp band
    (v <= R omega0): the band's slope s = min(M_e, n R mu(R omega0) F_n) / omega0; open (F_n =
    0): 0. Returns (c_f, state index into FRICTION_STATES) as arrays.
    """
    p = params
    R, nf, w0 = p.clutch.mean_radius, p.clutch.friction_faces, p.clutch.karnopp_band
    v = np.asarray(slip_speed, dtype=float)
    fn = np.asarray(clamp_load, dtype=float)
    v, fn = np.broadcast_arrays(v, fn)
    slope = p.lining.dmu_dv(v) if dmu_dv is None else np.broadcast_to(np.asarray(dmu_dv, float),
                                                                       v.shape)
    capacity = nf * R * p.lining.mu(v) * fn
    band = v <= R * w0
    capped = (capacity >= p.engine.torque_cap) & torque_cap & ~band
    c_slip = nf * R ** 2 * fn * slope
    s_band = np.minimum(p.engine.torque_cap if torque_cap else np.inf,
                        nf * R * p.lining.mu(R * w0) * fn) / w0
    c = np.where(band, s_band, np.where(capped, 0.0, c_slip))
    state = np.where(fn <= 0, 3, np.where(band, 2, np.where(capped, 1, 0)))
    c = np.where(fn <= 0, 0.0, c)
    return c, state


@dataclass(frozen=True, eq=False)
class LinearStability:
    """The linearised slipping driveline at one operating point (see the module docstring).

    - ``slip_speed`` v [m/s], ``clamp_load`` F_n [N], ``dmu_dv`` [s/m], ``damper_stage``.
    - ``friction_state``: "slipping", "capped" (M_f = M_e: no friction damping), "band" or
      "open"; ``friction_damping`` c_f [N m s/rad] (n R^2 F_n dmu/dv when slipping).
    - ``eigenvalues``: the 11 roots [1/s] with the rigid rotation removed.
    - ``growth_rate``: Re(lambda) of the judder mode [1/s] (> 0: it grows as exp(rate t));
      ``frequency_hz``: its damped frequency [Hz]; ``damping_ratio`` -Re/|lambda| [-];
      ``mode_shape``: its complex speed eigenvector by body, scaled to max |.| = 1.
    - ``slip_root`` [1/s]: the real root of the slip speed (positive when dmu/dv < 0).
    - ``max_oscillatory_growth`` [1/s] and ``unstable_modes``: over every oscillatory pair.
    - ``equivalent_damping`` c_eq [N s/m], ``margin`` dmu/dv + c_eq / F_n [s/m] (Eq. 1-2),
      ``first_order_growth_rate`` -1/2 n R^2 phi_disc^2 F_n margin [1/s] (light damping).
    """

    slip_speed: float
    clamp_load: float
    dmu_dv: float
    damper_stage: str
    friction_state: str
    friction_damping: float
    eigenvalues: np.ndarray
    growth_rate: float
    frequency_hz: float
    damping_ratio: float
    mode_shape: dict[str, complex]
    slip_root: float
    max_oscillatory_growth: float
    unstable_modes: int
    equivalent_damping: float
    margin: float
    first_order_growth_rate: float

    @property
    def stable(self) -> bool:
        """True when the judder mode does not grow (growth rate <= 0)."""
        return not self.growth_rate > 0

    def to_dict(self) -> dict[str, Any]:
        d = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)
             if f.name not in ("eigenvalues", "mode_shape")}
        d["eigenvalues"] = [[float(z.real), float(z.imag)] for z in self.eigenvalues]
        d["stable"] = self.stable
        return d


# Slip speed at the mean radius a user's operating point may have [m/s]: a 0.15 m mean
# radius slipping at 6,000 rpm is 94 m/s (the paper's engagement starts at 10.5 m/s);
# beyond that mu(v) is a far extrapolation and the eigenproblem overflows (1e300 m/s).
MAX_SLIP_SPEED = 100.0


def linearise(params: ClutchParameters, slip_speed: float, clamp_load: float, *,
              dmu_dv: float | None = None, damper_stage: str = "drive-2",
              interface_damping: float = 0.0, torque_cap: bool = True) -> LinearStability:
    """Eigen-analysis of the slipping driveline about one operating point.

    ``slip_speed``: v = R |omega| [m/s]; ``clamp_load``: F_n [N]; ``dmu_dv``: the friction
    slope [s/m] (default: the lining's at v); ``damper_stage``: the damper spring stage whose
    stiffness is used ("drive-2" in the paper's engagement); ``interface_damping``: a
    torsional damper across the friction faces [N m s/rad] (analysis only); ``torque_cap``:
    apply the engine-torque cap (capped friction has no slope).
    """
    from ..modes import DAMPER_STAGES

    if damper_stage not in DAMPER_STAGES:
        raise ParameterError("damper_stage", damper_stage, f"must be one of {DAMPER_STAGES}")
    for name, x in (("slip_speed", slip_speed), ("clamp_load", clamp_load)):
        if not (math.isfinite(x) and x >= 0):
            raise ParameterError(name, x, "must be finite and >= 0")
    p = params
    slope = float(p.lining.dmu_dv(slip_speed)) if dmu_dv is None else float(dmu_dv)
    c_f, state = friction_damping(p, slip_speed, clamp_load, slope, torque_cap)
    c_f, state = float(c_f), int(state)
    chain = _Chain(p)
    kd = p.damper.stage_stiffness(damper_stage)
    out = chain.roots(chain.stack(np.array([c_f + interface_damping]), np.array([kd])))
    lam = out["judder"][0]
    shape = out["judder_shape"][0]
    shape = shape / shape[np.argmax(np.abs(shape))]
    phi, _ = _undamped_judder_mode(p, damper_stage)
    c_eq = equivalent_damping(p, damper_stage, interface_damping)
    margin = slope + c_eq / clamp_load if clamp_load > 0 else float("nan")
    if state == 0:
        first = -0.5 * _faces_r2(p) * phi[1] ** 2 * clamp_load * margin
    else:  # capped / band / open: only the structural damping and the element c_f
        first = -0.5 * (float(np.sum(chain.c_elements * (chain.D @ phi) ** 2))
                        + (c_f + interface_damping) * phi[1] ** 2)
    eig = out["eigenvalues"][0]
    return LinearStability(
        slip_speed=float(slip_speed), clamp_load=float(clamp_load), dmu_dv=slope,
        damper_stage=damper_stage, friction_state=FRICTION_STATES[state], friction_damping=c_f,
        eigenvalues=eig[np.argsort(-eig.real)], growth_rate=float(lam.real),
        frequency_hz=float(lam.imag / (2 * np.pi)), damping_ratio=float(-lam.real / abs(lam)),
        mode_shape={b: complex(s) for b, s in zip(BODIES, shape, strict=True)},
        slip_root=float(out["slip_root"][0]),
        max_oscillatory_growth=float(out["max_oscillatory_growth"][0]),
        unstable_modes=int(out["unstable_oscillatory"][0]), equivalent_damping=c_eq,
        margin=float(margin), first_order_growth_rate=float(first))


# ==== along a simulated engagement =========================================================
@dataclass(frozen=True, eq=False)
class EngagementStability:
    """The linearised analysis at every output sample of a simulated engagement.

    Arrays on the result's grid ``t`` [s]: ``slip_speed`` v [m/s], ``clamp_load`` [N],
    ``dmu_dv`` [s/m], ``friction_state`` (index into FRICTION_STATES), ``friction_damping``
    c_f [N m s/rad], ``growth_rate`` of the judder mode [1/s] and its ``frequency_hz`` [Hz],
    ``mode_growth`` / ``mode_frequency_hz`` (samples x 5) for every oscillatory pair by
    frequency (the judder mode first; NaN where a pair is overdamped), ``slip_root`` [1/s],
    ``margin`` dmu/dv + c_eq / F_n [s/m] (NaN where not slipping), ``in_window`` (the slip
    window: cushion contact to lock-up, or to the end without lock-up), ``amplification``
    exp(integral of the judder growth rate from contact) [-], held after the window.
    Scalars: ``total_amplification`` (end of the window), ``mode_amplification`` (per pair),
    ``max_growth_rate`` [1/s], ``time_unstable_s`` (time in the window with growth > 0),
    ``mean_frequency_hz`` (mean over the window), ``equivalent_damping`` c_eq [N s/m] and
    ``window`` (start, end) [s].
    """

    t: np.ndarray
    slip_speed: np.ndarray
    clamp_load: np.ndarray
    dmu_dv: np.ndarray
    friction_state: np.ndarray
    friction_damping: np.ndarray
    growth_rate: np.ndarray
    frequency_hz: np.ndarray
    mode_growth: np.ndarray
    mode_frequency_hz: np.ndarray
    slip_root: np.ndarray
    margin: np.ndarray
    in_window: np.ndarray
    amplification: np.ndarray
    mode_amplification: np.ndarray
    total_amplification: float
    max_growth_rate: float
    time_unstable_s: float
    mean_frequency_hz: float
    equivalent_damping: float
    window: tuple[float, float]

    def summary(self) -> dict[str, Any]:
        """JSON-ready scalars (NaN kept as float; the caller maps them to null)."""
        w = self.in_window
        osc = self.mode_frequency_hz[w]
        return {
            "linear_amplification": self.total_amplification,
            "log_amplification": float(np.log(self.total_amplification)),
            "max_growth_rate_per_s": self.max_growth_rate,
            "time_unstable_s": self.time_unstable_s,
            "slip_window_s": float(self.window[1] - self.window[0]),
            "mean_judder_mode_hz": self.mean_frequency_hz,
            "equivalent_damping_N_s_per_m": self.equivalent_damping,
            "other_modes": [
                {"mean_frequency_hz": float(np.nanmean(osc[:, j])) if np.isfinite(osc[:, j]).any()
                 else float("nan"),
                 "max_growth_rate_per_s": float(np.nanmax(self.mode_growth[w, j]))
                 if np.isfinite(self.mode_growth[w, j]).any() else float("nan"),
                 "amplification": float(self.mode_amplification[j])}
                for j in range(1, self.mode_growth.shape[1])],
            "capped_s": float(np.sum(np.diff(self.t, append=self.t[-1])[w & (self.friction_state == 1)])),
        }


def _cumulative(t: np.ndarray, g: np.ndarray) -> np.ndarray:
    g = np.nan_to_num(g, nan=0.0)
    return np.concatenate([[0.0], np.cumsum(0.5 * (g[1:] + g[:-1]) * np.diff(t))])


def along_engagement(result: Result) -> EngagementStability:
    """The judder mode's growth rate along a simulated engagement and its amplification.

    At each output sample the chain is linearised about the sample's own slip speed, clamp
    load, damper-spring stage (from the damper twist), cap and Karnopp-band state, as the
    native core has them (its ``capped`` and ``friction_region`` columns); with the exact
    stick-slip model the stuck disc is a rigid joint (STUCK_DAMPING).
    """
    from ..metrics import slip_window

    p = result.params
    R, nf, w0 = p.clutch.mean_radius, p.clutch.friction_faces, p.clutch.karnopp_band
    t = result.t
    v = result.slip_velocity
    fn = result.clamp_load
    region = result.column("friction_region")
    band = region == 0
    stuck = region == 2  # exact stick-slip model only
    capped = result.column("capped") > 0.5
    slope = np.asarray(p.lining.dmu_dv(v), dtype=float)
    s_band = np.where(capped, p.engine.torque_cap, nf * R * p.lining.mu(R * w0) * fn) / w0
    c_f = np.where(band, s_band, np.where(capped, 0.0, nf * R ** 2 * fn * slope))
    c_f = np.where(fn > 0, c_f, 0.0)
    c_f = np.where(stuck, STUCK_DAMPING, c_f)
    state = np.where(stuck, 4, np.where(fn <= 0, 3, np.where(band, 2, np.where(capped, 1, 0))))
    kd = _damper_stiffness_at(p, result.twist["damper"])
    out = _Chain(p).roots_unique(c_f, kd)
    modes_ = out["modes"]
    growth = modes_[:, 0].real
    freq = modes_[:, 0].imag / (2 * np.pi)
    c_eq = equivalent_damping(p)
    with np.errstate(divide="ignore", invalid="ignore"):
        margin = np.where((state == 0) & (fn > 0), slope + c_eq / fn, np.nan)
    win = slip_window(result)
    amp = np.exp(_cumulative(t, np.where(win, growth, 0.0)))
    mode_amp = np.array([np.exp(_cumulative(t, np.where(win, modes_[:, j].real, 0.0))[-1])
                         for j in range(modes_.shape[1])])
    idx = np.flatnonzero(win)
    if idx.size:
        dt = np.diff(t[idx], append=t[idx[-1]])
        total = float(amp[idx[-1]])
        gmax = float(np.nanmax(growth[idx]))
        t_unst = float(np.sum(dt[growth[idx] > _GROWTH_TOL]))
        fmean = float(np.nanmean(freq[idx]))
        window = (float(t[idx[0]]), float(t[idx[-1]]))
    else:
        total, gmax, t_unst, fmean = 1.0, float("nan"), 0.0, float("nan")
        window = (float("nan"), float("nan"))
    return EngagementStability(
        t=t, slip_speed=v, clamp_load=fn, dmu_dv=slope, friction_state=state,
        friction_damping=c_f, growth_rate=growth, frequency_hz=freq,
        mode_growth=modes_.real, mode_frequency_hz=modes_.imag / (2 * np.pi),
        slip_root=out["slip_root"], margin=margin, in_window=win, amplification=amp,
        mode_amplification=mode_amp, total_amplification=total, max_growth_rate=gmax,
        time_unstable_s=t_unst, mean_frequency_hz=fmean, equivalent_damping=c_eq, window=window)


def ideal_slip_amplification(params: ClutchParameters, v_start: float | None = None,
                             v_end: float = 0.0, damper_stage: str = "drive-2") -> float:
    """The judder mode's amplification over a slip from ``v_start`` down to ``v_end`` [m/s],
    to first order, without structural damping and without the torque cap:
    (mu(v_end) / mu(v_start)) ** (phi_disc^2 / (2 k)), k = 1/J_fly + 1/(J_disc + ... + J_veh).

    The growth rate is -1/2 n R^2 phi_disc^2 F_n dmu/dv and the slip decelerates at
    n R mu F_n k / R (the rigid-chain motion), so the integral of the growth rate over the
    slip is (phi_disc^2 / 2k) ln(mu(v_end)/mu(v_start)) whatever the clamp-load history: in
    this model the clamp load and the pedal release speed do not change how much a lining
    self-excites the judder mode over a whole slip, only how long it takes (and, through the
    cap and the forcing, how much it is excited). ``v_start`` defaults to the initial slip.
    """
    p = params
    if v_start is None:
        v_start = p.clutch.mean_radius * abs(p.initial.flywheel_speed - p.initial.driven_speed)
    phi, _ = _undamped_judder_mode(p, damper_stage)
    J = p.inertias.as_array()
    k = 1.0 / J[0] + 1.0 / J[1:].sum()
    ratio = float(p.lining.mu(v_end)) / float(p.lining.mu(v_start))
    return float(ratio ** (phi[1] ** 2 / (2.0 * k)))


# ==== growth of a simulated oscillation ======================================================
# Tolerances of the growth-rate validation (relative). In the validation window the simulated
# system is exactly linear with a constant input (see constant_slope_case), so the fitted
# exponential sinusoid recovers the linear root up to the integration error and the leak of
# the other modes and of the trend into the fit: measured 2e-7 (rate) and 3e-7 (frequency) at
# rtol 1e-8. The peak-envelope estimate also carries the detrending and peak-picking errors,
# largest on a decaying oscillation whose peaks sink towards the trend residue: measured
# 0.01 % (growing) to 0.5 % (decaying) on the rate, 0.01 % to 0.25 % on the frequency. The
# tolerances are 0.1 % / 0.01 % (fit) and 3 % / 1 % (envelope): several times what was measured,
# and far below the errors they are there to catch (a factor 2 in the faces, R^2 or phi^2 is
# 100 % on the rate; a wrong inertia in the mode moves the frequency by percent).
FIT_GROWTH_RTOL = 1e-3
FIT_FREQUENCY_RTOL = 1e-4
ENVELOPE_GROWTH_RTOL = 0.03
ENVELOPE_FREQUENCY_RTOL = 0.01


@dataclass(frozen=True, eq=False)
class GrowthEstimate:
    """Growth rate and frequency of an oscillation measured from a simulated signal.

    ``growth_rate`` [1/s] and ``frequency_hz`` [Hz]: least-squares fit of
    A exp(rate t) cos(2 pi f t + phase) + a cubic trend over the window (variable projection,
    started from the envelope estimate). ``envelope_growth_rate`` [1/s]: slope of the log of
    the successive peak amplitudes (each extremum against the mean of its neighbours);
    ``envelope_frequency_hz`` from the spacing of the maxima. ``t_peaks`` [s], ``amplitudes``
    (signal units): the envelope points. ``fit_rms`` the fit's rms residual relative to the
    rms oscillation, ``cycles`` the number of periods in the window.
    """

    growth_rate: float
    frequency_hz: float
    envelope_growth_rate: float
    envelope_frequency_hz: float
    t_peaks: np.ndarray
    amplitudes: np.ndarray
    fit_rms: float
    cycles: float
    window: tuple[float, float]

    def to_dict(self) -> dict[str, Any]:
        return {"growth_rate_per_s": self.growth_rate, "frequency_hz": self.frequency_hz,
                "envelope_growth_rate_per_s": self.envelope_growth_rate,
                "envelope_frequency_hz": self.envelope_frequency_hz,
                "fit_relative_rms": self.fit_rms, "cycles": self.cycles,
                "window_s": list(self.window),
                "first_amplitude": float(self.amplitudes[0]) if self.amplitudes.size else None,
                "last_amplitude": float(self.amplitudes[-1]) if self.amplitudes.size else None}


def _envelope(t: np.ndarray, x: np.ndarray, f0: float):
    from scipy.signal import find_peaks

    from ..metrics import oscillation

    dt = float(np.median(np.diff(t)))
    n = int(round(1.0 / (f0 * dt)))
    osc = oscillation(t, x, 1.0 / f0)
    start = n // 2 if 2 <= n < x.size else 0
    ts = t[start : start + osc.size]
    dist = max(1, int(0.6 / (f0 * dt)))

    def extrema(y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        k = find_peaks(y, distance=dist)[0]
        k = k[(k > 0) & (k < y.size - 1)]
        a, b, c = y[k - 1], y[k], y[k + 1]
        den = a - 2 * b + c
        sh = np.where(den != 0, 0.5 * (a - c) / np.where(den != 0, den, 1.0), 0.0)
        return ts[k] + sh * dt, b - 0.25 * (a - c) * sh

    tmax, vmax = extrema(osc)
    tmin, vmin = extrema(-osc)
    vmin = -vmin
    # Each extremum against the mean of its two neighbours of the other kind: a linear drift
    # left by the detrending cancels, and exp(rate t) sin(...) keeps its rate exactly.
    pts_t, pts_a = [], []
    for ta, va, tb, vb, sign in ((tmax, vmax, tmin, vmin, 1.0), (tmin, vmin, tmax, vmax, -1.0)):
        for tk, vk in zip(ta, va, strict=True):
            before = np.flatnonzero((tb < tk) & (tb > tk - 0.75 / f0))
            after = np.flatnonzero((tb > tk) & (tb < tk + 0.75 / f0))
            if before.size == 0 or after.size == 0:
                continue
            pts_t.append(tk)
            pts_a.append(0.5 * sign * (vk - 0.5 * (vb[before[-1]] + vb[after[0]])))
    order = np.argsort(pts_t)
    tp, ap = np.array(pts_t)[order], np.array(pts_a)[order]
    ok = ap > 0
    return tp[ok], ap[ok], tmax


def envelope_growth(t: np.ndarray, x: np.ndarray, window: tuple[float, float] | None = None,
                    frequency_hint: float | None = None) -> GrowthEstimate:
    """The exponential growth rate and frequency of the dominant oscillation of x(t).

    ``window`` (start, end) [s] selects the samples (default: all); ``frequency_hint`` [Hz]
    the expected frequency (default: the spectral peak in the window). See
    :class:`GrowthEstimate` for the two estimates returned.
    """
    from scipy.optimize import least_squares

    from ..metrics import dominant_frequency

    t = np.asarray(t, dtype=float)
    x = np.asarray(x, dtype=float)
    if window is not None:
        sel = (t >= window[0]) & (t <= window[1])
        t, x = t[sel], x[sel]
    win = (float(t[0]), float(t[-1])) if t.size else (float("nan"), float("nan"))
    nan = GrowthEstimate(float("nan"), float("nan"), float("nan"), float("nan"), np.array([]),
                         np.array([]), float("nan"), 0.0, win)
    if t.size < 16:
        return nan
    f0 = dominant_frequency(t, x) if frequency_hint is None else float(frequency_hint)
    if not np.isfinite(f0) or f0 <= 0:
        return nan
    tp, ap, tmax = _envelope(t, x, f0)
    if tp.size < 3 or tmax.size < 3:
        return nan
    env_rate = float(np.polyfit(tp, np.log(ap), 1)[0])
    env_f = float(1.0 / np.polyfit(np.arange(tmax.size), tmax, 1)[0])

    tau = t - t[0]
    u = tau / max(tau[-1], 1e-300)
    poly = np.column_stack([np.ones_like(u), u, u ** 2, u ** 3])

    def basis(q: np.ndarray) -> np.ndarray:
        e = np.exp(q[0] * tau)
        return np.column_stack([e * np.cos(q[1] * tau), e * np.sin(q[1] * tau), poly])

    def resid(q: np.ndarray) -> np.ndarray:
        B = basis(q)
        coef = np.linalg.lstsq(B, x, rcond=None)[0]
        return B @ coef - x

    w0 = 2 * np.pi * env_f
    sol = least_squares(resid, [env_rate, w0], x_scale=[1.0, 0.01 * w0], method="lm")
    B = basis(sol.x)
    coef = np.linalg.lstsq(B, x, rcond=None)[0]
    osc = B[:, :2] @ coef[:2]
    rel = float(np.sqrt(np.mean(sol.fun ** 2)) / max(np.sqrt(np.mean(osc ** 2)), 1e-300))
    return GrowthEstimate(growth_rate=float(sol.x[0]), frequency_hz=float(sol.x[1] / (2 * np.pi)),
                          envelope_growth_rate=env_rate, envelope_frequency_hz=env_f,
                          t_peaks=tp, amplitudes=ap, fit_rms=rel,
                          cycles=float(tau[-1] * sol.x[1] / (2 * np.pi)), window=win)


# ==== the growth-rate check against simulation ============================================
def constant_slope_case(dmu_dv: float = -0.04, mu_at_zero: float | None = None,
                        clamp_load: float = 400.0, propeller_shaft_damping: float = 0.0,
                        base: ClutchParameters | None = None) -> ClutchParameters:
    """A case built so that the slipping driveline is exactly linear for seconds.

    From ``base`` (default: the paper's driveline, paper-7hz): a lining with a constant slope,
    mu = mu_at_zero + dmu_dv v (``dmu_dv`` [s/m]; ``mu_at_zero`` default 0.5 for a falling,
    0.2 for a rising lining, so mu > 0 over the slip); the damper spring made linear at its
    drive-2 stiffness (the stage of the paper's slipping engagement); the flywheel at
    400 rad/s and the driven side already at 300 rad/s (100 rad/s = 10 m/s of slip); the pedal
    released in 1 s to ``clamp_load`` [N] (well below the torque cap), then held; propeller
    shaft damping ``propeller_shaft_damping`` [N m s/rad]; simulated to 1 s + 1200 N s / F_n
    (4 s at 400 N: the slip lasts about as long as 1/F_n). After the release
    the clamp load and the slope are constant, the slip stays positive and no kink is
    crossed until lock-up, so the equations are linear with a constant input: the judder mode
    grows (or decays) at exactly the rate of the linearised analysis.
    """
    from ..parameters import paper_parameters

    p = paper_parameters("A") if base is None else base
    mu0 = (0.5 if dmu_dv < 0 else 0.2) if mu_at_zero is None else float(mu_at_zero)
    lining = FrictionMaterial(name=f"constant slope {dmu_dv:+g} s/m",
                              coefficients=(float(dmu_dv), mu0),
                              source="built for the growth-rate check (stability.py)")
    k2 = p.damper.stiffness_drive_2
    damper = dataclasses.replace(p.damper, stiffness_drive_1=k2, stiffness_coast_1=k2,
                                 stiffness_coast_2=k2)
    return dataclasses.replace(p.replace(
        lining=lining, damper=damper,
        **{"initial.flywheel_speed": 400.0, "initial.driven_speed": 300.0,
           "engagement.release_time": 1.0, "clutch.max_clamp_load": float(clamp_load),
           "compliances.propeller_shaft.damping": float(propeller_shaft_damping),
           "solver.t_end": 1.0 + 1200.0 / float(clamp_load)}),
        name=f"constant slope {dmu_dv:+g} s/m, F_n {clamp_load:g} N, "
             f"c_prop {propeller_shaft_damping:g} N m s/rad")


@dataclass(frozen=True, eq=False)
class GrowthValidation:
    """Linear prediction against simulation on one case (see :func:`validate_growth`).

    ``predicted_growth_rate`` [1/s] / ``predicted_frequency_hz`` [Hz]: the judder mode along
    the simulated trajectory, averaged over ``window`` [s]; ``simulated``: the
    :class:`GrowthEstimate` of the dynamic propeller-shaft torque there; relative errors and
    ``agrees`` (within FIT_* and ENVELOPE_* tolerances).
    """

    name: str
    window: tuple[float, float]
    predicted_growth_rate: float
    predicted_frequency_hz: float
    simulated: GrowthEstimate
    first_order_growth_rate: float
    result: Any = None
    label: str = ""

    @property
    def growth_error(self) -> float:
        return self.simulated.growth_rate / self.predicted_growth_rate - 1.0

    @property
    def frequency_error(self) -> float:
        return self.simulated.frequency_hz / self.predicted_frequency_hz - 1.0

    @property
    def envelope_growth_error(self) -> float:
        return self.simulated.envelope_growth_rate / self.predicted_growth_rate - 1.0

    @property
    def envelope_frequency_error(self) -> float:
        return self.simulated.envelope_frequency_hz / self.predicted_frequency_hz - 1.0

    @property
    def agrees(self) -> bool:
        return bool(abs(self.growth_error) <= FIT_GROWTH_RTOL
                    and abs(self.frequency_error) <= FIT_FREQUENCY_RTOL
                    and abs(self.envelope_growth_error) <= ENVELOPE_GROWTH_RTOL
                    and abs(self.envelope_frequency_error) <= ENVELOPE_FREQUENCY_RTOL)

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "label": self.label, "window_s": list(self.window),
                "predicted_growth_rate_per_s": self.predicted_growth_rate,
                "predicted_frequency_hz": self.predicted_frequency_hz,
                "first_order_growth_rate_per_s": self.first_order_growth_rate,
                "simulated": self.simulated.to_dict(),
                "growth_rate_error": self.growth_error,
                "frequency_error": self.frequency_error,
                "envelope_growth_rate_error": self.envelope_growth_error,
                "envelope_frequency_error": self.envelope_frequency_error,
                "tolerances": {"fit_growth": FIT_GROWTH_RTOL, "fit_frequency": FIT_FREQUENCY_RTOL,
                               "envelope_growth": ENVELOPE_GROWTH_RTOL,
                               "envelope_frequency": ENVELOPE_FREQUENCY_RTOL},
                "agrees": self.agrees}


def validate_growth(params: ClutchParameters, window: tuple[float, float] | None = None,
                    rtol: float = 1e-8, output_rate_hz: float = 1000.0,
                    label: str = "") -> GrowthValidation:
    """Simulate ``params`` and compare the judder mode's linear growth rate and frequency
    with those of the simulated dynamic propeller-shaft torque in ``window`` [s] (default:
    0.2 s after the end of the pedal release to 0.2 s before lock-up, or the end)."""
    from ..metrics import dynamic_propshaft_torque
    from ..simulate import simulate

    r = simulate(params, rtol=rtol, atol=rtol * 1e-2, output_rate_hz=output_rate_hz)
    es = along_engagement(r)
    if window is None:
        end = r.lockup_time if math.isfinite(r.lockup_time) else float(r.t[-1])
        window = (params.engagement.release_time + 0.2, end - 0.2)
    sel = (r.t >= window[0]) & (r.t <= window[1])
    g_pred = float(np.mean(es.growth_rate[sel]))
    f_pred = float(np.mean(es.frequency_hz[sel]))
    est = envelope_growth(r.t, dynamic_propshaft_torque(r), window, f_pred)
    v_mid = float(np.median(es.slip_speed[sel]))
    lp = linearise(params, v_mid, float(np.median(es.clamp_load[sel])))
    return GrowthValidation(name=params.name, window=(float(window[0]), float(window[1])),
                            predicted_growth_rate=g_pred, predicted_frequency_hz=f_pred,
                            simulated=est, first_order_growth_rate=lp.first_order_growth_rate,
                            result=r, label=label or params.name)


def standard_validations(base: ClutchParameters | None = None) -> list[GrowthValidation]:
    """The three built cases: a falling lining (judder grows), a rising one (it decays) and
    the falling one with propeller-shaft damping (slower growth, as Eq. 2 says)."""
    from ..modes import modes
    from ..parameters import paper_parameters

    # 400 N for the 6.96 Hz mode (paper-7hz); 200 N, a slip twice as long, when the mode is
    # below 5 Hz (as-printed: 3.34 Hz), so that the window holds about 10 periods either way
    f1 = modes(paper_parameters("A") if base is None else base, "slipping").first_flexible_hz
    fn = 400.0 if f1 > 5.0 else 200.0
    return [validate_growth(constant_slope_case(-0.04, clamp_load=fn, base=base),
                            label="falling mu, dmu/dv = -0.04 s/m"),
            validate_growth(constant_slope_case(+0.04, clamp_load=fn, base=base),
                            label="rising mu, dmu/dv = +0.04 s/m"),
            validate_growth(constant_slope_case(-0.04, clamp_load=fn, propeller_shaft_damping=0.25,
                                                base=base),
                            label="falling mu with 0.25 N m s/rad on the propeller shaft")]


# ==== stability maps =======================================================================
@dataclass(frozen=True, eq=False)
class StabilityMap:
    """The judder mode's growth rate [1/s] over a grid (``growth``, shape (len(y), len(x))),
    with its ``frequency_hz``, the axes ``x``, ``y`` (names/units in ``x_label``/``y_label``),
    ``neutral`` where the friction has no slope (capped), and ``boundary``: the Eq. 2 boundary
    as polylines [(x, y), ...] in the map's coordinates. ``info`` holds the fixed values."""

    kind: str
    x: np.ndarray
    y: np.ndarray
    growth: np.ndarray
    frequency_hz: np.ndarray
    neutral: np.ndarray
    boundary: list[tuple[np.ndarray, np.ndarray]]
    x_label: str
    y_label: str
    info: dict[str, Any]

    def to_dict(self) -> dict[str, Any]:
        return {"kind": self.kind, "x_label": self.x_label, "y_label": self.y_label,
                "x": self.x.tolist(), "y": self.y.tolist(), "growth_rate_per_s": self.growth.tolist(),
                "info": self.info}


def map_slip_load(params: ClutchParameters, slip_speeds: np.ndarray | None = None,
                  clamp_loads: np.ndarray | None = None,
                  damper_stage: str = "drive-2") -> StabilityMap:
    """Growth rate of the judder mode over slip speed v [m/s] x clamp load F_n [N] for
    ``params``' lining and damping, the engine-torque cap applied (capped points have no
    friction slope: ``neutral``). The Eq. 2 boundary uses c = c_eq (:func:`equivalent_damping`):
    F_n = -c_eq / (dmu/dv), or the lines dmu/dv = 0 when the driveline has no damping."""
    p = params
    R, w0 = p.clutch.mean_radius, p.clutch.karnopp_band
    v_top = R * abs(p.initial.flywheel_speed - p.initial.driven_speed)
    v = np.linspace(max(1.05 * R * w0, 0.01 * v_top), v_top, 90) if slip_speeds is None \
        else np.asarray(slip_speeds, dtype=float)
    fn = np.linspace(0.02, 1.0, 70) * p.clutch.max_clamp_load if clamp_loads is None \
        else np.asarray(clamp_loads, dtype=float)
    V, F = np.meshgrid(v, fn)
    c_f, state = friction_damping(p, V.ravel(), F.ravel())
    kd = p.damper.stage_stiffness(damper_stage)
    out = _Chain(p).roots_unique(c_f, np.full(c_f.shape, kd))
    lam = out["judder"].reshape(V.shape)
    c_eq = equivalent_damping(p, damper_stage)
    slope = p.lining.dmu_dv(v)
    boundary: list[tuple[np.ndarray, np.ndarray]] = []
    if c_eq <= 0:
        crit = paper_criterion(p.lining, 0.0, 1.0, v)
        for a, b in crit.unstable_ranges:
            for x in (a, b):
                if v[0] < x < v[-1]:
                    boundary.append((np.array([x, x]), np.array([fn[0], fn[-1]])))
    else:
        with np.errstate(divide="ignore"):
            fb = np.where(slope < 0, -c_eq / slope, np.nan)
        fb = np.where((fb >= fn[0]) & (fb <= fn[-1]), fb, np.nan)
        boundary.append((v, fb))
    return StabilityMap(
        kind="slip_load", x=v, y=fn, growth=lam.real, frequency_hz=lam.imag / (2 * np.pi),
        neutral=(state.reshape(V.shape) == 1), boundary=boundary,
        x_label="slip speed $v$ [m/s]", y_label="clamp load $F_n$ [N]",
        info={"lining": p.lining.name, "equivalent_damping_N_s_per_m": c_eq,
              "damper_stage": damper_stage, "stiffness_reading": p.stiffness_reading,
              "torque_cap_Nm": p.engine.torque_cap})


def map_slope_damping(params: ClutchParameters, slopes: np.ndarray | None = None,
                      dampings: np.ndarray | None = None, clamp_load: float | None = None,
                      element: str = "propeller_shaft",
                      damper_stage: str = "drive-2") -> StabilityMap:
    """Growth rate of the judder mode over dmu/dv [s/m] x damping c [N s/m] at one clamp
    load (default ``clutch.max_clamp_load``), no cap.

    The damping axis is Eq. 2's c: an equivalent translational damping per face at the
    friction radius. It is realised on ``element`` ("interface" across the friction faces,
    or a compliance: "damper", "input_shaft", "propeller_shaft" (default: the judder mode's
    spring), "half_shafts", "tyres") as the torsional damping c_t = c n R^2 phi_disc^2 /
    (phi_i - phi_j)^2 [N m s/rad], whose equivalent damping through the judder mode is c
    (``info["torsional_per_translational"]`` is that factor). The rest of ``params``'
    damping is kept and adds c_rest to Eq. 2's boundary dmu/dv = -(c + c_rest) / F_n.
    """
    if element not in ELEMENTS:
        raise ParameterError("element", element, f"must be one of {ELEMENTS}")
    p = params
    fn = p.clutch.max_clamp_load if clamp_load is None else float(clamp_load)
    if not (math.isfinite(fn) and fn > 0):
        raise ParameterError("clamp_load", clamp_load, "must be finite and > 0", "N")
    x = np.linspace(-0.05, 0.02, 85) if slopes is None else np.asarray(slopes, dtype=float)
    c_top = 1.25 * max(-x.min(), 1e-6) * fn
    y = np.linspace(0.0, c_top, 70) if dampings is None else np.asarray(dampings, dtype=float)
    phi, _ = _undamped_judder_mode(p, damper_stage)
    chain = _Chain(p)
    nr2 = _faces_r2(p)
    extra: dict[int, np.ndarray] = {}
    S, C = np.meshgrid(x, y)
    c_f = nr2 * fn * S.ravel()
    if element == "interface":
        factor = nr2
        c_int = c_f + factor * C.ravel()
    else:
        j = COMPLIANCES.index(element)
        dphi = (chain.D @ phi)[j]
        factor = nr2 * phi[1] ** 2 / dphi ** 2
        # the element's own damping is replaced by the map's value
        extra[j] = factor * C.ravel() - chain.c_elements[j]
        c_int = c_f
    kd = p.damper.stage_stiffness(damper_stage)
    out = chain.roots(chain.stack(c_int, np.full(c_int.shape, kd), extra))
    lam = out["judder"].reshape(S.shape)
    c_rest = equivalent_damping(p, damper_stage) if element == "interface" else \
        equivalent_damping(p, damper_stage, element_damping={element: 0.0})
    boundary = [(-(y + c_rest) / fn, y)]
    return StabilityMap(
        kind="slope_damping", x=x, y=y, growth=lam.real, frequency_hz=lam.imag / (2 * np.pi),
        neutral=np.zeros(S.shape, dtype=bool), boundary=boundary,
        x_label="friction slope $d\\mu/dv$ [s/m]",
        y_label="damping $c$ [N s/m] (equivalent, per face at $R$)",
        info={"lining": p.lining.name, "clamp_load_N": fn, "element": element,
              "torsional_per_translational": factor, "other_damping_N_s_per_m": c_rest,
              "damper_stage": damper_stage, "stiffness_reading": p.stiffness_reading})


# ==== sensitivities ========================================================================
@dataclass(frozen=True, eq=False)
class Sensitivity:
    """Judder metrics against one parameter: ``values`` of ``parameter`` (dotted name), the
    ``metrics`` (name -> array, the keys of :mod:`clutchjudder.metrics` plus
    ``slip_duration_s`` and ``linear_amplification``) and ``label``."""

    parameter: str
    label: str
    values: np.ndarray
    metrics: dict[str, np.ndarray]

    def to_dict(self) -> dict[str, Any]:
        return {"parameter": self.parameter, "label": self.label, "values": self.values.tolist(),
                "metrics": {k: v.tolist() for k, v in self.metrics.items()}}


SENSITIVITY_METRICS = ("judder_torque_pp_Nm", "gearbox_speed_pp_rpm", "vehicle_accel_pp_mps2",
                       "judder_frequency_hz", "lockup_time_s", "flywheel_drop_pct",
                       "energy_dissipated_J", "locked_up")


def sensitivity(params: ClutchParameters, parameter: str, values: Sequence[float],
                label: str | None = None, t_after_release: float = 2.0,
                output_rate_hz: float = 1000.0, progress=None) -> Sensitivity:
    """Simulate ``params`` with ``parameter`` (a dotted name) at each of ``values``; each run
    lasts until ``t_after_release`` [s] after the end of the pedal release."""
    from ..simulate import simulate

    vals = np.asarray(values, dtype=float)
    out: dict[str, list[float]] = {k: [] for k in (*SENSITIVITY_METRICS, "slip_duration_s",
                                                   "linear_amplification",
                                                   "time_unstable_s")}
    for i, value in enumerate(vals):
        p = params.replace(**{parameter: float(value)})
        r = simulate(p, t_end=p.engagement.release_time + t_after_release,
                     output_rate_hz=output_rate_hz)
        m = r.metrics
        for k in SENSITIVITY_METRICS:
            out[k].append(float(m[k]))
        out["slip_duration_s"].append(float(m["lockup_time_s"] - m["contact_time_s"]))
        es = along_engagement(r)
        out["linear_amplification"].append(es.total_amplification)
        out["time_unstable_s"].append(es.time_unstable_s)
        if progress is not None:
            progress(f"{parameter} = {value:g}", i + 1, len(vals))
    return Sensitivity(parameter=parameter, label=label or parameter, values=vals,
                       metrics={k: np.array(v) for k, v in out.items()})


def release_time_sensitivity(params: ClutchParameters,
                             release_times: Sequence[float] = (1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 8.0, 10.0),
                             **kw) -> Sensitivity:
    """Judder against the driver's pedal release time ``engagement.release_time`` [s]."""
    return sensitivity(params, "engagement.release_time", release_times,
                       label="pedal release time [s]", **kw)


def clamp_load_sensitivity(params: ClutchParameters,
                           fractions: Sequence[float] = (0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0),
                           **kw) -> Sensitivity:
    """Judder against a loss of clamp load: ``clutch.max_clamp_load`` at ``fractions`` of
    ``params``' value (the x axis is the fraction [-])."""
    f_max = params.clutch.max_clamp_load
    s = sensitivity(params, "clutch.max_clamp_load", [f * f_max for f in fractions],
                    label=f"clamp load / {f_max:g} N [-]", **kw)
    return dataclasses.replace(s, values=np.asarray(fractions, dtype=float))


# ==== stability_plots ======================================================================
# Object-oriented matplotlib only (no pyplot), like clutchjudder.plotting; save with
# clutchjudder.plotting.save_figure.
_LINING_COLOURS = {"A": "tab:blue", "A-const": "tab:cyan", "B": "tab:red", "C": "tab:green",
                   "D": "tab:purple"}


def _new_figure(w: float, h: float) -> Figure:
    from matplotlib.figure import Figure

    return Figure(figsize=(w, h), layout="constrained")


def plot_friction_curves(linings: Sequence[FrictionMaterial | str] | None = None,
                         v_max: float = PAPER_SLIP_SPEED, clamp_load: float | None = None,
                         damping: float = 0.0, fig: Figure | None = None) -> Figure:
    """mu(v) and dmu/dv of the linings (default: the paper's five) over 0..``v_max`` [m/s],
    with the unstable ranges of Eq. 2 shaded on the slope panel (c = ``damping`` [N s/m] at
    ``clamp_load`` [N]; with c = 0 the boundary is dmu/dv = 0)."""
    from ..friction import PAPER_LININGS

    mats = [_lining(x) for x in (linings or list(PAPER_LININGS))]
    fig = fig or _new_figure(9.0, 7.0)
    ax_mu, ax_d = fig.subplots(2, 1, sharex=True)
    v = np.linspace(0.0, v_max, 600)
    crit_slope = -damping / clamp_load if clamp_load else 0.0
    for i, m in enumerate(mats):
        colour = _LINING_COLOURS.get(m.name, f"C{i}")
        ax_mu.plot(v, m.mu(v), color=colour, lw=1.6, label=m.name, gid=f"mu.{m.name}")
        ax_d.plot(v, m.dmu_dv(v), color=colour, lw=1.6, label=m.name, gid=f"dmu_dv.{m.name}")
        crit = paper_criterion(m, damping, clamp_load or 1.0, v)
        for a, b in crit.unstable_ranges:
            ax_d.axvspan(a, b, ymin=0.0, ymax=0.04 + 0.035 * i, color=colour, alpha=0.35, lw=0)
    ax_d.axhline(crit_slope, color="black", lw=1.0, ls="--",
                 label="Eq. 2 boundary $-c/F_n$" + ("" if damping == 0 else
                                                     f" ({damping:g} N s/m, {clamp_load:g} N)"))
    ax_mu.set_ylabel(r"coefficient of friction $\mu$ [-]")
    ax_d.set_ylabel(r"$d\mu/dv$ [s/m]")
    ax_d.set_xlabel("slip speed $v$ at the mean radius [m/s]")
    ax_mu.legend(fontsize="small", ncol=len(mats))
    ax_d.legend(fontsize="small", loc="lower right")
    ax_d.text(0.01, 0.97, "bars at the bottom: Eq. 2 unstable slip-speed ranges",
              transform=ax_d.transAxes, va="top", fontsize="small")
    for ax in (ax_mu, ax_d):
        ax.grid(True, color="0.88", lw=0.6)
    ax_d.set_xlim(0, v_max)
    fig.suptitle("Friction linings (Table 4, Eq. 8) and their slope")
    return fig


def plot_engagement_stability(items: Sequence[tuple[str, Result, EngagementStability]],
                              fig: Figure | None = None, title: str | None = None) -> Figure:
    """Along simulated engagements: slip speed, dmu/dv, the judder mode's growth rate and the
    accumulated amplification exp(integral of it) over the slip window. ``items``: (label,
    result, :func:`along_engagement` of it)."""
    fig = fig or _new_figure(10.0, 8.5)
    axes = fig.subplots(4, 1, sharex=True)
    t0 = min(r.contact_time for _, r, _ in items) - 0.05
    t1 = max(e.window[1] for _, _, e in items if math.isfinite(e.window[1])) + 0.1 \
        if any(math.isfinite(e.window[1]) for _, _, e in items) else max(r.t[-1] for _, r, _ in items)
    for i, (label, r, es) in enumerate(items):
        colour = _LINING_COLOURS.get(r.params.lining.name, f"C{i}")
        sel = (r.t >= t0) & (r.t <= t1)
        w = sel & es.in_window
        axes[0].plot(r.t[sel], es.slip_speed[sel], color=colour, lw=1.2, label=label)
        axes[1].plot(r.t[w], es.dmu_dv[w], color=colour, lw=1.2)
        axes[2].plot(r.t[w], es.growth_rate[w], color=colour, lw=1.2, gid=f"growth.{label}")
        axes[3].plot(r.t[sel], es.amplification[sel], color=colour, lw=1.4,
                     label=f"{label}: {es.total_amplification:.3g}", gid=f"amplification.{label}")
    for ax in axes[1:3]:
        ax.axhline(0.0, color="black", lw=0.8)
    axes[3].axhline(1.0, color="black", lw=0.8)
    axes[0].set_ylabel("slip $v$ [m/s]")
    axes[1].set_ylabel(r"$d\mu/dv$ [s/m]")
    axes[2].set_ylabel("judder-mode growth\nRe($\\lambda$) [1/s]")
    axes[3].set_ylabel("amplification\nexp($\\int$Re($\\lambda$)dt) [-]")
    axes[3].set_yscale("log")
    axes[3].set_xlabel("time [s]")
    axes[0].legend(fontsize="small", ncol=min(len(items), 5))
    axes[3].legend(fontsize="small", ncol=min(len(items), 5), title="at lock-up",
                   title_fontsize="small")
    for ax in axes:
        ax.grid(True, color="0.88", lw=0.6)
    axes[3].set_xlim(t0, t1)
    fig.suptitle(title or "Linearised stability along the engagement (friction as a viscous "
                          "element $nR^2F_n\\,d\\mu/dv$)")
    return fig


def plot_map(smap: StabilityMap, ax=None, fig: Figure | None = None):
    """One stability map: growth rate (diverging colours, 0 white), the exact linear boundary
    (growth 0, solid) and Eq. 2's boundary (dashed). Returns the figure."""
    from matplotlib.colors import TwoSlopeNorm

    if ax is None:
        fig = fig or _new_figure(7.0, 5.5)
        ax = fig.subplots()
    fig = ax.figure
    g = np.where(smap.neutral, np.nan, smap.growth)
    lo, hi = np.nanmin(g) if np.isfinite(g).any() else -1, np.nanmax(g) if np.isfinite(g).any() else 1
    norm = TwoSlopeNorm(0.0, vmin=min(lo, -1e-6), vmax=max(hi, 1e-6))
    mesh = ax.pcolormesh(smap.x, smap.y, g, cmap="RdBu_r", norm=norm, shading="auto")
    fig.colorbar(mesh, ax=ax, label="judder-mode growth rate Re($\\lambda$) [1/s]")
    if smap.neutral.any():
        ax.contourf(smap.x, smap.y, smap.neutral.astype(float), levels=[0.5, 1.5],
                    colors="none", hatches=["//"])
        ax.plot([], [], color="0.4", lw=0, marker="s", mfc="none",
                label="capped ($M_f = M_e$): no slope")
    if np.nanmin(g) < 0 < np.nanmax(g):
        ax.contour(smap.x, smap.y, g, levels=[0.0], colors="black", linewidths=1.4)
        ax.plot([], [], color="black", lw=1.4, label="linearised: growth = 0")
    for i, (bx, by) in enumerate(smap.boundary):
        ax.plot(bx, by, color="gold", lw=2.0, ls="--", label="Eq. 2 boundary" if i == 0 else None,
                gid="boundary.eq2")
    ax.set_xlabel(smap.x_label)
    ax.set_ylabel(smap.y_label)
    ax.set_xlim(smap.x[0], smap.x[-1])
    ax.set_ylim(smap.y[0], smap.y[-1])
    ax.legend(fontsize="small", loc="upper right", framealpha=0.9)
    info = smap.info
    if smap.kind == "slip_load":
        ax.set_title(f"lining {info['lining']}: c_eq = {info['equivalent_damping_N_s_per_m']:.3g} "
                     "N s/m", fontsize="medium")
    else:
        ax.set_title(f"F_n = {info['clamp_load_N']:g} N, c on {info['element']} "
                     f"(c_t = {info['torsional_per_translational']:.3g} c N m s/rad)",
                     fontsize="medium")
    return fig


def plot_maps(maps: Sequence[StabilityMap], fig: Figure | None = None,
              title: str | None = None) -> Figure:
    """Several stability maps side by side."""
    fig = fig or _new_figure(6.5 * len(maps), 5.5)
    axes = np.atleast_1d(fig.subplots(1, len(maps)))
    for ax, m in zip(axes, maps, strict=True):
        plot_map(m, ax=ax)
    fig.suptitle(title or "Stability maps of the judder mode (red grows, blue decays)")
    return fig


def plot_sensitivity(sens: Sequence[Sensitivity], fig: Figure | None = None) -> Figure:
    """Judder amplitudes (dynamic propeller-shaft torque p-p, vehicle acceleration p-p) and
    the linear amplification against each sensitivity's parameter."""
    fig = fig or _new_figure(6.0 * len(sens), 7.0)
    axes = np.atleast_2d(fig.subplots(2, len(sens), squeeze=False))
    for j, s in enumerate(sens):
        ax, ax2 = axes[0, j], axes[1, j]
        m = s.metrics
        ax.plot(s.values, m["judder_torque_pp_Nm"], "o-", color="tab:purple",
                label="dyn. propshaft torque p-p [N m]", gid=f"torque_pp.{s.parameter}")
        axr = ax.twinx()
        axr.plot(s.values, m["vehicle_accel_pp_mps2"], "s--", color="tab:green",
                 label="vehicle accel. p-p [m/s$^2$]")
        ax.set_ylabel("torque p-p [N m]", color="tab:purple")
        axr.set_ylabel("vehicle accel. p-p [m/s$^2$]", color="tab:green")
        h = ax.get_lines() + axr.get_lines()
        ax.legend(h, [x.get_label() for x in h], fontsize="small", loc="best")
        unlocked = ~np.asarray(m["locked_up"], dtype=bool)
        if unlocked.any():
            ax.plot(s.values[unlocked], m["judder_torque_pp_Nm"][unlocked], "x", color="black",
                    ms=9, label="no lock-up")
        ax2.plot(s.values, m["linear_amplification"], "o-", color="tab:red",
                 label="linear amplification exp($\\int$Re$\\lambda$ dt)")
        ax2.axhline(1.0, color="black", lw=0.8)
        ax2r = ax2.twinx()
        ax2r.plot(s.values, m["slip_duration_s"], "^:", color="0.4", label="slip duration [s]")
        ax2.set_ylabel("amplification [-]", color="tab:red")
        ax2r.set_ylabel("slip duration [s]", color="0.4")
        h = ax2.get_lines()[:1] + ax2r.get_lines()
        ax2.legend(h, [x.get_label() for x in h], fontsize="small", loc="best")
        ax2.set_xlabel(s.label)
        for a in (ax, ax2):
            a.grid(True, color="0.88", lw=0.6)
    fig.suptitle("Sensitivity of judder to the driver (pedal release) and to clamp-load loss")
    return fig


def plot_growth_validation(validations: Sequence[GrowthValidation],
                           fig: Figure | None = None) -> Figure:
    """Each validation case: the simulated dynamic propeller-shaft torque in its window with
    the predicted envelope exp(predicted rate t) through the first measured peak."""
    from ..metrics import dynamic_propshaft_torque

    fig = fig or _new_figure(10.0, 3.2 * len(validations))
    axes = np.atleast_1d(fig.subplots(len(validations), 1))
    for ax, v in zip(axes, validations, strict=True):
        r = v.result
        t0, t1 = v.window
        sel = (r.t >= t0 - 0.3) & (r.t <= t1 + 0.1)
        x = dynamic_propshaft_torque(r)
        inwin = (r.t >= t0) & (r.t <= t1)
        trend = np.polyval(np.polyfit(r.t[inwin] - t0, x[inwin], 3), r.t[sel] - t0)
        ax.plot(r.t[sel], x[sel] - trend, color="tab:purple", lw=0.9,
                label="simulated, less a cubic trend")
        s = v.simulated
        if s.t_peaks.size:
            ax.plot(s.t_peaks, s.amplitudes, ".", color="black", ms=4, label="peak amplitudes")
            tt = np.linspace(t0, t1, 200)
            a0 = s.amplitudes[0] * np.exp(v.predicted_growth_rate * (tt - s.t_peaks[0]))
            ax.plot(tt, a0, color="tab:orange", lw=1.6, label="linear prediction exp(Re$\\lambda$ t)")
            ax.plot(tt, -a0, color="tab:orange", lw=1.6)
        ax.axvspan(t0, t1, color="0.93", zorder=0)
        ax.set_title(f"{v.name}: predicted {v.predicted_growth_rate:+.4f} 1/s at "
                     f"{v.predicted_frequency_hz:.4f} Hz; simulated {s.growth_rate:+.4f} 1/s at "
                     f"{s.frequency_hz:.4f} Hz (envelope {s.envelope_growth_rate:+.4f} 1/s)",
                     fontsize="small")
        ax.set_ylabel("dyn. torque [N m]")
        ax.grid(True, color="0.88", lw=0.6)
        ax.legend(fontsize="x-small", loc="upper left")
    axes[-1].set_xlabel("time [s]")
    fig.suptitle("Growth-rate check: linearised judder mode against simulation")
    return fig


# ==== one call for the CLI =================================================================
def analyse(params: ClutchParameters, clamp_load: float | None = None,
            damping: float | None = None, slip_speeds: Sequence[float] | None = None,
            out_dir: str | Path | None = None, sensitivities: bool = True,
            output_rate_hz: float = 1000.0, dpi: float = 120, progress=None) -> dict[str, Any]:
    """The judder-propensity analysis of one parameter set, as a JSON-ready dict.

    Eq. 1-2 at ``clamp_load`` [N] (default ``clutch.max_clamp_load``) with ``damping`` c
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
    fn = p.clutch.max_clamp_load if clamp_load is None else float(clamp_load)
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
