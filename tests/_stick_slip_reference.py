"""An independent event-driven reference for exact stick-slip with several clutches (issue 12).

Test oracle for the generic core's exact stick-slip, sharing with it nothing but the native
spec dict (and with ``clutchjudder._driveline_reference`` only its constitutive laws: signals,
normal forces, linings, spring curves, engine maps, incidence matrices).

Friction elements
-----------------
Every clutch with ``model = "stick-slip"`` and every compliance with a hysteresis washer
(``hysteresis`` H > 0, a dry-friction element in parallel with its spring) is a FRICTION
ELEMENT e joining a and b with ratio n: reduced slip ``s_e = w_a - n w_b``; a clutch's true
slip is ``scale s_e`` and its reduced torque ``scale x`` the true one. Each is either
SLIPPING in a direction d_e = +-1 (torque ``d_e min(M, z R mu(R|v|) Fn)`` for a clutch, ``d_e H``
for a washer; d_e is fixed for the whole mode, so a slip starting from zero has a definite
direction) or STUCK (``s_e = 0``), holding whatever torque keeps it stuck up to its static
capacity ``min(M, z R p mu(0) Fn)`` (clutch; 0 while Fn <= 0) or H (washer). Karnopp clutches
are continuous laws here, integrated straight through their kinks.

Locked groups by merging (not Lagrange multipliers)
---------------------------------------------------
The stuck elements of a mode join bodies into rigid groups. Each group is MERGED into one
body: walking the stuck elements from the group's first body r, every member k gets a factor
g_k with ``w_k = g_k W`` (``g_a = n g_b`` across a stuck element), the merged inertia is
``J_G = sum g_k^2 J_k`` and the generalised torque ``Q_G = sum g_k tau_k``, tau_k the torque on
body k of every element that is not stuck (springs, dampers, slipping clutches and washers,
Karnopp clutches, sources, ground damping). The integrated state of a mode is
``[W_G, Phi_G (one per group), E_clutch, E_hysteresis, E_damping, W_sources]``, with
``w_k = g_k W_G`` and ``th_k = th_k(mode start) + g_k Phi_G``: a stuck slip is exactly zero by
construction. Stuck elements must form a forest (a loop of friction elements would make the
holding torques indeterminate; it is refused).

Holding torque of a stuck element e = (a, b, n) inside group G: cut e; the members on a's side
form the subtree A. The virtual power of A under the group's motion (the constraint torques
inside A do no virtual work) gives
``T_e = (sum_{k in A} g_k tau_k - W_G' sum_{k in A} g_k^2 J_k) / g_a``,
the (reduced) torque e must carry so that both sides accelerate together; for two bodies with
an external torque T on the first this is ``J_2 / (J_1 + J_2) T``.

Events and their resolution
---------------------------
Each mode is integrated by ``solve_ivp`` (DOP853 by default) with terminal events: a slipping
element's ``d_e s_e`` reaching zero from above, a stuck element's ``|T_e| / scale - capacity``
reaching zero from below. Integration also restarts at every known kink in time (signal
breakpoints, cushion contact), where the mode is resolved again (a capacity that jumps below
the holding torque is no crossing). At an event time t:

1. candidates = the stuck elements + every slipping element whose slip is zero (within
   ``slip_tol``; the one whose event fired, and any other at the same instant) and, for a
   clutch, whose normal force is > 0;
2. the speeds are projected onto the candidates' groups, momentum-conserving: each group
   takes ``W_G = sum g_k J_k w_k / J_G`` (the residual slip of a lock is of the event
   tolerance; the kinetic energy this removes is added to the dissipated energy);
3. the holding torques of all candidates follow from the merged dynamics (above); if some
   ``|T_e| / capacity`` exceeds 1 (by ``cap_tol``; an element whose own break-away event fired
   is released from ``1 - cap_tol``), the one with the largest ratio is released, slipping in
   the direction of its holding torque, and 2-3 are repeated from the original speeds with one
   candidate fewer;
4. the new mode starts; every element released at zero slip is checked to accelerate in its
   direction (a mismatch is recorded in ``inconsistencies``). More than ``max_events`` events,
   or ``max_same_instant`` modes at one instant (chattering), raise RuntimeError.

A free clutch (Fn <= 0, zero capacity) is never a candidate; at zero slip its direction is
set by its relative acceleration (its torque is zero either way).

Returned: the event list ``(time, name, kind)`` with kind "lock" / "slip" (stick-slip
elements, friction elements named ``clutch:<name>`` / ``washer:<compliance>``), "reverse"
(a slip through zero without sticking: its holding torque exceeded the capacity) or "band"
(a Karnopp clutch's |slip| falling below its band, not a mode change), and the states,
element torques, friction torques and energies on the output grid.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.integrate import solve_ivp

from clutchjudder._driveline_reference import (
    ENERGY_NAMES,
    N_ENERGY,
    DrivelineLaws,
    output_quantities,
)


@dataclass
class FrictionElement:
    name: str
    kind: str  # "clutch" or "washer"
    index: int  # clutch or compliance index in the spec
    a: int
    b: int
    n: float
    scale: float


@dataclass
class Mode:
    stuck: frozenset[int]
    direction: dict[int, float]  # slipping elements: +-1
    rep: list[int]  # group of each body
    g: np.ndarray  # factor of each body (w_k = g_k W_group)
    groups: list[list[int]]
    Jg: np.ndarray
    G: np.ndarray  # (n_bodies, n_groups) w = G W
    side: dict[int, np.ndarray]  # stuck element -> boolean mask of the bodies on its a side
    th0: np.ndarray = field(default_factory=lambda: np.zeros(0))  # angles at the mode start


@dataclass
class StickSlipSolution:
    t: np.ndarray
    speeds: np.ndarray
    angles: np.ndarray
    twists: np.ndarray
    element_torques: np.ndarray  # spring + damper + washer
    friction_torques: np.ndarray  # true clutch torques (stuck: the holding torque)
    slips: np.ndarray  # true clutch slips
    normal_forces: np.ndarray
    energy: dict[str, np.ndarray]
    events: list[tuple[float, str, str]]
    stuck: np.ndarray  # (n_friction_elements, m) bool
    inconsistencies: list[tuple[float, str]]
    elapsed: float
    laws: DrivelineLaws = field(repr=False)

    def event_times(self, name: str, kind: str) -> list[float]:
        return [t for t, nm, k in self.events if nm == name and k == kind]

    def kinetic_energy(self) -> np.ndarray:
        return self.laws.kinetic_energy(self.speeds)

    def spring_energy(self) -> np.ndarray:
        return np.array([self.laws.spring_energy(self.angles[:, i]) for i in range(self.t.size)])

    def energy_residual(self) -> np.ndarray:
        total = (self.kinetic_energy() + self.spring_energy() + self.energy["clutch"]
                 + self.energy["hysteresis"] + self.energy["damping"] - self.energy["source_work"])
        return total - total[0]


class StickSlipReference:
    """Event-driven exact stick-slip for a native spec dict (see the module docstring)."""

    def __init__(self, spec: Mapping[str, Any], *, slip_tol: float = 1e-8,
                 cap_tol: float = 1e-9, max_events: int = 5000, max_same_instant: int = 50):
        self.laws = L = DrivelineLaws(spec)
        self.n = L.n
        self.slip_tol, self.cap_tol = slip_tol, cap_tol
        self.max_events, self.max_same_instant = max_events, max_same_instant
        self.fe: list[FrictionElement] = []
        for k, c in enumerate(L.clutches):
            if c.model == "stick-slip":
                self.fe.append(FrictionElement(f"clutch:{c.name}", "clutch", k, c.a, c.b, c.n,
                                               c.scale))
            elif c.model != "karnopp":
                raise ValueError(f"clutch {c.name!r}: unknown model {c.model!r}")
        for i in np.flatnonzero(L.hyst > 0):
            self.fe.append(FrictionElement(f"washer:{L.comp_names[i]}", "washer", int(i),
                                           int(L.ca[i]), int(L.cb[i]), float(L.cn[i]), 1.0))
        self.karnopp = [k for k, c in enumerate(L.clutches) if c.model == "karnopp"]
        self._fe_of_clutch = {f.index: i for i, f in enumerate(self.fe) if f.kind == "clutch"}

    # ---- element laws ------------------------------------------------------------------
    def slip(self, e: int, w: np.ndarray) -> float:
        f = self.fe[e]
        return float(w[f.a]) - f.n * float(w[f.b])

    def capacity(self, e: int, t: float) -> float:
        """Static capacity of friction element e (true torque) [N m]."""
        f = self.fe[e]
        if f.kind == "washer":
            return float(self.laws.hyst[f.index])
        c = self.laws.clutches[f.index]
        return c.static_capacity(c.normal(t))

    def sliding(self, e: int, t: float, w: np.ndarray, d: float) -> float:
        """Reduced torque of slipping element e in direction d."""
        f = self.fe[e]
        if f.kind == "washer":
            return d * float(self.laws.hyst[f.index])
        c = self.laws.clutches[f.index]
        return d * c.scale * c.kinetic(c.scale * self.slip(e, w), c.normal(t))

    def free_torques(self, t: float, w: np.ndarray, th: np.ndarray, mode: Mode
                     ) -> tuple[np.ndarray, np.ndarray, float, float, float, float]:
        """(body torques of every non-stuck element, compliance torques (spring + damper +
        slipping washer), clutch, washer, viscous and source powers)."""
        L = self.laws
        tau, Tc, p_visc, p_src = L.passive_torques(t, w, th)
        p_clutch = p_hyst = 0.0
        for k in self.karnopp:
            c = L.clutches[k]
            s = float(w[c.a]) - c.n * float(w[c.b])
            Tr = c.scale * c.karnopp(c.scale * s, c.normal(t))
            tau[c.a] -= Tr
            tau[c.b] += c.n * Tr
            p_clutch += Tr * s
        for e, d in mode.direction.items():
            f = self.fe[e]
            Tr = self.sliding(e, t, w, d)
            tau[f.a] -= Tr
            tau[f.b] += f.n * Tr
            if f.kind == "washer":
                Tc[f.index] += Tr
                p_hyst += Tr * self.slip(e, w)
            else:
                p_clutch += Tr * self.slip(e, w)
        return tau, Tc, p_clutch, p_hyst, p_visc, p_src

    # ---- modes -------------------------------------------------------------------------
    def make_mode(self, stuck: frozenset[int], direction: dict[int, float]) -> Mode:
        n = self.n
        adj: list[list[tuple[int, int, float, int]]] = [[] for _ in range(n)]
        for e in stuck:
            f = self.fe[e]
            adj[f.a].append((f.b, e, 1.0 / f.n, 0))  # g_b = g_a / n
            adj[f.b].append((f.a, e, f.n, 1))        # g_a = n g_b
        rep = [-1] * n
        g = np.zeros(n)
        groups: list[list[int]] = []
        for r in range(n):
            if rep[r] >= 0:
                continue
            gi = len(groups)
            rep[r], g[r] = gi, 1.0
            members, stack, used = [r], [r], set()
            while stack:
                k = stack.pop()
                for j, e, fac, _ in adj[k]:
                    if e in used:
                        continue
                    used.add(e)
                    if rep[j] >= 0:
                        raise ValueError(f"stuck friction elements form a loop through "
                                         f"{self.fe[e].name!r}: holding torques indeterminate")
                    rep[j], g[j] = gi, g[k] * fac
                    members.append(j)
                    stack.append(j)
            groups.append(members)
        G = np.zeros((n, len(groups)))
        for k in range(n):
            G[k, rep[k]] = g[k]
        Jg = (G * G).T @ self.laws.J
        side: dict[int, np.ndarray] = {}
        for e in stuck:  # the bodies reached from a without crossing e
            f = self.fe[e]
            mask = np.zeros(n, dtype=bool)
            mask[f.a] = True
            stack = [f.a]
            while stack:
                k = stack.pop()
                for j, e2, _, _ in adj[k]:
                    if e2 != e and not mask[j]:
                        mask[j] = True
                        stack.append(j)
            side[e] = mask
        return Mode(stuck=stuck, direction=dict(direction), rep=rep, g=g, groups=groups, Jg=Jg,
                    G=G, side=side)

    def holding(self, mode: Mode, t: float, w: np.ndarray, th: np.ndarray
                ) -> tuple[dict[int, float], np.ndarray]:
        """(true holding torque of each stuck element, body accelerations)."""
        tau = self.free_torques(t, w, th, mode)[0]
        L = self.laws
        dW = (mode.G.T @ tau) / mode.Jg
        acc = mode.G @ dW
        hold = {}
        for e in mode.stuck:
            f = self.fe[e]
            A = mode.side[e]
            gA = mode.g[A]
            grp = mode.rep[f.a]
            T = (float(gA @ tau[A]) - dW[grp] * float((gA * gA) @ L.J[A])) / mode.g[f.a]
            hold[e] = T / f.scale
        return hold, acc

    def project(self, mode: Mode, w: np.ndarray) -> np.ndarray:
        """Momentum-conserving speeds of the mode's groups."""
        W = (mode.G.T @ (self.laws.J * w)) / mode.Jg
        return mode.G @ W

    def resolve(self, t: float, w: np.ndarray, th: np.ndarray, stuck: frozenset[int],
                direction: dict[int, float], fired_slip: set[int], fired_stuck: set[int]
                ) -> tuple[Mode, np.ndarray, list[tuple[str, str]], list[str]]:
        """The consistent mode at t (see the module docstring): (mode, projected speeds,
        [(element name, "lock"/"slip")], [inconsistency notes])."""
        cand = set(stuck)
        for e in range(len(self.fe)):
            if e in cand:
                continue
            f = self.fe[e]
            scale = f.scale
            if abs(scale * self.slip(e, w)) <= self.slip_tol * (1.0 + np.abs(w).max()) or \
                    e in fired_slip:
                if f.kind == "clutch" and self.laws.clutches[f.index].normal(t) <= 0.0:
                    continue
                cand.add(e)
        dirs = {}
        for e in range(len(self.fe)):  # the slipping ones: the sign of a nonzero slip
            if e not in cand:
                s = self.slip(e, w)
                dirs[e] = direction.get(e, 1.0) if abs(self.fe[e].scale * s) <= self.slip_tol * (
                    1.0 + np.abs(w).max()) else (1.0 if s > 0 else -1.0)
        while True:
            mode = self.make_mode(frozenset(cand), dirs)
            wp = self.project(mode, w)
            hold, _ = self.holding(mode, t, wp, th)
            worst, ratio = -1, -math.inf
            for e, T in hold.items():
                cap = self.capacity(e, t)
                r = abs(T) / cap if cap > 0 else (math.inf if T != 0 else 0.0)
                limit = 1.0 - self.cap_tol if e in fired_stuck else 1.0 + self.cap_tol
                if r > limit and r > ratio:
                    worst, ratio = e, r
            if worst < 0:
                break
            cand.discard(worst)
            dirs[worst] = 1.0 if hold[worst] > 0 else -1.0
        changes = []
        for e in sorted(cand - stuck):
            changes.append((self.fe[e].name, "lock"))
        for e in sorted(stuck - cand):
            changes.append((self.fe[e].name, "slip"))
        notes = []
        _, acc = self.holding(mode, t, wp, th)
        for e, d in dirs.items():  # a slip from zero must grow in its direction
            if abs(self.fe[e].scale * self.slip(e, wp)) <= self.slip_tol * (
                    1.0 + np.abs(wp).max()):
                f = self.fe[e]
                rel = acc[f.a] - f.n * acc[f.b]
                if self.capacity(e, t) <= 0.0:  # a free clutch: it goes where it is driven
                    mode.direction[e] = 1.0 if rel >= 0 else -1.0
                    continue
                if e in fired_slip:
                    changes.append((f.name, "reverse"))  # through zero without sticking
                if d * rel < -1e-9 * (1.0 + np.abs(acc).max()):
                    notes.append(f"{f.name} released with direction {d} but accelerates {rel}")
        return mode, wp, changes, notes

    # ---- integration -------------------------------------------------------------------
    def integrate(self, t_out: Sequence[float] | np.ndarray, *, method: str = "DOP853",
                  rtol: float = 1e-11, atol: float = 1e-12) -> StickSlipSolution:
        L, n = self.laws, self.n
        t_out = np.asarray(t_out, dtype=float)
        if t_out.ndim != 1 or t_out.size < 1 or t_out[0] < 0 or np.any(np.diff(t_out) <= 0):
            raise ValueError("t_out must be a strictly increasing grid starting at t >= 0")
        t_end = float(t_out[-1])
        nfe = len(self.fe)
        cuts = sorted({b for b in L.breakpoints() if 0.0 < b < t_end} | {t_end})
        W_out = np.full((n, t_out.size), np.nan)
        TH_out = np.full((n, t_out.size), np.nan)
        E_out = np.full((N_ENERGY, t_out.size), np.nan)
        ST_out = np.zeros((nfe, t_out.size), dtype=bool)
        events: list[tuple[float, str, str]] = []
        notes: list[tuple[float, str]] = []
        w = L.w_init.copy()
        th = np.zeros(n)
        E = np.zeros(N_ENERGY)
        direction = {}
        for e in range(nfe):
            s = self.slip(e, w)
            direction[e] = 1.0 if s >= 0 else -1.0
        t = 0.0
        fired_slip: set[int] = set()
        fired_stuck: set[int] = set()
        stuck: frozenset[int] = frozenset()
        same, last_t, n_events = 0, -1.0, 0
        tic = time.perf_counter()
        while True:
            mode, wp, changes, nts = self.resolve(t, w, th, stuck, direction, fired_slip,
                                                  fired_stuck)
            dke = float(L.kinetic_energy(w) - L.kinetic_energy(wp))
            if dke:  # the projection's loss, dissipated by the locking element(s)
                E[1 if all(self.fe[e].kind == "washer" for e in mode.stuck - stuck) else 0] += dke
            w = wp
            for name, kind in changes:
                events.append((t, name, kind))
            notes += [(t, s) for s in nts]
            stuck, direction = mode.stuck, mode.direction
            if t == last_t:
                same += 1
                if same > self.max_same_instant:
                    raise RuntimeError(f"chattering: {same} modes at t = {t}")
            else:
                same, last_t = 0, t
            if t >= t_end:
                break
            mode.th0 = th.copy()
            i_first = int(np.searchsorted(t_out, t, side="left"))
            if i_first < t_out.size and t_out[i_first] == t:
                W_out[:, i_first], TH_out[:, i_first], E_out[:, i_first] = w, th, E
                ST_out[list(mode.stuck), i_first] = True
            t_seg = next(c for c in cuts if c > t)
            z0 = np.concatenate([(mode.G.T @ (L.J * w)) / mode.Jg, np.zeros(len(mode.groups)),
                                 E])
            ng = len(mode.groups)
            cache: dict[str, Any] = {"key": None}

            def body_state(z: np.ndarray, mode: Mode = mode, ng: int = ng
                           ) -> tuple[np.ndarray, np.ndarray]:
                return mode.G @ z[:ng], mode.th0 + mode.G @ z[ng:2 * ng]

            def rhs(tt: float, z: np.ndarray, mode: Mode = mode, ng: int = ng) -> np.ndarray:
                ww, tth = body_state(z)
                tau, _, p_cl, p_hy, p_vi, p_src = self.free_torques(tt, ww, tth, mode)
                dz = np.empty_like(z)
                dz[:ng] = (mode.G.T @ tau) / mode.Jg
                dz[ng:2 * ng] = z[:ng]
                dz[2 * ng:] = (p_cl, p_hy, p_vi, p_src)
                return dz

            def hold_at(tt: float, z: np.ndarray, mode: Mode = mode,
                        cache: dict[str, Any] = cache) -> dict[int, float]:
                key = (tt, z.tobytes())
                if cache["key"] != key:
                    ww, tth = body_state(z)
                    cache["key"], cache["val"] = key, self.holding(mode, tt, ww, tth)[0]
                return cache["val"]

            evs, ev_meta = [], []
            for e, d in mode.direction.items():
                def ev_slip(tt: float, z: np.ndarray, e: int = e, d: float = d) -> float:
                    return d * self.slip(e, body_state(z)[0])
                ev_slip.terminal = True  # type: ignore[attr-defined]
                ev_slip.direction = -1.0  # type: ignore[attr-defined]
                evs.append(ev_slip)
                ev_meta.append(("slip", e))
            for e in mode.stuck:
                def ev_stuck(tt: float, z: np.ndarray, e: int = e) -> float:
                    return abs(hold_at(tt, z)[e]) - self.capacity(e, tt)
                ev_stuck.terminal = True  # type: ignore[attr-defined]
                ev_stuck.direction = 1.0  # type: ignore[attr-defined]
                evs.append(ev_stuck)
                ev_meta.append(("stuck", e))
            for k in self.karnopp:
                c = L.clutches[k]

                def ev_band(tt: float, z: np.ndarray, c: Any = c) -> float:
                    ww = body_state(z)[0]
                    return abs(c.scale * (ww[c.a] - c.n * ww[c.b])) - c.band
                ev_band.direction = -1.0  # type: ignore[attr-defined]
                evs.append(ev_band)
                ev_meta.append(("band", k))
            sel = np.flatnonzero((t_out > t) & (t_out <= t_seg))
            t_eval = t_out[sel]
            if not (sel.size and t_eval[-1] == t_seg):
                t_eval = np.append(t_eval, t_seg)  # the segment's end state is needed
            sol = solve_ivp(rhs, (t, t_seg), z0, method=method, rtol=rtol, atol=atol,
                            t_eval=t_eval, events=evs or None)
            if sol.status == -1:
                raise RuntimeError(f"integration failed after t = {t}: {sol.message}")
            ys = sol.y if isinstance(sol.y, np.ndarray) and sol.y.ndim == 2 else \
                np.zeros((z0.size, 0))  # an event before the first output point
            got = min(ys.shape[1], sel.size)
            for j in range(got):
                ww, tth = body_state(ys[:, j])
                W_out[:, sel[j]], TH_out[:, sel[j]] = ww, tth
                E_out[:, sel[j]] = ys[2 * ng:, j]
                ST_out[list(mode.stuck), sel[j]] = True
            fired_slip, fired_stuck = set(), set()
            t_events = sol.t_events or []
            y_events = sol.y_events or []
            for (kind, idx), tev in zip(ev_meta, t_events, strict=True):
                if kind == "band":
                    c = L.clutches[idx]
                    events += [(float(x), f"clutch:{c.name}", "band") for x in tev if x > t]
            if sol.status == 1:  # a terminal event: the first of them ends the mode
                hits = [(float(tev[0]), j) for j, ((kind, _), tev) in
                        enumerate(zip(ev_meta, t_events, strict=True))
                        if kind != "band" and tev.size]
                t_new, j0 = min(hits)
                for tj, j in hits:
                    if tj <= t_new:
                        kind, idx = ev_meta[j]
                        (fired_slip if kind == "slip" else fired_stuck).add(idx)
                z_new = y_events[j0][0]
                n_events += 1
                if n_events > self.max_events:
                    raise RuntimeError(f"more than {self.max_events} events")
            else:
                t_new, z_new = t_seg, ys[:, -1]
            w, th = body_state(z_new)
            E = np.array(z_new[2 * ng:], dtype=float)
            t = t_new
        elapsed = time.perf_counter() - tic
        events.sort(key=lambda x: x[0])

        def friction(k: int, tt: float, fn: float, ww: np.ndarray) -> float:
            c = L.clutches[k]
            return c.karnopp(c.scale * (float(ww[c.a]) - c.n * float(ww[c.b])), fn)

        tw, Te, Tf, sl, fn = output_quantities(L, t_out, W_out, TH_out, friction)
        for i in range(t_out.size):  # stick-slip clutches and washers: the mode's torques
            stuck_i = frozenset(int(e) for e in np.flatnonzero(ST_out[:, i]))
            dirs_i = {e: (1.0 if self.slip(e, W_out[:, i]) >= 0 else -1.0)
                      for e in range(nfe) if e not in stuck_i}
            mode_i = self.make_mode(stuck_i, dirs_i)
            hold_i, _ = self.holding(mode_i, float(t_out[i]), W_out[:, i], TH_out[:, i])
            for e, f in enumerate(self.fe):
                Tr = hold_i[e] * f.scale if e in stuck_i else self.sliding(
                    e, float(t_out[i]), W_out[:, i], dirs_i[e])
                if f.kind == "clutch":
                    Tf[f.index, i] = Tr / f.scale
                else:
                    Te[f.index, i] += Tr
        energy = {name: E_out[j] for j, name in enumerate(ENERGY_NAMES)}
        return StickSlipSolution(t=t_out, speeds=W_out, angles=TH_out, twists=tw,
                                 element_torques=Te, friction_torques=Tf, slips=sl,
                                 normal_forces=fn, energy=energy, events=events, stuck=ST_out,
                                 inconsistencies=notes, elapsed=elapsed, laws=L)
