// The exponential integrator: the phases between two switches, where the driveline is linear
// (MODEL.md 6; the springs are piecewise linear and every break is a switch).
//
// Linear phases, y' = A y + b (a capped Karnopp band, capped slip, the stuck disc, before
// cushion contact): with z = (y, 1), z' = G z and z(t + h) = exp(G h) z(t), exactly.
// Slip under the load, y' = A y + b + d m(t, w) with m the friction torque (Eqs. 6-8) and w the
// slip: z is augmented with a quartic u_0(tau) for m over the step (u_k' = u_{k+1}), so exp(G h)
// still carries everything exactly except that quartic, which is collocated: m(t, w) is met
// at the four quarter points (chord Newton on the four node values; with the one at the
// step's start, Boole's nodes).
//
// The propagator is computed once per step length (Taylor of degree 15 on G h / 2^s, then s
// squarings, which also give the propagators of h/2, h/4, ... h/2^s), so a step costs a few
// matrix-vector products, however fast the undamped modes oscillate or however stiff the band
// is. The Runge-Kutta methods follow the 449 Hz hub-gearbox mode to their tolerance; here it
// is carried exactly.
//
// What still needs a step length: switching functions are checked at every quarter step
// (h <= kStepPhase / omega_fast: a radian of the fastest mode per quarter); an affine one
// (slip, damper twist) also by its rate, so that a surface reached and left again between two
// checks (a re-slip of 0.1 ms, a damper stage of 0.03 ms) is found where the function turns
// (turning_excursion), and the dissipated
// energies are integrated by Boole's rule on the quarter points (error ~ 8/945 (2 omega h /
// 4)^6 of the oscillating part of the power, bounded in time; the fast transient of a stiff
// band just entered is not resolved: 3e-8 of the clutch energy in the paper's engagement).
#pragma once

#include <Eigen/Core>
#include <Eigen/LU>
#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <vector>

#include "root_location.hpp"
#include "runge_kutta.hpp"  // RkFlag, RkCounters: the same flags and counters

namespace clutchjudder {

// System: void linear_part(double t, Matrix& A, Offset& b)   y' = A y + b in this phase
//         void roots(double t, const double* y, double* g)     the switching functions
//         void root_sides(int* side)       the side of each that the mode stands for (+1, -1, 0)
//         void power(double t, const double* y, double* p)     the NQ integrands q' = p(t, y)
//         bool root_gradient(int r, Offset& grad)  g_r = grad^T y + const in this phase (true),
//                                                  or not affine in y (false: only sampled)
//         void invariant(Offset& c)                             c with c^T y conserved (or 0)
// and, with NU = 5 (forced: y' = A y + b + d m(t, w), w = e^T y, m scalar):
//         void forcing_direction(Offset& d), void forcing_argument(Offset& e)
//         double load(double t)                        what m depends on in time (F_n(t))
//         void forcing(double load, double w, double& m, double& dm_dw)
template <int N, int NQ, class System, int MaxRoots, int NU = 0>
class ExponentialPhase {
 public:
  // z = (y, 1, u_0 .. u_{NU-1}), padded to a multiple of 4 for the vector units. With NU = 5
  // the phase is forced along d by a scalar m(t, w) (the friction torque of a slip under load):
  // u_0 = m is a quartic in the step, u_k' = u_{k+1}, so exp(G tau) carries it exactly too.
  static constexpr int K = N + 1 + NU;  // states in use
  static constexpr int M = ((K + 3) / 4) * 4;
  static constexpr bool kForced = NU > 0;
  static_assert(NU == 0 || NU == 5, "the forced phase collocates a quartic (5 coefficients)");
  using Mat = Eigen::Matrix<double, M, M>;
  using Vec = Eigen::Matrix<double, M, 1>;
  using Matrix = Eigen::Matrix<double, N, N>;
  using Offset = Eigen::Matrix<double, N, 1>;
  using Quad = Eigen::Matrix<double, NQ, 1>;

  explicit ExponentialPhase(System& system) : sys_(system) {
    for (auto& l : ladders_) l.levels.resize(kMaxLevels);
    if constexpr (kForced) {
      // m at tau_i = i h / 4 from b_k = h^k a_k: m_i = sum_k (i/4)^k / k! b_k.
      Eigen::Matrix<double, NU, NU> V;
      for (int i = 0; i < NU; ++i) {
        double term = 1.0;
        for (int k = 0; k < NU; ++k) {
          V(i, k) = term;
          term *= (0.25 * i) / (k + 1);
        }
      }
      nodes_to_coefficients_ = V.inverse();
    }
  }

  void set_tolerances(double rtol, double atol) {
    rtol_ = rtol;
    atol_ = atol;
  }

  // Longest step [s]: the quarter steps at which switches are looked for must resolve the
  // fastest oscillation omega_fast [rad/s].
  void set_max_step(double omega_fast, double max_step) {
    h_max_ = omega_fast > 0.0 ? kStepPhase / omega_fast : std::numeric_limits<double>::infinity();
    if (max_step > 0.0) h_max_ = std::min(h_max_, max_step);
  }
  void set_root_count(int n) { n_roots_ = std::min(n, MaxRoots); }

  // Start a phase at (t, y, q): the linear part is taken at t and held to the next restart.
  // Returns 0, or RkRepeatedRhsError if it is not finite.
  int restart(double t, const double* y, const double* q) {
    counters_ = RkCounters{};
    exponentials_ = 0;
    continued_ = false;
    halvings_ = 0;
    for (auto& l : ladders_) l.h = 0.0;  // propagators of the last phase
    Matrix A;
    Offset b;
    sys_.linear_part(t, A, b);
    G_.setZero();
    G_.template topLeftCorner<N, N>() = A;
    G_.col(N).template head<N>() = b;
    if constexpr (kForced) {
      Offset d, e;
      sys_.forcing_direction(d);
      sys_.forcing_argument(e);
      G_.col(N + 1).template head<N>() = d;
      for (int k = 0; k + 1 < NU; ++k) G_(N + 1 + k, N + 2 + k) = 1.0;
      argument_.setZero();
      argument_.template head<N>() = e;
    }
    if (!G_.allFinite()) return RkRepeatedRhsError;
    balance();
    if constexpr (kForced) argument_ = argument_.cwiseProduct(scale_);  // w = e^T y, balanced
    Offset c;
    sys_.invariant(c);
    invariant_.setZero();
    invariant_.template head<N>() = c.cwiseProduct(scale_.template head<N>());  // balanced
    const double cc = invariant_.squaredNorm();
    restore_ = cc > 0.0 ? Vec(invariant_ / cc) : Vec::Zero();
    Vec z = Vec::Zero();
    for (int i = 0; i < N; ++i) z[i] = y[i];
    z[N] = 1.0;
    z_ = z.cwiseQuotient(scale_);
    t_ = t;
    for (int k = 0; k < NQ; ++k) q_[k] = q[k];
    physical(z_, y_);
    if (n_roots_ > 0) {
      sys_.roots(t_, y_.data(), g_.data());
      ++counters_.root_evals;
      std::array<int, MaxRoots> side{};
      sys_.root_sides(side.data());
      side_with_mode(side.data(), n_roots_, g_.data());
      prepare_rates();
      rates_at(z_, rate_);
    }
    sys_.power(t_, y_.data(), p_.data());
    return 0;
  }

  // Step until t_out or t_stop (exactly, as the steps are cut to end there), or a root, while
  // the steps since the restart stay within `budget`.
  int advance(double t_out, double t_stop, long budget, double& t_ret) {
    if (t_ >= t_stop && t_out >= t_stop) {
      t_ret = t_;
      return RkStopReached;
    }
    const double t_end = std::min(t_out, t_stop);
    if (t_end <= t_) {  // nothing to integrate: the caller asked for the present
      t_ret = t_;
      return RkSuccess;
    }
    long left = std::max(1L, static_cast<long>(std::ceil((t_end - t_) / h_max_ * (1.0 - 1e-12))));
    left <<= halvings_;  // forced: start where the last interval ended up
    double h = (t_end - t_) / static_cast<double>(left);
    double worst = 0.0;  // forced: largest error estimate accepted in this interval
    const Ladder* lad = ladder_for(h);
    if (!lad) {
      t_ret = t_;
      return RkErrorFailure;
    }
    std::array<Vec, 5> zq;
    std::array<Quad, 5> pq;
    std::array<double, 5> tq;
    std::array<double, MaxRoots> g_new{};
    while (left > 0) {
      if (counters_.steps >= budget) {  // steps since the restart
        t_ret = t_;
        return RkTooMuchWork;
      }
      const double t0 = t_;
      zq[0] = z_;
      if constexpr (kForced) {
        const double err = collocate(*lad, h, t0, zq[0]);
        if (!(err <= 1.0)) {
          // halve the steps to t_end: the tiling stays exact, and the ladder is cached
          ++counters_.error_test_fails;
          // A collocation that passes only at 2^-kMaxHalvings of the longest step does not
          // converge as h^5 (it would take ~1e6 steps a row): a failure, which the general
          // driver meets with Runge-Kutta for the phase.
          if (halvings_ >= kMaxHalvings) {
            t_ret = t_;
            return RkErrorFailure;
          }
          h *= 0.5;
          left *= 2;
          ++halvings_;
          lad = h > 16.0 * std::numeric_limits<double>::epsilon() * std::fabs(t0) ? ladder_for(h) : nullptr;
          if (!lad) {
            t_ret = t_;
            return RkErrorFailure;
          }
          continue;
        }
        worst = std::max(worst, err);
        rates_at(zq[0], rate_);  // the step's own quartic at its start
      }
      // Quarter points from the step's start (z1 = E/4 z0, z2 = E/2 z0, z3 = E/4 z2, z4 = E z0):
      // the solution is carried by one product per step, so the rounding of the propagator, the
      // same at every step, adds up 4x less (angular momentum drifts ~1e-15 per product).
      const Mat& quarter = lad->levels[2];
      const Mat& half = lad->levels[1];
      const Mat& whole = lad->levels[0];
      pq[0] = p_;
      tq[0] = t0;
      for (int i = 1; i <= 4; ++i) {
        // lazyProduct: unrolled for the fixed size, not the GEMV kernel
        switch (i) {
          case 1: zq[1].noalias() = quarter.lazyProduct(zq[0]); break;
          case 2: zq[2].noalias() = half.lazyProduct(zq[0]); break;
          case 3: zq[3].noalias() = quarter.lazyProduct(zq[2]); break;
          default: zq[4].noalias() = whole.lazyProduct(zq[0]); break;
        }
        tq[i] = i == 4 ? (left == 1 ? t_end : t0 + h) : t0 + 0.25 * i * h;
        physical(zq[i], y_);
        if (n_roots_ > 0) {
          sys_.roots(tq[i], y_.data(), g_new.data());
          ++counters_.root_evals;
          if (any_crossed(g_, g_new)) {
            locate_root(*lad, i, zq, tq, pq, tq[i], zq[i], g_new);
            t_ret = t_;
            return RkRootFound;
          }
          if (n_rate_rows_ > 0) {
            std::array<double, MaxRoots> rate_new;
            rates_at(zq[i], rate_new);
            if (turning_excursion(*lad, i, zq, tq, pq, g_new, rate_new)) {
              t_ret = t_;
              return RkRootFound;
            }
            rate_ = rate_new;
          }
          g_ = g_new;
        }
        sys_.power(tq[i], y_.data(), pq[i].data());
      }
      q_ += (h / 90.0) * (7.0 * (pq[0] + pq[4]) + 32.0 * (pq[1] + pq[3]) + 12.0 * pq[2]);
      t_ = tq[4];
      z_ = zq[4];
      p_ = pq[4];
      ++counters_.steps;
      counters_.last_step = h;
      --left;
    }
    // The estimate scales as h^5: with 1/32 of the tolerance, twice the step would pass.
    if (kForced && halvings_ > 0 && worst * 32.0 < 1.0) --halvings_;
    t_ret = t_;
    return t_end >= t_stop ? RkStopReached : RkSuccess;
  }

  // State and integrals where advance stopped.
  void read(double* y, double* q) const {
    Offset v;
    physical(z_, v);
    for (int i = 0; i < N; ++i) y[i] = v[i];
    for (int k = 0; k < NQ; ++k) q[k] = q_[k];
  }
  const std::array<int, MaxRoots>& root_info() const { return root_dir_; }
  const RkCounters& counters() const { return counters_; }
  long exponentials() const { return exponentials_; }  // propagators computed since restart

 private:
  static constexpr int kMaxLevels = 40;
  static constexpr int kMaxHalvings = 20;
  static constexpr double kFailed = std::numeric_limits<double>::infinity();
  // Phase of the fastest mode over one step [rad]: switches are looked for every radian (6
  // points per period; Verner 8(7) looks every ~2 rad, at its step ends). Paper engagement,
  // lining B, linear phases: 719 / 478 / 240 steps for 1 / 2 / 4 rad, the solution unchanged.
  // Sparser is wrong: at 2.8 rad a quarter (11.3 here), 47 of the benchmark's 10^4 randomised
  // engagements lost a re-slip of under a millisecond (test_switch_checks_catch_a_short_reslip).
  static constexpr double kStepPhase = 4.0;
  static constexpr double kTaylorNorm = 0.5;  // ||G h / 2^s||_1 at which the series is taken
  // turning_excursion: how close to its surface (a share of the dip's depth) the cubic through an
  // affine switching function's values and rates must come for the turning point to be found.
  static constexpr double kExcursionMargin = 0.25;

  // exp(G h / 2^j) for j = 0 .. s (levels[2]: the quarter step).
  struct Ladder {
    double h = 0.0;
    int s = 0;
    std::vector<Mat, Eigen::aligned_allocator<Mat>> levels;
    // Forced phase: w at the quarter points tau_i = i h / 4 is argument_row z0 + nodes m,
    // for z0 without forcing and m the forcing at tau = 0, h/4, .., h; coefficients = C m.
    Eigen::Matrix<double, 4, M> argument_row;
    Eigen::Matrix<double, 4, (NU > 0 ? NU : 1)> nodes;
    Eigen::Matrix<double, (NU > 0 ? NU : 1), (NU > 0 ? NU : 1)> coefficients;
  };

  // Diagonal similarity with powers of two (Osborne, as LAPACK's gebal): speeds [rad/s] and
  // twists [rad] differ by the modes' frequencies, and an unbalanced norm would take several
  // needless squarings. Exact in floating point.
  void balance() {
    scale_.setOnes();
    for (int sweep = 0; sweep < 10; ++sweep) {
      bool changed = false;
      for (int k = 0; k < K; ++k) {
        double c = 0.0, r = 0.0;
        for (int i = 0; i < K; ++i) {
          if (i == k) continue;
          c += std::fabs(G_(i, k));
          r += std::fabs(G_(k, i));
        }
        if (c == 0.0 || r == 0.0) continue;
        const double total = c + r;
        double f = 1.0;
        while (c < 0.5 * r) { c *= 2.0; r *= 0.5; f *= 2.0; }
        while (c >= 2.0 * r) { c *= 0.5; r *= 2.0; f *= 0.5; }
        if (c + r < 0.95 * total) {
          changed = true;
          scale_[k] *= f;
          G_.col(k) *= f;
          G_.row(k) /= f;
        }
      }
      if (!changed) break;
    }
  }

  void physical(const Vec& z, Offset& y) const {
    y = z.template head<N>().cwiseProduct(scale_.template head<N>());
  }

  // The cached propagators of step h, or new ones (nullptr if they are not finite).
  const Ladder* ladder_for(double h) {
    for (auto& l : ladders_)
      if (l.h > 0.0 && std::fabs(l.h - h) <= 1e-12 * h) return &l;
    Ladder& l = ladders_[next_ladder_];
    next_ladder_ = (next_ladder_ + 1) % ladders_.size();
    const Mat X = G_ * h;
    const double norm = X.cwiseAbs().colwise().sum().maxCoeff();
    int s = 2;  // at least down to the quarter step
    if (norm > kTaylorNorm) s = std::max(s, static_cast<int>(std::ceil(std::log2(norm / kTaylorNorm))));
    if (!(norm < std::numeric_limits<double>::infinity()) || s >= kMaxLevels) return nullptr;
    l.s = s;
    l.levels[s] = taylor(X * std::ldexp(1.0, -s));
    conserve(l.levels[s]);
    for (int j = s - 1; j >= 0; --j) {
      l.levels[j].noalias() = l.levels[j + 1] * l.levels[j + 1];
      conserve(l.levels[j]);
    }
    ++exponentials_;
    if (!l.levels[0].allFinite()) return nullptr;
    if constexpr (kForced) {
      const Mat three_quarters = l.levels[1] * l.levels[2];
      const auto e = argument_.transpose();
      l.argument_row.row(0) = e * l.levels[2];
      l.argument_row.row(1) = e * l.levels[1];
      l.argument_row.row(2) = e * three_quarters;
      l.argument_row.row(3) = e * l.levels[0];
      // balanced u_k(0) = h^-k b_k / scale, b = V^-1 m
      for (int k = 0; k < NU; ++k)
        l.coefficients.row(k) = nodes_to_coefficients_.row(k) * (std::pow(h, -k) / scale_[N + 1 + k]);
      l.nodes = l.argument_row.template middleCols<NU>(N + 1) * l.coefficients;
    }
    l.h = h;
    return &l;
  }

  // Forced phase: the quartic u_0(tau) = m through m(t0, w(t0)) and the quarter points, where
  // m = F(t, w) is met at each (collocation; Newton on the four node values), written into z's
  // u-slots. The linear part is exact, so the step is limited by m(t) alone. Returns the
  // quartic term's share of y(t0 + h) in the error norm (above 1: halve the step), or
  // kFailed when Newton does not converge.
  double collocate(const Ladder& lad, double h, double t0, Vec& z) {
    z.template segment<NU>(N + 1).setZero();
    std::array<double, NU> load;
    for (int i = 0; i < NU; ++i) load[i] = sys_.load(i == NU - 1 ? t0 + h : t0 + 0.25 * i * h);
    double m0, dm0;
    sys_.forcing(load[0], argument_.dot(z), m0, dm0);
    const Eigen::Vector4d base = lad.argument_row * z + lad.nodes.col(0) * m0;
    const Eigen::Matrix4d coupling = lad.nodes.template rightCols<4>();
    // First guess: the last step's quartic continued (its u_k at the step's end), else m0.
    Eigen::Vector4d m = Eigen::Vector4d::Constant(m0), f, df;
    if (continued_) {
      for (int i = 1; i <= 4; ++i) {
        const double tau = 0.25 * i * h;
        double term = 1.0, sum = 0.0;
        for (int k = 0; k < NU; ++k) {
          sum += term * last_forcing_[k];
          term *= tau / (k + 1);
        }
        m[i - 1] = sum;
      }
    }
    // Chord iterations: the Jacobian of the first one (the 4 x 4 inverse in closed form).
    Eigen::Matrix4d J_inv;
    bool converged = false;
    for (int it = 0; it < 12 && !converged; ++it) {
      const Eigen::Vector4d w = base + coupling * m;
      for (int i = 0; i < 4; ++i) sys_.forcing(load[i + 1], w[i], f[i], df[i]);
      if (it == 0) J_inv = (Eigen::Matrix4d::Identity() - df.asDiagonal() * coupling).inverse();
      const Eigen::Vector4d delta = J_inv * (m - f);
      m -= delta;
      if (!delta.allFinite()) return kFailed;
      converged = delta.cwiseAbs().maxCoeff() <= 1e-13 * (m.cwiseAbs().maxCoeff() + std::fabs(m0));
    }
    if (!converged) return kFailed;
    Eigen::Matrix<double, NU, 1> nodes;
    nodes << m0, m;
    const Eigen::Matrix<double, NU, 1> u = lad.coefficients * nodes;
    z.template segment<NU>(N + 1) = u;
    // error: what the quartic term adds to y(t0 + h), in the weighted RMS norm
    Offset y0, v;
    physical(z, y0);
    v = lad.levels[0].col(N + NU).template head<N>().cwiseProduct(scale_.template head<N>()) * u[NU - 1];
    const double err = weighted_rms(v, y0, rtol_, atol_);
    if (!(err <= 1.0)) return err;
    // The quartic's value and derivatives at the step's end, for the next step's first guess.
    for (int k = 0; k < NU; ++k) {
      double sum = 0.0, term = 1.0;
      for (int j = k; j < NU; ++j) {
        sum += term * u[j] * scale_[N + 1 + j];
        term *= h / (j - k + 1);
      }
      last_forcing_[k] = sum;
    }
    continued_ = true;
    return err;
  }

  // Keep c^T E = c^T for the invariant c (angular momentum): the rounding of each squaring
  // doubles the error of the one before, and the same error at every step would make the
  // invariant drift (1e-12 relative over the paper's band phase, 2^9 squarings of rounding).
  void conserve(Mat& E) const {
    if (restore_.isZero()) return;
    const Eigen::Matrix<double, 1, M> residual = invariant_.transpose() - invariant_.transpose() * E;
    E.noalias() += restore_ * residual;
  }

  // exp(Y) for ||Y||_1 <= 0.5 by its Taylor polynomial of degree 15 (truncation below
  // 0.5^16 / 16! = 7e-19), evaluated as Paterson & Stockmeyer do in six products.
  static Mat taylor(const Mat& Y) {
    const Mat I = Mat::Identity();
    const Mat Y2 = Y * Y, Y3 = Y2 * Y, Y4 = Y2 * Y2;
    std::array<double, 16> c{};
    c[0] = 1.0;
    for (int k = 1; k < 16; ++k) c[k] = c[k - 1] / k;
    auto block = [&](int k) { return Mat(c[4 * k] * I + c[4 * k + 1] * Y + c[4 * k + 2] * Y2 + c[4 * k + 3] * Y3); };
    Mat acc = block(3);
    for (int k = 2; k >= 0; --k) acc = block(k) + Y4 * acc;
    return acc;
  }

  // exp(G sigma) z for ||G sigma||_1 <= 0.5 (below the ladder's last level), term by term.
  Vec taylor_apply(double sigma, const Vec& z) const {
    Vec sum = z, term = z, next;
    for (int k = 1; k < 40; ++k) {
      next.noalias() = (sigma / k) * G_.lazyProduct(term);  // lazy: must not write into term
      term = next;
      sum += term;
      if (term.cwiseAbs().maxCoeff() <= 1e-17 * sum.cwiseAbs().maxCoeff()) break;
    }
    return sum;
  }

  // Did any switching function change sign from a to b?
  bool any_crossed(const std::array<double, MaxRoots>& a, const std::array<double, MaxRoots>& b) const {
    for (int r = 0; r < n_roots_; ++r)
      if (crossed(a[r], b[r])) return true;
    return false;
  }

  // A switching function changed sign on quarter step i (from tq[i-1] to tq[i]). Bisect with
  // the ladder's finer propagators, then Illinois on the exact solution, and leave the state
  // at the first point past the earliest root.
  // The bracket's end is the quarter point tq[i], or (turning_excursion) a point inside the
  // quarter past the root: the ladder's steps that would reach beyond it are skipped.
  void locate_root(const Ladder& lad, int i, const std::array<Vec, 5>& zq,
                   const std::array<double, 5>& tq, const std::array<Quad, 5>& pq,
                   double t_end, const Vec& z_end, const std::array<double, MaxRoots>& g_hi_in) {
    const double h = 4.0 * (tq[1] - tq[0]);
    double t_lo = tq[i - 1], t_hi = t_end;
    Vec z_lo = zq[i - 1], z_hi = z_end;
    std::array<double, MaxRoots> g_lo = g_, g_hi = g_hi_in, g_mid{};
    Offset y;
    for (int level = 3; level <= lad.s; ++level) {
      const double t_mid = t_lo + std::ldexp(h, -level);
      if (!(t_mid < t_hi)) continue;
      const Vec z_mid = lad.levels[level].lazyProduct(z_lo);
      physical(z_mid, y);
      sys_.roots(t_mid, y.data(), g_mid.data());
      ++counters_.root_evals;
      if (any_crossed(g_lo, g_mid)) {
        t_hi = t_mid; z_hi = z_mid; g_hi = g_mid;
      } else {
        t_lo = t_mid; z_lo = z_mid; g_lo = g_mid;
      }
    }
    const double t_tol = 100.0 * std::numeric_limits<double>::epsilon() * (std::fabs(t_hi) + h);
    std::array<double, MaxRoots> g_probe{};
    double t_first = t_hi;
    for (int r = 0; r < n_roots_; ++r) {
      if (!crossed(g_lo[r], g_hi[r])) continue;
      const double t_r = bracket_root(t_lo, t_hi, g_lo[r], g_hi[r], t_tol, [&](double t) {
        physical(taylor_apply(t - t_lo, z_lo), y);
        sys_.roots(t, y.data(), g_probe.data());
        ++counters_.root_evals;
        return g_probe[r];
      });
      t_first = std::min(t_first, t_r);
    }
    const Vec z_root = t_first == t_hi ? z_hi : taylor_apply(t_first - t_lo, z_lo);
    physical(z_root, y);
    sys_.roots(t_first, y.data(), g_probe.data());
    ++counters_.root_evals;
    for (int r = 0; r < n_roots_; ++r) root_dir_[r] = crossed(g_[r], g_probe[r]) ? (g_[r] < 0.0 ? 1 : -1) : 0;
    g_ = g_probe;
    // Integrals from the step's start: corrected trapezoids on the quarters done and the
    // part of this one, with the exact rate of the quadratic integrands.
    Quad p_root;
    sys_.power(t_first, y.data(), p_root.data());
    Quad rate_a = power_rate(tq[0], zq[0], h), rate_b;
    for (int m = 1; m <= i; ++m) {
      const bool last = m == i;
      const double tb = last ? t_first : tq[m];
      const Vec& zb = last ? z_root : zq[m];
      const Quad& pb = last ? p_root : pq[m];
      rate_b = power_rate(tb, zb, h);
      const double d = tb - tq[m - 1];
      q_ += (0.5 * d) * (pq[m - 1] + pb) + (d * d / 12.0) * (rate_a - rate_b);
      rate_a = rate_b;
    }
    t_ = t_first;
    z_ = z_root;
    p_ = p_root;
  }

  // The rates of the affine switching functions: g_r' = grad_r^T y' = grad_r^T S (G z)_head,
  // one row of G per distinct gradient (the paper's: the slip and the damper twist).
  void prepare_rates() {
    n_rate_rows_ = 0;
    Offset grad;
    for (int r = 0; r < n_roots_; ++r) {
      rate_index_[r] = -1;
      if (!sys_.root_gradient(r, grad) || grad.isZero()) continue;
      const Vec row = G_.template topRows<N>().transpose() * grad.cwiseProduct(scale_.template head<N>());
      int k = 0;
      while (k < n_rate_rows_ && rate_rows_[k] != row) ++k;
      if (k == n_rate_rows_) rate_rows_[n_rate_rows_++] = row;
      rate_index_[r] = k;
    }
  }
  void rates_at(const Vec& z, std::array<double, MaxRoots>& rate) const {
    for (int k = 0; k < n_rate_rows_; ++k) rate[k] = rate_rows_[k].dot(z);
  }

  // Range (min, max) of the cubic through (0, ga), (1, gb) with rates da, db [1/s] over a
  // quarter of length s, on 15 interior points.
  static void cubic_range(double ga, double gb, double da, double db, double s, double& lo, double& hi) {
    lo = std::numeric_limits<double>::infinity();
    hi = -lo;
    for (int j = 1; j < 16; ++j) {
      const double x = j / 16.0, x1 = 1.0 - x;
      const double c = (1.0 + 2.0 * x) * x1 * x1 * ga + x * x1 * x1 * s * da +
                       x * x * (3.0 - 2.0 * x) * gb - x * x * x1 * s * db;
      lo = std::min(lo, c);
      hi = std::max(hi, c);
    }
  }

  // Between quarter points tq[i-1] and tq[i] no switching function changed sign. An affine one
  // can still have touched its surface in between, but only where it turns there: its rate
  // changes sign, moving toward the surface at the first point and away at the second. The
  // cubic through the values and rates tells how close it comes; unless it stays farther than
  // kExcursionMargin of the dip's depth from the surface (the cubic's error for the fastest mode
  // at a radian a quarter is 1/384 of its amplitude: under 1/40 of such a dip, 10x inside the
  // margin), the turning point is found on the exact solution (the rate's sign change, by the
  // ladder's propagators, then Illinois) and every function is looked at there: if one has
  // crossed, the earliest root before that point is located as at a sign change (true).
  // Functions with the same gradient (the damper's breaks) share the rate and differ by
  // constants, so one cubic and one turning point serve them all.
  bool turning_excursion(const Ladder& lad, int i, const std::array<Vec, 5>& zq,
                         const std::array<double, 5>& tq, const std::array<Quad, 5>& pq,
                         const std::array<double, MaxRoots>& g_hi,
                         const std::array<double, MaxRoots>& rate_hi) {
    const double s = tq[i] - tq[i - 1];
    for (int k = 0; k < n_rate_rows_; ++k) {
      const double da = rate_[k], db = rate_hi[k];
      if (da == 0.0 || db == 0.0 || (da < 0.0) == (db < 0.0)) continue;
      int first = -1;
      double lo = 0.0, hi = 0.0;
      bool near = false;
      for (int r = 0; r < n_roots_ && !near; ++r) {
        if (rate_index_[r] != k) continue;
        const double ga = g_[r], gb = g_hi[r], side = ga > 0.0 ? 1.0 : -1.0;
        if (!(side * da < 0.0 && side * db > 0.0)) continue;  // turning away from this surface
        if (first < 0) {
          first = r;
          cubic_range(ga, gb, da, db, s, lo, hi);
        }
        const double offset = ga - g_[first];
        const double closest = std::min(std::min(side * ga, side * gb),
                                        side > 0.0 ? lo + offset : -(hi + offset));
        near = closest <= kExcursionMargin * (std::max(side * ga, side * gb) - closest);
      }
      if (!near) continue;
      ++counters_.root_evals;
      const double h = 4.0 * (tq[1] - tq[0]);
      double t_lo = tq[i - 1], t_hi = tq[i], d_lo = da, d_hi = db;
      Vec z_lo = zq[i - 1];
      for (int level = 3; level <= lad.s; ++level) {
        const Vec z_mid = lad.levels[level].lazyProduct(z_lo);
        const double t_mid = t_lo + std::ldexp(h, -level), d_mid = rate_rows_[k].dot(z_mid);
        if ((d_mid < 0.0) == (d_lo < 0.0) && d_mid != 0.0) {
          t_lo = t_mid; z_lo = z_mid; d_lo = d_mid;
        } else {
          t_hi = t_mid; d_hi = d_mid;
        }
      }
      const double t_tol = 100.0 * std::numeric_limits<double>::epsilon() * (std::fabs(t_hi) + h);
      const double t_turn = bracket_root(t_lo, t_hi, d_lo, d_hi, t_tol, [&](double t) {
        return rate_rows_[k].dot(taylor_apply(t - t_lo, z_lo));
      });
      const Vec z_turn = taylor_apply(t_turn - t_lo, z_lo);
      Offset y;
      physical(z_turn, y);
      std::array<double, MaxRoots> g_turn{};
      sys_.roots(t_turn, y.data(), g_turn.data());
      ++counters_.root_evals;
      if (any_crossed(g_, g_turn)) {
        locate_root(lad, i, zq, tq, pq, t_turn, z_turn, g_turn);
        return true;
      }
    }
    return false;
  }

  // d/dt of the integrands along the solution at (t, z), by a central difference along y'
  // (exact for the quadratic integrands of a linear phase; O(eps^2) with a forced friction).
  Quad power_rate(double t, const Vec& z, double h) const {
    const Vec dz = G_.lazyProduct(z);
    const double eps = 1e-3 * h;
    Offset y_plus, y_minus;
    physical(z + eps * dz, y_plus);
    physical(z - eps * dz, y_minus);
    Quad a, b;
    sys_.power(t, y_plus.data(), a.data());
    sys_.power(t, y_minus.data(), b.data());
    return (a - b) / (2.0 * eps);
  }

  System& sys_;
  double h_max_ = std::numeric_limits<double>::infinity();
  int n_roots_ = 0;
  Mat G_ = Mat::Zero();        // balanced: diag(1/scale) G diag(scale)
  Vec scale_ = Vec::Ones();
  Vec invariant_ = Vec::Zero(), restore_ = Vec::Zero();  // c (balanced) and c / |c|^2
  Vec argument_ = Vec::Zero();  // forced phase: w = argument_^T z (balanced)
  Eigen::Matrix<double, (NU > 0 ? NU : 1), (NU > 0 ? NU : 1)> nodes_to_coefficients_;
  double rtol_ = 1e-6, atol_ = 1e-8;
  std::array<double, (NU > 0 ? NU : 1)> last_forcing_{};  // forced: u_k at the last step's end
  bool continued_ = false;                                 // ... and there was one
  int halvings_ = 0;  // forced: of the row interval's step, where the last interval ended
  Vec z_ = Vec::Zero();        // balanced state
  Offset y_ = Offset::Zero();  // physical state at the last point looked at
  Quad q_ = Quad::Zero(), p_ = Quad::Zero();
  double t_ = 0.0;
  std::array<double, MaxRoots> g_{};
  std::array<int, MaxRoots> root_dir_{};
  // The affine switching functions' rates (prepare_rates): distinct rows, each function's row
  // (-1: not affine, sampled only), and the rates at the last point looked at.
  std::array<Vec, MaxRoots> rate_rows_;
  std::array<int, MaxRoots> rate_index_{};
  std::array<double, MaxRoots> rate_{};
  int n_rate_rows_ = 0;
  std::array<Ladder, 3> ladders_;  // the uniform step between rows, and the partial ones
  std::size_t next_ladder_ = 0;
  RkCounters counters_;
  long exponentials_ = 0;
};

}  // namespace clutchjudder
