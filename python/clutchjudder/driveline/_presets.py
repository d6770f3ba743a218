"""The preset drivelines, TOML files shipped in the package (``presets/<name>.toml``)."""

from __future__ import annotations

from importlib.resources import as_file, files

from ..errors import ParameterError
from ._driveline import Driveline
from ._toml import load_driveline

PRESETS = ("paper", "dual-mass-flywheel", "front-wheel-drive", "dual-clutch-launch")


def preset_path_text(name: str) -> str:
    """The TOML text of a preset."""
    _check(name)
    return files(__package__).joinpath("presets", f"{name}.toml").read_text(encoding="utf-8")


def preset(name: str) -> Driveline:
    """One of :data:`PRESETS`: "paper" (the paper's chain, lining A, equal to
    ``paper_driveline("A")``), "dual-mass-flywheel", "front-wheel-drive", "dual-clutch-launch"."""
    _check(name)
    with as_file(files(__package__).joinpath("presets", f"{name}.toml")) as path:
        return load_driveline(path)


def _check(name: str) -> None:
    if name not in PRESETS:
        raise ParameterError("preset", name, f"must be one of {PRESETS}")
