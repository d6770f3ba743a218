"""Modal analysis of the torsional driveline (clutchjudder.modes; MODEL.md 1, 2, 2.1, 6)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from clutchjudder import Inertias, ParameterError, paper_parameters
from clutchjudder.modes import DAMPER_STAGES, STATES, chain_matrices, chain_modes, modes
from clutchjudder.topology import BODIES

DEG = math.pi / 180.0

# MODEL.md 2.1: first driveline mode, damper on its 20 N m/deg ("drive-2") stage.
REFERENCE = [
    ("paper-7hz", "slipping", 6.96),
    ("paper-7hz", "locked", 2.57),
    ("as-printed", "slipping", 3.34),
    ("as-printed", "locked", 1.26),
]

# MODEL.md 1's printed (rounded) column of reduced inertias.
PRINTED_INERTIAS = Inertias(flywheel=1.32, disc=0.065, hub=0.00251, gearbox=0.002,
                            differential=0.003, wheels=0.0064, vehicle=0.67)


@pytest.mark.parametrize(("reading", "state", "expected"), REFERENCE)
def test_first_flexible_mode_matches_model_md(reading, state, expected):
    # With the inertias derived from Table 1 (unrounded) the values agree with MODEL.md 2.1 to
    # within one unit of the second decimal (locked paper-7hz is 2.5751 Hz: MODEL.md truncates).
    r = modes(paper_parameters(stiffness_reading=reading), state)
    assert abs(r.first_flexible_hz - expected) < 0.01
    assert r.stiffness_reading == reading
    assert r.state == state
    assert r.damper_stage == "drive-2"


@pytest.mark.parametrize(("reading", "state", "expected"), REFERENCE)
def test_first_flexible_mode_rounds_to_model_md_with_printed_inertias(reading, state, expected):
    # With MODEL.md 1's rounded inertia column the 2-decimal rounding is exact.
    p = paper_parameters(stiffness_reading=reading).replace(inertias=PRINTED_INERTIAS)
    assert round(modes(p, state).first_flexible_hz, 2) == expected


def test_paper_7hz_reading_gives_about_7hz_judder():
    # Sec. 6: the reported judder frequency is about 7 Hz (slipping); as-printed gives half.
    f7 = modes(paper_parameters(stiffness_reading="paper-7hz")).first_flexible_hz
    fp = modes(paper_parameters(stiffness_reading="as-printed")).first_flexible_hz
    assert 6.5 < f7 < 7.5
    assert fp < 0.6 * f7


def test_two_dof_closed_form_hand_built():
    J1, J2, k = 0.065, 0.0125, 1146.0
    r = chain_modes([J1, J2], [k], bodies=("a", "b"))
    w = math.sqrt(k * (1 / J1 + 1 / J2))
    assert r.rigid_body_modes == 1
    assert r.frequencies_hz[0] == 0.0
    assert r.first_flexible_hz == pytest.approx(w / (2 * math.pi), rel=1e-12)
    # Mass-normalised flexible shape: nodes in the ratio -J1/J2, phi^T M phi = 1.
    a, b = r.mode_shapes[1]
    assert b / a == pytest.approx(-J1 / J2, rel=1e-12)
    assert J1 * a**2 + J2 * b**2 == pytest.approx(1.0, rel=1e-12)


@pytest.mark.parametrize("state", STATES)
def test_two_dof_closed_form_from_params(state):
    # Make every shaft effectively rigid: only the damper spring remains, between the disc
    # (or flywheel+disc when locked) and the rest of the driven chain lumped as one inertia.
    stiff = 1e9
    p = paper_parameters().replace(**{f"compliances.{s}.stiffness": stiff for s in
                                      ("input_shaft", "propeller_shaft", "half_shafts", "tyres")})
    J = p.inertias.as_array()
    j1 = J[1] if state == "slipping" else J[0] + J[1]
    j2 = J[2:].sum()
    k = p.damper.stage_stiffness("drive-2")
    expected = math.sqrt(k * (1 / j1 + 1 / j2)) / (2 * math.pi)
    assert modes(p, state).first_flexible_hz == pytest.approx(expected, rel=1e-5)


@pytest.mark.parametrize("reading", ["paper-7hz", "as-printed"])
@pytest.mark.parametrize("state", STATES)
@pytest.mark.parametrize("stage", DAMPER_STAGES)
def test_mode_shapes_mass_orthonormal_and_diagonalise_k(reading, state, stage):
    r = modes(paper_parameters(stiffness_reading=reading), state, stage)
    phi, M, K = r.mode_shapes, r.mass_matrix, r.stiffness_matrix
    n = len(r.bodies)
    assert phi.shape == (n, n)
    np.testing.assert_allclose(phi @ M @ phi.T, np.eye(n), atol=1e-9)
    w2 = r.angular_frequencies**2
    modal_k = phi @ K @ phi.T
    np.testing.assert_allclose(np.diag(modal_k), w2, rtol=1e-9, atol=1e-6)
    off = modal_k - np.diag(np.diag(modal_k))
    assert np.abs(off).max() < 1e-9 * w2.max()
    assert np.all(np.diff(r.frequencies_hz) > 0)  # ascending, no repeated modes


@pytest.mark.parametrize("state", STATES)
def test_rigid_body_mode(state):
    r = modes(paper_parameters(), state)
    assert r.rigid_body_modes == 1
    assert r.frequencies_hz[0] == 0.0
    assert r.frequencies_hz[1] > 1.0
    total = np.trace(r.mass_matrix)
    # Uniform rotation of the whole chain, mass-normalised.
    np.testing.assert_allclose(r.mode_shapes[0], 1 / math.sqrt(total), rtol=1e-7)
    assert np.abs(r.stiffness_matrix @ r.mode_shapes[0]).max() < 1e-6
    np.testing.assert_array_equal(r.flexible_frequencies_hz, r.frequencies_hz[1:])


def test_bodies_per_state():
    p = paper_parameters()
    J = p.inertias.as_array()
    slip = modes(p, "slipping")
    assert slip.bodies == BODIES[1:]  # the free flywheel is left out when slipping
    np.testing.assert_array_equal(np.diag(slip.mass_matrix), J[1:])
    lock = modes(p, "locked")
    assert lock.bodies == ("flywheel+disc", *BODIES[2:])
    assert lock.mass_matrix[0, 0] == J[0] + J[1]
    assert set(lock.shape(1)) == set(lock.bodies)


def test_hub_gearbox_mode_near_449hz():
    # MODEL.md 6: the small hub inertia on the 150 N m/deg shaft, about 449 Hz.
    r = modes(paper_parameters(), "slipping")
    i = int(np.argmin(np.abs(r.frequencies_hz - 449.0)))
    assert abs(r.frequencies_hz[i] - 449.0) < 1.0
    shape = r.shape(i)
    assert shape["hub"] * shape["gearbox"] < 0  # hub and gearbox in antiphase
    biggest = sorted(shape, key=lambda b: abs(shape[b]))[-2:]
    assert set(biggest) == {"hub", "gearbox"}
    # Close to the two-body estimate sqrt(k (1/J2 + 1/J3)).
    J = paper_parameters().inertias.as_array()
    k = paper_parameters().compliances.input_shaft.stiffness
    assert r.frequencies_hz[i] == pytest.approx(
        math.sqrt(k * (1 / J[2] + 1 / J[3])) / (2 * math.pi), rel=0.03)
    # The mode does not depend on the stiffness reading.
    other = modes(paper_parameters(stiffness_reading="as-printed"), "slipping")
    assert other.frequencies_hz[-1] == pytest.approx(r.frequencies_hz[i], abs=0.01)


def test_softer_damper_stage_lowers_first_mode():
    p = paper_parameters()
    f = {s: modes(p, "slipping", s).first_flexible_hz for s in DAMPER_STAGES}
    assert f["drive-1"] < f["coast-2"] < f["drive-2"]
    assert f["drive-1"] == pytest.approx(f["coast-1"])  # both 2 N m/deg


def test_matrices_follow_the_parameters():
    p = paper_parameters()
    r = modes(p, "slipping", "coast-2")
    k = [p.damper.stiffness_coast_2, p.compliances.input_shaft.stiffness,
         p.compliances.propeller_shaft.stiffness, p.compliances.half_shafts.stiffness,
         p.compliances.tyres.stiffness]
    np.testing.assert_allclose(-np.diag(r.stiffness_matrix, 1), k, rtol=0, atol=0)
    assert r.stiffness_matrix[0, 0] == pytest.approx(15.0 / DEG)


def test_result_is_frozen():
    r = modes(paper_parameters())
    with pytest.raises(dataclasses.FrozenInstanceError):
        r.state = "locked"
    with pytest.raises(ValueError):
        r.frequencies_hz[0] = 1.0


# ---- damped (state-space) ---------------------------------------------------------------

def test_damped_without_damping_equals_undamped():
    r = modes(paper_parameters(), "slipping", damped=True)
    d = r.damped
    assert d is not None
    assert len(d.eigenvalues) == 2 * len(r.bodies)
    np.testing.assert_allclose(d.natural_frequencies_hz, r.flexible_frequencies_hz, rtol=1e-9)
    np.testing.assert_allclose(d.damping_ratios, 0.0, atol=1e-12)
    assert d.overdamped_roots.size == 0
    assert modes(paper_parameters()).damped is None


def test_damped_two_dof_closed_form():
    J1, J2, k, c = 0.065, 0.0125, 1146.0, 0.4
    d = chain_modes([J1, J2], [k], [c], damped=True).damped
    mu = J1 * J2 / (J1 + J2)
    wn = math.sqrt(k / mu)
    zeta = c / (2 * mu * wn)
    assert d.natural_frequencies_hz == pytest.approx([wn / (2 * math.pi)], rel=1e-9)
    assert d.damping_ratios == pytest.approx([zeta], rel=1e-9)
    assert d.damped_frequencies_hz == pytest.approx(
        [wn * math.sqrt(1 - zeta**2) / (2 * math.pi)], rel=1e-9)


def test_damped_two_dof_overdamped():
    J1, J2, k = 0.065, 0.0125, 1146.0
    mu = J1 * J2 / (J1 + J2)
    c = 4 * math.sqrt(k * mu)  # zeta = 2
    d = chain_modes([J1, J2], [k], [c], damped=True).damped
    assert d.natural_frequencies_hz.size == 0
    roots = sorted(d.overdamped_roots)
    wn, zeta = math.sqrt(k / mu), 2.0
    expected = sorted([-zeta * wn + s * wn * math.sqrt(zeta**2 - 1) for s in (1, -1)])
    assert roots == pytest.approx(expected, rel=1e-9)


def test_damped_uses_params_damping():
    p = paper_parameters().replace(**{"damper.damping": 2.0, "compliances.tyres.damping": 5.0})
    r = modes(p, "slipping", damped=True)
    assert r.damping_matrix[0, 0] == pytest.approx(2.0)
    assert r.damping_matrix[-1, -1] == pytest.approx(5.0)
    d = r.damped
    assert np.all(d.damping_ratios > 0)
    assert d.natural_frequencies_hz.size + d.overdamped_roots.size // 2 == len(r.bodies) - 1
    # Light damping on the judder mode barely moves it.
    assert d.natural_frequencies_hz[0] == pytest.approx(r.first_flexible_hz, rel=0.01)


# ---- bad input ----------------------------------------------------------------------------

def test_unknown_state():
    with pytest.raises(ParameterError) as e:
        modes(paper_parameters(), state="sliding")
    assert e.value.field == "state"
    assert e.value.value == "sliding"
    assert "slipping" in e.value.allowed and "locked" in e.value.allowed


def test_unknown_damper_stage():
    with pytest.raises(ParameterError) as e:
        modes(paper_parameters(), damper_stage="drive-3")
    assert e.value.field == "damper_stage"
    assert e.value.value == "drive-3"
    for s in DAMPER_STAGES:
        assert s in e.value.allowed


@pytest.mark.parametrize(("args", "field"), [
    (([1.0], []), "inertias"),
    (([1.0, -1.0], [1.0]), "inertias[1]"),
    (([1.0, 1.0], [0.0]), "stiffnesses[0]"),
    (([1.0, 1.0], [1.0, 2.0]), "stiffnesses"),
    (([1.0, 1.0], [1.0], [-0.1]), "damping[0]"),
    (([1.0, 1.0], [float("nan")]), "stiffnesses[0]"),
])
def test_chain_bad_input(args, field):
    with pytest.raises(ParameterError) as e:
        chain_matrices(*args)
    assert e.value.field == field


def test_chain_bodies_must_match():
    with pytest.raises(ParameterError) as e:
        chain_modes([1.0, 1.0], [1.0], bodies=("a",))
    assert e.value.field == "bodies"
