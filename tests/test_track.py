"""Track: element integrals, MEM against closed forms and an exact residue solution, MEM against FEM."""

import math

import numpy as np
import pytest

from brake_env import TrackParams
from brake_env.model import hermite_element_integrals, assemble_track_matrices, mem_mesh
from brake_env.moving_loads import simulate_moving_loads, steady_profile
from brake_env.params import NumericsParams

EI, M_RAIL, KSM, K = 6.12e6, 60.34, 8.1e6, 5e7
P = 73_575.0


def test_element_integrals_against_closed_forms():
    L = 0.25
    A = hermite_element_integrals(L)
    # the standard Hermite beam matrices
    k_ref = np.array([[12, 6 * L, -12, 6 * L], [6 * L, 4 * L * L, -6 * L, 2 * L * L],
                      [-12, -6 * L, 12, -6 * L], [6 * L, 2 * L * L, -6 * L, 4 * L * L]]) / L**3
    m_ref = L / 420 * np.array([[156, 22 * L, 54, -13 * L], [22 * L, 4 * L * L, 13 * L, -3 * L * L],
                                [54, 13 * L, 156, -22 * L], [-13 * L, -3 * L * L, -22 * L, 4 * L * L]])
    np.testing.assert_allclose(A["A1"], k_ref, rtol=1e-12)
    np.testing.assert_allclose(A["A6"], m_ref, rtol=1e-12, atol=1e-16)
    # N^T N' + (N^T N')^T integrates N N' + N' N = [N N^T] boundary terms
    bnd = np.zeros((4, 4))
    bnd[2, 2], bnd[0, 0] = 1.0, -1.0
    np.testing.assert_allclose(A["A5"] + A["A5"].T, bnd, atol=1e-14)
    np.testing.assert_allclose(A["A4"], A["A4"].T, atol=1e-12)
    # A3 + A3^T = [N' N'] at the ends (slopes are DOFs 1 and 3)
    b3 = np.zeros((4, 4))
    b3[3, 3], b3[1, 1] = 1.0, -1.0
    np.testing.assert_allclose(A["A3"] + A["A3"].T, b3, atol=1e-12)


def winkler_static(x):
    beta = (K / (4 * EI)) ** 0.25
    return -(P * beta / (2 * K)) * np.exp(-beta * np.abs(x)) * (np.cos(beta * x) + np.sin(beta * np.abs(x)))


def test_static_point_load_on_winkler_beam():
    r = np.linspace(-6, 6, 241)
    _, y = steady_profile([P], [0.0], 0.0, r_m=r, shear_stiffness=0.0, damping_ratio=0.0)
    ref = winkler_static(r)
    peak = abs(ref).max()
    assert np.max(np.abs(y - ref)) < 0.005 * peak
    assert y[120] == pytest.approx(ref[120], rel=1e-3)


def undamped_moving(r, v):
    lam0 = (K / (4 * EI)) ** 0.25
    al2 = (M_RAIL * v * v - KSM) / (2 * math.sqrt(K * EI))
    p, q = math.sqrt(1 - al2), math.sqrt(1 + al2)
    return -(P * lam0 / (2 * K * p)) * np.exp(-lam0 * p * np.abs(r)) * (
        np.cos(lam0 * q * r) + (p / q) * np.sin(lam0 * q * np.abs(r)))


@pytest.mark.parametrize("v", [0.0, 70.0, 150.0, 300.0])
def test_steady_moving_load_undamped(v):
    r = np.linspace(-6, 6, 241)
    _, y = steady_profile([P], [0.0], v, r_m=r, damping_ratio=0.0)
    ref = undamped_moving(r, v)
    assert np.max(np.abs(y - ref)) < 0.005 * abs(ref).max()


def residue_profile(r, v, track: TrackParams):
    """Exact steady profile of the damped beam by residues of its Fourier transform.

    D(k) = EI k^4 + (ksm - m v^2) k^2 + k_w - i v (phi EI k^5 + lam k^3 + alpha k);
    Y(r) = (1 / 2 pi) int -P e^{ikr} / D(k) dk, closed above for r > 0 and below for r < 0.
    """
    alpha, phi, lam = track.foundation_damping
    ei, m, ksm, kw = track.bending_stiffness, track.rail_mass, track.shear_stiffness, track.winkler_stiffness
    coeffs = np.array([-1j * v * phi * ei, ei, -1j * v * lam, ksm - m * v * v, -1j * v * alpha, kw])
    roots = np.roots(coeffs)
    dcoef = np.polyder(coeffs)
    out = np.zeros_like(r, dtype=complex)
    for kj in roots:
        res = -P / np.polyval(dcoef, kj)
        if kj.imag > 0:
            out += np.where(r > 0, 1j * res * np.exp(1j * kj * np.clip(r, 0, None)), 0)
        else:
            out += np.where(r < 0, -1j * res * np.exp(1j * kj * np.clip(r, None, 0)), 0)
    assert np.max(np.abs(out.imag)) < 1e-9 * np.max(np.abs(out.real))
    return out.real


@pytest.mark.parametrize("v, xi", [(70.0, 0.1), (200.0, 0.1), (90.0, 0.3)])
def test_damped_steady_profile_against_residues(v, xi):
    track = TrackParams(damping_ratio=xi)
    r = np.concatenate([np.linspace(-6, -0.05, 120), np.linspace(0.05, 6, 120)])
    _, y = steady_profile([P], [0.0], v, r_m=r, damping_ratio=xi)
    ref = residue_profile(r, v, track)
    assert np.max(np.abs(y - ref)) < 0.005 * abs(ref).max()
    # the damped profile lags: its minimum sits behind the load
    assert r[np.argmin(ref)] < 0


def test_mem_at_constant_speed_converges_to_the_steady_profile():
    res = simulate_moving_loads([P], [0.0], 70.0, 0.0, duration_s=1.0, track="mem", start="rest", window_m=6.0)
    _, ref = steady_profile([P], [0.0], 70.0, r_m=res.r_m)
    assert np.max(np.abs(res.deflection_m - ref)) < 1e-3 * abs(ref).max()


def _mem_vs_fem(duration):
    loads, offs = [P] * 4, [10.0, 7.5, -7.5, -10.0]
    mem = simulate_moving_loads(loads, offs, 70.0, 3.0, duration, track="mem")
    fem = simulate_moving_loads(loads, offs, 70.0, 3.0, duration, track="fem")
    assert mem.travel_m == pytest.approx(70 * duration - 1.5 * duration**2)
    err = np.max(np.abs(mem.deflection_m - fem.deflection_m)) / np.max(np.abs(fem.deflection_m))
    return mem, fem, err


def test_mem_agrees_with_fem_decelerating_short():
    mem, fem, err = _mem_vs_fem(1.5)
    assert err < 0.005
    assert fem.n_dof > 30 * mem.n_dof


@pytest.mark.slow
def test_mem_agrees_with_fem_decelerating_paper_case():
    """The paper's case: 70 m/s decelerating at 3 m/s^2, compared after 9 s."""
    mem, fem, err = _mem_vs_fem(9.0)
    assert err < 0.005
    assert fem.wall_time_s > 10 * mem.wall_time_s


def test_speed_dependence_of_the_matrices_is_weak_and_refactoring_does_not_move_results():
    loads, offs = [P] * 4, [10.0, 7.5, -7.5, -10.0]
    every = simulate_moving_loads(loads, offs, 70.0, 3.0, 1.5, speed_refactor_tolerance_mps=0.0)
    lazy = simulate_moving_loads(loads, offs, 70.0, 3.0, 1.5, speed_refactor_tolerance_mps=2.0)
    peak = np.max(np.abs(every.deflection_m))
    assert np.max(np.abs(every.deflection_m - lazy.deflection_m)) < 1e-3 * peak


def test_mesh_has_nodes_at_the_wheels_and_the_stated_sizes():
    mesh = mem_mesh(NumericsParams(), (10.0, 7.5, -7.5, -10.0))
    nodes = mesh.nodes_m
    assert nodes[0] == pytest.approx(-34.25) and nodes[-1] == pytest.approx(34.25)
    for r in (10.0, 7.5, -7.5, -10.0):
        assert np.min(np.abs(nodes - r)) < 1e-12
    d = np.diff(nodes)
    assert np.allclose(d[np.abs(nodes[:-1]) < 11.9], 0.25)
    assert d.max() <= 1.0 + 1e-12
    mats = assemble_track_matrices(TrackParams(), mesh)
    assert mats.m.shape == (mesh.n_dof, 7)


def test_banded_stiffness_solve_matches_the_dense_one():
    mesh = mem_mesh(NumericsParams(), (10.0, 7.5, -7.5, -10.0))
    mats = assemble_track_matrices(TrackParams(), mesh)
    rhs = np.random.default_rng(0).normal(size=(mesh.n_dof, 3))
    dense = np.linalg.solve(mats.at(70.0, -2.0)[2], rhs)
    np.testing.assert_allclose(mats.solve_stiffness(70.0, -2.0, rhs), dense, rtol=1e-9, atol=1e-15)


@pytest.mark.parametrize("n", [1, 2, 5, 8, 9, 10, 30, 282])
def test_the_two_row_band_solve_matches_a_dense_solve(n):
    """kernels.band_lu / band_solve on a diagonally dominant band of half width 3: the two-row substitutions (an LU
    of LU_WIDTH columns) and the row-by-row ones (BANDW columns) both solve to rounding, at every size around the
    switch between them (n > 8)."""
    from brake_env import kernels
    from brake_env.layout import BANDW, HALF, LU_WIDTH

    rng = np.random.default_rng(n)
    a = np.zeros((n, n))
    band = np.zeros((n, LU_WIDTH))
    for i in range(n):
        for j in range(max(0, i - HALF), min(n, i + HALF + 1)):
            a[i, j] = rng.normal() + (10.0 if i == j else 0.0)
            band[i, HALF + j - i] = a[i, j]
    plain = band[:, :BANDW].copy()
    assert kernels.band_lu(band) and kernels.band_lu(plain)
    b = rng.normal(size=n)
    ref = np.linalg.solve(a, b)
    for lu in (band, plain):
        x = b.copy()
        kernels.band_solve(lu, x)
        assert np.max(np.abs(x - ref)) <= 1e-14 * np.max(np.abs(ref))
