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


# ---- one judder band -----------------------------------------------------------------------

def test_the_judder_band_is_the_cores():
    from clutchjudder import _core, metrics
    assert metrics.JUDDER_BAND_HZ == tuple(_core.JUDDER_BAND_HZ) == (1.0, 50.0)
    assert f"{metrics.JUDDER_BAND_HZ[0]:g}-{metrics.JUDDER_BAND_HZ[1]:g} Hz" in metrics.__doc__
    t = np.arange(0, 1.0, 1e-3)
    x = np.sin(2 * np.pi * 55 * t) + 0.3 * np.sin(2 * np.pi * 7 * t)
    assert dominant_frequency(t, x) == dominant_frequency(t, x, *metrics.JUDDER_BAND_HZ)


def _rows(t, **columns):
    """Synthetic output rows: zeros but the time and the columns given by name."""
    from clutchjudder.result import COLUMNS
    rows = np.zeros((t.size, len(COLUMNS)))
    rows[:, 0] = t
    for name, v in columns.items():
        rows[:, COLUMNS.index(name)] = v
    return rows


def test_compute_metrics_judder_frequency_ignores_a_peak_above_the_band():
    # the native path (compute_metrics and its kJudderBandHigh), not the Python wrapper: a
    # 55 Hz component at amplitude 1 above the band, the 7 Hz one at 0.3 in it
    from clutchjudder import _core
    p = cj.paper_parameters("B")
    model = p.to_native()
    t = model.contact_time + np.arange(0, 1.0, 1e-3)
    torque = np.sin(2 * np.pi * 55 * t) + 0.3 * np.sin(2 * np.pi * 7 * t)
    rows = _rows(t, speed_flywheel=100.0, torque_propeller_shaft=torque)  # M_f = 0: no lock-up
    m = _core.compute_metrics(model, rows, np.empty((0, 3)), p.vehicle.travel_per_input_radian)
    f = m[list(_core.METRIC_NAMES).index("judder_frequency_hz")]
    assert f == pytest.approx(7.0, abs=1e-3)
    assert dominant_frequency(t, torque, 1.0, 60.0) == pytest.approx(55.0, abs=1e-3)  # wider: 55


# ---- the slip window starts at contact -----------------------------------------------------

def _metric_vector(r, rows):
    from clutchjudder import _core
    return _core.compute_metrics(r.native_model, rows, r.raw_events,
                                 r.params.vehicle.travel_per_input_radian)


@pytest.mark.parametrize("lining", ["A", "B", "D"])
def test_metrics_do_not_depend_on_the_rows_before_contact(paper_results, lining):
    r = paper_results[lining]
    full = _metric_vector(r, r.data)
    after = r.t >= r.contact_time
    assert (~after).sum() > 4000  # the paper's 4,222 rows before contact
    like_batch = _metric_vector(r, np.ascontiguousarray(r.data[after | (r.t == 0.0)]))
    np.testing.assert_array_equal(like_batch, full)  # row 0 stays: the flywheel's initial speed
    from clutchjudder.batch import run_batch
    b = run_batch([r.params])  # skips the rows before contact
    for name, v in r.metrics.items():
        assert b.metrics[name][0] == pytest.approx(float(v), rel=1e-9, abs=1e-12), name


# ---- the paper cases against an independent computation ------------------------------------

def _independent_metrics(r):
    """Each metric's documented definition applied to the rows by NumPy and SciPy."""
    p = r.params
    t, w = r.t, r.speed["flywheel"] - r.speed["disc"]
    contact = [e.t for e in r.events if e.kind == "contact"][0]
    J = p.inertias.as_array()
    win = (t >= contact) & (t <= r.lockup_time)
    tw = t[win]
    mf = r.friction_torque[win]
    torque = r.torque["propeller_shaft"][win] - mf * J[4:].sum() / J[1:].sum()
    f = _spectral_peak_by_numpy(tw, torque)
    gear = r.speed["gearbox"][win]
    dt = (tw[-1] - tw[0]) / (tw.size - 1)
    m = int(round(1 / f / dt))
    osc = gear[m // 2: m // 2 + tw.size - m + 1] - np.convolve(gear, np.ones(m) / m, "valid")
    accel = (r.torque["tyres"][win] / J[6] - mf / J[1:].sum()) * p.vehicle.travel_per_input_radian
    wf = r.speed["flywheel"]
    return {
        "contact_time_s": contact,
        "flywheel_drop_pct": 100 * (1 - np.interp(r.lockup_time, t, wf) / wf[0]),
        "judder_frequency_hz": f, "judder_torque_pp_Nm": np.ptp(torque),
        "gearbox_speed_pp_rpm": np.ptp(osc) * 60 / (2 * np.pi), "vehicle_accel_pp_mps2": np.ptp(accel),
        "energy_dissipated_J": np.trapezoid(r.friction_torque * w, t),
        "max_friction_torque_Nm": np.abs(r.friction_torque).max(),
        "final_speed_rpm": wf[-1] * 60 / (2 * np.pi)}


def _crossings(t, w, w0, exact=False):
    """Intervals [exit, entry) with |w| > w0, each end extrapolated from the rows outside the band
    (quadratic through three when there are, else linear across): the slip is smooth outside,
    while inside the stiff band it settles within a row. Exact stick-slip (w0 ~ 0): the slip
    grows as (t - t_break)^2 from a break-away (the friction torque is continuous there), so
    the exits are extrapolated on sqrt|w|."""
    out = np.abs(w) > w0
    edges = np.flatnonzero(np.diff(out.astype(int)))
    starts, ends = list(edges[out[edges + 1]] + 1), list(edges[~out[edges + 1]])
    if out[0]:
        starts.insert(0, 0)
    if out[-1]:
        ends.append(len(t) - 1)
    a_entry = np.abs(w) - w0
    a_exit = np.sqrt(np.abs(w)) - np.sqrt(w0) if exact else a_entry

    def cross(rows, lo, hi):
        a = a_exit if rows[0] > lo else a_entry
        if len(rows) >= 3:
            c = np.polyfit(t[rows] - t[lo], a[rows], 2)
            r = np.roots(c)
            r = r[np.isreal(r)].real + t[lo]
            r = r[(r >= t[lo]) & (r <= t[hi])]
            if r.size:
                return r.min() if rows[0] < lo else r.max()
        return t[lo] + (t[hi] - t[lo]) * a[lo] / (a[lo] - a[hi])

    iv = []
    for i, j in zip(starts, ends, strict=True):
        t_exit = t[i] if i == 0 else cross(np.arange(i, min(i + 3, j + 1)), i - 1, i)
        t_entry = t[j] if j == len(t) - 1 else cross(np.arange(max(j - 2, i), j + 1), j, j + 1)
        iv.append((t_exit, t_entry))
    return iv


def _independent_reslips(r, t_min):
    """The documented count on the rows: slip intervals after lock-up that last t_min, returns to
    the band shorter than t_min bridged; and the closest a duration or gap came to t_min."""
    t, w = r.t, r.speed["flywheel"] - r.speed["disc"]
    after = t > r.lockup_time
    # exact stick-slip: stuck rows have |w| < 1e-10 (rounding), slipping rows above 1e-6
    exact = r.params.clutch.friction_model == "stick-slip"
    iv = _crossings(t[after], w[after], 1e-9 if exact else r.params.clutch.karnopp_band, exact)
    merged = []
    for a, b in iv:
        if merged and a - merged[-1][1] < t_min:
            merged[-1][1] = b
        else:
            merged.append([a, b])
    spans = [b - a for a, b in merged] + [b[0] - a[1] for a, b in zip(iv, iv[1:], strict=False)]
    margin = min((abs(s - t_min) for s in spans), default=np.inf)
    return sum(b - a >= t_min for a, b in merged), margin, iv


@pytest.fixture(scope="module")
def dense_paper():
    """The paper engagements to 9 s (re-slips after the release) at 20 kHz rows, by lining and
    friction model."""
    return {(lin, fm): cj.simulate(cj.paper_parameters(lin).replace(
        **{"solver.t_end": 9.0, "solver.output_rate_hz": 20000.0, "clutch.friction_model": fm}))
        for lin in cj.PAPER_LININGS for fm in ("karnopp", "stick-slip")}


# measured: frequency 1e-7 Hz (the default 1 kHz rows), energy 2e-5 (the trapezoidal rule),
# lock-up 1e-9 s (from the 20 kHz rows)
_TOLERANCES = {"judder_frequency_hz": dict(abs=1e-5), "energy_dissipated_J": dict(rel=1e-4)}


@pytest.mark.parametrize("lining", ["A", "A-const", "B", "C", "D"])
def test_paper_metrics_equal_an_independent_computation(paper_results, dense_paper, lining):
    r = paper_results[lining]
    ref = _independent_metrics(r)
    for name, v in ref.items():
        assert r.metrics[name] == pytest.approx(v, **_TOLERANCES.get(name, dict(rel=1e-10))), name
    assert r.metrics["locked_up"] and r.metrics["reslips"] == 0  # t_end 5 s: locked to the end
    # lock-up: the first crossing of |w| = w0, extrapolated from the last three slipping rows
    d = dense_paper[lining, "karnopp"]
    t, w = d.t, d.speed["flywheel"] - d.speed["disc"]
    (t_exit, t_lock), *_ = _crossings(t[t > d.contact_time], w[t > d.contact_time], 0.1)
    assert r.metrics["lockup_time_s"] == pytest.approx(t_lock, abs=1e-8)


# re-slips of the paper engagements to 9 s. Counting every exit from the band gave A 11 (one
# exit of under 1 ms), B 6, C 9 or 10 by the method (a grazing exit); stick-slip A 30, B 15.
PAPER_RESLIPS_9S = {("A", "karnopp"): 10, ("A-const", "karnopp"): 1, ("B", "karnopp"): 5,
                    ("C", "karnopp"): 9, ("D", "karnopp"): 0,
                    ("A", "stick-slip"): 28, ("A-const", "stick-slip"): 3,
                    ("B", "stick-slip"): 15, ("C", "stick-slip"): 18, ("D", "stick-slip"): 5}


@pytest.mark.parametrize("case", list(PAPER_RESLIPS_9S), ids="-".join)
def test_paper_reslips_equal_an_independent_count_on_a_dense_trajectory(dense_paper, case):
    from clutchjudder.metrics import RESLIP_MIN_DURATION_S
    d = dense_paper[case]
    count, margin, iv = _independent_reslips(d, RESLIP_MIN_DURATION_S)
    # conclusive only if no duration or gap is nearer the minimum than the crossings' error:
    # measured 7 us at most against the events, the nearest 5.9 us (A, stick-slip: 1.0059 ms)
    ends = [e.t for e in d.events if e.kind in ("slip", "lock_up") and e.t > d.lockup_time]
    crossings = np.ravel(iv)[:len(ends)]
    assert len(crossings) == len(ends)
    error = np.abs(crossings - ends).max(initial=0.0)
    assert error < 1e-5 and margin > 2 * error
    r = cj.simulate(d.params.replace(**{"solver.output_rate_hz": 1000.0}))
    assert d.metrics["reslips"] == r.metrics["reslips"] == count == PAPER_RESLIPS_9S[case]


def test_reslip_count_on_synthetic_events():
    # the definition on hand-made events: lock-up at 5 s, then (kind, t) pairs
    from clutchjudder import _core
    p = cj.paper_parameters("B")
    model = p.to_native()
    k = _core.EVENT_KINDS
    t = np.linspace(model.contact_time, 6.0, 50)
    rows = _rows(t, speed_flywheel=100.0)
    events = [(4.0, "slip", 1), (4.1, "lock_up", 0),  # a lock-up before contact does not count
              (5.0, "lock_up", 0),
              (5.1, "slip", 1), (5.1005, "lock_up", 0),  # 0.5 ms: grazing, not counted
              (5.2, "slip", 1), (5.2008, "lock_up", 0),  # 0.8 ms, back in the band 0.3 ms,
              (5.2011, "slip", 1), (5.2016, "lock_up", 0),  # out 0.5 ms: one of 1.6 ms
              (5.3, "slip", 1), (5.3004, "slip", -1), (5.3012, "lock_up", 0),  # 1.2 ms, reversing
              (5.5, "slip", -1), (5.50105, "lock_up", 0),  # 1.05 ms: counted
              (5.9995, "slip", 1)]  # open at t_end, 0.5 ms: not counted
    ev = np.array([(tt, k[kind], v) for tt, kind, v in events], dtype=float)
    m = dict(zip(_core.METRIC_NAMES, _core.compute_metrics(
        model, rows, ev, p.vehicle.travel_per_input_radian), strict=True))
    assert m["lockup_time_s"] == 5.0
    assert m["reslips"] == 3
    ev[-1, 0] = 5.9985  # 1.5 ms before t_end: counted
    m = dict(zip(_core.METRIC_NAMES, _core.compute_metrics(
        model, rows, ev, p.vehicle.travel_per_input_radian), strict=True))
    assert m["reslips"] == 4


# ---- judder_frequency_reliable -------------------------------------------------------------

def _native_metrics(window_s, f_hz):
    """compute_metrics on synthetic rows: a sinusoid of f_hz in a slip window of window_s."""
    from clutchjudder import _core
    p = cj.paper_parameters("B")
    model = p.to_native()
    t = model.contact_time + np.arange(0, window_s, 1e-3)
    rows = _rows(t, speed_flywheel=100.0, torque_propeller_shaft=np.sin(2 * np.pi * f_hz * t))
    m = _core.compute_metrics(model, rows, np.empty((0, 3)), p.vehicle.travel_per_input_radian)
    return cj.metrics.metrics_dict(m)


def test_judder_frequency_reliable_needs_three_periods_in_the_slip_window():
    assert cj.metrics.MIN_JUDDER_PERIODS == 3.0
    long = _native_metrics(1.0, 7.0)   # 7 periods
    assert long["judder_frequency_hz"] == pytest.approx(7.0, abs=1e-2)
    assert long["judder_frequency_reliable"] is True
    short = _native_metrics(0.4, 5.0)  # 2 periods: a frequency, but not a reliable one
    assert np.isfinite(short["judder_frequency_hz"])
    assert short["judder_frequency_reliable"] is False
    none = _native_metrics(0.2, 7.0)   # shorter than the minimum window: no frequency
    assert np.isnan(none["judder_frequency_hz"]) and none["judder_frequency_reliable"] is False


def test_judder_frequency_reliable_on_the_paper_cases(paper_results):
    b = paper_results["B"].metrics
    window = b["lockup_time_s"] - b["contact_time_s"]
    assert b["judder_frequency_reliable"] is True and b["judder_frequency_hz"] * window >= 3
    # the as-printed reading: about 2 Hz in a 0.55 s window, fewer than 3 periods
    r = cj.simulate(cj.paper_parameters("B", "as-printed"))
    m = r.metrics
    assert m["judder_frequency_hz"] * (m["lockup_time_s"] - m["contact_time_s"]) < 3
    assert m["judder_frequency_reliable"] is False


def test_run_batch_carries_judder_frequency_reliable():
    from clutchjudder.batch import run_batch
    b = run_batch([cj.paper_parameters("B"), cj.paper_parameters("B", "as-printed")])
    assert list(b.metrics["judder_frequency_reliable"]) == [1.0, 0.0]
