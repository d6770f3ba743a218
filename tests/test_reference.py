"""The native core against the independent reference model (clutchjudder._reference).

The reference writes MODEL.md 6 directly in absolute angles with SciPy's solve_ivp and
steps straight through every kink; it shares no code with the C++ core. Here it is
integrated ~6 orders tighter than the native run (DOP853, rtol 1e-12: it agreed with
Radau at rtol 1e-12 to 6e-9 rad/s and with itself at rtol 1e-13 to 2e-8 rad/s, i.e.
2e-10 of the largest speed), so the difference is the native error.

Error bounds are in units of the requested rtol. The global error of an undamped
oscillator grows with the number of cycles, and the 449 Hz hub-gearbox mode runs ~350
cycles between contact and t_end, so the global/local ratio is large: at rtol 1e-6,
atol 1e-10 the measured max|speed error| / (rtol max|speed|) was, for the default method
(Verner 8(7) while slipping, IMEX ARK5(4) in the band), 6.8 (A), 6.5 (B), 28 (A as-printed),
7.4 (A damped), 57 (B coasting, damped), and the worst twist ratio (the input shaft, i.e.
the 449 Hz mode) 20, 18, 83, 4, 15; for BDF everywhere 342, 569, 1312, 59, 14 and 1005,
1593, 3725, 173, 82. The bounds below leave 3-12x margin over the worst case of each, and
test_error_bounds_catch_wrong_terms shows that each of them still fails on a 2x (or 1 %)
error in any single term of the model.
"""

from __future__ import annotations

import functools
import math

import numpy as np
import pytest

import clutchjudder as cj
from clutchjudder import _core
from clutchjudder._reference import ReferenceModel, reference_simulate
from clutchjudder.simulate import output_times
from clutchjudder.topology import BODIES, COMPLIANCES

DEG = math.pi / 180
DAMPED = {"compliances.tyres.damping": 3.0, "damper.damping": 0.5}
ALL_DAMPED_4STAGE = {  # every viscous term nonzero and a kink at zero twist (4 stages)
    "damper.damping": 0.5, "compliances.input_shaft.damping": 0.2,
    "compliances.propeller_shaft.damping": 0.7, "compliances.half_shafts.damping": 1.1,
    "compliances.tyres.damping": 3.0, "damper.stiffness_coast_1": 1.5 / DEG,
}
NATIVE_RTOL, NATIVE_ATOL = 1e-6, 1e-10  # atol << rtol x smallest twist scale (2e-2 rad)
C_SPEED = 4000.0    # max|dw| <= C_SPEED rtol max|w|            (measured <= 1312, BDF)
C_TWIST = 15000.0   # max|dth_c| <= C_TWIST rtol max|th_c| each   (measured <= 3725, BDF)
DT_LOCK = 3e-6      # |lock-up time error| [s] at rtol 1e-6      (measured <= 5.6e-7, BDF)
# The default method is held to bounds 5-20x tighter, over its measured <= 57, 83 and
# 1.2e-10 s.
TIGHT = {"auto": (200.0, 1000.0, 1e-8), "bdf": (C_SPEED, C_TWIST, DT_LOCK)}
C_ENERGY = 2.0      # energy residuals <= C_ENERGY rtol E_kin(0)  (see the tests)

CASES = {
    "A": lambda: cj.paper_parameters("A"),
    "B": lambda: cj.paper_parameters("B"),
    "A-as-printed": lambda: cj.paper_parameters("A", "as-printed"),
    "A-damped": lambda: cj.paper_parameters("A").replace(**DAMPED),
    # driven side faster than the flywheel: negative slip, coast damper stages, 4 stages
    "B-coast-damped": lambda: cj.paper_parameters("B").replace(
        **{"initial.driven_speed": 150.0, **ALL_DAMPED_4STAGE}),
}


@functools.cache
def reference(case: str):
    p = CASES[case]()
    r = reference_simulate(p, output_times(p.solver.t_end, p.solver.output_rate_hz),
                           method="DOP853", rtol=1e-12, atol=1e-14, energy=True)
    assert r.success, r.message
    return r


def errors(native: cj.Result, ref) -> tuple[float, np.ndarray, float]:
    """(speed error / (rtol max|w|), twist errors / (rtol max|th_c|), lock-up time error)."""
    rtol = native.params.solver.rtol
    assert np.array_equal(native.t, ref.t)
    w = np.array([native.speed[b] for b in BODIES])
    th = np.array([native.twist[c] for c in COMPLIANCES])
    # the native output twists must be the differences of its absolute angles
    ang = np.array([native.angle[b] for b in BODIES])
    assert np.allclose(th, ang[1:-1] - ang[2:], rtol=0, atol=1e-9)
    e_w = np.abs(w - ref.speeds).max() / (rtol * np.abs(ref.speeds).max())
    e_th = np.abs(th - ref.twists).max(axis=1) / (rtol * np.abs(ref.twists).max(axis=1))
    dt = native.lockup_time - ref.lockup_time
    return float(e_w), e_th, float(dt)


def within_bounds(e_w: float, e_th: np.ndarray, dt: float) -> bool:
    return e_w <= C_SPEED and bool(np.all(e_th <= C_TWIST)) and abs(dt) <= DT_LOCK


# ---- trajectories ----------------------------------------------------------------------
@pytest.mark.parametrize("method", list(TIGHT))
@pytest.mark.parametrize("case", list(CASES))
def test_native_matches_reference(case, method):
    ref = reference(case)
    native = cj.simulate(ref.params.replace(**{"solver.method": method}),
                         rtol=NATIVE_RTOL, atol=NATIVE_ATOL)
    e_w, e_th, dt = errors(native, ref)
    c_speed, c_twist, dt_lock = TIGHT[method]
    assert e_w <= c_speed, f"speed error {e_w:.3g} x rtol"
    assert np.all(e_th <= c_twist), f"twist errors {e_th} x rtol"
    # lock-up: native event against the reference's |omega| = omega0 crossing
    assert math.isfinite(ref.lockup_time) and ref.lockup_time > ref.contact_time
    assert abs(dt) <= dt_lock, f"lock-up time off by {dt:.3g} s"
    assert native.contact_time == pytest.approx(ref.contact_time, rel=1e-12)
    # clutch and viscous energies (native quadratures, reference extra states): measured
    # errors <= 2.5e-7 E0 and 3.6e-9 E0 (E0 = 7238 J), bounded by 2 rtol E0 = 1.4e-2 J
    e0 = ref.kinetic_energy()[0]
    assert np.abs(native.energy_dissipated - ref.energy_clutch).max() <= C_ENERGY * NATIVE_RTOL * e0
    assert np.abs(native.energy_damping - ref.energy_damping).max() <= C_ENERGY * NATIVE_RTOL * e0
    if case == "A-damped":
        assert ref.energy_damping[-1] > 1.0  # a factor 2 in it would exceed the bound


MUTATIONS = {  # a 2x (or 1 %) error in one term of the model, injected into the native run
    "friction faces x2": {"clutch.friction_faces": 4.0},
    "mu slope sign": {"lining": cj.FrictionMaterial(
        name="A-flipped", coefficients=(-0.00020, 0.0051, +0.0310, 0.3663))},
    "Karnopp band x2": {"clutch.karnopp_band": 0.2},
    "torque cap +1 %": {"engine.torque_cap": 202.0},
    "clamp load +1 %": {"clutch.max_clamp_load": 6060.0},
    "disc inertia +10 %": {"inertias.disc": 1.1 * cj.paper_parameters().inertias.disc},
    "hub inertia x2": {"inertias.hub": 2 * cj.paper_parameters().inertias.hub},
    "vehicle inertia x2": {"inertias.vehicle": 2 * cj.paper_parameters().inertias.vehicle},
    "damper stage 1 x2": {"damper.stiffness_drive_1": 2 * cj.paper_parameters().damper.stiffness_drive_1},
    "damper stage 2 x2": {"damper.stiffness_drive_2": 2 * cj.paper_parameters().damper.stiffness_drive_2},
    "input shaft x2": {"compliances.input_shaft.stiffness":
                       2 * cj.paper_parameters().compliances.input_shaft.stiffness},
    "propshaft x2": {"compliances.propeller_shaft.stiffness":
                     2 * cj.paper_parameters().compliances.propeller_shaft.stiffness},
    "half-shafts x2": {"compliances.half_shafts.stiffness":
                       2 * cj.paper_parameters().compliances.half_shafts.stiffness},
    "tyres x2": {"compliances.tyres.stiffness": 2 * cj.paper_parameters().compliances.tyres.stiffness},
}


@pytest.mark.parametrize("name", list(MUTATIONS))
def test_error_bounds_catch_wrong_terms(name):
    # the bounds are loose enough for the solver and tight enough for a real bug: a wrong
    # term (here injected as a wrong parameter of the native run) must break them.
    # Measured speed ratios for these were 6.4e3 (band x2, which the lock-up time catches
    # by 2.2e-4 s) to 4e5; a 1 % torque cap still gives 3.4e4.
    ref = reference("A")
    native = cj.simulate(cj.paper_parameters("A").replace(**MUTATIONS[name]),
                         rtol=NATIVE_RTOL, atol=NATIVE_ATOL)
    assert not within_bounds(*errors(native, ref))


def test_convergence_with_rtol():
    # Verner's error against the tight reference falls as rtol falls, roughly in proportion
    # (measured speed errors / rtol 15, 6.8, 2.7 and twist errors / rtol 43, 20, 7.7 for
    # rtol 1e-4, 1e-6, 1e-8, atol = 1e-4 rtol, when it was the default)
    ref = reference("A")
    levels = [1e-4, 1e-6, 1e-8]
    params = ref.params.replace(**{"solver.method": "erk"})
    e_w, e_th = [], []
    for rtol in levels:
        ew, eth, _ = errors(cj.simulate(params, rtol=rtol, atol=1e-4 * rtol), ref)
        assert ew <= C_SPEED and np.all(eth <= C_TWIST), (rtol, ew, eth)
        e_w.append(ew * rtol)
        e_th.append(eth.max() * rtol)
    for e in (e_w, e_th):
        ratios = np.array(e) / np.array(levels)
        assert all(e[i + 1] < e[i] / 10 for i in range(len(e) - 1)), e  # monotone, >= 10x
        assert ratios.max() / ratios.min() < 10, ratios  # error ~ rtol within a factor 10


def test_default_method_is_accurate_whatever_the_tolerance():
    # the exponential integrator carries the linear part exactly and its steps are set by the
    # output rows and the switch checks, not by rtol: measured speed errors 5.2e-10, 5.2e-10,
    # 7.2e-10 and twist errors 6.5e-10, 6.5e-10, 7.1e-10 (x scale) for rtol 1e-4, 1e-6, 1e-8,
    # the reference's own level; Verner's at rtol 1e-4 are 2.5e-4 and 7.0e-4
    ref = reference("A")
    for rtol in (1e-4, 1e-6, 1e-8):
        ew, eth, _ = errors(cj.simulate(ref.params, rtol=rtol, atol=1e-4 * rtol), ref)
        assert ew * rtol <= 1e-8 and eth.max() * rtol <= 1e-8, (rtol, ew * rtol, eth.max() * rtol)


def test_reference_is_method_and_start_independent():
    # the oracle itself over 0.28 s of slip (lining B, t_end 4.5 s), all at rtol 1e-10:
    # DOP853 from t = 0 (through 4.2 s of free rotation and the contact kink) against
    # DOP853 started at the exact contact state (measured 1.5 and 17 x rtol), and the
    # default LSODA against DOP853 (measured 333 and 3337 x rtol: LSODA's global error)
    p = cj.paper_parameters("B")
    t = output_times(4.5, 1000.0)
    tol = dict(rtol=1e-10, atol=1e-12)
    b = reference_simulate(p, t, method="DOP853", start="contact", **tol)
    for method, start, c_w, c_th in [("DOP853", "zero", 20.0, 200.0),
                                     ("LSODA", "contact", C_SPEED, C_TWIST)]:
        a = reference_simulate(p, t, method=method, start=start, **tol)
        assert a.success and b.success
        e_w = np.abs(a.speeds - b.speeds).max() / np.abs(b.speeds).max()
        e_th = np.abs(a.twists - b.twists).max(axis=1) / np.abs(b.twists).max(axis=1)
        assert e_w <= c_w * 1e-10 and np.all(e_th <= c_th * 1e-10), (method, start, e_w, e_th)
        free = t < a.contact_time  # before contact the flywheel runs freely, theta0 = w0 t
        assert np.allclose(a.angles[0, free], p.initial.flywheel_speed * t[free], rtol=1e-12,
                           atol=0)


# ---- right-hand side and Jacobian, mode by mode ----------------------------------------
def twist_matrix() -> np.ndarray:
    """T with y_native = T y_abs: speeds, theta0, theta1, then theta_i - theta_{i+1}."""
    T = np.zeros((14, 14))
    T[:9, :9] = np.eye(9)
    for j in range(5):
        T[9 + j, 8 + j], T[9 + j, 9 + j] = 1.0, -1.0
    return T


T_TWIST = twist_matrix()
T_INV = np.linalg.inv(T_TWIST)
PARAM_SETS = {
    "paper": lambda: cj.paper_parameters("A"),
    "damped": lambda: cj.paper_parameters("A").replace(**DAMPED),
    "all-damped-4stage": lambda: cj.paper_parameters("B").replace(**ALL_DAMPED_4STAGE),
}
# (t [s], slip w0 - w1 [rad/s], expected friction region, expected capped); F_n(4.5) = 718 N
# gives at most 53 N m (uncapped), F_n(4.95) = 5188 N over 360 N m (capped), F_n(3) = 0
FRICTION_STATES = {
    "slip+ uncapped": (4.5, 70.0, 1, False),
    "slip+ capped": (4.95, 70.0, 1, True),
    "slip- uncapped": (4.5, -5.0, -1, False),
    "slip- capped": (4.95, -5.0, -1, True),
    "band uncapped": (4.5, 0.05, 0, False),
    "band capped": (4.95, -0.05, 0, True),
    "before contact": (3.0, 50.0, 1, False),
}
DAMPER_TWISTS = [-3.5 * DEG, -1.0 * DEG, 1.0 * DEG, 5.0 * DEG]


def absolute_state(slip: float, damper_twist: float) -> np.ndarray:
    w1 = 60.0
    w = np.array([w1 + slip, w1, w1 - 1.5, w1 - 0.7, w1 + 0.4, w1 - 0.2, w1 + 0.9])
    th = np.empty(7)
    th[0], th[1] = 400.0, 12.0
    for j, tw in enumerate([damper_twist, 0.011, 0.35, -0.06, 0.045]):
        th[2 + j] = th[1 + j] - tw
    return np.concatenate([w, th])


def central_difference(f, y: np.ndarray) -> np.ndarray:
    J = np.empty((y.size, y.size))
    for j in range(y.size):
        h = 1e-6 * max(1.0, abs(y[j]))
        e = np.zeros(y.size)
        e[j] = h
        J[:, j] = (f(y + e) - f(y - e)) / (2 * h)
    return J


@pytest.mark.parametrize("friction", list(FRICTION_STATES))
@pytest.mark.parametrize("pset", list(PARAM_SETS))
def test_rhs_and_jacobian_against_reference_and_differences(pset, friction):
    p = PARAM_SETS[pset]()
    m, ref = p.to_native(), ReferenceModel(p)
    t, slip, region, capped = FRICTION_STATES[friction]
    angles = p.damper.breakpoints()[0]
    stages = set()
    for twist in DAMPER_TWISTS:
        ya = absolute_state(slip, twist)
        yn = _core.state_from_absolute(ya)
        assert np.allclose(yn, T_TWIST @ ya, rtol=1e-15, atol=0)
        mode = m.mode_at(t, yn)
        stage = int(np.sum(twist > angles))  # index of the stage holding the twist
        assert tuple(mode) == (region, capped, stage), (mode, twist)
        stages.add(stage)

        # rhs: speeds' derivatives equal, angle derivatives mapped to twist derivatives
        f_ref = T_TWIST @ ref.rhs(t, ya)
        f_nat = m.rhs(t, yn, mode)
        np.testing.assert_allclose(f_nat, f_ref, rtol=1e-12, atol=1e-12 * np.abs(f_ref).max())

        # native analytic Jacobian against central differences of the native rhs (the
        # mode held fixed), and against the hand-written reference Jacobian
        J_nat = m.jacobian(t, yn, mode)
        scale = np.abs(J_nat).max()
        fd = central_difference(lambda y, mode=mode: m.rhs(t, y, mode), yn)
        np.testing.assert_allclose(J_nat, fd, rtol=1e-6, atol=1e-9 * scale)
        J_ref = T_TWIST @ ref.jacobian(t, ya) @ T_INV
        np.testing.assert_allclose(J_nat, J_ref, rtol=1e-10, atol=1e-12 * scale)
        # and the reference Jacobian against differences of the reference rhs
        fd_ref = central_difference(lambda y: ref.rhs(t, y), ya)
        J_abs = ref.jacobian(t, ya)
        np.testing.assert_allclose(J_abs, fd_ref, rtol=1e-6, atol=1e-9 * np.abs(J_abs).max())
        # damping enters the Jacobian exactly when it is nonzero
        assert J_nat[6, 6] == pytest.approx(-p.compliances.tyres.damping / p.inertias.vehicle,
                                            rel=1e-14, abs=0)
    assert stages == set(range(len(angles) + 1))  # every damper stage visited


def test_reference_energy_states_jacobian():
    p = cj.paper_parameters("B").replace(**ALL_DAMPED_4STAGE)
    ref = ReferenceModel(p, energy=True)
    for t, slip, _, _ in FRICTION_STATES.values():
        y = np.concatenate([absolute_state(slip, 2 * DEG), [10.0, 1.0]])
        J = ref.jacobian(t, y)
        fd = central_difference(lambda x, t=t: ref.rhs(t, x), y)
        np.testing.assert_allclose(J, fd, rtol=1e-6, atol=1e-9 * np.abs(J).max())
        dy = ref.rhs(t, y)
        w = y[:7]
        assert dy[14] == pytest.approx(ref.friction_torque(w[0] - w[1], ref.clamp_load(t))
                                       * (w[0] - w[1]), rel=1e-14)
        assert dy[14] >= 0 and dy[15] >= 0  # both are dissipations


@pytest.mark.parametrize("variant", ["paper", "curved release", "table lining"])
def test_clamp_load_and_friction_pointwise(variant):
    p = cj.paper_parameters("A")
    if variant == "curved release":
        p = p.replace(**{"engagement.release_profile": ((0, 0), (0.5, 0.7), (0.8, 0.85), (1, 1))})
    if variant == "table lining":
        p = p.replace(lining=cj.FrictionMaterial.from_table(
            [0, 1, 3, 6, 10, 14], [0.40, 0.38, 0.35, 0.34, 0.345, 0.36]))
    m, ref = p.to_native(), ReferenceModel(p)
    assert m.contact_time == pytest.approx(ref.contact_time, rel=1e-12, abs=1e-12)
    ts = np.concatenate([np.linspace(0, 6, 601), ref.contact_time + np.array([1e-9, 1e-6])])
    fn_nat = np.array([m.clamp_load(t)[0] for t in ts])
    fn_ref = np.array([ref.clamp_load(t) for t in ts])
    np.testing.assert_allclose(fn_nat, fn_ref, rtol=1e-12, atol=1e-9)
    assert fn_ref.max() == p.clutch.max_clamp_load and fn_ref[ts < ref.contact_time].max() == 0
    # friction torque against slip across both slip regions, the band and the cap
    for t in (3.0, 4.4, 4.6, 4.8, 5.5):
        fn = ref.clamp_load(t)
        for w in np.concatenate([np.linspace(-30, 30, 121), [-0.1, -0.0999, 0.0999, 0.1, 0.0]]):
            y = _core.state_from_absolute(absolute_state(w, 0.0))
            mode = m.mode_at(t, y)
            torque = m.friction(mode, w, fn)[0]
            assert torque == pytest.approx(ref.friction_torque(w, fn), rel=1e-12, abs=1e-9)
            assert abs(torque) <= p.engine.torque_cap * (1 + 1e-15)


# ---- conservation ----------------------------------------------------------------------
@pytest.mark.parametrize("case", ["A", "A-damped", "B-coast-damped"])
def test_native_conservation(case):
    # angular momentum: no external torque; measured <= 3.5e-14 relative (BDF keeps linear
    # invariants to round-off). Energy: kinetic + spring + clutch + viscous = E_kin(0);
    # measured 2.0e-8 (A), 2.1e-7 (A damped), 2.4e-8 (B coasting, damped) relative at the
    # default rtol 1e-6, atol 1e-8
    p = CASES[case]()
    r = cj.simulate(p)
    L = r.angular_momentum()
    assert np.abs(L - L[0]).max() <= 1e-12 * abs(L[0])
    total = r.kinetic_energy() + r.spring_energy() + r.energy_dissipated + r.energy_damping
    e0 = r.kinetic_energy()[0]
    assert total[0] == pytest.approx(e0, rel=1e-15)
    assert np.abs(total - e0).max() <= C_ENERGY * p.solver.rtol * e0
    assert r.energy_dissipated[-1] > 0.02 * e0  # not vacuous: 2464 J of 7238 J (A), 414 J of
    # 15633 J (coasting)
    if case != "A":
        assert r.energy_damping[-1] > 1.0


def test_reference_conservation():
    # the oracle conserves the same invariants (measured 1.4e-15 and 8.0e-15 relative)
    ref = reference("A-damped")
    L = ref.angular_momentum()
    assert np.abs(L - L[0]).max() <= 1e-10 * abs(L[0])
    total = ref.kinetic_energy() + ref.spring_energy() + ref.energy_clutch + ref.energy_damping
    assert np.abs(total - total[0]).max() <= 1e-10 * total[0]
