"""An independent pure NumPy/SciPy implementation of the judder model (test oracle).

Written straight from MODEL.md sections 2-4 and 6, sharing nothing with the native core
but the parameter objects: state in ABSOLUTE angles, y = [w0..w6, th0..th6] (optionally
two more states, the clutch and viscous-damper energies), every non-smooth law written
with its ``min``/``where`` as printed and integrated straight through its kinks by
``scipy.integrate.solve_ivp`` at tight tolerances. It is slow and meant to be: it is the
truth the fast native core is checked against, and the baseline of benchmarks.
SI units throughout (rad, rad/s, N m, N, s, J).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
from scipy.integrate import solve_ivp
from scipy.interpolate import PchipInterpolator

from .parameters import ClutchParameters

N_BODIES = 7
N_STATES = 14


@dataclass
class ReferenceSolution:
    """Output of :meth:`ReferenceModel.integrate` on the requested grid.

    ``y`` is (14, n) [w0..w6, th0..th6] (absolute angles); ``energy_clutch`` and
    ``energy_damping`` [J] are the integrals of M_f omega and sum c dw^2 when the model
    was built with ``energy=True`` (else None).
    """

    t: np.ndarray
    y: np.ndarray
    energy_clutch: np.ndarray | None
    energy_damping: np.ndarray | None
    lockup_time: float  # first |omega| = omega0 crossing downwards after contact [s], or NaN
    contact_time: float
    success: bool
    message: str
    nfev: int
    njev: int
    elapsed: float  # wall time of the integration [s]
    method: str
    rtol: float
    model: ReferenceModel | None = field(repr=False, default=None)  # set by integrate()

    @property
    def params(self) -> ClutchParameters:
        assert self.model is not None  # ReferenceModel.integrate() sets it
        return self.model.params

    @property
    def speeds(self) -> np.ndarray:
        return self.y[:N_BODIES]

    @property
    def angles(self) -> np.ndarray:
        return self.y[N_BODIES:N_STATES]

    @property
    def twists(self) -> np.ndarray:
        """theta_i - theta_{i+1} of the 5 compliances (damper first), (5, n) [rad]."""
        th = self.angles
        return th[1:-1] - th[2:]

    @property
    def slip_speed(self) -> np.ndarray:
        return self.y[0] - self.y[1]

    def angular_momentum(self) -> np.ndarray:
        return self.params.inertias.as_array() @ self.speeds

    def kinetic_energy(self) -> np.ndarray:
        return 0.5 * (self.params.inertias.as_array()[:, None] * self.speeds**2).sum(axis=0)

    def spring_energy(self) -> np.ndarray:
        assert self.model is not None  # ReferenceModel.integrate() sets it
        return self.model.spring_energy(self.y)


class ReferenceModel:
    """MODEL.md section 6 written directly, in absolute angles.

    ``energy=True`` appends two states, the clutch energy integral of M_f omega and the
    viscous one integral of sum c_ij (w_i - w_j)^2 [J], for energy-balance checks.
    """

    def __init__(self, params: ClutchParameters, energy: bool = False):
        self.params = params
        self.energy = bool(energy)
        self.n_states = N_STATES + (2 if energy else 0)
        self.J = params.inertias.as_array().astype(float)
        c, d = params.compliances, params.damper
        shafts = [c.input_shaft, c.propeller_shaft, c.half_shafts, c.tyres]
        self.k_shaft = np.array([s.stiffness for s in shafts])
        # viscous damping of the 5 compliances: damper (1-2), then shafts 2-3 .. 5-6
        self.c = np.array([d.damping] + [s.damping for s in shafts])
        self.damper = d
        cl = params.clutch
        self.R = cl.mean_radius
        self.faces = cl.friction_faces
        self.w0 = cl.karnopp_band
        self.M_e = params.engine.torque_cap
        self.F_max = cl.max_clamp_load
        self.cushion_travel = cl.cushion_travel
        eng = params.engagement
        self.plate_travel = eng.plate_travel
        self.release_time = eng.release_time
        self._g = PchipInterpolator(*np.array(cl.cushion_curve, dtype=float).T)
        self._h = PchipInterpolator(*np.array(eng.release_profile, dtype=float).T)
        self.lining = params.lining
        self.contact_time = self._contact_time()

    # ---- constitutive laws -------------------------------------------------------------
    def _travel_fraction(self, t: float) -> float:
        tau = t / self.release_time
        if tau >= 1.0:
            return 1.0  # pedal fully released
        if tau <= 0.0:
            return float(self._h(0.0))
        return float(self._h(tau))

    def _contact_time(self) -> float:
        # first time the plate travel reaches plate_travel - cushion_travel
        target = 1.0 - self.cushion_travel / self.plate_travel
        if self._travel_fraction(0.0) >= target:
            return 0.0
        roots = self._h.solve(target, extrapolate=False)
        roots = roots[np.isfinite(roots) & (roots >= 0.0) & (roots <= 1.0)]
        return float(roots.min()) * self.release_time

    def clamp_load(self, t: float) -> float:
        """F_n(t) = F_max g(u) [N], g clamped to 0 below u = 0 and to 1 above u = 1."""
        u = (self.plate_travel * self._travel_fraction(t)
             - (self.plate_travel - self.cushion_travel)) / self.cushion_travel
        if u <= 0.0:
            return 0.0
        if u >= 1.0:
            return self.F_max
        return self.F_max * float(self._g(u))

    def _capacity(self, v: float, fn: float) -> float:
        # faces R mu(v) F_n: torque the lining can carry at slip speed v [m/s]
        return self.faces * self.R * float(self.lining.mu(v)) * fn

    def friction_torque(self, omega: float, fn: float) -> float:
        """M_f on the disc [N m] at slip omega = w0 - w1 [rad/s] and load fn [N] (Eqs. 6-7)."""
        if abs(omega) >= self.w0:
            return float(np.sign(omega)) * min(self.M_e, self._capacity(self.R * abs(omega), fn))
        s = min(self.M_e, self._capacity(self.R * self.w0, fn)) / self.w0
        return s * omega

    def friction_slope(self, omega: float, fn: float) -> float:
        """dM_f/domega of the branch active at (omega, fn) [N m s/rad]."""
        if abs(omega) >= self.w0:
            v = self.R * abs(omega)
            if self._capacity(v, fn) >= self.M_e:
                return 0.0  # capped: constant torque
            # d/domega [sign(omega) c(R|omega|)] = c'(v) R, as sign^2 = 1
            return self.faces * self.R * float(self.lining.dmu_dv(v)) * fn * self.R
        return min(self.M_e, self._capacity(self.R * self.w0, fn)) / self.w0

    def damper_torque(self, twist: float) -> float:
        """Eq. 5, continuous two-stage asymmetric spring [N m] at theta_disc - theta_hub."""
        d = self.damper
        if twist >= 0.0:
            if twist <= d.break_angle_drive:
                return d.stiffness_drive_1 * twist
            return (d.stiffness_drive_1 * d.break_angle_drive
                    + d.stiffness_drive_2 * (twist - d.break_angle_drive))
        if twist >= d.break_angle_coast:  # break_angle_coast < 0
            return d.stiffness_coast_1 * twist
        return (d.stiffness_coast_1 * d.break_angle_coast
                + d.stiffness_coast_2 * (twist - d.break_angle_coast))

    def damper_stiffness(self, twist: float) -> float:
        """Slope of :meth:`damper_torque` on the stage holding ``twist`` [N m/rad]."""
        d = self.damper
        if twist >= 0.0:
            return d.stiffness_drive_1 if twist <= d.break_angle_drive else d.stiffness_drive_2
        return d.stiffness_coast_1 if twist >= d.break_angle_coast else d.stiffness_coast_2

    def spring_energy(self, y) -> np.ndarray:
        """Energy stored in the damper spring and the shafts [J]; y is (14,) or (14, n)."""
        th = np.asarray(y, dtype=float)[N_BODIES:N_STATES]
        d = self.damper
        x = th[1] - th[2]
        # integral of Eq. 5 from 0 to x, stage by stage
        kp1, tp, kp2 = d.stiffness_drive_1, d.break_angle_drive, d.stiffness_drive_2
        kn1, tn, kn2 = d.stiffness_coast_1, d.break_angle_coast, d.stiffness_coast_2
        xp1, xp2 = np.clip(x, 0.0, tp), np.maximum(x - tp, 0.0)
        xn1, xn2 = np.clip(x, tn, 0.0), np.minimum(x - tn, 0.0)
        e = (0.5 * kp1 * xp1**2 + kp1 * tp * xp2 + 0.5 * kp2 * xp2**2
             + 0.5 * kn1 * xn1**2 + kn1 * tn * xn2 + 0.5 * kn2 * xn2**2)
        for j in range(4):
            e = e + 0.5 * self.k_shaft[j] * (th[j + 2] - th[j + 3]) ** 2
        return e

    # ---- equations of motion -----------------------------------------------------------
    def _element_torques(self, y) -> list[float]:
        # T_ij = M_spring(theta_i - theta_j) + c_ij (w_i - w_j), i = 1..5, j = i + 1
        w, th = y[:N_BODIES], y[N_BODIES:N_STATES]
        T = [self.damper_torque(th[1] - th[2]) + self.c[0] * (w[1] - w[2])]
        for j in range(4):
            a = j + 2
            T.append(self.k_shaft[j] * (th[a] - th[a + 1]) + self.c[j + 1] * (w[a] - w[a + 1]))
        return T

    def rhs(self, t: float, y) -> np.ndarray:
        """dy/dt of MODEL.md 6 (plus the two energy powers with ``energy=True``)."""
        y = np.asarray(y, dtype=float)
        J = self.J
        w = y[:N_BODIES]
        fn = self.clamp_load(t)
        omega = w[0] - w[1]
        Mf = self.friction_torque(omega, fn)
        T12, T23, T34, T45, T56 = self._element_torques(y)
        dy = np.empty(self.n_states)
        dy[0] = -Mf / J[0]
        dy[1] = (Mf - T12) / J[1]
        dy[2] = (T12 - T23) / J[2]
        dy[3] = (T23 - T34) / J[3]
        dy[4] = (T34 - T45) / J[4]
        dy[5] = (T45 - T56) / J[5]
        dy[6] = T56 / J[6]
        dy[N_BODIES:N_STATES] = w
        if self.energy:
            dy[14] = Mf * omega
            dw = w[1:6] - w[2:7]
            dy[15] = float(np.dot(self.c, dw * dw))
        return dy

    def jacobian(self, t: float, y) -> np.ndarray:
        """Analytic d(rhs)/dy of the smooth branch active at (t, y), by hand."""
        y = np.asarray(y, dtype=float)
        n = self.n_states
        J = self.J
        w, th = y[:N_BODIES], y[N_BODIES:N_STATES]
        fn = self.clamp_load(t)
        omega = w[0] - w[1]
        ds = self.friction_slope(omega, fn)
        A = np.zeros((n, n))
        # friction: M_f(w0 - w1) acts -on body 0, +on body 1
        A[0, 0], A[0, 1] = -ds / J[0], ds / J[0]
        A[1, 0], A[1, 1] = ds / J[1], -ds / J[1]
        k = [self.damper_stiffness(th[1] - th[2]), *self.k_shaft]
        for e in range(5):  # element e joins bodies a = e + 1 (upstream) and b = e + 2
            a, b = e + 1, e + 2
            ia, ib = N_BODIES + a, N_BODIES + b
            # T_e = k_e (th_a - th_b) + c_e (w_a - w_b): -T_e on a, +T_e on b
            for body, sgn in ((a, -1.0), (b, 1.0)):
                A[body, ia] += sgn * k[e] / J[body]
                A[body, ib] -= sgn * k[e] / J[body]
                A[body, a] += sgn * self.c[e] / J[body]
                A[body, b] -= sgn * self.c[e] / J[body]
        for i in range(N_BODIES):
            A[N_BODIES + i, i] = 1.0  # theta_i' = w_i
        if self.energy:
            Mf = self.friction_torque(omega, fn)
            dP = ds * omega + Mf  # d(M_f omega)/domega
            A[14, 0], A[14, 1] = dP, -dP
            for e in range(5):
                a, b = e + 1, e + 2
                g = 2.0 * self.c[e] * (w[a] - w[b])
                A[15, a] += g
                A[15, b] -= g
        return A

    # ---- initial state and integration -------------------------------------------------
    def initial_state(self) -> np.ndarray:
        y0 = np.asarray(self.params.initial_state(), dtype=float)
        return np.concatenate([y0, np.zeros(2)]) if self.energy else y0

    def _quiescent(self, y0: np.ndarray) -> bool:
        # driven chain rigid with every spring unloaded: before contact nothing but free
        # rotation happens, and the state at any t is known exactly
        w, th = y0[:N_BODIES], y0[N_BODIES:N_STATES]
        return bool(np.all(w[2:] == w[1]) and np.all(th[2:] == th[1]))

    def _free_state(self, y0: np.ndarray, t: float) -> np.ndarray:
        y = y0.copy()
        y[N_BODIES:N_STATES] = y0[N_BODIES:N_STATES] + y0[:N_BODIES] * t
        return y

    def integrate(self, t_eval, method: str = "LSODA", rtol: float = 1e-10,
                  atol: float | np.ndarray = 1e-10, use_jacobian: bool = True,
                  max_step: float = np.inf, start: str = "contact") -> ReferenceSolution:
        """Integrate from params.initial_state() at t = 0 and sample on ``t_eval`` [s].

        ``start="contact"``: when the driven chain starts unloaded and rigid (the paper's
        case), the exact free-rotation state at the cushion contact is used and the solver
        starts there; ``start="zero"`` integrates the whole interval. ``method``: any
        ``solve_ivp`` method ("LSODA", "BDF", "Radau", ...).
        """
        t_eval = np.asarray(t_eval, dtype=float)
        if t_eval.ndim != 1 or t_eval.size < 1 or t_eval[0] < 0 or np.any(np.diff(t_eval) <= 0):
            raise ValueError("t_eval must be a strictly increasing grid starting at t >= 0")
        y0 = self.initial_state()
        t0 = 0.0
        if start == "contact" and self._quiescent(y0):
            t0 = min(self.contact_time, t_eval[-1])
            y0 = self._free_state(y0, t0)
        elif start not in ("contact", "zero"):
            raise ValueError("start must be 'contact' or 'zero'")
        before = t_eval < t0
        y_out = np.empty((self.n_states, t_eval.size))
        for i in np.flatnonzero(before):
            y_out[:, i] = self._free_state(self.initial_state(), t_eval[i])
        t_after = t_eval[~before]

        def lockup(t, y):  # |omega| - omega0, crossed downwards at lock-up (either slip sign)
            return abs(y[0] - y[1]) - self.w0
        lockup.direction = -1.0  # type: ignore[attr-defined]  # solve_ivp reads an event's direction

        kwargs = {}
        if use_jacobian and method in ("LSODA", "BDF", "Radau"):
            kwargs["jac"] = self.jacobian
        tic = time.perf_counter()
        sol = solve_ivp(self.rhs, (t0, t_eval[-1]), y0, method=method, t_eval=t_after,
                        rtol=rtol, atol=atol, max_step=max_step, events=lockup, **kwargs)
        elapsed = time.perf_counter() - tic
        ok = sol.status == 0
        if sol.y.shape[1] == t_after.size:
            y_out[:, ~before] = sol.y
        else:
            y_out[:, ~before] = np.nan
            y_out[:, np.flatnonzero(~before)[: sol.y.shape[1]]] = sol.y
        te = sol.t_events[0] if sol.t_events is not None else np.array([])
        te = te[te >= self.contact_time]
        return ReferenceSolution(
            t=t_eval, y=y_out[:N_STATES],
            energy_clutch=y_out[14] if self.energy else None,
            energy_damping=y_out[15] if self.energy else None,
            lockup_time=float(te[0]) if te.size else float("nan"),
            contact_time=self.contact_time, success=ok, message=sol.message,
            nfev=int(sol.nfev), njev=int(sol.njev), elapsed=elapsed, method=method, rtol=rtol,
            model=self)


def reference_simulate(params: ClutchParameters, t_eval=None, method: str = "LSODA",
                       rtol: float = 1e-10, atol: float | np.ndarray = 1e-10, *,
                       energy: bool = False, use_jacobian: bool = True,
                       max_step: float = np.inf, start: str = "contact") -> ReferenceSolution:
    """One engagement by the reference model; ``t_eval`` defaults to params.solver's grid."""
    if t_eval is None:  # 0, 1/rate, ... t_end, the native output grid
        s = params.solver
        t_eval = np.arange(int(np.floor(s.t_end * s.output_rate_hz + 1e-9)) + 1) / s.output_rate_hz
    model = ReferenceModel(params, energy=energy)
    return model.integrate(t_eval, method=method, rtol=rtol, atol=atol,
                           use_jacobian=use_jacobian, max_step=max_step, start=start)
