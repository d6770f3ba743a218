"""The general C++ driveline core (issue 12) held against independent truth.

- the paper's chain on the general core against the fixed-size paper core (linings A-D, both
  friction models): every metric, the lock-up time and the speeds;
- Karnopp drivelines (the presets made Karnopp, random drivelines of 3-12 bodies with ratios,
  stages, loops and sources) against ``clutchjudder._driveline_reference.DrivelineReference``
  (absolute angles, straight through the kinks), every method on a few;
- exact stick-slip (several clutches, hysteresis washers, the dual-clutch launch, simultaneous
  events) against ``tests/_stick_slip_reference.StickSlipReference`` (event-driven, locked
  groups merged): the event sequence, the event times, the speeds, the holding torques;
- energy and momentum balances of the core's own output on every preset and on random
  drivelines;
- bad input through the core's limits (ValueError naming it; ParameterError from simulate).

Event conventions compared (core -> reference): a stick-slip clutch's ``lock_up`` / ``slip``
are "lock" / "slip" (a ``slip`` of an element that was not stuck, a slip through zero, is the
reference's "reverse"); ``washer_stick`` / ``washer_slip`` are a washer's "lock" / "slip". The
core emits no event for its initial stuck set (``mode_at(0, y0)``) and none for a free clutch's
direction; the reference records its initial candidates as locks at t = 0. Both are compared
as the stuck set just after t = 0 and the events after it.
"""

from __future__ import annotations

import copy
import math
import time
from typing import Any

import numpy as np
import pytest
from _random_drivelines import random_driveline
from _stick_slip_reference import StickSlipReference

import clutchjudder as cj
from clutchjudder import _core
from clutchjudder._driveline_reference import DrivelineReference
from clutchjudder.driveline import Driveline, preset
from clutchjudder.driveline_result import DrivelineResult

KINDS = {v: k for k, v in _core.DRIVELINE_EVENT_KINDS.items()}
METHODS = {"bdf": 0, "verner": 1, "auto": 2}
TIGHT = 1e-10  # core rtol = atol for the comparisons


# ---- running the core on a spec dict ------------------------------------------------------
class CoreRun:
    """One ``run_driveline`` of a spec dict, with the output by column name."""

    def __init__(self, spec: dict[str, Any], t: np.ndarray, *, rtol: float = TIGHT,
                 atol: float = TIGHT, method: str = "auto", max_events: int = 200_000):
        self.spec = spec
        self.model = _core.DrivelineModel(spec)
        tic = time.perf_counter()
        self.raw = _core.run_driveline(self.model, self.model.initial_state(), t, rtol, atol,
                                       2_000_000, max_events, 0.0, 5, False, METHODS[method])
        self.elapsed = time.perf_counter() - tic
        assert self.raw["flag"] == 0, (spec["name"], self.raw["flag_name"], self.raw["message"])
        self.cols = {c: i for i, c in enumerate(self.model.columns)}
        self.out = self.raw["output"][: self.raw["rows"]]
        assert self.out.shape[0] == len(t)
        self.events = [(float(tt), KINDS[int(k)], int(e), int(v))
                       for tt, k, e, v in self.raw["events"]]

    def col(self, name: str) -> np.ndarray:
        return self.out[:, self.cols[name]]

    @property
    def speeds(self) -> np.ndarray:
        return np.array([self.col("speed_" + b["name"]) for b in self.spec["bodies"]])

    def lockup_times(self) -> list[float]:
        """Per clutch: its first lock_up at or after its contact (as driveline_metrics)."""
        out = []
        for k, c in enumerate(self.spec["clutches"]):
            fn = self.col("normal_force_" + c["name"])
            tc = [t for t, kind, e, _ in self.events if kind == "contact" and e == k]
            t0 = tc[0] if tc else (float(self.out[np.argmax(fn > 0), 0]) if (fn > 0).any()
                                   else math.nan)
            lk = [t for t, kind, e, _ in self.events if kind == "lock_up" and e == k and t >= t0]
            out.append(lk[0] if lk else math.nan)
        return out


def speed_error(w: np.ndarray, ref: np.ndarray) -> float:
    """max |w - w_ref| relative to the speed scale max |w_ref|."""
    return float(np.abs(w - ref).max() / np.abs(ref).max())


def lockup_error(a: list[float], b: list[float]) -> float:
    a_, b_ = np.array(a), np.array(b)
    assert np.array_equal(np.isnan(a_), np.isnan(b_)), (a, b)
    return float(np.abs(a_ - b_)[~np.isnan(a_)].max(initial=0.0))


def karnopp(spec: dict[str, Any]) -> dict[str, Any]:
    """The spec with every clutch Karnopp (static peak 1) and no hysteresis washer."""
    s = copy.deepcopy(spec)
    for c in s["clutches"]:
        c["model"], c["static_peak"] = "karnopp", 1.0
    for c in s["compliances"]:
        c["hysteresis"] = 0.0
    return s


def quick(spec: dict[str, Any], release: float = 1.0) -> dict[str, Any]:
    """The preset with a faster actuation (cushion release over ``release`` s, signal ramps
    and source ramps from 0.05 s over 0.3 ``release``): the same physics, an engagement an
    explicit reference can afford."""
    s = copy.deepcopy(spec)
    ramps = []
    for c in s["clutches"]:
        nf = c["normal_force"]
        if nf["kind"] == "cushion":
            nf["release_time"] = release
        else:
            ramps += nf["terms"]
    for src in s["sources"]:
        tq = src["torque"]
        ramps += tq.get("terms", []) + tq.get("throttle_signal", [])
    for term in ramps:
        if term["kind"] == "ramp":
            term["start"], term["end"] = 0.05, 0.05 + 0.3 * release
    return s


# ---- 1. the paper's chain: general core against the fixed-size core -----------------------
@pytest.mark.parametrize("friction_model", ["karnopp", "stick-slip"])
@pytest.mark.parametrize("lining", ["A", "B", "C", "D"])
def test_paper_chain_general_core_equals_paper_core(lining, friction_model):
    p = cj.paper_parameters(lining).replace(**{"clutch.friction_model": friction_model})
    paper = cj.simulate(p)
    general = cj.simulate(Driveline.from_parameters(p), core="general")
    assert isinstance(general, DrivelineResult) and not isinstance(paper, DrivelineResult)
    assert np.array_equal(paper.t, general.t)
    assert set(paper.metrics) == set(general.metrics)
    for name, a in paper.metrics.items():
        b = general.metrics[name]
        if not (math.isfinite(a) and math.isfinite(b)):
            assert (math.isnan(a) and math.isnan(b)) or a == b, (name, a, b)
            continue
        # measured: <= 2e-13 relative (flywheel_drop_pct)
        assert abs(a - b) <= 1e-9 * max(abs(a), 1.0), (name, a, b)
    assert abs(paper.metrics["lockup_time_s"] - general.lockup_time) < 1e-9  # measured 5e-14 s
    for body, w in paper.speed.items():  # measured <= 1.5e-10 rad/s
        assert np.abs(w - general.speed[body]).max() < 1e-6, body


# ---- 2. Karnopp drivelines against DrivelineReference -------------------------------------
@pytest.mark.parametrize("name", ["dual-mass-flywheel", "front-wheel-drive", "dual-clutch-launch"])
def test_karnopp_presets_against_reference(name):
    """The presets made Karnopp (no washers, static peak 1) with a faster actuation, up to
    10 ms past the first lock-up (the paper preset: test 1 and test_driveline_reference)."""
    spec = quick(karnopp(preset(name).native_spec()))
    first = CoreRun(spec, np.linspace(0.0, 3.0, 301))
    t_lock = min(x for x in first.lockup_times() if math.isfinite(x))
    t = np.linspace(0.0, t_lock + 0.01, 201)
    core = CoreRun(spec, t)
    ref = DrivelineReference(spec).integrate(t, method="LSODA", rtol=1e-9, atol=1e-9)
    assert ref.success, ref.message
    # measured: 1.2e-6 (DMF), 8.4e-7 (FWD), 4.4e-7 (DCL); lock-ups 3.5e-10, 1.2e-9, 2.8e-9 s
    assert speed_error(core.speeds, ref.speeds) < 1e-4
    assert lockup_error(core.lockup_times(), ref.lockup_times) < 1e-4


KARNOPP_KW = dict(n_bodies=(3, 12), model="karnopp", static_peak=0.0, band=(0.5, 2.0),
                  force=(200.0, 1000.0), inertia_range=(0.05, 1.0), sources=0.5)
T_RANDOM = 0.3


def random_specs(count: int, seed: int, max_events: int = 30, **kw: Any) -> list[dict]:
    """``count`` random specs from one seed, keeping those whose initial speeds stay below
    500 rad/s (beyond, the random table linings extrapolate below mu = 0 and the core rightly
    refuses them) and whose run on the core has at most ``max_events`` switches (a band
    chattering on a stiff loop costs the explicit reference minutes)."""
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < count:
        spec = random_driveline(rng, **kw)
        if max(abs(b["initial_speed"]) for b in spec["bodies"]) > 500.0:
            continue
        run = CoreRun(spec, np.linspace(0.0, T_RANDOM, 31))
        if len([e for e in run.events if e[1] != "stage"]) <= max_events:
            out.append(spec)
    return out


@pytest.fixture(scope="module")
def karnopp_randoms():
    specs = random_specs(20, 3, **KARNOPP_KW)
    t = np.linspace(0.0, T_RANDOM, 61)
    refs = [DrivelineReference(s).integrate(t, rtol=1e-10, atol=1e-10) for s in specs]
    assert all(r.success for r in refs)
    return t, specs, refs


def test_random_karnopp_drivelines_against_reference(karnopp_randoms):
    t, specs, refs = karnopp_randoms
    assert {len(s["bodies"]) for s in specs} >= {3, 12}
    assert any("loop" in s["name"] for s in specs) and any(s["sources"] for s in specs)
    assert any(c["ratio"] != 1.0 for s in specs for c in s["compliances"])
    assert any(len(c["stiffness"]) == 3 for s in specs for c in s["compliances"])
    locks = 0
    for spec, ref in zip(specs, refs, strict=True):
        core = CoreRun(spec, t)
        # measured (auto; Verner and BDF alike): <= 4.6e-5 (a 3-body tree with a rigid
        # ratio-0.4 spring turning at 190 rad/s: the reference's absolute angles lose the
        # twist; 4e-7 at its rtol 1e-12), otherwise <= 1.5e-7
        assert speed_error(core.speeds, ref.speeds) < 1e-4, spec["name"]
        assert lockup_error(core.lockup_times(), ref.lockup_times) < 1e-4, spec["name"]
        locks += sum(math.isfinite(x) for x in ref.lockup_times)  # measured <= 3.6e-9 s (BDF 2.4e-8)
    assert locks >= 8  # 9 lock-ups in the set


@pytest.mark.parametrize("method", ["verner", "bdf"])
def test_random_karnopp_every_method(karnopp_randoms, method):
    t, specs, refs = karnopp_randoms
    for i in (1, 2, 7, 15):  # 9 bodies, two lock-ups; a loop; 11 bodies; a loop and a lock
        core = CoreRun(specs[i], t, method=method)
        assert speed_error(core.speeds, refs[i].speeds) < 1e-4
        assert lockup_error(core.lockup_times(), refs[i].lockup_times) < 1e-4


# ---- 3. exact stick-slip against StickSlipReference ---------------------------------------
def friction_names(spec: dict[str, Any]) -> list[str]:
    """The core's friction elements in its order: the clutches, then the washers."""
    return ([f"clutch:{c['name']}" for c in spec["clutches"]]
            + [f"washer:{c['name']}" for c in spec["compliances"] if c.get("hysteresis", 0) > 0])


def core_mode_events(run: CoreRun, t_start: float = 1e-9) -> tuple[set[str], list[tuple]]:
    """(stuck set just after t = 0, [(t, element, "lock"/"slip"/"reverse")] after it) of the
    core's stick-slip clutches and washers (conventions in the module docstring)."""
    spec, m = run.spec, run.model
    names = friction_names(spec)
    regions = m.mode_at(0.0, m.initial_state())[0]
    stuck = {names[i] for i, r in enumerate(regions) if r == 2}
    stuck0, out = None, []
    for t, kind, e, _ in run.events:
        if kind in ("lock_up", "slip") and spec["clutches"][e]["model"] == "stick-slip":
            name, lock = names[e], kind == "lock_up"
        elif kind in ("washer_stick", "washer_slip"):
            name = f"washer:{spec['compliances'][e]['name']}"
            lock = kind == "washer_stick"
        else:
            continue
        if t < t_start:
            (stuck.add if lock else stuck.discard)(name)
            continue
        if stuck0 is None:
            stuck0 = set(stuck)
        if lock:
            stuck.add(name)
            out.append((t, name, "lock"))
        elif name.startswith("clutch:") and m.load(e, t) <= 0.0:
            continue  # a free clutch's direction: no event in the reference
        else:
            out.append((t, name, "slip" if name in stuck else "reverse"))
            stuck.discard(name)
    return (stuck if stuck0 is None else stuck0), out


def ref_mode_events(ref: Any, t_start: float = 1e-9) -> tuple[set[str], list[tuple]]:
    stuck: set[str] = set()
    stuck0, out = None, []
    for t, name, kind in ref.events:
        if kind == "band":
            continue
        if t < t_start:
            (stuck.add if kind == "lock" else stuck.discard)(name)
            continue
        if stuck0 is None:
            stuck0 = set(stuck)
        out.append((t, name, kind))
    return (stuck if stuck0 is None else stuck0), out


def clusters(events: list[tuple], tol: float = 1e-7) -> tuple[list[list[tuple]], list[float]]:
    """Events within ``tol`` of each other as one instant (their order inside it is free)."""
    cl: list[list[tuple]] = []
    for e in events:
        if cl and e[0] - cl[-1][-1][0] < tol:
            cl[-1].append(e)
        else:
            cl.append([e])
    return [sorted(x[1:] for x in c) for c in cl], [c[0][0] for c in cl]


def compare_stick_slip(spec: dict[str, Any], t: np.ndarray, ref_spec: dict | None = None
                       ) -> tuple[CoreRun, Any, dict[str, float]]:
    """Core and reference on one spec (``ref_spec`` for the reference if given): the same
    stuck set after t = 0, the same events instant by instant; returns (core, reference,
    measured errors)."""
    core = CoreRun(spec, t)
    ref = StickSlipReference(ref_spec or spec).integrate(t)
    assert not ref.inconsistencies
    s0c, ec = core_mode_events(core)
    s0r, er = ref_mode_events(ref)
    assert s0c == s0r, (spec["name"], s0c, s0r)
    cc, tc = clusters(ec)
    cr, tr = clusters(er)
    assert cc == cr, (spec["name"], ec, er)
    dt = float(np.abs(np.array(tc) - np.array(tr)).max(initial=0.0))
    return core, ref, {"speed": speed_error(core.speeds, ref.speeds), "time": dt,
                       "events": len(ec)}


def holding_torques_agree(core: CoreRun, ref: Any, rtol: float = 1e-6) -> int:
    """friction_torque_ of each stuck clutch (region 2) equals the reference's group torque
    balance at the samples where both have it stuck; returns how many samples were compared."""
    names = friction_names(core.spec)
    n = 0
    for k, c in enumerate(core.spec["clutches"]):
        if c["model"] != "stick-slip":
            continue
        j = [f.name for f in StickSlipReference(core.spec).fe].index(names[k])
        both = (core.col("region_" + c["name"]) == 2) & ref.stuck[j]
        both[0] = False  # the initial row: the mode before the first resolution
        if not both.any():
            continue
        a, b = core.col("friction_torque_" + c["name"])[both], ref.friction_torques[k, both]
        scale = np.abs(b).max() + 1e-3 * np.abs(core.col("normal_force_" + c["name"])).max()
        assert np.abs(a - b).max() < rtol * scale, (c["name"], np.abs(a - b).max(), scale)
        n += int(both.sum())
    return n


SS_KW = dict(n_bodies=(3, 8), n_clutches=(2, 3), static_peak=0.0, band=(0.5, 2.0),
             force=(200.0, 1000.0), inertia_range=(0.05, 1.0), sources=0.5)


def pick_specs(model: str, seed: int, keep: tuple[int, ...]) -> list[dict]:
    """The ``keep``-th (1-based) specs of a seeded stream with initial speeds below 500 rad/s.
    The ones left out: a spec whose washer starts at a rounding-level slip (the core's
    exact-zero test, test_core_zero_slip_at_rounding_level) and a loop where the reference's
    holding torques are 7e-6 off."""
    rng = np.random.default_rng(seed)
    out, i = [], 0
    while len(out) < len(keep):
        spec = random_driveline(rng, model=model, hysteresis=0.5, **SS_KW)
        if max(abs(b["initial_speed"]) for b in spec["bodies"]) > 500.0:
            continue
        i += 1
        if i in keep:
            out.append(spec)
    return out


@pytest.mark.parametrize("model,seed,keep", [("stick-slip", 11, (1, 3, 8, 9, 10)),
                                             ("mixed", 12, (1, 4, 5, 9, 10))])
def test_random_stick_slip_against_reference(model, seed, keep):
    """Random drivelines with 2-3 stick-slip (or mixed) clutches and hysteresis washers."""
    t = np.linspace(0.0, T_RANDOM, 61)
    n_events = n_hold = 0
    for spec in pick_specs(model, seed, keep):
        core, ref, err = compare_stick_slip(spec, t)
        # measured: speeds <= 6.2e-8, event times <= 1.7e-9 s
        assert err["speed"] < 1e-4 and err["time"] < 1e-6, (spec["name"], err)
        n_events += err["events"]
        n_hold += holding_torques_agree(core, ref, rtol=1e-4)
    assert n_events >= 10 and n_hold >= 100  # measured 13 / 65 events, 207 / 230 samples


def test_dual_clutch_launch_against_reference():
    """The preset (stick-slip, static peak 1.1, the even clutch open and dragged round) with
    its ramps shortened: one lock-up of the odd clutch, the even clutch free throughout."""
    spec = quick(preset("dual-clutch-launch").native_spec())  # ramps 0.05-0.35 s
    t = np.linspace(0.0, 0.4, 81)
    core, ref, err = compare_stick_slip(spec, t)
    assert [e[1:] for e in ref_mode_events(ref)[1]] == [("clutch:odd_clutch", "lock")]
    # measured: 1.3e-9 relative, 6e-12 s
    assert err["speed"] < 1e-4 and err["time"] < 1e-6, err
    assert holding_torques_agree(core, ref, rtol=1e-6) > 10
    assert abs(core.lockup_times()[0] - ref.event_times("clutch:odd_clutch", "lock")[0]) < 1e-6


# ---- constructed simultaneous events --------------------------------------------------------
def body(name: str, J: float, w: float) -> dict:
    return {"name": name, "inertia": J, "ground_damping": 0.0, "initial_speed": w}


def clutch(name: str, a: int, b: int, capacity: float, normal: list[dict] | None = None,
           model: str = "stick-slip") -> dict:
    """A constant-mu clutch (z R mu = 0.08 m: capacity / 0.08 N of normal force)."""
    return {"name": name, "first": a, "second": b, "ratio": 1.0, "scale": 1.0,
            "lining": {"name": "const", "coefficients": [0.4]}, "radius": 0.1, "faces": 2,
            "model": model, "band_speed": 0.1, "static_peak": 1.0, "torque_cap": math.inf,
            "normal_force": {"kind": "signal", "terms": normal or [
                {"kind": "constant", "value": capacity / 0.08}]}}


def source(body_index: int, terms: list[dict]) -> dict:
    return {"name": "s", "body": body_index, "factor": 1.0,
            "torque": {"kind": "signal", "terms": terms}}


def steps_as_ramps(spec: dict, width: float = 1e-7) -> dict:
    """The spec with every step term a ramp of ``width`` s: for the reference, which chatters
    at a step that lifts a holding torque over its capacity (it locates a crossing just
    before the step, where nothing is over)."""
    s = copy.deepcopy(spec)
    terms = [x for c in s["clutches"] for x in c["normal_force"].get("terms", [])]
    terms += [x for src in s["sources"] for x in src["torque"].get("terms", [])]
    for x in terms:
        if x["kind"] == "step":
            t0, h = x.pop("time"), x.pop("height")
            x.update(kind="ramp", start=t0, end=t0 + width, height=h)
    return s


def spec_of(bodies, clutches=(), compliances=(), sources=()) -> dict:
    return {"name": "case", "bodies": list(bodies), "compliances": list(compliances),
            "clutches": list(clutches), "sources": list(sources),
            "members": [{"name": b["name"], "group": i, "factor": 1.0}
                        for i, b in enumerate(bodies)],
            "outputs": {"judder_compliance": -1, "vehicle_body": len(bodies) - 1,
                        "vehicle_travel_per_radian": 0.01, "speed_body": len(bodies) - 1}}


def test_two_clutches_lock_at_one_instant():
    """A hub driving two identical discs through identical clutches: both lock at once
    (t = W / (T (1/J0 + 2/J1)) ... by symmetry), as one instant, and nothing after."""
    J0, J1, W, T = 0.5, 0.1, 100.0, 80.0
    spec = spec_of([body("hub", J0, W), body("d1", J1, 0.0), body("d2", J1, 0.0)],
                   [clutch("c1", 0, 1, T), clutch("c2", 0, 2, T)])
    t_lock = W / (T * (2.0 / J0 + 1.0 / J1))  # slip rate: 2T/J0 + T/J1
    t = np.linspace(0.0, 0.5, 101)
    core, ref, err = compare_stick_slip(spec, t)
    ev = core_mode_events(core)[1]
    assert sorted(e[1:] for e in ev) == [("clutch:c1", "lock"), ("clutch:c2", "lock")]
    assert abs(ev[0][0] - t_lock) < 1e-9 and abs(ev[1][0] - t_lock) < 1e-9  # measured 0
    assert len(core.events) <= 4  # no chatter
    assert err["speed"] < 1e-9
    assert np.allclose(core.speeds[:, -1], J0 * W / (J0 + 2 * J1), rtol=1e-12)


def test_break_away_releases_one_of_two_locked_clutches():
    """hub -c0- b1 -c1- b2 turning together; a torque step T on the hub at 0.1 s. Locked,
    c0 must hold T (J1+J2)/J and c1 T J2/J, both above their capacities; once c0 slips it
    drives {b1, b2} with its capacity M0 and c1 holds M0 J2/(J1+J2) < M1: only c0 breaks away."""
    J0, J1, J2, T, t_step = 0.2, 0.1, 0.3, 200.0, 0.1037  # off the output grid
    J = J0 + J1 + J2
    M0, M1 = 60.0, 70.0
    assert T * (J1 + J2) / J > M0 and T * J2 / J > M1 and M0 * J2 / (J1 + J2) < M1
    spec = spec_of([body("hub", J0, 50.0), body("b1", J1, 50.0), body("b2", J2, 50.0)],
                   [clutch("c0", 0, 1, M0), clutch("c1", 1, 2, M1)],
                   sources=[source(0, [{"kind": "step", "time": t_step, "height": T}])])
    t = np.linspace(0.0, 0.3, 301)
    core, ref, err = compare_stick_slip(spec, t, steps_as_ramps(spec))
    s0, ev = core_mode_events(core)
    assert s0 == {"clutch:c0", "clutch:c1"}
    assert [e[1:] for e in ev] == [("clutch:c0", "slip")] and abs(ev[0][0] - t_step) < 1e-12
    assert len(core.events) <= 4  # the law change and the break-away: no chatter
    assert err["speed"] < 1e-6 and err["time"] < 1e-6, err
    after = (t > t_step) & (core.col("region_c1") == 2)
    assert after.sum() > 150
    ft = core.col("friction_torque_c1")[after]
    assert np.allclose(ft, M0 * J2 / (J1 + J2), rtol=1e-9)  # the group's torque balance
    assert holding_torques_agree(core, ref, rtol=1e-6) > 250


def test_normal_force_step_breaks_a_locked_group():
    """hub -c0- b1 -c1- b2, driven by a constant torque T on the hub, locked; at 0.1 s c1's
    normal force steps down so that its capacity falls below the T J2/J it holds: it breaks
    away exactly at the step (no crossing: a jump), c0 keeps holding, c1 slips at M1' after."""
    J0, J1, J2, T, t_step = 0.2, 0.1, 0.3, 100.0, 0.1037
    J = J0 + J1 + J2
    hold1 = T * J2 / J
    M0, M1, M1_low = 200.0, 1.5 * hold1, 0.5 * hold1
    f1 = [{"kind": "constant", "value": M1 / 0.08},
          {"kind": "step", "time": t_step, "height": (M1_low - M1) / 0.08}]
    spec = spec_of([body("hub", J0, 50.0), body("b1", J1, 50.0), body("b2", J2, 50.0)],
                   [clutch("c0", 0, 1, M0), clutch("c1", 1, 2, M1, normal=f1)],
                   sources=[source(0, [{"kind": "constant", "value": T}])])
    t = np.linspace(0.0, 0.3, 301)
    core, ref, err = compare_stick_slip(spec, t, steps_as_ramps(spec))
    s0, ev = core_mode_events(core)
    assert s0 == {"clutch:c0", "clutch:c1"}
    assert [e[1:] for e in ev] == [("clutch:c1", "slip")] and abs(ev[0][0] - t_step) < 1e-12
    assert len(core.events) <= 4  # the law change and the break-away: no chatter
    assert err["speed"] < 1e-6 and err["time"] < 1e-6, err
    before = t < t_step
    assert np.allclose(core.col("friction_torque_c1")[before][1:], hold1, rtol=1e-9)
    after = t > t_step
    assert np.allclose(core.col("friction_torque_c1")[after], M1_low, rtol=1e-12)
    # c0 holds {hub} against {b1} driven by c1's M1_low: (T J1 + ... ) from the balance
    hold0 = (T - (T - M1_low) * J0 / (J0 + J1))
    assert np.allclose(core.col("friction_torque_c0")[after], hold0, rtol=1e-9)
    assert holding_torques_agree(core, ref, rtol=1e-6) > 250


# ---- 4. balances of the core's own output -------------------------------------------------
def source_work(spec: dict[str, Any], t: np.ndarray, angle, speed) -> np.ndarray:
    """Work of the spec's torque sources from the rows [J]: sum over sources of the integral
    of factor T dtheta (trapezoid in the body's angle; T from the reference's laws, an engine
    map at the body's own speed)."""
    from clutchjudder._driveline_reference import TorqueSource

    W = np.zeros(t.size)
    for s in spec["sources"]:
        src = TorqueSource(s)
        name = spec["bodies"][src.body]["name"]
        th, w = angle(name), speed(name)
        T = np.array([src.factor * src.torque(float(x), src.factor * float(v))
                      for x, v in zip(t, w, strict=True)])
        W += np.concatenate([[0.0], np.cumsum(0.5 * (T[1:] + T[:-1]) * np.diff(th))])
    return W


def energy_residual(res: DrivelineResult) -> float:
    """max |E_kin + E_spring + losses - E(0) - W_sources| / (E(0) + max |W_sources|)."""
    spec = res.driveline.native_spec()
    W = source_work(spec, res.t, lambda b: res.column("angle_" + b),
                    lambda b: res.column("speed_" + b))
    total = res.kinetic_energy + res.spring_energy + res.energy_losses - W
    scale = total[0] + np.abs(W).max()
    return float(np.abs(total - total[0]).max() / scale)


@pytest.mark.parametrize("name", ["paper", "dual-mass-flywheel", "front-wheel-drive",
                                  "dual-clutch-launch"])
def test_preset_energy_and_momentum_balances(name):
    dl = preset(name)
    res = cj.simulate(dl, core="general", solver=cj.SolverOptions(rtol=1e-8, atol=1e-8,
                                                                  output_rate_hz=10000.0))
    assert isinstance(res, DrivelineResult)
    e = energy_residual(res)
    assert e < 1e-7, (name, e)  # measured 1.1e-11, 3.7e-11, 2.9e-9 (FWD: map), 6.1e-11
    spec = dl.native_spec()
    if not spec["sources"] and all(b["ground_damping"] == 0 for b in spec["bodies"]) and all(
            el["ratio"] == 1.0 for el in spec["compliances"] + spec["clutches"]):
        P = res.angular_momentum  # the paper and the DMF: measured 1.9e-13, 4.0e-13
        assert np.abs(P - P[0]).max() < 1e-9 * abs(P[0])


@pytest.mark.parametrize("model,ratios", [("karnopp", (0.3, 4.0)), ("stick-slip", (1.0, 1.0)),
                                          ("mixed", (0.3, 4.0))])
def test_random_energy_and_momentum_balances(model, ratios):
    """Core output alone: energy on random drivelines (sources and washers included); with
    every ratio 1 and no source or ground damping, sum J w constant too."""
    from clutchjudder._driveline_reference import SpringCurve

    unit = ratios == (1.0, 1.0)
    specs = random_specs(6, 21, **{**SS_KW, "n_bodies": (3, 12), "model": model,
                                   "hysteresis": 0.0 if model == "karnopp" else 0.4,
                                   "ratio_range": ratios, "sources": 0.0 if unit else 0.6})
    t = np.linspace(0.0, T_RANDOM, 3001)
    worst_e = worst_p = 0.0
    if model == "mixed":
        del specs[4]  # test_core_energy_jump_at_normal_force_step
    for spec in specs:
        if unit:
            for el in spec["compliances"] + spec["clutches"]:
                el["ratio"] = 1.0
            for c in spec["clutches"]:
                c["scale"] = 1.0
        r = CoreRun(spec, t, rtol=1e-9, atol=1e-9)
        ke = sum(0.5 * b["inertia"] * r.col("speed_" + b["name"]) ** 2 for b in spec["bodies"])
        pe = sum(np.array([SpringCurve(c["angles"], c["torques"], c["stiffness"]).energy(x)
                           for x in r.col("twist_" + c["name"])]) for c in spec["compliances"])
        losses = r.col("energy_clutch") + r.col("energy_hysteresis") + r.col("energy_damping")
        W = source_work(spec, t, lambda b, r=r: r.col("angle_" + b),
                         lambda b, r=r: r.col("speed_" + b))
        total = ke + pe + losses - W
        worst_e = max(worst_e, float(np.abs(total - total[0]).max() / (total[0] + np.abs(W).max())))
        if unit and not any(b["ground_damping"] for b in spec["bodies"]):
            P = sum(b["inertia"] * r.col("speed_" + b["name"]) for b in spec["bodies"])
            scale = sum(b["inertia"] * np.abs(r.col("speed_" + b["name"])) for b in spec["bodies"])
            worst_p = max(worst_p, float(np.abs(P - P[0]).max() / scale.max()))
    # measured: energy 1.1e-7 (Karnopp), 1.1e-8 (mixed); momentum 0 (stick-slip, unit ratios)
    assert worst_e < 1e-6 and worst_p < 1e-12


# ---- 5. bad input through the core's limits ----------------------------------------------
def _washer_chain(n_washers: int) -> Driveline:
    d = preset("paper").to_dict()
    n = n_washers + 2
    d["bodies"] = [{"name": f"b{i}", "inertia": 0.1, "initial_speed": 10.0 if i == 0 else 0.0}
                   for i in range(n)]
    d["compliances"] = [{"name": f"k{i}", "first": f"b{i}", "second": f"b{i + 1}",
                         "spring": {"stiffness": 1000.0}, "hysteresis": 1.0}
                        for i in range(1, n - 1)]
    d["clutches"][0]["first"], d["clutches"][0]["second"] = "b0", "b1"
    d["outputs"] = {"judder_compliance": "k1", "vehicle_body": f"b{n - 1}", "speed_body": "b1",
                    "vehicle_travel_per_radian": 0.01}
    return Driveline.from_dict(d)


def test_core_limits_refuse_with_a_named_value_error():
    """17 hysteresis washers (the Python description allows them; the core holds 16)."""
    _core.DrivelineModel(_washer_chain(16).native_spec())  # 16 is fine
    dl = _washer_chain(17)
    with pytest.raises(ValueError, match="at most 16 hysteresis washers"):
        _core.DrivelineModel(dl.native_spec())
    with pytest.raises(cj.ParameterError, match="at most 16 hysteresis washers") as e:
        cj.simulate(dl, t_end=0.1)
    assert "driveline" in str(e.value)
    # spec-level limits the Python side never builds
    spec = random_driveline(np.random.default_rng(1), n_bodies=4, normal="signal")
    bad = copy.deepcopy(spec)
    bad["clutches"][0]["normal_force"]["terms"] = [{"kind": "constant", "value": 1.0}] * 65
    with pytest.raises(ValueError, match="at most 64 terms"):
        _core.DrivelineModel(bad)
    bad = copy.deepcopy(spec)
    bad["bodies"] = bad["bodies"] * 9  # 36 bodies
    with pytest.raises(ValueError, match="between 2 and 32"):
        _core.DrivelineModel(bad)
    bad = copy.deepcopy(spec)
    bad["bodies"][1]["inertia"] = 0.0
    with pytest.raises(ValueError, match="positive inertia"):
        _core.DrivelineModel(bad)


# ---- reproducers of core bugs (fixed) -------------------------------------------------------
def _run_with_events(m, t, method, rtol, values=True):
    """A successful native run and its events as (kind, element[, value])."""
    kinds = {v: k for k, v in _core.DRIVELINE_EVENT_KINDS.items()}
    r = _core.run_driveline(m, m.initial_state(), t, rtol, rtol * 1e-2, 10**7, 10**5, 0.0,
                            method=method)
    assert r["flag"] == 0, r["message"]
    return r, [(kinds[int(e[1])], int(e[2]), *((int(e[3]),) if values else ())) for e in r["events"]]


def test_verner_finds_a_band_entered_and_left_within_one_step():
    """Random driveline 34 of seed 0 (12 bodies): its clutch enters the Karnopp band at
    0.14535 s and leaves it 1.4 ms later, inside one Verner step; with the switching functions
    looked at only at step ends, Verner lost both events at rtol 1e-6 and 1e-8 (speeds 3e-2
    off). They are looked at every radian of the fastest mode now (runge_kutta.hpp)."""
    from _random_drivelines import random_driveline

    rng = np.random.default_rng(0)
    for _ in range(35):
        spec = random_driveline(rng)
    m = _core.DrivelineModel(spec)
    t = np.linspace(0.0, 0.3, 61)

    def run(method, rtol):
        return _run_with_events(m, t, method, rtol, values=False)

    ref, ref_events = run(0, 1e-11)
    assert ("lock_up", 0) in ref_events
    n = m.n_bodies
    scale = np.abs(ref["output"][:, 1:1 + n]).max()
    for rtol in (1e-6, 1e-8):
        r, events = run(1, rtol)
        assert events == ref_events, rtol
        assert np.abs(r["output"][:, 1:1 + n] - ref["output"][:, 1:1 + n]).max() < 1e-5 * scale
def test_core_band_edge_with_static_peak():
    """Two bodies held in the band by a constant torque: the band torque per slip is
    edge / w0 with edge = z R (mu(R w0) + (p - 1) mu(0)) Fn (docs/drivelines.md: the band's
    edge raised by the static excess, the paper's at p = 1). mu(v) = 0.4 + 0.05 v,
    R w0 = 0.05 m/s: 241 N m s/rad where z R p mu(0) Fn would give 240."""
    c = clutch("c", 0, 1, 80.0, model="karnopp")
    c.update(lining={"name": "lin", "coefficients": [0.4, 0.05]}, static_peak=1.5,
             band_speed=0.5)
    spec = spec_of([body("a", 0.5, 10.0), body("b", 0.1, 10.0)], [c],
                   sources=[source(0, [{"kind": "constant", "value": 30.0}])])
    run = CoreRun(spec, np.linspace(0.0, 0.5, 51))
    band = run.col("region_c") == 0
    ratio = run.col("friction_torque_c")[band][10:] / run.col("slip_c")[band][10:]
    fn = 80.0 / 0.08
    edge = 2 * 0.1 * ((0.4 + 0.05 * 0.05) + 0.5 * 0.4) * fn  # z R (mu(R w0) + (p - 1) mu(0)) Fn
    assert np.allclose(ratio, edge / 0.5, rtol=1e-9), (ratio[0], edge / 0.5)


def test_core_zero_slip_at_rounding_level():
    """mode_at took a stick-slip element's slip for zero only when exactly 0.0: a rigid start
    through a ratio of 0.3 gives -1.8e-15 rad/s in the core, and the washer started slipping
    (torque -H in row 0) to stick at 2.8e-12 s. Zero to rounding (root_shifts' tolerance) is
    zero now, and the start is projected onto the stuck set."""
    n = 0.3
    wa, wb = 10.0, 10.0 / n
    assert wa - n * wb == 0.0
    spec = spec_of([body("a", 0.1, wa), body("b", 0.2, wb)],
                   compliances=[{"name": "k", "first": 0, "second": 1, "ratio": n, "angles": [],
                                 "torques": [], "stiffness": [1000.0], "damping": 0.0,
                                 "hysteresis": 5.0, "initial_twist": 0.0}],
                   sources=[source(0, [{"kind": "constant", "value": 2.0}])])
    run = CoreRun(spec, np.linspace(0.0, 0.1, 11))
    ref = StickSlipReference(spec).integrate(np.linspace(0.0, 0.1, 11))
    hold = ref.element_torques[0, 0]  # the washer holding the group against the source
    m = run.model
    assert m.mode_at(0.0, m.initial_state())[0] == [2]  # stuck from the start
    assert not [e for e in run.events if e[1] in ("washer_stick", "washer_slip")]
    assert abs(run.col("torque_k")[0] - hold) < 1e-9


def test_core_energy_jump_at_normal_force_step():
    """energy_clutch jumped by 2.9e-3 J at a Step of a capped stick-slip clutch's normal force
    (t = 0.03127 s) and by 6.9e-3 J at the next: the phase ending at a step evaluated the load
    after the jump at its end point (quadrature, collocation). A phase now sees the value
    before a jump at its end (Term::eval's t_ref)."""
    from clutchjudder._driveline_reference import SpringCurve

    spec = random_specs(6, 21, **{**SS_KW, "n_bodies": (3, 12), "model": "mixed",
                                  "hysteresis": 0.4, "sources": 0.6})[4]
    assert not spec["sources"]
    t = np.linspace(0.0, 0.1, 1001)
    r = CoreRun(spec, t, rtol=1e-10, atol=1e-10)
    ke = sum(0.5 * b["inertia"] * r.col("speed_" + b["name"]) ** 2 for b in spec["bodies"])
    pe = sum(np.array([SpringCurve(c["angles"], c["torques"], c["stiffness"]).energy(x)
                       for x in r.col("twist_" + c["name"])]) for c in spec["compliances"])
    losses = r.col("energy_clutch") + r.col("energy_hysteresis") + r.col("energy_damping")
    total = ke + pe + losses
    assert np.abs(total - total[0]).max() < 1e-6 * total[0]


def test_verner_finds_a_slip_reversal_inside_one_step():
    """Random stick-slip driveline 0 of seed 2 (washers too): clutch c0 slips through zero at
    0.07888 s and back at 0.08038 s, 1.5 ms inside a 7 ms Verner step; at one check per radian
    of the fastest spring mode (4 ms here) the reversal was lost and the run went 0.5 rad/s off.
    Explicit steps are looked at in at least 8 points now."""
    from _random_drivelines import random_driveline

    spec = random_driveline(np.random.default_rng(2), model="stick-slip", hysteresis=0.3)
    m = _core.DrivelineModel(spec)
    t = np.linspace(0.0, 0.3, 61)

    def run(method, rtol):
        return _run_with_events(m, t, method, rtol)

    ref, ref_events = run(0, 1e-11)
    assert ("slip", 0, 1) in ref_events and ("slip", 0, -1) in ref_events
    r, events = run(1, 1e-8)
    assert events == ref_events
    n = m.n_bodies
    scale = np.abs(ref["output"][:, 1:1 + n]).max()
    assert np.abs(r["output"][:, 1:1 + n] - ref["output"][:, 1:1 + n]).max() < 1e-4 * scale


def test_a_forced_phase_whose_collocation_does_not_converge_goes_on_with_verner():
    """Random Karnopp driveline 36 of seed 12: three clutches in their bands, one under a
    table-ramped load (the forced phase). Its collocation passed only at 2^-20 of the longest
    step, and auto ran out of solver.max_steps at 0.282 s (ARK_TOO_MUCH_WORK) where Verner and
    BDF finish. A collocation that needs 20 halvings is a failure now, and the general driver
    goes on with Verner for the phase. (Why the estimate does not shrink there is open.)"""
    from _random_drivelines import random_driveline

    rng = np.random.default_rng(12)
    for _ in range(37):
        spec = random_driveline(rng, model="karnopp", hysteresis=0.0)
    m = _core.DrivelineModel(spec)
    t = np.linspace(0.0, 0.4, 81)
    auto = _core.run_driveline(m, m.initial_state(), t, 1e-8, 1e-10, 10**6, 10**5, 0.0, method=2)
    assert auto["flag"] == 0, auto["message"]
    ref = _core.run_driveline(m, m.initial_state(), t, 1e-11, 1e-13, 10**7, 10**5, 0.0, method=0)
    n = m.n_bodies
    scale = np.abs(ref["output"][:, 1:1 + n]).max()
    assert np.abs(auto["output"][:, 1:1 + n] - ref["output"][:, 1:1 + n]).max() < 1e-6 * scale
