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
from clutchjudder.driveline import Driveline, preset
from clutchjudder.driveline_result import DrivelineResult
from clutchjudder._driveline_reference import DrivelineReference, DrivelineLaws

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
        # measured: <= 4.6e-5 (a 3-body chain with a rigid ratio-0.4 spring turning at 190
        # rad/s: the reference's absolute angles lose the twist), otherwise <= 1.5e-7
        assert speed_error(core.speeds, ref.speeds) < 1e-4, spec["name"]
        assert lockup_error(core.lockup_times(), ref.lockup_times) < 1e-4, spec["name"]
        locks += sum(math.isfinite(x) for x in ref.lockup_times)  # measured <= 3.6e-9 s
    assert locks >= 8


@pytest.mark.parametrize("method", ["verner", "bdf"])
def test_random_karnopp_every_method(karnopp_randoms, method):
    t, specs, refs = karnopp_randoms
    for i in (1, 2, 7):  # 9 bodies with two lock-ups, a loop, 11 bodies
        core = CoreRun(specs[i], t, method=method)
        assert speed_error(core.speeds, refs[i].speeds) < 1e-4
        assert lockup_error(core.lockup_times(), refs[i].lockup_times) < 1e-4
