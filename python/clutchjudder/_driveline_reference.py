"""An independent NumPy/SciPy reference for any driveline (test oracle, issue 12).

The generic counterpart of :mod:`clutchjudder._reference`: written from the native spec
dict alone (``/tmp/cj/driveline_spec.md``, the dict ``Driveline.native_spec()`` returns),
sharing nothing with the native core or with the Python description that builds the dict.
It is slow and meant to be.

Formulation
-----------
State in ABSOLUTE angles, ``y = [w_0..w_{n-1}, th_0..th_{n-1}, E_clutch, E_hysteresis,
E_damping, W_sources]`` (n reduced bodies; the last four are the integrals of the clutch
friction power, the washer power (always 0 here), the viscous power of every damper and
ground damper, and the work of the torque sources [J]). Every element joining a (first)
and b (second) with ratio n has ``twist = th_a - n th_b + initial_twist`` and
``slip = w_a - n w_b``; its torque T acts ``-T`` on a and ``+n T`` on b. Angles start at
zero, so a compliance's ``initial_twist`` enters as that offset.

- compliance: the piecewise-linear curve of its stages (``angles``, ``torques`` at them,
  ``stiffness`` per stage) at the twist, plus ``damping * slip``;
- clutch (Karnopp, the paper's Eqs. 6-7 as the spec prints them), on the TRUE slip
  ``v = scale * slip``: ``|v| >= w0``: ``T = sign(v) min(M, z R mu(R|v|) Fn)``; inside the band
  ``T = edge v / w0`` with ``edge = min(M, z R (mu(R w0) + (p - 1) mu(0)) Fn)``
  (``static_peak`` p: the band's edge raised by the static excess, continuous in p and the
  paper's at p = 1; docs/drivelines.md); no torque while ``Fn <= 0``; the reduced torque is
  ``scale * T``;
- normal force: the cushion curve ``F g(u)`` driven by the release profile (PCHIP through
  both, as ``_reference.py``), or a sum of signal terms;
- sources: a signal, or an engine map (bilinear, held at the ends) of the source body's
  own speed ``factor * w_body`` and the throttle signal; the generalised torque is
  ``factor * T``;
- ground damping ``-c w`` on each body.

Every law is written with its ``min``/``where`` as printed and integrated straight through
its kinks by ``solve_ivp`` (DOP853 or Radau at tight tolerances); the integration is only
split at the known kinks in TIME (signal breakpoints, cushion contact and full clamp, the end
of the release), where a restart costs nothing. Exact stick-slip (``model = "stick-slip"``)
and hysteresis washers (``hysteresis > 0``) cannot be represented by a smooth law: this
class refuses them; the event-driven reference of the tests
(``tests/_stick_slip_reference.py``) handles them. The constitutive laws below (signals,
normal forces, linings, spring curves, engine maps) are public so that reference can use
them too.
"""

from __future__ import annotations

import bisect
import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.integrate import solve_ivp
from scipy.interpolate import PchipInterpolator

N_ENERGY = 4  # clutch, hysteresis, damping, source work
ENERGY_NAMES = ("clutch", "hysteresis", "damping", "source_work")


class Pchip:
    """scipy's PchipInterpolator, evaluated by hand from its own piecewise cubics (a scalar
    call of the scipy object costs ~25 us, most of an rhs evaluation); extrapolates its end
    cubics as scipy does."""

    def __init__(self, x: Sequence[float] | np.ndarray, y: Sequence[float] | np.ndarray):
        self.curve = PchipInterpolator(np.asarray(x, dtype=float), np.asarray(y, dtype=float))
        self._x = [float(v) for v in self.curve.x]
        self._c = [[float(v) for v in col] for col in self.curve.c.T]  # per interval, c3..c0

    def __call__(self, v: float) -> float:
        x = self._x
        i = min(max(bisect.bisect_right(x, v) - 1, 0), len(x) - 2)
        d = v - x[i]
        c3, c2, c1, c0 = self._c[i]
        return ((c3 * d + c2) * d + c1) * d + c0

    def derivative_at(self, v: float) -> float:
        return float(self.curve.derivative()(v))

    def solve(self, y: float) -> np.ndarray:
        return np.asarray(self.curve.solve(y, extrapolate=False))


# ---- signals --------------------------------------------------------------------------
class Signal:
    """A sum of signal terms (constant, step, ramp, sine, table), each 0 before it starts."""

    def __init__(self, terms: Sequence[Mapping[str, Any]]):
        self.terms = [dict(t) for t in terms]
        for term in self.terms:
            if term.get("kind") not in ("constant", "step", "ramp", "sine", "table"):
                raise ValueError(f"unknown signal term {term!r}")
            if term["kind"] == "table":
                term["_t"] = np.asarray(term["time"], dtype=float)
                term["_v"] = np.asarray(term["value"], dtype=float)

    def __call__(self, t: float) -> float:
        s = 0.0
        for term in self.terms:
            k = term["kind"]
            if k == "constant":
                s += float(term["value"])
            elif k == "step":
                if t >= term["time"]:
                    s += float(term["height"])
            elif k == "ramp":
                t0, t1, h = float(term["start"]), float(term["end"]), float(term["height"])
                if t >= t1:
                    s += h
                elif t > t0:
                    s += h * (t - t0) / (t1 - t0)
            elif k == "sine":
                t0 = float(term.get("start", 0.0))
                if t >= t0:
                    s += float(term["amplitude"]) * math.sin(
                        2.0 * math.pi * float(term["frequency"]) * (t - t0)
                        + float(term.get("phase", 0.0)))
            else:  # table: linear between points, held beyond
                s += float(np.interp(t, term["_t"], term["_v"]))
        return s

    def breakpoints(self) -> list[float]:
        """Times where the signal (or its slope) jumps [s]."""
        out: list[float] = []
        for term in self.terms:
            k = term["kind"]
            if k == "step":
                out.append(float(term["time"]))
            elif k == "ramp":
                out += [float(term["start"]), float(term["end"])]
            elif k == "sine":
                out.append(float(term.get("start", 0.0)))
            elif k == "table":
                out += [float(x) for x in term["_t"]]
        return out


# ---- friction lining -------------------------------------------------------------------
class Lining:
    """mu(v), v >= 0 [m/s]: ascending polynomial coefficients, or a PCHIP table continued
    linearly with its end slopes."""

    def __init__(self, d: Mapping[str, Any]):
        self.name = str(d.get("name", ""))
        if "coefficients" in d:
            self.coefficients = [float(c) for c in d["coefficients"]]
            self._table: Pchip | None = None
        else:
            v = np.asarray(d["speed"], dtype=float)
            mu = np.asarray(d["mu"], dtype=float)
            self._table = Pchip(v, mu)
            self._v0, self._v1 = float(v[0]), float(v[-1])
            self._mu0, self._mu1 = float(mu[0]), float(mu[-1])
            self._d0 = self._table.derivative_at(self._v0)
            self._d1 = self._table.derivative_at(self._v1)
            self.coefficients = []

    def mu(self, v: float) -> float:
        if self._table is None:
            s = 0.0
            for c in reversed(self.coefficients):  # Horner, ascending coefficients
                s = s * v + c
            return s
        if v < self._v0:
            return self._mu0 + self._d0 * (v - self._v0)
        if v > self._v1:
            return self._mu1 + self._d1 * (v - self._v1)
        return self._table(v)


# ---- normal force ----------------------------------------------------------------------
class NormalForce:
    """F_n(t) [N] of one clutch: the cushion curve with its release profile, or a signal."""

    def __init__(self, d: Mapping[str, Any]):
        self.kind = d["kind"]
        if self.kind == "signal":
            self.signal: Signal | None = Signal(d["terms"])
            return
        if self.kind != "cushion":
            raise ValueError(f"unknown normal force kind {self.kind!r}")
        self.signal = None
        self.F_max = float(d["max_clamp_load"])
        self.plate_travel = float(d["plate_travel"])
        self.cushion_travel = float(d["cushion_travel"])
        self.release_time = float(d["release_time"])
        self._g = Pchip(*np.array(d["cushion"], dtype=float).T)
        self._h = Pchip(*np.array(d["release"], dtype=float).T)

    def _travel_fraction(self, t: float) -> float:
        tau = t / self.release_time
        if tau >= 1.0:
            return 1.0  # pedal fully released
        if tau <= 0.0:
            return self._h(0.0)
        return self._h(tau)

    def _fraction_time(self, target: float) -> float:
        """First t in [0, release_time] where the travel fraction reaches ``target``."""
        if self._travel_fraction(0.0) >= target:
            return 0.0
        roots = self._h.solve(target)
        roots = roots[np.isfinite(roots) & (roots >= 0.0) & (roots <= 1.0)]
        return float(roots.min()) * self.release_time if roots.size else self.release_time

    def __call__(self, t: float) -> float:
        if self.signal is not None:
            return self.signal(t)
        u = (self.plate_travel * self._travel_fraction(t)
             - (self.plate_travel - self.cushion_travel)) / self.cushion_travel
        if u <= 0.0:
            return 0.0
        if u >= 1.0:
            return self.F_max
        return self.F_max * self._g(u)

    def breakpoints(self) -> list[float]:
        if self.signal is not None:
            return self.signal.breakpoints()
        contact = self._fraction_time(1.0 - self.cushion_travel / self.plate_travel)
        return [contact, self._fraction_time(1.0), self.release_time]

    def contact_time(self, t0: float, t1: float) -> float:
        """First t >= t0 with F_n(t) > 0 (NaN if none before t1)."""
        if self(t0) > 0.0:
            return t0
        if self.signal is None:
            tc = self.breakpoints()[0]
            return tc if t0 <= tc <= t1 else float("nan")
        grid = np.union1d(np.linspace(t0, t1, 20001),
                          [b for b in self.breakpoints() if t0 <= b <= t1])
        prev = t0
        for tt in grid:
            if self(tt) > 0.0:
                lo, hi = prev, float(tt)
                for _ in range(80):  # bisection to the first positive time
                    mid = 0.5 * (lo + hi)
                    if self(mid) > 0.0:
                        hi = mid
                    else:
                        lo = mid
                return hi
            prev = float(tt)
        return float("nan")


# ---- spring curve ----------------------------------------------------------------------
class SpringCurve:
    """The piecewise-linear spring torque of a compliance [N m] and its energy [J]."""

    def __init__(self, angles: Sequence[float], torques: Sequence[float],
                 stiffness: Sequence[float]):
        self.angles = [float(a) for a in angles]
        self.torques = [float(t) for t in torques]
        self.stiffness = [float(k) for k in stiffness]
        if len(self.stiffness) != len(self.angles) + 1 or len(self.torques) != len(self.angles):
            raise ValueError("a spring needs one stiffness per stage and a torque per break")
        if abs(self.torque(0.0)) > 1e-9 * (1.0 + max(map(abs, self.torques), default=0.0)):
            raise ValueError(f"spring torque at zero twist is {self.torque(0.0)}, must be 0")
        # energy at each node (the breaks and 0), integrating the linear pieces exactly
        nodes = sorted(set(self.angles) | {0.0})
        self._nodes = nodes
        self._node_torque = [self.torque(x) for x in nodes]
        e = [0.0] * len(nodes)
        i0 = nodes.index(0.0)
        for i in range(i0 + 1, len(nodes)):
            e[i] = e[i - 1] + 0.5 * (self._node_torque[i] + self._node_torque[i - 1]) * (
                nodes[i] - nodes[i - 1])
        for i in range(i0 - 1, -1, -1):
            e[i] = e[i + 1] - 0.5 * (self._node_torque[i] + self._node_torque[i + 1]) * (
                nodes[i + 1] - nodes[i])
        self._node_energy = e

    def stage(self, x: float) -> int:
        return bisect.bisect_left(self.angles, x)  # stage i holds angles[i-1] < x <= angles[i]

    def torque(self, x: float) -> float:
        if not self.angles:
            return self.stiffness[0] * x
        i = bisect.bisect_left(self.angles, x)
        if i == 0:  # below the first break: its torque continued with the first stage
            return self.torques[0] + self.stiffness[0] * (x - self.angles[0])
        return self.torques[i - 1] + self.stiffness[i] * (x - self.angles[i - 1])

    def energy(self, x: float) -> float:
        """Integral of the torque from 0 to x [J]."""
        nodes = self._nodes
        j = bisect.bisect_right(nodes, x) - 1
        j = max(j, 0)
        xn = nodes[j]
        k = self.stiffness[self.stage(x)]
        return self._node_energy[j] + self._node_torque[j] * (x - xn) + 0.5 * k * (x - xn) ** 2


# ---- torque sources --------------------------------------------------------------------
class TorqueSource:
    """T(t, w) [N m] of one source on its (original) body; w is that body's own speed."""

    def __init__(self, d: Mapping[str, Any]):
        self.body = int(d["body"])
        self.factor = float(d.get("factor", 1.0))
        tq = d["torque"]
        self.kind = tq["kind"]
        if self.kind == "signal":
            self.signal: Signal = Signal(tq["terms"])
        elif self.kind == "map":
            self.speed = np.asarray(tq["speed"], dtype=float)
            self.throttle = np.asarray(tq["throttle"], dtype=float)
            self.table = np.asarray(tq["torque"], dtype=float)
            if self.table.shape != (self.speed.size, self.throttle.size):
                raise ValueError("an engine map needs len(speed) rows x len(throttle) columns")
            self.signal = Signal(tq["throttle_signal"])
        else:
            raise ValueError(f"unknown torque source kind {self.kind!r}")

    @staticmethod
    def _cell(x: float, grid: np.ndarray) -> tuple[int, float]:
        if grid.size == 1:
            return 0, 0.0
        x = min(max(x, float(grid[0])), float(grid[-1]))  # held at the ends
        i = min(int(np.searchsorted(grid, x, side="right")) - 1, grid.size - 2)
        return i, (x - float(grid[i])) / float(grid[i + 1] - grid[i])

    def torque(self, t: float, w_body: float) -> float:
        if self.kind == "signal":
            return self.signal(t)
        thr = self.signal(t)
        i, fx = self._cell(w_body, self.speed)
        j, fy = self._cell(thr, self.throttle)
        T = self.table
        i1 = min(i + 1, T.shape[0] - 1)
        j1 = min(j + 1, T.shape[1] - 1)
        return float((1 - fx) * (1 - fy) * T[i, j] + fx * (1 - fy) * T[i1, j]
                     + (1 - fx) * fy * T[i, j1] + fx * fy * T[i1, j1])

    def breakpoints(self) -> list[float]:
        return self.signal.breakpoints()


# ---- the laws of a whole driveline ----------------------------------------------------
@dataclass
class ClutchLaw:
    name: str
    a: int
    b: int
    n: float
    scale: float
    lining: Lining
    R: float
    faces: float
    model: str
    band: float
    peak: float
    cap: float
    normal: NormalForce

    def kinetic(self, v: float, fn: float) -> float:
        """|T| of a slipping clutch at true slip speed |v| [rad/s] (0 when free)."""
        if fn <= 0.0:
            return 0.0
        return min(self.cap, self.faces * self.R * self.lining.mu(self.R * abs(v)) * fn)

    def static_capacity(self, fn: float) -> float:
        """min(M, z R p mu(0) Fn): the largest torque a stuck clutch holds (0 when free)."""
        if fn <= 0.0:
            return 0.0
        return min(self.cap, self.faces * self.R * self.peak * self.lining.mu(0.0) * fn)

    def karnopp(self, v: float, fn: float) -> float:
        """True friction torque of the Karnopp law at true slip v [N m]."""
        if fn <= 0.0:
            return 0.0
        if abs(v) >= self.band:
            return math.copysign(self.kinetic(v, fn), v)
        mu_edge = self.lining.mu(self.R * self.band) + (self.peak - 1.0) * self.lining.mu(0.0)
        edge = min(self.cap, self.faces * self.R * mu_edge * fn)
        return edge * v / self.band


class DrivelineLaws:
    """The spec dict turned into constitutive laws and incidence matrices (no integration)."""

    def __init__(self, spec: Mapping[str, Any]):
        self.spec = spec
        bodies = spec["bodies"]
        self.n = len(bodies)
        self.body_names = [str(b["name"]) for b in bodies]
        self.J = np.array([float(b["inertia"]) for b in bodies])
        self.c_ground = np.array([float(b.get("ground_damping", 0.0)) for b in bodies])
        self.w_init = np.array([float(b.get("initial_speed", 0.0)) for b in bodies])
        comps = spec.get("compliances", [])
        self.comp_names = [str(c["name"]) for c in comps]
        self.ca = np.array([int(c["first"]) for c in comps], dtype=int)
        self.cb = np.array([int(c["second"]) for c in comps], dtype=int)
        self.cn = np.array([float(c.get("ratio", 1.0)) for c in comps])
        self.cdamp = np.array([float(c.get("damping", 0.0)) for c in comps])
        self.hyst = np.array([float(c.get("hysteresis", 0.0)) for c in comps])
        self.twist0 = np.array([float(c.get("initial_twist", 0.0)) for c in comps])
        self.springs = [SpringCurve(c.get("angles", []), c.get("torques", []), c["stiffness"])
                        for c in comps]
        self.clutches: list[ClutchLaw] = []
        for c in spec.get("clutches", []):
            cap = c.get("torque_cap", math.inf)
            self.clutches.append(ClutchLaw(
                name=str(c["name"]), a=int(c["first"]), b=int(c["second"]),
                n=float(c.get("ratio", 1.0)), scale=float(c.get("scale", 1.0)),
                lining=Lining(c["lining"]), R=float(c["radius"]), faces=float(c["faces"]),
                model=str(c.get("model", "karnopp")), band=float(c["band_speed"]),
                peak=float(c.get("static_peak", 1.0)),
                cap=math.inf if cap is None else float(cap), normal=NormalForce(c["normal_force"])))
        self.clutch_names = [c.name for c in self.clutches]
        self.sources = [TorqueSource(s) for s in spec.get("sources", [])]
        # incidence: body torque = B @ element torque (-1 on first, +n on second)
        self.Bc = self._incidence(self.ca, self.cb, self.cn)
        self.Bk = self._incidence(np.array([c.a for c in self.clutches], dtype=int),
                                  np.array([c.b for c in self.clutches], dtype=int),
                                  np.array([c.n for c in self.clutches]))
        self.ka = [c.a for c in self.clutches]
        self.kb = [c.b for c in self.clutches]
        self.kn = [c.n for c in self.clutches]
        self.ks = [c.scale for c in self.clutches]

    def _incidence(self, a: np.ndarray, b: np.ndarray, n: np.ndarray) -> np.ndarray:
        B = np.zeros((self.n, a.size))
        for e in range(a.size):
            B[a[e], e] -= 1.0
            B[b[e], e] += n[e]
        return B

    # element kinematics
    def twists(self, th: np.ndarray) -> np.ndarray:
        return th[self.ca] - self.cn * th[self.cb] + self.twist0

    def comp_slips(self, w: np.ndarray) -> np.ndarray:
        return w[self.ca] - self.cn * w[self.cb]

    def clutch_slips(self, w: np.ndarray) -> np.ndarray:
        """Reduced slips w_a - n w_b of the clutches (true slip = scale x this)."""
        return np.array([w[a] - n * w[b] for a, n, b in zip(self.ka, self.kn, self.kb,
                                                             strict=True)])

    def spring_torques(self, th: np.ndarray) -> np.ndarray:
        x = self.twists(th)
        return np.array([s.torque(float(xi)) for s, xi in zip(self.springs, x, strict=True)])

    def spring_energy(self, th: np.ndarray) -> float:
        x = self.twists(th)
        return float(sum(s.energy(float(xi)) for s, xi in zip(self.springs, x, strict=True)))

    def normal_forces(self, t: float) -> list[float]:
        return [c.normal(t) for c in self.clutches]

    def source_torques(self, t: float, w: np.ndarray) -> np.ndarray:
        """Generalised source torques on the reduced bodies [N m]."""
        tau = np.zeros(self.n)
        for s in self.sources:
            tau[s.body] += s.factor * s.torque(t, s.factor * float(w[s.body]))
        return tau

    def breakpoints(self) -> list[float]:
        out: list[float] = []
        for c in self.clutches:
            out += c.normal.breakpoints()
        for s in self.sources:
            out += s.breakpoints()
        return out

    def passive_torques(self, t: float, w: np.ndarray, th: np.ndarray
                        ) -> tuple[np.ndarray, np.ndarray, float, float]:
        """(body torques of springs, dampers, ground dampers and sources; compliance
        torques (spring + damper); viscous power; source power)."""
        slip = self.comp_slips(w)
        Tc = self.spring_torques(th) + self.cdamp * slip
        src = self.source_torques(t, w)
        tau = self.Bc @ Tc - self.c_ground * w + src
        p_visc = float(np.dot(self.cdamp, slip * slip) + np.dot(self.c_ground, w * w))
        return tau, Tc, p_visc, float(np.dot(src, w))

    def kinetic_energy(self, w: np.ndarray) -> np.ndarray:
        return 0.5 * np.tensordot(self.J, np.asarray(w) ** 2, axes=(0, 0))

    def momentum_weights(self) -> np.ndarray | None:
        """Weights m with m_a = n m_b for every element (sum m_k J_k w_k is then conserved
        without external torques); None when the drivelines' loops make them inconsistent."""
        edges = [(int(a), int(b), float(n)) for a, b, n in zip(self.ca, self.cb, self.cn,
                                                                strict=True)]
        edges += [(c.a, c.b, c.n) for c in self.clutches]
        m = [math.nan] * self.n
        m[0] = 1.0
        changed = True
        while changed:
            changed = False
            for a, b, n in edges:
                if math.isnan(m[a]) and not math.isnan(m[b]):
                    m[a], changed = n * m[b], True
                elif math.isnan(m[b]) and not math.isnan(m[a]):
                    m[b], changed = m[a] / n, True
        if any(math.isnan(x) for x in m):
            return None
        for a, b, n in edges:
            if abs(m[a] - n * m[b]) > 1e-12 * abs(m[a]):
                return None
        return np.array(m)


# ---- the smooth (Karnopp) reference --------------------------------------------------
@dataclass
class DrivelineSolution:
    """Output of :meth:`DrivelineReference.integrate` on the requested grid (SI units).

    ``speeds``/``angles`` (n_bodies, m); ``twists``, ``element_torques`` (spring + damper)
    (n_compliances, m); ``friction_torques``, ``slips`` (TRUE torque and slip: reduced /
    scale and scale x reduced), ``normal_forces`` (n_clutches, m); ``energy`` maps
    "clutch", "hysteresis", "damping", "source_work" to (m,) arrays [J]; ``lockup_times`` /
    ``contact_times`` one per clutch [s] (NaN when none).
    """

    t: np.ndarray
    speeds: np.ndarray
    angles: np.ndarray
    twists: np.ndarray
    element_torques: np.ndarray
    friction_torques: np.ndarray
    slips: np.ndarray
    normal_forces: np.ndarray
    energy: dict[str, np.ndarray]
    lockup_times: list[float]
    contact_times: list[float]
    success: bool
    message: str
    nfev: int
    elapsed: float
    laws: DrivelineLaws = field(repr=False)

    def speed(self, body: str) -> np.ndarray:
        return self.speeds[self.laws.body_names.index(body)]

    def kinetic_energy(self) -> np.ndarray:
        return self.laws.kinetic_energy(self.speeds)

    def spring_energy(self) -> np.ndarray:
        return np.array([self.laws.spring_energy(self.angles[:, i]) for i in range(self.t.size)])

    def dissipated(self) -> np.ndarray:
        return self.energy["clutch"] + self.energy["hysteresis"] + self.energy["damping"]

    def energy_residual(self) -> np.ndarray:
        """E_kin + E_spring + dissipated - source work - (E_kin + E_spring)(t_0) [J]."""
        total = self.kinetic_energy() + self.spring_energy() + self.dissipated() \
            - self.energy["source_work"]
        return total - total[0]


def output_quantities(laws: DrivelineLaws, t: np.ndarray, w: np.ndarray, th: np.ndarray,
                      friction: Callable[[int, float, float, np.ndarray], float]
                      ) -> tuple[np.ndarray, ...]:
    """(twists, element torques, friction torques, slips, normal forces) on the grid.
    ``friction(clutch, t, fn, w)`` returns the TRUE friction torque of a clutch."""
    m = t.size
    nk = len(laws.clutches)
    tw = np.empty((len(laws.springs), m))
    Te = np.empty_like(tw)
    Tf = np.empty((nk, m))
    sl = np.empty((nk, m))
    fn = np.empty((nk, m))
    for i in range(m):
        tw[:, i] = laws.twists(th[:, i])
        Te[:, i] = laws.spring_torques(th[:, i]) + laws.cdamp * laws.comp_slips(w[:, i])
        f = laws.normal_forces(float(t[i]))
        s = laws.clutch_slips(w[:, i])
        for k in range(nk):
            fn[k, i] = f[k]
            sl[k, i] = laws.ks[k] * s[k]
            Tf[k, i] = friction(k, float(t[i]), f[k], w[:, i])
    return tw, Te, Tf, sl, fn


class DrivelineReference:
    """The generic driveline written directly in absolute angles (see the module docstring).

    ``rhs(t, y)`` is dy/dt of ``y = [w (n), th (n), E_clutch, E_hyst, E_damp, W_src]``;
    ``integrate(t_out, ...)`` samples one run on ``t_out``.
    """

    def __init__(self, spec: Mapping[str, Any]):
        self.laws = DrivelineLaws(spec)
        for c in self.laws.clutches:
            if c.model != "karnopp":
                raise ValueError(f"clutch {c.name!r}: model {c.model!r} is exact stick-slip; "
                                 "use the event-driven reference (tests/_stick_slip_reference.py)")
        if np.any(self.laws.hyst > 0):
            i = int(np.flatnonzero(self.laws.hyst > 0)[0])
            raise ValueError(f"compliance {self.laws.comp_names[i]!r} has a hysteresis washer "
                             "(exact stick-slip): use the event-driven reference")
        self.n = self.laws.n
        self.n_states = 2 * self.n + N_ENERGY

    def friction(self, k: int, t: float, fn: float, w: np.ndarray) -> float:
        c = self.laws.clutches[k]
        return c.karnopp(c.scale * (float(w[c.a]) - c.n * float(w[c.b])), fn)

    def rhs(self, t: float, y: np.ndarray) -> np.ndarray:
        L, n = self.laws, self.n
        w, th = y[:n], y[n:2 * n]
        tau, _, p_visc, p_src = L.passive_torques(t, w, th)
        p_clutch = 0.0
        if L.clutches:
            Tf = np.empty(len(L.clutches))
            for k, c in enumerate(L.clutches):
                s = float(w[c.a]) - c.n * float(w[c.b])
                Tr = c.scale * c.karnopp(c.scale * s, c.normal(t))  # reduced torque
                Tf[k] = Tr
                p_clutch += Tr * s
            tau = tau + L.Bk @ Tf
        dy = np.empty(self.n_states)
        dy[:n] = tau / L.J
        dy[n:2 * n] = w
        dy[2 * n] = p_clutch
        dy[2 * n + 1] = 0.0
        dy[2 * n + 2] = p_visc
        dy[2 * n + 3] = p_src
        return dy

    def initial_state(self) -> np.ndarray:
        return np.concatenate([self.laws.w_init, np.zeros(self.n + N_ENERGY)])

    def quiet_until(self, t_end: float) -> float:
        """The first time anything but free rigid rotation can happen: every compliance and
        clutch unloaded and kinematically consistent, no ground damping and no source, so the
        state up to the first clutch contact is known exactly (0 otherwise)."""
        L = self.laws
        w = L.w_init
        if L.sources or np.any(L.c_ground > 0) or np.any(L.twist0 != 0):
            return 0.0
        if np.any(L.comp_slips(w) != 0):
            return 0.0
        tc = [c.normal.contact_time(0.0, t_end) for c in L.clutches]
        tc = [x if math.isfinite(x) else t_end for x in tc]
        return min(tc, default=0.0)

    def integrate(self, t_out: Sequence[float] | np.ndarray, *, method: str = "DOP853",
                  rtol: float = 1e-10, atol: float = 1e-12, max_step: float = math.inf,
                  start: str = "contact") -> DrivelineSolution:
        """Integrate from the spec's initial state at t = 0, sampled on ``t_out`` [s].

        ``start="contact"`` starts the solver at the first clutch contact when the state
        before it is free rigid rotation (see :meth:`quiet_until`); ``"zero"`` integrates
        the whole interval.
        """
        L, n = self.laws, self.n
        t_out = np.asarray(t_out, dtype=float)
        if t_out.ndim != 1 or t_out.size < 1 or t_out[0] < 0 or np.any(np.diff(t_out) <= 0):
            raise ValueError("t_out must be a strictly increasing grid starting at t >= 0")
        t_end = float(t_out[-1])
        y0 = self.initial_state()
        t0 = self.quiet_until(t_end) if start == "contact" else 0.0
        if start not in ("contact", "zero"):
            raise ValueError("start must be 'contact' or 'zero'")
        t0 = min(t0, t_end)
        y = y0.copy()
        y[n:2 * n] = y0[:n] * t0
        Y = np.empty((self.n_states, t_out.size))
        for i in np.flatnonzero(t_out <= t0):
            Y[:, i] = y0
            Y[n:2 * n, i] = y0[:n] * t_out[i]
        cuts = sorted({b for b in L.breakpoints() if t0 < b < t_end} | {t0, t_end})
        events = []
        for c in L.clutches:
            def band(t: float, yy: np.ndarray, c: ClutchLaw = c) -> float:
                return abs(c.scale * (yy[c.a] - c.n * yy[c.b])) - c.band
            band.direction = -1.0  # type: ignore[attr-defined]  # solve_ivp reads it
            events.append(band)
        crossings: list[list[float]] = [[] for _ in L.clutches]
        nfev, ok, msg = 0, True, "ok"
        tic = time.perf_counter()
        for ta, tb in zip(cuts[:-1], cuts[1:], strict=True):
            if tb <= ta:
                continue
            sel = np.flatnonzero((t_out > ta) & (t_out <= tb))
            te_ = t_out[sel]
            extra = not (sel.size and te_[-1] == tb)
            if extra:  # the segment's end state is needed to go on
                te_ = np.append(te_, tb)
            sol = solve_ivp(self.rhs, (ta, tb), y, method=method, rtol=rtol, atol=atol,
                            max_step=max_step, t_eval=te_, events=events or None)
            nfev += int(sol.nfev)
            if sol.status != 0:
                ok, msg = False, f"after t = {ta}: {sol.message}"
                got = min(sol.y.shape[1], sel.size)
                Y[:, sel] = np.nan
                Y[:, sel[:got]] = sol.y[:, :got]
                Y[:, t_out > tb] = np.nan
                break
            Y[:, sel] = sol.y[:, : sel.size]
            if sol.t_events is not None:
                for k, tev in enumerate(sol.t_events):
                    crossings[k] += [float(x) for x in tev]
            y = sol.y[:, -1]
        elapsed = time.perf_counter() - tic
        contact = [c.normal.contact_time(0.0, t_end) for c in L.clutches]
        lockup = []
        for k in range(len(L.clutches)):
            after = [x for x in crossings[k] if math.isfinite(contact[k]) and x >= contact[k]]
            lockup.append(after[0] if after else float("nan"))
        w, th = Y[:n], Y[n:2 * n]
        tw, Te, Tf, sl, fn = output_quantities(L, t_out, w, th, self.friction)
        energy = {name: Y[2 * n + i] for i, name in enumerate(ENERGY_NAMES)}
        return DrivelineSolution(t=t_out, speeds=w, angles=th, twists=tw, element_torques=Te,
                                 friction_torques=Tf, slips=sl, normal_forces=fn, energy=energy,
                                 lockup_times=lockup, contact_times=contact, success=ok,
                                 message=msg, nfev=nfev, elapsed=elapsed, laws=L)
