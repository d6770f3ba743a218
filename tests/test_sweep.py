"""Sweeps: specs, sampling, the runner, Parquet output, resume, failures and the Dask backend.

Short engagements (0-4.6 s at 100 Hz, about 3 ms each) and small n keep this file quick.
"""

import json
import math
import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import clutchjudder as cj
from clutchjudder.batch import METRIC_NAMES
from clutchjudder.cli import main
from clutchjudder.sweep import (
    Choice,
    CorrelatedGroup,
    LogNormal,
    Normal,
    SweepError,
    SweepResult,
    SweepSpec,
    SweepSpecError,
    TruncNormal,
    Uniform,
    apply_values,
    sweep,
)

REPO = Path(__file__).resolve().parents[1]
try:
    import SALib  # noqa: F401
    HAVE_SALIB = True
except ImportError:  # pragma: no cover - SALib is optional (Saltelli design only)
    HAVE_SALIB = False
needs_salib = pytest.mark.skipif(not HAVE_SALIB, reason="the Saltelli design needs SALib")
SHORT = {"solver.t_end": 4.6, "solver.output_rate_hz": 100.0}
BASE = cj.paper_parameters("B").replace(**SHORT)


def tolerance_spec(n=40, seed=7, **kw):
    params = {
        "clutch.max_clamp_load": TruncNormal(5800.0, 250.0, 5000.0, 6500.0),
        "engagement.release_time": Uniform(4.4, 5.2),
        "lining.coefficients[2]": Normal(-0.0224, 0.003),
        "lining.coefficients[3]": Normal(0.3961, 0.01),
    }
    kw.setdefault("correlated", [CorrelatedGroup(("lining.coefficients[2]", "lining.coefficients[3]"),
                                                 ((1.0, -0.5), (-0.5, 1.0)))])
    return SweepSpec(params, n=n, seed=seed, base=BASE, **kw)


def bits(df, col):
    """A float column as its bit patterns (NaN-safe, exact comparison)."""
    return df[col].to_numpy(dtype=np.float64).view(np.int64)


def assert_same_table(a: pd.DataFrame, b: pd.DataFrame):
    assert list(a.columns) == list(b.columns)
    assert (a.index.to_numpy() == b.index.to_numpy()).all()
    for c in a.columns:
        if a[c].dtype.kind == "f":
            assert (bits(a, c) == bits(b, c)).all(), c
        else:
            assert (a[c].to_numpy() == b[c].to_numpy()).all(), c


@pytest.fixture(scope="module")
def reference():
    """The tolerance spec run once, uninterrupted, on 2 threads: the table others must equal."""
    spec = tolerance_spec()
    return spec, sweep(spec, threads=2, chunk_size=16).to_pandas()


# ---- distributions and sampling -------------------------------------------------------------
def test_marginals_follow_their_distributions():
    n = 4000
    spec = SweepSpec({
        "clutch.max_clamp_load": Normal(6000.0, 200.0),
        "clutch.cushion_travel": TruncNormal(0.7e-3, 0.05e-3, 0.65e-3, 0.8e-3),
        "engagement.release_time": Uniform(2.0, 6.0),
        "engine.torque_cap": LogNormal(200.0, 0.1),
        "lining": Choice(["A", "B", "C", "D"], weights=[1, 1, 1, 5]),
    }, n=n, seed=11)
    s = spec.sample()
    assert s["clutch.max_clamp_load"].mean() == pytest.approx(6000.0, abs=15)
    assert s["clutch.max_clamp_load"].std() == pytest.approx(200.0, rel=0.05)
    tn = s["clutch.cushion_travel"]
    assert tn.min() >= 0.65e-3 and tn.max() <= 0.8e-3 and (tn < 0.66e-3).any()
    u = s["engagement.release_time"]
    assert u.min() >= 2.0 and u.max() <= 6.0 and u.mean() == pytest.approx(4.0, abs=0.06)
    assert np.median(s["engine.torque_cap"]) == pytest.approx(200.0, rel=0.01)
    assert np.log(s["engine.torque_cap"]).std() == pytest.approx(0.1, rel=0.05)
    share_d = np.mean(s["lining"] == "D")
    assert share_d == pytest.approx(5 / 8, abs=0.03)
    assert set(s["lining"]) == {"A", "B", "C", "D"}


def test_each_sample_is_seeded_by_its_index():
    spec = SweepSpec({"clutch.max_clamp_load": Uniform(5000.0, 6000.0),
                      "engagement.release_time": Uniform(4.0, 5.0)}, n=10, seed=123)
    s = spec.sample()
    for i in (0, 3, 9):
        u = np.random.default_rng(np.random.SeedSequence(entropy=123, spawn_key=(i,))).random(2)
        assert s["clutch.max_clamp_load"][i] == 5000.0 + 1000.0 * u[0]
        assert s["engagement.release_time"][i] == 4.0 + u[1]


@pytest.mark.parametrize("design", ["random", "lhs", "sobol",
                                    pytest.param("saltelli", marks=needs_salib), "factorial"])
def test_samples_do_not_depend_on_the_range_asked_for(design):
    kw = {"n": 16} if design != "factorial" else {"levels": 3}
    spec = SweepSpec({"clutch.max_clamp_load": Uniform(5000.0, 6000.0),
                      "lining": Choice(["A", "C", "D"])}, design=design, seed=5, **kw)
    whole = spec.sample()
    n = spec.n_samples
    parts = [spec.sample(a, b) for a, b in [(0, 5), (5, 6), (6, n)]]
    for k, v in whole.items():
        assert (np.concatenate([p[k] for p in parts]) == v).all()
    again = SweepSpec({"clutch.max_clamp_load": Uniform(5000.0, 6000.0),
                       "lining": Choice(["A", "C", "D"])}, design=design, seed=5, **kw).sample()
    assert (again["clutch.max_clamp_load"] == whole["clutch.max_clamp_load"]).all()
    if design != "factorial":
        other = SweepSpec({"clutch.max_clamp_load": Uniform(5000.0, 6000.0),
                           "lining": Choice(["A", "C", "D"])}, design=design, seed=6, **kw).sample()
        assert not (other["clutch.max_clamp_load"] == whole["clutch.max_clamp_load"]).all()


@pytest.mark.filterwarnings("ignore:.*power of 2")
@pytest.mark.parametrize("design", ["random", "lhs", "sobol"])
def test_a_sample_is_the_same_alone_or_in_any_chunk(design):
    """Row by row versus all at once, every distribution and a copula: bit-identical."""
    spec = SweepSpec({
        "clutch.max_clamp_load": Normal(6000.0, 200.0),
        "clutch.cushion_travel": TruncNormal(0.7e-3, 0.05e-3, 0.65e-3, 0.8e-3),
        "engagement.release_time": Uniform(2.0, 6.0),
        "engine.torque_cap": LogNormal(200.0, 0.1),
        "lining.coefficients[3]": Normal(0.39, 0.01),
        "lining.coefficients[2]": Uniform(-0.03, -0.02),
        "clutch.mean_radius": Choice([0.095, 0.1, 0.105]),
    }, correlated=[CorrelatedGroup(("clutch.max_clamp_load", "clutch.cushion_travel",
                                    "engine.torque_cap"),
                                   ((1.0, 0.3, 0.2), (0.3, 1.0, -0.4), (0.2, -0.4, 1.0)))],
        n=37, seed=9, design=design)
    whole = spec.sample()
    rows = [spec.sample(i, i + 1) for i in range(37)]
    for k, v in whole.items():
        assert (np.concatenate([r[k] for r in rows]).view(np.int64) == v.view(np.int64)).all(), k


@needs_salib
def test_latin_hypercube_and_saltelli_shapes():
    lhs = SweepSpec({"clutch.max_clamp_load": Uniform(5000.0, 6000.0)}, n=20, design="lhs")
    x = lhs.sample()["clutch.max_clamp_load"]
    # one sample in each of the 20 strata
    assert sorted(np.floor((x - 5000.0) / 50.0).astype(int)) == list(range(20))
    sal = SweepSpec({"clutch.max_clamp_load": Uniform(5000.0, 6000.0),
                     "engagement.release_time": Uniform(4.0, 5.0)}, n=8, design="saltelli")
    assert sal.n_samples == 8 * (2 * 2 + 2)
    first = SweepSpec(sal.parameters, n=8, design="saltelli", second_order=False)
    assert first.n_samples == 8 * (2 + 2)


def test_factorial_enumerates_every_combination():
    spec = SweepSpec({"lining": Choice(["A", "B", "C", "D"]),
                      "engagement.release_time": Uniform(4.0, 5.0)},
                     design="factorial", levels={"engagement.release_time": 2})
    s = spec.sample()
    assert spec.n_samples == 8
    combos = set(zip(s["lining"], s["engagement.release_time"], strict=True))
    assert combos == {(lin, t) for lin in "ABCD" for t in (4.25, 4.75)}


def test_gaussian_copula_correlates_and_keeps_marginals():
    spec = SweepSpec({"clutch.max_clamp_load": Normal(6000.0, 200.0),
                      "clutch.cushion_travel": Uniform(0.6e-3, 0.8e-3),
                      "engagement.release_time": Uniform(4.0, 5.0)},
                     correlated=[{"names": ["clutch.max_clamp_load", "clutch.cushion_travel"],
                                  "correlation": [[1.0, 0.8], [0.8, 1.0]]}], n=4000, seed=2)
    s = spec.sample()
    from scipy import stats

    z1 = (s["clutch.max_clamp_load"] - 6000.0) / 200.0
    z2 = stats.norm.ppf((s["clutch.cushion_travel"] - 0.6e-3) / 0.2e-3)
    assert np.corrcoef(z1, z2)[0, 1] == pytest.approx(0.8, abs=0.02)
    assert abs(np.corrcoef(z1, s["engagement.release_time"])[0, 1]) < 0.05
    u = s["clutch.cushion_travel"]
    assert u.min() >= 0.6e-3 and u.max() <= 0.8e-3
    assert z1.std() == pytest.approx(1.0, rel=0.05)


def test_apply_values_sets_dotted_names_and_tuple_elements():
    p = apply_values(BASE, {"clutch.max_clamp_load": 5500.0, "lining.coefficients[3]": 0.4,
                            "lining.coefficients[2]": -0.02})
    assert p.clutch.max_clamp_load == 5500.0
    assert p.lining.coefficients == (-0.0001, 0.0034, -0.02, 0.4)
    assert apply_values(BASE, {"lining": "D"}).lining.name == "D"
    with pytest.raises(cj.ParameterError, match="damper.damping"):
        apply_values(BASE, {"damper.damping": -1.0})


# ---- the runner: determinism, failures --------------------------------------------------------
def test_result_table_has_one_row_per_sample(reference):
    spec, df = reference
    assert list(df.index) == list(range(spec.n_samples))
    assert df.index.name == "index"
    assert list(df.columns[:4]) == list(spec.names)
    assert list(df.columns[4:8]) == ["status", "flag", "message", "steps"]
    assert set(METRIC_NAMES) <= set(df.columns)
    assert (df["status"] == "ok").all() and (df["flag"] == "SUCCESS").all()
    assert (df["message"] == "").all() and (df["steps"] > 0).all()
    sampled = spec.sample()
    for nm in spec.names:
        assert (df[nm].to_numpy() == sampled[nm]).all()


def test_rows_equal_single_simulations(reference):
    spec, df = reference
    for i in (0, 17):
        m = cj.simulate(spec.sample_parameters(i)).metrics
        for k, v in m.items():
            assert df.loc[i, k] == pytest.approx(float(v), rel=1e-12, abs=1e-12, nan_ok=True), k


@pytest.mark.parametrize("threads,chunk", [(1, 40), (2, 7), (2, 1)])
def test_bit_identical_whatever_threads_and_chunks(reference, tmp_path, threads, chunk):
    spec, ref = reference
    res = sweep(spec, threads=threads, chunk_size=chunk, out=tmp_path / "s")
    assert_same_table(res.to_pandas(), ref)
    assert len(list((tmp_path / "s" / "chunks").glob("*.parquet"))) == math.ceil(40 / chunk)
    assert_same_table(SweepResult.load(tmp_path / "s").to_pandas(), ref)


def test_failing_samples_are_recorded_and_the_rest_complete():
    spec = SweepSpec({
        "damper.damping": Normal(0.7, 1.0),         # about a quarter are negative: invalid
        "solver.max_steps": Choice([50.0, 2e6]),    # half the rest hit CVODE's step limit
        "clutch.max_clamp_load": Uniform(5500.0, 6500.0),
    }, n=40, seed=4, base=BASE)
    res = sweep(spec, threads=2, chunk_size=8)
    df = res.to_pandas()
    counts = res.status_counts()
    assert sum(counts.values()) == 40
    assert counts["invalid"] > 5 and counts["failed"] > 2 and counts["ok"] > 5
    inv = df[df["status"] == "invalid"]
    assert (inv["damper.damping"] < 0).all()
    assert inv["flag"].eq("ParameterError").all()
    assert inv["message"].str.contains("damper.damping").all()
    failed = df[df["status"] == "failed"]
    assert (failed["solver.max_steps"] == 50.0).all() and (failed["damper.damping"] >= 0).all()
    assert failed["flag"].str.endswith("_TOO_MUCH_WORK").all() and (failed["message"] != "").all()
    for frame in (inv, failed):
        assert frame["judder_torque_pp_Nm"].isna().all()
    ok = df[df["status"] == "ok"]
    assert ok["contact_time_s"].notna().all() and ok["flag"].eq("SUCCESS").all()
    i = int(ok.index[0])
    m = cj.simulate(spec.sample_parameters(i)).metrics
    assert ok.loc[i, "energy_dissipated_J"] == pytest.approx(m["energy_dissipated_J"], rel=1e-12)
    assert len(res.failures()) == counts["invalid"] + counts["failed"]


def test_an_exception_in_the_batch_runner_loses_only_its_sample(monkeypatch):
    import clutchjudder.batch as batch
    from clutchjudder.sweep import _fast

    real = batch.run_batch

    def flaky(params, threads=None):
        if any(p.clutch.max_clamp_load > 6200.0 for p in params):
            raise RuntimeError("boom")
        return real(params, threads=threads)

    def flaky_overrides(base, overrides, threads=None):
        # the fast path's runner raises too: its chunk takes the object path (run_batch)
        if (overrides["clutch.max_clamp_load"] > 6200.0).any():
            raise RuntimeError("boom")
        return batch.run_batch_overrides(base, overrides, threads=threads)

    monkeypatch.setattr(batch, "run_batch", flaky)
    monkeypatch.setattr(_fast, "run_batch_overrides", flaky_overrides)
    spec = SweepSpec({"clutch.max_clamp_load": Uniform(5000.0, 6500.0)}, n=20, seed=1, base=BASE)
    df = sweep(spec, threads=2, chunk_size=10).to_pandas()
    bad = df["clutch.max_clamp_load"] > 6200.0
    assert bad.any() and (~bad).sum() > 10
    assert (df.loc[bad, "status"] == "error").all()
    assert df.loc[bad, "message"].str.contains("boom").all()
    assert (df.loc[~bad, "status"] == "ok").all()


def test_progress_bar_and_callback(capsys):
    seen = []
    spec = SweepSpec({"clutch.max_clamp_load": Uniform(5000.0, 6500.0)}, n=12, base=BASE,
                     name="progress")
    sweep(spec, threads=2, chunk_size=5, progress=True, callback=lambda d, t: seen.append((d, t)))
    err = capsys.readouterr().err
    assert "progress" in err and "sample/s" in err and "12/12" in err
    assert seen == [(5, 12), (10, 12), (12, 12)]
    sweep(spec, threads=2, chunk_size=5, progress=False)
    assert capsys.readouterr().err == ""


# ---- output folder, interruption and resume ----------------------------------------------------
class Interrupt(Exception):
    pass


def test_interrupted_sweep_resumes_to_the_same_table(reference, tmp_path):
    spec, ref = reference
    out = tmp_path / "s"

    def stop_after_two(done, total):
        if done >= 16:
            raise Interrupt

    with pytest.raises(Interrupt):
        sweep(spec, threads=2, chunk_size=8, out=out, callback=stop_after_two)
    partial = SweepResult.load(out)
    assert partial.n_done == 16 and not partial.complete
    done_before = sorted(p.name for p in (out / "chunks").glob("*.parquet"))
    calls = []
    res = sweep(spec, threads=1, chunk_size=5, out=out, resume=True,
                callback=lambda d, t: calls.append(d))
    assert calls[0] > 16 and calls[-1] == 40  # the finished chunks were not redone
    assert res.n_run == 24 and res.complete
    files = sorted(p.name for p in (out / "chunks").glob("*.parquet"))
    assert set(done_before) <= set(files)
    assert_same_table(res.to_pandas(), ref)
    # resuming a finished sweep does nothing
    again = sweep(spec, threads=2, out=out, resume=True)
    assert again.n_run == 0
    assert_same_table(again.to_pandas(), ref)


def test_killed_process_resumes_to_the_same_table(reference, tmp_path):
    """A real SIGKILL in the middle of a sweep (the next chunk in flight), then --resume."""
    spec, ref = reference
    out = tmp_path / "killed"
    spec_file = tmp_path / "spec.json"
    spec_file.write_text(json.dumps(spec.to_dict()))
    script = textwrap.dedent(f"""
        import json, os, signal
        from clutchjudder.sweep import SweepSpec, sweep
        spec = SweepSpec.from_dict(json.load(open({str(spec_file)!r})))
        def kill(done, total):
            if done >= 12:
                os.kill(os.getpid(), signal.SIGKILL)
        sweep(spec, threads=2, chunk_size=4, out={str(out)!r}, callback=kill)
    """)
    proc = subprocess.run([sys.executable, "-c", script], cwd=REPO, capture_output=True, timeout=120)
    assert proc.returncode == -signal.SIGKILL, proc.stderr.decode()
    part = SweepResult.load(out)
    assert part.n_done == 12
    res = sweep(spec, threads=2, chunk_size=16, out=out, resume=True)
    assert res.n_run == 28
    assert_same_table(res.to_pandas(), ref)
    assert not list((out / "chunks").glob(".tmp-*"))


def test_a_resumed_random_sweep_can_grow(reference, tmp_path):
    spec, ref = reference
    first = SweepSpec(spec.parameters, n=25, seed=spec.seed, base=spec.base,
                      correlated=spec.correlated)
    sweep(first, threads=2, chunk_size=10, out=tmp_path / "g")
    res = sweep(spec, threads=2, chunk_size=10, out=tmp_path / "g", resume=True)
    assert res.n_run == 15
    assert_same_table(res.to_pandas(), ref)
    assert SweepResult.load(tmp_path / "g").spec.n == 40
    with pytest.raises(SweepError, match="grow but not shrink"):
        sweep(first, out=tmp_path / "g", resume=True)


def test_out_folder_protects_a_finished_sweep(reference, tmp_path):
    spec, _ = reference
    small = SweepSpec(spec.parameters, n=6, seed=spec.seed, base=spec.base, correlated=spec.correlated)
    sweep(small, threads=2, out=tmp_path / "s")
    with pytest.raises(SweepError, match="already holds a sweep"):
        sweep(small, threads=2, out=tmp_path / "s")
    other = SweepSpec(small.parameters, n=6, seed=99, base=small.base, correlated=small.correlated)
    with pytest.raises(SweepError, match="different sweep"):
        sweep(other, threads=2, out=tmp_path / "s", resume=True)
    with pytest.raises(ValueError, match="resume needs"):
        sweep(small, resume=True)


# ---- bad specifications -------------------------------------------------------------------------
def never_run(monkeypatch):
    import clutchjudder.batch as batch

    def fail(*a, **k):
        raise AssertionError("a bad spec must fail before any sample runs")

    monkeypatch.setattr(batch, "run_batch", fail)


U = {"dist": "uniform", "low": 5000.0, "high": 6000.0}


@pytest.mark.parametrize("spec,field,fragment", [
    ({"n": 10, "parameters": {"clutch.max_clamp": U}}, "parameters.clutch.max_clamp",
     "did you mean clutch.max_clamp_load"),
    ({"n": 10, "parameters": {"gearbox.ratio": U}}, "parameters.gearbox.ratio", "unknown parameter"),
    ({"n": 0, "parameters": {"clutch.max_clamp_load": U}}, "n", ">= 1"),
    ({"n": -3, "parameters": {"clutch.max_clamp_load": U}}, "n", ">= 1"),
    ({"parameters": {"clutch.max_clamp_load": U}}, "n", ">= 1"),
    ({"n": 2.5, "parameters": {"clutch.max_clamp_load": U}}, "n", "integer"),
    ({"n": 10, "parameters": {}}, "parameters", "at least one"),
    ({"n": 10, "parameters": {"damper.damping": {"dist": "uniform", "low": -1.0, "high": 1.0}}},
     "parameters.damper.damping", "can sample -1"),
    ({"n": 10, "parameters": {"clutch.max_clamp_load": {"dist": "truncnormal", "mean": 100.0,
                                                         "std": 50.0, "low": -10.0}}},
     "parameters.clutch.max_clamp_load", "can sample -10"),
    ({"n": 10, "parameters": {"damper.break_angle_coast": {"dist": "lognormal", "median": 0.03,
                                                           "sigma": 0.1}}},
     "parameters.damper.break_angle_coast", "must be finite and < 0"),
    ({"n": 10, "parameters": {"clutch.cushion_travel": {"dist": "uniform", "low": 0.5e-3,
                                                         "high": 5e-3}}},
     "parameters.clutch.cushion_travel", "plate_travel"),
    ({"n": 10, "parameters": {"lining": {"dist": "choice", "values": ["A", "Z"]}}},
     "parameters.lining", "'Z'"),
    ({"n": 10, "parameters": {"lining": {"dist": "normal", "mean": 0.3, "std": 0.1}}},
     "parameters.lining", "choice of lining names"),
    ({"n": 10, "parameters": {"lining.coefficients": U}}, "parameters.lining.coefficients",
     "lining.coefficients[i]"),
    ({"n": 10, "parameters": {"lining.coefficients[4]": U}}, "parameters.lining.coefficients[4]",
     "index out of range"),
    ({"n": 10, "parameters": {"clutch": U}}, "parameters.clutch", "is a group"),
    ({"n": 10, "parameters": {"clutch.max_clamp_load": {"dist": "gamma", "k": 1}}},
     "parameters.clutch.max_clamp_load.dist", "normal, truncnormal"),
    ({"n": 10, "parameters": {"clutch.max_clamp_load": {"dist": "normal", "mean": 6000.0}}},
     "parameters.clutch.max_clamp_load.std", "needs"),
    ({"n": 10, "parameters": {"clutch.max_clamp_load": {"dist": "normal", "mean": 6000.0,
                                                         "std": -1.0}}},
     "parameters.clutch.max_clamp_load.std", "> 0"),
    ({"n": 10, "parameters": {"clutch.max_clamp_load": {"dist": "uniform", "low": 6.0, "high": 5.0}}},
     "parameters.clutch.max_clamp_load.low", "< high"),
    ({"n": 10, "parameters": {"clutch.max_clamp_load": U, "clutch.mean_radius":
                              {"dist": "uniform", "low": 0.09, "high": 0.11}},
      "correlated": [{"names": ["clutch.max_clamp_load", "clutch.mean_radius"],
                      "correlation": [[1.0, 1.2], [1.2, 1.0]]}]}, "correlated.correlation", "[-1, 1]"),
    ({"n": 10, "parameters": {"clutch.max_clamp_load": U, "clutch.mean_radius":
                              {"dist": "uniform", "low": 0.09, "high": 0.11}},
      "correlated": [{"names": ["clutch.max_clamp_load", "engine.torque_cap"],
                      "correlation": [[1.0, 0.5], [0.5, 1.0]]}]}, "correlated.names",
     "no swept parameter"),
    ({"n": 8, "design": "saltelli", "parameters": {"clutch.max_clamp_load": U, "clutch.mean_radius":
                                                    {"dist": "uniform", "low": 0.09, "high": 0.11}},
      "correlated": [{"names": ["clutch.max_clamp_load", "clutch.mean_radius"],
                      "correlation": [[1.0, 0.5], [0.5, 1.0]]}]}, "correlated", "independent"),
    ({"n": 10, "design": "montecarlo", "parameters": {"clutch.max_clamp_load": U}}, "design",
     "random"),
    ({"n": 5, "design": "factorial", "parameters": {"clutch.max_clamp_load": U}}, "n", "3 samples"),
    ({"n": 10, "seed": -1, "parameters": {"clutch.max_clamp_load": U}}, "seed", ">= 0"),
    ({"n": 10, "samples": 3, "parameters": {"clutch.max_clamp_load": U}}, "samples", "unknown key"),
    ({"n": 10, "base": {"lining": "Q"}, "parameters": {"clutch.max_clamp_load": U}}, "base.lining",
     "Q"),
    ({"n": 10, "base": {"set": {"clutch.max_clamp_loadx": 1.0}}, "parameters":
      {"clutch.max_clamp_load": U}}, "parameters.clutch.max_clamp_loadx", "unknown parameter"),
    ({"n": 10, "parameters": {"clutch.max_clamp_load": U, "clutch.max_clamp_load[0]": U}},
     "parameters.clutch.max_clamp_load[0]", "not a sequence"),
    ({"n": 10, "parameters": {"solver.stability_limit_detection": {"dist": "choice",
                                                                     "values": [1.0, 0.0]}}},
     "parameters.solver.stability_limit_detection", "true/false"),
    ({"n": 10, "parameters": {"lining": {"dist": "choice", "values": ["A", "B"]},
                              "lining.coefficients[3]": U}}, "parameters.lining.coefficients[3]",
     "overlaps"),
])
def test_bad_specs_fail_before_any_work(monkeypatch, spec, field, fragment):
    never_run(monkeypatch)
    with pytest.raises(SweepSpecError) as info:
        sweep(spec, threads=1)
    assert info.value.field == field, str(info.value)
    assert fragment in str(info.value)
    assert isinstance(info.value, cj.ParameterError)


def test_saltelli_without_salib_is_a_clear_error(monkeypatch):
    monkeypatch.setitem(sys.modules, "SALib", None)
    with pytest.raises(SweepSpecError, match="pip install SALib"):
        SweepSpec({"clutch.max_clamp_load": Uniform(5e3, 6e3)}, n=8, design="saltelli")


def test_unbounded_normal_is_not_rejected_up_front():
    # infinite support: out-of-range samples become "invalid" rows, the spec itself is fine
    SweepSpec({"damper.damping": Normal(0.0, 1.0)}, n=3)


# ---- TOML ----------------------------------------------------------------------------------------
def test_toml_spec_equals_the_python_spec(tmp_path):
    cj.save_parameters(BASE, tmp_path / "clutch.toml")
    (tmp_path / "spec.toml").write_text(textwrap.dedent("""
        name = "tolerances"
        n = 40
        seed = 7

        [base]
        file = "clutch.toml"

        [parameters."clutch.max_clamp_load"]
        dist = "truncnormal"
        mean = 5800.0
        std = 250.0
        low = 5000.0
        high = 6500.0

        [parameters."engagement.release_time"]
        dist = "uniform"
        low = 4.4
        high = 5.2

        [parameters."lining.coefficients[2]"]
        dist = "normal"
        mean = -0.0224
        std = 0.003

        [parameters."lining.coefficients[3]"]
        dist = "normal"
        mean = 0.3961
        std = 0.01

        [[correlated]]
        names = ["lining.coefficients[2]", "lining.coefficients[3]"]
        correlation = [[1.0, -0.5], [-0.5, 1.0]]
    """))
    from_toml = SweepSpec.from_toml(tmp_path / "spec.toml")
    py = tolerance_spec()
    assert from_toml.name == "tolerances"
    assert from_toml.to_dict() | {"name": "sweep"} == py.to_dict()
    for k, v in py.sample().items():
        assert (from_toml.sample()[k] == v).all()
    again = SweepSpec.from_dict(json.loads(json.dumps(py.to_dict())))
    assert again.fingerprint() == py.fingerprint()


def test_preset_base_and_fixed_overrides():
    spec = SweepSpec.from_dict({"n": 2, "base": {"lining": "D", "stiffness_reading": "as-printed",
                                                 "set": {"solver.t_end": 4.6,
                                                         "lining.coefficients[3]": 0.6}},
                                "parameters": {"clutch.max_clamp_load": U}})
    assert spec.base.lining.coefficients[3] == 0.6 and spec.base.solver.t_end == 4.6
    assert spec.base.stiffness_reading == "as-printed"


@pytest.mark.parametrize("path", sorted((REPO / "examples").glob("*.toml")), ids=lambda p: p.name)
def test_examples_are_valid_specs(path):
    if 'design = "saltelli"' in path.read_text() and not HAVE_SALIB:
        pytest.skip("the Saltelli design needs SALib")
    spec = SweepSpec.from_toml(path)
    assert spec.n_samples >= 1 and spec.report.get("metric") in spec.metric_names
    assert spec.metric_names[:len(METRIC_NAMES)] == METRIC_NAMES  # the default set first, always
    spec.sample(0, min(4, spec.n_samples))


# ---- command line --------------------------------------------------------------------------------
def write_small_spec(path: Path, n=12) -> Path:
    path.write_text(textwrap.dedent(f"""
        name = "cli"
        n = {n}
        seed = 3
        [base]
        lining = "B"
        set = {{ "solver.t_end" = 4.6, "solver.output_rate_hz" = 100.0 }}
        [parameters."clutch.max_clamp_load"]
        dist = "normal"
        mean = 5800.0
        std = 300.0
        [parameters.lining]
        dist = "choice"
        values = ["B", "C"]
        [report]
        metric = "judder_torque_pp_Nm"
        threshold = 7.5
    """))
    return path


def test_cli_sweep_resume_and_report(tmp_path, capsys):
    spec = write_small_spec(tmp_path / "s.toml")
    out = tmp_path / "out"
    assert main(["sweep", str(spec), "--out", str(out), "--threads", "2", "--chunk-size", "5",
                 "--no-progress"]) == 0
    text = capsys.readouterr().out
    assert "12 samples" in text and "ok 12" in text and "sweep-report" in text
    assert main(["sweep", str(spec), "--out", str(out)]) == 2
    assert "already holds a sweep" in capsys.readouterr().err
    assert main(["sweep", str(spec), "--out", str(out), "--resume", "--no-progress"]) == 0
    assert "ran 0 samples" in capsys.readouterr().out
    assert main(["sweep-report", str(out)]) == 0
    text = capsys.readouterr().out
    assert "P(judder_torque_pp_Nm > 7.5)" in text
    assert (out / "report" / "report.md").exists()
    assert (out / "report" / "figures" / "scatter.png").stat().st_size > 1000


@pytest.mark.parametrize("content,fragment", [
    ("n = 3\n[parameters.\"clutch.max_clamp\"]\ndist = \"uniform\"\nlow = 1.0\nhigh = 2.0\n",
     "did you mean clutch.max_clamp_load"),
    ("n = [", "not valid TOML"),
])
def test_cli_bad_spec_is_one_error_line(tmp_path, capsys, content, fragment):
    (tmp_path / "bad.toml").write_text(content)
    assert main(["sweep", str(tmp_path / "bad.toml"), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and fragment in err and err.count("\n") == 1
    assert not (tmp_path / "o").exists()


# ---- Dask ----------------------------------------------------------------------------------------
try:
    import distributed
except ImportError:  # pragma: no cover - the dask extra is not installed
    distributed = None
needs_dask = pytest.mark.skipif(distributed is None, reason="needs dask.distributed")

if distributed is not None:
    class KillOnce(distributed.WorkerPlugin):
        """Kills its own worker process (SIGKILL) when it starts a sweep task, once per marker."""

        def __init__(self, marker: str):
            self.marker = marker

        def transition(self, key, start, finish, **kwargs):
            if finish == "executing" and str(key).startswith("clutchjudder-sweep"):
                try:
                    fd = os.open(self.marker, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
                except FileExistsError:
                    return
                os.write(fd, str(os.getpid()).encode())
                os.close(fd)
                os.kill(os.getpid(), signal.SIGKILL)


@needs_dask
def test_dask_default_local_cluster_equals_threads(reference, tmp_path):
    spec, ref = reference
    res = sweep(spec, backend="dask", chunk_size=6, out=tmp_path / "d")
    assert_same_table(res.to_pandas(), ref)


@needs_dask
def test_dask_survives_a_killed_worker(reference, tmp_path):
    spec, ref = reference
    marker = tmp_path / "killed.pid"
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  host="127.0.0.1", dashboard_address=None,
                                  silence_logs=50) as cluster, distributed.Client(cluster) as client:
        client.register_plugin(KillOnce(str(marker)), name="kill-once")
        res = sweep(spec, backend="dask", client=client, chunk_size=4, threads=1)
        assert marker.exists(), "no worker was killed"
        pids = client.run(os.getpid)
        assert int(marker.read_text()) not in pids.values()
    assert_same_table(res.to_pandas(), ref)


def test_dask_missing_is_a_clear_error(reference, monkeypatch):
    spec, _ = reference
    monkeypatch.setitem(sys.modules, "distributed", None)
    with pytest.raises(SweepError, match=r"clutchjudder\[dask\]"):
        sweep(spec, backend="dask")
