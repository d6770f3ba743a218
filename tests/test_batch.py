"""The native batch runner: same metrics as simulate(), whatever the threads; failures kept."""

import numpy as np
import pytest

import clutchjudder as cj
from clutchjudder.batch import METRIC_NAMES, run_batch


def _samples(n=12):
    rng = np.random.default_rng(7)
    base = cj.paper_parameters().replace(**{"solver.t_end": 4.7, "solver.output_rate_hz": 200.0})
    out = []
    for i in range(n):
        out.append(base.replace(
            lining="ABCD"[i % 4],
            **{"clutch.max_clamp_load": float(rng.uniform(5000, 6500)),
               "engagement.release_time": float(rng.uniform(4.5, 5.5))}))
    return out


def test_batch_equals_simulate_bit_for_bit():
    samples = _samples(6)
    batch = run_batch(samples, threads=2)
    assert batch.ok.all() and len(batch) == 6
    for i, p in enumerate(samples):
        single = cj.simulate(p).metrics
        for name in METRIC_NAMES:
            a, b = batch.metrics[name][i], float(single[name])
            assert (a == b) or (np.isnan(a) and np.isnan(b)), (name, a, b)
        assert batch.steps[i] == cj.simulate(p).stats.steps


def test_batch_is_deterministic_across_thread_counts():
    samples = _samples(12)
    one = run_batch(samples, threads=1)
    for threads in (2, 5):
        other = run_batch(samples, threads=threads)
        for name in METRIC_NAMES:
            np.testing.assert_array_equal(one.metrics[name], other.metrics[name])


def test_failed_sample_is_recorded_and_others_complete():
    samples = _samples(4)
    samples[2] = samples[2].replace(**{"solver.max_steps": 50})
    out = run_batch(samples, threads=2)
    assert list(out.ok) == [True, True, False, True]
    assert out.flag_name[2].endswith("_TOO_MUCH_WORK") and out.flag[2] == -1
    assert np.isnan(out.metrics["lockup_time_s"][2]) and 4.2 < out.t_reached[2] < 4.7
    ref = run_batch([samples[3]], threads=1)
    assert out.metrics["energy_dissipated_J"][3] == ref.metrics["energy_dissipated_J"][0]


def test_rows_that_overflow_fail_in_the_batch_as_in_simulate():
    # The core checks every row as it writes it (simulate's check): the flywheel's free angle
    # w0 t passes the largest double after 1.797 s at w0 = 1e308 rad/s. A batch that writes
    # those rows (traces kept) fails the sample with simulate's flag; the finite one passes.
    bad = cj.paper_parameters("A-const").replace(
        **{"initial.flywheel_speed": 1e308, "solver.t_end": 3.0, "solver.output_rate_hz": 10.0})
    good = bad.replace(**{"initial.flywheel_speed": 1e307})
    with pytest.raises(cj.IntegrationError) as err:
        cj.simulate(bad)
    out = run_batch([bad, good], threads=2, trace_rate_hz=10.0)
    assert list(out.ok) == [False, True]
    assert (out.flag_name[0], out.flag[0]) == (err.value.flag, err.value.code) == ("NON_FINITE_OUTPUT", -1)
    assert out.t_reached[0] == err.value.t_reached == 3.0
    assert np.isnan(out.metrics["final_speed_rpm"][0]) and np.isfinite(out.metrics["final_speed_rpm"][1])


def test_decimated_traces():
    samples = _samples(2)
    out = run_batch(samples, threads=2, trace_rate_hz=50.0)
    r = cj.simulate(samples[1])
    assert out.traces.shape[0] == 2 and out.traces.shape[2] == r.data.shape[1]
    np.testing.assert_array_equal(out.traces[1], r.data[::4])


def test_bad_arguments():
    with pytest.raises(ValueError, match="threads"):
        run_batch(_samples(1), threads=0)
    with pytest.raises(TypeError, match="params_list"):
        run_batch([{"lining": "A"}])


def test_wide_random_inputs_never_crash_or_return_silent_nan():
    # A fuzz over wide ranges: every sample either succeeds with finite energy and speeds,
    # or fails with a solver flag and message; nothing raises, nothing hangs.
    rng = np.random.default_rng(3)
    base = cj.paper_parameters()
    samples = []
    while len(samples) < 40:
        try:
            samples.append(base.replace(
                lining=str(rng.choice(["A", "A-const", "B", "C", "D"])),
                **{"clutch.max_clamp_load": float(rng.uniform(50, 20000)),
                   "clutch.karnopp_band": float(10 ** rng.uniform(-3, 0.5)),
                   "engine.torque_cap": float(rng.uniform(5, 600)),
                   "engagement.release_time": float(rng.uniform(0.05, 8)),
                   "initial.flywheel_speed": float(rng.uniform(-150, 250)),
                   "initial.driven_speed": float(rng.uniform(-50, 100)),
                   "clutch.friction_model": str(rng.choice(["karnopp", "stick-slip"])),
                   "solver.method": str(rng.choice(["auto", "bdf"])),
                   "compliances.tyres.damping": float(rng.uniform(0, 50)),
                   "solver.t_end": float(rng.uniform(0.5, 8)),
                   "solver.output_rate_hz": 100.0, "solver.max_steps": 200000.0}))
        except cj.ParameterError:
            continue  # e.g. a polynomial lining with mu < 0 in a wide slip range: rejected
    out = run_batch(samples, threads=2)
    for i in range(len(samples)):
        if out.ok[i]:
            assert np.isfinite(out.metrics["energy_dissipated_J"][i])
            assert np.isfinite(out.metrics["final_speed_rpm"][i])
        else:
            assert out.flag_name[i] != "SUCCESS" and out.message[i]
    assert out.ok.mean() > 0.9


# ---- run_batch_overrides: a base and arrays of overrides, models built in C++ ----

from clutchjudder.batch import MAX_OVERRIDE_SAMPLES, run_batch_overrides  # noqa: E402
from clutchjudder.errors import ParameterError  # noqa: E402


def _overrides(n, seed=3):
    base = cj.paper_parameters("B").replace(**{"solver.t_end": 4.7,
                                               "solver.output_rate_hz": 200.0})
    rng = np.random.default_rng(seed)
    ov = {
        "clutch.max_clamp_load": rng.uniform(5000.0, 6500.0, n),
        "clutch.cushion_travel": rng.uniform(0.6e-3, 0.8e-3, n),
        "engagement.release_time": rng.uniform(4.5, 5.5, n),
        "compliances.tyres.stiffness": base.compliances.tyres.stiffness * rng.uniform(0.8, 1.2, n),
        "compliances.half_shafts.damping": rng.uniform(0.0, 2.0, n),
        "inertias.flywheel": base.inertias.flywheel * rng.uniform(0.9, 1.1, n),
        "initial.flywheel_speed": rng.uniform(95.0, 110.0, n),
        "vehicle.wheel_radius": rng.uniform(0.25, 0.29, n),
    }
    return base, ov


def _replaced(base, ov):
    n = len(next(iter(ov.values())))
    return [base.replace(**{k: float(v[i]) for k, v in ov.items()}) for i in range(n)]


def test_overrides_equal_run_batch_bit_for_bit_whatever_the_threads():
    base, ov = _overrides(10)
    reference = run_batch(_replaced(base, ov), threads=1)  # models built by Python's to_native
    assert reference.ok.all()
    for threads in (1, 2, 3):
        r = run_batch_overrides(base, ov, threads=threads)
        assert r.ok.all() and len(r) == 10 and not r.failures
        for name in METRIC_NAMES:
            np.testing.assert_array_equal(r.metrics[name], reference.metrics[name], err_msg=name)
        np.testing.assert_array_equal(r.steps, reference.steps)
        np.testing.assert_array_equal(r.t_reached, reference.t_reached)
    # the overrides change the physics: the samples differ from each other
    assert len(np.unique(r.metrics[METRIC_NAMES[0]])) > 1 or \
        len(np.unique(r.steps)) > 1


def test_overrides_failures_carry_run_batchs_flags_and_messages():
    base, ov = _overrides(5)
    base = base.replace(**{"solver.max_steps": 60})  # too few steps: every sample stops early
    reference = run_batch(_replaced(base, ov), threads=2)
    r = run_batch_overrides(base, ov, threads=2)
    assert not r.ok.any() and sorted(r.failures) == list(range(5))
    np.testing.assert_array_equal(r.flag, reference.flag)
    np.testing.assert_array_equal(r.t_reached, reference.t_reached)
    for i in range(5):
        assert r.flag_name(i) == reference.flag_name[i] != "SUCCESS"
        assert r.message(i) == reference.message[i]
    assert np.isnan(r.metrics[METRIC_NAMES[0]]).all()


@pytest.mark.parametrize("overrides, field", [
    ({"clutch.max_clamp_load": np.ones(3), "engagement.release_time": np.ones(4)},
     "engagement.release_time"),
    ({"clutch.no_such_field": np.ones(3)}, "clutch.no_such_field"),
    ({"clutch.cushion_curve": np.ones(3)}, "clutch.cushion_curve"),  # a curve, not a number
    ({"clutch.friction_model": np.ones(3)}, "clutch.friction_model"),
    ({"clutch.max_clamp_load": np.array(["a", "b"])}, "clutch.max_clamp_load"),
    ({"clutch.max_clamp_load": np.ones((2, 2))}, "clutch.max_clamp_load"),
    ({"clutch.max_clamp_load": np.array([5000.0, -1.0])}, "clutch.max_clamp_load"),
    ({"clutch.max_clamp_load": np.array([5000.0, np.nan])}, "clutch.max_clamp_load"),
    ({"clutch.cushion_travel": np.array([0.7e-3, 5e-3])}, "clutch.cushion_travel"),
    ({}, "overrides"),
])
def test_overrides_bad_input_names_the_field(overrides, field):
    with pytest.raises(ParameterError) as e:
        run_batch_overrides(cj.paper_parameters(), overrides)
    assert e.value.field == field


def test_overrides_of_lining_coefficients_equal_a_rebuilt_lining():
    from clutchjudder.friction import FrictionMaterial

    base, _ = _overrides(1)
    c = base.lining.coefficients  # highest power first (Table 4)
    rng = np.random.default_rng(11)
    ov = {"lining.coefficients[0]": c[0] * rng.uniform(0.5, 1.5, 4),
          f"lining.coefficients[{len(c) - 1}]": c[-1] * rng.uniform(0.9, 1.1, 4),
          "clutch.mean_radius": rng.uniform(0.09, 0.11, 4)}
    samples = []
    for i in range(4):
        coefficients = (float(ov["lining.coefficients[0]"][i]), *c[1:-1],
                        float(ov[f"lining.coefficients[{len(c) - 1}]"][i]))
        lining = FrictionMaterial(name=base.lining.name, coefficients=coefficients)
        samples.append(base.replace(lining=lining,
                                    **{"clutch.mean_radius": float(ov["clutch.mean_radius"][i])}))
    reference = run_batch(samples, threads=1)
    r = run_batch_overrides(base, ov, threads=2)
    assert r.ok.all()
    for name in METRIC_NAMES:
        np.testing.assert_array_equal(r.metrics[name], reference.metrics[name], err_msg=name)


def test_overrides_refuse_a_lining_coefficient_that_makes_mu_negative_or_is_absent():
    base = cj.paper_parameters("B")
    last = f"lining.coefficients[{len(base.lining.coefficients) - 1}]"  # mu(0)
    with pytest.raises(ParameterError) as e:
        run_batch_overrides(base, {last: np.array([0.3, -0.01])})
    assert e.value.field == "lining" and "sample 1" in str(e.value)
    absent = f"lining.coefficients[{len(base.lining.coefficients)}]"
    with pytest.raises(ParameterError) as e:
        run_batch_overrides(base, {absent: np.array([0.1])})
    assert e.value.field == absent


def test_overrides_refuse_more_than_the_maximum_samples():
    huge = np.broadcast_to(6000.0, (MAX_OVERRIDE_SAMPLES + 1,))  # no memory behind it
    with pytest.raises(ParameterError) as e:
        run_batch_overrides(cj.paper_parameters(), {"clutch.max_clamp_load": huge})
    assert e.value.field == "clutch.max_clamp_load"


_RSS_SCRIPT = """
import resource, sys
import numpy as np
import clutchjudder as cj
from clutchjudder.batch import run_batch_overrides
# t_end before the contact (4.2 s): each sample is cheap, and its model is still built,
# finalized and run in the worker threads, which is where memory per sample could grow
base = cj.paper_parameters().replace(**{"solver.t_end": 0.3, "solver.output_rate_hz": 100.0})
run_batch_overrides(base, {"clutch.max_clamp_load": np.full(4, 6000.0)}, threads=2)  # warm
before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
n = int(sys.argv[1])
r = run_batch_overrides(base, {"clutch.max_clamp_load": np.linspace(5000.0, 6500.0, n)},
                        threads=2)
assert r.ok.all()
print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before)
"""


def test_overrides_memory_is_flat_in_the_sample_count():
    import subprocess
    import sys

    growth = {}
    for n in (2000, 20000):
        out = subprocess.run([sys.executable, "-c", _RSS_SCRIPT, str(n)], check=True,
                             capture_output=True, text=True)
        growth[n] = int(out.stdout.split()[-1]) * 1024  # ru_maxrss is in KiB on Linux
    # the arrays themselves are ~240 B a sample (4.3 MB for the 18,000 more); run_batch's
    # objects were 4.9 KB a sample (88 MB here). 1 KB a sample is generous and still tells.
    assert growth[20000] - growth[2000] < 18000 * 1024, growth
