"""Judder metrics of one engagement (MODEL.md 7), computed from the sampled result.

Definitions (all on the output grid; the slip window is [contact, lock-up], or
[contact, t_end] when the clutch does not lock):

- ``contact_time_s``: cushion contact, when the clamp load starts [s].
- ``lockup_time_s``: first entry into the Karnopp band |omega| < omega0 after contact, located
  by the solver as a root [s]; NaN if it never locks. ``locked_up`` says which.
- ``reslips``: exits from the band after lock-up (events located by the solver).
- ``flywheel_drop_pct``: 100 (w_fly(0) - w_fly(t_lock)) / w_fly(0), w_fly(t_lock) linearly
  interpolated between output samples [%]; NaN without lock-up.
- ``judder_frequency_hz``: peak of the amplitude spectrum of the dynamic propeller-shaft
  torque in the slip window (linear trend removed, Hann window, zero-padded to >= 2^16
  points, parabolic interpolation of the peak), searched between 1 Hz and 0.4 x the output
  rate; NaN if the window is shorter than 0.25 s.
- dynamic propeller-shaft torque: T34 - M_f (J4 + J5 + J6) / (J1 + ... + J6), the shaft torque
  less the part that accelerates its downstream inertias as if the driven chain were rigid.
- ``judder_torque_pp_Nm``: max - min of the dynamic propeller-shaft torque in the slip window.
- ``gearbox_speed_pp_rpm``: max - min in the slip window of the gearbox speed less its centred
  moving average over one judder period (1 / judder_frequency_hz; the window loses half a
  period at each end) [rpm]: the oscillation seen on the gearbox speed trace, at the judder
  frequency and above. Without a judder frequency the trend is a cubic least-squares fit.
  (The speed less the rigid-chain speed is not used: it is dominated by the smooth lag of
  the soft propeller shaft winding up, not by judder.)
- ``vehicle_accel_pp_mps2``: max - min in the slip window of the dynamic fore-aft acceleration
  (T56 / J6 - M_f / (J1 + ... + J6)) r / (i_gbx i_dif) [m/s^2]: tyre force over mass less the
  rigid-chain acceleration.
- ``energy_dissipated_J``: integral of M_f omega dt over the whole run (a CVODE quadrature) [J].
- ``max_friction_torque_Nm``: largest |M_f| [N m]; ``final_speed_rpm``: flywheel speed at t_end.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from .result import Result

RAD_S_TO_RPM = 60.0 / (2.0 * np.pi)
MIN_WINDOW_S = 0.25


def slip_window(result: Result) -> np.ndarray:
    """Boolean mask of the samples in [contact, lock-up] (or [contact, t_end])."""
    t = result.t
    t_lock = result.lockup_time
    end = t[-1] if np.isnan(t_lock) else t_lock
    return (t >= result.contact_time) & (t <= end)


def dynamic_propshaft_torque(result: Result) -> np.ndarray:
    """T34 minus the torque that rigidly accelerates bodies 4-6 [N m]."""
    J = result.params.inertias.as_array()
    return result.torque["propeller_shaft"] - result.friction_torque * J[4:].sum() / J[1:].sum()


def dominant_frequency(t: np.ndarray, x: np.ndarray, f_min: float = 1.0,
                       f_max: float | None = None) -> float:
    """Frequency of the largest spectral peak of a uniformly sampled signal [Hz]."""
    if len(t) < 8 or t[-1] - t[0] < MIN_WINDOW_S:
        return float("nan")
    dt = float(np.median(np.diff(t)))
    x = x - np.polyval(np.polyfit(t - t[0], x, 1), t - t[0])
    n_fft = max(1 << 16, 1 << int(np.ceil(np.log2(16 * len(x)))))
    spec = np.abs(np.fft.rfft(x * np.hanning(len(x)), n_fft))
    f = np.fft.rfftfreq(n_fft, dt)
    f_max = 0.4 / dt if f_max is None else f_max
    band = (f >= f_min) & (f <= f_max)
    if not band.any() or spec[band].max() == 0.0:
        return float("nan")
    idx = np.flatnonzero(band)
    k = idx[np.argmax(spec[band])]
    if 0 < k < len(spec) - 1:  # parabolic interpolation on the log spectrum
        a, b, c = np.log(spec[k - 1 : k + 2] + 1e-300)
        denom = a - 2 * b + c
        shift = 0.5 * (a - c) / denom if denom != 0 else 0.0
        return float(f[k] + shift * (f[1] - f[0]))
    return float(f[k])


def oscillation(t: np.ndarray, x: np.ndarray, period: float) -> np.ndarray:
    """x less its centred moving average over one ``period`` [s] (a cubic fit if NaN).

    A moving average over exactly one period removes that period's sinusoid from the
    trend, so what is left is the oscillation at and above that frequency.
    """
    if x.size < 5:
        return np.zeros_like(x)
    dt = float(np.median(np.diff(t)))
    n = int(round(period / dt)) if np.isfinite(period) else 0
    if 2 <= n < x.size:
        trend = np.convolve(x, np.full(n, 1.0 / n), mode="valid")
        start = n // 2
        return x[start : start + trend.size] - trend
    tau = (t - t[0]) / max(t[-1] - t[0], 1e-300)  # scaled for a well-conditioned fit
    return x - np.polyval(np.polyfit(tau, x, 3), tau)


def _pp(x: np.ndarray) -> float:
    return float(x.max() - x.min()) if x.size else float("nan")


def compute_metrics(result: Result) -> dict[str, float]:
    p = result.params
    J = p.inertias.as_array()
    t = result.t
    win = slip_window(result)
    t_lock = result.lockup_time
    locked = not np.isnan(t_lock)
    w_fly = result.speed["flywheel"]
    drop = 100.0 * (w_fly[0] - np.interp(t_lock, t, w_fly)) / w_fly[0] if locked else np.nan
    reslips = sum(1 for e in result.events if e.kind == "slip" and locked and e.t > t_lock)

    torque_dyn = dynamic_propshaft_torque(result)
    f_judder = dominant_frequency(t[win], torque_dyn[win])
    gearbox_osc = oscillation(t[win], result.speed["gearbox"][win], 1.0 / f_judder) * RAD_S_TO_RPM
    accel = (result.torque["tyres"] / J[6] - result.friction_torque / J[1:].sum()) \
        * p.vehicle.travel_per_input_radian

    return {
        "contact_time_s": result.contact_time,
        "lockup_time_s": float(t_lock),
        "locked_up": bool(locked),
        "reslips": int(reslips),
        "flywheel_drop_pct": float(drop),
        "judder_frequency_hz": f_judder,
        "judder_torque_pp_Nm": _pp(torque_dyn[win]),
        "gearbox_speed_pp_rpm": _pp(gearbox_osc),
        "vehicle_accel_pp_mps2": _pp(accel[win]),
        "energy_dissipated_J": float(result.energy_dissipated[-1]),
        "max_friction_torque_Nm": float(np.abs(result.friction_torque).max()),
        "final_speed_rpm": float(w_fly[-1] * RAD_S_TO_RPM),
    }
