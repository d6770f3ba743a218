"""Running a sweep: one chunk (locally or on a Dask worker), threads or a Dask cluster, progress."""

from __future__ import annotations

import logging
import math
import os
import sys
import time
import uuid
import warnings
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..driveline import Driveline
from ..driveline._launches import LaunchSchedule
from ..errors import ParameterError
from ..parameters import ClutchParameters, SolverOptions
from ._base import _LOG, MAX_CHUNK_SIZE, MAX_THREADS, SweepError, _metric_names
from ._fast import FastChunk, plan_fast_chunk
from ._names import apply_values
from ._result import SweepResult
from ._spec import SweepSpec, base_to_dict
from ._storage import (
    _chunk_table,
    _FolderLock,
    _open_out,
    _prepare_out,
    _require_pyarrow,
    _rows_fingerprint,
    _schema,
    _todo,
    _write_chunk,
)

# ---- simulating a chunk (runs locally or on a Dask worker) ---------------------------------

def _batch(params: list[Any], threads: int, solver: SolverOptions | None = None,
           launches: int | None = None) -> dict[str, Any]:
    """run_batch on ``params``; if it raises, bisect so only the samples that make it raise
    are recorded as errors (a failure never loses other samples). ``launches``: the per-launch
    columns too (run_batch's)."""
    from ..batch import run_batch

    try:
        # the solver only where a driveline base has one (run_batch's own default otherwise)
        kw: dict[str, Any] = {} if launches is None else {"launches": launches}
        out = run_batch(params, threads=threads, **kw) if solver is None else \
            run_batch(params, threads=threads, solver=solver, **kw)
        return {"metrics": {k: np.asarray(v, dtype=float) for k, v in out.metrics.items()},
                "ok": np.asarray(out.ok, dtype=bool), "flag": [str(x) for x in out.flag_name],
                "message": [str(x) for x in out.message], "steps": np.asarray(out.steps, dtype=np.int64),
                "error": [False] * len(params)}
    except Exception as e:  # noqa: BLE001 - recorded per sample, never stops the sweep
        if len(params) > 1:
            h = len(params) // 2
            a = _batch(params[:h], threads, solver, launches)
            b = _batch(params[h:], threads, solver, launches)
            return {"metrics": {k: np.concatenate([a["metrics"][k], b["metrics"][k]]) for k in a["metrics"]},
                    "ok": np.concatenate([a["ok"], b["ok"]]), "flag": a["flag"] + b["flag"],
                    "message": a["message"] + b["message"], "steps": np.concatenate([a["steps"], b["steps"]]),
                    "error": a["error"] + b["error"]}
        return {"metrics": {k: np.full(1, np.nan) for k in _names(launches)}, "ok": np.zeros(1, bool),
                "flag": [type(e).__name__], "message": [f"the batch runner raised: {e}"],
                "steps": np.zeros(1, np.int64), "error": [True]}


def simulate_chunk(base: ClutchParameters | Driveline | Mapping[str, Any],
                   values: Mapping[str, Sequence[Any]], count: int,
                   threads: int | None = None, launches: int | None = None) -> dict[str, Any]:
    """Simulate ``count`` samples: ``base`` with ``values[name][j]`` set for sample ``j``.

    Returns the columns status, flag, message, steps and the metrics (NaN where the sample
    did not simulate). A sample whose values are invalid is ``"invalid"`` (with the
    ParameterError's text), an integrator failure ``"failed"`` (with its flag name and message).
    ``base`` may be a parameter set, a driveline, or their dict as a spec stores it
    (``{"parameters": ...}`` / ``{"driveline": ...}``, as sent to Dask workers; a bare
    :meth:`ClutchParameters.to_dict` dict is read as parameters). ``launches``: the metrics
    also hold the per-launch columns of that many launches (a spec's ``metrics = "launches"``).
    """
    return _run_prepared(_prepare_chunk(base, values, count, launches=launches), threads)


def _names(launches: int | None) -> tuple[str, ...]:
    """The metric columns: the judder metrics, and with ``launches`` the per-launch ones."""
    if launches is None:
        return _metric_names()
    from ..launch_metrics import launch_columns

    return (*_metric_names(), *launch_columns(launches))


def _prepare_chunk(base: ClutchParameters | Driveline | Mapping[str, Any],
                   values: Mapping[str, Sequence[Any] | np.ndarray],
                   count: int, solver: SolverOptions | None = None,
                   launches: int | None = None, schedule: LaunchSchedule | None = None) -> dict[str, Any]:
    """The parameter sets of a chunk (Python, holds the GIL); invalid ones recorded. A
    parameter-set base with plain numbers swept is planned for run_batch_overrides instead
    (:mod:`._fast`: only the samples a check may refuse are built here, in "fast").
    ``solver``: the solver options of a driveline base (in a base dict: its "solver");
    ``launches``: the per-launch columns too; ``schedule``: each sample's driveline repeated
    so (in a base dict: its "launches")."""
    if isinstance(base, Mapping):
        if "driveline" in base and set(base) <= {"driveline", "solver", "launches"}:
            if "solver" in base:
                solver = SolverOptions.from_dict(base["solver"], "base.solver")
            if "launches" in base:
                schedule = LaunchSchedule.from_dict(base["launches"], "base.launches")
            base = Driveline.from_dict(base["driveline"])
        else:
            params = base["parameters"] if set(base) == {"parameters"} else base
            base = ClutchParameters.from_dict(params)
    out: dict[str, Any] = {
        "status": ["invalid"] * count, "flag": ["ParameterError"] * count, "message": [""] * count,
        "steps": np.zeros(count, dtype=np.int64),
        "metrics": {k: np.full(count, np.nan) for k in _names(launches)}, "params": [], "where": [],
        "solver": solver, "launches": launches, "fast": None}
    # a parameter-set base with plain numbers swept: run_batch_overrides builds the models in
    # C++; only the samples one of the parameters' checks may refuse are built here
    fast = plan_fast_chunk(base, values, count, solver, launches, schedule)
    if fast is None:
        _build_samples(base, values, range(count), schedule, out)
    else:
        _build_samples(base, values, fast.suspects.tolist(), schedule, out)
        out["fast"] = fast
    return out


def _build_samples(base: ClutchParameters | Driveline, values: Mapping[str, Sequence[Any] | np.ndarray],
                   indices: Iterable[int], schedule: LaunchSchedule | None, out: dict[str, Any]) -> None:
    """The object path: the parameter sets of samples ``indices`` appended to ``out["params"]``
    (their indices to ``out["where"]``), an invalid one's error recorded in its row."""
    names = list(values)
    for j in indices:
        try:
            p = apply_values(base, {nm: values[nm][j] for nm in names})
            if schedule is not None:  # the sample's own launch, repeated
                p = schedule.apply(p)
        except (ParameterError, TypeError, ValueError) as e:
            out["flag"][j] = type(e).__name__
            out["message"][j] = str(e)
            continue
        out["params"].append(p)
        out["where"].append(j)


def _run_fast(prep: dict[str, Any], fast: FastChunk, threads: int) -> None:
    """Run the fast samples of a chunk with run_batch_overrides and fill in their rows (no
    Python work per sample but per failure); if it raises, the object path runs them."""
    try:
        res = fast.run(threads)
    except Exception as e:  # noqa: BLE001 - the object path then runs (or records) them
        _LOG.debug("run_batch_overrides raised (%s: %s); the chunk's samples take the object path",
                   type(e).__name__, e)
        _build_samples(fast.base, fast.given, fast.where.tolist(), None, prep)
        return
    w = fast.where
    for k, arr in res.metrics.items():
        if k in prep["metrics"]:
            prep["metrics"][k][w] = arr
    prep["steps"][w] = res.steps
    cols = {k: np.array(prep[k], dtype=object) for k in ("status", "flag", "message")}
    cols["status"][w], cols["flag"][w], cols["message"][w] = "ok", "SUCCESS", ""
    for i in np.flatnonzero(~np.asarray(res.ok)).tolist():  # the failures only
        j = int(w[i])
        cols["status"][j], cols["flag"][j], cols["message"][j] = "failed", res.flag_name(i), res.message(i)
    for k, col in cols.items():
        prep[k] = col.tolist()


def _run_prepared(prep: dict[str, Any], threads: int | None) -> dict[str, Any]:
    """Run the valid parameter sets of a prepared chunk natively and fill in their rows."""
    threads = threads or _default_threads()
    fast = prep.pop("fast", None)
    if fast is not None and len(fast.where):
        _run_fast(prep, fast, threads)
    params, where, solver = prep.pop("params"), prep.pop("where"), prep.pop("solver", None)
    launches = prep.pop("launches", None)
    status, flag, message, metrics = prep["status"], prep["flag"], prep["message"], prep["metrics"]
    if params:
        out = _batch(params, threads, solver, launches)
        w = np.array(where)
        for k, arr in out["metrics"].items():
            if k in metrics:
                metrics[k][w] = arr
        prep["steps"][w] = out["steps"]
        for j, ok, fl, msg, err in zip(where, out["ok"], out["flag"], out["message"], out["error"],
                                       strict=True):
            status[j] = "ok" if ok else ("error" if err else "failed")
            # '' when ok (with launches: a note on its per-launch metrics, if any)
            flag[j], message[j] = fl, (msg if not ok or launches is not None else "")
    return prep


def _dask_chunk(base_dict: dict[str, Any], values: dict[str, list[Any]], count: int,
                threads: int | None, launches: int | None = None) -> dict[str, Any]:
    """The Dask task: one chunk on a worker, with the worker's thread count by default."""
    if threads is None:
        try:
            from distributed import get_worker

            threads = int(get_worker().state.nthreads)
        except Exception:  # noqa: BLE001 - not on a worker
            threads = 1
    return simulate_chunk(base_dict, values, count, threads, launches)


def _default_threads() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


def default_chunk_size(n_samples: int) -> int:
    """Samples per chunk file when none is given: about n/64, between 64 and 1024 (a chunk
    much smaller than that leaves threads idle at its end)."""
    return int(min(1024, max(64, math.ceil(n_samples / 64))))


# Smallest default Dask task [samples]. benchmarks/bench_cluster.py measures the engine's
# overhead per task (scheduling, round trips, pickling, the chunk's Parquet file) at 35-50 ms
# on a loaded 2-core machine, against 1.6 ms for the cheapest engagement (0-4.6 s at 100 Hz):
# overhead / (0.05 * per_sample) = 530-630 samples; 1024 leaves a factor of 2 for a slower
# client or network (512 measured 6.7 %).
DASK_MIN_TASK = 1024
# Largest default Dask task [samples]: a killed worker loses at most this much work (a few
# seconds), and a chunk's columns stay a few MB on the client.
DASK_MAX_TASK = 4096


def dask_chunk_size(n_samples: int, cluster_threads: int) -> int:
    """Samples per Dask task (and chunk file) when none is given: about n / (4 threads), so
    every thread of the cluster still has work near the end, but at least
    :data:`DASK_MIN_TASK` (the engine's overhead under 5 %) and at most
    :data:`DASK_MAX_TASK`; a sweep too small for that is cut so every thread has a task."""
    threads = max(1, cluster_threads)
    size = min(DASK_MAX_TASK, max(DASK_MIN_TASK, math.ceil(n_samples / (4 * threads))))
    return int(max(1, min(size, n_samples // threads)))


# ---- progress ------------------------------------------------------------------------------
class _NoBar:
    def update(self, n: int = 1) -> None:
        pass

    def close(self) -> None:
        pass


def _progress_bar(total: int, initial: int, enabled: bool | None, desc: str):
    if enabled is None:
        enabled = sys.stderr.isatty()
    if not enabled:
        return _NoBar()
    try:
        from tqdm import tqdm
    except ImportError:  # pragma: no cover
        warnings.warn("install tqdm for a progress bar", stacklevel=3)
        return _NoBar()
    return tqdm(total=total, initial=initial, unit="sample", desc=desc, smoothing=0.05,
                dynamic_ncols=True, file=sys.stderr)


# ---- the runner ----------------------------------------------------------------------------
def _as_spec(spec: SweepSpec | Mapping[str, Any] | str | Path) -> SweepSpec:
    if isinstance(spec, SweepSpec):
        return spec
    if isinstance(spec, Mapping):
        return SweepSpec.from_dict(spec)
    if isinstance(spec, (str, Path)):
        return SweepSpec.from_toml(spec)
    raise TypeError(f"spec must be a SweepSpec, a dict or a TOML path, not {type(spec).__name__}")


def _bounded_int(name: str, v: Any, high: int, low: int = 1) -> int | None:
    if v is None:
        return None
    if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or not low <= v <= high:
        raise ParameterError(name, v, f"must be an integer >= {low} and <= {high:,}")
    return int(v)


def sweep(
    spec: SweepSpec | Mapping[str, Any] | str | Path,
    *,
    threads: int | None = None,
    backend: str = "threads",
    out: str | Path | None = None,
    client: Any = None,
    chunk_size: int | None = None,
    resume: bool = False,
    progress: bool | None = None,
    callback: Callable[[int, int], Any] | None = None,
    retries: int = 3,
) -> SweepResult:
    """Run a sweep and return its :class:`SweepResult`.

    - ``spec``: a :class:`SweepSpec`, its dict form or the path of a TOML file.
    - ``threads``: threads of the native batch runner (default: the CPUs available; with
      ``backend="dask"``, each worker's thread count).
    - ``backend``: ``"threads"`` (this process) or ``"dask"`` (chunks sent to a
      ``dask.distributed`` cluster: the ``client`` given, a scheduler address such as
      ``"tcp://10.0.0.5:8786"`` (connected and closed here), or a 2-worker ``LocalCluster``
      of processes on 127.0.0.1 started and closed here).
    - ``out``: a folder to write ``sweep.json`` and one Parquet file per finished chunk
      (an interrupted sweep loses at most the chunks in flight). Without it the table is
      kept in memory; with it, memory stays flat whatever the sample count and the result
      reads the folder on demand.
    - ``resume``: continue the sweep in ``out``: finished chunks are kept, the rest is run.
      The spec must be the one in ``out`` (its name and ``report`` table may differ; a
      random design may also have a larger ``n``, which extends the sweep).
    - ``chunk_size``: samples per chunk (default :func:`default_chunk_size`; with Dask, one
      task per chunk, :func:`dask_chunk_size`). Neither it nor ``threads`` nor the backend
      change the table.
    - ``progress``: a tqdm bar on stderr (samples/s, time left); default: when stderr is a
      terminal. ``callback(done, total)`` is called after every finished chunk.
    - ``retries``: how often Dask retries a chunk whose task raised.

    The output folder is locked for the whole run (``sweep.lock``, see :class:`_FolderLock`):
    a second sweep into it fails at once with a :class:`SweepError`. On resume every chunk
    file is verified (footer, fingerprint, columns, rows, index); a bad one is moved to
    ``rejected/`` with a :class:`SweepWarning` and run again.
    """
    spec = _as_spec(spec)
    if backend not in ("threads", "dask"):
        raise ValueError(f"backend must be 'threads' or 'dask', not {backend!r}")
    threads = _bounded_int("threads", threads, MAX_THREADS)
    # the Dask backend sizes its tasks once it knows the cluster's threads (dask_chunk_size)
    chunk = _bounded_int("chunk_size", chunk_size, MAX_CHUNK_SIZE) or \
        (None if backend == "dask" else default_chunk_size(spec.n_samples))
    n_retries = _bounded_int("retries", retries, 100, low=0)
    if client is not None and backend != "dask":
        raise ValueError("a client is used with backend='dask'")
    if resume and out is None:
        raise ValueError("resume needs the output folder of the sweep (out=...)")
    metric_names = spec.metric_names
    schema = _schema(spec, metric_names)
    fingerprint = _rows_fingerprint(spec.to_dict(), metric_names)
    root = _open_out(out) if out is not None else None
    lock = _FolderLock.acquire(root) if root is not None else None
    try:
        done = _prepare_out(root, spec, resume, metric_names, fingerprint, schema) \
            if root is not None else []
        n_done = sum(b - a for a, b in done)

        def todo(size: int) -> Iterator[tuple[int, int]]:
            return _todo(done, spec.n_samples, chunk or size)

        elapsed, table = _run(spec, todo, n_done, root, schema, fingerprint, backend, threads,
                              client, n_retries, progress, callback)
    finally:
        if lock is not None:
            lock.release()
    return SweepResult(spec, path=root, table=table, elapsed_s=elapsed,
                       n_run=spec.n_samples - n_done, fingerprint=fingerprint,
                       metric_names=metric_names)


def _run(spec: SweepSpec, todo: Callable[[int], Iterator[tuple[int, int]]], n_done: int,
         root: Path | None,
         schema, fingerprint: str, backend: str, threads: int | None, client: Any,
         retries: int | None, progress: bool | None, callback: Callable[[int, int], Any] | None):
    """Run the ranges ``todo(default chunk size)``; returns the wall time [s] and, without a
    folder, the table."""
    memory: dict[int, Any] = {}
    bar = _progress_bar(spec.n_samples, n_done, progress, spec.name)
    state = {"done": n_done}

    def finish(start: int, stop: int, values: Mapping[str, np.ndarray], res: Mapping[str, Any]) -> None:
        table = _chunk_table(schema, start, stop, values, res)
        if root is not None:
            _write_chunk(root, start, stop, table, fingerprint)
        else:
            memory[start] = table
        state["done"] += stop - start
        bar.update(stop - start)
        if callback is not None:
            callback(state["done"], spec.n_samples)

    t0 = time.perf_counter()
    try:
        if backend == "threads":
            _run_threads(spec, todo(default_chunk_size(spec.n_samples)), finish,
                         threads or _default_threads())
        elif n_done < spec.n_samples:  # nothing to run: no cluster started
            _run_dask(spec, todo, finish, client, threads, retries)
    finally:
        bar.close()
    elapsed = time.perf_counter() - t0
    table = None
    if root is None:
        pa, _ = _require_pyarrow()
        table = pa.concat_tables([memory[k] for k in sorted(memory)]) if memory else schema.empty_table()
    return elapsed, table


def _run_threads(spec: SweepSpec, todo: Iterator[tuple[int, int]], finish: Callable,
                 threads: int) -> None:
    """Chunks one after another; the next chunk is sampled and prepared while the native
    runner (GIL released) works on the current one."""
    from concurrent.futures import ThreadPoolExecutor

    ex = ThreadPoolExecutor(1, thread_name_prefix="clutchjudder-sweep")
    assert spec.base is not None  # set by SweepSpec.__post_init__
    try:
        pending = None
        for start, stop in todo:
            values = spec.sample(start, stop)
            prep = _prepare_chunk(spec.base, values, stop - start, spec.solver, spec.launch_count,
                                  spec.launches)
            fut = ex.submit(_run_prepared, prep, threads)
            if pending is not None:
                finish(*pending[0], pending[1], pending[2].result())
            pending = ((start, stop), values, fut)
        if pending is not None:
            finish(*pending[0], pending[1], pending[2].result())
    finally:
        ex.shutdown(wait=True, cancel_futures=True)


def _error_result(count: int, exc: BaseException, launches: int | None = None) -> dict[str, Any]:
    return {"status": ["error"] * count, "flag": [type(exc).__name__] * count,
            "message": [f"the task failed on the cluster: {exc}"] * count,
            "steps": np.zeros(count, np.int64),
            "metrics": {k: np.full(count, np.nan) for k in _names(launches)}}


def _start_local_cluster():
    import distributed

    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                       host="127.0.0.1", dashboard_address=None,
                                       silence_logs=logging.ERROR)
    return distributed.Client(cluster), cluster


# How long connecting to a scheduler address may take [s] (assumed: a scheduler that does not
# answer in this time is down or unreachable, and the sweep fails naming it)
DASK_CONNECT_TIMEOUT_S = 30.0


def _connect(address: str):
    """A Client of the scheduler at ``address`` ("tcp://host:port"); SweepError if it does not
    answer in DASK_CONNECT_TIMEOUT_S."""
    import distributed

    try:
        return distributed.Client(address, timeout=DASK_CONNECT_TIMEOUT_S)
    except (OSError, TimeoutError) as e:
        raise SweepError(f"no Dask scheduler answered at {address!r} within "
                         f"{DASK_CONNECT_TIMEOUT_S:g} s: {e}") from None


def _run_dask(spec: SweepSpec, todo: Callable[[int], Iterator[tuple[int, int]]], finish: Callable,
              client: Any, threads: int | None, retries: int | None) -> None:
    """Chunks as tasks on a Dask cluster (``client``: a Client, a scheduler address, or None
    for a LocalCluster started here), a bounded number in flight, sized by
    :func:`dask_chunk_size` unless a chunk size was given. A chunk whose task fails after its
    retries (or whose worker keeps dying) is split in two and resubmitted, down to single
    samples, which are then recorded as errors."""
    try:
        import distributed
    except ImportError:
        raise SweepError("the dask backend needs dask.distributed: pip install 'clutchjudder[dask]' "
                         "(or dask distributed)") from None
    own: tuple[Any, ...] | None = None
    if client is None:
        client, cluster = _start_local_cluster()
        own = (client, cluster)
    elif isinstance(client, str):
        client = _connect(client)
        own = (client,)
    futures: dict[Any, tuple[int, int, dict[str, np.ndarray]]] = {}
    try:
        assert spec.base is not None  # set by SweepSpec.__post_init__
        base_dict = base_to_dict(spec.base, spec.solver, spec.launches)
        token = uuid.uuid4().hex[:12]
        n_threads = sum(client.nthreads().values()) or 1
        # two tasks per thread: the next one waits on the worker while this one runs
        max_in_flight = max(2, 2 * n_threads)
        ranges = todo(dask_chunk_size(spec.n_samples, n_threads))
        ac = distributed.as_completed()

        def submit(start: int, stop: int, values: dict[str, np.ndarray] | None = None) -> None:
            if values is None:
                values = spec.sample(start, stop)
            payload = {nm: v.tolist() for nm, v in values.items()}
            fut = client.submit(_dask_chunk, base_dict, payload, stop - start, threads, spec.launch_count,
                                key=f"clutchjudder-sweep-{token}-{start}-{stop}", retries=retries,
                                pure=False)
            futures[fut] = (start, stop, values)
            ac.add(fut)

        def fill() -> None:
            while len(futures) < max_in_flight:
                nxt = next(ranges, None)
                if nxt is None:
                    return
                submit(*nxt)

        fill()
        for fut in ac:
            start, stop, values = futures.pop(fut)
            try:
                res = fut.result()
            except Exception as e:  # noqa: BLE001 - a chunk that fails never stops the sweep
                if stop - start > 1:
                    mid = (start + stop) // 2
                    _LOG.warning("chunk %d-%d failed on the cluster (%s); splitting it", start, stop, e)
                    submit(start, mid, {k: v[: mid - start] for k, v in values.items()})
                    submit(mid, stop, {k: v[mid - start:] for k, v in values.items()})
                    continue
                res = _error_result(1, e, spec.launch_count)
            finally:
                fut.release()
            finish(start, stop, values, res)
            fill()
    finally:
        if futures:
            try:
                client.cancel(list(futures))
            except Exception:  # noqa: BLE001 - best effort on the way out
                pass
        if own is not None:
            for c in own:
                c.close()
