"""Sweep throughput and memory: the sweep against the batch runners on the same samples, samples/s
on 1 and 2 threads and on a 2-worker LocalCluster, and the peak memory of a sweep against its
sample count. Writes JSON (machine, versions, load average).

Sweep against batch (issue 15: the sweep at least 90 % of run_batch, its 2-thread speed-up the
batch's): on the same samples, interleaved round by round (the order rotating), in one run: the
in-process ``sweep`` (in memory; its chunks take the fast path, run_batch_overrides), ``run_batch``
on prebuilt parameter objects (the batch's time only), ``run_batch`` with the objects' construction
counted (``apply_values`` per sample, as the object path builds them) and ``run_batch_overrides``
on the arrays, on 1 and 2 threads; the ratios are medians of the per-round ratios.

Every sample is the paper's engagement (lining B, paper-7hz, 0-5 s, output at 1 kHz, rtol
1e-6) with a 2 % tolerance scatter on the clamp load and the release time, run through
``clutchjudder.sweep.sweep`` with a Parquet output folder (what a user runs), so the figures
include sampling, parameter validation, the native batch runner and the chunk writes.
The raw ``run_batch`` rate on the same parameter sets is reported beside them.

Memory: each sweep size runs in a fresh subprocess that reports its peak resident set size
(``ru_maxrss``) and its RSS after imports and a warm-up; flat memory means the peak does not
grow with the sample count.

    python3 benchmarks/bench_sweep.py [--quick] [--out benchmarks/results/sweep.json]
        [--compare-n 2000] [--rounds 5] [--compare-only]
        [--throughput-n 400] [--repeat 3] [--memory-n 1000 10000]

A benchmark, never a test: nothing here asserts a time.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

import clutchjudder as cj
from clutchjudder import _core
from clutchjudder.batch import run_batch, run_batch_overrides
from clutchjudder.sweep import Normal, SweepSpec, apply_values, default_chunk_size, sweep


def paper_spec(n: int, seed: int = 1) -> SweepSpec:
    return SweepSpec({"clutch.max_clamp_load": Normal(6000.0, 120.0),
                      "engagement.release_time": Normal(5.0, 0.1)},
                     n=n, seed=seed, base=cj.paper_parameters("B"), name="bench")


def run_sweep(spec: SweepSpec, **kw) -> tuple[float, Any]:
    with tempfile.TemporaryDirectory() as tmp:
        tic = time.perf_counter()
        res = sweep(spec, out=Path(tmp) / "s", progress=False, **kw)
        wall = time.perf_counter() - tic
        counts = res.status_counts()
        steps = float(res.table(["steps"]).column("steps").to_numpy().mean())
    return wall, {"status": counts, "mean_steps": steps}


def best_of(repeat: int, fn) -> tuple[float, float, Any]:
    """(best, median) wall time [s] of ``fn`` over ``repeat`` calls, and its last result."""
    walls, out = [], None
    for _ in range(repeat):
        tic = time.perf_counter()
        out = fn()
        walls.append(time.perf_counter() - tic)
    return min(walls), statistics.median(walls), out


def _timed(fn) -> tuple[float, Any]:
    tic = time.perf_counter()
    out = fn()
    return time.perf_counter() - tic, out


def compare(n: int, rounds: int) -> dict:
    """The sweep against run_batch and run_batch_overrides on the same samples, interleaved."""
    spec = paper_spec(n)
    base = spec.base
    assert isinstance(base, cj.ClutchParameters)
    values = spec.sample()
    prebuilt = [apply_values(base, {k: v[i] for k, v in values.items()}) for i in range(n)]

    def sweep_run(threads: int) -> dict:
        wall, res = _timed(lambda: sweep(spec, threads=threads, progress=False))
        counts = res.status_counts()
        assert counts.get("ok", 0) == n, counts
        return {"total_s": wall}

    def batch_prebuilt(threads: int) -> dict:
        wall, r = _timed(lambda: run_batch(prebuilt, threads=threads))
        assert r.ok.all()
        return {"total_s": wall}

    def batch_built(threads: int) -> dict:
        t0 = time.perf_counter()
        params = [apply_values(base, {k: v[i] for k, v in values.items()}) for i in range(n)]
        t1 = time.perf_counter()
        r = run_batch(params, threads=threads)
        t2 = time.perf_counter()
        assert r.ok.all()
        return {"total_s": t2 - t0, "construction_s": t1 - t0, "batch_s": t2 - t1}

    def overrides(threads: int) -> dict:
        wall, r = _timed(lambda: run_batch_overrides(base, values, threads=threads))
        assert r.ok.all()
        return {"total_s": wall}

    methods = {"sweep": sweep_run, "run_batch_prebuilt": batch_prebuilt,
               "run_batch_with_construction": batch_built, "run_batch_overrides": overrides}
    # warm-up: imports, per-thread workspaces, scipy's ppf
    sweep(paper_spec(8, seed=99), threads=2, progress=False)
    run_batch(prebuilt[:8], threads=2)
    run_batch_overrides(base, {k: v[:8] for k, v in values.items()}, threads=2)
    runs: dict[str, list[dict]] = {f"{m}_{t}t": [] for m in methods for t in (1, 2)}
    names = list(methods)
    for rnd in range(rounds):
        for threads in (1, 2):
            first = (rnd + threads) % len(names)
            for name in names[first:] + names[:first]:  # each method first in turn
                cpu = time.process_time()
                rec = methods[name](threads)
                # the process's CPU time: its work, which the other jobs' load hardly changes
                rec["cpu_s"] = time.process_time() - cpu
                runs[f"{name}_{threads}t"].append(rec)
        # what the sweep does per sample in Python besides the batch: draw the samples
        runs.setdefault("sampling", []).append({"total_s": _timed(spec.sample)[0]})
        print(f"  round {rnd + 1}/{rounds} done (load {os.getloadavg()[0]:.2f})")
    sampling = runs.pop("sampling")
    rate = {k: [n / r["total_s"] for r in v] for k, v in runs.items()}
    results: dict = {"sampling_us_per_sample_median": statistics.median(
        r["total_s"] / n * 1e6 for r in sampling)}
    for k, v in runs.items():
        results[k] = {"samples_per_s_median": statistics.median(rate[k]),
                      "samples_per_s_best": max(rate[k]),
                      "cpu_us_per_sample_median": statistics.median(r["cpu_s"] / n * 1e6 for r in v),
                      "rounds": v}
        if "construction_s" in v[0]:
            results[k]["construction_us_per_sample_median"] = statistics.median(
                r["construction_s"] / n * 1e6 for r in v)

    def ratio(a: str, b: str) -> float:
        """Median over the rounds of rate(a) / rate(b) (the same round: the same load)."""
        return statistics.median(x / y for x, y in zip(rate[a], rate[b], strict=True))

    ratios = {}
    for t in (1, 2):
        ratios[f"sweep_over_run_batch_overrides_{t}t"] = ratio(f"sweep_{t}t", f"run_batch_overrides_{t}t")
        ratios[f"sweep_over_run_batch_prebuilt_{t}t"] = ratio(f"sweep_{t}t", f"run_batch_prebuilt_{t}t")
        ratios[f"sweep_over_run_batch_with_construction_{t}t"] = ratio(
            f"sweep_{t}t", f"run_batch_with_construction_{t}t")
    for t in (1, 2):
        # the batch's share of the sweep's CPU work (1 = the sweep adds no work of its own)
        ratios[f"cpu_run_batch_overrides_over_sweep_{t}t"] = statistics.median(
            a["cpu_s"] / b["cpu_s"] for a, b in zip(runs[f"run_batch_overrides_{t}t"],
                                                    runs[f"sweep_{t}t"], strict=True))
    speedups = {f"{m}_2t_over_1t": ratio(f"{m}_2t", f"{m}_1t") for m in methods}
    return {"n": n, "rounds": rounds, "chunk_size": default_chunk_size(n),
            "note": "sweep in memory (out=None), default chunk size; ratios and speed-ups are "
                    "medians of per-round ratios; sampling: spec.sample alone (the sweep draws "
                    "each chunk on the main thread while the previous one runs)",
            "results": results, "ratios": ratios, "two_thread_speedups": speedups}


def throughput(n: int, repeat: int) -> dict:
    spec = paper_spec(n)
    params = [spec.sample_parameters(i) for i in range(n)]
    run_batch(params[:4], threads=2)  # warm the per-thread workspaces and imports
    sweep(paper_spec(4, seed=99), threads=2, progress=False)
    out: dict = {"n": n, "repeat": repeat, "runs": {}}
    for threads in (1, 2):
        raw, raw_med, _ = best_of(repeat, lambda: run_batch(params, threads=threads))  # noqa: B023
        wall, med, info = best_of(repeat, lambda: run_sweep(spec, threads=threads)[1])  # noqa: B023
        out["runs"][f"threads-{threads}"] = {
            "backend": "threads", "threads": threads, "wall_s": wall, "wall_median_s": med,
            "samples_per_s": n / wall, "run_batch_wall_s": raw, "run_batch_median_s": raw_med,
            "run_batch_samples_per_s": n / raw, **info}
        print(f"  threads={threads}: sweep {n / wall:7.1f} samples/s (median {n / med:7.1f}); "
              f"run_batch alone {n / raw:7.1f}/s; mean {info['mean_steps']:.0f} steps")
    try:
        import distributed
    except ImportError:
        out["runs"]["dask-2-workers"] = {"skipped": "dask.distributed is not installed"}
        return out
    tic = time.perf_counter()
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  host="127.0.0.1", dashboard_address=None,
                                  silence_logs=40) as cluster, distributed.Client(cluster) as client:
        start = time.perf_counter() - tic
        sweep(paper_spec(4, seed=99), backend="dask", client=client, progress=False)  # warm workers
        wall, med, info = best_of(
            repeat, lambda: run_sweep(spec, backend="dask", client=client)[1])
    out["runs"]["dask-2-workers"] = {
        "backend": "dask", "workers": 2, "threads_per_worker": 1, "wall_s": wall,
        "wall_median_s": med, "samples_per_s": n / wall, "cluster_start_s": start, **info}
    print(f"  dask LocalCluster 2x1: {n / wall:7.1f} samples/s (median {n / med:7.1f}; cluster "
          f"start {start:.1f} s, not counted)")
    return out


_CHILD = r"""
import json, resource, sys, tempfile, time
from pathlib import Path
sys.path.insert(0, {bench_dir!r})
from bench_sweep import paper_spec
from clutchjudder.sweep import sweep
n = int(sys.argv[1])
sweep(paper_spec(8, seed=99), threads=2, progress=False)   # imports and warm-up
base_kib = int(open("/proc/self/status").read().split("VmRSS:")[1].split()[0])
with tempfile.TemporaryDirectory() as tmp:
    tic = time.perf_counter()
    res = sweep(paper_spec(n), threads=2, out=Path(tmp) / "s", progress=False)
    wall = time.perf_counter() - tic
    ok = res.status_counts()["ok"]
peak_kib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
print(json.dumps({{"n": n, "wall_s": wall, "samples_per_s": n / wall, "ok": ok,
                  "rss_after_warmup_MiB": base_kib / 1024, "peak_rss_MiB": peak_kib / 1024}}))
"""


def memory(sizes: list[int]) -> list[dict]:
    code = _CHILD.format(bench_dir=str(Path(__file__).resolve().parent))
    rows = []
    for n in sizes:
        proc = subprocess.run([sys.executable, "-c", code, str(n)], capture_output=True, text=True,
                              check=True)
        row = json.loads(proc.stdout.strip().splitlines()[-1])
        row["growth_MiB"] = row["peak_rss_MiB"] - row["rss_after_warmup_MiB"]
        rows.append(row)
        print(f"  n={n:>7}: peak RSS {row['peak_rss_MiB']:6.1f} MiB (after warm-up "
              f"{row['rss_after_warmup_MiB']:6.1f} MiB, +{row['growth_MiB']:.1f} MiB during the "
              f"sweep), {row['samples_per_s']:.1f} samples/s on 2 threads")
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="small sizes (about a minute)")
    ap.add_argument("--throughput-n", type=int, help="samples per throughput run (400)")
    ap.add_argument("--repeat", type=int, default=3, help="throughput runs, best kept (3)")
    ap.add_argument("--memory-n", type=int, nargs="+", help="sweep sizes for memory (1000 10000)")
    ap.add_argument("--compare-n", type=int, help="samples of the sweep-against-batch rounds (2000)")
    ap.add_argument("--rounds", type=int, default=5, help="interleaved rounds of that comparison (5)")
    ap.add_argument("--compare-only", action="store_true",
                    help="only the sweep against the batch runners (no Parquet, Dask or memory runs)")
    ap.add_argument("--out", default=str(Path(__file__).parent / "results" / "sweep.json"))
    args = ap.parse_args()
    n_tp = args.throughput_n or (100 if args.quick else 400)
    n_cmp = args.compare_n or (400 if args.quick else 2000)
    sizes = args.memory_n or ([300, 3000] if args.quick else [1000, 10000])

    info = {"python": sys.version.split()[0], "platform": platform.platform(),
            "processor": platform.processor(), "cpus": os.cpu_count(), "numpy": np.__version__,
            "clutchjudder": cj.__version__, "sundials": _core.SUNDIALS_VERSION,
            "load_average": os.getloadavg(),
            "case": "paper lining B, paper-7hz, 0-5 s, 1 kHz output, rtol 1e-6, atol 1e-8; "
                    "clamp load N(6000, 120) N, release time N(5.0, 0.1) s"}
    print(f"sweep benchmark: {info['case']}")
    print(f"sweep against the batch runners, {n_cmp} samples, {args.rounds} interleaved rounds:")
    cmp = compare(n_cmp, args.rounds)
    print(f"  drawing the samples (spec.sample, per-sample seeding): "
          f"{cmp['results']['sampling_us_per_sample_median']:.0f} us/sample")
    for k, v in cmp["results"].items():
        if not isinstance(v, dict):
            continue
        extra = f"  (construction {v['construction_us_per_sample_median']:.0f} us/sample)" \
            if "construction_us_per_sample_median" in v else ""
        print(f"  {k:34s} median {v['samples_per_s_median']:7.0f}/s  best "
              f"{v['samples_per_s_best']:7.0f}/s  CPU {v['cpu_us_per_sample_median']:6.0f} "
              f"us/sample{extra}")
    for k, v in {**cmp["ratios"], **cmp["two_thread_speedups"]}.items():
        print(f"  {k:48s} {v:.3f}")
    if args.compare_only:
        info["load_average_end"] = os.getloadavg()
        out: dict[str, Any] = {"machine": info, "sweep_against_batch": cmp}
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(json.dumps(out, indent=1) + "\n")
        print(f"wrote {args.out}")
        return
    print(f"throughput, {n_tp} samples per run, best of {args.repeat}:")
    tp = throughput(n_tp, args.repeat)
    runs = tp["runs"]
    one = runs["threads-1"]["samples_per_s"]
    two = runs["threads-2"]["samples_per_s"]
    tp["scaling_2_threads"] = two / one
    print(f"  2-thread speed-up {two / one:.2f}x; per core: {one:.0f} engagements/s "
          f"(aim 1000: one engagement costs {1e3 / one:.1f} ms)")
    print("memory against sample count (fresh process each, 2 threads, Parquet output):")
    mem = memory(sizes)
    flat = mem[-1]["peak_rss_MiB"] / mem[0]["peak_rss_MiB"]
    print(f"  peak RSS ratio {mem[-1]['n']} vs {mem[0]['n']} samples: {flat:.3f}")
    info["load_average_end"] = os.getloadavg()
    out = {"machine": info, "sweep_against_batch": cmp, "throughput": tp, "memory": mem,
           "memory_peak_ratio": flat,
           "memory_note": "peak RSS of the whole process, Parquet output folder; the in-memory "
                          "table (out=None) grows with n by design"}
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(out, indent=1) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
