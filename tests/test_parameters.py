"""Parameter groups: paper values, validation messages, overrides and round trips."""

import dataclasses
import math

import numpy as np
import pytest

import clutchjudder as cj
from clutchjudder import ParameterError

DEG = math.pi / 180


def test_paper_values_in_si():
    p = cj.paper_parameters("B")
    assert p.lining.coefficients == (-0.00010, 0.0034, -0.0224, 0.3961)
    assert p.initial.flywheel_speed == pytest.approx(104.72, abs=5e-3)  # 1000 rpm
    assert p.damper.stiffness_drive_2 == pytest.approx(20 / DEG)
    assert p.damper.break_angle_coast == pytest.approx(-2 * DEG)
    assert p.compliances.input_shaft.stiffness == pytest.approx(150 / DEG)
    assert p.clutch.max_clamp_load == 6000.0 and p.clutch.cushion_travel == 0.7e-3
    assert p.stiffness_reading == "paper-7hz"
    assert cj.paper_parameters(stiffness_reading="as-printed").compliances.tyres.stiffness \
        == pytest.approx(700 / DEG / (3.89 * 4.56) ** 2)


@pytest.mark.parametrize("lining", ["A", "A-const", "B", "C", "D"])
def test_every_paper_lining_builds(lining):
    p = cj.paper_parameters(lining)
    assert p.lining.name == lining
    assert p.lining.mu(0.0) == pytest.approx(cj.PAPER_LININGS[lining][3])


@pytest.mark.parametrize(
    ("changes", "field", "fragment"),
    [
        ({"inertias.hub": -1.0}, "inertias.hub", "> 0"),
        ({"inertias.flywheel": 0.0}, "inertias.flywheel", "> 0"),
        ({"inertias.disc": float("nan")}, "inertias.disc", "finite"),
        ({"compliances.tyres.stiffness": -5.0}, "compliances.tyres.stiffness", "> 0"),
        ({"compliances.propeller_shaft.damping": -0.1}, "compliances.propeller_shaft.damping",
         ">= 0"),
        ({"damper.break_angle_coast": 0.01}, "damper.break_angle_coast", "< 0"),
        ({"clutch.max_clamp_load": float("inf")}, "clutch.max_clamp_load", "finite"),
        ({"solver.rtol": 1.0}, "solver.rtol", "1e-14"),
        ({"clutch.mean_radius": "wide"}, "clutch.mean_radius", "number"),
    ],
)
def test_bad_values_name_field_value_and_range(changes, field, fragment):
    with pytest.raises(ParameterError) as err:
        cj.paper_parameters().replace(**changes)
    assert err.value.field == field
    assert field in str(err.value) and fragment in str(err.value)
    assert isinstance(err.value, ValueError)


def test_non_monotone_cushion_curve_is_rejected():
    curve = ((0, 0), (0.3, 0.2), (0.6, 0.15), (1, 1))
    with pytest.raises(ParameterError, match=r"clutch.cushion_curve\[2\].*monotone"):
        cj.paper_parameters().replace(**{"clutch.cushion_curve": curve})


def test_cushion_curve_must_span_zero_to_one():
    with pytest.raises(ParameterError, match="clutch.cushion_curve"):
        cj.Clutch(cushion_curve=((0, 0), (0.5, 0.5)))


def test_unknown_lining_and_reading():
    with pytest.raises(ParameterError, match="lining = 'E'"):
        cj.paper_parameters("E")
    with pytest.raises(ParameterError, match="stiffness_reading"):
        cj.paper_parameters("A", stiffness_reading="wrong")


def test_friction_negative_in_slip_range_is_rejected():
    # mu = 0.4 - 0.1 v crosses zero at 4 m/s, inside the 10.5 m/s slip range of the paper.
    bad = cj.FrictionMaterial(name="bad", coefficients=(-0.1, 0.4))
    with pytest.raises(ParameterError, match=r"lining = 'bad'.*mu\(v\) must be >= 0"):
        cj.paper_parameters().replace(lining=bad)


def test_cushion_longer_than_plate_travel_is_rejected():
    with pytest.raises(ParameterError, match="clutch.cushion_travel"):
        cj.paper_parameters().replace(**{"clutch.cushion_travel": 5e-3})


def test_unknown_dotted_name():
    with pytest.raises(ParameterError, match="clutch.radius"):
        cj.paper_parameters().replace(**{"clutch.radius": 0.1})
    with pytest.raises(ParameterError, match="gearbox_box"):
        cj.paper_parameters().replace(**{"gearbox_box.x": 1})


def test_replace_is_a_copy_and_frozen():
    p = cj.paper_parameters("A")
    q = p.replace(**{"clutch.max_clamp_load": 5400.0, "compliances.tyres.damping": 2.0},
                  lining="C")
    assert p.clutch.max_clamp_load == 6000.0 and q.clutch.max_clamp_load == 5400.0
    assert q.compliances.tyres.damping == 2.0 and p.compliances.tyres.damping == 0.0
    assert q.lining.name == "C" and q.get("clutch.max_clamp_load") == 5400.0
    with pytest.raises(AttributeError):
        p.clutch.max_clamp_load = 1.0  # type: ignore[misc]


def test_dict_round_trip_is_exact():
    p = cj.paper_parameters("D", "as-printed").replace(**{"damper.damping": 0.3})
    q = cj.ClutchParameters.from_dict(p.to_dict())
    assert q == p
    with pytest.raises(ParameterError, match="clutch.colour"):
        d = p.to_dict()
        d["clutch"]["colour"] = "red"
        cj.ClutchParameters.from_dict(d)


def test_toml_round_trip(tmp_path):
    lining = cj.FrictionMaterial.from_table([0, 2, 5, 10], [0.42, 0.40, 0.39, 0.40], name="meas")
    p = cj.paper_parameters("B").replace(lining=lining, **{"engine.torque_cap": 250.0})
    path = cj.save_parameters(p, tmp_path / "clutch.toml")
    text = path.read_text()
    assert "[clutch]" in text and "# [N]" in text  # units as comments
    assert cj.load_parameters(path) == p


def test_toml_partial_file_takes_paper_defaults(tmp_path):
    f = tmp_path / "mine.toml"
    f.write_text('name = "mine"\n[clutch]\nmax_clamp_load = 5000.0\n[lining]\nname = "B"\n'
                 "coefficients = [-0.0001, 0.0034, -0.0224, 0.3961]\n")
    p = cj.load_parameters(f)
    assert p.clutch.max_clamp_load == 5000.0 and p.inertias == cj.paper_parameters().inertias


def test_describe_has_unit_and_source_for_every_number():
    rows = cj.paper_parameters().describe()
    names = {r["name"] for r in rows}
    assert {"inertias.hub", "clutch.max_clamp_load", "compliances.tyres.stiffness",
            "damper.break_angle_drive", "engagement.release_time"} <= names
    for r in rows:
        assert r["unit"] and r["source"], r


def test_initial_state_layout():
    y = cj.paper_parameters().initial_state()
    assert y.shape == (14,) and y[0] == pytest.approx(104.72, abs=5e-3)
    assert np.all(y[1:] == 0)


def test_changed_stiffness_is_reported_as_custom_reading():
    p = cj.paper_parameters("A", "as-printed")
    assert p.stiffness_reading == "as-printed"
    q = p.replace(**{"compliances.tyres.stiffness": 3000.0})
    assert q.stiffness_reading == "custom"
    # damping does not change the reading
    assert p.replace(**{"compliances.tyres.damping": 1.0}).stiffness_reading == "as-printed"


def test_solver_order_option():
    with pytest.raises(ParameterError, match="solver.max_order"):
        cj.paper_parameters().replace(**{"solver.max_order": 2.5})
    r = cj.simulate(cj.paper_parameters("C").replace(**{"solver.max_order": 3}),
                    output_rate_hz=100)
    assert r.metrics["locked_up"]


def test_solver_only_replace_equals_the_validated_path():
    # replace() of solver options alone must give what replacing the group does, validated
    p = cj.paper_parameters("B").replace(**{"clutch.max_clamp_load": 5000.0})
    fast = p.replace(**{"solver.rtol": 1e-5, "solver.method": "imex"})
    full = dataclasses.replace(p, solver=dataclasses.replace(p.solver, rtol=1e-5, method="imex"))
    assert fast == full and fast.to_dict() == full.to_dict()
    assert p.solver.rtol == 1e-6  # the original is untouched
    with pytest.raises(ParameterError, match="solver.method"):
        p.replace(**{"solver.method": "rk4"})


def test_damper_breakpoints_lie_on_the_damper_curve():
    # breakpoints() writes the torques at the breaks directly; torque() is Eq. 5 itself
    rng = np.random.default_rng(3)
    base = cj.paper_parameters("B")
    for symmetric in (True, False):
        for _ in range(10):
            k = rng.uniform(0.5, 20.0, 4) / cj.parameters.DEG
            kw = {"damper.stiffness_drive_1": k[0], "damper.stiffness_drive_2": k[1],
                  "damper.stiffness_coast_1": k[0] if symmetric else k[2],
                  "damper.stiffness_coast_2": k[3],
                  "damper.break_angle_drive": rng.uniform(0.5, 8.0) * cj.parameters.DEG,
                  "damper.break_angle_coast": -rng.uniform(0.5, 8.0) * cj.parameters.DEG}
            d = base.replace(**kw).damper
            angles, torques, stiff = d.breakpoints()
            assert len(angles) == (2 if symmetric else 3) and len(stiff) == len(angles) + 1
            np.testing.assert_allclose(torques, d.torque(angles), rtol=1e-15, atol=1e-12)


def test_replace_says_so_in_the_name():
    p = cj.paper_parameters("B")
    q = p.replace(**{"clutch.max_clamp_load": 5400.0})
    assert q.name == f"{p.name} (modified: clutch.max_clamp_load)"
    assert p.name == cj.paper_parameters("B").name == "paper lining B (paper-7hz)"
    assert q.replace(lining="A").name == f"{p.name} (modified: clutch.max_clamp_load, lining)"
    assert p.replace(**{"solver.t_end": 3.0}).name == p.name  # how it is solved, not the clutch
    assert q.replace(name="mine").name == "mine"
    many = p.replace(**{k: v for k, v in [("clutch.max_clamp_load", 5400.0), ("vehicle.mass", 2000.0),
                                         ("engine.torque_cap", 150.0), ("inertias.hub", 0.01)]})
    assert many.name == f"{p.name} (modified: 4 parameters)"
    r0 = cj.simulate(p, output_rate_hz=200)
    r1 = cj.simulate(p.replace(**{"clutch.max_clamp_load": p.clutch.max_clamp_load}), output_rate_hz=200)
    assert r1.params.name.endswith("(modified: clutch.max_clamp_load)")
    assert r0.metrics["judder_torque_pp_Nm"] == r1.metrics["judder_torque_pp_Nm"]
