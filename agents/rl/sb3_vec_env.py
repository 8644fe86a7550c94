"""stable-baselines3 on the batched simulation: a ``VecEnv`` over :class:`brake_env.vector_env.HSBrakeVectorEnv`.

SB3 speaks its own vector API (``reset() -> obs``; ``step_wait() -> obs, rewards, dones, infos`` with a
list of per-env info dicts, the env reset within the step that ended it and its last observation in
``info["terminal_observation"]``, ``info["TimeLimit.truncated"]``, ``reset_infos``). :class:`BatchedVecEnv`
gives that API to the native vector env, so that ``VecNormalize``, ``VecMonitor``, the callbacks and
``evaluate_policy`` work on it, and every env's simulation still advances in one parallel call.
:class:`VecCreepFeatures` appends the creep features (:mod:`agents.rl.features`) to any VecEnv's observations;
:class:`VecFeatureFilter` adds their low-pass copy (:class:`agents.rl.features.FeatureFilter`).
"""

from __future__ import annotations

from typing import Any, Sequence

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvWrapper

from brake_env.env import unbatch_infos
from brake_env.vector_env import HSBrakeVectorEnv

from .features import FeatureFilter, check_floor, check_saturation, policy_features, with_creep_estimate

__all__ = ["BatchedVecEnv", "VecCreepFeatures", "VecFeatureFilter", "filtered_structure", "make_batched_vec_env",
           "observation_structure"]


def observation_structure(venv: VecEnv) -> dict[str, slice]:
    """The named slices of a VecEnv's observations: those of the outermost wrapper that appended its own
    (its ``structure``: the creep features, their filtered copies), else the HSBrake env's."""
    # walked by hand: SB3's attribute forwarding refuses a name two wrappers define ("ambiguous"), and a
    # getattr default would then fall through to the HSBrake env's layout
    layer = venv
    while layer is not None:
        if "structure" in vars(layer):
            return dict(layer.structure)
        layer = getattr(layer, "venv", None) if isinstance(layer, VecEnvWrapper) else None
    return dict(venv.get_attr("observation_structure", [0])[0])


class BatchedVecEnv(VecEnv):
    """SB3 ``VecEnv`` API over a :class:`HSBrakeVectorEnv` in same-step autoreset mode (as SB3 expects): the
    native vector env resets an ended env within the step and returns its last observation and info as
    ``final_obs`` / ``final_info``, which become SB3's ``terminal_observation`` and the step's info.

    ``envs``: the underlying :class:`~brake_env.env.HSBrakeEnv` instances (for ``get_attr``,
    ``env_method`` and code that reads an env's layout).
    """

    def __init__(self, venv: HSBrakeVectorEnv) -> None:
        if not isinstance(venv, HSBrakeVectorEnv):
            raise TypeError(f"venv must be an HSBrakeVectorEnv, got {type(venv).__name__}")
        if venv.autoreset_mode != AutoresetMode.SAME_STEP:
            raise ValueError(f"venv.autoreset_mode = {venv.autoreset_mode!r}: SB3 needs 'same_step'")
        self.venv = venv
        self.envs = venv.envs
        self._actions: np.ndarray | None = None
        super().__init__(venv.num_envs, venv.single_observation_space, venv.single_action_space)

    def reset(self):
        options = [o or {} for o in self._options]
        if any(o != options[0] for o in options):
            raise ValueError("BatchedVecEnv.reset: every env must get the same options (one reset of the vector env)")
        obs, infos = self.venv.reset(seed=list(self._seeds), options=options[0] or None)
        self.reset_infos = unbatch_infos(infos, self.num_envs)
        self._reset_seeds()
        self._reset_options()
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self):
        if self._actions is None:
            raise RuntimeError("step_wait() called without step_async()")
        obs, rewards, terminations, truncations, infos_b = self.venv.step(self._actions)
        self._actions = None
        dones = terminations | truncations
        infos = unbatch_infos(infos_b, self.num_envs)
        for i, info in enumerate(infos):
            if dones[i]:
                self.reset_infos[i] = {k: v for k, v in info.items() if k not in ("final_obs", "final_info")}
                terminal = info["final_obs"]
                info = infos[i] = info["final_info"]
                info["terminal_observation"] = terminal
            info["TimeLimit.truncated"] = bool(truncations[i] and not terminations[i])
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
    """Observations followed by the 4 creep estimates of :func:`agents.rl.features.creep_features`
    (terminal observations too), for any VecEnv of HSBrake envs; ``saturation``: the config's
    ``creep_saturation`` (None: the creeps themselves); ``floor_mps``: the config's ``creep_floor_mps``."""

    def __init__(self, venv: VecEnv, saturation: float | None = None, floor_mps: float | None = None) -> None:
        self.saturation = check_saturation(saturation)
        self.floor_mps = check_floor(floor_mps)
        base = venv.observation_space
        self._base_structure = observation_structure(venv)
        self.structure = with_creep_estimate(self._base_structure, base.shape[0])
        self.wheel_radius_m = float(venv.get_attr("wheel_radius_m", [0])[0])
        space = gym.spaces.Box(np.concatenate([base.low, np.full(4, -1.0, dtype=np.float32)]),
                               np.concatenate([base.high, np.full(4, 1.0, dtype=np.float32)]), dtype=np.float32)
        super().__init__(venv, observation_space=space)

    def _features(self, obs: np.ndarray) -> np.ndarray:
        feats = policy_features(obs, self._base_structure, self.wheel_radius_m, self.saturation, self.floor_mps)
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
    """The policy input with the low-pass copy of :class:`agents.rl.features.FeatureFilter` (``settings``: the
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


def make_batched_vec_env(env_id: str, n_envs: int, seed: int | None = None, env_kwargs: dict[str, Any] | None = None,
                         num_threads: int | None = None) -> BatchedVecEnv:
    """``gymnasium.make_vec(env_id, n_envs, "vector_entry_point", **env_kwargs)`` for SB3, seeded
    as SB3's ``make_vec_env`` seeds (env i with ``seed + i``)."""
    import brake_env  # noqa: F401  (registers the ids)

    env_id = env_id.split(":", 1)[1] if ":" in env_id else env_id
    venv = gym.make_vec(env_id, num_envs=int(n_envs), vectorization_mode="vector_entry_point",
                        autoreset_mode=AutoresetMode.SAME_STEP, num_threads=num_threads, **(env_kwargs or {}))
    out = BatchedVecEnv(venv)
    if seed is not None:
        out.seed(seed)
    return out
