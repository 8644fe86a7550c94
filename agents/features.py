"""Creep features for learning agents: the per-wheel creep a slip controller would compute.

The raw observation has train speed and wheel speeds separately; the creep that matters (~0.01-0.05)
is a small difference of two large normalised inputs, which an MLP resolves poorly. The wrapper
appends, per wheel, ``c_i = (v_ref - w_i Rw) / max(v_ref, 1 m/s)`` clipped to [-1, 1], where
``v_ref`` is the observed train speed, or the fastest wheel when the train speed is hidden.
It is a pure function of the observation, so a saved policy applies it again at predict time.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

__all__ = ["CreepFeatures", "creep_features", "with_creep_estimate"]


def creep_features(obs: np.ndarray, structure: dict[str, slice], wheel_radius_m: float) -> np.ndarray:
    """(..., 4) creep estimates from (..., n) observations of HSBrakeEnv."""
    o = np.asarray(obs, dtype=np.float64)
    wheel = o[..., structure["wheel_speed"]]           # omega Rw / 100 m/s
    if "train_speed" in structure:
        ref = o[..., structure["train_speed"]]
    else:
        ref = wheel.max(axis=-1, keepdims=True)
    return np.clip((ref - wheel) / np.maximum(ref, 0.01), -1.0, 1.0)


def with_creep_estimate(structure: dict[str, slice], n: int) -> dict[str, slice]:
    """The named slices of an ``n``-wide observation once its 4 creep estimates are appended."""
    out = dict(structure)
    out["creep_estimate"] = slice(n, n + 4)
    return out


class CreepFeatures(gym.ObservationWrapper):
    """Observation = HSBrakeEnv's observation followed by 4 creep estimates (see the module docstring)."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        base = env.observation_space
        self.structure = with_creep_estimate(env.unwrapped.observation_structure, base.shape[0])
        self.wheel_radius_m = env.unwrapped.wheel_radius_m
        self.observation_space = gym.spaces.Box(
            np.concatenate([base.low, np.full(4, -1.0, dtype=np.float32)]),
            np.concatenate([base.high, np.full(4, 1.0, dtype=np.float32)]), dtype=np.float32)

    def observation(self, observation: np.ndarray) -> np.ndarray:
        feats = creep_features(observation, self.env.unwrapped.observation_structure, self.wheel_radius_m)
        return np.concatenate([observation, feats.astype(np.float32)])
