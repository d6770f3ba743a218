"""Time one paper engagement (0-5 s, rtol 1e-6) natively against the SciPy reference.

For every lining: the native core through ``clutchjudder.simulate`` (and the bare native call,
to show the Python overhead), SciPy ``solve_ivp`` LSODA and BDF on the NumPy reference model
with its analytic Jacobian, all at the same tolerances, in one run. Prints ratios and the
native solver statistics, then measures what bounds the native step count.

Then the Python layer (issue 15's targets): ``simulate`` against the bare ``_core.run`` call
it makes, interleaved call by call (the order alternating from round to round), as the best
and the median of the per-round ratios (target: within 10 %); and the command line's start-up,
``python3 -m clutchjudder --version`` and ``--help`` in fresh processes next to the bare
interpreter, as this environment runs them and with a warm bytecode cache (target: < 0.2 s).
Writes JSON.

    python3 benchmarks/bench_simulate.py [--quick] [--overhead] [--out benchmarks/results/simulate.json]

``--overhead``: only the Python layer and the start-up (a few seconds).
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
import scipy

import clutchjudder as cj
from clutchjudder import _core
from clutchjudder._reference import reference_simulate
from clutchjudder.parameters import SOLVER_METHODS
from clutchjudder.simulate import output_times

LININGS = ("A", "A-const", "B", "C", "D")
RTOL, ATOL = 1e-6, 1e-8


def timed(fn, repeat: int) -> tuple[float, float, object]:
    """(best, median) wall time [s] over ``repeat`` calls, and the last return value."""
    times, out = [], None
    for _ in range(repeat):
        tic = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - tic)
    return min(times), statistics.median(times), out


def native_case(params: cj.ClutchParameters, repeat: int) -> dict:
    model = params.to_native()
    t = output_times(params.solver.t_end, params.solver.output_rate_hz)
    y0 = params.initial_state()

    def bare():
        return _core.run(model, y0, t, RTOL, ATOL, 10**7, 10**6, 0.0)

    cj.simulate(params, rtol=RTOL, atol=ATOL)  # warm the per-thread CVODE workspace
    best, median, result = timed(lambda: cj.simulate(params, rtol=RTOL, atol=ATOL), repeat)
    bare_best, bare_median, raw = timed(bare, repeat)
    s = result.stats
    return {
        "simulate_best_s": best, "simulate_median_s": median,
        "core_best_s": bare_best, "core_median_s": bare_median,
        "steps": s.steps, "rhs_evals": s.rhs_evals, "jacobian_evals": s.jacobian_evals,
        "error_test_failures": s.error_test_failures,
        "nonlinear_convergence_failures": s.nonlinear_convergence_failures,
        "root_function_evals": s.root_function_evals, "restarts": s.restarts,
        "events": len(result.events),
        "time_per_step_us": bare_best / s.steps * 1e6,
        "lockup_time_s": result.metrics["lockup_time_s"],
        "final_speeds": [float(result.speed[b][-1]) for b in result.speed],
    }


def scipy_case(params: cj.ClutchParameters, method: str) -> dict:
    t = output_times(params.solver.t_end, params.solver.output_rate_hz)
    tic = time.perf_counter()
    sol = reference_simulate(params, t, method=method, rtol=RTOL, atol=ATOL)
    elapsed = time.perf_counter() - tic
    return {"time_s": elapsed, "success": bool(sol.success), "nfev": sol.nfev, "njev": sol.njev,
            "lockup_time_s": sol.lockup_time, "final_speeds": sol.y[:7, -1].tolist()}


def steps_by_phase(params: cj.ClutchParameters) -> list[dict]:
    """Cumulative native steps at a few times: where the work is done."""
    rows, prev = [], 0
    for t_end in (4.2, 4.4, 4.6, 4.8, 4.9, 5.0):
        r = cj.simulate(params, t_end=t_end, output_rate_hz=100, rtol=RTOL, atol=ATOL)
        rows.append({"until_s": t_end, "steps": r.stats.steps - prev})
        prev = r.stats.steps
    return rows


def bound_experiments(params: cj.ClutchParameters, repeat: int) -> list[dict]:
    """Step counts when the stiff, undamped hub-gearbox mode (449 Hz) is changed."""
    k = params.compliances.input_shaft.stiffness
    j2, j3 = params.inertias.hub, params.inertias.gearbox
    c_crit = 2 * np.sqrt(k * j2 * j3 / (j2 + j3))
    cases = {
        "paper (undamped)": params,
        "input shaft damped, zeta 1 %": params.replace(
            **{"compliances.input_shaft.damping": 0.01 * c_crit}),
        "input shaft damped, zeta 5 %": params.replace(
            **{"compliances.input_shaft.damping": 0.05 * c_crit}),
        "input shaft 10x stiffer (1.4 kHz)": params.replace(
            **{"compliances.input_shaft.stiffness": 10 * k}),
        "rtol 1e-4": params.replace(**{"solver.rtol": 1e-4}),
        "rtol 1e-8": params.replace(**{"solver.rtol": 1e-8}),
        "exact stick-slip friction (no band)": params.replace(
            **{"clutch.friction_model": "stick-slip"}),
    }
    out = []
    for name, p in cases.items():
        best, _, r = timed(lambda p=p: cj.simulate(p, atol=ATOL), repeat)
        out.append({"case": name, "steps": r.stats.steps,
                    "error_test_failures": r.stats.error_test_failures, "time_s": best,
                    "judder_frequency_hz": r.metrics["judder_frequency_hz"]})
    return out


BAND_WIDTHS = (0.4, 0.2, 0.1, 0.05, 0.02, 0.01, 0.002)  # Karnopp band half-width [rad/s]


def band_width_crossover(params: cj.ClutchParameters, repeat: int) -> list[dict]:
    """Time per engagement against the band's stiffness, per method: where 'auto' switches
    from explicit Verner to IMEX in the band (cpp/model.hpp, kExplicitBandLimit)."""
    model = params.to_native()
    omega = model.fastest_spring_frequency
    out = []
    for w0 in BAND_WIDTHS:
        p = params.replace(**{"clutch.karnopp_band": w0})
        row = {"band_rad_s": w0, "band_eigenvalue_per_s": p.to_native().band_eigenvalue,
               "fastest_spring_rad_s": omega}
        row["ratio"] = row["band_eigenvalue_per_s"] / omega
        for meth in ("erk", "imex", "bdf", "auto"):
            q = p.replace(**{"solver.method": meth})
            best, _, r = timed(lambda q=q: cj.simulate(q, rtol=RTOL, atol=ATOL), repeat)
            row[meth] = {"time_s": best, "steps": r.stats.steps}
        out.append(row)
    return out


# ---- the Python layer: simulate() against the bare core, and the command line's start-up ----
OVERHEAD_TARGET = 1.10  # simulate within 10 % of the bare core (issue 15)
STARTUP_TARGET_S = 0.2  # the command line started in under 0.2 s (issue 15)


def _bare_core(params: cj.ClutchParameters):
    """The ``_core.run`` call ``simulate(params)`` makes, its inputs built once beforehand."""
    s = params.solver
    model, y0 = params.to_native(), params.initial_state()
    t = output_times(s.t_end, s.output_rate_hz)
    args = (s.rtol, s.atol, int(s.max_steps), int(s.max_events), s.max_step, int(s.max_order),
            s.stability_limit_detection, SOLVER_METHODS[s.method])
    return lambda: _core.run(model, y0, t, *args)


def _interleaved(candidate, baseline, rounds: int) -> dict:
    """Per round one call of each (the order alternating, so neither always runs on a cache
    the other warmed): best and median of the per-round ratios candidate / baseline, and of
    the times and of the per-round differences [s]."""
    for _ in range(5):  # warm both (thread workspaces, caches of the Python layer)
        candidate(), baseline()
    cand, base = [], []
    for i in range(rounds):
        first, second = (candidate, baseline) if i % 2 == 0 else (baseline, candidate)
        t0 = time.perf_counter()
        first()
        t1 = time.perf_counter()
        second()
        t2 = time.perf_counter()
        c, b = (t1 - t0, t2 - t1) if i % 2 == 0 else (t2 - t1, t1 - t0)
        cand.append(c)
        base.append(b)
    ratios = [c / b for c, b in zip(cand, base, strict=True)]
    diffs = [c - b for c, b in zip(cand, base, strict=True)]
    # on a loaded machine the smallest per-round ratio is a round whose baseline was slowed;
    # the ratio of the best times is the steadier "best" figure
    return {"rounds": rounds, "ratio_best": min(ratios), "ratio_median": statistics.median(ratios),
            "ratio_of_best_times": min(cand) / min(base),
            "candidate_best_s": min(cand), "candidate_median_s": statistics.median(cand),
            "core_best_s": min(base), "core_median_s": statistics.median(base),
            "overhead_median_s": statistics.median(diffs)}


def python_overhead(params: cj.ClutchParameters, rounds: int) -> list[dict]:
    """simulate() / bare core for the plain call, a keyword override (the default's value,
    so the same run) and the plain call with its judder metrics read."""
    bare = _bare_core(params)
    rtol = params.solver.rtol
    cases = {
        "simulate(p)": lambda: cj.simulate(params),
        "simulate(p, rtol=...)": lambda: cj.simulate(params, rtol=rtol),
        "simulate(p).metrics": lambda: cj.simulate(params).metrics,
    }
    out = [{"case": name, **_interleaved(fn, bare, rounds)} for name, fn in cases.items()]
    # The core checks each row for inf and NaN as it writes it (finite_rows.hpp), where
    # simulate() once made one NumPy pass over the 5,001 x 33 doubles: that pass, timed here,
    # is what the check cost in Python.
    rows = bare()["output"]
    best, median, _ = timed(lambda: bool(np.isfinite(rows).all()), max(rounds // 4, 5))
    core_best = min(r["core_best_s"] for r in out)
    out.append({"case": "rows' finiteness pass", "rounds": max(rounds // 4, 5),
                "candidate_best_s": best, "candidate_median_s": median, "core_best_s": core_best,
                "share_of_core_best": best / core_best})
    return out


STARTUP_COMMANDS = {
    "python3 -c pass": ["-c", "pass"],
    "python3 -c 'import clutchjudder'": ["-c", "import clutchjudder"],
    "python3 -m clutchjudder --version": ["-m", "clutchjudder", "--version"],
    "python3 -m clutchjudder --help": ["-m", "clutchjudder", "--help"],
}


def cli_startup(n: int) -> list[dict]:
    """Wall time of fresh processes, best and median of ``n`` (the commands interleaved).

    Two environments: this one as it is (here PYTHONDONTWRITEBYTECODE=1 and stale
    ``__pycache__`` files make every start compile the package's sources), and a warm bytecode
    cache (PYTHONPYCACHEPREFIX in a temporary folder, written by a first run): what an
    installed package gives. The bare interpreter's own start is the floor of both.
    """
    out = []
    with tempfile.TemporaryDirectory() as cache:
        cached = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
        cached["PYTHONPYCACHEPREFIX"] = cache
        envs = {"as this environment runs it": dict(os.environ), "bytecode cached": cached}
        for env_name, env in envs.items():
            times: dict[str, list[float]] = {k: [] for k in STARTUP_COMMANDS}
            for args in STARTUP_COMMANDS.values():  # warm the cache and the file system
                subprocess.run([sys.executable, *args], env=env, check=True,
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            for _ in range(n):
                for name, args in STARTUP_COMMANDS.items():
                    t0 = time.perf_counter()
                    subprocess.run([sys.executable, *args], env=env, check=True,
                                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
                    times[name].append(time.perf_counter() - t0)
            for name, ts in times.items():
                out.append({"environment": env_name, "command": name, "processes": n,
                            "best_s": min(ts), "median_s": statistics.median(ts)})
    return out


def print_python_layer(overhead: list[dict], startup: list[dict]) -> None:
    print(f"\nthe Python layer (lining B): simulate / bare core, interleaved, "
          f"{overhead[0]['rounds']} rounds (target <= {OVERHEAD_TARGET:.2f})")
    print(f"  {'case':24s} {'ratio best':>10s} {'median':>7s} {'of bests':>8s} {'simulate':>9s} "
          f"{'core':>9s} {'overhead':>9s}")
    for r in overhead:
        if "ratio_median" not in r:
            print(f"  {r['case']} in NumPy (what the check cost in Python; the core checks each "
                  f"row as it writes it): {r['candidate_best_s'] * 1e6:.1f} us, "
                  f"{r['share_of_core_best']:.1%} of the core's best")
            continue
        print(f"  {r['case']:24s} {r['ratio_best']:10.3f} {r['ratio_median']:7.3f} "
              f"{r['ratio_of_best_times']:8.3f} {r['candidate_best_s'] * 1e3:7.3f}ms "
              f"{r['core_best_s'] * 1e3:7.3f}ms {r['overhead_median_s'] * 1e6:7.1f}us")
    print(f"\nstart-up, fresh processes (target < {STARTUP_TARGET_S:g} s for the command line)")
    for r in startup:
        print(f"  {r['environment']:28s} {r['command']:36s} best {r['best_s'] * 1e3:6.1f} ms  "
              f"median {r['median_s'] * 1e3:6.1f} ms")


def machine() -> dict:
    return {"platform": platform.platform(), "processor": platform.processor(),
            "cpus": os.cpu_count(), "python": sys.version.split()[0], "numpy": np.__version__,
            "scipy": scipy.__version__, "clutchjudder": cj.__version__,
            "sundials": _core.SUNDIALS_VERSION, "load_average": os.getloadavg()}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer repeats, linings A and B only")
    ap.add_argument("--overhead", action="store_true",
                    help="only simulate against the bare core and the command line's start-up")
    ap.add_argument("--out", default=str(Path(__file__).parent / "results" / "simulate.json"))
    args = ap.parse_args(argv)
    repeat = 5 if args.quick else 30
    linings = ("A", "B") if args.quick else LININGS
    overhead_rounds, startup_processes = (100, 5) if args.quick else (400, 10)
    if args.overhead:
        overhead = python_overhead(cj.paper_parameters("B"), overhead_rounds)
        startup = cli_startup(startup_processes)
        print_python_layer(overhead, startup)
        return _write(args.out, {"benchmark": "bench_simulate", "machine": machine(),
                                 "python_overhead_B": overhead, "cli_startup": startup})

    rows = []
    print(f"one paper engagement, 0-5 s, rtol {RTOL:g}, atol {ATOL:g}, output 1000 Hz")
    print(f"{'lining':8s} {'native':>9s} {'core':>9s} {'LSODA':>9s} {'BDF':>9s} "
          f"{'LSODA/nat':>10s} {'BDF/nat':>8s} {'steps':>6s} {'etf':>4s} {'us/step':>8s}")
    for lin in linings:
        p = cj.paper_parameters(lin)
        nat = native_case(p, repeat)
        lsoda = scipy_case(p, "LSODA")
        bdf = scipy_case(p, "BDF")
        row = {"lining": lin, "native": nat, "scipy_lsoda": lsoda, "scipy_bdf": bdf,
               "ratio_lsoda": lsoda["time_s"] / nat["simulate_best_s"],
               "ratio_bdf": bdf["time_s"] / nat["simulate_best_s"]}
        rows.append(row)
        print(f"{lin:8s} {nat['simulate_best_s'] * 1e3:7.2f}ms {nat['core_best_s'] * 1e3:7.2f}ms "
              f"{lsoda['time_s'] * 1e3:7.0f}ms {bdf['time_s'] * 1e3:7.0f}ms "
              f"{row['ratio_lsoda']:9.0f}x {row['ratio_bdf']:7.0f}x {nat['steps']:6d} "
              f"{nat['error_test_failures']:4d} {nat['time_per_step_us']:8.2f}")
        dl = abs(nat["lockup_time_s"] - lsoda["lockup_time_s"])
        print(f"{'':8s} lock-up native {nat['lockup_time_s']:.6f} s, LSODA "
              f"{lsoda['lockup_time_s']:.6f} s (|diff| {dl:.1e} s); LSODA nfev {lsoda['nfev']}, "
              f"BDF nfev {bdf['nfev']}")

    p = cj.paper_parameters("B")
    phases = steps_by_phase(p)
    print("\nnative steps by phase (lining B): "
          + ", ".join(f"to {r['until_s']} s: {r['steps']}" for r in phases))
    bounds = bound_experiments(p, max(3, repeat // 5))
    print("\nwhat bounds the step count (lining B):")
    for b in bounds:
        print(f"  {b['case']:36s} {b['steps']:6d} steps {b['error_test_failures']:4d} etf "
              f"{b['time_s'] * 1e3:7.2f} ms  judder {b['judder_frequency_hz']:.2f} Hz")

    crossover = band_width_crossover(p, max(3, repeat // 5))
    print("\nband width (lining B): time [ms] and steps per method; 'auto' takes IMEX in the band "
          "when |lambda| / omega_fast > 10")
    print(f"  {'band':>6s} {'|lam|/w':>8s}" + "".join(f" {m:>15s}" for m in ("erk", "imex", "bdf", "auto")))
    for row in crossover:
        print(f"  {row['band_rad_s']:6.3f} {row['ratio']:8.1f}" + "".join(
            f" {row[m]['time_s'] * 1e3:7.2f} ({row[m]['steps']:5d})" for m in ("erk", "imex", "bdf", "auto")))

    overhead = python_overhead(p, overhead_rounds)
    startup = cli_startup(startup_processes)
    print_python_layer(overhead, startup)

    report = {
        "benchmark": "bench_simulate", "rtol": RTOL, "atol": ATOL, "repeat": repeat,
        "machine": machine(),
        "cases": rows, "steps_by_phase_B": phases, "bound_experiments_B": bounds,
        "band_width_crossover_B": crossover, "python_overhead_B": overhead,
        "cli_startup": startup,
    }
    return _write(args.out, report)


def _write(path: str, report: dict) -> int:
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(report, indent=2))
    print(f"\nwrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
