"""From parameters to arrays: contact geometry, train matrices, beam element integrals, meshes.

Built once per scenario (pure numpy / scipy); the kernels then only combine and solve.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy import special
from scipy.optimize import brentq

from .layout import (
    BANDW, HALF, N_TRAIN_VERTICAL, TV_UC, TV_THC, TV_UBF, TV_THBF, TV_UBR, TV_THBR, TV_W0,
)
from .params import ContactParams, NumericsParams, TrackParams, TrainParams

# ---------------------------------------------------------------- contact geometry

# Kalker's linear creep coefficient c11 (Kalker's Table E.3, case a > b, g = b/a).
KALKER_G = np.array([0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0])
KALKER_NU = np.array([0.0, 0.25, 0.5])
KALKER_C11 = np.array([
    [10.7, 6.96, 5.57, 4.84, 4.37, 4.06, 3.82, 3.65, 3.51, 3.40],
    [11.7, 7.78, 6.34, 5.57, 5.10, 4.78, 4.54, 4.36, 4.22, 4.12],
    [12.9, 8.82, 7.34, 6.57, 6.11, 5.80, 5.58, 5.42, 5.30, 5.20],
])


def kalker_c11(g: float, nu: float) -> float:
    """c11 for semi-axis ratio g = b/a (0.1..1) and Poisson's ratio nu (0..0.5).

    Linear in g, and in nu through 1/c11 (the usual practice, docs/physics.md section 13).
    """
    if not 0.1 <= g <= 1.0:
        raise ValueError(f"contact ellipse ratio b/a = {g!r} is outside Kalker's table range [0.1, 1]")
    if not 0.0 <= nu <= 0.5:
        raise ValueError(f"poisson_ratio = {nu!r} is outside the allowed range [0, 0.5]")
    col = np.array([np.interp(g, KALKER_G, row) for row in KALKER_C11])
    return float(1.0 / np.interp(nu, KALKER_NU, 1.0 / col))


def hertz_constant(contact: ContactParams, wheel_radius: float) -> float:
    """KH = 2 E (Rw Rr)^(1/4) / (3 (1 - nu^2))  (N/m^1.5), docs/physics.md section 3."""
    e, nu = contact.youngs_modulus, contact.poisson_ratio
    return 2.0 * e * (wheel_radius * contact.railhead_radius) ** 0.25 / (3.0 * (1.0 - nu**2))


@dataclass(frozen=True)
class ContactEllipse:
    """Hertz ellipse at a load: semi-axes a (rolling direction) and b (m), c11, peak pressure."""

    load_n: float
    a_m: float
    b_m: float
    c11: float
    peak_pressure_pa: float


@lru_cache(maxsize=64)
def _ellipse_eccentricity(ratio_b_over_a_curv: float) -> float:
    """e^2 solving B/A = [(a/b)^2 E(e) - K(e)] / [K(e) - E(e)] (Johnson 4.2)."""
    target = ratio_b_over_a_curv

    def fun(e2: float) -> float:
        k, e = special.ellipk(e2), special.ellipe(e2)
        return (e / (1.0 - e2) - k) / (k - e) - target

    if abs(target - 1.0) < 1e-12:
        return 0.0
    if target < 1.0:
        raise ValueError("the transverse curvature must exceed the rolling curvature (a along rolling)")
    return brentq(fun, 1e-12, 1.0 - 1e-14, xtol=1e-15)


def contact_ellipse(load_n: float, contact: ContactParams, wheel_radius: float) -> ContactEllipse:
    """Hertz contact ellipse for wheel radius Rw and railhead radius Rr (docs/physics.md section 13)."""
    if not (math.isfinite(load_n) and load_n > 0):
        raise ValueError(f"load_n = {load_n!r} is outside the allowed range (0, inf)")
    curv_a = 1.0 / (2.0 * wheel_radius)
    curv_b = 1.0 / (2.0 * contact.railhead_radius)
    e_star = contact.youngs_modulus / (2.0 * (1.0 - contact.poisson_ratio**2))
    if curv_b >= curv_a:
        e2 = _ellipse_eccentricity(curv_b / curv_a)
        k, e = special.ellipk(e2), special.ellipe(e2)
        if e2 > 0.0:
            a = (3.0 * load_n * (k - e) / (2.0 * math.pi * e_star * curv_a * e2)) ** (1.0 / 3.0)
        else:   # equal curvatures: a circle, a^3 = 3 Q R / (4 E*) with 1/R = 2 A
            a = (3.0 * load_n / (8.0 * e_star * curv_a)) ** (1.0 / 3.0)
        b = a * math.sqrt(1.0 - e2)
    else:
        raise ValueError(
            f"railhead_radius = {contact.railhead_radius!r} must be below the wheel radius {wheel_radius!r} "
            "(the contact ellipse is taken longer in the rolling direction)")
    g = b / a
    c11 = contact.kalker_c11 if contact.kalker_c11 is not None else kalker_c11(g, contact.poisson_ratio)
    p0 = 3.0 * load_n / (2.0 * math.pi * a * b)
    return ContactEllipse(load_n=load_n, a_m=a, b_m=b, c11=c11, peak_pressure_pa=p0)


def creep_coefficient(load_n: float, contact: ContactParams, wheel_radius: float) -> float:
    """G pi a b c11 / 4 (N) at a load: Polach's eps = this * |c| / (Q mu)."""
    ell = contact_ellipse(load_n, contact, wheel_radius)
    return contact.shear_modulus * math.pi * ell.a_m * ell.b_m * ell.c11 / 4.0


# ---------------------------------------------------------------- train matrices, eqs (1)-(10)


def train_matrices(train: TrainParams) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(M, C, K) of the train's 10 vertical DOFs (layout.TV_*), eqs (1)-(10).

    Built from the suspension elements: each spring/damper acts on a relative displacement
    b . z and adds k b b^T; the rows reproduce eqs (1)-(10) term by term (tests check them).
    """
    n = N_TRAIN_VERTICAL
    m = np.zeros((n, n))
    c = np.zeros((n, n))
    k = np.zeros((n, n))
    for dof, mass in ((TV_UC, train.mc), (TV_THC, train.Jc), (TV_UBF, train.mb), (TV_THBF, train.Jb),
                      (TV_UBR, train.mb), (TV_THBR, train.Jb)):
        m[dof, dof] = mass
    for i in range(4):
        m[TV_W0 + i, TV_W0 + i] = train.mw

    def element(stiff: float, damp: float, terms: dict[int, float]) -> None:
        b = np.zeros(n)
        for dof, coef in terms.items():
            b[dof] += coef
        k[:] += stiff * np.outer(b, b)
        c[:] += damp * np.outer(b, b)

    # secondary suspension: bogie - (car point above it); pitch nose-down lowers the front (r > 0)
    element(train.ks, train.cs, {TV_UBF: 1.0, TV_UC: -1.0, TV_THC: train.l1})
    element(train.ks, train.cs, {TV_UBR: 1.0, TV_UC: -1.0, TV_THC: -train.l1})
    # primary suspension: wheel - (bogie point above it)
    element(train.kp, train.cp, {TV_W0 + 0: 1.0, TV_UBF: -1.0, TV_THBF: train.l2})
    element(train.kp, train.cp, {TV_W0 + 1: 1.0, TV_UBF: -1.0, TV_THBF: -train.l2})
    element(train.kp, train.cp, {TV_W0 + 2: 1.0, TV_UBR: -1.0, TV_THBR: train.l2})
    element(train.kp, train.cp, {TV_W0 + 3: 1.0, TV_UBR: -1.0, TV_THBR: -train.l2})
    return m, c, k


def train_forcing(train: TrainParams, a: float, fr: float, f: np.ndarray, fc: np.ndarray) -> np.ndarray:
    """Right-hand side of eqs (1)-(10) (numpy twin of the kernel's, used for static solves)."""
    out = np.zeros(N_TRAIN_VERTICAL)
    out[TV_UC] = -train.mc * train.g
    out[TV_THC] = -train.mc * train.h1 * a - fr * train.h1
    out[TV_UBF] = -train.mb * train.g
    out[TV_UBR] = -train.mb * train.g
    inertia = 2 * train.mw * (train.h2 + train.h3) + train.mb * train.h2
    out[TV_THBF] = inertia * a + (f[0] + f[1]) * (train.h2 + train.h3)
    out[TV_THBR] = inertia * a + (f[2] + f[3]) * (train.h2 + train.h3)
    out[TV_W0:TV_W0 + 4] = -train.mw * train.g + np.asarray(fc)
    return out


# ---------------------------------------------------------------- beam elements


def hermite_element_integrals(length: float) -> dict[str, np.ndarray]:
    """A1..A6 of docs/physics.md section 5 for a Hermite cubic element of the given length.

    A1 = int N''^T N'', A2 = int N''^T N''', A3 = int N'^T N'', A4 = int N'^T N',
    A5 = int N^T N', A6 = int N^T N (row index: test function). Exact (Gauss, 6 points).
    """
    xg, wg = np.polynomial.legendre.leggauss(6)
    xi = 0.5 * (xg + 1.0)
    w = 0.5 * wg * length
    L = length
    n0 = np.stack([1 - 3 * xi**2 + 2 * xi**3, L * (xi - 2 * xi**2 + xi**3), 3 * xi**2 - 2 * xi**3,
                   L * (-xi**2 + xi**3)])
    n1 = np.stack([(-6 * xi + 6 * xi**2) / L, 1 - 4 * xi + 3 * xi**2, (6 * xi - 6 * xi**2) / L,
                   -2 * xi + 3 * xi**2])
    n2 = np.stack([(-6 + 12 * xi) / L**2, (-4 + 6 * xi) / L, (6 - 12 * xi) / L**2, (-2 + 6 * xi) / L])
    n3 = np.stack([np.full_like(xi, 12 / L**3), np.full_like(xi, 6 / L**2), np.full_like(xi, -12 / L**3),
                   np.full_like(xi, 6 / L**2)])

    def integ(p: np.ndarray, q: np.ndarray) -> np.ndarray:
        return (p * w) @ q.T

    return {"A1": integ(n2, n2), "A2": integ(n2, n3), "A3": integ(n1, n2), "A4": integ(n1, n1),
            "A5": integ(n0, n1), "A6": integ(n0, n0)}


def hermite_shape(xi: float, length: float) -> np.ndarray:
    """Shape functions N(xi) of a Hermite element (w1, theta1, w2, theta2)."""
    L = length
    return np.array([1 - 3 * xi**2 + 2 * xi**3, L * (xi - 2 * xi**2 + xi**3), 3 * xi**2 - 2 * xi**3,
                     L * (-xi**2 + xi**3)])


@dataclass(frozen=True)
class BeamMesh:
    """Nodes of a 1-D Hermite mesh; DOFs (w, theta) per node, both ends clamped (removed)."""

    nodes_m: np.ndarray

    @property
    def n_dof(self) -> int:
        return 2 * self.nodes_m.size - 4

    def node_index(self, r: float) -> int:
        i = int(np.argmin(np.abs(self.nodes_m - r)))
        if abs(self.nodes_m[i] - r) > 1e-9:
            raise ValueError(f"no mesh node at r = {r!r} m")
        return i

    def w_dof(self, node: int) -> int:
        """Reduced index of the displacement DOF of a node (interior nodes only)."""
        if node <= 0 or node >= self.nodes_m.size - 1:
            raise ValueError(f"node {node} is on a clamped end")
        return 2 * node - 2

    def deflection(self, u: np.ndarray, r: np.ndarray) -> np.ndarray:
        """Hermite-interpolated displacement at positions r (m) from the reduced DOF vector u."""
        full = np.concatenate([[0.0, 0.0], u, [0.0, 0.0]])
        r = np.asarray(r, dtype=np.float64)
        e = np.clip(np.searchsorted(self.nodes_m, r, side="right") - 1, 0, self.nodes_m.size - 2)
        out = np.empty_like(r)
        for k, (ri, ei) in enumerate(zip(r.ravel(), e.ravel())):
            x0, x1 = self.nodes_m[ei], self.nodes_m[ei + 1]
            length = x1 - x0
            out.ravel()[k] = hermite_shape((ri - x0) / length, length) @ full[2 * ei:2 * ei + 4]
        return out


def mem_mesh(numerics: NumericsParams, key_points_m: tuple[float, ...]) -> BeamMesh:
    """MEM mesh centred on the car body: fine elements over the wheel zone, coarse outside.

    Nodes at every key point (the wheels), fine_element_m spacing over
    |r| <= fine_zone_half_length_m (widened to hold every key point), coarse_element_m (or less,
    to fit) outside, mesh_length_m in all.
    """
    half = numerics.mesh_length_m / 2.0
    h, hc = numerics.fine_element_m, numerics.coarse_element_m
    kp = np.asarray(sorted(key_points_m), dtype=np.float64)
    zone = max(numerics.fine_zone_half_length_m, float(np.max(np.abs(kp))) + 2 * h if kp.size else 0.0)
    if zone >= half - hc:
        raise ValueError(f"mesh_length_m = {numerics.mesh_length_m!r} leaves no coarse zone beyond the wheels")
    n_fine = max(1, int(math.ceil(2 * zone / h - 1e-9)))
    fine = np.linspace(-zone, zone, n_fine + 1)
    # put nodes exactly at the key points: move the nearest fine node onto each
    for p in kp:
        j = int(np.argmin(np.abs(fine - p)))
        fine[j] = p
    if np.any(np.diff(fine) <= 0.2 * h):
        raise ValueError("key points closer than the fine element size; refine fine_element_m")
    n_coarse = max(1, int(math.ceil((half - zone) / hc - 1e-9)))
    right = np.linspace(zone, half, n_coarse + 1)[1:]
    nodes = np.concatenate([-right[::-1], fine, right])
    return BeamMesh(nodes_m=nodes)


def uniform_mesh(x0: float, x1: float, element_m: float) -> BeamMesh:
    n = max(1, int(math.ceil((x1 - x0) / element_m - 1e-9)))
    return BeamMesh(nodes_m=np.linspace(x0, x1, n + 1))


@dataclass(frozen=True)
class TrackMatrices:
    """Banded parts of the MEM matrices: M; C = C0 + v C1; K = K0 + v K1 + v^2 K2 + a K3."""

    mesh: BeamMesh
    m: np.ndarray
    c0: np.ndarray
    c1: np.ndarray
    k0: np.ndarray
    k1: np.ndarray
    k2: np.ndarray
    k3: np.ndarray

    def dense(self, name: str) -> np.ndarray:
        return band_to_dense(getattr(self, name))

    def at(self, v: float, a: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Dense (M, C, K) at speed v and acceleration a (for tests on small meshes)."""
        return (self.dense("m"), self.dense("c0") + v * self.dense("c1"),
                self.dense("k0") + v * self.dense("k1") + v * v * self.dense("k2") + a * self.dense("k3"))

    def stiffness_band(self, v: float, a: float) -> np.ndarray:
        """K(v, a) in the banded layout."""
        return self.k0 + v * self.k1 + v * v * self.k2 + a * self.k3

    def solve_stiffness(self, v: float, a: float, rhs: np.ndarray) -> np.ndarray:
        """Solve K(v, a) X = rhs (steady states) with LAPACK's banded LU, partial pivoting."""
        from scipy.linalg import solve_banded

        return solve_banded((HALF, HALF), band_to_lapack(self.stiffness_band(v, a)), rhs)


def band_to_lapack(band: np.ndarray) -> np.ndarray:
    """Our rows (band[i, HALF + j - i] = A[i, j]) -> LAPACK's ab[HALF + i - j, j] = A[i, j]."""
    n = band.shape[0]
    ab = np.zeros((BANDW, n))
    for k in range(BANDW):
        d = k - HALF                     # j - i
        i = np.arange(max(0, -d), min(n, n - d))
        ab[HALF - d, i + d] = band[i, k]
    return ab


def band_to_dense(band: np.ndarray) -> np.ndarray:
    n = band.shape[0]
    out = np.zeros((n, n))
    for i in range(n):
        for k in range(BANDW):
            j = i + k - HALF
            if 0 <= j < n:
                out[i, j] = band[i, k]
    return out


def assemble_track_matrices(track: TrackParams, mesh: BeamMesh) -> TrackMatrices:
    """Assemble the MEM element matrices of docs/physics.md section 5 into banded parts.

    Me = m A6; Ce = phi EI A1 + lam A4 - 2 m v A5 + alpha A6;
    Ke = EI A1 - v phi EI A2 - v lam A3 - (m v^2 - ksm) A4 - (m a + alpha v) A5 + k A6.
    With v = a = 0 this is the ordinary fixed-frame FEM beam.
    """
    ei, m, ksm, k = track.bending_stiffness, track.rail_mass, track.shear_stiffness, track.winkler_stiffness
    alpha, phi, lam = track.foundation_damping
    n = mesh.n_dof
    parts = {name: np.zeros((n, BANDW)) for name in ("m", "c0", "c1", "k0", "k1", "k2", "k3")}
    lengths = np.diff(mesh.nodes_m)
    cache: dict[float, dict[str, np.ndarray]] = {}
    for e, length in enumerate(lengths):
        key = round(float(length), 12)
        if key not in cache:
            A = hermite_element_integrals(float(length))
            cache[key] = {
                "m": m * A["A6"],
                "c0": phi * ei * A["A1"] + lam * A["A4"] + alpha * A["A6"],
                "c1": -2.0 * m * A["A5"],
                "k0": ei * A["A1"] + ksm * A["A4"] + k * A["A6"],
                "k1": -phi * ei * A["A2"] - lam * A["A3"] - alpha * A["A5"],
                "k2": -m * A["A4"],
                "k3": -m * A["A5"],
            }
        mats = cache[key]
        dofs = [2 * e - 2 + q for q in range(4)]
        for p_loc, p in enumerate(dofs):
            if not 0 <= p < n:
                continue
            for q_loc, q in enumerate(dofs):
                if not 0 <= q < n:
                    continue
                for name, mat in mats.items():
                    parts[name][p, HALF + q - p] += mat[p_loc, q_loc]
    return TrackMatrices(mesh=mesh, **parts)


def quasi_static_wheel_loads(train: TrainParams, a: float, fr: float, f: np.ndarray) -> np.ndarray:
    """Wheel loads (N) of a train decelerating steadily, from the moment balances of eqs (2), (5), (6).

    The train is statically determinate: car on two bogies, each bogie on two wheels.
    """
    car_moment = -train.mc * train.h1 * a - fr * train.h1                 # nose-down, eq (2)
    s_front = 0.5 * (train.mc * train.g + car_moment / train.l1)
    s_rear = 0.5 * (train.mc * train.g - car_moment / train.l1)
    inertia = 2 * train.mw * (train.h2 + train.h3) + train.mb * train.h2
    loads = np.empty(4)
    for k, (s, fa, fb) in enumerate(((s_front, f[0], f[1]), (s_rear, f[2], f[3]))):
        moment = inertia * a + (train.h2 + train.h3) * (fa + fb)          # nose-down, eqs (5), (6)
        loads[2 * k] = 0.5 * (s + train.mb * train.g + moment / train.l2) + train.mw * train.g
        loads[2 * k + 1] = 0.5 * (s + train.mb * train.g - moment / train.l2) + train.mw * train.g
    return loads
