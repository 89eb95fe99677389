"""Magic Formula (the paper's eq. (26), standard and printed form) and slip ratio against analytic values."""

import math

import numpy as np
import pytest

from antislip_fmu.physics.tyre import SURFACES, friction_coefficient, friction_law, peak, slip_ratio, surface


def test_standard_form_peak_on_paper_snow():
    slip_peak, mu_peak = peak(SURFACES["paper_snow"], "standard")
    # analytic: the peak is where C atan(...) = pi/2, so mu_peak = D exactly
    assert mu_peak == pytest.approx(0.24, abs=1e-12)
    assert slip_peak == pytest.approx(0.0995, abs=5e-4)
    mf = SURFACES["paper_snow"]
    phi = math.tan(math.pi / 2 / mf.C)  # B s - E (B s - atan(B s)) = tan(pi / 2C) at the peak
    residual = mf.B * slip_peak - mf.E * (mf.B * slip_peak - math.atan(mf.B * slip_peak)) - phi
    assert abs(residual) < 1e-6  # golden section on a flat peak resolves the argument to ~sqrt(eps)


def test_paper_form_peak_differs_as_documented():
    slip_peak, mu_peak = peak(SURFACES["paper_snow"], "paper")
    assert slip_peak == pytest.approx(0.129, abs=1e-3)
    assert mu_peak == pytest.approx(0.24, abs=1e-12)


@pytest.mark.parametrize("name", list(SURFACES))
@pytest.mark.parametrize("form", ["standard", "paper"])
def test_odd_in_slip_and_zero_at_zero(name, form):
    mu = friction_law(SURFACES[name], form)
    s = np.linspace(-1, 1, 201)
    values = np.array([mu(x) for x in s])
    np.testing.assert_allclose(values, -values[::-1], atol=1e-15)
    assert mu(0.0) == 0.0


def test_surface_peaks_are_their_D():
    for name, mf in SURFACES.items():
        _s, mu_peak = peak(mf, "standard")
        assert mu_peak == pytest.approx(mf.D, rel=1e-6), name
    assert SURFACES["dry_asphalt"].D > SURFACES["wet_asphalt"].D > SURFACES["snow"].D > SURFACES["ice"].D


def test_unknown_surface_and_form_are_clear_errors():
    with pytest.raises(ValueError, match="unknown road surface 'mud'.*paper_snow"):
        surface("mud")
    with pytest.raises(ValueError, match="unknown Magic Formula form 'bogus'"):
        friction_coefficient(0.1, SURFACES["ice"], "bogus")


def test_slip_ratio_driving_braking_standstill():
    assert slip_ratio(2.0, 1.0, 0.01) == pytest.approx(0.5)  # driving: (r w - v) / (r w)
    assert slip_ratio(1.0, 2.0, 0.01) == pytest.approx(-0.5)  # braking: (r w - v) / v
    assert slip_ratio(0.0, 1.0, 0.01) == -1.0  # locked wheel
    assert slip_ratio(1.0, 0.0, 0.01) == 1.0  # spinning on the spot
    assert slip_ratio(0.0, 0.0, 0.01) == 0.0  # standstill is finite
    assert slip_ratio(1e-4, 0.0, 0.01) == pytest.approx(0.01)  # below v_eps: linear, finite
