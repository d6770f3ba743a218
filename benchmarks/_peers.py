"""One engagement by each solver: a runner per method, all returning the same record.

A runner is ``run(params, rtol, atol) -> Solve``; the caller times it (wall clock around
the whole call, model set-up included, JIT compilation excluded by a warm-up call). Every
peer starts at the cushion contact from the exact free-rotation state, as the reference
and the native core do (before contact nothing but free rotation happens), and samples
the 1 kHz output grid of ``clutchjudder.simulate``.
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass, field

import numpy as np

import clutchjudder as cj
from clutchjudder import _core
from clutchjudder._reference import ReferenceModel
from clutchjudder.simulate import output_times

# numbalsoda's DOP853 is Fortran and reports stiffness on unit 6; unbuffered, its lines go
# where fd 1 points when written (into /dev/null inside CStdoutSilenced), not at exit.
# Read by libgfortran when it loads, so set before numbalsoda is imported.
os.environ.setdefault("GFORTRAN_UNBUFFERED_PRECONNECTED", "y")

T_END = 5.0
RATE_HZ = 1000.0


@dataclass
class Solve:
    """What one solve gives for the comparison."""

    ok: bool
    lockup_time: float          # [s], NaN if not locked / not found
    y_final: np.ndarray         # (14,) [w0..w6 rad/s, th0..th6 rad] absolute angles at t_end
    counters: dict = field(default_factory=dict)  # nfev, njev, steps ... as the peer gives
    message: str = ""


def start_state(params) -> tuple[float, np.ndarray, np.ndarray]:
    """(t_contact, y at contact, output grid from contact) shared by the peers."""
    ref = ReferenceModel(params)
    t0 = ref.contact_time
    grid = output_times(T_END, RATE_HZ)
    y0 = ref._free_state(ref.initial_state(), t0)
    t_eval = np.concatenate([[t0], grid[grid > t0]])
    return t0, y0, t_eval


def twists(y: np.ndarray) -> np.ndarray:
    """Twists of the 5 compliances (damper first) from an absolute-angle state [rad]."""
    th = y[7:14]
    return th[1:-1] - th[2:]


# ---- native ---------------------------------------------------------------------------------
def native_methods() -> tuple[str, ...]:
    """The native core's integration methods (solver.method), if it has the option."""
    try:
        from clutchjudder.parameters import SOLVER_METHODS
    except ImportError:
        return ()
    return tuple(SOLVER_METHODS)


def native_simulate_runner(method: str | None = None):
    """``clutchjudder.simulate`` with params.solver.method = ``method`` (None: as given)."""
    cache: dict = {}

    def run(params, rtol, atol) -> Solve:
        if method is None:
            return native_simulate(params, rtol, atol)
        key = id(params)
        if key not in cache:
            cache.clear()
            cache[key] = (params, params.replace(**{"solver.method": method}))
        return native_simulate(cache[key][1], rtol, atol)

    return run


def native_simulate(params, rtol, atol) -> Solve:
    r = cj.simulate(params, rtol=rtol, atol=atol)
    last = r.data.shape[0] - 1
    y = np.array([r.speed[b][last] for b in r.speed] + [r.angle[b][last] for b in r.angle])
    s = r.stats
    return Solve(True, r.lockup_time, y,
                 {"steps": s.steps, "nfev": s.rhs_evals, "njev": s.jacobian_evals,
                  "error_test_failures": s.error_test_failures,
                  "nonlinear_convergence_failures": s.nonlinear_convergence_failures,
                  "root_function_evals": s.root_function_evals, "restarts": s.restarts,
                  "events": len(r.events),
                  **({"explicit_steps": s.explicit_steps} if hasattr(s, "explicit_steps")
                     else {}),
                  **({"exponential_steps": s.exponential_steps}
                     if hasattr(s, "exponential_steps") else {})})


_COL = {name: i for i, name in enumerate(_core.COLUMNS)}
_LOCK_UP = _core.EVENT_KINDS["lock_up"]


def native_core_runner():
    """The bare ``_core.run`` call (as bench_simulate.py makes it): the native model, initial
    state and output grid are built once per parameter set, outside the timed call; the
    solver options are those ``simulate`` passes."""
    cache: dict = {}

    def run(params, rtol, atol) -> Solve:
        key = id(params)
        if key not in cache:
            cache.clear()
            s = params.solver
            extra = [int(s.max_order), bool(s.stability_limit_detection)]
            if native_methods():
                from clutchjudder.parameters import SOLVER_METHODS

                extra.append(SOLVER_METHODS[s.method])
            cache[key] = (params, params.to_native(), params.initial_state(),
                          output_times(s.t_end, s.output_rate_hz),
                          ReferenceModel(params).contact_time,
                          (int(s.max_steps), int(s.max_events), float(s.max_step), *extra))
        _, model, y0, t, t_contact, opts = cache[key]
        raw = _core.run(model, y0, t, rtol, atol, *opts)
        row = raw["output"][raw["rows"] - 1]
        names = [f"speed_{b}" for b in cj.topology.BODIES] + [f"angle_{b}" for b in
                                                              cj.topology.BODIES]
        y = np.array([row[_COL[n]] for n in names])
        ev = np.asarray(raw["events"])
        locks = [e[0] for e in ev if int(e[1]) == _LOCK_UP and e[0] >= t_contact]
        return Solve(raw["flag"] == 0, float(locks[0]) if locks else math.nan, y,
                     {"steps": raw["stats"]["steps"]})

    return run


# ---- SciPy on the NumPy reference, or on the numba right-hand side -------------------------
class NumbaReferenceModel(ReferenceModel):
    """ReferenceModel whose rhs and jacobian are the numba-compiled ones (same equations,
    same solve_ivp driver, same lock-up event)."""

    def __init__(self, params):
        super().__init__(params)
        import _numba_model as nm

        p = nm.pack(params, self.contact_time)
        self._packed = p
        self.rhs = lambda t, y: nm.rhs(t, y, p)
        self.jacobian = lambda t, y: nm.jac(t, y, p)


def scipy_runner(method: str, jacobian: bool, numba_rhs: bool):
    cls = NumbaReferenceModel if numba_rhs else ReferenceModel

    def run(params, rtol, atol) -> Solve:
        model = cls(params)
        sol = model.integrate(output_times(T_END, RATE_HZ), method=method, rtol=rtol,
                              atol=atol, use_jacobian=jacobian)
        return Solve(bool(sol.success), sol.lockup_time, sol.y[:, -1].copy(),
                     {"nfev": sol.nfev, "njev": sol.njev}, str(sol.message))

    return run


class CStdoutSilenced:
    """Send the process's C-level stdout (fd 1) to /dev/null inside the block: numbalsoda's
    DOP853 prints "the problem seems to become stiff" from C at every stiffness detection
    (after lock-up, the Karnopp stick band is stiff)."""

    _null = None

    def __enter__(self):
        import sys

        if CStdoutSilenced._null is None:
            CStdoutSilenced._null = os.open(os.devnull, os.O_WRONLY)
        sys.stdout.flush()
        self._saved = os.dup(1)
        os.dup2(CStdoutSilenced._null, 1)
        return self

    def __exit__(self, *exc):
        import ctypes

        ctypes.CDLL(None).fflush(None)  # C's buffered stdout goes to /dev/null, not later
        os.dup2(self._saved, 1)
        os.close(self._saved)
        return False


# ---- numbalsoda ----------------------------------------------------------------------------
_NUMBALSODA: dict = {}


def numbalsoda_kernels():
    """(cfunc, engage, batch), compiled once per process."""
    if not _NUMBALSODA:
        import _numba_model as nm

        f = nm.make_lsoda_cfunc()
        engage = nm.make_lsoda_engagement(f.address)
        _NUMBALSODA.update(cfunc=f, engage=engage, batch=nm.make_lsoda_batch(engage),
                           engage_dop853=nm.make_lsoda_engagement(f.address, "dop853"))
    return _NUMBALSODA


def numbalsoda_runner(solver: str = "lsoda"):
    """numbalsoda's LSODA (or its DOP853) on the numba cfunc right-hand side."""
    key = "engage" if solver == "lsoda" else "engage_" + solver

    def run(params, rtol, atol) -> Solve:
        import _numba_model as nm

        engage = numbalsoda_kernels()[key]
        t0, y0, t_eval = start_state(params)
        if solver == "lsoda":
            usol, ok, t_lock = engage(y0, t_eval, nm.pack(params, t0), rtol, atol)
        else:
            with CStdoutSilenced():
                usol, ok, t_lock = engage(y0, t_eval, nm.pack(params, t0), rtol, atol)
        return Solve(bool(ok), float(t_lock), usol[-1].copy())

    return run


# ---- scikit-sundae (CVODE from Python) ----------------------------------------------------
def sksundae_runner(numba_rhs: bool, jacobian: bool = True, method: str = "BDF"):
    def run(params, rtol, atol) -> Solve:
        from sksundae.cvode import CVODE

        t0, y0, t_eval = start_state(params)
        ref = ReferenceModel(params)
        band = ref.w0
        if numba_rhs:
            import _numba_model as nm

            p = nm.pack(params, t0)
            rhs_into, jac_into = nm.rhs_into, nm.jac_into

            def rhsfn(t, y, yp):
                rhs_into(t, y, p, yp)

            def jacfn(t, y, yp, JJ):
                jac_into(t, y, p, JJ)
        else:
            def rhsfn(t, y, yp):
                yp[:] = ref.rhs(t, y)

            def jacfn(t, y, yp, JJ):
                JJ[:, :] = ref.jacobian(t, y)

        def eventsfn(t, y, events):
            events[0] = abs(y[0] - y[1]) - band

        eventsfn.terminal = [False]
        eventsfn.direction = [-1]
        opts = dict(method=method, rtol=rtol, atol=atol, max_num_steps=10**7,
                    eventsfn=eventsfn, num_events=1)
        if jacobian:
            opts["jacfn"] = jacfn
        solver = CVODE(rhsfn, **opts)
        sol = solver.solve(t_eval, y0)
        te = np.asarray(sol.t_events if sol.t_events is not None else [], dtype=float).ravel()
        te = te[te >= t0]
        y = np.asarray(sol.y)
        ok = bool(sol.success) and y.shape[0] == t_eval.size
        return Solve(ok, float(te[0]) if te.size else math.nan, y[-1].copy(),
                     {"nfev": int(sol.nfev), "njev": int(sol.njev)}, str(sol.message))

    return run


def warm(run, params) -> float:
    """One untimed call (JIT compilation, caches); its wall time [s]."""
    tic = time.perf_counter()
    run(params, 1e-6, 1e-8)
    return time.perf_counter() - tic
