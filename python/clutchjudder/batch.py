"""Many engagements at native speed: ``run_batch(params_list, threads=2)``.

The samples are simulated in C++ on a pool of threads (GIL released, one reusable integrator
workspace per thread) and only their metrics are kept (and, when asked, rows decimated to a
coarser rate), so memory does not grow with the trajectories. Results are bit-identical
whatever the number of threads, and identical to ``simulate(p).metrics``.

Samples may be the paper's parameters or any :class:`~clutchjudder.driveline.Driveline`: the
paper's chain (parameters, or a driveline in its form) runs in the native batch; other
drivelines on a pool of Python threads, each engagement on the general core with the GIL
released and its metrics computed in Python (driveline_metrics), in sample order. With
``launches=N`` every sample (a driveline, on the general core) also gets the per-launch
metrics of its first N launches (:func:`clutchjudder.launch_metrics.launch_columns`).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from . import _core
from ._fields import is_number
from .errors import ParameterError
from .metrics import METRIC_NAMES
from .parameters import OUTPUT_COLUMNS, SOLVER_METHODS, ClutchParameters, SolverOptions
from .simulate import failure_message, output_times

if TYPE_CHECKING:
    from .driveline import Driveline

# What one call may hold: each thread's output grid (t_end x output_rate_hz rows of 33
# doubles, <= 2e6 rows by SolverOptions) and the traces twice (native, then the result).
# 4 GB leaves most of this 23 GiB machine to the rest (a sweep's other chunks, Dask).
MAX_BATCH_BYTES = 4e9
MAX_THREADS = 256

# Samples of one run_batch_overrides call: its arrays are (k + len(METRIC_NAMES) + 3) x 8 B a
# sample, so 10^7 samples stay near 2 GB with a dozen overrides.
MAX_OVERRIDE_SAMPLES = 10_000_000

__all__ = ["METRIC_NAMES", "OVERRIDE_FIELDS", "BatchResult", "OverrideBatchResult", "run_batch",
           "run_batch_overrides"]


@dataclass(frozen=True)
class BatchResult:
    """Per-sample metrics and status of a batch (sample order preserved)."""

    metrics: dict[str, np.ndarray]  # name -> (n,) float64; NaN where the sample failed
    ok: np.ndarray                  # (n,) bool
    flag: np.ndarray                # (n,) int, 0 when ok, else the integrator's flag (or ours)
    flag_name: list[str]            # "SUCCESS" when ok
    message: list[str]              # the integrator's message, "" when ok
    t_reached: np.ndarray           # (n,) [s]
    steps: np.ndarray               # (n,) integrator steps
    traces: np.ndarray | None       # (n, rows, len(COLUMNS)) when asked, else None

    def __len__(self) -> int:
        return len(self.ok)


@dataclass(frozen=True)
class OverrideBatchResult:
    """Per-sample metrics and status of :func:`run_batch_overrides` (sample order)."""

    metrics: dict[str, np.ndarray]  # name -> (n,) float64; NaN where the sample failed
    ok: np.ndarray                  # (n,) bool
    flag: np.ndarray                # (n,) int32, 0 when ok, else the integrator's flag
    t_reached: np.ndarray           # (n,) [s]
    steps: np.ndarray               # (n,) integrator steps
    failures: dict[int, tuple[str, str]]  # sample index -> (flag name, message), failures only

    def __len__(self) -> int:
        return len(self.ok)

    def flag_name(self, i: int) -> str:
        """The flag name of sample ``i`` ("SUCCESS" when it ran to the end)."""
        return self.failures[i][0] if i in self.failures else "SUCCESS"

    def message(self, i: int) -> str:
        """The failure message of sample ``i`` ("" when it ran to the end)."""
        return self.failures[i][1] if i in self.failures else ""


def _override_fields() -> dict[str, tuple[str, int]]:
    """Dotted parameter name -> (native slot, offset): the fields whose native counterpart is
    a plain number (to_native), the initial speeds and the numbers of the travel metric."""
    from .topology import BODIES

    out = {f"inertias.{b}": ("inertia", k) for k, b in enumerate(BODIES)}
    for k, shaft in enumerate(("input_shaft", "propeller_shaft", "half_shafts", "tyres")):
        out[f"compliances.{shaft}.stiffness"] = ("shaft_stiffness", k)
        out[f"compliances.{shaft}.damping"] = ("damping", k + 1)
    out["damper.damping"] = ("damping", 0)
    for name, slot in (("clutch.mean_radius", "mean_radius"),
                       ("clutch.friction_faces", "friction_faces"),
                       ("clutch.karnopp_band", "band_speed"),
                       ("clutch.max_clamp_load", "max_clamp_load"),
                       ("clutch.cushion_travel", "cushion_travel"),
                       ("engine.torque_cap", "torque_cap"),
                       ("engagement.plate_travel", "plate_travel"),
                       ("engagement.release_time", "release_time"),
                       ("initial.flywheel_speed", "flywheel_speed"),
                       ("initial.driven_speed", "driven_speed"),
                       ("vehicle.wheel_radius", "wheel_radius"),
                       ("vehicle.gearbox_ratio", "gearbox_ratio"),
                       ("vehicle.differential_ratio", "differential_ratio")):
        out[name] = (slot, 0)
    # a polynomial lining's coefficients, highest power first as FrictionMaterial holds them
    # (Eq. 8, Table 4); the native core holds them ascending, so the offset is set per base
    for i in range(_MAX_COEFFICIENTS):
        out[f"lining.coefficients[{i}]"] = ("friction_coefficient", i)
    return out


_MAX_COEFFICIENTS = 12  # FrictionMaterial's (and the native FrictionLaw's) most coefficients
# the names whose change moves a sample's slip range or its mu(v): mu >= 0 checked per sample
_MU_NAMES = ("initial.flywheel_speed", "initial.driven_speed", "clutch.mean_radius",
             "clutch.karnopp_band")


#: the dotted names run_batch_overrides accepts
OVERRIDE_FIELDS: dict[str, tuple[str, int]] = _override_fields()


def _check_threads(threads: Any) -> int:
    if threads is None:
        return os.cpu_count() or 1
    if not (is_number(threads) and float(threads).is_integer() and 1 <= threads <= MAX_THREADS):
        raise ParameterError("threads", threads, f"must be an integer from 1 to {MAX_THREADS}")
    return int(threads)


def _override_values(base: ClutchParameters, overrides: Any) -> tuple[list[str], np.ndarray]:
    """The names and the (k, n) float64 values of the overrides, each checked as its field
    checks a single value (finite, sign, integer, bounds); ParameterError naming the field."""
    if not isinstance(overrides, dict):
        raise ParameterError("overrides", type(overrides).__name__,
                             "must be a dict of dotted parameter name -> 1-D array")
    names = sorted(overrides)  # one error whatever the order of the keys
    n: int | None = None
    rows = []
    for name in names:
        if name not in OVERRIDE_FIELDS:
            raise ParameterError(name, "(override)", "not a plain number of the native model; "
                                 f"allowed: {sorted(OVERRIDE_FIELDS)}")
        v = np.asarray(overrides[name])
        if v.ndim != 1 or v.dtype.kind not in "fiu":
            raise ParameterError(name, f"array of dtype {v.dtype}, shape {v.shape}",
                                 "must be a 1-D array of real numbers")
        if n is None:
            n = len(v)
            first = name
            if n > MAX_OVERRIDE_SAMPLES:
                raise ParameterError(name, f"{n} samples",
                                     f"at most {MAX_OVERRIDE_SAMPLES} samples a call")
        elif len(v) != n:
            raise ParameterError(name, f"{len(v)} samples",
                                 f"must have as many samples as {first} ({n})")
        v = v.astype(np.float64)
        if name.startswith("lining."):
            _coefficient_slot(base, name)  # refuses a table lining, a power it does not have
        good, allowed, unit = field_mask(base, name, v)
        if not good.all():
            i = int(np.flatnonzero(~good)[0])
            raise ParameterError(name, float(v[i]), f"{allowed} (sample {i})", unit)
        rows.append(v)
    if n is None:
        raise ParameterError("overrides", {}, "needs at least one dotted name -> array")
    return names, np.stack(rows)


def field_mask(base: ClutchParameters, name: str, v: np.ndarray) -> tuple[np.ndarray, str, str]:
    """Which of the values ``v`` of the dotted field ``name`` pass the field's own check, as
    check_number runs it on one value (finite, its sign, an integer, its bounds; a lining
    coefficient: finite): the (n,) mask, what is allowed, and the unit. Shared by the
    overrides' check and the sweep's fast path (sweep/_fast.py)."""
    import dataclasses

    group, _, leaf = name.rpartition(".")
    if group == "lining":
        meta: Any = {"check": "finite", "unit": "(s/m)^k"}
    else:
        meta = {f.name: f.metadata for f in dataclasses.fields(base.get(group))}[leaf]
    check, unit = meta.get("check", "finite"), meta.get("unit", "")
    good = np.isfinite(v)
    allowed = "must be finite"
    if check == "positive":
        good &= v > 0
        allowed = "must be finite and > 0"
    elif check == "nonnegative":
        good &= v >= 0
        allowed = "must be finite and >= 0"
    elif check == "negative":
        good &= v < 0
        allowed = "must be finite and < 0"
    if meta.get("integer"):
        good &= v == np.round(v)
        allowed += ", an integer"
    if meta.get("bounds"):
        lo, hi = meta["bounds"]
        good &= (v >= lo) & (v <= hi)
        allowed += f", in [{lo}, {hi}]"
    return good, allowed, unit


def _coefficient_slot(base: ClutchParameters, name: str) -> int:
    """The native (ascending) index of ``lining.coefficients[i]`` for this base."""
    i = OVERRIDE_FIELDS[name][1]
    lining = base.lining
    if lining.is_table:
        raise ParameterError(name, lining.name, "the base's lining is a table, not polynomial "
                             "coefficients (override table values by building the parameters)")
    if i >= len(lining.coefficients):
        raise ParameterError(name, lining.name, f"the base's lining has "
                             f"{len(lining.coefficients)} coefficients (indices 0 to "
                             f"{len(lining.coefficients) - 1}, highest power first)")
    return len(lining.coefficients) - 1 - i


def _negative_mu_samples(base: ClutchParameters, col: dict[str, np.ndarray], n: int,
                         v_max: np.ndarray) -> tuple[int, float, float] | None:
    """(sample, v, mu) of the first sample whose polynomial mu(v) < 0 somewhere on
    0..v_max [m/s] (ClutchParameters' grid of 2001 points), or None; in blocks of samples so
    that the grid stays a few MB."""
    coeffs = [col.get(f"lining.coefficients[{i}]", np.full(n, c))
              for i, c in enumerate(base.lining.coefficients)]
    unit = np.linspace(0.0, 1.0, 2001)
    block = 1024
    for b in range(0, n, block):
        v = np.broadcast_to(v_max, (n,))[b:b + block, None] * unit
        mu = np.broadcast_to(coeffs[0][b:b + block, None], v.shape).copy()
        for c in coeffs[1:]:  # Horner, as np.polyval
            mu = mu * v + c[b:b + block, None]
        bad = np.argwhere(~(mu >= 0))
        if bad.size:
            i, j = (int(x) for x in bad[0])
            return b + i, float(v[i, j]), float(mu[i, j])
    return None


def _check_override_samples(base: ClutchParameters, names: list[str], values: np.ndarray) -> None:
    """The cross-field checks of ClutchParameters, per sample: the cushion within the plate
    travel, and mu >= 0 over every sample's slip range."""
    col = {name: values[k] for k, name in enumerate(names)}

    def value(name: str) -> Any:
        return col[name] if name in col else base.get(name)

    bad = np.flatnonzero(np.broadcast_to(value("clutch.cushion_travel") >
                                         value("engagement.plate_travel"), values.shape[1:]))
    if bad.size:
        i = int(bad[0])
        cushion = np.broadcast_to(value("clutch.cushion_travel"), values.shape[1:])[i]
        plate = np.broadcast_to(value("engagement.plate_travel"), values.shape[1:])[i]
        raise ParameterError("clutch.cushion_travel", float(cushion),
                             f"must be <= engagement.plate_travel = {float(plate)} m (sample {i})",
                             "m")
    slip = np.abs(value("initial.flywheel_speed") - value("initial.driven_speed"))
    v_max = value("clutch.mean_radius") * np.maximum(slip, value("clutch.karnopp_band")) * 1.05
    v_top = float(np.max(v_max))
    if (not base.lining.is_table and any(name in col for name in _MU_NAMES)) or \
            any(name.startswith("lining.") for name in col):
        neg_i = _negative_mu_samples(base, col, values.shape[1], v_max)
        if neg_i is not None:
            i, v, mu = neg_i
            top = float(np.broadcast_to(v_max, values.shape[1:])[i])
            raise ParameterError(
                "lining", base.lining.name,
                f"mu(v) must be >= 0 over each sample's slip range; sample {i}: "
                f"mu({v:.4g} m/s) = {mu:.4g} (its range 0..{top:.3g} m/s)")
    elif v_top > base.clutch.mean_radius * max(abs(base.initial.flywheel_speed -
                                                 base.initial.driven_speed),
                                             base.clutch.karnopp_band) * 1.05:
        # the base's lining is checked over the widest slip range of the samples (one
        # check for all: a sample with a narrower range may be refused with it)
        from .parameters import _first_negative_mu

        neg = _first_negative_mu(base.lining, v_top)
        if neg is not None:
            raise ParameterError(
                "lining", base.lining.name,
                f"mu(v) must be >= 0 over the samples' slip range 0..{v_top:.3g} m/s; "
                f"mu({neg[0]:.4g} m/s) = {neg[1]:.4g}")


def run_batch_overrides(base: ClutchParameters, overrides: dict[str, Any],
                        threads: int | None = None) -> OverrideBatchResult:
    """Simulate ``base`` with per-sample overrides of its plain numbers, metrics only.

    ``overrides`` maps dotted names of :data:`OVERRIDE_FIELDS` (``"clutch.max_clamp_load"``
    [N], ``"compliances.tyres.stiffness"`` [N m/rad], ``"initial.flywheel_speed"`` [rad/s]...)
    to 1-D arrays of one length n (at most MAX_OVERRIDE_SAMPLES); sample i is
    ``base.replace(**{name: values[i]})`` and its metrics are bit-identical to
    :func:`run_batch` on that parameter set, whatever ``threads`` (1 to 256, default the cores).
    ``"lining.coefficients[i]"`` is coefficient i of a polynomial base lining, highest power
    first (Eq. 8, Table 4). Each value is checked as its field is, and mu >= 0 over each
    sample's slip range (ClutchParameters' check; with a table lining, one check over the
    widest range); the curves, a table lining, the damper's stages and the solver options
    are the base's. ParameterError names an unknown or non-numeric name, arrays of different
    lengths or a value out of range.
    """
    if not isinstance(base, ClutchParameters):
        raise ParameterError("base", type(base).__name__, "must be a ClutchParameters")
    threads = _check_threads(threads)
    names, values = _override_values(base, overrides)
    _check_override_samples(base, names, values)
    s = base.solver
    t = output_times(s.t_end, s.output_rate_hz)
    _check_memory(len(t), 0, min(threads, values.shape[1]), values.shape[1], threads, None)
    slots = [_core.OVERRIDE_SLOTS["friction_coefficient"] + _coefficient_slot(base, name)
             if name.startswith("lining.") else
             _core.OVERRIDE_SLOTS[OVERRIDE_FIELDS[name][0]] + OVERRIDE_FIELDS[name][1]
             for name in names]
    v = base.vehicle
    base_numbers = np.array([base.initial.flywheel_speed, base.initial.driven_speed,
                             v.wheel_radius, v.gearbox_ratio, v.differential_ratio])
    raw = _core.run_batch_overrides(
        base.to_native(), base_numbers, slots, values, t, s.rtol, s.atol, int(s.max_steps),
        int(s.max_events), s.max_step, int(s.max_order), s.stability_limit_detection,
        SOLVER_METHODS[s.method], threads)
    failures: dict[int, tuple[str, str]] = {}
    for i, flag_name, message in raw["failures"]:  # few
        # failure_message reads only the lining's name, which no override changes (and
        # base.replace does not take an indexed "lining.coefficients[i]")
        failures[int(i)] = (flag_name, failure_message(base, flag_name, message))
    by_metric = np.ascontiguousarray(raw["metrics"].T)  # one contiguous row per metric
    return OverrideBatchResult(
        metrics={name: by_metric[k] for k, name in enumerate(METRIC_NAMES)},
        ok=raw["flag"] == 0, flag=raw["flag"], t_reached=raw["t_reached"], steps=raw["steps"],
        failures=failures)


def _solver_key(p: ClutchParameters) -> tuple:
    s = p.solver
    return (s.t_end, s.output_rate_hz, s.rtol, s.atol, s.max_steps, s.max_events, s.max_step,
            s.max_order, s.stability_limit_detection, s.method)


def _check_memory(rows: int, stride: int, threads_used: int, n: int, threads: int,
                  trace_rate_hz: float | None) -> None:
    """ParameterError when a batch would hold more than MAX_BATCH_BYTES (estimate in it)."""
    row_bytes = OUTPUT_COLUMNS * 8
    grids = threads_used * rows * row_bytes
    traces = 2 * n * (-(-rows // stride) if stride else 0) * row_bytes
    if grids + traces <= MAX_BATCH_BYTES:
        return
    estimate = (f"{threads_used} threads x {rows} rows + 2 x {n} traces of "
                f"{-(-rows // stride) if stride else 0} rows, x {row_bytes} B = "
                f"{(grids + traces) / 1e9:.4g} GB; at most {MAX_BATCH_BYTES / 1e9:g} GB a batch")
    if traces > grids:
        raise ParameterError("trace_rate_hz", trace_rate_hz,
                             f"{estimate}: lower the trace rate or run fewer samples at once",
                             "Hz")
    raise ParameterError("threads", threads,
                         f"{estimate}: use fewer threads or a coarser solver.output_rate_hz")


def run_batch(params_list: Sequence[ClutchParameters | Driveline], threads: int | None = None,
              trace_rate_hz: float | None = None, solver: SolverOptions | None = None, *,
              launches: int | None = None) -> BatchResult:
    """Simulate every parameter set or driveline; ``threads`` (an integer 1 to 256) defaults
    to the machine's cores. ``solver``: the solver options of the drivelines (default
    :class:`SolverOptions`); parameter sets carry their own.

    Samples with different solver options are run in separate native batches. With
    ``trace_rate_hz`` [Hz] (finite, > 0), every sample's output rows decimated to about that
    rate are returned. A call may hold at most MAX_BATCH_BYTES (4 GB: each thread's output
    grid and the traces); more is a :class:`ParameterError` with the estimate.

    ``launches`` (an integer 1 to 20): the metrics also hold the per-launch columns of that
    many launches (:func:`clutchjudder.launch_metrics.launch_table`; a sample whose run has
    more launches gets NaN in them and says so in its message); every sample must then be a
    driveline, and runs on the general core.
    """
    n = len(params_list)
    threads = _check_threads(threads)
    if trace_rate_hz is not None and not (is_number(trace_rate_hz) and
                                          0 < trace_rate_hz < float("inf")):
        raise ParameterError("trace_rate_hz", trace_rate_hz, "must be a finite number > 0",
                             "Hz")
    if solver is not None and not isinstance(solver, SolverOptions):
        raise ParameterError("solver", solver, "must be a SolverOptions")
    from .driveline import Driveline
    from .launch_metrics import launch_columns

    extra: tuple[str, ...] = ()
    if launches is not None:
        from .driveline._launches import MAX_LAUNCHES

        if not (is_number(launches) and float(launches).is_integer() and 1 <= launches <= MAX_LAUNCHES):
            raise ParameterError("launches", launches, f"must be an integer from 1 to {MAX_LAUNCHES}")
        launches = int(launches)
        extra = launch_columns(launches)
    names = (*METRIC_NAMES, *extra)
    general: list[int] = []
    samples: list[Any] = list(params_list)
    for i, p in enumerate(samples):
        if launches is not None and not isinstance(p, Driveline):
            raise ParameterError(f"params_list[{i}]", type(p).__name__, "per-launch metrics need "
                                 "drivelines (the paper's parameters have one launch)")
        if isinstance(p, Driveline):
            paper = p.to_parameters() if launches is None else None
            if paper is None:
                general.append(i)
            else:  # the paper's chain: the native batch
                samples[i] = paper if solver is None else paper.replace(solver=solver)
        elif not isinstance(p, ClutchParameters):
            raise TypeError(f"params_list[{i}] is {type(p).__name__}, not ClutchParameters or a "
                            "Driveline")
    params_list = samples
    metrics = np.full((n, len(names)), np.nan)
    flag = np.zeros(n, dtype=int)
    flag_name = ["SUCCESS"] * n
    message = [""] * n
    t_reached = np.zeros(n)
    steps = np.zeros(n, dtype=np.int64)
    traces = None

    groups: dict[tuple, list[int]] = {}
    if general:
        traces = _run_general(params_list, general, solver or SolverOptions(), threads,
                              trace_rate_hz, metrics, flag, flag_name, message, t_reached, steps,
                              launches)
    is_general = set(general)
    for i, p in enumerate(params_list):
        if i in is_general:
            continue
        groups.setdefault(_solver_key(p), []).append(i)
    for idx in groups.values():
        s = params_list[idx[0]].solver
        t = output_times(s.t_end, s.output_rate_hz)
        stride = 0
        if trace_rate_hz is not None:
            stride = max(1, int(round(s.output_rate_hz / trace_rate_hz)))
        _check_memory(len(t), stride, min(threads, len(idx)), n, threads, trace_rate_hz)
        models = [params_list[i].to_native() for i in idx]
        y0 = np.stack([params_list[i].initial_state() for i in idx])
        travel = np.array([params_list[i].vehicle.travel_per_input_radian for i in idx])
        raw = _core.run_batch(models, y0, t, travel, s.rtol, s.atol, int(s.max_steps),
                              int(s.max_events), s.max_step, int(s.max_order),
                              s.stability_limit_detection, SOLVER_METHODS[s.method], threads, stride)
        metrics[idx, :len(METRIC_NAMES)] = raw["metrics"]
        flag[idx] = raw["flag"]
        t_reached[idx] = raw["t_reached"]
        steps[idx] = raw["steps"]
        for j, i in enumerate(idx):
            flag_name[i] = raw["flag_name"][j]
            message[i] = failure_message(params_list[i], flag_name[i], raw["message"][j])
        if raw["traces"] is not None:
            if general:
                raise ValueError("trace_rate_hz: drivelines and the paper's chain give traces of "
                                 "different columns; run them separately")
            if traces is None:
                traces = np.full((n, *raw["traces"].shape[1:]), np.nan)
            if raw["traces"].shape[1] == traces.shape[1]:
                traces[idx] = raw["traces"]
            else:
                raise ValueError("trace_rate_hz: samples with different output grids give "
                                 "traces of different lengths; run them separately")
    return BatchResult(
        metrics={name: metrics[:, k].copy() for k, name in enumerate(names)},
        ok=flag == 0, flag=flag, flag_name=flag_name, message=message,
        t_reached=t_reached, steps=steps, traces=traces)


def _run_general(samples: list[Any], idx: list[int], solver: SolverOptions, threads: int,
                 trace_rate_hz: float | None, metrics: np.ndarray, flag: np.ndarray,
                 flag_name: list[str], message: list[str], t_reached: np.ndarray,
                 steps: np.ndarray, launches: int | None = None) -> np.ndarray | None:
    """The general drivelines of a batch, on ``threads`` Python threads (the core releases the
    GIL); fills the output arrays in place, returns the traces (or None). ``launches``: also
    the per-launch columns, after the judder metrics."""
    from concurrent.futures import ThreadPoolExecutor

    from .driveline_simulate import native_driveline, simulate_driveline
    from .errors import IntegrationError

    stride = max(1, int(round(solver.output_rate_hz / trace_rate_hz))) if trace_rate_hz else 0

    def one(i: int) -> tuple[int, Any, int, str, str, float, int, np.ndarray | None]:
        d = samples[i]
        model = native_driveline(d)
        try:
            r = simulate_driveline(d, solver, model)
            values = np.array([r.metrics[k] for k in METRIC_NAMES], dtype=float)
            note = ""
            if launches is not None:
                from .launch_metrics import launch_table

                per, note = launch_table(r, launches)
                values = np.concatenate([values, np.fromiter(per.values(), dtype=float, count=len(per))])
            trace = r.data[::stride] if stride else None
            return i, values, 0, "SUCCESS", note, float(r.t[-1]), r.stats.steps, trace
        except IntegrationError as e:
            res = e.partial
            n_steps = res.stats.steps if res is not None else 0
            return i, None, int(e.code), e.flag, str(e), float(e.t_reached), n_steps, None

    traces: list[Any] = [None] * len(samples)
    with ThreadPoolExecutor(max_workers=min(threads, len(idx))) as pool:
        for i, values, fl, name, msg, t_end, n_steps, trace in pool.map(one, idx):
            if values is not None:
                metrics[i] = values
            flag[i], flag_name[i], message[i] = fl, name, msg
            t_reached[i], steps[i] = t_end, n_steps
            traces[i] = trace
    if not stride:
        return None
    shapes = {traces[i].shape for i in idx if traces[i] is not None}
    if len(shapes) > 1:
        raise ValueError("trace_rate_hz: drivelines with different columns give traces of "
                         "different shapes; run them separately")
    if not shapes:
        return None
    shape = shapes.pop()
    out = np.full((len(samples), *shape), np.nan)
    for i in idx:
        if traces[i] is not None:
            out[i] = traces[i]
    return out
