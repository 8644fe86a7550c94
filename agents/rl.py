"""Stable-baselines3 policies loaded from a run folder, behind the common predict protocol."""

from __future__ import annotations

import pickle
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from .base import Agent, bound_batch
from .features import FeatureFilter, check_adhesion, check_floor, check_saturation, policy_features, with_creep_estimate
from .vec_env import filtered_structure, share_action
from .wheel_agents import wheel_observations

__all__ = ["RLAgent", "HeldAgent", "load"]


def _resolve(path: Path, which: str) -> tuple[Path, Path, Path | None]:
    """(model .zip, run folder, normalisation .pkl or None) of a run folder or any model a run wrote:
    RUN/model.zip (RUN/vecnormalize.pkl), RUN/checkpoints/model_N_steps.zip
    (RUN/checkpoints/model_vecnormalize_N_steps.pkl), RUN/eval/best_model.zip (RUN/eval/best_vecnormalize.pkl)."""
    if not path.exists():
        raise FileNotFoundError(f"agent {str(path)!r}: no such run folder or model file")
    model = path / f"{which}.zip" if path.is_dir() else path
    if model.suffix != ".zip" or not model.exists():
        raise FileNotFoundError(f"agent {str(path)!r}: no model at {model} (a run folder or a model .zip)")
    run = model.parent
    for candidate in (model.parent, model.parent.parent):
        if (candidate / "config.yml").exists():
            run = candidate
            break
    stem = model.stem
    if stem.startswith("model_") and stem.endswith("_steps"):              # a checkpoint
        norm = model.parent / f"model_vecnormalize_{stem[len('model_'):]}.pkl"
    elif stem == "best_model":
        norm = model.parent / "best_vecnormalize.pkl"
    else:
        norm = model.parent / "vecnormalize.pkl"
    return model, run, (norm if norm.exists() else None)


def load(path: str | Path, which: str = "model"):
    """Any model a training run wrote, as an agent with ``predict()``: a run folder (its final
    model), a checkpoint, or ``eval/best_model.zip``; with its run's feature transform and the
    observation normalisation saved beside it (see :class:`RLAgent`). A run whose policy sets creep
    targets (``action: creep_target``) comes with its inner loop, and one whose policy sets the torques'
    rate (``action: torque_rate``) with its integrator, so that every agent speaks torques."""
    agent = RLAgent(path, which)
    if agent.decision_interval_s is not None:         # a torque policy without memory (checked in RLAgent)
        return HeldAgent(agent, agent.decision_interval_s)
    if agent.action == "creep_target":
        from .creep_control import CreepTargetAgent

        return CreepTargetAgent(agent)
    if agent.action == "torque_rate":
        from .torque_rate import TorqueRateAgent, rate_settings

        return TorqueRateAgent(agent, *rate_settings(agent.hyper.get("torque_rate")))
    return agent


class RLAgent(Agent):
    """A saved PPO or SAC model with its observation normalisation and feature transform.

    ``path``: a run folder (model.zip, vecnormalize.pkl, config.yml) or any model .zip the run wrote
    (checkpoints/model_N_steps.zip, eval/best_model.zip): the run's config.yml is found beside it or
    one folder up, and the normalisation saved with that model is used. The observation goes through
    the same steps as in training: creep features (if configured), the split into one row per wheel
    (``wheel_agents``, whose four answers are stacked back into the env's action), their low-pass copy
    (``feature_filter``, whose per-env filter is the predict ``state``, restarted at ``episode_start``), then
    the saved VecNormalize statistics (frozen); a policy with one action for the four wheels
    (``shared_action``) has it repeated for each.
    """

    def __init__(self, path: str | Path, which: str = "model") -> None:
        from .training import RECURRENT_POLICY, algo_class, check_decision_interval

        model_path, folder, norm_path = _resolve(Path(path), which)
        cfg_path = folder / "config.yml"
        cfg = yaml.safe_load(cfg_path.read_text()) if cfg_path.exists() else {}
        hyper = cfg.get("hyperparameters") or {}
        self.algo = cfg.get("algo") or ("sac" if "sac" in model_path.name.lower() else "ppo")
        try:
            model_cls = algo_class(self.algo, hyper.get("policy"), hyper.get("variant"), hyper.get("bound_loss"))
        except ValueError as err:
            raise ValueError(f"{cfg_path}: {err}") from None
        self.recurrent = hyper.get("policy") == RECURRENT_POLICY
        self.features = hyper.get("features")
        self.creep_saturation = check_saturation(hyper.get("creep_saturation"))
        self.creep_floor_mps = check_floor(hyper.get("creep_floor_mps"))
        self.adhesion_estimate = check_adhesion(hyper.get("adhesion_estimate"))
        self.creep_wide = check_saturation(hyper.get("creep_wide_saturation"), "creep_wide_saturation")
        self.hyper = hyper
        self.action = hyper.get("action", "torque")
        self.wheel_agents = bool(hyper.get("wheel_agents", False))
        self.shared_action = bool(hyper.get("shared_action", False))
        self.model = model_cls.load(model_path, device="cpu")
        self._lean = _lean_policy(self.model) if not self.recurrent else None
        self.obs_rms = None
        if norm_path is not None:
            with norm_path.open("rb") as fh:
                vn = pickle.load(fh)
            if getattr(vn, "norm_obs", False):
                self.obs_rms, self.clip_obs, self.epsilon = vn.obs_rms, vn.clip_obs, vn.epsilon
        elif (hyper.get("normalize") or {}).get("norm_obs"):
            raise FileNotFoundError(f"{model_path}: its run normalises observations, but no normalisation was saved "
                                    f"with this model (looked for it beside it)")
        self.name = f"{self.algo}:{folder.name}" + ("" if model_path.name == "model.zip" else f"/{model_path.stem}")
        try:
            self.decision_interval_s = check_decision_interval(hyper)
        except ValueError as err:
            raise ValueError(f"{cfg_path}: {err}") from None
        self.feature_filter = hyper.get("feature_filter")
        self.filter = None
        self.env = None
        self.structure: dict[str, slice] | None = None

    def bind(self, env: Any) -> "RLAgent":
        """Bind to an env: its layout gives the policy input's (``structure``: the env's observation, then
        the torque-rate commands and the creep estimates where the run appends them, as its training
        wrappers did), which the per-wheel split and the feature filter read."""
        self.env = env.unwrapped if hasattr(env, "unwrapped") else env
        structure, n = dict(self.env.observation_structure), self.env.observation_space.shape[0]
        if self.action == "torque_rate":                 # TorqueRateAgent.policy_input appends the commands
            from .torque_rate import with_command_slice

            structure, n = with_command_slice(structure, n), n + 4
        if self.features == "creep":
            structure = with_creep_estimate(structure, n, self.adhesion_estimate, self.creep_wide is not None)
        self.structure = structure
        if self.feature_filter:
            # the filter steps once a decision, as in training
            self.filter = FeatureFilter(self.feature_filter, self.decision_interval_s or self.env.control_interval_s,
                                        structure)
            # wheel agents split the filtered input, as VecWheelAgents does over VecFeatureFilter
            width = max(part.stop for part in structure.values())
            self.split_structure = filtered_structure(structure, self.filter, width)
        else:
            self.split_structure = structure
        return self

    def transform(self, observation: np.ndarray, state: np.ndarray | None = None,
                  episode_start: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray | None]:
        """(the policy's input, the feature filter's new state: None without one) for ``observation``."""
        obs = np.asarray(observation, dtype=np.float32)
        if self.features == "creep":
            if self.env is None:
                raise RuntimeError("RLAgent.bind(env) must be called first: the features need the observation layout")
            feats = policy_features(obs, self.env.observation_structure, self.env.wheel_radius_m,
                                    self.creep_saturation, self.adhesion_estimate, self.creep_floor_mps,
                                    self.creep_wide)
            obs = np.concatenate([obs, feats], axis=-1)
        if self.feature_filter:
            if self.filter is None:
                raise RuntimeError("RLAgent.bind(env) must be called first: the feature filter needs the control interval")
            batch = obs[None] if obs.ndim == 1 else obs
            start = (None if episode_start is None
                     else np.broadcast_to(np.atleast_1d(episode_start).astype(bool), batch.shape[:1]))
            out, state = self.filter.apply(batch, state, start)
            obs = out[0] if obs.ndim == 1 else out
        else:
            state = None
        if self.wheel_agents:                            # one row per wheel (agents.wheel_agents)
            obs = wheel_observations(obs, self.split_structure)
        if self.obs_rms is not None:
            obs = np.clip((obs - self.obs_rms.mean) / np.sqrt(self.obs_rms.var + self.epsilon),
                          -self.clip_obs, self.clip_obs).astype(np.float32)
        return obs, state

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        """SB3's predict; ``state`` is the feature filter's (None without one), and for a recurrent policy
        the pair (feature filter's, LSTM's), both restarted at ``episode_start``."""
        single = np.ndim(observation) == 1
        lstm = None
        if self.recurrent:
            state, lstm = state if isinstance(state, tuple) and len(state) == 2 else (None, None)
        obs, state = self.transform(observation, state, episode_start)
        rows = obs.reshape(-1, obs.shape[-1])            # wheel agents: one row per wheel
        if self.recurrent:
            starts = np.zeros(rows.shape[0], dtype=bool)
            if episode_start is not None:                # one flag per env, repeated over its rows
                flags = np.atleast_1d(episode_start).astype(bool)
                starts = np.repeat(flags, rows.shape[0] // max(flags.size, 1))
            if lstm is None or np.shape(lstm[0])[1] != rows.shape[0]:
                lstm, starts = None, np.ones(rows.shape[0], dtype=bool)
            action, lstm = self.model.predict(rows, lstm, starts, deterministic)
        elif deterministic and self._lean is not None:
            action = self._lean(rows)
        else:
            action, _ = self.model.predict(rows, None, None, deterministic)
        if self.shared_action:                           # one value for the four wheels
            action = share_action(action)
        elif self.wheel_agents:                          # the four wheel agents' answers, stacked
            action = action.reshape(-1, 4)
        if single:
            action = action[0]
        return action, ((state, lstm) if self.recurrent else state)


def _lean_policy(model):
    """For a plain SB3 ``ActorCriticPolicy`` (PPO's ``MlpPolicy``, unsquashed; or ``HeldNoisePolicy``, whose
    mean is the same): a function giving the deterministic action of a batch of rows, bit for bit SB3's
    ``predict(deterministic=True)`` (the same modules on the same float32 input, then the clip to the action
    space), without its per-call costs (``set_training_mode`` walking the modules, the checks, building the
    action distribution), which made up two thirds of an evaluation step's policy time. Any other policy
    (SAC's actor, ``WheelSharedPolicy``, squashed outputs): None, and SB3's own predict is used."""
    import torch
    from stable_baselines3.common.policies import ActorCriticPolicy

    from .held_noise import HeldNoisePolicy

    policy = model.policy
    if type(policy) not in (ActorCriticPolicy, HeldNoisePolicy) or policy.squash_output:
        return None
    policy.set_training_mode(False)
    low, high = model.action_space.low, model.action_space.high
    shape = model.action_space.shape

    def act(rows: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            features = policy.extract_features(torch.as_tensor(rows), policy.pi_features_extractor)
            mean = policy.action_net(policy.mlp_extractor.forward_actor(features))
        return np.clip(mean.numpy().reshape((-1, *shape)), low, high)

    return act


class HeldAgent(Agent):
    """A policy trained to decide every ``interval_s`` (``decision_interval_s``: its training env's control
    interval) on an env that steps finer: it asks the policy at the first step of each interval and holds
    that action for the rest, ``k = interval_s / env.control_interval_s`` steps (a whole number), which is
    what the training env did inside one control interval. ``state`` is (steps into the episode, held actions,
    the policy's state), restarted at ``episode_start``."""

    def __init__(self, policy: RLAgent, interval_s: float) -> None:
        self.policy = policy
        self.interval_s = float(interval_s)
        self.name = policy.name
        self.env = None
        self.repeat = 1

    def bind(self, env: Any) -> "HeldAgent":
        self.env = env.unwrapped if hasattr(env, "unwrapped") else env
        ratio = self.interval_s / self.env.control_interval_s
        if round(ratio) < 1 or abs(ratio - round(ratio)) > 1e-6:
            raise ValueError(f"decision_interval_s = {self.interval_s!r} is not a whole number (1 or more) of the "
                             f"env's control_interval_s = {self.env.control_interval_s!r}")
        self.repeat = int(round(ratio))
        self.policy.bind(env)
        return self

    def on_reset(self, env: Any, info: dict[str, Any]) -> None:
        self.policy.on_reset(env, info)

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
