"""Judder propensity (clutchjudder.stability): Eq. 1-2, the linearised driveline, its check
against simulation, along-engagement growth, maps, sensitivities, figures and the CLI."""

from __future__ import annotations

import json
import math
import re

import numpy as np
import pytest

import clutchjudder as cj
from clutchjudder import ParameterError
from clutchjudder import stability as st
from clutchjudder.cli import main
from clutchjudder.modes import modes
from clutchjudder.plotting import save_figure

RATE = 200.0


@pytest.fixture(scope="module")
def params_b():
    return cj.paper_parameters("B")


@pytest.fixture(scope="module")
def validations():
    """The growth-rate check: falling, rising and damped falling constant-slope linings."""
    return st.standard_validations()


@pytest.fixture(scope="module")
def run_b(params_b):
    r = cj.simulate(params_b, output_rate_hz=RATE)
    return r, st.along_engagement(r)


# ---- Eq. 1-2 -----------------------------------------------------------------------------
def test_criterion_ranges_are_roots_of_the_margin():
    crit = st.paper_criterion("B", damping=0.0, clamp_load=6000.0)
    assert len(crit.unstable_ranges) == 1
    a, b = crit.unstable_ranges[0]
    assert a == 0.0 and b == pytest.approx(4.0, abs=1e-6)  # B: dmu/dv = 0 at 4.000 m/s
    lining = cj.FrictionMaterial.paper("B")
    assert abs(float(lining.dmu_dv(b))) < 1e-9
    assert crit.critical_slope == 0.0 and not math.copysign(1.0, crit.critical_slope) < 0
    # with damping the critical slope is -c/F_n [s/m] and the range shrinks to dmu/dv < -c/F_n
    c, fn = 30.0, 3000.0
    damped = st.paper_criterion("B", damping=c, clamp_load=fn)
    assert damped.critical_slope == pytest.approx(-c / fn)
    end = damped.unstable_ranges[0][1]
    assert end < b and float(lining.dmu_dv(end)) == pytest.approx(-c / fn, abs=1e-9)
    assert np.all(damped.margin[damped.unstable] < 0) and np.all(damped.margin[~damped.unstable] >= 0)
    assert st.paper_criterion("A-const").unstable_ranges == []
    d = st.paper_criterion("D").to_dict()
    assert d["unstable_ranges_m_per_s"][0][1] == pytest.approx(9.669, abs=1e-3)  # MODEL.md 8


def test_criterion_rejects_bad_input():
    with pytest.raises(ParameterError, match="clamp_load"):
        st.paper_criterion("B", clamp_load=0.0)
    with pytest.raises(ParameterError, match="damping"):
        st.paper_criterion("B", damping=-1.0)
    with pytest.raises(ParameterError, match="slip_speed"):
        st.paper_criterion("B", slip_speed=[1.0, 0.5])


def test_damping_units_conversions(params_b):
    # c [N s/m] per face at R <-> c_t [N m s/rad] across the faces: c_t = n R^2 c
    assert st.translational_to_torsional(100.0, params_b) == pytest.approx(2 * 0.1**2 * 100.0)
    assert st.torsional_to_translational(st.translational_to_torsional(7.0, params_b),
                                         params_b) == pytest.approx(7.0)
    assert st.equivalent_damping(params_b) == 0.0  # the paper has no damping
    # a damper across the interface is exactly its translational equivalent
    assert st.equivalent_damping(params_b, interface_damping=2.0) == pytest.approx(
        st.torsional_to_translational(2.0, params_b))


# ---- the linearised driveline --------------------------------------------------------------
def test_neutral_friction_gives_the_slipping_modes(params_b):
    lin = st.linearise(params_b, 5.0, 1000.0, dmu_dv=0.0)
    assert abs(lin.growth_rate) < 1e-9 and abs(lin.slip_root) < 1e-9
    assert lin.frequency_hz == pytest.approx(modes(params_b, "slipping").first_flexible_hz, rel=1e-9)
    assert lin.eigenvalues.size == 11  # 7 speeds + 5 twists less the rigid rotation
    assert abs(lin.mode_shape["flywheel"]) < 1e-12  # free flywheel: not in the judder mode


def test_friction_element_is_the_slope_of_the_friction_torque(params_b):
    # c_f = d/domega [n R mu(R omega) F_n] = n R^2 F_n dmu/dv (the core's dM_f/domega)
    v, fn, R = 6.0, 1500.0, 0.1
    c_f, state = st.friction_damping(params_b, v, fn)
    h = 1e-6
    mu = params_b.lining.mu
    fd = 2 * R * fn * (float(mu(v + R * h)) - float(mu(v - R * h))) / (2 * h)
    assert float(state) == 0 and float(c_f) == pytest.approx(fd, rel=1e-6)
    c_cap, s_cap = st.friction_damping(params_b, 2.0, 6000.0)  # 2 R mu F_n > M_e = 200 N m
    assert float(c_cap) == 0.0 and st.FRICTION_STATES[int(s_cap)] == "capped"
    assert st.linearise(params_b, 2.0, 6000.0).friction_state == "capped"


def test_growth_sign_follows_eq2_and_the_first_order_estimate(params_b):
    for slope in (-0.02, -0.002, 0.002, 0.02):
        lin = st.linearise(params_b, 5.0, 1000.0, dmu_dv=slope)
        assert (lin.growth_rate > 0) == (slope < 0) and lin.stable == (slope >= 0)
        assert lin.margin == pytest.approx(slope)
        # light damping: Re(lambda) = -1/2 n R^2 phi_disc^2 F_n (dmu/dv + c/F_n), to first order
        assert lin.first_order_growth_rate == pytest.approx(lin.growth_rate, rel=0.02)
        assert (lin.slip_root > 0) == (slope < 0)  # the slip speed itself diverges


def test_eq2_is_exact_for_a_damper_across_the_interface(params_b):
    c, fn = 40.0, 2000.0  # c [N s/m] -> c_t = n R^2 c across the faces
    ct = st.translational_to_torsional(c, params_b)
    at = st.linearise(params_b, 5.0, fn, dmu_dv=-c / fn, interface_damping=ct)
    below = st.linearise(params_b, 5.0, fn, dmu_dv=-c / fn - 1e-3, interface_damping=ct)
    above = st.linearise(params_b, 5.0, fn, dmu_dv=-c / fn + 1e-3, interface_damping=ct)
    assert abs(at.growth_rate) < 1e-9 and abs(at.margin) < 1e-15
    assert below.growth_rate > 0 > above.growth_rate


def test_linearise_rejects_bad_input(params_b):
    with pytest.raises(ParameterError, match="damper_stage"):
        st.linearise(params_b, 1.0, 1000.0, damper_stage="drive-3")
    with pytest.raises(ParameterError, match="clamp_load"):
        st.linearise(params_b, 1.0, -5.0)


# ---- the key check: linear growth rate against simulation ---------------------------------
def test_linear_growth_rate_matches_simulation(validations):
    """On cases built to be exactly linear (constant slope, constant load, linear damper, the
    slip kept positive), the simulated judder oscillation grows/decays at the linearised root:
    within FIT_* (least-squares exponential sinusoid) and ENVELOPE_* (successive peaks)."""
    falling, rising, damped = validations
    for v in validations:
        s = v.simulated
        assert s.cycles > 8, v.name
        assert abs(v.growth_error) < st.FIT_GROWTH_RTOL, v.to_dict()
        assert abs(v.frequency_error) < st.FIT_FREQUENCY_RTOL, v.to_dict()
        assert abs(v.envelope_growth_error) < st.ENVELOPE_GROWTH_RTOL, v.to_dict()
        assert abs(v.envelope_frequency_error) < st.ENVELOPE_FREQUENCY_RTOL, v.to_dict()
        assert v.agrees
        # the prediction is the constant-point root: the operating point is fixed in the window
        lp = st.linearise(v.result.params, 5.0, v.result.params.clutch.max_clamp_load)
        assert v.predicted_growth_rate == pytest.approx(lp.growth_rate, rel=1e-9)
    assert falling.predicted_growth_rate == pytest.approx(2.1138, abs=1e-4)
    assert falling.predicted_frequency_hz == pytest.approx(6.9452, abs=1e-4)
    # the damping on the propeller shaft slows the growth, as Eq. 2 says
    assert 0 < damped.predicted_growth_rate < falling.predicted_growth_rate


def test_stable_prediction_decays_in_simulation(validations):
    rising = validations[1]
    assert rising.predicted_growth_rate < 0 and rising.simulated.growth_rate < 0
    amp = rising.simulated.amplitudes
    assert amp[-1] < amp[0] / 3  # decays over the window
    expected = math.exp(rising.predicted_growth_rate
                        * (rising.simulated.t_peaks[-1] - rising.simulated.t_peaks[0]))
    assert amp[-1] / amp[0] == pytest.approx(expected, rel=0.05)


def test_envelope_growth_recovers_a_synthetic_damped_sinusoid():
    t = np.arange(0.0, 3.0, 1e-3)
    x = 3.0 * np.exp(-1.3 * t) * np.sin(2 * np.pi * 7.1 * t + 0.4) + 50 + 4 * t - 2 * t**2
    g = st.envelope_growth(t, x, (0.2, 2.8))
    assert g.growth_rate == pytest.approx(-1.3, rel=1e-4)
    assert g.frequency_hz == pytest.approx(7.1, rel=1e-5)
    assert g.envelope_growth_rate == pytest.approx(-1.3, rel=0.02)
    assert math.isnan(st.envelope_growth(t[:10], x[:10]).growth_rate)


# ---- along a simulated engagement --------------------------------------------------------
def test_along_the_paper_engagement(run_b):
    r, es = run_b
    w = es.in_window
    assert es.window == (pytest.approx(r.t[w][0]), pytest.approx(r.t[w][-1]))
    slipping = w & (es.friction_state == 0)
    # growth > 0 exactly where the slope is negative (no damping in the paper)
    grow = es.growth_rate[slipping] > 1e-9
    assert np.array_equal(grow, es.dmu_dv[slipping] < 0)
    capped = w & (es.friction_state == 1)
    assert capped.any() and np.all(np.abs(es.growth_rate[capped]) < 1e-9)
    log_amp = np.trapezoid(np.where(w, es.growth_rate, 0.0), r.t)
    assert es.total_amplification == pytest.approx(math.exp(log_amp), rel=1e-9)
    assert es.mean_frequency_hz == pytest.approx(6.66, abs=0.05)
    summary = es.summary()
    assert summary["linear_amplification"] == es.total_amplification
    assert len(summary["other_modes"]) == 4


def test_constant_mu_is_neutral_and_stuck_disc_is_locked():
    r = cj.simulate(cj.paper_parameters("A-const"), output_rate_hz=RATE)
    assert st.along_engagement(r).total_amplification == pytest.approx(1.0, abs=1e-9)
    p = cj.paper_parameters("B").replace(**{"clutch.friction_model": "stick-slip"})
    r = cj.simulate(p, output_rate_hz=RATE)
    es = st.along_engagement(r)
    stuck = es.friction_state == st.FRICTION_STATES.index("stuck")
    assert stuck.any()
    # stuck: the judder mode is the locked driveline's first mode at the damper's stage
    k = st._damper_stiffness_at(p, r.twist["damper"][stuck][-1])
    stage = next(s for s in ("drive-1", "drive-2", "coast-1", "coast-2")
                 if p.damper.stage_stiffness(s) == k)
    assert es.frequency_hz[stuck][-1] == pytest.approx(
        modes(p, "locked", stage).first_flexible_hz, rel=1e-4)


def test_ideal_amplification_is_the_first_order_integral():
    assert st.ideal_slip_amplification(cj.paper_parameters("A-const")) == 1.0
    # without the cap, the integral of the growth over the whole slip is independent of the
    # clamp load and close to (mu(v_end)/mu(v_start))^(phi^2/2k)
    for fn in (2000.0, 6000.0):
        p = cj.paper_parameters("D").replace(**{"engine.torque_cap": 1e5,
                                                "clutch.max_clamp_load": fn})
        r = cj.simulate(p, t_end=6.0, output_rate_hz=RATE)
        es = st.along_engagement(r)
        v = es.slip_speed[es.in_window]
        ideal = st.ideal_slip_amplification(p, v[0], v[-1])
        assert abs(math.log(es.total_amplification) - math.log(ideal)) < 0.1


# ---- maps and sensitivities --------------------------------------------------------------
def test_slip_load_map(params_b):
    m = st.map_slip_load(params_b)
    assert m.growth.shape == (m.y.size, m.x.size)
    assert m.neutral.any() and np.all(np.abs(m.growth[m.neutral]) < 1e-9)
    slope = params_b.lining.dmu_dv(m.x)
    free = ~m.neutral
    sign = np.broadcast_to(slope < 0, m.growth.shape)
    assert np.array_equal((m.growth > 1e-9)[free], sign[free])
    # no driveline damping: Eq. 2's boundary is the line dmu/dv = 0
    assert len(m.boundary) == 1 and m.boundary[0][0][0] == pytest.approx(4.0, abs=1e-6)


def test_slope_damping_map_and_eq2_boundary(params_b):
    fn = 4000.0
    m = st.map_slope_damping(params_b, clamp_load=fn, element="interface")
    bx, by = m.boundary[0]
    assert np.allclose(bx, -by / fn)
    # across the interface Eq. 2 is exact: the growth changes sign on the line
    rows = [i for i in range(5, m.y.size, 10) if -m.y[i] / fn > m.x[1]]
    assert len(rows) >= 4
    for i in rows:
        row = m.growth[i]
        cross = m.x[np.flatnonzero(np.diff(np.sign(row)))]
        assert cross.size == 1 and abs(cross[0] - (-m.y[i] / fn)) <= (m.x[1] - m.x[0])
    # on the propeller shaft, Eq. 2 with c referred through the judder mode is first order:
    # it matches the exact boundary while the damping is light
    mp = st.map_slope_damping(params_b, slopes=np.linspace(-0.004, 0.001, 501),
                              dampings=np.array([0.0, 2.0, 5.0]), clamp_load=fn)
    for i in range(1, 3):
        cross = mp.x[np.flatnonzero(np.diff(np.sign(mp.growth[i])))][0]
        assert cross == pytest.approx(-mp.y[i] / fn, rel=0.03)
    with pytest.raises(ParameterError, match="element"):
        st.map_slope_damping(params_b, element="clutch")


def test_sensitivities_run_the_engagement(params_b):
    s = st.release_time_sensitivity(params_b, (2.0, 8.0), output_rate_hz=RATE)
    assert s.values.tolist() == [2.0, 8.0]
    m = s.metrics
    assert np.all(m["locked_up"] == 1.0)
    assert m["lockup_time_s"][1] > m["lockup_time_s"][0] + 5.0  # the release sets the timing
    assert np.all(np.isfinite(m["judder_torque_pp_Nm"])) and np.all(m["linear_amplification"] > 0)
    c = st.clamp_load_sensitivity(params_b, (0.5, 1.0), output_rate_hz=RATE)
    assert c.values.tolist() == [0.5, 1.0] and "6000" in c.label
    full = cj.simulate(params_b, t_end=7.0, output_rate_hz=RATE).metrics
    assert c.metrics["judder_torque_pp_Nm"][1] == pytest.approx(full["judder_torque_pp_Nm"])
    json.dumps(c.to_dict())


# ---- figures and the CLI -----------------------------------------------------------------
def test_figures_from_real_runs(tmp_path, params_b, run_b, validations):
    r, es = run_b
    fig = st.plot_engagement_stability([("B", r, es)])
    lines = {ln.get_gid(): ln for ax in fig.axes for ln in ax.get_lines() if ln.get_gid()}
    y = lines["growth.B"].get_ydata()
    assert np.allclose(y, es.growth_rate[(r.t >= r.contact_time - 0.05) & es.in_window])
    figs = {"eng.png": fig,
            "maps.png": st.plot_maps([st.map_slip_load(params_b), st.map_slope_damping(params_b)]),
            "lin.png": st.plot_friction_curves(),
            "val.png": st.plot_growth_validation(validations),
            "sens.png": st.plot_sensitivity([st.release_time_sensitivity(
                params_b, (3.0, 5.0), output_rate_hz=RATE)])}
    for name, f in figs.items():
        for ax in f.axes:  # issue 11: every axis with its quantity and unit (colour bars too)
            assert re.search(r"\w.*\[.+\]", ax.get_ylabel()), (name, ax.get_ylabel())
            alone = len(ax.get_shared_x_axes().get_siblings(ax)) == 1  # no shared time axis
            if ax.get_xlabel() or (alone and not hasattr(ax, "_colorbar")):
                assert re.search(r"\w.*\[.+\]", ax.get_xlabel()), (name, ax.get_xlabel())
        path = save_figure(f, tmp_path / name, dpi=40)
        assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and path.stat().st_size > 5_000


def test_cli_stability(tmp_path, capsys):
    assert main(["stability", "--lining", "D", "--clamp-load", "2000", "--slip-speed", "1",
                 "--slip-speed", "5", "--output-rate", "200", "--quiet"]) == 0
    out = capsys.readouterr().out
    assert "Eq. 1-2 at F_n = 2000 N" in out and "0.00-9.67 m/s" in out
    lin = st.linearise(cj.paper_parameters("D"), 1.0, 2000.0)
    assert f"{lin.growth_rate:+.3f}" in out and "linear amplification" in out
    out_dir = tmp_path / "st"
    assert main(["stability", "--lining", "B", "--out", str(out_dir), "--no-sensitivity",
                 "--output-rate", "200", "--dpi", "40", "--quiet"]) == 0
    data = json.loads((out_dir / "stability.json").read_text())
    assert data["lining"] == "B" and data["criterion"]["unstable_ranges_m_per_s"][0][1] == \
        pytest.approx(4.0, abs=1e-6)
    for name in data["figures"]:
        assert (out_dir / name).stat().st_size > 5_000
    assert main(["stability", "--clamp-load", "-3", "--quiet"]) == 2
    assert "--clamp-load" in capsys.readouterr().err


def test_cli_stability_defaults_show_the_criterion(capsys):
    # Issue 11: at the full clamp load every row was "capped" (friction torque above the engine's
    # cap, the slope does not act). The default load is below the cap, so Eq. 1-2 decide: rows
    # below the mu-v peak (dmu/dv < 0) grow, rows above it decay.
    assert main(["stability", "--output-rate", "200", "--quiet"]) == 0
    out = capsys.readouterr().out
    p = cj.paper_parameters()
    fn = st.default_clamp_load(p)
    R, n = p.clutch.mean_radius, p.clutch.friction_faces
    assert fn < p.clutch.max_clamp_load and n * R * 0.371 * fn < p.engine.torque_cap
    assert f"at F_n = {fn:g} N" in out
    table = out.split("slip root [1/s]")[1].split("\n\n")[0].strip().splitlines()
    rows = [ln.split() for ln in table]
    assert len(rows) >= 5 and all(r[3] != "capped" for r in rows)
    slipping = [(float(r[2]), float(r[5])) for r in rows if r[3] == "slipping"]
    assert any(m < 0 and g > 0 for m, g in slipping)  # unstable (Eq. 2)
    assert any(m > 0 and g < 0 for m, g in slipping)  # stable (Eq. 1)
    assert "capped: the friction torque" not in out
