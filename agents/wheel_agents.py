"""One agent per wheel: parameter sharing with per-wheel credit (``wheel_agents: true`` in a config).

A braking policy's four outputs act on four wheels whose effects on the reward add up: the train's
deceleration is the sum of the four adhesion forces. With the env's one scalar reward, PPO credits every
wheel's exploration with the sum of all four wheels' outcomes, so each wheel's signal is a quarter of the
noise it sees. :class:`VecWheelAgents` turns an SB3 VecEnv of ``N`` HSBrake envs (creep features
appended) into ``4 N`` single-wheel agents that share one policy:

- **observation** of wheel ``i`` (:func:`wheel_observations`): its own wheel speed, contact force,
  applied torque and creep estimate (and its command under ``action: torque_rate``), the train's speed
  and deceleration, and a one-hot of the wheel's position (leading and trailing wheels carry different loads);
- **action**: the wheel's one-dimensional share of the inner action (a creep target, or a torque);
- **reward** (:func:`wheel_rewards`): the env's step reward ``R`` split so that the four shares sum to
  ``R`` exactly,

      r_i = (R - sum_j L_j) / 4 + L_i + G (F_i / sum_j F_j - 1/4),    G = v dt a / (a_ref d_scale),

  where ``L_i`` is the wheel's own lock and creep terms (the env's weights, from the step's flags and
  creeps) and ``G`` the force-dependent part of the env's discount-free shaping ``v dt (a / a_ref - 1) /
  d_scale``. Since ``a`` is about ``sum_j F_j / M``, ``G F_i / sum_j F_j`` is the work of the wheel's own
  adhesion force in the shaping's units: each wheel is paid for its own braking, and the other wheels'
  exploration enters its reward only through the common ``-v dt`` terms. Without shaping (the
  evaluation env) the split is ``(R - sum_j L_j) / 4 + L_i``. The env's documented reward is unchanged; the adhesion forces come from
  the step's info, and the policy never sees them.

An episode ends for all four wheel agents of an env together. The shipped agent
(:class:`agents.rl.RLAgent` with ``wheel_agents``) applies the same split of the observation and stacks
the four answers back into the env's action.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvWrapper

__all__ = ["N_WHEELS", "WHEEL_KEYS", "TRAIN_KEYS", "wheel_layout", "wheel_observations", "wheel_observation_size",
           "wheel_rewards", "VecWheelAgents"]

N_WHEELS = 4
# a wheel's own parts of an observation (those present: "command" only under action: torque_rate) and the
# train's; REQUIRED are what a wheel agent cannot do without
WHEEL_KEYS = ("wheel_speed", "contact_force", "torque", "creep_estimate", "adhesion_estimate", "creep_wide", "command")
TRAIN_KEYS = ("train_speed", "deceleration")
REQUIRED = ("wheel_speed", "contact_force", "torque", "creep_estimate", "train_speed", "deceleration")


def wheel_layout(structure: dict[str, slice]) -> dict[str, list[list[int]]]:
    """``wheel_slices`` (4-wide per-wheel blocks) and ``shared_slices`` (the train's) of an observation
    structure, in its order: the layout of :func:`wheel_observations` and of ``WheelSharedPolicy``."""
    # a feature filter's copies are named "part@tau" (agents.vec_env.filtered_structure)
    wheel = [[s.start, s.stop] for k, s in structure.items() if k.split("@")[0] in WHEEL_KEYS]
    shared = [[s.start, s.stop] for k, s in structure.items() if k.split("@")[0] in TRAIN_KEYS]
    for start, stop in wheel:
        if stop - start != N_WHEELS:
            raise ValueError(f"wheel slice [{start}, {stop}) is not {N_WHEELS} wide")
    return {"wheel_slices": wheel, "shared_slices": shared}


def _check_structure(structure: dict[str, slice]) -> None:
    missing = [k for k in REQUIRED if k not in structure]
    if missing:
        raise ValueError(f"wheel agents need the observation parts {missing} (features: creep, "
                         f"observe_train_speed=True); the observation has {sorted(structure)}")


def wheel_observation_size(structure: dict[str, slice]) -> int:
    """The width of one wheel agent's observation for an observation ``structure``."""
    layout = wheel_layout(structure)
    return len(layout["wheel_slices"]) + sum(b - a for a, b in layout["shared_slices"]) + N_WHEELS


def wheel_observations(obs: np.ndarray, structure: dict[str, slice]) -> np.ndarray:
    """(..., n) observations (with the creep features) -> (..., 4, d) per-wheel observations: the wheel's
    own parts, the train's, and the wheel's position as a one-hot (:func:`wheel_layout`)."""
    _check_structure(structure)
    layout = wheel_layout(structure)
    o = np.asarray(obs, dtype=np.float32)
    own = np.stack([o[..., a:b] for a, b in layout["wheel_slices"]], axis=-1)               # (..., 4, k)
    train = np.concatenate([o[..., a:b] for a, b in layout["shared_slices"]], axis=-1)      # (..., t)
    train = np.broadcast_to(train[..., None, :], own.shape[:-1] + train.shape[-1:])
    position = np.broadcast_to(np.eye(N_WHEELS, dtype=np.float32), own.shape[:-1] + (N_WHEELS,))
    return np.concatenate([own, train, position], axis=-1)


def wheel_rewards(reward: float, info: dict, dt: float, weights: dict[str, float], creep_allowance: float,
                  shaping_deceleration_mps2: float, distance_scale_m: float) -> np.ndarray:
    """The four wheel shares of one env step's reward (the module docstring); they sum to ``reward``."""
    own = -(weights["lock"] * dt * np.asarray(info["locked"], dtype=np.float64)
            + weights["creep"] * dt * np.maximum(np.abs(np.asarray(info["creep"], dtype=np.float64))
                                                 - creep_allowance, 0.0))
    force = np.maximum(np.asarray(info["adhesion_force_n"], dtype=np.float64), 0.0)
    total = force.sum()
    share = force / total if total > 1.0 else np.full(N_WHEELS, 1.0 / N_WHEELS)
    if not shaping_deceleration_mps2 > 0.0:          # no shaping (an evaluation env): equal shares
        return (reward - own.sum()) / N_WHEELS + own
    g = (float(info["speed_mps"]) * dt * float(info["deceleration_mps2"])
         / (shaping_deceleration_mps2 * distance_scale_m))
    return (reward - own.sum()) / N_WHEELS + own + g * (share - 1.0 / N_WHEELS)


class VecWheelAgents(VecEnvWrapper):
    """``venv`` (N HSBrake envs, creep features appended, ``structure`` naming the parts) as 4 N wheel
    agents sharing one policy (the module docstring). Agent ``4 j + i`` is wheel ``i`` of env ``j``."""

    def __init__(self, venv: VecEnv, structure: dict[str, slice]) -> None:
        _check_structure(structure)
        self.structure = dict(structure)
        self.n_inner = venv.num_envs
        get = lambda name: venv.get_attr(name, [0])[0]
        self.dt = float(get("control_interval_s"))
        self.weights = dict(get("weights"))
        self.creep_allowance = float(get("creep_allowance"))
        self.a_ref = float(get("shaping_deceleration_mps2"))
        self.distance_scale_m = float(get("distance_scale_m"))
        inner = venv.action_space
        if inner.shape != (N_WHEELS,):
            raise ValueError(f"wheel agents need an inner action of 4 (one per wheel), got shape {inner.shape}")
        self.size = wheel_observation_size(self.structure)
        obs_space = gym.spaces.Box(-np.inf, np.inf, (self.size,), np.float32)
        act_space = gym.spaces.Box(float(inner.low[0]), float(inner.high[0]), (1,), np.float32)
        super().__init__(venv, obs_space, act_space)
        self.num_envs = N_WHEELS * venv.num_envs          # SB3 sizes its buffers by the agents
        self.reset_infos = [{} for _ in range(self.num_envs)]

    def _split(self, obs: np.ndarray) -> np.ndarray:
        return wheel_observations(obs, self.structure).reshape(-1, self.size)

    def reset(self):
        return self._split(self.venv.reset())

    def step_async(self, actions: np.ndarray) -> None:
        self.venv.step_async(np.asarray(actions, dtype=np.float32).reshape(self.n_inner, N_WHEELS))

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        out_rewards = np.empty(self.num_envs, dtype=np.float32)
        out_infos: list[dict] = []
        for j, info in enumerate(infos):
            out_rewards[N_WHEELS * j:N_WHEELS * (j + 1)] = wheel_rewards(
                float(rewards[j]), info, self.dt, self.weights, self.creep_allowance, self.a_ref,
                self.distance_scale_m)
            terminal = info.get("terminal_observation")
            split = None if terminal is None else wheel_observations(terminal, self.structure)
            for i in range(N_WHEELS):
                wheel_info = dict(info)
                if split is not None:
                    wheel_info["terminal_observation"] = split[i].copy()
                out_infos.append(wheel_info)
        return self._split(obs), out_rewards, np.repeat(dones, N_WHEELS), out_infos

    # the wheel agents of env j share its simulation: attribute queries go to the inner envs
    def _inner(self, indices):
        if indices is None:
            return None
        idx = [indices] if isinstance(indices, int) else list(indices)
        return sorted({int(i) // N_WHEELS for i in idx})

    def get_attr(self, attr_name, indices=None):
        return self.venv.get_attr(attr_name, self._inner(indices))

    def set_attr(self, attr_name, value, indices=None):
        return self.venv.set_attr(attr_name, value, self._inner(indices))

    def env_method(self, method_name, *method_args, indices=None, **method_kwargs):
        return self.venv.env_method(method_name, *method_args, indices=self._inner(indices), **method_kwargs)

    def env_is_wrapped(self, wrapper_class, indices=None):
        return self.venv.env_is_wrapped(wrapper_class, self._inner(indices))
