"""The reference equations (``clutchjudder._reference``) compiled by numba, for the peers.

Same model as ``ReferenceModel``: absolute-angle 14-state form y = [w0..w6, th0..th6],
Karnopp friction (Eqs. 6-7) with the polynomial lining of Eq. 8, the two-stage damper of
Eq. 5, linear shafts with viscous damping, the PCHIP cushion-spring clamp load driven by
the PCHIP release profile. The PCHIP curves are taken from SciPy (``PchipInterpolator``'s
piecewise-cubic coefficients) and evaluated here by Horner's rule. Every non-smooth law is
integrated straight through its kinks: these peers have no event-restart logic.

All parameters of one engagement are packed in one float64 vector (:func:`pack`), so one
compiled function serves every parameter set, and a numbalsoda cfunc takes it as its
``data`` pointer.
"""

from __future__ import annotations

import numba as nb
import numpy as np
from numba import njit, types
from scipy.interpolate import PchipInterpolator

N = 14
NB = 7
MAX_MU = 12        # polynomial coefficients of the lining (ascending powers)
MAX_KNOTS = 32     # knots of each PCHIP curve

# ---- layout of the packed parameter vector ------------------------------------------------
_fields = [("J", 7), ("K", 4), ("C", 5), ("D", 6), ("R", 1), ("FACES", 1), ("W0", 1),
           ("ME", 1), ("FMAX", 1), ("CT", 1), ("PT", 1), ("TREL", 1), ("TCONTACT", 1),
           ("NMU", 1), ("MU", MAX_MU),
           ("NG", 1), ("GX", MAX_KNOTS), ("GC", 4 * (MAX_KNOTS - 1)),
           ("NH", 1), ("HX", MAX_KNOTS), ("HC", 4 * (MAX_KNOTS - 1))]
_off = {}
_n = 0
for _name, _size in _fields:
    _off[_name] = _n
    _n += _size
NP = _n
I_J, I_K, I_C, I_D = _off["J"], _off["K"], _off["C"], _off["D"]
I_R, I_FACES, I_W0, I_ME, I_FMAX = _off["R"], _off["FACES"], _off["W0"], _off["ME"], _off["FMAX"]
I_CT, I_PT, I_TREL, I_TCONTACT = _off["CT"], _off["PT"], _off["TREL"], _off["TCONTACT"]
I_NMU, I_MU = _off["NMU"], _off["MU"]
I_NG, I_GX, I_GC = _off["NG"], _off["GX"], _off["GC"]
I_NH, I_HX, I_HC = _off["NH"], _off["HX"], _off["HC"]


def _pack_pchip(p: np.ndarray, i_n: int, i_x: int, i_c: int, points) -> None:
    pts = np.asarray(points, dtype=float)
    if len(pts) > MAX_KNOTS:
        raise ValueError(f"at most {MAX_KNOTS} knots per curve")
    curve = PchipInterpolator(pts[:, 0], pts[:, 1])
    n = len(pts)
    p[i_n] = n
    p[i_x:i_x + n] = curve.x
    # curve.c is (4, n-1): c[m, i] multiplies (x - x_i)^(3-m); stored interval by interval
    p[i_c:i_c + 4 * (n - 1)] = curve.c.T.ravel()


def pack(params, contact_time: float | None = None) -> np.ndarray:
    """The packed parameter vector of one ``ClutchParameters`` (polynomial linings only)."""
    from clutchjudder._reference import ReferenceModel

    lin = params.lining
    if lin.is_table:
        raise NotImplementedError("the numba peers implement polynomial linings only")
    if len(lin.coefficients) > MAX_MU:
        raise ValueError(f"at most {MAX_MU} lining coefficients")
    p = np.zeros(NP)
    c, d, cl, eng = params.compliances, params.damper, params.clutch, params.engagement
    shafts = [c.input_shaft, c.propeller_shaft, c.half_shafts, c.tyres]
    p[I_J:I_J + 7] = params.inertias.as_array()
    p[I_K:I_K + 4] = [s.stiffness for s in shafts]
    p[I_C:I_C + 5] = [d.damping] + [s.damping for s in shafts]
    p[I_D:I_D + 6] = [d.stiffness_drive_1, d.break_angle_drive, d.stiffness_drive_2,
                      d.stiffness_coast_1, d.break_angle_coast, d.stiffness_coast_2]
    p[I_R], p[I_FACES], p[I_W0] = cl.mean_radius, cl.friction_faces, cl.karnopp_band
    p[I_ME], p[I_FMAX] = params.engine.torque_cap, cl.max_clamp_load
    p[I_CT], p[I_PT], p[I_TREL] = cl.cushion_travel, eng.plate_travel, eng.release_time
    if contact_time is None:
        contact_time = ReferenceModel(params).contact_time
    p[I_TCONTACT] = contact_time
    asc = np.array(lin.coefficients[::-1], dtype=float)
    p[I_NMU] = len(asc)
    p[I_MU:I_MU + len(asc)] = asc
    _pack_pchip(p, I_NG, I_GX, I_GC, cl.cushion_curve)
    _pack_pchip(p, I_NH, I_HX, I_HC, eng.release_profile)
    return p


# ---- constitutive laws ---------------------------------------------------------------------
@njit(cache=True)
def _ppoly(p, i_n, i_x, i_c, u):
    n = int(p[i_n])
    i = 0
    while i < n - 2 and u >= p[i_x + i + 1]:
        i += 1
    dx = u - p[i_x + i]
    b = i_c + 4 * i
    return ((p[b] * dx + p[b + 1]) * dx + p[b + 2]) * dx + p[b + 3]


@njit(cache=True)
def clamp_load(t, p):
    tau = t / p[I_TREL]
    if tau >= 1.0:
        frac = 1.0
    elif tau <= 0.0:
        frac = _ppoly(p, I_NH, I_HX, I_HC, 0.0)
    else:
        frac = _ppoly(p, I_NH, I_HX, I_HC, tau)
    ct, pt = p[I_CT], p[I_PT]
    u = (pt * frac - (pt - ct)) / ct
    if u <= 0.0:
        return 0.0
    if u >= 1.0:
        return p[I_FMAX]
    return p[I_FMAX] * _ppoly(p, I_NG, I_GX, I_GC, u)


@njit(cache=True)
def _mu(p, v):
    n = int(p[I_NMU])
    s = 0.0
    for k in range(n - 1, -1, -1):
        s = s * v + p[I_MU + k]
    return s


@njit(cache=True)
def _dmu(p, v):
    n = int(p[I_NMU])
    s = 0.0
    for k in range(n - 1, 0, -1):
        s = s * v + k * p[I_MU + k]
    return s


@njit(cache=True)
def friction(omega, fn, p):
    """(M_f, dM_f/domega) at slip omega [rad/s] and clamp load fn [N]."""
    R, faces, w0, me = p[I_R], p[I_FACES], p[I_W0], p[I_ME]
    if abs(omega) >= w0:
        v = R * abs(omega)
        cap = faces * R * _mu(p, v) * fn
        sgn = 1.0 if omega > 0.0 else -1.0
        if cap >= me:
            return sgn * me, 0.0
        return sgn * cap, faces * R * _dmu(p, v) * fn * R
    s = min(me, faces * R * _mu(p, R * w0) * fn) / w0
    return s * omega, s


@njit(cache=True)
def damper(x, p):
    """(torque, stiffness) of the Eq. 5 damper spring at twist x [rad]."""
    k1, tp, k2 = p[I_D], p[I_D + 1], p[I_D + 2]
    kc1, tn, kc2 = p[I_D + 3], p[I_D + 4], p[I_D + 5]
    if x >= 0.0:
        if x <= tp:
            return k1 * x, k1
        return k1 * tp + k2 * (x - tp), k2
    if x >= tn:
        return kc1 * x, kc1
    return kc1 * tn + kc2 * (x - tn), kc2


# ---- equations of motion -------------------------------------------------------------------
@njit(cache=True)
def rhs_into(t, y, p, dy):
    fn = clamp_load(t, p)
    mf, _ = friction(y[0] - y[1], fn, p)
    td, _ = damper(y[8] - y[9], p)
    T0 = td + p[I_C] * (y[1] - y[2])
    T1 = p[I_K] * (y[9] - y[10]) + p[I_C + 1] * (y[2] - y[3])
    T2 = p[I_K + 1] * (y[10] - y[11]) + p[I_C + 2] * (y[3] - y[4])
    T3 = p[I_K + 2] * (y[11] - y[12]) + p[I_C + 3] * (y[4] - y[5])
    T4 = p[I_K + 3] * (y[12] - y[13]) + p[I_C + 4] * (y[5] - y[6])
    dy[0] = -mf / p[I_J]
    dy[1] = (mf - T0) / p[I_J + 1]
    dy[2] = (T0 - T1) / p[I_J + 2]
    dy[3] = (T1 - T2) / p[I_J + 3]
    dy[4] = (T2 - T3) / p[I_J + 4]
    dy[5] = (T3 - T4) / p[I_J + 5]
    dy[6] = T4 / p[I_J + 6]
    for i in range(NB):
        dy[NB + i] = y[i]


@njit(cache=True)
def rhs(t, y, p):
    dy = np.empty(N)
    rhs_into(t, y, p, dy)
    return dy


@njit(cache=True)
def jac_into(t, y, p, A):
    for i in range(N):
        for j in range(N):
            A[i, j] = 0.0
    fn = clamp_load(t, p)
    _, ds = friction(y[0] - y[1], fn, p)
    A[0, 0] = -ds / p[I_J]
    A[0, 1] = ds / p[I_J]
    A[1, 0] = ds / p[I_J + 1]
    A[1, 1] = -ds / p[I_J + 1]
    _, kd = damper(y[8] - y[9], p)
    for e in range(5):
        k = kd if e == 0 else p[I_K + e - 1]
        c = p[I_C + e]
        a, b = e + 1, e + 2
        ia, ib = NB + a, NB + b
        for body, sgn in ((a, -1.0), (b, 1.0)):
            jb = p[I_J + body]
            A[body, ia] += sgn * k / jb
            A[body, ib] -= sgn * k / jb
            A[body, a] += sgn * c / jb
            A[body, b] -= sgn * c / jb
    for i in range(NB):
        A[NB + i, i] = 1.0


@njit(cache=True)
def jac(t, y, p):
    A = np.empty((N, N))
    jac_into(t, y, p, A)
    return A


# ---- numbalsoda ----------------------------------------------------------------------------
def make_lsoda_cfunc():
    """The numbalsoda right-hand side: cfunc(t, u*, du*, data*), data = :func:`pack`."""
    from numbalsoda import lsoda_sig

    @nb.cfunc(lsoda_sig, cache=True)
    def f(t, u_, du_, p_):
        u = nb.carray(u_, (N,))
        du = nb.carray(du_, (N,))
        p = nb.carray(p_, (NP,))
        rhs_into(t, u, p, du)

    return f


@njit(cache=True)
def _hermite(t0, t1, y0, y1, f0, f1, tt):
    h = t1 - t0
    s = (tt - t0) / h
    h00 = (1 + 2 * s) * (1 - s) ** 2
    h10 = s * (1 - s) ** 2
    h01 = s * s * (3 - 2 * s)
    h11 = s * s * (s - 1)
    return h00 * y0 + h10 * h * f0 + h01 * y1 + h11 * h * f1


@njit(cache=True)
def slip_root(ta, tb, ya, yb, t_hi, p):
    """Lock-up time in [tb, t_hi] where |w0 - w1| falls through the band.

    [ta, tb] lies before the root, on the slipping branch: the cubic Hermite of w0 and w1
    over it (derivatives from the right-hand side) is extrapolated to the crossing and the
    crossing found by bisection. Only pre-lock-up data are used, so the kink of the friction
    law at the root itself does not enter the interpolant.
    """
    fa = rhs(ta, ya, p)
    fb = rhs(tb, yb, p)
    w0 = p[I_W0]
    a, b = tb, t_hi
    for _ in range(60):
        m = 0.5 * (a + b)
        s = (abs(_hermite(ta, tb, ya[0], yb[0], fa[0], fb[0], m)
                 - _hermite(ta, tb, ya[1], yb[1], fa[1], fb[1], m)) - w0)
        if s > 0.0:
            a = m
        else:
            b = m
    return 0.5 * (a + b)


def make_lsoda_engagement(funcptr_address, solver: str = "lsoda"):
    """njit (y0, t_eval, p, rtol, atol) -> (usol, ok, lockup_time) for a numbalsoda cfunc.

    ``solver``: numbalsoda's "lsoda" (default) or "dop853" (same signature).

    The lock-up is bracketed on the output grid and refined by one more LSODA call over the
    two output intervals ending at the crossing, in 128 parts, then by the cubic Hermite of
    the last part before it (:func:`slip_root`): numbalsoda has no root finding. The
    refinement is part of the timed work.
    """
    import numbalsoda

    lsoda = getattr(numbalsoda, solver)
    funcptr = funcptr_address
    mxstep = 1_000_000

    @njit
    def engage(y0, t_eval, p, rtol, atol):
        usol, ok = lsoda(funcptr, y0, t_eval, data=p, rtol=rtol, atol=atol, mxstep=mxstep)
        t_lock = np.nan
        w0 = p[I_W0]
        if ok:
            for k in range(t_eval.size - 1):
                if t_eval[k] < p[I_TCONTACT]:
                    continue
                g0 = abs(usol[k, 0] - usol[k, 1]) - w0
                g1 = abs(usol[k + 1, 0] - usol[k + 1, 1]) - w0
                if g0 > 0.0 and g1 <= 0.0:
                    # re-run over the two output intervals around the crossing, 128 parts
                    km = max(k - 1, 0)
                    tt = np.linspace(t_eval[km], t_eval[k + 1], 129)
                    u2, ok2 = lsoda(funcptr, usol[km].copy(), tt, data=p, rtol=rtol,
                                    atol=atol, mxstep=mxstep)
                    for j in range(1, 128):
                        h0 = abs(u2[j, 0] - u2[j, 1]) - w0
                        h1 = abs(u2[j + 1, 0] - u2[j + 1, 1]) - w0
                        if h0 > 0.0 and h1 <= 0.0:
                            t_lock = slip_root(tt[j - 1], tt[j], u2[j - 1], u2[j], tt[j + 1],
                                               p)
                            break
                    break
        return usol, ok, t_lock

    return engage


def make_lsoda_batch(engage):
    """njit(parallel) batch over samples: rows of Y0 and P; returns final states, lock-up
    times and success flags. Run with ``numba.set_num_threads(n)``."""

    @njit(parallel=True)
    def batch(Y0, t_eval, P, rtol, atol):
        m = Y0.shape[0]
        yf = np.empty((m, N))
        tl = np.empty(m)
        ok = np.zeros(m, dtype=np.bool_)
        for i in nb.prange(m):
            usol, s, t_lock = engage(Y0[i].copy(), t_eval, P[i], rtol, atol)
            yf[i] = usol[-1]
            tl[i] = t_lock
            ok[i] = s
        return yf, tl, ok

    return batch


__all__ = ["N", "NP", "pack", "rhs", "rhs_into", "jac", "jac_into", "clamp_load", "friction",
           "damper", "make_lsoda_cfunc", "make_lsoda_engagement", "make_lsoda_batch",
           "slip_root", "types"]
