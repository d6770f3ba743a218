"""Figures of the stability analysis (object-oriented matplotlib, imported where a figure is drawn)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from ..friction import FrictionMaterial
from ._criterion import PAPER_SLIP_SPEED, _lining, paper_criterion
from ._growth import GrowthValidation
from ._linearisation import EngagementStability
from ._maps import Sensitivity, StabilityMap

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from ..result import Result

# The paper's initial slip speed at the mean radius: 1000 rpm at R = 0.1 m [m/s] (MODEL.md 3, 5).


# ==== stability_plots ======================================================================
# Object-oriented matplotlib only (no pyplot), like clutchjudder.plotting; save with
# clutchjudder.plotting.save_figure.
_LINING_COLOURS = {"A": "tab:blue", "A-const": "tab:cyan", "B": "tab:red", "C": "tab:green",
                   "D": "tab:purple"}


def _new_figure(w: float, h: float) -> Figure:
    from matplotlib.figure import Figure

    return Figure(figsize=(w, h), layout="constrained")


def plot_friction_curves(linings: Sequence[FrictionMaterial | str] | None = None,
                         v_max: float = PAPER_SLIP_SPEED, clamp_load: float | None = None,
                         damping: float = 0.0, fig: Figure | None = None) -> Figure:
    """mu(v) and dmu/dv of the linings (default: the paper's five) over 0..``v_max`` [m/s],
    with the unstable ranges of Eq. 2 shaded on the slope panel (c = ``damping`` [N s/m] at
    ``clamp_load`` [N]; with c = 0 the boundary is dmu/dv = 0)."""
    from ..friction import PAPER_LININGS

    mats = [_lining(x) for x in (linings or list(PAPER_LININGS))]
    fig = fig or _new_figure(9.0, 7.0)
    ax_mu, ax_d = fig.subplots(2, 1, sharex=True)
    v = np.linspace(0.0, v_max, 600)
    crit_slope = -damping / clamp_load if clamp_load else 0.0
    for i, m in enumerate(mats):
        colour = _LINING_COLOURS.get(m.name, f"C{i}")
        ax_mu.plot(v, m.mu(v), color=colour, lw=1.6, label=m.name, gid=f"mu.{m.name}")
        ax_d.plot(v, m.dmu_dv(v), color=colour, lw=1.6, label=m.name, gid=f"dmu_dv.{m.name}")
        crit = paper_criterion(m, damping, clamp_load or 1.0, v)
        for a, b in crit.unstable_ranges:
            ax_d.axvspan(a, b, ymin=0.0, ymax=0.04 + 0.035 * i, color=colour, alpha=0.35, lw=0)
    ax_d.axhline(crit_slope, color="black", lw=1.0, ls="--",
                 label="Eq. 2 boundary $-c/F_n$" + ("" if damping == 0 else
                                                     f" ({damping:g} N s/m, {clamp_load:g} N)"))
    ax_mu.set_ylabel(r"coefficient of friction $\mu$ [-]")
    ax_d.set_ylabel(r"friction slope $d\mu/dv$ [s/m]")
    ax_d.set_xlabel("slip speed $v$ at the mean radius [m/s]")
    ax_mu.legend(fontsize="small", ncol=len(mats))
    ax_d.legend(fontsize="small", loc="lower right")
    ax_d.text(0.01, 0.97, "bars at the bottom: Eq. 2 unstable slip-speed ranges",
              transform=ax_d.transAxes, va="top", fontsize="small")
    for ax in (ax_mu, ax_d):
        ax.grid(True, color="0.88", lw=0.6)
    ax_d.set_xlim(0, v_max)
    fig.suptitle("Friction linings (Table 4, Eq. 8) and their slope")
    return fig


def plot_engagement_stability(items: Sequence[tuple[str, Result, EngagementStability]],
                              fig: Figure | None = None, title: str | None = None) -> Figure:
    """Along simulated engagements: slip speed, dmu/dv, the judder mode's growth rate and the
    accumulated amplification exp(integral of it) over the slip window. ``items``: (label,
    result, :func:`along_engagement` of it)."""
    fig = fig or _new_figure(10.0, 8.5)
    axes = fig.subplots(4, 1, sharex=True)
    t0 = min(r.contact_time for _, r, _ in items) - 0.05
    t1 = max(e.window[1] for _, _, e in items if math.isfinite(e.window[1])) + 0.1 \
        if any(math.isfinite(e.window[1]) for _, _, e in items) else max(r.t[-1] for _, r, _ in items)
    for i, (label, r, es) in enumerate(items):
        colour = _LINING_COLOURS.get(r.params.lining.name, f"C{i}")
        sel = (r.t >= t0) & (r.t <= t1)
        w = sel & es.in_window
        axes[0].plot(r.t[sel], es.slip_speed[sel], color=colour, lw=1.2, label=label)
        axes[1].plot(r.t[w], es.dmu_dv[w], color=colour, lw=1.2)
        axes[2].plot(r.t[w], es.growth_rate[w], color=colour, lw=1.2, gid=f"growth.{label}")
        axes[3].plot(r.t[sel], es.amplification[sel], color=colour, lw=1.4,
                     label=f"{label}: {es.total_amplification:.3g}", gid=f"amplification.{label}")
    for ax in axes[1:3]:
        ax.axhline(0.0, color="black", lw=0.8)
    axes[3].axhline(1.0, color="black", lw=0.8)
    axes[0].set_ylabel("slip speed $v$\nat the mean radius [m/s]")
    axes[1].set_ylabel("friction slope\n$d\\mu/dv$ [s/m]")
    axes[2].set_ylabel("judder-mode growth\nRe($\\lambda$) [1/s]")
    axes[3].set_ylabel("amplification\nexp($\\int$Re($\\lambda$)dt) [-]")
    axes[3].set_yscale("log")
    axes[3].set_xlabel("time [s]")
    axes[0].legend(fontsize="small", ncol=min(len(items), 5))
    axes[3].legend(fontsize="small", ncol=min(len(items), 5), title="at lock-up",
                   title_fontsize="small")
    for ax in axes:
        ax.grid(True, color="0.88", lw=0.6)
    axes[3].set_xlim(t0, t1)
    fig.suptitle(title or "Linearised stability along the engagement (friction as a viscous "
                          "element $nR^2F_n\\,d\\mu/dv$)")
    return fig


def plot_map(smap: StabilityMap, ax=None, fig: Figure | None = None):
    """One stability map: growth rate (diverging colours, 0 white), the exact linear boundary
    (growth 0, solid) and Eq. 2's boundary (dashed). Returns the figure."""
    from matplotlib.colors import TwoSlopeNorm

    if ax is None:
        fig = fig or _new_figure(7.0, 5.5)
        ax = fig.subplots()
    fig = ax.figure
    g = np.where(smap.neutral, np.nan, smap.growth)
    lo, hi = np.nanmin(g) if np.isfinite(g).any() else -1, np.nanmax(g) if np.isfinite(g).any() else 1
    norm = TwoSlopeNorm(0.0, vmin=min(lo, -1e-6), vmax=max(hi, 1e-6))
    mesh = ax.pcolormesh(smap.x, smap.y, g, cmap="RdBu_r", norm=norm, shading="auto")
    fig.colorbar(mesh, ax=ax, label="judder-mode growth rate Re($\\lambda$) [1/s]")
    if smap.neutral.any():
        ax.contourf(smap.x, smap.y, smap.neutral.astype(float), levels=[0.5, 1.5],
                    colors="none", hatches=["//"])
        ax.plot([], [], color="0.4", lw=0, marker="s", mfc="none",
                label="capped ($M_f = M_e$): no slope")
    if np.nanmin(g) < 0 < np.nanmax(g):
        ax.contour(smap.x, smap.y, g, levels=[0.0], colors="black", linewidths=1.4)
        ax.plot([], [], color="black", lw=1.4, label="linearised: growth = 0")
    for i, (bx, by) in enumerate(smap.boundary):
        ax.plot(bx, by, color="gold", lw=2.0, ls="--", label="Eq. 2 boundary" if i == 0 else None,
                gid="boundary.eq2")
    ax.set_xlabel(smap.x_label)
    ax.set_ylabel(smap.y_label)
    ax.set_xlim(smap.x[0], smap.x[-1])
    ax.set_ylim(smap.y[0], smap.y[-1])
    ax.legend(fontsize="small", loc="upper right", framealpha=0.9)
    info = smap.info
    if smap.kind == "slip_load":
        ax.set_title(f"lining {info['lining']}: c_eq = {info['equivalent_damping_N_s_per_m']:.3g} "
                     "N s/m", fontsize="medium")
    else:
        ax.set_title(f"F_n = {info['clamp_load_N']:g} N, c on {info['element']} "
                     f"(c_t = {info['torsional_per_translational']:.3g} c N m s/rad)",
                     fontsize="medium")
    return fig


def plot_maps(maps: Sequence[StabilityMap], fig: Figure | None = None,
              title: str | None = None) -> Figure:
    """Several stability maps side by side."""
    fig = fig or _new_figure(6.5 * len(maps), 5.5)
    axes = np.atleast_1d(fig.subplots(1, len(maps)))
    for ax, m in zip(axes, maps, strict=True):
        plot_map(m, ax=ax)
    fig.suptitle(title or "Stability maps of the judder mode (red grows, blue decays)")
    return fig


def plot_sensitivity(sens: Sequence[Sensitivity], fig: Figure | None = None) -> Figure:
    """Judder amplitudes (dynamic propeller-shaft torque p-p, vehicle acceleration p-p), the
    linear amplification and the slip duration against each sensitivity's parameter: one
    panel per quantity, each with its own unit (no twin axes), one column per sensitivity."""
    rows = (("judder_torque_pp_Nm", "dyn. propshaft torque\np-p [N m]", "o-", "tab:purple"),
            ("vehicle_accel_pp_mps2", "vehicle acceleration\np-p [m/s$^2$]", "s--", "tab:green"),
            ("linear_amplification", "linear amplification\nexp($\\int$Re$\\lambda$ dt) [-]", "o-",
             "tab:red"),
            ("slip_duration_s", "slip duration\ncontact to lock-up [s]", "^:", "0.4"))
    fig = fig or _new_figure(6.0 * len(sens), 9.0)
    axes = np.atleast_2d(fig.subplots(len(rows), len(sens), squeeze=False, sharex="col"))
    for j, s in enumerate(sens):
        m = s.metrics
        unlocked = ~np.asarray(m["locked_up"], dtype=bool)
        for i, (key, ylabel, style, colour) in enumerate(rows):
            ax = axes[i, j]
            ax.plot(s.values, m[key], style, color=colour, gid=f"{key}.{s.parameter}")
            if unlocked.any() and i == 0:
                ax.plot(s.values[unlocked], m[key][unlocked], "x", color="black", ms=9,
                        label="no lock-up")
                ax.legend(fontsize="small", loc="best")
            if key == "linear_amplification":
                ax.axhline(1.0, color="black", lw=0.8)
            ax.set_ylabel(ylabel)
            ax.grid(True, color="0.88", lw=0.6)
        axes[-1, j].set_xlabel(s.label)
    fig.suptitle("Sensitivity of judder to the driver (pedal release) and to clamp-load loss")
    return fig


def plot_growth_validation(validations: Sequence[GrowthValidation],
                           fig: Figure | None = None) -> Figure:
    """Each validation case: the simulated dynamic propeller-shaft torque in its window with
    the predicted envelope exp(predicted rate t) through the first measured peak."""
    from ..metrics import dynamic_propshaft_torque

    fig = fig or _new_figure(10.0, 3.2 * len(validations))
    axes = np.atleast_1d(fig.subplots(len(validations), 1))
    for ax, v in zip(axes, validations, strict=True):
        r = v.result
        t0, t1 = v.window
        sel = (r.t >= t0 - 0.3) & (r.t <= t1 + 0.1)
        x = dynamic_propshaft_torque(r)
        inwin = (r.t >= t0) & (r.t <= t1)
        trend = np.polyval(np.polyfit(r.t[inwin] - t0, x[inwin], 3), r.t[sel] - t0)
        ax.plot(r.t[sel], x[sel] - trend, color="tab:purple", lw=0.9,
                label="simulated, less a cubic trend")
        s = v.simulated
        if s.t_peaks.size:
            ax.plot(s.t_peaks, s.amplitudes, ".", color="black", ms=4, label="peak amplitudes")
            tt = np.linspace(t0, t1, 200)
            a0 = s.amplitudes[0] * np.exp(v.predicted_growth_rate * (tt - s.t_peaks[0]))
            ax.plot(tt, a0, color="tab:orange", lw=1.6, label="linear prediction exp(Re$\\lambda$ t)")
            ax.plot(tt, -a0, color="tab:orange", lw=1.6)
        ax.axvspan(t0, t1, color="0.93", zorder=0)
        ax.set_title(f"{v.name}: predicted {v.predicted_growth_rate:+.4f} 1/s at "
                     f"{v.predicted_frequency_hz:.4f} Hz; simulated {s.growth_rate:+.4f} 1/s at "
                     f"{s.frequency_hz:.4f} Hz (envelope {s.envelope_growth_rate:+.4f} 1/s)",
                     fontsize="small")
        ax.set_ylabel("dyn. propshaft torque,\nless a cubic trend [N m]")
        ax.set_xlabel("time [s]")  # every case has its own window: no shared time axis
        ax.grid(True, color="0.88", lw=0.6)
        ax.legend(fontsize="x-small", loc="upper left")
    fig.suptitle("Growth-rate check: linearised judder mode against simulation")
    return fig
