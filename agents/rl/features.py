"""Creep features for learning agents: the per-wheel creep a slip controller would compute.

The raw observation has train speed and wheel speeds separately; the creep that matters (~0.01-0.05)
is a small difference of two large normalised inputs, which an MLP resolves poorly. The wrapper
appends, per wheel, ``c_i = (v_ref - w_i Rw) / max(v_ref, 1 m/s)`` clipped to [-1, 1], where
``v_ref`` is the observed train speed, or the fastest wheel when the train speed is hidden.
It is a pure function of the observation, so a saved policy applies it again at predict time.
Two options change these columns: ``creep_saturation: s`` passes each creep through ``c / (|c| + s)``
(the torque recipes ``ppo`` and ``sac`` use 2 %: docs/agents.md), and ``creep_floor_mps: f`` replaces the
1 m/s floor of the denominator (below the floor the estimate is the slip velocity over the floor, so a
wheel that stops turning just before the train reads a steady few per cent; a lower floor shows its
creep grow).

The optional feature filter (``feature_filter: {time_constant_s: tau}`` in a config) adds, after the
creep features, a first-order low-pass copy of every input, ``f_k = f_(k-1) + alpha (x_k - f_(k-1))``
with ``alpha = 1 - exp(-dt / tau)``, started at the episode's first observation (``keep_raw: false``
gives the filtered copy alone). ``time_constant_s`` may also be a list of time constants, e.g. ``[0.05, 0.5]``:
one filtered copy of every input per time constant, in that order. On the paper's 3 m sinusoid the contact
forces and the wheel speeds oscillate at ``v / 3 m`` (30 Hz at 90 m/s), which a memoryless policy sampling
them every 10 ms sees as noise; the filtered copy carries their mean (docs/agents.md). It has state, which
the training wrapper (:class:`agents.rl.sb3_vec_env.VecFeatureFilter`) and the shipped agent
(:class:`agents.rl.loading.RLAgent`, in its predict ``state``) keep per environment.
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np

from brake_env.env import SPEED_SCALE_MPS     # HSBrakeEnv observes speeds over this

DEFAULT_FLOOR_MPS = 1.0      # the creep estimate's denominator is max(v, floor)

__all__ = ["CreepFeatures", "FeatureFilter", "check_floor", "check_saturation", "creep_features", "policy_features",
           "with_creep_estimate"]


def check_saturation(value: Any, name: str = "creep_saturation") -> float | None:
    """The config's ``creep_saturation`` (None: off), or a ValueError naming it."""
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not (math.isfinite(value) and 0 < value <= 1):
        raise ValueError(f"{name} = {value!r} is outside the allowed range (0, 1] (a creep, e.g. 0.02)")
    return float(value)


def check_floor(value: Any) -> float:
    """The config's ``creep_floor_mps`` (default 1 m/s), or a ValueError naming it."""
    if value is None:
        return DEFAULT_FLOOR_MPS
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not (math.isfinite(value) and 0.01 <= value <= 10):
        raise ValueError(f"creep_floor_mps = {value!r} is outside the allowed range [0.01, 10] m/s")
    return float(value)


def creep_features(obs: np.ndarray, structure: dict[str, slice], wheel_radius_m: float,
                   saturation: float | None = None, floor_mps: float = DEFAULT_FLOOR_MPS) -> np.ndarray:
    """(..., 4) creep estimates from (..., n) observations of HSBrakeEnv; with ``saturation = s`` each is
    passed through ``c / (|c| + s)``, which spreads the creeps that matter (0.5-5 %) over most of (-1, 1)
    and keeps a locked wheel (c = 1) next to a runaway slip (10-20 %) instead of far beyond it. The
    denominator is ``max(v_ref, floor_mps)``."""
    o = np.asarray(obs, dtype=np.float64)
    wheel = o[..., structure["wheel_speed"]]           # omega Rw / 100 m/s
    if "train_speed" in structure:
        ref = o[..., structure["train_speed"]]
    else:
        ref = wheel.max(axis=-1, keepdims=True)
    creep = np.clip((ref - wheel) / np.maximum(ref, floor_mps / SPEED_SCALE_MPS), -1.0, 1.0)
    return creep if saturation is None else creep / (np.abs(creep) + saturation)


def policy_features(obs: np.ndarray, structure: dict[str, slice], wheel_radius_m: float,
                    saturation: float | None = None, floor_mps: float = DEFAULT_FLOOR_MPS) -> np.ndarray:
    """The columns a run appends to HSBrakeEnv's observation: the 4 creep estimates, float32."""
    return creep_features(obs, structure, wheel_radius_m, saturation, floor_mps).astype(np.float32)


def with_creep_estimate(structure: dict[str, slice], n: int) -> dict[str, slice]:
    """The named slices of an ``n``-wide observation once its 4 creep estimates are appended."""
    out = dict(structure)
    out["creep_estimate"] = slice(n, n + 4)
    return out


class CreepFeatures(gym.ObservationWrapper):
    """Observation = HSBrakeEnv's observation followed by 4 creep estimates (see the module docstring)."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        base = env.observation_space
        self.structure = with_creep_estimate(env.unwrapped.observation_structure, base.shape[0])
        self.wheel_radius_m = env.unwrapped.wheel_radius_m
        self.observation_space = gym.spaces.Box(
            np.concatenate([base.low, np.full(4, -1.0, dtype=np.float32)]),
            np.concatenate([base.high, np.full(4, 1.0, dtype=np.float32)]), dtype=np.float32)

    def observation(self, observation: np.ndarray) -> np.ndarray:
        feats = creep_features(observation, self.env.unwrapped.observation_structure, self.wheel_radius_m)
        return np.concatenate([observation, feats.astype(np.float32)])


class FeatureFilter:
    """The feature filter of the module docstring for a control interval ``dt`` (s) and inputs laid out as
    ``structure`` (named slices, e.g. ``contact_force``): ``settings`` is the config's ``feature_filter``
    mapping: ``time_constant_s`` > 0, or a list of up to 4 of them (one filtered copy each); ``keep_raw``
    (default true: the raw inputs stay beside their filtered copies); ``drop_raw``, a list of names whose raw
    columns the policy does not see (their filtered copies only); ``drop``, a list of names the policy does
    not see at all (neither raw nor filtered: a smaller input, e.g. only the torques, creeps and speed that a
    slip law needs). The state is the copies of every input side by side (dropped ones included, so the
    state's layout does not depend on the selection)."""

    MAX_COPIES = 4

    def __init__(self, settings: dict[str, Any], dt: float, structure: dict[str, slice] | None = None) -> None:
        if not isinstance(settings, dict) or set(settings) - {"time_constant_s", "keep_raw", "drop_raw", "drop"}:
            raise ValueError(f"feature_filter = {settings!r}: must be a mapping with time_constant_s (s, > 0, or a "
                             "list of them) and optionally keep_raw (true / false), drop_raw and drop (lists of "
                             "input names)")
        given = settings.get("time_constant_s")
        taus = list(given) if isinstance(given, (list, tuple)) else [given]
        if not 1 <= len(taus) <= self.MAX_COPIES:
            raise ValueError(f"feature_filter.time_constant_s = {given!r}: give 1 to {self.MAX_COPIES} time constants")
        for tau in taus:
            if isinstance(tau, bool) or not isinstance(tau, (int, float)) or not (math.isfinite(tau) and tau > 0):
                raise ValueError(f"feature_filter.time_constant_s = {given!r}: {tau!r} is outside the allowed range "
                                 "(0, inf) s")
        keep = settings.get("keep_raw", True)
        if not isinstance(keep, bool):
            raise ValueError(f"feature_filter.keep_raw = {keep!r}: must be true or false")
        known = dict(structure or {})
        lists = {}
        for key in ("drop_raw", "drop"):
            names = settings.get(key) or []
            if not isinstance(names, (list, tuple)) or not all(isinstance(name, str) for name in names):
                raise ValueError(f"feature_filter.{key} = {names!r}: must be a list of input names")
            unknown = [name for name in names if name not in known]
            if unknown:
                raise ValueError(f"feature_filter.{key} = {list(names)!r}: {unknown} are not inputs of this policy; "
                                 f"allowed: {sorted(known)}")
            lists[key] = list(names)
        if known and set(lists["drop"]) >= set(known):
            raise ValueError(f"feature_filter.drop = {lists['drop']!r}: drops every input of this policy")
        self.time_constants_s = tuple(float(tau) for tau in taus)
        self.keep_raw, self.drop_raw, self.drop = keep, lists["drop_raw"], lists["drop"]
        self._dropped = [known[name] for name in self.drop_raw + self.drop]
        self._gone = [known[name] for name in self.drop]
        self.alphas = tuple(1.0 - math.exp(-float(dt) / tau) for tau in self.time_constants_s)
        self.alpha = self.alphas[0]

    @staticmethod
    def _kept(n: int, removed: list[slice]) -> np.ndarray:
        keep = np.ones(n, dtype=bool)
        for part in removed:
            keep[part] = False
        return np.flatnonzero(keep)

    def raw_columns(self, n: int) -> np.ndarray:
        """The raw columns, of ``n`` inputs, that the policy sees beside the filtered copy."""
        return self._kept(n, self._dropped) if self.keep_raw else np.arange(0)

    def copy_columns(self, n: int) -> np.ndarray:
        """The columns, of ``n`` inputs, whose filtered copies the policy sees (all but ``drop``)."""
        return self._kept(n, self._gone)

    def width(self, n: int) -> int:
        """The width of the policy's input for ``n`` features."""
        return len(self._shown(n))

    def _shown(self, n: int) -> np.ndarray:
        """The columns of (raw inputs, copies side by side) that make up the policy's input."""
        copies = self.copy_columns(n)
        return np.concatenate([self.raw_columns(n), *[n * (1 + k) + copies for k in range(len(self.alphas))]])

    def apply(self, x: np.ndarray, state: np.ndarray | None, start: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
        """(policy input, new state) for a batch ``x`` (B, n) of features: rows with ``start`` (or all,
        when ``state`` is None) restart the filter at ``x``. The state is (B, copies x n)."""
        x = np.asarray(x, dtype=np.float32)
        target = np.tile(x, (1, len(self.alphas)))          # one copy of the inputs per time constant
        if state is None or np.shape(state) != target.shape:
            new = target
        else:
            alpha = np.repeat(np.asarray(self.alphas, dtype=np.float32), x.shape[-1])
            new = (state + alpha * (target - state)).astype(np.float32)
            if start is not None:
                restart = np.asarray(start, dtype=bool)
                new[restart] = target[restart]
        return np.concatenate([x, new], axis=-1)[:, self._shown(x.shape[-1])], new

    def space(self, base: gym.spaces.Box) -> gym.spaces.Box:
        """The policy's observation space for features in ``base``."""
        shown, copies = self._shown(base.shape[0]), len(self.alphas)
        return gym.spaces.Box(np.concatenate([base.low, *[base.low] * copies])[shown],
                              np.concatenate([base.high, *[base.high] * copies])[shown], dtype=np.float32)
