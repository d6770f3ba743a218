"""Modal analysis of the torsional driveline, linearised at one damper stage.

The 7-DOF model of MODEL.md 1-2 is a free-free chain of inertias joined by torsional
springs (MODEL.md 6: T_ij = k_ij (theta_i - theta_j) + c_ij (omega_i - omega_j)). Its
natural frequencies depend on what the friction interface does:

- ``"slipping"``: the friction torque depends on the slip speed, not on a twist, so it adds
  no stiffness between flywheel and disc. The driven chain disc-hub-gearbox-differential-
  wheels-vehicle (6 bodies) vibrates on its own. The flywheel is then a separate free body;
  it is **left out** of the result (its own rigid-body mode, 0 Hz with only the flywheel
  moving, is not reported). This is the state in which the paper's 7 Hz judder appears
  (MODEL.md 2.1, Sec. 6).
- ``"locked"``: flywheel and disc turn together, one body of inertia J0 + J1 named
  ``"flywheel+disc"``, followed by the rest of the chain (6 bodies).

The damper spring is piecewise linear (Eq. 5); the analysis uses one named stage's
stiffness ("drive-1", "drive-2", "coast-1", "coast-2"). MODEL.md 2.1's reference values
(6.96 / 2.57 Hz for "paper-7hz", 3.34 / 1.26 Hz for "as-printed") use "drive-2".

Units: frequencies in Hz, angular quantities referred to the gearbox input shaft (MODEL.md 1),
mode shapes mass-normalised (phi^T M phi = 1) in rad / sqrt(kg m^2).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from .errors import ParameterError
from .topology import BODIES

if TYPE_CHECKING:
    from .parameters import ClutchParameters

STATES = ("slipping", "locked")
DAMPER_STAGES = ("drive-1", "drive-2", "coast-1", "coast-2")

# Relative size below which an imaginary part counts as zero when sorting the state-space
# roots into oscillatory and non-oscillatory ones (round-off of numpy.linalg.eig).
_IMAG_TOL = 1e-9


def _frozen(a: np.ndarray) -> np.ndarray:
    # Read-only arrays, so that the frozen result cannot be altered through them.
    a = np.array(a)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class DampedModes:
    """Roots of the damped problem (M s^2 + C s + K) x = 0, from the state-space form.

    ``eigenvalues``: all 2n roots s [1/s], sorted by |s|. The oscillatory modes (complex
    pairs, one per pair listed, sorted by |s|) have ``natural_frequencies_hz`` = |s| / 2 pi,
    ``damped_frequencies_hz`` = Im(s) / 2 pi and ``damping_ratios`` = -Re(s) / |s| [-].
    ``overdamped_roots``: the real, non-zero roots (modes damped beyond critical).
    The rigid-body roots (s = 0) are in ``eigenvalues`` only.
    """

    eigenvalues: np.ndarray
    natural_frequencies_hz: np.ndarray
    damped_frequencies_hz: np.ndarray
    damping_ratios: np.ndarray
    overdamped_roots: np.ndarray


@dataclass(frozen=True, eq=False)
class ModalResult:
    """Undamped natural frequencies and mode shapes of the torsional driveline.

    - ``frequencies_hz``: all n natural frequencies, ascending [Hz]. The first
      ``rigid_body_modes`` (1 for the free-free chain) are the rigid-body rotation, reported
      as exactly 0 Hz (the solver's residual there is round-off).
    - ``mode_shapes``: array (n modes, n bodies); row i is mode i, mass-normalised
      (``mode_shapes @ M @ mode_shapes.T`` = identity) [rad / sqrt(kg m^2)], sign chosen so
      the largest amplitude is positive. ``bodies`` names the columns; ``shape(i)`` gives a
      dict.
    - ``mass_matrix``, ``stiffness_matrix``, ``damping_matrix``: M [kg m^2], K [N m/rad],
      C [N m s/rad] of the chain, in ``bodies`` order.
    - ``state``, ``damper_stage``, ``stiffness_reading``: what was analysed (MODEL.md 2.1:
      the reading is always reported).
    - ``damped``: the :class:`DampedModes` when asked for (``damped=True``), else None.
    """

    state: str
    damper_stage: str | None
    stiffness_reading: str
    bodies: tuple[str, ...]
    frequencies_hz: np.ndarray
    mode_shapes: np.ndarray
    rigid_body_modes: int
    mass_matrix: np.ndarray
    stiffness_matrix: np.ndarray
    damping_matrix: np.ndarray
    damped: DampedModes | None = None

    @property
    def angular_frequencies(self) -> np.ndarray:
        """Natural angular frequencies [rad/s]."""
        return 2.0 * np.pi * self.frequencies_hz

    @property
    def flexible_frequencies_hz(self) -> np.ndarray:
        """The natural frequencies without the rigid-body mode(s) [Hz]."""
        return self.frequencies_hz[self.rigid_body_modes:]

    @property
    def first_flexible_hz(self) -> float:
        """The lowest non-rigid natural frequency [Hz] (the judder mode when slipping)."""
        return float(self.frequencies_hz[self.rigid_body_modes])

    def shape(self, mode: int) -> dict[str, float]:
        """Mode shape ``mode`` (0 = rigid body) as body name -> amplitude [rad / sqrt(kg m^2)]."""
        return {b: float(a) for b, a in zip(self.bodies, self.mode_shapes[mode], strict=True)}


def chain_matrices(
    inertias: Sequence[float] | np.ndarray, stiffnesses: Sequence[float],
    damping: Sequence[float] | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(M, K, C) of a free-free chain: n inertias [kg m^2] joined by n-1 springs [N m/rad]
    and dampers [N m s/rad] between neighbours (MODEL.md 6)."""
    J = np.asarray(inertias, dtype=float)
    k = np.asarray(stiffnesses, dtype=float)
    c = np.zeros_like(k) if damping is None else np.asarray(damping, dtype=float)
    if J.ndim != 1 or J.size < 2:
        raise ParameterError("inertias", inertias, "must be >= 2 numbers")
    for name, arr in (("stiffnesses", k), ("damping", c)):
        if arr.shape != (J.size - 1,):
            raise ParameterError(name, arr.tolist(), f"must be {J.size - 1} numbers "
                                 f"(one per neighbour pair of {J.size} inertias)")
    for name, arr, allowed in (("inertias", J, "positive"), ("stiffnesses", k, "positive"),
                               ("damping", c, "nonnegative")):
        for i, v in enumerate(arr):
            ok = np.isfinite(v) and (v > 0 if allowed == "positive" else v >= 0)
            if not ok:
                raise ParameterError(f"{name}[{i}]", float(v), f"must be finite and {allowed}")

    def assemble(e: np.ndarray) -> np.ndarray:
        # Each element between bodies i and i+1 adds [[e, -e], [-e, e]].
        A = np.zeros((J.size, J.size))
        idx = np.arange(e.size)
        A[idx, idx] += e
        A[idx + 1, idx + 1] += e
        A[idx, idx + 1] -= e
        A[idx + 1, idx] -= e
        return A

    return np.diag(J), assemble(k), assemble(c)


def chain_modes(
    inertias: Sequence[float] | np.ndarray,
    stiffnesses: Sequence[float],
    damping: Sequence[float] | None = None,
    bodies: Sequence[str] | None = None,
    damped: bool = False,
    *,
    state: str = "custom",
    damper_stage: str | None = None,
    stiffness_reading: str = "custom",
) -> ModalResult:
    """Modes of any free-free torsional chain (see :func:`chain_matrices` for the units).

    :func:`modes` builds the driveline's chain and calls this; it is public so that other
    chains (or hand-checked small cases) can be analysed the same way.
    """
    M, K, C = chain_matrices(inertias, stiffnesses, damping)
    n = M.shape[0]
    names = tuple(f"body{i}" for i in range(n)) if bodies is None else tuple(bodies)
    if len(names) != n:
        raise ParameterError("bodies", list(names), f"must name the {n} inertias")

    # K x = w^2 M x, K symmetric positive semi-definite, M diagonal positive: eigh returns
    # ascending w^2 and M-orthonormal vectors (phi^T M phi = I).
    import scipy.linalg  # here: scipy.linalg is slow to import

    w2, phi = scipy.linalg.eigh(K, M)
    # A connected free-free chain has exactly one rigid-body mode (all springs positive);
    # its w^2 is zero up to round-off (possibly slightly negative), so report 0 exactly.
    rigid = 1
    w2 = np.clip(w2, 0.0, None)
    w2[:rigid] = 0.0
    freqs = np.sqrt(w2) / (2.0 * np.pi)
    shapes = phi.T.copy()
    for row in shapes:  # deterministic sign: largest amplitude positive
        if row[np.argmax(np.abs(row))] < 0:
            row *= -1.0

    return ModalResult(
        state=state, damper_stage=damper_stage, stiffness_reading=stiffness_reading,
        bodies=names, frequencies_hz=_frozen(freqs), mode_shapes=_frozen(shapes),
        rigid_body_modes=rigid, mass_matrix=_frozen(M), stiffness_matrix=_frozen(K),
        damping_matrix=_frozen(C), damped=_damped_modes(M, K, C, rigid) if damped else None,
    )


def _damped_modes(M: np.ndarray, K: np.ndarray, C: np.ndarray, rigid: int) -> DampedModes:
    # First-order form y = [x, x'], y' = A y with A = [[0, I], [-M^-1 K, -M^-1 C]]. M is
    # diagonal, so M^-1 is exact. Damping is in general non-proportional, hence the
    # state-space route rather than modal damping.
    n = M.shape[0]
    Minv = np.diag(1.0 / np.diag(M))
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-Minv @ K, -Minv @ C]])
    s = np.linalg.eigvals(A)
    s = s[np.argsort(np.abs(s), kind="stable")]
    # The rigid-body mode gives a double root at 0 (K u = C u = 0 for u uniform); drop the
    # 2 x rigid smallest roots before classifying the rest.
    rest = s[2 * rigid:]
    scale = np.abs(rest).max() if rest.size else 1.0
    osc = rest[rest.imag > _IMAG_TOL * scale]
    real = rest[np.abs(rest.imag) <= _IMAG_TOL * scale].real
    mag = np.abs(osc)
    return DampedModes(
        eigenvalues=_frozen(s),
        natural_frequencies_hz=_frozen(mag / (2.0 * np.pi)),
        damped_frequencies_hz=_frozen(osc.imag / (2.0 * np.pi)),
        damping_ratios=_frozen(-osc.real / mag),
        overdamped_roots=_frozen(np.sort(real)),
    )


def modes(
    params: ClutchParameters,
    state: str = "slipping",
    damper_stage: str = "drive-2",
    damped: bool = False,
) -> ModalResult:
    """Natural frequencies and mode shapes of the driveline of ``params`` (MODEL.md 1, 2, 2.1).

    ``state``: "slipping" (disc free of the flywheel; the flywheel is left out, see the module
    docstring) or "locked" (flywheel and disc one body). ``damper_stage``: the damper stage
    whose stiffness is used, "drive-1", "drive-2" (default, MODEL.md 2.1), "coast-1" or
    "coast-2". ``damped``: also solve the damped problem with the viscous damping of the
    damper and shafts (``damper.damping``, ``compliances.*.damping``; 0 in the paper) and
    return its roots in ``result.damped``. Raises ParameterError on an unknown state or stage.
    """
    if state not in STATES:
        raise ParameterError("state", state, f"must be one of {STATES}")
    if damper_stage not in DAMPER_STAGES:
        raise ParameterError("damper_stage", damper_stage, f"must be one of {DAMPER_STAGES}")

    J = params.inertias.as_array()
    c = params.compliances
    shafts = (c.input_shaft, c.propeller_shaft, c.half_shafts, c.tyres)
    # Chain from the disc on: damper (disc-hub), then the four shafts (MODEL.md 2).
    k = [params.damper.stage_stiffness(damper_stage), *(s.stiffness for s in shafts)]
    cv = [params.damper.damping, *(s.damping for s in shafts)]
    if state == "slipping":
        inertias = J[1:]
        bodies = BODIES[1:]
    else:
        # Locked: the friction interface is rigid, so J0 and J1 move as one body.
        inertias = np.concatenate([[J[0] + J[1]], J[2:]])
        bodies = (f"{BODIES[0]}+{BODIES[1]}", *BODIES[2:])
    return chain_modes(inertias, k, cv, bodies, damped, state=state, damper_stage=damper_stage,
                       stiffness_reading=params.stiffness_reading)
