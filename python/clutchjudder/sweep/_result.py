"""The result of a sweep: its table, loaded from the output folder, and its analysis."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ._base import STATUSES
from ._spec import SweepSpec
from ._storage import (
    _chunk_path,
    _meta_spec,
    _read_meta,
    _require_pyarrow,
    _rows_fingerprint,
    _scan_chunks,
    _schema,
)


# ---- results -------------------------------------------------------------------------------
class SweepResult:
    """The table of a sweep: one row per sample, ordered by index.

    Columns: ``index``, one per swept parameter (its dotted name), ``status`` (one of
    :data:`STATUSES`), ``flag`` (``SUCCESS``, the solver's flag name, ``ParameterError``...),
    ``message`` (the reason a sample failed, '' when ok), ``steps`` (integrator steps) and the
    metrics of :attr:`Result.metrics` as float64 (NaN where a sample failed; booleans as
    0/1). Backed by the output folder when the sweep had one (read on demand).
    """

    def __init__(self, spec: SweepSpec, *, path: Path | None = None, table: Any = None,
                 elapsed_s: float | None = None, n_run: int | None = None,
                 fingerprint: str | None = None, metric_names: Sequence[str] | None = None):
        self.spec = spec
        self.path = Path(path) if path is not None else None
        self._table = table
        self.elapsed_s = elapsed_s
        self.n_run = n_run
        self._metric_names = tuple(metric_names) if metric_names is not None else None
        self._fingerprint = fingerprint
        self._verified: dict[tuple, bool] = {}  # chunk files checked once (by inode, size, mtime)

    @classmethod
    def load(cls, path: str | Path) -> SweepResult:
        """The result stored in a sweep's output folder (complete or not).

        ``sweep.json`` must match its fingerprint and every chunk file must be a whole chunk
        of this spec: otherwise a :class:`SweepError` names the file (resuming the sweep
        moves a bad chunk aside and runs it again).
        """
        root = Path(path)
        meta = _read_meta(root)
        res = cls(_meta_spec(root, meta), path=root, fingerprint=meta["fingerprint"],
                  metric_names=meta["metrics"])
        res._ranges()  # verify every chunk now, not at the first read
        return res

    @property
    def names(self) -> tuple[str, ...]:
        return self.spec.names

    @property
    def metric_names(self) -> tuple[str, ...]:
        if self._metric_names is None:
            if self.path is not None:
                self._metric_names = tuple(_read_meta(self.path)["metrics"])
            else:
                self._metric_names = tuple(f.name for f in self._table.schema)[len(self.spec.names) + 5:]
        return self._metric_names

    def _ranges(self) -> list[tuple[int, int]]:
        """The verified chunk ranges of the folder (read again: a sweep may be running)."""
        assert self.path is not None  # only a folder's result has chunks (callers check)
        if self._fingerprint is None:
            self._fingerprint = _rows_fingerprint(self.spec.to_dict(), self.metric_names)
        return _scan_chunks(self.path, self._fingerprint, _schema(self.spec, self.metric_names),
                            self.spec.n_samples, repair=False, cache=self._verified)

    @property
    def n_done(self) -> int:
        if self.path is None:
            return self._table.num_rows
        return sum(b - a for a, b in self._ranges())

    @property
    def complete(self) -> bool:
        return self.n_done == self.spec.n_samples

    def table(self, columns: Sequence[str] | None = None):
        """The rows as a ``pyarrow.Table`` (optionally only some columns), by index."""
        pa, pq = _require_pyarrow()
        if self.path is None:
            return self._table if columns is None else self._table.select(list(columns))
        files = [_chunk_path(self.path, a, b) for a, b in self._ranges()]
        cols = None if columns is None else list(columns)
        if not files:
            return _schema(self.spec, self.metric_names).empty_table() if cols is None else \
                _schema(self.spec, self.metric_names).empty_table().select(cols)
        return pa.concat_tables([pq.read_table(f, columns=cols) for f in files])

    def to_pandas(self, columns: Sequence[str] | None = None):
        """The rows as a pandas DataFrame indexed by sample index."""
        cols = None if columns is None else ["index", *[c for c in columns if c != "index"]]
        return self.table(cols).to_pandas().set_index("index")

    def status_counts(self) -> dict[str, int]:
        """Rows per status (every status of :data:`STATUSES`, zero included)."""
        st = self.table(["status"]).column("status").to_pylist()
        return {s: st.count(s) for s in STATUSES}

    def failures(self):
        """The rows that did not simulate, as a DataFrame (status, flag, message, inputs)."""
        df = self.to_pandas([*self.names, "status", "flag", "message"])
        return df[df["status"] != "ok"]

    def metric(self, name: str) -> np.ndarray:
        """One metric column as a float64 array, by sample index."""
        return self.table([name]).column(name).to_numpy()

    def probability(self, metric: str, threshold: float, **kwargs: Any):
        """Share of samples with ``metric`` above ``threshold``, with a confidence interval
        (see :func:`clutchjudder.sweep_analysis.probability`)."""
        from ..sweep_analysis import probability

        return probability(self, metric, threshold, **kwargs)

    def report(self, out: str | Path | None = None, **kwargs: Any) -> Path:
        """Write figures and a Markdown summary (see :func:`clutchjudder.sweep_analysis.write_report`)."""
        from ..sweep_analysis import write_report

        return write_report(self, out=out, **kwargs)

    def __len__(self) -> int:
        return self.n_done

    def __repr__(self) -> str:
        where = f" in {self.path}" if self.path is not None else ""
        return (f"<SweepResult {self.spec.name!r}: {self.n_done}/{self.spec.n_samples} samples, "
                f"design {self.spec.design}{where}>")
