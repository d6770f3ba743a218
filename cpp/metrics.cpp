#include "metrics.hpp"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <limits>

namespace clutchjudder {

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kPi = 3.14159265358979323846;
constexpr double kRadPerSecToRpm = 60.0 / (2.0 * kPi);

double peak_to_peak(const std::vector<double>& x) {
  if (x.empty()) return kNaN;
  const auto mm = std::minmax_element(x.begin(), x.end());
  return *mm.second - *mm.first;
}

// Calls visit(k, p_re, p_im) with the phasor exp(-2 pi i f k dt) for every sample k, by
// rotation (one complex multiply per sample instead of a sine and a cosine), in real
// arithmetic: std::complex's operator* calls __muldc3 for its NaN checks.
template <class Visit>
void for_each_phasor(std::size_t n, double dt, double f, Visit&& visit) {
  const double phase = -2.0 * kPi * f * dt;
  const double step_re = std::cos(phase), step_im = std::sin(phase);
  double p_re = 1.0, p_im = 0.0;
  for (std::size_t k = 0; k < n; ++k) {
    visit(k, p_re, p_im);
    const double re = p_re * step_re - p_im * step_im;
    p_im = p_re * step_im + p_im * step_re;
    p_re = re;
    if ((k & 63) == 63) {  // keep |phasor| = 1 over long records
      const double r = std::hypot(p_re, p_im);
      p_re /= r;
      p_im /= r;
    }
  }
}

// |sum_k w_k x_k exp(-2 pi i f t_k)| on a uniform grid t_k = t0 + k dt.
double amplitude(const std::vector<double>& wx, double dt, double f) {
  double s_re = 0.0, s_im = 0.0;
  for_each_phasor(wx.size(), dt, f, [&](std::size_t k, double p_re, double p_im) {
    s_re += wx[k] * p_re;
    s_im += wx[k] * p_im;
  });
  return std::hypot(s_re, s_im);
}

// A(f) = |S(f)|^2 for S(f) = sum_k w_k x_k exp(-2 pi i f k dt): dA/df and d2A/df2 in one pass
// (the phasor weighted by 1, k and k^2), what Newton's method needs.
void power_derivatives(const std::vector<double>& wx, double dt, double f, double& dA, double& d2A) {
  double ar = 0, ai = 0, br = 0, bi = 0, cr = 0, ci = 0;
  for_each_phasor(wx.size(), dt, f, [&](std::size_t k, double p_re, double p_im) {
    const double kk = static_cast<double>(k), v_re = wx[k] * p_re, v_im = wx[k] * p_im;
    ar += v_re; ai += v_im;
    br += kk * v_re; bi += kk * v_im;
    cr += kk * kk * v_re; ci += kk * kk * v_im;
  });
  // S' = -i kappa b, S'' = -kappa^2 c with kappa = 2 pi dt.
  const double kappa = 2.0 * kPi * dt;
  dA = 2.0 * kappa * (ar * bi - ai * br);
  d2A = 2.0 * kappa * kappa * (br * br + bi * bi - ar * cr - ai * ci);
}

// The same amplitudes on a whole uniform grid f_j = f0 + j df, j < count: each sample's
// phasor w_k x_k exp(-2 pi i f_j t_k) is advanced from one frequency to the next by its own
// fixed rotation, so the work is element-wise over the samples (vectorised by Eigen) instead
// of one recurrence per frequency; four times faster on the slip window of a paper engagement.
std::vector<double> grid_amplitudes(const std::vector<double>& wx, double dt, double f0, double df,
                                    int count) {
  const Eigen::Index n = static_cast<Eigen::Index>(wx.size());
  Eigen::ArrayXd p_re(n), p_im(n), r_re(n), r_im(n), tmp(n);
  // exp(-2 pi i f k dt) by exact sines and cosines every 32 samples, by rotation between
  const double a0 = -2.0 * kPi * f0 * dt, a1 = -2.0 * kPi * df * dt;
  const double s0_re = std::cos(a0), s0_im = std::sin(a0), s1_re = std::cos(a1), s1_im = std::sin(a1);
  double e0_re = 1, e0_im = 0, e1_re = 1, e1_im = 0;
  for (Eigen::Index k = 0; k < n; ++k) {
    if ((k & 31) == 0) {
      const double kk = static_cast<double>(k);
      e0_re = std::cos(a0 * kk); e0_im = std::sin(a0 * kk);
      e1_re = std::cos(a1 * kk); e1_im = std::sin(a1 * kk);
    }
    p_re[k] = wx[k] * e0_re;
    p_im[k] = wx[k] * e0_im;
    r_re[k] = e1_re;
    r_im[k] = e1_im;
    const double n0 = e0_re * s0_re - e0_im * s0_im, n1 = e1_re * s1_re - e1_im * s1_im;
    e0_im = e0_re * s0_im + e0_im * s0_re;
    e1_im = e1_re * s1_im + e1_im * s1_re;
    e0_re = n0;
    e1_re = n1;
  }
  std::vector<double> out(count);
  for (int j = 0; j < count; ++j) {
    out[j] = std::hypot(p_re.sum(), p_im.sum());
    tmp = p_re * r_re - p_im * r_im;
    p_im = p_re * r_im + p_im * r_re;
    p_re = tmp;
  }
  return out;
}

}  // namespace

const std::array<const char*, kMetrics>& metric_names() {
  static const std::array<const char*, kMetrics> names = {
      "contact_time_s",        "lockup_time_s",        "locked_up",
      "reslips",               "flywheel_drop_pct",    "judder_frequency_hz",
      "judder_torque_pp_Nm",   "gearbox_speed_pp_rpm", "vehicle_accel_pp_mps2",
      "energy_dissipated_J",   "max_friction_torque_Nm", "final_speed_rpm",
      "judder_frequency_reliable"};
  return names;
}

double dominant_frequency(const double* t, const double* x, int n, double f_low, double f_high) {
  if (n < 8) return kNaN;
  const double T = t[n - 1] - t[0];
  if (!(T >= kMinWindow)) return kNaN;
  const double dt = T / (n - 1);
  f_high = std::min(f_high, 0.4 / dt);
  if (!(f_high > f_low)) return kNaN;
  // Linear least-squares trend removed, then the Hann window (numpy.hanning's form).
  double st = 0, sx = 0, stt = 0, stx = 0;
  for (int k = 0; k < n; ++k) {
    const double tk = t[k] - t[0];
    st += tk; sx += x[k]; stt += tk * tk; stx += tk * x[k];
  }
  const double slope = (n * stx - st * sx) / (n * stt - st * st);
  const double icept = (sx - slope * st) / n;
  std::vector<double> wx(n);
  for (int k = 0; k < n; ++k) {
    const double w = 0.5 - 0.5 * std::cos(2.0 * kPi * k / (n - 1));
    wx[k] = w * (x[k] - icept - slope * (t[k] - t[0]));
  }
  const double df = 1.0 / (8.0 * T);
  const int count = static_cast<int>(std::floor((f_high - f_low) / df + 1e-9)) + 1;
  const std::vector<double> a = grid_amplitudes(wx, dt, f_low, df, count);
  double best_f = f_low, best_a = -1.0;
  for (int j = 0; j < count; ++j)
    if (a[j] > best_a) { best_a = a[j]; best_f = f_low + j * df; }
  if (!(best_a > 0.0)) return kNaN;
  // Newton's method on dA/df = 0 from the best grid point, inside the main lobe (4/T wide,
  // the grid 1/(8T)): quadratic convergence, 3-5 passes over the samples.
  double lo = std::max(f_low, best_f - df), hi = std::min(f_high, best_f + df);
  double f_n = best_f;
  for (int it = 0; it < 20; ++it) {
    double dA, d2A;
    power_derivatives(wx, dt, f_n, dA, d2A);
    if (!(d2A < 0.0)) break;  // not concave here: golden section below
    const double next = f_n - dA / d2A;
    if (!(next > lo && next < hi)) break;
    if (std::fabs(next - f_n) <= 1e-9) return next;
    f_n = next;
  }
  // Golden-section refinement of the maximum between the neighbouring grid points.
  const double g = 0.5 * (std::sqrt(5.0) - 1.0);
  double c = hi - g * (hi - lo), d = lo + g * (hi - lo);
  double fc = amplitude(wx, dt, c), fd = amplitude(wx, dt, d);
  while (hi - lo > 1e-7) {
    if (fc > fd) { hi = d; d = c; fd = fc; c = hi - g * (hi - lo); fc = amplitude(wx, dt, c); }
    else { lo = c; c = d; fc = fd; d = lo + g * (hi - lo); fd = amplitude(wx, dt, d); }
  }
  return 0.5 * (lo + hi);
}

std::vector<double> oscillation(const double* t, const double* x, int n, double period) {
  std::vector<double> out;
  if (n < 5) return std::vector<double>(std::max(n, 0), 0.0);
  const double dt = (t[n - 1] - t[0]) / (n - 1);
  const int m = std::isfinite(period) ? static_cast<int>(std::lround(period / dt)) : 0;
  if (m >= 2 && m < n) {
    // Centred moving average over exactly one period: that period's sinusoid has zero mean
    // over the window, so it stays in the residual while the smooth trend is removed.
    out.resize(n - m + 1);
    double sum = 0.0;
    for (int k = 0; k < m; ++k) sum += x[k];
    const int start = m / 2;
    for (int j = 0; j + m <= n; ++j) {
      if (j > 0) sum += x[j + m - 1] - x[j - 1];
      out[j] = x[start + j] - sum / m;
    }
    return out;
  }
  // Cubic least-squares trend on a scaled abscissa (well conditioned).
  const double span = std::max(t[n - 1] - t[0], 1e-300);
  Eigen::Matrix4d A = Eigen::Matrix4d::Zero();
  Eigen::Vector4d b = Eigen::Vector4d::Zero();
  for (int k = 0; k < n; ++k) {
    const double tau = (t[k] - t[0]) / span;
    const Eigen::Vector4d p(1.0, tau, tau * tau, tau * tau * tau);
    A += p * p.transpose();
    b += p * x[k];
  }
  const Eigen::Vector4d c = A.ldlt().solve(b);
  out.resize(n);
  for (int k = 0; k < n; ++k) {
    const double tau = (t[k] - t[0]) / span;
    out[k] = x[k] - (c[0] + tau * (c[1] + tau * (c[2] + tau * c[3])));
  }
  return out;
}

int count_reslips(const Event* events, int n_events, double t_lock, double t_end) {
  int count = 0;
  bool open = false;       // out of the band now
  double start = 0.0;      // start of the current (merged) slip interval
  double last_end = -1.0;  // end of the last slip interval; < 0 while there is none
  auto close = [&](double t) {  // the slip interval [start, t) ended
    if (t - start >= kReslipMinDuration) ++count;
    last_end = t;
    open = false;
  };
  for (int i = 0; i < n_events; ++i) {
    const Event& e = events[i];
    if (!(e.t > t_lock)) continue;
    if (e.kind == EventSlip && !open) {
      if (last_end >= 0.0 && e.t - last_end < kReslipMinDuration) {
        // back in the band for less than the minimum: the interval before goes on
        if (last_end - start >= kReslipMinDuration) --count;
        open = true;
      } else {
        start = e.t;
        open = true;
      }
    } else if (e.kind == EventLockUp && open) {
      close(e.t);
    }
  }
  if (open) close(t_end);
  return count;
}

void compute_metrics(const ModelData& m, const double* rows, int n_rows, const Event* events,
                     int n_events, double travel_per_radian, double* out) {
  for (int i = 0; i < kMetrics; ++i) out[i] = kNaN;
  out[MetricContactTime] = m.contact_time;
  if (n_rows < 1) return;
  auto at = [&](int r, int c) { return rows[static_cast<long>(r) * kColumns + c]; };

  double t_lock = kNaN;
  for (int i = 0; i < n_events; ++i)
    if (events[i].kind == EventLockUp && events[i].t >= m.contact_time) { t_lock = events[i].t; break; }
  const bool locked = std::isfinite(t_lock);
  out[MetricLockupTime] = t_lock;
  out[MetricLockedUp] = locked ? 1.0 : 0.0;
  out[MetricReslips] = locked ? count_reslips(events, n_events, t_lock, at(n_rows - 1, ColTime)) : 0.0;

  const double w_start = at(0, ColSpeed0);
  if (locked) {
    // Flywheel speed at lock-up, linear between the output samples around it.
    double w_lock = at(n_rows - 1, ColSpeed0);
    for (int r = 1; r < n_rows; ++r) {
      if (at(r, ColTime) >= t_lock) {
        const double t0 = at(r - 1, ColTime), t1 = at(r, ColTime);
        const double s = t1 > t0 ? (t_lock - t0) / (t1 - t0) : 1.0;
        w_lock = at(r - 1, ColSpeed0) + s * (at(r, ColSpeed0) - at(r - 1, ColSpeed0));
        break;
      }
    }
    out[MetricFlywheelDrop] = 100.0 * (w_start - w_lock) / w_start;
  }

  // The slip window [contact, lock-up] (or [contact, end]).
  const double t_end = locked ? t_lock : at(n_rows - 1, ColTime);
  const auto& J = m.inertia;
  const double j_driven = J[1] + J[2] + J[3] + J[4] + J[5] + J[6];
  const double j_down = J[4] + J[5] + J[6];
  std::vector<double> tw, torque_dyn, gearbox, accel;
  for (int r = 0; r < n_rows; ++r) {
    const double t = at(r, ColTime);
    if (t < m.contact_time || t > t_end) continue;
    const double mf = at(r, ColFrictionTorque);
    tw.push_back(t);
    // Propshaft torque less the part that accelerates bodies 4-6 as a rigid chain would.
    torque_dyn.push_back(at(r, ColTorque0 + 2) - mf * j_down / j_driven);
    gearbox.push_back(at(r, ColSpeed0 + 3));
    accel.push_back((at(r, ColTorque0 + 4) / J[6] - mf / j_driven) * travel_per_radian);
  }
  const int nw = static_cast<int>(tw.size());
  const double f = dominant_frequency(tw.data(), torque_dyn.data(), nw, kJudderBandLow,
                                      kJudderBandHigh);
  out[MetricJudderFrequency] = f;
  // at least kMinJudderPeriods periods of f in the slip window (0 without a frequency)
  out[MetricJudderFrequencyReliable] =
      nw > 1 && std::isfinite(f) && f * (tw[nw - 1] - tw[0]) >= kMinJudderPeriods ? 1.0 : 0.0;
  out[MetricJudderTorquePP] = peak_to_peak(torque_dyn);
  if (nw > 0) {
    std::vector<double> osc = oscillation(tw.data(), gearbox.data(), nw, 1.0 / f);
    out[MetricGearboxSpeedPP] = peak_to_peak(osc) * kRadPerSecToRpm;
  }
  out[MetricVehicleAccelPP] = peak_to_peak(accel);

  out[MetricEnergyDissipated] = at(n_rows - 1, ColClutchEnergy);
  double max_mf = 0.0;
  for (int r = 0; r < n_rows; ++r) max_mf = std::max(max_mf, std::fabs(at(r, ColFrictionTorque)));
  out[MetricMaxFrictionTorque] = max_mf;
  out[MetricFinalSpeed] = at(n_rows - 1, ColSpeed0) * kRadPerSecToRpm;
}

}  // namespace clutchjudder
