"""The sweep's fast path (issue 15): a parameter-set base with plain numbers swept runs its
chunks through run_batch_overrides (models built in C++) instead of one ClutchParameters per
sample. Checked against independent truth:

- the object path (the same sweep with the fast path switched off) gives the same table bit
  for bit: metrics, status, flag, message, steps; with integrator failures, invalid samples in
  the middle (their ParameterError texts), lining coefficients, ints given for whole numbers,
  through the threads and through the Dask task;
- the fast path is really taken: no parameter object is built for a valid sample (the object
  builder is counted), only for the samples a check refuses;
- what it cannot take (a driveline base, a name run_batch_overrides does not know, strings)
  keeps the object path;
- the vectorised mu >= 0 check refuses exactly the samples ClutchParameters refuses, sample by
  sample, on coefficients scattered across the boundary.

Short engagements (0-4.6 s at 100 Hz, a few ms each) and n <= 40 keep this file to seconds.
"""

from __future__ import annotations

import numpy as np
import pytest

import clutchjudder as cj
from clutchjudder.driveline import preset
from clutchjudder.errors import ParameterError
from clutchjudder.parameters import SolverOptions
from clutchjudder.sweep import (
    Choice,
    Normal,
    SweepSpec,
    TruncNormal,
    Uniform,
    _fast,
    _runners,
    simulate_chunk,
    sweep,
)
from clutchjudder.sweep._spec import base_to_dict

SHORT = {"solver.t_end": 4.6, "solver.output_rate_hz": 100.0}
BASE = cj.paper_parameters("B").replace(**SHORT)
# a step budget between the samples' step counts (about 200 to 620 here): some fail
TIGHT = BASE.replace(**{"solver.max_steps": 450})


class Counter:
    """apply_values (the object path's builder of one parameter set) with its calls counted."""

    def __init__(self, monkeypatch):
        self.calls = 0
        real = _runners.apply_values

        def counted(*a, **k):
            self.calls += 1
            return real(*a, **k)

        monkeypatch.setattr(_runners, "apply_values", counted)


def object_path(monkeypatch, fn):
    """``fn()`` with the fast path switched off (every chunk built object by object)."""
    with monkeypatch.context() as m:
        m.setattr(_runners, "plan_fast_chunk", lambda *a, **k: None)
        return fn()


def assert_same_table(a, b):
    """Two sweep tables (pyarrow) equal column by column, floats by their bits."""
    assert a.column_names == b.column_names
    for name in a.column_names:
        x, y = a.column(name).to_numpy(zero_copy_only=False), b.column(name).to_numpy(zero_copy_only=False)
        if x.dtype.kind == "f":
            assert np.array_equal(x.view(np.int64), y.view(np.int64)), name
        else:
            assert x.tolist() == y.tolist(), name


def assert_same_chunk(a: dict, b: dict):
    """Two simulate_chunk results equal: the lists, the steps, every metric by its bits."""
    assert a.keys() == b.keys()
    for k in ("status", "flag", "message"):
        assert a[k] == b[k], k
    assert np.array_equal(a["steps"], b["steps"])
    assert a["metrics"].keys() == b["metrics"].keys()
    for k, v in a["metrics"].items():
        assert np.array_equal(v.view(np.int64), b["metrics"][k].view(np.int64)), k


def both(monkeypatch, spec, **kw):
    """(fast table, apply_values calls in it, object-path table) of a sweep."""
    counter = Counter(monkeypatch)
    fast = sweep(spec, **kw).table()
    calls = counter.calls
    return fast, calls, object_path(monkeypatch, lambda: sweep(spec, **kw).table())


def statuses(table) -> dict[str, int]:
    s = table.column("status").to_pylist()
    return {k: s.count(k) for k in set(s)}


def test_plain_fields_with_failures_equal_the_object_path_without_building_objects(monkeypatch):
    spec = SweepSpec({
        "clutch.max_clamp_load": TruncNormal(5800.0, 250.0, 5000.0, 6500.0),
        "engagement.release_time": Uniform(4.4, 5.2),
        "compliances.tyres.stiffness": Normal(TIGHT.compliances.tyres.stiffness, 300.0),
        "inertias.flywheel": Uniform(1.2, 1.4),
    }, n=30, seed=2, base=TIGHT)
    fast, calls, obj = both(monkeypatch, spec, threads=2, chunk_size=8)
    assert_same_table(fast, obj)
    counts = statuses(fast)
    assert counts.get("ok", 0) > 5 and counts.get("failed", 0) > 5  # both kinds of row compared
    assert calls == 0  # no parameter object built: run_batch_overrides ran every chunk
    # and a row against a direct simulation of its parameter set
    ok = fast.column("status").to_pylist().index("ok")
    m = cj.simulate(spec.sample_parameters(ok)).metrics
    assert fast.column("energy_dissipated_J")[ok].as_py() == m["energy_dissipated_J"]


def test_invalid_samples_in_the_middle_keep_their_texts(monkeypatch):
    spec = SweepSpec({
        "damper.damping": Normal(0.7, 1.0),  # about a quarter negative: invalid
        "clutch.max_clamp_load": Uniform(5500.0, 6500.0),
        "engine.torque_cap": Normal(200.0, 10.0),
    }, n=24, seed=4, base=BASE)
    fast, calls, obj = both(monkeypatch, spec, threads=2, chunk_size=12)
    assert_same_table(fast, obj)
    status = fast.column("status").to_pylist()
    n_invalid = status.count("invalid")
    assert 0 < n_invalid < 24 and status[0] != "invalid" and status[-1] != "invalid"
    assert calls == n_invalid  # only the refused samples were built as objects
    messages = fast.column("message").to_pylist()
    assert all(m.startswith("damper.damping = -") for m, s in zip(messages, status, strict=True)
               if s == "invalid")


def test_lining_coefficients_equal_the_object_path(monkeypatch):
    spec = SweepSpec({
        "clutch.max_clamp_load": TruncNormal(5800.0, 250.0, 5000.0, 6500.0),
        "lining.coefficients[2]": Normal(-0.0224, 0.003),
        "lining.coefficients[3]": Normal(0.3961, 0.01),
        "initial.flywheel_speed": Uniform(95.0, 115.0),
    }, n=20, seed=7, base=BASE)
    fast, calls, obj = both(monkeypatch, spec, threads=2, chunk_size=10)
    assert_same_table(fast, obj)
    assert calls == 0 and statuses(fast) == {"ok": 20}


def test_lining_coefficients_with_failures_still_equal_the_object_path(monkeypatch):
    """A failure with a lining coefficient swept: the chunk is right whichever path runs it
    (today run_batch_overrides raises naming the indexed name, and the object path takes over)."""
    spec = SweepSpec({"lining.coefficients[3]": Normal(0.3961, 0.01),
                      "engagement.release_time": Uniform(4.4, 5.2)}, n=16, seed=5, base=TIGHT)
    fast, _, obj = both(monkeypatch, spec, threads=2, chunk_size=8)
    assert_same_table(fast, obj)
    assert statuses(fast).get("failed", 0) > 0


def test_ints_for_whole_numbers_and_the_dask_task(monkeypatch):
    """Values as a Dask task gets them (lists, ints where whole) through _dask_chunk: the fast
    path's rows are the object path's, an invalid int shown as the int it is."""
    values = {"clutch.friction_faces": [2, 0, 3, 2, 2, 2],
              "clutch.max_clamp_load": [6000, 5000.5, 6400, 5800, 7000, 6100],
              "clutch.cushion_travel": [0.7e-3, 0.7e-3, 0.7e-3, 5e-3, 0.7e-3, 0.7e-3],
              "engagement.release_time": [5, 4, 4.5, 5, 4.8, 4.2]}
    base = base_to_dict(TIGHT)
    counter = Counter(monkeypatch)
    fast = _runners._dask_chunk(base, values, 6, 2)
    assert counter.calls == 2  # the two refused samples only
    obj = object_path(monkeypatch, lambda: _runners._dask_chunk(base, values, 6, 2))
    assert_same_chunk(fast, obj)
    assert fast["status"][1] == "invalid" and fast["message"][1] == \
        "clutch.friction_faces = 0: must be finite and > 0"
    assert fast["status"][3] == "invalid" and fast["message"][3].startswith("clutch.cushion_travel")
    assert fast["status"].count("ok") >= 1


@pytest.mark.parametrize("case", ["driveline", "solver name", "lining choice", "strings"])
def test_what_the_fast_path_cannot_take_keeps_the_object_path(monkeypatch, case):
    if case == "driveline":
        base, values = preset("paper"), {"compliances.tyres.damping": [0.0, 1.0, -1.0]}
        solver = SolverOptions(t_end=4.6, output_rate_hz=100.0)
    else:
        base, solver = BASE, None
        values = {"solver.max_steps": [450, 2_000_000, 0]} if case == "solver name" else \
            {"lining": ["A", "B", "nope"]} if case == "lining choice" else \
            {"clutch.max_clamp_load": [6000.0, 5000.0, "x"]}
    assert _fast.plan_fast_chunk(base, values, 3, solver) is None
    counter = Counter(monkeypatch)
    got = _runners._run_prepared(_runners._prepare_chunk(base, values, 3, solver), 2)
    assert counter.calls == 3  # every sample built as an object
    want = object_path(monkeypatch, lambda: _runners._run_prepared(
        _runners._prepare_chunk(base, values, 3, solver), 2))
    assert_same_chunk(got, want)
    assert got["status"][2] == "invalid" and got["status"][0] != "invalid"


def test_a_spec_with_a_lining_choice_is_the_object_paths_table(monkeypatch):
    spec = SweepSpec({"lining": Choice(["A", "C"]), "clutch.max_clamp_load": Uniform(5500.0, 6500.0)},
                     n=6, seed=1, base=BASE)
    counter = Counter(monkeypatch)
    table = sweep(spec, threads=2).table()
    assert counter.calls == 6
    assert_same_table(table, object_path(monkeypatch, lambda: sweep(spec, threads=2).table()))


def test_the_vectorised_mu_check_refuses_what_clutch_parameters_refuses():
    """Coefficients and speeds scattered across mu >= 0's boundary: each sample's verdict is
    the one building its parameter set gives."""
    base = cj.paper_parameters("A")
    rng = np.random.default_rng(15)
    n = 300
    cols = {"lining.coefficients[0]": rng.uniform(-4e-4, 0.0, n),
            "lining.coefficients[3]": rng.uniform(0.0, 0.2, n),
            "initial.flywheel_speed": rng.uniform(60.0, 140.0, n),
            "initial.driven_speed": rng.uniform(-10.0, 10.0, n)}
    # and the last 40 on the boundary itself: the constant c4 that makes mu's smallest grid
    # value exactly 0 (valid), or one ulp less (invalid), so that a grid or a sum a rounding
    # away from the parameters' own would give another verdict
    c = base.lining.coefficients
    for i in range(n - 40, n):
        slip = abs(cols["initial.flywheel_speed"][i] - cols["initial.driven_speed"][i])
        top = base.clutch.mean_radius * max(slip, base.clutch.karnopp_band) * 1.05
        rest = np.polyval((cols["lining.coefficients[0]"][i], c[1], c[2], 0.0),
                          np.linspace(0.0, top, 2001))
        cols["lining.coefficients[3]"][i] = -rest.min() if i % 2 else np.nextafter(-rest.min(), -1.0)
    got = _fast._suspects(base, cols, n)
    want = np.zeros(n, dtype=bool)
    for i in range(n):
        try:
            base.replace(**{"lining.coefficients": (cols["lining.coefficients[0]"][i],
                                                    *base.lining.coefficients[1:3],
                                                    cols["lining.coefficients[3]"][i]),
                            "initial.flywheel_speed": cols["initial.flywheel_speed"][i],
                            "initial.driven_speed": cols["initial.driven_speed"][i]})
        except ParameterError:
            want[i] = True
    assert 20 < want.sum() < n - 20  # both verdicts are tried
    assert want[n - 40::2].all() and not want[n - 39::2].any()  # the boundary, both ways
    assert np.array_equal(got, want)


def test_a_chunk_the_overrides_refuse_falls_back_whole(monkeypatch):
    """If run_batch_overrides raises for a chunk (a check that differs from the parameters'),
    its samples take the object path and the rows are still the object path's."""
    import clutchjudder.batch as batch

    def refuse(*a, **k):
        raise ParameterError("clutch.max_clamp_load", 1.0, "refused for the test")

    values = {"clutch.max_clamp_load": np.array([6000.0, -1.0, 5800.0])}
    want = object_path(monkeypatch, lambda: simulate_chunk(BASE, values, 3, threads=2))
    monkeypatch.setattr(_fast, "run_batch_overrides", refuse)
    assert batch.run_batch_overrides is not refuse
    assert_same_chunk(simulate_chunk(BASE, values, 3, threads=2), want)
