"""TOML load/save of parameter sets, so an engineer can keep their own clutch in a file.

Saved files carry each parameter's unit and source as a comment; loading is strict:
an unknown key is an error naming it.
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path
from typing import Any

from .parameters import ClutchParameters


def load_parameters(path: str | Path) -> ClutchParameters:
    """Read a parameter set from a TOML file (missing keys take the paper's values)."""
    with open(path, "rb") as fh:
        return ClutchParameters.from_dict(tomllib.load(fh))


def save_parameters(params: ClutchParameters, path: str | Path) -> Path:
    """Write ``params`` as TOML with units and sources as comments; returns the path."""
    path = Path(path)
    path.write_text(to_toml(params))
    return path


def to_toml(params: ClutchParameters) -> str:
    notes = {r["name"]: f"[{r['unit']}] {r['doc']}; {r['source']}" for r in params.describe()}
    d = params.to_dict()
    lines = ["# clutchjudder parameter set: SI units (kg m^2, N m/rad, N, m, s, rad, rad/s)", ""]
    for key in ("name", "stiffness_reading"):
        lines.append(f"{key} = {_value(d.pop(key))}")
    _table(lines, [], d, notes)
    return "\n".join(lines) + "\n"


def _table(lines: list[str], path: list[str], d: dict[str, Any], notes: dict[str, str]) -> None:
    scalars = {k: v for k, v in d.items() if not isinstance(v, dict)}
    if path and scalars:
        lines.append("")
        lines.append(f"[{'.'.join(path)}]")
    for k, v in scalars.items():
        note = notes.get(".".join([*path, k]))
        lines.append(f"{k} = {_value(v)}" + (f"  # {note}" if note else ""))
    for k, v in d.items():
        if isinstance(v, dict):
            _table(lines, [*path, k], v, notes)


def _value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        x = float(v)
        if not math.isfinite(x):
            raise ValueError(f"cannot write non-finite value {v!r} to TOML")
        return repr(x)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {type(v).__name__} to TOML")
