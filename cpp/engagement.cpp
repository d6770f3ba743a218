#include "engagement.hpp"

#include "exponential_phase.hpp"
#include "finite_rows.hpp"
#include "integrator_report.hpp"
#include "runge_kutta.hpp"
#include "cvodes_bdf.hpp"
#include "sundials_raii.hpp"

#include <arkode/arkode.h>
#include <arkode/arkode_butcher_dirk.h>
#include <arkode/arkode_butcher_erk.h>
#include <cvodes/cvodes.h>
#include <nvector/nvector_serial.h>
#include <sundials/sundials_context.h>
#include <sundials/sundials_logger.h>
#include <sunlinsol/sunlinsol_dense.h>
#include <sunmatrix/sunmatrix_dense.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <limits>
#include <stdexcept>
#include <type_traits>

namespace clutchjudder {

const std::array<const char*, kColumns>& column_names() {
  static const std::array<const char*, kColumns> names = {
      "time",
      "speed_flywheel", "speed_disc", "speed_hub", "speed_gearbox",
      "speed_differential", "speed_wheels", "speed_vehicle",
      "angle_flywheel", "angle_disc", "angle_hub", "angle_gearbox",
      "angle_differential", "angle_wheels", "angle_vehicle",
      "twist_damper", "twist_input_shaft", "twist_propeller_shaft",
      "twist_half_shafts", "twist_tyres",
      "clamp_load", "friction_torque", "mu", "friction_region", "capped", "damper_stage",
      "torque_damper", "torque_input_shaft", "torque_propeller_shaft",
      "torque_half_shafts", "torque_tyres",
      "energy_clutch", "energy_damping"};
  return names;
}

const char* sundials_version() { return SUNDIALS_VERSION; }

State state_from_absolute(const double* speeds, const double* angles) {
  State y;
  for (int b = 0; b < kBodies; ++b) y[b] = speeds[b];
  y[7] = angles[0];
  y[8] = angles[1];
  for (int j = 0; j < kTwists; ++j) y[9 + j] = angles[j + 1] - angles[j + 2];
  return y;
}

namespace {

struct UserData {
  const ModelData* model = nullptr;
  Mode mode;
  // root_shifts() of the mode at its restart: the switching functions the integrators see are
  // g + shift, which a switch must take across zero.
  std::array<double, kFixedRoots + kMaxDamperBreaks> shift{};
  void shifted(double* g) const {
    for (int r = 0; r < root_count(*model); ++r) g[r] += shift[r];
  }
};

int rhs_cb(sunrealtype t, N_Vector y, N_Vector ydot, void* data) {
  const auto* u = static_cast<const UserData*>(data);
  double* dy = N_VGetArrayPointer(ydot);
  rhs(*u->model, u->mode, t, N_VGetArrayPointer(y), dy);
  for (int i = 0; i < kStates; ++i)
    if (!std::isfinite(dy[i])) return 1;  // recoverable: CVODE retries with a smaller step
  return 0;
}

int jac_cb(sunrealtype t, N_Vector y, N_Vector, SUNMatrix J, void* data, N_Vector, N_Vector,
           N_Vector) {
  const auto* u = static_cast<const UserData*>(data);
  // SUNDIALS dense matrices are column-major with leading dimension = rows, as Eigen's.
  Eigen::Map<Jacobian> Jm(SUNDenseMatrix_Data(J));
  jacobian(*u->model, u->mode, t, N_VGetArrayPointer(y), Jm);
  return 0;
}

void dissipation(const ModelData& m, const Mode& mode, double t, const double* y, double* p) {
  double fn, dfn;
  clamp_load(m, t, fn, dfn);
  dissipated_power(m, y, friction_at(m, mode, y, fn, shaft_torques(m, mode, y)).torque, p);
}

int quad_cb(sunrealtype t, N_Vector y, N_Vector qdot, void* data) {
  const auto* u = static_cast<const UserData*>(data);
  dissipation(*u->model, u->mode, t, N_VGetArrayPointer(y), N_VGetArrayPointer(qdot));
  return 0;
}

int roots_cb(sunrealtype t, N_Vector y, sunrealtype* g, void* data) {
  const auto* u = static_cast<const UserData*>(data);
  roots(*u->model, u->mode, t, N_VGetArrayPointer(y), g);
  u->shifted(g);
  return 0;
}

// Time, speeds, absolute angles and twists of one output row: its first kStateColumns.
constexpr int kStateColumns = ColTwist0 + kTwists;
void observe_state(double t, const double* y, double* row) {
  row[ColTime] = t;
  for (int b = 0; b < kBodies; ++b) row[ColSpeed0 + b] = y[b];
  row[ColAngle0] = y[7];
  row[ColAngle0 + 1] = y[8];
  for (int j = 0; j < kTwists; ++j) {
    row[ColAngle0 + 2 + j] = row[ColAngle0 + 1 + j] - y[9 + j];
    row[ColTwist0 + j] = y[9 + j];
  }
}

// One output row at (t, y); fn: the clamp load at t [N] (clamp_load).
void observe(const ModelData& m, const Mode& mode, double t, double fn, const double* y,
             const double* q, double* row) {
  observe_state(t, y, row);
  const Torques T = shaft_torques(m, mode, y);
  const FrictionState f = friction_at(m, mode, y, fn, T);
  row[ColClampLoad] = fn;
  row[ColFrictionTorque] = f.torque;
  row[ColMu] = f.mu;
  row[ColFrictionRegion] = mode.friction;
  row[ColCapped] = mode.capped ? 1.0 : 0.0;
  row[ColDamperStage] = mode.damper;
  for (int j = 0; j < kTwists; ++j) row[ColTorque0 + j] = T.torque[j];
  row[ColClutchEnergy] = q[0];
  row[ColDampingEnergy] = q[1];
}

}  // namespace

// The driven chain moves as one rigid body with every spring unloaded, so with no
// clamp load nothing but the free-running flywheel changes: the solution is exact.
bool quiescent(const ModelData& m, const State& y) {
  Mode mode;
  mode.damper = m.damper.stage_of(y[9]);
  const Torques T = shaft_torques(m, mode, y.data());
  for (int j = 0; j < kTwists; ++j)
    if (T.torque[j] != 0.0) return false;
  for (int b = 2; b < kBodies; ++b)
    if (y[b] != y[1]) return false;
  return true;
}

namespace {

std::string flag_name(int flag) {
  if (flag == kTooManyEvents) return "TOO_MANY_EVENTS";
  if (flag == kBadInput) return "BAD_INPUT";
  if (flag == kNegativeFriction) return "NEGATIVE_FRICTION";
  if (flag == kModeMismatch) return "MODE_MISMATCH";
  return take_name(CVodeGetReturnFlagName(flag));
}

std::string number(double x) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.6g", x);
  return buf;
}

std::string negative_friction_message(const ModelData& m, const double* y) {
  const double v = m.mean_radius * std::fabs(y[0] - y[1]);
  return "the lining's coefficient of friction mu(v) reaches 0 at the slip speed v = " + number(v) +
         " m/s (slip " + number(y[0] - y[1]) +
         " rad/s) and is negative beyond: the lining's law must be >= 0 over the slip speeds the "
         "engagement reaches";
}

std::string mode_mismatch_message(const ModelData& m, const Mode& mode, double t, const double* y, int r) {
  std::array<double, kFixedRoots + kMaxDamperBreaks> g{};
  roots(m, mode, t, y, g.data());
  std::string what;
  if (r == 0 || r == 1) {
    what = "the slip " + number(y[0] - y[1]) + " rad/s is outside friction region " +
           std::to_string(mode.friction);
  } else if (r == 2) {
    what = std::string("the friction capacity is ") + (g[2] > 0 ? "above" : "below") +
           " the torque cap while the mode says " + (mode.capped ? "capped" : "not capped");
  } else if (r == kRootFriction) {
    what = "mu = " + number(g[r]) + " < 0";
  } else {
    const int k = r - kFixedRoots;
    what = "the damper twist " + number(y[9]) + " rad is on the other side of the break at " +
           number(m.damper.angle[k]) + " rad from damper stage " + std::to_string(mode.damper);
  }
  return "the integrator missed a switch: at t = " + number(t) + " s " + what +
         "; try solver.method 'auto' or a tighter solver.rtol";
}


// One integrator for the phases between switches; the run restarts one at every switch.
class Stepper {
 public:
  virtual ~Stepper() = default;
  virtual int configure(const RunOptions& opt, int n_roots) = 0;
  virtual int restart(double t, const double* y, const double* q) = 0;
  // budget: the steps left for the run when the phase began (solver.max_steps is run-wide)
  virtual int advance(double tout, double tstop, long budget, double& t_ret) = 0;
  virtual void read(double* y, double* q) = 0;  // state and energies where advance stopped
  virtual void root_info(int* info) = 0;
  virtual void collect(SolverStats& s) = 0;      // counters since the last restart
  virtual std::string flag_name(int flag) const = 0;
  // Text for a failure the integrator did not report through SUNDIALS' error handler.
  virtual std::string failure_message(int) const { return ""; }
};

// CVODES BDF with the analytic Jacobian (solver.method = "bdf").
class BdfStepper final : public Stepper {
 public:
  BdfStepper(SUNContext c, UserData* ud) : cv_(c, kStates, 2, rhs_cb, jac_cb, quad_cb, roots_cb, ud) {}
  int configure(const RunOptions& opt, int n_roots) override { return cv_.configure(opt, n_roots); }
  int restart(double t, const double* y, const double* q) override { return cv_.restart(t, y, q); }
  int advance(double tout, double tstop, long budget, double& t_ret) override {
    return cv_.advance(tout, tstop, budget, t_ret);
  }
  void read(double* y, double* q) override { cv_.read(y, q); }
  void root_info(int* info) override { cv_.root_info(info); }
  void collect(SolverStats& s) override { cv_.collect(s); }
  std::string flag_name(int flag) const override { return CvodesBdf::flag_name(flag); }

 private:
  CvodesBdf cv_;
};

// The model as the explicit integrator sees it: the 14 states and the two dissipated
// energies, integrated together.
using ErkState = Eigen::Matrix<double, kStates + 2, 1>;

struct ErkSystem {
  const UserData* u;
  bool rhs(double t, const ErkState& y, ErkState& dy) const {
    clutchjudder::rhs(*u->model, u->mode, t, y.data(), dy.data(), dy.data() + kStates);
    return dy.allFinite();
  }
  void roots(double t, const ErkState& y, double* g) const {
    clutchjudder::roots(*u->model, u->mode, t, y.data(), g);
    u->shifted(g);
  }
  void root_sides(int* side) const { clutchjudder::root_sides(*u->model, u->mode, side); }
  // The stiff part for the IMEX method: in the Karnopp band, the viscous coupling
  // M_f = s (w0 - w1) between flywheel and disc (Eq. 7); zero elsewhere.
  // s [N m s/rad] at t; each stage asks twice at one time, so the last value is kept.
  double band_coupling(double t) const {
    if (u->mode.friction != Band) return 0.0;
    if (t != coupling_t_ || u->mode.capped != coupling_capped_) {
      double fn, dfn;
      clamp_load(*u->model, t, fn, dfn);
      coupling_ = friction_torque(*u->model, u->mode, 0.0, fn).dtorque;
      coupling_t_ = t;
      coupling_capped_ = u->mode.capped;
    }
    return coupling_;
  }
  mutable double coupling_t_ = std::numeric_limits<double>::quiet_NaN(), coupling_ = 0.0;
  mutable bool coupling_capped_ = false;
  void stiff_rhs(double t, const ErkState& y, ErkState& dy) const {
    dy.setZero();
    const double torque = band_coupling(t) * (y[0] - y[1]);
    dy[0] = -torque * u->model->inv_inertia[0];
    dy[1] = torque * u->model->inv_inertia[1];
  }
  void stiff_solve(double t, double hg, const ErkState& z, ErkState& y) const {
    // y = z + hg L y: only the slip w = y0 - y1 is coupled, a scalar equation.
    const double s = band_coupling(t), a0 = u->model->inv_inertia[0], a1 = u->model->inv_inertia[1];
    const double w = (z[0] - z[1]) / (1.0 + hg * s * (a0 + a1));
    y = z;
    y[0] -= hg * s * w * a0;
    y[1] += hg * s * w * a1;
  }
};

// Runge-Kutta on fixed-size vectors (runge_kutta.hpp) with ARKODE's tables. While slipping
// or stuck the model is not stiff, and explicit Verner 8(7) follows its undamped oscillatory
// modes (up to 449 Hz) with larger steps than BDF, whose orders 3-5 are unstable near the
// imaginary axis. In a stiff Karnopp band (band_is_stiff) the band coupling is taken
// implicitly by the IMEX pair ARK5(4)8L[2]SA, the rest explicitly.
class ErkStepper final : public Stepper {
 public:
  explicit ErkStepper(UserData* ud)
      : sys_{ud},
        verner_{&explicit_tableau(ARKODE_VERNER_13_7_8), nullptr},
        imex_{&explicit_tableau(ARKODE_ARK548L2SA_ERK_8_4_5),
              &implicit_tableau(ARKODE_ARK548L2SA_DIRK_8_4_5)},
        rk_(verner_, sys_) {}
  // The next restart uses the IMEX pair (true) or Verner 8(7).
  void use_imex(bool imex) { rk_.set_method(imex ? imex_ : verner_); }
  int configure(const RunOptions& opt, int n_roots) override {
    rk_.set_tolerances(opt.rtol, opt.atol, opt.max_step);
    rk_.set_root_count(n_roots);
    rk_.set_check_frequency(fastest_spring_frequency(*sys_.u->model));
    n_roots_ = n_roots;
    return 0;
  }
  int restart(double t, const double* y, const double* q) override {
    sys_.coupling_t_ = std::numeric_limits<double>::quiet_NaN();  // model or mode may be new
    ErkState v;
    std::copy(y, y + kStates, v.data());
    v[kStates] = q[0];
    v[kStates + 1] = q[1];
    return rk_.restart(t, v);
  }
  int advance(double tout, double tstop, long budget, double& t_ret) override {
    return driver_flag(rk_.advance(tout, tstop, std::max(1L, budget), t_ret));
  }
  void read(double* y, double* q) override {
    const ErkState& v = rk_.read();
    std::copy(v.data(), v.data() + kStates, y);
    q[0] = v[kStates];
    q[1] = v[kStates + 1];
  }
  void root_info(int* info) override { std::copy_n(rk_.root_info().begin(), n_roots_, info); }
  void collect(SolverStats& s) override { add_runge_kutta_counters(rk_.counters(), s); }
  std::string flag_name(int flag) const override { return take_name(ARKodeGetReturnFlagName(flag)); }
  std::string failure_message(int flag) const override { return runge_kutta_failure(flag); }

 private:
  ErkSystem sys_;
  RkMethod verner_, imex_;
  RungeKutta<kStates + 2, ErkSystem, kFixedRoots + kMaxDamperBreaks> rk_;
  int n_roots_ = 0;
};

// The model as the exponential integrator sees it: y' = A y + b in a linear phase
// (linear_time_invariant()); y' = A y + b + d M_f(t, w) while slipping under the load, with
// the friction torque M_f the scalar forcing (Eqs. 6-8) and the rest linear (MODEL.md 6).
struct ExponentialSystem {
  const UserData* u;
  bool forced = false;
  void linear_part(double t, Jacobian& A, State& b) const {
    const State zero = State::Zero();
    rhs(*u->model, u->mode, t, zero.data(), b.data());  // b = f(t, 0)
    jacobian(*u->model, u->mode, t, zero.data(), A);
    if (!forced) return;
    const FrictionState f = friction_torque(*u->model, u->mode, 0.0, load(t));
    // In the Karnopp band under a changing load (before the release ends: M_f = s(t) w, Eq. 7)
    // the coupling s(t0) at the phase's start stays in the exact linear part: it is the stiff
    // part (s (1/J0 + 1/J1) up to 1e6 1/s), and only what the load has added to it since,
    // (s(t) - s(t0)) w, is collocated.
    band_reference_ = u->mode.friction == Band ? f.dtorque : 0.0;
    if (u->mode.friction == Band) return;
    // Slipping: take the friction torque out; it enters as -M_f / J0 and +M_f / J1, here d M_f.
    State d;
    forcing_direction(d);
    b -= d * f.torque;
    A.col(0) -= d * f.dtorque;
    A.col(1) += d * f.dtorque;
  }
  mutable double band_reference_ = 0.0;  // s(t0) [N m s/rad] of a band phase, else 0
  void forcing_direction(State& d) const {
    d.setZero();
    d[0] = -u->model->inv_inertia[0];
    d[1] = u->model->inv_inertia[1];
  }
  void forcing_argument(State& e) const {  // the slip w = w0 - w1
    e.setZero();
    e[0] = 1.0;
    e[1] = -1.0;
  }
  void forcing(double fn, double w, double& m, double& dm_dw) const {
    const FrictionState f = friction_torque(*u->model, u->mode, w, fn);
    m = f.torque - band_reference_ * w;
    dm_dw = f.dtorque - band_reference_;
  }
  void roots(double t, const double* y, double* g) const {
    roots_at_load(*u->model, u->mode, load(t), y, g);
    u->shifted(g);
  }
  void root_sides(int* side) const { clutchjudder::root_sides(*u->model, u->mode, side); }
  // The affine switching functions (model.hpp, roots_at_load): the slip w = y0 - y1 against
  // the band (Karnopp) or zero (exact stick-slip, slipping), and the damper twist y9 against
  // each break. The torque cap, mu and the stuck disc's capacity are not affine: sampled.
  bool root_gradient(int r, State& grad) const {
    const ModelData& m = *u->model;
    grad.setZero();
    if (r == 0 || r == 1) {
      if (m.exact_stick_slip && (u->mode.friction == Stuck || r == 1)) return false;
      grad[0] = 1.0;
      grad[1] = -1.0;
      return true;
    }
    if (r >= kFixedRoots) {
      grad[9] = 1.0;
      return true;
    }
    return false;
  }
  void power(double t, const double* y, double* p) const {
    const ModelData& m = *u->model;
    const double fn = load(t);
    // The shaft torques only for the stuck disc's holding torque (friction_at): the quarter
    // points of a slip ask for this power 4 times a step.
    const double torque = u->mode.friction == Stuck
                              ? friction_at(m, u->mode, y, fn, shaft_torques(m, u->mode, y)).torque
                              : friction_torque(m, u->mode, y[0] - y[1], fn).torque;
    dissipated_power(m, y, torque, p);
  }
  // Angular momentum, sum J w: no external torque acts on the driveline (MODEL.md 5-6).
  void invariant(State& c) const {
    c.setZero();
    for (int b = 0; b < kBodies; ++b) c[b] = u->model->inertia[b];
  }
  // F_n at t: the collocation, the switching functions and the power ask at the same few
  // times (the quarter points of a step), so the last eight are kept.
  double load(double t) const {
    for (int i = 0; i < kLoads; ++i)
      if (load_t_[i] == t) return load_[i];
    double dfn;
    const int i = next_load_;
    next_load_ = (next_load_ + 1) % kLoads;
    clamp_load(*u->model, t, load_[i], dfn);
    load_t_[i] = t;
    return load_[i];
  }
  void forget_load() { load_t_.fill(std::numeric_limits<double>::quiet_NaN()); }
  static constexpr int kLoads = 8;
  mutable std::array<double, kLoads> load_t_{}, load_{};
  mutable int next_load_ = 0;
};

// The exponential integrator (exponential_phase.hpp): NU = 0, phases that are linear with
// constant coefficients, solved exactly; NU = 5, slip under the load, the linear part exact
// and the friction torque collocated as a quartic in each step.
template <int NU>
class ExponentialStepper final : public Stepper {
 public:
  explicit ExponentialStepper(UserData* ud) : sys_{ud, NU > 0}, phase_(sys_) { sys_.forget_load(); }
  int configure(const RunOptions& opt, int n_roots) override {
    phase_.set_max_step(fastest_spring_frequency(*sys_.u->model), opt.max_step);
    phase_.set_tolerances(opt.rtol, opt.atol);
    phase_.set_root_count(n_roots);
    n_roots_ = n_roots;
    return 0;
  }
  int restart(double t, const double* y, const double* q) override {
    sys_.forget_load();  // the model may be new
    return phase_.restart(t, y, q);
  }
  int advance(double tout, double tstop, long budget, double& t_ret) override {
    return driver_flag(phase_.advance(tout, tstop, std::max(1L, budget), t_ret));
  }
  void read(double* y, double* q) override { phase_.read(y, q); }
  void root_info(int* info) override { std::copy_n(phase_.root_info().begin(), n_roots_, info); }
  void collect(SolverStats& s) override {
    add_exponential_counters(phase_.counters(), phase_.exponentials(), s);
  }
  std::string flag_name(int flag) const override { return take_name(ARKodeGetReturnFlagName(flag)); }
  std::string failure_message(int flag) const override { return exponential_failure(flag); }

 private:
  ExponentialSystem sys_;
  ExponentialPhase<kStates, 2, ExponentialSystem, kFixedRoots + kMaxDamperBreaks, NU> phase_;
  int n_roots_ = 0;
};
using ExactStepper = ExponentialStepper<0>;
using ForcedStepper = ExponentialStepper<5>;

}  // namespace

struct Engagement::Impl {
  std::string last_message;
  std::unique_ptr<std::remove_pointer_t<SUNContext>, ContextDeleter> ctx;
  UserData ud;
  std::unique_ptr<BdfStepper> bdf;
  std::unique_ptr<ErkStepper> erk;
  std::unique_ptr<ExactStepper> exact;
  std::unique_ptr<ForcedStepper> forced;
  std::array<int, kFixedRoots + kMaxDamperBreaks> root_info{};

  Impl() {
    SUNContext c = nullptr;
    if (SUNContext_Create(SUN_COMM_NULL, &c) != 0 || !c) throw std::runtime_error("SUNContext_Create failed");
    ctx.reset(c);
    // Keep the solvers' messages for the exception instead of printing them on stderr.
    SUNContext_ClearErrHandlers(c);
    SUNContext_PushErrHandler(c, error_handler, &last_message);
    // Warnings (e.g. "t + h = t") would go to stderr from every thread of a sweep;
    // failures still reach the caller through the error handler and the return flag.
    SUNLogger logger = nullptr;
    if (SUNContext_GetLogger(c, &logger) == 0 && logger) SUNLogger_SetWarningFile(logger, nullptr);
    bdf = std::make_unique<BdfStepper>(c, &ud);
    erk = std::make_unique<ErkStepper>(&ud);
    exact = std::make_unique<ExactStepper>(&ud);
    forced = std::make_unique<ForcedStepper>(&ud);
  }

  // BDF, or (auto) the exact solution of a linear phase, or Runge-Kutta: IMEX in a stiff
  // Karnopp band (band_is_stiff) unless the run asks for explicit Verner everywhere.
  Stepper* stepper_for(const ModelData& model, const Mode& mode, double t, int method, bool stiff_band) {
    if (method == MethodBdf) return bdf.get();
    if (method == MethodAuto && linear_time_invariant(model, mode, t)) return exact.get();
    // The rest is forced: slip under the load, and the band while the load still changes.
    if (method == MethodAuto && mode.friction != Stuck) return forced.get();
    erk->use_imex(mode.friction == Band &&
                  (method == MethodImex || (method == MethodAuto && stiff_band)));
    return erk.get();
  }
};

Engagement::Engagement() : impl_(std::make_unique<Impl>()) {}
Engagement::~Engagement() = default;

RunStatus Engagement::run(const ModelData& model, const State& y0, const RunOptions& opt,
                          const double* t_out, int n_out, double* out) {
  RunStatus st;
  Impl& I = *impl_;
  I.last_message.clear();
  int row = 0;
  Stepper* active = nullptr;
  auto fail = [&](int flag, double t, const std::string& why = std::string()) {
    st.flag = flag;
    st.flag_name = (flag <= -1000 || !active) ? flag_name(flag) : active->flag_name(flag);
    st.message = !why.empty() ? why
                 : flag == kTooManyEvents
                     ? "more switching events than solver.max_events (" + std::to_string(opt.max_events) +
                           "): the modes chatter, or the limit is too low for this run"
                 : I.last_message.empty() && active ? active->failure_message(flag) : I.last_message;
    st.t_reached = t;
    st.rows_filled = row;
    return st;
  };
  if (n_out < 1) return fail(kBadInput, 0.0);
  for (int k = 1; k < n_out; ++k)
    if (!(t_out[k] > t_out[k - 1])) return fail(kBadInput, t_out[0]);

  I.ud.model = &model;
  const bool stiff_band = band_is_stiff(model);
  double t = t_out[0];
  const double t_final = t_out[n_out - 1];
  State y = y0;
  double q[2] = {0.0, 0.0};
  bool non_finite = false;  // in a row written (finite_rows.hpp)
  // fn_now: the clamp load at t_now, that of the rows at t_now (a row is written where the
  // integrator stopped at its time).
  auto write_rows_until = [&](double t_now, double fn_now, const Mode& mode) {
    while (row < n_out && t_out[row] <= t_now) {
      double* r = out + static_cast<long>(row) * kColumns;
      double fn = fn_now, dfn;
      if (t_out[row] != t_now) clamp_load(model, t_out[row], fn, dfn);
      observe(model, mode, t_out[row], fn, y.data(), q, r);
      non_finite |= has_non_finite(r, kColumns);
      ++row;
    }
  };
  auto finished = [&](double t_now) {
    st.t_reached = t_now;
    st.rows_filled = row;
    flag_non_finite(st, non_finite, t_out[row - 1]);
    return st;
  };

  // Phase 1, before cushion contact (F_n = 0): exact when the driven chain is at rest
  // relative to itself, which is the paper's case (MODEL.md 5).
  if (t < model.contact_time && quiescent(model, y)) {
    const double t_end = std::min(model.contact_time, t_final);
    const Mode mode = mode_at(model, t, y.data());
    const double th0 = y[7], th1 = y[8], t0 = t;
    const int first = row;
    while (row < n_out && t_out[row] <= t_end) {
      y[7] = th0 + y[0] * (t_out[row] - t0);
      y[8] = th1 + y[1] * (t_out[row] - t0);
      double* r = out + static_cast<long>(row) * kColumns;
      if (row == first) {
        double fn, dfn;
        clamp_load(model, t_out[row], fn, dfn);
        observe(model, mode, t_out[row], fn, y.data(), q, r);
        non_finite |= has_non_finite(r, kColumns);
      } else {  // loads and torques are those of the first row: only the angles move
        std::copy_n(out + static_cast<long>(first) * kColumns, kColumns, r);
        observe_state(t_out[row], y.data(), r);
        non_finite |= has_non_finite(r, kStateColumns);  // the rest is the first row's, checked
      }
      ++row;
    }
    y[7] = th0 + y[0] * (t_end - t0);
    y[8] = th1 + y[1] * (t_end - t0);
    t = t_end;
  }
  if (row == n_out) return finished(t);

  // Phase 2: integrate from t, restarting at every switch (with the stepper for the mode).
  I.ud.mode = mode_at(model, t, y.data());
  const int n_roots = root_count(model);
  for (Stepper* s : {static_cast<Stepper*>(I.bdf.get()), static_cast<Stepper*>(I.erk.get()),
                     static_cast<Stepper*>(I.exact.get()), static_cast<Stepper*>(I.forced.get())}) {
    const int flag = s->configure(opt, n_roots);
    if (flag != 0) { active = s; return fail(flag, t); }
  }
  active = I.stepper_for(model, I.ud.mode, t, opt.method, stiff_band);
  root_shifts(model, I.ud.mode, y.data(), I.ud.shift.data());
  int flag = active->restart(t, y.data(), q);
  if (flag != 0) return fail(flag, t);

  // Times where the clamp load changes its law: cushion contact and end of release.
  std::array<double, 2> stops = {model.contact_time, model.release_time};
  std::array<int, 2> stop_kind = {EventContact, EventReleaseEnd};
  int next_stop = 0;
  while (next_stop < 2 && stops[next_stop] <= t) ++next_stop;
  if (model.contact_time == t) st.events.push_back({t, EventContact, 0});

  SolverStats& stats = st.stats;
  long roots_found = 0;
  while (true) {
    // The mode must agree with the state wherever the solution is reported: a switch the
    // integrator did not see would otherwise go on with the wrong law, and be reported ok.
    double fn, dfn;
    clamp_load(model, t, fn, dfn);  // once for the check and the rows at t
    const int disagrees = mode_disagreement(model, I.ud.mode, I.ud.shift.data(), fn, y.data());
    if (disagrees >= 0) {
      active->collect(stats);
      return fail(kModeMismatch, t, mode_mismatch_message(model, I.ud.mode, t, y.data(), disagrees));
    }
    write_rows_until(t, fn, I.ud.mode);
    if (row == n_out) break;

    const double t_stop = next_stop < 2 ? std::min(stops[next_stop], t_final) : t_final;
    double t_ret = t;
    flag = active->advance(t_out[row], t_stop, opt.max_steps - stats.steps, t_ret);
    if (flag < 0) {
      active->collect(stats);
      active->read(y.data(), q);  // the rows written so far hold the solution up to here
      return fail(flag, t_ret);
    }
    t = t_ret;
    active->read(y.data(), q);
    if (flag == CV_SUCCESS) continue;
    bool switched = false;
    if (flag == CV_TSTOP_RETURN) {
      if (next_stop < 2 && t >= stops[next_stop]) {
        st.events.push_back({t, stop_kind[next_stop], 0});
        ++next_stop;
        switched = true;
      }
    } else if (flag == CV_ROOT_RETURN) {
      active->root_info(I.root_info.data());
      Mode& mode = I.ud.mode;
      for (int i = 0; i < n_roots; ++i) {
        const int dir = I.root_info[i];
        if (dir == 0) continue;
        if (model.exact_stick_slip && (i == 0 || i == 1)) {
          // i = 0: the slip reached zero; i = 1: the holding torque reached the capacity.
          const int region = i == 0 ? stick_or_slip(model, mode, t, y.data())
                                    : (stuck_share(model) * shaft_torques(model, mode, y.data()).torque[0] > 0.0
                                           ? SlipPositive : SlipNegative);
          if (region == mode.friction) continue;
          if (region == Stuck || mode.friction == Stuck) {
            // Lock exactly: flywheel and disc take their common, momentum-conserving speed.
            // At break-away too: the stuck phase carries both speeds, which rounding can part
            // by 1e-13 rad/s, and the slip must start from zero to start on its own side.
            const double J0 = model.inertia[0], J1 = model.inertia[1];
            y[0] = y[1] = (J0 * y[0] + J1 * y[1]) / (J0 + J1);
          }
          mode.friction = region;
          st.events.push_back({t, region == Stuck ? EventLockUp : EventSlip, region});
        } else if (i == 0 || i == 1) {
          const bool into_band = (i == 0) == (dir < 0);
          const int region = into_band ? Band : (i == 0 ? SlipPositive : SlipNegative);
          if (region == mode.friction) continue;
          mode.friction = region;
          st.events.push_back({t, into_band ? EventLockUp : EventSlip, region});
        } else if (i == kRootFriction) {
          active->collect(stats);
          return fail(kNegativeFriction, t, negative_friction_message(model, y.data()));
        } else if (i == 2) {
          if ((dir > 0) == mode.capped) continue;
          mode.capped = dir > 0;
          st.events.push_back({t, mode.capped ? EventCapOn : EventCapOff, 0});
        } else {
          const int stage = (i - kFixedRoots) + (dir > 0 ? 1 : 0);
          if (stage == mode.damper) continue;
          mode.damper = stage;
          st.events.push_back({t, EventDamperStage, stage});
        }
        switched = true;
      }
      // Every root counts, those that change no mode too (a graze at a surface): each restarts
      // the integrator, and a run that kept finding one without stepping on would never end.
      ++roots_found;
      if (static_cast<long>(st.events.size()) > opt.max_events || roots_found > 2 * opt.max_events) {
        active->collect(stats);
        return fail(kTooManyEvents, t);
      }
    }
    if (switched || flag == CV_ROOT_RETURN) {
      active->collect(stats);
      ++stats.restarts;
      active = I.stepper_for(model, I.ud.mode, t, opt.method, stiff_band);
      root_shifts(model, I.ud.mode, y.data(), I.ud.shift.data());
      flag = active->restart(t, y.data(), q);
      if (flag != 0) return fail(flag, t);
    }
  }
  active->collect(stats);
  return finished(t);
}

}  // namespace clutchjudder
