"""Monte-Carlo tolerance sweeps: many engagements with scattered parameters, natively.

A :class:`SweepSpec` is a base parameter set (a paper preset or a user TOML file) plus a
distribution over any parameter by its dotted name (``"clutch.max_clamp_load"``, an element
of a tuple as ``"lining.coefficients[3]"``, or the lining itself by name), optionally
correlated through a Gaussian copula, and a design (random, full-factorial, Latin
hypercube, Sobol, Saltelli). :func:`sweep` simulates every sample with the native batch
runner (:func:`clutchjudder.batch.run_batch`; for a parameter-set base with only plain numbers
swept, :func:`clutchjudder.batch.run_batch_overrides`, the models built in C++: ``_fast``)
on a pool of threads or on a Dask cluster and
returns a :class:`SweepResult`: one row per sample with its index, inputs, status, integrator
flag, message, step count and metrics, written to Parquet in chunk files as they complete.

Reproducibility: sample ``i`` of a random design is drawn from
``numpy.random.SeedSequence(entropy=seed, spawn_key=(i,))``, and a quasi-random design is
generated whole from the seed and indexed into, so the same spec gives the same table
whatever the thread count, chunk size, backend or number of workers, and whatever
interruptions and resumptions happened on the way.

Example::

    from clutchjudder.sweep import SweepSpec, Normal, Uniform, Choice, sweep
    spec = SweepSpec(
        {"clutch.max_clamp_load": Normal(5800.0, 200.0),
         "engagement.release_time": Uniform(2.0, 5.0),
         "lining": Choice(["A", "B", "C", "D"])},
        n=1000, seed=1)
    result = sweep(spec, threads=2, out="sweep_out")
    df = result.to_pandas()

Modules (private; the names are importable from ``clutchjudder.sweep``): ``_base`` (constants,
size limits, errors), ``_distributions``, ``_names`` (parameters by dotted name), ``_spec``
(the specification and its designs), ``_storage`` (the output folder and its lock),
``_runners`` (chunks, threads, Dask) and ``_result`` (:class:`SweepResult`).
"""

from __future__ import annotations

# ruff: noqa: F401  (a re-export module: the names below were public in clutchjudder.sweep)
from ._base import (
    CHUNK_DIR,
    DESIGNS,
    FORMAT,
    LOCK_FILE,
    MAX_CHUNK_SIZE,
    MAX_DESIGN_VALUES,
    MAX_LEVELS,
    MAX_SAMPLES,
    MAX_SPEC_BYTES,
    MAX_THREADS,
    META_FILE,
    REJECTED_DIR,
    STATUSES,
    SweepError,
    SweepSpecError,
    SweepWarning,
)
from ._distributions import (
    Choice,
    CorrelatedGroup,
    Distribution,
    LogNormal,
    Normal,
    TruncNormal,
    Uniform,
    distribution_from_dict,
)
from ._names import (
    apply_values,
)
from ._result import (
    SweepResult,
)
from ._runners import (
    default_chunk_size,
    simulate_chunk,
    sweep,
)
from ._spec import (
    SweepSpec,
    load_sweep_spec,
)
from ._storage import (  # _schema: private, the tests use it
    _schema,
)

__all__ = [
    "DESIGNS", "MAX_CHUNK_SIZE", "MAX_DESIGN_VALUES", "MAX_LEVELS", "MAX_SAMPLES", "MAX_SPEC_BYTES",
    "MAX_THREADS", "STATUSES", "Choice", "CorrelatedGroup", "Distribution", "LogNormal", "Normal",
    "SweepError", "SweepResult", "SweepSpec", "SweepSpecError", "SweepWarning", "TruncNormal",
    "Uniform", "apply_values", "distribution_from_dict", "load_sweep_spec", "sweep",
]
