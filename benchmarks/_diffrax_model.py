"""The reference equations in JAX for diffrax (optional peer, CPU, float64).

Same equations as ``clutchjudder._reference`` (absolute-angle 14-state form, Karnopp
friction, Eq. 5 damper, PCHIP clamp load from SciPy's piecewise-cubic coefficients), every
law written with ``jnp.where`` and integrated straight through its kinks. diffrax's
implicit solvers take the Jacobian by forward-mode autodiff of this vector field.
"""

from __future__ import annotations

import math
import time

import jax

jax.config.update("jax_enable_x64", True)

import diffrax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
from scipy.interpolate import PchipInterpolator  # noqa: E402

from clutchjudder._reference import ReferenceModel  # noqa: E402

MAX_STEPS = 2_000_000


def _pchip(points):
    pts = np.asarray(points, dtype=float)
    c = PchipInterpolator(pts[:, 0], pts[:, 1])
    return jnp.asarray(c.x), jnp.asarray(c.c)


def _ppoly(x, c, u):
    i = jnp.clip(jnp.searchsorted(x, u, side="right") - 1, 0, x.shape[0] - 2)
    dx = u - x[i]
    return ((c[0, i] * dx + c[1, i]) * dx + c[2, i]) * dx + c[3, i]


def vector_field(params):
    """f(t, y, args) of one parameter set (constants closed over)."""
    lin = params.lining
    if lin.is_table:
        raise NotImplementedError("the diffrax peer implements polynomial linings only")
    cp, d, cl, eng = params.compliances, params.damper, params.clutch, params.engagement
    shafts = [cp.input_shaft, cp.propeller_shaft, cp.half_shafts, cp.tyres]
    J = jnp.asarray(params.inertias.as_array())
    K = [s.stiffness for s in shafts]
    C = [d.damping] + [s.damping for s in shafts]
    k1, tp, k2 = d.stiffness_drive_1, d.break_angle_drive, d.stiffness_drive_2
    kc1, tn, kc2 = d.stiffness_coast_1, d.break_angle_coast, d.stiffness_coast_2
    R, faces, w0 = cl.mean_radius, cl.friction_faces, cl.karnopp_band
    me, fmax, ct = params.engine.torque_cap, cl.max_clamp_load, cl.cushion_travel
    pt, trel = eng.plate_travel, eng.release_time
    mu = jnp.asarray(lin.coefficients)
    gx, gc = _pchip(cl.cushion_curve)
    hx, hc = _pchip(eng.release_profile)

    def f(t, y, args):
        tau = t / trel
        frac = jnp.where(tau >= 1.0, 1.0, _ppoly(hx, hc, jnp.clip(tau, 0.0, 1.0)))
        u = (pt * frac - (pt - ct)) / ct
        fn = jnp.where(u <= 0.0, 0.0,
                       jnp.where(u >= 1.0, fmax, fmax * _ppoly(gx, gc, jnp.clip(u, 0.0, 1.0))))
        omega = y[0] - y[1]
        cap = faces * R * jnp.polyval(mu, R * jnp.abs(omega)) * fn
        s = jnp.minimum(me, faces * R * jnp.polyval(mu, R * w0) * fn) / w0
        mf = jnp.where(jnp.abs(omega) >= w0, jnp.sign(omega) * jnp.minimum(me, cap), s * omega)
        x = y[8] - y[9]
        td = jnp.where(x >= 0.0, jnp.where(x <= tp, k1 * x, k1 * tp + k2 * (x - tp)),
                       jnp.where(x >= tn, kc1 * x, kc1 * tn + kc2 * (x - tn)))
        T0 = td + C[0] * (y[1] - y[2])
        T1 = K[0] * (y[9] - y[10]) + C[1] * (y[2] - y[3])
        T2 = K[1] * (y[10] - y[11]) + C[2] * (y[3] - y[4])
        T3 = K[2] * (y[11] - y[12]) + C[3] * (y[4] - y[5])
        T4 = K[3] * (y[12] - y[13]) + C[4] * (y[5] - y[6])
        dw = jnp.stack([-mf, mf - T0, T0 - T1, T1 - T2, T2 - T3, T3 - T4, T4]) / J
        return jnp.concatenate([dw, y[:7]])

    return f


def _hermite(t0, t1, y0, y1, f0, f1, tt):
    h = t1 - t0
    s = (tt - t0) / h
    return ((1 + 2 * s) * (1 - s) ** 2 * y0 + s * (1 - s) ** 2 * h * f0
            + s * s * (3 - 2 * s) * y1 + s * s * (s - 1) * h * f1)


class DiffraxPeer:
    """diffrax solve of one parameter set; ``solver`` is e.g. "Kvaerno5" or "Tsit5"."""

    def __init__(self, params, solver: str = "Kvaerno5"):
        self.params = params
        ref = ReferenceModel(params)
        self.band = ref.w0
        f = vector_field(params)
        self._f = jax.jit(lambda t, y: f(t, y, None))
        term = diffrax.ODETerm(f)
        sol_cls = getattr(diffrax, solver)
        if solver.startswith("Kvaerno"):
            import optimistix as optx
            # the root finder's tolerances follow the step controller's (diffrax's advice)
            make = lambda rtol, atol: sol_cls(  # noqa: E731
                root_finder=optx.Chord(rtol=rtol, atol=atol, norm=optx.rms_norm))
        else:
            make = lambda rtol, atol: sol_cls()  # noqa: E731

        def solve(y0, ts, rtol, atol):
            sol = diffrax.diffeqsolve(
                term, make(rtol, atol), t0=ts[0], t1=ts[-1], dt0=None, y0=y0,
                saveat=diffrax.SaveAt(ts=ts),
                stepsize_controller=diffrax.PIDController(rtol=rtol, atol=atol),
                max_steps=MAX_STEPS, throw=False)
            return sol.ys, sol.stats["num_steps"], sol.result == diffrax.RESULTS.successful

        self._solve = jax.jit(solve)

    def run(self, params, rtol, atol):
        """(ok, lock-up time, y_final, steps); params must be the constructor's."""
        from _peers import start_state

        t0, y0, t_eval = start_state(params)
        ys, steps, ok = self._solve(jnp.asarray(y0), jnp.asarray(t_eval), rtol, atol)
        ys = np.asarray(ys)
        ok = bool(ok)
        t_lock = math.nan
        g = np.abs(ys[:, 0] - ys[:, 1]) - self.band
        hits = np.flatnonzero((g[:-1] > 0.0) & (g[1:] <= 0.0))
        if ok and hits.size:
            k = int(hits[0])
            km = max(k - 1, 0)
            tt = np.linspace(t_eval[km], t_eval[k + 1], 129)
            u2, _, _ = self._solve(jnp.asarray(ys[km]), jnp.asarray(tt), rtol, atol)
            u2 = np.asarray(u2)
            h = np.abs(u2[:, 0] - u2[:, 1]) - self.band
            sub = np.flatnonzero((h[:-1] > 0.0) & (h[1:] <= 0.0))
            sub = sub[sub >= 1]
            if sub.size:
                j = int(sub[0])
                ta, tb, ya, yb = tt[j - 1], tt[j], u2[j - 1], u2[j]
                fa, fb = np.asarray(self._f(ta, ya)), np.asarray(self._f(tb, yb))
                a, b = tb, tt[j + 1]
                for _ in range(60):
                    m = 0.5 * (a + b)
                    s = abs(_hermite(ta, tb, ya[0], yb[0], fa[0], fb[0], m)
                            - _hermite(ta, tb, ya[1], yb[1], fa[1], fb[1], m)) - self.band
                    a, b = (m, b) if s > 0.0 else (a, m)
                t_lock = 0.5 * (a + b)
        return ok, t_lock, ys[-1].copy(), int(steps)


def compile_time(peer: DiffraxPeer, params) -> float:
    tic = time.perf_counter()
    peer.run(params, 1e-6, 1e-8)
    return time.perf_counter() - tic
