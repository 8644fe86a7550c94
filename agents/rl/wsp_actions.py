"""The learned WSP's parametrisation on HSBrakeWSP-v0 (``action: wsp_creep_target``, docs/wsp.md): the policy
chooses, every control step, a creep target per wheel in ``[0, CREEP_TARGET_MAX]``, and the valve loop of
``slip-pi-valves`` (:class:`agents.baselines.wsp_valves.SlipPIValves`, the one copy of it: the speed estimate
from the phonic wheels and the accelerometer, the creep PI law, the pressure reached by fill / hold / vent) turns
the targets into the valve commands. A target of 2 % everywhere is exactly ``slip-pi-valves``.

The policy sees the env's observation followed by what the loop knows (:data:`LOOP_COLUMNS`): the estimated train
speed (/ 100 m/s), each wheel's creep against it (saturated as ``c / (|c| + s)`` with the config's
``creep_saturation``, or raw), and each wheel's PI torque as a fraction of the demand's. The loop has state (the
estimate, the integrals), kept per env by the training wrapper (:class:`VecWSPCreepTargets`) and, in the shipped
agent (:class:`WSPCreepTargetAgent`), in its predict ``state``; both run the same steps in the same order, so the
policy acts on the same inputs in training and in evaluation.

With ``decision_interval_s`` (a whole number k of the env's control steps) the policy decides every k steps and
its targets are held between decisions, while the loop still runs at every step: one decision is then worth
enough for an off-policy critic to see (the ``sac`` recipe). In training a batched env ends episodes at any
step; an env whose episode ends inside a hold starts its next one under the loop's own 2 % target (the steps
of ``slip-pi-valves``) until the hold is over, and those steps' rewards count in that episode's statistics
(VecMonitor) but in no transition. So a training episode may start up to k - 1 steps (at most 90 ms at 100 ms
decisions, while the cylinders are still filling through their dead time) before the policy's first decision.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvWrapper

from brake_env.env import SPEED_SCALE_MPS

from ..base import Agent, bound_batch, restart_memory
from ..baselines.slip_loop import wheel_creep
from ..baselines.wsp_valves import SlipPIValves
from .actions import CREEP_TARGET_MAX, decision_steps, targets_from_action

__all__ = ["LOOP_COLUMNS", "with_loop_columns", "WSPCreepLoop", "VecWSPCreepTargets", "WSPCreepTargetAgent",
           "check_target_range"]

# the columns appended to the env's observation: (name, width, low, high)
LOOP_COLUMNS = (("estimated_speed", 1, 0.0, 2.0), ("estimated_creep", 4, -1.0, 1.0), ("loop_torque", 4, 0.0, 1.0))


def with_loop_columns(structure: dict[str, slice], n: int) -> dict[str, slice]:
    """``structure`` (the env's layout of ``n`` columns) with the loop's columns after it."""
    out = dict(structure)
    for name, width, _, _ in LOOP_COLUMNS:
        out[name] = slice(n, n + width)
        n += width
    return out


class WSPCreepLoop:
    """The valve loop under a learned creep target, for a batch of rows: ``observe`` takes a batch of decoded
    observations and returns the loop's columns (float32, (n, 9)); ``commands`` turns the policy's actions into
    valve commands (int64, (n, 4)). ``memory`` is a dict of arrays of n rows (:meth:`initial_memory`)."""

    def __init__(self, cylinder: Any, dt: float, rw: float, saturation: float | None = None,
                 target_range: tuple[float, float] | None = None) -> None:
        self.loop = SlipPIValves().configure(cylinder, dt, rw)
        self.saturation = saturation
        self.target_range = check_target_range(target_range)
        self._bounds = self.target_range or (0.0, CREEP_TARGET_MAX)

    def targets(self, action: np.ndarray) -> np.ndarray:
        """Policy actions in [-1, 1] (clipped) -> creep targets in the config's ``creep_target_range`` (default
        ``[0, CREEP_TARGET_MAX]``), linearly (:func:`agents.rl.actions.targets_from_action`)."""
        return targets_from_action(np.asarray(action, dtype=np.float64).reshape(-1, 4), *self._bounds)

    def action_of(self, target: float) -> float:
        """The action whose target is ``target`` (inside the range)."""
        lo, hi = self._bounds
        return 2.0 * (target - lo) / (hi - lo) - 1.0

    def initial_memory(self, n: int) -> dict[str, np.ndarray]:
        return self.loop.initial_memory(n)

    def observe(self, q: dict[str, np.ndarray], memory: dict[str, np.ndarray]) -> np.ndarray:
        v = self.loop.estimate(q, memory)
        creep = np.clip(wheel_creep(q["wheel_speed_rad_s"], v, self.loop.rw), -1.0, 1.0)
        if self.saturation is not None:
            creep = creep / (np.abs(creep) + self.saturation)
        torque = np.clip(memory["integral"] / self.loop.top_torque_nm(), 0.0, 1.0)
        speed = np.clip(v / SPEED_SCALE_MPS, 0.0, 2.0)[:, None]
        return np.concatenate([speed, creep, torque], axis=1).astype(np.float32)

    def commands(self, q: dict[str, np.ndarray], memory: dict[str, np.ndarray], action: np.ndarray) -> np.ndarray:
        return self.loop.commands(q, memory, self.targets(action)).astype(np.int64)


def _space(base: gym.spaces.Box) -> gym.spaces.Box:
    low = np.concatenate([base.low, *[np.full(w, lo, np.float32) for _, w, lo, _ in LOOP_COLUMNS]])
    high = np.concatenate([base.high, *[np.full(w, hi, np.float32) for _, w, _, hi in LOOP_COLUMNS]])
    return gym.spaces.Box(low.astype(np.float32), high.astype(np.float32), dtype=np.float32)


class VecWSPCreepTargets(VecEnvWrapper):
    """Training: a VecEnv of HSBrakeWSP envs (raw observations) seen through the valve loop: its observations
    are the env's followed by the loop's columns (terminal observations too, from their own episode's loop), its
    action the four creep targets in [-1, 1] (:meth:`WSPCreepLoop.targets`), held for ``decision_interval_s``."""

    def __init__(self, venv: VecEnv, saturation: float | None = None, decision_interval_s: float | None = None,
                 target_range: tuple[float, float] | None = None) -> None:
        if not venv.get_attr("observation_structure", [0])[0].get("valve"):
            raise ValueError("action: wsp_creep_target drives HSBrakeWSP-v0's valves; the env has no valve "
                             "observation (not a WSP env)")
        base = venv.observation_space
        self.structure = with_loop_columns(dict(venv.get_attr("observation_structure", [0])[0]), base.shape[0])
        self.loop = WSPCreepLoop(venv.get_attr("_cyl_params", [0])[0], float(venv.get_attr("control_interval_s", [0])[0]),
                                 float(venv.get_attr("wheel_radius_m", [0])[0]), saturation, target_range)
        self._decode = lambda obs: venv.env_method("decode_observation", obs, indices=[0])[0]
        super().__init__(venv, observation_space=_space(base),
                         action_space=gym.spaces.Box(-1.0, 1.0, (4,), np.float32))
        self.memory = self.loop.initial_memory(venv.num_envs)
        self._q: dict[str, np.ndarray] | None = None
        self.repeat = decision_steps(decision_interval_s, float(venv.get_attr("control_interval_s", [0])[0]))
        # the action of the loop's own target, for an env whose next episode starts inside a hold
        self._default = self.loop.action_of(self.loop.loop.target)
        self._held = np.zeros((venv.num_envs, 4))

    def _augment(self, obs: np.ndarray, memory: dict[str, np.ndarray]) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        q = self._decode(obs)
        return np.concatenate([obs, self.loop.observe(q, memory)], axis=-1), q

    def reset(self):
        self.memory = self.loop.initial_memory(self.num_envs)
        out, self._q = self._augment(self.venv.reset(), self.memory)
        return out

    def step_async(self, actions: np.ndarray) -> None:
        self._held = np.asarray(actions, dtype=np.float64).reshape(self.num_envs, 4)

    def _substep(self, actions: np.ndarray):
        self.venv.step_async(self.loop.commands(self._q, self.memory, actions))
        obs, rewards, dones, infos = self.venv.step_wait()
        for i, info in enumerate(infos):
            if "terminal_observation" in info:          # the ended episode's last observation, on its own loop
                row = {k: v[i:i + 1].copy() for k, v in self.memory.items()}
                last, _ = self._augment(info["terminal_observation"][None], row)
                info["terminal_observation"] = last[0]
        fresh = self.loop.initial_memory(self.num_envs)
        for key, value in fresh.items():
            self.memory[key][dones] = value[dones]
        out, self._q = self._augment(obs, self.memory)
        return out, rewards, dones, infos

    def step_wait(self):
        if self.repeat == 1:
            return self._substep(self._held)
        total = np.zeros(self.num_envs, dtype=np.float64)
        ended = np.zeros(self.num_envs, dtype=bool)
        kept: list[Any] = [None] * self.num_envs
        for _ in range(self.repeat):
            out, rewards, dones, infos = self._substep(np.where(ended[:, None], self._default, self._held))
            if (dones & ended).any():
                rows = np.flatnonzero(dones & ended).tolist()
                raise RuntimeError(f"env rows {rows}: an episode ended within {self.repeat} control steps of its "
                                   f"start (decision_interval_s longer than an episode)")
            total += np.where(ended, 0.0, rewards)
            for i in np.flatnonzero(~ended):
                kept[i] = infos[i]
            ended |= dones
        return out, total.astype(np.float32), ended, kept


class WSPCreepTargetAgent(Agent):
    """A trained ``wsp_creep_target`` policy with its valve loop, speaking valve commands to HSBrakeWSP-v0 (SB3's
    predict protocol). ``state`` is ``(loop memory, policy state)``, restarted at ``episode_start``."""

    def __init__(self, policy: Any, saturation: float | None = None, decision_interval_s: float | None = None,
                 target_range: tuple[float, float] | None = None) -> None:
        self.policy = policy              # agents.rl.RLAgent: its feature filter and normalisation, then the model
        self.name = policy.name
        self.saturation = saturation
        self.target_range = check_target_range(target_range)
        self.decision_interval_s = decision_interval_s
        self.repeat = 1
        self.env = None
        self.loop: WSPCreepLoop | None = None

    def bind(self, env: Any) -> "WSPCreepTargetAgent":
        self.env = env.unwrapped if hasattr(env, "unwrapped") else env
        if not hasattr(self.env, "_cyl_params"):
            raise ValueError(f"{self.name} drives HSBrakeWSP-v0's valves; got {type(self.env).__name__}")
        self.loop = WSPCreepLoop(self.env._cyl_params, self.env.control_interval_s, self.env.wheel_radius_m,
                                 self.saturation, self.target_range)
        self.repeat = decision_steps(self.decision_interval_s, self.env.control_interval_s)
        self.policy.bind(env)
        return self

    def initial_memory(self, n: int) -> dict[str, np.ndarray]:
        memory = self.loop.initial_memory(n)
        if self.repeat > 1:               # steps into the episode, and the targets (as actions) held since a decision
            memory.update(decision_count=np.zeros(n, dtype=np.int64), held_action=np.zeros((n, 4)))
        return memory

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        batch, single = bound_batch(self, observation, np.float32)
        n = batch.shape[0]
        memory, policy_state = state if isinstance(state, tuple) and len(state) == 2 else (None, None)
        memory = restart_memory(self, memory, n, episode_start)
        q = self.env.decode_observation(batch)
        inputs = np.concatenate([batch, self.loop.observe(q, memory)], axis=-1)
        if self.repeat == 1:
            action, policy_state = self.policy.predict(inputs, policy_state, episode_start, deterministic)
        else:                             # decide at the first step of each interval, hold for the rest
            ask = memory["decision_count"] % self.repeat == 0
            if ask.any():                 # row by row (the policy's actions are batch-invariant): ask every row
                fresh, policy_state = self.policy.predict(inputs, policy_state, episode_start, deterministic)
                memory["held_action"][ask] = np.asarray(fresh, dtype=np.float64).reshape(n, 4)[ask]
            memory["decision_count"] += 1
            action = memory["held_action"]
        valves = self.loop.commands(q, memory, action)
        return (valves[0] if single else valves), (memory, policy_state)


def check_target_range(value: Any) -> tuple[float, float] | None:
    """``creep_target_range`` of a config: None (the default, ``[0, CREEP_TARGET_MAX]``) or ``[lo, hi]`` with
    0 <= lo < hi < 0.5 (the valve loop's allowed targets); a ValueError names anything else."""
    if value is None:
        return None
    ok = (isinstance(value, (list, tuple)) and len(value) == 2
          and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value))
    if not ok or not (0.0 <= float(value[0]) < float(value[1]) < 0.5):
        raise ValueError(f"creep_target_range = {value!r} is outside the allowed range: [lo, hi] with "
                         f"0 <= lo < hi < 0.5")
    return float(value[0]), float(value[1])
