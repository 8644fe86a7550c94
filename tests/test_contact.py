"""Contact: Hertz constant and ellipse, Kalker's c11, Polach's adhesion law (docs/physics.md sections 3, 10, 13)."""

import math

import numpy as np
import pytest

from brake_env import DRY, LOW, WET, ContactParams
from brake_env.kernels import friction_coefficient, hertz_force, polach_force
from brake_env.model import contact_ellipse, creep_coefficient, hertz_constant, kalker_c11
from conftest import polach_reference

Q0 = 73_575.0


def test_hertz_constant_and_static_indentation():
    kh = hertz_constant(ContactParams(), 0.46)
    assert kh == pytest.approx(2 * 2.1e11 * (0.46 * 0.30) ** 0.25 / (3 * (1 - 0.09)))
    assert kh == pytest.approx(9.4e10, rel=0.01)
    y = (Q0 / kh) ** (2 / 3)
    assert y == pytest.approx(85e-6, rel=0.01)
    assert hertz_force(kh, y) == pytest.approx(Q0)
    assert hertz_force(kh, y) / y**1.5 == pytest.approx(kh)
    assert hertz_force(kh, -1e-6) == 0.0 and hertz_force(kh, 0.0) == 0.0


def test_contact_ellipse_matches_johnson():
    ell = contact_ellipse(Q0, ContactParams(), 0.46)
    assert ell.a_m == pytest.approx(6.47e-3, rel=2e-3)
    assert ell.b_m == pytest.approx(4.86e-3, rel=2e-3)
    assert ell.peak_pressure_pa == pytest.approx(1.1e9, rel=0.03)
    # semi-axes scale as Q^(1/3), the ratio stays
    ell8 = contact_ellipse(8 * Q0, ContactParams(), 0.46)
    assert ell8.a_m == pytest.approx(2 * ell.a_m) and ell8.b_m == pytest.approx(2 * ell.b_m)


def test_kalker_table_and_interpolation():
    assert kalker_c11(0.5, 0.25) == pytest.approx(5.10)
    assert kalker_c11(1.0, 0.0) == pytest.approx(3.40)
    assert kalker_c11(0.1, 0.5) == pytest.approx(12.9)
    # g = 0.75, nu = 0.3: about 4.6 (MODEL appendix)
    c = kalker_c11(0.7522, 0.3)
    assert c == pytest.approx(4.63, abs=0.01)
    with pytest.raises(ValueError, match="b/a"):
        kalker_c11(0.05, 0.3)
    ell = contact_ellipse(Q0, ContactParams(kalker_c11=None), 0.46)
    assert ell.c11 == pytest.approx(c, abs=0.01)


def test_creep_coefficient_scales_with_load():
    cp = ContactParams()
    c0 = creep_coefficient(Q0, cp, 0.46)
    ell = contact_ellipse(Q0, cp, 0.46)
    assert c0 == pytest.approx(cp.shear_modulus * math.pi * ell.a_m * ell.b_m * 4.9 / 4)
    assert creep_coefficient(2 * Q0, cp, 0.46) == pytest.approx(c0 * 2 ** (2 / 3))


@pytest.mark.parametrize("ad", [DRY, WET, LOW])
def test_polach_against_independent_formula(ad):
    cg = creep_coefficient(Q0, ContactParams(), 0.46)
    v = 70.0
    for c in (-0.5, -0.01, 1e-5, 0.002, 0.01, 0.05, 0.3, 1.0):
        slip = c * v
        f, _, _ = polach_force(slip, v, Q0, cg, ad.kA, ad.kS, ad.mu0, ad.A, ad.B)
        assert f == pytest.approx(polach_reference(slip, v, Q0, cg, ad.kA, ad.kS, ad.mu0, ad.A, ad.B), rel=1e-12)
        assert abs(f) <= friction_coefficient(ad.mu0, ad.A, ad.B, abs(slip)) * Q0
    assert polach_force(0.0, v, Q0, cg, *DRY.as_row())[0] == 0.0
    assert polach_force(1.0, v, 0.0, 0.0, *DRY.as_row()) == (0.0, 0.0, 0.0)


@pytest.mark.parametrize("slip", [-3.0, -0.1, 0.05, 0.5, 2.0, 30.0])
def test_polach_derivatives_against_finite_differences(slip):
    cg = creep_coefficient(Q0, ContactParams(), 0.46)
    v, h = 60.0, 1e-6
    f, dfs, dfv = polach_force(slip, v, Q0, cg, *DRY.as_row())
    fp = polach_force(slip + h, v, Q0, cg, *DRY.as_row())[0]
    fm = polach_force(slip - h, v, Q0, cg, *DRY.as_row())[0]
    assert dfs == pytest.approx((fp - fm) / (2 * h), rel=1e-5, abs=1e-3)
    fp = polach_force(slip, v + h, Q0, cg, *DRY.as_row())[0]
    fm = polach_force(slip, v - h, Q0, cg, *DRY.as_row())[0]
    assert dfv == pytest.approx((fp - fm) / (2 * h), rel=1e-5, abs=1e-3)


def test_dry_adhesion_peaks_near_one_percent_creep_and_falls_beyond():
    cg = creep_coefficient(Q0, ContactParams(), 0.46)
    v = 70.0
    creep = np.linspace(1e-4, 0.2, 4000)
    f = np.array([polach_force(c * v, v, Q0, cg, *DRY.as_row())[0] for c in creep])
    c_peak = creep[np.argmax(f)]
    assert 0.003 < c_peak < 0.02
    assert f.max() / Q0 == pytest.approx(0.33, abs=0.05)
    assert f[-1] < 0.8 * f.max()            # the falling branch past the peak
    # fully locked at 70 m/s: close to mu at the slip velocity v
    f_lock = polach_force(v, v, Q0, cg, *DRY.as_row())[0]
    assert f_lock == pytest.approx(friction_coefficient(DRY.mu0, DRY.A, DRY.B, v) * Q0, rel=2e-3)
    # wet rail has a far lower peak
    fw = np.array([polach_force(c * v, v, Q0, cg, *WET.as_row())[0] for c in creep])
    assert fw.max() < 0.6 * f.max()
    assert fw.max() / Q0 == pytest.approx(0.19, abs=0.03)


def test_the_low_adhesion_rail_peaks_inside_the_en15595_band_at_every_speed():
    """docs/physics.md, "The low-adhesion rail": the wet curve's shape at mu0 = 0.10, whose peak f/Q lies in
    0.05-0.10 from 5 to 110 m/s (and below the wet rail's everywhere)."""
    from brake_env.limits import peak_adhesion_force

    cg = creep_coefficient(Q0, ContactParams(), 0.46)
    peaks = {v: peak_adhesion_force(v, Q0, LOW.as_row(), cg, Q0)[0] / Q0 for v in (5.0, 35.0, 50.0, 90.0, 110.0)}
    assert all(0.05 < p < 0.10 for p in peaks.values()), peaks
    assert peaks[5.0] == pytest.approx(0.092, abs=5e-4) and peaks[50.0] == pytest.approx(0.077, abs=5e-4)
    assert peaks[90.0] == pytest.approx(0.072, abs=5e-4)
    assert (LOW.kA, LOW.kS, LOW.A, LOW.B) == (WET.kA, WET.kS, WET.A, WET.B) and LOW.mu0 == 0.10
    for v in (5.0, 50.0, 90.0):
        assert peaks[v] < 0.5 * peak_adhesion_force(v, Q0, WET.as_row(), cg, Q0)[0] / Q0


def test_the_very_low_adhesion_rail_peaks_near_005_at_every_speed():
    """docs/physics.md, "The low-adhesion rail": ``very_low`` is the same shape at mu0 = 0.06, peak f/Q
    0.046-0.056 from 90 to 5 m/s, 0.55-0.65 of the low rail's."""
    from brake_env.limits import peak_adhesion_force
    from brake_env.params import VERY_LOW

    cg = creep_coefficient(Q0, ContactParams(), 0.46)
    peaks = {v: peak_adhesion_force(v, Q0, VERY_LOW.as_row(), cg, Q0)[0] / Q0 for v in (5.0, 50.0, 90.0)}
    assert peaks[5.0] == pytest.approx(0.056, abs=5e-4) and peaks[50.0] == pytest.approx(0.049, abs=5e-4)
    assert peaks[90.0] == pytest.approx(0.046, abs=5e-4)
    for v, p in peaks.items():
        assert 0.55 < p / (peak_adhesion_force(v, Q0, LOW.as_row(), cg, Q0)[0] / Q0) < 0.65
