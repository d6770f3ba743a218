"""TOML load/save of parameter sets, so an engineer can keep their own clutch in a file.

Saved files carry each parameter's unit and source as a comment; loading is strict:
an unknown key is an error naming it. A file is read only up to :data:`MAX_FILE_BYTES`
(1 MiB; a saved parameter set is about 6 kB) and may nest tables and arrays at most
:data:`MAX_NESTING` levels deep (a parameter set needs 4), so ``/dev/zero`` or a
generated file cannot exhaust memory or the parser's recursion.
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path
from typing import Any

from .errors import ParameterError
from .parameters import ClutchParameters

MAX_FILE_BYTES = 1 << 20  # 1 MiB
MAX_NESTING = 8  # levels of tables and arrays below the top level


def load_parameters(path: str | Path) -> ClutchParameters:
    """Read a parameter set from a TOML file (missing keys take the paper's values).

    Raises :class:`ParameterError` for a file over 1 MiB, not UTF-8, nested more than 8
    levels or holding a bad value, ``tomllib.TOMLDecodeError`` for bad syntax and
    ``OSError`` when it cannot be read.
    """
    return ClutchParameters.from_dict(read_toml(path, "parameter file"))


def read_toml(path: str | Path, what: str = "TOML file") -> dict[str, Any]:
    """Parse a TOML file of at most MAX_FILE_BYTES, nested at most MAX_NESTING levels."""
    with open(path, "rb") as fh:
        data = fh.read(MAX_FILE_BYTES + 1)  # never more: the file may be /dev/zero
    if len(data) > MAX_FILE_BYTES:
        raise ParameterError(what, str(path), f"must be at most {MAX_FILE_BYTES} bytes (1 MiB)")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as e:
        raise ParameterError(what, str(path), f"must be UTF-8 text (byte {e.start} is not)") \
            from None
    try:
        doc = tomllib.loads(text)
    except RecursionError:  # [[[[... deep enough to exhaust the parser's recursion
        raise ParameterError(what, str(path), f"must nest at most {MAX_NESTING} levels") \
            from None
    except tomllib.TOMLDecodeError:
        raise
    except ValueError:  # an integer of more than 4300 digits: Python will not convert it
        raise ParameterError(what, str(path), "must hold integers of at most 4300 digits") \
            from None
    _check_nesting(doc, what)
    return doc


def _check_nesting(doc: dict[str, Any], what: str) -> None:
    """ParameterError naming the first key path nested deeper than MAX_NESTING (iterative:
    a dotted key a.b.c... of 1,000 parts parses without recursion and must not recurse here)."""
    stack: list[tuple[Any, str, int]] = [(doc, "", 0)]  # (node, its key path, depth)
    while stack:
        node, path, depth = stack.pop()
        if depth > MAX_NESTING:
            raise ParameterError(path, f"{what} nested deeper than {MAX_NESTING} levels",
                                 f"a {what} nests tables and arrays at most {MAX_NESTING} levels")
        if isinstance(node, dict):
            stack.extend((v, f"{path}.{k}" if path else str(k), depth + 1) for k, v in node.items())
        elif isinstance(node, list):
            stack.extend((v, f"{path}[{i}]", depth + 1) for i, v in enumerate(node))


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
    if isinstance(v, int):  # the integer solver options stay integers
        return str(v)
    if isinstance(v, float):
        x = float(v)
        if not math.isfinite(x):
            raise ValueError(f"cannot write non-finite value {v!r} to TOML")
        return repr(x)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {type(v).__name__} to TOML")
