"""The output folder of a sweep: Parquet chunks, metadata, fingerprints, the folder lock."""

from __future__ import annotations

import json
import os
import time
import uuid
import warnings
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ParameterError
from ._base import (
    _CHUNK_RE,
    _FP_KEY,
    _RANGE_KEY,
    CHUNK_DIR,
    FORMAT,
    LOCK_FILE,
    MAX_SPEC_BYTES,
    META_FILE,
    REJECTED_DIR,
    SweepError,
    SweepWarning,
)
from ._spec import SweepSpec


# ---- the output folder ---------------------------------------------------------------------
def _require_pyarrow():
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        raise SweepError("sweep results are written with pyarrow: pip install pyarrow") from None
    return pa, pq


def _schema(spec: SweepSpec, metric_names: Sequence[str]):
    pa, _ = _require_pyarrow()
    cols = [pa.field("index", pa.int64())]
    for nm, d in spec.parameters.items():
        cols.append(pa.field(nm, pa.float64() if d.numeric else pa.string()))
    cols += [pa.field("status", pa.string()), pa.field("flag", pa.string()),
             pa.field("message", pa.string()), pa.field("steps", pa.int64())]
    cols += [pa.field(m, pa.float64()) for m in metric_names]
    return pa.schema(cols)


def _chunk_table(schema, start: int, stop: int, values: Mapping[str, np.ndarray],
                 res: Mapping[str, Any]):
    pa, _ = _require_pyarrow()
    data: dict[str, Any] = {"index": np.arange(start, stop, dtype=np.int64)}
    for nm, v in values.items():
        data[nm] = v.astype(float) if v.dtype != object else [str(x) for x in v]
    data.update(status=res["status"], flag=res["flag"], message=res["message"], steps=res["steps"])
    for f in schema:
        if f.name not in data:
            data[f.name] = res["metrics"].get(f.name, np.full(stop - start, np.nan))
    return pa.Table.from_pydict({f.name: data[f.name] for f in schema}, schema=schema)


def _chunk_path(root: Path, start: int, stop: int) -> Path:
    return root / CHUNK_DIR / f"part-{start:012d}-{stop:012d}.parquet"


def _rows_fingerprint(spec_dict: Mapping[str, Any], metric_names: Sequence[str]) -> str:
    """sha256 of what fixes a sweep's rows: its spec but the name and the report table (and a
    random design's n: sample i depends on i alone), the metric columns and the format.
    Stored in sweep.json and in every chunk file."""
    import hashlib

    d = json.loads(json.dumps(dict(spec_dict), allow_nan=True))
    loose = {"name", "report"} | ({"n"} if d.get("design") == "random" else set())
    key = {"format": FORMAT, "spec": {k: v for k, v in d.items() if k not in loose},
           "metrics": list(metric_names)}
    return hashlib.sha256(json.dumps(key, sort_keys=True, allow_nan=True).encode()).hexdigest()


def _fsync_dir(folder: Path) -> None:
    """Make a rename in ``folder`` durable (best effort: not every platform can)."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _write_chunk(root: Path, start: int, stop: int, table, fingerprint: str) -> None:
    """Write a chunk atomically: a temporary file in the same folder, fsync, rename. A reader
    or a resume sees the whole chunk or none of it."""
    _, pq = _require_pyarrow()
    final = _chunk_path(root, start, stop)
    tmp = final.with_name(f".tmp-{uuid.uuid4().hex}.parquet")
    table = table.replace_schema_metadata({_FP_KEY: fingerprint, _RANGE_KEY: f"{start}-{stop}"})
    try:
        pq.write_table(table, tmp, compression="zstd")
        fd = os.open(tmp, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
        os.replace(tmp, final)
    except OSError as e:
        tmp.unlink(missing_ok=True)
        raise SweepError(f"cannot write {final}: {e.strerror or e}") from None
    _fsync_dir(final.parent)


def _check_chunk(path: Path, start: int, stop: int, fingerprint: str, schema,
                 n_samples: int) -> str | None:
    """Why a chunk file cannot be used (None if it can): its footer, fingerprint, columns,
    row count and index column, which must be exactly start, ..., stop - 1."""
    pa, pq = _require_pyarrow()
    if not 0 <= start < stop <= n_samples:
        return f"its range {start}-{stop} is not inside the sweep's 0-{n_samples}"
    try:
        with pq.ParquetFile(path) as pf:
            meta = pf.schema_arrow.metadata or {}
            if _FP_KEY not in meta:
                return "has no sweep fingerprint (not written by this sweep)"
            if meta[_FP_KEY] != fingerprint.encode():
                return "was written by another sweep spec (its fingerprint differs)"
            if not pf.schema_arrow.equals(schema):
                return "has other columns than this sweep"
            if pf.metadata.num_rows != stop - start:
                return f"holds {pf.metadata.num_rows} rows, not {stop - start}"
            index = pf.read(columns=["index"]).column("index").to_numpy()
    except (OSError, ValueError, pa.ArrowException) as e:
        return f"is unreadable ({type(e).__name__}: {e})"
    if not np.array_equal(index, np.arange(start, stop)):
        return f"its index column is not {start}..{stop - 1}"
    return None


def _set_aside(root: Path, path: Path, reason: str) -> None:
    """Move a chunk that cannot be used to root/rejected/ (kept for a look, never read)."""
    folder = root / REJECTED_DIR
    folder.mkdir(exist_ok=True)
    dest = folder / f"{path.stem}.{uuid.uuid4().hex[:8]}{path.suffix}"
    os.replace(path, dest)
    warnings.warn(f"{path} {reason}; moved to {dest}, its samples are run again",
                  SweepWarning, stacklevel=5)


def _scan_chunks(root: Path, fingerprint: str, schema, n_samples: int, *, repair: bool,
                 cache: dict | None = None) -> list[tuple[int, int]]:
    """The verified chunk ranges in ``root``, sorted and disjoint.

    With ``repair`` (the lock holder, on resume): leftover temporary files are removed, a
    bad chunk (unreadable, empty, truncated, wrong rows or index, another spec's) and one
    that overlaps a kept chunk are moved aside with a :class:`SweepWarning`. Without it (a
    reader): a :class:`SweepError` naming the file. ``cache`` remembers files already
    verified (by inode, size and mtime) so a reader checks each file once.
    """
    folder = root / CHUNK_DIR
    if not folder.is_dir():
        return []
    found = []
    for p in folder.iterdir():
        m = _CHUNK_RE.match(p.name)
        if m:
            found.append((int(m[1]), -int(m[2]), p))  # the longest first at equal starts
        elif repair and p.name.startswith(".tmp-"):
            p.unlink(missing_ok=True)  # a write that was interrupted
    if repair:
        for p in root.glob(f".tmp-*-{META_FILE}"):
            p.unlink(missing_ok=True)
    found.sort()
    kept: list[tuple[int, int, Path]] = []
    for a, neg_b, p in found:
        b = -neg_b
        try:
            st = p.stat()
        except FileNotFoundError:  # moved aside by a resume since it was listed
            continue
        sig = (p.name, st.st_ino, st.st_size, st.st_mtime_ns)
        reason = None if cache is not None and cache.get(sig) else \
            _check_chunk(p, a, b, fingerprint, schema, n_samples)
        if reason is None and kept and a < kept[-1][1]:
            reason = f"overlaps {kept[-1][2].name} (written with another chunk size?)"
        if reason is not None:
            if not repair:
                raise SweepError(f"{p} {reason}; resume the sweep (--resume) to redo it")
            _set_aside(root, p, reason)
            continue
        if cache is not None:
            cache[sig] = True
        kept.append((a, b, p))
    return [(a, b) for a, b, _ in kept]


def _todo(done: list[tuple[int, int]], n: int, chunk: int) -> Iterator[tuple[int, int]]:
    """The ranges still to run, cut at multiples of ``chunk``; generated as they are
    needed (a sweep of 1e9 samples does not hold 1e6 ranges)."""
    pos = 0
    for a, b in [*done, (n, n)]:
        s = pos
        while s < a:
            e = min(a, (s // chunk + 1) * chunk)
            yield s, e
            s = e
        pos = max(pos, b)


def _write_meta(root: Path, spec: SweepSpec, metric_names: Sequence[str], fingerprint: str) -> None:
    from .. import __version__

    meta = {"format": FORMAT, "spec": spec.to_dict(), "fingerprint": fingerprint,
            "n_samples": spec.n_samples, "inputs": list(spec.names), "metrics": list(metric_names),
            "clutchjudder": __version__, "created": time.strftime("%Y-%m-%dT%H:%M:%S%z")}
    tmp = root / f".tmp-{uuid.uuid4().hex}-{META_FILE}"
    try:
        with open(tmp, "w") as fh:
            fh.write(json.dumps(meta, indent=1, allow_nan=True) + "\n")
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, root / META_FILE)
    except OSError as e:
        tmp.unlink(missing_ok=True)
        raise SweepError(f"cannot write {root / META_FILE}: {e.strerror or e}") from None
    _fsync_dir(root)


def _read_meta(root: Path) -> dict[str, Any]:
    path = Path(root) / META_FILE
    try:
        if path.stat().st_size > MAX_SPEC_BYTES + 2**20:
            raise SweepError(f"{path} is too large to be a sweep's {META_FILE}")
        meta = json.loads(path.read_text())
    except FileNotFoundError:
        raise SweepError(f"{root}: no {META_FILE}; not a sweep output folder") from None
    except (OSError, ValueError, RecursionError) as e:
        raise SweepError(f"{path} is unreadable ({type(e).__name__}: {e})") from None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        got = meta.get("format") if isinstance(meta, dict) else None
        hint = " (written by an older clutchjudder without chunk fingerprints: run the sweep " \
            "again into a new folder)" if got == "clutchjudder-sweep/1" else ""
        raise SweepError(f"{path}: unknown sweep format {got!r}{hint}")
    for key in ("spec", "fingerprint", "metrics"):
        if key not in meta:
            raise SweepError(f"{path} has no {key!r}; not a complete {META_FILE}")
    return meta


def _meta_spec(root: Path, meta: Mapping[str, Any]) -> SweepSpec:
    """The spec stored in ``sweep.json``, checked against the fingerprint stored beside it."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # its warnings were shown when the sweep started
            spec = SweepSpec.from_dict(meta["spec"])
    except (ParameterError, TypeError, ValueError) as e:
        raise SweepError(f"{root / META_FILE}: its spec is invalid ({e})") from None
    if _rows_fingerprint(spec.to_dict(), meta["metrics"]) != meta["fingerprint"]:
        raise SweepError(f"{root / META_FILE}: its fingerprint does not match its spec (edited, "
                         "or written by another clutchjudder version)")
    return spec


def _prepare_out(root: Path, spec: SweepSpec, resume: bool, metric_names: Sequence[str],
                 fingerprint: str, schema) -> list[tuple[int, int]]:
    """Check (or write) sweep.json and verify the chunks; runs under the folder's lock."""
    if (root / META_FILE).exists():
        if not resume:
            raise SweepError(f"{root} already holds a sweep; resume it (resume=True, --resume) or "
                             "write to a new folder")
        stored = _read_meta(root)
        old = _meta_spec(root, stored)
        if list(stored["metrics"]) != list(metric_names):
            raise SweepError(f"{root} was written with other metrics {stored['metrics']}")
        if stored["fingerprint"] != fingerprint:
            raise SweepError(f"{root} holds a different sweep (its {META_FILE} spec differs); it "
                             "cannot be resumed with this spec")
        assert spec.n is not None and old.n is not None  # checked specs: n is set
        if spec.design == "random" and spec.n < old.n:
            raise SweepError(f"{root} holds {old.n} samples of this sweep; a resumed random sweep "
                             f"may grow but not shrink (n = {spec.n})")
        if stored["spec"] != json.loads(json.dumps(spec.to_dict(), allow_nan=True)):
            _write_meta(root, spec, metric_names, fingerprint)  # a new name, report or n
    else:
        if any(_CHUNK_RE.match(p.name) for p in (root / CHUNK_DIR).iterdir()):
            raise SweepError(f"{root / CHUNK_DIR} holds chunk files but there is no {META_FILE}")
        _write_meta(root, spec, metric_names, fingerprint)
    return _scan_chunks(root, fingerprint, schema, spec.n_samples, repair=True)


# ---- the folder lock -----------------------------------------------------------------------
def _pid_alive(pid: int) -> bool:
    """Whether process ``pid`` runs on this host (a zombie, killed but not reaped, does not)."""
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's process
        return True
    except (OverflowError, ValueError):
        return False
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        return True
    return state not in ("Z", "X")


def _lock_owner(text: str) -> dict[str, Any] | None:
    try:
        info = json.loads(text)
    except ValueError:
        return None
    if not isinstance(info, dict) or not isinstance(info.get("pid"), int) or \
            isinstance(info.get("pid"), bool) or not isinstance(info.get("host"), str):
        return None
    return info


def _describe_owner(info: Mapping[str, Any] | None) -> str:
    if info is None:
        return "another process"
    return f"pid {info['pid']} on {info['host']}, started {info.get('started', '?')}"


class _FolderLock:
    """An exclusive lock on a sweep folder, held for the whole run.

    ``fcntl.flock`` on ``root/sweep.lock`` decides who wins (the kernel lets one process
    have it and drops it when that process dies, however it dies); the file records the
    owner's pid, host and start time for the message a second sweep gets, and so that a
    lock file left by a dead process is reported when it is taken over. Where flock is not
    available the recorded pid alone decides.
    """

    def __init__(self, path: Path, fd: int):
        self.path, self.fd = path, fd

    @classmethod
    def acquire(cls, root: Path) -> _FolderLock:
        path = root / LOCK_FILE
        host = _hostname()
        for _ in range(100):
            try:
                fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
            except OSError as e:
                raise SweepError(f"cannot write to the output folder {root}: "
                                 f"{e.strerror or e}") from None
            flocked = True
            try:
                import fcntl

                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except (BlockingIOError, PermissionError):
                os.close(fd)
                raise SweepError(cls._held_message(root, path)) from None
            except (ImportError, OSError):  # no flock here: the recorded pid decides
                flocked = False
            # the previous owner unlinks the file on release: if it did so between our open
            # and our flock, we hold a lock on a file nobody else will open; start again
            try:
                same = os.stat(path).st_ino == os.fstat(fd).st_ino
            except FileNotFoundError:
                same = False
            if not same:
                os.close(fd)
                continue
            lock = cls(path, fd)
            try:
                lock._take_over(root, host, flocked)
                lock._write_owner(host)
            except BaseException:
                os.close(fd)
                raise
            return lock
        raise SweepError(f"could not lock {path}: it keeps being replaced")

    @staticmethod
    def _held_message(root: Path, path: Path) -> str:
        # the winner writes its pid just after it locks: wait briefly for it, so the message
        # names the process that holds the lock rather than a dead one before it
        info = None
        for _ in range(20):
            try:
                info = _lock_owner(path.read_text())
            except OSError:
                info = None
            if info is not None and (info.get("host") != _hostname() or _pid_alive(info["pid"])):
                break
            time.sleep(0.025)
        return (f"{root} is locked by another sweep ({_describe_owner(info)}; lock file {path}); "
                "wait for it to finish or write to another folder")

    def _take_over(self, root: Path, host: str, flocked: bool) -> None:
        text = os.pread(self.fd, 4096, 0).decode("utf-8", "replace")
        if not text.strip():
            return
        info = _lock_owner(text)
        if info is None:
            warnings.warn(f"{self.path} was unreadable; taking the lock over", SweepWarning,
                          stacklevel=4)
            return
        if info["host"] != host:
            # a process on another machine: flock may not reach across a network file system
            # and its pid cannot be checked from here
            raise SweepError(f"{root} is locked by a sweep on another host "
                             f"({_describe_owner(info)}); if it is no longer running, delete "
                             f"{self.path}")
        if _pid_alive(info["pid"]) and info["pid"] != os.getpid():
            if not flocked:
                raise SweepError(f"{root} is locked by another sweep ({_describe_owner(info)}; "
                                 f"lock file {self.path}); wait for it to finish or write to "
                                 "another folder")
            warnings.warn(f"{self.path} names pid {info['pid']}, which runs but does not hold the "
                          "lock (its pid was reused); taking the lock over", SweepWarning,
                          stacklevel=4)
        else:
            warnings.warn(f"taking over the stale lock {self.path} of {_describe_owner(info)}, "
                          "which is no longer running", SweepWarning, stacklevel=4)

    def _write_owner(self, host: str) -> None:
        info = {"pid": os.getpid(), "host": host, "started": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
                "started_unix": time.time()}
        data = (json.dumps(info) + "\n").encode()
        os.ftruncate(self.fd, 0)
        os.pwrite(self.fd, data, 0)
        os.fsync(self.fd)

    def release(self) -> None:
        """Remove the lock file, then drop the lock (a process waiting on the old file sees
        it was replaced and opens the new one)."""
        try:
            if os.stat(self.path).st_ino == os.fstat(self.fd).st_ino:
                os.unlink(self.path)
        except OSError:
            pass
        finally:
            os.close(self.fd)


def _hostname() -> str:
    import socket

    return socket.gethostname()


def _open_out(out: str | Path) -> Path:
    """The output folder, created; a one-line :class:`SweepError` if it cannot be."""
    root = Path(out)
    if root.exists() and not root.is_dir():
        raise SweepError(f"the output folder {root} is a file, not a folder")
    try:
        root.mkdir(parents=True, exist_ok=True)
        (root / CHUNK_DIR).mkdir(exist_ok=True)
    except OSError as e:
        raise SweepError(f"cannot create the output folder {root}: {e.strerror or e}") from None
    if not os.access(root, os.W_OK) or not os.access(root / CHUNK_DIR, os.W_OK):
        raise SweepError(f"cannot write to the output folder {root}")
    return root
