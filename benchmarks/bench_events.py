"""Switching events of the default solver against a tight-tolerance reference, sample by sample.

The samples are ``benchmarks/run.py``'s randomised paper engagements (``make_samples``:
lining B, 0-5 s, nine parameters and the lining's coefficients drawn at random). Each is
solved by

- the candidate: ``clutchjudder.simulate(p)`` with the sample's own solver settings (the
  exponential integrator, ``solver.method = "auto"``, rtol 1e-6), at the default 1 kHz output
  and at 250 Hz output (coarser output once made the integrator look for switches less
  often, and it lost short re-slips);
- the reference: the same sample with explicit Verner 8(7), ``solver.method = "erk"``,
  rtol 1e-10, atol 1e-12, at 1 kHz output.

Per sample and candidate: whether the event kinds agree (all events, and the clutch's, i.e.
without "damper_stage"); the "slip" events after lock-up; the re-slips (``metrics["reslips"]``)
and every slip interval after the first lock-up of any length, from the events (a "slip"
opens one, the next "lock_up" or t_end closes it); the largest event-time difference where
the kinds agree (events paired by ``difflib.SequenceMatcher`` on the kind sequences, so an
extra or missing event does not shift the pairing of the rest); the lock-up time difference;
the largest final speed difference (7 speeds at t_end); failures.

A lost re-slip is a slip interval of the reference that no slip interval of the candidate
overlaps in time (closed intervals, no slack); a spurious one, the other way round. The
stays in one damper stage (Eq. 5; between two "damper_stage" events) are matched the same
way, stage by stage. A sample disagrees when its clutch events differ, a re-slip or damper
stay is lost or spurious, the re-slip counts differ, one run fails, or the lock-up or final
speeds miss the engineering-accuracy targets (1e-4 s, 0.1 rad/s). Each disagreeing sample is
solved again by two more references (Verner at rtol 1e-12, atol 1e-14; BDF at rtol 1e-11,
atol 1e-13) to tell a wrong candidate from an event the first reference itself does not
resolve, and once more by the reference at 100 kHz output for how far past the switch each
lost or spurious excursion goes (a graze is one the solvers' errors can decide).

    python3 benchmarks/bench_events.py [--samples 10000] [--seed 20010301] [--processes 2]
                                       [--out benchmarks/results/events.json]

A benchmark, never a test: it asserts nothing; it prints the figures and writes JSON (the
machine, versions and load averages with them).
"""

from __future__ import annotations

import argparse
import difflib
import json
import math
import multiprocessing as mp
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
if str(HERE) not in sys.path:
    sys.path.insert(0, str(HERE))

from run import _clean, load_average, machine_info, make_samples  # noqa: E402

import clutchjudder as cj  # noqa: E402
from clutchjudder.metrics import RESLIP_MIN_DURATION_S  # noqa: E402
from clutchjudder.topology import BODIES  # noqa: E402

DEFAULT_SEED = 20010301  # make_samples' own default
#: The candidates: overrides of the sample's own solver settings.
CANDIDATES = {"auto_1000hz": {}, "auto_250hz": {"solver.output_rate_hz": 250.0}}
#: The reference, and the two that arbitrate a disagreement.
REFERENCE = {"solver.method": "erk", "solver.rtol": 1e-10, "solver.atol": 1e-12}
ARBITERS = {"erk_1e-12": {"solver.method": "erk", "solver.rtol": 1e-12, "solver.atol": 1e-14},
            "bdf_1e-11": {"solver.method": "bdf", "solver.rtol": 1e-11, "solver.atol": 1e-13}}
#: The issue's engineering-accuracy targets: lock-up time [s], final speeds [rad/s].
TARGET_LOCKUP_S = 1e-4
TARGET_SPEED_RAD_S = 0.1
#: Output rate of the reference's second run on a disagreeing sample [Hz]: 10 rows in a
#: 0.1 ms excursion, to say how far past the switch the reference goes in it.
DENSE_HZ = 100_000.0

_SAMPLES: list = []  # set in the parent before the pool forks: the workers index it


# ---- one run -------------------------------------------------------------------------------
def solve(p, overrides: dict) -> dict:
    """Events, re-slips, lock-up and final speeds of one run, or its failure."""
    try:
        r = cj.simulate(p.replace(**overrides) if overrides else p)
    except Exception as e:  # noqa: BLE001 - a failed run is a result, not a crash
        return {"failed": f"{type(e).__name__}: {e}"[:300], "flag": getattr(e, "flag", None)}
    lock = r.lockup_time
    events = [(float(e.t), e.kind) for e in r.events]
    return {"failed": None, "events": events, "lockup": lock,
            "reslips": int(r.metrics["reslips"]),
            "slips_after_lockup": sum(k == "slip" and t > lock for t, k in events),
            "intervals": slip_intervals(events, lock, float(r.t[-1])),
            "stages": stage_intervals(r.events, float(r.t[-1])),
            "final_speeds": [float(r.speed[b][-1]) for b in BODIES]}


def slip_intervals(events: list[tuple[float, str]], lock: float,
                   t_end: float) -> list[tuple[float, float]]:
    """(start, end) [s] of every excursion out of the band after the first lock-up."""
    out, start = [], None
    if math.isnan(lock):
        return out
    for t, kind in events:
        if t <= lock:
            continue
        if kind == "slip" and start is None:
            start = t
        elif kind == "lock_up" and start is not None:
            out.append((start, t))
            start = None
    if start is not None:
        out.append((start, t_end))
    return out


def stage_intervals(events, t_end: float) -> list[tuple[int, float, float]]:
    """(stage, start, end) of every stay in one damper stage, from its "damper_stage" events
    (0 coast second stage, 1 first stage, 2 drive second stage; the stay before the first
    event is not known from the events and is left out)."""
    ev = [(float(e.t), int(e.value)) for e in events if e.kind == "damper_stage"]
    return [(v, t, ev[k + 1][0] if k + 1 < len(ev) else t_end) for k, (t, v) in enumerate(ev)]


def unmatched(a: list[tuple[float, float]], b: list[tuple[float, float]]) -> list:
    """The intervals of a that no interval of b overlaps (closed intervals)."""
    return [x for x in a if not any(x[0] <= y[1] and y[0] <= x[1] for y in b)]


def unmatched_stages(a: list[tuple[int, float, float]], b: list[tuple[int, float, float]]) -> list:
    """The stays of a that no stay of b in the same stage overlaps (closed intervals)."""
    return [x for x in a if not any(x[0] == y[0] and x[1] <= y[2] and y[1] <= x[2] for y in b)]


def max_paired_dt(ev_a: list[tuple[float, str]], ev_b: list[tuple[float, str]]) -> float:
    """Largest |t_a - t_b| [s] over the events paired by kind (longest matching blocks)."""
    ka, kb = [k for _, k in ev_a], [k for _, k in ev_b]
    sm = difflib.SequenceMatcher(a=ka, b=kb, autojunk=False)
    dt = [abs(ev_a[blk.a + j][0] - ev_b[blk.b + j][0])
          for blk in sm.get_matching_blocks() for j in range(blk.size)]
    return max(dt) if dt else math.nan


def clutch(events: list[tuple[float, str]]) -> list[tuple[float, str]]:
    return [e for e in events if e[1] != "damper_stage"]


# ---- one candidate against the reference -------------------------------------------------------
def compare(c: dict, ref: dict) -> dict:
    """The candidate's figures against the reference (both ran)."""
    kinds_c, kinds_r = [k for _, k in c["events"]], [k for _, k in ref["events"]]
    cc, cr = clutch(c["events"]), clutch(ref["events"])
    lost = [{"start": a, "end": b} for a, b in unmatched(ref["intervals"], c["intervals"])]
    spurious = [{"start": a, "end": b} for a, b in unmatched(c["intervals"], ref["intervals"])]
    lost_st = [{"stage": k, "start": a, "end": b}
               for k, a, b in unmatched_stages(ref["stages"], c["stages"])]
    spurious_st = [{"stage": k, "start": a, "end": b}
                   for k, a, b in unmatched_stages(c["stages"], ref["stages"])]
    lock_c, lock_r = c["lockup"], ref["lockup"]
    if math.isnan(lock_c) and math.isnan(lock_r):
        lock_dt = 0.0
    elif math.isnan(lock_c) or math.isnan(lock_r):
        lock_dt = math.inf  # one locks, the other does not
    else:
        lock_dt = lock_c - lock_r
    out = {"kinds_equal": kinds_c == kinds_r,
           "clutch_kinds_equal": [k for _, k in cc] == [k for _, k in cr],
           "slips_after_lockup": c["slips_after_lockup"], "reslips": c["reslips"],
           "n_intervals": len(c["intervals"]),
           "max_event_dt": max_paired_dt(c["events"], ref["events"]),
           "max_clutch_event_dt": max_paired_dt(cc, cr),
           "lockup_dt": lock_dt,
           "final_speed_err": float(np.max(np.abs(np.subtract(c["final_speeds"],
                                                              ref["final_speeds"])))),
           "lost": lost, "spurious": spurious,
           "lost_stages": lost_st, "spurious_stages": spurious_st}
    out["disagrees"] = bool(
        not out["clutch_kinds_equal"] or lost or spurious or lost_st or spurious_st
        or c["reslips"] != ref["reslips"]
        or not abs(lock_dt) <= TARGET_LOCKUP_S or not out["final_speed_err"] <= TARGET_SPEED_RAD_S)
    return out


def agrees_with(x: dict, y: dict) -> bool:
    """Same clutch event kinds, the same slip intervals and damper stays (each overlapping
    the other's)."""
    if x["failed"] or y["failed"]:
        return False
    return ([k for _, k in clutch(x["events"])] == [k for _, k in clutch(y["events"])]
            and not unmatched(x["intervals"], y["intervals"])
            and not unmatched(y["intervals"], x["intervals"])
            and not unmatched_stages(x["stages"], y["stages"])
            and not unmatched_stages(y["stages"], x["stages"]))


def depths(p, rec: dict) -> None:
    """Add to each lost or spurious excursion how far past its switch the reference goes in
    it (on DENSE_HZ rows): the largest |omega| - omega0 [rad/s] in a slip interval, the largest
    twist past the break angle into the stage [rad] in a damper stay; negative if the
    reference stays on the other side; NaN with no row in the interval. A depth far above
    the candidate's own error there says the candidate lost a resolved event, not a graze."""
    try:
        r = cj.simulate(p.replace(**{**REFERENCE, "solver.output_rate_hz": DENSE_HZ}))
    except Exception:  # noqa: BLE001 - the depths are left out
        return
    t, w, th = r.t, np.abs(r.slip_speed) - p.clutch.karnopp_band, r.twist["damper"]
    tp, tn = p.damper.break_angle_drive, p.damper.break_angle_coast
    into = {0: tn - th, 1: np.minimum(th - tn, tp - th), 2: th - tp}

    def rows(x: dict) -> slice:  # the rows in [start, end]
        return slice(int(np.searchsorted(t, x["start"], "left")),
                     int(np.searchsorted(t, x["end"], "right")))

    for name in CANDIDATES:
        for x in rec.get(name, {}).get("lost", []) + rec.get(name, {}).get("spurious", []):
            m = rows(x)
            x["ref_peak_excess_rad_s"] = float(w[m].max()) if m.stop > m.start else math.nan
        for x in (rec.get(name, {}).get("lost_stages", [])
                  + rec.get(name, {}).get("spurious_stages", [])):
            m = rows(x)
            x["ref_peak_into_stage_rad"] = (float(into[x["stage"]][m].max())
                                            if m.stop > m.start else math.nan)


def one_sample(i: int) -> dict:
    """Everything recorded for sample i (the pool's task)."""
    p = _SAMPLES[i]
    ref = solve(p, REFERENCE)
    runs = {name: solve(p, kw) for name, kw in CANDIDATES.items()}
    rec: dict = {"i": i, "failures": {name: {"error": r["failed"], "flag": r["flag"]}
                                      for name, r in {"reference": ref, **runs}.items()
                                      if r["failed"]}}
    if not ref["failed"]:
        rec["reference"] = {"lockup": ref["lockup"], "reslips": ref["reslips"],
                            "slips_after_lockup": ref["slips_after_lockup"],
                            "intervals": ref["intervals"]}
    disagree = bool(rec["failures"])
    for name, r in runs.items():
        if not r["failed"] and not ref["failed"]:
            rec[name] = compare(r, ref)
            disagree = disagree or rec[name]["disagrees"]
    rec["disagrees"] = disagree
    if disagree:  # the event times, what two more references say, how deep the excursions go
        depths(p, rec)
        rec["events"] = {name: r.get("events") for name, r in {"reference": ref, **runs}.items()}
        arb = {name: solve(p, kw) for name, kw in ARBITERS.items()}
        rec["arbiters"] = {
            name: {"failed": a["failed"],
                   "events": clutch(a["events"]) if not a["failed"] else None,
                   "intervals": a.get("intervals"), "stages": a.get("stages"),
                   "reslips": a.get("reslips"),
                   "lockup": a.get("lockup"),
                   "agrees_with": [n for n, r in {"reference": ref, **runs}.items()
                                   if agrees_with(a, r)]}
            for name, a in arb.items()}
    return rec


# ---- summary -------------------------------------------------------------------------------------
def summarise(recs: list[dict]) -> dict:
    out: dict = {"samples": len(recs),
                 "reference_failures": [r["i"] for r in recs if "reference" in r["failures"]],
                 "reference_slip_intervals": sum(len(r["reference"]["intervals"])
                                                 for r in recs if "reference" in r),
                 "reference_samples_with_reslips": sum(r["reference"]["reslips"] > 0
                                                       for r in recs if "reference" in r),
                 "disagreeing_samples": [r["i"] for r in recs if r["disagrees"]]}
    ref_reslips = {r["i"]: r["reference"]["reslips"] for r in recs if "reference" in r}
    for name in CANDIDATES:
        rows = [(r["i"], r[name]) for r in recs if name in r]
        out[name] = {
            "compared": len(rows),
            "failures": [r["i"] for r in recs if name in r["failures"]],
            "event_sequences_differ": [i for i, c in rows if not c["kinds_equal"]],
            "clutch_event_sequences_differ": [i for i, c in rows if not c["clutch_kinds_equal"]],
            "reslip_counts_differ": [i for i, c in rows if c["reslips"] != ref_reslips[i]],
            "slips_after_lockup": sum(c["slips_after_lockup"] for _, c in rows),
            "slip_intervals": sum(c["n_intervals"] for _, c in rows),
            "worst_lockup_err_s": worst((abs(c["lockup_dt"]), i) for i, c in rows),
            "lockup_over_target": sum(not abs(c["lockup_dt"]) <= TARGET_LOCKUP_S
                                      for _, c in rows),
            "worst_final_speed_err_rad_s": worst((c["final_speed_err"], i) for i, c in rows),
            "final_speed_over_target": sum(not c["final_speed_err"] <= TARGET_SPEED_RAD_S
                                           for _, c in rows),
            "worst_event_dt_s_kinds_equal": worst((c["max_event_dt"], i) for i, c in rows
                                                  if c["kinds_equal"]),
            "disagreeing_samples": [i for i, c in rows if c["disagrees"]]}
        for key in ("lost", "spurious", "lost_stages", "spurious_stages"):
            xs = [{"i": i, **x, "duration_s": x["end"] - x["start"]}
                  for i, c in rows for x in c[key]]
            out[name][key] = xs
            out[name][f"n_{key}"] = len(xs)
            out[name][f"n_{key}_at_least_min_duration"] = sum(
                x["duration_s"] >= RESLIP_MIN_DURATION_S for x in xs)
            out[name][f"{key}_longest_s"] = max((x["duration_s"] for x in xs), default=None)
    return out


def worst(pairs) -> dict:
    """{"value", "sample"} of the largest finite value of (value, sample) pairs."""
    v = max(((x, i) for x, i in pairs if math.isfinite(x)), default=(math.nan, None))
    return {"value": v[0], "sample": v[1]}


def progress(recs: list[dict], t0: float) -> str:
    s = summarise(recs)
    parts = [f"{len(recs)} samples, {time.perf_counter() - t0:.0f} s:",
             f"{len(s['disagreeing_samples'])} disagree"]
    for name in CANDIDATES:
        c = s[name]
        parts.append(f"| {name}: re-slips lost {c['n_lost']}, spurious {c['n_spurious']}; "
                     f"damper stays lost {c['n_lost_stages']}, spurious "
                     f"{c['n_spurious_stages']}; lock-up {c['worst_lockup_err_s']['value']:.1e} s, "
                     f"speed {c['worst_final_speed_err_rad_s']['value']:.1e} rad/s")
    return " ".join(parts)


def shown(items: list, most: int = 30) -> str:
    """The first items of a long list, and how many are left out."""
    parts = []
    for x in items[:most]:
        if isinstance(x, dict):  # an excursion
            d = x.get("ref_peak_excess_rad_s", x.get("ref_peak_into_stage_rad", math.nan))
            parts.append(("" if "stage" not in x else f"stage {x['stage']} ")
                         + f"{x['start']:.6f}-{x['end']:.6f} ({(x['end'] - x['start']) * 1e3:.3f}"
                         f" ms, reference {d:.1e} {'rad' if 'stage' in x else 'rad/s'} past)")
        else:
            parts.append(f"{x[1]} {x[0]:.6f}")
    return ", ".join(parts) + (f", ... ({len(items) - most} more)" if len(items) > most else "")


def report(s: dict, recs: list[dict], most: int = 50) -> None:
    mind = f"{RESLIP_MIN_DURATION_S * 1e3:g} ms"
    print(f"\n{s['samples']} samples; reference (erk rtol 1e-10): "
          f"{s['reference_slip_intervals']} slip intervals after lock-up, "
          f"{s['reference_samples_with_reslips']} samples with re-slips; "
          f"{len(s['reference_failures'])} failures")
    for name in CANDIDATES:
        c = s[name]
        wl, ws, we = (c["worst_lockup_err_s"], c["worst_final_speed_err_rad_s"],
                      c["worst_event_dt_s_kinds_equal"])
        print(f"\n{name}: {c['compared']} compared, {len(c['failures'])} failures")
        print(f"  event sequences differ (all events): {len(c['event_sequences_differ'])}; "
              f"clutch events (no damper_stage): {len(c['clutch_event_sequences_differ'])}")
        print(f"  re-slip counts (metric) differ: {len(c['reslip_counts_differ'])}")
        print(f"  slip intervals after lock-up: {c['slip_intervals']} (reference "
              f"{s['reference_slip_intervals']}); lost {c['n_lost']} "
              f"({c['n_lost_at_least_min_duration']} >= {mind}, longest "
              f"{fmt_ms(c['lost_longest_s'])}), spurious {c['n_spurious']} "
              f"({c['n_spurious_at_least_min_duration']} >= {mind})")
        print(f"  damper stays: lost {c['n_lost_stages']} (longest "
              f"{fmt_ms(c['lost_stages_longest_s'])}), spurious {c['n_spurious_stages']}")
        print(f"  worst lock-up error {wl['value']:.2e} s (sample {wl['sample']}; target "
              f"{TARGET_LOCKUP_S:g} s, {c['lockup_over_target']} over)")
        print(f"  worst final speed error {ws['value']:.2e} rad/s (sample {ws['sample']}; "
              f"target {TARGET_SPEED_RAD_S:g} rad/s, {c['final_speed_over_target']} over)")
        print(f"  worst event-time difference where the kinds agree {we['value']:.2e} s "
              f"(sample {we['sample']})")
    by_i = {r["i"]: r for r in recs}
    if len(s["disagreeing_samples"]) > most:
        print(f"\nthe first {most} of {len(s['disagreeing_samples'])} disagreeing samples "
              "(all of them in the JSON):")
    for i in s["disagreeing_samples"][:most]:
        r = by_i[i]
        print(f"\nsample {i} disagrees:")
        for name, f in r["failures"].items():
            print(f"  {name} failed: {f['error']}")
        for name, ev in r["events"].items():
            if ev is not None:
                print(f"  {name:12s} " + shown(clutch(ev)))
        for name in CANDIDATES:
            if name in r:
                c = r[name]
                print(f"  {name}: lock-up dt {c['lockup_dt']:.2e} s, speed err "
                      f"{c['final_speed_err']:.2e} rad/s")
                for key in ("lost", "spurious", "lost_stages", "spurious_stages"):
                    if c[key]:
                        print(f"    {key.replace('_', ' ')}: {shown(c[key], 5)}")
        for name, a in r["arbiters"].items():
            print(f"  arbiter {name}: agrees with {a['agrees_with'] or 'none'}"
                  + (f" (failed: {a['failed']})" if a["failed"] else
                     "; " + shown(a["events"])))


def fmt_ms(x: float | None) -> str:
    return "-" if x is None else f"{x * 1e3:.3f} ms"


# ---- main ----------------------------------------------------------------------------------------
def main(argv: list[str] | None = None) -> int:
    global _SAMPLES
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=10_000)
    ap.add_argument("--seed", type=int, default=DEFAULT_SEED)
    ap.add_argument("--processes", type=int, default=2)
    ap.add_argument("--out", default=str(HERE / "results" / "events.json"))
    args = ap.parse_args(argv)
    n = args.samples
    loads = {"start": load_average()}
    t0 = time.perf_counter()
    _SAMPLES, ranges = make_samples(n, args.seed)
    print(f"{n} samples (seed {args.seed}) made in {time.perf_counter() - t0:.1f} s; "
          f"load {loads['start']}", flush=True)
    t1 = time.perf_counter()
    recs: list[dict] = []
    every = max(1, n // 20)
    chunk = max(1, min(50, n // (args.processes * 20)))
    # fork: the workers inherit the samples; imap keeps sample order, so the output is
    # the same for any number of processes
    with mp.get_context("fork").Pool(args.processes) as pool:
        for rec in pool.imap(one_sample, range(n), chunksize=chunk):
            recs.append(rec)
            if len(recs) % every == 0 or len(recs) == n:
                print(progress(recs, t1), flush=True)
    wall = time.perf_counter() - t1
    loads["end"] = load_average()
    s = summarise(recs)
    report(s, recs)
    print(f"\nwall time {wall:.0f} s for {n} samples on {args.processes} processes "
          f"({wall / n * 1e3:.1f} ms a sample, 3 runs each); load {loads['end']}")
    rep = {"benchmark": "events", "machine": machine_info(), "load_average": loads,
           "started": time.strftime("%Y-%m-%d %H:%M:%S", time.localtime(time.time() - wall)),
           "wall_s": wall, "samples": n, "seed": args.seed, "processes": args.processes,
           "sample_ranges": ranges, "candidates": CANDIDATES, "reference": REFERENCE,
           "arbiters": ARBITERS, "targets": {"lockup_s": TARGET_LOCKUP_S,
                                             "final_speed_rad_s": TARGET_SPEED_RAD_S},
           "reslip_min_duration_s": RESLIP_MIN_DURATION_S,
           "matching": "a slip interval (after the first lock-up, any length) is matched by "
                       "any interval of the other run that overlaps it in time (closed, no "
                       "slack); event times paired by SequenceMatcher on the kinds",
           "summary": s, "per_sample": recs}
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(_clean(rep), separators=(",", ":"), allow_nan=False) + "\n")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
