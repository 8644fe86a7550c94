"""The track alone under constant moving point loads: the MEM against a long fixed-frame FEM.

The paper's verification case (its Fig. 3): loads decelerating from 70 m/s at 3 m/s^2, the rail
deflection around them compared after 9 s; the MEM over 68.5 m, the FEM over 1278.5 m plus 25 m
ends. Both start from the steady moving-load state at the initial speed (``start="steady"``) or
from the static deflection at rest in the moving frame (``start="rest"``, a transient test).
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass
from types import SimpleNamespace
from typing import Any, Sequence

import numpy as np

from . import kernels
from .layout import BANDW, HALF, LU_WIDTH
from .model import BeamMesh, assemble_track_matrices, mem_mesh, uniform_mesh
from .params import NumericsParams, TrackParams, _check_range
from .simulator import BETA, GAMMA

__all__ = ["MovingLoadResult", "simulate_moving_loads", "MOVING_LOAD_OPTIONS"]

MOVING_LOAD_OPTIONS = frozenset(f.name for cls in (TrackParams, NumericsParams) for f in dataclasses.fields(cls))
"""The options simulate_moving_loads takes: the track's and the numerics' fields."""


@dataclass
class MovingLoadResult:
    """Rail deflection around the loads at the end of a moving-load run (m, upward positive)."""

    track: str
    r_m: np.ndarray
    deflection_m: np.ndarray
    final_speed_mps: float
    travel_m: float
    duration_s: float
    steps: int
    n_dof: int
    wall_time_s: float

    @property
    def us_per_step(self) -> float:
        return 1e6 * self.wall_time_s / max(self.steps, 1)

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["r_m"] = self.r_m.tolist()
        d["deflection_m"] = self.deflection_m.tolist()
        return d


def _split_options(options: dict[str, Any]) -> tuple[TrackParams, NumericsParams]:
    track_fields = {f.name for f in dataclasses.fields(TrackParams)}
    num_fields = {f.name for f in dataclasses.fields(NumericsParams)}
    tr, nu = {}, {}
    for k, v in options.items():
        if k in track_fields:
            tr[k] = v
        elif k in num_fields:
            nu[k] = v
        else:
            raise TypeError(f"unknown option {k!r}; known: {', '.join(sorted(track_fields | num_fields))}")
    return TrackParams(**tr), NumericsParams(**nu)


def _steady_profile(mats, v: float, load_dofs: np.ndarray, loads: np.ndarray, n: int) -> np.ndarray:
    """Steady state in the moving frame: K(v, 0) Y = F (banded solve)."""
    f = np.zeros(n)
    f[load_dofs] -= loads
    return mats.solve_stiffness(v, 0.0, f)


def _node_curvature(mesh: BeamMesh, u: np.ndarray) -> np.ndarray:
    """Y'' at the nodes (average of the two elements meeting there), full node numbering."""
    full = np.concatenate([[0.0, 0.0], u, [0.0, 0.0]])
    nn = mesh.nodes_m.size
    acc = np.zeros(nn)
    cnt = np.zeros(nn)
    for e in range(nn - 1):
        length = mesh.nodes_m[e + 1] - mesh.nodes_m[e]
        w = full[2 * e:2 * e + 4]
        left = np.array([-6 / length**2, -4 / length, 6 / length**2, -2 / length]) @ w
        right = np.array([6 / length**2, 2 / length, -6 / length**2, 4 / length]) @ w
        acc[e] += left
        cnt[e] += 1
        acc[e + 1] += right
        cnt[e + 1] += 1
    return acc / cnt


def simulate_moving_loads(loads_n: Sequence[float], offsets_m: Sequence[float], initial_speed_mps: float,
                          deceleration_mps2: float = 0.0, duration_s: float = 9.0, track: str = "mem",
                          start: str = "steady", window_m: float = 10.0, **options: Any) -> MovingLoadResult:
    """Rail under constant point loads (N, downward) at offsets r (m) moving at v0 - d t.

    track: "mem" (convected mesh, mesh_length_m) or "fem" (fixed mesh of fem_length_m plus
    fem_end_length_m at each end, uniform fine_element_m elements). options: TrackParams and
    NumericsParams fields by name. Returns the deflection at r in [min r - window, max r + window].
    """
    loads = np.asarray(loads_n, dtype=np.float64).ravel()
    offsets = np.asarray(offsets_m, dtype=np.float64).ravel()
    if loads.size == 0 or loads.shape != offsets.shape:
        raise ValueError(f"loads_n and offsets_m must be non-empty and of equal length ({loads.size} vs {offsets.size})")
    if not (np.all(np.isfinite(loads)) and np.all(np.isfinite(offsets))):
        raise ValueError("loads_n and offsets_m must be finite")
    if track not in ("mem", "fem"):
        raise ValueError(f"track = {track!r}: must be 'mem' or 'fem'")
    if start not in ("steady", "rest"):
        raise ValueError(f"start = {start!r}: must be 'steady' or 'rest'")
    args = SimpleNamespace(initial_speed_mps=initial_speed_mps, deceleration_mps2=deceleration_mps2,
                           duration_s=duration_s)
    _check_range(args, "initial_speed_mps", 0.0, 500.0)
    _check_range(args, "deceleration_mps2", 0.0, 20.0)
    _check_range(args, "duration_s", 0.0, 1e4, low_open=True)
    trp, num = _split_options(dict(options))
    v0, acc = float(initial_speed_mps), -float(deceleration_mps2)
    if v0 >= 0.9 * trp.critical_speed:
        raise ValueError(f"initial_speed_mps = {v0!r} must be below 0.9 x the critical speed {trp.critical_speed:.1f} m/s")
    dt = num.time_step_s
    n_steps = num.steps(duration_s)
    h = num.fine_element_m
    # the MEM mesh (also gives the steady initial state for both tracks)
    if track == "mem":
        mesh = mem_mesh(num, tuple(offsets))
        x_first = 0.0
    else:
        span = (offsets.max() - offsets.min())
        t_move = duration_s if acc == 0 or v0 + acc * duration_s > 0 else -v0 / acc
        travel = v0 * t_move + 0.5 * acc * t_move**2
        if travel + span + 2 * window_m > num.fem_length_m:
            raise ValueError(f"fem_length_m = {num.fem_length_m!r} is too short for a travel of {travel:.1f} m")
        x_first = offsets.min() - num.fem_end_length_m - window_m
        x_first = h * math.floor(x_first / h)
        mesh = uniform_mesh(x_first, x_first + num.fem_length_m + 2 * num.fem_end_length_m, h)
    mats = assemble_track_matrices(trp, mesh)
    n = mesh.n_dof
    load_dofs = np.array([mesh.w_dof(mesh.node_index(r)) for r in offsets], dtype=np.int64)
    v_start = v0 if start == "steady" else 0.0
    y0 = _steady_profile(mats, v_start, load_dofs, loads, n)
    u = y0.copy()
    ud = np.zeros(n)
    if track == "fem" and v0 > 0:
        # fixed-frame state of a profile convected at v0: y_t = -v0 Y_r
        curv = _node_curvature(mesh, y0)
        full = np.concatenate([[0.0, 0.0], y0, [0.0, 0.0]])
        vel = np.zeros_like(full)
        vel[0::2] = -v0 * full[1::2]
        vel[1::2] = -v0 * curv
        ud = vel[2:-2].copy()
    a0, a1, *_ = kernels.newmark_constants(dt, GAMMA, BETA)
    v_mat = v0 if track == "mem" else 0.0
    a_mat = acc if track == "mem" else 0.0
    kband, lu = np.zeros((n, BANDW)), np.zeros((n, LU_WIDTH))
    cband = np.zeros((BANDW, n))                     # diagonal-major, as the kernels read C and M
    m_t = np.ascontiguousarray(mats.m.T)
    gcols = np.zeros((loads.size, n))
    gmat = np.zeros((loads.size, loads.size))
    fem = track == "fem"
    zeros = np.zeros((n, BANDW))
    c1, k1, k2, k3 = (zeros, zeros, zeros, zeros) if fem else (mats.c1, mats.k1, mats.k2, mats.k3)
    kernels.refactor_track(m_t, mats.c0, c1, mats.k0, k1, k2, k3, v_mat, a_mat, a0, a1, cband, kband, lu,
                           load_dofs, gcols, gmat)
    # initial acceleration from the equations of motion
    # (at t = 0 the loads sit on nodes in both meshes)
    f0 = np.zeros(n)
    f0[load_dofs] -= loads
    udd = _banded_mass_solve(mats.m, f0 - _band_mv(np.ascontiguousarray(cband.T), ud) - _band_mv(kband, u))
    clock = np.array([0.0, 0.0, v_mat])
    work, rhs = np.zeros((2, n + 2 * HALF)), np.zeros(n)
    # compile outside the timed region
    kernels.moving_load_advance(0, dt, GAMMA, BETA, v0, acc, fem, m_t, mats.c0, c1, mats.k0, k1, k2, k3, cband,
                                kband, lu, load_dofs, gcols, gmat, loads, offsets, x_first, h, u, ud, udd, work,
                                rhs, num.speed_refactor_tolerance_mps, clock)
    t0 = time.perf_counter()
    kernels.moving_load_advance(n_steps, dt, GAMMA, BETA, v0, acc, fem, m_t, mats.c0, c1, mats.k0, k1, k2, k3,
                                cband, kband, lu, load_dofs, gcols, gmat, loads, offsets, x_first, h, u, ud, udd,
                                work, rhs, num.speed_refactor_tolerance_mps, clock)
    wall = time.perf_counter() - t0
    if not np.all(np.isfinite(u)):
        raise RuntimeError(f"the {track} moving-load run diverged before t = {clock[0]:.4f} s")
    r = np.arange(offsets.min() - window_m, offsets.max() + window_m + 1e-9, 0.05)
    s_end = float(clock[1])
    defl = mesh.deflection(u, r if not fem else s_end + r)
    return MovingLoadResult(track=track, r_m=r, deflection_m=defl, final_speed_mps=max(v0 + acc * duration_s, 0.0),
                            travel_m=s_end, duration_s=n_steps * dt, steps=n_steps, n_dof=n, wall_time_s=wall)


def _band_mv(band: np.ndarray, x: np.ndarray) -> np.ndarray:
    out = np.zeros_like(x)
    kernels.band_matvec(band, x, out, 1.0, False)
    return out


def _banded_mass_solve(mband: np.ndarray, b: np.ndarray) -> np.ndarray:
    lu = mband.copy()
    kernels.band_lu(lu)
    x = b.copy()
    kernels.band_solve(lu, x)
    return x


def steady_profile(loads_n: Sequence[float], offsets_m: Sequence[float], speed_mps: float,
                   r_m: np.ndarray | None = None, **options: Any) -> tuple[np.ndarray, np.ndarray]:
    """Steady deflection of the MEM mesh under loads moving at constant speed: K(v, 0) Y = F.

    Returns (r, deflection) at the mesh nodes, or Hermite-interpolated at ``r_m``.
    """
    loads = np.asarray(loads_n, dtype=np.float64).ravel()
    offsets = np.asarray(offsets_m, dtype=np.float64).ravel()
    trp, num = _split_options(dict(options))
    mesh = mem_mesh(num, tuple(offsets))
    mats = assemble_track_matrices(trp, mesh)
    dofs = np.array([mesh.w_dof(mesh.node_index(r)) for r in offsets], dtype=np.int64)
    u = _steady_profile(mats, float(speed_mps), dofs, loads, mesh.n_dof)
    if r_m is None:
        return mesh.nodes_m[1:-1].copy(), u[0::2].copy()
    r = np.asarray(r_m, dtype=np.float64)
    return r, mesh.deflection(u, r)
