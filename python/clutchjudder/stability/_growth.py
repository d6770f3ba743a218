"""Growth rates of simulated oscillations, checked against the linearised prediction."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from ..friction import FrictionMaterial
from ._linearisation import along_engagement, linearise

if TYPE_CHECKING:

    from ..parameters import ClutchParameters

# The paper's initial slip speed at the mean radius: 1000 rpm at R = 0.1 m [m/s] (MODEL.md 3, 5).


# ==== growth of a simulated oscillation ======================================================
# Tolerances of the growth-rate validation (relative). In the validation window the simulated
# system is exactly linear with a constant input (see constant_slope_case), so the fitted
# exponential sinusoid recovers the linear root up to the integration error and the leak of
# the other modes and of the trend into the fit: measured 2e-7 (rate) and 3e-7 (frequency) at
# rtol 1e-8. The peak-envelope estimate also carries the detrending and peak-picking errors,
# largest on a decaying oscillation whose peaks sink towards the trend residue: measured
# 0.01 % (growing) to 0.5 % (decaying) on the rate, 0.01 % to 0.25 % on the frequency. The
# tolerances are 0.1 % / 0.01 % (fit) and 3 % / 1 % (envelope): several times what was measured,
# and far below the errors they are there to catch (a factor 2 in the faces, R^2 or phi^2 is
# 100 % on the rate; a wrong inertia in the mode moves the frequency by percent).
FIT_GROWTH_RTOL = 1e-3
FIT_FREQUENCY_RTOL = 1e-4
ENVELOPE_GROWTH_RTOL = 0.03
ENVELOPE_FREQUENCY_RTOL = 0.01


@dataclass(frozen=True, eq=False)
class GrowthEstimate:
    """Growth rate and frequency of an oscillation measured from a simulated signal.

    ``growth_rate`` [1/s] and ``frequency_hz`` [Hz]: least-squares fit of
    A exp(rate t) cos(2 pi f t + phase) + a cubic trend over the window (variable projection,
    started from the envelope estimate). ``envelope_growth_rate`` [1/s]: slope of the log of
    the successive peak amplitudes (each extremum against the mean of its neighbours);
    ``envelope_frequency_hz`` from the spacing of the maxima. ``t_peaks`` [s], ``amplitudes``
    (signal units): the envelope points. ``fit_rms`` the fit's rms residual relative to the
    rms oscillation, ``cycles`` the number of periods in the window.
    """

    growth_rate: float
    frequency_hz: float
    envelope_growth_rate: float
    envelope_frequency_hz: float
    t_peaks: np.ndarray
    amplitudes: np.ndarray
    fit_rms: float
    cycles: float
    window: tuple[float, float]

    def to_dict(self) -> dict[str, Any]:
        return {"growth_rate_per_s": self.growth_rate, "frequency_hz": self.frequency_hz,
                "envelope_growth_rate_per_s": self.envelope_growth_rate,
                "envelope_frequency_hz": self.envelope_frequency_hz,
                "fit_relative_rms": self.fit_rms, "cycles": self.cycles,
                "window_s": list(self.window),
                "first_amplitude": float(self.amplitudes[0]) if self.amplitudes.size else None,
                "last_amplitude": float(self.amplitudes[-1]) if self.amplitudes.size else None}


def _envelope(t: np.ndarray, x: np.ndarray, f0: float):
    from scipy.signal import find_peaks

    from ..metrics import oscillation

    dt = float(np.median(np.diff(t)))
    n = int(round(1.0 / (f0 * dt)))
    osc = oscillation(t, x, 1.0 / f0)
    start = n // 2 if 2 <= n < x.size else 0
    ts = t[start : start + osc.size]
    dist = max(1, int(0.6 / (f0 * dt)))

    def extrema(y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        k = find_peaks(y, distance=dist)[0]
        k = k[(k > 0) & (k < y.size - 1)]
        a, b, c = y[k - 1], y[k], y[k + 1]
        den = a - 2 * b + c
        sh = np.where(den != 0, 0.5 * (a - c) / np.where(den != 0, den, 1.0), 0.0)
        return ts[k] + sh * dt, b - 0.25 * (a - c) * sh

    tmax, vmax = extrema(osc)
    tmin, vmin = extrema(-osc)
    vmin = -vmin
    # Each extremum against the mean of its two neighbours of the other kind: a linear drift
    # left by the detrending cancels, and exp(rate t) sin(...) keeps its rate exactly.
    pts_t, pts_a = [], []
    for ta, va, tb, vb, sign in ((tmax, vmax, tmin, vmin, 1.0), (tmin, vmin, tmax, vmax, -1.0)):
        for tk, vk in zip(ta, va, strict=True):
            before = np.flatnonzero((tb < tk) & (tb > tk - 0.75 / f0))
            after = np.flatnonzero((tb > tk) & (tb < tk + 0.75 / f0))
            if before.size == 0 or after.size == 0:
                continue
            pts_t.append(tk)
            pts_a.append(0.5 * sign * (vk - 0.5 * (vb[before[-1]] + vb[after[0]])))
    order = np.argsort(pts_t)
    tp, ap = np.array(pts_t)[order], np.array(pts_a)[order]
    ok = ap > 0
    return tp[ok], ap[ok], tmax


def envelope_growth(t: np.ndarray, x: np.ndarray, window: tuple[float, float] | None = None,
                    frequency_hint: float | None = None) -> GrowthEstimate:
    """The exponential growth rate and frequency of the dominant oscillation of x(t).

    ``window`` (start, end) [s] selects the samples (default: all); ``frequency_hint`` [Hz]
    the expected frequency (default: the spectral peak in the window). See
    :class:`GrowthEstimate` for the two estimates returned.
    """
    from scipy.optimize import least_squares

    from ..metrics import dominant_frequency

    t = np.asarray(t, dtype=float)
    x = np.asarray(x, dtype=float)
    if window is not None:
        sel = (t >= window[0]) & (t <= window[1])
        t, x = t[sel], x[sel]
    win = (float(t[0]), float(t[-1])) if t.size else (float("nan"), float("nan"))
    nan = GrowthEstimate(float("nan"), float("nan"), float("nan"), float("nan"), np.array([]),
                         np.array([]), float("nan"), 0.0, win)
    if t.size < 16:
        return nan
    f0 = dominant_frequency(t, x) if frequency_hint is None else float(frequency_hint)
    if not np.isfinite(f0) or f0 <= 0:
        return nan
    tp, ap, tmax = _envelope(t, x, f0)
    if tp.size < 3 or tmax.size < 3:
        return nan
    env_rate = float(np.polyfit(tp, np.log(ap), 1)[0])
    env_f = float(1.0 / np.polyfit(np.arange(tmax.size), tmax, 1)[0])

    tau = t - t[0]
    u = tau / max(tau[-1], 1e-300)
    poly = np.column_stack([np.ones_like(u), u, u ** 2, u ** 3])

    def basis(q: np.ndarray) -> np.ndarray:
        e = np.exp(q[0] * tau)
        return np.column_stack([e * np.cos(q[1] * tau), e * np.sin(q[1] * tau), poly])

    def resid(q: np.ndarray) -> np.ndarray:
        B = basis(q)
        coef = np.linalg.lstsq(B, x, rcond=None)[0]
        return B @ coef - x

    w0 = 2 * np.pi * env_f
    sol = least_squares(resid, [env_rate, w0], x_scale=[1.0, 0.01 * w0], method="lm")
    B = basis(sol.x)
    coef = np.linalg.lstsq(B, x, rcond=None)[0]
    osc = B[:, :2] @ coef[:2]
    rel = float(np.sqrt(np.mean(sol.fun ** 2)) / max(np.sqrt(np.mean(osc ** 2)), 1e-300))
    return GrowthEstimate(growth_rate=float(sol.x[0]), frequency_hz=float(sol.x[1] / (2 * np.pi)),
                          envelope_growth_rate=env_rate, envelope_frequency_hz=env_f,
                          t_peaks=tp, amplitudes=ap, fit_rms=rel,
                          cycles=float(tau[-1] * sol.x[1] / (2 * np.pi)), window=win)


# ==== the growth-rate check against simulation ============================================
def constant_slope_case(dmu_dv: float = -0.04, mu_at_zero: float | None = None,
                        clamp_load: float = 400.0, propeller_shaft_damping: float = 0.0,
                        base: ClutchParameters | None = None) -> ClutchParameters:
    """A case built so that the slipping driveline is exactly linear for seconds.

    From ``base`` (default: the paper's driveline, paper-7hz): a lining with a constant slope,
    mu = mu_at_zero + dmu_dv v (``dmu_dv`` [s/m]; ``mu_at_zero`` default 0.5 for a falling,
    0.2 for a rising lining, so mu > 0 over the slip); the damper spring made linear at its
    drive-2 stiffness (the stage of the paper's slipping engagement); the flywheel at
    400 rad/s and the driven side already at 300 rad/s (100 rad/s = 10 m/s of slip); the pedal
    released in 1 s to ``clamp_load`` [N] (well below the torque cap), then held; propeller
    shaft damping ``propeller_shaft_damping`` [N m s/rad]; simulated to 1 s + 1200 N s / F_n
    (4 s at 400 N: the slip lasts about as long as 1/F_n). After the release
    the clamp load and the slope are constant, the slip stays positive and no kink is
    crossed until lock-up, so the equations are linear with a constant input: the judder mode
    grows (or decays) at exactly the rate of the linearised analysis.
    """
    from ..parameters import paper_parameters

    p = paper_parameters("A") if base is None else base
    mu0 = (0.5 if dmu_dv < 0 else 0.2) if mu_at_zero is None else float(mu_at_zero)
    lining = FrictionMaterial(name=f"constant slope {dmu_dv:+g} s/m",
                              coefficients=(float(dmu_dv), mu0),
                              source="built for the growth-rate check (stability.py)")
    k2 = p.damper.stiffness_drive_2
    damper = dataclasses.replace(p.damper, stiffness_drive_1=k2, stiffness_coast_1=k2,
                                 stiffness_coast_2=k2)
    return dataclasses.replace(p.replace(
        lining=lining, damper=damper,
        **{"initial.flywheel_speed": 400.0, "initial.driven_speed": 300.0,
           "engagement.release_time": 1.0, "clutch.max_clamp_load": float(clamp_load),
           "compliances.propeller_shaft.damping": float(propeller_shaft_damping),
           "solver.t_end": 1.0 + 1200.0 / float(clamp_load)}),
        name=f"constant slope {dmu_dv:+g} s/m, F_n {clamp_load:g} N, "
             f"c_prop {propeller_shaft_damping:g} N m s/rad")


@dataclass(frozen=True, eq=False)
class GrowthValidation:
    """Linear prediction against simulation on one case (see :func:`validate_growth`).

    ``predicted_growth_rate`` [1/s] / ``predicted_frequency_hz`` [Hz]: the judder mode along
    the simulated trajectory, averaged over ``window`` [s]; ``simulated``: the
    :class:`GrowthEstimate` of the dynamic propeller-shaft torque there; relative errors and
    ``agrees`` (within FIT_* and ENVELOPE_* tolerances).
    """

    name: str
    window: tuple[float, float]
    predicted_growth_rate: float
    predicted_frequency_hz: float
    simulated: GrowthEstimate
    first_order_growth_rate: float
    result: Any = None
    label: str = ""

    @property
    def growth_error(self) -> float:
        return self.simulated.growth_rate / self.predicted_growth_rate - 1.0

    @property
    def frequency_error(self) -> float:
        return self.simulated.frequency_hz / self.predicted_frequency_hz - 1.0

    @property
    def envelope_growth_error(self) -> float:
        return self.simulated.envelope_growth_rate / self.predicted_growth_rate - 1.0

    @property
    def envelope_frequency_error(self) -> float:
        return self.simulated.envelope_frequency_hz / self.predicted_frequency_hz - 1.0

    @property
    def agrees(self) -> bool:
        return bool(abs(self.growth_error) <= FIT_GROWTH_RTOL
                    and abs(self.frequency_error) <= FIT_FREQUENCY_RTOL
                    and abs(self.envelope_growth_error) <= ENVELOPE_GROWTH_RTOL
                    and abs(self.envelope_frequency_error) <= ENVELOPE_FREQUENCY_RTOL)

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "label": self.label, "window_s": list(self.window),
                "predicted_growth_rate_per_s": self.predicted_growth_rate,
                "predicted_frequency_hz": self.predicted_frequency_hz,
                "first_order_growth_rate_per_s": self.first_order_growth_rate,
                "simulated": self.simulated.to_dict(),
                "growth_rate_error": self.growth_error,
                "frequency_error": self.frequency_error,
                "envelope_growth_rate_error": self.envelope_growth_error,
                "envelope_frequency_error": self.envelope_frequency_error,
                "tolerances": {"fit_growth": FIT_GROWTH_RTOL, "fit_frequency": FIT_FREQUENCY_RTOL,
                               "envelope_growth": ENVELOPE_GROWTH_RTOL,
                               "envelope_frequency": ENVELOPE_FREQUENCY_RTOL},
                "agrees": self.agrees}


def validate_growth(params: ClutchParameters, window: tuple[float, float] | None = None,
                    rtol: float = 1e-8, output_rate_hz: float = 1000.0,
                    label: str = "") -> GrowthValidation:
    """Simulate ``params`` and compare the judder mode's linear growth rate and frequency
    with those of the simulated dynamic propeller-shaft torque in ``window`` [s] (default:
    0.2 s after the end of the pedal release to 0.2 s before lock-up, or the end)."""
    from ..metrics import dynamic_propshaft_torque
    from ..simulate import simulate

    r = simulate(params, rtol=rtol, atol=rtol * 1e-2, output_rate_hz=output_rate_hz)
    es = along_engagement(r)
    if window is None:
        end = r.lockup_time if math.isfinite(r.lockup_time) else float(r.t[-1])
        window = (params.engagement.release_time + 0.2, end - 0.2)
    sel = (r.t >= window[0]) & (r.t <= window[1])
    g_pred = float(np.mean(es.growth_rate[sel]))
    f_pred = float(np.mean(es.frequency_hz[sel]))
    est = envelope_growth(r.t, dynamic_propshaft_torque(r), window, f_pred)
    v_mid = float(np.median(es.slip_speed[sel]))
    lp = linearise(params, v_mid, float(np.median(es.clamp_load[sel])))
    return GrowthValidation(name=params.name, window=(float(window[0]), float(window[1])),
                            predicted_growth_rate=g_pred, predicted_frequency_hz=f_pred,
                            simulated=est, first_order_growth_rate=lp.first_order_growth_rate,
                            result=r, label=label or params.name)


def standard_validations(base: ClutchParameters | None = None) -> list[GrowthValidation]:
    """The three built cases: a falling lining (judder grows), a rising one (it decays) and
    the falling one with propeller-shaft damping (slower growth, as Eq. 2 says)."""
    from ..modes import modes
    from ..parameters import paper_parameters

    # 400 N for the 6.96 Hz mode (paper-7hz); 200 N, a slip twice as long, when the mode is
    # below 5 Hz (as-printed: 3.34 Hz), so that the window holds about 10 periods either way
    f1 = modes(paper_parameters("A") if base is None else base, "slipping").first_flexible_hz
    fn = 400.0 if f1 > 5.0 else 200.0
    return [validate_growth(constant_slope_case(-0.04, clamp_load=fn, base=base),
                            label="falling mu, dmu/dv = -0.04 s/m"),
            validate_growth(constant_slope_case(+0.04, clamp_load=fn, base=base),
                            label="rising mu, dmu/dv = +0.04 s/m"),
            validate_growth(constant_slope_case(-0.04, clamp_load=fn, propeller_shaft_damping=0.25,
                                                base=base),
                            label="falling mu with 0.25 N m s/rad on the propeller shaft")]
