"""Griffe extension for the API reference: units in brackets stay text.

The docstrings write units and intervals in brackets, ``[f_min, f_max] [Hz]``, which Markdown
would read as a reference link ``[text][Hz]`` (and mkdocs-autorefs as a cross-reference). A
bracket that follows another bracket group is escaped before rendering.
"""

from __future__ import annotations

import re
from typing import Any

import griffe

_PAIR = re.compile(r"\]([ \t]*)\[")


class UnitBrackets(griffe.Extension):
    def on_object(self, *, obj: griffe.Object, **kwargs: Any) -> None:
        if obj.docstring is not None:
            obj.docstring.value = _PAIR.sub(r"]\1\\[", obj.docstring.value)
