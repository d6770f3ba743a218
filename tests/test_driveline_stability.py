"""Linearised stability of any driveline (clutchjudder.stability.linearise_driveline, issue
12): the paper preset against the paper's own linearisation, critical slopes, random
drivelines and a simulated dual-clutch launch against the native core's Jacobian, bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest
from test_driveline_modes import _match, _nonzero, random_driveline  # noqa: I001

import clutchjudder as cj
from clutchjudder import ParameterError, _core
from clutchjudder import driveline as D
from clutchjudder import stability as st
from clutchjudder.driveline_modes import compliance_stages

PAPER_STAGE = {"drive-1": 1, "drive-2": 2, "coast-2": 0}


def _rel(a, b):
    return float(np.max(np.abs(np.asarray(a) - np.asarray(b)) / np.abs(np.asarray(b))))


# ---- the paper preset against stability.linearise --------------------------------------------
@pytest.mark.parametrize("lining", ["A", "B", "D"])
@pytest.mark.parametrize("v, fn, stage, c_int", [
    (2.0, 1000.0, "drive-2", 0.0),    # slipping, negative slope (B: unstable judder mode)
    (6.0, 800.0, "drive-1", 0.0),
    (1.0, 800.0, "drive-2", 3.0),     # with a damper across the faces
    (0.005, 1000.0, "drive-2", 0.0),  # inside the Karnopp band
    (9.0, 600.0, "coast-2", 0.5),
])
def test_paper_preset_equals_the_paper_linearisation(lining, v, fn, stage, c_int):
    params = cj.paper_parameters(lining)
    d = D.paper_driveline(lining)
    ref = st.linearise(params, v, fn, damper_stage=stage, interface_damping=c_int)
    mine = st.linearise_driveline(d, {"clutch": (v, fn)}, stages={"damper": PAPER_STAGE[stage]},
                                  interface_damping={"clutch": c_int} if c_int else None)
    cl = mine.clutches["clutch"]
    assert cl.state == ref.friction_state
    assert cl.friction_damping == pytest.approx(ref.friction_damping + c_int, rel=1e-12)
    assert len(mine.eigenvalues) == len(ref.eigenvalues) == 11
    assert _match(mine.eigenvalues, ref.eigenvalues) < 1e-9
    assert mine.growth_rate == pytest.approx(ref.max_oscillatory_growth, rel=1e-9, abs=1e-11)
    assert mine.max_real_root == pytest.approx(ref.slip_root, rel=1e-9)
    assert mine.modes[0].imag / (2 * np.pi) == pytest.approx(ref.frequency_hz, rel=1e-9)


def test_paper_capped_clutch_has_no_slope():
    # capped: c_f = 0, flywheel and driven side each conserve their momentum; the paper's
    # 11 roots hold one exact zero more than the driveline analysis reports
    params = cj.paper_parameters("B")
    ref = st.linearise(params, 5.0, 3000.0)
    mine = st.linearise_driveline(D.paper_driveline("B"), {"clutch": (5.0, 3000.0)},
                                  stages={"damper": 2})
    assert ref.friction_state == mine.clutches["clutch"].state == "capped"
    assert len(mine.eigenvalues) == 10
    assert _match(mine.eigenvalues, _nonzero(ref.eigenvalues, 1e-12)) < 1e-9
    assert math.isnan(mine.clutches["clutch"].critical_slope)


def test_critical_slope_is_exact_for_a_damper_across_the_clutch():
    # with no other damping the modes are neutral where z R^2 F_n dmu/dv + c_t = 0
    d = D.paper_driveline("B")
    for c_t, fn in ((3.0, 800.0), (10.0, 2500.0), (0.0, 1000.0)):
        s = st.linearise_driveline(d, {"clutch": (1.0, fn)}, stages={"damper": 2},
                                   interface_damping={"clutch": c_t} if c_t else None)
        exact = -c_t / (2 * 0.1 ** 2 * fn)
        assert s.clutches["clutch"].critical_slope == pytest.approx(exact, rel=1e-8, abs=1e-12)
        assert s.critical_slopes == {"clutch": s.clutches["clutch"].critical_slope}


def test_critical_slope_with_driveline_damping_is_the_sign_change():
    params = cj.paper_parameters("B").replace(**{"compliances.propeller_shaft.damping": 0.5,
                                                 "damper.damping": 0.2})
    d = D.Driveline.from_parameters(params)
    s = st.linearise_driveline(d, {"clutch": (2.0, 1000.0)}, stages={"damper": 2})
    crit = s.clutches["clutch"].critical_slope
    # close to Eq. 2's light-damping boundary -c_eq / F_n, and exactly where the paper's
    # linearisation changes sign
    assert crit == pytest.approx(-st.equivalent_damping(params) / 1000.0, rel=2e-3)
    above = st.linearise(params, 2.0, 1000.0, dmu_dv=crit * (1 - 1e-6)).max_oscillatory_growth
    below = st.linearise(params, 2.0, 1000.0, dmu_dv=crit * (1 + 1e-6)).max_oscillatory_growth
    assert below > 0 > above
    assert s.clutches["clutch"].margin == pytest.approx(float(params.lining.dmu_dv(2.0)) - crit)
    assert s.stable == (s.clutches["clutch"].margin > 0)


# ---- random drivelines against the native Jacobian ------------------------------------------
@pytest.mark.parametrize("seed", range(12))
def test_random_driveline_against_the_native_jacobian(seed):
    rng = np.random.default_rng(2000 + seed)
    d = random_driveline(rng, damping=True)
    red = d.reduce()
    model = _core.DrivelineModel(d.native_spec())
    y = np.array(model.initial_state(), dtype=float)
    y[:len(red.bodies)] = rng.uniform(-150.0, 150.0, len(red.bodies))
    stages = {c.name: int(rng.integers(0, len(c.stiffness))) for c in red.compliances}
    ops, states, regions = {}, {}, []
    for i, cl in enumerate(red.clutches):
        slip = y[cl.first] - cl.ratio * y[cl.second]
        if i == 0 or rng.random() < 0.5:
            fn = float(model.load(i, 1.0))
            v = cl.element.radius * abs(cl.scale * slip)
            assert v > cl.element.radius * cl.element.band_speed
            ops[cl.name] = (v, fn)
            states[cl.name] = "slipping"
            regions.append(1 if slip > 0 else -1)
        else:
            states[cl.name] = "locked"
            regions.append(2)
    s = st.linearise_driveline(d, ops, {k: v for k, v in states.items() if v != "slipping"},
                               stages=stages)
    assert all(s.clutches[k].state == "slipping" for k in ops)
    mode = (regions, [False] * len(regions), [stages[c.name] for c in red.compliances])
    A, _ = model.linearise(mode, 1.0, y)
    lam = np.linalg.eigvals(A)
    assert _match(s.eigenvalues, _nonzero(lam)) < 1e-7
    # the critical slope (first clutch slipping alone, the others locked): the growth rate
    # changes sign there
    name = red.clutches[0].name
    v, fn = ops[name]
    alone = {k: "locked" for k in states if k != name}
    crit = st.linearise_driveline(d, {name: (v, fn)}, alone, stages=stages).clutches[name].critical_slope
    if math.isfinite(crit):
        step = 1e-5 * max(abs(crit), 1e-3)
        below = st.linearise_driveline(d, {name: (v, fn, crit - step)}, alone, stages=stages,
                                       critical=False).growth_rate
        above = st.linearise_driveline(d, {name: (v, fn, crit + step)}, alone, stages=stages,
                                       critical=False).growth_rate
        assert below > 0 and above <= 1e-9


# ---- from a simulated engagement --------------------------------------------------------------
@pytest.fixture(scope="module")
def launch():
    d = D.preset("dual-clutch-launch")
    return d, cj.simulate(d, output_rate_hz=200.0)


def test_operating_point_from_a_dual_clutch_launch(launch):
    d, r = launch
    red = d.reduce()
    model = r.native_model
    for t in (0.4, 2.0):
        i = int(np.argmin(np.abs(r.t - t)))
        ops, states, stages = st.operating_point_from_result(r, t)
        regions = [int(r.column(f"region_{c.name}")[i]) for c in red.clutches]
        for c, reg in zip(red.clutches, regions, strict=True):
            fn = r.column(f"normal_force_{c.name}")[i]
            assert states[c.name] == ("free" if fn <= 0 else "locked" if reg == 2 else "slipping")
            if states[c.name] == "slipping":
                assert ops[c.name].slip_speed == pytest.approx(
                    c.element.radius * abs(r.column(f"slip_{c.name}")[i]))
        s = st.linearise_driveline_at(r, t)
        assert s.stages == stages
        for k, v in states.items():
            assert s.clutches[k].state in (("slipping", "capped", "band") if v == "slipping" else (v,))
        y = np.zeros(model.n_states)
        y[:len(red.bodies)] = [r.column(f"speed_{b.name}")[i] for b in red.bodies]
        caps = [bool(r.column(f"capped_{c.name}")[i] > 0.5) for c in red.clutches]
        A, _ = model.linearise((regions, caps, [stages[c.name] for c in red.compliances]), r.t[i], y)
        assert _match(s.eigenvalues, _nonzero(np.linalg.eigvals(A))) < 1e-7
        assert s.to_dict()["clutches"].keys() == {c.name for c in red.clutches}


# ---- bad input -------------------------------------------------------------------------------
def test_bad_input_names_the_clutch_or_state(launch):
    d, r = launch
    ok = {"odd_clutch": (3.0, 1000.0)}
    with pytest.raises(ParameterError, match="operating_points.nope"):
        st.linearise_driveline(d, {"nope": (1.0, 100.0)})
    with pytest.raises(ParameterError, match=r"clutches.even_clutch = 'open'"):
        st.linearise_driveline(d, ok, {"even_clutch": "open"})
    with pytest.raises(ParameterError, match="clutches.nope"):
        st.linearise_driveline(d, ok, {"nope": "locked"})
    with pytest.raises(ParameterError, match="operating_points.even_clutch"):
        st.linearise_driveline(d, ok, {"even_clutch": "slipping"})
    with pytest.raises(ParameterError, match="clutches.odd_clutch"):
        st.linearise_driveline(d, ok, {"odd_clutch": "locked"})
    with pytest.raises(ParameterError, match="interface_damping.even_clutch"):
        st.linearise_driveline(d, ok, interface_damping={"even_clutch": 1.0})
    with pytest.raises(ParameterError, match="clutches.odd_clutch.normal_force"):
        st.linearise_driveline(d, {"odd_clutch": (3.0, -1.0)})
    with pytest.raises(ParameterError, match="operating_points.odd_clutch"):
        st.linearise_driveline(d, {"odd_clutch": 3.0})  # type: ignore[dict-item]
    with pytest.raises(ParameterError, match="stages.tyres"):
        st.linearise_driveline(d, ok, stages={"tyres": 5})
    with pytest.raises(ParameterError, match="^t = "):
        st.operating_point_from_result(r, 99.0)
    with pytest.raises(ParameterError, match="result"):
        st.operating_point_from_result(cj.simulate(cj.paper_parameters("A"), output_rate_hz=50.0), 1.0)
    assert compliance_stages(d) == {c.name: 0 for c in d.reduce().compliances}
