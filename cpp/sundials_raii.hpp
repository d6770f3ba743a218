// RAII owners of SUNDIALS objects and the small helpers both engagement drivers share
// (engagement.cpp for the paper's chain, driveline_engagement.cpp for any driveline).
#pragma once

#include <cvodes/cvodes.h>
#include <nvector/nvector_serial.h>
#include <sundials/sundials_context.h>
#include <sunlinsol/sunlinsol_dense.h>
#include <sunmatrix/sunmatrix_dense.h>

#include <cstdlib>
#include <memory>
#include <string>
#include <type_traits>

#include "runge_kutta.hpp"  // RkFlag

namespace clutchjudder {

struct ContextDeleter { void operator()(SUNContext c) const { SUNContext_Free(&c); } };
struct VectorDeleter { void operator()(N_Vector v) const { N_VDestroy(v); } };
struct MatrixDeleter { void operator()(SUNMatrix A) const { SUNMatDestroy(A); } };
struct SolverDeleter { void operator()(SUNLinearSolver s) const { SUNLinSolFree(s); } };
struct CvodeDeleter { void operator()(void* mem) const { CVodeFree(&mem); } };

using ContextPtr = std::unique_ptr<std::remove_pointer_t<SUNContext>, ContextDeleter>;
using VectorPtr = std::unique_ptr<std::remove_pointer_t<N_Vector>, VectorDeleter>;
using MatrixPtr = std::unique_ptr<std::remove_pointer_t<SUNMatrix>, MatrixDeleter>;
using SolverPtr = std::unique_ptr<std::remove_pointer_t<SUNLinearSolver>, SolverDeleter>;
using CvodePtr = std::unique_ptr<void, CvodeDeleter>;

// SUNDIALS returns its flag names as malloc'd strings for the caller to free.
inline std::string take_name(char* name) {
  std::string s = name ? name : "UNKNOWN";
  std::free(name);
  return s;
}

// Keeps the solvers' last message (for the failure's text) instead of printing it.
inline void error_handler(int, const char* func, const char*, const char* msg, SUNErrCode, void* data,
                          SUNContext) {
  auto* last = static_cast<std::string*>(data);
  *last = std::string(func ? func : "") + ": " + (msg ? msg : "");
}

// Our integrators' returns as the drivers read them (CVODE's; failures keep ARKODE's numbers).
inline int driver_flag(int rk_flag) {
  switch (rk_flag) {
    case RkSuccess: return CV_SUCCESS;
    case RkStopReached: return CV_TSTOP_RETURN;
    case RkRootFound: return CV_ROOT_RETURN;
    default: return rk_flag;
  }
}

}  // namespace clutchjudder
