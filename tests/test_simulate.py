"""simulate(): events, failure handling, threads and memory; what the Python layer caches
and what importing the package loads."""

import math
import pickle
import subprocess
import sys
import threading
import types

import numpy as np
import pytest

import clutchjudder as cj
from clutchjudder import IntegrationError, ParameterError, _core
from clutchjudder._common import SOLVER_METHODS, output_times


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


# ---- no wrong answer marked ok: rows that are not finite fail (checked by the core) ----------
@pytest.mark.parametrize("core", ["paper", "general"])
def test_non_finite_rows_fail_where_the_free_rotation_overflows(core):
    # Before contact the flywheel turns freely, angle = w0 t exactly: at w0 = 1e308 rad/s the
    # angle passes the largest double (1.797e308) after 1.797 s, and only that column goes inf.
    # Both cores check their rows as they write them.
    p = cj.paper_parameters("A-const").replace(**{"initial.flywheel_speed": 1e308})
    with pytest.raises(IntegrationError, match="non-finite") as err:
        cj.simulate(p, t_end=3.0, output_rate_hz=10, core=core)
    e = err.value
    assert (e.flag, e.code, e.t_reached) == ("NON_FINITE_OUTPUT", -1, 3.0)
    part = e.partial
    angle = part.angle["flywheel"]
    overflow = part.t > sys.float_info.max / 1e308
    assert np.array_equal(~np.isfinite(angle), overflow) and overflow.any()
    if core == "paper":
        others = np.delete(part.data, cj.result.COLUMNS.index("angle_flywheel"), axis=1)
        assert np.isfinite(others).all()
    # one decade slower, the same run is finite everywhere and passes, with the exact angle
    q = cj.paper_parameters("A-const").replace(**{"initial.flywheel_speed": 1e307})
    r = cj.simulate(q, t_end=3.0, output_rate_hz=10, core=core)
    assert np.array_equal(r.angle["flywheel"], 1e307 * r.t)


def test_the_core_flags_non_finite_rows_itself():
    p = cj.paper_parameters("A-const").replace(**{"initial.flywheel_speed": 1e308})
    s = p.solver
    args = (s.rtol, s.atol, s.max_steps, s.max_events, s.max_step, s.max_order,
            s.stability_limit_detection, SOLVER_METHODS[s.method])
    raw = _core.run(p.to_native(), p.initial_state(), output_times(3.0, 10.0), *args)
    assert (raw["flag"], raw["flag_name"]) == (-1, "NON_FINITE_OUTPUT")
    assert not np.isfinite(raw["output"][:raw["rows"]]).all()
    ok = _core.run(p.to_native(), p.initial_state(), output_times(1.5, 10.0), *args)
    assert ok["flag"] == 0 and np.isfinite(ok["output"][:ok["rows"]]).all()


# ---- what simulate() caches: the same answers, bit for bit ------------------------------------
def test_simulate_equals_the_bare_core_on_fresh_inputs(paper_results):
    # simulate() runs a cached native model, initial state and output grid: a bare core call on
    # inputs built afresh gives the same rows and events, bit for bit
    p = cj.paper_parameters("B")
    s = p.solver
    raw = _core.run(p.to_native(), p.initial_state(), output_times(s.t_end, s.output_rate_hz),
                    s.rtol, s.atol, s.max_steps, s.max_events, s.max_step, s.max_order,
                    s.stability_limit_detection, SOLVER_METHODS[s.method])
    for r in (paper_results["B"], cj.simulate(p), cj.simulate(p)):
        assert np.array_equal(r.data, raw["output"][:raw["rows"]])
        assert np.array_equal(r.raw_events, raw["events"])
        assert r.stats.steps == raw["stats"]["steps"]
        assert [(e.t, e.kind, e.value) for e in r.events] == [
            (t, cj.result.EVENT_NAMES[int(k)], int(v)) for t, k, v in raw["events"]]


def test_the_native_model_is_built_once_and_never_pickled():
    p = cj.paper_parameters("C")
    a, b = cj.simulate(p, output_rate_hz=50), cj.simulate(p, rtol=1e-7)
    assert a.native_model is b.native_model  # solver options are not part of the model
    model, y0 = p._native
    assert not y0.flags.writeable and np.array_equal(y0, p.initial_state())
    q = pickle.loads(pickle.dumps(p))
    assert q == p and "_native" not in q.__dict__
    assert np.array_equal(cj.simulate(q, output_rate_hz=50).data, a.data)


def test_keyword_overrides_are_those_of_replace():
    p = cj.paper_parameters("D")
    changes = {"solver.rtol": 1e-7, "solver.t_end": 4.6, "solver.output_rate_hz": 250.0}
    ref = cj.simulate(p.replace(**changes))
    for _ in range(2):  # the second call takes the cached options
        r = cj.simulate(p, rtol=1e-7, t_end=4.6, output_rate_hz=250.0)
        assert r.params == p.replace(**changes) and r.params.name == p.name
        assert np.array_equal(r.data, ref.data)
    # 5 and 5.0 end up as replace() stores them, whichever the cache saw first
    for t_end in (5, 5.0, 5):
        got = cj.simulate(p, t_end=t_end, output_rate_hz=10).params.solver
        want = p.replace(**{"solver.t_end": t_end, "solver.output_rate_hz": 10}).solver
        assert got == want and type(got.t_end) is type(want.t_end)
    # solver= and keywords together: the keywords apply to the given options
    bdf = cj.SolverOptions(method="bdf", output_rate_hz=100.0)
    r = cj.simulate(p, solver=bdf, t_end=4.5)
    assert r.params.solver == p.replace(solver=bdf).replace(**{"solver.t_end": 4.5}).solver
    with pytest.raises(ParameterError, match=r"solver.rtol = \[1\]"):
        cj.simulate(p, rtol=[1])  # unhashable: checked without the cache


# ---- what importing the package loads -------------------------------------------------------
def _fresh(code: str) -> str:
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    return out.stdout.strip()


HEAVY = ("numpy", "scipy", "matplotlib", "pandas", "clutchjudder.driveline",
         "clutchjudder.sweep", "clutchjudder.parameters")


@pytest.mark.parametrize("code", [
    "import clutchjudder",
    "import clutchjudder.cli as c; c.build_parser()",  # what --help and --version run
])
def test_import_and_the_command_line_load_no_heavy_module(code):
    loaded = _fresh(f"{code}\nimport sys\n"
                    f"print(sorted(m for m in sys.modules if m.startswith({HEAVY!r})))")
    assert loaded == "[]"


def test_public_names_resolve_when_first_used():
    # every public name is its home module's object; simulate, modes and sweep stay the
    # functions even when their submodules were imported first
    out = _fresh(
        "import clutchjudder.simulate, clutchjudder.modes, clutchjudder.sweep\n"
        "import clutchjudder as cj, inspect\n"
        "print([n for n in ('simulate', 'modes', 'sweep') if not inspect.isfunction(getattr(cj, n))])")
    assert out == "[]"
    for name in cj.__all__:
        obj = getattr(cj, name)
        if isinstance(obj, (type, types.FunctionType)):  # defined under that name in the package
            assert obj.__name__ == name and obj.__module__.startswith("clutchjudder.")
            assert getattr(sys.modules[obj.__module__], name) is obj
    assert cj.PAPER_LININGS is sys.modules["clutchjudder.friction"].PAPER_LININGS
    assert cj.driveline is sys.modules["clutchjudder.driveline"]  # a submodule, as before
    assert cj.__version__ == _core.__version__
    with pytest.raises(AttributeError, match="no attribute 'no_such_name'"):
        cj.no_such_name  # noqa: B018
