"""The deterministic action of a saved SB3 policy, computed row by row: the same action for an observation
whatever batch it comes in.

A torch ``Linear`` on a batch of one and on a batch of many rounds differently (the BLAS routine changes with
the batch's size: the shipped policies' actions differ in the 7th digit between the two), so an evaluation that
stepped every episode in one batch would not repeat the one-episode evaluation. Here each row goes through its
own sequence of operations (a numba kernel: dot products accumulated in float64 in a fixed order, rounded to
float32 after each layer, as torch's float32 layers), so the action of a row never depends on the others: the
batched and the one-at-a-time evaluations agree bit for bit, and the per-call cost is a few microseconds
instead of torch's tens.

Supported: PPO's ``ActorCriticPolicy`` (unsquashed, flatten features; its deterministic action is the action
net's mean, clipped to the action space) and SAC's actor (flatten features; ``tanh`` of the mean, rescaled to
the action space), each made of ``Linear``, ``Tanh``, ``ReLU``, ``Hardtanh`` and ``Sequential`` modules.
:func:`rowwise_policy` returns None for anything else (SB3's own predict is then used).
"""

from __future__ import annotations

import math
from typing import Any, Callable

import numpy as np
from numba import njit

__all__ = ["rowwise_policy", "Layer"]

# activation codes of the kernel
_NONE, _TANH, _RELU, _HARDTANH = 0, 1, 2, 3


@njit(cache=True)
def _dense_rows(x, w, b, act, lo, hi, out):
    """out[r] = act(W x[r] + b) for each row r, float32 in and out, each dot product summed in float64 from the
    bias, column by column (a fixed order: the row's result does not depend on the batch)."""
    n, k = x.shape
    m = w.shape[0]
    for r in range(n):
        for j in range(m):
            acc = np.float64(b[j])
            for c in range(k):
                acc += np.float64(x[r, c]) * np.float64(w[j, c])
            z = np.float32(acc)
            if act == 1:
                z = np.float32(math.tanh(np.float64(z)))
            elif act == 2:
                if z < 0.0:
                    z = np.float32(0.0)
            elif act == 3:
                if z < lo:
                    z = np.float32(lo)
                elif z > hi:
                    z = np.float32(hi)
            out[r, j] = z


@njit(cache=True)
def _tanh_rows(x):
    """tanh of every element in place (float64 libm tanh, rounded to float32), element by element."""
    flat = x.reshape(-1)
    for i in range(flat.shape[0]):
        flat[i] = np.float32(math.tanh(np.float64(flat[i])))


class Layer:
    """One dense layer and the activation after it (``act``: 0 none, 1 tanh, 2 relu, 3 hardtanh(lo, hi))."""

    def __init__(self, weight: np.ndarray, bias: np.ndarray) -> None:
        self.weight = np.ascontiguousarray(weight, dtype=np.float32)
        self.bias = np.ascontiguousarray(bias, dtype=np.float32)
        self.act, self.lo, self.hi = _NONE, 0.0, 0.0

    def __call__(self, x: np.ndarray) -> np.ndarray:
        out = np.empty((x.shape[0], self.weight.shape[0]), dtype=np.float32)
        _dense_rows(x, self.weight, self.bias, self.act, self.lo, self.hi, out)
        return out


def _layers(modules: list[Any]) -> list[Layer] | None:
    """The modules (flattened Sequentials) as dense layers with their activations, or None if any is of
    another kind (or an activation has no layer before it)."""
    import torch.nn as nn

    layers: list[Layer] = []
    for mod in modules:
        if isinstance(mod, nn.Linear):
            bias = mod.bias.detach().numpy() if mod.bias is not None else np.zeros(mod.out_features, np.float32)
            layers.append(Layer(mod.weight.detach().numpy(), bias))
            continue
        if not layers or layers[-1].act != _NONE:
            return None
        if isinstance(mod, nn.Tanh):
            layers[-1].act = _TANH
        elif isinstance(mod, nn.ReLU):
            layers[-1].act = _RELU
        elif isinstance(mod, nn.Hardtanh):
            layers[-1].act, layers[-1].lo, layers[-1].hi = _HARDTANH, float(mod.min_val), float(mod.max_val)
        else:
            return None
    return layers


def _flat(*modules: Any) -> list[Any]:
    import torch.nn as nn

    out: list[Any] = []
    for mod in modules:
        if isinstance(mod, nn.Sequential):
            out += _flat(*mod)
        else:
            out.append(mod)
    return out


def _flatten_only(extractor: Any, n_in: int) -> bool:
    from stable_baselines3.common.torch_layers import FlattenExtractor

    return type(extractor) is FlattenExtractor and extractor.features_dim == n_in


def rowwise_policy(model: Any) -> Callable[[np.ndarray], np.ndarray] | None:
    """For a loaded SB3 model: a function from a batch of float32 observation rows (B, n) to their
    deterministic actions (B, ...) as SB3's ``predict(deterministic=True)`` defines them (see the module
    docstring), computed row by row; None if the policy is not one this module supports."""
    from stable_baselines3.common.policies import ActorCriticPolicy

    from gymnasium import spaces

    space = model.action_space
    n_in = int(np.prod(model.observation_space.shape))
    policy = model.policy
    if isinstance(space, spaces.MultiDiscrete):
        return _multidiscrete_rows(policy, space, n_in)
    if not isinstance(space, spaces.Box):
        return None
    low, high = space.low, space.high
    shape = space.shape
    if type(policy) is ActorCriticPolicy:
        if policy.squash_output or not _flatten_only(policy.pi_features_extractor, n_in):
            return None
        layers = _layers(_flat(policy.mlp_extractor.policy_net, policy.action_net))
        squash = False
    elif type(policy).__name__ == "SACPolicy" and type(policy).__module__.startswith("stable_baselines3.sac"):
        actor = policy.actor
        if not _flatten_only(actor.features_extractor, n_in):      # with gSDE or without, the mode is tanh(mu)
            return None
        layers = _layers(_flat(actor.latent_pi, actor.mu))
        squash = True
    else:
        return None
    if not layers or layers[0].weight.shape[1] != n_in or layers[-1].weight.shape[0] != int(np.prod(shape)):
        return None

    def act(rows: np.ndarray) -> np.ndarray:
        x = np.ascontiguousarray(rows, dtype=np.float32).reshape(-1, n_in)
        for layer in layers:
            x = layer(x)
        x = x.reshape((-1, *shape))
        if squash:              # SquashedDiagGaussian's mode, then SB3's unscale_action
            x = np.ascontiguousarray(x)
            _tanh_rows(x)
            return low + (0.5 * (x + 1.0) * (high - low))
        return np.clip(x, low, high)

    return act


def _multidiscrete_rows(policy: Any, space: Any, n_in: int) -> Callable[[np.ndarray], np.ndarray] | None:
    """The deterministic action of a PPO policy on a MultiDiscrete space (HSBrakeWSP-v0's valves): the logits row by
    row, then the first largest of each choice's block, as SB3's MultiCategoricalDistribution.mode() takes it."""
    from stable_baselines3.common.policies import ActorCriticPolicy

    if type(policy) is not ActorCriticPolicy or not _flatten_only(policy.pi_features_extractor, n_in):
        return None
    nvec = np.asarray(space.nvec).ravel()
    layers = _layers(_flat(policy.mlp_extractor.policy_net, policy.action_net))
    if not layers or layers[0].weight.shape[1] != n_in or layers[-1].weight.shape[0] != int(nvec.sum()):
        return None
    bounds = np.concatenate([[0], np.cumsum(nvec)])

    def act(rows: np.ndarray) -> np.ndarray:
        x = np.ascontiguousarray(rows, dtype=np.float32).reshape(-1, n_in)
        for layer in layers:
            x = layer(x)
        out = np.stack([np.argmax(x[:, a:b], axis=1) for a, b in zip(bounds[:-1], bounds[1:])], axis=1)
        return out.reshape((-1, *space.shape)).astype(np.int64)

    return act
