"""Issue 15's targets against the figures the benchmark scripts wrote, in one table.

Reads the JSON that the benchmark scripts left in ``benchmarks/results/`` (each script's own
run: machine, versions and load average are in each file) and writes ``targets.json`` and
``targets.md`` beside them: for every target, the figure measured, the file and field it comes
from, the load average of that run, and whether the target is met. A target whose figure no
script has written is "not measured", never met. The docs' benchmark page renders
``targets.md`` first (docs/hooks.py).

    python3 benchmarks/bench_batch.py && python3 benchmarks/bench_sweep.py && \\
    python3 benchmarks/bench_cluster.py && python3 benchmarks/bench_events.py && \\
    python3 benchmarks/bench_simulate.py --overhead && \\
    python3 benchmarks/bench_drivelines.py --python-baseline OLD/bin/python && \\
    python3 benchmarks/run.py && python3 benchmarks/targets.py

A summary, never a test: nothing here asserts a time.
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

RESULTS = Path(__file__).parent / "results"


def _get(data: Any, path: str) -> Any:
    """data["a"]["b"][0]... for the dotted path "a.b.0" (None where a part is missing)."""
    for part in path.split("."):
        if isinstance(data, dict):
            data = data.get(part)
        elif isinstance(data, list) and part.lstrip("-").isdigit() and -len(data) <= int(part) < len(data):
            data = data[int(part)]
        else:
            return None
    return data


def _load(name: str) -> dict | None:
    f = RESULTS / f"{name}.json"
    try:
        return json.loads(f.read_text())
    except (OSError, ValueError):
        return None


def _load_average(data: dict) -> Any:
    m = data.get("machine", {}) if isinstance(data, dict) else {}
    for key in ("load_average", "load_average_start", "loadavg_start"):
        if key in m:
            return m[key]
    return data.get("load_average", _get(data, "loads.start"))


# One target: (id, what, file, how the figure is read, test on the figure, unit, target text)
Reader = Callable[[dict], Any]


def _simulate_overhead(d: dict) -> Any:
    rows = {r.get("case"): r for r in d.get("python_overhead_B", [])}
    r = rows.get("simulate(p)")
    return None if r is None else r.get("ratio_median", r.get("ratio_best"))


def _cli_start(d: dict) -> Any:
    for r in d.get("cli_startup", []):
        if r.get("environment") == "bytecode cached" and "--version" in r.get("command", ""):
            return r.get("median_s", r.get("best_s"))
    return None


def _equal_accuracy(d: dict) -> Any:
    """numbalsoda's cheapest time meeting both engineering targets over the native one's."""
    eq = {(e["key"], e["target"]): e for e in d.get("equal_accuracy", d.get("equal", []))}
    lock, speed = eq.get(("err_lockup_s", 1e-4)), eq.get(("err_speed", 0.1))
    if not lock or not speed:
        return None
    ratios = []
    for peer in ("numbalsoda_lsoda", "numbalsoda_dop853"):
        a, b = lock["by_method"].get(peer), speed["by_method"].get(peer)
        nat_a, nat_b = lock["by_method"].get("native"), speed["by_method"].get("native")
        if a and b and nat_a and nat_b:
            ratios.append(max(a["time_s"], b["time_s"]) / max(nat_a["time_s"], nat_b["time_s"]))
    return min(ratios) if ratios else None


def _lost_events(d: dict) -> Any:
    """Re-slips and damper stays lost or spurious (bench_events.py), worst of its output rates;
    None unless the run compared at least 10^4 samples."""
    runs = [v for k, v in d.get("summary", {}).items() if k.startswith("auto_") and isinstance(v, dict)]
    if not runs or min(r.get("compared", 0) for r in runs) < 10_000:
        return None
    return max(r["n_lost"] + r["n_spurious"] + r["n_lost_stages"] + r["n_spurious_stages"] for r in runs)


def _cluster_memory_growth(d: dict) -> Any:
    """Client RSS growth [MiB] of the largest memory run."""
    runs = [m for m in d.get("memory", []) if isinstance(m, dict) and "n" in m]
    if not runs:
        return None
    big = max(runs, key=lambda m: m["n"])
    growth = big.get("client_growth_MiB")
    workers = big.get("worker_growth_MiB") or [0.0]
    return None if growth is None else {"n": big["n"], "client_growth_MiB": growth,
                                        "worst_worker_growth_MiB": max(workers)}


TARGETS: list[tuple[str, str, str, Reader, Callable[[Any], bool], str, str]] = [
    ("head-to-head", "one engagement at engineering accuracy, numbalsoda's cheapest / native",
     "run", _equal_accuracy, lambda v: v >= 20.0, "x", ">= 20"),
    ("events", "re-slips and damper stages lost or spurious, 10^4 randomised engagements against "
     "Verner at rtol 1e-10 (1 kHz and 250 Hz output)", "events", _lost_events, lambda v: v == 0, "", "0"),
    ("batch", "run_batch_overrides on 2 threads, metrics only, construction counted (median)",
     "batch", lambda d: _get(d, "results.overrides_2t.engagements_per_s_median"),
     lambda v: v >= 10_000, "engagements/s", ">= 10,000"),
    ("simulate", "simulate(p) / bare core (median of per-round ratios)",
     "simulate", _simulate_overhead, lambda v: v <= 1.10, "", "<= 1.10"),
    ("cli", "python3 -m clutchjudder --version, bytecode cached (median)",
     "simulate", _cli_start, lambda v: v < 0.2, "s", "< 0.2"),
    ("cli-over-python", "the same, less python3 -c pass in the same run (median)",
     "simulate", lambda d: (lambda a, b: a - b if a is not None and b is not None else None)(
         _cli_start(d), next((r.get("median_s") for r in d.get("cli_startup", [])
                              if r.get("environment") == "bytecode cached"
                              and r.get("command") == "python3 -c pass"), None)),
     lambda v: v < 0.1, "s", "informative (< 0.1)"),
    ("sweep", "in-process sweep / run_batch_overrides, 2 threads (median)",
     "sweep", lambda d: _get(d, "sweep_against_batch.ratios.sweep_over_run_batch_overrides_2t"),
     lambda v: v >= 0.9, "", ">= 0.90"),
    ("sweep-scaling", "sweep's 2-thread speed-up / run_batch_overrides' (median)",
     "sweep", lambda d: (lambda a, b: a / b if a and b else None)(
         _get(d, "sweep_against_batch.two_thread_speedups.sweep_2t_over_1t"),
         _get(d, "sweep_against_batch.two_thread_speedups.run_batch_overrides_2t_over_1t")),
     lambda v: v >= 0.9, "", ">= 0.90"),
    ("cluster-scaling", "sweep on a dask scheduler, 2 worker processes / 1",
     "cluster", lambda d: _get(d, "speedup.speedup"), lambda v: v >= 1.8, "x", ">= 1.8"),
    ("cluster-overhead", "the engine's share of a task at the default task size",
     "cluster", lambda d: _get(d, "overhead_at_min_task.overhead_share"),
     lambda v: v < 0.05, "", "< 0.05"),
    ("cluster-memory", "client memory growth of the largest cluster sweep (needs 10^6 samples)",
     "cluster", _cluster_memory_growth,
     lambda v: v["n"] >= 10**6 and max(v["client_growth_MiB"], v["worst_worker_growth_MiB"]) < 100,
     "", "10^6 samples, < 100 MiB"),
    ("paper-simulate-no-slower", "paper preset simulate(), candidate / baseline (median of "
     "per-round ratios, linings A-D)",
     "drivelines", lambda d: _get(d, "before_after.sim_geomean_A_D.median_round_ratio"),
     lambda v: v <= 1.05, "", "<= 1.05"),
    ("paper-no-slower", "paper preset bare core (_core.run), candidate / baseline (the same)",
     "drivelines", lambda d: _get(d, "before_after.core_geomean_A_D.median_round_ratio"),
     lambda v: v <= 1.05, "", "<= 1.05"),
    ("bodies", "cost per engagement of 7 / 12 / 24-body chains [ms]",
     "drivelines", lambda d: [_get(d, f"costs.drivelines.chain-{n}.best_ms") for n in (7, 12, 24)],
     lambda v: all(x is not None for x in v), "ms", "measured"),
]


def evaluate() -> list[dict]:
    rows = []
    for key, what, source, read, ok, unit, target in TARGETS:
        data = _load(source)
        value = None
        if data is not None:
            try:
                value = read(data)
            except (KeyError, TypeError, ValueError, ZeroDivisionError):
                value = None
        if value is None or value == [None, None, None]:
            status = "not measured"
        else:
            status = "met" if ok(value) else "not met"
        rows.append({"target": key, "what": what, "goal": target, "unit": unit, "value": value,
                     "status": status, "source": f"benchmarks/results/{source}.json",
                     "load_average": _load_average(data) if data else None})
    return rows


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.3g}"
    if isinstance(v, list):
        return " / ".join(_fmt(x) for x in v)
    if isinstance(v, dict):
        return ", ".join(f"{k} {_fmt(x)}" for k, x in v.items())
    return "-" if v is None else str(v)


def markdown(rows: list[dict]) -> str:
    out = ["# Issue 15's targets", "",
           "Each figure from the JSON its script wrote (the load average is that run's; two "
           "cores). Written by `python3 benchmarks/targets.py`.", "",
           "| target | measured | unit | goal | status | from | load |",
           "|---|---|---|---|---|---|---|"]
    for r in rows:
        out.append(f"| {r['what']} | {_fmt(r['value'])} | {r['unit']} | {r['goal']} | "
                   f"{r['status']} | `{Path(r['source']).name}` | {_fmt(r['load_average'])} |")
    return "\n".join(out) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out-dir", default=str(RESULTS))
    args = ap.parse_args(argv)
    rows = evaluate()
    out = Path(args.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    (out / "targets.json").write_text(json.dumps({"targets": rows}, indent=1) + "\n")
    (out / "targets.md").write_text(markdown(rows))
    print(markdown(rows))
    print(f"wrote {out / 'targets.json'}, {out / 'targets.md'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
