// The static SUNDIALS libraries shipped in the `sundials4py` wheel were built for
// that package's Python binding.  Their destructors call these hooks to free the
// Python-side function tables the binding attaches to each object.  We never
// attach such tables, so the hooks have nothing to free: no-ops satisfy the link.
// (The last two come with ARKODE, whose explicit Runge-Kutta stepper the core uses.)
extern "C" {
void SUNContextFunctionTable_Destroy(void*) {}
void SUNLinearSolverFunctionTable_Destroy(void*) {}
void SUNLoggerFunctionTable_Destroy(void*) {}
void SUNNonlinearSolverFunctionTable_Destroy(void*) {}
void SUNDomEigEstimatorFunctionTable_Destroy(void*) {}
void SUNStepperFunctionTable_Destroy(void*) {}
void cvode_user_supplied_fn_table_destroy(void*) {}
void arkode_user_supplied_fn_table_destroy(void*) {}
void mristepinnerstepper_user_supplied_fn_table_destroy(void*) {}
}
