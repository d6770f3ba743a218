"""Engagement figures in the layout of the paper's Figs. 4-8.

``plot_engagement(result)`` draws four panels sharing the time axis:

- the flywheel speed and the driven speeds (disc, gearbox, vehicle; all referred to the
  gearbox input shaft) [rpm], with the clamp load F_n [N] on a right-hand axis;
- the slip speed omega = flywheel - disc [rpm] on a symmetric log scale, with the Karnopp
  band +-omega0 and each re-slip after lock-up (a red band and a marker at its start);
- the friction torque M_f, the propeller-shaft torque and the dynamic propeller-shaft
  torque (:func:`clutchjudder.metrics.dynamic_propshaft_torque`) [N m];
- the vehicle's fore-aft acceleration and its dynamic part (the signal of
  ``vehicle_accel_pp_mps2``) [m/s^2].

The metrics' slip window (cushion contact to lock-up, or to t_end) is shaded on every panel,
cushion contact and lock-up are vertical lines, and a text box gives the key judder metrics.
Only the object-oriented matplotlib API is used (no pyplot), so figures can be made headless
in any process; :func:`save_figure` renders with the Agg canvas.

Each plotted line carries a ``gid`` (``"speed.flywheel"``, ``"clamp_load"``, ``"slip_speed"``,
``"torque.friction"``, ``"vehicle_acceleration"``, ...; the shaded spans ``"metric_window"``
and ``"reslip"``) and holds exactly the result's samples in the plotted time
range, so a figure can be checked against the result it shows.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from matplotlib.figure import Figure

from .metrics import RAD_S_TO_RPM, dynamic_propshaft_torque

if TYPE_CHECKING:
    from . import Result  # type-only, via the package: Result.plot imports this module

# (body, legend label, colour, line style, width) for the speed panel.
_SPEEDS = (
    ("flywheel", "flywheel", "black", "-", 1.6),
    ("disc", "disc", "tab:red", "-", 1.2),
    ("gearbox", "gearbox", "tab:blue", "-", 1.0),
    ("vehicle", "vehicle", "tab:green", "--", 1.2),
)
_CLAMP_COLOUR = "0.45"
LEAD_TIME_S = 0.1  # default plot start before cushion contact [s]


def default_time_range(result: Result) -> tuple[float, float]:
    """From LEAD_TIME_S before cushion contact to the end of the run [s]."""
    t = result.t
    start = result.contact_time - LEAD_TIME_S
    if not math.isfinite(start) or start >= t[-1]:
        start = t[0]
    return max(float(t[0]), start), float(t[-1])


def reslip_intervals(result: Result) -> list[tuple[float, float]]:
    """The re-slips of ``result.metrics["reslips"]`` as (start, end) times [s].

    The core's definition (:mod:`clutchjudder.metrics`), from the events: a slip interval after
    lock-up runs from a "slip" event to the next "lock_up" (or t_end); a return to the band
    shorter than ``RESLIP_MIN_DURATION_S`` does not end it, and an interval shorter than that
    is not a re-slip.
    """
    from .metrics import RESLIP_MIN_DURATION_S as d_min

    t_lock = result.lockup_time
    if not math.isfinite(t_lock):
        return []
    merged: list[list[float]] = []
    start = None
    for e in result.events:
        if not e.t > t_lock:
            continue
        if e.kind == "slip" and start is None:
            if merged and e.t - merged[-1][1] < d_min:
                start = merged.pop()[0]  # back in the band too briefly: the interval goes on
            else:
                start = e.t
        elif e.kind == "lock_up" and start is not None:
            merged.append([start, e.t])
            start = None
    if start is not None:
        merged.append([start, float(result.t[-1])])
    return [(a, b) for a, b in merged if b - a >= d_min]


def metric_window(result: Result) -> tuple[float, float]:
    """The slip window of the metrics: (cushion contact, lock-up or t_end) [s]."""
    t_lock = result.lockup_time
    return float(result.contact_time), float(t_lock if math.isfinite(t_lock) else result.t[-1])


def plot_engagement(result: Result, fig: Figure | None = None,
                    t_range: tuple[float, float] | None = None, title: str | None = None,
                    *, dynamic_torque: bool = True, metrics_box: bool = True) -> Figure:
    """Speeds, slip, torques and vehicle acceleration of one engagement (paper Figs. 4-8).

    Four panels share the time axis: the speeds [rpm] with the clamp load [N] on a right-hand
    axis; the slip speed [rpm] with the Karnopp band; the driveline torques [N m]; the vehicle's
    fore-aft acceleration [m/s^2]. The metrics' slip window (cushion contact to lock-up) is
    shaded on every panel, lock-up is a vertical line, each re-slip a red band and a marker
    on the slip panel.

    ``fig``: a :class:`matplotlib.figure.Figure` to draw into (cleared first); a new
    10 x 10 in figure by default. ``t_range``: (start, end) [s]; by default from 0.1 s
    before cushion contact to the end of the run. ``title``: figure title; by default the
    parameter set's name. ``dynamic_torque``: also draw the dynamic propeller-shaft torque
    and the dynamic acceleration. ``metrics_box``: add the text box of key metrics.
    Returns the figure.
    """
    if fig is None:
        fig = Figure(figsize=(10.0, 10.0), layout="constrained")
    else:
        fig.clear()
    t0, t1 = default_time_range(result) if t_range is None else map(float, t_range)
    if not t1 > t0:
        raise ValueError(f"t_range must have start < end, got ({t0}, {t1})")
    t = result.t
    sel = (t >= t0) & (t <= t1)
    ts = t[sel]
    p = result.params

    ax_w, ax_s, ax_m, ax_a = fig.subplots(
        4, 1, sharex=True, gridspec_kw={"height_ratios": [3, 1.6, 2, 1.6]})
    ax_f = ax_w.twinx()

    # ---- speeds [rpm] and clamp load [N] ----------------------------------------------
    for body, label, colour, style, width in _SPEEDS:
        ax_w.plot(ts, result.speed[body][sel] * RAD_S_TO_RPM, color=colour, ls=style,
                  lw=width, label=label, gid=f"speed.{body}")
    ax_f.plot(ts, result.clamp_load[sel], color=_CLAMP_COLOUR, ls=":", lw=1.4,
              label="clamp load $F_n$ (right axis)", gid="clamp_load")
    ax_w.set_ylabel("speed, referred to\ninput shaft [rpm]")
    ax_f.set_ylabel("clamp load $F_n$ [N]", color=_CLAMP_COLOUR)
    ax_f.tick_params(axis="y", colors=_CLAMP_COLOUR)
    ax_f.spines["right"].set_color(_CLAMP_COLOUR)
    f_max = max(float(np.max(result.clamp_load[sel], initial=0.0)), p.clutch.max_clamp_load)
    ax_f.set_ylim(0.0, 1.08 * f_max)
    ax_w.set_ylim(bottom=min(0.0, ax_w.get_ylim()[0]))
    ax_w.set_zorder(ax_f.get_zorder() + 1)  # speeds drawn over the clamp load
    ax_w.patch.set_visible(False)

    # ---- slip speed [rpm] and the Karnopp band ------------------------------------------
    band = p.clutch.karnopp_band * RAD_S_TO_RPM
    ax_s.axhspan(-band, band, color="tab:orange", alpha=0.25, lw=0, gid="karnopp_band",
                 label=f"Karnopp band $\\pm\\omega_0$ ({band:.2g} rpm)")
    ax_s.plot(ts, result.slip_speed[sel] * RAD_S_TO_RPM, color="black", lw=1.1,
              label="slip speed $\\omega$ = flywheel - disc", gid="slip_speed")
    # symmetric log scale: linear within 10 band widths, so the band and re-slips of a few rpm
    # show beside the 1000 rpm of the slipping phase
    ax_s.set_yscale("symlog", linthresh=max(10.0 * band, 1e-3), linscale=3.0)
    ax_s.set_ylabel("slip speed [rpm]\n(symmetric log)")

    # ---- torques [N m] ------------------------------------------------------------------
    ax_m.axhline(0.0, color="0.75", lw=0.8, zorder=0)
    ax_m.plot(ts, result.friction_torque[sel], color="tab:red", lw=1.4,
              label="friction torque $M_f$", gid="torque.friction")
    ax_m.plot(ts, result.torque["propeller_shaft"][sel], color="tab:blue", lw=1.0,
              label="propeller-shaft torque", gid="torque.propeller_shaft")
    if dynamic_torque:
        ax_m.plot(ts, dynamic_propshaft_torque(result)[sel], color="tab:purple", lw=0.9,
                  alpha=0.85, label="dynamic propeller-shaft torque",
                  gid="torque.propeller_shaft_dynamic")
    ax_m.set_ylabel("torque, referred to\ninput shaft [N m]")

    # ---- vehicle fore-aft acceleration [m/s^2] --------------------------------------------
    J = p.inertias.as_array()
    travel = p.vehicle.travel_per_input_radian
    accel = result.torque["tyres"] / J[6] * travel
    ax_a.axhline(0.0, color="0.75", lw=0.8, zorder=0)
    ax_a.plot(ts, accel[sel], color="tab:green", lw=1.2, label="vehicle acceleration",
              gid="vehicle_acceleration")
    if dynamic_torque:
        dyn = accel - result.friction_torque / J[1:].sum() * travel
        ax_a.plot(ts, dyn[sel], color="tab:purple", lw=0.9, alpha=0.85,
                  label="dynamic (less the rigid-chain part)", gid="vehicle_acceleration_dynamic")
    ax_a.set_ylabel("fore-aft\nacceleration [m/s$^2$]")
    ax_a.set_xlabel("time [s]")
    ax_a.set_xlim(t0, t1)

    # ---- the metric window, lock-up, re-slips -------------------------------------------
    w0, w1 = metric_window(result)
    if w0 < t1 and w1 > t0:
        for ax in (ax_w, ax_s, ax_m, ax_a):
            ax.axvspan(max(w0, t0), min(w1, t1), color="tab:blue", alpha=0.07, lw=0, zorder=0,
                       gid="metric_window", label="metric window (contact to lock-up)"
                       if ax is ax_s else None)
    marks = [(result.contact_time, "contact", "0.35", "--")]
    if math.isfinite(result.lockup_time):
        marks.append((result.lockup_time, "lock-up", "tab:orange", "-."))
    for (t_mark, label, colour, style), side in zip(marks, ("right", "left"), strict=False):
        if not t0 <= t_mark <= t1:
            continue
        for ax in (ax_w, ax_m):
            ax.axvline(t_mark, color=colour, ls=style, lw=1.0, gid=f"event.{label}")
        for ax in (ax_s, ax_a):
            ax.axvline(t_mark, color=colour, ls=style, lw=1.0)
        ax_w.annotate(f"{label} {t_mark:.3f} s", xy=(t_mark, 1.0),
                      xycoords=("data", "axes fraction"), xytext=(0, 3),
                      textcoords="offset points", ha=side, va="bottom",
                      fontsize="small", color=colour)
    reslips = [(a, b) for a, b in reslip_intervals(result) if b >= t0 and a <= t1]
    for k, (a, b) in enumerate(reslips):
        ax_s.axvspan(a, b, color="tab:red", alpha=0.3, lw=0, gid="reslip",
                     label="re-slip" if k == 0 else None)
    if reslips:
        starts = np.array([a for a, _ in reslips])
        ax_s.plot(starts, np.full(starts.size, 1.0), ls="none", marker="v", color="tab:red",
                  ms=6, transform=ax_s.get_xaxis_transform(), clip_on=False,
                  gid="event.reslips", label=f"re-slip starts ({len(reslips)})")

    handles = [h for h in ax_w.get_lines() + ax_f.get_lines()
               if str(h.get_gid()).startswith(("speed.", "clamp_load"))]
    ax_w.legend(handles=handles, labels=[h.get_label() for h in handles], loc="upper left",
                fontsize="small", framealpha=0.9)
    for ax, loc in ((ax_s, "upper right"), (ax_m, "lower left"), (ax_a, "upper right")):
        ax.legend(loc=loc, fontsize="small", framealpha=0.9)
    for ax in (ax_w, ax_s, ax_m, ax_a):
        ax.grid(True, color="0.88", lw=0.6)
        ax.set_axisbelow(True)

    if metrics_box:
        # below the speed legend, where the driven side is still slow
        ax_w.text(0.012, 0.50, _metrics_text(result), transform=ax_w.transAxes, ha="left",
                  va="top", multialignment="left", fontsize="small", family="monospace",
                  gid="metrics",
                  bbox={"boxstyle": "round,pad=0.4", "fc": "white", "ec": "0.6", "alpha": 0.92})

    if title is None:
        title = f"Clutch take-up: {p.name}"
        if p.lining.name not in p.name:
            title += f", lining {p.lining.name}"
    if title:
        fig.suptitle(title)
    return fig


def _fmt(x: float, spec: str, unit: str) -> str:
    return "n/a" if x is None or not math.isfinite(x) else f"{x:{spec}} {unit}"


def _metrics_text(result: Result) -> str:
    m = result.metrics
    lock = m["lockup_time_s"]
    rows = [
        ("lock-up", "not reached" if not math.isfinite(lock) else _fmt(lock, ".3f", "s")),
        ("judder frequency", _fmt(m["judder_frequency_hz"], ".2f", "Hz")),
        ("torque p-p (dyn.)", _fmt(m["judder_torque_pp_Nm"], ".1f", "N m")),
        ("flywheel drop", _fmt(m["flywheel_drop_pct"], ".1f", "%")),
    ]
    width = max(len(k) for k, _ in rows)
    return "\n".join(f"{k:<{width}}  {v}" for k, v in rows)


MIN_DPI, MAX_DPI = 10, 1000  # 1000 dpi: a 10 x 7.5 in figure is 75 Mpx, 300 MB as RGBA


def check_dpi(dpi: float) -> float:
    """``dpi`` as float, or ParameterError unless it is a number from 10 to 1000."""
    from ._fields import is_number
    from .errors import ParameterError

    if not is_number(dpi) or not MIN_DPI <= dpi <= MAX_DPI:
        raise ParameterError("dpi", dpi, f"must be a number from {MIN_DPI} to {MAX_DPI}")
    return float(dpi)


def save_figure(fig: Figure, path: str | Path, dpi: float = 150) -> Path:
    """Render ``fig`` headless with the Agg canvas and write it to ``path``.

    The format follows the file extension (png, pdf, svg, ...); without one, ``.png`` is
    appended, as matplotlib does. ``dpi`` must be within 10..1000 (the raster's memory grows
    with its square). Returns the path actually written.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    dpi = check_dpi(dpi)
    path = Path(path)
    if not path.suffix:
        path = path.with_name(path.name + ".png")  # what savefig writes; report that name
    FigureCanvasAgg(fig)
    fig.savefig(path, dpi=dpi)
    return path
