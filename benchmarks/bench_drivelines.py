"""Drivelines (issue 12, "Speed"): the paper preset before/after, and the cost of any driveline.

1. **Before/after.** The paper's engagement (``simulate(paper_parameters(l))``, linings A-D,
   and the bare ``_core.run`` call) timed in two interpreters, a baseline build (the code
   before issue 12) and a candidate build, each in a worker process of its own: every round
   starts a fresh pair of workers and alternates them call by call (the parent asks one, then
   the other, for one timed call; the order swaps every call), so that other work on the
   machine hits both alike. Every time is measured inside the worker (``perf_counter`` around
   the call; no process start-up in it). Reported: best times over all rounds, and the median
   (and range) of the per-round ratios candidate / baseline, each round's ratio taken between
   the two workers' best of ``--repeat`` calls.
   In the candidate only, interleaved the same way: ``simulate(preset("paper"))`` (the driveline
   path, which must route to the same fixed-size core) and ``simulate(preset("paper"),
   core="general")`` (the general core on the paper's chain) against
   ``simulate(paper_parameters("A"))`` (and ``preset("paper").to_parameters()`` alone, what the
   driveline path adds), and how far the general core's metrics and speeds are from the fast
   core's (relative), linings A-D.
2. **Cost per engagement** (candidate, default solver) of each preset, of a 12-body
   rear-wheel-drive driveline with a dual-mass flywheel, and of chains of 4, 7, 12, 16 and 24
   bodies (clutch between bodies 0 and 1, linear shafts between the others, modes in
   5-500 Hz), round-robin over the cases; the growth exponent p of cost ~ n^p fitted on the
   chains. Every driveline of this script is "assumed" (see ``twelve_body`` and ``chain``).

    python3 benchmarks/bench_drivelines.py [--quick] \
        [--python-baseline /tmp/oldvenv/bin/python --python-candidate /tmp/newvenv/bin/python] \
        [--rounds R] [--repeat K] [--cost-rounds N] [--json benchmarks/results/drivelines.json]

Both interpreters default to the one running the script (then the before/after compares the
build with itself: a check of the method, ratio ~1). Writes the JSON and a Markdown summary
beside it (same name, ``.md``; docs/hooks.py renders it). Not part of the test suite; speed
is never asserted.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import statistics
import subprocess
import sys
import time
from datetime import date
from pathlib import Path

HERE = Path(__file__).resolve().parent
LININGS = ("A", "B", "C", "D")
CHAIN_SIZES = (4, 7, 12, 16, 24)
PRESET_NAMES = ("paper", "dual-mass-flywheel", "front-wheel-drive", "dual-clutch-launch")
BUCKETS = (16, 32, 64)  # the general core's fixed state sizes (cpp/, issue 12)


# =============================================================================================
# The drivelines (built in the candidate worker, with the candidate's clutchjudder)
# =============================================================================================
def twelve_body():
    """A 12-body rear-wheel-drive driveline with a dual-mass flywheel, every value physical (at
    its own body's speed) and assumed: a typical 1500 kg car, orders of magnitude from the
    paper's Tables 1 and 3 and the presets. No rigid gear: the gear pairs are compliances with
    their ratio (mesh and shaft torsion lumped), so all 12 bodies stay degrees of freedom.

    primary =arc spring= secondary -clutch- disc =damper= hub =input shaft= gearbox_input
    =first gear (3.5)= gearbox_output =prop front= prop_centre =prop rear= pinion =final drive
    (3.9)= differential, two unequal half-shafts to the two wheels, each tyre to the vehicle.
    """
    import math as m

    from clutchjudder.driveline import DrivelineBuilder

    deg = m.pi / 180
    w0 = 1000 * 2 * m.pi / 60
    a = "assumed: "
    b = DrivelineBuilder(
        "rwd-dmf-12", "12 bodies (assumed values): dual-mass flywheel, clutch, damped disc, "
        "first gear, two-piece propeller shaft, final drive, unequal half-shafts, two wheels, "
        "tyres to a 1500 kg vehicle")
    b.body("primary", 1.13, initial_speed=w0,
           source="as the dual-mass-flywheel preset: crankshaft 1.0 (Table 1) + primary 0.13; 1000 rpm")
    b.body("secondary", 0.07, initial_speed=w0, source=a + "as the dual-mass-flywheel preset")
    b.body("disc", 0.004, source=a + "215-240 mm organic disc, 0.003-0.005 kg m^2")
    b.body("hub", 0.0015, source=a + "hub and front of the input shaft")
    b.body("gearbox_input", 0.002, source=a + "input gear cluster (Table 1's gearbox 0.002)")
    b.body("gearbox_output", 0.006, source=a + "output shaft with the first-gear wheel")
    b.body("prop_centre", 0.01, source=a + "propeller-shaft halves' inner ends and centre bearing")
    b.body("pinion", 0.005, source=a + "rear propeller-shaft end, flange and final-drive pinion")
    b.body("differential", 0.045, source="Table 1 (Centea et al. 2001): differential 0.045")
    b.body("left_wheel", 1.0, source="Table 1's 2 kg m^2 for two driven wheels, one each")
    b.body("right_wheel", 1.0, source="Table 1's 2 kg m^2 for two driven wheels, one each")
    b.body("vehicle", 1500 * 0.3**2, source=a + "m r^2, 1500 kg, 0.30 m tyre radius")
    b.compliance("arc_spring", "primary", "secondary",
                 drive=((10 / deg, 40 * deg), (40 / deg, m.inf)),
                 coast=((10 / deg, -30 * deg), (40 / deg, -m.inf)), damping=0.5, hysteresis=10.0,
                 source=a + "as the dual-mass-flywheel preset: 10 then 40 N m/deg, 10 N m friction")
    b.clutch("clutch", "secondary", "disc", torque_cap=200.0,
             source="the paper preset's clutch (lining A, 0.1 m, two faces, Karnopp band, cushion)")
    b.compliance("damper", "disc", "hub", drive=((2 / deg, 3 * deg), (20 / deg, m.inf)),
                 coast=((2 / deg, -2 * deg), (15 / deg, -m.inf)),
                 source="the paper preset's damper (Eq. 5, stages assumed)")
    b.compliance("input_shaft", "hub", "gearbox_input", stiffness=150 / deg,
                 source="Table 3 row 2: 150 N m/deg")
    b.compliance("first_gear", "gearbox_input", "gearbox_output", stiffness=6000.0, ratio=3.5,
                 source=a + "first gear 3.5, mesh and output-shaft torsion 6000 N m/rad at the input")
    b.compliance("prop_front", "gearbox_output", "prop_centre", stiffness=2.0e4,
                 source=a + "each half of a two-piece steel propeller shaft, 2e4 N m/rad")
    b.compliance("prop_rear", "prop_centre", "pinion", stiffness=2.0e4,
                 source=a + "each half of a two-piece steel propeller shaft, 2e4 N m/rad")
    b.compliance("final_drive", "pinion", "differential", stiffness=2.0e4, ratio=3.9,
                 source=a + "final drive 3.9 (Table 1's 3.89), mesh 2e4 N m/rad at the pinion")
    b.compliance("half_left", "differential", "left_wheel", stiffness=1.2e4,
                 source=a + "half-shafts 0.9-1.2e4 N m/rad, unequal lengths")
    b.compliance("half_right", "differential", "right_wheel", stiffness=0.9e4,
                 source=a + "half-shafts 0.9-1.2e4 N m/rad, unequal lengths")
    b.compliance("tyre_left", "left_wheel", "vehicle", stiffness=2.0e4, damping=20.0,
                 source=a + "Table 3 row 5's tyres (700 N m/deg for two) split, light damping")
    b.compliance("tyre_right", "right_wheel", "vehicle", stiffness=2.0e4, damping=20.0,
                 source=a + "Table 3 row 5's tyres (700 N m/deg for two) split, light damping")
    b.outputs("prop_front", vehicle_body="vehicle", speed_body="gearbox_input",
              vehicle_travel_per_radian=0.3)
    return b.build()


CHAIN_INNER_INERTIA = 0.01  # [kg m^2] every body between the clutch and the load
CHAIN_LOWEST_HZ = 6.0       # the lowest mode with the clutch locked; the shafts scale to it


def chain(n: int):
    """``n`` bodies in a line: an engine (1 kg m^2, 1000 rpm) - clutch - n - 2 bodies of
    0.01 kg m^2 - a load of 0.7 kg m^2 (the paper's vehicle referred to the input shaft),
    joined by n - 2 equal linear shafts whose stiffness puts the lowest locked mode at 6 Hz
    (the highest mode then stays below 500 Hz up to 24 bodies). All assumed: a uniform chain,
    so that only the number of bodies changes."""
    import numpy as np

    from clutchjudder.driveline import DrivelineBuilder

    def build(k: float):
        b = DrivelineBuilder(f"chain-{n}", f"{n} bodies in a line: clutch between bodies 0 "
                             "and 1, equal linear shafts between the others (assumed)")
        b.body("b0", 1.0, initial_speed=1000 * 2 * math.pi / 60,
               source="assumed: engine and flywheel (Table 1's crankshaft 1.0), 1000 rpm")
        for i in range(1, n - 1):
            b.body(f"b{i}", CHAIN_INNER_INERTIA, source="assumed: a shaft section")
        b.body(f"b{n - 1}", 0.7, source="assumed: the paper's vehicle at the input shaft (0.667)")
        b.clutch("clutch", "b0", "b1", torque_cap=200.0, source="the paper preset's clutch")
        for i in range(1, n - 1):
            b.compliance(f"s{i}", f"b{i}", f"b{i + 1}", stiffness=k,
                         source="assumed: lowest locked mode at 6 Hz")
        mid = max(1, (n - 1) // 2)
        b.outputs(f"s{mid}", vehicle_body=f"b{n - 1}", speed_body=f"b{n - 2}",
                  vehicle_travel_per_radian=0.015)
        return b.build()

    f = np.asarray(build(1.0).natural_frequencies("locked"))
    f1 = float(f[f > 1e-9].min())
    return build((CHAIN_LOWEST_HZ / f1) ** 2)  # every frequency scales with sqrt(k)


# =============================================================================================
# The worker: one interpreter, timed calls on request (JSON lines on stdin / stdout)
# =============================================================================================
def worker() -> int:
    out = sys.stdout
    sys.stdout = sys.stderr  # nothing but the protocol on the pipe
    import numpy as np

    import clutchjudder as cj
    from clutchjudder import _core
    from clutchjudder.parameters import SOLVER_METHODS
    from clutchjudder.simulate import output_times

    calls: dict[str, object] = {}

    def paper_core(lining: str):
        p = cj.paper_parameters(lining)
        s = p.solver
        model, y0, t = p.to_native(), p.initial_state(), output_times(s.t_end, s.output_rate_hz)
        args = (s.rtol, s.atol, int(s.max_steps), int(s.max_events), s.max_step,
                int(s.max_order), s.stability_limit_detection, SOLVER_METHODS[s.method])
        return lambda: _core.run(model, y0, t, *args)

    def driveline(key: str):
        from clutchjudder.driveline import preset

        if key == "rwd-dmf-12":
            return twelve_body()
        if key.startswith("chain-"):
            return chain(int(key[6:]))
        return preset(key)

    def make(case: str):
        kind, _, arg = case.partition(":")
        if kind == "sim":
            p = cj.paper_parameters(arg)
            return lambda: cj.simulate(p)
        if kind == "core":
            return paper_core(arg)
        if kind == "dl":
            d = driveline(arg)
            return lambda: cj.simulate(d)
        if kind == "gen":
            d = driveline(arg)
            return lambda: cj.simulate(d, core="general")
        if kind == "conv":  # what the driveline path adds: the chain back to ClutchParameters
            d = driveline(arg)
            return d.to_parameters
        raise ValueError(case)

    def get(case: str):
        if case not in calls:
            calls[case] = make(case)
            calls[case]()  # warm-up: per-thread workspace, first-touch of the code
        return calls[case]

    def info() -> dict:
        has_dl = True
        try:
            import clutchjudder.driveline  # noqa: F401
        except ImportError:
            has_dl = False
        return {"python": sys.version.split()[0], "executable": sys.executable,
                "clutchjudder": cj.__version__, "clutchjudder_file": cj.__file__,
                "core_file": _core.__file__, "sundials": getattr(_core, "SUNDIALS_VERSION", None),
                "numpy": np.__version__, "has_driveline": has_dl}

    def describe(key: str) -> dict:
        d = driveline(key)
        r = get(f"dl:{key}")()
        s = r.stats
        red = d.reduce()
        row = {"bodies": len(d.bodies), "reduced_bodies": len(red.bodies),
               "clutches": len(d.clutches), "compliances": len(d.compliances),
               "steps": s.steps, "exponential_steps": s.exponential_steps,
               "explicit_steps": s.explicit_steps, "exponentials": s.exponentials,
               "rhs_evals": s.rhs_evals, "restarts": s.restarts, "events": len(r.events),
               "result": type(r).__name__}
        model = getattr(r, "native_model", None)
        if model is not None and hasattr(model, "n_states"):
            row["states"] = int(model.n_states)
        elif type(r).__name__ == "Result":
            row["states"] = 14  # the paper's fixed-size core
        if "states" in row and row["result"] != "Result":
            row["bucket"] = next((b for b in BUCKETS if row["states"] <= b), None)
        for mode in ("locked", "free"):
            f = np.asarray(d.natural_frequencies(mode))
            f = f[f > 1e-9]
            row[f"modes_{mode}_hz"] = [round(float(x), 3) for x in f]
        m = r.metrics
        row["lockup_time_s"] = float(m["lockup_time_s"])
        row["final_speed_rpm"] = float(m["final_speed_rpm"])
        return row

    def rel_diff(a, b) -> float:
        a, b = float(a), float(b)
        if math.isnan(a) and math.isnan(b):
            return 0.0
        if a == b:
            return 0.0
        return abs(a - b) / max(abs(a), abs(b))

    def compare() -> dict:
        """The general core against the fixed-size one on the paper's chain, linings A-D."""
        from clutchjudder.driveline import Driveline, preset

        rows = []
        same = preset("paper").to_parameters() == cj.paper_parameters("A")
        for lin in LININGS:
            p = cj.paper_parameters(lin)
            fast = cj.simulate(p)
            gen = cj.simulate(Driveline.from_parameters(p), core="general")
            mf, mg = fast.metrics, gen.metrics
            diffs = {k: rel_diff(mf[k], mg[k]) for k in mf
                     if k in mg and isinstance(mf[k], float | int) and not isinstance(mf[k], bool)}
            flags = {k: mf[k] == mg[k] for k in mf if isinstance(mf[k], bool)}
            worst = max(diffs, key=diffs.get)
            vmax = max(float(np.abs(v).max()) for v in fast.speed.values())
            dv = max(float(np.abs(fast.speed[b] - gen.speed[b]).max())
                     for b in fast.speed if b in gen.speed and len(gen.speed[b]) == len(fast.speed[b]))
            rows.append({"lining": lin, "max_rel_metric_diff": diffs[worst], "worst_metric": worst,
                         "metric_rel_diffs": diffs, "flags_equal": all(flags.values()),
                         "max_speed_diff_rel": dv / vmax,
                         "steps_fast": fast.stats.steps, "steps_general": gen.stats.steps,
                         "exponentials_fast": fast.stats.exponentials,
                         "exponentials_general": gen.stats.exponentials})
        # where the general core's steps come from: the output grid (5000 intervals) or not
        d = preset("paper")
        grid = {}
        for hz in (1000.0, 100.0):
            r = cj.simulate(d, core="general", output_rate_hz=hz)
            f = cj.simulate(d, output_rate_hz=hz)
            grid[f"{hz:g}"] = {"steps_general": r.stats.steps, "steps_fast": f.stats.steps}
        return {"preset_paper_is_paper_parameters_A": bool(same), "linings": rows,
                "steps_vs_output_rate_hz": grid}

    print(json.dumps({"ready": info()}), file=out, flush=True)
    for line in sys.stdin:
        req = json.loads(line)
        try:
            op = req["op"]
            if op == "time":
                fn = get(req["case"])
                tic = time.perf_counter()
                fn()
                reply = {"t": time.perf_counter() - tic}
            elif op == "prepare":
                get(req["case"])
                reply = {"ok": True}
            elif op == "describe":
                reply = {"describe": describe(req["key"])}
            elif op == "compare":
                reply = {"compare": compare()}
            elif op == "quit":
                break
            else:
                raise ValueError(f"unknown op {op!r}")
        except Exception as e:  # reported to the parent, which stops with it
            import traceback

            reply = {"error": f"{type(e).__name__}: {e}", "traceback": traceback.format_exc()}
        print(json.dumps(reply), file=out, flush=True)
    return 0


class Worker:
    """A worker process under ``python``; ``call(op, ...)`` sends one request, waits for the reply."""

    def __init__(self, python: str, label: str):
        self.label = label
        env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME")}
        env["PYTHONWARNINGS"] = "ignore"
        self.proc = subprocess.Popen([python, str(Path(__file__).resolve()), "--worker"],
                                     stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
                                     bufsize=1, env=env, cwd=str(Path("/tmp") if Path("/tmp").is_dir()
                                                                 else HERE))
        self.info: dict | None = None

    def ready(self) -> dict:
        line = self.proc.stdout.readline()
        if not line:
            raise RuntimeError(f"{self.label} worker did not start (exit {self.proc.wait()})")
        self.info = json.loads(line)["ready"]
        return self.info

    def call(self, op: str, **kw) -> dict:
        self.proc.stdin.write(json.dumps({"op": op, **kw}) + "\n")
        self.proc.stdin.flush()
        line = self.proc.stdout.readline()
        if not line:
            raise RuntimeError(f"{self.label} worker died (exit {self.proc.wait()})")
        reply = json.loads(line)
        if "error" in reply:
            raise RuntimeError(f"{self.label} worker: {reply['error']}\n{reply['traceback']}")
        return reply

    def time(self, case: str) -> float:
        return self.call("time", case=case)["t"]

    def close(self) -> None:
        try:
            self.proc.stdin.write(json.dumps({"op": "quit"}) + "\n")
            self.proc.stdin.close()
        except (BrokenPipeError, OSError):
            pass
        self.proc.wait(timeout=60)


class CpuShare:
    """Share of the machine's CPU time used by processes other than this one and its workers
    (from /proc/stat; the workers are counted once they have been waited for)."""

    def __init__(self):
        self._t0 = self._snap()

    @staticmethod
    def _snap():
        try:
            with open("/proc/stat") as f:
                v = [int(x) for x in f.readline().split()[1:9]]
            t = os.times()
            own = (t.user + t.system + t.children_user + t.children_system) * os.sysconf("SC_CLK_TCK")
            return sum(v) - v[3] - v[4], sum(v), own
        except (OSError, ValueError, IndexError, AttributeError):
            return None

    def other_share(self) -> float | None:
        t1 = self._snap()
        if self._t0 is None or t1 is None or t1[1] == self._t0[1]:
            return None
        busy, total, own = (b - a for a, b in zip(self._t0, t1, strict=True))
        return round(max(0.0, (busy - own) / total), 3)


# =============================================================================================
# The measurements (parent)
# =============================================================================================
def summarise(base: list[float], cand: list[float], per_round: list[float]) -> dict:
    return {"baseline_best_ms": min(base) * 1e3, "candidate_best_ms": min(cand) * 1e3,
            "ratio_of_bests": min(cand) / min(base),
            "median_round_ratio": statistics.median(per_round),
            "min_round_ratio": min(per_round), "max_round_ratio": max(per_round),
            "round_ratios": [round(r, 4) for r in per_round]}


def before_after(py_base: str, py_cand: str, rounds: int, repeat: int) -> dict:
    """Paper linings A-D: simulate and bare core, baseline vs candidate, call by call."""
    cases = [f"{what}:{lin}" for lin in LININGS for what in ("sim", "core")]
    extra = ["sim:A", "dl:paper", "gen:paper", "conv:paper"]  # candidate only
    best = {c: {"baseline": [], "candidate": []} for c in cases}  # per round: best of repeat
    ext = {c: [] for c in extra}
    infos = {}
    meter = CpuShare()
    tic = time.perf_counter()
    for r in range(rounds):
        ws = {"baseline": Worker(py_base, "baseline"), "candidate": Worker(py_cand, "candidate")}
        try:
            for k, w in ws.items():
                infos[k] = w.ready()
            for w in ws.values():
                for c in cases:
                    w.call("prepare", case=c)
            cand_has_dl = bool(infos["candidate"]["has_driveline"])
            if cand_has_dl:
                for c in extra:
                    ws["candidate"].call("prepare", case=c)
            order = ("baseline", "candidate")
            n = 0
            for c in cases:
                t = {"baseline": [], "candidate": []}
                for _ in range(repeat):
                    for k in order if (n + r) % 2 == 0 else order[::-1]:
                        t[k].append(ws[k].time(c))
                    n += 1
                for k in t:
                    best[c][k].append(min(t[k]))
            if cand_has_dl:
                t = {c: [] for c in extra}
                for i in range(repeat):
                    seq = extra if (i + r) % 2 == 0 else extra[::-1]
                    for c in seq:
                        t[c].append(ws["candidate"].time(c))
                for c in extra:
                    ext[c].append(min(t[c]))
        finally:
            for w in ws.values():
                w.close()
        print(f"  round {r + 1}/{rounds}: " + ", ".join(
            f"{c} {best[c]['candidate'][-1] / best[c]['baseline'][-1]:.3f}" for c in cases
            if c.startswith("sim")), flush=True)
    out = {"rounds": rounds, "repeat": repeat, "wall_s": time.perf_counter() - tic,
           "other_cpu_share": meter.other_share(), "workers": infos, "cases": {}}
    for c in cases:
        b, cnd = best[c]["baseline"], best[c]["candidate"]
        out["cases"][c] = summarise(b, cnd, [y / x for x, y in zip(b, cnd, strict=True)])
    for what in ("sim", "core"):  # all four linings at once: geometric mean per round
        per = [math.exp(statistics.fmean(
            math.log(best[f"{what}:{lin}"]["candidate"][i] / best[f"{what}:{lin}"]["baseline"][i])
            for lin in LININGS)) for i in range(rounds)]
        out[f"{what}_geomean_A_D"] = {"median_round_ratio": statistics.median(per),
                                      "min_round_ratio": min(per), "max_round_ratio": max(per)}
    if ext["sim:A"]:
        ref = ext["sim:A"]
        out["candidate_paths"] = {
            c: {"best_ms": min(ext[c]) * 1e3, "ratio_of_bests": min(ext[c]) / min(ref),
                "median_round_ratio": statistics.median(
                    [y / x for x, y in zip(ref, ext[c], strict=True)])}
            for c in extra}
    return out


def costs(py_cand: str, rounds: int, quick: bool) -> dict:
    """Cost per engagement of every preset, the 12-body driveline and the chains (candidate)."""
    keys = list(PRESET_NAMES) + ["rwd-dmf-12"] + [f"chain-{n}" for n in CHAIN_SIZES]
    w = Worker(py_cand, "candidate")
    meter = CpuShare()
    tic = time.perf_counter()
    try:
        info = w.ready()
        if not info["has_driveline"]:
            raise SystemExit("the candidate has no clutchjudder.driveline: not a build with issue 12")
        desc = {k: w.call("describe", key=k)["describe"] for k in keys}
        cases = [f"dl:{k}" for k in keys] + ["gen:paper"]
        times: dict[str, list[float]] = {c: [] for c in cases}
        for r in range(rounds):
            seq = cases if r % 2 == 0 else cases[::-1]
            for c in seq:
                times[c].append(w.time(c))
        comparison = w.call("compare")["compare"]
    finally:
        w.close()
    rows = {}
    for k in keys:
        t = times[f"dl:{k}"]
        rows[k] = {**desc[k], "best_ms": min(t) * 1e3, "median_ms": statistics.median(t) * 1e3,
                   "us_per_step": min(t) / desc[k]["steps"] * 1e6}
    g = times["gen:paper"]
    rows["paper"]["general_core_best_ms"] = min(g) * 1e3
    rows["paper"]["general_core_median_ms"] = statistics.median(g) * 1e3
    ns = [float(n) for n in CHAIN_SIZES]
    fit = {}
    for what in ("best_ms", "us_per_step"):
        ys = [rows[f"chain-{n}"][what] for n in CHAIN_SIZES]
        fit[what] = loglog_slope(ns, ys)
    return {"rounds": rounds, "wall_s": time.perf_counter() - tic,
            "other_cpu_share": meter.other_share(), "worker": info, "drivelines": rows,
            "chain_sizes": list(CHAIN_SIZES), "growth_exponent": fit,
            "general_vs_fast_paper": comparison}


def loglog_slope(x: list[float], y: list[float]) -> dict:
    """Least-squares p, c of log y = p log x + c, and the largest relative residual."""
    lx, ly = [math.log(v) for v in x], [math.log(v) for v in y]
    mx, my = statistics.fmean(lx), statistics.fmean(ly)
    p = sum((a - mx) * (b - my) for a, b in zip(lx, ly, strict=True)) / sum((a - mx) ** 2 for a in lx)
    c = my - p * mx
    res = max(abs(math.exp(b - (p * a + c)) - 1) for a, b in zip(lx, ly, strict=True))
    return {"p": p, "c": c, "max_rel_residual": res}


# =============================================================================================
# Report
# =============================================================================================
def markdown(rep: dict) -> str:
    L = [f"# bench_drivelines ({rep['date']})", "",
         f"Machine: {rep['machine']['platform']}, {rep['machine']['cpus']} CPUs. "
         f"Baseline `{rep['python_baseline']}`, candidate `{rep['python_candidate']}`.", ""]
    ba = rep.get("before_after")
    if ba:
        L += [f"## Paper preset before/after ({ba['rounds']} rounds, best of {ba['repeat']} per "
              f"round, call-by-call interleaved; other CPU share {ba['other_cpu_share']})", "",
              "| case | baseline best [ms] | candidate best [ms] | ratio of bests | "
              "median round ratio | range |", "|---|---|---|---|---|---|"]
        for c, v in ba["cases"].items():
            L.append(f"| `{c}` | {v['baseline_best_ms']:.3f} | {v['candidate_best_ms']:.3f} | "
                     f"{v['ratio_of_bests']:.3f} | {v['median_round_ratio']:.3f} | "
                     f"{v['min_round_ratio']:.3f}-{v['max_round_ratio']:.3f} |")
        for what in ("sim", "core"):
            g = ba[f"{what}_geomean_A_D"]
            L.append(f"| `{what}` A-D geomean | | | | {g['median_round_ratio']:.3f} | "
                     f"{g['min_round_ratio']:.3f}-{g['max_round_ratio']:.3f} |")
        if "candidate_paths" in ba:
            L += ["", "Candidate paths against `simulate(paper_parameters(\"A\"))`:", "",
                  "| call | best [ms] | ratio of bests | median round ratio |", "|---|---|---|---|"]
            names = {"sim:A": 'simulate(paper_parameters("A"))', "dl:paper": 'simulate(preset("paper"))',
                     "gen:paper": 'simulate(preset("paper"), core="general")',
                     "conv:paper": 'preset("paper").to_parameters() alone'}
            for c, v in ba["candidate_paths"].items():
                L.append(f"| `{names[c]}` | {v['best_ms']:.3f} | {v['ratio_of_bests']:.3f} | "
                         f"{v['median_round_ratio']:.3f} |")
        L.append("")
    co = rep["costs"]
    L += [f"## Cost per engagement (candidate, default solver, best of {co['rounds']} "
          f"round-robin rounds; other CPU share {co['other_cpu_share']})", "",
          "| driveline | bodies (reduced) | states | core | ms | median ms | steps | exp. steps | "
          "exponentials | us/step | modes locked [Hz] |", "|---|---|---|---|---|---|---|---|---|---|---|"]
    for k, v in co["drivelines"].items():
        core = "paper (fixed)" if v["result"] == "Result" else f"general ({v.get('bucket')})"
        ml = v["modes_locked_hz"]
        bodies = str(v["bodies"])
        if v["reduced_bodies"] != v["bodies"]:
            bodies += f" ({v['reduced_bodies']})"
        L.append(f"| {k} | {bodies} | {v.get('states', '')} | {core} | {v['best_ms']:.2f} | "
                 f"{v['median_ms']:.2f} | {v['steps']} | {v['exponential_steps']} | "
                 f"{v['exponentials']} | {v['us_per_step']:.2f} | "
                 f"{ml[0]:.1f}-{ml[-1]:.1f} |")
    p = co["drivelines"]["paper"]
    L += ["", f"The paper preset on the general core: {p['general_core_best_ms']:.2f} ms "
          f"({p['general_core_best_ms'] / p['best_ms']:.1f}x the fixed-size core).", ""]
    gf = co["growth_exponent"]
    L += [f"Growth on the chains ({', '.join(map(str, co['chain_sizes']))} bodies): cost ~ n^p with "
          f"p = {gf['best_ms']['p']:.2f} (max residual {gf['best_ms']['max_rel_residual']:.0%}); "
          f"per step p = {gf['us_per_step']['p']:.2f}.", ""]
    cmp_ = co["general_vs_fast_paper"]
    L += ["## General core against the fixed-size core (paper's chain)", "",
          "| lining | max rel. metric diff | worst metric | max speed diff / max speed | "
          "steps fast / general |", "|---|---|---|---|---|"]
    for v in cmp_["linings"]:
        L.append(f"| {v['lining']} | {v['max_rel_metric_diff']:.1e} | {v['worst_metric']} | "
                 f"{v['max_speed_diff_rel']:.1e} | {v['steps_fast']} / {v['steps_general']} |")
    g = cmp_["steps_vs_output_rate_hz"]
    L += ["", "Steps (lining A) against the output rate: " + "; ".join(
        f"{hz} Hz: fast {v['steps_fast']}, general {v['steps_general']}" for hz, v in g.items())
        + f". `preset(\"paper\").to_parameters() == paper_parameters(\"A\")`: "
        f"{cmp_['preset_paper_is_paper_parameters_A']}."]
    return "\n".join(L) + "\n"


def print_report(rep: dict) -> None:
    print()
    print(markdown(rep))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--python-baseline", default=sys.executable,
                    help="interpreter with the baseline build (default: this one)")
    ap.add_argument("--python-candidate", default=sys.executable,
                    help="interpreter with the candidate build (default: this one)")
    ap.add_argument("--quick", action="store_true",
                    help="6 rounds, 3 calls each, 4 cost rounds: well under a minute")
    ap.add_argument("--rounds", type=int, help="before/after rounds (default 30, 6 with --quick)")
    ap.add_argument("--repeat", type=int, help="calls per case per round (default 5, 3 with --quick)")
    ap.add_argument("--cost-rounds", type=int, help="rounds of the cost table (default 20, 4 with --quick)")
    ap.add_argument("--no-before-after", action="store_true", help="only the cost table")
    ap.add_argument("--json", help="output JSON (default benchmarks/results/drivelines.json, "
                    "drivelines_quick.json with --quick); a .md summary is written beside it")
    args = ap.parse_args(argv)
    if args.worker:
        return worker()
    rounds = args.rounds or (6 if args.quick else 30)
    repeat = args.repeat or (3 if args.quick else 5)
    cost_rounds = args.cost_rounds or (4 if args.quick else 20)
    out = Path(args.json or HERE / "results" / ("drivelines_quick.json" if args.quick
                                                 else "drivelines.json"))
    rep = {"benchmark": "bench_drivelines", "date": date.today().isoformat(),
           "command": " ".join([Path(sys.executable).name, *sys.argv]),
           "python_baseline": args.python_baseline, "python_candidate": args.python_candidate,
           "machine": {"platform": platform.platform(), "processor": platform.processor(),
                       "cpus": os.cpu_count(), "python": sys.version.split()[0],
                       "loadavg_start": os.getloadavg() if hasattr(os, "getloadavg") else None}}
    tic = time.perf_counter()
    if not args.no_before_after:
        print(f"paper preset before/after: {rounds} rounds, best of {repeat}, linings "
              f"{', '.join(LININGS)}", flush=True)
        rep["before_after"] = before_after(args.python_baseline, args.python_candidate, rounds, repeat)
    print(f"cost per engagement: {cost_rounds} rounds", flush=True)
    rep["costs"] = costs(args.python_candidate, cost_rounds, args.quick)
    rep["wall_s"] = time.perf_counter() - tic
    rep["machine"]["loadavg_end"] = os.getloadavg() if hasattr(os, "getloadavg") else None
    print_report(rep)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(rep, indent=2))
    out.with_suffix(".md").write_text(markdown(rep))
    print(f"wrote {out} and {out.with_suffix('.md')} ({rep['wall_s']:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
