"""Pieces of train.py that tests and evaluate.py share: env construction, progress, policy kwargs."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from stable_baselines3.common.callbacks import BaseCallback

__all__ = ["make_training_env", "training_env_kwargs", "policy_kwargs_from", "ProgressBar", "SaveNormalization",
           "VEC_ENVS", "LinearSchedule", "schedule_from", "algo_class", "RECURRENT_POLICY", "ExplorationDecay",
           "check_log_std_decay", "CREEP_FEATURE_OPTIONS", "SAC_VARIANTS",
           "check_decision_interval"]

import gymnasium as gym


_ACTIVATIONS = ("tanh", "relu", "elu", "leaky_relu")


FEATURES = ("creep", "none")
# the config keys that shape the creep features (agents.features), read by VecCreepFeatures and RLAgent
CREEP_FEATURE_OPTIONS = ("creep_saturation", "adhesion_estimate", "creep_floor_mps", "creep_wide_saturation")


def _check_features(name: str | None) -> bool:
    if name in (None, "none"):
        return False
    if name == "creep":
        return True
    raise ValueError(f"features = {name!r}: must be 'creep' or 'none'")


RECURRENT_POLICY = "MlpLstmPolicy"     # sb3-contrib's RecurrentPPO (an LSTM before the actor's and critic's MLPs)


# the off-policy learners behind ``algo: sac`` (config key ``variant``): SB3's SAC, or sb3-contrib's TQC (a
# distributional critic whose top quantiles are dropped against overestimation) and CrossQ (batch-renormalised
# critics without target networks, the actor updated every ``policy_delay`` critic steps)
SAC_VARIANTS = ("sac", "tqc", "crossq")


def algo_class(algo: str, policy: Any = None, variant: Any = None, bound_loss: Any = None):
    """The SB3 class of a run: ``sac`` -> SAC, or with ``variant: tqc`` / ``crossq`` sb3-contrib's TQC / CrossQ;
    ``ppo`` / ``learned`` -> PPO, sb3-contrib's RecurrentPPO with ``policy: MlpLstmPolicy`` (a policy with
    memory: docs/agents.md, version 0.7), or with ``bound_loss`` :class:`agents.bounded_ppo.BoundedPPO` (a loss
    on the action mean outside its bounds, version 0.9)."""
    if bound_loss is not None:
        from .bounded_ppo import BoundedPPO, check_bound_loss

        check_bound_loss(bound_loss)
        if algo not in ("ppo", "learned") or policy == RECURRENT_POLICY:
            raise ValueError(f"bound_loss = {bound_loss!r} is for PPO with an MLP policy, not algo {algo!r} with "
                             f"policy {policy!r}")
        return BoundedPPO
    if variant is not None and algo != "sac":
        raise ValueError(f"variant = {variant!r} is for algo 'sac' (one of {SAC_VARIANTS}), not {algo!r}")
    if algo == "sac":
        if policy == RECURRENT_POLICY:
            raise ValueError(f"policy = {RECURRENT_POLICY!r} is for PPO (sb3-contrib's RecurrentPPO), not SAC")
        if variant in (None, "sac"):
            from stable_baselines3 import SAC

            return SAC
        if variant not in SAC_VARIANTS:
            raise ValueError(f"variant = {variant!r}: must be one of {SAC_VARIANTS}")
        try:
            import sb3_contrib
        except ImportError as err:
            raise ImportError(f"variant: {variant} needs sb3-contrib: pip install -e '.[rl]'") from err
        return sb3_contrib.TQC if variant == "tqc" else sb3_contrib.CrossQ
    if algo not in ("ppo", "learned"):
        raise ValueError(f"algo = {algo!r}: must be 'ppo', 'sac' or 'learned'")
    if policy == RECURRENT_POLICY:
        try:
            from sb3_contrib import RecurrentPPO
        except ImportError as err:
            raise ImportError(f"policy: {RECURRENT_POLICY} needs sb3-contrib: pip install -e '.[rl]'") from err
        return RecurrentPPO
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
    training to 0 at its end (SB3 passes the remaining progress, 1 -> 0)."""

    def __init__(self, initial: float) -> None:
        self.initial = float(initial)

    def __call__(self, progress_remaining: float) -> float:
        return progress_remaining * self.initial

    def __repr__(self) -> str:
        return f"lin_{self.initial:g}"


def schedule_from(name: str, value: Any) -> Any:
    """A config's number, or ``lin_X`` -> :class:`LinearSchedule` (for learning_rate, clip_range)."""
    if isinstance(value, str):
        if not value.startswith("lin_"):
            raise ValueError(f"{name} = {value!r}: must be a number or 'lin_X' (linear from X to 0)")
        try:
            initial = float(value[4:])
        except ValueError:
            raise ValueError(f"{name} = {value!r}: must be a number or 'lin_X' (linear from X to 0)") from None
        if not initial > 0.0:
            raise ValueError(f"{name} = {value!r}: X must be > 0")
        return LinearSchedule(initial)
    return value


VEC_ENVS = ("batched", "dummy", "subproc")

# the policy's action: the four torques (the env's own action), their bounded rate of change
# (agents.torque_rate), or creep targets for the fixed PI loop (agents.creep_control)
ACTIONS = ("torque", "torque_rate", "creep_target")


def check_decision_interval(cfg: dict[str, Any]) -> float | None:
    """``decision_interval_s`` of a config (None: the env's own control interval, 10 ms): the policy decides
    every that many seconds (frame skip at the physics level: the training env's ``control_interval_s``), and
    the shipped agent holds each decision that long on the standard env (:class:`agents.rl.HeldAgent`). Only
    for torque policies without memory: a loop (creep targets, torque rates) or an LSTM would step at the
    interval in training but not when held."""
    value = cfg.get("decision_interval_s")
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not (1e-3 <= float(value) <= 1.0):
        raise ValueError(f"decision_interval_s = {value!r} is outside the allowed range [0.001, 1] s")
    action = cfg.get("action", "torque")
    if action != "torque" or cfg.get("policy") == RECURRENT_POLICY:
        raise ValueError(f"decision_interval_s = {value!r} is for torque policies without memory, not action "
                         f"{action!r}" + (f" with policy {RECURRENT_POLICY}" if cfg.get("policy") == RECURRENT_POLICY else ""))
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
            if cfg.get("wheel_agents", False):
                raise ValueError("shaping.objective = 'time' is not for wheel_agents: their per-wheel credit "
                                 "splits the distance objective's shaping")
            kwargs.update(distance_weight=0.0, time_weight=1.0, shaping_potential="speed")
    if cfg.get("terminate_on_lock") is not None:
        kwargs["terminate_on_lock"] = True
        kwargs["lock_termination_penalty"] = float(cfg["terminate_on_lock"])
    return kwargs


def make_training_env(env_id: str, cfg: dict[str, Any], seed: int, training: bool, n_envs: int | None = None,
                      env_kwargs: dict[str, Any] | None = None, normalize_path: Path | None = None):
    """The SB3 VecEnv of a run: the batched simulation (``vec_env: batched``, default; one parallel
    call steps every env), or ``dummy`` / ``subproc``; with episode statistics (VecMonitor), the
    creep features (``features: creep``), their low-pass copy (``feature_filter``), one agent per wheel (``wheel_agents: true``,
    :mod:`agents.wheel_agents`) or one action for the four wheels (``shared_action: true``), and VecNormalize.

    The training-only reward options (``shaping``, ``terminate_on_lock``) apply to training envs only:
    evaluation sees the env's own reward."""
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecMonitor, VecNormalize

    from .vec_env import VecCreepFeatures, make_batched_vec_env

    if cfg.get("wheel_agents", False) and cfg.get("feature_filter") and not cfg["feature_filter"].get("keep_raw", True):
        raise ValueError("wheel_agents needs feature_filter's raw inputs (keep_raw: true): each wheel agent's own "
                         "parts are found by their raw names")
    if cfg.get("wheel_agents", False) and cfg.get("shared_action", False):
        raise ValueError("wheel_agents and shared_action exclude each other: one agent per wheel, or one action "
                         "for the four wheels")
    kwargs = training_env_kwargs(cfg) if training else dict(env_kwargs or {})
    decision = check_decision_interval(cfg)
    if decision is not None:           # the policy decides every decision_interval_s: the env's control interval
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
    for key in CREEP_FEATURE_OPTIONS:
        if cfg.get(key) not in (None, False) and not features:
            raise ValueError(f"{key} = {cfg[key]!r} needs features: creep")
    if vec == "batched":
        venv = VecMonitor(make_batched_vec_env(env_id, n, seed, kwargs, num_threads=cfg.get("num_threads")))
    else:
        cls = SubprocVecEnv if (vec == "subproc" and n > 1) else DummyVecEnv
        venv = make_vec_env(f"brake_env:{env_id}" if ":" not in env_id else env_id, n_envs=n, seed=seed,
                            env_kwargs=kwargs, vec_env_cls=cls)
    action = cfg.get("action", "torque")
    if action not in ACTIONS:
        raise ValueError(f"action = {action!r}: must be one of {ACTIONS}")
    if action == "creep_target":
        from .creep_control import VecCreepTargets

        venv = VecCreepTargets(venv)
    elif action == "torque_rate":
        from .torque_rate import VecTorqueRate, rate_settings

        venv = VecTorqueRate(venv, *rate_settings(cfg.get("torque_rate")))
    if features:
        venv = VecCreepFeatures(venv, cfg.get("creep_saturation"), cfg.get("adhesion_estimate", False),
                                cfg.get("creep_floor_mps"), cfg.get("creep_wide_saturation"))
    if cfg.get("feature_filter"):
        from .vec_env import VecFeatureFilter

        venv = VecFeatureFilter(venv, cfg["feature_filter"])
    if cfg.get("wheel_agents", False):
        from .vec_env import observation_structure
        from .wheel_agents import VecWheelAgents

        venv = VecWheelAgents(venv, observation_structure(venv))
    elif cfg.get("shared_action", False):
        from .vec_env import VecSharedAction

        venv = VecSharedAction(venv)
    norm = dict(cfg.get("normalize", {}))
    if normalize_path is not None:
        venv = VecNormalize.load(str(normalize_path), venv)
        venv.training = training
        if not training:
            venv.norm_reward = False
        return venv
    if norm:
        if not training:
            norm["norm_reward"] = False
        venv = VecNormalize(venv, training=training, **norm)
    return venv


def check_log_std_decay(value: Any) -> float | None:
    """The config's ``log_std_decay`` (nats, None: off; negative: the noise grows), or a ValueError naming it."""
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not (-5 <= value <= 5 and value != 0):
        raise ValueError(f"log_std_decay = {value!r} is outside the allowed range [-5, 5] without 0 "
                         "(nats of log std, e.g. 1.5; negative makes the noise grow)")
    return float(value)


class ExplorationDecay(BaseCallback):
    """``log_std_decay: d`` in a config: lowers the policy's learned log std by ``d * t / T`` at the start of
    each rollout (``t`` env steps done of the run's ``T``), on top of what the gradient does to it, so that the
    exploration noise ends ``exp(-d)`` times what it would be (a negative ``d`` makes it grow). A torque policy
    trained under its own noise learns the margin that noise needs, which the shipped deterministic policy does
    not (docs/agents.md, version 0.7, probes E and G). A resumed run continues the offset from its step count."""

    def __init__(self, decay: float, total_timesteps: int) -> None:
        super().__init__()
        self.decay = float(decay)
        self.total = int(total_timesteps)
        self.applied: float | None = None

    def _offset(self) -> float:
        return -self.decay * min(self.model.num_timesteps / max(self.total, 1), 1.0)

    def _on_training_start(self) -> None:
        if not hasattr(self.model.policy, "log_std"):
            raise ValueError("log_std_decay needs a policy with a learned log std (PPO's MlpPolicy, gSDE or not)")
        self.applied = self._offset()          # a resumed run's saved log std already carries its offset

    def _on_rollout_start(self) -> None:
        import torch

        target = self._offset()
        with torch.no_grad():
            self.model.policy.log_std.add_(target - self.applied)
        self.applied = target
        if getattr(self.model, "use_sde", False):        # draw the exploration matrix from the new std
            self.model.policy.reset_noise(self.model.env.num_envs)

    def _on_step(self) -> bool:
        return True


class SaveNormalization(BaseCallback):
    """Saves the training env's VecNormalize statistics beside a model the callback's parent saves
    (EvalCallback's ``callback_on_new_best``), so that ``eval/best_model.zip`` loads with them
    (``agents.rl.load``)."""

    def __init__(self, path: Path) -> None:
        super().__init__()
        self.path = Path(path)

    def _on_step(self) -> bool:
        norm = self.model.get_vec_normalize_env()
        if norm is not None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            norm.save(str(self.path))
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
