"""The action parametrisations that shipped recipes use, in training (VecEnv wrappers under SB3) and in
the shipped agent (the same loop around the loaded policy, speaking the env's torques):

- creep targets over the fixed PI loop of ``slip-pi`` (``action: creep_target``, the ``learned`` agent): the
  policy chooses, every control step, a creep target per wheel in ``[0, CREEP_TARGET_MAX]``; the PI law
  (:func:`agents.baselines.slip_loop.creep_pi_torques`, the one copy of it) turns the targets into the four brake
  torques (:class:`VecCreepTargets` in training, :class:`CreepTargetAgent` on the standard env). A target of
  2 % everywhere is exactly ``slip-pi``;
- one action for the four wheels (``shared_action: true``, :class:`VecSharedAction`);
- decisions held for ``decision_interval_s`` (the ``sac`` recipe, :class:`HeldAgent`).
"""

from __future__ import annotations

from abc import abstractmethod
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvWrapper

from ..base import Agent, bound_batch
from ..baselines.slip_loop import INITIAL_TORQUE_NM, creep_pi_torques

__all__ = ["CREEP_TARGET_MAX", "targets_from_action", "LoopAgent", "VecCreepTargets", "CreepTargetAgent",
           "VecSharedAction", "share_action", "HeldAgent", "decision_steps"]

CREEP_TARGET_MAX = 0.12


def targets_from_action(action: np.ndarray, low: float = 0.0, high: float = CREEP_TARGET_MAX) -> np.ndarray:
    """Policy action in [-1, 1] (clipped) -> creep targets in [low, high] (default [0, CREEP_TARGET_MAX]), linearly."""
    return low + (np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0) + 1.0) * (0.5 * (high - low))


class VecCreepTargets(VecEnvWrapper):
    """Training: the policy's action sets creep targets; the inner loop sends torques to ``venv``
    (SB3 VecEnv of HSBrake envs, raw observations). Observations pass through unchanged."""

    def __init__(self, venv: VecEnv) -> None:
        super().__init__(venv, action_space=gym.spaces.Box(-1.0, 1.0, (4,), np.float32))
        structure = venv.get_attr("observation_structure", [0])[0]
        if "train_speed" not in structure:
            raise ValueError("creep targets need the observed train speed (observe_train_speed=True)")
        self.rw = float(venv.get_attr("wheel_radius_m", [0])[0])
        self.dt = float(venv.get_attr("control_interval_s", [0])[0])
        self.max_torque = float(venv.get_attr("max_torque_nm", [0])[0])
        self._decode = lambda obs: venv.env_method("decode_observation", obs, indices=[0])[0]
        self.integral = np.full((venv.num_envs, 4), INITIAL_TORQUE_NM)
        self._obs: np.ndarray | None = None

    def reset(self):
        self._obs = self.venv.reset()
        self.integral[:] = INITIAL_TORQUE_NM
        return self._obs

    def step_async(self, actions: np.ndarray) -> None:
        q = self._decode(self._obs)
        torques = creep_pi_torques(targets_from_action(actions), q["wheel_speed_rad_s"], q["train_speed_mps"],
                                   self.integral, self.rw, self.dt, self.max_torque)
        env_actions = np.clip(2.0 * torques / self.max_torque - 1.0, -1.0, 1.0).astype(np.float32)
        self.venv.step_async(env_actions)

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        self.integral[dones] = INITIAL_TORQUE_NM
        self._obs = obs
        return obs, rewards, dones, infos


class LoopAgent(Agent):
    """A trained policy wrapped in a per-environment loop that turns its output into the four torques
    (creep targets through the PI law, rates through the integrator): SB3's predict protocol. ``state`` is
    ``(loop, policy_state)``: the loop's state (n, 4), restarted at ``episode_start`` with
    ``initial_value``, and the policy's own (its feature filter, or None). Subclasses set
    ``initial_value`` and implement :meth:`act`."""

    initial_value = 0.0

    def __init__(self, policy: Any) -> None:
        self.policy = policy              # agents.rl.RLAgent: features and normalisation, then the model
        self.name = policy.name
        self.env = None

    def bind(self, env: Any) -> "LoopAgent":
        self.env = env.unwrapped if hasattr(env, "unwrapped") else env
        self.policy.bind(env)
        return self

    def on_reset(self, env: Any, info: dict[str, Any], index: int = 0) -> None:
        """Nothing to prepare: the loop's state lives in ``state`` and restarts at ``episode_start``."""

    @abstractmethod
    def act(self, batch: np.ndarray, state: np.ndarray, policy_action: np.ndarray) -> np.ndarray:
        """The env's actions (n, 4) from the policy's actions for a batch of observations; advances the
        loop's ``state`` in place."""

    def policy_input(self, batch: np.ndarray, state: np.ndarray) -> np.ndarray:
        """What the policy sees of a batch of observations (the torque-rate loop appends its commands)."""
        return batch

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        batch, single = bound_batch(self, observation, np.float32)
        n = batch.shape[0]
        loop, policy_state = state if isinstance(state, tuple) and len(state) == 2 else (None, None)
        if loop is None or np.shape(loop) != (n, 4):
            loop, policy_state = np.full((n, 4), float(self.initial_value)), None
        if episode_start is not None:
            loop[np.atleast_1d(episode_start).astype(bool)] = self.initial_value
        action, policy_state = self.policy.predict(self.policy_input(batch, loop), policy_state, episode_start,
                                                   deterministic)
        env_action = self.act(batch, loop, action)
        return (env_action[0] if single else env_action), (loop, policy_state)


class CreepTargetAgent(LoopAgent):
    """A trained creep-target policy with the inner loop, speaking torques to the standard env
    (SB3's predict protocol; the PI integrals are the loop's part of ``state``)."""

    initial_value = INITIAL_TORQUE_NM

    def act(self, batch: np.ndarray, state: np.ndarray, policy_action: np.ndarray) -> np.ndarray:
        q = self.env.decode_observation(batch)
        torques = creep_pi_torques(targets_from_action(policy_action), q["wheel_speed_rad_s"], q["train_speed_mps"], state,
                                   self.env.wheel_radius_m, self.env.control_interval_s, self.env.max_torque_nm)
        return np.clip(2.0 * torques / self.env.max_torque_nm - 1.0, -1.0, 1.0).astype(np.float32)


class VecSharedAction(VecEnvWrapper):
    """One action for the four wheels (``shared_action: true`` in a config): the policy outputs one value
    (one creep target, or one torque command) and every wheel gets it, as ``creep-oracle`` and
    ``optimal-constant`` do. A one-dimensional action moves all four wheels together, so its exploration
    changes the train's deceleration four times as much as one wheel's does."""

    def __init__(self, venv: VecEnv) -> None:
        inner = venv.action_space
        if inner.shape != (4,):
            raise ValueError(f"a shared action needs an inner action of 4 (one per wheel), got shape {inner.shape}")
        super().__init__(venv, action_space=gym.spaces.Box(float(inner.low[0]), float(inner.high[0]), (1,),
                                                           np.float32))

    def step_async(self, actions: np.ndarray) -> None:
        self.venv.step_async(share_action(actions))

    def reset(self):
        return self.venv.reset()

    def step_wait(self):
        return self.venv.step_wait()


def share_action(action: np.ndarray) -> np.ndarray:
    """(..., 1) shared actions -> (..., 4), the same value for every wheel."""
    a = np.asarray(action, dtype=np.float32)
    return np.repeat(a, 4, axis=-1)


class HeldAgent(Agent):
    """A policy trained to decide every ``interval_s`` (``decision_interval_s``: its training env's control
    interval) on an env that steps finer: it asks the policy at the first step of each interval and holds
    that action for the rest, ``k = interval_s / env.control_interval_s`` steps (a whole number), which is
    what the training env did inside one control interval. ``state`` is (steps into the episode, held actions,
    the policy's state), restarted at ``episode_start``."""

    def __init__(self, policy: Agent, interval_s: float) -> None:
        self.policy = policy
        self.interval_s = float(interval_s)
        self.name = policy.name
        self.env = None
        self.repeat = 1

    def bind(self, env: Any) -> "HeldAgent":
        self.env = env.unwrapped if hasattr(env, "unwrapped") else env
        self.repeat = decision_steps(self.interval_s, self.env.control_interval_s)
        self.policy.bind(env)
        return self

    def on_reset(self, env: Any, info: dict[str, Any], index: int = 0) -> None:
        self.policy.on_reset(env, info, index)

    def on_reset_batch(self, envs: Any, infos: list[dict[str, Any]]) -> None:
        self.policy.on_reset_batch(envs, infos)

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        batch, single = bound_batch(self, observation, np.float32)
        n = batch.shape[0]
        count, held, inner = state if isinstance(state, tuple) and len(state) == 3 else (None, None, None)
        if count is None or np.shape(count) != (n,):
            count, held, inner = np.zeros(n, dtype=np.int64), np.zeros((n, 4), dtype=np.float32), None
        starts = (np.zeros(n, dtype=bool) if episode_start is None
                  else np.broadcast_to(np.atleast_1d(episode_start).astype(bool), (n,)))
        count = np.where(starts, 0, count)
        ask = count % self.repeat == 0
        if inner is None and not ask.all():
            raise RuntimeError("HeldAgent.predict: the state was lost mid-interval; pass back the returned state")
        if ask.any():
            sub_state = None if inner is None else inner[ask]
            action, sub_state = self.policy.predict(batch[ask], sub_state, starts[ask], deterministic)
            held = held.copy()
            held[ask] = action
            if sub_state is not None:                    # the feature filter's rows (every row asked at the start)
                if inner is None:
                    inner = sub_state
                else:
                    inner = inner.copy()
                    inner[ask] = sub_state
        out = held.copy()
        return (out[0] if single else out), (count + 1, held, inner)


def decision_steps(interval_s: float | None, dt: float) -> int:
    """The control steps of one decision: ``decision_interval_s / control_interval_s``, a whole number (1 without
    an interval); a ValueError names an interval that is not one."""
    if interval_s is None:
        return 1
    ratio = float(interval_s) / float(dt)
    if round(ratio) < 1 or abs(ratio - round(ratio)) > 1e-6:
        raise ValueError(f"decision_interval_s = {interval_s!r} is not a whole number (1 or more) of the env's "
                         f"control_interval_s = {dt!r}")
    return int(round(ratio))
