"""simulate(): events, failure handling, threads and memory."""

import math
import threading

import numpy as np
import pytest

import clutchjudder as cj
from clutchjudder import IntegrationError, ParameterError


def test_result_layout_and_events(paper_results):
    r = paper_results["B"]
    assert r.t[0] == 0.0 and r.t[-1] == 5.0 and len(r.t) == 5001
    assert set(r.speed) == {"flywheel", "disc", "hub", "gearbox", "differential", "wheels",
                            "vehicle"}
    kinds = [e.kind for e in r.events]
    assert kinds[0] == "contact" and r.events[0].t == pytest.approx(3.8 / 0.9, rel=1e-12)
    assert "lock_up" in kinds and "cap_on" in kinds and "release_end" in kinds
    assert r.contact_time < r.lockup_time < 5.0
    assert r.stats.steps > 0 and r.stats.restarts == len(r.events) - 1  # contact starts CVODE
    assert np.all(r.locked == (r.t >= r.lockup_time)) or r.metrics["reslips"] > 0
    assert r.metrics["locked_up"] is True


def test_before_contact_the_solution_is_exact(paper_results):
    r = paper_results["A"]
    pre = r.t < r.contact_time
    w0 = cj.paper_parameters().initial.flywheel_speed
    assert np.array_equal(r.speed["flywheel"][pre], np.full(pre.sum(), w0))
    assert np.allclose(r.angle["flywheel"][pre], w0 * r.t[pre], rtol=1e-15)
    for body in ("disc", "hub", "vehicle"):
        assert not r.speed[body][pre].any() and not r.angle[body][pre].any()
    assert not r.clamp_load[pre].any() and not r.friction_torque[pre].any()


def test_events_do_not_depend_on_the_output_grid(paper_results):
    coarse = cj.simulate(cj.paper_parameters("B"), output_rate_hz=37.0)
    # the grid enters only through CVODE's first-step estimate after a restart (it uses
    # tout), so event times agree to the solver tolerance, not to round-off
    assert coarse.lockup_time == pytest.approx(paper_results["B"].lockup_time, abs=1e-6)
    assert coarse.t[-1] == 5.0


def test_run_ending_before_contact_takes_no_step():
    r = cj.simulate(cj.paper_parameters(), t_end=3.0, output_rate_hz=10)
    assert r.stats.steps == 0 and math.isnan(r.lockup_time)
    assert math.isnan(r.metrics["flywheel_drop_pct"])


def test_step_budget_failure_raises_with_partial_result():
    p = cj.paper_parameters("B").replace(**{"solver.max_steps": 300})
    with pytest.raises(IntegrationError) as err:
        cj.simulate(p)
    e = err.value
    # the flag of the integrator that failed: CVODE's CV_* or ARKODE's ARK_* (same numbers)
    assert e.flag in ("CV_TOO_MUCH_WORK", "ARK_TOO_MUCH_WORK") and e.code == -1
    assert p.engagement.release_time * 0.8 < e.t_reached < 5.0
    assert e.flag in str(e) and f"{e.t_reached:.6g}"[:4] in str(e)
    part = e.partial
    assert len(part.t) > 0 and part.t[-1] <= e.t_reached
    assert np.isfinite(part.data).all()


def test_step_budget_runs_out_in_the_exponential_integrator():
    # the paper engagement takes ~540 exponential steps to the cap at 4.76 s, ~780 in all
    p = cj.paper_parameters("B").replace(**{"solver.max_steps": 700})
    with pytest.raises(IntegrationError, match="exponential integrator") as err:
        cj.simulate(p)
    assert err.value.flag == "ARK_TOO_MUCH_WORK" and 4.76 < err.value.t_reached < 5.0
    assert np.isfinite(err.value.partial.data).all()


def test_chattering_guard_raises():
    p = cj.paper_parameters("B").replace(**{"solver.max_events": 2})
    with pytest.raises(IntegrationError, match="TOO_MANY_EVENTS"):
        cj.simulate(p)


def test_bad_keyword_overrides():
    with pytest.raises(ParameterError, match="solver.rtol"):
        cj.simulate(cj.paper_parameters(), rtol=-1.0)
    with pytest.raises(ParameterError, match="solver.t_end"):
        cj.simulate(cj.paper_parameters(), t_end=float("nan"))
    with pytest.raises(TypeError):
        cj.simulate({"lining": "A"})


def test_threads_give_identical_results():
    params = [cj.paper_parameters(lin) for lin in ("A", "B", "C", "D")] * 2
    serial = [cj.simulate(p, output_rate_hz=200).data for p in params]
    out: list = [None] * len(params)

    def work(i):
        out[i] = cj.simulate(params[i], output_rate_hz=200).data

    threads = [threading.Thread(target=work, args=(i,)) for i in range(len(params))]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for a, b in zip(serial, out, strict=True):
        assert np.array_equal(a, b)


def _rss_kib() -> int:
    with open("/proc/self/statm") as fh:
        return int(fh.read().split()[1]) * 4


def test_repeated_calls_do_not_leak():
    p = cj.paper_parameters("B").replace(**{"solver.t_end": 4.5, "solver.output_rate_hz": 20.0})
    for _ in range(200):
        cj.simulate(p)
    before = _rss_kib()
    for _ in range(3000):
        cj.simulate(p)
    grown = _rss_kib() - before
    # a leaked CVODE workspace is > 10 KiB per call: 3000 calls would add > 30 MiB
    assert grown < 4096, f"RSS grew by {grown} KiB over 3000 calls"
