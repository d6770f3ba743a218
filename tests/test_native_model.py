"""The native core's constitutive laws against hand-computed values and SciPy."""

import math

import numpy as np
import pytest
from scipy.interpolate import PchipInterpolator

import clutchjudder as cj
from clutchjudder import _core

DEG = math.pi / 180
PAPER = cj.paper_parameters("A")
NATIVE = PAPER.to_native()


@pytest.mark.parametrize("seed", range(5))
def test_pchip_slopes_match_scipy(seed):
    rng = np.random.default_rng(seed)
    x = np.cumsum(rng.uniform(0.1, 1.0, 9))
    y = np.cumsum(rng.normal(0, 1, 9))
    assert np.allclose(_core.pchip_slopes(x, y), PchipInterpolator(x, y).derivative()(x),
                       rtol=1e-12, atol=1e-14)
    # the paper's cushion curve too
    c = np.array(PAPER.clutch.cushion_curve)
    assert np.allclose(_core.pchip_slopes(c[:, 0], c[:, 1]),
                       PchipInterpolator(c[:, 0], c[:, 1]).derivative()(c[:, 0]), rtol=1e-12)


def test_contact_time_and_clamp_load_by_hand():
    # plate at 0.9 mm/s reaches the cushion at 3.8 mm: t = 3.8 / 0.9 = 4.2222 s (MODEL.md 4)
    assert NATIVE.contact_time == pytest.approx(3.8 / 0.9, rel=1e-12)
    assert NATIVE.clamp_load(4.0) == (0.0, 0.0)
    # at the curve's knots the load is F_max times the printed fraction
    for frac, load in PAPER.clutch.cushion_curve:
        t = (3.8e-3 + frac * 0.7e-3) / 0.9e-3
        assert NATIVE.clamp_load(min(t, 5.0))[0] == pytest.approx(6000 * load, rel=1e-12,
                                                                  abs=1e-9)
    assert NATIVE.clamp_load(7.0) == (6000.0, 0.0)  # pedal fully released


def test_clamp_load_is_continuous_and_monotone():
    t = np.linspace(4.0, 5.2, 4001)
    fn = np.array([NATIVE.clamp_load(x)[0] for x in t])
    assert np.all(np.diff(fn) >= -1e-12)
    assert np.max(np.abs(np.diff(fn))) < 6000 * 0.01
    # derivative is the PCHIP slope times the plate speed
    ref = PchipInterpolator(*np.array(PAPER.clutch.cushion_curve).T)
    t0 = 4.6
    u = (0.9e-3 * t0 - 3.8e-3) / 0.7e-3
    assert NATIVE.clamp_load(t0)[0] == pytest.approx(6000 * ref(u), rel=1e-12)
    assert NATIVE.clamp_load(t0)[1] == pytest.approx(6000 * ref.derivative()(u) * 0.9 / 0.7,
                                                     rel=1e-10)


@pytest.mark.parametrize("knots", ["uniform", "uneven"])
def test_clamp_load_matches_scipy_pchip_everywhere(knots):
    # the curves are evaluated from per-interval power-form cubics, found by index arithmetic
    # on equally spaced knots (the paper's cushion curve) and by bisection otherwise
    curve = np.array(PAPER.clutch.cushion_curve)
    if knots == "uneven":
        curve = np.array([[0.0, 0.0], [0.07, 0.01], [0.2, 0.04], [0.45, 0.16], [0.5, 0.235],
                          [0.81, 0.63], [0.9, 0.795], [1.0, 1.0]])
    model = PAPER.replace(**{"clutch.cushion_curve": tuple(map(tuple, curve))}).to_native()
    ref = PchipInterpolator(curve[:, 0], curve[:, 1])
    t_knots = (3.8e-3 + curve[:, 0] * 0.7e-3) / 0.9e-3
    t = np.concatenate([np.linspace(4.2223, 4.9999, 997), t_knots[1:-1],
                        np.nextafter(t_knots[1:-1], 0), np.nextafter(t_knots[1:-1], 9)])
    u = (0.9e-3 * t - 3.8e-3) / 0.7e-3
    native = np.array([model.clamp_load(x) for x in t])
    assert np.allclose(native[:, 0], 6000 * ref(u), rtol=1e-12, atol=1e-9)
    assert np.allclose(native[:, 1], 6000 * ref.derivative()(u) * 0.9 / 0.7, rtol=1e-9, atol=1e-6)


@pytest.mark.parametrize("rng_seed", range(20))
def test_unloaded_damper_carries_exactly_no_torque(rng_seed):
    # whatever the stages and however the compiler rounds (fused multiply-adds), zero twist
    # gives exactly zero torque, so a run starting unloaded is quiescent before contact (with
    # a 1e-16 N m residue the core integrated the 4.2 s of free rotation: 5,203 steps, not 1,504)
    rng = np.random.default_rng(rng_seed)
    kw = {f"damper.stiffness_{side}_{n}": float(rng.uniform(0.5, 30)) / DEG
          for side in ("drive", "coast") for n in (1, 2)}
    kw["damper.break_angle_drive"] = float(rng.uniform(0.3, 8)) * DEG
    kw["damper.break_angle_coast"] = -float(rng.uniform(0.3, 8)) * DEG
    if rng_seed % 2:
        kw["damper.stiffness_coast_1"] = kw["damper.stiffness_drive_1"]  # no kink at zero
    p = PAPER.replace(**kw)
    assert p.to_native().damper_torque(0.0) == 0.0
    r = cj.simulate(p, t_end=4.0)
    assert r.stats.steps == 0  # the exact pre-contact solution


def test_damper_torque_by_hand_and_continuous_at_breaks():
    d = PAPER.damper
    cases = {1 * DEG: 2.0, 3 * DEG: 6.0, 5 * DEG: 6.0 + 40.0, -1 * DEG: -2.0, -2 * DEG: -4.0,
             -4 * DEG: -4.0 - 30.0}  # N m: k in N m/deg x angle in deg
    for th, torque in cases.items():
        assert NATIVE.damper_torque(th) == pytest.approx(torque, rel=1e-12)
        assert float(d.torque(th)) == pytest.approx(torque, rel=1e-12)
    for brk in (d.break_angle_coast, 0.0, d.break_angle_drive):
        eps = 1e-10  # a jump would show as far more than the slope times 2 eps
        assert NATIVE.damper_torque(brk - eps) == pytest.approx(NATIVE.damper_torque(brk + eps),
                                                                abs=3 * eps * d.stiffness_drive_2)


def test_asymmetric_first_stage_adds_a_kink_at_zero():
    p = PAPER.replace(**{"damper.stiffness_coast_1": 1.0 / DEG})
    m = p.to_native()
    assert m.damper_torque(-1 * DEG) == pytest.approx(-1.0)
    assert m.damper_torque(1 * DEG) == pytest.approx(2.0)
    assert len(m.roots(4.5, _core.state_from_absolute(p.initial_state()))) == 4 + 3


def test_friction_law_eq6_by_hand():
    R, fn, w0 = 0.1, 1000.0, 0.1
    slip = 50.0  # rad/s: v = 5 m/s
    mu = PAPER.lining.mu(5.0)
    torque, dtorque, mu_used, cap = NATIVE.friction((1, False, 0), slip, fn)
    assert torque == pytest.approx(2 * R * mu * fn, rel=1e-13)
    assert dtorque == pytest.approx(2 * R * R * PAPER.lining.dmu_dv(5.0) * fn, rel=1e-12)
    assert NATIVE.friction((-1, False, 0), -slip, fn)[0] == pytest.approx(-torque, rel=1e-13)
    assert NATIVE.friction((1, True, 0), slip, fn)[0] == 200.0  # capped by M_e
    # band: s omega with s from Eq. 7, continuous with the slip branch at omega0
    s = 2 * R * PAPER.lining.mu(R * w0) * fn / w0
    assert NATIVE.friction((0, False, 0), 0.05, fn)[0] == pytest.approx(s * 0.05, rel=1e-13)
    assert NATIVE.friction((0, False, 0), w0, fn)[0] == pytest.approx(
        NATIVE.friction((1, False, 0), w0, fn)[0], rel=1e-13)
    assert NATIVE.friction((0, True, 0), w0, fn)[0] == pytest.approx(200.0)


def test_switching_functions_and_modes():
    y = np.zeros(14)
    y[0] = 104.72
    ys = _core.state_from_absolute(y)
    g = NATIVE.roots(4.6, ys)
    assert g[0] == pytest.approx(104.72 - 0.1) and g[1] == pytest.approx(104.72 + 0.1)
    fn = NATIVE.clamp_load(4.6)[0]
    assert g[2] == pytest.approx(2 * 0.1 * PAPER.lining.mu(10.472) * fn - 200.0)
    # slipping, uncapped, damper in stage 1 of [coast-2, first stage, drive-2]
    assert NATIVE.mode_at(4.6, ys) == (1, False, 1)
    assert NATIVE.roots(4.0, ys)[2] == -200.0  # no load, no cap event before contact


def test_damper_stage_leaving_an_exact_break_at_contact():
    # With different first stages the unloaded damper sits exactly on its zero break at
    # contact; the stage must follow the twist out of it (it used to stay on the coast side).
    from clutchjudder._reference import reference_simulate

    p = PAPER.replace(lining="B", **{"damper.stiffness_drive_1": 1.1 * 2.0 / DEG,
                                     "solver.t_end": 4.9, "solver.output_rate_hz": 200.0})
    r = cj.simulate(p)
    assert r.column("damper_stage")[r.t > 4.25][0] == 2  # drive first stage, not coast
    ref = reference_simulate(p, r.t, method="DOP853", rtol=1e-10, atol=1e-12)
    assert abs(r.lockup_time - ref.lockup_time) < 1e-6
