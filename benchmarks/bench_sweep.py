"""Sweep throughput and memory: samples/s on 1 and 2 threads and on a 2-worker LocalCluster,
and the peak memory of a sweep against its sample count. Writes JSON.

Every sample is the paper's engagement (lining B, paper-7hz, 0-5 s, output at 1 kHz, rtol
1e-6) with a 2 % tolerance scatter on the clamp load and the release time, run through
``clutchjudder.sweep.sweep`` with a Parquet output folder (what a user runs), so the figures
include sampling, parameter validation, the native batch runner and the chunk writes.
The raw ``run_batch`` rate on the same parameter sets is reported beside them.

Memory: each sweep size runs in a fresh subprocess that reports its peak resident set size
(``ru_maxrss``) and its RSS after imports and a warm-up; flat memory means the peak does not
grow with the sample count.

    python3 benchmarks/bench_sweep.py [--quick] [--out benchmarks/results/sweep.json]
        [--throughput-n 400] [--repeat 3] [--memory-n 1000 10000]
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

import numpy as np

import clutchjudder as cj
from clutchjudder.batch import run_batch
from clutchjudder.sweep import Normal, SweepSpec, sweep


def paper_spec(n: int, seed: int = 1) -> SweepSpec:
    return SweepSpec({"clutch.max_clamp_load": Normal(6000.0, 120.0),
                      "engagement.release_time": Normal(5.0, 0.1)},
                     n=n, seed=seed, base=cj.paper_parameters("B"), name="bench")


def run_sweep(spec: SweepSpec, **kw) -> tuple[float, object]:
    with tempfile.TemporaryDirectory() as tmp:
        tic = time.perf_counter()
        res = sweep(spec, out=Path(tmp) / "s", progress=False, **kw)
        wall = time.perf_counter() - tic
        counts = res.status_counts()
        steps = float(res.table(["steps"]).column("steps").to_numpy().mean())
    return wall, {"status": counts, "mean_steps": steps}


def best_of(repeat: int, fn) -> tuple[float, float, object]:
    """(best, median) wall time [s] of ``fn`` over ``repeat`` calls, and its last result."""
    walls, out = [], None
    for _ in range(repeat):
        tic = time.perf_counter()
        out = fn()
        walls.append(time.perf_counter() - tic)
    return min(walls), statistics.median(walls), out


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
    ap.add_argument("--out", default=str(Path(__file__).parent / "results" / "sweep.json"))
    args = ap.parse_args()
    n_tp = args.throughput_n or (100 if args.quick else 400)
    sizes = args.memory_n or ([300, 3000] if args.quick else [1000, 10000])

    info = {"python": sys.version.split()[0], "platform": platform.platform(),
            "cpus": os.cpu_count(), "numpy": np.__version__, "clutchjudder": cj.__version__,
            "case": "paper lining B, paper-7hz, 0-5 s, 1 kHz output, rtol 1e-6, atol 1e-8; "
                    "clamp load N(6000, 120) N, release time N(5.0, 0.1) s"}
    print(f"sweep benchmark: {info['case']}")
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
    out = {"machine": info, "throughput": tp, "memory": mem,
           "memory_peak_ratio": flat,
           "memory_note": "peak RSS of the whole process, Parquet output folder; the in-memory "
                          "table (out=None) grows with n by design"}
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(out, indent=1) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
