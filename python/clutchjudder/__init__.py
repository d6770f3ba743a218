"""clutchjudder: clutch take-up judder simulation after Centea, Rahnejat & Menday (2001).

The 7-DOF torsional driveline model of the paper, integrated by a C++ core (an exponential
integrator with the linear part exact and the friction torque collocated; fixed-size
Runge-Kutta with ARKODE's tables, or SUNDIALS CVODES BDF, on request), and any other
driveline as data (:mod:`clutchjudder.driveline`: dual-mass flywheels, front-wheel drive,
dual-clutch launches, several clutches). Start with ``simulate(paper_parameters("B"))`` or
``simulate(clutchjudder.driveline.preset("dual-mass-flywheel"))``.
"""

from __future__ import annotations

from importlib.metadata import PackageNotFoundError, version

from .driveline import Driveline, DrivelineBuilder, load_driveline
from .driveline_result import DrivelineResult
from .errors import IntegrationError, ParameterError
from .fileio import load_parameters, save_parameters
from .friction import PAPER_LININGS, FrictionMaterial
from .modes import ModalResult, modes
from .parameters import (
    Clutch,
    ClutchParameters,
    Compliances,
    DamperSpring,
    Engagement,
    Engine,
    Inertias,
    InitialState,
    Shaft,
    SolverOptions,
    Vehicle,
    paper_parameters,
)
from .result import Event, Result, SolverStats
from .simulate import simulate
from .sweep import (
    Choice,
    CorrelatedGroup,
    LogNormal,
    Normal,
    SweepError,
    SweepResult,
    SweepSpec,
    SweepSpecError,
    TruncNormal,
    Uniform,
    load_sweep_spec,
    sweep,
)

try:
    __version__ = version("clutchjudder")
except PackageNotFoundError:  # pragma: no cover - running from a source tree
    __version__ = "0+unknown"

__all__ = [
    "PAPER_LININGS", "Clutch", "ClutchParameters", "Compliances", "DamperSpring", "Engagement",
    "Engine", "Event", "FrictionMaterial", "Inertias", "InitialState", "IntegrationError",
    "ParameterError", "Result", "Shaft", "SolverOptions", "SolverStats", "Vehicle",
    "ModalResult", "load_parameters", "modes", "paper_parameters", "save_parameters", "simulate",
    "Choice", "CorrelatedGroup", "LogNormal", "Normal", "SweepError", "SweepResult", "SweepSpec",
    "SweepSpecError", "TruncNormal", "Uniform", "load_sweep_spec", "sweep",
    "Driveline", "DrivelineBuilder", "DrivelineResult", "load_driveline",
]
