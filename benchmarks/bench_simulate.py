"""Time one paper engagement (0-5 s, rtol 1e-6) natively against the SciPy reference.

For every lining: the native core through ``clutchjudder.simulate`` (and the bare native call,
to show the Python overhead), SciPy ``solve_ivp`` LSODA and BDF on the NumPy reference model
with its analytic Jacobian, all at the same tolerances, in one run. Prints ratios and the
native solver statistics, then measures what bounds the native step count. Writes JSON.

    python3 benchmarks/bench_simulate.py [--quick] [--out benchmarks/results/simulate.json]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import scipy

import clutchjudder as cj
from clutchjudder import _core
from clutchjudder._reference import reference_simulate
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


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer repeats, linings A and B only")
    ap.add_argument("--out", default=str(Path(__file__).parent / "results" / "simulate.json"))
    args = ap.parse_args(argv)
    repeat = 5 if args.quick else 30
    linings = ("A", "B") if args.quick else LININGS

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

    report = {
        "benchmark": "bench_simulate", "rtol": RTOL, "atol": ATOL, "repeat": repeat,
        "machine": {"platform": platform.platform(), "processor": platform.processor(),
                    "cpus": os.cpu_count(), "python": sys.version.split()[0],
                    "numpy": np.__version__, "scipy": scipy.__version__,
                    "clutchjudder": cj.__version__, "sundials": _core.SUNDIALS_VERSION},
        "cases": rows, "steps_by_phase_B": phases, "bound_experiments_B": bounds,
        "band_width_crossover_B": crossover,
    }
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(report, indent=2))
    print(f"\nwrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
