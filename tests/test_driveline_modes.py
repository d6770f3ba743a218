"""Modes of any driveline (clutchjudder.driveline_modes, issue 12): the paper preset against
clutchjudder.modes, the dual-mass flywheel against closed-form two- and three-mass results,
random drivelines against the native core's Jacobian, the text for the CLI and bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest

import clutchjudder as cj
from clutchjudder import ParameterError
from clutchjudder import driveline as D
from clutchjudder.driveline_modes import (
    compliance_stages,
    describe_driveline_modes,
    driveline_modes,
    linear_driveline,
)
from clutchjudder.modes import modes

RTOL = 1e-9
# the paper damper's reduced stages (ascending twist): coast-2, the first stage (drive-1 =
# coast-1 = 2 N m/deg), drive-2
PAPER_STAGE = {"coast-2": 0, "drive-1": 1, "coast-1": 1, "drive-2": 2}


def _rel(a, b):
    a, b = np.asarray(a, float), np.asarray(b, float)
    return float(np.max(np.abs(a - b) / np.maximum(np.abs(b), 1e-300))) if a.size else 0.0


# ---- the paper preset against modes.py ------------------------------------------------------
@pytest.mark.parametrize("reading", ["paper-7hz", "as-printed"])
@pytest.mark.parametrize("state", ["slipping", "locked"])
@pytest.mark.parametrize("stage", ["drive-1", "drive-2", "coast-2"])
def test_paper_preset_equals_modes_py(reading, state, stage):
    params = cj.paper_parameters("B", reading)
    d = D.paper_driveline("B", reading)
    ref = modes(params, state, stage)
    stages = None if stage == "drive-1" else {"damper": PAPER_STAGE[stage]}
    m = driveline_modes(d, {"clutch": state}, stages=stages)
    # slipping: the free flywheel is a second rigid-body mode, which modes.py leaves out
    assert m.rigid_body_modes == ref.rigid_body_modes + (state == "slipping")
    assert len(m.flexible_frequencies_hz) == len(ref.flexible_frequencies_hz) == 5
    assert _rel(m.flexible_frequencies_hz, ref.flexible_frequencies_hz) < RTOL
    # the shapes on the driven chain, mass-normalised, the same up to sign
    for i in range(5):
        mine = m.mode_shapes[m.rigid_body_modes + i]
        theirs = ref.mode_shapes[ref.rigid_body_modes + i]
        if state == "slipping":
            assert abs(mine[0]) < 1e-12  # the flywheel does not move
            mine = mine[1:]
        else:  # flywheel and disc one body: the reduced shape repeats it
            assert mine[0] == pytest.approx(mine[1], abs=1e-12)
            mine = mine[1:]
        assert min(np.max(np.abs(mine - theirs)), np.max(np.abs(mine + theirs))) \
            < 1e-7 * np.max(np.abs(theirs))


def test_paper_stage_default_is_the_stage_through_zero():
    d = D.paper_driveline("A")
    assert compliance_stages(d)["damper"] == PAPER_STAGE["drive-1"]
    red = d.reduce()
    assert red.compliances[0].stiffness[PAPER_STAGE["drive-2"]] == pytest.approx(
        cj.paper_parameters("A").damper.stage_stiffness("drive-2"))
    # the first flexible frequencies of the paper (MODEL.md 2.1)
    m = driveline_modes(d, "slipping", stages={"damper": PAPER_STAGE["drive-2"]})
    assert m.first_flexible_hz == pytest.approx(6.96, abs=5e-3)
    # the reduced driveline's own natural frequencies (locked / free clutches) agree
    for state, other in (("locked", "locked"), ("slipping", "free")):
        assert _rel(driveline_modes(d, state).frequencies_hz, red.natural_frequencies(other)) < 1e-9


@pytest.mark.parametrize("state", ["slipping", "locked"])
def test_paper_damped_roots_equal_modes_py(state):
    changes = {"damper.damping": 0.3, "compliances.input_shaft.damping": 0.05,
               "compliances.propeller_shaft.damping": 0.8, "compliances.half_shafts.damping": 0.2,
               "compliances.tyres.damping": 1.5}
    params = cj.paper_parameters("C").replace(**changes)
    d = D.Driveline.from_parameters(params)
    ref = modes(params, state, "drive-2", damped=True).damped
    m = driveline_modes(d, {"clutch": state}, stages={"damper": 2}, damped=True).damped
    assert ref is not None and m is not None
    assert len(m.natural_frequencies_hz) == len(ref.natural_frequencies_hz) == 5
    assert _rel(m.natural_frequencies_hz, ref.natural_frequencies_hz) < RTOL
    assert _rel(m.damping_ratios, ref.damping_ratios) < 1e-7
    assert _rel(m.damped_frequencies_hz, ref.damped_frequencies_hz) < RTOL


# ---- the dual-mass flywheel against closed forms ---------------------------------------------
def _dmf():
    d = D.preset("dual-mass-flywheel")
    red = d.reduce()
    J = {b.name: b.inertia for b in red.bodies}
    k = {c.name: c for c in red.compliances}
    return d, red, J, k


@pytest.mark.parametrize("stage", [None, 0, 2])
def test_dmf_two_mass_with_the_clutch_slipping(stage):
    # clutch slipping: primary - arc spring - secondary is a free two-mass system on its own,
    # f = sqrt(k (1/J1 + 1/J2)) / 2 pi, exactly
    d, red, J, k = _dmf()
    arc = k["arc_spring"]
    i = compliance_stages(d)["arc_spring"] if stage is None else stage
    f2 = math.sqrt(arc.stiffness[i] * (1 / J["primary"] + 1 / J["secondary"])) / (2 * math.pi)
    m = driveline_modes(d, {"clutch": "slipping"},
                        stages=None if stage is None else {"arc_spring": stage})
    assert m.rigid_body_modes == 2
    f = m.flexible_frequencies_hz
    j = int(np.argmin(np.abs(f - f2)))
    assert abs(f[j] / f2 - 1) < RTOL
    # its shape: only primary and secondary move, in antiphase, J1 a1 + J2 a2 = 0
    sh = m.shape(m.rigid_body_modes + j)
    assert sh["primary"] * sh["secondary"] < 0
    assert J["primary"] * sh["primary"] + J["secondary"] * sh["secondary"] == pytest.approx(0, abs=1e-12)
    assert max(abs(v) for n, v in sh.items() if n not in ("primary", "secondary")) < 1e-12
    if stage is None:
        assert f2 == pytest.approx(14.838, abs=1e-3)


def _three_mass(J1, J2, J3, k1, k2):
    # free-free three-mass chain: w^4 - w^2 (k1 (1/J1 + 1/J2) + k2 (1/J2 + 1/J3))
    #                              + k1 k2 (J1 + J2 + J3) / (J1 J2 J3) = 0
    b = k1 * (1 / J1 + 1 / J2) + k2 * (1 / J2 + 1 / J3)
    c = k1 * k2 * (J1 + J2 + J3) / (J1 * J2 * J3)
    disc = math.sqrt(b * b - 4 * c)
    return sorted(math.sqrt(x) / (2 * math.pi) for x in ((b - disc) / 2, (b + disc) / 2))


def test_dmf_three_mass_closed_form():
    # The preset's numbers as a three-mass system: primary - arc spring - secondary, the clutch
    # (locked: secondary and disc one body), the clutch damper to the rest of the driven
    # side lumped on the hub (its shafts rigid).
    _, red, J, k = _dmf()
    rest = sum(J[n] for n in ("hub", "gearbox", "differential", "wheels", "vehicle"))
    k1, k2 = k["arc_spring"].stiffness_at_zero, k["damper"].stiffness_at_zero
    d3 = (D.DrivelineBuilder("dmf-3")
          .body("primary", J["primary"]).body("secondary", J["secondary"])
          .body("disc", J["disc"]).body("driven", rest)
          .compliance("arc_spring", "primary", "secondary", k1)
          .compliance("damper", "disc", "driven", k2)
          .clutch("clutch", "secondary", "disc", normal_force=1000.0)
          .outputs("damper", vehicle_body="driven", speed_body="driven").build())
    locked = driveline_modes(d3)  # default: every clutch locked
    assert locked.rigid_body_modes == 1 and len(locked.frequencies_hz) == 3
    exact = _three_mass(J["primary"], J["secondary"] + J["disc"], rest, k1, k2)
    assert _rel(locked.flexible_frequencies_hz, exact) < RTOL
    # slipping: two two-mass systems
    slipping = driveline_modes(d3, ("slipping",))
    two = sorted([math.sqrt(k1 * (1 / J["primary"] + 1 / J["secondary"])) / (2 * math.pi),
                  math.sqrt(k2 * (1 / J["disc"] + 1 / rest)) / (2 * math.pi)])
    assert slipping.rigid_body_modes == 2
    assert _rel(slipping.flexible_frequencies_hz, two) < RTOL
    # and the geared, locked mode shapes: secondary and disc move together
    sh = locked.shape(1)
    assert sh["secondary"] == pytest.approx(sh["disc"], rel=1e-12)


# ---- random drivelines against the native Jacobian -------------------------------------------
def random_driveline(rng: np.random.Generator, damping: bool = True) -> D.Driveline:
    """Bodies in a tree joined by compliances (staged springs, ratios) and 1-3 clutches, some
    bodies geared rigidly to a new one (the reduction merges them), ground damping."""
    n = int(rng.integers(3, 9))
    b = D.DrivelineBuilder(f"random-{n}")
    names = [f"b{i}" for i in range(n)]
    for nm in names:
        b.body(nm, float(np.exp(rng.uniform(np.log(0.005), np.log(1.0)))),
               ground_damping=float(rng.uniform(0, 0.01)) if damping and rng.random() < 0.3 else 0.0)
    n_cl = int(rng.integers(1, min(3, n - 2) + 1))
    clutch_edges = set(rng.choice(np.arange(1, n), size=n_cl, replace=False).tolist())
    first_comp = None
    for i in range(1, n):
        p = int(rng.integers(0, i))
        a, c = (names[p], names[i]) if rng.random() < 0.5 else (names[i], names[p])
        ratio = 1.0 if rng.random() < 0.4 else float(np.exp(rng.uniform(np.log(0.3), np.log(4.0))))
        if i in clutch_edges:
            b.clutch(f"c{i}", a, c, normal_force=float(rng.uniform(500, 4000)),
                     lining=str(rng.choice(["A", "B", "C", "D"])), radius=float(rng.uniform(0.05, 0.15)),
                     friction_model=str(rng.choice(["karnopp", "stick-slip"])),
                     torque_cap=1e5, ratio=ratio)
        else:
            k = float(np.exp(rng.uniform(np.log(50.0), np.log(2e4))))
            cdamp = float(rng.uniform(0, 2.0)) if damping and rng.random() < 0.7 else 0.0
            if rng.random() < 0.5:
                b.compliance(f"k{i}", a, c, k, ratio=ratio, damping=cdamp)
            else:
                b.compliance(f"k{i}", a, c, drive=((k, float(rng.uniform(0.01, 0.1))),
                                                   (k * float(rng.uniform(1.5, 5)), math.inf)),
                             coast=((k * float(rng.uniform(0.5, 2)), -float(rng.uniform(0.01, 0.1))),
                                    (k * float(rng.uniform(1.5, 5)), -math.inf)),
                             ratio=ratio, damping=cdamp)
            first_comp = first_comp or f"k{i}"
    # a rigidly geared extra body
    g = names[int(rng.integers(0, n))]
    b.body("geared", float(rng.uniform(0.001, 0.05)))
    b.gear("gear", g, "geared", float(rng.choice([-1, 1]) * rng.uniform(0.5, 3.0)))
    return b.outputs(first_comp, vehicle_body=names[0], speed_body=names[0]).build()


def native_mode(d: D.Driveline, states: dict[str, str], stages: dict[str, int],
                slipping_region: int = 1, capped: bool = True) -> tuple:
    red = d.reduce()
    regions = [2 if states[c.name] == "locked" else slipping_region for c in red.clutches]
    caps = [bool(capped) and states[c.name] != "locked" for c in red.clutches]
    return (regions, caps, [stages[c.name] for c in red.compliances])


def _nonzero(lam, rel=1e-8):
    lam = np.asarray(lam)
    return lam[np.abs(lam) > rel * np.abs(lam).max()]


def _match(a, b):
    """Largest error between two root sets paired one to one, relative to each root (and at
    least 1e-4 of the largest: a root far below the matrix's scale has eig's absolute error)."""
    from scipy.optimize import linear_sum_assignment

    a, b = np.asarray(a), np.asarray(b)
    assert a.size == b.size, (np.sort_complex(a), np.sort_complex(b))
    cost = np.abs(a[:, None] - b[None, :])
    i, j = linear_sum_assignment(cost)
    floor = 1e-4 * float(np.abs(a).max()) if a.size else 1.0
    return float(np.max(cost[i, j] / np.maximum(np.abs(a[i]), floor))) if a.size else 0.0


@pytest.mark.parametrize("seed", range(12))
def test_random_driveline_against_the_native_jacobian(seed):
    from clutchjudder import _core

    rng = np.random.default_rng(1000 + seed)
    for damping in (False, True):
        d = random_driveline(rng, damping)
        red = d.reduce()
        states = {c.name: str(rng.choice(["slipping", "locked"])) for c in red.clutches}
        stages = {c.name: int(rng.integers(0, len(c.stiffness))) for c in red.compliances}
        m = driveline_modes(d, states, stages=stages, damped=True)
        model = _core.DrivelineModel(d.native_spec())
        y = model.initial_state()
        # slipping clutches capped: their torque is constant, the element absent from A
        A, _ = model.linearise(native_mode(d, states, stages), 1.0, y)
        lam = np.linalg.eigvals(A)
        assert m.damped is not None
        mine = _nonzero(m.damped.eigenvalues)
        assert _match(mine, _nonzero(lam)) < 1e-7
        if not damping:  # undamped: the native roots are +-i omega
            w = np.sort(np.abs(_nonzero(lam).imag))[::2] / (2 * np.pi)
            assert _rel(w, m.flexible_frequencies_hz) < 1e-7
            assert np.max(np.abs(lam.real)) < 1e-9 * np.abs(lam).max()


def test_shapes_cover_every_body_and_are_mass_normalised():
    d = D.preset("front-wheel-drive")
    m = driveline_modes(d, "locked")
    M = m.mass_matrix
    P = m.mode_shapes
    assert np.allclose(P @ M @ P.T, np.eye(len(P)), atol=1e-9)
    sh = m.shape(2)
    red = d.reduce()
    assert set(sh) == {b.name for b in d.bodies}
    for mem in red.members:  # geared members at their factor
        assert sh[mem.name] == pytest.approx(mem.factor * m.reduced_shape(2)[red.bodies[mem.group].name])
    # the unequal half-shafts: two modes where the wheels move against each other
    lin = linear_driveline(d)
    assert lin.Z.shape == (len(red.bodies), len(red.bodies) - 1)


# ---- the CLI's text ---------------------------------------------------------------------------
@pytest.mark.parametrize("name", D.PRESETS)
def test_describe_driveline_modes(name):
    d = D.preset(name)
    for clutches in (None, "slipping"):
        text = describe_driveline_modes(d, clutches)
        m = driveline_modes(d, clutches)
        assert text.startswith(f"modes of driveline {d.name!r}")
        for f in m.flexible_frequencies_hz:
            assert f"{f:.6g}" in text
        assert "damped" in text
    assert "damped" not in describe_driveline_modes(d, damped=False).split("\n", 2)[-1].split("mode ")[0]


# ---- bad input ---------------------------------------------------------------------------------
def test_bad_input_names_the_clutch_or_state():
    d = D.preset("dual-clutch-launch")
    with pytest.raises(ParameterError, match="clutches.nope"):
        driveline_modes(d, {"nope": "locked"})
    with pytest.raises(ParameterError, match=r"clutches.odd_clutch = 'stuck'"):
        driveline_modes(d, {"odd_clutch": "stuck"})
    with pytest.raises(ParameterError, match="clutches = 'open'"):
        driveline_modes(d, "open")
    with pytest.raises(ParameterError, match=r"clutches.even_clutch = 'half'"):
        driveline_modes(d, ("locked", "half"))
    with pytest.raises(ParameterError, match="one state per clutch"):
        driveline_modes(d, ("locked",))
    with pytest.raises(ParameterError, match="stages.nope"):
        driveline_modes(d, stages={"nope": 0})
    with pytest.raises(ParameterError, match="stages.tyres"):
        driveline_modes(d, stages={"tyres": 1})
    with pytest.raises(ParameterError, match="friction_damping.odd_clutch"):
        driveline_modes(d, {"odd_clutch": "locked"}, friction_damping={"odd_clutch": 1.0}, damped=True)
    with pytest.raises(ParameterError, match="operating_points.nope"):
        driveline_modes(d, "slipping", operating_points={"nope": (1.0, 100.0)})
    with pytest.raises(ParameterError, match="driveline"):
        driveline_modes("paper")  # type: ignore[arg-type]
    with pytest.raises(ParameterError, match="clutches.nope"):
        describe_driveline_modes(d, {"nope": "slipping"})
