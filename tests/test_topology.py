"""Tables 1-3 as data and the 7-DOF model derived from them (clutchjudder.topology; MODEL.md 1, 2.1)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from clutchjudder import ClutchParameters, ParameterError, paper_parameters
from clutchjudder import topology as tp

# MODEL.md 1: printed reduced inertias [kg m^2], with their printed number of decimals.
PRINTED_INERTIAS = {
    "flywheel": (1.32, 2), "disc": (0.065, 3), "hub": (0.00251, 5), "gearbox": (0.002, 3),
    "differential": (0.003, 3), "wheels": (0.0064, 4), "vehicle": (0.67, 2),
}

# MODEL.md 2.1: reduced stiffnesses [N m/deg] with their printed number of decimals.
PRINTED_STIFFNESS = {
    "paper-7hz": {"input_shaft": (150.0, 0), "propeller_shaft": (2.875, 3),
                  "half_shafts": (17.84, 2), "tyres": (46.26, 2)},
    "as-printed": {"input_shaft": (150.0, 0), "propeller_shaft": (2.875, 3),
                   "half_shafts": (0.858, 3), "tyres": (2.225, 3)},
}

PER_RAD_TO_PER_DEG = math.pi / 180.0


def test_table_1_has_21_parts():
    assert len(tp.PARTS) == 21
    assert [p.number for p in tp.PARTS] == list(range(1, 22))
    assert len({p.name for p in tp.PARTS}) == 21


def test_table_2_constraints_sum_to_113():
    assert len(tp.CONSTRAINTS) == 27
    assert sum(c.count for c in tp.CONSTRAINTS) == 113
    names = {p.name for p in tp.PARTS}
    for c in tp.CONSTRAINTS:  # every joint connects parts of Table 1
        assert c.part_i in names and c.part_j in names


def test_gruebler_kutzbach_gives_7():
    # Eq. 9: DOF = 6 (21 - 1) - 113 = 7.
    assert tp.degrees_of_freedom() == 7
    assert tp.degrees_of_freedom(21, 113) == 7
    assert tp.degrees_of_freedom() == len(tp.BODIES)


def test_every_body_has_parts_and_inertia():
    for b in tp.BODIES:
        assert any(p.body == b and p.inertia for p in tp.PARTS), b
    # The parts outside the 7 bodies are the actuation train and the ground: no inertia.
    for p in tp.PARTS:
        if p.body is None:
            assert p.inertia is None


@pytest.mark.parametrize("body", tp.BODIES)
def test_reduced_inertias_match_model_md_1(body):
    value, decimals = PRINTED_INERTIAS[body]
    assert round(tp.reduced_inertias()[body], decimals) == value


def test_reduced_inertia_formula():
    # Eqs. 3-4: J / i^2 with i = 3.89 after the gearbox, 3.89 x 4.56 after the differential.
    J = tp.reduced_inertias()
    assert J["flywheel"] == pytest.approx(1.0 + 0.25 + 0.03 + 0.04)
    assert J["hub"] == pytest.approx(0.00001 + 0.0025)
    assert J["differential"] == pytest.approx(0.045 / 3.89**2)
    assert J["wheels"] == pytest.approx(2.0 / (3.89 * 4.56) ** 2)
    assert J["vehicle"] == pytest.approx(210.0 / (3.89 * 4.56) ** 2)
    # The text's i_dif = 4.11 does not reproduce Table 1's 0.0064 (MODEL.md 1).
    assert round(tp.reduced_inertias(differential_ratio=4.11)["wheels"], 4) != 0.0064


@pytest.mark.parametrize("reading", tp.STIFFNESS_READINGS)
def test_reduced_stiffnesses_match_model_md_2_1(reading):
    k = tp.reduced_stiffnesses(reading)
    assert set(k) == set(PRINTED_STIFFNESS[reading])
    assert tuple(k) == tp.COMPLIANCES[1:]  # chain order, the damper excluded
    for name, (value, decimals) in PRINTED_STIFFNESS[reading].items():
        assert round(k[name] * PER_RAD_TO_PER_DEG, decimals) == value, name


def test_readings_differ_only_after_the_differential():
    a, b = tp.reduced_stiffnesses("paper-7hz"), tp.reduced_stiffnesses("as-printed")
    assert a["input_shaft"] == b["input_shaft"]
    assert a["propeller_shaft"] == b["propeller_shaft"]
    for name in ("half_shafts", "tyres"):
        assert a[name] / b[name] == pytest.approx(4.56**2)


@pytest.mark.parametrize("reading", tp.STIFFNESS_READINGS)
def test_paper_parameters_are_derived_from_the_tables(reading):
    p = paper_parameters(stiffness_reading=reading)
    J = tp.reduced_inertias()
    np.testing.assert_array_equal(p.inertias.as_array(), [J[b] for b in tp.BODIES])
    k = tp.reduced_stiffnesses(reading)
    for name, value in k.items():
        assert getattr(p.compliances, name).stiffness == value, name
    assert p.stiffness_reading == reading
    assert reading in p.name


def test_default_parameters_use_the_paper_7hz_reading():
    default = ClutchParameters()
    paper = paper_parameters()
    assert default.stiffness_reading == "paper-7hz"
    np.testing.assert_array_equal(default.inertias.as_array(), paper.inertias.as_array())
    assert default.compliances == paper.compliances


def test_unknown_reading_raises():
    with pytest.raises(ParameterError) as e:
        tp.reduced_stiffnesses("as-read")
    assert e.value.field == "stiffness_reading"
    assert e.value.value == "as-read"
    assert "paper-7hz" in e.value.allowed and "as-printed" in e.value.allowed
    with pytest.raises(ParameterError) as e:
        paper_parameters(stiffness_reading="as-read")
    assert e.value.field == "stiffness_reading"
