"""Sweep output folders that cannot be corrupted, bounded sizes and malformed specs.

The lock, the damaged chunks and the kills are exercised with real processes (``python3 -c``
scripts and ``python3 -m clutchjudder sweep``). Short engagements (0-4.6 s at 100 Hz, about
3 ms each) and n = 24 keep this file quick.
"""

import json
import os
import signal
import socket
import subprocess
import sys
import textwrap
import time
import tracemalloc
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from clutchjudder.cli import main
from clutchjudder.sweep import (
    MAX_CHUNK_SIZE,
    MAX_THREADS,
    SweepError,
    SweepResult,
    SweepSpec,
    SweepSpecError,
    SweepWarning,
    sweep,
)

REPO = Path(__file__).resolve().parents[1]
SPEC_TOML = textwrap.dedent("""
    name = "storage"
    n = 24
    seed = {seed}
    [base]
    lining = "B"
    [base.set]
    "solver.t_end" = 4.6
    "solver.output_rate_hz" = 100.0
    [parameters."clutch.max_clamp_load"]
    dist = "uniform"
    low = 5400.0
    high = 6200.0
    [parameters."engagement.release_time"]
    dist = "uniform"
    low = 4.4
    high = 5.2
""")


def write_spec(path: Path, seed: int = 7) -> Path:
    path.write_text(SPEC_TOML.format(seed=seed))
    return path


def table_of(folder) -> dict:
    """The folder's table as column -> numpy array (floats compared bit for bit below)."""
    return {k: np.asarray(v) for k, v in SweepResult.load(folder).table().to_pydict().items()}


def assert_same(a: dict, b: dict) -> None:
    assert list(a) == list(b)
    for k in a:
        if a[k].dtype.kind == "f":
            assert (a[k].view(np.int64) == b[k].view(np.int64)).all(), k
        else:
            assert (a[k] == b[k]).all(), k


@pytest.fixture(scope="module")
def clean(tmp_path_factory):
    """The spec (seed 7) run once into a folder, uninterrupted: the table the others must equal."""
    tmp = tmp_path_factory.mktemp("clean")
    spec_file = write_spec(tmp / "spec.toml")
    sweep(spec_file, threads=2, chunk_size=8, out=tmp / "out")
    return spec_file, table_of(tmp / "out")


def run_script(script: str, *args, **kw) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-c", textwrap.dedent(script), *map(str, args)],
                            cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kw)


def cli(*args, timeout=120) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "clutchjudder", *map(str, args)], cwd=REPO,
                          capture_output=True, text=True, timeout=timeout)


def wait_for(predicate, timeout=60.0, what="condition"):
    t0 = time.monotonic()
    while not predicate():
        if time.monotonic() - t0 > timeout:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.02)


# ---- the lock ---------------------------------------------------------------------------------
RACER = """
    import os, sys, time
    from pathlib import Path
    from clutchjudder.sweep import SweepError, SweepSpec, sweep
    spec_file, out, tmp, i, n_racers = sys.argv[1:6]
    tmp, n_racers = Path(tmp), int(n_racers)
    spec = SweepSpec.from_toml(spec_file)  # everything imported and checked before the start
    (tmp / f"ready-{i}").touch()
    while not (tmp / "go").exists():
        time.sleep(0.001)

    def hold(done, total):  # the winner keeps the lock until every other racer has lost
        t0 = time.monotonic()
        while len(list(tmp.glob("lost-*"))) < n_racers - 1 and time.monotonic() - t0 < 30:
            time.sleep(0.01)

    try:
        sweep(spec, threads=1, chunk_size=8, out=out, callback=hold, progress=False)
    except SweepError as e:
        print(e)
        (tmp / f"lost-{i}").touch()
        sys.exit(3)
    print("won", os.getpid())
"""


def test_racing_sweeps_exactly_one_runs(tmp_path):
    """Two processes with two different specs released at the same instant into one folder:
    one runs, the other fails at once naming it, and the folder holds the winner's sweep
    alone (its sweep.json and its rows)."""
    n = 2
    specs = [write_spec(tmp_path / f"spec{i}.toml", seed=10 + i) for i in range(n)]
    out = tmp_path / "out"
    procs = [run_script(RACER, specs[i], out, tmp_path, i, n) for i in range(n)]
    wait_for(lambda: len(list(tmp_path.glob("ready-*"))) == n, what="the racers to start")
    (tmp_path / "go").touch()
    results = [(p.wait(timeout=120), *p.communicate()) for p in procs]
    codes = [r[0] for r in results]
    assert sorted(codes) == [0, 3], results
    winner = codes.index(0)
    pid = results[winner][1].split()[-1]
    for code, stdout, _ in results:
        if code == 3:
            assert "is locked by another sweep" in stdout and f"pid {pid} " in stdout, stdout
    res = SweepResult.load(out)
    assert res.spec.seed == 10 + winner and res.complete
    ref = sweep(specs[winner], threads=2, chunk_size=5)
    assert_same(table_of(out), {k: np.asarray(v) for k, v in ref.table().to_pydict().items()})
    assert not (out / "sweep.lock").exists()


HOLDER = """
    import sys, time
    from pathlib import Path
    from clutchjudder.sweep import sweep
    spec_file, out, tmp = sys.argv[1], sys.argv[2], Path(sys.argv[3])

    def hold(done, total):
        if done == 8:
            (tmp / "holding").touch()
            while not (tmp / "release").exists():
                time.sleep(0.01)

    sweep(spec_file, threads=1, chunk_size=8, out=out, callback=hold, progress=False)
"""


def test_cli_sweep_into_a_locked_folder_is_one_error_line(clean, tmp_path):
    spec_file, ref = clean
    out = tmp_path / "out"
    holder = run_script(HOLDER, spec_file, out, tmp_path)
    try:
        wait_for(lambda: (tmp_path / "holding").exists() or holder.poll() is not None,
                 what="the first sweep to hold the lock")
        assert holder.poll() is None, holder.communicate()
        info = json.loads((out / "sweep.lock").read_text())
        assert info["pid"] == holder.pid and info["host"] == socket.gethostname()
        t0 = time.monotonic()
        proc = cli("sweep", spec_file, "--out", out, "--no-progress")
        assert proc.returncode == 2, proc.stderr
        assert proc.stderr.startswith("error: ") and proc.stderr.count("\n") == 1, proc.stderr
        assert "is locked by another sweep" in proc.stderr
        assert f"pid {holder.pid} on {socket.gethostname()}" in proc.stderr
        assert time.monotonic() - t0 < 30  # at once, not after the holder finished
        # a resume (and a reader) from this process meets the same lock
        with pytest.raises(SweepError, match=f"is locked by another sweep \\(pid {holder.pid} "):
            sweep(spec_file, out=out, resume=True)
        # the folder is untouched: the holder still has only its first chunk
        assert sorted(p.name for p in (out / "chunks").glob("part-*")) == \
            ["part-000000000000-000000000008.parquet"]
    finally:
        (tmp_path / "release").touch()
        assert holder.wait(timeout=120) == 0, holder.communicate()
    assert_same(table_of(out), ref)
    assert not (out / "sweep.lock").exists()


def dead_pid() -> int:
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait()
    return p.pid


def test_stale_lock_of_a_dead_process_is_taken_over(clean, tmp_path):
    spec_file, ref = clean
    out = tmp_path / "out"
    out.mkdir()
    pid = dead_pid()
    (out / "sweep.lock").write_text(json.dumps({"pid": pid, "host": socket.gethostname(),
                                                "started": "2020-01-01T00:00:00"}))
    proc = cli("sweep", spec_file, "--out", out, "--no-progress", "--threads", 2)
    assert proc.returncode == 0, proc.stderr
    assert f"warning: taking over the stale lock {out / 'sweep.lock'} of pid {pid} " in proc.stderr
    assert_same(table_of(out), ref)
    assert not (out / "sweep.lock").exists()


def test_lock_left_on_another_host_is_not_taken_over(clean, tmp_path):
    """Its pid cannot be checked from here (and flock may not reach across hosts)."""
    spec_file, _ = clean
    out = tmp_path / "out"
    out.mkdir()
    (out / "sweep.lock").write_text(json.dumps({"pid": 1234, "host": "elsewhere.example"}))
    with pytest.raises(SweepError, match="on another host .*pid 1234 on elsewhere.example.*delete"):
        sweep(spec_file, threads=1, out=out)
    assert not (out / "sweep.json").exists()


# ---- damaged chunks ---------------------------------------------------------------------------
MIDDLE = "part-000000000008-000000000016.parquet"


def truncate(path, tmp):
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])


def empty(path, tmp):
    path.write_bytes(b"")


def foreign(path, tmp):
    """The same range from a sweep of another spec (another seed): a readable, whole chunk."""
    other = write_spec(tmp / "other.toml", seed=99)
    sweep(other, threads=2, chunk_size=8, out=tmp / "other")
    path.write_bytes((tmp / "other" / "chunks" / path.name).read_bytes())


def fewer_rows(path, tmp):
    t = pq.read_table(path)
    pq.write_table(t.slice(0, 5), path)  # its metadata (fingerprint) kept


def other_range(path, tmp):
    """Chunk 0-8 under the name 8-16: right fingerprint and row count, wrong index."""
    path.write_bytes(path.with_name("part-000000000000-000000000008.parquet").read_bytes())


@pytest.mark.parametrize("damage,reason", [
    (truncate, "is unreadable"),
    (empty, "is unreadable"),
    (foreign, "was written by another sweep spec"),
    (fewer_rows, "holds 5 rows, not 8"),
    (other_range, "its index column is not 8..15"),
])
def test_damaged_chunk_is_refused_by_readers_and_redone_on_resume(clean, tmp_path, damage, reason):
    spec_file, ref = clean
    out = tmp_path / "out"
    sweep(spec_file, threads=2, chunk_size=8, out=out)
    damage(out / "chunks" / MIDDLE, tmp_path)
    (out / "chunks" / ".tmp-0123abcd.parquet").write_bytes(b"PAR1 half a chunk")
    # a reader never merges or crashes on it: it names the file
    with pytest.raises(SweepError, match=f"{MIDDLE} {reason}.*--resume"):
        SweepResult.load(out)
    with pytest.warns(SweepWarning, match=f"{MIDDLE} {reason}"):
        res = sweep(spec_file, threads=2, chunk_size=8, out=out, resume=True)
    assert res.n_run == 8
    assert_same(table_of(out), ref)
    assert len(list((out / "rejected").iterdir())) == 1  # kept for a look, never read
    assert not list((out / "chunks").glob(".tmp-*"))


def test_cli_resume_redoes_truncated_empty_and_foreign_chunks(clean, tmp_path):
    """The three damages at once, resumed by the command line in a new process."""
    spec_file, ref = clean
    out = tmp_path / "out"
    sweep(spec_file, threads=2, chunk_size=8, out=out)
    names = sorted(p.name for p in (out / "chunks").glob("part-*"))
    for name, damage in zip(names, (truncate, empty, foreign), strict=True):
        damage(out / "chunks" / name, tmp_path)
    proc = cli("sweep", spec_file, "--out", out, "--resume", "--no-progress", "--threads", 2)
    assert proc.returncode == 0, proc.stderr
    warned = [ln for ln in proc.stderr.splitlines() if ln.startswith("warning: ")]
    assert len(warned) == 3, proc.stderr
    for name, reason in zip(names, ("is unreadable", "is unreadable", "another sweep spec"),
                            strict=True):
        assert any(name in w and reason in w for w in warned), (name, proc.stderr)
    assert "ran 24 samples" in proc.stdout
    assert_same(table_of(out), ref)
    assert len(list((out / "rejected").iterdir())) == 3


def test_overlapping_chunks_of_another_chunk_size_are_set_aside(clean, tmp_path):
    """What a concurrent resume with another chunk size used to leave: chunks 5-10 and 10-15
    beside 0-8 and 16-24. Readers refuse; a resume keeps a disjoint set and redoes the gaps."""
    spec_file, ref = clean
    out, other = tmp_path / "out", tmp_path / "other"
    sweep(spec_file, threads=2, chunk_size=8, out=out)
    sweep(spec_file, threads=2, chunk_size=5, out=other)
    (out / "chunks" / MIDDLE).unlink()
    for name in ("part-000000000005-000000000010.parquet", "part-000000000010-000000000015.parquet"):
        (out / "chunks" / name).write_bytes((other / "chunks" / name).read_bytes())
    with pytest.raises(SweepError, match="000005-000000000010.parquet overlaps part-000000000000-0"):
        SweepResult.load(out)
    with pytest.warns(SweepWarning, match="000005-000000000010.parquet overlaps"):
        res = sweep(spec_file, threads=2, chunk_size=8, out=out, resume=True)
    assert res.n_run == 3  # 8-10 and 15-16
    assert_same(table_of(out), ref)


def test_sweep_json_that_does_not_match_its_fingerprint_is_refused(clean, tmp_path):
    spec_file, _ = clean
    out = tmp_path / "out"
    sweep(spec_file, threads=2, chunk_size=8, out=out)
    meta = json.loads((out / "sweep.json").read_text())
    meta["spec"]["seed"] = 8  # another sweep's spec over these rows
    (out / "sweep.json").write_text(json.dumps(meta))
    with pytest.raises(SweepError, match="fingerprint does not match its spec"):
        SweepResult.load(out)
    with pytest.raises(SweepError, match="fingerprint does not match its spec"):
        sweep(spec_file, out=out, resume=True)

def test_cli_sweep_report_refuses_a_damaged_folder_in_one_line(clean, tmp_path, capsys):
    spec_file, _ = clean
    out = tmp_path / "out"
    sweep(spec_file, threads=2, chunk_size=8, out=out)
    truncate(out / "chunks" / MIDDLE, tmp_path)
    assert main(["sweep-report", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and err.count("\n") == 1 and f"{MIDDLE} is unreadable" in err


KILLED = """
    import sys, time
    from clutchjudder.sweep import sweep
    sweep(sys.argv[1], threads=1, chunk_size=4, out=sys.argv[2], progress=False,
          callback=lambda done, total: time.sleep(0.05))
"""


def test_sigkilled_sweep_resumes_to_the_same_table(clean, tmp_path):
    """SIGKILL from outside at whatever point the sweep has reached after two chunks (maybe in
    the middle of writing one), then a resume from the command line."""
    spec_file, ref = clean
    out = tmp_path / "out"
    proc = run_script(KILLED, spec_file, out)
    wait_for(lambda: len(list((out / "chunks").glob("part-*"))) >= 2 or proc.poll() is not None,
             what="two chunks")
    assert proc.poll() is None, proc.communicate()  # still running: killed in the middle
    os.kill(proc.pid, signal.SIGKILL)
    assert proc.wait(timeout=60) == -signal.SIGKILL, proc.communicate()
    done = SweepResult.load(out).n_done
    assert 8 <= done < 24
    with pytest.warns(SweepWarning, match=f"stale lock .* of pid {proc.pid} "):
        res = sweep(spec_file, threads=2, chunk_size=5, out=out, resume=True)
    assert res.n_run == 24 - done
    assert_same(table_of(out), ref)
    assert not list((out / "chunks").glob(".tmp-*"))


# ---- sizes ------------------------------------------------------------------------------------
U = {"dist": "uniform", "low": 5000.0, "high": 6000.0}
U2 = {"clutch.max_clamp_load": U, "clutch.mean_radius": {"dist": "uniform", "low": 0.09, "high": 0.11}}


@pytest.mark.parametrize("spec,field,fragment", [
    ({"design": "factorial", "levels": 10**9, "parameters": U2}, "levels", "[1, 10000]"),
    ({"design": "factorial", "levels": 10_000, "parameters": {**U2, "engagement.release_time":
                                                              {"dist": "uniform", "low": 4.0, "high": 5.0}}},
     "levels", "at most 1,000,000,000"),
    ({"design": "lhs", "n": 10**9, "parameters": U2}, "n", "GiB"),
    ({"design": "saltelli", "n": 3 * 10**8, "parameters": U2}, "n", "at most 1,000,000,000"),
    ({"design": "saltelli", "n": 2**22, "parameters": U2}, "n", "GiB"),
    ({"n": 10**12, "parameters": U2}, "n", "<= 1,000,000,000"),
])
def test_huge_designs_fail_at_once_naming_the_field(spec, field, fragment):
    if spec.get("design") == "saltelli":
        pytest.importorskip("SALib")
    tracemalloc.start()
    t0 = time.perf_counter()
    try:
        with pytest.raises(SweepSpecError) as info:
            SweepSpec.from_dict(spec)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert info.value.field == field and fragment in str(info.value), str(info.value)
    assert time.perf_counter() - t0 < 2.0 and peak < 20 * 2**20


def test_a_random_sweep_of_a_billion_samples_starts_with_flat_memory(tmp_path):
    """The chunk list is generated as it is needed: the first chunk of 1e9 samples is written
    without holding 5e6 ranges (an eager list would be ~500 MB here)."""
    class Stop(Exception):
        pass

    def stop(done, total):
        raise Stop

    spec = SweepSpec(U2, n=10**9, seed=1)
    tracemalloc.start()
    try:
        with pytest.raises(Stop):
            sweep(spec, threads=2, chunk_size=200, out=tmp_path / "big", callback=stop)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 40 * 2**20, peak
    res = SweepResult.load(tmp_path / "big")
    assert res.n_done == 200 and res.spec.n_samples == 10**9


@pytest.mark.parametrize("kw,field", [
    ({"threads": 0}, "threads"), ({"threads": MAX_THREADS + 1}, "threads"),
    ({"threads": 2.0}, "threads"), ({"threads": True}, "threads"),
    ({"chunk_size": MAX_CHUNK_SIZE + 1}, "chunk_size"), ({"chunk_size": "8"}, "chunk_size"),
    ({"retries": -1}, "retries"),
])
def test_runner_sizes_are_bounded(clean, kw, field):
    spec_file, _ = clean
    with pytest.raises(ValueError) as info:
        sweep(spec_file, **kw)
    assert getattr(info.value, "field", None) == field and "must be an integer" in str(info.value)


# ---- malformed specs --------------------------------------------------------------------------
P = {"clutch.max_clamp_load": U}


@pytest.mark.parametrize("spec,field", [
    ({"n": "10", "parameters": P}, "n"),
    ({"n": True, "parameters": P}, "n"),
    ({"n": 10.0, "parameters": P}, "n"),
    ({"n": 10, "seed": "1", "parameters": P}, "seed"),
    ({"n": 10, "seed": 2**200, "parameters": P}, "seed"),
    ({"n": 10, "design": ["random"], "parameters": P}, "design"),
    ({"n": 10, "name": 5, "parameters": P}, "name"),
    ({"n": 10, "second_order": 1, "parameters": P}, "second_order"),
    ({"design": "factorial", "levels": "3", "parameters": P}, "levels"),
    ({"design": "factorial", "levels": {"clutch.max_clamp_load": True}, "parameters": P},
     "levels.clutch.max_clamp_load"),
    ({"design": "factorial", "levels": {"clutch.mean_radius": 3}, "parameters": P},
     "levels.clutch.mean_radius"),
    ({"n": 10, "parameters": 5}, "parameters"),
    ({"n": 10, "parameters": {"clutch.max_clamp_load": 5800.0}}, "parameters.clutch.max_clamp_load"),
    ({"n": 10, "parameters": {"clutch.max_clamp_load": {"dist": ["normal"]}}},
     "parameters.clutch.max_clamp_load.dist"),
    ({"n": 10, "parameters": {"clutch.max_clamp_load": {"dist": "normal", "mean": "5800", "std": 1.0}}},
     "parameters.clutch.max_clamp_load.mean"),
    ({"n": 10, "parameters": {"clutch.max_clamp_load": {"dist": "normal", "mean": 5800.0, "std": True}}},
     "parameters.clutch.max_clamp_load.std"),
    ({"n": 10, "parameters": {"clutch.max_clamp_load": {"dist": "choice", "values": {"a": 1}}}},
     "parameters.clutch.max_clamp_load.values"),
    ({"n": 10, "parameters": {"clutch.max_clamp_load": {"dist": "choice", "values": [True, False]}}},
     "parameters.clutch.max_clamp_load.values"),
    ({"n": 10, "parameters": {"clutch.max_clamp_load": {"dist": "choice", "values": [5000.0, 6000.0],
                                                         "weights": 1.0}}},
     "parameters.clutch.max_clamp_load.weights"),
    ({"n": 10, "parameters": {"": U}}, "parameters."),
    ({"n": 10, "parameters": {"x" * 10**5: U}}, "parameters." + "x" * 40 + "..."),
    ({"n": 10, "parameters": P, "report": 5}, "report"),
    ({"n": 10, "parameters": P, "report": {"metric": "judder_torque"}}, "report.metric"),
    ({"n": 10, "parameters": P, "report": {"metric": 5}}, "report.metric"),
    ({"n": 10, "parameters": P, "report": {"threshold": "7.5"}}, "report.threshold"),
    ({"n": 10, "parameters": P, "report": {"threshold": float("nan")}}, "report.threshold"),
    ({"n": 10, "parameters": P, "report": {"above": 1}}, "report.above"),
    ({"n": 10, "parameters": P, "correlated": 5}, "correlated"),
    ({"n": 10, "parameters": U2, "correlated": [{"names": 5, "correlation": [[1, 0], [0, 1]]}]},
     "correlated.names"),
    ({"n": 10, "parameters": U2, "correlated": [{"names": list(U2), "correlation": [[1, "0.5"],
                                                                                   ["0.5", 1]]}]},
     "correlated.correlation"),
    ({"n": 10, "parameters": U2, "correlated": [{"names": list(U2), "correlation": [[True, 0.5],
                                                                                   [0.5, True]]}]},
     "correlated.correlation"),
    ({"n": 10, "parameters": P, "base": {"lining": 5}}, "base.lining"),
    ({"n": 10, "parameters": P, "base": {"file": 5}}, "base.file"),
    ({"n": 10, "parameters": P, "base": {"file": "/dev/zero"}}, "base.file"),
    ({"n": 10, "parameters": P, "base": {"set": 5}}, "base.set"),
    ({"n": 10, "parameters": P, "base": {"set": {"clutch.mean_radius": "0.1"}}},
     "base.set.clutch.mean_radius"),
    ({"n": 10, "parameters": P, "base": {"set": {"clutch.mean_radius": True}}},
     "base.set.clutch.mean_radius"),
    ({"n": 10, "parameters": P, "base": {"set": {"solver.stability_limit_detection": 1}}},
     "base.set.solver.stability_limit_detection"),
])
def test_malformed_spec_names_the_field(spec, field):
    with pytest.raises(SweepSpecError) as info:
        SweepSpec.from_dict(spec)
    e = info.value
    assert e.field == field, str(e)
    text = str(e)
    assert text.startswith(f"{field} = ") and ": " in text and len(text) < 600, text


def test_a_deeply_nested_value_gives_a_short_message():
    deep: list = []
    x = deep
    for _ in range(5000):
        x.append([])
        x = x[0]
    with pytest.raises(SweepSpecError) as info:
        SweepSpec.from_dict({"n": 10, "parameters": P, "report": {"metric": deep}})
    assert info.value.field == "report.metric" and len(str(info.value)) < 600


@pytest.mark.parametrize("content,fragment", [
    ("n = " + "[" * 2000 + "]" * 2000 + "\n", "spec"),
    ("n = \"10\"\n[parameters.\"clutch.max_clamp_load\"]\ndist = \"uniform\"\nlow = 1.0\nhigh = 2.0\n",
     "n = '10'"),
    ("n = true\n[parameters.\"clutch.max_clamp_load\"]\ndist = \"uniform\"\nlow = 1.0\nhigh = 2.0\n",
     "n = True"),
    ("n = 4\n[parameters.\"clutch.max_clamp_load\"]\ndist = \"uniform\"\nlow = \"1\"\nhigh = 2.0\n",
     "parameters.clutch.max_clamp_load.low = '1'"),
    ("n = 4\n[parameters.\"clutch.max_clamp_load\"]\ndist = \"uniform\"\nlow = 5000.0\nhigh = 6000.0\n"
     "[report]\nmetric = \"judder_torque\"\n", "report.metric = 'judder_torque'"),
    (b"n = 4\n\xff\xfe\n", "UTF-8"),
    ("# " + "x" * (2**20 + 10) + "\n", "at most 1048576"),
])
def test_cli_malformed_toml_spec_is_one_error_line(tmp_path, capsys, content, fragment):
    path = tmp_path / "bad.toml"
    if isinstance(content, bytes):
        path.write_bytes(content)
    else:
        path.write_text(content)
    assert main(["sweep", str(path), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and err.count("\n") == 1 and fragment in err, err
    assert not (tmp_path / "o").exists()


def test_cli_spec_from_a_device_is_refused_before_it_is_read(tmp_path, capsys):
    assert main(["sweep", "/dev/zero", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and err.count("\n") == 1 and "not a regular file" in err


@pytest.mark.parametrize("out,fragment", [
    ("file", "is a file, not a folder"),
    ("file/sub", "cannot create the output folder"),
    ("/sys/clutchjudder-sweep-test", "cannot create the output folder"),
])
def test_cli_sweep_out_that_cannot_be_written_is_one_error_line(clean, tmp_path, capsys, out, fragment):
    spec_file, _ = clean
    (tmp_path / "file").write_text("not a folder")
    target = out if out.startswith("/") else str(tmp_path / out)
    assert main(["sweep", str(spec_file), "--out", target, "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and err.count("\n") == 1 and fragment in err, err
    assert (tmp_path / "file").read_text() == "not a folder"


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into a read-only folder")
def test_cli_sweep_into_a_read_only_folder_is_one_error_line(clean, tmp_path, capsys):
    spec_file, _ = clean
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        assert main(["sweep", str(spec_file), "--out", str(ro / "out")]) == 2
    finally:
        ro.chmod(0o700)
    err = capsys.readouterr().err
    assert err.startswith("error: ") and err.count("\n") == 1


@pytest.mark.parametrize("args,fragment", [
    (["--threshold", "nan"], "--threshold nan: must be a finite number"),
    (["--threshold", "inf"], "--threshold inf: must be a finite number"),
    (["--threshold=-inf"], "--threshold -inf: must be a finite number"),
    (["--confidence", "nan"], "--confidence nan: must be a finite number"),
])
def test_cli_sweep_report_rejects_a_non_finite_threshold(clean, tmp_path, capsys, args, fragment):
    spec_file, _ = clean
    out = tmp_path / "out"
    sweep(spec_file, threads=2, out=out)
    assert main(["sweep-report", str(out), *args]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and err.count("\n") == 1 and fragment in err, err
    assert not (out / "report").exists()


def test_probability_rejects_a_non_finite_threshold(clean, tmp_path):
    spec_file, _ = clean
    res = sweep(spec_file, threads=2)
    for bad in (float("nan"), float("inf"), "7.5", True):
        with pytest.raises(ValueError, match="threshold must be a finite number"):
            res.probability("judder_torque_pp_Nm", bad)


@pytest.mark.parametrize("args,fragment", [
    (["--threads", "0"], "threads = 0: must be an integer >= 1 and <= 1,024"),
    (["--threads", "100000"], "threads = 100000: must be an integer >= 1 and <= 1,024"),
    (["--chunk-size", "1000000"], "chunk_size = 1000000: must be an integer >= 1 and <= 100,000"),
])
def test_cli_sweep_sizes_are_one_error_line(clean, tmp_path, capsys, args, fragment):
    spec_file, _ = clean
    assert main(["sweep", str(spec_file), "--out", str(tmp_path / "o"), "--no-progress", *args]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and err.count("\n") == 1 and fragment in err, err
    assert not (tmp_path / "o" / "sweep.json").exists()
