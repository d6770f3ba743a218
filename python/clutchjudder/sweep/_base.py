"""Constants, size limits and errors of sweeps (shared by every sweep module)."""

from __future__ import annotations

import logging
import re
import reprlib
from typing import Any

from .._common import INDEXED_NAME
from ..errors import ParameterError

DESIGNS: tuple[str, ...] = ("random", "factorial", "lhs", "sobol", "saltelli")
#: Row status: simulated ("ok"), the integrator failed ("failed"), the sampled values are not a valid
#: parameter set ("invalid", a ParameterError) or the batch runner raised ("error").
STATUSES: tuple[str, ...] = ("ok", "failed", "invalid", "error")
FORMAT = "clutchjudder-sweep/2"  # /2: fingerprints in sweep.json and chunks
META_FILE = "sweep.json"
CHUNK_DIR = "chunks"
LOCK_FILE = "sweep.lock"
REJECTED_DIR = "rejected"
_CHUNK_RE = re.compile(r"^part-(\d{12})-(\d{12})\.parquet$")
_FP_KEY = b"clutchjudder.fingerprint"
_RANGE_KEY = b"clutchjudder.range"
_INDEXED = INDEXED_NAME
_U_MIN = 2.0**-54  # unit samples are kept in [_U_MIN, 1 - _U_MIN]: ppf(0) may be infinite
_LOG = logging.getLogger("clutchjudder.sweep")

# ---- limits on every size that comes from a spec or the command line -----------------------
#: Rows of one sweep (n, or the product of a factorial design's levels, or Saltelli's
#: N (2d + 2)). 1e9 samples at ~1 ms each are ~12 CPU-days.
MAX_SAMPLES = 10**9
#: Levels of one factor of a factorial design.
MAX_LEVELS = 10_000
#: Values (rows x parameters) of a design generated whole (Latin hypercube, Saltelli):
#: ~32 bytes per value while it is generated, so 2**25 values are ~1 GiB.
MAX_DESIGN_VALUES = 2**25
_DESIGN_BYTES_PER_VALUE = 32
#: Samples per chunk: ~2 KB per sample while a chunk is prepared, plus its native results.
MAX_CHUNK_SIZE = 100_000
#: Threads of the native batch runner.
MAX_THREADS = 1024
#: Size of a sweep spec file or a base parameter file [bytes].
MAX_SPEC_BYTES = 2**20
_MAX_NAME = 200  # a longer parameter name is unknown (and too long to suggest a close match)
_MAX_SEED = 2**128
_SHORT = reprlib.Repr()
_SHORT.maxlevel, _SHORT.maxstring, _SHORT.maxother, _SHORT.maxlist, _SHORT.maxdict = 3, 80, 80, 8, 8


class SweepSpecError(ParameterError):
    """A sweep specification is invalid. Raised before any sample is simulated.

    A :class:`~clutchjudder.ParameterError` (so a ``ValueError``): ``field`` names the
    offending part of the spec (``"n"``, ``"parameters.clutch.max_clamp_load"``, ...).
    """

    def __init__(self, field: str, value: Any, allowed: str, unit: str = ""):
        # the value as given can be huge or nested thousands deep: never repr it whole
        super().__init__(field, None, allowed, unit)
        self.value = value
        self.args = (f"{field} = {_SHORT.repr(value)}{' ' + unit if unit else ''}: {allowed}",)


class SweepError(RuntimeError):
    """A sweep cannot start or continue (for example its output folder holds another sweep,
    or another process is writing into it)."""


class SweepWarning(UserWarning):
    """Something in a sweep's output folder was repaired: a stale lock taken over, a damaged
    or foreign chunk file moved aside to be redone."""

def _metric_names() -> tuple[str, ...]:
    from ..batch import METRIC_NAMES

    return tuple(METRIC_NAMES)


def _special():
    """scipy.special, imported when a sample is drawn (it is slow to import)."""
    from scipy import special

    return special
