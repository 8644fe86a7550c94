"""A policy shared across the four wheels, for PPO (``policy: WheelSharedPolicy`` in a config).

Each wheel's action comes from the same small network, fed with that wheel's own inputs (wheel speed,
contact force, applied torque, creep estimate, and the command under ``action: torque_rate``), the
train's (train speed, deceleration) and a one-hot of the wheel's position, so that it can still treat
the unloaded trailing wheel differently. A wheel's experience then trains the law of all four: four
times the samples per parameter, and a release learned on one wheel serves the others. The critic
sees the whole observation. The output is still the four torque commands (or their rates): there is
no controller in it.

The wheel's inputs are located by the observation's named slices (``observation_structure``), given
to the policy as ``wheel_slices`` / ``shared_slices`` (lists of ``[start, stop]``) by train.py, so a
saved model needs nothing else to be rebuilt.
"""

from __future__ import annotations

from typing import Any

import torch
from torch import nn
from stable_baselines3.common.policies import ActorCriticPolicy

from .wheel_agents import wheel_layout

__all__ = ["WheelSharedPolicy", "wheel_layout"]


class _WheelActor(nn.Module):
    """(B, n_obs) -> (B, 4, hidden): the shared per-wheel network."""

    def __init__(self, wheel_slices, shared_slices, hidden: int, activation) -> None:
        super().__init__()
        self.wheel_idx = [list(range(a, b)) for a, b in wheel_slices]
        self.shared_idx = [i for a, b in shared_slices for i in range(a, b)]
        n_in = len(self.wheel_idx) + len(self.shared_idx) + 4
        self.net = nn.Sequential(nn.Linear(n_in, hidden), activation(), nn.Linear(hidden, hidden), activation())
        self.register_buffer("onehot", torch.eye(4))

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        per_wheel = torch.stack([obs[:, idx] for idx in self.wheel_idx], dim=-1)        # (B, 4, k)
        shared = obs[:, self.shared_idx].unsqueeze(1).expand(-1, 4, -1)               # (B, 4, s)
        onehot = self.onehot.unsqueeze(0).expand(obs.shape[0], -1, -1)
        return self.net(torch.cat([per_wheel, shared, onehot], dim=-1))


class _Extractor(nn.Module):
    def __init__(self, n_obs: int, wheel_slices, shared_slices, hidden: int, critic_arch, activation) -> None:
        super().__init__()
        self.actor = _WheelActor(wheel_slices, shared_slices, hidden, activation)
        layers, last = [], n_obs
        for width in critic_arch:
            layers += [nn.Linear(last, width), activation()]
            last = width
        self.critic = nn.Sequential(*layers)
        self.latent_dim_pi = 4 * hidden
        self.latent_dim_vf = last

    def forward(self, features: torch.Tensor):
        return self.forward_actor(features), self.forward_critic(features)

    def forward_actor(self, features: torch.Tensor) -> torch.Tensor:
        return self.actor(features).flatten(1)

    def forward_critic(self, features: torch.Tensor) -> torch.Tensor:
        return self.critic(features)


class _SharedHead(nn.Module):
    """(B, 4 * hidden) -> (B, 4): one linear output shared by the wheels."""

    def __init__(self, hidden: int) -> None:
        super().__init__()
        self.hidden = hidden
        self.linear = nn.Linear(hidden, 1)

    def forward(self, latent: torch.Tensor) -> torch.Tensor:
        return self.linear(latent.view(latent.shape[0], 4, self.hidden)).squeeze(-1)


class WheelSharedPolicy(ActorCriticPolicy):
    """SB3 ActorCriticPolicy whose actor is one network applied to each wheel (module docstring).

    ``policy_kwargs``: ``wheel_slices``, ``shared_slices`` (from :func:`wheel_layout`), ``hidden``
    (width of the per-wheel network, default 32), ``critic_arch`` (default [64, 64]), and SB3's usual
    ``log_std_init``, ``activation_fn``..."""

    def __init__(self, *args: Any, wheel_slices=None, shared_slices=None, hidden: int = 32,
                 critic_arch=(64, 64), **kwargs: Any) -> None:
        if wheel_slices is None or shared_slices is None:
            raise ValueError("WheelSharedPolicy needs wheel_slices and shared_slices (agents.wheel_policy.wheel_layout)")
        self._layout = (wheel_slices, shared_slices, int(hidden), list(critic_arch))
        super().__init__(*args, **kwargs)

    def _build_mlp_extractor(self) -> None:
        wheel, shared, hidden, critic = self._layout
        self.mlp_extractor = _Extractor(self.features_dim, wheel, shared, hidden, critic, self.activation_fn)

    def _build(self, lr_schedule) -> None:
        super()._build(lr_schedule)
        hidden = self._layout[2]
        self.action_net = _SharedHead(hidden)
        nn.init.orthogonal_(self.action_net.linear.weight, gain=0.01)
        nn.init.zeros_(self.action_net.linear.bias)
        self.optimizer = self.optimizer_class(self.parameters(), lr=lr_schedule(1), **self.optimizer_kwargs)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        wheel, shared, hidden, critic = self._layout
        data.update(wheel_slices=wheel, shared_slices=shared, hidden=hidden, critic_arch=critic)
        return data
