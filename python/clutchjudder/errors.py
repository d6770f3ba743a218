"""Exceptions raised by clutchjudder."""

from __future__ import annotations

import reprlib
from typing import Any

_SHORT = reprlib.Repr(maxlevel=4, maxtuple=12, maxlist=12, maxdict=8, maxstring=120,
                      maxlong=40, maxother=120)


class ParameterError(ValueError):
    """A parameter is outside its allowed range.

    ``field`` is the dotted parameter name, ``value`` the offending value and ``allowed``
    a description of what is allowed. It is a :class:`ValueError`.
    """

    def __init__(self, field: str, value: Any, allowed: str, unit: str = ""):
        self.field = field
        self.value = value
        self.allowed = allowed
        self.unit = unit
        shown = _SHORT.repr(value)  # a long curve, a deep list or a file's text stays short
        if unit and unit != "-":
            shown += f" {unit}"
        super().__init__(f"{field} = {shown}: {allowed}")


class IntegrationError(RuntimeError):
    """The integrator could not finish the engagement.

    ``flag`` is the failing integrator's flag name: CVODE's (``"CV_TOO_MUCH_WORK"``) in the
    BDF phases; in the Runge-Kutta and exact linear ones ARKODE's name for the same failure
    (``"ARK_TOO_MUCH_WORK"``), as the native code uses ARKODE's numbering; ``code`` its
    number, ``t_reached`` the time reached [s] and ``partial`` the :class:`Result` up to
    that time (the output samples that were reached).
    """

    def __init__(self, flag: str, code: int, t_reached: float, message: str, partial: Any):
        self.flag = flag
        self.code = code
        self.t_reached = t_reached
        self.partial = partial
        solver = "the native integrator" if flag.startswith("ARK_") else "CVODE"
        text = f"{solver} failed with {flag} ({code}) at t = {t_reached:.9g} s"
        if message:
            text += f": {message}"
        super().__init__(text)
