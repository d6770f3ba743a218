"""Batches and sweeps of drivelines, and drivelines of many bodies (issue 12).

Truth here: simulate() of each sample (the batch must be a faster way to the same numbers),
the thread count (results bit-identical), the paper's own batch for a driveline in its form,
and energy conservation on long chains (the general core's exponential phases are exact).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import clutchjudder as cj
from clutchjudder.batch import run_batch
from clutchjudder.driveline import DrivelineBuilder, preset
from clutchjudder.errors import ParameterError
from clutchjudder.parameters import SolverOptions, paper_parameters
from clutchjudder.sweep import SweepSpec, simulate_chunk, sweep
from clutchjudder.sweep._spec import base_to_dict

SHORT = SolverOptions(t_end=5.2, output_rate_hz=500)


def _dmf_samples(n: int = 4):
    base = preset("dual-mass-flywheel")
    return [base.replace(**{"clutches.clutch.normal_force.max_clamp_load": 5200.0 + 300.0 * k,
                            "compliances.arc_spring.hysteresis": 6.0 + 2.0 * k})
            for k in range(n)]


def _same(a: float, b: float) -> bool:
    return (math.isnan(a) and math.isnan(b)) or a == b


def test_a_batch_of_drivelines_is_simulate_bit_for_bit_whatever_the_threads():
    samples = _dmf_samples()
    one = run_batch(samples, threads=1, solver=SHORT)
    two = run_batch(samples, threads=2, solver=SHORT)
    assert one.ok.all() and two.ok.all()
    for k in one.metrics:
        assert all(_same(a, b) for a, b in zip(one.metrics[k], two.metrics[k], strict=True)), k
    for i, d in enumerate(samples):
        m = cj.simulate(d, solver=SHORT).metrics
        for k, v in m.items():
            assert _same(float(v), float(one.metrics[k][i])), (i, k)
    # the samples differ: the batch did not run one of them n times
    assert len(set(one.metrics["lockup_time_s"])) == len(samples)


def test_a_paper_form_driveline_runs_in_the_paper_batch():
    d = preset("paper")
    p = paper_parameters("A")
    mixed = run_batch([d, p, _dmf_samples(1)[0]], threads=2, solver=SHORT)
    alone = run_batch([p.replace(solver=SHORT)], threads=1)
    assert mixed.ok.all()
    for k in alone.metrics:
        assert _same(mixed.metrics[k][0], alone.metrics[k][0]), k
        # parameters keep their own solver options (the default 8 s run), not `solver`
        assert _same(mixed.metrics[k][1], cj.simulate(p).metrics[k]), k


def test_a_failed_driveline_sample_is_a_failure_with_its_reason_and_loses_nothing():
    samples = _dmf_samples(3)
    tight = SolverOptions(t_end=5.2, output_rate_hz=500, max_steps=50)
    out = run_batch(samples, threads=2, solver=tight)
    assert not out.ok.any()
    assert all(name == "ARK_TOO_MUCH_WORK" for name in out.flag_name)
    assert all("max_steps" in m for m in out.message)
    assert all(math.isnan(v) for v in out.metrics["lockup_time_s"])


def test_batch_rejects_a_bad_solver():
    with pytest.raises(ParameterError, match="solver"):
        run_batch(_dmf_samples(1), solver="fast")  # type: ignore[arg-type]


def test_traces_of_a_driveline_batch_are_its_rows_decimated():
    samples = _dmf_samples(2)
    out = run_batch(samples, threads=2, solver=SHORT, trace_rate_hz=100.0)
    assert out.traces is not None
    r = cj.simulate(samples[1], solver=SHORT)
    np.testing.assert_array_equal(out.traces[1], r.data[::5])


def test_a_sweep_over_a_driveline_file_reaches_its_fields_by_dotted_name(tmp_path):
    spec = SweepSpec.from_dict({
        "name": "dmf", "n": 4, "seed": 3, "design": "random",
        "base": {"driveline": "dual-mass-flywheel", "set": {"clutches.clutch.lining": "B"}},
        "parameters": {"compliances.arc_spring.hysteresis": {"dist": "uniform", "low": 5, "high": 15},
                       "bodies.primary.inertia": {"dist": "normal", "mean": 1.13, "std": 0.05}}})
    res = sweep(spec, out=tmp_path / "s")
    df = res.to_pandas()
    assert list(df["status"]) == ["ok"] * 4
    for j in range(4):
        d = spec.sample_parameters(j)
        assert d.get("clutches.clutch.lining").name == "B"
        m = cj.simulate(d).metrics
        assert df.loc[j, "lockup_time_s"] == m["lockup_time_s"]
    # the spec stores its driveline whole (as Dask workers receive it) and reads it back
    again = SweepSpec.from_dict(spec.to_dict())
    assert again.fingerprint() == spec.fingerprint()
    chunk = simulate_chunk(base_to_dict(spec.base), {k: v[:2] for k, v in spec.sample(0, 2).items()}, 2)
    assert list(chunk["status"]) == ["ok", "ok"]
    assert chunk["metrics"]["lockup_time_s"][1] == df.loc[1, "lockup_time_s"]


def test_a_sweep_names_an_unknown_driveline_field():
    from clutchjudder.sweep import SweepSpecError

    with pytest.raises(SweepSpecError, match="bodies.primary.inertiaa"):
        SweepSpec.from_dict({"name": "x", "n": 2, "base": {"driveline": "dual-mass-flywheel"},
                             "parameters": {"bodies.primary.inertiaa": {"dist": "uniform", "low": 1,
                                                                         "high": 2}}})
    with pytest.raises(SweepSpecError, match="base.driveline"):
        SweepSpec.from_dict({"name": "x", "n": 2, "base": {"driveline": "no-such-preset"},
                             "parameters": {"bodies.primary.inertia": {"dist": "uniform", "low": 1,
                                                                        "high": 2}}})


def chain(n: int, exact: bool = False):
    """A clutch between bodies 0 and 1, then n - 2 linear shafts: modes of ~5-400 Hz."""
    b = DrivelineBuilder("chain")
    b.body("b0", 1.0, initial_speed=100.0)
    for i in range(1, n):
        b.body(f"b{i}", 0.02 + 0.5 * (i % 3) + (20.0 if i == n - 1 else 0.0))
    b.clutch("clutch", "b0", "b1", friction_model="stick-slip" if exact else "karnopp")
    for i in range(1, n - 1):
        b.compliance(f"k{i}", f"b{i}", f"b{i + 1}", 2000.0 + 500.0 * i)
    b.outputs(f"k{n // 2}", f"b{n - 1}", f"b{n // 2}", 0.3)
    return b.build()


@pytest.mark.parametrize("n", [12, 24])
def test_a_long_chain_keeps_its_energy(n):
    d = chain(n)
    r = cj.simulate(d, solver=SolverOptions(t_end=5.5, output_rate_hz=200, rtol=1e-8, atol=1e-10))
    assert type(r).__name__ == "DrivelineResult"
    assert r.native_model.n_states <= 64
    total = r.kinetic_energy + r.spring_energy + r.energy_losses
    assert np.max(np.abs(total - total[0])) <= 1e-6 * total[0]
    momentum = r.angular_momentum
    assert np.max(np.abs(momentum - momentum[0])) <= 1e-9 * abs(momentum[0])
    assert math.isfinite(r.metrics["lockup_time_s"])


def test_the_limits_of_the_core_are_parameter_errors():
    with pytest.raises(ParameterError):
        chain(33)


@pytest.mark.parametrize("reading", ["paper-7hz", "as-printed"])
def test_the_paper_preset_gives_every_paper_case_bit_for_bit(reading):
    """Issue 12: every metric of every paper case identical through the driveline (the
    reproduction report does not move): the paper's form runs on its own core."""
    from clutchjudder.driveline import paper_driveline

    for lining in ("A", "A-const", "B", "C", "D"):
        for model in ("karnopp", "stick-slip"):
            p = paper_parameters(lining, reading).replace(**{"clutch.friction_model": model})
            d = paper_driveline(lining, reading, model)
            back = d.to_parameters()
            assert back is not None and back.replace(name=p.name) == p  # the names may differ
            a, b = cj.simulate(p), cj.simulate(d)
            assert type(b) is type(a)
            for k, v in a.metrics.items():
                assert _same(float(v), float(b.metrics[k])), (lining, model, k)
            np.testing.assert_array_equal(a.data, b.data)


def test_a_driveline_sweep_takes_its_solver_options_from_base_solver(tmp_path):
    from clutchjudder.sweep import SweepSpecError

    d = {"name": "dmf-short", "n": 3, "seed": 5, "design": "random",
         "base": {"driveline": "dual-mass-flywheel", "solver": {"t_end": 5.2, "output_rate_hz": 500.0}},
         "parameters": {"compliances.arc_spring.hysteresis": {"dist": "uniform", "low": 5, "high": 15}}}
    spec = SweepSpec.from_dict(d)
    assert spec.solver == SHORT
    assert SweepSpec.from_dict(spec.to_dict()).fingerprint() == spec.fingerprint()
    df = sweep(spec, out=tmp_path / "s").to_pandas()
    for j in range(3):
        m = cj.simulate(spec.sample_parameters(j), solver=SHORT).metrics
        assert df.loc[j, "final_speed_rpm"] == m["final_speed_rpm"]
    # as a Dask worker receives it: the base dict with its solver
    chunk = simulate_chunk(base_to_dict(spec.base, spec.solver), spec.sample(0, 1), 1)
    assert chunk["metrics"]["final_speed_rpm"][0] == df.loc[0, "final_speed_rpm"]
    with pytest.raises(SweepSpecError, match="base.solver"):
        SweepSpec.from_dict({**d, "base": {"preset": "paper", "solver": {"t_end": 5.2}}})
    with pytest.raises(SweepSpecError, match="base.solver.t_end"):
        SweepSpec.from_dict({**d, "base": {"driveline": "dual-mass-flywheel", "solver": {"t_end": -1}}})
