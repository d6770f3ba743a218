"""Stability maps over slip speed, clamp load, mu slope and damping; sensitivities."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from ..errors import ParameterError
from ..topology import COMPLIANCES
from ._criterion import ELEMENTS, _faces_r2, paper_criterion
from ._linearisation import (
    _Chain,
    _undamped_judder_mode,
    along_engagement,
    equivalent_damping,
    friction_damping,
)

if TYPE_CHECKING:

    from ..parameters import ClutchParameters

# The paper's initial slip speed at the mean radius: 1000 rpm at R = 0.1 m [m/s] (MODEL.md 3, 5).


# ==== stability maps =======================================================================
@dataclass(frozen=True, eq=False)
class StabilityMap:
    """The judder mode's growth rate [1/s] over a grid (``growth``, shape (len(y), len(x))),
    with its ``frequency_hz``, the axes ``x``, ``y`` (names/units in ``x_label``/``y_label``),
    ``neutral`` where the friction has no slope (capped), and ``boundary``: the Eq. 2 boundary
    as polylines [(x, y), ...] in the map's coordinates. ``info`` holds the fixed values."""

    kind: str
    x: np.ndarray
    y: np.ndarray
    growth: np.ndarray
    frequency_hz: np.ndarray
    neutral: np.ndarray
    boundary: list[tuple[np.ndarray, np.ndarray]]
    x_label: str
    y_label: str
    info: dict[str, Any]

    def to_dict(self) -> dict[str, Any]:
        return {"kind": self.kind, "x_label": self.x_label, "y_label": self.y_label,
                "x": self.x.tolist(), "y": self.y.tolist(), "growth_rate_per_s": self.growth.tolist(),
                "info": self.info}


def map_slip_load(params: ClutchParameters, slip_speeds: np.ndarray | None = None,
                  clamp_loads: np.ndarray | None = None,
                  damper_stage: str = "drive-2") -> StabilityMap:
    """Growth rate of the judder mode over slip speed v [m/s] x clamp load F_n [N] for
    ``params``' lining and damping, the engine-torque cap applied (capped points have no
    friction slope: ``neutral``). The Eq. 2 boundary uses c = c_eq (:func:`equivalent_damping`):
    F_n = -c_eq / (dmu/dv), or the lines dmu/dv = 0 when the driveline has no damping."""
    p = params
    R, w0 = p.clutch.mean_radius, p.clutch.karnopp_band
    v_top = R * abs(p.initial.flywheel_speed - p.initial.driven_speed)
    v = np.linspace(max(1.05 * R * w0, 0.01 * v_top), v_top, 90) if slip_speeds is None \
        else np.asarray(slip_speeds, dtype=float)
    fn = np.linspace(0.02, 1.0, 70) * p.clutch.max_clamp_load if clamp_loads is None \
        else np.asarray(clamp_loads, dtype=float)
    V, F = np.meshgrid(v, fn)
    c_f, state = friction_damping(p, V.ravel(), F.ravel())
    kd = p.damper.stage_stiffness(damper_stage)
    out = _Chain(p).roots_unique(c_f, np.full(c_f.shape, kd))
    lam = out["judder"].reshape(V.shape)
    c_eq = equivalent_damping(p, damper_stage)
    slope = p.lining.dmu_dv(v)
    boundary: list[tuple[np.ndarray, np.ndarray]] = []
    if c_eq <= 0:
        crit = paper_criterion(p.lining, 0.0, 1.0, v)
        for a, b in crit.unstable_ranges:
            for x in (a, b):
                if v[0] < x < v[-1]:
                    boundary.append((np.array([x, x]), np.array([fn[0], fn[-1]])))
    else:
        with np.errstate(divide="ignore"):
            fb = np.where(slope < 0, -c_eq / slope, np.nan)
        fb = np.where((fb >= fn[0]) & (fb <= fn[-1]), fb, np.nan)
        boundary.append((v, fb))
    return StabilityMap(
        kind="slip_load", x=v, y=fn, growth=lam.real, frequency_hz=lam.imag / (2 * np.pi),
        neutral=(state.reshape(V.shape) == 1), boundary=boundary,
        x_label="slip speed $v$ [m/s]", y_label="clamp load $F_n$ [N]",
        info={"lining": p.lining.name, "equivalent_damping_N_s_per_m": c_eq,
              "damper_stage": damper_stage, "stiffness_reading": p.stiffness_reading,
              "torque_cap_Nm": p.engine.torque_cap})


def map_slope_damping(params: ClutchParameters, slopes: np.ndarray | None = None,
                      dampings: np.ndarray | None = None, clamp_load: float | None = None,
                      element: str = "propeller_shaft",
                      damper_stage: str = "drive-2") -> StabilityMap:
    """Growth rate of the judder mode over dmu/dv [s/m] x damping c [N s/m] at one clamp
    load (default ``clutch.max_clamp_load``), no cap.

    The damping axis is Eq. 2's c: an equivalent translational damping per face at the
    friction radius. It is realised on ``element`` ("interface" across the friction faces,
    or a compliance: "damper", "input_shaft", "propeller_shaft" (default: the judder mode's
    spring), "half_shafts", "tyres") as the torsional damping c_t = c n R^2 phi_disc^2 /
    (phi_i - phi_j)^2 [N m s/rad], whose equivalent damping through the judder mode is c
    (``info["torsional_per_translational"]`` is that factor). The rest of ``params``'
    damping is kept and adds c_rest to Eq. 2's boundary dmu/dv = -(c + c_rest) / F_n.
    """
    if element not in ELEMENTS:
        raise ParameterError("element", element, f"must be one of {ELEMENTS}")
    p = params
    fn = p.clutch.max_clamp_load if clamp_load is None else float(clamp_load)
    if not (math.isfinite(fn) and fn > 0):
        raise ParameterError("clamp_load", clamp_load, "must be finite and > 0", "N")
    x = np.linspace(-0.05, 0.02, 85) if slopes is None else np.asarray(slopes, dtype=float)
    c_top = 1.25 * max(-x.min(), 1e-6) * fn
    y = np.linspace(0.0, c_top, 70) if dampings is None else np.asarray(dampings, dtype=float)
    phi, _ = _undamped_judder_mode(p, damper_stage)
    chain = _Chain(p)
    nr2 = _faces_r2(p)
    extra: dict[int, np.ndarray] = {}
    S, C = np.meshgrid(x, y)
    c_f = nr2 * fn * S.ravel()
    if element == "interface":
        factor = nr2
        c_int = c_f + factor * C.ravel()
    else:
        j = COMPLIANCES.index(element)
        dphi = (chain.D @ phi)[j]
        factor = nr2 * phi[1] ** 2 / dphi ** 2
        # the element's own damping is replaced by the map's value
        extra[j] = factor * C.ravel() - chain.c_elements[j]
        c_int = c_f
    kd = p.damper.stage_stiffness(damper_stage)
    out = chain.roots(chain.stack(c_int, np.full(c_int.shape, kd), extra))
    lam = out["judder"].reshape(S.shape)
    c_rest = equivalent_damping(p, damper_stage) if element == "interface" else \
        equivalent_damping(p, damper_stage, element_damping={element: 0.0})
    boundary = [(-(y + c_rest) / fn, y)]
    return StabilityMap(
        kind="slope_damping", x=x, y=y, growth=lam.real, frequency_hz=lam.imag / (2 * np.pi),
        neutral=np.zeros(S.shape, dtype=bool), boundary=boundary,
        x_label="friction slope $d\\mu/dv$ [s/m]",
        y_label="damping $c$ [N s/m] (equivalent, per face at $R$)",
        info={"lining": p.lining.name, "clamp_load_N": fn, "element": element,
              "torsional_per_translational": factor, "other_damping_N_s_per_m": c_rest,
              "damper_stage": damper_stage, "stiffness_reading": p.stiffness_reading})


# ==== sensitivities ========================================================================
@dataclass(frozen=True, eq=False)
class Sensitivity:
    """Judder metrics against one parameter: ``values`` of ``parameter`` (dotted name), the
    ``metrics`` (name -> array, the keys of :mod:`clutchjudder.metrics` plus
    ``slip_duration_s`` and ``linear_amplification``) and ``label``."""

    parameter: str
    label: str
    values: np.ndarray
    metrics: dict[str, np.ndarray]

    def to_dict(self) -> dict[str, Any]:
        return {"parameter": self.parameter, "label": self.label, "values": self.values.tolist(),
                "metrics": {k: v.tolist() for k, v in self.metrics.items()}}


SENSITIVITY_METRICS = ("judder_torque_pp_Nm", "gearbox_speed_pp_rpm", "vehicle_accel_pp_mps2",
                       "judder_frequency_hz", "lockup_time_s", "flywheel_drop_pct",
                       "energy_dissipated_J", "locked_up")


def sensitivity(params: ClutchParameters, parameter: str, values: Sequence[float],
                label: str | None = None, t_after_release: float = 2.0,
                output_rate_hz: float = 1000.0, progress=None) -> Sensitivity:
    """Simulate ``params`` with ``parameter`` (a dotted name) at each of ``values``; each run
    lasts until ``t_after_release`` [s] after the end of the pedal release. ``label``: the
    axis label (default: the parameter's description, name and unit)."""
    from ..simulate import simulate

    vals = np.asarray(values, dtype=float)
    out: dict[str, list[float]] = {k: [] for k in (*SENSITIVITY_METRICS, "slip_duration_s",
                                                   "linear_amplification",
                                                   "time_unstable_s")}
    for i, value in enumerate(vals):
        p = params.replace(**{parameter: float(value)})
        r = simulate(p, t_end=p.engagement.release_time + t_after_release,
                     output_rate_hz=output_rate_hz)
        m = r.metrics
        for k in SENSITIVITY_METRICS:
            out[k].append(float(m[k]))
        out["slip_duration_s"].append(float(m["lockup_time_s"] - m["contact_time_s"]))
        es = along_engagement(r)
        out["linear_amplification"].append(es.total_amplification)
        out["time_unstable_s"].append(es.time_unstable_s)
        if progress is not None:
            progress(f"{parameter} = {value:g}", i + 1, len(vals))
    if label is None:  # the axis label: the parameter's description and unit
        row = next((d for d in params.describe() if d["name"] == parameter), None)
        label = parameter if row is None else f"{row['doc']} ({parameter}) [{row['unit']}]"
    return Sensitivity(parameter=parameter, label=label, values=vals,
                       metrics={k: np.array(v) for k, v in out.items()})


def release_time_sensitivity(params: ClutchParameters,
                             release_times: Sequence[float] = (1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 8.0, 10.0),
                             **kw) -> Sensitivity:
    """Judder against the driver's pedal release time ``engagement.release_time`` [s]."""
    return sensitivity(params, "engagement.release_time", release_times,
                       label="pedal release time [s]", **kw)


def clamp_load_sensitivity(params: ClutchParameters,
                           fractions: Sequence[float] = (0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0),
                           **kw) -> Sensitivity:
    """Judder against a loss of clamp load: ``clutch.max_clamp_load`` at ``fractions`` of
    ``params``' value (the x axis is the fraction [-])."""
    f_max = params.clutch.max_clamp_load
    s = sensitivity(params, "clutch.max_clamp_load", [f * f_max for f in fractions],
                    label=f"clamp load / {f_max:g} N [-]", **kw)
    return dataclasses.replace(s, values=np.asarray(fractions, dtype=float))
