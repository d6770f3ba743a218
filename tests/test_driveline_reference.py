"""The driveline references (issue 12) against independent truth.

``clutchjudder._driveline_reference.DrivelineReference`` (Karnopp, absolute angles, straight
through the kinks) and ``tests/_stick_slip_reference.StickSlipReference`` (event-driven exact
stick-slip, locked groups merged) are the oracles the generic core will be held to; here they
are held to what does not depend on them:
- the paper's chain written by hand as a native spec (from ``paper_parameters("B")``) against
  ``_reference.ReferenceModel`` (written from MODEL.md, fixed 7-body code) and against today's
  native core;
- closed forms: one clutch between two bodies (linear slip, lock-up time, dissipated energy),
  two clutches in series (two lock-ups, the second after the first group formed), break-away
  of a locked pair under a ramp torque (holding torque J2/(J1+J2) T(t) = capacity), a spring-mass
  chain with gear ratios (modal solution; with damping, the matrix exponential);
- balances on seeded random drivelines: the momentum sum m_k J_k w_k (m_a = n m_b across every
  element) without external torques, and kinetic + spring + dissipated - source work = initial.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from _random_drivelines import random_drivelines, rigid_factors
from _stick_slip_reference import StickSlipReference
from scipy.linalg import eigh, expm

import clutchjudder as cj
from clutchjudder._driveline_reference import DrivelineReference, SpringCurve
from clutchjudder._reference import reference_simulate
from clutchjudder.simulate import output_times
from clutchjudder.topology import BODIES, COMPLIANCES

T_PAPER = 4.87  # past the lock-up (4.844 s); the stiff band after it is what costs


# ---- the paper's chain as a spec ------------------------------------------------------
def paper_spec(p: cj.ClutchParameters) -> dict:
    """The paper's driveline mapped by hand onto the native spec (7 bodies, 5 compliances,
    one cushion clutch)."""
    J = p.inertias.as_array()
    w0 = p.initial_state()[:7]
    bodies = [{"name": nm, "inertia": float(j), "ground_damping": 0.0, "initial_speed": float(w)}
              for nm, j, w in zip(BODIES, J, w0, strict=True)]
    angles, torques, stiff = p.damper.breakpoints()
    comps = [{"name": "damper", "first": 1, "second": 2, "ratio": 1.0, "angles": list(angles),
              "torques": list(torques), "stiffness": list(stiff), "damping": p.damper.damping,
              "hysteresis": 0.0, "initial_twist": 0.0}]
    c = p.compliances
    for i, s in enumerate([c.input_shaft, c.propeller_shaft, c.half_shafts, c.tyres]):
        comps.append({"name": COMPLIANCES[i + 1], "first": i + 2, "second": i + 3,
                      "ratio": 1.0, "angles": [], "torques": [], "stiffness": [s.stiffness],
                      "damping": s.damping, "hysteresis": 0.0, "initial_twist": 0.0})
    cl, eng = p.clutch, p.engagement
    clutch = {"name": "clutch", "first": 0, "second": 1, "ratio": 1.0, "scale": 1.0,
              "lining": {"name": p.lining.name,
                         "coefficients": [float(x) for x in p.lining.ascending_coefficients()]},
              "radius": cl.mean_radius, "faces": cl.friction_faces, "model": cl.friction_model,
              "band_speed": cl.karnopp_band, "static_peak": 1.0,
              "torque_cap": p.engine.torque_cap,
              "normal_force": {"kind": "cushion", "max_clamp_load": cl.max_clamp_load,
                               "plate_travel": eng.plate_travel,
                               "cushion_travel": cl.cushion_travel,
                               "release_time": eng.release_time,
                               "cushion": [list(x) for x in cl.cushion_curve],
                               "release": [list(x) for x in eng.release_profile]}}
    return {"name": "paper", "bodies": bodies,
            "members": [{"name": nm, "group": i, "factor": 1.0} for i, nm in enumerate(BODIES)],
            "compliances": comps, "clutches": [clutch], "sources": [],
            "outputs": {"judder_compliance": 2, "vehicle_body": 6,
                        "vehicle_travel_per_radian": p.vehicle.travel_per_input_radian,
                        "speed_body": 3}}


@pytest.fixture(scope="module")
def paper_runs():
    p = cj.paper_parameters("B")
    t = output_times(T_PAPER, p.solver.output_rate_hz)
    mine = DrivelineReference(paper_spec(p)).integrate(t, rtol=1e-12, atol=1e-14)
    assert mine.success, mine.message
    return p, t, mine


def test_spring_curve_is_the_paper_damper():
    d = cj.paper_parameters("B").damper
    s = SpringCurve(*d.breakpoints())
    x = np.linspace(-0.2, 0.2, 4001)
    assert np.allclose([s.torque(v) for v in x], d.torque(x), rtol=1e-13, atol=1e-10)
    # the energy is the integral of the torque (trapezoid on a fine grid)
    e = np.array([s.energy(v) for v in x])
    i0 = int(np.argmin(np.abs(x)))
    T = d.torque(x)
    trap = np.concatenate([[0.0], np.cumsum(0.5 * (T[1:] + T[:-1]) * np.diff(x))])
    assert np.allclose(e - e[i0], trap - trap[i0], rtol=0, atol=1e-6 * np.abs(e).max())


def test_paper_chain_against_reference_model(paper_runs):
    p, t, mine = paper_runs
    ref = reference_simulate(p, t, method="DOP853", rtol=1e-12, atol=1e-14, energy=True)
    assert ref.success
    # measured: 1.7e-9 rad/s, 6e-13 s, clutch energy 2473 J to ~1e-7 J
    assert np.abs(mine.speeds - ref.speeds).max() < 1e-7
    assert np.abs(mine.twists - ref.twists).max() < 1e-9
    assert abs(mine.lockup_times[0] - ref.lockup_time) < 1e-9
    assert ref.energy_clutch is not None
    assert np.abs(mine.energy["clutch"] - ref.energy_clutch).max() < 1e-6
    assert abs(mine.contact_times[0] - ref.contact_time) < 1e-12
    assert np.abs(mine.energy_residual()).max() < 1e-8 * mine.kinetic_energy()[0]


def test_paper_chain_against_native_core(paper_runs):
    p, t, mine = paper_runs
    nat = cj.simulate(p)
    idx = np.searchsorted(nat.t, t)
    assert np.array_equal(nat.t[idx], t)
    w = np.array([nat.speed[b] for b in BODIES])[:, idx]
    # measured: 3.4e-8 rad/s and 5.6e-11 s
    assert np.abs(w - mine.speeds).max() < 0.1
    assert abs(nat.metrics["lockup_time_s"] - mine.lockup_times[0]) < 1e-4


# ---- closed forms ---------------------------------------------------------------------
def body(name: str, J: float, w: float, c: float = 0.0) -> dict:
    return {"name": name, "inertia": J, "ground_damping": c, "initial_speed": w}


def const_clutch(a: int, b: int, mu: float, fn: float, model: str, peak: float = 1.0,
                 band: float = 0.1, ratio: float = 1.0, scale: float = 1.0) -> dict:
    return {"name": f"c{a}{b}", "first": a, "second": b, "ratio": ratio, "scale": scale,
            "lining": {"name": "const", "coefficients": [mu]}, "radius": 0.1, "faces": 2,
            "model": model, "band_speed": band, "static_peak": peak, "torque_cap": math.inf,
            "normal_force": {"kind": "signal", "terms": [{"kind": "constant", "value": fn}]}}


def spec_of(bodies, clutches=(), compliances=(), sources=()) -> dict:
    return {"name": "case", "bodies": list(bodies), "compliances": list(compliances),
            "clutches": list(clutches), "sources": list(sources),
            "members": [{"name": b["name"], "group": i, "factor": 1.0}
                        for i, b in enumerate(bodies)]}


@pytest.mark.parametrize("model", ["karnopp", "stick-slip"])
def test_two_bodies_one_clutch(model):
    J1, J2, W = 0.5, 0.1, 100.0
    Tc = 2 * 0.1 * 0.4 * 1000.0  # z R mu Fn
    spec = spec_of([body("a", J1, W), body("b", J2, 0.0)],
                   [const_clutch(0, 1, 0.4, 1000.0, model)])
    rate = Tc * (1 / J1 + 1 / J2)  # d(slip)/dt = -rate while slipping
    t = np.linspace(0.0, 0.5, 501)
    e_lost = 0.5 * J1 * J2 / (J1 + J2) * W**2
    if model == "karnopp":
        r = DrivelineReference(spec).integrate(t)
        t_lock = (W - 0.1) / rate  # |slip| reaches the band
        assert abs(r.lockup_times[0] - t_lock) < 1e-9  # measured 4.7e-11
        assert abs(r.energy["clutch"][-1] - e_lost) < 1e-6 * e_lost  # the band's slip is gone
    else:
        r = StickSlipReference(spec).integrate(t)
        t_lock = W / rate
        (tl,) = r.event_times("clutch:c01", "lock")
        assert abs(tl - t_lock) < 1e-12
        assert abs(r.energy["clutch"][-1] - e_lost) < 1e-9 * e_lost
        assert np.all(r.stuck[0, t > t_lock]) and not np.any(r.stuck[0, t < t_lock])
    slipping = t < t_lock - 1e-3
    assert np.allclose(r.slips[0, slipping], W - rate * t[slipping], rtol=0, atol=1e-9)
    assert np.allclose(r.speeds[0, slipping], W - Tc / J1 * t[slipping], rtol=0, atol=1e-9)
    # dissipated = kinetic energy lost, all the way
    ke = 0.5 * (J1 * r.speeds[0] ** 2 + J2 * r.speeds[1] ** 2)
    assert np.abs(r.energy["clutch"] - (ke[0] - ke)).max() < 1e-9 * e_lost


def test_three_bodies_two_clutches():
    """B (1-2) locks first; then A (0-1) slips against the group {1, 2} until it locks."""
    J0, J1, J2 = 1.0, 0.2, 0.5
    T = 2 * 0.1 * 0.4 * 1000.0
    bodies = [body("a", J0, 100.0), body("b", J1, 50.0), body("c", J2, 0.0)]
    t_b = 50.0 / (T / J2)  # d(slip_B)/dt = (T - T)/J1 - T/J2
    slip_a = 100.0 - 50.0 - T / J0 * t_b  # the middle body's speed stays 50 until then
    t_a = t_b + slip_a / (T / J0 + T / (J1 + J2))
    assert J2 / (J1 + J2) * T < T  # B holds while A slips
    t = np.linspace(0.0, 1.0, 1001)
    ss = StickSlipReference(spec_of(bodies, [const_clutch(0, 1, 0.4, 1000.0, "stick-slip"),
                                             const_clutch(1, 2, 0.4, 1000.0, "stick-slip")])
                            ).integrate(t)
    assert [(k, nm) for _, nm, k in ss.events] == [("lock", "clutch:c12"), ("lock", "clutch:c01")]
    assert abs(ss.event_times("clutch:c12", "lock")[0] - t_b) < 1e-12
    assert abs(ss.event_times("clutch:c01", "lock")[0] - t_a) < 1e-12
    w_end = (J0 * 100.0 + J1 * 50.0) / (J0 + J1 + J2)
    assert np.allclose(ss.speeds[:, -1], w_end, rtol=1e-12)
    # B's friction torque while A slips is the holding torque J2/(J1+J2) T
    mid = (t > t_b + 0.01) & (t < t_a - 0.01)
    assert np.allclose(ss.friction_torques[1, mid], J2 / (J1 + J2) * T, rtol=1e-10)
    kr = DrivelineReference(spec_of(bodies, [const_clutch(0, 1, 0.4, 1000.0, "karnopp"),
                                             const_clutch(1, 2, 0.4, 1000.0, "karnopp")])
                            ).integrate(t)
    assert abs(kr.lockup_times[1] - (50.0 - 0.1) / (T / J2)) < 1e-9
    # A's band crossing: the group {1, 2} is held by B's band, not rigidly (measured 2.6e-4 s)
    t_a_band = t_b + (slip_a - 0.1) / (T / J0 + T / (J1 + J2))
    assert abs(kr.lockup_times[0] - t_a_band) < 2e-3


@pytest.mark.parametrize("peak", [1.0, 1.5])
def test_break_away_under_a_ramp(peak):
    J1, J2, k = 0.5, 0.1, 2000.0  # T(t) = k t on the first body
    cap = peak * 2 * 0.1 * 0.4 * 1000.0
    t_break = cap * (J1 + J2) / (J2 * k)  # J2 / (J1 + J2) T(t) = capacity
    src = {"name": "s", "body": 0, "factor": 1.0, "torque": {"kind": "signal", "terms": [
        {"kind": "ramp", "start": 0.0, "end": 1.0, "height": k}]}}
    bodies = [body("a", J1, 10.0), body("b", J2, 10.0)]
    t = np.linspace(0.0, 0.5, 5001)
    ss = StickSlipReference(spec_of(bodies, [const_clutch(0, 1, 0.4, 1000.0, "stick-slip",
                                                          peak)], sources=[src])).integrate(t)
    assert ss.event_times("clutch:c01", "lock") == [0.0]
    (tb,) = ss.event_times("clutch:c01", "slip")
    assert abs(tb - t_break) < 1e-12
    # before: rigid, holding torque J2/(J1+J2) T; after: the kinetic torque, slip growing
    before, after = t < tb, t > tb + 1e-3
    assert np.allclose(ss.friction_torques[0, before], J2 / (J1 + J2) * k * t[before],
                       rtol=1e-9, atol=1e-9)
    assert np.allclose(ss.friction_torques[0, after], cap / peak, rtol=1e-12)
    assert np.all(ss.slips[0, after] > 0)
    assert np.abs(ss.energy_residual()).max() < 1e-8 * ss.energy["source_work"][-1]
    if peak == 1.0:  # the Karnopp band leaves it in about the same place (measured 2e-4 s)
        kr = DrivelineReference(spec_of(bodies, [const_clutch(0, 1, 0.4, 1000.0, "karnopp")],
                                        sources=[src])).integrate(t)
        out = t[np.abs(kr.slips[0]) > 0.1]
        assert abs(out[0] - t_break) < 2e-3


@pytest.mark.parametrize("damped", [False, True])
def test_spring_mass_chain_modal(damped):
    J = np.array([0.3, 0.05, 0.2, 0.1])
    els = [(0, 1, 2.0, 500.0), (1, 2, 0.5, 300.0), (2, 3, 1.0, 800.0), (0, 3, 1.0, 150.0)]
    cs = [0.4, 0.1, 0.0, 0.3] if damped else [0.0] * 4
    cg = [0.05, 0.0, 0.02, 0.0] if damped else [0.0] * 4
    w0 = np.array([30.0, -10.0, 5.0, 20.0])
    comps = [{"name": f"k{i}", "first": a, "second": b, "ratio": n, "angles": [],
              "torques": [], "stiffness": [k], "damping": c, "hysteresis": 0.0,
              "initial_twist": 0.0} for i, ((a, b, n, k), c) in enumerate(zip(els, cs,
                                                                             strict=True))]
    spec = spec_of([body(f"b{i}", J[i], w0[i], cg[i]) for i in range(4)], compliances=comps)
    K = np.zeros((4, 4))
    C = np.diag(cg)
    for (a, b, n, k), c in zip(els, cs, strict=True):
        v = np.zeros(4)
        v[a], v[b] = 1.0, -n
        K += k * np.outer(v, v)
        C += c * np.outer(v, v)
    t = np.linspace(0.0, 0.3, 121)
    if damped:  # [w, th]' = [[-M^-1 C, -M^-1 K], [I, 0]] [w, th]
        Minv = np.diag(1 / J)
        A = np.block([[-Minv @ C, -Minv @ K], [np.eye(4), np.zeros((4, 4))]])
        X = np.array([expm(A * tt) @ np.concatenate([w0, np.zeros(4)]) for tt in t]).T
        w_ex, th_ex = X[:4], X[4:]
    else:
        lam, phi = eigh(K, np.diag(J))  # phi^T M phi = I
        qd0 = phi.T @ (J * w0)
        om = np.sqrt(np.clip(lam, 0.0, None))
        rigid = om < 1e-6 * om.max()
        q = np.where(rigid[:, None], qd0[:, None] * t,
                     qd0[:, None] * np.sin(np.outer(om, t)) / np.where(rigid, 1.0, om)[:, None])
        qd = np.where(rigid[:, None], qd0[:, None], qd0[:, None] * np.cos(np.outer(om, t)))
        w_ex, th_ex = phi @ qd, phi @ q
    for r in (DrivelineReference(spec).integrate(t, rtol=1e-11, atol=1e-13),
              StickSlipReference(spec).integrate(t, rtol=1e-11, atol=1e-13)):
        assert np.abs(r.speeds - w_ex).max() < 1e-8 * np.abs(w0).max()
        assert np.abs(r.angles - th_ex).max() < 1e-9
        assert np.abs(r.energy_residual()).max() < 1e-9 * r.kinetic_energy()[0]


# ---- balances on random drivelines ----------------------------------------------------
KARNOPP_KW = dict(n_bodies=(3, 6), model="karnopp", band=(0.5, 2.0), force=(200.0, 1000.0),
                  inertia_range=(0.05, 1.0))


def _balances(r, spec, momentum: bool) -> tuple[float, float]:
    ke0 = float(r.kinetic_energy()[0]) + float(r.spring_energy()[0])
    scale = ke0 + float(np.abs(r.energy["source_work"]).max())
    e = float(np.abs(r.energy_residual()).max()) / scale
    if not momentum:
        return e, 0.0
    m = rigid_factors(spec)
    P = (m * r.laws.J) @ r.speeds
    return e, float(np.abs(P - P[0]).max() / np.abs((m * r.laws.J)[:, None] * r.speeds).sum(0).max())


@pytest.mark.parametrize("i", range(3))
def test_random_karnopp_balances(i):
    spec = random_drivelines(3, seed=20240612, sources=0.0, **KARNOPP_KW)[i]
    r = DrivelineReference(spec).integrate(np.linspace(0.0, 0.3, 151), rtol=1e-10, atol=1e-10)
    assert r.success, r.message
    e, p = _balances(r, spec, momentum=True)
    assert e < 1e-8 and p < 1e-12  # measured <= 1e-10 and 3e-15


@pytest.mark.parametrize("i", range(2))
def test_random_karnopp_energy_with_sources(i):
    spec = random_drivelines(2, seed=7, sources=1.0, ground_damping=0.5, **KARNOPP_KW)[i]
    assert spec["sources"]
    r = DrivelineReference(spec).integrate(np.linspace(0.0, 0.3, 151), rtol=1e-10, atol=1e-10)
    assert r.success, r.message
    assert _balances(r, spec, momentum=False)[0] < 1e-8


def test_random_stick_slip_balances():
    """Exact stick-slip clutches (and Karnopp ones) with hysteresis washers."""
    specs = random_drivelines(4, seed=13, n_bodies=(3, 6), model="mixed", hysteresis=0.5,
                              sources=0.0, band=(0.5, 2.0), force=(200.0, 1000.0),
                              inertia_range=(0.05, 1.0))
    n_modes = 0
    for spec in specs:
        r = StickSlipReference(spec).integrate(np.linspace(0.0, 0.4, 201))
        assert not r.inconsistencies
        n_modes += sum(k in ("lock", "slip") for _, _, k in r.events)
        e, p = _balances(r, spec, momentum=True)
        assert e < 1e-8 and p < 1e-12, spec["name"]  # measured <= 3e-9 and 2e-15
        # a stuck element's slip is zero exactly (merged bodies)
        ref = StickSlipReference(spec)
        for j in range(len(ref.fe)):
            s = np.array([ref.slip(j, r.speeds[:, m]) for m in range(r.t.size)])
            assert np.all(np.abs(s[r.stuck[j]]) < 1e-9 * (1 + np.abs(r.speeds).max()))
    assert n_modes >= 4  # the set exercises locks and break-aways (measured 13)
