// What our Runge-Kutta and exponential integrators report to an engagement driver (both
// drivers: engagement.cpp and driveline_engagement.cpp): their counters added to the run's
// SolverStats, and the text of their failures.
#pragma once

#include <string>

#include "engagement.hpp"   // SolverStats
#include "runge_kutta.hpp"  // RkCounters, RkFlag

namespace clutchjudder {

// Runge-Kutta steps (explicit or IMEX) since the restart.
inline void add_runge_kutta_counters(const RkCounters& c, SolverStats& s) {
  s.steps += c.steps;
  s.explicit_steps += c.steps;
  s.rhs_evals += c.rhs_evals;
  s.err_test_fails += c.error_test_fails;
  s.root_evals += c.root_evals;
  if (c.last_step > 0) s.last_step = c.last_step;
}

// Exponential steps since the restart, and the matrix exponentials they took.
inline void add_exponential_counters(const RkCounters& c, long exponentials, SolverStats& s) {
  s.steps += c.steps;
  s.exponential_steps += c.steps;
  s.err_test_fails += c.error_test_fails;
  s.root_evals += c.root_evals;
  s.jac_evals += 1;  // the linear part, once per phase
  s.exponentials += exponentials;
  if (c.last_step > 0) s.last_step = c.last_step;
}

inline std::string runge_kutta_failure(int flag) {
  switch (flag) {
    case RkTooMuchWork: return "Runge-Kutta: the step budget (solver.max_steps) ran out";
    case RkErrorFailure: return "Runge-Kutta: repeated error test failures or a step too small for the time";
    case RkRepeatedRhsError: return "Runge-Kutta: the right-hand side kept giving non-finite values";
    default: return "";
  }
}

inline std::string exponential_failure(int flag) {
  switch (flag) {
    case RkTooMuchWork: return "exponential integrator: the step budget (solver.max_steps) ran out";
    case RkErrorFailure:
      return "exponential integrator: the matrix exponential is not finite, or the friction "
             "collocation failed down to a step too small for the time";
    case RkRepeatedRhsError: return "exponential integrator: the linear part is not finite";
    default: return "";
  }
}

}  // namespace clutchjudder
