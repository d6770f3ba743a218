"""Random drivelines as native spec dicts (issue 12), for the references and the core.

``random_driveline(rng, ...)`` returns one spec dict of the native format
(``/tmp/cj/driveline_spec.md``; already reduced: no rigid gears, every member its own body):
bodies 3-12 joined as a chain or a tree (each element randomly oriented), optionally one
extra compliance closing a loop, 1-3 of the tree elements friction clutches and the rest
compliances of 1-3 piecewise-linear stages with random ratios 0.3-4, optional viscous and
ground damping, optional hysteresis washers, cushion or signal normal forces and optional
constant / ramp / engine-map torque sources.

Invariants the checks rely on:
- the loop compliance's ratio is kinematically consistent (``n = m_a / m_b`` with the rigid
  factors m of the tree, ``m_a = n m_b`` across every element), so a rigid rotation twists no
  spring and ``sum m_k J_k w_k`` is conserved when no source or ground damping acts;
- friction elements (clutches and washers) are tree elements only, so they never form a loop
  (holding torques stay determinate);
- with ``rigid_start`` (the default) every spring starts unloaded and consistent: the initial
  speeds are ``m_k Omega_c``, one random Omega_c per part left when the clutches are cut, so
  only the clutches slip at t = 0;
- spring stiffnesses give two-body frequencies in ``freq_hz``, clutch torques and Karnopp
  bands are moderate so that an explicit reference stays affordable.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

PAPER_CUSHION = [[0.0, 0.0], [0.1, 0.012], [0.2, 0.04], [0.3, 0.085], [0.4, 0.15],
                 [0.5, 0.235], [0.6, 0.34], [0.7, 0.47], [0.8, 0.62], [0.9, 0.795], [1.0, 1.0]]


def _stages(rng: np.random.Generator, k: float, n_stages: int
            ) -> tuple[list[float], list[float], list[float]]:
    """(angles, torques, stiffness) of a continuous curve through 0 with n_stages stages."""
    if n_stages == 1:
        return [], [], [k]
    if n_stages == 2:
        angles = [float(rng.choice([-1.0, 1.0]) * rng.uniform(0.005, 0.05))]
    else:
        angles = [-float(rng.uniform(0.005, 0.05)), float(rng.uniform(0.005, 0.05))]
    stiff = [float(k * rng.uniform(0.5, 3.0)) for _ in range(n_stages)]
    # the stage holding zero twist: number of breaks below 0
    i0 = sum(a < 0 for a in angles)
    torques = [0.0] * len(angles)
    if i0 < len(angles):  # first break above zero
        torques[i0] = stiff[i0] * angles[i0]
        for j in range(i0 + 1, len(angles)):
            torques[j] = torques[j - 1] + stiff[j] * (angles[j] - angles[j - 1])
    if i0 > 0:  # breaks below zero
        torques[i0 - 1] = stiff[i0] * angles[i0 - 1]
        for j in range(i0 - 2, -1, -1):
            torques[j] = torques[j + 1] + stiff[j + 1] * (angles[j] - angles[j + 1])
    return angles, torques, stiff


def _signal_force(rng: np.random.Generator, F: float, t_scale: float) -> dict[str, Any]:
    kind = rng.choice(["ramp", "step", "ramp+sine", "table", "constant"])
    t0 = float(rng.uniform(0.0, 0.2 * t_scale))
    if kind == "constant":
        terms: list[dict[str, Any]] = [{"kind": "constant", "value": F}]
    elif kind == "step":
        terms = [{"kind": "step", "time": t0, "height": F}]
    elif kind == "table":
        tt = sorted(float(x) for x in rng.uniform(0.0, t_scale, 4))
        terms = [{"kind": "table", "time": tt,
                  "value": [0.0, *(float(F * x) for x in sorted(rng.uniform(0.2, 1.0, 3)))]}]
    else:
        t1 = t0 + float(rng.uniform(0.05, 0.5) * t_scale)
        terms = [{"kind": "ramp", "start": t0, "end": t1, "height": F}]
        if kind == "ramp+sine":
            terms.append({"kind": "sine", "amplitude": 0.1 * F,
                          "frequency": float(rng.uniform(5.0, 30.0)),
                          "phase": float(rng.uniform(0, 2 * math.pi)), "start": t1})
    return {"kind": "signal", "terms": terms}


def random_driveline(rng: np.random.Generator | int, *,
                     n_bodies: int | Sequence[int] = (3, 12),
                     topology: str | None = None,
                     loop: bool | None = None,
                     n_clutches: int | Sequence[int] = (1, 3),
                     model: str = "karnopp",
                     stages: Sequence[int] = (1, 3),
                     ratio_range: tuple[float, float] = (0.3, 4.0),
                     inertia_range: tuple[float, float] = (0.01, 1.0),
                     freq_hz: tuple[float, float] = (3.0, 40.0),
                     hysteresis: float = 0.0,
                     damping: float = 0.5,
                     ground_damping: float = 0.0,
                     normal: str = "any",
                     sources: float = 0.3,
                     engine_map: float = 0.2,
                     static_peak: float = 0.3,
                     torque_cap: float = 0.3,
                     scale: float = 0.3,
                     band: tuple[float, float] = (0.2, 1.0),
                     force: tuple[float, float] = (500.0, 3000.0),
                     t_scale: float = 0.5,
                     rigid_start: bool = True) -> dict[str, Any]:
    """One random driveline spec (see the module docstring).

    Ranges are ``(lo, hi)`` inclusive for integers; probabilities are in [0, 1]:
    ``hysteresis`` per compliance, ``damping`` per compliance, ``ground_damping`` per body,
    ``sources`` for having a torque source (``engine_map`` of it being a map), ``static_peak``,
    ``torque_cap`` and ``scale`` per clutch (else 1, inf, 1). ``topology``: "chain", "tree"
    or None (random); ``loop`` None: with probability 0.3. ``model``: "karnopp",
    "stick-slip" or "mixed" (per clutch). ``normal``: "cushion", "signal" or "any".
    ``t_scale`` [s] sets when the normal forces rise (within about its first half).
    """
    rng = np.random.default_rng(rng) if not isinstance(rng, np.random.Generator) else rng

    def pick(r: int | Sequence[int]) -> int:
        if isinstance(r, int):
            return r
        return int(rng.integers(r[0], r[1] + 1))

    n = pick(n_bodies)
    if n < 2:
        raise ValueError("a driveline needs at least two bodies")
    topology = topology or str(rng.choice(["chain", "tree"]))
    if loop is None:
        loop = bool(rng.random() < 0.3)
    J = np.exp(rng.uniform(np.log(inertia_range[0]), np.log(inertia_range[1]), n))
    # tree edges (parent, child) and orientation; ratio on the second side
    edges = []
    for i in range(1, n):
        p = i - 1 if topology == "chain" else int(rng.integers(0, i))
        a, b = (p, i) if rng.random() < 0.5 else (i, p)
        ratio = float(np.exp(rng.uniform(np.log(ratio_range[0]), np.log(ratio_range[1]))))
        if rng.random() < 0.3:
            ratio = 1.0
        edges.append((a, b, ratio))
    nk = min(pick(n_clutches), n - 1)
    clutch_edges = set(int(x) for x in rng.choice(n - 1, size=nk, replace=False))
    # rigid factors: m_a = n m_b across every element
    m = [math.nan] * n
    m[0] = 1.0
    while any(math.isnan(x) for x in m):
        for a, b, r in edges:
            if math.isnan(m[a]) and not math.isnan(m[b]):
                m[a] = r * m[b]
            elif math.isnan(m[b]) and not math.isnan(m[a]):
                m[b] = m[a] / r
    # initial speeds: one Omega per part connected without clutches
    comp = list(range(n))

    def find(x: int) -> int:
        while comp[x] != x:
            x = comp[x]
        return x
    for e, (a, b, _) in enumerate(edges):
        if e not in clutch_edges:
            comp[find(a)] = find(b)
    omega = {r: float(rng.uniform(-50.0, 150.0)) for r in {find(k) for k in range(n)}}
    w0 = [m[k] * omega[find(k)] for k in range(n)]
    if not rigid_start:
        w0 = [w + float(rng.normal(0.0, 5.0)) for w in w0]

    bodies = [{"name": f"b{k}", "inertia": float(J[k]),
               "ground_damping": float(rng.uniform(0.0, 0.02) * J[k]) if rng.random()
               < ground_damping else 0.0, "initial_speed": float(w0[k])} for k in range(n)]
    compliances = []
    clutches = []

    def compliance(name: str, a: int, b: int, r: float, washer: bool) -> dict[str, Any]:
        jeff = 1.0 / (1.0 / J[a] + r * r / J[b])
        k = float(jeff * (2 * math.pi * rng.uniform(*freq_hz)) ** 2)
        angles, torques, stiff = _stages(rng, k, pick(stages))
        c = float(2 * rng.uniform(0.0, 0.05) * math.sqrt(k * jeff)) if rng.random() < damping \
            else 0.0
        H = float(k * 0.01 * rng.uniform(0.05, 0.3)) if washer else 0.0
        return {"name": name, "first": a, "second": b, "ratio": r, "angles": angles,
                "torques": torques, "stiffness": stiff, "damping": c, "hysteresis": H,
                "initial_twist": 0.0}

    for e, (a, b, r) in enumerate(edges):
        if e in clutch_edges:
            if model == "mixed":
                mdl = str(rng.choice(["karnopp", "stick-slip"]))
            else:
                mdl = model
            if rng.random() < 0.7:
                lining: dict[str, Any] = {
                    "name": "poly", "coefficients": [float(rng.uniform(0.3, 0.45)),
                                                     float(rng.uniform(-0.03, 0.02)),
                                                     float(rng.uniform(0.0, 0.002))]}
            else:
                v = [0.0, 2.0, 5.0, 10.0, 20.0]
                mu = list(np.clip(rng.uniform(0.3, 0.45) + np.cumsum(rng.normal(0, 0.01, 5)),
                                  0.15, 0.6))
                lining = {"name": "table", "speed": v, "mu": [float(x) for x in mu]}
            F = float(rng.uniform(*force))
            kind = normal if normal != "any" else str(rng.choice(["cushion", "signal"]))
            if kind == "cushion":
                nf = {"kind": "cushion", "max_clamp_load": F, "plate_travel": 4.5e-3,
                      "cushion_travel": 0.7e-3, "release_time": float(rng.uniform(0.3, 1.0)
                                                                      * t_scale),
                      "cushion": PAPER_CUSHION, "release": [[0.0, 0.0], [1.0, 1.0]]}
            else:
                nf = _signal_force(rng, F, t_scale)
            clutches.append({
                "name": f"c{len(clutches)}", "first": a, "second": b, "ratio": r,
                "scale": float(rng.uniform(0.5, 2.0)) if rng.random() < scale else 1.0,
                "lining": lining, "radius": float(rng.uniform(0.08, 0.15)),
                "faces": int(rng.choice([1, 2, 2, 4])), "model": mdl,
                "band_speed": float(rng.uniform(*band)),
                "static_peak": float(rng.uniform(1.0, 1.3)) if rng.random() < static_peak else 1.0,
                "torque_cap": float(rng.uniform(50.0, 400.0)) if rng.random() < torque_cap
                else math.inf,
                "normal_force": nf})
        else:
            compliances.append(compliance(f"k{len(compliances)}", a, b, r,
                                          bool(rng.random() < hysteresis)))
    if loop and n >= 3:
        tree_pairs = {frozenset((a, b)) for a, b, _ in edges}
        pairs = [(i, j) for i in range(n) for j in range(i + 1, n)
                 if frozenset((i, j)) not in tree_pairs]
        if pairs:
            i, j = pairs[int(rng.integers(len(pairs)))]
            compliances.append(compliance("loop", i, j, m[i] / m[j], False))
    srcs = []
    if rng.random() < sources:
        k = int(rng.integers(n))
        if rng.random() < engine_map:
            torque: dict[str, Any] = {
                "kind": "map", "speed": [0.0, 50.0, 100.0, 200.0], "throttle": [0.0, 0.5, 1.0],
                "torque": [[float(x) for x in row] for row in
                           np.array([[-5.0, 40.0, 80.0], [-8.0, 50.0, 100.0],
                                     [-10.0, 45.0, 90.0], [-15.0, 20.0, 40.0]])
                           * rng.uniform(0.2, 1.0)],
                "throttle_signal": [{"kind": "ramp", "start": 0.0,
                                     "end": float(rng.uniform(0.1, 1.0) * t_scale),
                                     "height": float(rng.uniform(0.2, 1.0))}]}
        elif rng.random() < 0.5:
            torque = {"kind": "signal",
                      "terms": [{"kind": "constant", "value": float(rng.uniform(-50.0, 50.0))}]}
        else:
            torque = {"kind": "signal", "terms": [{"kind": "ramp", "start": 0.0,
                                                   "end": float(rng.uniform(0.2, 1.0) * t_scale),
                                                   "height": float(rng.uniform(-80.0, 80.0))}]}
        srcs.append({"name": "source", "body": k, "factor": 1.0, "torque": torque})
    return {
        "name": f"random-{n}-{topology}{'-loop' if loop else ''}",
        "bodies": bodies,
        "members": [{"name": f"b{k}", "group": k, "factor": 1.0} for k in range(n)],
        "compliances": compliances,
        "clutches": clutches,
        "sources": srcs,
        "outputs": {"judder_compliance": 0 if compliances else -1, "vehicle_body": n - 1,
                    "vehicle_travel_per_radian": 0.01, "speed_body": n - 1},
    }


def rigid_factors(spec: dict[str, Any]) -> np.ndarray:
    """m_k with m_a = n m_b across every element (the weights of the conserved momentum)."""
    n = len(spec["bodies"])
    els = [(e["first"], e["second"], e["ratio"]) for e in
           list(spec["compliances"]) + list(spec["clutches"])]
    m = [math.nan] * n
    m[0] = 1.0
    for _ in range(n):
        for a, b, r in els:
            if math.isnan(m[a]) and not math.isnan(m[b]):
                m[a] = r * m[b]
            elif math.isnan(m[b]) and not math.isnan(m[a]):
                m[b] = m[a] / r
    return np.array(m)


def random_drivelines(count: int, seed: int, **kwargs: Any) -> list[dict[str, Any]]:
    """``count`` specs from one seeded generator (kwargs as :func:`random_driveline`)."""
    rng = np.random.default_rng(seed)
    return [random_driveline(rng, **kwargs) for _ in range(count)]
