"""A bounded torque-rate action, tried for ``ppo`` and ``sac`` (versions 0.2-0.9) and not shipped.

Found: with the actuator's 0.1 s lag a rate loop overshoots the adhesion peak and settles into a limit cycle
(probes ``rate_law_check`` and ``velocity_pi_check``); the direct torque with held gSDE noise learned better
(docs/learning/journal.md, ``ppo`` versions 0.2-0.9). Used by those two probes; no recipe trains it.

The policy's output sets the four torque commands, as a bounded change of each command per control
step: ``T <- clip(T + a * rate * dt, 0, T_max)`` with ``a`` in [-1, 1] and ``rate`` in N m/s
(:func:`rate_commands`, the one copy of the law). The rate may be asymmetric, like a brake valve that
fills slowly and exhausts fast: ``max_nm_per_s`` for an increase (a > 0), ``release_nm_per_s`` for a
decrease (a < 0; default the same). There is no controller in it: the command is the
integral of the policy's output, and the policy sees the command (appended to the observation,
``/ T_max``) so that it knows the state it changes. Every episode starts from ``initial_torque_nm``.

Why a rate and not the torque itself: exploration noise on a direct torque command pushes a wheel over
the adhesion peak within one step; on the rate the same noise moves the torque by ``sigma * rate * dt``
per step, which the policy's own feedback can correct before the wheel locks.

:class:`VecTorqueRate` runs the law under SB3; :class:`TorqueRateAgent` runs the same law on the standard
env around any policy (the probes' hand-written laws), so it speaks torques to it.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvWrapper

from agents.rl.actions import LoopAgent

__all__ = ["DEFAULT_RATE_NM_S", "DEFAULT_INITIAL_TORQUE_NM", "RateLaw", "rate_settings", "rate_commands",
           "VecTorqueRate", "TorqueRateAgent", "with_command_slice"]

DEFAULT_RATE_NM_S = 40e3
DEFAULT_INITIAL_TORQUE_NM = 8e3


class RateLaw(NamedTuple):
    """The torque-rate law of a run: increase and decrease rates (N m/s), the episode's first command (N m)."""
    rate_nm_s: float
    initial_torque_nm: float
    release_nm_per_s: float


_KEYS = ("max_nm_per_s", "release_nm_per_s", "initial_torque_nm")


def rate_settings(cfg: dict[str, Any] | None) -> RateLaw:
    """The law of a config's ``torque_rate: {max_nm_per_s, release_nm_per_s, initial_torque_nm}``, checked."""
    cfg = dict(cfg or {})
    unknown = set(cfg) - set(_KEYS)
    if unknown:
        raise ValueError(f"torque_rate: unknown keys {sorted(unknown)}: allowed are {', '.join(_KEYS)}")
    rate = float(cfg.get("max_nm_per_s", DEFAULT_RATE_NM_S))
    release = float(cfg.get("release_nm_per_s", rate))
    initial = float(cfg.get("initial_torque_nm", DEFAULT_INITIAL_TORQUE_NM))
    for name, value in (("max_nm_per_s", rate), ("release_nm_per_s", release)):
        if not (np.isfinite(value) and value > 0):
            raise ValueError(f"torque_rate.{name} = {value!r} is outside the allowed range (0, inf) N m/s")
    if not (np.isfinite(initial) and initial >= 0):
        raise ValueError(f"torque_rate.initial_torque_nm = {initial!r} is outside the allowed range [0, inf) N m")
    return RateLaw(rate, initial, release)


def rate_commands(action: np.ndarray, command: np.ndarray, rate_nm_s: float, dt: float,
                  max_torque_nm: float, release_nm_per_s: float | None = None) -> np.ndarray:
    """Advance the torque commands ``command`` (..., 4) in place by the policy's ``action`` in [-1, 1]
    (clipped) times ``rate_nm_s * dt`` (``release_nm_per_s * dt`` for a < 0), within [0, max_torque_nm];
    returns the env's action (the commands mapped to [-1, 1])."""
    a = np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0)
    release = rate_nm_s if release_nm_per_s is None else release_nm_per_s
    command[...] = np.clip(command + a * (np.where(a > 0, rate_nm_s, release) * dt), 0.0, max_torque_nm)
    return np.clip(2.0 * command / max_torque_nm - 1.0, -1.0, 1.0).astype(np.float32)


def _with_command(obs: np.ndarray, command: np.ndarray, max_torque_nm: float) -> np.ndarray:
    return np.concatenate([obs, (command / max_torque_nm).astype(np.float32)], axis=-1)


def with_command_slice(structure: dict[str, slice], n: int) -> dict[str, slice]:
    """The named slices of an ``n``-wide observation once its 4 torque commands are appended."""
    return {**structure, "command": slice(n, n + 4)}


class VecTorqueRate(VecEnvWrapper):
    """Training: the policy's action is the rate of the four torque commands; the observation is the
    env's followed by the commands / max_torque_nm (terminal observations too)."""

    def __init__(self, venv: VecEnv, rate_nm_s: float = DEFAULT_RATE_NM_S,
                 initial_torque_nm: float = DEFAULT_INITIAL_TORQUE_NM, release_nm_per_s: float | None = None) -> None:
        base = venv.observation_space
        space = gym.spaces.Box(np.concatenate([base.low, np.zeros(4, np.float32)]),
                               np.concatenate([base.high, np.ones(4, np.float32)]), dtype=np.float32)
        super().__init__(venv, observation_space=space, action_space=gym.spaces.Box(-1.0, 1.0, (4,), np.float32))
        self.rate = float(rate_nm_s)
        self.release = self.rate if release_nm_per_s is None else float(release_nm_per_s)
        self.dt = float(venv.get_attr("control_interval_s", [0])[0])
        self.max_torque = float(venv.get_attr("max_torque_nm", [0])[0])
        self.initial = float(initial_torque_nm)
        if self.initial > self.max_torque:
            raise ValueError(f"torque_rate.initial_torque_nm = {self.initial} is outside the allowed range "
                             f"[0, {self.max_torque}] N m (the env's max_torque_nm)")
        self.command = np.full((venv.num_envs, 4), self.initial)
        self.structure = with_command_slice(venv.get_attr("observation_structure", [0])[0], base.shape[0])

    def reset(self):
        self.command[:] = self.initial
        return _with_command(self.venv.reset(), self.command, self.max_torque)

    def step_async(self, actions: np.ndarray) -> None:
        self.venv.step_async(rate_commands(actions, self.command, self.rate, self.dt, self.max_torque, self.release))

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        for i, info in enumerate(infos):
            if "terminal_observation" in info:
                info["terminal_observation"] = _with_command(info["terminal_observation"], self.command[i],
                                                             self.max_torque)
        self.command[dones] = self.initial
        return _with_command(obs, self.command, self.max_torque), rewards, dones, infos


class TorqueRateAgent(LoopAgent):
    """A trained torque-rate policy with its integrator, speaking torques to the standard env (SB3's
    predict protocol; the per-env commands are the loop's part of ``state`` and restart at ``episode_start``)."""

    def __init__(self, policy: Any, rate_nm_s: float, initial_torque_nm: float,
                 release_nm_per_s: float | None = None) -> None:
        super().__init__(policy)
        self.rate = float(rate_nm_s)
        self.release = self.rate if release_nm_per_s is None else float(release_nm_per_s)
        self.initial = self.initial_value = float(initial_torque_nm)

    def policy_input(self, batch: np.ndarray, state: np.ndarray) -> np.ndarray:
        return _with_command(batch, state, self.env.max_torque_nm)

    def act(self, batch: np.ndarray, state: np.ndarray, policy_action: np.ndarray) -> np.ndarray:
        return rate_commands(policy_action, state, self.rate, self.env.control_interval_s, self.env.max_torque_nm,
                             self.release)
