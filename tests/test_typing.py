"""The package type-checks: mypy with the configuration in pyproject.toml ([tool.mypy])."""

import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


@pytest.mark.skipif(importlib.util.find_spec("mypy") is None, reason="mypy is not installed")
def test_mypy_passes():
    p = subprocess.run([sys.executable, "-m", "mypy"], cwd=REPO, capture_output=True, text=True,
                       timeout=600)
    assert p.returncode == 0, p.stdout + p.stderr


def test_package_ships_its_types():
    pkg = REPO / "python" / "clutchjudder"
    assert (pkg / "py.typed").is_file() and (pkg / "_core.pyi").is_file()


def test_core_stub_names_what_the_core_exports():
    import clutchjudder._core as core

    stub = (REPO / "python" / "clutchjudder" / "_core.pyi").read_text()
    exported = [n for n in dir(core) if not n.startswith("_")]
    missing = [n for n in exported if n not in stub]
    assert not missing, f"_core.pyi lacks {missing}"
