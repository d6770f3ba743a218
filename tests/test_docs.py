"""The documentation: the site builds with ``mkdocs build --strict`` (a broken reference, a
missing snippet or an undocumented metric fails), and every tutorial notebook runs."""

from __future__ import annotations

import importlib.util
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
TUTORIALS = sorted((ROOT / "docs" / "tutorials").glob("*.ipynb"))
NOTEBOOK_TIMEOUT_S = 120  # per cell; each notebook computes for well under 20 s
NEEDS = {"05-dask-sweep": "distributed", "03-tolerance-sweep": "SALib"}


def _missing(*modules: str) -> list[str]:
    return [m for m in modules if importlib.util.find_spec(m) is None]


def test_mkdocs_build_strict(tmp_path):
    missing = _missing("mkdocs", "material", "mkdocstrings", "mkdocstrings_handlers.python",
                       "mkdocs_jupyter")
    if missing:
        pytest.skip(f"docs tools not installed ({', '.join(missing)}): pip install '.[docs]'")
    site = tmp_path / "site"
    env = dict(os.environ, MPLBACKEND="Agg", NO_MKDOCS_2_WARNING="1")
    proc = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir",
                           str(site)], cwd=ROOT, capture_output=True, text=True, timeout=600,
                          env=env)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    text = (site / "model" / "index.html").read_text()
    assert "inertias.flywheel" in text and "<!-- parameters -->" not in text
    metrics = (site / "metrics" / "index.html").read_text()
    assert "judder_frequency_hz" in metrics
    cli = (site / "cli" / "index.html").read_text()
    assert "sweep-report" in cli and "--lining" in cli
    assert (site / "api" / "index.html").read_text().count("clutchjudder.simulate") > 0
    for nb in TUTORIALS:
        assert (site / "tutorials" / nb.stem / "index.html").is_file(), nb.name


@pytest.mark.parametrize("notebook", TUTORIALS, ids=[p.stem for p in TUTORIALS])
def test_tutorial_runs(notebook, tmp_path):
    missing = _missing("nbformat", "nbclient", "ipykernel")
    if missing:
        pytest.skip(f"notebook tools not installed ({', '.join(missing)}): pip install '.[docs]'")
    need = NEEDS.get(notebook.stem)
    if need and _missing(need):
        pytest.skip(f"{notebook.name} needs {need}")
    import nbformat
    from nbclient import NotebookClient

    nb = nbformat.read(notebook, as_version=4)
    assert all(not c.get("outputs") and c.get("execution_count") is None
               for c in nb.cells if c.cell_type == "code"), "commit notebooks without outputs"
    os.environ.setdefault("MPLBACKEND", "Agg")
    client = NotebookClient(nb, timeout=NOTEBOOK_TIMEOUT_S, kernel_name="python3",
                            resources={"metadata": {"path": str(tmp_path)}})
    start = time.perf_counter()
    client.execute()
    elapsed = time.perf_counter() - start
    errors = [o for c in nb.cells for o in c.get("outputs", []) if o.output_type == "error"]
    assert not errors, json.dumps(errors, default=str)[:2000]
    # compute budget: about 20 s a notebook, kernel start included, with room for a busy machine
    assert elapsed < 90, f"{notebook.name} took {elapsed:.0f} s"


def test_benchmark_page_renders_the_json_it_finds(tmp_path, monkeypatch):
    """The benchmarks page shows what benchmarks/results/*.json hold, or says how to make it."""
    pytest.importorskip("mkdocs")
    spec = importlib.util.spec_from_file_location("docs_hooks", ROOT / "docs" / "hooks.py")
    hooks = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(hooks)
    monkeypatch.setattr(hooks, "RESULTS", tmp_path / "missing")
    assert "No benchmark results" in hooks.benchmark_results()
    monkeypatch.setattr(hooks, "RESULTS", tmp_path)
    native = {"simulate_best_s": 7.5e-4, "core_best_s": 5.25e-4, "steps": 777}
    (tmp_path / "simulate.json").write_text(json.dumps({
        "machine": {"cpus": 2}, "cases": [{"lining": "B", "native": native,
                                           "scipy_lsoda": {"time_s": 0.5}, "ratio_lsoda": 666.0}]}))
    (tmp_path / "sweep.json").write_text(json.dumps({
        "machine": {"cpus": 2}, "throughput": {"runs": {"threads-1": {"samples_per_s": 1234.0}}},
        "memory": [{"n": 1000, "peak_rss_MiB": 321.0}]}))
    (tmp_path / "other.json").write_text(json.dumps({"a": {"b": 4.5}}))
    text = hooks.benchmark_results()
    for needle in ("simulate.json", "0.525", "777", "666", "1234", "321", "`a.b`", "4.5",
                   "(benchmarks/results/sweep.json)"):
        assert needle in text, needle
