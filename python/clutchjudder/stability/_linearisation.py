"""The driveline linearised about a slipping operating point, and along a simulated engagement."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from ..errors import ParameterError
from ..topology import BODIES, COMPLIANCES
from ._criterion import _GROWTH_TOL, _IMAG_TOL, FRICTION_STATES, STUCK_DAMPING, _faces_r2

if TYPE_CHECKING:

    from ..parameters import ClutchParameters
    from ..result import Result

# The paper's initial slip speed at the mean radius: 1000 rpm at R = 0.1 m [m/s] (MODEL.md 3, 5).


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
    c_f_arr, state_arr = friction_damping(p, slip_speed, clamp_load, slope, torque_cap)
    c_f, state = float(c_f_arr), int(state_arr)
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
