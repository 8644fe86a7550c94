"""The one agent protocol: stable-baselines3's ``predict(observation, state, episode_start, deterministic)``.

Rule-based controllers subclass :class:`Controller`: they see the decoded observations (SI units) of a
batch of environments at once, as arrays with a leading batch axis, and keep their memory in ``state`` (a
dict of such arrays), whose rows restart at ``episode_start``. Every operation is row by row, so a row's
actions are the same bits whatever batch it comes in (the batched evaluation relies on it, and a test checks
it). ``bind(env)`` gives them the observation layout and scales; ``on_reset(env, info, index)`` (optional)
lets scenario-aware baselines see the scenario of the episode of batch row ``index``, and
``on_reset_batch(envs, infos)`` those of a whole batch at once (searches batched over the scenarios).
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


def restart_memory(agent: Any, state: Any, n: int, episode_start) -> dict[str, np.ndarray]:
    """A rule-based controller's memory for a batch of ``n`` rows: ``agent.initial_memory(n)`` when ``state`` is
    not a memory of n rows, else ``state`` with the rows of ``episode_start`` restarted, in place."""
    if not (isinstance(state, dict) and all(np.shape(v)[:1] == (n,) for v in state.values())):
        return agent.initial_memory(n)
    if episode_start is not None:
        starts = np.broadcast_to(np.atleast_1d(np.asarray(episode_start, dtype=bool)), (n,))
        if starts.any():
            for key, value in agent.initial_memory(n).items():
                state[key][starts] = value[starts]
    return state


class Agent(ABC):
    """Anything with SB3's predict signature; ``name`` labels it in tables."""

    name = "agent"

    def bind(self, env: Any) -> "Agent":
        return self

    def on_reset(self, env: Any, info: dict[str, Any], index: int = 0) -> None:
        """Called by the evaluation at every episode start, for the episode in row ``index`` of the batches the
        agent is asked to predict for (scenario-aware baselines use it)."""

    def on_reset_batch(self, envs: Any, infos: list[dict[str, Any]]) -> None:
        """:meth:`on_reset` for the episodes starting in every row of a batch (row i: ``envs[i]``)."""
        for i, (env, info) in enumerate(zip(envs, infos)):
            self.on_reset(env, info, i)

    @abstractmethod
    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        """(action, state) for one observation or a batch, as stable-baselines3's predict."""


class Controller(Agent):
    """A rule-based controller acting on decoded observations; subclasses implement :meth:`torques` over a
    batch and :meth:`initial_memory` for their per-row memory."""

    def __init__(self) -> None:
        self.env = None

    def bind(self, env: Any) -> "Controller":
        self.env = env.unwrapped if hasattr(env, "unwrapped") else env
        self.dt = self.env.control_interval_s
        self.rw = self.env.wheel_radius_m
        self.max_torque_nm = self.env.max_torque_nm
        return self

    def initial_memory(self, n: int) -> dict[str, np.ndarray]:
        """The memory of ``n`` fresh episodes: arrays with a leading axis of n."""
        return {}

    @abstractmethod
    def torques(self, quantities: dict[str, np.ndarray], memory: dict[str, np.ndarray]) -> np.ndarray:
        """Torques (N m, (n, 4)) for a batch from its decoded observations (arrays (n, ...)); updates
        ``memory`` in place. Row by row: no row's result may depend on another row."""

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        batch, single = bound_batch(self, observation, np.float64)
        state = restart_memory(self, state, batch.shape[0], episode_start)
        decoded = self.env.decode_observation(batch)
        actions = self.env.torque_to_action(self.torques(decoded, state))
        return (actions[0] if single else actions), state


class ScenarioValues:
    """A value per batch row chosen for the row's episode (an optimal torque, a creep target), set at
    ``on_reset``; ``rows(n, missing)`` gives them as an array, filling rows never set with ``missing()``
    (a lone env predicting before any reset)."""

    def __init__(self) -> None:
        self.values: dict[int, float] = {}

    def set(self, index: int, value: float) -> None:
        self.values[int(index)] = float(value)

    def rows(self, n: int, missing) -> np.ndarray:
        if any(i not in self.values for i in range(n)):
            value = missing()
            for i in range(n):
                self.values.setdefault(i, value)
        return np.array([self.values[i] for i in range(n)])
