"""plot_engagement / save_figure: the figure shows exactly the result's data, headless."""

import math
import os
import subprocess
import sys

import numpy as np
import pytest
from matplotlib.figure import Figure

import clutchjudder as cj
from clutchjudder.metrics import dynamic_propshaft_torque
from clutchjudder.plotting import plot_engagement, save_figure

RPM = 60.0 / (2.0 * math.pi)


@pytest.fixture(scope="module")
def result_b():
    return cj.simulate(cj.paper_parameters("B"), output_rate_hz=200)


def lines_by_gid(fig):
    out = {}
    for ax in fig.axes:
        for line in ax.get_lines():
            if line.get_gid():
                out[line.get_gid()] = line
    return out


def test_png_is_written(result_b, tmp_path):
    fig = plot_engagement(result_b)
    path = save_figure(fig, tmp_path / "b.png")
    assert path.exists() and path.stat().st_size > 20_000
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_lines_hold_the_result_data_over_the_default_range(result_b):
    r = result_b
    fig = plot_engagement(r)
    t0, t1 = r.contact_time - 0.1, r.t[-1]
    sel = (r.t >= t0) & (r.t <= t1)
    lines = lines_by_gid(fig)
    for body in ("flywheel", "disc", "gearbox", "vehicle"):
        line = lines[f"speed.{body}"]
        np.testing.assert_array_equal(line.get_xdata(), r.t[sel])
        np.testing.assert_allclose(line.get_ydata(), r.speed[body][sel] * RPM, rtol=1e-14)
    np.testing.assert_array_equal(lines["clamp_load"].get_ydata(), r.clamp_load[sel])
    np.testing.assert_array_equal(lines["torque.friction"].get_ydata(), r.friction_torque[sel])
    np.testing.assert_array_equal(lines["torque.propeller_shaft"].get_ydata(),
                                  r.torque["propeller_shaft"][sel])
    np.testing.assert_array_equal(lines["torque.propeller_shaft_dynamic"].get_ydata(),
                                  dynamic_propshaft_torque(r)[sel])
    speed_ax, torque_ax = lines["speed.flywheel"].axes, lines["torque.friction"].axes
    assert speed_ax.get_xlim() == pytest.approx((t0, t1))
    assert lines["clamp_load"].axes is not speed_ax  # the twin right axis
    assert "rpm" in speed_ax.get_ylabel() and "[N]" in lines["clamp_load"].axes.get_ylabel()
    assert "N m" in torque_ax.get_ylabel()
    assert "[s]" in lines["vehicle_acceleration"].axes.get_xlabel()  # the bottom panel


def test_contact_and_lockup_are_marked(result_b):
    fig = plot_engagement(result_b)
    lines = [ln for ax in fig.axes for ln in ax.get_lines()]
    contact = [ln for ln in lines if ln.get_gid() == "event.contact"]
    lockup = [ln for ln in lines if ln.get_gid() == "event.lock-up"]
    assert len(contact) == 2 and len(lockup) == 2  # speed and torque panels
    assert contact[0].get_xdata()[0] == result_b.contact_time
    assert lockup[0].get_xdata()[0] == result_b.lockup_time
    box = [t for ax in fig.axes for t in ax.texts if t.get_gid() == "metrics"]
    assert len(box) == 1
    text = box[0].get_text()
    assert f"{result_b.lockup_time:.3f} s" in text
    assert f"{result_b.metrics['judder_frequency_hz']:.2f} Hz" in text
    assert f"{result_b.metrics['judder_torque_pp_Nm']:.1f} N m" in text
    assert f"{result_b.metrics['flywheel_drop_pct']:.1f} %" in text


def test_explicit_range_title_and_figure_reuse(result_b):
    fig = Figure()
    out = result_b.plot(fig=fig, t_range=(4.5, 4.7), title="my title")
    assert out is fig and fig._suptitle.get_text() == "my title"
    line = lines_by_gid(fig)["speed.disc"]
    sel = (result_b.t >= 4.5) & (result_b.t <= 4.7)
    np.testing.assert_allclose(line.get_ydata(), result_b.speed["disc"][sel] * RPM, rtol=1e-14)
    n_axes = len(fig.axes)
    result_b.plot(fig=fig)  # drawing again into the same figure replaces its content
    assert len(fig.axes) == n_axes == 5  # four panels and the clamp load's right axis
    with pytest.raises(ValueError, match="t_range"):
        plot_engagement(result_b, t_range=(4.7, 4.5))


def test_without_lockup_and_before_contact(tmp_path):
    r = cj.simulate(cj.paper_parameters("C"), t_end=4.5, output_rate_hz=200)
    assert math.isnan(r.lockup_time)
    fig = plot_engagement(r, dynamic_torque=False)
    gids = {ln.get_gid() for ax in fig.axes for ln in ax.get_lines()}
    assert "event.contact" in gids and "event.lock-up" not in gids
    assert "torque.propeller_shaft_dynamic" not in gids
    box = next(t for ax in fig.axes for t in ax.texts if t.get_gid() == "metrics")
    assert "not reached" in box.get_text()
    save_figure(fig, tmp_path / "c.pdf")
    assert (tmp_path / "c.pdf").stat().st_size > 5_000

    early = cj.simulate(cj.paper_parameters("C"), t_end=1.0, output_rate_hz=200)
    fig = plot_engagement(early)  # contact after the end: the whole run is shown
    np.testing.assert_array_equal(lines_by_gid(fig)["speed.flywheel"].get_xdata(), early.t)


def test_headless_without_pyplot(tmp_path):
    code = (
        "import sys, clutchjudder as cj\n"
        "r = cj.simulate(cj.paper_parameters('A'), output_rate_hz=100)\n"
        "from clutchjudder.plotting import save_figure\n"
        f"save_figure(r.plot(), {str(tmp_path / 'a.png')!r}, dpi=50)\n"
        "assert 'matplotlib.pyplot' not in sys.modules\n"
    )
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "MPLBACKEND")}
    subprocess.run([sys.executable, "-c", code], check=True, env=env, timeout=120)
    assert (tmp_path / "a.png").stat().st_size > 5_000


def _patches(fig, gid):
    return [p for ax in fig.axes for p in ax.patches if p.get_gid() == gid]


def test_slip_and_acceleration_panels_and_the_metric_window(result_b):
    r = result_b
    fig = plot_engagement(r)
    lines = lines_by_gid(fig)
    sel = (r.t >= r.contact_time - 0.1) & (r.t <= r.t[-1])
    np.testing.assert_allclose(lines["slip_speed"].get_ydata(), r.slip_speed[sel] * RPM, rtol=1e-14)
    assert "slip speed [rpm]" in lines["slip_speed"].axes.get_ylabel()
    J = r.params.inertias.as_array()
    accel = r.torque["tyres"] / J[6] * r.params.vehicle.travel_per_input_radian
    np.testing.assert_allclose(lines["vehicle_acceleration"].get_ydata(), accel[sel], rtol=1e-14)
    assert "m/s" in lines["vehicle_acceleration"].axes.get_ylabel()
    assert "vehicle_acceleration_dynamic" in lines
    # the metric window: contact to lock-up, one shaded span per panel
    spans = _patches(fig, "metric_window")
    assert len(spans) == 4
    x0 = spans[0].get_x()
    assert x0 == pytest.approx(r.contact_time)
    assert x0 + spans[0].get_width() == pytest.approx(r.lockup_time)
    assert len(_patches(fig, "karnopp_band")) == 1
    assert not _patches(fig, "reslip")  # none to 5 s


def test_reslips_are_marked():
    r = cj.simulate(cj.paper_parameters("B").replace(**{"solver.t_end": 9.0}), output_rate_hz=200)
    n = r.metrics["reslips"]
    assert n > 0
    from clutchjudder.plotting import reslip_intervals
    intervals = reslip_intervals(r)
    assert len(intervals) == n and all(b > a > r.lockup_time for a, b in intervals)
    fig = plot_engagement(r)
    assert len(_patches(fig, "reslip")) == n
    markers = lines_by_gid(fig)["event.reslips"]
    np.testing.assert_allclose(markers.get_xdata(), [a for a, _ in intervals])
    assert markers.axes is lines_by_gid(fig)["slip_speed"].axes
