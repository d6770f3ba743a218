"""The native integrators against an exact solution (cpp/runge_kutta.hpp, cpp/engagement.cpp).

Before cushion contact there is no clamp load, so a twisted driven chain swings freely as the
linear, undamped 6-body system J w' = -K_tree theta: its exact solution is a matrix exponential.
Every integrator the core can use must follow it, and its error must fall with rtol.
"""

import math

import numpy as np
import pytest
from scipy.linalg import expm

import clutchjudder as cj
from clutchjudder import _core
from clutchjudder.simulate import SOLVER_METHODS

PAPER = cj.paper_parameters("A")
T_END = 0.5  # [s], well before contact at 4.22 s
TWIST0 = 1e-3  # initial input-shaft twist [rad]: the damper stays within +-0.5 deg, one stage


def free_chain_matrix(p: cj.ClutchParameters) -> np.ndarray:
    """d/dt [w1..w6, th12..th56] for the unloaded chain (first damper stage)."""
    J = np.array([p.inertias.disc, p.inertias.hub, p.inertias.gearbox, p.inertias.differential,
                  p.inertias.wheels, p.inertias.vehicle])
    k = np.array([p.damper.stiffness_drive_1, p.compliances.input_shaft.stiffness,
                  p.compliances.propeller_shaft.stiffness, p.compliances.half_shafts.stiffness,
                  p.compliances.tyres.stiffness])
    A = np.zeros((11, 11))
    for j in range(5):  # spring j joins bodies j and j + 1 of the chain: torque k th
        A[j, 6 + j] -= k[j] / J[j]
        A[j + 1, 6 + j] += k[j] / J[j + 1]
        A[6 + j, j], A[6 + j, j + 1] = 1.0, -1.0
    return A


def run(method: str, rtol: float, t: np.ndarray):
    angles = np.zeros(7)
    angles[3:] = -TWIST0  # gearbox and everything after it turned back: th23 = TWIST0
    y0 = np.concatenate([np.zeros(7), angles])
    raw = _core.run(PAPER.to_native(), y0, t, rtol, 1e-4 * rtol * TWIST0, 10**6, 10**6, 0.0, 5,
                    False, SOLVER_METHODS[method])
    assert raw["flag"] == 0, raw["flag_name"]
    out = raw["output"]
    return out[:, 2:8], out[:, 15:20], raw["stats"]  # speeds w1..w6, twists


def exact(t: np.ndarray):
    A = free_chain_matrix(PAPER)
    x0 = np.zeros(11)
    x0[7] = TWIST0
    # one step's exponential, applied repeatedly, is exact on a uniform grid
    step = expm(A * (t[1] - t[0]))
    x = np.empty((len(t), 11))
    x[0] = x0
    for i in range(1, len(t)):
        x[i] = step @ x[i - 1]
    return x[:, :6], x[:, 6:]


# Error bounds in units of rtol x amplitude. 449 Hz for 0.5 s is ~225 undamped cycles, so
# the global error is many local errors; measured on the output rows (speeds, twists):
# erk 4.4, 18, 53 and BDF 2197, 5244, 11568 for rtol 1e-5, 1e-7, 1e-9.
BOUND = {"erk": 200.0, "bdf": 30000.0}


@pytest.mark.parametrize("method", list(BOUND))
def test_free_chain_follows_the_exact_solution(method):
    t = np.linspace(0.0, T_END, 501)
    w_ex, th_ex = exact(t)
    w_scale, th_scale = np.abs(w_ex).max(), np.abs(th_ex).max()
    errs = []
    for rtol in (1e-5, 1e-7, 1e-9):
        w, th, _ = run(method, rtol, t)
        e_w = np.abs(w - w_ex).max() / w_scale
        e_th = np.abs(th - th_ex).max() / th_scale
        assert e_w <= BOUND[method] * rtol and e_th <= BOUND[method] * rtol, (rtol, e_w, e_th)
        errs.append(max(e_w, e_th))
    assert errs[1] < errs[0] / 20 and errs[2] < errs[1] / 20, errs


def test_output_between_steps_is_as_accurate_as_the_steps():
    # the rows between steps come from the quintic Hermite interpolant; at a stop the
    # state is the step's own. Measured at rtol 1e-7: 1.8e-6 on the rows, 1.7e-7 at t_end
    # (a cubic interpolant gave 5.1e-4 on the rows)
    t = np.linspace(0.0, T_END, 501)
    w_ex, _ = exact(t)
    w, _, _ = run("erk", 1e-7, t)
    e = np.abs(w - w_ex).max(axis=1) / np.abs(w_ex).max()
    assert e.max() <= 30 * e[-1] and e[-1] <= 10 * 1e-7, (e.max(), e[-1])


def free_chain_energy(w: np.ndarray, th: np.ndarray) -> np.ndarray:
    """Kinetic + spring energy of the unloaded chain [J] (first damper stage)."""
    p = PAPER
    J = np.array([p.inertias.disc, p.inertias.hub, p.inertias.gearbox, p.inertias.differential,
                  p.inertias.wheels, p.inertias.vehicle])
    k = np.array([p.damper.stiffness_drive_1, p.compliances.input_shaft.stiffness,
                  p.compliances.propeller_shaft.stiffness, p.compliances.half_shafts.stiffness,
                  p.compliances.tyres.stiffness])
    return 0.5 * (w**2 @ J) + 0.5 * (th**2 @ k)


# measured: erk at rtol 1e-9 within 1e-6; the exact linear phase (auto) 2.5e-13 at rtol 1e-6
@pytest.mark.parametrize(("method", "rtol", "bound"), [("erk", 1e-9, 1e-6), ("auto", 1e-6, 1e-11)])
def test_energy_of_the_free_chain_is_conserved(method, rtol, bound):
    # no clamp load and no damping: kinetic + spring energy is a constant of the motion
    t = np.linspace(0.0, T_END, 2001)
    w, th, _ = run(method, rtol, t)
    energy = free_chain_energy(w, th)
    e0 = 0.5 * PAPER.compliances.input_shaft.stiffness * TWIST0**2
    assert energy[0] == pytest.approx(e0, rel=1e-12)
    assert np.abs(energy - e0).max() <= bound * e0


def test_step_size_is_set_by_the_fastest_mode():
    # the explicit method cannot step further than its stability limit on the 449 Hz mode
    # (|h lambda| <= ~4 on the imaginary axis) whatever the tolerance: the steps at rtol 1e-4
    # are at least one per 1.4 ms, and tightening 100x costs at most ~2x more steps
    t = np.linspace(0.0, T_END, 11)
    omega = 2 * math.pi * max(cj.modes(PAPER).frequencies_hz)
    _, _, loose = run("erk", 1e-4, t)
    _, _, tight = run("erk", 1e-6, t)
    assert loose["steps"] >= T_END * omega / 4.5
    assert tight["steps"] <= 2.5 * loose["steps"]


def test_band_stiffness_by_hand():
    # Eq. 7's coupling s = min(M_e, 2 R mu(R w0) F_max) / w0 on J0 and J1 (MODEL.md 3), and
    # the input shaft on hub and gearbox (Table 3 row 2: 150 N m/deg)
    p = cj.paper_parameters("B")
    m = p.to_native()
    lam = 200.0 / 0.1 * (1 / p.inertias.flywheel + 1 / p.inertias.disc)  # capped at M_e
    assert m.band_eigenvalue == pytest.approx(lam, rel=1e-12)
    k = 150.0 * 180 / math.pi
    assert m.fastest_spring_frequency == pytest.approx(
        math.sqrt(k * (1 / p.inertias.hub + 1 / p.inertias.gearbox)), rel=1e-12)
    assert m.band_is_stiff  # 11.6 > 10
    assert not p.replace(**{"clutch.karnopp_band": 0.2}).to_native().band_is_stiff


@pytest.mark.parametrize("band", [0.1, 0.01, 0.002])
def test_imex_band_agrees_with_bdf_and_does_not_depend_on_the_band_stiffness(band):
    # IMEX (band coupling implicit) against CVODES BDF, a separate implementation, both at
    # rtol 1e-9 (measured: lock-up within 3e-10 s, speeds within 2.4e-4 rad/s, mostly BDF's
    # error on the rows); the IMEX step count stays flat while the band gets 50x stiffer
    # (measured 1,500-1,710 steps at rtol 1e-6), where explicit Verner needs 1,700-43,600
    p = cj.paper_parameters("B").replace(**{"clutch.karnopp_band": band})
    a = cj.simulate(p.replace(**{"solver.method": "imex"}), rtol=1e-9, atol=1e-11)
    b = cj.simulate(p.replace(**{"solver.method": "bdf"}), rtol=1e-9, atol=1e-11)
    assert abs(a.lockup_time - b.lockup_time) < 1e-7
    for body in ("flywheel", "disc", "gearbox", "vehicle"):
        assert np.abs(a.speed[body] - b.speed[body]).max() < 1e-3, body  # of 105 rad/s
    steps = cj.simulate(p.replace(**{"solver.method": "imex"})).stats.steps
    assert steps < 2000


# ---- exact linear phases (cpp/exponential_phase.hpp) -------------------------------------------
# Before contact, in a capped slip or band, and with the disc stuck, the equations are linear
# with constant coefficients, and solver.method "auto" solves them with the matrix exponential:
# the error is round-off, whatever rtol.


def test_linear_phase_is_exact_whatever_the_tolerance():
    # measured: 1.3e-12 (speeds) and 1.2e-12 (twists) at every rtol, 1,000 steps, one
    # exponential; erk needs rtol 1e-11 for that
    t = np.linspace(0.0, T_END, 501)
    w_ex, th_ex = exact(t)
    for rtol in (1e-3, 1e-6, 1e-9):
        w, th, stats = run("auto", rtol, t)
        assert np.abs(w - w_ex).max() <= 1e-11 * np.abs(w_ex).max(), rtol
        assert np.abs(th - th_ex).max() <= 1e-11 * np.abs(th_ex).max(), rtol
        assert stats["exponential_steps"] == stats["steps"] > 0 and stats["rhs_evals"] == 0
        assert stats["exponentials"] == 1  # one step length on the uniform grid


def test_exact_band_phase_agrees_with_imex_at_a_tight_tolerance():
    # The paper's engagement (lining B) from 4.9 s, locked in the capped Karnopp band (|lambda|
    # 3.3e5 1/s) and crossing two damper breaks, against IMEX at rtol 1e-12 (12,235 steps).
    # Measured at every rtol: speeds 3.3e-12, twists 5.9e-12 relative, damper switches within
    # 3.3e-14 s, clutch energy 8.2e-9 J (Boole's rule on the quarter steps), in 200 steps.
    p = cj.paper_parameters("B")
    m = p.to_native()
    r = cj.simulate(p)
    i = int(np.searchsorted(r.t, 4.9))
    assert r.data[i, 23] == 0 and r.data[i, 24] == 1  # in the band, capped
    y0 = np.concatenate([r.data[i, 1:8], r.data[i, 8:15]])
    t = np.linspace(r.t[i], 5.0, 101)

    def go(method, rtol):
        raw = _core.run(m, y0, t, rtol, 1e-2 * rtol, 10**7, 10**6, 0.0, 5, False,
                        SOLVER_METHODS[method])
        assert raw["flag"] == 0, raw["flag_name"]
        return raw

    ref = go("imex", 1e-12)
    scale = np.abs(ref["output"][:, 1:20]).max(axis=0)
    kinds = ref["events"][:, 1]
    assert list(kinds) == [4, 4, 6]  # two damper stages, end of release
    for rtol in (1e-3, 1e-6):
        a = go("auto", rtol)
        err = np.abs(a["output"][:, 1:20] - ref["output"][:, 1:20]).max(axis=0) / scale
        assert err[:7].max() <= 1e-10 and err[14:19].max() <= 1e-10, (rtol, err)
        assert np.array_equal(a["events"][:, 1:], ref["events"][:, 1:])
        assert np.abs(a["events"][:, 0] - ref["events"][:, 0]).max() <= 1e-12
        energy = np.abs(a["output"][:, 31:33] - ref["output"][:, 31:33]).max()
        assert energy <= 1e-7 * ref["output"][-1, 31], energy
        assert a["stats"]["exponential_steps"] == a["stats"]["steps"]


def test_auto_solves_the_paper_engagement_with_the_exponential_integrator():
    # slip under the load: the linear part exact, the friction torque collocated as a quartic
    # in each step (Newton on its node values); from the cap (4.76 s) on, exact. Measured
    # against Verner at rtol 1e-12: speeds 5.2e-8 rad/s, twists 3.4e-10 rad, lock-up 2.1e-11 s
    # (Verner at the default rtol: 1.8e-4 rad/s, 1.1e-7 rad, 1.7e-10 s)
    p = cj.paper_parameters("B")
    r = cj.simulate(p)
    ref = cj.simulate(p.replace(**{"solver.rtol": 1e-12, "solver.atol": 1e-14,
                                   "solver.method": "erk"}))
    s = r.stats
    assert s.exponential_steps == s.steps > 0 and s.explicit_steps == 0 and s.rhs_evals == 0
    assert s.exponentials >= 6  # a propagator per phase and step length at least
    assert np.abs(r.data[:, 1:8] - ref.data[:, 1:8]).max() <= 1e-6
    assert np.abs(r.data[:, 15:20] - ref.data[:, 15:20]).max() <= 1e-8
    assert abs(r.lockup_time - ref.lockup_time) <= 1e-9
    assert [e.kind for e in r.events] == [e.kind for e in ref.events]
    imex = cj.simulate(p.replace(**{"solver.method": "imex"}))
    assert imex.stats.exponential_steps == 0


def test_collocated_slip_follows_a_tight_reference_on_randomised_engagements():
    # clamp load, torque cap, flywheel speed, shaft stiffness and lining varied as in the
    # benchmark's batch (benchmarks/run.py, make_samples)
    rng = np.random.default_rng(11)
    base = cj.paper_parameters("B")
    coeffs = np.array(base.lining.coefficients)
    for _ in range(6):
        p = base.replace(**{
            "clutch.max_clamp_load": base.clutch.max_clamp_load * rng.uniform(0.85, 1.15),
            "engine.torque_cap": base.engine.torque_cap * rng.uniform(0.9, 1.1),
            "initial.flywheel_speed": base.initial.flywheel_speed * rng.uniform(0.9, 1.1),
            "compliances.propeller_shaft.stiffness":
                base.compliances.propeller_shaft.stiffness * rng.uniform(0.8, 1.2),
            "lining": cj.FrictionMaterial(name="B varied", source="test",
                                          coefficients=tuple(coeffs * rng.uniform(0.95, 1.05, coeffs.size)))})
        r = cj.simulate(p)
        ref = cj.simulate(p.replace(**{"solver.rtol": 1e-11, "solver.atol": 1e-13,
                                       "solver.method": "erk"}))
        assert np.abs(r.data[:, 1:8] - ref.data[:, 1:8]).max() <= 1e-5
        assert abs(r.lockup_time - ref.lockup_time) <= 1e-8
        assert r.metrics["judder_frequency_hz"] == pytest.approx(
            ref.metrics["judder_frequency_hz"], abs=1e-5)


def test_switch_checks_catch_a_short_reslip():
    # One of the benchmark's randomised engagements (benchmarks/run.py make_samples, sample
    # 1184) re-slips for 0.83 ms just before the release ends. The exponential integrator looks
    # for switches every quarter step, a radian of the 449 Hz mode (0.35 ms); with 250 Hz rows
    # and checks every 1 ms instead (2.8 rad) this re-slip was missed, and so were those of all
    # 47 samples of 10^4 whose re-slip events then changed (12 checked against Verner, rtol 1e-10).
    # (Under 1 ms it is not counted in the reslips metric, metrics.py; the events are checked.)
    base = cj.paper_parameters("B")
    coeffs = (-9.655702208577585e-05, 0.0035378664299680405, -0.021476014059556955,
              0.41205497818952536)
    p = base.replace(**{
        "clutch.max_clamp_load": 6449.529093313839, "engine.torque_cap": 218.44808826959633,
        "initial.flywheel_speed": 101.32318882764369, "inertias.vehicle": 0.7473436484183532,
        "compliances.propeller_shaft.stiffness": 162.38750429742973,
        "compliances.half_shafts.stiffness": 908.058960159734,
        "compliances.tyres.stiffness": 2158.320980971294,
        "damper.stiffness_drive_2": 931.9156945626767, "damper.stiffness_coast_2": 732.2425842053987,
        "damper.stiffness_drive_1": 131.5993102516094, "damper.stiffness_coast_1": 131.5993102516094,
        "lining": cj.FrictionMaterial(name="B randomised", coefficients=coeffs, source="benchmark"),
        "solver.output_rate_hz": 250.0})
    ref = cj.simulate(p.replace(**{"solver.method": "erk", "solver.rtol": 1e-10,
                                   "solver.atol": 1e-12}))
    r = cj.simulate(p)
    kinds = [e.kind for e in r.events]
    assert kinds == [e.kind for e in ref.events] and kinds.count("slip") == 1
    slip = [e.t for e in r.events if e.kind == "slip"][0]
    relock = [e.t for e in r.events if e.kind == "lock_up"][-1]
    assert 4.99 < slip < relock < 5.0 and relock - slip < 1e-3
    np.testing.assert_allclose([e.t for e in r.events], [e.t for e in ref.events], atol=1e-9)


# Three of benchmarks/run.py's randomised engagements (make_samples, samples 5192, 9783, 7512)
# where a surface was reached and left again between two of the exponential integrator's
# quarter-step checks (0.35 ms apart): a re-slip of 0.10 ms (at 1 kHz and 250 Hz output), one of
# 0.23 ms (1 kHz), a damper stage of 0.19 ms. Sampled signs alone lost all three (10^4 samples:
# 3 re-slips and 18 damper stages lost at 1 kHz, benchmarks/bench_events.py); the slip and the
# twist are affine in the state, so their rates are known at each check too, and a turning
# point between two checks is now located on the exact solution (exponential_phase.hpp).
_SHORT_EXCURSIONS = {
    "reslip 0.10 ms": ({
        "clutch.max_clamp_load": 6338.402220829066, "engine.torque_cap": 189.6462827299707,
        "initial.flywheel_speed": 103.58473467467708, "inertias.vehicle": 0.5719333627322035,
        "compliances.propeller_shaft.stiffness": 153.28697658180533,
        "compliances.half_shafts.stiffness": 875.0746127990342,
        "compliances.tyres.stiffness": 2916.7670964583017,
        "damper.stiffness_drive_2": 999.4126177543418, "damper.stiffness_coast_2": 798.3056114242333,
        "damper.stiffness_drive_1": 105.03677795341463, "damper.stiffness_coast_1": 105.03677795341463},
        (-0.00010445757952978132, 0.0035204347855502345, -0.021715607135905618, 0.4143310832046202),
        "slip", (4.9661, 4.9663)),
    "reslip 0.23 ms": ({
        "clutch.max_clamp_load": 5255.000318805485, "engine.torque_cap": 195.11632407913996,
        "initial.flywheel_speed": 98.13120065339197, "inertias.vehicle": 0.6162090616603895,
        "compliances.propeller_shaft.stiffness": 184.81144449847582,
        "compliances.half_shafts.stiffness": 1203.7547956168783,
        "compliances.tyres.stiffness": 2470.852312824778,
        "damper.stiffness_drive_2": 1249.3912437007361, "damper.stiffness_coast_2": 734.9962264602606,
        "damper.stiffness_drive_1": 92.31298034727655, "damper.stiffness_coast_1": 92.31298034727655},
        (-9.731840861852962e-05, 0.0034960307748243265, -0.023304199223160967, 0.4104853632669517),
        "slip", (4.9964, 4.9968)),
    "damper stage 0.19 ms": ({
        "clutch.max_clamp_load": 5333.240908116772, "engine.torque_cap": 183.5983709798662,
        "initial.flywheel_speed": 111.54270459201761, "inertias.vehicle": 0.7222231867373771,
        "compliances.propeller_shaft.stiffness": 162.2509062752185,
        "compliances.half_shafts.stiffness": 1180.249491453186,
        "compliances.tyres.stiffness": 2948.7239245218934,
        "damper.stiffness_drive_2": 1102.620743246823, "damper.stiffness_coast_2": 1024.6450425623577,
        "damper.stiffness_drive_1": 118.43365302960214, "damper.stiffness_coast_1": 118.43365302960214},
        (-0.00010163436723937534, 0.003387766256366672, -0.022390441934129257, 0.4157151596692503),
        "damper_stage", (4.9917, 4.9920)),
}


@pytest.mark.parametrize("rate", [1000.0, 250.0])
@pytest.mark.parametrize("case", sorted(_SHORT_EXCURSIONS))
def test_a_surface_touched_between_checks_is_found(case, rate):
    values, coeffs, kind, (t_lo, t_hi) = _SHORT_EXCURSIONS[case]
    p = cj.paper_parameters("B").replace(**values, **{
        "lining": cj.FrictionMaterial(name="B randomised", coefficients=coeffs, source="benchmark"),
        "solver.output_rate_hz": rate})
    ref = cj.simulate(p.replace(**{"solver.method": "erk", "solver.rtol": 1e-10, "solver.atol": 1e-12}))
    r = cj.simulate(p)
    # the reference has the excursion where the benchmark found it: its two switches in the window
    assert [e.kind for e in ref.events if t_lo < e.t < t_hi].count(kind) >= 1
    assert [e.kind for e in r.events] == [e.kind for e in ref.events]
    np.testing.assert_allclose([e.t for e in r.events], [e.t for e in ref.events], atol=1e-8)
    assert np.abs(r.data[-1, 1:8] - ref.data[-1, 1:8]).max() <= 1e-5
    # the general core (any driveline) checks the same rates: the same events on the paper's chain
    g = cj.simulate(p, core="general")
    name = {"stage": "damper_stage"}  # the general core's name for a spring's stage change
    general = [(name.get(e.kind, e.kind), e.t) for e in g.events]
    paper = [(e.kind, e.t) for e in r.events]
    keep = ("slip", "lock_up", "damper_stage")
    assert [k for k, _ in general if k in keep] == [k for k, _ in paper if k in keep]
    np.testing.assert_allclose([t for k, t in general if k in keep], [t for k, t in paper if k in keep],
                               atol=1e-8)
