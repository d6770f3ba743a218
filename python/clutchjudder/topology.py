"""The paper's multibody description (Tables 1-3) as data, and the 7-DOF model derived from it.

Gruebler-Kutzbach (Eq. 9) on Table 1's 21 parts and Table 2's 113 constraints gives 7
degrees of freedom; parts joined by fixed joints rotate as one body, and every inertia
and stiffness is referred to the gearbox input shaft by the square of its ratio (Eqs. 3-4,
MODEL.md 1 and 2.1).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .errors import ParameterError

GEARBOX_RATIO = 3.89  # i_gbx, first gear (Sec. 4.1)
DIFFERENTIAL_RATIO = 4.56  # i_dif: Tables 1 and 3 (the text's 4.11 reproduces neither; MODEL.md 1)

BODIES = ("flywheel", "disc", "hub", "gearbox", "differential", "wheels", "vehicle")
COMPLIANCES = ("damper", "input_shaft", "propeller_shaft", "half_shafts", "tyres")

# The ratio class of a part or element: through nothing, the gearbox, or gearbox and axle.
_RATIO = {"1": lambda ig, idf: 1.0, "gbx": lambda ig, idf: ig, "gbx*dif": lambda ig, idf: ig * idf}


@dataclass(frozen=True)
class Part:
    """A row of Table 1: mass [kg] (information only), inertia [kg m^2], and the body it joins."""

    number: int
    name: str
    mass: float | None
    inertia: float | None
    ratio: str
    body: str | None


@dataclass(frozen=True)
class Constraint:
    """A row of Table 2: a joint between parts I and J removing ``count`` freedoms."""

    number: int
    part_i: str
    part_j: str
    kind: str
    count: int


@dataclass(frozen=True)
class Compliance:
    """A torsional row of Table 3: stiffness [N m/deg] as printed and its ratio class."""

    number: int
    part_i: str
    part_j: str
    stiffness_nm_per_deg: float | None
    ratio: str
    element: str


PARTS: tuple[Part, ...] = (
    Part(1, "crankshaft", 10, 1.0, "1", "flywheel"),
    Part(2, "flywheel", 14.5, 0.25, "1", "flywheel"),
    Part(3, "cover", 1.6, 0.03, "1", "flywheel"),
    Part(4, "pressure_plate", 4.15, 0.04, "1", "flywheel"),
    Part(5, "friction_disc", 1.45, 0.065, "1", "disc"),
    Part(6, "hub", 1, 0.00001, "1", "hub"),
    Part(7, "shaft", 1.5, 0.0025, "1", "hub"),
    Part(8, "gearbox", 20, 0.002, "1", "gearbox"),
    Part(9, "differential", 20, 0.045, "gbx", "differential"),
    Part(10, "wheels", 10, 2.0, "gbx*dif", "wheels"),
    Part(11, "vehicle", 2900, 210.0, "gbx*dif", "vehicle"),
    Part(12, "housing", 10, None, "1", None),
    Part(13, "sleeve", 0.5, None, "1", None),
    Part(14, "bearing", 0.2, None, "1", None),
    Part(15, "lever", 1.5, None, "1", None),
    Part(16, "cable_lvr", 0.2, None, "1", None),
    Part(17, "cable_guide", 0.1, None, "1", None),
    Part(18, "cable_qua", 0.2, None, "1", None),
    Part(19, "quadrant", 0.2, None, "1", None),
    Part(20, "pedal", 1.5, None, "1", None),
    Part(21, "ground", None, None, "1", None),
)

CONSTRAINTS: tuple[Constraint, ...] = (
    Constraint(1, "housing", "ground", "fix", 6),
    Constraint(2, "flywheel", "housing", "revolute", 5),
    Constraint(3, "friction_disc", "flywheel", "inplane", 1),
    Constraint(4, "hub", "friction_disc", "revolute", 5),
    Constraint(5, "hub", "shaft", "translational", 5),
    Constraint(6, "shaft", "housing", "revolute", 5),
    Constraint(7, "gearbox", "shaft", "revolute", 5),
    Constraint(8, "differential", "gearbox", "revolute", 5),
    Constraint(9, "wheels", "differential", "revolute", 5),
    Constraint(10, "vehicle", "wheels", "revolute", 5),
    Constraint(11, "cover", "flywheel", "fix", 6),
    Constraint(12, "pressure_plate", "cover", "translational", 5),
    Constraint(13, "pressure_plate", "bearing", "coupler", 1),
    Constraint(14, "bearing", "sleeve", "translational", 5),
    Constraint(15, "sleeve", "housing", "fix", 6),
    Constraint(16, "bearing", "lever", "curve-curve", 2),
    Constraint(17, "lever", "housing", "cylindrical", 4),
    Constraint(18, "cable_lvr", "lever", "cylindrical", 4),
    Constraint(19, "cable_lvr", "cable_guide", "translational", 5),
    Constraint(20, "cable_guide", "housing", "spherical", 3),
    Constraint(21, "cable_lvr", "cable_qua", "coupler", 1),
    Constraint(22, "cable_qua", "ground", "translational", 5),
    Constraint(23, "cable_qua", "quadrant", "rack-pin", 1),
    Constraint(24, "quadrant", "pedal", "fix", 6),
    Constraint(25, "pedal", "ground", "revolute", 5),
    Constraint(26, "crankshaft", "flywheel", "fix", 6),
    Constraint(27, "pedal", "ground", "motion", 1),
)

# Table 3, torsional rows (the damper's law is Eq. 5, not a single stiffness).
TORSIONAL: tuple[Compliance, ...] = (
    Compliance(1, "hub", "friction_disc", None, "1", "damper"),
    Compliance(2, "gearbox", "shaft", 150.0, "1", "input_shaft"),
    Compliance(3, "differential", "gearbox", 43.5, "gbx", "propeller_shaft"),
    Compliance(4, "wheels", "differential", 270.0, "gbx*dif", "half_shafts"),
    Compliance(5, "vehicle", "wheels", 700.0, "gbx*dif", "tyres"),
)

STIFFNESS_READINGS = ("paper-7hz", "as-printed")


def degrees_of_freedom(n_parts: int | None = None, n_constraints: int | None = None) -> int:
    """Gruebler-Kutzbach count, Eq. 9: DOF = 6 (parts - 1) - constraints."""
    parts = len(PARTS) if n_parts is None else n_parts
    constraints = sum(c.count for c in CONSTRAINTS) if n_constraints is None else n_constraints
    return 6 * (parts - 1) - constraints


def reduced_inertias(
    gearbox_ratio: float = GEARBOX_RATIO, differential_ratio: float = DIFFERENTIAL_RATIO
) -> dict[str, float]:
    """Inertia of each of the 7 bodies referred to the input shaft, J / i^2 (Eqs. 3-4) [kg m^2]."""
    out = dict.fromkeys(BODIES, 0.0)
    for p in PARTS:
        if p.body is not None and p.inertia is not None:
            i = _RATIO[p.ratio](gearbox_ratio, differential_ratio)
            out[p.body] += p.inertia / i**2
    return out


def reduced_stiffnesses(
    reading: str = "paper-7hz",
    gearbox_ratio: float = GEARBOX_RATIO,
    differential_ratio: float = DIFFERENTIAL_RATIO,
) -> dict[str, float]:
    """Shaft stiffnesses referred to the input shaft [N m/rad] under a Table 3 reading.

    ``"paper-7hz"``: every row after the gearbox reduced by 1/i_gbx^2 only (the reading
    that gives the reported 7 Hz); ``"as-printed"``: the square law with each element's
    own ratio (i_gbx i_dif after the differential), consistent with Table 1 (MODEL.md 2.1).
    """
    if reading not in STIFFNESS_READINGS:
        raise ParameterError("stiffness_reading", reading, f"must be one of {STIFFNESS_READINGS}")
    per_deg_to_per_rad = 180.0 / math.pi
    out = {}
    for c in TORSIONAL:
        if c.stiffness_nm_per_deg is None:
            continue
        ratio = c.ratio if reading == "as-printed" else ("1" if c.ratio == "1" else "gbx")
        i = _RATIO[ratio](gearbox_ratio, differential_ratio)
        out[c.element] = c.stiffness_nm_per_deg * per_deg_to_per_rad / i**2
    return out
