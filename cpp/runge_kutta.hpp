// An embedded explicit (or IMEX additive) Runge-Kutta integrator on fixed-size Eigen vectors,
// with step-size control, quintic Hermite dense output and root location: what ARKODE's
// ERKStep did for us, without its generic N_Vector operations, which cost more than the
// model's own right-hand side at 16 states (measured with ERKStep: 0.35 us of core time per
// RHS evaluation, against 59 ns for the RHS alone).
//
// The coefficients are not written here: they are read once from ARKODE's Butcher tables
// (runge_kutta.cpp), so the method is exactly ARKODE's, only the vector arithmetic changes.
// The return flags follow ARKODE's numbering (ARK_TOO_MUCH_WORK = -1, ...), so the failing
// integrator's flag name can still be looked up with ARKodeGetReturnFlagName.
#pragma once

#include <Eigen/Core>
#include <algorithm>
#include <array>
#include <cmath>
#include <limits>

#include "root_location.hpp"

namespace clutchjudder {

constexpr int kMaxStages = 16;
// Phase of the fastest mode [rad] between two points of a step where the switching functions
// are looked at (set_check_frequency): the exponential integrator looks every radian too (its
// quarter steps). Step ends alone miss a surface crossed and crossed back within a step: a
// Karnopp band entered and left within 1.4 ms of a 7 ms Verner step was lost (a random
// 12-body driveline, rtol 1e-8; tests/test_driveline_core.py).
constexpr double kCheckPhase = 1.0;
constexpr int kCheckPoints = 8;

// Weighted RMS norm of an error estimate v at the state y, with CVODE/ARKODE weights
// 1 / (rtol |y| + atol).
template <class V>
double weighted_rms(const V& v, const V& y, double rtol, double atol) {
  return std::sqrt(((v.array() / (rtol * y.array().abs() + atol)).square()).mean());
}

struct Tableau {
  int stages = 0;
  int order = 0;           // q, of the propagated solution
  int embedded_order = 0;  // p, of the embedding that estimates the error
  std::array<std::array<double, kMaxStages>, kMaxStages> a{};  // strictly lower triangular
  std::array<double, kMaxStages> diagonal{};  // a[i][i]: zero for an explicit table
  std::array<double, kMaxStages> c{}, b{};
  std::array<double, kMaxStages> e{};  // b - d: weights of the error estimate
  // Nonzero a[i][j] per row, so that a stage sums only what it needs.
  std::array<int, kMaxStages> n_terms{};
  std::array<std::array<int, kMaxStages>, kMaxStages> term{};
};

// ARKODE's explicit table `arkode_table_id` (an ARKODE_ERKTableID), loaded once.
const Tableau& explicit_tableau(int arkode_table_id);
// ARKODE's diagonally implicit table (an ARKODE_DIRKTableID), loaded once.
const Tableau& implicit_tableau(int arkode_table_id);

// A method: an explicit table, or an additive (IMEX) pair whose implicit table is applied to
// the linear stiff part the system supplies (Kennedy & Carpenter's ARK methods).
struct RkMethod {
  const Tableau* explicit_part = nullptr;
  const Tableau* implicit_part = nullptr;
};

// Result of RungeKutta::advance (ARKODE's values for the failures).
enum RkFlag : int {
  RkSuccess = 0,          // reached the output time (state interpolated there)
  RkStopReached = 1,      // reached the stop time exactly
  RkRootFound = 2,        // a root function changed sign (state at the root)
  RkTooMuchWork = -1,     // ARK_TOO_MUCH_WORK: the step budget ran out
  RkErrorFailure = -3,    // ARK_ERR_FAILURE: repeated error test failures, or h underflow
  RkRepeatedRhsError = -10,  // ARK_REPTD_RHSFUNC_ERR: the RHS kept returning non-finite values
};

struct RkCounters {
  long steps = 0, rhs_evals = 0, error_test_fails = 0, root_evals = 0;
  double last_step = 0.0;
};

// System: bool rhs(double t, const Vec& y, Vec& dy)   false if dy is not finite
//         void roots(double t, const Vec& y, double* g) the n_roots switching functions
//         void root_sides(int* side)   the side of each that the mode stands for (+1, -1, 0)
// and, for an IMEX method, the stiff part L(t) y of the right-hand side, linear in y:
//         void stiff_rhs(double t, const Vec& y, Vec& dy)             dy = L(t) y
//         void stiff_solve(double t, double hg, const Vec& z, Vec& y) y = z + hg L(t) y
template <int N, class System, int MaxRoots>
class RungeKutta {
 public:
  using Vec = Eigen::Matrix<double, N, 1>;

  RungeKutta(RkMethod method, System& system) : sys_(system) { set_method(method); }

  // Takes effect at the next restart.
  void set_method(RkMethod method) {
    tab_ = method.explicit_part;
    imp_ = method.implicit_part;
  }

  void set_tolerances(double rtol, double atol, double max_step) {
    rtol_ = rtol;
    atol_ = atol;
    max_step_ = max_step > 0.0 ? max_step : std::numeric_limits<double>::infinity();
  }
  void set_root_count(int n) { n_roots_ = std::min(n, MaxRoots); }
  // The switching functions are looked at every kCheckPhase / omega_fast inside a step too
  // (omega_fast [rad/s]: an estimate of the fastest mode; 0: at the step ends only).
  void set_check_frequency(double omega_fast) {
    check_spacing_ = omega_fast > 0.0 ? kCheckPhase / omega_fast : std::numeric_limits<double>::infinity();
  }

  // Start afresh at (t, y): the right-hand side is not continuous across a restart.
  // Returns 0, or RkRepeatedRhsError if f(t, y) is not finite.
  int restart(double t, const Vec& y) {
    t_ = t;
    t_prev_ = t;  // no step yet: nothing to interpolate on
    y_ = y;
    counters_ = RkCounters{};
    err_prev_ = 1.0;
    pending_root_ = false;
    if (!eval(t_, y_, f_)) return RkRepeatedRhsError;
    if (n_roots_ > 0) {
      sys_.roots(t_, y_, g_.data());
      ++counters_.root_evals;
      std::array<int, MaxRoots> side{};
      sys_.root_sides(side.data());
      side_with_mode(side.data(), n_roots_, g_.data());
    }
    g_prev_ = g_;
    h_ = initial_step();
    if (!second_derivative(t_, y_, f_, h_, d2_)) return RkRepeatedRhsError;  // forward: a phase start
    return 0;
  }

  // Step until t_out is passed (then interpolate there), t_stop is reached exactly, or a root
  // is found, while the steps since the restart stay within `budget`. The state at the
  // returned time is read().
  int advance(double t_out, double t_stop, long budget, double& t_ret) {
    while (true) {
      if (pending_root_ && t_root_ <= t_out) {
        pending_root_ = false;
        t_ret = t_root_;
        out_ = y_root_;
        return RkRootFound;
      }
      if (t_ >= t_stop && t_out >= t_stop) {  // as CVODE: the stop wins over an output there
        t_ret = t_;
        out_ = y_;
        return RkStopReached;
      }
      if (t_ >= t_out) {
        // A row inside the step is a point looked at too: a surface crossed and crossed back
        // within the step would leave the interpolated row on its other side.
        if (n_roots_ > 0 && t_out < t_ && row_crossing(t_out)) continue;  // the root, next
        t_ret = t_out;
        interpolate(t_out, out_);
        return RkSuccess;
      }
      if (counters_.steps >= budget) {
        t_ret = t_;
        out_ = y_;
        return RkTooMuchWork;
      }
      // IMEX steps end on the rows: its steps outgrow a stiff transient they damp (a Karnopp
      // band just entered, tenths of a microsecond), which no interpolant on the step follows
      // (a row inside the first step after a lock-up was 0.17 rad/s off, 85x a 0.002 rad/s band).
      const int flag = step(imp_ ? std::min(t_stop, t_out) : t_stop);
      if (flag < 0) {
        t_ret = t_;
        out_ = y_;
        return flag;
      }
      if (n_roots_ > 0) locate_roots();
    }
  }

  const Vec& read() const { return out_; }
  const std::array<int, MaxRoots>& root_info() const { return root_dir_; }
  const RkCounters& counters() const { return counters_; }

 private:
  bool eval(double t, const Vec& y, Vec& dy) {
    ++counters_.rhs_evals;
    return sys_.rhs(t, y, dy);
  }

  double norm(const Vec& v) const { return weighted_rms(v, y_, rtol_, atol_); }

  // Hairer, Norsett & Wanner, Solving ODEs I, II.4: h with the first term of the local error
  // near the tolerance, from one trial Euler step.
  double initial_step() {
    const double d0 = norm(y_), d1 = norm(f_);
    double h0 = (d0 < 1e-5 || d1 < 1e-5) ? 1e-6 : 0.01 * d0 / d1;
    h0 = std::min(h0, max_step_);
    Vec y1 = y_ + h0 * f_, f1;
    if (!eval(t_ + h0, y1, f1)) return 0.01 * h0;
    const double d2 = norm(f1 - f_) / h0;
    const double dmax = std::max(d1, d2);
    const double h1 = dmax <= 1e-15 ? std::max(1e-6, h0 * 1e-3)
                                    : std::pow(0.01 / dmax, 1.0 / (tab_->order + 1));
    return std::min({100.0 * h0, h1, max_step_});
  }

  // Stage derivatives of one attempt of size h; false on a non-finite value. Explicit: k_ holds
  // f. IMEX: k_ holds the explicit part f - L y and ki_ the implicit one L y, each stage solved
  // for its diagonal term.
  template <bool Imex>
  bool stages(double h) {
    const Tableau& E = *tab_;
    if constexpr (Imex) {
      sys_.stiff_rhs(t_, y_, ki_[0]);
      k_[0] = f_ - ki_[0];
    } else {
      k_[0] = f_;
    }
    for (int i = 1; i < E.stages; ++i) {
      // A local accumulator stays in registers; a member would be stored and reloaded at
      // every term, as the compiler cannot rule out that it aliases the k_.
      Vec acc = y_;
      for (int n = 0; n < E.n_terms[i]; ++n) {
        const int j = E.term[i][n];
        acc.noalias() += (h * E.a[i][j]) * k_[j];
      }
      if constexpr (Imex) {
        const Tableau& I = *imp_;
        for (int n = 0; n < I.n_terms[i]; ++n) {
          const int j = I.term[i][n];
          acc.noalias() += (h * I.a[i][j]) * ki_[j];
        }
      }
      stage_ = acc;
      const double t_i = t_ + E.c[i] * h;
      if constexpr (Imex) {
        const Tableau& I = *imp_;
        if (I.diagonal[i] != 0.0) {
          sys_.stiff_solve(t_i, h * I.diagonal[i], stage_, solved_);
          stage_ = solved_;
        }
        if (!eval(t_i, stage_, k_[i])) return false;
        sys_.stiff_rhs(t_i, stage_, ki_[i]);
        k_[i] -= ki_[i];
      } else {
        if (!eval(t_i, stage_, k_[i])) return false;
      }
    }
    Vec sol = y_;
    for (int j = 0; j < E.stages; ++j) {
      if (E.b[j] != 0.0) sol.noalias() += (h * E.b[j]) * k_[j];
      if constexpr (Imex)
        if (imp_->b[j] != 0.0) sol.noalias() += (h * imp_->b[j]) * ki_[j];
    }
    y_new_ = sol;
    Vec err = Vec::Zero();
    for (int j = 0; j < E.stages; ++j) {
      if (E.e[j] != 0.0) err.noalias() += (h * E.e[j]) * k_[j];
      if constexpr (Imex)
        if (imp_->e[j] != 0.0) err.noalias() += (h * imp_->e[j]) * ki_[j];
    }
    err_ = err;
    return true;
  }

  // One accepted step from t_, no further than t_stop; keeps the previous point for output.
  int step(double t_stop) {
    const double eps = std::numeric_limits<double>::epsilon();
    const int order = imp_ ? std::min(tab_->order, imp_->order) : tab_->order;
    const int embedded = imp_ ? std::min(tab_->embedded_order, imp_->embedded_order)
                              : tab_->embedded_order;
    const double k_exp = 1.0 / (std::min(order, embedded) + 1);
    int error_fails = 0, rhs_fails = 0;
    bool rejected = false;
    while (true) {
      double h = std::min(h_, max_step_);
      bool to_stop = false;
      if (t_ + h >= t_stop - 4.0 * eps * std::fabs(t_stop)) {
        h = t_stop - t_;
        to_stop = true;
      }
      if (h <= 16.0 * eps * std::max(std::fabs(t_), 1.0)) return RkErrorFailure;
      bool finite = imp_ ? stages<true>(h) : stages<false>(h);
      if (finite) {
        const double t_new = to_stop ? t_stop : t_ + h;
        finite = y_new_.allFinite() && eval(t_new, y_new_, f_new_) &&
                 second_derivative(t_new, y_new_, f_new_, -h, d2_new_);  // back into the step
        if (finite) {
          const double err = norm(err_);
          if (err <= 1.0) {
            t_prev_ = t_;
            y_prev_ = y_;
            f_prev_ = f_;
            d2_prev_ = d2_;
            t_ = t_new;
            y_ = y_new_;
            f_ = f_new_;
            d2_ = d2_new_;
            ++counters_.steps;
            counters_.last_step = h;
            // PI control (Gustafsson), no growth right after a rejection.
            const double e = std::max(err, 1e-10);
            double fac = 0.9 * std::pow(e, -0.7 * k_exp) * std::pow(err_prev_, 0.4 * k_exp);
            fac = std::clamp(fac, 0.2, rejected ? 1.0 : 10.0);
            err_prev_ = e;
            if (!to_stop || h >= h_) h_ = h * fac;  // a shortened last step says little
            return RkSuccess;
          }
          ++counters_.error_test_fails;
          rejected = true;
          if (++error_fails >= kMaxErrorFails) return RkErrorFailure;
          // From the second failure on, cut hard (as CVODE does after its third): an error that
          // does not shrink with h, e.g. the fast transient of a stiff band just entered, is
          // only left behind once h is near its time constant.
          h_ = h * std::clamp(0.9 * std::pow(err, -k_exp), 0.1, error_fails >= 2 ? 0.25 : 0.9);
          continue;
        }
      }
      // A non-finite value: retry smaller, as ARKODE does with a recoverable RHS failure.
      if (++rhs_fails >= kMaxRhsFails) return RkRepeatedRhsError;
      rejected = true;
      h_ = 0.25 * h;
    }
  }

  // y'' = df/dt along the solution, by a one-sided difference over 1e-5 of the step h (h < 0:
  // backwards): its error (~1e-5 |h y^(3)| + eps |f| / delta) is far below what the
  // interpolant needs. At a step's end it looks back into the step, never across the switch
  // or stop (end of release, cushion contact) the step may end on.
  bool second_derivative(double t, const Vec& y, const Vec& f, double h, Vec& d2) {
    const double delta = 1e-5 * h;
    probe_ = y + delta * f;
    if (!eval(t + delta, probe_, d2)) return false;
    d2 = (d2 - f) / delta;
    return d2.allFinite();
  }

  // Quintic Hermite on the last step from (y, y', y'') at both ends. A cubic (ARKODE's
  // degree-3 interpolant) errs by (h w)^4 / 384 of an oscillation's amplitude, 1e-3 at the
  // steps the 449 Hz mode allows and 100x the local error; this one by (h w)^6 / 46080.
  void interpolate(double t, Vec& y) const {
    const double h = t_ - t_prev_;
    if (t >= t_ || h <= 0.0) { y = y_; return; }
    const double u = (t - t_prev_) / h, u2 = u * u, u3 = u2 * u, u4 = u3 * u, u5 = u4 * u;
    const double p0 = 1.0 - 10.0 * u3 + 15.0 * u4 - 6.0 * u5;
    const double p1 = (u - 6.0 * u3 + 8.0 * u4 - 3.0 * u5) * h;
    const double p2 = (0.5 * u2 - 1.5 * u3 + 1.5 * u4 - 0.5 * u5) * h * h;
    const double q0 = 10.0 * u3 - 15.0 * u4 + 6.0 * u5;
    const double q1 = (-4.0 * u3 + 7.0 * u4 - 3.0 * u5) * h;
    const double q2 = (0.5 * u3 - u4 + 0.5 * u5) * h * h;
    y = p0 * y_prev_ + p1 * f_prev_ + p2 * d2_prev_ + q0 * y_ + q1 * f_ + q2 * d2_;
  }

  // The state at t inside the last step: IMEX by a step of its own from the step's start, as
  // no interpolant follows the stiff transient its steps damp (the Hermite one, through a band
  // just entered, put the slip 85x the band's width off); explicit by the quintic Hermite.
  void state_at(double t, Vec& y) {
    if (!imp_ || t >= t_ || t <= t_prev_) {
      interpolate(t, y);
      return;
    }
    std::swap(t_, t_prev_);
    y_.swap(y_prev_);
    f_.swap(f_prev_);
    const bool finite = stages<true>(t - t_) && y_new_.allFinite();
    std::swap(t_, t_prev_);
    y_.swap(y_prev_);
    f_.swap(f_prev_);
    if (finite) y = y_new_; else interpolate(t, y);
  }

  double root_value(int i, double t) {
    state_at(t, probe_);
    sys_.roots(t, probe_, g_probe_.data());
    ++counters_.root_evals;
    return g_probe_[i];
  }

  // After a step: find the earliest sign change of any active root function on the step
  // (Illinois regula falsi on the interpolant, to CVODE's time tolerance), report it at the
  // first point past the root, with each function's direction of crossing. A function that
  // was exactly zero at the previous point is inactive there, as in CVODE.
  void locate_roots() {
    g_prev_ = g_;
    const double h = t_ - t_prev_;
    // The points inside the step: every kCheckPhase of the fastest mode, and (explicit steps,
    // whose interpolant is cheap) at least kCheckPoints per step, as a slip that reverses
    // through zero and back follows the friction's time scale, not the springs': a 1.5 ms
    // reversal inside a 7 ms step of a random driveline was lost at one check per radian.
    const int at_least = imp_ ? 1 : kCheckPoints;
    if (h > check_spacing_ || at_least > 1) {
      const double by_phase = h > check_spacing_ ? std::ceil(h / check_spacing_) : 1.0;
      const int n = static_cast<int>(std::min(std::max(by_phase, static_cast<double>(at_least)), 256.0));
      for (int k = 1; k < n; ++k)
        if (row_crossing(t_prev_ + h * k / n)) return;  // the first root before it is pending
    }
    std::array<double, MaxRoots> g_new{};
    sys_.roots(t_, y_, g_new.data());
    ++counters_.root_evals;
    if (!find_root(t_, g_new)) g_ = g_new;
  }

  // Is a switching function, at a row t_row inside the last step, across from where it was at
  // the step's start? Then the first root before t_row is pending.
  bool row_crossing(double t_row) {
    std::array<double, MaxRoots> g_row{};
    state_at(t_row, probe_);
    sys_.roots(t_row, probe_, g_row.data());
    ++counters_.root_evals;
    return find_root(t_row, g_row);
  }

  // The earliest sign change of any function from g_prev_ at t_prev_ to g_hi at t_hi (Illinois
  // regula falsi on the interpolant, to CVODE's time tolerance), pending at the first point past
  // it with each function's direction of crossing; false if none changed sign.
  bool find_root(double t_hi, const std::array<double, MaxRoots>& g_hi) {
    const double t_tol = 100.0 * std::numeric_limits<double>::epsilon() *
                         (std::fabs(t_hi) + std::fabs(t_hi - t_prev_));
    double t_first = std::numeric_limits<double>::infinity();
    for (int i = 0; i < n_roots_; ++i) {
      if (!crossed(g_prev_[i], g_hi[i])) continue;
      const double hi = bracket_root(t_prev_, t_hi, g_prev_[i], g_hi[i], t_tol,
                                     [&](double t) { return root_value(i, t); });
      t_first = std::min(t_first, hi);
    }
    if (t_first == std::numeric_limits<double>::infinity()) return false;
    state_at(t_first, y_root_);
    sys_.roots(t_first, y_root_, g_probe_.data());
    ++counters_.root_evals;
    for (int i = 0; i < n_roots_; ++i) {
      root_dir_[i] = crossed(g_prev_[i], g_probe_[i]) ? (g_prev_[i] < 0.0 ? 1 : -1) : 0;
    }
    t_root_ = t_first;
    pending_root_ = true;
    return true;
  }

  static constexpr int kMaxErrorFails = 15;
  static constexpr int kMaxRhsFails = 10;

  const Tableau* tab_ = nullptr;
  const Tableau* imp_ = nullptr;
  System& sys_;
  double rtol_ = 1e-6, atol_ = 1e-8, max_step_ = std::numeric_limits<double>::infinity();
  double check_spacing_ = std::numeric_limits<double>::infinity();
  int n_roots_ = 0;

  double t_ = 0.0, t_prev_ = 0.0, h_ = 0.0, err_prev_ = 1.0;
  Vec y_ = Vec::Zero(), f_ = Vec::Zero(), y_prev_ = Vec::Zero(), f_prev_ = Vec::Zero();
  Vec d2_ = Vec::Zero(), d2_prev_ = Vec::Zero();  // y'' at both ends of the last step
  Vec y_new_, f_new_, d2_new_, err_, stage_, solved_, out_ = Vec::Zero(), probe_, y_root_;
  std::array<Vec, kMaxStages> k_, ki_;
  std::array<double, MaxRoots> g_{}, g_prev_{}, g_probe_{};  // at t_, t_prev_, a probe
  std::array<int, MaxRoots> root_dir_{};
  bool pending_root_ = false;
  double t_root_ = 0.0;
  RkCounters counters_;
};

}  // namespace clutchjudder
