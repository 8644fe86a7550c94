"""Creep targets over a fixed inner loop: the action architecture of the ``learned`` agent.

The policy chooses, every control step, a creep target per wheel in ``[0, CREEP_TARGET_MAX]``; the
PI law of ``slip-pi`` (:func:`creep_pi_torques`, the one copy of it) turns the targets into the four
brake torques. The env still receives torques: in training the loop is :class:`VecCreepTargets`, a
VecEnv wrapper under SB3; the shipped agent, :class:`CreepTargetAgent`, runs the same loop on the
standard env. A target of 2 % everywhere is exactly ``slip-pi``.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvWrapper

from .base import LoopAgent

__all__ = ["CREEP_TARGET_MAX", "creep_pi_torques", "targets_from_action", "VecCreepTargets", "CreepTargetAgent"]

CREEP_TARGET_MAX = 0.12
INITIAL_TORQUE_NM = 8e3
KP_NM = 1.5e5
KI_NM_S = 6e5


def targets_from_action(action: np.ndarray) -> np.ndarray:
    """Policy action in [-1, 1] (clipped) -> creep targets in [0, CREEP_TARGET_MAX]."""
    return (np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0) + 1.0) * (0.5 * CREEP_TARGET_MAX)


def creep_pi_torques(target: np.ndarray, wheel_speed_rad_s: np.ndarray, speed_mps: np.ndarray,
                     integral: np.ndarray, rw: float, dt: float, max_torque_nm: float,
                     kp_nm: float = KP_NM, ki_nm_s: float = KI_NM_S) -> np.ndarray:
    """PI control of each wheel's creep towards ``target`` (arrays (..., 4); speed (...)).

    The creep responds to torque like an integrator of gain Rw / (v Jw), so the gains are scheduled
    with speed (/ 70 m/s); anti-windup by conditional integration. ``integral`` is updated in place."""
    v_eff = np.maximum(speed_mps, 1.0)[..., None]
    creep = (speed_mps[..., None] - wheel_speed_rad_s * rw) / v_eff
    err = target - creep
    schedule = v_eff / 70.0
    torque = integral + kp_nm * schedule * err
    grow = ~(((torque >= max_torque_nm) & (err > 0)) | ((torque <= 0.0) & (err < 0)))
    integral[...] = np.where(grow, integral + ki_nm_s * schedule * err * dt, integral)
    return np.clip(torque, 0.0, max_torque_nm)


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


class CreepTargetAgent(LoopAgent):
    """A trained creep-target policy with the inner loop, speaking torques to the standard env
    (SB3's predict protocol; the PI integrals are the loop's part of ``state``)."""

    initial_value = INITIAL_TORQUE_NM

    def act(self, batch: np.ndarray, state: np.ndarray, policy_action: np.ndarray) -> np.ndarray:
        q = self.env.decode_observation(batch)
        torques = creep_pi_torques(targets_from_action(policy_action), q["wheel_speed_rad_s"], q["train_speed_mps"], state,
                                   self.env.wheel_radius_m, self.env.control_interval_s, self.env.max_torque_nm)
        return np.clip(2.0 * torques / self.env.max_torque_nm - 1.0, -1.0, 1.0).astype(np.float32)
