"""Stable-baselines3 policies loaded from a run folder, behind the common predict protocol, without running code.

SB3's model zip holds the weights (loaded by torch with ``weights_only``) and a JSON of settings in which some
entries are cloudpickled (spaces, the policy class and keywords, schedules, buffers): unpickling them would run
whatever code they name. :func:`load_model` rebuilds every such entry from the run's ``config.yml`` instead
(the policy's spaces from the recipe's training stack, its class and keywords from the recipe, the schedules as
constants for acting), so nothing in the zip is unpickled; a zip with a pickled entry it does not know is refused
unless ``trust=True``. The normalisation statistics are JSON (:mod:`agents.rl.normalization`). A truncated or
malformed file is a :class:`CorruptFileError` naming it.
"""

from __future__ import annotations

import json
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from ..base import Agent
from .actions import CreepTargetAgent, HeldAgent, share_action
from .features import FeatureFilter, check_floor, check_saturation, policy_features, with_creep_estimate
from .checkpoints import read_model_settings
from .policy_net import rowwise_policy
from .normalization import CorruptFileError, UnsafeFileError, load_normalization, normalization_beside
from .sb3_vec_env import filtered_structure

__all__ = ["RLAgent", "load", "load_model", "resolve_model", "chosen_checkpoint", "read_run_config",
           "CorruptFileError", "UnsafeFileError"]


def _no_schedule(progress_remaining: float) -> float:
    return 0.0


# entries of SB3's zip that acting (or resuming, with the schedules from the config) does not need: rebuilt empty
_EMPTY = ("_last_obs", "_last_episode_starts", "_last_original_obs", "ep_info_buffer", "ep_success_buffer",
          "rollout_buffer_class", "replay_buffer_class")


def read_run_config(path: Path) -> dict[str, Any]:
    """A run's ``config.yml`` (safe YAML); a :class:`CorruptFileError` naming it if it is not a run's config."""
    try:
        cfg = yaml.safe_load(Path(path).read_text())
    except FileNotFoundError:
        raise
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as err:
        raise CorruptFileError(f"{path}: not a readable run config ({type(err).__name__})") from None
    if not isinstance(cfg, dict) or not isinstance(cfg.get("hyperparameters", {}), dict):
        raise CorruptFileError(f"{path}: not a run config (a mapping with algo, env and hyperparameters)")
    return cfg


def _policy_spaces(env_id: str, hyper: dict[str, Any]):
    """The observation and action spaces a run's policy sees: its training stack's, built once without
    normalisation (which changes no space)."""
    from .recipe import make_training_env

    cfg = {k: v for k, v in hyper.items() if k != "normalize"}
    venv = make_training_env(env_id, cfg, seed=0, training=False, n_envs=1, env_kwargs=cfg.get("env_kwargs", {}))
    try:
        return venv.observation_space, venv.action_space
    finally:
        venv.close()


def load_model(algo: str, model_path: Path, hyper: dict[str, Any], env_id: str, env: Any = None,
               schedules: dict[str, Any] | None = None, trust: bool = False, device: str = "cpu"):
    """The SB3 model of a run's zip, every pickled entry rebuilt from the recipe ``hyper`` (see the module
    docstring): for acting (``env`` None, the schedules constant) or for resuming a run (``env`` its training
    env, ``schedules`` the config's learning rate and clip range)."""
    from .recipe import algo_class, policy_kwargs_from

    model_path = Path(model_path)
    cls = algo_class(algo)
    data = read_model_settings(model_path)
    pickled = {k for k, v in data.items() if isinstance(v, dict) and ":serialized:" in v}
    spaces = (env.observation_space, env.action_space) if env is not None else _policy_spaces(env_id, hyper)
    policy = hyper.get("policy", "MlpPolicy")
    kwargs = policy_kwargs_from(hyper.get("policy_kwargs") or {})
    if algo == "sac":                               # SB3's off-policy algorithms store use_sde in the keywords
        kwargs["use_sde"] = bool(hyper.get("use_sde", False))
    rebuilt: dict[str, Any] = {k: None for k in _EMPTY}
    rebuilt.update(policy_class=cls.policy_aliases.get(policy, policy) if isinstance(policy, str) else policy,
                   policy_kwargs=kwargs, observation_space=spaces[0], action_space=spaces[1],
                   learning_rate=0.0, lr_schedule=_no_schedule, clip_range=_no_schedule,
                   train_freq=hyper.get("train_freq", 1))
    rebuilt.update(schedules or {})
    unknown = sorted(pickled - set(rebuilt))
    if unknown and not trust:
        raise UnsafeFileError(f"{model_path}: holds pickled entries {unknown} that loading would run as code; "
                              f"load it with trust=True (evaluate.py --trust) only if you trust its origin")
    objects = {k: v for k, v in rebuilt.items() if k in pickled}
    try:
        return cls.load(model_path, env=env, device=device, custom_objects=objects)
    except (zipfile.BadZipFile, EOFError, KeyError, RuntimeError) as err:
        raise CorruptFileError(f"{model_path}: corrupt model file ({type(err).__name__}: "
                               f"{str(err).splitlines()[0][:120] if str(err) else ''})") from None


def chosen_checkpoint(run: Path) -> Path | None:
    """The protocol's choice of a run folder (``eval/validation.json``'s best checkpoint), or None without one."""
    val = Path(run) / "eval" / "validation.json"
    if not val.exists():
        return None
    try:
        best = json.loads(val.read_text())["best"]
        return Path(run) / "eval" / best["model"]
    except (ValueError, KeyError, TypeError):
        raise ValueError(f"{val}: not a validation curve with a best checkpoint") from None


def resolve_model(path: Path, which: str = "model") -> tuple[Path, Path, Path | None]:
    """(model .zip, run folder, normalisation file or None) of a run folder or any model a run wrote.

    A run folder means its protocol-chosen checkpoint where it has one (RUN/eval/model_N_steps.zip with
    RUN/eval/model_vecnormalize_N_steps.json), else its final model (RUN/model.zip, RUN/vecnormalize.json); a
    model file is itself: RUN/checkpoints/model_N_steps.zip (RUN/checkpoints/model_vecnormalize_N_steps.json),
    RUN/eval/best_model.zip (RUN/eval/best_vecnormalize.json). A normalisation saved before the JSON format is
    the ``.pkl`` of the same name."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"agent {str(path)!r}: no such run folder or model file")
    if path.is_dir():
        model = (chosen_checkpoint(path) if which == "model" else None) or path / f"{which}.zip"
    else:
        model = path
    if model.suffix != ".zip" or not model.exists():
        raise FileNotFoundError(f"agent {str(path)!r}: no model at {model} (a run folder or a model .zip)")
    run = model.parent
    for candidate in (model.parent, model.parent.parent):
        if (candidate / "config.yml").exists():
            run = candidate
            break
    return model, run, normalization_beside(model)


def load(path: str | Path, which: str = "model", trust: bool = False):
    """Any model a training run wrote, as an agent with ``predict()``: a run folder (its protocol-chosen
    checkpoint, else its final model), a checkpoint, or ``eval/best_model.zip``; with its run's feature transform and the
    observation normalisation saved beside it (see :class:`RLAgent`). A run whose policy sets creep
    targets (``action: creep_target``, or ``wsp_creep_target`` on HSBrakeWSP-v0) comes with its inner loop, and one whose
    policy decides every ``decision_interval_s`` holds each decision that long, so that every agent speaks
    torques on the standard env."""
    agent = RLAgent(path, which, trust)
    if agent.action == "wsp_creep_target":            # holds its own decisions under the valve loop
        from .wsp_actions import WSPCreepTargetAgent

        return WSPCreepTargetAgent(agent, agent.creep_saturation, agent.decision_interval_s,
                                   agent.hyper.get("creep_target_range"))
    if agent.decision_interval_s is not None:         # a torque policy (checked in RLAgent)
        return HeldAgent(agent, agent.decision_interval_s)
    if agent.action == "creep_target":
        return CreepTargetAgent(agent)
    return agent


class RLAgent(Agent):
    """A saved PPO or SAC model with its observation normalisation and feature transform.

    ``path``: a run folder (config.yml and its chosen checkpoint or model.zip) or any model .zip the run wrote
    (checkpoints/model_N_steps.zip, eval/best_model.zip): the run's config.yml is found beside it or
    one folder up, and the normalisation saved with that model is used. The observation goes through
    the same steps as in training: creep features (if configured), their low-pass copy
    (``feature_filter``, whose per-env filter is the predict ``state``, restarted at ``episode_start``), then
    the saved VecNormalize statistics (frozen); a policy with one action for the four wheels
    (``shared_action``) has it repeated for each. ``trust``: also load a legacy pickled normalisation, or a
    model zip with pickled entries the safe loader does not know (both would run code).
    """

    def __init__(self, path: str | Path, which: str = "model", trust: bool = False) -> None:
        from .recipe import algo_class, check_decision_interval

        model_path, folder, norm_path = resolve_model(Path(path), which)
        cfg_path = folder / "config.yml"
        if not cfg_path.exists():
            raise FileNotFoundError(f"{model_path}: no config.yml beside it or one folder up (a run folder's model)")
        cfg = read_run_config(cfg_path)
        hyper = cfg.get("hyperparameters") or {}
        self.algo = cfg.get("algo")
        try:
            algo_class(self.algo)
        except ValueError as err:
            raise ValueError(f"{cfg_path}: {err}") from None
        self.features = hyper.get("features")
        self.creep_saturation = check_saturation(hyper.get("creep_saturation"))
        self.creep_floor_mps = check_floor(hyper.get("creep_floor_mps"))
        self.hyper = hyper
        self.action = hyper.get("action", "torque")
        self.shared_action = bool(hyper.get("shared_action", False))
        self.model = load_model(self.algo, model_path, hyper, cfg.get("env", "HSBrake-v0"), trust=trust)
        self._rowwise = rowwise_policy(self.model)     # batch-invariant deterministic actions (policy_net)
        self.obs_mean = None
        if norm_path is not None:
            stats = load_normalization(norm_path, trust=trust)
            if stats.norm_obs:
                self.obs_mean, self.obs_var = stats.obs_mean.astype(np.float64), stats.obs_var.astype(np.float64)
                self.clip_obs, self.epsilon = stats.clip_obs, stats.epsilon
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
        the creep estimates where the run appends them, as its training wrappers did), which the feature
        filter reads; ``input_structure`` names the parts of what the policy sees (a filtered copy as
        ``name@tau``)."""
        self.env = env.unwrapped if hasattr(env, "unwrapped") else env
        structure, n = dict(self.env.observation_structure), self.env.observation_space.shape[0]
        if self.features == "creep":
            structure = with_creep_estimate(structure, n)
        if self.action == "wsp_creep_target":            # the valve loop's columns (agents.rl.wsp_actions)
            from .wsp_actions import with_loop_columns

            structure = with_loop_columns(structure, n)
        self.structure = structure
        if self.feature_filter:
            # the filter steps once a decision, as in training
            self.filter = FeatureFilter(self.feature_filter, self.decision_interval_s or self.env.control_interval_s,
                                        structure)
            self.input_structure = filtered_structure(structure, self.filter, max(p.stop for p in structure.values()))
        else:
            self.input_structure = structure
        return self

    def transform(self, observation: np.ndarray, state: np.ndarray | None = None,
                  episode_start: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray | None]:
        """(the policy's input, the feature filter's new state: None without one) for ``observation``."""
        obs = np.asarray(observation, dtype=np.float32)
        if self.features == "creep":
            if self.env is None:
                raise RuntimeError("RLAgent.bind(env) must be called first: the features need the observation layout")
            feats = policy_features(obs, self.env.observation_structure, self.env.wheel_radius_m,
                                    self.creep_saturation, self.creep_floor_mps)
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
        if self.obs_mean is not None:
            obs = np.clip((obs - self.obs_mean) / np.sqrt(self.obs_var + self.epsilon),
                          -self.clip_obs, self.clip_obs).astype(np.float32)
        return obs, state

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        """SB3's predict; ``state`` is the feature filter's (None without one), restarted at ``episode_start``."""
        single = np.ndim(observation) == 1
        obs, state = self.transform(observation, state, episode_start)
        rows = obs.reshape(-1, obs.shape[-1])
        if deterministic and self._rowwise is not None:
            action = self._rowwise(rows)
        else:
            action, _ = self.model.predict(rows, None, None, deterministic)
        if self.shared_action:                           # one value for the four wheels
            action = share_action(action)
        if single:
            action = action[0]
        return action, state
