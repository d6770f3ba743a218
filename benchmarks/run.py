"""Benchmark suite: clutchjudder's native core against what a Python engineer would use.

One paper engagement (lining B, paper-7hz reading, 0-5 s) solved by

- the native core: ``clutchjudder.simulate`` and the bare ``clutchjudder._core.run`` call;
- SciPy ``solve_ivp`` LSODA, BDF and Radau on the package's NumPy reference model
  (``clutchjudder._reference``), with and without its analytic Jacobian, and the same with
  the right-hand side and Jacobian compiled by numba;
- numbalsoda (LSODA, and its DOP853, on a numba cfunc right-hand side);
- scikit-sundae (CVODE from Python: BDF with the numba or the NumPy right-hand side, and
  Adams);
- diffrax (JAX on the CPU: Kvaerno5, Tsit5), when installed.

Work-precision: wall time against the error of the final state and of the lock-up time,
measured against a tight reference solution (the NumPy reference with DOP853 at
rtol = atol = 1e-12), at rtol 1e-4 ... 1e-10 (atol = rtol / 100). Throughput: a batch of
randomised paper engagements on 1 and 2 threads, native against numbalsoda's numba prange
loop. Where the time goes in the native core: its solver counters at the defaults.

The peers integrate straight through the non-smooth points (they have no event-restart
logic); the native core restarts CVODE at every switching point. All of them start at the
cushion contact from the exact free-rotation state (nothing but free rotation happens
before it; the native core also skips that interval) and sample the same 1 kHz grid.

    python3 benchmarks/run.py [--quick] [--out-dir benchmarks/results] [--no-diffrax]

Writes ``run.json`` (machine, versions, install outcomes, every figure), ``run.md`` (the
tables) and ``work_precision.png`` (``run_quick.*`` with ``--quick``) in the output folder.
Not part of the test suite.
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import importlib
import json
import math
import os
import platform
import statistics
import sys
import time
import traceback
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import scipy

HERE = Path(__file__).resolve().parent
if str(HERE) not in sys.path:
    sys.path.insert(0, str(HERE))

import _peers  # noqa: E402
from _peers import Solve, twists  # noqa: E402

import clutchjudder as cj  # noqa: E402
from clutchjudder import _core  # noqa: E402
from clutchjudder._reference import reference_simulate  # noqa: E402

warnings.filterwarnings("ignore", category=RuntimeWarning)  # scipy's num_jac overflow chatter

LINING = "B"
DEFAULT_RTOL = 1e-6
ATOL_FACTOR = 1e-2   # atol = rtol * ATOL_FACTOR, so rtol 1e-6 gives the package's atol 1e-8
TRUTH = dict(method="DOP853", rtol=1e-12, atol=1e-12)
# the targets, compared against what is measured
TARGET_RATIO_VS_NUMBALSODA = 20.0
TARGET_BATCH_PER_S = 2000.0


def log(msg: str = "") -> None:
    print(msg, flush=True)


# ---- environment -------------------------------------------------------------------------
def machine_info() -> dict:
    info = {"platform": platform.platform(), "processor": platform.processor(),
            "machine": platform.machine(), "cpus": os.cpu_count(),
            "python": sys.version.split()[0], "numpy": np.__version__,
            "scipy": scipy.__version__, "clutchjudder": cj.__version__,
            "sundials (native core)": _core.SUNDIALS_VERSION,
            "has_run_batch": hasattr(_core, "run_batch")}
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                info["cpu_model"] = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    info["OPENBLAS_CORETYPE"] = os.environ.get("OPENBLAS_CORETYPE")
    return info


def load_average() -> list[float] | None:
    """1, 5 and 15 min load averages: other work on the machine shows up in the timings."""
    try:
        return [round(x, 2) for x in os.getloadavg()]
    except OSError:
        return None


PEER_MODULES = {"numba": "numba", "numbalsoda": "numbalsoda", "scikit-sundae": "sksundae",
                "jax": "jax", "diffrax": "diffrax", "matplotlib": "matplotlib"}


def peer_status(skip: set[str]) -> dict:
    """{package: {"available", "version" | "error"}}; a failed import is reported as such."""
    from importlib.metadata import PackageNotFoundError, version

    out = {}
    for dist, mod in PEER_MODULES.items():
        if dist in skip:
            out[dist] = {"available": False, "error": "skipped on the command line"}
            continue
        try:
            importlib.import_module(mod)
            try:
                v = version(dist)
            except PackageNotFoundError:
                v = "?"
            out[dist] = {"available": True, "version": v}
        except Exception as e:  # noqa: BLE001 - any failure to import is an install outcome
            out[dist] = {"available": False,
                         "error": f"{type(e).__name__}: {e}".splitlines()[0][:300]}
    return out


class CpuMeter:
    """Share of the machine's CPU time used by OTHER processes between start() and stop()
    (from /proc/stat less this process's own time): other work on the machine shows up in
    the timings, and this says how much there was. None where /proc is not available."""

    def __init__(self):
        self._t0 = self._snap()

    @staticmethod
    def _snap():
        try:
            with open("/proc/stat") as f:
                v = [int(x) for x in f.readline().split()[1:9]]
            with open("/proc/self/stat") as f:
                s = f.read().rsplit(")", 1)[1].split()
            return sum(v) - v[3] - v[4], sum(v), int(s[11]) + int(s[12])
        except (OSError, ValueError, IndexError):
            return None

    def other_share(self) -> float | None:
        t1 = self._snap()
        if self._t0 is None or t1 is None or t1[1] == self._t0[1]:
            return None
        busy, total, own = (b - a for a, b in zip(self._t0, t1, strict=True))
        return round(max(0.0, (busy - own) / total), 3)


# ---- timing ------------------------------------------------------------------------------
def time_call(fn: Callable[[], object], min_total: float, max_repeat: int):
    """(best, median, repeats, last result): repeat until min_total seconds or max_repeat."""
    times, out = [], None
    while True:
        tic = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - tic)
        if len(times) >= max_repeat or sum(times) >= min_total:
            break
    return min(times), statistics.median(times), len(times), out


# ---- methods -----------------------------------------------------------------------------
@dataclass
class Method:
    key: str
    label: str
    family: str
    run: Callable[..., Solve] | None
    needs: tuple[str, ...] = ()
    note: str = ""


def build_methods(status: dict) -> list[Method]:
    nm_ = _peers.native_methods()
    default = cj.paper_parameters(LINING).solver
    dmeth = getattr(default, "method", None)
    notes = {"auto": "native exponential integrator: the linear part exact (matrix "
                     "exponential), the friction torque collocated while slipping under the "
                     "load, exact phases when capped or locked",
             "bdf": "CVODES BDF everywhere, analytic Jacobian",
             "erk": "native fixed-size explicit Verner 8(7) everywhere",
             "imex": "Verner 8(7) while slipping, IMEX ARK5(4) (band coupling implicit) in the band"}
    m = [Method("native", f"clutchjudder.simulate{f' ({dmeth}, default)' if dmeth else ''}",
                "native", _peers.native_simulate_runner(),
                note=(notes.get(dmeth, "C++ CVODE BDF, analytic Jacobian")
                      + "; restarted at every switching root")),
         Method("native_core", "clutchjudder._core.run (bare call)", "native",
                _peers.native_core_runner(),
                note="same solve as simulate, model/grid built outside the timed call")]
    for meth in nm_:
        if meth != dmeth:
            m.append(Method(f"native_{meth}", f"clutchjudder.simulate, method '{meth}'", "native",
                            _peers.native_simulate_runner(meth), note=notes.get(meth, "")))
    for rhs_kind, family in (("numpy", "scipy-numpy"), ("numba", "scipy-numba")):
        for meth in ("LSODA", "BDF", "Radau"):
            for jac in (True, False):
                m.append(Method(
                    f"scipy_{meth.lower()}_{rhs_kind}{'_jac' if jac else ''}",
                    f"SciPy {meth}, {rhs_kind} RHS{', analytic Jac' if jac else ', FD Jac'}",
                    family, _peers.scipy_runner(meth, jac, rhs_kind == "numba"),
                    needs=("numba",) if rhs_kind == "numba" else ()))
    m += [Method("numbalsoda_lsoda", "numbalsoda LSODA (numba cfunc)", "numbalsoda",
                 _peers.numbalsoda_runner("lsoda"), needs=("numba", "numbalsoda"),
                 note="FD Jacobian inside LSODA; lock-up refined by a second call"),
          Method("numbalsoda_dop853", "numbalsoda DOP853 (numba cfunc)", "numbalsoda",
                 _peers.numbalsoda_runner("dop853"), needs=("numba", "numbalsoda"),
                 note="explicit Runge-Kutta 8(5,3)"),
          Method("sksundae_bdf_numba", "scikit-sundae CVODE BDF, numba RHS + Jac", "sksundae",
                 _peers.sksundae_runner(True, True, "BDF"), needs=("numba", "scikit-sundae")),
          Method("sksundae_bdf_numpy", "scikit-sundae CVODE BDF, NumPy RHS + Jac", "sksundae",
                 _peers.sksundae_runner(False, True, "BDF"), needs=("scikit-sundae",)),
          Method("sksundae_adams_numba", "scikit-sundae CVODE Adams, numba RHS + Jac",
                 "sksundae", _peers.sksundae_runner(True, True, "Adams"),
                 needs=("numba", "scikit-sundae"))]
    for solver in ("Kvaerno5", "Tsit5"):
        m.append(Method(f"diffrax_{solver.lower()}", f"diffrax {solver} (JAX CPU)", "diffrax",
                        None, needs=("jax", "diffrax"),
                        note="implicit, autodiff Jacobian" if solver == "Kvaerno5"
                        else "explicit Runge-Kutta 5(4)"))
    for x in m:
        missing = [n for n in x.needs if not status.get(n, {}).get("available")]
        if missing:
            x.note = f"not run: {', '.join(missing)} not available"
            x.run = None if x.family != "diffrax" else x.run
            x.needs = tuple(missing) + ("MISSING",)
    return m


def available(method: Method) -> bool:
    return "MISSING" not in method.needs


# ---- errors against the truth ------------------------------------------------------------
def errors(sol: Solve, truth: dict) -> dict:
    y, yt = sol.y_final, truth["y_final"]
    if not sol.ok or not np.all(np.isfinite(y)):
        return {"err_speed": math.nan, "err_twist": math.nan, "err_lockup_s": math.nan}
    return {"err_speed": float(np.max(np.abs(y[:7] - yt[:7]))),
            "err_twist": float(np.max(np.abs(twists(y) - twists(yt)))),
            "err_lockup_s": float(abs(sol.lockup_time - truth["lockup_time"]))}


def compute_truth(params) -> dict:
    tic = time.perf_counter()
    sol = reference_simulate(params, method=TRUTH["method"], rtol=TRUTH["rtol"],
                             atol=TRUTH["atol"])
    elapsed = time.perf_counter() - tic
    if not sol.success:
        raise RuntimeError(f"the truth solution failed: {sol.message}")
    truth = {"y_final": sol.y[:, -1].copy(), "lockup_time": sol.lockup_time,
             "time_s": elapsed, "nfev": sol.nfev, **TRUTH}
    # cross-check by an independent solver: the native core at rtol = atol = 1e-12
    nat = _peers.native_simulate(params, 1e-12, 1e-12)
    e = errors(nat, truth)
    truth["check_native_1e-12"] = e
    return truth


# ---- work-precision sweep ------------------------------------------------------------------
def sweep(method: Method, run: Callable, params, truth: dict, tolerances: list[float],
          cap_s: float, min_total: float, max_repeat: int) -> list[dict]:
    rows = []
    stop_reason = None
    meter = CpuMeter()
    for rtol in tolerances:
        atol = rtol * ATOL_FACTOR
        row = {"method": method.key, "label": method.label, "family": method.family,
               "rtol": rtol, "atol": atol}
        if stop_reason:
            row.update(skipped=True, reason=stop_reason)
            rows.append(row)
            continue
        try:
            best, median, n, sol = time_call(lambda rtol=rtol, atol=atol: run(params, rtol, atol), min_total,
                                             max_repeat)
        except Exception as e:  # noqa: BLE001 - a failed solve is a result, not a crash
            row.update(skipped=True, reason=f"failed: {type(e).__name__}: {e}"[:300])
            rows.append(row)
            log(f"    rtol {rtol:.0e}: FAILED {type(e).__name__}: {e}")
            continue
        row.update(skipped=False, ok=sol.ok, time_best_s=best, time_median_s=median,
                   repeats=n, lockup_time_s=sol.lockup_time, counters=sol.counters,
                   message=sol.message, **errors(sol, truth))
        rows.append(row)
        log(f"    rtol {rtol:.0e}: {best * 1e3:9.2f} ms (x{n:<2d}) "
            f"lock-up err {row['err_lockup_s']:.1e} s, speed err {row['err_speed']:.1e} rad/s, "
            f"twist err {row['err_twist']:.1e} rad{'' if sol.ok else '  NOT OK: ' + sol.message}")
        if best > cap_s:
            stop_reason = (f"tighter tolerances not run: rtol {rtol:.0e} already took "
                           f"{best:.1f} s (cap {cap_s:g} s)")
    share = meter.other_share()
    for r in rows:
        r["other_cpu_share"] = share
    return rows


def diffrax_runs(methods: list[Method], params, truth, tolerances, cap_s, min_total,
                 max_repeat) -> tuple[list[dict], dict]:
    rows, compile_s = [], {}
    for method in methods:
        if not available(method):
            continue
        solver = method.key.split("_", 1)[1].capitalize()
        solver = {"Kvaerno5": "Kvaerno5", "Tsit5": "Tsit5"}[solver]
        log(f"  {method.label}")
        try:
            import _diffrax_model as dm

            peer = dm.DiffraxPeer(params, solver)
            compile_s[method.key] = dm.compile_time(peer, params)
        except Exception as e:  # noqa: BLE001
            method.note = f"not run: {type(e).__name__}: {e}"[:300]
            log(f"    {method.note}")
            traceback.print_exc()
            continue
        log(f"    JIT compilation and first solve: {compile_s[method.key]:.1f} s")

        def run(p, rtol, atol, peer=peer):
            ok, t_lock, y, steps = peer.run(p, rtol, atol)
            return Solve(ok, t_lock, y, {"steps": steps})

        rows += sweep(method, run, params, truth, tolerances, cap_s, min_total, max_repeat)
    return rows, compile_s


# ---- interleaved head-to-head ---------------------------------------------------------------
HEAD_TO_HEAD = ("native", "native_core", "native_bdf", "native_erk", "native_auto",
                "numbalsoda_lsoda", "numbalsoda_dop853")


def head_to_head(params, methods: list[Method], rounds: int) -> dict:
    """The fast methods at rtol 1e-6, interleaved: every round calls each once, so other work
    on the machine hits them alike. Best and median per method, and time ratios."""
    sel = [m for m in methods if m.key in HEAD_TO_HEAD and available(m) and m.run is not None]
    rtol, atol = DEFAULT_RTOL, DEFAULT_RTOL * ATOL_FACTOR
    times: dict[str, list[float]] = {m.key: [] for m in sel}
    meter = CpuMeter()
    for _ in range(rounds):
        for m in sel:
            tic = time.perf_counter()
            m.run(params, rtol, atol)
            times[m.key].append(time.perf_counter() - tic)
    out = {"rtol": rtol, "atol": atol, "rounds": rounds, "other_cpu_share": meter.other_share(),
           "methods": {k: {"label": next(m.label for m in sel if m.key == k),
                           "best_s": min(v), "median_s": statistics.median(v)}
                       for k, v in times.items()}}
    nat = out["methods"].get("native")
    if nat:
        for v in out["methods"].values():
            v["best_over_native"] = v["best_s"] / nat["best_s"]
            v["median_over_native"] = v["median_s"] / nat["median_s"]
    return out


# ---- equal-accuracy comparison -------------------------------------------------------------
def cheapest_reliable(rows: list[dict], err_key: str, target: float) -> dict | None:
    """The cheapest run of one method whose error, and that of every tighter tolerance the
    method ran, is <= target (errors are not monotone in rtol; a lucky loose run is not
    counted)."""
    done = sorted((r for r in rows if not r.get("skipped")), key=lambda r: -r["rtol"])
    best = None
    for i, r in enumerate(done):
        tail = done[i:]
        if all(np.isfinite(t[err_key]) and t[err_key] <= target for t in tail):
            if best is None or r["time_best_s"] < best["time_best_s"]:
                best = r
    return best


# ---- throughput ----------------------------------------------------------------------------
def make_samples(n: int, seed: int = 20010301) -> list:
    """n paper engagements (lining B) with randomised parameters, uniform in the ranges below."""
    rng = np.random.default_rng(seed)
    base = cj.paper_parameters(LINING)
    c = base.compliances
    d = base.damper
    ranges = {
        "clutch.max_clamp_load": (base.clutch.max_clamp_load, 0.85, 1.15),
        "engine.torque_cap": (base.engine.torque_cap, 0.9, 1.1),
        "initial.flywheel_speed": (base.initial.flywheel_speed, 0.9, 1.1),
        "inertias.vehicle": (base.inertias.vehicle, 0.8, 1.2),
        "compliances.propeller_shaft.stiffness": (c.propeller_shaft.stiffness, 0.8, 1.2),
        "compliances.half_shafts.stiffness": (c.half_shafts.stiffness, 0.8, 1.2),
        "compliances.tyres.stiffness": (c.tyres.stiffness, 0.8, 1.2),
        "damper.stiffness_drive_2": (d.stiffness_drive_2, 0.8, 1.2),
        "damper.stiffness_coast_2": (d.stiffness_coast_2, 0.8, 1.2),
    }
    # the first stage is scaled by one factor for drive and coast (symmetric, as in the
    # paper preset): with different first-stage stiffnesses the native core disagrees with
    # the reference (the stage at the zero-twist break is taken as coast at contact, where
    # the twist starts exactly at 0), which is reported separately
    first = (d.stiffness_drive_1, d.stiffness_coast_1)
    coeffs = np.array(base.lining.coefficients)
    out = []
    for _ in range(n):
        kw = {k: float(v * rng.uniform(lo, hi)) for k, (v, lo, hi) in ranges.items()}
        f1 = rng.uniform(0.8, 1.2)
        kw["damper.stiffness_drive_1"] = float(first[0] * f1)
        kw["damper.stiffness_coast_1"] = float(first[1] * f1)
        scale = rng.uniform(0.95, 1.05, coeffs.size)
        kw["lining"] = cj.FrictionMaterial(name="B randomised",
                                           coefficients=tuple(coeffs * scale),
                                           source="benchmark sample")
        out.append(base.replace(**kw))
    return out, {k: [lo, hi] for k, (v, lo, hi) in ranges.items()} | {
        "damper.stiffness_drive_1 = stiffness_coast_1 (one factor)": [0.8, 1.2],
        "lining coefficients (each)": [0.95, 1.05]}


def _native_one(p):
    r = cj.simulate(p)
    return r.lockup_time, float(r.speed["flywheel"][-1])


def has_run_batch() -> bool:
    if not hasattr(_core, "run_batch"):
        return False
    try:
        importlib.import_module("clutchjudder.batch")
        return True
    except ImportError:
        return False


def native_batch(samples, threads: int, via: str) -> tuple[float, np.ndarray, np.ndarray, str]:
    """(wall time, lock-up times, final flywheel speeds [rad/s], how) of the native batch.

    ``via="run_batch"``: ``clutchjudder.batch.run_batch`` (C++ thread pool, metrics only);
    ``via="threads"``: ``concurrent.futures.ThreadPoolExecutor`` over ``clutchjudder.simulate``
    (full trajectories; the core releases the GIL).
    """
    if via == "run_batch":
        from clutchjudder.batch import run_batch

        tic = time.perf_counter()
        res = run_batch(samples, threads=threads)
        elapsed = time.perf_counter() - tic
        return (elapsed, res.metrics["lockup_time_s"],
                res.metrics["final_speed_rpm"] * (2 * np.pi / 60),
                "clutchjudder.batch.run_batch (C++ thread pool, metrics computed, no trajectories "
                "kept)")
    tic = time.perf_counter()
    with cf.ThreadPoolExecutor(max_workers=threads) as pool:
        res = list(pool.map(_native_one, samples))
    elapsed = time.perf_counter() - tic
    how = "ThreadPoolExecutor over clutchjudder.simulate (GIL released in the core)"
    if not has_run_batch():
        how += "; clutchjudder._core.run_batch does not exist in this build"
    return (elapsed, np.array([r[0] for r in res]), np.array([r[1] for r in res]), how)


def native_throughput(samples, out: dict) -> tuple[np.ndarray, np.ndarray]:
    """Native batch runs into out["runs"]; returns the lock-up times and final flywheel
    speeds of the last one, for the comparison with the peers."""
    n = len(samples)
    plan = ([("run_batch", 1), ("run_batch", 2), ("threads", 2)] if has_run_batch()
            else [("threads", 1), ("threads", 2)])
    lock = final = None
    for via, threads in plan:
        meter = CpuMeter()
        elapsed, l_, f_, how = native_batch(samples, threads, via)
        share = meter.other_share()
        if lock is None or via == "run_batch":
            lock, final = l_, f_
        label = "native run_batch" if via == "run_batch" else "native simulate, thread pool"
        out["runs"].append({"method": label, "family": "native", "via": via,
                            "threads": threads, "time_s": elapsed, "per_s": n / elapsed,
                            "how": how, "locked": int(np.isfinite(l_).sum()),
                            "other_cpu_share": share})
        log(f"  {label}, {threads} thread(s): {n / elapsed:8.1f} engagements/s "
            f"({elapsed:.1f} s for {n}; other processes {fmt(share, '.0%')} of the machine)")
    out["native_how"] = "; ".join(dict.fromkeys(r["how"] for r in out["runs"]
                                                if r["family"] == "native"))
    return lock, final


def throughput(samples, quick: bool) -> dict:
    import _numba_model as nm
    import numba

    n = len(samples)
    out = {"samples": n, "rtol": DEFAULT_RTOL, "atol": DEFAULT_RTOL * ATOL_FACTOR, "runs": []}
    # same start for every sample: contact time (release profile and cushion are not varied)
    starts = [_peers.start_state(p) for p in samples]
    t_eval = starts[0][2]
    if any(s[2].shape != t_eval.shape or not np.allclose(s[2], t_eval) for s in starts):
        raise RuntimeError("the samples' contact times differ; the batch needs one grid")
    Y0 = np.array([s[1] for s in starts])
    P = np.array([nm.pack(p, s[0]) for p, s in zip(samples, starts, strict=True)])
    kernels = _peers.numbalsoda_kernels()
    batches = {"numbalsoda_lsoda": kernels["batch"],
               "numbalsoda_dop853": nm.make_lsoda_batch(kernels["engage_dop853"])}
    rtol, atol = out["rtol"], out["atol"]
    native_lock, native_final = native_throughput(samples, out)
    for key, batch in batches.items():
        tic = time.perf_counter()
        with _peers.CStdoutSilenced():
            batch(Y0[:2], t_eval, P[:2], rtol, atol)
        out[f"{key}_compile_s"] = time.perf_counter() - tic
        for threads in (1, 2):
            numba.set_num_threads(threads)
            with _peers.CStdoutSilenced():
                meter = CpuMeter()
                tic = time.perf_counter()
                yf, tl, ok = batch(Y0, t_eval, P, rtol, atol)
                elapsed = time.perf_counter() - tic
                share = meter.other_share()
            rec = {"method": key, "family": "numbalsoda", "threads": threads,
                   "time_s": elapsed, "per_s": n / elapsed,
                   "failed": int((~ok).sum()), "how": "numba prange over samples",
                   "other_cpu_share": share}
            # same answers? against the native batch on the same samples
            both = np.isfinite(tl) & np.isfinite(native_lock)
            rec["locked_native"] = int(np.isfinite(native_lock).sum())
            rec["locked_peer"] = int(np.isfinite(tl).sum())
            dl = np.abs(tl[both] - native_lock[both])
            dw = np.abs(yf[:, 0] - native_final)
            rec["lockup_diff_vs_native_s"] = {"median": float(np.median(dl)) if dl.size else None,
                                              "max": float(dl.max()) if dl.size else None}
            rec["final_speed_diff_vs_native"] = {"median": float(np.median(dw)),
                                                 "max": float(dw.max())}
            out["runs"].append(rec)
            log(f"  {key}, {threads} thread(s): {n / elapsed:8.1f} engagements/s "
                f"({elapsed:.1f} s; other processes {fmt(share, '.0%')}); vs native: lock-up "
                "|diff| median "
                f"{rec['lockup_diff_vs_native_s']['median']:.1e} s, max final flywheel speed diff "
                f"{rec['final_speed_diff_vs_native']['max']:.1e} rad/s")
        numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
    return out


# ---- where the time goes -------------------------------------------------------------------
def where_time_goes(params, quick: bool) -> dict:
    import bench_simulate as bs

    rtol, atol = DEFAULT_RTOL, DEFAULT_RTOL * ATOL_FACTOR
    r = cj.simulate(params, rtol=rtol, atol=atol)
    core = _peers.native_core_runner()
    core_best, core_med, n, _ = time_call(lambda: core(params, rtol, atol), 0.5 if quick else 2,
                                          50)
    sim_best, sim_med, _, _ = time_call(lambda: cj.simulate(params, rtol=rtol, atol=atol),
                                        0.5 if quick else 2, 50)
    s = r.stats
    kinds: dict[str, int] = {}
    for e in r.events:
        kinds[e.kind] = kinds.get(e.kind, 0) + 1
    out = {"rtol": rtol, "atol": atol, "core_best_s": core_best, "core_median_s": core_med,
           "simulate_best_s": sim_best, "simulate_median_s": sim_med,
           "python_overhead_s": sim_best - core_best,
           "stats": {k: getattr(s, k) for k in s.__dataclass_fields__},
           "events_by_kind": kinds,
           "time_per_step_us": core_best / s.steps * 1e6,
           "time_per_rhs_eval_us": core_best / s.rhs_evals * 1e6 if s.rhs_evals else None,
           "rhs_evals_per_step": s.rhs_evals / s.steps,
           "steps_per_jacobian": s.steps / max(s.jacobian_evals, 1),
           "steps_per_linear_setup": s.steps / max(s.linear_setups, 1),
           "contact_time_s": r.contact_time, "lockup_time_s": r.lockup_time}
    by_method = []
    for meth in _peers.native_methods():
        p = params.replace(**{"solver.method": meth})
        best, _, _, rr = time_call(lambda p=p: cj.simulate(p, rtol=rtol, atol=atol),
                                   0.3 if quick else 1.0, 30)
        st = rr.stats
        by_method.append({"method": meth, "time_best_s": best, "steps": st.steps,
                          "explicit_steps": getattr(st, "explicit_steps", None),
                          "exponential_steps": getattr(st, "exponential_steps", None),
                          "rhs_evals": st.rhs_evals, "jacobian_evals": st.jacobian_evals,
                          "error_test_failures": st.error_test_failures,
                          "time_per_step_us": best / st.steps * 1e6})
    # a variant of the model, not the same engagement: the exact stick-slip friction law
    # (the disc locks to the flywheel) removes the stiff Karnopp band after lock-up
    try:
        p = params.replace(**{"clutch.friction_model": "stick-slip"})
        best, _, _, rr = time_call(lambda p=p: cj.simulate(p, rtol=rtol, atol=atol),
                                   0.3 if quick else 1.0, 30)
        st = rr.stats
        by_method.append({"method": "default, clutch.friction_model = 'stick-slip' (another "
                                    f"model: lock-up moves by {rr.lockup_time - r.lockup_time:+.1e}"
                                    " s)",
                          "time_best_s": best, "steps": st.steps,
                          "explicit_steps": getattr(st, "explicit_steps", None),
                          "exponential_steps": getattr(st, "exponential_steps", None),
                          "rhs_evals": st.rhs_evals, "jacobian_evals": st.jacobian_evals,
                          "error_test_failures": st.error_test_failures,
                          "time_per_step_us": best / st.steps * 1e6})
    except Exception:  # noqa: BLE001 - no such option in this build
        pass
    out["by_method"] = by_method
    out["steps_by_phase"] = bs.steps_by_phase(params)
    out["bound_experiments"] = bs.bound_experiments(params, 3 if quick else 5)
    try:  # the cost of one right-hand side evaluation compiled by numba, for scale
        import _numba_model as nm
        from numba import njit

        @njit
        def loop(y, p, n):
            dy = np.empty(14)
            acc = 0.0
            for i in range(n):
                nm.rhs_into(4.5 + 1e-9 * i, y, p, dy)
                acc += dy[1]
            return acc

        p = nm.pack(params)
        y = _peers.start_state(params)[1]
        loop(y, p, 10)
        tic = time.perf_counter()
        loop(y, p, 10**6)
        out["numba_rhs_eval_ns"] = (time.perf_counter() - tic) / 10**6 * 1e9
    except Exception:  # noqa: BLE001 - numba missing: no scale figure
        out["numba_rhs_eval_ns"] = None
    return out


# ---- report --------------------------------------------------------------------------------
def fmt(x, spec=".1e", none="-"):
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return none
    return format(x, spec)



def counters_text(run: dict) -> str:
    """Steps and right-hand side / Jacobian evaluation counts of one run, for the tables."""
    return ", ".join(f"{k} {v}" for k, v in run["counters"].items() if k in ("steps", "nfev", "njev"))

def markdown(report: dict) -> str:
    L = []
    m = report["machine"]
    L.append(f"# clutchjudder benchmark{' (--quick)' if report['quick'] else ''}\n")
    L.append(f"{m.get('cpu_model', m['processor'])}, {m['cpus']} CPUs, {m['platform']}; "
             f"Python {m['python']}, NumPy {m['numpy']}, SciPy {m['scipy']}, clutchjudder "
             f"{m['clutchjudder']} (SUNDIALS {m['sundials (native core)']}). "
             f"Run {report['started']}, {report['wall_s']:.0f} s; load average (1 min) at "
             f"start / before the batch / end: "
             + " / ".join(fmt(v[0] if v else None, ".2f") for v in report["load_average"].values())
             + ".\n")
    L.append("Engagement: paper preset, lining B, 0-5 s, 1 kHz output; peers start at cushion "
             f"contact ({report['truth']['contact_time_s']:.4f} s) from the exact free-rotation "
             "state and step straight through the kinks; the native core restarts at every "
             f"switching root (its default method: "
             f"{report['native_default_method'] or 'CVODE BDF'}). "
             f"atol = rtol x {ATOL_FACTOR:g}. Truth: NumPy reference, "
             f"{TRUTH['method']} rtol = atol = {TRUTH['rtol']:g} "
             f"({report['truth']['time_s']:.1f} s), lock-up "
             f"{report['truth']['lockup_time']:.9f} s; the native core at 1e-12 differs from it "
             f"by {fmt(report['truth']['check_native_1e-12']['err_speed'])} rad/s and "
             f"{fmt(report['truth']['check_native_1e-12']['err_lockup_s'])} s.\n")
    L.append("## Peers installed\n")
    L.append("| package | outcome |\n|---|---|")
    for k, v in report["peers"].items():
        outcome = f"version {v['version']}" if v["available"] else f"NOT AVAILABLE: {v['error']}"
        L.append(f"| {k} | {outcome} |")
    L.append("")
    # default settings table
    L.append(f"## One engagement at rtol {DEFAULT_RTOL:g} (atol {DEFAULT_RTOL * ATOL_FACTOR:g})\n")
    L.append("| method | best [ms] | median [ms] | time / native | lock-up err [s] | final speed err "
             "[rad/s] | final twist err [rad] | counters | note |")
    L.append("|---|---|---|---|---|---|---|---|---|")
    nat = next((r for r in report["work_precision"] if r["method"] == "native"
                and r["rtol"] == DEFAULT_RTOL and not r.get("skipped")), None)
    for meth in report["methods"]:
        r = next((r for r in report["work_precision"] if r["method"] == meth["key"]
                  and r["rtol"] == DEFAULT_RTOL), None)
        if r is None or r.get("skipped"):
            why = meth["note"] if r is None else r["reason"]
            L.append(f"| {meth['label']} | - | - | - | - | - | - | - | {why} |")
            continue
        ratio = r["time_best_s"] / nat["time_best_s"] if nat else math.nan
        cnt = counters_text(r)
        L.append(f"| {meth['label']} | {r['time_best_s'] * 1e3:.2f} | "
                 f"{r['time_median_s'] * 1e3:.2f} | {ratio:.2f} | {fmt(r['err_lockup_s'])} | "
                 f"{fmt(r['err_speed'])} | {fmt(r['err_twist'])} | {cnt} | {meth['note']} |")
    L.append("")
    h = report["head_to_head"]
    L.append(f"## Head-to-head at rtol {h['rtol']:g}, interleaved ({h['rounds']} rounds; other "
             f"processes used {fmt(h['other_cpu_share'], '.0%')} of the machine)\n")
    L.append("| method | best [ms] | median [ms] | best / native | median / native |")
    L.append("|---|---|---|---|---|")
    for v in h["methods"].values():
        L.append(f"| {v['label']} | {v['best_s'] * 1e3:.2f} | {v['median_s'] * 1e3:.2f} | "
                 f"{fmt(v.get('best_over_native'), '.2f')} | "
                 f"{fmt(v.get('median_over_native'), '.2f')} |")
    L.append("")
    # equal accuracy
    L.append("## At equal accuracy\n")
    L.append("Cheapest run of each method whose error, and that of every tighter tolerance it "
             "ran, is at or below the target: best time [ms] (rtol).\n")
    eq = report["equal_accuracy"]
    heads = [f"{e['quantity']} <= {e['target']:g}" for e in eq]
    L.append("| method | " + " | ".join(heads) + " |")
    L.append("|---|" + "---|" * len(heads))
    for meth in report["methods"]:
        cells = []
        for e in eq:
            hit = e["by_method"].get(meth["key"])
            cells.append("-" if hit is None else f"{hit['time_s'] * 1e3:.2f} ({hit['rtol']:.0e})")
        if any(c != "-" for c in cells):
            L.append(f"| {meth['label']} | " + " | ".join(cells) + " |")
    L.append("| **numbalsoda LSODA time / native time** | " + " | ".join(
        fmt(e.get("ratio_numbalsoda_over_native"), ".2f") for e in eq) + " |")
    L.append("| **fastest peer** | " + " | ".join(
        (f"{e['fastest_peer']}: {fmt(e.get('ratio_fastest_peer_over_native'), '.2f')} x "
         "native time") if e.get("fastest_peer") else "-" for e in eq) + " |")
    L.append("")
    # work-precision full table
    L.append("## Work-precision (all runs)\n")
    L.append("| method | rtol | best [ms] | lock-up err [s] | final speed err [rad/s] | "
             "final twist err [rad] | counters |")
    L.append("|---|---|---|---|---|---|---|")
    for r in report["work_precision"]:
        if r.get("skipped"):
            L.append(f"| {r['label']} | {r['rtol']:.0e} | - | - | - | - | {r['reason']} |")
            continue
        cnt = counters_text(r)
        L.append(f"| {r['label']} | {r['rtol']:.0e} | {r['time_best_s'] * 1e3:.2f} | "
                 f"{fmt(r['err_lockup_s'])} | {fmt(r['err_speed'])} | {fmt(r['err_twist'])} | "
                 f"{cnt}{'' if r['ok'] else ' NOT OK'} |")
    L.append("")
    # validation
    L.append("## Validation of the ports (tightest tolerance each method ran)\n")
    L.append("| method | rtol | lock-up err [s] | final speed err [rad/s] | verdict |")
    L.append("|---|---|---|---|---|")
    for v in report["validation"]:
        L.append(f"| {v['label']} | {v['rtol']:.0e} | {fmt(v['err_lockup_s'])} | "
                 f"{fmt(v['err_speed'])} | {'agrees' if v['agrees'] else 'DISAGREES'} |")
    L.append("")
    # throughput
    tp = report.get("throughput")
    L.append("## Batch throughput\n")
    if tp and "error" not in tp:
        L.append(f"{tp['samples']} paper engagements, randomised parameters (ranges in "
                 f"run.json), rtol {tp['rtol']:g}, atol {tp['atol']:g}. Native: "
                 f"{tp['native_how']}.\n")
        L.append("| method | threads | engagements/s | wall [s] | lock-up vs native, median "
                 "/ max [s] | final flywheel speed vs native, max [rad/s] | other processes' "
                 "CPU |")
        L.append("|---|---|---|---|---|---|---|")
        for r in tp["runs"]:
            if r["family"] == "native":
                L.append(f"| {r['method']} | {r['threads']} | {r['per_s']:.1f} | "
                         f"{r['time_s']:.1f} | - | - | {fmt(r['other_cpu_share'], '.0%')} |")
            else:
                d = r["lockup_diff_vs_native_s"]
                L.append(f"| {r['method']} (prange) | {r['threads']} | {r['per_s']:.1f} | "
                         f"{r['time_s']:.1f} | {fmt(d['median'])} / {fmt(d['max'])} | "
                         f"{fmt(r['final_speed_diff_vs_native']['max'])} | "
                         f"{fmt(r['other_cpu_share'], '.0%')} |")
    else:
        L.append(f"not run: {tp.get('error') if tp else 'skipped'}")
    L.append("")
    # targets
    L.append("## The issue's targets\n")
    L.append("| target | measured | met |\n|---|---|---|")
    for t in report["targets"]:
        L.append(f"| {t['target']} | {t['measured']} | {'yes' if t['met'] else 'no'} |")
    L.append("")
    # where the time goes
    w = report["where_time_goes"]
    s = w["stats"]
    L.append(f"## Where the time goes in the native core (lining B, rtol {w['rtol']:g}, "
             f"atol {w['atol']:g})\n")
    L.append("| quantity | value |\n|---|---|")
    rows = [("core call, best / median [ms]",
             f"{w['core_best_s'] * 1e3:.2f} / {w['core_median_s'] * 1e3:.2f}"),
            ("simulate, best / median [ms]",
             f"{w['simulate_best_s'] * 1e3:.2f} / {w['simulate_median_s'] * 1e3:.2f}"),
            ("Python overhead of simulate [ms]", f"{w['python_overhead_s'] * 1e3:.2f}"),
            ("steps", s["steps"]),
            *([("of which explicit Runge-Kutta steps", s["explicit_steps"])]
              if "explicit_steps" in s else []),
            *([("of which exponential steps", s["exponential_steps"]),
               ("matrix exponentials", s["exponentials"])]
              if "exponential_steps" in s else []),
            ("RHS evaluations", s["rhs_evals"]),
            ("Jacobian evaluations", s["jacobian_evals"]), ("linear setups", s["linear_setups"]),
            ("nonlinear iterations", s["nonlinear_iterations"]),
            ("error-test failures", s["error_test_failures"]),
            ("nonlinear convergence failures", s["nonlinear_convergence_failures"]),
            ("root-function evaluations", s["root_function_evals"]),
            ("restarts", s["restarts"]),
            ("events", ", ".join(f"{k} {v}" for k, v in w["events_by_kind"].items())),
            ("time per step [us]", f"{w['time_per_step_us']:.3f}"),
            ("core time / RHS evaluations [us]", fmt(w["time_per_rhs_eval_us"], ".3f")),
            ("RHS evaluations per step", f"{w['rhs_evals_per_step']:.3f}"),
            ("steps per Jacobian", f"{w['steps_per_jacobian']:.1f}"),
            ("one numba RHS evaluation, for scale [ns]", fmt(w.get("numba_rhs_eval_ns"), ".0f")),
            ("steps by phase", ", ".join(f"to {r['until_s']} s: {r['steps']}"
                                         for r in w["steps_by_phase"]))]
    for k, v in rows:
        L.append(f"| {k} | {v} |")
    L.append("")
    if w.get("by_method"):
        L.append("By native method (solver.method), same engagement and tolerances:\n")
        L.append("| method | best [ms] | steps | explicit steps | exponential steps | "
                 "RHS evals | Jacobians | error-test failures | us/step |")
        L.append("|---|---|---|---|---|---|---|---|---|")
        for b in w["by_method"]:
            L.append(f"| {b['method']} | {b['time_best_s'] * 1e3:.2f} | {b['steps']} | "
                     f"{b['explicit_steps'] if b['explicit_steps'] is not None else '-'} | "
                     f"{fmt(b.get('exponential_steps'), 'd')} | "
                     f"{b['rhs_evals']} | {b['jacobian_evals']} | {b['error_test_failures']} | "
                     f"{b['time_per_step_us']:.2f} |")
        L.append("")
    L.append("What bounds the step count (bench_simulate.bound_experiments, default method):\n")
    L.append("| case | steps | error-test failures | time [ms] | judder [Hz] |")
    L.append("|---|---|---|---|---|")
    for b in w["bound_experiments"]:
        L.append(f"| {b['case']} | {b['steps']} | {b['error_test_failures']} | "
                 f"{b['time_s'] * 1e3:.2f} | {b['judder_frequency_hz']:.2f} |")
    L.append("")
    return "\n".join(L)


STYLE = {"native": "black", "scipy-numpy": "tab:blue", "scipy-numba": "tab:cyan",
         "numbalsoda": "tab:red", "sksundae": "tab:green", "diffrax": "tab:purple"}
MARKERS = {"lsoda": "^", "bdf": "s", "radau": "D", "dop853": "*", "adams": "v",
           "kvaerno5": "P", "tsit5": "X"}


def _style(key: str, family: str) -> tuple[str, str, str]:
    """(color, marker, linestyle): colour by family, marker by integrator, dashed for a
    finite-difference Jacobian (or the bare native call)."""
    if key.startswith("native"):
        return ({"native": "black", "native_core": "black", "native_bdf": "dimgray",
                 "native_erk": "darkgoldenrod", "native_auto": "black"}.get(key, "black"),
                {"native_bdf": "s", "native_erk": "*"}.get(key, "o"),
                "--" if key == "native_core" else "-")
    marker = next((MARKERS[t] for t in key.split("_")[1:] if t in MARKERS), "o")
    dashed = key == "native_core" or (key.startswith("scipy") and not key.endswith("_jac")) \
        or key == "sksundae_bdf_numpy"
    return STYLE.get(family, "gray"), marker, "--" if dashed else "-"


def figure(report: dict, path: Path) -> None:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(15, 6.4), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, 3, width_ratios=[1, 1, 0.8])
    by = {}
    for r in report["work_precision"]:
        if not r.get("skipped") and r["ok"]:
            by.setdefault(r["method"], []).append(r)
    labels = {m["key"]: m["label"] for m in report["methods"]}
    for key, rows in by.items():
        rows = sorted(rows, key=lambda r: -r["rtol"])
        fam = rows[0]["family"]
        color, marker, ls = _style(key, fam)
        lw = 2.4 if key == "native" else (1.8 if key.startswith("native") else 1.2)
        for ax, ek in zip(axes[:2], ("err_speed", "err_lockup_s"), strict=True):
            pts = [(max(r[ek], 1e-16), r["time_best_s"] * 1e3, r) for r in rows
                   if r.get(ek) is not None and math.isfinite(r[ek])]
            xs, ys, rws = [p[0] for p in pts], [p[1] for p in pts], [p[2] for p in pts]
            ax.loglog(xs, ys, marker=marker, color=color, lw=lw, ls=ls,
                      ms=8 if marker == "*" else 5, alpha=1.0 if fam == "native" else 0.8,
                      label=labels.get(key, key) if ax is axes[0] else None)
            if key == "native":
                for r, x, y in zip(rws, xs, ys, strict=True):
                    ax.annotate(f"{r['rtol']:.0e}", (x, y), fontsize=7,
                                textcoords="offset points", xytext=(4, -9))
    axes[0].set_xlabel("max |error| of the 7 speeds at t = 5 s [rad/s]")
    axes[1].set_xlabel("|error| of the lock-up time [s]")
    for ax in axes[:2]:
        ax.set_ylabel("wall time per engagement [ms]")
        ax.grid(True, which="both", alpha=0.3)
        ax.invert_xaxis()
    axes[0].set_title("work-precision: final state")
    axes[1].set_title("work-precision: lock-up time")
    fig.legend(loc="outside lower center", ncol=4, fontsize=7.5)
    tp = report.get("throughput")
    ax = axes[2]
    if tp and "error" not in tp:
        names, vals, cols = [], [], []
        for r in tp["runs"]:
            names.append(f"{r['method'].replace('numbalsoda_', 'numbalsoda ')}\n"
                         f"{r['threads']} thread{'s' if r['threads'] > 1 else ''}")
            vals.append(r["per_s"])
            cols.append(STYLE[r["family"]])
        ax.barh(range(len(vals)), vals, color=cols, alpha=0.8)
        ax.set_yticks(range(len(vals)), names, fontsize=8)
        ax.axvline(TARGET_BATCH_PER_S, color="gray", ls="--", lw=1)
        ax.text(TARGET_BATCH_PER_S, len(vals) - 0.5, " target", color="gray", fontsize=8)
        ax.invert_yaxis()
        ax.set_xlabel("engagements / s")
        ax.set_title(f"batch of {tp['samples']} randomised engagements")
    else:
        ax.set_axis_off()
    fig.suptitle(f"clutchjudder: paper engagement, lining B, 0-5 s; truth {TRUTH['method']} "
                 f"rtol {TRUTH['rtol']:g}; atol = rtol x {ATOL_FACTOR:g}")
    fig.savefig(path, dpi=110)


# ---- main ----------------------------------------------------------------------------------
def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true",
                    help="rtol 1e-4, 1e-6, 1e-8 only, shorter caps, 10^3 batch samples")
    ap.add_argument("--out-dir", default=str(HERE / "results"))
    ap.add_argument("--no-diffrax", action="store_true", help="skip the optional diffrax peer")
    ap.add_argument("--samples", type=int, default=None,
                    help="batch size (default 10^4, 10^3 with --quick)")
    ap.add_argument("--replot", metavar="JSON",
                    help="only rewrite the .md table and the figure from an existing run JSON")
    args = ap.parse_args(argv)
    if args.replot:
        src = Path(args.replot)
        report = json.loads(src.read_text())
        stem = src.with_suffix("")
        stem.with_suffix(".md").write_text(markdown(report))
        figure(report, Path(f"{stem}_work_precision.png"))
        log(f"wrote {stem.with_suffix('.md')}, {stem}_work_precision.png")
        return 0
    quick = args.quick
    started = time.strftime("%Y-%m-%d %H:%M:%S")
    t_start = time.perf_counter()
    tolerances = [1e-4, 1e-6, 1e-8] if quick else [10.0**-k for k in range(4, 11)]
    cap_s = 2.5 if quick else 25.0
    min_total, max_repeat = (0.2, 5) if quick else (1.0, 20)
    n_samples = args.samples or (10**3 if quick else 10**4)

    loads = {"start": load_average()}
    if loads["start"] and loads["start"][0] > 0.5:
        log(f"note: load average {loads['start']} before the run: other work on this machine "
            "will show in the timings")
    skip = {"jax", "diffrax"} if args.no_diffrax else set()
    status = peer_status(skip)
    log("peers: " + ", ".join(f"{k} {v['version'] if v['available'] else 'NOT AVAILABLE'}"
                              for k, v in status.items()))
    for k, v in status.items():
        if not v["available"]:
            log(f"  {k}: {v['error']}")
    methods = build_methods(status)
    params = cj.paper_parameters(LINING)

    log(f"\ntruth: NumPy reference, {TRUTH['method']} rtol {TRUTH['rtol']:g} ...")
    truth = compute_truth(params)
    truth["contact_time_s"] = _peers.start_state(params)[0]
    chk = truth["check_native_1e-12"]
    log(f"  {truth['time_s']:.1f} s, lock-up {truth['lockup_time']:.9f} s; native core at "
        f"1e-12 differs by {chk['err_speed']:.1e} rad/s (speeds), {chk['err_lockup_s']:.1e} s "
        "(lock-up)")

    wp, compile_s = [], {}
    log(f"\nwork-precision (rtol {', '.join(f'{t:.0e}' for t in tolerances)}; atol = rtol x "
        f"{ATOL_FACTOR:g}):")
    for method in methods:
        if method.family == "diffrax":
            continue
        if not available(method):
            log(f"  {method.label}: {method.note}")
            continue
        log(f"  {method.label}")
        try:
            compile_s[method.key] = _peers.warm(method.run, params)
        except Exception as e:  # noqa: BLE001
            method.note = f"not run: {type(e).__name__}: {e}"[:300]
            log(f"    {method.note}")
            traceback.print_exc()
            continue
        wp += sweep(method, method.run, params, truth, tolerances, cap_s, min_total,
                    max_repeat)

    rounds = 20 if quick else 100
    log(f"\nhead-to-head at rtol {DEFAULT_RTOL:g}, interleaved, {rounds} rounds:")
    h2h = head_to_head(params, methods, rounds)
    for v in h2h["methods"].values():
        log(f"  {v['label']:40s} best {v['best_s'] * 1e3:7.2f} ms, median "
            f"{v['median_s'] * 1e3:7.2f} ms  (x native: {fmt(v.get('best_over_native'), '.2f')} "
            f"best, {fmt(v.get('median_over_native'), '.2f')} median)")

    loads["before_throughput"] = load_average()
    log(f"\nthroughput: {n_samples} randomised engagements, rtol {DEFAULT_RTOL:g}")
    samples, ranges = make_samples(n_samples)
    try:
        tp = throughput(samples, quick) if status["numbalsoda"]["available"] else None
        if tp is None:  # native alone
            tp = {"samples": n_samples, "rtol": DEFAULT_RTOL, "atol": DEFAULT_RTOL * ATOL_FACTOR,
                  "runs": []}
            native_throughput(samples, tp)
        tp["ranges"] = ranges
    except Exception as e:  # noqa: BLE001
        traceback.print_exc()
        tp = {"error": f"{type(e).__name__}: {e}"}
    del samples

    log("\nwhere the time goes in the native core ...")
    wtg = where_time_goes(params, quick)
    log(f"  {wtg['stats']['steps']} steps, {wtg['stats']['rhs_evals']} RHS, "
        f"{wtg['stats']['jacobian_evals']} Jacobians, {wtg['stats']['error_test_failures']} "
        f"error-test failures, {wtg['stats']['nonlinear_convergence_failures']} convergence "
        f"failures, {wtg['stats']['root_function_evals']} root evaluations, "
        f"{wtg['stats']['restarts']} restarts; {wtg['time_per_step_us']:.2f} us/step")

    if any(m.family == "diffrax" and available(m) for m in methods):
        log("\ndiffrax (optional):")
        rows, cs = diffrax_runs([m for m in methods if m.family == "diffrax"], params, truth,
                                tolerances, cap_s, min_total, max_repeat)
        wp += rows
        compile_s.update(cs)
    else:
        for m in methods:
            if m.family == "diffrax":
                log(f"  {m.label}: {m.note}")

    # equal accuracy
    targets = [("lock-up err [s]", "err_lockup_s", t) for t in (1e-4, 1e-5, 1e-6, 1e-7, 1e-8)] + \
              [("final speed err [rad/s]", "err_speed", t) for t in (1e-1, 1e-2, 1e-3, 1e-4)]
    equal = []
    for qname, key, target in targets:
        e = {"quantity": qname, "key": key, "target": target, "by_method": {}}
        for meth in methods:
            rows = [r for r in wp if r["method"] == meth.key]
            hit = cheapest_reliable(rows, key, target) if rows else None
            if hit:
                e["by_method"][meth.key] = {"time_s": hit["time_best_s"], "rtol": hit["rtol"]}
        nat = e["by_method"].get("native")
        nbl = e["by_method"].get("numbalsoda_lsoda")
        if nat and nbl:
            e["ratio_numbalsoda_over_native"] = nbl["time_s"] / nat["time_s"]
        peers = {k: v for k, v in e["by_method"].items() if not k.startswith("native")}
        if peers:
            k = min(peers, key=lambda k: peers[k]["time_s"])
            e["fastest_peer"] = next(m.label for m in methods if m.key == k)
            if nat:
                e["ratio_fastest_peer_over_native"] = peers[k]["time_s"] / nat["time_s"]
        equal.append(e)

    # validation of each peer at its tightest tolerance
    validation = []
    for meth in methods:
        rows = [r for r in wp if r["method"] == meth.key and not r.get("skipped") and r["ok"]]
        if not rows:
            continue
        r = min(rows, key=lambda r: r["rtol"])
        # agreement criterion: well inside what rtol <= 1e-6 gives (see run.md's table)
        agrees = bool(r["err_lockup_s"] <= 1e-6 and r["err_speed"] <= 0.1)
        validation.append({"method": meth.key, "label": meth.label, "rtol": r["rtol"],
                           "err_lockup_s": r["err_lockup_s"], "err_speed": r["err_speed"],
                           "err_twist": r["err_twist"], "agrees": agrees})
    log("\nvalidation at each method's tightest tolerance (vs truth):")
    for v in validation:
        log(f"  {v['label']:48s} rtol {v['rtol']:.0e}: lock-up err {v['err_lockup_s']:.1e} s, "
            f"final speed err {v['err_speed']:.1e} rad/s  "
            f"{'agrees' if v['agrees'] else 'DISAGREES'}")

    # targets
    tgt = []
    nat6 = next((r for r in wp if r["method"] == "native" and r["rtol"] == DEFAULT_RTOL), None)
    nbl6 = next((r for r in wp if r["method"] == "numbalsoda_lsoda" and r["rtol"] == DEFAULT_RTOL
                 and not r.get("skipped")), None)
    hm = h2h["methods"]
    if "native" in hm and "numbalsoda_lsoda" in hm:
        r_best = hm["numbalsoda_lsoda"]["best_over_native"]
        r_med = hm["numbalsoda_lsoda"]["median_over_native"]
        tgt.append({"target": f">= {TARGET_RATIO_VS_NUMBALSODA:g}x faster than numbalsoda "
                              f"(same rtol {DEFAULT_RTOL:g}, interleaved head-to-head)",
                    "measured": f"{r_best:.2f}x best, {r_med:.2f}x median (native "
                                f"{hm['native']['best_s'] * 1e3:.2f} ms, numbalsoda "
                                f"{hm['numbalsoda_lsoda']['best_s'] * 1e3:.2f} ms)",
                    "met": r_best >= TARGET_RATIO_VS_NUMBALSODA, "value": r_best})
    elif nat6 and nbl6:
        ratio = nbl6["time_best_s"] / nat6["time_best_s"]
        tgt.append({"target": f">= {TARGET_RATIO_VS_NUMBALSODA:g}x faster than numbalsoda "
                              f"(same rtol {DEFAULT_RTOL:g})",
                    "measured": f"{ratio:.2f}x (native {nat6['time_best_s'] * 1e3:.2f} ms, "
                                f"numbalsoda {nbl6['time_best_s'] * 1e3:.2f} ms)",
                    "met": ratio >= TARGET_RATIO_VS_NUMBALSODA, "value": ratio})
    for e in equal:
        if "ratio_numbalsoda_over_native" in e:
            r = e["ratio_numbalsoda_over_native"]
            tgt.append({"target": f">= {TARGET_RATIO_VS_NUMBALSODA:g}x faster than numbalsoda "
                                  f"at {e['quantity']} <= {e['target']:g}",
                        "measured": f"{r:.2f}x", "met": r >= TARGET_RATIO_VS_NUMBALSODA,
                        "value": r})
    if nat6:
        tgt.append({"target": "about 1 ms per engagement",
                    "measured": f"{nat6['time_best_s'] * 1e3:.2f} ms (simulate, rtol "
                                f"{DEFAULT_RTOL:g})",
                    "met": nat6["time_best_s"] <= 1.2e-3, "value": nat6["time_best_s"]})
    if tp and "error" not in tp:
        nat2 = [r for r in tp["runs"] if r["family"] == "native" and r["threads"] == 2]
        b2 = max(nat2, key=lambda r: r["per_s"]) if nat2 else None
        best2 = b2["per_s"] if b2 else math.nan
        tgt.append({"target": f">= {TARGET_BATCH_PER_S:g} engagements/s on 2 cores",
                    "measured": f"{best2:.0f} /s ({b2['method'] if b2 else '-'})",
                    "met": best2 >= TARGET_BATCH_PER_S, "value": best2})

    loads["end"] = load_average()
    report = {"benchmark": "run", "quick": quick, "started": started, "load_average": loads,
              "wall_s": time.perf_counter() - t_start, "machine": machine_info(),
              "peers": status, "tolerances": tolerances, "atol_factor": ATOL_FACTOR,
              "cap_s": cap_s, "timing": {"min_total_s": min_total, "max_repeat": max_repeat,
                                         "statistic": "best of the repeats (median also)"},
              "truth": truth,
              "methods": [{"key": m.key, "label": m.label, "family": m.family, "note": m.note,
                           "available": available(m)} for m in methods],
              "compile_or_warmup_s": compile_s, "work_precision": wp,
              "head_to_head": h2h,
              "native_default_method": getattr(params.solver, "method", None),
              "equal_accuracy": equal, "validation": validation, "throughput": tp,
              "where_time_goes": wtg, "targets": tgt}
    out = Path(args.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    stem = "run_quick" if quick else "run"
    report["wall_s"] = time.perf_counter() - t_start
    (out / f"{stem}.json").write_text(json.dumps(_clean(report), indent=2, default=_json_default,
                                                       allow_nan=False))
    md = markdown(report)
    (out / f"{stem}.md").write_text(md)
    try:
        figure(report, out / f"{stem}_work_precision.png")
        fig_msg = f", {out / (stem + '_work_precision.png')}"
    except Exception as e:  # noqa: BLE001 - no matplotlib: tables only
        fig_msg = f" (no figure: {type(e).__name__}: {e})"
    log("\n" + md)
    log(f"wrote {out / (stem + '.json')}, {out / (stem + '.md')}{fig_msg}; "
        f"{report['wall_s']:.0f} s in all")
    return 0


def _clean(o):
    """JSON-safe copy: NaN and infinities become null."""
    if isinstance(o, dict):
        return {k: _clean(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_clean(v) for v in o]
    if isinstance(o, np.ndarray):
        return _clean(o.tolist())
    if isinstance(o, (np.floating, np.integer, np.bool_)):
        o = o.item()
    if isinstance(o, float) and not math.isfinite(o):
        return None
    return o


def _json_default(o):
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, np.bool_):
        return bool(o)
    raise TypeError(type(o).__name__)


if __name__ == "__main__":
    raise SystemExit(main())
