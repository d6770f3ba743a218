// CVODES BDF with a dense direct solver and the analytic Jacobian, over n states and nq
// quadratures (the dissipated energies), for both engagement drivers: engagement.cpp (the
// paper's chain) and driveline_engagement.cpp (any driveline). The callbacks read the model
// and its mode from `user`; the driver restarts the integrator at every switch.
#pragma once

#include <algorithm>
#include <stdexcept>

#include "engagement.hpp"  // RunOptions, SolverStats
#include "sundials_raii.hpp"

namespace clutchjudder {

class CvodesBdf {
 public:
  CvodesBdf(SUNContext c, int n, int nq, CVRhsFn rhs, CVLsJacFn jac, CVQuadRhsFn quad, CVRootFn roots,
            void* user)
      : n_(n), nq_(nq), roots_(roots) {
    y_.reset(N_VNew_Serial(n, c));
    q_.reset(N_VNew_Serial(nq, c));
    A_.reset(SUNDenseMatrix(n, n, c));
    LS_.reset(SUNLinSol_Dense(y_.get(), A_.get(), c));
    mem_.reset(CVodeCreate(CV_BDF, c));
    if (!y_ || !q_ || !A_ || !LS_ || !mem_) throw std::runtime_error("SUNDIALS allocation failed");
    N_VConst(0.0, y_.get());
    N_VConst(0.0, q_.get());
    void* m = mem_.get();
    int flag = CVodeInit(m, rhs, 0.0, y_.get());
    if (flag == 0) flag = CVodeQuadInit(m, quad, q_.get());
    if (flag == 0) flag = CVodeSetLinearSolver(m, LS_.get(), A_.get());
    if (flag == 0) flag = CVodeSetJacFn(m, jac);
    if (flag == 0) flag = CVodeSetUserData(m, user);
    if (flag == 0) flag = CVodeSetNoInactiveRootWarn(m);
    if (flag != 0) throw std::runtime_error("CVODE set-up failed: " + take_name(CVodeGetReturnFlagName(flag)));
  }
  int size() const { return n_; }
  int configure(const RunOptions& opt, int n_roots) {
    void* m = mem_.get();
    int flag = CVodeReInit(m, 0.0, y_.get());  // CVodeRootInit and the options need a live problem
    if (flag == 0 && n_roots != n_roots_) {
      flag = CVodeRootInit(m, n_roots, roots_);
      n_roots_ = n_roots;
    }
    if (flag == 0) flag = CVodeSStolerances(m, opt.rtol, opt.atol);
    if (flag == 0) flag = CVodeQuadSStolerances(m, opt.rtol, opt.atol);
    if (flag == 0) flag = CVodeSetQuadErrCon(m, SUNFALSE);
    if (flag == 0) flag = CVodeSetMaxStep(m, opt.max_step > 0 ? opt.max_step : 0.0);
    if (flag == 0) flag = CVodeSetMaxOrd(m, opt.max_order);
    if (flag == 0) flag = CVodeSetStabLimDet(m, opt.stability_limit_detection ? SUNTRUE : SUNFALSE);
    return flag;
  }
  int restart(double t, const double* y, const double* q) {
    std::copy(y, y + n_, N_VGetArrayPointer(y_.get()));
    std::copy(q, q + nq_, N_VGetArrayPointer(q_.get()));
    int flag = CVodeReInit(mem_.get(), t, y_.get());
    if (flag == 0) flag = CVodeQuadReInit(mem_.get(), q_.get());
    return flag;
  }
  int advance(double tout, double tstop, long budget, double& t_ret) {
    CVodeSetStopTime(mem_.get(), tstop);
    CVodeSetMaxNumSteps(mem_.get(), std::max(1L, budget));
    const int flag = CVode(mem_.get(), tout, y_.get(), &t_ret, CV_NORMAL);
    if (flag >= 0) {
      double tq = t_ret;
      CVodeGetQuad(mem_.get(), &tq, q_.get());
    }
    return flag;
  }
  void read(double* y, double* q) const {
    std::copy(N_VGetArrayPointer(y_.get()), N_VGetArrayPointer(y_.get()) + n_, y);
    std::copy(N_VGetArrayPointer(q_.get()), N_VGetArrayPointer(q_.get()) + nq_, q);
  }
  void root_info(int* info) const { CVodeGetRootInfo(mem_.get(), info); }
  void collect(SolverStats& s) const {
    void* m = mem_.get();
    long v = 0;
    CVodeGetNumSteps(m, &v); s.steps += v;
    CVodeGetNumRhsEvals(m, &v); s.rhs_evals += v;
    CVodeGetNumJacEvals(m, &v); s.jac_evals += v;
    CVodeGetNumLinSolvSetups(m, &v); s.lin_setups += v;
    CVodeGetNumErrTestFails(m, &v); s.err_test_fails += v;
    CVodeGetNumNonlinSolvIters(m, &v); s.nonlin_iters += v;
    CVodeGetNumNonlinSolvConvFails(m, &v); s.nonlin_conv_fails += v;
    CVodeGetNumGEvals(m, &v); s.root_evals += v;
    double h = 0.0;
    CVodeGetLastStep(m, &h);
    if (h > 0) s.last_step = h;
  }
  static std::string flag_name(int flag) { return take_name(CVodeGetReturnFlagName(flag)); }

 private:
  int n_, nq_;
  CVRootFn roots_;
  VectorPtr y_, q_;
  MatrixPtr A_;
  SolverPtr LS_;
  CvodePtr mem_;
  int n_roots_ = -1;
};

}  // namespace clutchjudder
