"""Linearised stability of any driveline (issue 12): one friction element per slipping clutch.

About an operating point each slipping clutch is the viscous element of its friction slope on
its reduced slip, c_f = z R^2 s^2 F_n dmu/dv [N m s/rad] (z faces, R the friction radius,
s the gear reduction's scale, F_n the normal force, dmu/dv the lining's slope at
v = R |true slip|); while it slips, the Karnopp band and exact stick-slip models are the same
element. A capped clutch (torque at its cap) has no slope, one inside its Karnopp band the
band's slope, an open one (F_n <= 0) none (:func:`clutchjudder.driveline_modes.
clutch_friction_damping`). The other clutches are "locked" (a rigid constraint) or "free"
(absent). Springs are at one stage each, with their viscous damping and the bodies' ground
damping (:func:`clutchjudder.driveline_modes.linear_driveline`).

State and roots
---------------
In the coordinates u of the constrained motion (w = Z u) the model is M u'' + C u' + K u = 0.
The state is [s, u'] with s = T^T u, T an orthonormal basis of the motions that twist a
spring (the rigid-body angles, which no force depends on, are left out), and every rigid
motion R z with C R z = 0 carries a conserved momentum (R z)^T M u', projected out as
:mod:`clutchjudder.stability._linearisation` projects out the paper chain's angular
momentum. On the paper preset the roots are those of :func:`clutchjudder.stability.linearise`
(11: five oscillatory pairs and the slip root); on any driveline they are the non-zero
eigenvalues of the native core's Jacobian (``DrivelineModel.linearise``) in the same mode.

``growth_rate`` and ``frequency_hz`` are those of the least stable oscillatory mode (largest
real part); ``modes`` lists every oscillatory root by frequency. The *critical slope* of a
slipping clutch is the dmu/dv [s/m] at which, the other clutches held at their operating
points, the least stable oscillatory mode that moves the clutch's slip has zero real part:
below it that mode grows (self-excited judder, Eq. 2), above it every such mode decays.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from ..driveline_modes import (
    _frozen,
    _reduced,
    clutch_friction_damping,
    clutch_states,
    compliance_stages,
    linear_driveline,
)
from ..errors import ParameterError
from ._criterion import _GROWTH_TOL

if TYPE_CHECKING:
    from ..driveline import Driveline, ReducedDriveline
    from ..driveline_modes import LinearDriveline
    from ..driveline_result import DrivelineResult

#: what a clutch may be in the driveline stability analysis
DRIVELINE_CLUTCH_STATES = ("slipping", "locked", "free")
_IMAG_TOL = 1e-7  # |Im| / |lambda| below which a root counts as real (as _criterion)
_PARTICIPATION_TOL = 1e-6  # |slip| / (|d| |w|) of an eigenvector below which a mode ignores a clutch
_SLOPE_STEP = 1e-3  # first step of the critical slope's bracket search [s/m]
_SLOPE_LIMIT = 1e3  # |dmu/dv| beyond which no critical slope is sought [s/m]


@dataclass(frozen=True)
class OperatingPoint:
    """A slipping clutch's operating point: slip speed v = R |true slip| [m/s], normal force
    F_n [N], optionally the friction slope ``dmu_dv`` [s/m] (default: the lining's at v) and
    ``capped`` (None: capped when z R mu(v) F_n reaches the clutch's torque cap)."""

    slip_speed: float
    normal_force: float
    dmu_dv: float | None = None
    capped: bool | None = None


@dataclass(frozen=True, eq=False)
class ClutchLinearisation:
    """One clutch in the linearised driveline.

    ``state``: "slipping", "capped", "band", "open" (a slipping clutch at its operating
    point), "locked" or "free"; ``slip_speed`` [m/s], ``normal_force`` [N], ``dmu_dv`` [s/m]
    (NaN when not slipping); ``friction_damping`` c_f [N m s/rad] on the reduced slip (plus
    any ``interface_damping``); ``slope_factor`` a = z R^2 s^2 F_n [N m s/rad per s/m], with
    c_f = a dmu/dv; ``critical_slope`` [s/m] (module docstring; NaN unless "slipping", or
    when no crossing within |dmu/dv| <= 1000 s/m); ``margin`` dmu/dv - critical slope [s/m]
    (< 0: a mode through this clutch grows).
    """

    name: str
    state: str
    slip_speed: float
    normal_force: float
    dmu_dv: float
    friction_damping: float
    slope_factor: float
    critical_slope: float

    @property
    def margin(self) -> float:
        return self.dmu_dv - self.critical_slope

    def to_dict(self) -> dict[str, Any]:
        d = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        d["margin"] = self.margin
        return d


@dataclass(frozen=True, eq=False)
class DrivelineStability:
    """The linearised driveline at one operating point (module docstring).

    - ``clutches``: name -> :class:`ClutchLinearisation`; ``stages``: spring stage by
      compliance name.
    - ``eigenvalues``: the roots [1/s] (rigid-body angles and conserved momenta removed),
      by decreasing real part; ``state_matrix``: the matrix they are the eigenvalues of.
    - ``modes``: the oscillatory roots (Im > 0), by frequency.
    - ``growth_rate`` [1/s], ``frequency_hz`` (Im / 2 pi) and ``damping_ratio`` of the least
      stable oscillatory mode, ``mode_shape`` its complex speed eigenvector over every body,
      scaled to max |.| = 1 (NaN, empty when there is none).
    - ``max_real_root`` [1/s]: the largest real root (a slip speed diverging when > 0, NaN
      when none); ``unstable_modes``: oscillatory roots with real part > 1e-9 1/s.
    """

    name: str
    clutches: dict[str, ClutchLinearisation]
    stages: dict[str, int]
    eigenvalues: np.ndarray
    state_matrix: np.ndarray
    modes: np.ndarray
    growth_rate: float
    frequency_hz: float
    damping_ratio: float
    mode_shape: dict[str, complex]
    max_real_root: float
    unstable_modes: int

    @property
    def stable(self) -> bool:
        """True when no oscillatory mode grows."""
        return not self.growth_rate > _GROWTH_TOL

    @property
    def critical_slopes(self) -> dict[str, float]:
        """The critical dmu/dv [s/m] of each slipping clutch."""
        return {k: c.critical_slope for k, c in self.clutches.items() if c.state == "slipping"}

    def to_dict(self) -> dict[str, Any]:
        return {
            "name": self.name, "stages": dict(self.stages),
            "clutches": {k: c.to_dict() for k, c in self.clutches.items()},
            "eigenvalues": [[float(z.real), float(z.imag)] for z in self.eigenvalues],
            "growth_rate_per_s": self.growth_rate, "frequency_hz": self.frequency_hz,
            "damping_ratio": self.damping_ratio, "max_real_root_per_s": self.max_real_root,
            "unstable_modes": self.unstable_modes, "stable": self.stable,
        }


# ==== the reduced state matrix =============================================================
class _System:
    """A = A0 + sum_k c_k A_k over the slipping clutches' dampings c_k (the state is the same
    for every c_k as long as which momenta are conserved does not change)."""

    def __init__(self, lin: LinearDriveline, slipping: list[int]):
        import scipy.linalg

        Mu, Ku, Cu = lin.constrained()
        Z = lin.Z
        p = Mu.shape[0]
        DZ = lin.spring_rows() @ Z
        R = scipy.linalg.null_space(DZ) if DZ.size else np.eye(p)  # rigid-body motions
        T = scipy.linalg.null_space(R.T) if R.shape[1] else np.eye(p)  # motions that twist
        self.p, self.T, self.Z = p, T, Z
        Minv = np.linalg.inv(Mu)
        r = T.shape[1]

        def full(Kp: np.ndarray, Cp: np.ndarray, kinematics: bool = True) -> np.ndarray:
            A = np.zeros((r + p, r + p))
            if kinematics:
                A[:r, r:] = T.T
            A[r:, :r] = -Minv @ Kp @ T
            A[r:, r:] = -Minv @ Cp
            return A

        self.A0 = full(Ku, Cu)
        red = lin.reduced
        n = len(red.bodies)
        self.rows = []  # the slipping clutches' slip rows on the reduced body speeds
        for k in slipping:
            cl = red.clutches[k]
            d = np.zeros(n)
            d[cl.first] += 1.0
            d[cl.second] -= cl.ratio
            self.rows.append(d)
        # per unit damping across each slipping clutch
        self.Ak = [full(np.zeros((p, p)), np.outer(Z.T @ d, Z.T @ d), False) for d in self.rows]
        # conserved momenta: rigid motions R z that no damping touches (C R z = 0)
        CR = Cu @ R if R.shape[1] else np.zeros((p, 0))
        if R.shape[1]:
            sv_u, sv, sv_vt = np.linalg.svd(CR)
            scale = max(float(np.abs(Cu).max()), float(np.abs(Ku).max()) * 1e-300, 1e-300)
            rank = int(np.sum(sv > 1e-12 * scale))
            zs = sv_vt[rank:].T  # basis of null(C R)
        else:
            zs = np.zeros((0, 0))
        rows = [np.concatenate([np.zeros(r), Mu @ R @ z]) for z in zs.T]
        if rows:
            L = np.array(rows).T
            Q, _ = np.linalg.qr(np.column_stack([L, np.eye(r + p)]))
            self.N = Q[:, L.shape[1]:r + p]
        else:
            self.N = np.eye(r + p)
        self.r = r
        self.c_base = [float(lin.friction_damping.get(red.clutches[k].name, 0.0)) for k in slipping]

    def matrix(self, c: list[float]) -> np.ndarray:
        A = self.A0 + sum(((ck - cb) * Ak for ck, cb, Ak in zip(c, self.c_base, self.Ak, strict=True)),
                          np.zeros_like(self.A0))
        return self.N.T @ A @ self.N

    def roots(self, A: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(eigenvalues, speed eigenvectors on the reduced bodies (columns), oscillatory mask)."""
        lam, vec = np.linalg.eig(A)
        x = self.N @ vec
        w = self.Z @ x[self.r:, :]
        scale = float(np.abs(lam).max()) if lam.size else 1.0
        tol = np.maximum(_IMAG_TOL * np.abs(lam), 1e-12 * scale)
        return lam, w, lam.imag > tol

    def worst(self, c: list[float], k: int) -> float:
        """Largest real part over the oscillatory roots whose shape moves slip k."""
        lam, w, osc = self.roots(self.matrix(c))
        d = self.rows[k]
        share = np.abs(d @ w) / (np.linalg.norm(w, axis=0) * np.linalg.norm(d) + 1e-300)
        sel = osc & (share > _PARTICIPATION_TOL)
        return float(lam.real[sel].max()) if sel.any() else -math.inf


def _critical(sys: _System, c: list[float], k: int, a: float, offset: float = 0.0) -> float:
    """The dmu/dv at which the least stable oscillatory mode through clutch k crosses zero,
    clutch k's damping a dmu/dv + offset, the others' c."""
    if not a > 0:
        return float("nan")

    def g(slope: float) -> float:
        cc = list(c)
        cc[k] = a * slope + offset
        return sys.worst(cc, k)

    g0 = g(0.0)
    if g0 == -math.inf:
        return float("nan")
    step = _SLOPE_STEP
    lo: float
    hi: float
    if g0 > _GROWTH_TOL:  # already unstable at zero slope: a positive slope is needed
        lo, x = 0.0, step
        while g(x) > 0:
            lo, x = x, 2 * x
            if x > _SLOPE_LIMIT:
                return float("nan")
        hi = x
    else:
        hi, x = 0.0, -step
        while not g(x) > _GROWTH_TOL:
            hi, x = x, 2 * x
            if x < -_SLOPE_LIMIT:
                return float("nan")
        lo = x
    # g(lo) > 0 >= g(hi): bisect on the sign
    for _ in range(200):
        if hi - lo <= 1e-15 + 1e-13 * max(abs(lo), abs(hi)):
            break
        mid = 0.5 * (lo + hi)
        if g(mid) > 0:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


# ==== the analysis ==========================================================================
def _operating_point(name: str, op: Any) -> OperatingPoint:
    if isinstance(op, OperatingPoint):
        return op
    if isinstance(op, (tuple, list)) and len(op) in (2, 3):
        return OperatingPoint(*op)
    raise ParameterError(f"operating_points.{name}", op,
                         "must be an OperatingPoint or a tuple (slip speed [m/s], normal force [N]"
                         "[, dmu/dv [s/m]])")


def linearise_driveline(driveline: Driveline | ReducedDriveline,
                        operating_points: Mapping[str, OperatingPoint | tuple[float, ...]],
                        clutches: Any = None, *, stages: Mapping[str, int] | None = None,
                        interface_damping: Mapping[str, float] | None = None,
                        torque_cap: bool = True, critical: bool = True) -> DrivelineStability:
    """Eigen-analysis of ``driveline`` about one operating point (module docstring).

    ``operating_points``: clutch name -> :class:`OperatingPoint` (or a tuple (slip speed
    [m/s], normal force [N][, dmu/dv [s/m]])): these clutches slip. ``clutches``: the state
    of the others, "locked" (default) or "free" (a mapping, one state for all, or a tuple
    over every clutch whose slipping ones say "slipping"). ``stages``: spring stage per
    compliance (default: the stage through zero twist). ``interface_damping``: a torsional
    damper across a slipping clutch [N m s/rad] on its reduced slip (analysis only, as
    :func:`clutchjudder.stability.linearise`'s). ``torque_cap``: a capped clutch has no slope.
    ``critical``: compute each slipping clutch's critical slope (a root search).
    ParameterError on an unknown clutch, compliance or state.
    """
    red = _reduced(driveline)
    by_name = {c.name: c for c in red.clutches}
    if not isinstance(operating_points, Mapping):
        raise ParameterError("operating_points", operating_points,
                             "must be a mapping of clutch name to an operating point")
    ops = {}
    for k, op in operating_points.items():
        if k not in by_name:
            raise ParameterError(f"operating_points.{k}", op, f"no such clutch; clutches: {list(by_name)}")
        ops[k] = _operating_point(k, op)
    if isinstance(clutches, Mapping):
        for k, v in clutches.items():
            if k in ops and v != "slipping":
                raise ParameterError(f"clutches.{k}", v, "has an operating point, so it slips")
    states = clutch_states(red, clutches, DRIVELINE_CLUTCH_STATES)
    for k in ops:
        states[k] = "slipping"
    for k, v in states.items():
        if v == "slipping" and k not in ops:
            raise ParameterError(f"operating_points.{k}", None,
                                 "a slipping clutch needs its operating point (slip speed, normal force)")
    extra = dict(interface_damping or {})
    for k, v in extra.items():
        if k not in ops:
            raise ParameterError(f"interface_damping.{k}", v, f"must name a slipping clutch: {list(ops)}",
                                 "N m s/rad")
        if not (isinstance(v, (int, float)) and math.isfinite(v)):
            raise ParameterError(f"interface_damping.{k}", v, "must be finite", "N m s/rad")

    info: dict[str, ClutchLinearisation] = {}
    fd: dict[str, float] = {}
    slipping_idx: list[int] = []
    factors: list[float] = []
    for i, cl in enumerate(red.clutches):
        st = states[cl.name]
        if cl.name not in ops:
            info[cl.name] = ClutchLinearisation(cl.name, st, math.nan, math.nan, math.nan, 0.0, 0.0,
                                                math.nan)
            continue
        op = ops[cl.name]
        c_f, fstate, a = clutch_friction_damping(cl, op.slip_speed, op.normal_force, op.dmu_dv,
                                                 torque_cap)
        slope = float(cl.element.lining.dmu_dv(op.slip_speed)) if op.dmu_dv is None else float(op.dmu_dv)
        if op.capped is not None and fstate in ("slipping", "capped"):
            fstate = "capped" if op.capped else "slipping"
            c_f = 0.0 if op.capped else a * slope
        fd[cl.name] = c_f + float(extra.get(cl.name, 0.0))
        slipping_idx.append(i)
        factors.append(a if fstate == "slipping" else 0.0)
        info[cl.name] = ClutchLinearisation(cl.name, fstate, float(op.slip_speed), float(op.normal_force),
                                            slope if fstate == "slipping" else math.nan, fd[cl.name],
                                            a, math.nan)
    lin = linear_driveline(red, states, stages=stages, friction_damping=fd,
                           allowed=DRIVELINE_CLUTCH_STATES)
    sys = _System(lin, slipping_idx)
    c_now = [fd[red.clutches[i].name] for i in slipping_idx]
    A = sys.matrix(c_now)
    lam, w, osc = sys.roots(A)
    order = np.argsort(-lam.real, kind="stable")
    osc_lam = lam[osc]
    modes = osc_lam[np.argsort(osc_lam.imag, kind="stable")]
    if osc.any():
        j = int(np.flatnonzero(osc)[np.argmax(lam.real[osc])])
        worst = lam[j]
        shape = w[:, j]
        shape = shape / shape[np.argmax(np.abs(shape))]
        mode_shape = {m.name: complex(m.factor * shape[m.group]) for m in red.members}
        growth, freq = float(worst.real), float(worst.imag / (2 * np.pi))
        zeta = float(-worst.real / abs(worst))
    else:
        growth = freq = zeta = float("nan")
        mode_shape = {}
    real = lam[~osc & (np.abs(lam.imag) <= np.maximum(_IMAG_TOL * np.abs(lam), 1e-12))].real
    if critical:
        for pos, i in enumerate(slipping_idx):
            name = red.clutches[i].name
            c = info[name]
            if c.state == "slipping":
                # the slope varies; the interface damping stays
                crit = _critical(sys, c_now, pos, factors[pos], float(extra.get(name, 0.0)))
                info[name] = dataclasses.replace(c, critical_slope=crit)
    return DrivelineStability(
        name=red.name, clutches=info, stages=compliance_stages(red, stages),
        eigenvalues=_frozen(lam[order]), state_matrix=_frozen(A), modes=_frozen(modes),
        growth_rate=growth, frequency_hz=freq, damping_ratio=zeta, mode_shape=mode_shape,
        max_real_root=float(real.max()) if real.size else float("nan"),
        unstable_modes=int(np.sum(lam.real[osc] > _GROWTH_TOL)))


# ==== from a simulated engagement ===========================================================
def operating_point_from_result(result: DrivelineResult, t: float
                                ) -> tuple[dict[str, OperatingPoint], dict[str, str], dict[str, int]]:
    """The operating point of a simulated engagement at the output sample nearest ``t`` [s]:
    (operating points of the slipping clutches, the state of every clutch, the spring stage of
    every compliance), as the native core had them: a clutch slips in regions -1, 0 (its
    Karnopp band) and 1 with its sample's slip speed R |slip| [m/s], normal force and
    ``capped`` flag; it is locked in region 2 (stuck, exact stick-slip) and free when its
    normal force is <= 0."""
    from ..driveline_result import DrivelineResult

    if not isinstance(result, DrivelineResult):
        raise ParameterError("result", type(result).__name__, "must be a DrivelineResult")
    tt = result.t
    if not (isinstance(t, (int, float)) and math.isfinite(t) and tt[0] <= t <= tt[-1]):
        raise ParameterError("t", t, f"must be within the result's time span [{tt[0]}, {tt[-1]}]", "s")
    i = int(np.argmin(np.abs(tt - t)))
    red = result.reduced
    ops: dict[str, OperatingPoint] = {}
    states: dict[str, str] = {}
    for cl in red.clutches:
        region = int(result.column(f"region_{cl.name}")[i])
        fn = float(result.column(f"normal_force_{cl.name}")[i])
        if fn <= 0:
            states[cl.name] = "free"
        elif region == 2:
            states[cl.name] = "locked"
        else:
            states[cl.name] = "slipping"
            v = cl.element.radius * abs(float(result.column(f"slip_{cl.name}")[i]))
            capped = bool(result.column(f"capped_{cl.name}")[i] > 0.5)
            ops[cl.name] = OperatingPoint(v, fn, capped=capped)
    stages = {c.name: int(result.column(f"stage_{c.name}")[i]) for c in red.compliances}
    return ops, states, stages


def linearise_driveline_at(result: DrivelineResult, t: float, *,
                           interface_damping: Mapping[str, float] | None = None,
                           critical: bool = True) -> DrivelineStability:
    """:func:`linearise_driveline` about a simulated engagement's state at time ``t`` [s]
    (:func:`operating_point_from_result`)."""
    ops, states, stages = operating_point_from_result(result, t)
    others = {k: v for k, v in states.items() if v != "slipping"}
    return linearise_driveline(result.driveline, ops, others, stages=stages,
                               interface_damping=interface_damping, critical=critical)
