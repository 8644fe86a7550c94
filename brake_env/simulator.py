"""The simulator facade: reset / advance / read-only state, and braking runs with results.

Pure Python around the kernels: one numba call per ``advance`` (all Newmark steps of a control
interval), SI units at the boundary.
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

import numpy as np

from . import kernels
from .layout import (
    BANDW, HALF, LU_WIDTH, N_LW, N_PARAMS, N_SCALARS, N_TRAIN_VERTICAL, N_WHEEL_ROWS, TV_W0, TRAIN_VERTICAL_NAMES,
    P_BETA, P_C0, P_CA, P_CG0, P_CV, P_DT, P_FC_LIMIT, P_G, P_GAMMA, P_H1, P_H2, P_H3, P_JW, P_KH,
    P_LONG_IT, P_M, P_MAXIT, P_MB, P_MC, P_MW, P_Q0, P_REFACTOR, P_RW, P_TOL, P_TRACK, P_VCUT,
    P_VMAX, P_VREG, P_VSTOP, P_VTOL, P_HOLD, P_LAG, P_RATE, P_CREEP_ALLOW, P_SLIDE_MIN,
    S_A, S_CUT_PASSED, S_FR, S_S, S_STEPS, S_STOP_S, S_STOP_T, S_T, S_V, S_VREF,
    ST_DIVERGED, ST_NO_CONVERGENCE, ST_STOPPED,
    W_CREEP, W_F, W_FC, W_SLIDE_ONSET, W_LOCK_ONSET, W_LOCKED, W_LOCKED_TIME, W_OMEGA, W_PEAK_FC,
    W_SLIP, W_TB, W_UW, W_YR, W_TCMD, W_CREEP_EXCESS,
)
from .model import (
    BeamMesh, TrackMatrices, assemble_track_matrices, creep_coefficient, hertz_constant, mem_mesh,
    train_forcing, train_matrices,
)
from .options import build_scenario
from .params import Scenario

__all__ = ["Simulator", "BrakingResult", "SimulationError", "SimulationDivergedError", "scenario_summary", "has_run_in",
           "simulate_braking", "validate_torques"]

GAMMA = 0.5
BETA = 0.25
LONGITUDINAL_ITERATIONS = 8


class SimulationError(RuntimeError):
    """The simulation could not continue (diverged, or a solve did not converge)."""


class SimulationDivergedError(SimulationError):
    """Raised with the time and the state where the run left the physical range."""


def validate_torques(torques_nm: Any, name: str = "torques_nm") -> np.ndarray:
    """One number (all wheels) or four numbers (wheel 1 leading) -> float64 (4,), checked.

    Brake torques are friction torques: finite and >= 0 (N m).
    """
    arr = np.asarray(torques_nm, dtype=np.float64)
    if arr.ndim == 0:
        arr = np.full(4, float(arr))
    if arr.shape != (4,):
        raise ValueError(f"{name} has shape {arr.shape}: must be one number or four (wheels 1..4)")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} = {arr.tolist()}: NaN or infinite torque; allowed range [0, inf) N m")
    if np.any(arr < 0.0):
        raise ValueError(f"{name} = {arr.tolist()}: negative torque; allowed range [0, inf) N m "
                         "(a brake cannot drive the wheel)")
    return arr


_MODEL_FIELDS = ("r_wheel", "mt_mat", "ct_mat", "kt_mat", "kt_inv", "kh", "cg0", "mesh", "track_matrices",
                 "wheel_dofs", "wheel_dofs_n", "band")
_MODELS: dict[tuple, "_Model"] = {}
_MODELS_KEPT = 8


@dataclass(frozen=True)
class _Model:
    """The read-only arrays of one (train, track, contact, numerics, track model): shared by every
    simulator of that model, so a batch of 1024 trains holds them once."""

    r_wheel: np.ndarray
    mt_mat: np.ndarray
    ct_mat: np.ndarray
    kt_mat: np.ndarray
    kt_inv: np.ndarray
    kh: float
    cg0: float
    mesh: BeamMesh | None
    track_matrices: TrackMatrices | None
    wheel_dofs: np.ndarray
    wheel_dofs_n: int           # the number of track DOFs (0 on the rigid track)
    band: dict


def _shared_model(key: tuple, sc: Scenario) -> _Model:
    """The model of ``key``, built once and kept (the last few models used)."""
    try:
        model = _MODELS.get(key)
    except TypeError:           # an unhashable custom parameter object: build it anew
        model, key = None, None
    if model is not None:
        return model
    tr, num = sc.train, sc.numerics
    r_wheel = np.array(tr.wheel_offsets, dtype=np.float64)
    mt_mat, ct_mat, kt_mat = train_matrices(tr)
    a0, a1, *_ = kernels.newmark_constants(num.time_step_s, GAMMA, BETA)
    kt_inv = np.linalg.inv(kt_mat + a0 * mt_mat + a1 * ct_mat)
    if sc.track_model == "mem":
        mesh = mem_mesh(num, tuple(r_wheel))
        tm = assemble_track_matrices(sc.track, mesh)
        wheel_dofs = np.array([mesh.w_dof(mesh.node_index(r)) for r in r_wheel], dtype=np.int64)
        n = mesh.n_dof
    else:
        mesh, tm, n = None, None, 0
        wheel_dofs = np.zeros(4, dtype=np.int64)
    z = np.zeros((n, BANDW))
    band = {k: (getattr(tm, k) if tm is not None else z.copy()) for k in ("m", "c0", "c1", "k0", "k1", "k2", "k3")}
    band["m_t"] = np.ascontiguousarray(band["m"].T)       # diagonal-major, as the kernels read M
    model = _Model(r_wheel, mt_mat, ct_mat, kt_mat, kt_inv, hertz_constant(sc.contact, tr.Rw),
                   creep_coefficient(tr.static_wheel_load, sc.contact, tr.Rw), mesh, tm, wheel_dofs, n, band)
    if key is not None:
        while len(_MODELS) >= _MODELS_KEPT:
            _MODELS.pop(next(iter(_MODELS)))
        _MODELS[key] = model
    return model


_INITIALS: dict[Scenario, dict[str, np.ndarray]] = {}
_INITIALS_KEPT = 16


def has_run_in(sc: Scenario) -> bool:
    """Whether the post-run-in state of ``sc`` is cached (a simulator of it then skips the 1 s run-in)."""
    return _cached_initial(sc) is not None


def _cached_initial(sc: Scenario) -> dict[str, np.ndarray] | None:
    """The post-run-in state of a scenario computed before (it is deterministic), or None.

    Simulators of one scenario (the trains of a batch, evaluation episodes) then skip the
    equilibrium and the 1 s run-in. The arrays are only ever copied from, never written."""
    try:
        return _INITIALS.get(sc)
    except TypeError:           # an unhashable custom parameter object
        return None


def _keep_initial(sc: Scenario, state: dict[str, np.ndarray]) -> None:
    try:
        hash(sc)
    except TypeError:
        return
    while len(_INITIALS) >= _INITIALS_KEPT:
        _INITIALS.pop(next(iter(_INITIALS)))
    _INITIALS[sc] = state


class Simulator:
    """Stepping interface to the coupled train-track model.

    >>> sim = Simulator(build_scenario(70.0, "dry", "mem"))
    >>> sim.advance(10e3, 0.01)          # all wheels, 10 kN m, one control interval
    >>> sim.speed_mps, sim.wheel_speed_rad_s

    ``advance`` runs every Newmark step of the interval inside one numba call. Properties are
    copies in SI units; wheel 1 is the leading wheel.
    """

    def __init__(self, scenario: Scenario | None = None, **options: Any) -> None:
        if scenario is not None and options:
            raise TypeError("give either a Scenario or keyword options, not both")
        self._scenario: Scenario | None = None
        self._model_key: tuple | None = None
        self._batch: tuple | None = None        # (BatchSimulator, index) once a batch owns the state arrays
        self._prepared: tuple | None = None     # (scenario, post-run-in state) computed ahead of a reset
        self._kernel_args: tuple | None = None  # the kernel's arrays, gathered on first use
        self.reset(scenario if scenario is not None else build_scenario(**options))

    # ---------------------------------------------------------------- set-up
    def reset(self, scenario: Scenario | None = None) -> None:
        """Return to t = 0 (static equilibrium at the initial speed), optionally with a new scenario."""
        if scenario is not None and scenario is not self._scenario:
            if not isinstance(scenario, Scenario):
                raise TypeError(f"scenario must be a Scenario, got {type(scenario).__name__}")
            self._build(scenario)
        self._initial_state()

    def _build(self, sc: Scenario) -> None:
        tr, num = sc.train, sc.numerics
        key = (sc.train, sc.track, sc.contact, sc.numerics, sc.track_model)
        rebuild = self._scenario is None or key != self._model_key
        if rebuild and self._batch is not None:
            raise ValueError("this simulator is train of a BatchSimulator, whose trains share one model: a new "
                             "scenario may change the speed, rail, irregularity and actuator, not the train, "
                             "track, contact, numerics or track model")
        self._scenario = sc
        self._model_key = key
        self._kernel_args = None
        dt = num.time_step_s
        if rebuild:
            self._model = _shared_model(key, sc)
            for name in _MODEL_FIELDS:
                setattr(self, name, getattr(self._model, name))
        q0 = tr.static_wheel_load
        par = np.zeros(N_PARAMS) if getattr(self, "par", None) is None else self.par   # in place: a batch views it
        par[:] = 0.0
        par[P_DT], par[P_GAMMA], par[P_BETA], par[P_KH] = dt, GAMMA, BETA, self.kh
        par[P_RW], par[P_JW], par[P_M] = tr.Rw, tr.Jw, tr.total_mass
        par[P_C0], par[P_CV], par[P_CA], par[P_G] = tr.c0, tr.cv, tr.ca, tr.g
        par[P_MC], par[P_MB], par[P_MW] = tr.mc, tr.mb, tr.mw
        par[P_H1], par[P_H2], par[P_H3] = tr.h1, tr.h2, tr.h3
        par[P_CG0], par[P_Q0] = self.cg0, q0
        par[P_VREG], par[P_VSTOP], par[P_VCUT] = (num.creep_regularisation_speed_mps, num.stop_speed_mps,
                                                  num.lock_cutoff_speed_mps)
        par[P_TOL], par[P_MAXIT], par[P_VTOL] = num.contact_tolerance_n, num.max_iterations, 1e-12
        par[P_TRACK] = 1.0 if sc.track_model == "mem" else 0.0
        par[P_FC_LIMIT] = 50.0 * q0
        par[P_LONG_IT] = LONGITUDINAL_ITERATIONS
        par[P_REFACTOR] = num.speed_refactor_tolerance_mps
        par[P_VMAX] = 1.5 * sc.initial_speed_mps + 10.0
        tau = sc.actuator.actuator_time_constant_s
        par[P_LAG] = 1.0 if tau == 0.0 else -math.expm1(-dt / tau)
        par[P_RATE] = sc.actuator.actuator_rate_limit_nm_per_s
        par[P_CREEP_ALLOW] = num.creep_allowance
        par[P_SLIDE_MIN] = num.sliding_min_duration_s
        self.par = par
        self._initial = None
        if rebuild:
            self._build_arrays(sc)

    @property
    def rail_starts(self) -> np.ndarray:
        return self._rail_arrays()[0]

    @property
    def rail_table(self) -> np.ndarray:
        return self._rail_arrays()[1]

    def _rail_arrays(self) -> tuple[np.ndarray, np.ndarray]:
        rail = self._scenario.rail
        if getattr(self, "_rail_cache", (None,))[0] is not rail:
            self._rail_cache = (rail, *rail.arrays())
        return self._rail_cache[1], self._rail_cache[2]

    @property
    def profile(self) -> np.ndarray:
        return self._scenario.irregularity.profile_m

    @property
    def spacing(self) -> float:
        return float(self._scenario.irregularity.spacing_m)

    def _build_arrays(self, sc: Scenario) -> None:
        """The per-train work arrays (the model's arrays are shared, see :func:`_shared_model`)."""
        n = self.wheel_dofs_n
        z = np.zeros((n, BANDW))
        self.cband = np.zeros((BANDW, n))              # diagonal-major (kernels.newmark_history_band)
        self.kband, self.lu = z.copy(), np.zeros((n, LU_WIDTH))
        self.gcols = np.zeros((4, n))
        self.gmat = np.zeros((4, 4))
        self.u, self.ud, self.udd = np.zeros(n), np.zeros(n), np.zeros(n)
        self.ustar, self.work_u = np.zeros(n), np.zeros((2, n + 2 * HALF))
        nt = N_TRAIN_VERTICAL
        self.zt, self.zdt, self.zddt = np.zeros(nt), np.zeros(nt), np.zeros(nt)
        self.work_t, self.rhs_t = np.zeros(nt), np.zeros(nt)
        self.sc = np.zeros(N_SCALARS)
        self.wh = np.zeros((N_WHEEL_ROWS, 4))
        self.lw = np.zeros((N_LW, 4))

    def _refactor(self, v: float, a: float) -> None:
        if self.mesh is None:
            return
        a0, a1, *_ = kernels.newmark_constants(self.par[P_DT], GAMMA, BETA)
        b = self.band
        ok = kernels.refactor_track(b["m_t"], b["c0"], b["c1"], b["k0"], b["k1"], b["k2"], b["k3"], v, a, a0, a1,
                                    self.cband, self.kband, self.lu, self.wheel_dofs, self.gcols, self.gmat)
        if not ok:
            raise SimulationError(f"the track's effective matrix is singular at v = {v!r} m/s")
        self.sc[S_VREF] = v

    def _static_equilibrium(self, v: float, s0: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Train, track and contact forces in equilibrium at t = 0 (steady state at speed v).

        Newton on the 10 train DOFs and 4 contact forces; the track enters through its steady
        flexibility at v (K(v, 0)^-1 at the wheel DOFs). Returns (zt, u_track, fc).
        """
        sc = self._scenario
        tr = sc.train
        q0 = tr.static_wheel_load
        yt = np.array([kernels.irregularity_at(s0 + r, self.profile, self.spacing) for r in self.r_wheel])
        if self.mesh is not None:
            unit = np.zeros((self.mesh.n_dof, 4))
            unit[self.wheel_dofs, np.arange(4)] = 1.0
            kinv_cols = self.track_matrices.solve_stiffness(v, 0.0, unit)
            gs = kinv_cols[self.wheel_dofs, :]
        else:
            kinv_cols = None
            gs = np.zeros((4, 4))
        fr = 0.0      # steady running: traction balances the resistance, no longitudinal forces
        a = 0.0
        fc = np.full(4, q0)
        z = np.zeros(N_TRAIN_VERTICAL)
        # wheels one static indentation below the statically deflected rail, so that the first iterate is in
        # contact: out of contact the train's stiffness alone is singular (its wheelsets float)
        z[TV_W0:TV_W0 + 4] = yt - gs @ fc - (q0 / self.kh) ** (2.0 / 3.0)
        for _ in range(100):
            yr = -gs @ fc
            y = yr + yt - z[TV_W0:TV_W0 + 4]
            yp = np.maximum(y, 0.0)
            r1 = self.kt_mat @ z - train_forcing(tr, a, fr, np.zeros(4), fc)
            r2 = fc - self.kh * yp**1.5
            jac = np.zeros((14, 14))
            jac[:10, :10] = self.kt_mat
            jac[TV_W0:TV_W0 + 4, 10:] -= np.eye(4)
            slope = 1.5 * self.kh * np.sqrt(yp)
            jac[10:, 10:] = np.eye(4) + slope[:, None] * gs
            for i in range(4):
                jac[10 + i, TV_W0 + i] = slope[i]
            dx = np.linalg.solve(jac, -np.concatenate([r1, r2]))
            z += dx[:10]
            fc += dx[10:]
            if np.max(np.abs(dx[10:])) < 1e-8 and np.max(np.abs(dx[:10])) < 1e-14:
                break
        else:
            raise SimulationError("no static equilibrium found at t = 0")
        u = -(kinv_cols @ fc) if kinv_cols is not None else np.zeros(0)
        return z, u, fc

    _STATE_ARRAYS = ("zt", "zdt", "zddt", "u", "ud", "udd", "sc", "wh", "cband", "kband", "lu", "gcols", "gmat")

    def _initial_state(self) -> None:
        """Static equilibrium, then the run-in at constant speed; the result is cached per scenario."""
        if self._initial is None and self._prepared is not None and self._prepared[0] == self._scenario:
            self._initial = self._prepared[1]       # run in ahead of time (brake_env.vector_env pre-warms)
        if self._initial is None:
            self._initial = _cached_initial(self._scenario)
        if self._initial is None:
            remaining = self.begin_run_in()
            if remaining > 0:
                try:
                    self._run_kernel(remaining)
                finally:
                    self.par[P_HOLD] = 0.0
            self._initial = self.end_run_in()
        self._prepared = None
        for k, arr in self._initial.items():
            getattr(self, k)[...] = arr
        tr = self._scenario.train
        v0 = self._scenario.initial_speed_mps
        fr = tr.total_mass * (tr.c0 + tr.cv * v0 + tr.ca * v0 * v0)
        self.sc[S_T] = 0.0
        self.sc[S_S] = 0.0
        self.sc[S_STEPS] = 0.0
        self.sc[S_V] = v0
        self.sc[S_A] = -fr / tr.total_mass
        self.sc[S_FR] = fr
        self.sc[S_CUT_PASSED] = 0.0
        self.wh[W_OMEGA] = v0 / tr.Rw
        self.wh[W_F] = 0.0
        self.wh[W_CREEP] = 0.0
        self.wh[W_SLIP] = 0.0
        self.wh[W_TB] = 0.0
        self.wh[W_TCMD] = 0.0
        self.wh[W_CREEP_EXCESS] = 0.0
        self.wh[W_PEAK_FC] = self.wh[W_FC]
        self.wh[W_LOCKED_TIME] = 0.0
        self.wh[W_LOCK_ONSET] = 0.0
        self.wh[W_LOCKED] = 0.0
        self.wh[W_SLIDE_ONSET] = -1.0
        self.status = 0

    def begin_run_in(self, scenario: Scenario | None = None) -> int:
        """Set up the static equilibrium of ``scenario`` (default: the current one) at the start of its
        run-in and hold the train at constant speed; returns the run-in's number of time steps.

        The run-in then advances as ordinary kernel steps (in one call or many, alone or in a
        batch: the same arithmetic), and :meth:`end_run_in` takes the resulting state."""
        if scenario is not None and scenario is not self._scenario:
            if not isinstance(scenario, Scenario):
                raise TypeError(f"scenario must be a Scenario, got {type(scenario).__name__}")
            self._build(scenario)
        run_in = self._scenario.numerics.run_in_s
        n = self._scenario.numerics.steps(run_in) if run_in > 0 else 0
        v0 = self._scenario.initial_speed_mps
        s0 = -v0 * n * self.par[P_DT] if n > 0 else 0.0
        self._equilibrium_state(s0)          # braking then starts at the fixed-frame origin x = 0
        self.status = 0
        self.par[P_HOLD] = 1.0 if n > 0 else 0.0
        return n

    def end_run_in(self) -> dict[str, np.ndarray]:
        """The post-run-in state (a copy), kept in the per-scenario cache."""
        self.par[P_HOLD] = 0.0
        state = {k: getattr(self, k).copy() for k in self._STATE_ARRAYS}
        _keep_initial(self._scenario, state)
        return state

    def _equilibrium_state(self, s0: float) -> None:
        sc = self._scenario
        v0 = sc.initial_speed_mps
        tr = sc.train
        z, u, fc = self._static_equilibrium(v0, s0)
        self.zt[:] = z
        self.zdt[:] = 0.0
        self.zddt[:] = np.linalg.solve(self.mt_mat, train_forcing(tr, 0.0, 0.0, np.zeros(4), fc) - self.kt_mat @ z)
        self.u[:] = u
        self.ud[:] = 0.0
        self.udd[:] = 0.0   # steady state in the moving frame
        self.sc[:] = 0.0
        self.sc[S_V] = v0
        self.sc[S_S] = s0
        self.wh[:] = 0.0
        self.wh[W_OMEGA] = v0 / tr.Rw
        self.wh[W_FC] = fc
        self.wh[W_UW] = z[TV_W0:TV_W0 + 4]
        if self.mesh is not None:
            self.wh[W_YR] = u[self.wheel_dofs]
        self._refactor(v0, 0.0)

    # ---------------------------------------------------------------- stepping
    def advance(self, torques_nm: Any, duration_s: float) -> bool:
        """Command brake torques (one number or four, N m, >= 0) for duration_s; True once stopped.

        The actuator (``ActuatorParams``) turns the command into the applied torque at every time
        step; with no lag they are equal. The duration is rounded to a whole number of time steps. Raises SimulationDivergedError
        with the time and state where the run left the physical range.
        """
        tb = validate_torques(torques_nm)
        if not (math.isfinite(duration_s) and duration_s > 0):
            raise ValueError(f"duration_s = {duration_s!r} is outside the allowed range (0, inf) s")
        return self.advance_steps(tb, self._scenario.numerics.steps(duration_s))

    def advance_steps(self, tb: np.ndarray, n_steps: int) -> bool:
        """:meth:`advance` for torques already validated by :func:`validate_torques` (float64 (4,), >= 0)
        and a number of time steps: the environment's fast path."""
        if self.stopped:
            return True
        self.wh[W_TCMD] = tb
        self._after_kernel(self._run_kernel(n_steps), tb)
        return self.stopped

    def _after_kernel(self, status: int, tb: np.ndarray, who: str = "") -> None:
        """Take the kernel's status: raise on divergence with the time and the state, note the stop."""
        if status == ST_DIVERGED or status == ST_NO_CONVERGENCE:
            what = "diverged" if status == ST_DIVERGED else "lost convergence of the contact solve"
            raise SimulationDivergedError(
                f"{who}the simulation {what} at t = {self.time_s:.5f} s: speed {self.speed_mps:.4g} m/s, "
                f"travel {self.travel_m:.4g} m, wheel speeds {np.round(self.wheel_speed_rad_s, 4).tolist()} rad/s, "
                f"contact forces {np.round(self.contact_force_n, 1).tolist()} N, "
                f"wheel displacements {self.wh[W_UW].tolist()} m, torques {tb.tolist()} N m")
        if status == ST_STOPPED:
            self.status = ST_STOPPED

    def _run_kernel(self, n_steps: int) -> int:
        args = self._kernel_args
        if args is None:
            args = self._kernel_args = self._gather_kernel_args()
        status, _ = kernels.braking_advance(n_steps, *args)
        return int(status)

    def _gather_kernel_args(self) -> tuple:
        """The arrays :func:`kernels.braking_advance` works on, gathered once: they change in place, and
        ``_kernel_args`` is cleared wherever one is rebound (a new scenario, a batch adopting the train)."""
        b = self.band
        return (self.sc, self.wh, self.zt, self.zdt, self.zddt, self.u, self.ud, self.udd,
                self.mt_mat, self.ct_mat, self.kt_inv,
                b["m_t"], b["c0"], b["c1"], b["k0"], b["k1"], b["k2"], b["k3"], self.cband, self.kband, self.lu,
                self.wheel_dofs, self.gcols, self.gmat,
                self.par, self.rail_starts, self.rail_table, self.profile, self.spacing, self.r_wheel,
                self.work_t, self.rhs_t, self.ustar, self.work_u, self.lw)

    # ---------------------------------------------------------------- read-only state
    @property
    def scenario(self) -> Scenario:
        return self._scenario

    @property
    def stopped(self) -> bool:
        return self.status == ST_STOPPED

    @property
    def time_s(self) -> float:
        return float(self.sc[S_T])

    @property
    def travel_m(self) -> float:
        return float(self.sc[S_S])

    @property
    def speed_mps(self) -> float:
        return float(max(self.sc[S_V], 0.0))

    @property
    def acceleration_mps2(self) -> float:
        return float(self.sc[S_A])

    @property
    def deceleration_mps2(self) -> float:
        return float(-self.sc[S_A])

    @property
    def running_resistance_n(self) -> float:
        return float(self.sc[S_FR])

    @property
    def steps_done(self) -> int:
        return int(self.sc[S_STEPS])

    @property
    def braking_time_s(self) -> float | None:
        return float(self.sc[S_STOP_T]) if self.stopped else None

    @property
    def braking_distance_m(self) -> float | None:
        return float(self.sc[S_STOP_S]) if self.stopped else None

    def _row(self, row: int) -> np.ndarray:
        return self.wh[row].copy()

    @property
    def wheel_speed_rad_s(self) -> np.ndarray:
        return self._row(W_OMEGA)

    @property
    def creep(self) -> np.ndarray:
        return self._row(W_CREEP)

    @property
    def slip_velocity_mps(self) -> np.ndarray:
        return self._row(W_SLIP)

    @property
    def contact_force_n(self) -> np.ndarray:
        return self._row(W_FC)

    @property
    def adhesion_force_n(self) -> np.ndarray:
        return self._row(W_F)

    @property
    def torque_nm(self) -> np.ndarray:
        """Applied brake torques (N m), after the actuator."""
        return self._row(W_TB)

    @property
    def commanded_torque_nm(self) -> np.ndarray:
        return self._row(W_TCMD)

    @property
    def creep_excess_s(self) -> np.ndarray:
        """Per wheel: integral of max(|creep| - creep_allowance, 0) dt since brake application (s)."""
        return self._row(W_CREEP_EXCESS)

    @property
    def locked(self) -> np.ndarray:
        return self.wh[W_LOCKED] == 1.0

    @property
    def peak_contact_force_n(self) -> np.ndarray:
        return self._row(W_PEAK_FC)

    @property
    def locked_duration_s(self) -> np.ndarray:
        return self._row(W_LOCKED_TIME)

    @property
    def lock_time_s(self) -> list[float | None]:
        """Per wheel: the onset of sliding, i.e. of the first lock that lasted ``sliding_min_duration_s``
        with the train above the lock cut-off speed (docs/physics.md section 4); None if it never slid."""
        return [float(x) if x >= 0 else None for x in self.wh[W_SLIDE_ONSET]]

    @property
    def rail_displacement_m(self) -> np.ndarray:
        return self._row(W_YR)

    @property
    def wheel_displacement_m(self) -> np.ndarray:
        return self._row(W_UW)

    @property
    def train_vertical_state(self) -> dict[str, float]:
        return {name: float(x) for name, x in zip(TRAIN_VERTICAL_NAMES, self.zt)}

    @property
    def static_wheel_load_n(self) -> float:
        return self._scenario.train.static_wheel_load

    def summary(self) -> dict[str, Any]:
        """The braking summary so far (the fields of BrakingResult.summary(), SI units)."""
        peak = self.peak_contact_force_n
        return {
            "braking_time_s": self.braking_time_s, "braking_distance_m": self.braking_distance_m,
            "lock_time_s": self.lock_time_s, "locked_duration_s": self.locked_duration_s.tolist(),
            "creep_excess_s": self.creep_excess_s.tolist(),
            "daf": (peak / self.static_wheel_load_n).tolist(), "peak_contact_force_n": peak.tolist(),
            "stopped": self.stopped, "initial_speed_mps": self._scenario.initial_speed_mps,
            "lock_cutoff_speed_mps": self._scenario.numerics.lock_cutoff_speed_mps,
            "time_s": self.time_s, "travel_m": self.travel_m,
        }


# ---------------------------------------------------------------- braking runs

SERIES_PER_WHEEL = ("wheel_speed_rad_s", "creep", "contact_force_n", "adhesion_force_n", "torque_nm")


@dataclass
class BrakingResult:
    """Summary and time series of one braking run (SI units; per-wheel arrays n x 4, wheel 1 first).

    ``lock_time_s[i]``: time from brake application to the onset of wheel i's sliding (its first lock
    that lasted ``sliding_min_duration_s`` with the train above the lock cut-off speed), or None. ``daf``: peak contact force over the static load.
    ``braking_time_s`` / ``braking_distance_m`` are None if the train did not stop within
    ``max_duration_s``.
    """

    braking_time_s: float | None
    braking_distance_m: float | None
    lock_time_s: list[float | None]
    locked_duration_s: list[float]
    creep_excess_s: list[float]
    daf: list[float]
    peak_contact_force_n: list[float]
    stopped: bool
    initial_speed_mps: float
    output_interval_s: float
    lock_cutoff_speed_mps: float
    t_s: np.ndarray
    travel_m: np.ndarray
    speed_mps: np.ndarray
    deceleration_mps2: np.ndarray
    wheel_speed_rad_s: np.ndarray
    creep: np.ndarray
    contact_force_n: np.ndarray
    adhesion_force_n: np.ndarray
    torque_nm: np.ndarray
    locked: np.ndarray
    wall_time_s: float = 0.0
    steps: int = 0
    scenario: dict = field(default_factory=dict)

    @property
    def locked_wheels(self) -> list[int]:
        """Wheel numbers (1..4) that locked for the rest of the run."""
        return [i + 1 for i, t in enumerate(self.lock_time_s) if t is not None]

    def summary(self) -> dict[str, Any]:
        keys = ("braking_time_s", "braking_distance_m", "lock_time_s", "locked_duration_s", "creep_excess_s", "daf",
                "peak_contact_force_n", "stopped", "initial_speed_mps", "lock_cutoff_speed_mps", "wall_time_s",
                "steps")
        return {k: getattr(self, k) for k in keys}

    def to_dict(self, series: bool = True) -> dict[str, Any]:
        """JSON-ready dict (time series as lists)."""
        out = self.summary()
        out["output_interval_s"] = self.output_interval_s
        out["scenario"] = self.scenario
        if series:
            for name in ("t_s", "travel_m", "speed_mps", "deceleration_mps2", *SERIES_PER_WHEEL, "locked"):
                out[name] = np.asarray(getattr(self, name)).tolist()
        return out

    def to_json(self, series: bool = True) -> str:
        return json.dumps(self.to_dict(series))


Controller = Callable[[float, Simulator], Sequence[float]]


def scenario_summary(sc: Scenario) -> dict[str, Any]:
    """Everything that defines a scenario, as plain data (a braking result's ``scenario``; a cache key's
    input), except the irregularity's profile and the rail's stretches, which are arrays."""
    irr = sc.irregularity
    return {
        "initial_speed_mps": sc.initial_speed_mps, "rail": sc.rail.label, "track": sc.track_model,
        "irregularity": {"kind": irr.kind, "amplitude_m": irr.amplitude_m, "wavelength_m": irr.wavelength_m},
        "train": dataclasses.asdict(sc.train), "track_params": dataclasses.asdict(sc.track),
        "contact": dataclasses.asdict(sc.contact), "numerics": dataclasses.asdict(sc.numerics),
    }


def run_braking(sim: Simulator, torque_nm: Any) -> BrakingResult:
    """Brake from the simulator's current (reset) state until the train stops."""
    import time

    num = sim.scenario.numerics
    controller: Controller | None = torque_nm if callable(torque_nm) else None
    fixed = None if controller is not None else validate_torques(torque_nm, "torque_nm")
    chunk_s = num.control_interval_s if controller is not None else num.output_interval_s
    every = max(1, int(round(num.output_interval_s / chunk_s)))
    if controller is not None and abs(every * chunk_s - num.output_interval_s) > 1e-9 * num.output_interval_s:
        raise ValueError(f"output_interval_s = {num.output_interval_s!r} must be a multiple of "
                         f"control_interval_s = {num.control_interval_s!r}")
    max_chunks = int(math.ceil(num.max_duration_s / chunk_s))
    rows: list[tuple] = []

    def record() -> None:
        rows.append((sim.time_s, sim.travel_m, sim.speed_mps, sim.deceleration_mps2, sim.wheel_speed_rad_s,
                     sim.creep, sim.contact_force_n, sim.adhesion_force_n, sim.torque_nm, sim.locked.copy()))

    record()
    chunk_steps = num.steps(chunk_s)
    t0 = time.perf_counter()
    for k in range(max_chunks):
        tb = fixed if controller is None else validate_torques(controller(sim.time_s, sim), "controller torque")
        done = sim.advance_steps(tb, chunk_steps)
        if done or (k + 1) % every == 0:
            record()
        if done:
            break
    wall = time.perf_counter() - t0
    cols = list(zip(*rows))
    summary = sim.summary()
    for k in ("time_s", "travel_m"):
        summary.pop(k)
    return BrakingResult(
        **summary, output_interval_s=num.output_interval_s,
        t_s=np.array(cols[0]), travel_m=np.array(cols[1]), speed_mps=np.array(cols[2]),
        deceleration_mps2=np.array(cols[3]), wheel_speed_rad_s=np.array(cols[4]), creep=np.array(cols[5]),
        contact_force_n=np.array(cols[6]), adhesion_force_n=np.array(cols[7]), torque_nm=np.array(cols[8]),
        locked=np.array(cols[9]), wall_time_s=wall, steps=sim.steps_done, scenario=scenario_summary(sim.scenario),
    )


def simulate_braking(torque_nm: Any, initial_speed_mps: float = 70.0, rail: Any = "dry", track: str = "mem",
                     **options: Any) -> BrakingResult:
    """Brake from ``initial_speed_mps`` to standstill and return the result.

    torque_nm: one number (all wheels, N m), four numbers (wheel 1 leading), or a controller
    ``(t_s, simulator) -> four torques`` called every ``control_interval_s``.
    rail: "dry", "wet", an AdhesionParams or a RailCondition (stretches along the track).
    track: "mem" (moving element method, default) or "rigid" (rail fixed).
    options: any scenario / numerics parameter by name (see ``brake_env.option_names()``).
    """
    if not callable(torque_nm):
        validate_torques(torque_nm, "torque_nm")
    sim = Simulator(build_scenario(initial_speed_mps, rail, track, **options))
    return run_braking(sim, torque_nm)
