// One clutch engagement, integrated by the exponential integrator (exponential_phase.hpp: the
// linear part exact, the friction torque collocated while slipping under the load), by our
// fixed-size Runge-Kutta methods (explicit Verner 8(7); IMEX ARK5(4) in a stiff Karnopp band)
// or by CVODES BDF with the analytic Jacobian, with the model's switching surfaces located as
// roots and the integrator restarted at each one, so no step straddles a kink (MODEL.md 6).
//
// An Engagement owns its SUNDIALS objects (RAII) and can be run again and again
// with other parameters: one instance per thread, reused between samples.
#pragma once

#include <array>
#include <memory>
#include <string>
#include <vector>

#include "model.hpp"

namespace clutchjudder {

// Columns of one output row, in order.
enum Column : int {
  ColTime = 0,
  ColSpeed0 = 1,            // w0..w6 [rad/s]
  ColAngle0 = 8,            // theta0..theta6 [rad]
  ColTwist0 = 15,           // damper, input shaft, propshaft, half-shafts, tyres [rad]
  ColClampLoad = 20,        // F_n [N]
  ColFrictionTorque = 21,   // M_f on the disc [N m]
  ColMu = 22,               // coefficient of friction in use
  ColFrictionRegion = 23,   // -1 slip negative, 0 Karnopp band, +1 slip positive
  ColCapped = 24,           // 1 while M_f is capped by M_e
  ColDamperStage = 25,      // damper stage index
  ColTorque0 = 26,          // T12..T56 [N m]
  ColClutchEnergy = 31,     // integral of M_f (w0 - w1) dt [J]
  ColDampingEnergy = 32,    // integral of sum c (dw)^2 dt [J]
  kColumns = 33
};

const std::array<const char*, kColumns>& column_names();

// Version string of the SUNDIALS the core was built with.
const char* sundials_version();

enum EventKind : int {
  EventLockUp = 0,       // entered the Karnopp band (|w| < w0)
  EventSlip = 1,         // left the band; value = new friction region
  EventCapOn = 2,        // friction torque reached M_e
  EventCapOff = 3,
  EventDamperStage = 4,  // value = new damper stage
  EventContact = 5,      // cushion contact: clamp load starts
  EventReleaseEnd = 6,   // pedal fully released: clamp load constant
};

struct Event {
  double t;
  int kind;
  int value;
};

struct SolverStats {
  long steps = 0, rhs_evals = 0, jac_evals = 0, lin_setups = 0, err_test_fails = 0;
  long nonlin_iters = 0, nonlin_conv_fails = 0, root_evals = 0, restarts = 0;
  long explicit_steps = 0;  // of steps, those taken by the explicit Runge-Kutta method
  long exponential_steps = 0;  // of steps, the exponential integrator's (exponential_phase.hpp):
                               // linear phases exact, slip with the friction collocated
  long exponentials = 0;       // matrix exponentials computed for them
  double last_step = 0.0;
};

// How the phases between switches are integrated.
enum Method : int {
  MethodBdf = 0,   // CVODES BDF everywhere
  MethodErk = 1,   // explicit Verner 8(7) everywhere (runge_kutta.hpp)
  MethodAuto = 2,  // exponential (linear phases exact; slip: friction collocated), IMEX in a stiff band
  MethodImex = 3,  // Verner, but IMEX ARK5(4) in every Karnopp band
};

struct RunOptions {
  double rtol = 1e-6;
  double atol = 1e-8;
  long max_steps = 1000000;   // over the whole run
  long max_events = 100000;   // guards against chattering between modes
  double max_step = 0.0;      // 0: no limit [s]
  int max_order = 5;          // BDF order limit, 1..5
  bool stability_limit_detection = false;  // CVODE's STALD, for lightly damped modes
  int method = MethodAuto;
};

// Failure codes of our own, beside CVODE's negative flags.
constexpr int kTooManyEvents = -1001;
constexpr int kBadInput = -1002;
constexpr int kNegativeFriction = -1003;  // the lining's mu(v) reached 0 at a slip speed reached
constexpr int kModeMismatch = -1004;      // the state left its mode with no switch seen

// How a run ended, for either driver (its own kind of event: Event here, dl::Event for any
// driveline).
template <class EventType>
struct RunStatusOf {
  int flag = 0;             // 0 on success, else a CVODE flag (< 0) or one of ours
  std::string flag_name = "SUCCESS";
  std::string message;      // CVODE's own error text where it gave one
  double t_reached = 0.0;
  int rows_filled = 0;
  SolverStats stats;
  std::vector<EventType> events;
};
using RunStatus = RunStatusOf<Event>;

class Engagement {
 public:
  Engagement();
  ~Engagement();
  Engagement(const Engagement&) = delete;
  Engagement& operator=(const Engagement&) = delete;

  // Integrate from t_out[0] with state y0 (layout of model.hpp) and write one row of
  // kColumns per output time into out (row-major, n_out x kColumns).
  RunStatus run(const ModelData& model, const State& y0, const RunOptions& options,
                const double* t_out, int n_out, double* out);

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// Is the driven chain at rest relative to itself with every spring unloaded (the paper's
// start)? Then, until cushion contact, only the free-running flywheel moves, and run() writes
// the rows before contact from the solution in closed form.
bool quiescent(const ModelData& m, const State& y);

// Convert the absolute-angle state [w0..w6, th0..th6] to the integrated layout.
State state_from_absolute(const double* speeds, const double* angles);

}  // namespace clutchjudder
