"""A recipe's config as stable-baselines3 objects: the training env, the algorithm, schedules, policy keywords.

A recipe is one entry of ``agents/rl/hyperparams.yml`` (keyed by env id, then algorithm, in RL Zoo's way) or a
run's own ``config.yml``; :mod:`agents.training.experiment` turns it into a run folder.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from stable_baselines3.common.callbacks import BaseCallback

__all__ = ["make_training_env", "training_env_kwargs", "policy_kwargs_from", "ProgressBar", "SaveBest",
           "VEC_ENVS", "ACTIONS", "LinearSchedule", "ConstantSchedule", "schedule_from", "algo_class", "CREEP_FEATURE_OPTIONS",
           "RECIPE_KEYS", "check_decision_interval"]



_ACTIVATIONS = ("tanh", "relu", "elu", "leaky_relu")


FEATURES = ("creep", "none")
# the config keys that shape the creep features (agents.rl.features), read by VecCreepFeatures and RLAgent
CREEP_FEATURE_OPTIONS = ("creep_saturation", "creep_floor_mps")


def _check_features(name: str | None) -> bool:
    if name in (None, "none"):
        return False
    if name == "creep":
        return True
    raise ValueError(f"features = {name!r}: must be 'creep' or 'none'")


ALGOS = ("ppo", "sac", "learned")      # learned: PPO choosing creep targets over the fixed inner loop


def algo_class(algo: str):
    """The SB3 class of a run: ``sac`` -> SAC; ``ppo`` and ``learned`` -> PPO."""
    if algo == "sac":
        from stable_baselines3 import SAC

        return SAC
    if algo not in ("ppo", "learned"):
        raise ValueError(f"algo = {algo!r}: must be one of {ALGOS}")
    from stable_baselines3 import PPO

    return PPO


def policy_kwargs_from(raw: dict[str, Any]) -> dict[str, Any]:
    import torch

    out = dict(raw)
    act = out.get("activation_fn")
    if isinstance(act, str):
        if act not in _ACTIVATIONS:
            raise ValueError(f"activation_fn = {act!r}: must be one of {_ACTIVATIONS}")
        out["activation_fn"] = {"tanh": torch.nn.Tanh, "relu": torch.nn.ReLU, "elu": torch.nn.ELU,
                                "leaky_relu": torch.nn.LeakyReLU}[act]
    return out


class LinearSchedule:
    """``lin_X`` in a config (the RL Zoo's notation): the value falls linearly from X at the start of
    training to 0 at its end (SB3 passes the remaining progress, 1 -> 0); ``lin_X_Y`` falls from X to Y, so that a
    shorter run can follow the first part of a longer run's schedule (``lin_3e-4_1.5e-4`` over 100 k steps is
    ``lin_3e-4`` over 200 k, stopped half way)."""

    final = 0.0          # the class default, for a schedule pickled before ``lin_X_Y`` existed

    def __init__(self, initial: float, final: float = 0.0) -> None:
        self.initial = float(initial)
        self.final = float(final)

    def __call__(self, progress_remaining: float) -> float:
        return self.final + progress_remaining * (self.initial - self.final)     # Y = 0: exactly p X, as lin_X was

    def __repr__(self) -> str:
        return f"lin_{self.initial:g}" if self.final == 0.0 else f"lin_{self.initial:g}_{self.final:g}"


class ConstantSchedule:
    """A constant rate as a schedule (what SB3 makes of a number), for a resumed run's ``lr_schedule``."""

    def __init__(self, value: float) -> None:
        self.value = float(value)

    def __call__(self, progress_remaining: float) -> float:
        return self.value


def schedule_from(name: str, value: Any) -> Any:
    """A config's number, ``lin_X`` or ``lin_X_Y`` -> :class:`LinearSchedule` (for learning_rate, clip_range)."""
    if isinstance(value, str):
        usage = f"{name} = {value!r}: must be a number, 'lin_X' (linear from X to 0) or 'lin_X_Y' (from X to Y)"
        if not value.startswith("lin_"):
            raise ValueError(usage)
        parts = value[4:].split("_")
        if len(parts) not in (1, 2):
            raise ValueError(usage)
        try:
            initial, final = float(parts[0]), (float(parts[1]) if len(parts) == 2 else 0.0)
        except ValueError:
            raise ValueError(usage) from None
        if not (math.isfinite(initial) and initial > 0.0):
            raise ValueError(f"{name} = {value!r}: X must be > 0 and finite")
        if not (math.isfinite(final) and 0.0 <= final <= initial):
            raise ValueError(f"{name} = {value!r}: Y must be in [0, X] = [0, {initial:g}]")
        return LinearSchedule(initial, final)
    return value


VEC_ENVS = ("batched", "dummy", "subproc")

# the keys of a recipe that shape the env, its wrappers and the run rather than the SB3 algorithm (the rest are
# the algorithm's own keywords)
RECIPE_KEYS = ("features", "shaping", "terminate_on_lock", "env_kwargs", "eval_env_kwargs", "n_envs", "vec_env",
               "normalize", "num_threads", "action", "shared_action", "feature_filter", "decision_interval_s",
               "creep_target_range", *CREEP_FEATURE_OPTIONS)

# the policy's action: the four torques (the env's own action), creep targets for the fixed PI loop
# (agents.rl.actions), or, on HSBrakeWSP-v0, creep targets for the valve loop of slip-pi-valves
# (agents.rl.wsp_actions)
ACTIONS = ("torque", "creep_target", "wsp_creep_target")


def check_decision_interval(cfg: dict[str, Any]) -> float | None:
    """``decision_interval_s`` of a config (None: the env's own control interval, 10 ms): the policy decides
    every that many seconds (frame skip at the physics level: the training env's ``control_interval_s``), and
    the shipped agent holds each decision that long on the standard env (:class:`agents.rl.HeldAgent`). Only
    for torque policies without memory: a loop (creep targets, torque rates) or an LSTM would step at the
    interval in training but not when held. With ``action: wsp_creep_target`` the env keeps its control interval
    and the valve loop runs at every step under a creep target held for the interval
    (:class:`agents.rl.wsp_actions.VecWSPCreepTargets` in training, :class:`agents.rl.wsp_actions.WSPCreepTargetAgent`
    when shipped)."""
    value = cfg.get("decision_interval_s")
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not (1e-3 <= float(value) <= 1.0):
        raise ValueError(f"decision_interval_s = {value!r} is outside the allowed range [0.001, 1] s")
    action = cfg.get("action", "torque")
    if action not in ("torque", "wsp_creep_target"):
        raise ValueError(f"decision_interval_s = {value!r} is for torque policies and wsp_creep_target, not action "
                         f"{action!r}")
    if action == "wsp_creep_target" and cfg.get("feature_filter"):
        raise ValueError(f"decision_interval_s = {value!r} with action 'wsp_creep_target' takes no feature_filter")
    return float(value)


SHAPING_OBJECTIVES = ("distance", "time")


def training_env_kwargs(cfg: dict[str, Any]) -> dict[str, Any]:
    """The env keywords of the training distribution: ``env_kwargs`` plus the training-only reward
    options of the config, which are the env's own documented terms (HSBrakeEnv, Rewards):
    ``shaping: {deceleration_mps2: a}`` -> discount-free potential shaping, with ``objective: time`` the
    stop's braking time in place of its distance (``distance_weight 0, time_weight 1`` and the speed
    potential: a step's reward ``dt (a / a_ref - 1)`` at every speed instead of ``v dt (a / a_ref - 1) / 1 km``;
    default ``objective: distance``), ``terminate_on_lock: p`` -> termination with penalty p when a wheel
    locks above the cut-off."""
    kwargs = dict(cfg.get("env_kwargs", {}))
    shaping = cfg.get("shaping")
    if shaping:
        unknown = set(shaping) - {"deceleration_mps2", "objective"}
        if unknown:
            raise ValueError(f"shaping: unknown keys {sorted(unknown)}: allowed are deceleration_mps2, objective")
        kwargs["shaping_deceleration_mps2"] = float(shaping["deceleration_mps2"])
        objective = shaping.get("objective", "distance")
        if objective not in SHAPING_OBJECTIVES:
            raise ValueError(f"shaping.objective = {objective!r}: must be one of {SHAPING_OBJECTIVES}")
        if objective == "time":
            clash = sorted({"distance_weight", "time_weight", "shaping_potential"} & set(kwargs))
            if clash:
                raise ValueError(f"shaping.objective = 'time' sets {clash[0]} itself: remove it from env_kwargs")
            kwargs.update(distance_weight=0.0, time_weight=1.0, shaping_potential="speed")
    if cfg.get("terminate_on_lock") is not None:
        kwargs["terminate_on_lock"] = True
        kwargs["lock_termination_penalty"] = float(cfg["terminate_on_lock"])
    return kwargs


def make_training_env(env_id: str, cfg: dict[str, Any], seed: int, training: bool, n_envs: int | None = None,
                      env_kwargs: dict[str, Any] | None = None, normalize_path: Path | None = None,
                      trust: bool = False):
    """The SB3 VecEnv of a run: the batched simulation (``vec_env: batched``, default; one parallel
    call steps every env), or ``dummy`` / ``subproc``; with episode statistics (VecMonitor), creep targets
    (``action: creep_target``), the creep features (``features: creep``), their low-pass copy
    (``feature_filter``), one action for the four wheels (``shared_action: true``), and VecNormalize.

    The training-only reward options (``shaping``, ``terminate_on_lock``) apply to training envs only:
    evaluation sees the env's own reward."""
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecMonitor, VecNormalize

    from .actions import VecCreepTargets, VecSharedAction
    from .sb3_vec_env import VecCreepFeatures, VecFeatureFilter, make_batched_vec_env

    kwargs = training_env_kwargs(cfg) if training else dict(env_kwargs or {})
    decision = check_decision_interval(cfg)
    action = cfg.get("action", "torque")
    wsp_loop = action == "wsp_creep_target"          # its decisions held by the valve loop's wrapper
    if decision is not None and not wsp_loop:        # the policy decides every decision_interval_s: the env's step
        if "control_interval_s" in kwargs and float(kwargs["control_interval_s"]) != decision:
            raise ValueError(f"control_interval_s = {kwargs['control_interval_s']!r} in the env keywords contradicts "
                             f"decision_interval_s = {decision!r}: set one of them")
        kwargs["control_interval_s"] = decision
    for key, value in list(kwargs.items()):
        if isinstance(value, list):
            kwargs[key] = tuple(value)
    n = n_envs if n_envs is not None else cfg.get("n_envs", 1)
    if not (isinstance(n, int) and not isinstance(n, bool) and n >= 1):
        raise ValueError(f"n_envs = {n!r} is outside the allowed range [1, inf) (an integer)")
    vec = cfg.get("vec_env", "batched")
    if vec not in VEC_ENVS:
        raise ValueError(f"vec_env = {vec!r}: must be one of {VEC_ENVS}")
    features = _check_features(cfg.get("features"))
    if action not in ACTIONS:
        raise ValueError(f"action = {action!r}: must be one of {ACTIONS}")
    if cfg.get("creep_target_range") is not None and not wsp_loop:
        raise ValueError(f"creep_target_range = {cfg['creep_target_range']!r} is for action 'wsp_creep_target', not "
                         f"{action!r}")
    if wsp_loop and features:
        raise ValueError("features = 'creep' with action = 'wsp_creep_target': the valve loop appends its own creep "
                         "estimates (agents.rl.wsp_actions); remove features")
    for key in CREEP_FEATURE_OPTIONS:
        if cfg.get(key) not in (None, False) and not features and not (wsp_loop and key == "creep_saturation"):
            raise ValueError(f"{key} = {cfg[key]!r} needs features: creep")
    if vec == "batched":
        venv = VecMonitor(make_batched_vec_env(env_id, n, seed, kwargs, num_threads=cfg.get("num_threads")))
    else:
        cls = SubprocVecEnv if (vec == "subproc" and n > 1) else DummyVecEnv
        venv = make_vec_env(f"brake_env:{env_id}" if ":" not in env_id else env_id, n_envs=n, seed=seed,
                            env_kwargs=kwargs, vec_env_cls=cls)
    if action == "creep_target":
        venv = VecCreepTargets(venv)
    if wsp_loop:
        from .features import check_saturation
        from .wsp_actions import VecWSPCreepTargets

        venv = VecWSPCreepTargets(venv, check_saturation(cfg.get("creep_saturation")), decision,
                                  cfg.get("creep_target_range"))
    if features:
        venv = VecCreepFeatures(venv, cfg.get("creep_saturation"), cfg.get("creep_floor_mps"))
    if cfg.get("feature_filter"):
        venv = VecFeatureFilter(venv, cfg["feature_filter"])
    if cfg.get("shared_action", False):
        venv = VecSharedAction(venv)
    norm = dict(cfg.get("normalize", {}))
    if normalize_path is not None:                   # a resumed run: its saved statistics (JSON; a pickle with trust)
        from .normalization import apply_normalization, load_normalization

        venv = apply_normalization(load_normalization(normalize_path, trust=trust), venv, training)
        if not training:
            venv.norm_reward = False
        return venv
    if norm:
        if not training:
            norm["norm_reward"] = False
        venv = VecNormalize(venv, training=training, **norm)
    return venv


class SaveBest(BaseCallback):
    """EvalCallback's ``callback_on_new_best``: saves the model and its VecNormalize statistics as
    ``eval/best_model.zip`` and ``eval/best_vecnormalize.json``, atomically (EvalCallback's own save is not), so
    that the best model loads with its normalisation (:func:`agents.rl.loading.load`)."""

    def __init__(self, folder: Path) -> None:
        super().__init__()
        self.folder = Path(folder)

    def _on_step(self) -> bool:
        from .checkpoints import save_state

        save_state(self.model, self.folder / "best_model.zip", self.folder / "best_vecnormalize.json")
        return True


class ProgressBar(BaseCallback):
    """A tqdm progress bar over environment steps (no extra dependency)."""

    def __init__(self, total: int, disable: bool = False) -> None:
        super().__init__()
        self.total = total
        self.disable = disable
        self.bar = None

    def _on_training_start(self) -> None:
        from tqdm import tqdm

        self.bar = tqdm(total=self.total, initial=self.model.num_timesteps, unit="step", disable=self.disable,
                        smoothing=0.05)

    def _on_step(self) -> bool:
        if self.bar is not None:
            self.bar.n = self.model.num_timesteps
            self.bar.refresh() if self.n_calls % 50 == 0 else None
        return True

    def _on_training_end(self) -> None:
        if self.bar is not None:
            self.bar.n = self.model.num_timesteps
            self.bar.close()
