"""Rule-based braking controllers, all speaking the SB3 predict protocol (agents.base)."""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

import numpy as np

from brake_env.batch_simulator import BatchSimulator, max_threads

from ..base import Controller
from .slip_loop import INITIAL_TORQUE_NM, creep_pi_torques

__all__ = ["ConstantTorque", "OptimalConstantTorque", "WheelSlideProtection", "SlipPI", "CreepOracle",
           "optimal_constant_torque", "lock_flags", "best_creep_target", "creep_target_distances"]


class ConstantTorque(Controller):
    """The same torque on every wheel all the way down (the paper's braking)."""

    def __init__(self, torque_nm: float) -> None:
        super().__init__()
        if not (np.isfinite(torque_nm) and torque_nm >= 0):
            raise ValueError(f"torque_nm = {torque_nm!r} is outside the allowed range [0, inf) N m")
        self.torque_nm = float(torque_nm)
        self.name = f"constant:{self.torque_nm:g}"

    def torques(self, quantities, memory):
        return np.full(4, self.torque_nm)


# ---------------------------------------------------------------- the paper's optimal torque

def _cache_dir() -> Path:
    return Path(os.environ.get("HSBRAKE_CACHE", Path.home() / ".cache" / "hsbrake"))


def scenario_key(scenario) -> str:
    """A stable hash of everything that defines a braking scenario."""
    from brake_env.simulator import scenario_summary

    h = hashlib.sha256(json.dumps(scenario_summary(scenario), sort_keys=True, default=str).encode())
    h.update(scenario.irregularity.profile_m.tobytes())
    h.update(repr(scenario.rail.stretches).encode())
    return h.hexdigest()[:24]


def lock_flags(scenario, torques_nm, chunk_s: float = 0.05) -> np.ndarray:
    """For each constant torque (all wheels, N m): does any wheel lock at any time of the stop?

    The torques run as one batch (:class:`brake_env.batch_simulator.BatchSimulator`, in parallel over the
    cores), and a train leaves the batch as soon as a wheel locks: a locking run costs only its
    time to the lock. A run that neither locks nor stops within ``max_duration_s`` counts as not
    locking (it is a train too weakly braked to stop in time)."""
    torques = np.atleast_1d(np.asarray(torques_nm, dtype=np.float64))
    batch = BatchSimulator([scenario] * torques.shape[0])
    tb = np.repeat(torques[:, None], 4, axis=1)
    steps = scenario.numerics.steps(chunk_s)
    limit = scenario.numerics.max_duration_s
    locked = np.zeros(torques.shape[0], dtype=np.bool_)
    running = np.ones(torques.shape[0], dtype=np.bool_)
    while running.any():
        batch.advance_steps(tb, steps, mask=running)
        locked |= running & (batch.locked_time_s.max(axis=1) > 0.0)
        for i, sim in enumerate(batch.simulators):
            if running[i] and (locked[i] or sim.stopped or sim.time_s >= limit):
                running[i] = False
    return locked


def optimal_constant_torque(scenario, tolerance_nm: float = 10.0, high_nm: float = 25e3,
                            use_cache: bool = True, points: int | None = None) -> float:
    """The largest constant torque (all wheels, N m) at which no wheel ever locks, to ``tolerance_nm``.

    A multi-section search: each round tries ``points`` torques spread over the bracket at once
    (default: one per core, at least 2) with :func:`lock_flags`, and keeps the sub-bracket between
    the strongest torque that did not lock and the weakest that did. Cached in memory and on disk
    (``$HSBRAKE_CACHE`` or ``~/.cache/hsbrake``) by the scenario's hash.
    """
    key = f"{scenario_key(scenario)}:{tolerance_nm:g}:{high_nm:g}"
    k = max(2, max_threads()) if points is None else int(points)
    if k < 1:
        raise ValueError(f"points = {points!r} is outside the allowed range [1, inf)")

    def search() -> float:
        lo, hi = 0.0, float(high_nm)
        if not lock_flags(scenario, [hi])[0]:
            return hi
        while hi - lo > tolerance_nm:
            trial = lo + (hi - lo) * np.arange(1, k + 1) / (k + 1)
            flags = lock_flags(scenario, trial)
            first = int(np.argmax(flags)) if flags.any() else k
            lo = trial[first - 1] if first > 0 else lo
            hi = trial[first] if first < k else hi
        return float(lo)

    return _disk_cached("optimal_constant_torque.json", key, search, use_cache)


def _disk_cached(filename: str, key: str, compute, use_cache: bool) -> float:
    """``compute()``, kept on disk as one file per key, ``$HSBRAKE_CACHE/NAME/KEY.json`` (NAME: ``filename``
    without its suffix), written atomically: concurrent searches of different keys lose nothing, and a reader never
    sees half an entry. An entry that is not a finite number is recomputed with a warning naming it, and
    rewritten; a cache that cannot be written is warned about and the search's result used as it is."""
    import math
    import warnings

    from brake_env.atomic_io import OutputError, atomic_write_json

    path = _cache_dir() / Path(filename).stem / f"{key}.json"
    if use_cache and path.exists():
        try:
            value = json.loads(path.read_text())["value"]
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ValueError(f"value {value!r} is not a finite number")
            return float(value)
        except (OSError, ValueError, KeyError, TypeError) as err:
            warnings.warn(f"{path}: corrupt cache entry ({err}); searching again and rewriting it", stacklevel=2)
    value = float(compute())
    if use_cache:
        try:
            atomic_write_json(path, {"value": value})
        except OutputError as err:
            warnings.warn(f"{err}; the result is not cached", stacklevel=2)
    return value


class OptimalConstantTorque(Controller):
    """For the episode's scenario, the largest constant torque with no wheel lock (bisection, cached)."""

    name = "optimal-constant"

    def __init__(self, tolerance_nm: float = 10.0, rail: str | None = None) -> None:
        """rail: None, the episode's own rail condition; or a preset ("dry") whose optimal torque is
        then applied to whatever rail the episode has (the torque a dry-rail setting would choose)."""
        super().__init__()
        self.tolerance_nm = tolerance_nm
        self.rail = rail
        self.torque_nm = None
        if rail is not None:
            self.name = f"optimal-constant-{rail}"

    def on_reset(self, env, info) -> None:
        from brake_env.params import as_rail_condition

        u = env.unwrapped if hasattr(env, "unwrapped") else env
        scenario = u.simulator.scenario
        if self.rail is not None:
            scenario = scenario.replace(rail=as_rail_condition(self.rail))
        self.torque_nm = optimal_constant_torque(scenario, self.tolerance_nm, u.max_torque_nm)

    def torques(self, quantities, memory):
        if self.torque_nm is None:
            self.on_reset(self.env, {})
        return np.full(4, self.torque_nm)


# ---------------------------------------------------------------- wheel-slide protection


class WheelSlideProtection(Controller):
    """A classic wheel-slide protection (WSP) under a full brake demand.

    Reference speed from the wheels (the fastest wheel, falling at most at ``reference_decel_mps2``:
    no train-speed sensor); per wheel the slip against it and the wheel's own deceleration. Release
    (torque falls at ``release_rate_nm_s``) when the slip exceeds ``slip_release`` or the wheel decelerates
    faster than ``decel_release_mps2``; hold while the wheel recovers; re-apply (rising at
    ``apply_rate_nm_s`` towards the demand) once the slip is below ``slip_reapply``.
    """

    name = "wsp"

    def __init__(self, demand_nm: float = 25e3, slip_release: float = 0.10, slip_reapply: float = 0.04,
                 decel_release_mps2: float = 15.0, reference_decel_mps2: float = 5.5,
                 release_rate_nm_s: float = 60e3, apply_rate_nm_s: float = 8e3, hold_s: float = 0.1,
                 low_speed_mps: float = 20.0, inhibit_speed_mps: float = 2.0) -> None:
        super().__init__()
        self.demand_nm = demand_nm
        self.slip_release, self.slip_reapply = slip_release, slip_reapply
        self.decel_release = decel_release_mps2
        self.reference_decel = reference_decel_mps2
        self.release_rate, self.apply_rate = release_rate_nm_s, apply_rate_nm_s
        self.hold_s = hold_s
        self.low_speed = low_speed_mps
        self.inhibit_speed = inhibit_speed_mps

    def initial_memory(self):
        return {"v_ref": None, "prev_speed": None, "command": np.zeros(4), "mode": np.zeros(4, dtype=int),
                "hold_left": np.zeros(4)}

    def torques(self, q, m):
        speed = q["wheel_speed_rad_s"] * self.rw            # wheel circumferential speeds (m/s)
        fastest = float(speed.max())
        if m["v_ref"] is None:
            m["v_ref"] = fastest
            m["prev_speed"] = speed.copy()
        m["v_ref"] = max(fastest, m["v_ref"] - self.reference_decel * self.dt)
        v_ref = max(m["v_ref"], 0.5)
        slip = (v_ref - speed) / v_ref
        wheel_decel = (m["prev_speed"] - speed) / self.dt
        m["prev_speed"] = speed.copy()
        cmd = m["command"]
        if m["v_ref"] < self.inhibit_speed:
            return cmd.copy()           # inhibited: hold the last modulated torques to the stop
        apply_rate = self.apply_rate * min(1.0, v_ref / self.low_speed)
        for i in range(4):
            mode = m["mode"][i]                 # 0 apply, 1 release, 2 hold
            if slip[i] > self.slip_release or wheel_decel[i] > self.decel_release:
                mode = 1
            elif mode == 1 and slip[i] < self.slip_release and wheel_decel[i] < 0.0:
                mode = 2
                m["hold_left"][i] = self.hold_s
            elif mode == 2:
                m["hold_left"][i] -= self.dt
                if m["hold_left"][i] <= 0.0 and slip[i] < self.slip_reapply:
                    mode = 0
            m["mode"][i] = mode
            if mode == 0:
                cmd[i] = min(self.demand_nm, cmd[i] + apply_rate * self.dt) if cmd[i] > 0 else \
                    min(self.demand_nm, 0.4 * self.demand_nm)
            elif mode == 1:
                cmd[i] = max(0.0, cmd[i] - self.release_rate * self.dt)
        return cmd.copy()


# ---------------------------------------------------------------- slip control


class SlipPI(Controller):
    """PI control of each wheel's creep towards a target near the adhesion peak.

    Creep from the train speed if observed, else from the wheel-based reference speed. The creep
    responds to torque like an integrator with gain Rw / (v Jw); the gains are scheduled with speed.
    """

    name = "slip-pi"

    def __init__(self, target_creep: float = 0.02, kp_nm: float = 1.5e5, ki_nm_s: float = 6e5,
                 reference_decel_mps2: float = 5.5) -> None:
        super().__init__()
        self.target = target_creep
        self.kp, self.ki = kp_nm, ki_nm_s
        self.reference_decel = reference_decel_mps2

    def initial_memory(self):
        return {"integral": None, "v_ref": None}

    def torques(self, q, m):
        speed = q["wheel_speed_rad_s"] * self.rw
        if "train_speed_mps" in q:
            v = float(q["train_speed_mps"])
        else:
            fastest = float(speed.max())
            m["v_ref"] = fastest if m["v_ref"] is None else max(fastest, m["v_ref"] - self.reference_decel * self.dt)
            v = m["v_ref"]
        if m["integral"] is None:
            m["integral"] = np.full(4, INITIAL_TORQUE_NM)     # start from a moderate torque
        return creep_pi_torques(m.get("target", self.target), q["wheel_speed_rad_s"], np.asarray(v), m["integral"],
                                self.rw, self.dt, self.max_torque_nm, self.kp, self.ki)


# ---------------------------------------------------------------- the creep oracle


def _episode_env_kwargs(env) -> dict:
    """Keywords that rebuild ``env``'s current episode for the slip controller (its scenario, actuator, observation
    layout and simulator options; default reward, no noise, no exploring starts)."""
    from brake_env.env_config import EnvConfig

    u = env.unwrapped if hasattr(env, "unwrapped") else env
    cfg = u.episode_config()
    sc = cfg.scenario
    base = EnvConfig(actuator=cfg.actuator, simulator_options=cfg.simulator_options).to_kwargs()
    base.update(initial_speed_mps=sc.initial_speed_mps, rail=sc.rail, irregularity=sc.irregularity, track=sc.track,
                creep_allowance=cfg.reward.creep_allowance, observe_train_speed=cfg.observation.observe_train_speed)
    return base


def creep_target_distances(env_kwargs: dict, targets, max_steps: int = 60000) -> tuple[np.ndarray, np.ndarray]:
    """Braking distance (m, inf if not stopped) and total wheel-seconds locked of the slip controller
    at each constant creep target, all targets run side by side in one batched vector env."""
    from brake_env.vector_env import HSBrakeVectorEnv

    targets = np.asarray(targets, dtype=np.float64)
    n = targets.shape[0]
    venv = HSBrakeVectorEnv(num_envs=n, prewarm=False, **env_kwargs)
    env0 = venv.envs[0]
    pi = SlipPI().bind(env0)
    memory = [dict(pi.initial_memory(), target=float(t)) for t in targets]
    obs, _ = venv.reset(seed=0)
    distance = np.full(n, np.inf)
    locked = np.zeros(n)
    done = np.zeros(n, dtype=np.bool_)
    for _ in range(max_steps):
        decoded = env0.decode_observation(obs)
        actions = np.zeros((n, 4), dtype=np.float32)
        for i in np.flatnonzero(~done):
            q = {k: v[i] for k, v in decoded.items()}
            actions[i] = env0.torque_to_action(pi.torques(q, memory[i]))
        obs, _, term, trunc, info = venv.step(actions)
        for i in np.flatnonzero((term | trunc) & ~done):
            summary = venv.envs[i].braking_summary()
            if summary["stopped"]:
                distance[i] = summary["braking_distance_m"]
            locked[i] = float(np.sum(summary["locked_duration_s"]))
            done[i] = True
        if done.all():
            break
    venv.close()
    return distance, locked


def best_creep_target(env, lo: float = 0.004, hi: float = 0.12, points: int = 8, rounds: int = 3,
                      use_cache: bool = True) -> float:
    """The constant creep target (all wheels) at which the slip controller stops shortest with no
    wheel locked, for ``env``'s current episode: a grid of ``points`` log-spaced targets, refined
    ``rounds - 1`` times around the best, each grid one batched run. Cached like the optimal torque."""
    kwargs = _episode_env_kwargs(env)
    u = env.unwrapped if hasattr(env, "unwrapped") else env
    key = (f"creep:{scenario_key(u.simulator.scenario)}:{u.control_interval_s:g}:{u.max_torque_nm:g}:"
           f"{u.observe_train_speed}:{lo:g}:{hi:g}:{points}:{rounds}")

    def search() -> float:
        grid = np.geomspace(lo, hi, points)
        best_t, best_d = None, np.inf
        for _ in range(rounds):
            dist, locked = creep_target_distances(kwargs, grid)
            score = np.where(locked > 0.0, np.inf, dist)
            k = int(np.argmin(score))
            if score[k] < best_d:
                best_t, best_d = float(grid[k]), float(score[k])
            if not np.isfinite(score[k]):
                break
            ratio = grid[1] / grid[0]
            grid = np.geomspace(grid[k] / ratio, grid[k] * ratio, points)
        return float(lo) if best_t is None else best_t        # every target locked: the gentlest one

    return _disk_cached("creep_oracle.json", key, search, use_cache)


class CreepOracle(SlipPI):
    """The slip controller at the best constant creep target for the episode's scenario (it knows
    the rail): :func:`best_creep_target`, searched on the simulator and cached. One target for all
    four wheels (docs/agents.md)."""

    name = "creep-oracle"

    def __init__(self) -> None:
        super().__init__()
        self.target = None

    def on_reset(self, env, info) -> None:
        self.target = best_creep_target(env)

    def torques(self, q, m):
        if self.target is None:
            self.on_reset(self.env, {})
        return super().torques(q, m)
