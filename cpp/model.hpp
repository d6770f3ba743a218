// The 7-DOF torsional judder model of Centea, Rahnejat & Menday (2001), as
// specified in shared/spec/MODEL.md.  Pure physics: no solver, no Python.
//
// Bodies (all referred to the gearbox input shaft, MODEL.md 1):
//   0 flywheel, 1 disc, 2 hub, 3 gearbox, 4 differential, 5 wheels, 6 vehicle.
//
// State vector (14, SI):
//   y[0..6]   body speeds w0..w6                               [rad/s]
//   y[7]      flywheel angle theta0                            [rad]
//   y[8]      disc angle theta1                                [rad]
//   y[9..13]  twists  th1-th2 (damper), th2-th3 (input shaft), th3-th4 (propshaft),
//             th4-th5 (half-shafts), th5-th6 (tyres)           [rad]
// Twists rather than absolute angles are integrated so that the error test acts on
// the quantities the spring torques depend on (a 1e-6 relative error on a 500 rad
// flywheel angle would otherwise swamp a 6e-3 rad shaft twist).
//
// Every non-smooth function of the model is written per "mode" (friction region,
// torque cap, damper stage) and extended smoothly beyond its region, so that the
// integrator sees a smooth right-hand side between switching events, which the
// driver locates as roots (MODEL.md 6).
#pragma once

#include <Eigen/Core>
#include <array>
#include <cmath>
#include <cstdlib>
#include <limits>
#include <vector>

#include "hermite.hpp"

namespace clutchjudder {

constexpr int kBodies = 7;
constexpr int kStates = 14;
constexpr int kTwists = 5;
constexpr int kMaxDamperBreaks = 7;
constexpr int kMaxPolyCoefficients = 12;

using State = Eigen::Matrix<double, kStates, 1>;
using Jacobian = Eigen::Matrix<double, kStates, kStates>;

// Where the friction interface is (MODEL.md 3, Eqs. 6-7).
// Stuck only exists in the exact stick-slip model: the disc moves with the flywheel.
enum FrictionRegion : int { SlipNegative = -1, Band = 0, SlipPositive = 1, Stuck = 2 };

struct Mode {
  int friction = SlipPositive;  // FrictionRegion
  bool capped = false;          // friction torque limited by the engine torque M_e
  int damper = 0;               // damper stage index, 0 .. n_breaks
};

// mu(v) of a lining: polynomial in v (ascending powers) or tabulated (PCHIP).
struct FrictionLaw {
  int n_coefficients = 0;  // > 0: polynomial; 0: table
  std::array<double, kMaxPolyCoefficients> coefficients{};  // a0 + a1 v + a2 v^2 ...
  HermiteCurve table;  // mu against v [m/s], linear beyond the measured range

  void eval(double v, double& mu, double& dmu_dv) const {
    if (n_coefficients > 0) {
      mu = coefficients[n_coefficients - 1];
      dmu_dv = 0.0;
      for (int k = n_coefficients - 2; k >= 0; --k) {  // Horner, value and slope together
        dmu_dv = dmu_dv * v + mu;
        mu = mu * v + coefficients[k];
      }
    } else {
      table.eval(v, mu, dmu_dv);
    }
  }
};

// Piecewise-linear damper spring (MODEL.md 2, Eq. 5): breakpoints sorted ascending
// (0 is one of them), torques at them, one stiffness per stage.
struct DamperCurve {
  int n_breaks = 0;
  std::array<double, kMaxDamperBreaks> angle{};               // [rad]
  std::array<double, kMaxDamperBreaks> torque{};              // [N m] at each angle
  std::array<double, kMaxDamperBreaks + 1> stiffness{};       // [N m/rad] per stage

  // Each stage's line is anchored at its end nearer zero twist, and the stage holding zero
  // at the origin, so the unloaded damper carries exactly no torque whatever the rounding
  // (with fused multiply-adds, torque(break) + k (0 - break) is not 0, and the run before
  // cushion contact is then not quiescent). Set by prepare().
  std::array<double, kMaxDamperBreaks + 1> anchor_angle{}, anchor_torque{};

  void prepare() {
    for (int s = 0; s <= n_breaks; ++s) {
      const bool above = s > 0 && angle[s - 1] >= 0.0;        // stage within twist >= 0
      const bool below = s < n_breaks && angle[s] <= 0.0;     // stage within twist <= 0
      const int k = above ? s - 1 : s;
      anchor_angle[s] = (above || below) ? angle[k] : 0.0;
      anchor_torque[s] = (above || below) ? torque[k] : 0.0;
    }
  }

  int stage_of(double twist) const {
    int s = 0;
    while (s < n_breaks && twist > angle[s]) ++s;
    return s;
  }
  // Torque in a given stage, extended linearly beyond it.
  double torque_in(int stage, double twist) const {
    return anchor_torque[stage] + stiffness[stage] * (twist - anchor_angle[stage]);
  }
};

struct ModelData {
  std::array<double, kBodies> inertia{};        // reduced inertias J0..J6 [kg m^2]
  std::array<double, 4> shaft_stiffness{};      // k23, k34, k45, k56 [N m/rad]
  std::array<double, kTwists> damping{};        // c12 (damper), c23, c34, c45, c56 [N m s/rad]
  DamperCurve damper;

  FrictionLaw friction;
  double mean_radius = 0.1;       // R [m]
  double friction_faces = 2.0;    // number of rubbing faces
  double torque_cap = 200.0;      // M_e [N m]
  double band_speed = 0.1;        // omega0, Karnopp band half-width [rad/s]
  // false: the paper's Karnopp band (Eqs. 6-7). true: exact stick-slip, the disc locked to
  // the flywheel while the torque that holds it is within the static capacity.
  bool exact_stick_slip = false;

  // Clamp load F_n(t) = F_max g(u), u = (travel(t) - contact travel) / cushion travel.
  double max_clamp_load = 6000.0;  // F_max [N]
  double plate_travel = 4.5e-3;    // total pressure-plate travel [m]
  double cushion_travel = 0.7e-3;  // travel over which the cushion is compressed [m]
  double release_time = 5.0;       // pedal release duration [s]
  HermiteCurve cushion;            // g: load fraction against compression fraction
  HermiteCurve release;            // h: travel fraction against time fraction

  // Derived at set-up (finalize()).
  double contact_time = 0.0;  // first t with travel(t) = plate_travel - cushion_travel [s]
  // Reciprocals for the RHS: a division costs several multiplications.
  double inv_release_time = 0.0, inv_cushion_travel = 0.0;
  std::array<double, kBodies> inv_inertia{};  // 1 / J [1/(kg m^2)]
  double inv_band_speed = 0.0;                 // 1 / omega0 [s/rad]
  double lock_share = 0.0;                     // J0 / (J0 + J1), see stuck_share()
  // From the release profile's last knot on, h is held (Extrapolation::Clamp) and F_n with it:
  // tau = t / release_time at that knot, and F_n [N] and dF_n/dt [N/s] from there on.
  double held_tau = std::numeric_limits<double>::infinity();
  double held_load = 0.0, held_load_rate = 0.0;

  void finalize();
};

// F_n and dF_n/dt [N, N/s] at a release travel fraction h and its rate dh/dtau (MODEL.md 4).
inline void clamp_load_at_travel(const ModelData& m, double h, double dh, double& fn, double& dfn_dt) {
  fn = 0.0;
  dfn_dt = 0.0;
  const double u = (m.plate_travel * h - (m.plate_travel - m.cushion_travel)) * m.inv_cushion_travel;
  if (u <= 0.0) return;
  double g, dg;
  m.cushion.eval(u, g, dg);
  fn = m.max_clamp_load * g;
  dfn_dt = m.max_clamp_load * dg * (m.plate_travel * dh * m.inv_release_time) * m.inv_cushion_travel;
}

// Clamp load and its time derivative at t [N, N/s].
inline void clamp_load(const ModelData& m, double t, double& fn, double& dfn_dt) {
  fn = 0.0;
  dfn_dt = 0.0;
  if (t <= m.contact_time) return;
  const double tau = t * m.inv_release_time;
  if (tau >= m.held_tau) {  // the same numbers as below, computed once (finalize)
    fn = m.held_load;
    dfn_dt = m.held_load_rate;
    return;
  }
  double h, dh;
  m.release.eval(tau, h, dh);
  clamp_load_at_travel(m, h, dh, fn, dfn_dt);
}

inline void ModelData::finalize() {
  inv_release_time = 1.0 / release_time;
  inv_cushion_travel = 1.0 / cushion_travel;
  for (int b = 0; b < kBodies; ++b) inv_inertia[b] = 1.0 / inertia[b];
  damper.prepare();
  inv_band_speed = 1.0 / band_speed;
  lock_share = inertia[0] / (inertia[0] + inertia[1]);
  held_tau = std::numeric_limits<double>::infinity();
  if (!release.empty() && release.outside == Extrapolation::Clamp) {
    // HermiteCurve::eval past its last knot: the last value, slope 0, whatever tau
    held_tau = release.x.back();
    clamp_load_at_travel(*this, release.y.back(), 0.0, held_load, held_load_rate);
  }
  // Contact: first time at which the plate travel reaches the cushion; bisection on the
  // monotone release profile.
  const double target = (plate_travel - cushion_travel) / plate_travel;
  double lo = 0.0, hi = 1.0;
  if (release(0.0) >= target) {
    contact_time = 0.0;
    return;
  }
  for (int it = 0; it < 200 && hi - lo > 1e-16; ++it) {
    const double mid = 0.5 * (lo + hi);
    if (release(mid) >= target) hi = mid; else lo = mid;
  }
  contact_time = hi * release_time;
}

// Friction torque transmitted to the disc (on the flywheel with opposite sign)
// and its derivative with respect to the slip speed w = w0 - w1 (Eqs. 6-7).
struct FrictionState {
  double torque;     // M_f [N m]
  double dtorque;    // dM_f/dw [N m s/rad]
  double mu;         // coefficient of friction in use
  double capacity;   // faces R mu(R max(|w|, w0)) F_n [N m], before the cap
};

inline FrictionState friction_torque(const ModelData& m, const Mode& mode, double w, double fn) {
  FrictionState f{};
  const double R = m.mean_radius;
  const double gain = m.friction_faces * R * fn;
  double mu, dmu;
  if (mode.friction == Band) {
    m.friction.eval(R * m.band_speed, mu, dmu);
    f.mu = mu;
    f.capacity = gain * mu;
    const double edge = mode.capped ? m.torque_cap : f.capacity;
    const double s = edge * m.inv_band_speed;  // Eq. 7
    f.torque = s * w;
    f.dtorque = s;
    return f;
  }
  const double sign = mode.friction == SlipPositive ? 1.0 : -1.0;
  const double v = R * sign * w;  // slip speed at the mean radius, >0 inside the region
  m.friction.eval(v, mu, dmu);
  f.mu = mu;
  f.capacity = gain * mu;
  if (mode.capped) {
    f.torque = sign * m.torque_cap;
    f.dtorque = 0.0;
  } else {
    f.torque = sign * f.capacity;
    f.dtorque = gain * dmu * R;
  }
  return f;
}

// Static capacity of the interface with the disc stuck: min(M_e, faces R mu(0) F_n) [N m].
inline double static_capacity(const ModelData& m, double fn) {
  if (fn <= 0.0) return 0.0;
  double mu, dmu;
  m.friction.eval(0.0, mu, dmu);
  return std::fmin(m.torque_cap, m.friction_faces * m.mean_radius * mu * fn);
}

// With the disc stuck, flywheel and disc share one acceleration -T12 / (J0 + J1); the
// friction torque that enforces it is this share of the damper torque.
inline double stuck_share(const ModelData& m) {
  return m.lock_share;
}

// Spring-damper torques T12..T56 and their stiffnesses [N m, N m/rad].
struct Torques {
  std::array<double, kTwists> torque;
  std::array<double, kTwists> stiffness;
};

inline Torques shaft_torques(const ModelData& m, const Mode& mode, const double* y) {
  Torques T;
  const double* w = y;
  const double* twist = y + 9;
  T.stiffness[0] = m.damper.stiffness[mode.damper];
  T.torque[0] = m.damper.torque_in(mode.damper, twist[0]);
  for (int j = 1; j < kTwists; ++j) {
    T.stiffness[j] = m.shaft_stiffness[j - 1];
    T.torque[j] = T.stiffness[j] * twist[j];
  }
  for (int j = 0; j < kTwists; ++j) T.torque[j] += m.damping[j] * (w[j + 1] - w[j + 2]);
  return T;
}

// Friction torque on the disc in any mode: Eqs. 6-7 while slipping (or in the band), the
// holding torque while stuck.
inline FrictionState friction_at(const ModelData& m, const Mode& mode, const double* y, double fn,
                                 const Torques& T) {
  if (mode.friction != Stuck) return friction_torque(m, mode, y[0] - y[1], fn);
  FrictionState f{};
  double mu, dmu;
  m.friction.eval(0.0, mu, dmu);
  f.mu = mu;
  f.capacity = static_capacity(m, fn);
  f.torque = stuck_share(m) * T.torque[0];
  f.dtorque = 0.0;
  return f;
}

// Power dissipated in the clutch, M_f (w0 - w1), and in the viscous dampers, sum c dw^2 [W]:
// the sinks of the energy balance, integrated alongside the state.
inline void dissipated_power(const ModelData& m, const double* y, double friction_torque, double* p) {
  p[0] = friction_torque * (y[0] - y[1]);
  p[1] = 0.0;
  for (int j = 0; j < kTwists; ++j) {
    const double dw = y[j + 1] - y[j + 2];
    p[1] += m.damping[j] * dw * dw;
  }
}

// Equations of motion (MODEL.md 6); with `power`, also the dissipated power at the same point.
inline void rhs(const ModelData& m, const Mode& mode, double t, const double* y, double* dy,
                double* power = nullptr) {
  double fn, dfn;
  clamp_load(m, t, fn, dfn);
  const Torques T = shaft_torques(m, mode, y);
  const FrictionState f = friction_at(m, mode, y, fn, T);
  const auto& inv_j = m.inv_inertia;
  dy[0] = -f.torque * inv_j[0];
  dy[1] = (f.torque - T.torque[0]) * inv_j[1];
  for (int b = 2; b < kBodies - 1; ++b) dy[b] = (T.torque[b - 2] - T.torque[b - 1]) * inv_j[b];
  dy[6] = T.torque[4] * inv_j[6];
  dy[7] = y[0];
  dy[8] = y[1];
  for (int j = 0; j < kTwists; ++j) dy[9 + j] = y[j + 1] - y[j + 2];
  if (power) dissipated_power(m, y, f.torque, power);
}

// Analytic Jacobian d(rhs)/dy for the same mode.
template <class Matrix>  // Jacobian, or a Map onto SUNDIALS' dense storage
inline void jacobian(const ModelData& m, const Mode& mode, double t, const double* y, Matrix& J) {
  double fn, dfn;
  clamp_load(m, t, fn, dfn);
  const Torques T = shaft_torques(m, mode, y);
  const FrictionState f = friction_at(m, mode, y, fn, T);
  J.setZero();
  // Friction couples w0 and w1 through dM_f/dw, w = w0 - w1.
  J(0, 0) = -f.dtorque / m.inertia[0];
  J(0, 1) = f.dtorque / m.inertia[0];
  J(1, 0) = f.dtorque / m.inertia[1];
  J(1, 1) = -f.dtorque / m.inertia[1];
  // Compliance j joins bodies a = j+1 and b = j+2: torque T_j acts +on b, -on a.
  for (int j = 0; j < kTwists; ++j) {
    const int a = j + 1, b = j + 2, col = 9 + j;
    const double k = T.stiffness[j], c = m.damping[j];
    J(a, col) -= k / m.inertia[a];
    J(b, col) += k / m.inertia[b];
    J(a, a) -= c / m.inertia[a];
    J(a, b) += c / m.inertia[a];
    J(b, a) += c / m.inertia[b];
    J(b, b) -= c / m.inertia[b];
    J(col, a) = 1.0;
    J(col, b) = -1.0;
  }
  if (mode.friction == Stuck) {
    // M_f = a T12 with a = J0 / (J0 + J1): T12 depends on the damper twist, w1 and w2.
    const double a = stuck_share(m), k = T.stiffness[0], c = m.damping[0];
    J(0, 9) -= a * k / m.inertia[0];
    J(0, 1) -= a * c / m.inertia[0];
    J(0, 2) += a * c / m.inertia[0];
    J(1, 9) += a * k / m.inertia[1];
    J(1, 1) += a * c / m.inertia[1];
    J(1, 2) -= a * c / m.inertia[1];
  }
  J(7, 0) = 1.0;
  J(8, 1) = 1.0;
}

// Switching surfaces. Karnopp model (continuous functions of (t, y), whatever the mode):
//   g0 = w - w0 (leave/enter the band on the positive side)
//   g1 = w + w0 (the same on the negative side)
//   g2 = faces R mu(R max(|w|, w0)) F_n - M_e (torque cap)
//   g3 = mu(R max(|w|, w0)) under load, 1 before contact: a lining whose law turns negative
//        at a slip speed the engagement reaches is a failure (the model has no meaning there),
//        found where it happens whatever the parameter checks foresaw (MODEL.md 3)
//   g4.. = damper twist - break angle, for each break where the stiffness changes.
// Exact stick-slip model: g0 = w while slipping (the slip reaches zero), g1 = static
// capacity - |holding torque| while stuck (break-away), the other one held at 1; g2, g3 with
// mu(R |w|); g4.. as above.
constexpr int kFixedRoots = 4;
constexpr int kRootFriction = 3;  // index of g3, the coefficient of friction in use

inline int root_count(const ModelData& m) { return kFixedRoots + m.damper.n_breaks; }

// The same at a known clamp load fn = F_n(t).
inline void roots_at_load(const ModelData& m, const Mode& mode, double fn, const double* y, double* g) {
  const double w = y[0] - y[1];
  const double v = m.mean_radius * (m.exact_stick_slip ? std::fabs(w)
                                                       : std::fmax(std::fabs(w), m.band_speed));
  double mu, dmu;
  m.friction.eval(v, mu, dmu);
  if (!m.exact_stick_slip) {
    g[0] = w - m.band_speed;
    g[1] = w + m.band_speed;
  } else if (mode.friction == Stuck) {
    g[0] = 1.0;
    g[1] = static_capacity(m, fn) - std::fabs(stuck_share(m) * shaft_torques(m, mode, y).torque[0]);
  } else {
    g[0] = w;
    g[1] = 1.0;
  }
  // Before contact there is no load: keep g2 strictly negative so no cap event fires.
  g[2] = fn > 0.0 ? m.friction_faces * m.mean_radius * mu * fn - m.torque_cap : -m.torque_cap;
  g[kRootFriction] = fn > 0.0 ? mu : 1.0;
  for (int k = 0; k < m.damper.n_breaks; ++k) g[kFixedRoots + k] = y[9] - m.damper.angle[k];
}

inline void roots(const ModelData& m, const Mode& mode, double t, const double* y, double* g) {
  double fn, dfn;
  clamp_load(m, t, fn, dfn);
  roots_at_load(m, mode, fn, y, g);
}

// The side of each switching surface that the mode stands for: +1 where its function is
// positive in the mode, -1 where negative, 0 where the mode says nothing (a function held at 1).
// A function exactly zero at a restart takes this side (side_with_mode, root_location.hpp), and
// a state on the other side is a switch the integrator missed (mode_disagreement).
inline void root_sides(const ModelData& m, const Mode& mode, int* side) {
  if (!m.exact_stick_slip) {
    side[0] = mode.friction == SlipPositive ? 1 : -1;   // w - w0
    side[1] = mode.friction == SlipNegative ? -1 : 1;   // w + w0
  } else if (mode.friction == Stuck) {
    side[0] = 0;                                        // held at 1
    side[1] = 1;                                        // capacity - |holding torque|
  } else {
    side[0] = mode.friction == SlipPositive ? 1 : -1;   // w
    side[1] = 0;                                        // held at 1
  }
  side[2] = mode.capped ? 1 : -1;
  side[kRootFriction] = 1;  // mu >= 0 in every mode
  for (int k = 0; k < m.damper.n_breaks; ++k) side[kFixedRoots + k] = mode.damper > k ? 1 : -1;
}

// How far past its surface a switching function must go before it switches the mode: the
// integrators carry each function shifted by side * tolerance (root_shifts), so a state within
// rounding of a surface (a slip of 1e-12 rad/s after a break-away, a holding torque grazing
// the capacity) does not switch and switch back at the same instant without end, and a switch
// is found where the function is past its surface by the tolerance, unambiguously.
// Tolerances: 1e-11 of the speeds for the slip functions [rad/s]; 1e-10 of the torques for the
// torque functions [N m]; none for mu (a zero is a failure); 1e-12 rad for the damper breaks.
// Paper engagements (linings A-D, both friction models): event times moved by < 2e-11 s.
inline void root_shifts(const ModelData& m, const Mode& mode, const double* y, double* shift) {
  std::array<int, kFixedRoots + kMaxDamperBreaks> side{};
  root_sides(m, mode, side.data());
  const double speed = 1e-11 * (std::fabs(y[0]) + std::fabs(y[1]));
  const double torque = 1e-10 * m.torque_cap;
  shift[0] = side[0] * speed;
  shift[1] = side[1] * (m.exact_stick_slip ? torque : speed);
  shift[2] = side[2] * torque;
  shift[kRootFriction] = 0.0;
  for (int k = 0; k < m.damper.n_breaks; ++k) shift[kFixedRoots + k] = side[kFixedRoots + k] * 1e-12;
}

// The first switching function (shifted by root_shifts) whose sign contradicts the mode at
// (t, y), or -1 when the mode and the state agree (zero agrees with either side).
// fn: the clamp load at that time [N] (clamp_load).
inline int mode_disagreement(const ModelData& m, const Mode& mode, const double* shift, double fn,
                             const double* y) {
  std::array<double, kFixedRoots + kMaxDamperBreaks> g{};
  std::array<int, kFixedRoots + kMaxDamperBreaks> side{};
  roots_at_load(m, mode, fn, y, g.data());
  root_sides(m, mode, side.data());
  for (int r = 0; r < root_count(m); ++r) {
    const double gs = g[r] + shift[r];
    if (side[r] != 0 && gs != 0.0 && (gs > 0.0) != (side[r] > 0)) return r;
  }
  return -1;
}

// Is the Karnopp band too stiff for an explicit method? In the band the friction is a
// viscous coupling s = edge / w0 between flywheel and disc (Eq. 7), a real eigenvalue near
// -s (1/J0 + 1/J1) that holds an explicit step below ~6 / |lambda|. The IMEX method takes the
// coupling implicitly and steps as the fastest undamped mode allows, whatever |lambda|.
// Measured crossover (python3 benchmarks/bench_simulate.py, "band width" table, lining B):
// explicit Verner 8(7) is the faster while |lambda| / omega_fast <= ~10 (band 0.2 rad/s:
// ratio 5.8, 1.22 against 1.35 ms; the paper's 0.1 rad/s: 11.6, 1.48 against 1.28 ms;
// 0.01 rad/s: 116, 5.68 against 1.37 ms).
constexpr double kExplicitBandLimit = 10.0;

// Largest band coupling eigenvalue over the engagement [1/s]: the edge torque is at most
// min(M_e, faces R mu(R w0) F_max).
inline double band_eigenvalue(const ModelData& m) {
  double mu, dmu;
  m.friction.eval(m.mean_radius * m.band_speed, mu, dmu);
  const double edge = std::fmin(m.torque_cap, m.friction_faces * m.mean_radius * mu * m.max_clamp_load);
  return edge / m.band_speed * (1.0 / m.inertia[0] + 1.0 / m.inertia[1]);
}

// Angular frequency of the stiffest spring between its two bodies alone [rad/s]: an estimate
// of the fastest mode (442 Hz in the paper, against 449 Hz from the modal analysis).
inline double fastest_spring_frequency(const ModelData& m) {
  double w2 = 0.0;
  for (int j = 0; j < kTwists; ++j) {
    double k = 0.0;
    if (j == 0) {
      for (int s = 0; s <= m.damper.n_breaks; ++s) k = std::fmax(k, m.damper.stiffness[s]);
    } else {
      k = m.shaft_stiffness[j - 1];
    }
    w2 = std::fmax(w2, k * (1.0 / m.inertia[j + 1] + 1.0 / m.inertia[j + 2]));
  }
  return std::sqrt(w2);
}

inline bool band_is_stiff(const ModelData& m) {
  return band_eigenvalue(m) > kExplicitBandLimit * fastest_spring_frequency(m);
}

// Are the equations of motion linear with constant coefficients in this mode from t to the
// next switch or stop (y' = A y + b, solved exactly by exponential_phase.hpp)? The springs are
// piecewise linear with a switch at every break; the friction torque is then
//   stuck: the share J0 / (J0 + J1) of the damper torque;
//   capped: M_e while slipping, (M_e / w0) w in the band (Eq. 7);
//   before cushion contact (a stop): zero, as F_n = 0;
//   in the band after the release (a stop), with F_n constant: s w, s = faces R mu(R w0) F_n / w0.
// Only slip under an uncapped load is left nonlinear (mu(R |w|) F_n(t), Eqs. 6-8).
inline bool linear_time_invariant(const ModelData& m, const Mode& mode, double t) {
  if (mode.friction == Stuck || mode.capped || t < m.contact_time) return true;
  return mode.friction == Band && t >= m.release_time && m.release.outside == Extrapolation::Clamp;
}

// Exact model at zero slip: stuck if the holding torque is within the static capacity,
// else the direction the disc breaks away in.
inline int stick_or_slip(const ModelData& m, const Mode& mode, double t, const double* y) {
  Mode stuck = mode;
  stuck.friction = Stuck;
  double fn, dfn;
  clamp_load(m, t, fn, dfn);
  const double hold = stuck_share(m) * shaft_torques(m, stuck, y).torque[0];
  if (std::fabs(hold) <= static_capacity(m, fn)) return Stuck;
  return hold > 0.0 ? SlipPositive : SlipNegative;
}

// The mode that holds strictly inside the regions at (t, y).
inline Mode mode_at(const ModelData& m, double t, const double* y) {
  Mode mode;
  mode.damper = m.damper.stage_of(y[9]);
  std::array<double, kFixedRoots + kMaxDamperBreaks> g{};
  roots(m, mode, t, y, g.data());
  mode.capped = g[2] > 0.0;
  const double w = y[0] - y[1];
  if (!m.exact_stick_slip) {
    mode.friction = g[0] >= 0.0 ? SlipPositive : (g[1] <= 0.0 ? SlipNegative : Band);
  } else {
    mode.friction = w > 0.0 ? SlipPositive : (w < 0.0 ? SlipNegative : stick_or_slip(m, mode, t, y));
  }
  // Exactly on a damper break (the unloaded damper at contact when its first stages differ)
  // the solver cannot see the twist leave zero as a sign change: take the stage the twist is
  // heading into, from its rate, else its acceleration, else the direction friction drives it.
  for (int k = 0; k < m.damper.n_breaks; ++k) {
    if (y[9] != m.damper.angle[k]) continue;
    double heading = y[1] - y[2];
    if (heading == 0.0) {
      std::array<double, kStates> dy{};
      rhs(m, mode, t, y, dy.data());
      heading = dy[1] - dy[2];
    }
    if (heading == 0.0) heading = w;
    mode.damper = heading > 0.0 ? k + 1 : k;
  }
  return mode;
}

}  // namespace clutchjudder
