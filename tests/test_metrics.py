"""Judder metrics against synthetic signals, the solver's events and the modal analysis."""

import numpy as np
import pytest

import clutchjudder as cj
from clutchjudder.metrics import dominant_frequency, oscillation, slip_window


def test_dominant_frequency_of_a_sinusoid_on_a_trend():
    t = np.arange(0, 0.6, 1e-3)
    x = 50 * t**2 + 3 * np.sin(2 * np.pi * 7.3 * t) + 0.5 * np.sin(2 * np.pi * 60 * t)
    assert dominant_frequency(t, x) == pytest.approx(7.3, abs=0.1)
    assert np.isnan(dominant_frequency(t[:100], x[:100]))  # shorter than 0.25 s


def _spectral_peak_by_numpy(t, x, f_min=1.0, f_max=50.0):
    """The same definition, independently: detrend, Hann, |DTFT| maximised by SciPy."""
    from scipy.optimize import minimize_scalar
    n, tk = len(t), t - t[0]
    trend = np.polyval(np.polyfit(tk, x, 1), tk)
    wx = np.hanning(n) * (x - trend)
    k, dt, T = np.arange(n), tk[-1] / (n - 1), tk[-1]

    def minus_amp(f):
        return -abs(np.sum(wx * np.exp(-2j * np.pi * f * k * dt)))

    grid = np.arange(f_min, f_max, 1 / (8 * T))
    f0 = grid[np.argmin([minus_amp(f) for f in grid])]
    return minimize_scalar(minus_amp, bounds=(f0 - 1 / (8 * T), f0 + 1 / (8 * T)),
                           method="bounded", options={"xatol": 1e-11}).x


def test_dominant_frequency_is_the_spectral_maximum():
    # the native grid search and Newton refinement against NumPy and SciPy; measured to 2e-7 Hz
    rng = np.random.default_rng(7)
    t = np.linspace(4.222, 4.844, 623)  # the paper's slip window at 1 kHz
    for _ in range(10):
        f1, f2 = rng.uniform(2, 45, 2)
        x = (np.sin(2 * np.pi * f1 * t) + 0.4 * np.sin(2 * np.pi * f2 * t + 1) + 30 * t
             + 0.01 * rng.standard_normal(t.size))
        assert dominant_frequency(t, x) == pytest.approx(_spectral_peak_by_numpy(t, x), abs=1e-6)


def test_oscillation_removes_the_trend_and_keeps_the_amplitude():
    t = np.arange(0, 0.6, 1e-3)
    f = 7.0
    x = 200 * t**3 + 40 * t + 2.0 * np.sin(2 * np.pi * f * t)
    osc = oscillation(t, x, 1 / f)
    # a one-period moving average leaves P^2/24 x'' of a curved trend: here up to ~0.3
    assert osc.max() - osc.min() == pytest.approx(4.0, rel=0.08)
    flat = oscillation(t, 40 * t + 2.0 * np.sin(2 * np.pi * f * t), 1 / f)
    assert flat.max() - flat.min() == pytest.approx(4.0, rel=0.01)


def test_metrics_follow_the_events(paper_results):
    r = paper_results["C"]
    m = r.metrics
    lock = [e.t for e in r.events if e.kind == "lock_up"][0]
    assert m["lockup_time_s"] == lock and m["locked_up"]
    w = r.speed["flywheel"]
    assert m["flywheel_drop_pct"] == pytest.approx(100 * (1 - np.interp(lock, r.t, w) / w[0]))
    assert m["energy_dissipated_J"] == r.energy_dissipated[-1] > 0
    win = slip_window(r)
    assert r.t[win][0] >= r.contact_time and r.t[win][-1] <= lock


@pytest.mark.parametrize("lining", ["A", "A-const", "B", "C", "D"])
def test_judder_frequency_is_the_first_slipping_mode(paper_results, lining):
    # MODEL.md 2.1 / Sec. 6: judder at the first driveline mode with the disc slipping, ~7 Hz
    f_mode = cj.modes(cj.paper_parameters(lining), state="slipping").first_flexible_hz
    assert paper_results[lining].metrics["judder_frequency_hz"] == pytest.approx(f_mode, abs=1.0)


def test_constant_mu_oscillates_more_than_lining_a(paper_results):
    # Sec. 6: "The amplitude of oscillations has a lower value in Fig. 5" is read the other way
    # round in the paper's text: A-const (Fig. 5) oscillates more than A; the model agrees.
    a = paper_results["A"].metrics["judder_torque_pp_Nm"]
    a_const = paper_results["A-const"].metrics["judder_torque_pp_Nm"]
    assert a_const > a
