#include "driveline_engagement.hpp"

#include "exponential_phase.hpp"
#include "finite_rows.hpp"
#include "integrator_report.hpp"
#include "runge_kutta.hpp"
#include "cvodes_bdf.hpp"
#include "sundials_raii.hpp"

#include <arkode/arkode.h>
#include <arkode/arkode_butcher_erk.h>
#include <sundials/sundials_logger.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <stdexcept>

namespace clutchjudder {
namespace dl {

std::vector<double> initial_state(const Driveline& d) {
  std::vector<double> y(static_cast<std::size_t>(d.n_states), 0.0);
  for (int b = 0; b < d.n_bodies; ++b) y[static_cast<std::size_t>(b)] = d.initial_speed[b];
  for (int j = 0; j < d.n_compliances; ++j)
    y[static_cast<std::size_t>(d.n_bodies + j)] = d.initial_twist[static_cast<std::size_t>(j)];
  for (const Source& s : d.sources)
    if (s.governed)
      y[static_cast<std::size_t>(d.n_bodies + d.n_compliances + d.n_anchors + s.control)] = s.governor.initial_integral;
  for (int e = 0; e < d.n_clutches; ++e) {
    const ThermalNetwork& th = d.friction[static_cast<std::size_t>(e)].thermal;
    for (int i = 0; i < th.n; ++i) y[static_cast<std::size_t>(th.first + i)] = th.initial[i];
  }
  return y;
}

namespace {

// What every integrator sees: the driveline, the mode and its constraints, the shifts of the
// switching functions (model.hpp: root_shifts), and the one forced element of a forced phase.
struct User {
  const Driveline* d = nullptr;
  Mode mode;
  Constraints cons;
  std::array<double, kMaxRoots> shift{};
  int forced = -1;
  void shifted(double* g) const {
    for (int r = 0; r < d->n_roots; ++r) g[r] += shift[r];
  }
};

class Stepper {
 public:
  virtual ~Stepper() = default;
  virtual void configure(const RunOptions& opt) = 0;
  virtual int restart(double t, const double* y, const double* q) = 0;
  virtual int advance(double tout, double tstop, long budget, double& t_ret) = 0;
  virtual void read(double* y, double* q) = 0;
  virtual const int* root_info() = 0;
  virtual void collect(SolverStats& s) = 0;
  virtual std::string flag_name(int flag) const = 0;
  virtual std::string failure_message(int) const { return ""; }
};

// The padding states of a fixed-size bucket are zero and stay zero; they dilute the weighted
// RMS error norm, so the tolerances are divided by sqrt(size / used) to keep its meaning.
double dilution(int size, int used) { return std::sqrt(static_cast<double>(size) / used); }

template <int N>
struct ErkSystem {
  using V = Eigen::Matrix<double, N + kEnergies, 1>;
  const User* u;
  bool rhs(double t, const V& y, V& dy) const {
    dy.setZero();
    dl::rhs(*u->d, u->mode, u->cons, t, y.data(), dy.data(), dy.data() + N);
    return dy.allFinite();
  }
  void roots(double t, const V& y, double* g) const {
    dl::roots(*u->d, u->mode, u->cons, t, y.data(), g);
    u->shifted(g);
  }
  void root_sides(int* side) const { dl::root_sides(*u->d, u->mode, side); }
  void stiff_rhs(double, const V&, V& dy) const { dy.setZero(); }  // no IMEX here
  void stiff_solve(double, double, const V& z, V& y) const { y = z; }
};

template <int N>
class ErkStepper final : public Stepper {
 public:
  using V = typename ErkSystem<N>::V;
  explicit ErkStepper(User* u) : sys_{u}, verner_{&explicit_tableau(ARKODE_VERNER_13_7_8), nullptr}, rk_(verner_, sys_) {}
  void configure(const RunOptions& opt) override {
    const double f = dilution(N + kEnergies, sys_.u->d->n_states + kEnergies);
    rk_.set_tolerances(opt.rtol / f, opt.atol / f, opt.max_step);
    rk_.set_root_count(sys_.u->d->n_roots);
    rk_.set_check_frequency(sys_.u->d->fastest);
  }
  int restart(double t, const double* y, const double* q) override {
    V v = V::Zero();
    std::copy(y, y + sys_.u->d->n_states, v.data());
    for (int k = 0; k < kEnergies; ++k) v[N + k] = q[k];
    return rk_.restart(t, v);
  }
  int advance(double tout, double tstop, long budget, double& t_ret) override {
    return driver_flag(rk_.advance(tout, tstop, std::max(1L, budget), t_ret));
  }
  void read(double* y, double* q) override {
    const V& v = rk_.read();
    std::copy(v.data(), v.data() + sys_.u->d->n_states, y);
    for (int k = 0; k < kEnergies; ++k) q[k] = v[N + k];
  }
  const int* root_info() override { return rk_.root_info().data(); }
  void collect(SolverStats& s) override { add_runge_kutta_counters(rk_.counters(), s); }
  std::string flag_name(int flag) const override { return take_name(ARKodeGetReturnFlagName(flag)); }
  std::string failure_message(int flag) const override { return runge_kutta_failure(flag); }

 private:
  ErkSystem<N> sys_;
  RkMethod verner_;
  RungeKutta<N + kEnergies, ErkSystem<N>, kMaxRoots> rk_;
};

template <int N>
struct ExponentialSystem {
  using Matrix = Eigen::Matrix<double, N, N>;
  using Offset = Eigen::Matrix<double, N, 1>;
  const User* u;
  bool forced_phase = false;
  mutable Offset direction_ = Offset::Zero(), argument_ = Offset::Zero();
  mutable double band_reference_ = 0.0;
  void linear_part(double t, Matrix& A, Offset& b) const {
    const Driveline& d = *u->d;
    const int n = d.n_states;
    Mat Ad;
    Vec bd, dir, arg;
    linearise(d, u->mode, u->cons, t, nullptr, forced_phase ? u->forced : -1, Ad, bd, &dir, &arg,
              &band_reference_);
    A.setZero();
    b.setZero();
    A.topLeftCorner(n, n) = Ad;
    b.head(n) = bd;
    direction_.setZero();
    argument_.setZero();
    if (forced_phase) {
      direction_.head(n) = dir;
      argument_.head(n) = arg;
    }
  }
  void forcing_direction(Offset& d) const { d = direction_; }
  void forcing_argument(Offset& e) const { e = argument_; }
  double load(double t) const {
    for (int i = 0; i < kLoads; ++i)
      if (load_t_[i] == t) return load_[i];
    const int i = next_load_;
    next_load_ = (next_load_ + 1) % kLoads;
    load_[i] = u->d->friction[static_cast<std::size_t>(u->forced)].load(t, u->mode.phase_start);
    load_t_[i] = t;
    return load_[i];
  }
  void forget_load() { load_t_.fill(std::numeric_limits<double>::quiet_NaN()); }
  void forcing(double fn, double w, double& m, double& dm_dw) const {
    const Friction& fe = u->d->friction[static_cast<std::size_t>(u->forced)];
    m = friction_torque(fe, u->mode.region[u->forced], u->mode.capped[u->forced], w, fn, &dm_dw) -
        band_reference_ * w;
    dm_dw -= band_reference_;
  }
  void roots(double t, const double* y, double* g) const {
    dl::roots(*u->d, u->mode, u->cons, t, y, g);
    u->shifted(g);
  }
  void root_sides(int* side) const { dl::root_sides(*u->d, u->mode, side); }
  // The affine switching functions (driveline_model.cpp, roots): each friction element's slip
  // w = y_a - ratio y_b against its band (Karnopp) or zero (exact, slipping), and each
  // compliance's twist against its breaks. Torque caps, mu and stuck capacities are not
  // affine: sampled only (exponential_phase.hpp, turning_excursion).
  bool root_gradient(int r, Offset& grad) const {
    const Driveline& d = *u->d;
    grad.setZero();
    const int friction_roots = kRootsPerFriction * d.n_friction;
    if (r < friction_roots) {
      const int e = r / kRootsPerFriction, k = r % kRootsPerFriction;
      const Friction& fe = d.friction[static_cast<std::size_t>(e)];
      if (k > 1 || (fe.exact && (u->mode.region[e] == Stuck || k == 1))) return false;
      grad[fe.a] += 1.0;
      grad[fe.b] -= fe.ratio;  // a ground element: b = a, ratio 0
      return true;
    }
    for (int j = 0; j < d.n_compliances; ++j) {
      const int first = d.break_root[j], breaks = d.compliances[static_cast<std::size_t>(j)].spring.n_breaks;
      if (r >= first && r < first + breaks) {
        grad[d.n_bodies + j] = 1.0;
        return true;
      }
    }
    return false;
  }
  void power(double t, const double* y, double* p) const {
    std::array<double, kMaxStates> dy;
    dl::rhs(*u->d, u->mode, u->cons, t, y, dy.data(), p);
  }
  // Angular momentum, sum J w, where nothing external acts and every ratio is 1.
  void invariant(Offset& c) const {
    c.setZero();
    if (!u->d->conserves_momentum) return;
    for (int b = 0; b < u->d->n_bodies; ++b) c[b] = u->d->inertia[b];
  }
  static constexpr int kLoads = 8;
  mutable std::array<double, kLoads> load_t_{}, load_{};
  mutable int next_load_ = 0;
};

template <int N, int NU>
class ExponentialStepper final : public Stepper {
 public:
  explicit ExponentialStepper(User* u) : sys_{u, NU > 0}, phase_(sys_) { sys_.forget_load(); }
  void configure(const RunOptions& opt) override {
    const Driveline& d = *sys_.u->d;
    const double f = dilution(N, d.n_states);
    phase_.set_max_step(d.fastest, opt.max_step);
    phase_.set_tolerances(opt.rtol / f, opt.atol / f);
    phase_.set_root_count(d.n_roots);
  }
  int restart(double t, const double* y, const double* q) override {
    sys_.forget_load();
    std::array<double, N> v{};
    std::copy(y, y + sys_.u->d->n_states, v.begin());
    return phase_.restart(t, v.data(), q);
  }
  int advance(double tout, double tstop, long budget, double& t_ret) override {
    return driver_flag(phase_.advance(tout, tstop, std::max(1L, budget), t_ret));
  }
  void read(double* y, double* q) override {
    std::array<double, N> v{};
    phase_.read(v.data(), q);
    std::copy(v.begin(), v.begin() + sys_.u->d->n_states, y);
  }
  const int* root_info() override { return phase_.root_info().data(); }
  void collect(SolverStats& s) override {
    add_exponential_counters(phase_.counters(), phase_.exponentials(), s);
  }
  std::string flag_name(int flag) const override { return take_name(ARKodeGetReturnFlagName(flag)); }
  std::string failure_message(int flag) const override { return exponential_failure(flag); }

 private:
  ExponentialSystem<N> sys_;
  ExponentialPhase<N, kEnergies, ExponentialSystem<N>, kMaxRoots, NU> phase_;
};

int rhs_cb(sunrealtype t, N_Vector y, N_Vector ydot, void* data) {
  const auto* u = static_cast<const User*>(data);
  double* dy = N_VGetArrayPointer(ydot);
  dl::rhs(*u->d, u->mode, u->cons, t, N_VGetArrayPointer(y), dy);
  for (int i = 0; i < u->d->n_states; ++i)
    if (!std::isfinite(dy[i])) return 1;
  return 0;
}

int jac_cb(sunrealtype t, N_Vector y, N_Vector, SUNMatrix J, void* data, N_Vector, N_Vector, N_Vector) {
  const auto* u = static_cast<const User*>(data);
  const int n = u->d->n_states;
  Mat A;
  Vec b;
  linearise(*u->d, u->mode, u->cons, t, N_VGetArrayPointer(y), -1, A, b);
  Eigen::Map<Eigen::MatrixXd> Jm(SUNDenseMatrix_Data(J), n, n);
  Jm = A;
  return 0;
}

int quad_cb(sunrealtype t, N_Vector y, N_Vector qdot, void* data) {
  const auto* u = static_cast<const User*>(data);
  std::array<double, kMaxStates> dy;
  dl::rhs(*u->d, u->mode, u->cons, t, N_VGetArrayPointer(y), dy.data(), N_VGetArrayPointer(qdot));
  return 0;
}

int roots_cb(sunrealtype t, N_Vector y, sunrealtype* g, void* data) {
  const auto* u = static_cast<const User*>(data);
  dl::roots(*u->d, u->mode, u->cons, t, N_VGetArrayPointer(y), g);
  u->shifted(g);
  return 0;
}

// CVODES BDF (cvodes_bdf.hpp), sized for the driveline (built when the size changes).
class BdfStepper final : public Stepper {
 public:
  BdfStepper(SUNContext c, User* u, int n) : u_(u), cv_(c, n, kEnergies, rhs_cb, jac_cb, quad_cb, roots_cb, u) {}
  int size() const { return cv_.size(); }
  void configure(const RunOptions& opt) override { cv_.configure(opt, u_->d->n_roots); }
  int restart(double t, const double* y, const double* q) override { return cv_.restart(t, y, q); }
  int advance(double tout, double tstop, long budget, double& t_ret) override {
    return cv_.advance(tout, tstop, budget, t_ret);
  }
  void read(double* y, double* q) override { cv_.read(y, q); }
  const int* root_info() override {
    cv_.root_info(info_.data());
    return info_.data();
  }
  void collect(SolverStats& s) override { cv_.collect(s); }
  std::string flag_name(int flag) const override { return CvodesBdf::flag_name(flag); }

 private:
  User* u_;
  CvodesBdf cv_;
  std::array<int, kMaxRoots> info_{};
};

// The steppers of one fixed size (16, 32 or 64 states, the driveline's padded up).
struct Bucket {
  virtual ~Bucket() = default;
  virtual Stepper* erk() = 0;
  virtual Stepper* exact() = 0;
  virtual Stepper* forced() = 0;
};

template <int N>
struct BucketOf final : Bucket {
  explicit BucketOf(User* u) : erk_(u), exact_(u), forced_(u) {}
  Stepper* erk() override { return &erk_; }
  Stepper* exact() override { return &exact_; }
  Stepper* forced() override { return &forced_; }
  ErkStepper<N> erk_;
  ExponentialStepper<N, 0> exact_;
  ExponentialStepper<N, 5> forced_;
};

std::string number(double x) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.6g", x);
  return buf;
}

}  // namespace

struct Engagement::Impl {
  std::string last_message;
  ContextPtr ctx;
  User user;
  std::unique_ptr<Bucket> buckets[3];  // 16, 32, 64 states
  std::unique_ptr<BdfStepper> bdf;

  Impl() {
    SUNContext c = nullptr;
    if (SUNContext_Create(SUN_COMM_NULL, &c) != 0 || !c) throw std::runtime_error("SUNContext_Create failed");
    ctx.reset(c);
    SUNContext_ClearErrHandlers(c);
    SUNContext_PushErrHandler(c, error_handler, &last_message);
    SUNLogger logger = nullptr;
    if (SUNContext_GetLogger(c, &logger) == 0 && logger) SUNLogger_SetWarningFile(logger, nullptr);
  }

  Bucket& bucket(int n_states) {
    const int i = n_states <= 16 ? 0 : (n_states <= 32 ? 1 : 2);
    if (!buckets[i]) {
      if (i == 0) buckets[i] = std::make_unique<BucketOf<16>>(&user);
      else if (i == 1) buckets[i] = std::make_unique<BucketOf<32>>(&user);
      else buckets[i] = std::make_unique<BucketOf<64>>(&user);
    }
    return *buckets[i];
  }

  Stepper* stepper_for(const Driveline& d, double t, int method) {
    if (method == MethodBdf) {
      if (!bdf || bdf->size() != d.n_states) bdf = std::make_unique<BdfStepper>(ctx.get(), &user, d.n_states);
      return bdf.get();
    }
    Bucket& b = bucket(d.n_states);
    if (method != MethodAuto) return b.erk();
    const int kind = phase_kind(d, user.mode, t, &user.forced);
    return kind == 0 ? b.exact() : (kind == 1 ? b.forced() : b.erk());
  }
};

Engagement::Engagement() : impl_(std::make_unique<Impl>()) {}
Engagement::~Engagement() = default;

namespace {

void record_changes(const Driveline& d, const Mode& before, const Mode& after, double t,
                    std::vector<Event>& events) {
  for (int e = 0; e < d.n_friction; ++e) {
    if (before.region[e] != after.region[e]) {
      const bool lock = after.region[e] == Stuck || after.region[e] == Band;
      const Friction& fe = d.friction[static_cast<std::size_t>(e)];
      if (fe.kind == FrictionClutch)
        events.push_back({t, lock ? EventLockUp : EventSlip, e, after.region[e]});
      else if (fe.kind == FrictionWasher)
        events.push_back({t, lock ? EventWasherStick : EventWasherSlip, fe.owner, after.region[e]});
      else
        events.push_back({t, lock ? EventGroundStick : EventGroundSlip, fe.owner, after.region[e]});
    }
    if (before.capped[e] != after.capped[e])
      events.push_back({t, after.capped[e] ? EventCapOn : EventCapOff, e, 0});
  }
  for (int j = 0; j < d.n_compliances; ++j)
    if (before.stage[j] != after.stage[j]) events.push_back({t, EventStage, j, after.stage[j]});
}

std::string mismatch_message(const Driveline& d, int r, double t) {
  std::string what;
  if (r < kRootsPerFriction * d.n_friction) {
    const int e = r / kRootsPerFriction, i = r % kRootsPerFriction;
    const char* kinds[] = {"slip", "slip or holding torque", "torque cap", "mu"};
    what = std::string("the ") + kinds[i] + " of friction element " + std::to_string(e);
  } else {
    int j = 0;
    while (j + 1 <= d.n_compliances && d.break_root[j + 1] <= r) ++j;
    what = "the twist of compliance " + std::to_string(j);
  }
  return "the integrator missed a switch: at t = " + number(t) + " s " + what +
         " is on the other side of its switching surface; try solver.method 'auto' or a tighter solver.rtol";
}

}  // namespace

Status Engagement::run(const Driveline& d, const double* y0, const RunOptions& opt, const double* t_out,
                       int n_out, double* out) {
  Status st;
  Impl& I = *impl_;
  I.last_message.clear();
  I.user.d = &d;
  int row = 0;
  bool non_finite = false;  // in a row written (finite_rows.hpp)
  Stepper* active = nullptr;
  const int n_cols = column_count(d);
  auto fail = [&](int flag, double t, const std::string& why = std::string()) {
    st.flag = flag;
    st.flag_name = flag == kTooManyEvents ? "TOO_MANY_EVENTS"
                   : flag == kBadInput    ? "BAD_INPUT"
                   : flag == kNegativeFriction ? "NEGATIVE_FRICTION"
                   : flag == kModeMismatch ? "MODE_MISMATCH"
                   : active ? active->flag_name(flag) : "UNKNOWN";
    st.message = !why.empty() ? why
                 : flag == kTooManyEvents
                     ? "more switching events than solver.max_events (" + std::to_string(opt.max_events) +
                           "): the modes chatter, or the limit is too low for this run"
                 : I.last_message.empty() && active ? active->failure_message(flag) : I.last_message;
    st.t_reached = t;
    st.rows_filled = row;
    return st;
  };
  if (n_out < 1) return fail(kBadInput, 0.0, "no output times");
  for (int k = 1; k < n_out; ++k)
    if (!(t_out[k] > t_out[k - 1])) return fail(kBadInput, t_out[0], "output times must increase");

  double t = t_out[0];
  const double t_final = t_out[n_out - 1];
  std::array<double, kMaxStates> y{};
  std::copy(y0, y0 + d.n_states, y.begin());
  double q[kEnergies] = {};
  User& U = I.user;
  U.mode = mode_at(d, t, y.data(), U.cons);
  {
    // The stuck set mode_at chose, on the state itself: a rigid start's rounding-level slips
    // projected away (momentum conserved), so each stuck element starts exactly at rest.
    std::array<bool, kMaxFriction> none{};
    resolve_stuck(d, t, y.data(), U.mode, U.cons, none);
  }

  // A steady phase: linear with constant coefficients and every speed and twist at rest
  // relative to its law (dw/dt = 0, dtwist/dt = 0), as before cushion contact with the driven
  // side at rest. It stays so until the next stop, no switch can occur (the slips, twists and
  // loads are constant), and the solution is exact: the anchor angles and the energies move
  // linearly. Rows are written from it without steps (the paper's core does this before
  // contact too).
  bool steady = false;
  std::array<double, kMaxStates> rate{};
  double power[kEnergies] = {};
  auto restart = [&]() {
    if (active) active->collect(st.stats);
    U.mode.phase_start = t;
    active = I.stepper_for(d, t, opt.method);
    active->configure(opt);
    root_shifts(d, U.mode, y.data(), U.shift.data());
    int forced = -1;
    steady = false;
    if (phase_kind(d, U.mode, t, &forced) == 0) {
      rhs(d, U.mode, U.cons, t, y.data(), rate.data(), power);
      // every state at rest but the anchor angles (the governors' and the temperatures' too:
      // a network cooling down is not steady)
      steady = true;
      for (int i = 0; i < d.n_states; ++i) {
        const bool anchor = i >= d.n_bodies + d.n_compliances && i < d.n_bodies + d.n_compliances + d.n_anchors;
        steady = steady && (anchor || rate[i] == 0.0);
      }
    }
    return active->restart(t, y.data(), q);
  };
  int flag = restart();
  if (flag != 0) return fail(flag, t);

  std::size_t next_stop = 0;
  while (next_stop < d.stops.size() && d.stops[next_stop] <= t) ++next_stop;
  for (int e = 0; e < d.n_clutches; ++e) {
    const Friction& fe = d.friction[static_cast<std::size_t>(e)];
    if (fe.normal == NormalCushion && fe.contact_time == t) st.events.push_back({t, EventContact, e, 0});
  }

  long roots_found = 0;
  std::array<bool, kMaxFriction> candidates{};
  while (true) {
    const int disagrees = mode_disagreement(d, U.mode, U.cons, U.shift.data(), t, y.data());
    if (disagrees >= 0) {
      active->collect(st.stats);
      active = nullptr;
      return fail(kModeMismatch, t, mismatch_message(d, disagrees, t));
    }
    while (row < n_out && t_out[row] <= t) {
      double* r = out + static_cast<long>(row) * n_cols;
      observe(d, U.mode, U.cons, t_out[row], y.data(), q, r);
      non_finite |= has_non_finite(r, n_cols);
      ++row;
    }
    if (row == n_out) break;

    const double t_stop = next_stop < d.stops.size() ? std::min(d.stops[next_stop], t_final) : t_final;
    double t_ret = t;
    bool jumped = false;  // the steady phase's solution, written without the stepper
    if (next_stop < d.stops.size() && d.stops[next_stop] <= t) {
      // A root found exactly at a stop: the stop is handled now (CVODE refuses a stop time
      // that is not ahead of it).
      flag = CV_TSTOP_RETURN;
      jumped = true;
    } else if (steady) {
      const double t0 = t;
      std::array<double, kMaxStates> y0s = y;
      double q0[kEnergies];
      std::copy(q, q + kEnergies, q0);
      auto drift = [&](double tt) {
        for (int i = d.n_bodies + d.n_compliances; i < d.n_states; ++i) y[i] = y0s[i] + rate[i] * (tt - t0);
        for (int k = 0; k < kEnergies; ++k) q[k] = q0[k] + power[k] * (tt - t0);
      };
      while (row < n_out && t_out[row] < t_stop) {
        drift(t_out[row]);
        double* r = out + static_cast<long>(row) * n_cols;
        observe(d, U.mode, U.cons, t_out[row], y.data(), q, r);
        non_finite |= has_non_finite(r, n_cols);
        ++row;
      }
      drift(t_stop);
      t = t_stop;
      steady = false;
      if (t >= t_final) continue;  // the rows at t_final are written at the loop's top
      flag = CV_TSTOP_RETURN;
      t_ret = t;
      jumped = true;
    } else {
      flag = active->advance(t_out[row], t_stop, opt.max_steps - st.stats.steps, t_ret);
    }
    if (!jumped && flag == RkErrorFailure && active == I.bucket(d.n_states).forced()) {
      // The forced exponential's collocation did not converge (exponential_phase.hpp): the
      // phase goes on with Verner from where it stopped, to the next switch.
      active->read(y.data(), q);
      t = t_ret;
      active->collect(st.stats);
      active = I.bucket(d.n_states).erk();
      active->configure(opt);
      flag = active->restart(t, y.data(), q);
      if (flag != 0) return fail(flag, t);
      ++st.stats.restarts;
      continue;
    }
    if (!jumped && flag < 0) {
      active->collect(st.stats);
      active->read(y.data(), q);
      return fail(flag, t_ret);
    }
    if (!jumped) {
      t = t_ret;
      active->read(y.data(), q);
    }
    if (flag == CV_SUCCESS) continue;
    const Mode before = U.mode;
    if (flag == CV_TSTOP_RETURN) {
      if (next_stop < d.stops.size() && t >= d.stops[next_stop]) {
        bool named = false;
        for (int e = 0; e < d.n_clutches; ++e) {
          const Friction& fe = d.friction[static_cast<std::size_t>(e)];
          if (fe.normal != NormalCushion) continue;
          if (fe.contact_time == d.stops[next_stop]) { st.events.push_back({t, EventContact, e, 0}); named = true; }
          if (fe.release_time == d.stops[next_stop]) { st.events.push_back({t, EventReleaseEnd, e, 0}); named = true; }
        }
        if (!named) st.events.push_back({t, EventLawChange, -1, 0});
        ++next_stop;
        // A load or a torque may jump here: the caps and the stuck set follow it (the values
        // after the jump: the next phase starts here).
        U.mode.phase_start = t;
        std::array<double, kMaxRoots> g{};
        roots(d, U.mode, U.cons, t, y.data(), g.data());
        for (int e = 0; e < d.n_friction; ++e) {
          const Friction& fe = d.friction[static_cast<std::size_t>(e)];
          if (fe.clutch && std::isfinite(fe.torque_cap)) U.mode.capped[e] = g[kRootsPerFriction * e + 2] > 0.0;
        }
        candidates.fill(false);
        resolve_stuck(d, t, y.data(), U.mode, U.cons, candidates);
      } else if (t < t_final) {
        continue;
      }
    } else if (flag == CV_ROOT_RETURN) {
      const int* info = active->root_info();
      candidates.fill(false);
      bool resolve = false;
      for (int r = 0; r < d.n_roots; ++r) {
        const int dir = info[r];
        if (dir == 0) continue;
        if (r < kRootsPerFriction * d.n_friction) {
          const int e = r / kRootsPerFriction, i = r % kRootsPerFriction;
          const Friction& fe = d.friction[static_cast<std::size_t>(e)];
          if (i == 3) {
            active->collect(st.stats);
            const double v = fe.radius * fe.scale * std::fabs(y[fe.a] - fe.ratio * y[fe.b]);
            return fail(kNegativeFriction, t,
                        "clutch " + std::to_string(e) +
                            ": the lining's coefficient of friction mu(v) reaches 0 at the slip speed v = " +
                            number(v) + " m/s and is negative beyond: the lining's law must be >= 0 over "
                                        "the slip speeds the engagement reaches");
          }
          if (i == 2) {
            U.mode.capped[e] = dir > 0;
          } else if (fe.exact) {
            // i = 0: a slip reached zero; i = 1: a holding torque reached its capacity
            if (i == 0) candidates[e] = true;
            resolve = true;
          } else {
            const bool into_band = (i == 0) == (dir < 0);
            U.mode.region[e] = into_band ? Band : (i == 0 ? SlipPositive : SlipNegative);
          }
        } else {
          int j = 0;
          while (j + 1 <= d.n_compliances && d.break_root[j + 1] <= r) ++j;
          const int k = r - d.break_root[j];
          U.mode.stage[j] = static_cast<signed char>(k + (dir > 0 ? 1 : 0));
        }
      }
      // Several switches at one instant are settled together: the stuck set is chosen once,
      // from the torque balance of every locked group (resolve_stuck).
      // Any switch can change what a stuck element must hold: the stuck set is checked always.
      (void)resolve;
      resolve_stuck(d, t, y.data(), U.mode, U.cons, candidates);
      ++roots_found;
    }
    record_changes(d, before, U.mode, t, st.events);
    if (static_cast<long>(st.events.size()) > opt.max_events || roots_found > 2 * opt.max_events) {
      active->collect(st.stats);
      return fail(kTooManyEvents, t);
    }
    ++st.stats.restarts;
    flag = restart();
    if (flag != 0) return fail(flag, t);
  }
  active->collect(st.stats);
  st.t_reached = t;
  st.rows_filled = row;
  flag_non_finite(st, non_finite, t_out[row - 1]);
  return st;
}

}  // namespace dl
}  // namespace clutchjudder
