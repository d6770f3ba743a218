"""Judder metrics of one engagement (MODEL.md 7), computed from the sampled result.

They are computed natively (cpp/metrics.cpp), by the same code for ``simulate`` and for the
batch runner; this module documents them and wraps the signal helpers.

Definitions (on the output grid unless said otherwise; the slip window is [contact, lock-up], or
[contact, t_end] when the clutch does not lock):

- ``contact_time_s``: cushion contact, when the clamp load starts [s].
- ``lockup_time_s``: first entry into the Karnopp band |omega| < omega0 after contact, located
  by the solver as a root [s]; NaN if it never locks. ``locked_up`` says which.
- ``reslips``: slip intervals after lock-up that last at least {reslip_ms:g} ms. A slip interval
  runs from an exit from the Karnopp band (a "slip" event, located by the solver) to the next
  entry ("lock_up") or to t_end; a return to the band shorter than {reslip_ms:g} ms does not end
  it (the intervals either side are one). With ``clutch.friction_model = "stick-slip"`` the
  same with the stuck state for the band (its "slip" and "lock_up" events). From the event
  times alone: the count does not depend on the output rate. Why not every exit: on a
  grazing exit the solver's error decides whether |omega| crosses omega0 at all, so counting
  every exit made the methods differ (on 7 of 240 randomised engagements between the default
  method at rtol 1e-6 and Verner at 1e-10, on 1 of 120 between imex and Verner at 1e-10);
  the exits that made the difference lasted 0.07-0.3 ms, the break-aways of a stick-slip train
  mostly 1-7 ms. The count agreed with Verner at 1e-10 on all 240 for the default method at
  rtol 1e-6 and for imex and erk at 1e-8 (tests/test_reslips.py), but not for imex, erk and bdf
  at rtol 1e-6 (6, 9 and 20 of 240): their slip after lock-up is off by up to 0.26, 0.05 and
  0.44 rad/s there, more than the band is wide, which no definition from the trajectory undoes.
- ``flywheel_drop_pct``: 100 (w_fly(0) - w_fly(t_lock)) / w_fly(0), w_fly(t_lock) linearly
  interpolated between output samples [%]; NaN without lock-up.
- ``judder_frequency_hz``: frequency of the largest peak of the amplitude spectrum of the
  dynamic propeller-shaft torque in the slip window (linear trend removed, Hann window), in
  the band {band_lo:g}-{band_hi:g} Hz, ``JUDDER_BAND_HZ`` (judder is 5-20 Hz, paper Sec. 1; the
  band stops below the higher driveline modes, 69 Hz and up): located on a grid of 1/(8 T) for
  a window of T seconds and refined by Newton's method on the continuous spectrum (golden
  section where it is not concave); NaN if T < {min_window:g} s.
- ``judder_frequency_reliable``: whether the slip window of T seconds holds at least
  {min_periods:g} periods of ``judder_frequency_hz`` (f T >= {min_periods:g}); False without a
  frequency. With fewer periods the spectral peak (main lobe 4/T wide) is too broad to tell the
  judder mode from a neighbour: on a short window a 3.3 Hz mode can read as 2 Hz. A bool; a
  0/1 column in batches and sweeps.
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
- ``energy_dissipated_J``: integral of M_f omega dt over the whole run (integrated with the state) [J].
- ``max_friction_torque_Nm``: largest |M_f| [N m]; ``final_speed_rpm``: flywheel speed at t_end.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from . import _core
from ._common import METRIC_NAMES, metrics_dict  # noqa: F401  (public here: metrics.METRIC_NAMES, metrics_dict)

if TYPE_CHECKING:
    from . import Result  # type-only, via the package: Result.plot imports plotting, which imports us

RAD_S_TO_RPM = 60.0 / (2.0 * np.pi)
#: Search band of ``judder_frequency_hz`` [Hz], (low, high): defined once, in the core.
JUDDER_BAND_HZ: tuple[float, float] = (float(_core.JUDDER_BAND_HZ[0]), float(_core.JUDDER_BAND_HZ[1]))
#: Shortest slip window with a judder frequency [s] (the core's).
MIN_SLIP_WINDOW_S: float = float(_core.MIN_SLIP_WINDOW_S)


#: Fewest periods of the judder frequency in the slip window for ``judder_frequency_reliable``.
MIN_JUDDER_PERIODS: float = float(_core.MIN_JUDDER_PERIODS)

#: Shortest slip interval after lock-up that counts as a re-slip [s] (the core's).
RESLIP_MIN_DURATION_S: float = float(_core.RESLIP_MIN_DURATION_S)

# the numbers in the definitions above are the core's constants (no docstring under -OO)
if __doc__:
    __doc__ = __doc__.format(band_lo=JUDDER_BAND_HZ[0], band_hi=JUDDER_BAND_HZ[1],
                             min_window=MIN_SLIP_WINDOW_S, min_periods=MIN_JUDDER_PERIODS,
                             reslip_ms=RESLIP_MIN_DURATION_S * 1e3)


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


def dominant_frequency(t: np.ndarray, x: np.ndarray, f_min: float | None = None,
                       f_max: float | None = None) -> float:
    """Frequency of the largest spectral peak of a uniformly sampled signal in [f_min, f_max] [Hz].

    The band defaults to the judder band ``JUDDER_BAND_HZ``, the core's (the one
    ``compute_metrics`` uses for ``judder_frequency_hz``).
    """
    lo = JUDDER_BAND_HZ[0] if f_min is None else float(f_min)
    hi = JUDDER_BAND_HZ[1] if f_max is None else float(f_max)
    return float(_core.dominant_frequency(np.asarray(t, float), np.asarray(x, float), lo, hi))


def oscillation(t: np.ndarray, x: np.ndarray, period: float) -> np.ndarray:
    """x less its centred moving average over one ``period`` [s] (a cubic fit if NaN).

    A moving average over exactly one period removes that period's sinusoid from the trend,
    so what is left is the oscillation at and above that frequency.
    """
    return _core.oscillation(np.asarray(t, float), np.asarray(x, float), float(period))



def compute_metrics(result: Result) -> dict[str, float]:
    """The metrics of a result (natively, from its rows and events): ``result.metrics``, a copy."""
    return dict(result.metrics)
