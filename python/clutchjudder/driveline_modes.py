"""Modal analysis of any driveline (issue 12): :func:`driveline_modes`.

The reduced driveline (rigid gears merged, :meth:`~clutchjudder.driveline.Driveline.reduce`)
is linearised with every compliance's spring at one stage (by default the stage through zero
twist, :attr:`ReducedCompliance.stiffness_at_zero`, as
:meth:`~clutchjudder.driveline.ReducedDriveline.stiffness_matrix` has it) and its viscous
damping; the hysteresis washers slip (their torque is constant, so they add nothing) and
torque sources are left out (a constant or prescribed torque adds nothing to the linear
part; an engine map's dT/dw is not included).

Each clutch is, per name:

- ``"locked"`` (the default): a rigid constraint w_a = n w_b (the element's ratio n), so its
  two bodies move as one. The analysis works in the coordinates u of the constrained motion,
  w = Z u with Z an orthonormal basis of the constraints' null space; M_u = Z^T M Z,
  K_u = Z^T K Z, C_u = Z^T C Z.
- ``"slipping"``: no stiffness across it (the friction torque depends on the slip speed, not
  on a twist), so in the undamped analysis it is absent. In the damped analysis it is the
  viscous element of its friction slope, c_f = z R^2 s^2 mu'(v) F_n [N m s/rad] on the reduced
  slip (z faces, R the friction radius, s the gear reduction's scale), when an operating point
  or a damping is given for it (:func:`clutch_friction_damping`), else absent too.

The mass, stiffness and damping matrices of the reduced model in reduced-body order: an
element between bodies a and b with ratio n adds e (d d^T), d = e_a - n e_b, e its stiffness
or damping; a body's ground damping adds to C's diagonal.

Units: frequencies [Hz], eigenvalues [1/s], mode shapes mass-normalised
(phi^T M phi = 1) in rad / sqrt(kg m^2) over the reduced bodies; :meth:`DrivelineModes.shape`
gives every original body (a geared member turns at its factor times its group's amplitude).

On the paper preset this is :func:`clutchjudder.modes.modes` (the "slipping" state's extra
rigid-body mode is the free flywheel, which ``modes`` leaves out); ``tests/
test_driveline_modes.py`` holds the two against each other, against closed-form two- and
three-mass results on the dual-mass flywheel, and against the native core's Jacobian.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from .errors import ParameterError
from .modes import DampedModes

if TYPE_CHECKING:
    from .driveline import Driveline, ReducedClutch, ReducedCompliance, ReducedDriveline

#: what a clutch may be in the modal analysis
CLUTCH_STATES = ("slipping", "locked")
# |Im| / |s| below which a root counts as real; |s| / max |s| below which a root is zero
_IMAG_TOL = 1e-9
_ZERO_TOL = 1e-9


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.array(a)
    a.setflags(write=False)
    return a


def _reduced(driveline: Driveline | ReducedDriveline) -> ReducedDriveline:
    from .driveline import Driveline, ReducedDriveline

    if isinstance(driveline, Driveline):
        return driveline.reduce()
    if isinstance(driveline, ReducedDriveline):
        return driveline
    raise ParameterError("driveline", driveline, "must be a Driveline (or its ReducedDriveline)")


# ==== clutch states and spring stages =======================================================
def clutch_states(driveline: Driveline | ReducedDriveline, clutches: Any = None,
                  allowed: Sequence[str] = CLUTCH_STATES, default: str = "locked") -> dict[str, str]:
    """Each clutch's state by name, from ``clutches``: None (every clutch ``default``), one
    state for all, a mapping of clutch name to state (unnamed clutches ``default``), or a
    tuple/list of states, one per clutch in the driveline's order. ParameterError naming an
    unknown clutch or state."""
    red = _reduced(driveline)
    names = [c.name for c in red.clutches]
    allowed = tuple(allowed)
    if clutches is None:
        return dict.fromkeys(names, default)
    if isinstance(clutches, str):
        if clutches not in allowed:
            raise ParameterError("clutches", clutches, f"must be one of {allowed}, a mapping of "
                                                       "clutch name to state or one state per clutch")
        return dict.fromkeys(names, clutches)
    if isinstance(clutches, Mapping):
        out = dict.fromkeys(names, default)
        for k, v in clutches.items():
            if k not in out:
                raise ParameterError(f"clutches.{k}", v, f"no such clutch; clutches: {names}")
            if v not in allowed:
                raise ParameterError(f"clutches.{k}", v, f"must be one of {allowed}")
            out[k] = v
        return out
    if isinstance(clutches, (tuple, list)):
        if len(clutches) != len(names):
            raise ParameterError("clutches", list(clutches),
                                 f"must give one state per clutch ({len(names)}: {names})")
        for k, v in zip(names, clutches, strict=True):
            if v not in allowed:
                raise ParameterError(f"clutches.{k}", v, f"must be one of {allowed}")
        return dict(zip(names, clutches, strict=True))
    raise ParameterError("clutches", clutches, f"must be None, one of {allowed}, a mapping of "
                                               "clutch name to state or one state per clutch")


def zero_stage(c: ReducedCompliance) -> int:
    """The stage index (into ``c.stiffness``, the native core's numbering) of the spring stage
    through zero twist on the drive side, whose stiffness is ``c.stiffness_at_zero``."""
    angles = np.asarray(c.angles, dtype=float)
    for side in ("right", "left"):
        i = int(np.searchsorted(angles, 0.0, side="right" if side == "right" else "left"))
        if c.stiffness[i] == c.stiffness_at_zero:
            return i
    return int(np.searchsorted(angles, 0.0, side="right"))


def compliance_stages(driveline: Driveline | ReducedDriveline,
                      stages: Mapping[str, int] | None = None) -> dict[str, int]:
    """Each compliance's spring stage by name: :func:`zero_stage` unless ``stages`` names it
    (an index 0 .. len(stiffness) - 1 into the reduced compliance's stages, ascending twist:
    the native core's ``stage_<compliance>`` numbering)."""
    red = _reduced(driveline)
    out = {c.name: zero_stage(c) for c in red.compliances}
    if stages is None:
        return out
    if not isinstance(stages, Mapping):
        raise ParameterError("stages", stages, "must be a mapping of compliance name to stage index")
    by_name = {c.name: c for c in red.compliances}
    for k, v in stages.items():
        if k not in by_name:
            raise ParameterError(f"stages.{k}", v, f"no such compliance; compliances: {list(by_name)}")
        n = len(by_name[k].stiffness)
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or not 0 <= v < n:
            raise ParameterError(f"stages.{k}", v, f"must be a stage index 0 .. {n - 1} "
                                                   f"(stiffnesses {list(by_name[k].stiffness)} N m/rad)")
        out[k] = int(v)
    return out


# ==== the friction slope of a slipping clutch ===============================================
#: what a slipping clutch's friction element is at an operating point
FRICTION_STATES = ("slipping", "capped", "band", "open")


def clutch_friction_damping(clutch: ReducedClutch, slip_speed: float, normal_force: float,
                            dmu_dv: float | None = None,
                            torque_cap: bool = True) -> tuple[float, str, float]:
    """A slipping clutch as a viscous element on its reduced slip [N m s/rad], its state and
    the factor a = z R^2 s^2 F_n [N m s/rad per s/m] with c_f = a dmu/dv.

    ``slip_speed`` v = R |true slip| [m/s]; ``normal_force`` F_n [N]; ``dmu_dv`` [s/m]
    overrides the lining's slope at v. States (as the native core has them): "slipping"
    (c_f = a dmu/dv), "capped" (z R mu(v) F_n >= the clutch's torque cap, when
    ``torque_cap``: the torque is constant, c_f = 0), "band" (a Karnopp clutch with
    v <= R omega0: the band's slope s^2 min(cap, z R mu_edge F_n) / omega0, mu_edge =
    mu(R omega0) + (peak - 1) mu(0)) and "open" (F_n <= 0: c_f = 0).
    """
    e = clutch.element
    for name, x in (("slip_speed", slip_speed), ("normal_force", normal_force)):
        if not (isinstance(x, (int, float, np.floating)) and math.isfinite(x) and x >= 0):
            raise ParameterError(f"clutches.{clutch.name}.{name}", x, "must be finite and >= 0",
                                 "m/s" if name == "slip_speed" else "N")
    R, z, s = e.radius, e.faces, clutch.scale
    a = z * R ** 2 * s ** 2 * float(normal_force)
    slope = float(e.lining.dmu_dv(slip_speed)) if dmu_dv is None else float(dmu_dv)
    if not math.isfinite(slope):
        raise ParameterError(f"clutches.{clutch.name}.dmu_dv", dmu_dv, "must be finite", "s/m")
    cap = math.inf if (e.torque_cap is None or not torque_cap) else e.torque_cap
    if normal_force <= 0:
        return 0.0, "open", a
    if e.friction_model == "karnopp" and slip_speed <= R * e.band_speed:
        mu_edge = float(e.lining.mu(R * e.band_speed)) + (e.static_peak - 1.0) * float(e.lining.mu(0.0))
        edge = min(cap, z * R * mu_edge * normal_force)
        return s ** 2 * edge / e.band_speed, "band", a
    if z * R * float(e.lining.mu(slip_speed)) * normal_force >= cap:
        return 0.0, "capped", a
    return a * slope, "slipping", a


# ==== the linear model ======================================================================
@dataclass(frozen=True, eq=False)
class LinearDriveline:
    """The reduced driveline's linear model in one configuration (see the module docstring).

    ``M``, ``K``, ``C`` (n x n over the reduced ``bodies``: kg m^2, N m/rad, N m s/rad; C with
    the slipping clutches' ``friction_damping``), ``constraints`` (one row d^T = e_a - n e_b
    per locked clutch), ``Z`` (n x p orthonormal basis of their null space: w = Z u), the
    ``clutches`` and ``stages`` analysed.
    """

    name: str
    bodies: tuple[str, ...]
    clutches: dict[str, str]
    stages: dict[str, int]
    friction_damping: dict[str, float]
    M: np.ndarray
    K: np.ndarray
    C: np.ndarray
    constraints: np.ndarray
    Z: np.ndarray
    reduced: ReducedDriveline

    def constrained(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(M_u, K_u, C_u) = Z^T (M, K, C) Z, the matrices of the constrained motion."""
        Z = self.Z
        return Z.T @ self.M @ Z, Z.T @ self.K @ Z, Z.T @ self.C @ Z

    def spring_rows(self) -> np.ndarray:
        """D (m x n): one row d^T per compliance, its twist rate d^T w."""
        red = self.reduced
        D = np.zeros((len(red.compliances), len(red.bodies)))
        for j, c in enumerate(red.compliances):
            D[j, c.first] += 1.0
            D[j, c.second] -= c.ratio
        return D

    def rigid_body_modes(self) -> int:
        """Motions that twist no spring: dim null(D Z) (a rank of O(1) ratios, not of K)."""
        DZ = self.spring_rows() @ self.Z
        p = self.Z.shape[1]
        return p - (int(np.linalg.matrix_rank(DZ)) if DZ.size else 0)


def _incidence(n: int, first: int, second: int, ratio: float) -> np.ndarray:
    d = np.zeros(n)
    d[first] += 1.0
    d[second] -= ratio
    return d


def linear_driveline(driveline: Driveline | ReducedDriveline, clutches: Any = None, *,
                     stages: Mapping[str, int] | None = None,
                     friction_damping: Mapping[str, float] | None = None,
                     allowed: Sequence[str] = CLUTCH_STATES) -> LinearDriveline:
    """The :class:`LinearDriveline` of ``driveline`` with ``clutches`` (see
    :func:`clutch_states`; default all locked), spring ``stages`` (:func:`compliance_stages`)
    and ``friction_damping`` [N m s/rad] across slipping clutches (clutch name -> c_f)."""
    import scipy.linalg

    red = _reduced(driveline)
    states = clutch_states(red, clutches, allowed)
    st = compliance_stages(red, stages)
    fd = dict(friction_damping or {})
    for k, v in fd.items():
        if k not in states:
            raise ParameterError(f"friction_damping.{k}", v,
                                 f"no such clutch; clutches: {list(states)}", "N m s/rad")
        if states[k] != "slipping":
            raise ParameterError(f"friction_damping.{k}", v, f"the clutch is {states[k]!r}: only a "
                                 "slipping clutch has a friction damping", "N m s/rad")
        if not (isinstance(v, (int, float, np.floating)) and math.isfinite(v)):
            raise ParameterError(f"friction_damping.{k}", v, "must be finite", "N m s/rad")
    n = len(red.bodies)
    M = np.diag([b.inertia for b in red.bodies])
    K = np.zeros((n, n))
    C = np.diag([b.ground_damping for b in red.bodies])
    for c in red.compliances:
        d = _incidence(n, c.first, c.second, c.ratio)
        dd = np.outer(d, d)
        K += c.stiffness[st[c.name]] * dd
        C += c.damping * dd
    rows = []
    for cl in red.clutches:
        d = _incidence(n, cl.first, cl.second, cl.ratio)
        if states[cl.name] == "locked":
            rows.append(d)
        elif cl.name in fd:
            C += fd[cl.name] * np.outer(d, d)
    G = np.array(rows) if rows else np.zeros((0, n))
    Z = scipy.linalg.null_space(G) if rows else np.eye(n)
    return LinearDriveline(
        name=red.name, bodies=tuple(b.name for b in red.bodies), clutches=states, stages=st,
        friction_damping={k: float(v) for k, v in fd.items()}, M=_frozen(M), K=_frozen(K),
        C=_frozen(C), constraints=_frozen(G), Z=_frozen(Z), reduced=red)


# ==== modes =================================================================================
@dataclass(frozen=True, eq=False)
class DrivelineModes:
    """Natural frequencies and mode shapes of a driveline in one clutch configuration.

    - ``frequencies_hz``: the p undamped natural frequencies (p = reduced bodies less locked
      clutches), ascending [Hz]; the first ``rigid_body_modes`` are reported as exactly 0.
    - ``mode_shapes``: (p modes, n reduced bodies), row i mode i, mass-normalised
      (``mode_shapes @ M @ mode_shapes.T`` = I), the largest amplitude positive;
      ``bodies`` names the columns; :meth:`shape` gives every original body.
    - ``linear``: the :class:`LinearDriveline` analysed (M, K, C, constraints, clutches,
      stages); ``damped``: the roots of the damped problem when asked for, else None.
    """

    name: str
    clutches: dict[str, str]
    stages: dict[str, int]
    bodies: tuple[str, ...]
    frequencies_hz: np.ndarray
    mode_shapes: np.ndarray
    rigid_body_modes: int
    linear: LinearDriveline
    damped: DampedModes | None = None

    @property
    def angular_frequencies(self) -> np.ndarray:
        """Natural angular frequencies [rad/s]."""
        return 2.0 * np.pi * self.frequencies_hz

    @property
    def flexible_frequencies_hz(self) -> np.ndarray:
        """The natural frequencies without the rigid-body modes [Hz]."""
        return self.frequencies_hz[self.rigid_body_modes:]

    @property
    def first_flexible_hz(self) -> float:
        """The lowest non-rigid natural frequency [Hz] (NaN when there is none)."""
        f = self.flexible_frequencies_hz
        return float(f[0]) if f.size else float("nan")

    @property
    def mass_matrix(self) -> np.ndarray:
        return self.linear.M

    @property
    def stiffness_matrix(self) -> np.ndarray:
        return self.linear.K

    @property
    def damping_matrix(self) -> np.ndarray:
        return self.linear.C

    def reduced_shape(self, mode: int) -> dict[str, float]:
        """Mode ``mode`` over the reduced bodies [rad / sqrt(kg m^2)]."""
        return {b: float(a) for b, a in zip(self.bodies, self.mode_shapes[mode], strict=True)}

    def shape(self, mode: int) -> dict[str, float]:
        """Mode ``mode`` over every original body, geared members at their factor times their
        group's amplitude [rad / sqrt(kg m^2)]."""
        row = self.mode_shapes[mode]
        return {m.name: float(m.factor * row[m.group]) for m in self.linear.reduced.members}

    def describe(self) -> str:
        """A text table of the frequencies, damping and the shapes' largest amplitudes."""
        return _describe(self)


def _shapes(phi: np.ndarray) -> np.ndarray:
    shapes = phi.T.copy()
    for row in shapes:  # deterministic sign: largest amplitude positive
        if row.size and row[np.argmax(np.abs(row))] < 0:
            row *= -1.0
    return shapes


def damped_roots(M: np.ndarray, K: np.ndarray, C: np.ndarray) -> DampedModes:
    """Roots s of (M s^2 + C s + K) x = 0 (any symmetric M > 0, K, C) from the state-space
    form, sorted by |s|, classified as in :class:`clutchjudder.modes.DampedModes`: the
    roots within 1e-9 of the largest |s| of zero are rigid-body roots (in ``eigenvalues``
    only), complex pairs oscillatory, the rest ``overdamped_roots``."""
    p = M.shape[0]
    if p == 0:
        e = np.zeros(0)
        return DampedModes(_frozen(e.astype(complex)), _frozen(e), _frozen(e), _frozen(e), _frozen(e))
    Minv = np.linalg.inv(M)
    A = np.block([[np.zeros((p, p)), np.eye(p)], [-Minv @ K, -Minv @ C]])
    s = np.linalg.eigvals(A)
    s = s[np.argsort(np.abs(s), kind="stable")]
    scale = float(np.abs(s).max()) or 1.0
    rest = s[np.abs(s) > _ZERO_TOL * scale]
    osc = rest[rest.imag > _IMAG_TOL * np.abs(rest)]
    real = rest[np.abs(rest.imag) <= _IMAG_TOL * np.abs(rest)].real
    mag = np.abs(osc)
    return DampedModes(
        eigenvalues=_frozen(s), natural_frequencies_hz=_frozen(mag / (2.0 * np.pi)),
        damped_frequencies_hz=_frozen(osc.imag / (2.0 * np.pi)),
        damping_ratios=_frozen(-osc.real / mag), overdamped_roots=_frozen(np.sort(real)))


def driveline_modes(driveline: Driveline | ReducedDriveline, clutches: Any = None, *,
                    stages: Mapping[str, int] | None = None, damped: bool = False,
                    friction_damping: Mapping[str, float] | None = None,
                    operating_points: Mapping[str, tuple[float, float]] | None = None,
                    ) -> DrivelineModes:
    """Undamped (and with ``damped``, damped) modes of ``driveline`` (module docstring).

    ``clutches``: per clutch "slipping" or "locked" (a mapping of name to state, one state
    per clutch as a tuple, or one state for all; default all locked). ``stages``: spring
    stage per compliance name (:func:`compliance_stages`; default the stage through zero
    twist). Damped analysis: the compliances' and bodies' viscous damping, and per slipping
    clutch either ``friction_damping`` [N m s/rad] on its reduced slip or an
    ``operating_points`` entry (slip speed v [m/s], normal force F_n [N]) from which
    :func:`clutch_friction_damping` makes it; a slipping clutch with neither is absent.
    ParameterError on an unknown clutch, compliance or state.
    """
    import scipy.linalg

    red = _reduced(driveline)
    fd = dict(friction_damping or {})
    if operating_points:
        states = clutch_states(red, clutches)
        by_name = {c.name: c for c in red.clutches}
        for k, op in operating_points.items():
            if k not in by_name:
                raise ParameterError(f"operating_points.{k}", op,
                                     f"no such clutch; clutches: {list(by_name)}")
            if states[k] != "slipping":
                raise ParameterError(f"operating_points.{k}", op,
                                     f"the clutch is {states[k]!r}: only a slipping clutch has one")
            if k in fd:
                raise ParameterError(f"operating_points.{k}", op, "give a clutch either an operating "
                                     "point or a friction_damping, not both")
            v, fn = op
            fd[k] = clutch_friction_damping(by_name[k], v, fn)[0]
    lin = linear_driveline(red, clutches, stages=stages, friction_damping=fd)
    Mu, Ku, Cu = lin.constrained()
    rigid = lin.rigid_body_modes()
    p = Mu.shape[0]
    if p:
        w2, x = scipy.linalg.eigh(Ku, Mu)
        w2 = np.clip(w2, 0.0, None)
        w2[:rigid] = 0.0
        phi = lin.Z @ x  # back on the reduced bodies (mass-normalised: x^T Mu x = I)
    else:
        w2, phi = np.zeros(0), np.zeros((len(lin.bodies), 0))
    return DrivelineModes(
        name=red.name, clutches=lin.clutches, stages=lin.stages, bodies=lin.bodies,
        frequencies_hz=_frozen(np.sqrt(w2) / (2.0 * np.pi)), mode_shapes=_frozen(_shapes(phi)),
        rigid_body_modes=rigid, linear=lin,
        damped=damped_roots(Mu, Ku, Cu) if damped else None)


# ==== text ==================================================================================
def _describe(m: DrivelineModes, top: int = 3) -> str:
    lin = m.linear
    red = lin.reduced
    lines = [f"modes of driveline {m.name!r}"]
    lines.append("  clutches: " + (", ".join(f"{k} {v}" for k, v in m.clutches.items()) or "none"))
    if red.compliances:
        lines.append("  spring stages: " + ", ".join(
            f"{c.name} {m.stages[c.name]} ({c.stiffness[m.stages[c.name]]:.6g} N m/rad)"
            for c in red.compliances))
    if lin.friction_damping:
        lines.append("  friction damping: " + ", ".join(
            f"{k} {v:.6g} N m s/rad" for k, v in lin.friction_damping.items()))
    lines.append(f"  degrees of freedom: {len(m.frequencies_hz)} "
                 f"({len(m.bodies)} reduced bodies, {lin.constraints.shape[0]} locked clutches), "
                 f"rigid-body modes: {m.rigid_body_modes}")
    damped = m.damped
    lines.append("  mode  f [Hz]       largest amplitudes (mass-normalised)")
    for i in range(m.rigid_body_modes, len(m.frequencies_hz)):
        sh = m.shape(i)
        big = sorted(sh.items(), key=lambda kv: -abs(kv[1]))[:top]
        amp = ", ".join(f"{b} {a:+.3g}" for b, a in big)
        lines.append(f"  {i:>4}  {m.frequencies_hz[i]:<11.6g}  {amp}")
    if damped is not None:
        lines.append("  damped: f_n [Hz]  f_d [Hz]  zeta [-]")
        for fn, fd, z in zip(damped.natural_frequencies_hz, damped.damped_frequencies_hz,
                             damped.damping_ratios, strict=True):
            lines.append(f"          {fn:<9.6g} {fd:<9.6g} {z:.4g}")
        if damped.overdamped_roots.size:
            lines.append("  overdamped roots [1/s]: "
                         + ", ".join(f"{r:.6g}" for r in damped.overdamped_roots))
    return "\n".join(lines)


def describe_driveline_modes(driveline: Driveline, clutches: Any = None, *,
                             stages: Mapping[str, int] | None = None, damped: bool = True) -> str:
    """The ``modes`` command's text for any driveline: for ``clutches`` (per clutch
    "slipping"/"locked", a mapping, a tuple or one state; default all locked) the undamped
    natural frequencies with each mode's largest amplitudes by body, and (``damped``) the
    damped frequencies and damping ratios from the viscous damping of the compliances and
    bodies. ParameterError on an unknown clutch or state."""
    return driveline_modes(driveline, clutches, stages=stages, damped=damped).describe()
