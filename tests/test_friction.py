"""Friction linings: Eq. 8 polynomials, tabulated curves and the least-squares fit."""

import numpy as np
import pytest
from scipy.interpolate import PchipInterpolator

import clutchjudder as cj
from clutchjudder import FrictionMaterial, ParameterError


def test_polynomial_against_hand_values():
    a = FrictionMaterial.paper("A")
    # mu(2) = -0.0002*8 + 0.0051*4 - 0.031*2 + 0.3663 = 0.3231
    assert a.mu(2.0) == pytest.approx(0.3231, abs=1e-12)
    # dmu/dv(2) = 3*(-0.0002)*4 + 2*0.0051*2 - 0.031 = -0.0130
    assert a.dmu_dv(2.0) == pytest.approx(-0.0130, abs=1e-12)


def test_paper_slopes_are_negative_at_low_slip():
    # MODEL.md 8: with Table 4 as printed all four linings have dmu/dv < 0 at low slip.
    for name, edge in [("A", 4.0), ("B", 4.0), ("C", 4.0), ("D", 9.7)]:
        lin = FrictionMaterial.paper(name)
        assert lin.dmu_dv(0.5) < 0
        assert lin.dmu_dv(edge * 0.9) < 0
    assert FrictionMaterial.paper("A-const").dmu_dv(3.0) == 0


def test_table_is_pchip_with_linear_extension():
    v = [0.0, 1.0, 3.0, 6.0]
    mu = [0.40, 0.37, 0.36, 0.38]
    lin = FrictionMaterial.from_table(v, mu)
    ref = PchipInterpolator(v, mu)
    x = np.linspace(0, 6, 61)
    assert np.allclose(lin.mu(x), ref(x), atol=1e-15)
    slope_end = ref.derivative()(6.0)
    assert lin.mu(8.0) == pytest.approx(0.38 + 2 * slope_end)
    assert lin.dmu_dv(8.0) == pytest.approx(slope_end)


def test_native_friction_matches_python(tmp_path):
    for lin in [FrictionMaterial.paper("B"),
                FrictionMaterial.from_table([0, 1, 3, 6, 12], [0.40, 0.37, 0.36, 0.38, 0.39])]:
        m = cj.paper_parameters().replace(lining=lin).to_native()
        for v in [0.0, 0.05, 0.7, 2.9, 6.0, 9.5, 11.0, 14.0]:
            mu, dmu = m.mu(v)
            assert mu == pytest.approx(float(lin.mu(v)), rel=1e-13, abs=1e-15)
            assert dmu == pytest.approx(float(lin.dmu_dv(v)), rel=1e-12, abs=1e-14)


def test_fit_recovers_a_known_cubic():
    rng = np.random.default_rng(1)
    true = FrictionMaterial.paper("C")
    v = np.linspace(0.2, 10, 40)
    fitted = FrictionMaterial.fit(v, true.mu(v))
    assert np.allclose(fitted.coefficients, true.coefficients, atol=1e-10)
    noisy = FrictionMaterial.fit(v, true.mu(v) + rng.normal(0, 1e-3, v.size))
    assert np.max(np.abs(noisy.mu(v) - true.mu(v))) < 1.5e-3
    assert "least-squares" in noisy.source


def test_bad_linings():
    with pytest.raises(ParameterError, match="table_speed"):
        FrictionMaterial.from_table([0, 2, 1], [0.3, 0.3, 0.3])
    with pytest.raises(ParameterError, match="either"):
        FrictionMaterial(coefficients=(0.3,), table_speed=(0, 1), table_mu=(0.3, 0.3))
    with pytest.raises(ParameterError, match="finite"):
        FrictionMaterial(coefficients=(float("nan"), 0.3))
    with pytest.raises(ParameterError, match="fit.speed"):
        FrictionMaterial.fit([1, 2], [0.3, 0.3])


# ---- measured mu data are checked -----------------------------------------------------------

def test_negative_measured_mu_is_an_error_naming_the_field():
    from clutchjudder.errors import ParameterError
    from clutchjudder.friction import FrictionMaterial
    with pytest.raises(ParameterError, match=r"table_mu\[2\]"):
        FrictionMaterial.from_table([0.0, 1.0, 2.0], [0.3, 0.2, -0.1])
    with pytest.raises(ParameterError, match=r"fit\.mu\[1\]"):
        FrictionMaterial.fit([0.0, 1.0, 2.0, 3.0, 4.0], [0.3, -0.2, 0.3, 0.3, 0.3])


def test_a_table_used_beyond_its_measured_speeds_warns_once_per_lining():
    import warnings

    from clutchjudder.friction import FrictionMaterial, MuRangeWarning
    lin = FrictionMaterial.from_table([0.0, 5.0, 10.0], [0.4, 0.35, 0.33], name="measured-x")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        lin.mu([0.0, 7.0, 10.0])  # inside: silent
    with pytest.warns(MuRangeWarning, match="measured-x.*beyond the measured 0..10 m/s"):
        lin.mu(12.0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        lin.dmu_dv(15.0)  # the same lining again: silent
    other = FrictionMaterial.from_table([0.0, 5.0], [0.4, 0.35], name="measured-y")
    with pytest.warns(MuRangeWarning, match="measured-y"):
        other.mu(6.0)
