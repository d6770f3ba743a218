"""The exact stick-slip option against the Karnopp band, conservation laws and its Jacobian."""

import numpy as np
import pytest

import clutchjudder as cj
from clutchjudder import ParameterError, _core

EXACT = {"clutch.friction_model": "stick-slip"}


@pytest.fixture(scope="module")
def exact_b():
    return cj.simulate(cj.paper_parameters("B").replace(**EXACT))


def test_option_is_validated_and_karnopp_is_the_default():
    assert cj.paper_parameters().clutch.friction_model == "karnopp"
    with pytest.raises(ParameterError, match="clutch.friction_model"):
        cj.paper_parameters().replace(**{"clutch.friction_model": "coulomb"})


def test_karnopp_tends_to_exact_as_the_band_shrinks(exact_b):
    # Eqs. 6-7 with omega0 -> 0 approach exact stick-slip: errors fall about linearly in omega0.
    base = cj.paper_parameters("B")
    lock_err, speed_err = [], []
    for w0 in (0.1, 0.01, 0.001):
        r = cj.simulate(base.replace(**{"clutch.karnopp_band": w0}))
        lock_err.append(abs(r.lockup_time - exact_b.lockup_time))
        speed_err.append(np.max(np.abs(r.speed["vehicle"] - exact_b.speed["vehicle"])))
    assert lock_err[0] > 5 * lock_err[1] > 25 * lock_err[2]
    assert speed_err[0] > 5 * speed_err[1] > 25 * speed_err[2]
    assert lock_err[2] < 1e-5 and speed_err[2] < 1e-3


def test_locks_exactly_and_conserves_momentum_and_energy(exact_b):
    r = exact_b
    stuck = r.column("friction_region") == 2
    assert stuck.any() and np.all(r.t[stuck] > r.lockup_time)
    # one DOF fewer while stuck: flywheel and disc share their speed to round-off
    assert np.max(np.abs(r.slip_speed[stuck])) < 1e-9 * r.speed["flywheel"][0]
    L = r.angular_momentum()
    assert np.max(np.abs(L - L[0])) < 1e-12 * L[0]
    E = r.kinetic_energy() + r.spring_energy() + r.energy_dissipated + r.energy_damping
    assert np.max(np.abs(E - E[0])) < 2 * r.params.solver.rtol * E[0]


def test_breaks_away_when_the_holding_torque_exceeds_the_capacity():
    # A weak engine cap: after lock-up the 2.6 Hz locked mode asks for more than 80 N m.
    p = cj.paper_parameters("B").replace(**EXACT, **{"engine.torque_cap": 80.0,
                                                     "solver.t_end": 6.0})
    r = cj.simulate(p)
    kinds = [e.kind for e in r.events]
    assert r.metrics["reslips"] >= 1 and kinds.count("lock_up") >= 2
    first_slip = next(e for e in r.events if e.kind == "slip" and e.t > r.lockup_time)
    # at break-away the friction torque is at the capacity (the cap, here)
    i = np.searchsorted(r.t, first_slip.t)
    assert abs(r.friction_torque[i]) == pytest.approx(80.0, rel=1e-6)


def test_stuck_jacobian_against_finite_differences():
    p = cj.paper_parameters("B").replace(**EXACT, **{"damper.damping": 0.7})
    m = p.to_native()
    y = _core.state_from_absolute(np.r_[np.full(2, 60.0), 59.0, 58.5, 58.0, 57.9, 57.8,
                                        np.zeros(2), -0.06, -0.062, -0.4, -0.43, -0.44])
    mode = (2, True, 2)
    J = m.jacobian(4.9, y, mode)
    h = 1e-6
    fd = np.column_stack([(m.rhs(4.9, y + h * e, mode) - m.rhs(4.9, y - h * e, mode)) / (2 * h)
                          for e in np.eye(14)])
    assert np.max(np.abs(J - fd)) < 1e-6 * np.max(np.abs(J))
    dy = m.rhs(4.9, y, mode)
    assert dy[0] == pytest.approx(dy[1], rel=1e-14)  # one shared acceleration
