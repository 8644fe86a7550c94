"""Numba kernels: plain float64 arrays and scalars, in place, no allocation in time loops.

Symbols follow docs/physics.md; equation numbers in comments. Index constants come from
:mod:`brake_env.layout` (the one owner of the state layout). Banded matrices are stored as
``band[i, HALF + j - i] = A[i, j]`` for ``|i - j| <= HALF`` (Hermite beam elements: HALF = 3).
"""

from __future__ import annotations

import math

import numpy as np
import numba
from numba import njit, prange

from .layout import (
    HALF, BANDW, LU_WIDTH,
    TV_UC, TV_THC, TV_UBF, TV_UBR, TV_THBF, TV_THBR, TV_W0, N_TRAIN_VERTICAL,
    S_T, S_S, S_V, S_A, S_FR, S_VREF, S_STOP_T, S_STOP_S, S_CUT_PASSED, S_STEPS,
    W_OMEGA, W_FC, W_F, W_CREEP, W_TB, W_PEAK_FC, W_LOCKED_TIME, W_LOCK_ONSET, W_SLIDE_ONSET,
    W_LOCKED, W_YR, W_UW, W_SLIP, W_TCMD, W_CREEP_EXCESS,
    P_DT, P_GAMMA, P_BETA, P_KH, P_RW, P_JW, P_M, P_C0, P_CV, P_CA, P_G,
    P_MC, P_MB, P_MW, P_H1, P_H2, P_H3, P_CG0, P_Q0, P_VREG, P_VSTOP, P_VCUT, P_TOL,
    P_MAXIT, P_VTOL, P_TRACK, P_FC_LIMIT, P_LONG_IT, P_REFACTOR, P_VMAX, P_HOLD, P_LAG, P_RATE, P_CREEP_ALLOW, P_SLIDE_MIN,
    LW_OMEGA, LW_F, LW_DFDV, LW_DFDO, LW_CG, LW_R, LW_J, LW_LOCKED,
    ST_OK, ST_STOPPED, ST_DIVERGED, ST_NO_CONVERGENCE,
)


# ---------------------------------------------------------------- banded linear algebra


@njit(cache=True)
def band_matvec(band, x, out, scale, accumulate):
    """out (+)= scale * A x for a banded A (n x BANDW)."""
    n = x.shape[0]
    for i in range(n):
        acc = 0.0
        lo = max(0, HALF - i)
        hi = min(BANDW, n - i + HALF)
        for k in range(lo, hi):
            acc += band[i, k] * x[i + k - HALF]
        if accumulate:
            out[i] += scale * acc
        else:
            out[i] = scale * acc


@njit(cache=True)
def band_lu(band):
    """In-place LU factorisation without pivoting (Doolittle) of a banded matrix.

    The Newmark effective matrices are dominated by M / (beta dt^2) and strongly diagonally
    dominant, so pivoting is not needed. Row k of U is stored divided by its diagonal, and the diagonal
    as its reciprocal, so that the back substitution is ``x_k = y_k / U_kk - sum_j (U_kj / U_kk) x_j``. A
    ``band`` of LU_WIDTH columns also receives, in columns BANDW.., the coefficients of the two-row
    substitutions of :func:`band_solve` (each unknown in terms of those two to four rows away, which halves the
    chain of dependent operations the solve waits on). Returns False on a zero or non-finite pivot.
    """
    n = band.shape[0]
    for k in range(n):
        piv = band[k, HALF]
        if piv == 0.0 or not math.isfinite(piv):
            return False
        inv = 1.0 / piv
        for i in range(k + 1, min(k + HALF + 1, n)):
            lik = band[i, HALF + k - i] * inv
            band[i, HALF + k - i] = lik
            for j in range(k + 1, min(k + HALF + 1, n)):
                band[i, HALF + j - i] -= lik * band[k, HALF + j - k]
        band[k, HALF] = inv
        for j in range(k + 1, min(k + HALF + 1, n)):     # row k is no longer needed unscaled
            band[k, HALF + j - k] *= inv
    if band.shape[1] >= LU_WIDTH:
        for i in range(4, n):
            # y_i = (b_i - a_i b_(i-1)) + e2 y_(i-2) + e3 y_(i-3) + e4 y_(i-4), a_i = L_(i,i-1)
            a = band[i, 2]
            band[i, BANDW] = a * band[i - 1, 2] - band[i, 1]
            band[i, BANDW + 1] = a * band[i - 1, 1] - band[i, 0]
            band[i, BANDW + 2] = a * band[i - 1, 0]
        for i in range(n - 4):
            # x_i = (s_i - g s_(i+1)) + h2 x_(i+2) + h3 x_(i+3) + h4 x_(i+4), s = y / U_ii, g = U_(i,i+1) / U_ii
            g = band[i, 4]
            band[i, BANDW + 3] = g * band[i + 1, 4] - band[i, 5]
            band[i, BANDW + 4] = g * band[i + 1, 5] - band[i, 6]
            band[i, BANDW + 5] = g * band[i + 1, 6]
    return True


@njit(cache=True)
def band_solve(lu, b):
    """Solve (LU) x = b in place (b becomes x), LU from :func:`band_lu` (half bandwidth 3).

    Both substitutions are recurrences, so their cost is the latency of the chain through the newest unknown.
    With the two-row coefficients (an LU of LU_WIDTH columns, n > 8) each unknown depends on those two to four
    rows back, subtracted oldest first: about half the chain of the row-by-row recurrence."""
    n = b.shape[0]
    two_row = lu.shape[1] >= LU_WIDTH and n > 8
    # forward substitution, unit lower triangle
    for i in range(min(n, HALF)):
        acc = b[i]
        for j in range(0, i):
            acc -= lu[i, HALF + j - i] * b[j]
        b[i] = acc
    if two_row:
        given = b[3]                                       # b_(i-1) as given, before it became y_(i-1)
        y3 = ((b[3] - lu[3, 0] * b[0]) - lu[3, 1] * b[1]) - lu[3, 2] * b[2]
        b[3] = y3
        y0, y1, y2 = b[0], b[1], b[2]                      # y_(i-4) .. y_(i-1) kept in registers
        for i in range(4, n):
            before = given
            given = b[i]
            yi = (((given - lu[i, 2] * before) + lu[i, BANDW + 2] * y0) + lu[i, BANDW + 1] * y1) + lu[i, BANDW] * y2
            b[i] = yi
            y0, y1, y2, y3 = y1, y2, y3, yi
    else:
        for i in range(HALF, n):
            b[i] = ((b[i] - lu[i, 0] * b[i - 3]) - lu[i, 1] * b[i - 2]) - lu[i, 2] * b[i - 1]
    # back substitution with the scaled rows of U
    for i in range(n - 1, max(n - HALF, 0) - 1, -1):
        acc = b[i] * lu[i, HALF]
        for j in range(n - 1, i, -1):
            acc -= lu[i, HALF + j - i] * b[j]
        b[i] = acc
    if two_row:
        i = n - 4
        s_next = b[i] * lu[i, HALF]                        # s_(i+1) = y_(i+1) / U, before y_(i+1) became x_(i+1)
        x2, x3, x4 = b[i + 1], b[i + 2], b[i + 3]
        x1 = ((s_next - lu[i, 6] * x4) - lu[i, 5] * x3) - lu[i, 4] * x2
        b[i] = x1                                          # x_(i+1) .. x_(i+4) of row i kept in registers
        for i in range(n - 5, -1, -1):
            s_here = b[i] * lu[i, HALF]
            xi = (((s_here - lu[i, 4] * s_next) + lu[i, BANDW + 5] * x4) + lu[i, BANDW + 4] * x3) + lu[i, BANDW + 3] * x2
            b[i] = xi
            x1, x2, x3, x4 = xi, x1, x2, x3
            s_next = s_here
    else:
        for i in range(n - HALF - 1, -1, -1):
            b[i] = ((b[i] * lu[i, HALF] - lu[i, 6] * b[i + 3]) - lu[i, 5] * b[i + 2]) - lu[i, 4] * b[i + 1]


# ---------------------------------------------------------------- small dense solve


@njit(cache=True)
def dense_solve(a, b, n):
    """Gaussian elimination with partial pivoting on the leading n x n block; a, b overwritten."""
    for k in range(n):
        p = k
        big = abs(a[k, k])
        for i in range(k + 1, n):
            if abs(a[i, k]) > big:
                big = abs(a[i, k])
                p = i
        if big == 0.0:
            return False
        if p != k:
            for j in range(n):
                tmp = a[k, j]
                a[k, j] = a[p, j]
                a[p, j] = tmp
            tmp = b[k]
            b[k] = b[p]
            b[p] = tmp
        for i in range(k + 1, n):
            lik = a[i, k] / a[k, k]
            for j in range(k, n):
                a[i, j] -= lik * a[k, j]
            b[i] -= lik * b[k]
    for i in range(n - 1, -1, -1):
        acc = b[i]
        for j in range(i + 1, n):
            acc -= a[i, j] * b[j]
        b[i] = acc / a[i, i]
    return True


# ---------------------------------------------------------------- contact


@njit(cache=True)
def hertz_force(kh, y):
    """Hertz normal force Fc = KH y^1.5 for y >= 0, else 0 (loss of contact). (docs/physics.md section 3)"""
    if y <= 0.0:
        return 0.0
    return kh * y * math.sqrt(y)


@njit(cache=True)
def friction_coefficient(mu0, A, B, w):
    """mu = mu0 [(1 - A) exp(-B w) + A], slip velocity w >= 0 (m/s). (Polach)"""
    return mu0 * ((1.0 - A) * math.exp(-B * w) + A)


@njit(cache=True)
def polach_force(slip_mps, v_ref, q, cg, kA, kS, mu0, A, B):
    """Polach adhesion force (N), positive when it retards the train, and its partials.

    slip_mps: v - Rw w (signed slip velocity); v_ref: the speed that divides it into the creep,
    c = slip / v_ref; q: normal load (N); cg = G pi a b c11 / 4 at that load (N).
    Returns (f, df/dslip at fixed v_ref, df/dv_ref at fixed slip).
    """
    if q <= 0.0:
        return 0.0, 0.0, 0.0
    w = abs(slip_mps)
    e_bw = math.exp(-B * w)
    mu = mu0 * ((1.0 - A) * e_bw + A)
    dmu_dw = -mu0 * (1.0 - A) * B * e_bw
    kappa = cg / (v_ref * q)            # eps = kappa w / mu
    eps = kappa * w / mu
    ka_e = kA * eps
    ks_e = kS * eps
    den = 1.0 + ka_e * ka_e
    big_f = ka_e / den + math.atan(ks_e)
    dF_deps = kA * (1.0 - ka_e * ka_e) / (den * den) + kS / (1.0 + ks_e * ks_e)
    deps_dw = kappa / mu - eps / mu * dmu_dw
    scale = 2.0 * q / math.pi
    mag = scale * mu * big_f
    dmag_dw = scale * (dmu_dw * big_f + mu * dF_deps * deps_dw)
    dmag_dvref = scale * mu * dF_deps * (-eps / v_ref)
    sgn = 1.0 if slip_mps >= 0.0 else -1.0
    return sgn * mag, dmag_dw, sgn * dmag_dvref


@njit(cache=True)
def irregularity_at(x, profile, spacing):
    """Periodic Catmull-Rom (C1 cubic) interpolation of a sampled profile at position x (m)."""
    n = profile.shape[0]
    u = x / spacing
    j = math.floor(u)
    t = u - j
    j0 = int(j) % n
    jm = j0 - 1 if j0 > 0 else n - 1          # the neighbours without three more integer divisions
    j1 = j0 + 1 if j0 + 1 < n else 0
    j2 = j1 + 1 if j1 + 1 < n else 0
    p0 = profile[jm]
    p1 = profile[j0]
    p2 = profile[j1]
    p3 = profile[j2]
    return p1 + 0.5 * t * (p2 - p0 + t * (2.0 * p0 - 5.0 * p1 + 4.0 * p2 - p3 + t * (3.0 * (p1 - p2) + p3 - p0)))


@njit(cache=True)
def stretch_index(x, starts):
    """Index of the rail-condition stretch containing fixed-frame position x."""
    k = 0
    for i in range(1, starts.shape[0]):
        if x >= starts[i]:
            k = i
    return k


# ---------------------------------------------------------------- Newmark


@njit(cache=True)
def newmark_constants(dt, gamma, beta):
    """(a0..a5) of the displacement-form Newmark scheme."""
    a0 = 1.0 / (beta * dt * dt)
    a1 = gamma / (beta * dt)
    a2 = 1.0 / (beta * dt)
    a3 = 1.0 / (2.0 * beta) - 1.0
    a4 = gamma / beta - 1.0
    a5 = dt * (gamma / (2.0 * beta) - 1.0)
    return a0, a1, a2, a3, a4, a5


@njit(cache=True)
def newmark_history_band(mband_t, cband_t, u, ud, udd, work, rhs, a0, a1, a2, a3, a4, a5):
    """rhs = M (a0 u + a2 ud + a3 udd) + C (a1 u + a4 ud + a5 udd) for banded M, C given diagonal-major
    (``band_t[k, i] = A[i, i + k - HALF]``, shape (BANDW, n): each diagonal contiguous).

    ``work`` is (2, n + 2 HALF): the two combinations, padded with HALF zeros at each end. Each row sums its 14
    products in the order M's diagonals then C's; every operand is contiguous over the rows, so the compiler
    vectorises the loop over rows. The HALF rows at each end are then summed again term by term (M and C
    interleaved, the order of the row-major loop they replace).
    """
    n = u.shape[0]
    p = work[0]
    q = work[1]
    for i in range(n):
        p[i + HALF] = a0 * u[i] + a2 * ud[i] + a3 * udd[i]
        q[i + HALF] = a1 * u[i] + a4 * ud[i] + a5 * udd[i]
    m0, m1, m2, m3, m4, m5, m6 = mband_t[0], mband_t[1], mband_t[2], mband_t[3], mband_t[4], mband_t[5], mband_t[6]
    c0, c1, c2, c3, c4, c5, c6 = cband_t[0], cband_t[1], cband_t[2], cband_t[3], cband_t[4], cband_t[5], cband_t[6]
    for i in range(n):
        rhs[i] = (m0[i] * p[i] + m1[i] * p[i + 1] + m2[i] * p[i + 2] + m3[i] * p[i + 3] + m4[i] * p[i + 4]
                  + m5[i] * p[i + 5] + m6[i] * p[i + 6]
                  + c0[i] * q[i] + c1[i] * q[i + 1] + c2[i] * q[i + 2] + c3[i] * q[i + 3] + c4[i] * q[i + 4]
                  + c5[i] * q[i + 5] + c6[i] * q[i + 6])
    for i in range(min(HALF, n)):
        _history_end_row(mband_t, cband_t, p, q, rhs, i, n)
    for i in range(max(HALF, n - HALF), n):
        _history_end_row(mband_t, cband_t, p, q, rhs, i, n)


@njit(cache=True)
def _history_end_row(mband_t, cband_t, p, q, rhs, i, n):
    """Row i of :func:`newmark_history_band` summed term by term (M and C interleaved), p and q padded by HALF."""
    acc = 0.0
    for k in range(max(0, HALF - i), min(BANDW, n - i + HALF)):
        acc += mband_t[k, i] * p[i + k] + cband_t[k, i] * q[i + k]
    rhs[i] = acc


@njit(cache=True)
def newmark_update(u, ud, udd, u_new, dt, gamma, a0, a2, a3):
    """Advance (u, ud, udd) in place to the new displacement u_new."""
    for i in range(u.shape[0]):
        acc = a0 * (u_new[i] - u[i]) - a2 * ud[i] - a3 * udd[i]
        ud[i] += dt * ((1.0 - gamma) * udd[i] + gamma * acc)
        udd[i] = acc
        u[i] = u_new[i]


@njit(cache=True)
def newmark_oscillator(m, c, k, u0, v0, dt, n_steps, gamma, beta):
    """One-DOF oscillator m u'' + c u' + k u = 0 by the same banded Newmark code (a test rung).

    Returns the history of (displacement, velocity), shape (n_steps + 1, 2).
    """
    mb = np.zeros((BANDW, 1))
    cb = np.zeros((BANDW, 1))
    kb = np.zeros((1, BANDW))
    mb[HALF, 0] = m
    cb[HALF, 0] = c
    kb[0, HALF] = k
    a0, a1, a2, a3, a4, a5 = newmark_constants(dt, gamma, beta)
    lu = kb + a0 * mb.T + a1 * cb.T
    band_lu(lu)
    u = np.array([u0])
    ud = np.array([v0])
    udd = np.array([-(c * v0 + k * u0) / m])
    work = np.zeros((2, 1 + 2 * HALF))
    rhs = np.zeros(1)
    out = np.zeros((n_steps + 1, 2))
    out[0, 0] = u0
    out[0, 1] = v0
    for step in range(n_steps):
        newmark_history_band(mb, cb, u, ud, udd, work, rhs, a0, a1, a2, a3, a4, a5)
        band_solve(lu, rhs)
        newmark_update(u, ud, udd, rhs, dt, gamma, a0, a2, a3)
        out[step + 1, 0] = u[0]
        out[step + 1, 1] = ud[0]
    return out


# ---------------------------------------------------------------- MEM track matrices


@njit(cache=True)
def combine_track_matrices(c0, c1, k0, k1, k2, k3, v, a, cband_t, kband):
    """C(v) = C0 + v C1 (diagonal-major, ``cband_t[j, i]``); K(v, a) = K0 + v K1 + v^2 K2 + a K3 (row-major)
    (docs/physics.md section 5, element matrices)."""
    n = c0.shape[0]
    for i in range(n):
        for j in range(BANDW):
            cband_t[j, i] = c0[i, j] + v * c1[i, j]
            kband[i, j] = k0[i, j] + v * k1[i, j] + v * v * k2[i, j] + a * k3[i, j]


@njit(cache=True)
def refactor_track(mband_t, c0, c1, k0, k1, k2, k3, v, a, a0, a1, cband_t, kband, lu, wheel_dofs, gcols, gmat):
    """Rebuild C, K at (v, a), factorise K_eff = K + a0 M + a1 C, and the contact flexibility (M and C
    diagonal-major, see :func:`newmark_history_band`).

    gcols[i] = K_eff^-1 e_(rail DOF under wheel i); gmat[i, j] = gcols[j][dof_i].
    """
    combine_track_matrices(c0, c1, k0, k1, k2, k3, v, a, cband_t, kband)
    n = kband.shape[0]
    for i in range(n):
        for j in range(BANDW):
            lu[i, j] = kband[i, j] + a0 * mband_t[j, i] + a1 * cband_t[j, i]
    ok = band_lu(lu)
    nw = wheel_dofs.shape[0]
    for j in range(nw):
        for i in range(n):
            gcols[j, i] = 0.0
        gcols[j, wheel_dofs[j]] = 1.0
        band_solve(lu, gcols[j])
    for i in range(nw):
        for j in range(nw):
            gmat[i, j] = gcols[j, wheel_dofs[i]]
    return ok


# ---------------------------------------------------------------- the coupled braking step


@njit(cache=True)
def _train_forcing(par, a, fr, f, out):
    """Right-hand side of eqs (1)-(10) without the contact forces (N, N m)."""
    g = par[P_G]
    mc = par[P_MC]
    mb = par[P_MB]
    mw = par[P_MW]
    h1 = par[P_H1]
    h2 = par[P_H2]
    h3 = par[P_H3]
    for i in range(N_TRAIN_VERTICAL):
        out[i] = 0.0
    out[TV_UC] = -mc * g                                           # (1)
    out[TV_THC] = -mc * h1 * a - fr * h1                           # (2)
    out[TV_UBF] = -mb * g                                          # (3)
    out[TV_UBR] = -mb * g                                          # (4)
    bogie_inertia = 2.0 * mw * (h2 + h3) + mb * h2
    out[TV_THBF] = bogie_inertia * a + (f[0] + f[1]) * (h2 + h3)  # (5)
    out[TV_THBR] = bogie_inertia * a + (f[2] + f[3]) * (h2 + h3)  # (6)
    for i in range(4):
        out[TV_W0 + i] = -mw * g                                   # (7)-(10), + Fc_i added later


@njit(cache=True)
def _dense_matvec_add(a, x, out):
    """out += A x for a small dense A."""
    n = x.shape[0]
    for i in range(out.shape[0]):
        acc = 0.0
        for j in range(n):
            acc += a[i, j] * x[j]
        out[i] += acc


@njit(cache=True)
def solve_hertz(ystar, dmat, kh, fc, tol, maxit, jac, rhs):
    """Solve Fc_i = KH max(y*_i - sum_j D_ij Fc_j, 0)^1.5 by Newton, warm-started from fc.

    Returns the iteration count, or -1 without convergence.
    """
    for it in range(maxit):
        for i in range(4):
            y = ystar[i]
            for j in range(4):
                y -= dmat[i, j] * fc[j]
            if y > 0.0:
                sq = math.sqrt(y)
                rhs[i] = -(fc[i] - kh * y * sq)
                slope = 1.5 * kh * sq
            else:
                rhs[i] = -fc[i]
                slope = 0.0
            for j in range(4):
                jac[i, j] = slope * dmat[i, j]
            jac[i, i] += 1.0
        if not dense_solve(jac, rhs, 4):
            return -1
        step = 0.0
        for i in range(4):
            fc[i] += rhs[i]
            step = max(step, abs(rhs[i]))
        if step <= tol:
            return it + 1
    return -1


@njit(cache=True)
def _cg_at_load(q, par):
    """G pi a b c11 / 4 at load q: the ellipse semi-axes scale as q^(1/3) (docs/physics.md section 3)."""
    if q <= 0.0:
        return 0.0
    return par[P_CG0] * (q / par[P_Q0]) ** (2.0 / 3.0)


@njit(cache=True)
def solve_longitudinal(sc, wh, lw, par, rail_starts, rail_table, r_wheel, v_old, omega_old, s_new):
    """Backward-Euler step of eqs (11)-(15) for (v, w_1..4), given the new contact loads.

    Friction brake (docs/physics.md section 4): the torque opposes rotation and can hold a wheel at rest, so the
    wheel speed is constrained to w >= 0; a wheel whose backward-Euler speed would be negative
    locks (w = 0) and stays locked while Jw w_old / dt + Rw f(w = 0) <= Tb. Newton on (v, w) has
    an arrowhead Jacobian, solved by eliminating the wheel speeds. ``P_LONG_IT = 1`` is the
    linearly implicit Euler step. Returns the Newton iterations used.
    """
    dt = par[P_DT]
    rw = par[P_RW]
    jw = par[P_JW]
    mt = par[P_M]
    vreg = par[P_VREG]
    maxit = int(par[P_LONG_IT])
    v = sc[S_V]
    for i in range(4):
        lw[LW_OMEGA, i] = wh[W_OMEGA, i]
        lw[LW_CG, i] = _cg_at_load(wh[W_FC, i], par)
        lw[LW_LOCKED, i] = 0.0
    sum_f = 0.0
    fr = 0.0
    converged = False
    it = 0
    while True:
        # adhesion and resistance at the current iterate
        vr = v if v > vreg else vreg
        dvr = 1.0 if v > vreg else 0.0
        sum_f = 0.0
        for i in range(4):
            k = stretch_index(s_new + r_wheel[i], rail_starts)
            f, dfs, dfvr = polach_force(v - rw * lw[LW_OMEGA, i], vr, wh[W_FC, i], lw[LW_CG, i],
                                        rail_table[k, 0], rail_table[k, 1], rail_table[k, 2],
                                        rail_table[k, 3], rail_table[k, 4])
            lw[LW_F, i] = f
            lw[LW_DFDV, i] = dfs + dfvr * dvr
            lw[LW_DFDO, i] = -rw * dfs
            sum_f += f
        fr = mt * (par[P_C0] + par[P_CV] * v + par[P_CA] * v * v) if v > 0.0 else 0.0
        if converged or it == maxit:
            break
        it += 1
        dfr = mt * (par[P_CV] + 2.0 * par[P_CA] * v) if v > 0.0 else 0.0
        # R0 = M (v - v_old)/dt + sum f + Fr;  Ri = Jw (w_i - w_old_i)/dt - Rw f_i + Tb_i   (11)-(15)
        j00 = mt / dt + dfr
        rhs0 = -(mt * (v - v_old) / dt + sum_f + fr)
        for i in range(4):
            j00 += lw[LW_DFDV, i]
            if lw[LW_LOCKED, i] == 1.0:
                continue
            ri = jw * (lw[LW_OMEGA, i] - omega_old[i]) / dt - rw * lw[LW_F, i] + wh[W_TB, i]
            jii = jw / dt - rw * lw[LW_DFDO, i]
            lw[LW_R, i] = ri
            lw[LW_J, i] = jii
            j00 -= lw[LW_DFDO, i] * (-rw * lw[LW_DFDV, i]) / jii
            rhs0 += lw[LW_DFDO, i] * ri / jii
        dv = rhs0 / j00
        v += dv
        step = abs(dv)
        changed = False
        for i in range(4):
            if lw[LW_LOCKED, i] == 1.0:
                if jw * omega_old[i] / dt + rw * lw[LW_F, i] > wh[W_TB, i]:
                    lw[LW_LOCKED, i] = 0.0      # adhesion overcomes the brake: the wheel turns again
                    changed = True
                continue
            dom = (-lw[LW_R, i] + rw * lw[LW_DFDV, i] * dv) / lw[LW_J, i]
            lw[LW_OMEGA, i] += dom
            if lw[LW_OMEGA, i] <= 0.0:
                lw[LW_OMEGA, i] = 0.0          # the brake holds the wheel: locked
                lw[LW_LOCKED, i] = 1.0
                changed = True
            step = max(step, abs(dom) * rw)
        converged = step <= par[P_VTOL] * max(1.0, abs(v)) and not changed
    sc[S_V] = v
    sc[S_A] = -(sum_f + fr) / mt                                               # (15)
    sc[S_FR] = fr
    for i in range(4):
        om = lw[LW_OMEGA, i]
        wh[W_OMEGA, i] = om
        wh[W_F, i] = lw[LW_F, i]
        wh[W_SLIP, i] = v - rw * om
        wh[W_CREEP, i] = (v - rw * om) / (v if v > vreg else vreg)
    return it


@njit(cache=True)
def braking_advance(n_steps, sc, wh, zt, zdt, zddt, u, ud, udd,
                    mt_mat, ct_mat, kt_inv,
                    mband_t, c0, c1, k0, k1, k2, k3, cband_t, kband, lu, wheel_dofs, gcols, gmat,
                    par, rail_starts, rail_table, profile, spacing, r_wheel,
                    work_t, rhs_t, ustar, work_u, lw):
    """Advance the coupled train-track system by up to n_steps Newmark steps (docs/physics.md sections 2-6).

    State in place: sc (scalars), wh (per-wheel rows), train (zt, zdt, zddt), track (u, ud, udd).
    Per step: the track's history solve (one banded back-substitution), the train's, then the
    4 x 4 Hertz problem through the precomputed flexibilities, then the backward-Euler
    longitudinal step with the new loads. The pitch forcing of eqs (2), (5), (6) uses the
    deceleration and adhesion forces of the previous step (staggered coupling, O(dt)).
    Returns (status, steps done).
    """
    dt = par[P_DT]
    gamma = par[P_GAMMA]
    beta = par[P_BETA]
    kh = par[P_KH]
    a0, a1, a2, a3, a4, a5 = newmark_constants(dt, gamma, beta)
    track = int(par[P_TRACK])        # 0 rigid, 1 MEM
    nt = N_TRAIN_VERTICAL
    n = u.shape[0]
    ystar = np.empty(4)
    dmat = np.empty((4, 4))
    jac = np.empty((4, 4))
    rhs4 = np.empty(4)
    fc_try = np.empty(4)
    omega_old = np.empty(4)
    zt_new = np.empty(nt)
    fc_limit = par[P_FC_LIMIT]
    for step in range(n_steps):
        t_old = sc[S_T]
        v_old = sc[S_V]
        a_old = sc[S_A]
        s_old = sc[S_S]
        s_pred = s_old + dt * v_old + 0.5 * dt * dt * a_old
        # --- train history and forcing (previous a, f, Fr: staggered coupling)
        _train_forcing(par, a_old, sc[S_FR], wh[W_F], rhs_t)
        for i in range(nt):
            work_t[i] = a0 * zt[i] + a2 * zdt[i] + a3 * zddt[i]
        _dense_matvec_add(mt_mat, work_t, rhs_t)
        for i in range(nt):
            work_t[i] = a1 * zt[i] + a4 * zdt[i] + a5 * zddt[i]
        _dense_matvec_add(ct_mat, work_t, rhs_t)
        for i in range(nt):
            zt_new[i] = 0.0
        _dense_matvec_add(kt_inv, rhs_t, zt_new)
        # --- track history solve: ustar = K_eff^-1 (history terms)
        if track == 1:
            newmark_history_band(mband_t, cband_t, u, ud, udd, work_u, ustar, a0, a1, a2, a3, a4, a5)
            band_solve(lu, ustar)
        # --- contact: y = yr* + yt - uw* - (G + H) Fc
        for i in range(4):
            yr = ustar[wheel_dofs[i]] if track == 1 else 0.0
            ystar[i] = yr + irregularity_at(s_pred + r_wheel[i], profile, spacing) - zt_new[TV_W0 + i]
            for j in range(4):
                dmat[i, j] = kt_inv[TV_W0 + i, TV_W0 + j] + (gmat[i, j] if track == 1 else 0.0)
            fc_try[i] = wh[W_FC, i]
        its = solve_hertz(ystar, dmat, kh, fc_try, par[P_TOL], int(par[P_MAXIT]), jac, rhs4)
        if its < 0:
            return ST_NO_CONVERGENCE, step
        for i in range(4):
            wh[W_FC, i] = fc_try[i]
            omega_old[i] = wh[W_OMEGA, i]
        # --- finish the vertical Newmark steps with the contact forces
        for j in range(4):
            fcj = fc_try[j]
            for i in range(nt):
                zt_new[i] += kt_inv[i, TV_W0 + j] * fcj
        newmark_update(zt, zdt, zddt, zt_new, dt, gamma, a0, a2, a3)
        if track == 1:
            # u_new = ustar - sum_j Fc_j g_j, fused with the Newmark update of the rail
            f0, f1, f2, f3 = fc_try[0], fc_try[1], fc_try[2], fc_try[3]
            for i in range(n):
                un = ustar[i] - (gcols[0, i] * f0 + gcols[1, i] * f1 + gcols[2, i] * f2 + gcols[3, i] * f3)
                acc = a0 * (un - u[i]) - a2 * ud[i] - a3 * udd[i]
                ud[i] += dt * ((1.0 - gamma) * udd[i] + gamma * acc)
                udd[i] = acc
                u[i] = un
        # --- brake actuator: first-order lag (exact for a step input) and optional rate limit
        for i in range(4):
            change = (wh[W_TCMD, i] - wh[W_TB, i]) * par[P_LAG]
            if par[P_RATE] > 0.0:
                lim = par[P_RATE] * dt
                change = min(max(change, -lim), lim)
            wh[W_TB, i] = max(wh[W_TB, i] + change, 0.0)
        # --- longitudinal: eqs (11)-(15), backward Euler with the new loads
        if par[P_HOLD] == 1.0:
            # run-in before braking: steady running, no longitudinal forces
            sc[S_A] = 0.0
            sc[S_FR] = 0.0
            for i in range(4):
                wh[W_OMEGA, i] = v_old / par[P_RW]
                wh[W_F, i] = 0.0
                wh[W_SLIP, i] = 0.0
                wh[W_CREEP, i] = 0.0
        else:
            solve_longitudinal(sc, wh, lw, par, rail_starts, rail_table, r_wheel, v_old, omega_old, s_pred)
        v_new = sc[S_V]
        sc[S_S] = s_old + 0.5 * dt * (v_old + v_new)
        sc[S_T] = t_old + dt
        sc[S_STEPS] += 1.0
        # --- bookkeeping: peaks, lock onsets, time locked, the lock cut-off
        for i in range(4):
            wh[W_YR, i] = u[wheel_dofs[i]] if track == 1 else 0.0
            wh[W_UW, i] = zt[TV_W0 + i]
            if wh[W_FC, i] > wh[W_PEAK_FC, i]:
                wh[W_PEAK_FC, i] = wh[W_FC, i]
            excess = abs(wh[W_CREEP, i]) - par[P_CREEP_ALLOW]
            if excess > 0.0:
                wh[W_CREEP_EXCESS, i] += excess * dt
            now_locked = wh[W_OMEGA, i] == 0.0
            if now_locked:
                if wh[W_LOCKED, i] == 0.0:
                    wh[W_LOCK_ONSET, i] = sc[S_T]
                wh[W_LOCKED_TIME, i] += dt
                wh[W_LOCKED, i] = 1.0
                # sliding: the first lock that lasts sliding_min_duration_s with the train above the cut-off
                if (wh[W_SLIDE_ONSET, i] < 0.0 and v_new > par[P_VCUT]
                        and sc[S_T] - wh[W_LOCK_ONSET, i] + dt >= par[P_SLIDE_MIN] - 0.5 * dt):
                    wh[W_SLIDE_ONSET, i] = wh[W_LOCK_ONSET, i]
            else:
                wh[W_LOCKED, i] = 0.0
        if sc[S_CUT_PASSED] == 0.0 and v_new <= par[P_VCUT]:
            sc[S_CUT_PASSED] = 1.0
        # --- divergence: a non-finite or unphysical state stops the run with a status
        bad = not (math.isfinite(v_new) and math.isfinite(sc[S_A]) and v_new < par[P_VMAX])
        for i in range(4):
            if not (math.isfinite(wh[W_FC, i]) and math.isfinite(wh[W_OMEGA, i])
                    and math.isfinite(zt[TV_W0 + i]) and wh[W_FC, i] < fc_limit
                    and abs(zt[TV_W0 + i]) < 0.05):
                bad = True
        if bad:
            return ST_DIVERGED, step + 1
        # --- the stop: v below the stop speed, the rest extrapolated at the current deceleration
        if v_new <= par[P_VSTOP]:
            decel = max(-sc[S_A], 1e-6)
            sc[S_STOP_T] = sc[S_T] + max(v_new, 0.0) / decel
            sc[S_STOP_S] = sc[S_S] + max(v_new, 0.0) ** 2 / (2.0 * decel)
            return ST_STOPPED, step + 1
        # --- the track matrices follow the speed: rebuild when it has moved past the tolerance
        if track == 1 and abs(v_new - sc[S_VREF]) > par[P_REFACTOR]:
            refactor_track(mband_t, c0, c1, k0, k1, k2, k3, v_new, sc[S_A], a0, a1, cband_t, kband, lu,
                           wheel_dofs, gcols, gmat)
            sc[S_VREF] = v_new
    return ST_OK, n_steps


@njit(cache=True, parallel=True)
def braking_advance_batch(order, n_steps, status, steps_done, sc, wh, zt, zdt, zddt, u, ud, udd,
                          mt_mat, ct_mat, kt_inv,
                          mband_t, c0, c1, k0, k1, k2, k3, cband_t, kband, lu, wheel_dofs, gcols, gmat,
                          par, rail_starts, rail_table, profile, profile_len, spacing, r_wheel,
                          work_t, rhs_t, ustar, work_u, lw):
    """:func:`braking_advance` for a batch of B trains, in parallel over the trains (numba prange).

    Every per-train array carries a leading train axis (B, ...); the model arrays (train matrices,
    the speed-independent track parts, the wheel DOFs and offsets) are shared. Only the trains
    listed in ``order`` advance (the others cost nothing); the loop runs over that list, so that
    the threads share the active trains evenly wherever they sit in the batch. Rail tables are padded (starts with +inf, so
    a padded stretch is never entered) and profiles are padded too: train b uses
    ``profile[b, :profile_len[b]]``. ``status[b]`` and ``steps_done[b]`` receive what
    :func:`braking_advance` returns for train b.
    """
    for j in prange(order.shape[0]):
        b = order[j]
        st, k = braking_advance(
            n_steps, sc[b], wh[b], zt[b], zdt[b], zddt[b], u[b], ud[b], udd[b], mt_mat, ct_mat, kt_inv,
            mband_t, c0, c1, k0, k1, k2, k3, cband_t[b], kband[b], lu[b], wheel_dofs, gcols[b], gmat[b],
            par[b], rail_starts[b], rail_table[b], profile[b, :profile_len[b]], spacing[b], r_wheel,
            work_t[b], rhs_t[b], ustar[b], work_u[b], lw[b])
        status[b] = st
        steps_done[b] = k


def set_threads(n: int | None) -> int:
    """Set the number of threads of the parallel kernels (None: every core numba sees); returns it."""
    top = numba.config.NUMBA_NUM_THREADS
    k = top if n is None else int(n)
    if not 1 <= k <= top:
        raise ValueError(f"num_threads = {n!r} is outside the allowed range [1, {top}] (the cores numba sees)")
    numba.set_num_threads(k)
    return k


def max_threads() -> int:
    """The number of threads numba can use on this machine (``NUMBA_NUM_THREADS``)."""
    return int(numba.config.NUMBA_NUM_THREADS)


# ---------------------------------------------------------------- track under moving point loads


@njit(cache=True)
def _hermite_shape(xi, length, out):
    out[0] = 1.0 - 3.0 * xi * xi + 2.0 * xi ** 3
    out[1] = length * (xi - 2.0 * xi * xi + xi ** 3)
    out[2] = 3.0 * xi * xi - 2.0 * xi ** 3
    out[3] = length * (-xi * xi + xi ** 3)


@njit(cache=True)
def moving_load_advance(n_steps, dt, gamma, beta, v0, acc, fem, mband_t, c0, c1, k0, k1, k2, k3, cband_t, kband,
                        lu, load_dofs, gcols, gmat, loads, offsets, x_first_node, element_m, u, ud, udd, work,
                        rhs, refactor_tol, clock):
    """Newmark steps of the rail alone under constant point loads moving at v(t) = v0 + acc t.

    MEM (fem = False): loads at the mesh nodes ``load_dofs`` of the convected mesh; the speed
    dependent matrices are rebuilt when v has moved by more than ``refactor_tol`` since the last
    factorisation. FEM (fem = True): a fixed uniform mesh; each load is spread over the element it
    is on by the Hermite shape functions. ``clock = [t, s, v_ref]`` is advanced in place.
    """
    a0, a1, a2, a3, a4, a5 = newmark_constants(dt, gamma, beta)
    nshape = np.empty(4)
    n = u.shape[0]
    for step in range(n_steps):
        t = clock[0] + dt
        v = v0 + acc * t
        if v < 0.0:
            v = 0.0
        t_move = t if v > 0.0 or acc == 0.0 else -v0 / acc
        s = v0 * t_move + 0.5 * acc * t_move * t_move
        newmark_history_band(mband_t, cband_t, u, ud, udd, work, rhs, a0, a1, a2, a3, a4, a5)
        for j in range(loads.shape[0]):
            if fem:
                x = s + offsets[j] - x_first_node
                e = int(math.floor(x / element_m))
                xi = x / element_m - e
                _hermite_shape(xi, element_m, nshape)
                for q in range(4):
                    dof = 2 * e + q - 2
                    if 0 <= dof < n:
                        rhs[dof] -= loads[j] * nshape[q]
            else:
                rhs[load_dofs[j]] -= loads[j]
        band_solve(lu, rhs)
        newmark_update(u, ud, udd, rhs, dt, gamma, a0, a2, a3)
        clock[0] = t
        clock[1] = s
        if not fem and abs(v - clock[2]) > refactor_tol:
            refactor_track(mband_t, c0, c1, k0, k1, k2, k3, v, acc, a0, a1, cband_t, kband, lu, load_dofs, gcols, gmat)
            clock[2] = v
