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
