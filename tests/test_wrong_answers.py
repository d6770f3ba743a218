"""No wrong answer marked ok (issue 10): the integrator's mode agrees with the state on every
row, mu >= 0 wherever it is used, and randomised engagements agree with two independent
tight-tolerance methods. Reproducers of the failures the fuzz found are kept here."""

import numpy as np
import pytest
from _fuzz import random_engagement, random_engagements

import clutchjudder as cj
from clutchjudder.batch import run_batch

SPEEDS = slice(1, 8)


def check_rows(r: cj.Result) -> None:
    """Every row: damper stage against the twist, friction region against the slip, mu >= 0."""
    p = r.params
    angles = p.damper.breakpoints()[0]
    twist = r.column("twist_damper")
    stage = r.column("damper_stage").astype(int)
    # a twist within 1e-12 rad of a break belongs to either stage (the switching tolerance)
    lo = np.searchsorted(angles, twist - 1e-12, side="right")
    hi = np.searchsorted(angles, twist + 1e-12, side="right")
    bad = (stage < lo) | (stage > hi)
    assert not bad.any(), f"damper stage disagrees with the twist at t = {r.t[bad][:3]}"
    loaded = r.column("clamp_load") > 0
    assert (r.column("mu")[loaded] >= 0).all()
    slip = r.column("speed_flywheel") - r.column("speed_disc")
    region = r.column("friction_region").astype(int)
    tol = 1e-9 * (1 + np.abs(r.column("speed_flywheel")))
    if p.clutch.friction_model == "karnopp":
        w0 = p.clutch.karnopp_band
        ok = np.where(region == 1, slip >= w0 - tol,
                      np.where(region == -1, slip <= -w0 + tol, np.abs(slip) <= w0 + tol))
    else:
        ok = np.where(region == 1, slip >= -tol, np.where(region == -1, slip <= tol,
                                                           np.abs(slip) <= tol))
    assert ok.all(), f"friction region disagrees with the slip at t = {r.t[~ok][:3]}"


# ---- reproducers ---------------------------------------------------------------------------

ISSUE_10_1 = {
    "inertias.flywheel": 0.9255728804610301, "inertias.disc": 0.08409167722109331,
    "inertias.hub": 0.0020463900340536106, "inertias.gearbox": 0.0012700871054065897,
    "inertias.differential": 0.003269736321606996, "inertias.wheels": 0.008455211122126648,
    "inertias.vehicle": 0.5177845729057498,
    "compliances.input_shaft.stiffness": 7094.0971526715075,
    "compliances.propeller_shaft.stiffness": 198.32720819292513,
    "compliances.half_shafts.stiffness": 640.0701267544109,
    "compliances.tyres.stiffness": 2270.044191775004,
    "damper.stiffness_drive_1": 124.888139021314, "damper.stiffness_drive_2": 1545.995904904734,
    "damper.stiffness_coast_1": 119.18068076845057, "damper.stiffness_coast_2": 1108.536510011465,
    "clutch.max_clamp_load": 5761.917736890919, "engagement.release_time": 6.73781098890082,
    "solver.t_end": 9.0}


def test_a_damper_stage_left_and_reentered_within_a_quarter_step_is_not_lost():
    # The twist crosses the last break down at 5.90225 s and back up 0.16 ms later. The zero
    # of the switching function at the restart made it inactive, and the re-crossing was lost:
    # 707 rows in the wrong stage (125 instead of 1546 N m/rad), speeds 55-74 rad/s off.
    lining = cj.FrictionMaterial(name="B*", coefficients=(
        -0.00013170821084080583, 0.002396048517454618, -0.022332639699268745, 0.2925380807390477))
    p = cj.paper_parameters("B").replace(lining=lining, **ISSUE_10_1)
    r = cj.simulate(p)
    check_rows(r)
    stages = [(round(e.t, 5), e.value) for e in r.events if e.kind == "damper_stage"]
    assert (5.90225, 2) in stages and (5.9024, 3) in stages
    for method in ("erk", "imex"):
        ref = cj.simulate(p.replace(**{"solver.method": method}), rtol=1e-10, atol=1e-12)
        assert np.abs(r.data[:, SPEEDS] - ref.data[:, SPEEDS]).max() < 1e-3, method


def test_a_lining_negative_at_a_slip_speed_reached_fails_naming_it():
    # Checked for mu >= 0 only up to 1.05x the initial slip, this one was integrated with mu
    # down to -0.16 at 14.4 m/s and returned normally.
    lining = cj.FrictionMaterial(name="x", coefficients=(-0.000142, 0.00203, -0.0293, 0.267))
    p = cj.paper_parameters("A").replace(lining=lining, **{
        "inertias.disc": 0.0495, "inertias.hub": 0.00289, "inertias.vehicle": 0.458,
        "engagement.release_time": 5.81, "solver.t_end": 9.0})
    for method in ("auto", "erk", "bdf"):
        with pytest.raises(cj.IntegrationError, match="NEGATIVE_FRICTION") as e:
            cj.simulate(p.replace(**{"solver.method": method}))
        assert "11.03" in str(e.value) and "'x'" in str(e.value)
        v = 11.0366
        assert abs(lining.mu(v)) < 1e-4  # the core stopped where the law reaches zero
    out = run_batch([p])
    assert not out.ok[0] and out.flag_name[0] == "NEGATIVE_FRICTION" and "m/s" in out.message[0]


def test_a_holding_torque_grazing_the_capacity_does_not_hang_the_run():
    # Stick-slip fuzz sample (seed 2, #1707): the holding torque touches the capacity by
    # 1e-3 N m at 6.0377 s; the break-away's slip rounding (1e-12 rad/s) then crossed back
    # at the same instant without end (a hang), where erk and imex break away at 6.0455 s.
    p = random_engagements(1708, 2, **{"clutch.friction_model": "stick-slip"})[1707]
    r = cj.simulate(p)
    check_rows(r)
    ref = cj.simulate(p.replace(**{"solver.method": "erk"}), rtol=1e-10, atol=1e-12)
    assert r.metrics["reslips"] == ref.metrics["reslips"]
    assert abs(r.lockup_time - ref.lockup_time) < 1e-6


def test_too_many_events_says_why():
    out = run_batch([cj.paper_parameters().replace(**{"solver.max_events": 3})])
    assert out.flag_name[0] == "TOO_MANY_EVENTS" and "solver.max_events" in out.message[0]


@pytest.mark.parametrize("lining", ["A", "B"])
def test_the_forced_phase_is_held_to_rtol(lining):
    # The slip under the load (the collocated friction): lock-up time and speeds up to it
    # against Verner at rtol 1e-13, for tight tolerances, where the step acceptance decides.
    # Measured: lock-up 3e-12 .. 2e-13 s, speeds 1.4e-8 .. 9e-10 rad/s (A, B).
    p = cj.paper_parameters(lining)
    ref = cj.simulate(p.replace(**{"solver.method": "erk"}), rtol=1e-13, atol=1e-15)
    before = ref.t <= ref.lockup_time
    for rtol, lock_bound, speed_bound in ((1e-8, 3e-11, 6e-8), (1e-9, 3e-12, 8e-9), (1e-10, 1e-12, 6e-9)):
        r = cj.simulate(p, rtol=rtol, atol=1e-2 * rtol)
        assert abs(r.lockup_time - ref.lockup_time) < lock_bound, rtol
        assert np.abs(r.data[before, SPEEDS] - ref.data[before, SPEEDS]).max() < speed_bound, rtol


def test_the_band_before_the_release_is_as_accurate_as_the_slip():
    # Lock-up before the release ends: the uncapped band under a changing load was integrated
    # by Runge-Kutta at the user's rtol (1e-3 rad/s off); it is the forced exponential phase now.
    rng = np.random.default_rng(11)
    checked = 0
    while checked < 4:
        try:
            p = random_engagement(rng, t_end=9.0)
            r = cj.simulate(p)
        except (cj.ParameterError, cj.IntegrationError):
            continue
        release = p.engagement.release_time
        if not r.lockup_time < release - 0.02:
            continue
        ref = cj.simulate(p.replace(**{"solver.method": "erk"}), rtol=1e-11, atol=1e-13)
        band = (r.t >= r.lockup_time) & (r.t <= release)
        assert np.abs(r.data[band, SPEEDS] - ref.data[band, SPEEDS]).max() < 5e-6
        checked += 1


# ---- the fuzz -------------------------------------------------------------------------------

FUZZ = 200


@pytest.fixture(scope="module")
def fuzz_karnopp():
    return random_engagements(FUZZ, 20101216)


@pytest.mark.parametrize("model", ["karnopp", "stick-slip"])
def test_fuzz_every_ok_row_is_consistent(model):
    params = random_engagements(FUZZ // 2 if model == "stick-slip" else FUZZ, 20101216,
                                **{"clutch.friction_model": model})
    ok = 0
    for p in params:
        try:
            r = cj.simulate(p)
        except cj.IntegrationError as e:
            # a failure must say why, and only a lining negative where it is used may fail
            assert e.flag == "NEGATIVE_FRICTION" and "m/s" in str(e), str(e)
            continue
        assert np.isfinite(r.data).all()
        check_rows(r)
        ok += 1
    assert ok >= 0.9 * len(params)


def test_fuzz_sample_against_two_tight_methods(fuzz_karnopp):
    # Every 25th sample: lock-up, re-slips and the judder metrics against erk and imex at
    # rtol 1e-10, which agree with each other; the final speeds to engineering accuracy (a
    # grazing re-slip late in the run moves by milliseconds for a 1e-7 rad/s difference).
    for p in fuzz_karnopp[::25]:
        try:
            r = cj.simulate(p)
        except cj.IntegrationError:
            continue
        refs = [cj.simulate(p.replace(**{"solver.method": m}), rtol=1e-10, atol=1e-12)
                for m in ("erk", "imex")]
        for ref in refs:
            assert abs(r.lockup_time - ref.lockup_time) < 1e-6
            assert r.metrics["reslips"] == ref.metrics["reslips"]
            for name in ("judder_frequency_hz", "judder_torque_pp_Nm"):
                if name in r.metrics and np.isfinite(r.metrics[name]):
                    assert r.metrics[name] == pytest.approx(ref.metrics[name], rel=1e-3, abs=1e-6), name
            assert np.abs(r.data[-1, SPEEDS] - ref.data[-1, SPEEDS]).max() < 0.1
