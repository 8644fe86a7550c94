"""PPO with a loss on the action mean outside the action's bounds (``bound_loss: c`` in a ``ppo`` config).

SB3's PPO samples a Gaussian and clips the sample to the action space ([-1, 1] here), and nothing stops
the Gaussian's *mean* from leaving that interval. A mean at -3 with a noise of 0.5 is a deterministic
-1: pushing the mean past a bound is how a policy escapes its own exploration noise, and the shipped torque
policy of version 0.7 does it in 17-45 % of the steps of a 70 m/s dry stop per wheel (means from -2.5 to +3.2):
it brakes bang-bang, 0 or 25 kN m commands averaged by the actuator's lag, which is a relay controller
(docs/agents.md, version 0.9). The bound loss (rl_games' ``bounds_loss_coef``, in Isaac Gym's PPO) charges
``c * sum_i relu(|mu_i| - 1)^2`` per sample, so that the mean stays where the noise acts.

It is part of each minibatch's loss, ``loss = PPO's loss + c * mean(penalty)``, so PPO's gradient clipping
covers it: the wrapped ``evaluate_actions`` hands PPO's ``train`` a log-likelihood that carries the penalty
in its backward pass (:class:`_AddLoss`: the value unchanged, the penalty's gradient added), which spares a
copy of SB3's ``train``. The mean costs one more actor forward pass per minibatch. Logged as
``train/bound_loss`` (its mean over the update's minibatches) and ``train/outside_bound`` (the share of samples
whose mean is outside on some wheel).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import torch as th
from stable_baselines3 import PPO

__all__ = ["BoundedPPO", "bound_penalty", "check_bound_loss"]


def check_bound_loss(value: Any) -> float:
    """The config's ``bound_loss`` (0: off), or a ValueError naming it."""
    if value is None:
        return 0.0
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not (math.isfinite(value) and 0 <= value <= 1e3):
        raise ValueError(f"bound_loss = {value!r} is outside the allowed range [0, 1000] (a loss coefficient, e.g. 1.0)")
    return float(value)


def bound_penalty(mean: th.Tensor, low: th.Tensor, high: th.Tensor) -> th.Tensor:
    """Per sample, ``sum_i relu(mu_i - high_i)^2 + relu(low_i - mu_i)^2``."""
    return (th.relu(mean - high) ** 2 + th.relu(low - mean) ** 2).sum(dim=-1)


class _AddLoss(th.autograd.Function):
    """``carrier`` unchanged in the forward pass; in the backward pass ``extra`` gets gradient 1, so whatever
    loss is built from ``carrier`` is differentiated as that loss plus ``extra``."""

    @staticmethod
    def forward(ctx, carrier: th.Tensor, extra: th.Tensor) -> th.Tensor:
        return carrier.clone()

    @staticmethod
    def backward(ctx, grad: th.Tensor):
        return grad, th.ones((), dtype=grad.dtype, device=grad.device)


class BoundedPPO(PPO):
    """SB3's PPO plus the bound loss of the module docstring (``bound_loss``: its coefficient; 0 is PPO)."""

    def __init__(self, *args: Any, bound_loss: float = 0.0, **kwargs: Any) -> None:
        self.bound_loss = check_bound_loss(bound_loss)
        super().__init__(*args, **kwargs)

    def _setup_model(self) -> None:
        super()._setup_model()
        self._wrap_policy()

    def _wrap_policy(self) -> None:
        policy = self.policy
        original = type(policy).evaluate_actions.__get__(policy)
        low = th.as_tensor(self.action_space.low, dtype=th.float32, device=self.device)
        high = th.as_tensor(self.action_space.high, dtype=th.float32, device=self.device)

        def evaluate_actions(obs, actions):
            values, log_prob, entropy = original(obs, actions)
            if not self.bound_loss or not th.is_grad_enabled():
                return values, log_prob, entropy
            penalty = bound_penalty(policy.get_distribution(obs).distribution.mean, low, high)
            extra = self.bound_loss * penalty.mean()
            self._bound_stats.append((extra.item(), (penalty > 0).float().mean().item()))
            return values, _AddLoss.apply(log_prob, extra), entropy

        policy.evaluate_actions = evaluate_actions

    def train(self) -> None:
        self._bound_stats: list[tuple[float, float]] = []
        super().train()
        if self._bound_stats:
            losses, outside = zip(*self._bound_stats)
            self.logger.record("train/bound_loss", float(np.mean(losses)))
            self.logger.record("train/outside_bound", float(np.mean(outside)))
