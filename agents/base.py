"""The one agent protocol: stable-baselines3's ``predict(observation, state, episode_start, deterministic)``.

Rule-based controllers subclass :class:`Controller`: they see the decoded observation (SI units)
of each environment in a batch and keep their own per-environment memory in ``state`` (a list of
dicts), reset at ``episode_start``. ``bind(env)`` gives them the observation layout and scales;
``on_reset(env, info)`` (optional) lets scenario-aware baselines see the episode's scenario.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any

import numpy as np


def bound_batch(agent: Any, observation, dtype) -> tuple[np.ndarray, bool]:
    """(observations as a batch (n, ...), whether one observation came) for a bound agent's predict."""
    if agent.env is None:
        raise RuntimeError(f"{type(agent).__name__}.bind(env) must be called before predict()")
    obs = np.asarray(observation, dtype=dtype)
    single = obs.ndim == 1
    return (obs[None] if single else obs), single


class Agent(ABC):
    """Anything with SB3's predict signature; ``name`` labels it in tables."""

    name = "agent"

    def bind(self, env: Any) -> "Agent":
        return self

    def on_reset(self, env: Any, info: dict[str, Any]) -> None:
        """Called by the evaluation at every episode start (scenario-aware baselines use it)."""

    @abstractmethod
    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        """(action, state) for one observation or a batch, as stable-baselines3's predict."""


class Controller(Agent):
    """A rule-based controller acting on decoded observations; subclasses implement :meth:`torques`."""

    def __init__(self) -> None:
        self.env = None

    def bind(self, env: Any) -> "Controller":
        self.env = env.unwrapped if hasattr(env, "unwrapped") else env
        self.dt = self.env.control_interval_s
        self.rw = self.env.wheel_radius_m
        self.max_torque_nm = self.env.max_torque_nm
        return self

    def initial_memory(self) -> dict[str, Any]:
        return {}

    @abstractmethod
    def torques(self, quantities: dict[str, Any], memory: dict[str, Any]) -> np.ndarray:
        """Torques (N m, 4) for one environment from its decoded observation."""

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        batch, single = bound_batch(self, observation, np.float64)
        n = batch.shape[0]
        if state is None or len(state) != n:
            state = [self.initial_memory() for _ in range(n)]
        if episode_start is not None:
            for i, start in enumerate(np.atleast_1d(episode_start)):
                if start:
                    state[i] = self.initial_memory()
        decoded = self.env.decode_observation(batch)
        actions = np.empty((n, 4), dtype=np.float32)
        for i in range(n):
            q = {k: v[i] for k, v in decoded.items()}
            actions[i] = self.env.torque_to_action(self.torques(q, state[i]))
        return (actions[0] if single else actions), state
