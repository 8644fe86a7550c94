"""stable-baselines3 on the batched simulation: a ``VecEnv`` over :class:`brake_env.vector.HSBrakeVectorEnv`.

SB3 speaks its own vector API (``reset() -> obs``; ``step_wait() -> obs, rewards, dones, infos`` with a
list of per-env info dicts, the env reset within the step that ended it and its last observation in
``info["terminal_observation"]``, ``info["TimeLimit.truncated"]``, ``reset_infos``). :class:`BatchedVecEnv`
gives that API to the native vector env, so that ``VecNormalize``, ``VecMonitor``, the callbacks and
``evaluate_policy`` work on it, and every env's simulation still advances in one parallel call.
:class:`VecCreepFeatures` appends the creep features (:mod:`agents.features`) to any VecEnv's observations;
:class:`VecFeatureFilter` adds their low-pass copy (:class:`agents.features.FeatureFilter`);
:class:`VecSharedAction` gives the four wheels one action.
"""

from __future__ import annotations

from typing import Any, Sequence

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvWrapper

from brake_env.env import unbatch_infos
from brake_env.vector import HSBrakeVectorEnv

from .features import FeatureFilter, check_adhesion, check_floor, check_saturation, policy_features, with_creep_estimate

__all__ = ["BatchedVecEnv", "VecCreepFeatures", "VecFeatureFilter", "VecSharedAction", "filtered_structure", "make_batched_vec_env", "observation_structure",
           "share_action"]


def observation_structure(venv: VecEnv) -> dict[str, slice]:
    """The named slices of a VecEnv's observations: those of the outermost wrapper that appended its own
    (its ``structure``: the torque-rate commands, the creep features), else the HSBrake env's."""
    # walked by hand: SB3's attribute forwarding refuses a name two wrappers define ("ambiguous"), and a
    # getattr default would then fall through to the HSBrake env's layout
    layer = venv
    while layer is not None:
        if "structure" in vars(layer):
            return dict(layer.structure)
        layer = getattr(layer, "venv", None) if isinstance(layer, VecEnvWrapper) else None
    return dict(venv.get_attr("observation_structure", [0])[0])


class BatchedVecEnv(VecEnv):
    """SB3 ``VecEnv`` API over a :class:`HSBrakeVectorEnv` (same-step autoreset, as SB3 expects).

    ``envs``: the underlying :class:`~brake_env.env.HSBrakeEnv` instances (for ``get_attr``,
    ``env_method`` and code that reads an env's layout).
    """

    def __init__(self, venv: HSBrakeVectorEnv) -> None:
        if not isinstance(venv, HSBrakeVectorEnv):
            raise TypeError(f"venv must be an HSBrakeVectorEnv, got {type(venv).__name__}")
        self.venv = venv
        self.envs = venv.envs
        self._actions: np.ndarray | None = None
        super().__init__(venv.num_envs, venv.single_observation_space, venv.single_action_space)

    def reset(self):
        obs = np.empty((self.num_envs, *self.observation_space.shape), dtype=np.float32)
        self.venv._run_in_ahead(range(self.num_envs), self._seeds, None)
        for i, env in enumerate(self.envs):
            obs[i], self.reset_infos[i] = self.venv._reset_env(i, seed=self._seeds[i], options=self._options[i] or None)
        self.venv._obs[:] = obs
        self.venv._reset_once = True
        self._reset_seeds()
        self._reset_options()
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self):
        if self._actions is None:
            raise RuntimeError("step_wait() called without step_async()")
        n = self.num_envs
        obs, rewards, terminations, truncations, infos_b, extras = self.venv._advance(self._actions, np.arange(n))
        self._actions = None
        dones = terminations | truncations
        infos = unbatch_infos(infos_b, n)
        for i, info in enumerate(infos):
            if extras[i]:
                info.update(extras[i])
            info["TimeLimit.truncated"] = bool(truncations[i] and not terminations[i])
            if dones[i]:
                info["terminal_observation"] = obs[i].copy()
                obs[i], self.reset_infos[i] = self.venv._reset_env(i)
        return obs, rewards.astype(np.float32), dones, infos

    def close(self) -> None:
        self.venv.close()

    def _indices(self, indices: Any) -> list[int]:
        if indices is None:
            return list(range(self.num_envs))
        if isinstance(indices, (int, np.integer)):
            return [int(indices)]
        return [int(i) for i in indices]

    def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
        return [getattr(self.envs[i], attr_name) for i in self._indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: Any = None) -> None:
        for i in self._indices(indices):
            setattr(self.envs[i], attr_name, value)

    def env_method(self, method_name: str, *method_args: Any, indices: Any = None, **method_kwargs: Any) -> list[Any]:
        return [getattr(self.envs[i], method_name)(*method_args, **method_kwargs) for i in self._indices(indices)]

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices: Any = None) -> list[bool]:
        return [False for _ in self._indices(indices)]      # the envs are bare HSBrakeEnv instances

    def get_images(self) -> Sequence[np.ndarray | None]:
        return [env.render() if env.render_mode == "rgb_array" else None for env in self.envs]


class VecCreepFeatures(VecEnvWrapper):
    """Observations followed by the 4 creep estimates of :func:`agents.features.creep_features`
    (terminal observations too), for any VecEnv of HSBrake envs; ``saturation``: the config's
    ``creep_saturation`` (None: the creeps themselves); ``adhesion``: the config's ``adhesion_estimate``
    (4 more columns, :func:`agents.features.adhesion_features`); ``floor_mps``: the config's ``creep_floor_mps``;
    ``wide``: the config's ``creep_wide_saturation`` (4 more columns, the creeps at that saturation)."""

    def __init__(self, venv: VecEnv, saturation: float | None = None, adhesion: bool = False,
                 floor_mps: float | None = None, wide: float | None = None) -> None:
        self.saturation = check_saturation(saturation)
        self.wide = check_saturation(wide, "creep_wide_saturation")
        self.floor_mps = check_floor(floor_mps)
        self.adhesion = check_adhesion(adhesion)
        base = venv.observation_space
        self._base_structure = observation_structure(venv)
        self.structure = with_creep_estimate(self._base_structure, base.shape[0], adhesion, self.wide is not None)
        self.wheel_radius_m = float(venv.get_attr("wheel_radius_m", [0])[0])
        n_wide = 0 if self.wide is None else 4
        low = np.concatenate([np.full(4, -1.0), np.zeros(4 if adhesion else 0), np.full(n_wide, -1.0)])
        high = np.concatenate([np.full(4, 1.0), np.full(4 if adhesion else 0, 4.0), np.full(n_wide, 1.0)])
        space = gym.spaces.Box(np.concatenate([base.low, low.astype(np.float32)]),
                               np.concatenate([base.high, high.astype(np.float32)]), dtype=np.float32)
        super().__init__(venv, observation_space=space)

    def _features(self, obs: np.ndarray) -> np.ndarray:
        feats = policy_features(obs, self._base_structure, self.wheel_radius_m, self.saturation, self.adhesion,
                                self.floor_mps, self.wide)
        return np.concatenate([obs, feats], axis=-1)

    def reset(self):
        return self._features(self.venv.reset())

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        for info in infos:
            if "terminal_observation" in info:
                info["terminal_observation"] = self._features(info["terminal_observation"])
        return self._features(obs), rewards, dones, infos


def filtered_structure(structure: dict[str, slice], filt: FeatureFilter, n: int) -> dict[str, slice]:
    """The named slices of the policy input that ``filt`` makes of ``n`` inputs laid out as ``structure``:
    each raw part the policy still sees under its own name, then each filtered copy as ``name@tau`` (e.g.
    ``creep_estimate@0.05``), in the filter's order."""
    def placed(columns: np.ndarray, offset: int, suffix: str = "") -> dict[str, slice]:
        at = {int(col): k for k, col in enumerate(columns)}       # input column -> position among ``columns``
        return {f"{name}{suffix}": slice(offset + at[part.start], offset + at[part.start] + part.stop - part.start)
                for name, part in structure.items() if part.start in at}

    raw, copies = filt.raw_columns(n), filt.copy_columns(n)
    out = placed(raw, 0)
    for copy, tau in enumerate(filt.time_constants_s):
        out.update(placed(copies, len(raw) + copy * len(copies), f"@{tau:g}"))
    return out


class VecFeatureFilter(VecEnvWrapper):
    """The policy input with the low-pass copy of :class:`agents.features.FeatureFilter` (``settings``: the
    config's ``feature_filter``), one filter per env, restarted at each episode's first observation; a
    terminal observation is filtered on from the state of its own episode."""

    def __init__(self, venv: VecEnv, settings: dict[str, Any]) -> None:
        inner = observation_structure(venv)
        self.filter = FeatureFilter(settings, float(venv.get_attr("control_interval_s", [0])[0]), inner)
        super().__init__(venv, observation_space=self.filter.space(venv.observation_space))
        self.structure = filtered_structure(inner, self.filter, venv.observation_space.shape[0])
        self.state: np.ndarray | None = None

    def reset(self):
        out, self.state = self.filter.apply(self.venv.reset(), None, None)
        return out

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        for i, info in enumerate(infos):
            if "terminal_observation" in info:
                last, _ = self.filter.apply(info["terminal_observation"][None], self.state[i:i + 1], None)
                info["terminal_observation"] = last[0]
        out, self.state = self.filter.apply(obs, self.state, dones)
        return out, rewards, dones, infos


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


def make_batched_vec_env(env_id: str, n_envs: int, seed: int | None = None, env_kwargs: dict[str, Any] | None = None,
                         num_threads: int | None = None) -> BatchedVecEnv:
    """``gymnasium.make_vec(env_id, n_envs, "vector_entry_point", **env_kwargs)`` for SB3, seeded
    as SB3's ``make_vec_env`` seeds (env i with ``seed + i``)."""
    import brake_env  # noqa: F401  (registers the ids)

    env_id = env_id.split(":", 1)[1] if ":" in env_id else env_id
    venv = gym.make_vec(env_id, num_envs=int(n_envs), vectorization_mode="vector_entry_point",
                        num_threads=num_threads, **(env_kwargs or {}))
    out = BatchedVecEnv(venv)
    if seed is not None:
        out.seed(seed)
    return out
