"""PPO exploration noise that does not depend on the state: ``policy: HeldNoisePolicy`` in a config.

SB3's gSDE draws a noise *matrix* every ``sde_sample_freq`` steps and adds ``latent(s) @ matrix`` to the
action mean, ``latent(s)`` being the actor's last hidden layer (with a linear actor, the normalised input
itself). Held for 10 steps, that is a random *feedback law* on top of the policy: on a torque policy whose
law has a positive gain on the applied torque (the integral-like laws of docs/agents.md, version 1.0), a
perturbation of that gain by its noise makes the loop unstable within the holding time, so gSDE charges
exactly those laws for locks.

This policy keeps everything of gSDE (the noise held for ``sde_sample_freq`` steps, one draw per env, the
learned log std, the exact Gaussian log-probabilities PPO needs) but feeds the noise a constant latent of
one: every ``sde_sample_freq`` steps each env draws one Gaussian offset per action, ``N(0, exp(log_std)^2)``,
held until the next draw, whatever the state (piecewise-constant, temporally correlated exploration). The
action mean, and so the deterministic policy, is SB3's ``MlpPolicy`` unchanged; a saved model needs nothing
else to be rebuilt.
"""

from __future__ import annotations

import torch
from stable_baselines3.common.policies import ActorCriticPolicy

__all__ = ["HeldNoisePolicy"]


class HeldNoisePolicy(ActorCriticPolicy):
    """SB3's ``ActorCriticPolicy`` whose gSDE noise sees a constant latent (module docstring); needs ``use_sde``."""

    def __init__(self, *args, **kwargs) -> None:
        if not kwargs.get("use_sde", False):
            raise ValueError("policy HeldNoisePolicy needs use_sde: true (its held noise is gSDE's, with a "
                             "constant latent; sde_sample_freq sets how long each draw is held)")
        super().__init__(*args, **kwargs)

    def _build(self, lr_schedule) -> None:
        super()._build(lr_schedule)
        # the noise's log std over a latent of width 1 (one std per action), then the optimizer over it
        _, self.log_std = self.action_dist.proba_distribution_net(
            latent_dim=self.mlp_extractor.latent_dim_pi, latent_sde_dim=1, log_std_init=self.log_std_init)
        self.optimizer = self.optimizer_class(self.parameters(), lr=lr_schedule(1), **self.optimizer_kwargs)

    def _get_action_dist_from_latent(self, latent_pi: torch.Tensor):
        mean_actions = self.action_net(latent_pi)
        return self.action_dist.proba_distribution(mean_actions, self.log_std, torch.ones_like(latent_pi[..., :1]))
