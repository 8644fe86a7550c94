"""Many trains advanced by one parallel numba call: the batched simulator.

A :class:`BatchSimulator` owns stacked state arrays with a leading train axis (B, ...). Each train
is an ordinary :class:`~brake_env.simulator.Simulator` whose state arrays are views of row b of
the stack, so set-up, resets, the run-in and every read-only property are the single-train code,
and one call of :func:`brake_env.kernels.braking_advance_batch` advances every train over the
cores, each through the same per-train kernel :func:`brake_env.kernels.braking_advance` that a
lone simulator calls. Train b therefore follows exactly the path a lone simulator would: same
inputs, same result, bit for bit (tested).

The trains of a batch share one model (train, track parameters, contact, numerics and track
model, ``"mem"`` or ``"rigid"``): a batch does not mix MEM and rigid tracks. Each train has its own
scenario otherwise: initial speed, rail condition (stretches along the track), irregularity
profile, actuator, state and stop. Trains that have stopped, or that are masked out of a call,
cost nothing.
"""

from __future__ import annotations

import math
from typing import Any, Sequence

import numpy as np

from . import kernels
from .layout import ST_OK, BANDW, HALF, LU_WIDTH, N_LW, N_PARAMS, N_SCALARS, N_TRAIN_VERTICAL, N_WHEEL_ROWS, S_V, W_LOCKED_TIME, W_TCMD
from .options import build_scenario
from .params import Scenario
from .simulator import Simulator, validate_torques

__all__ = ["BatchSimulator", "max_threads"]


def max_threads() -> int:
    """The threads a batch can run on (numba's ``NUMBA_NUM_THREADS``: every core unless set)."""
    return kernels.max_threads()


# per-train state arrays: name -> shape without the train axis (n: the track DOFs)
_PER_TRAIN = {
    "sc": lambda n: (N_SCALARS,), "wh": lambda n: (N_WHEEL_ROWS, 4), "par": lambda n: (N_PARAMS,),
    "zt": lambda n: (N_TRAIN_VERTICAL,), "zdt": lambda n: (N_TRAIN_VERTICAL,), "zddt": lambda n: (N_TRAIN_VERTICAL,),
    "work_t": lambda n: (N_TRAIN_VERTICAL,), "rhs_t": lambda n: (N_TRAIN_VERTICAL,),
    "u": lambda n: (n,), "ud": lambda n: (n,), "udd": lambda n: (n,), "ustar": lambda n: (n,),
    "work_u": lambda n: (2, n + 2 * HALF), "cband": lambda n: (BANDW, n), "kband": lambda n: (n, BANDW),
    "lu": lambda n: (n, LU_WIDTH), "gcols": lambda n: (4, n), "gmat": lambda n: (4, 4), "lw": lambda n: (N_LW, 4),
}


class BatchSimulator:
    """B trains stepped together; ``simulators[b]`` is train b as a plain :class:`Simulator`.

    >>> batch = BatchSimulator([build_scenario(v, "dry") for v in (50.0, 70.0, 90.0)])
    >>> batch.advance([[10e3] * 4] * 3, 0.01)        # one control interval, all trains at once
    >>> batch.speed_mps                                 # (3,) m/s

    ``trains``: Scenarios, or Simulators to adopt (their current state is kept). ``num_threads``:
    threads of the parallel kernel (default: every core numba sees).
    """

    def __init__(self, trains: Sequence[Scenario | Simulator], num_threads: int | None = None) -> None:
        trains = list(trains)
        if not trains:
            raise ValueError("trains is empty: a batch needs at least one scenario or simulator")
        sims = [t if isinstance(t, Simulator) else Simulator(t) for t in trains]
        for i, sim in enumerate(sims):
            if not isinstance(sim, Simulator):
                raise TypeError(f"trains[{i}] must be a Scenario or a Simulator, got {type(trains[i]).__name__}")
            if sim._batch is not None:
                raise ValueError(f"trains[{i}] already belongs to a batch")
        model = sims[0]._model
        for i, sim in enumerate(sims):
            if sim._model is not model:
                raise ValueError(
                    f"trains[{i}] has another model than trains[0]: the trains of a batch share the train, track, "
                    "contact and numerics parameters and the track model (mem or rigid); they may differ in speed, "
                    "rail, irregularity and actuator")
        self.simulators = sims
        self.size = len(sims)
        self._model = model
        self.num_threads = kernels.set_threads(num_threads) if num_threads is not None else None
        n = model.wheel_dofs_n
        b = self.size
        self._store = {name: np.zeros((b, *shape(n))) for name, shape in _PER_TRAIN.items()}
        for i, sim in enumerate(sims):
            for name, arr in self._store.items():
                arr[i] = getattr(sim, name)
                setattr(sim, name, arr[i])       # the simulator now works in row i of the stack
            sim._batch = (self, i)
            sim._kernel_args = None
        self._status = np.zeros(b, dtype=np.int64)
        self._steps = np.zeros(b, dtype=np.int64)
        self._active = np.zeros(b, dtype=np.bool_)
        self._sources: list[Any] = [None] * b     # (rail, irregularity) whose arrays are in row b
        self._rail_starts = np.full((b, 1), np.inf)
        self._rail_table = np.zeros((b, 1, 5))
        self._profile = np.zeros((b, 4))
        self._profile_len = np.zeros(b, dtype=np.int64)
        self._spacing = np.ones(b)

    # ---------------------------------------------------------------- scenario data
    def _sync_scenario(self, i: int) -> None:
        """Copy train i's rail table and irregularity profile into the padded stacks if they changed."""
        sim = self.simulators[i]
        sc = sim.scenario
        src = self._sources[i]
        if src is not None and src[0] is sc.rail and src[1] is sc.irregularity:
            return
        starts, table = sim.rail_starts, sim.rail_table
        k = starts.shape[0]
        if k > self._rail_starts.shape[1]:
            grow = k - self._rail_starts.shape[1]
            self._rail_starts = np.concatenate([self._rail_starts, np.full((self.size, grow), np.inf)], axis=1)
            self._rail_table = np.concatenate([self._rail_table, np.zeros((self.size, grow, 5))], axis=1)
        self._rail_starts[i] = np.inf
        self._rail_starts[i, :k] = starts
        self._rail_table[i] = table[-1]
        self._rail_table[i, :k] = table
        profile = sim.profile
        m = profile.shape[0]
        if m > self._profile.shape[1]:
            self._profile = np.concatenate([self._profile, np.zeros((self.size, m - self._profile.shape[1]))], axis=1)
        self._profile[i, :m] = profile
        self._profile_len[i] = m
        self._spacing[i] = sim.spacing
        self._sources[i] = (sc.rail, sc.irregularity)

    # ---------------------------------------------------------------- stepping
    def reset(self, index: int | None = None, scenario: Scenario | None = None) -> None:
        """Reset train ``index`` (default: all), optionally to a new scenario of the same model."""
        for i in (range(self.size) if index is None else [self._check_index(index)]):
            self.simulators[i].reset(scenario)

    def _check_index(self, index: int) -> int:
        if not (isinstance(index, (int, np.integer)) and 0 <= index < self.size):
            raise ValueError(f"index = {index!r} is outside the allowed range [0, {self.size - 1}]")
        return int(index)

    def advance(self, torques_nm: Any, duration_s: float, mask: Any = None) -> np.ndarray:
        """Command torques (B x 4, or B numbers, N m, >= 0) for duration_s; returns ``stopped`` (B,).

        ``mask`` (B booleans): only those trains advance. Raises ``ValueError`` naming the train for a
        bad torque, before any train moves; ``SimulationDivergedError`` naming the train that diverged.
        """
        tb = np.asarray(torques_nm, dtype=np.float64)
        if tb.ndim == 1 and tb.shape[0] == self.size:
            tb = np.repeat(tb[:, None], 4, axis=1)
        if tb.shape != (self.size, 4):
            raise ValueError(f"torques_nm has shape {tb.shape}: must be ({self.size}, 4) or ({self.size},)")
        tb = np.array([validate_torques(tb[i], f"torques_nm[{i}] (train {i})") for i in range(self.size)])
        if not (math.isfinite(duration_s) and duration_s > 0):
            raise ValueError(f"duration_s = {duration_s!r} is outside the allowed range (0, inf) s")
        return self.advance_steps(tb, self.simulators[0].scenario.numerics.steps(duration_s), mask)

    def advance_steps(self, tb: np.ndarray, n_steps: int, mask: Any = None) -> np.ndarray:
        """:meth:`advance` for validated torques (float64 (B, 4), >= 0) and a number of time steps."""
        active = self._active
        if mask is None:
            active[:] = True
        else:
            m = np.asarray(mask, dtype=np.bool_)
            if m.shape != (self.size,):
                raise ValueError(f"mask has shape {m.shape}: must be ({self.size},)")
            active[:] = m
        sims = self.simulators
        for i in np.flatnonzero(active):
            if sims[i].stopped:
                active[i] = False
                continue
            self._sync_scenario(i)
        self._store["wh"][active, W_TCMD] = tb[active]
        if not active.any():
            return self.stopped
        if self.num_threads is not None:
            kernels.set_threads(self.num_threads)
        st, mb = self._store, self._model.band
        model = self._model
        order = np.flatnonzero(active)
        kernels.braking_advance_batch(
            order, int(n_steps), self._status, self._steps, st["sc"], st["wh"], st["zt"], st["zdt"], st["zddt"],
            st["u"], st["ud"], st["udd"], model.mt_mat, model.ct_mat, model.kt_inv,
            mb["m_t"], mb["c0"], mb["c1"], mb["k0"], mb["k1"], mb["k2"], mb["k3"], st["cband"], st["kband"], st["lu"],
            model.wheel_dofs, st["gcols"], st["gmat"], st["par"], self._rail_starts, self._rail_table,
            self._profile, self._profile_len, self._spacing, model.r_wheel,
            st["work_t"], st["rhs_t"], st["ustar"], st["work_u"], st["lw"])
        for i in order[self._status[order] != ST_OK]:        # a stop, or a divergence to report
            sims[i]._after_kernel(int(self._status[i]), tb[i], who=f"train {i}: ")
        return self.stopped

    # ---------------------------------------------------------------- read-only state, (B,) or (B, 4)
    @property
    def stopped(self) -> np.ndarray:
        return np.array([s.stopped for s in self.simulators])

    @property
    def speed_mps(self) -> np.ndarray:
        return np.maximum(self._store["sc"][:, S_V], 0.0)

    @property
    def locked_time_s(self) -> np.ndarray:
        """(B, 4) total time each wheel has been locked (s)."""
        return self._store["wh"][:, W_LOCKED_TIME]

    @property
    def state(self) -> dict[str, np.ndarray]:
        """The stacked per-train state arrays (views, do not write): ``sc`` (B, N_SCALARS), ``wh``
        (B, N_WHEEL_ROWS, 4), ... indexed by the names of :mod:`brake_env.layout`."""
        return self._store

    def nbytes(self) -> int:
        """Bytes held per batch in the stacked state (the shared model not counted)."""
        return int(sum(a.nbytes for a in self._store.values()) + self._profile.nbytes + self._rail_table.nbytes)

    @classmethod
    def from_options(cls, size: int, num_threads: int | None = None, **options: Any) -> "BatchSimulator":
        """``size`` trains of one scenario given by :func:`brake_env.build_scenario` keywords."""
        if not (isinstance(size, (int, np.integer)) and size >= 1):
            raise ValueError(f"size = {size!r} is outside the allowed range [1, inf)")
        sc = build_scenario(**options)
        return cls([sc] * int(size), num_threads)
