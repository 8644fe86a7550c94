"""The environment's configuration as data: scenario, observation, reward and actuator, validated once.

``HSBrakeEnv``, ``HSBrakeVectorEnv`` and ``gymnasium.make`` take the same flat keywords as before
(``gymnasium.make("HSBrake-v0", rail="wet", sensor_noise=0.5)``); :meth:`EnvConfig.from_kwargs` sorts them into
the four groups below, and ``env.unwrapped.config`` is the result. Each group is a frozen, keyword-only
dataclass whose ``__post_init__`` raises ``ValueError`` naming the field, its value and the allowed range;
variants via :meth:`EnvConfig.replace` (flat keywords) or ``dataclasses.replace`` (one group). The meaning of
every field is the env's docstring (``HSBrakeEnv``, sections Rewards, Starting State, Episode End, Arguments).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field, fields
from typing import Any, ClassVar, Mapping

import numpy as np

from .params import AdhesionParams, Irregularity, RailCondition

__all__ = ["ScenarioConfig", "ObservationConfig", "RewardConfig", "ActuatorConfig", "EnvConfig", "RAIL_CHOICES",
           "ADHESION_PRESETS", "IRREGULARITY_CHOICES", "SHAPING_POTENTIALS", "check_speed", "check_rail", "check_irregularity"]

RAIL_CHOICES = ("dry", "wet", "low", "very_low", "change")
ADHESION_PRESETS = ("dry", "wet", "low", "very_low")
IRREGULARITY_CHOICES = ("sinusoid", "random", "smooth")
SHAPING_POTENTIALS = ("energy", "speed")


def check_speed(value: Any) -> tuple[float, float]:
    """``initial_speed_mps`` (a speed or a (low, high) range) as (low, high) in m/s, or a ValueError."""
    try:
        arr = np.atleast_1d(np.asarray(value, dtype=np.float64))
    except (TypeError, ValueError):
        arr = np.array([np.nan])
    if arr.size == 1:
        arr = np.array([arr[0], arr[0]])
    if arr.size != 2 or not np.all(np.isfinite(arr)) or arr[0] > arr[1] or arr[0] <= 0 or arr[1] > 150:
        raise ValueError(f"initial_speed_mps = {value!r}: must be a speed or (low, high) within (0, 150] m/s")
    return float(arr[0]), float(arr[1])


def _check_choices(name: str, value: Any, allowed: tuple[str, ...], objects: tuple[type, ...]) -> Any:
    """An object of one of ``objects`` as it is, else a tuple of names from ``allowed``."""
    if isinstance(value, objects):
        return value
    kinds = " or ".join(o.__name__ for o in objects)
    if isinstance(value, str):
        choices = (value,)
    elif isinstance(value, (list, tuple)):
        choices = tuple(value)
    else:
        raise ValueError(f"{name} = {value!r}: must be one of {allowed}, a sequence of them, or a {kinds}")
    if not choices or any(not isinstance(c, str) or c not in allowed for c in choices):
        raise ValueError(f"{name} = {value!r}: must be one of {allowed}, a sequence of them, or a {kinds}")
    return choices


def check_rail(value: Any) -> Any:
    """``rail``: an AdhesionParams / RailCondition as it is, else a tuple of names from ``RAIL_CHOICES``."""
    return _check_choices("rail", value, RAIL_CHOICES, (AdhesionParams, RailCondition))


def check_irregularity(value: Any) -> Any:
    """``irregularity``: an Irregularity as it is, else a tuple of names from ``IRREGULARITY_CHOICES``."""
    return _check_choices("irregularity", value, IRREGULARITY_CHOICES, (Irregularity,))


def _check_change_rails(value: Any) -> Any:
    """``change_rails``: one (before, after) pair of different presets, kept as a pair, or a sequence of such pairs
    (one drawn per episode), kept as a tuple of pairs; else a ValueError."""
    def pair(item: Any) -> tuple[str, str] | None:
        if not isinstance(item, (list, tuple)) or len(item) != 2:
            return None
        a, b = item
        ok = isinstance(a, str) and isinstance(b, str) and a in ADHESION_PRESETS and b in ADHESION_PRESETS and a != b
        return (a, b) if ok else None

    one = pair(value)
    if one is not None:
        return one
    if isinstance(value, (list, tuple)) and value and all(pair(item) is not None for item in value):
        return tuple(pair(item) for item in value)
    raise ValueError(f"change_rails = {value!r}: must be two different rails of {ADHESION_PRESETS} (before, after), "
                     "or a sequence of such pairs")


def _range(name: str, value: Any, low_ok, text: str) -> tuple[float, float]:
    try:
        lo, hi = (float(x) for x in value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} = {value!r}: must be {text}") from None
    if not (math.isfinite(lo) and math.isfinite(hi) and low_ok(lo, hi)):
        raise ValueError(f"{name} = {value!r}: must be {text}")
    return lo, hi


def _at_least(name: str, value: Any, low: float, closed: bool = True) -> float:
    ok = (isinstance(value, (int, float, np.number)) and not isinstance(value, bool) and math.isfinite(value)
          and (value >= low if closed else value > low))
    if not ok:
        bound = f"[{low:g}, inf)" if closed else f"({low:g}, inf)"
        raise ValueError(f"{name} = {value!r} is outside the allowed range {bound}")
    return float(value)


def _flag(name: str, value: Any) -> bool:
    if not isinstance(value, (bool, np.bool_)):
        raise ValueError(f"{name} = {value!r}: must be True or False")
    return bool(value)


def _set(obj: Any, **values: Any) -> None:
    for key, value in values.items():
        object.__setattr__(obj, key, value)


@dataclass(frozen=True, kw_only=True)
class ScenarioConfig:
    """What an episode brakes on, and how long it may last (Starting State, Episode End)."""

    initial_speed_mps: Any = 70.0               # a speed, or (low, high) drawn uniformly per episode
    rail: Any = "dry"                           # "dry" | "wet" | "low" | "change", a sequence of them, or an object
    wet_start_m: tuple[float, float] = (30.0, 300.0)
    wet_length_m: float | None = None
    change_rails: Any = ("dry", "wet")          # what "change" turns from and to, or a sequence of such pairs
    irregularity: Any = "sinusoid"              # "sinusoid" | "random" | "smooth", a sequence, or an Irregularity
    irregularity_level: str = "low"
    track: str = "mem"                          # "mem" | "rigid"
    max_episode_s: Any = "auto"                 # "auto", None (no limit) or a time > 0 s
    slide_start_probability: float = 0.0
    slide_start_creep: tuple[float, float] = (0.05, 0.5)

    def __post_init__(self) -> None:
        check_speed(self.initial_speed_mps)
        _set(self, rail=check_rail(self.rail), irregularity=check_irregularity(self.irregularity),
             wet_start_m=_range("wet_start_m", self.wet_start_m, lambda lo, hi: 0.0 <= lo <= hi,
                                "(low, high) in m with 0 <= low <= high"))
        if self.wet_length_m is not None:
            _set(self, wet_length_m=_at_least("wet_length_m", self.wet_length_m, 0.0, closed=False))
        _set(self, change_rails=_check_change_rails(self.change_rails))
        if self.irregularity_level not in ("low", "high"):
            raise ValueError(f"irregularity_level = {self.irregularity_level!r}: must be 'low' or 'high'")
        if self.track not in ("mem", "rigid"):
            raise ValueError(f"track = {self.track!r}: must be 'mem' or 'rigid'")
        limit = self.max_episode_s
        if not (limit is None or limit == "auto" or (isinstance(limit, (int, float)) and not isinstance(limit, bool)
                                                      and math.isfinite(limit) and limit > 0)):
            raise ValueError(f"max_episode_s = {limit!r}: must be 'auto', None (no limit) or a time > 0 s")
        p = self.slide_start_probability
        if isinstance(p, bool) or not isinstance(p, (int, float)) or not (0.0 <= p <= 1.0):
            raise ValueError(f"slide_start_probability = {p!r} is outside the allowed range [0, 1]")
        _set(self, slide_start_probability=float(p),
             slide_start_creep=_range("slide_start_creep", self.slide_start_creep, lambda lo, hi: 0.0 < lo <= hi < 1.0,
                                      "(low, high) creeps with 0 < low <= high < 1"))

    @property
    def speed_range_mps(self) -> tuple[float, float]:
        """(low, high) of the initial speed (equal for a fixed speed)."""
        return check_speed(self.initial_speed_mps)


@dataclass(frozen=True, kw_only=True)
class ObservationConfig:
    """What the agent sees (Observation Space)."""

    observe_train_speed: bool = True
    sensor_noise: float = 0.0                   # times the nominal noise of each measurement

    def __post_init__(self) -> None:
        _set(self, observe_train_speed=_flag("observe_train_speed", self.observe_train_speed),
             sensor_noise=_at_least("sensor_noise", self.sensor_noise, 0.0))


@dataclass(frozen=True, kw_only=True)
class RewardConfig:
    """The reward's terms and the training options of Rewards: weights, shaping, termination on lock."""

    distance_weight: float = 1.0
    distance_scale_m: float = 1000.0
    lock_weight: float = 1.0
    creep_weight: float = 1.0
    creep_allowance: float = 0.1                # creep beyond it counts as sliding (the simulator's too)
    torque_rate_weight: float = 0.0
    time_weight: float = 0.0
    shaping_deceleration_mps2: float = 0.0      # 0: no shaping
    shaping_potential: str = "energy"           # "energy" | "speed"
    terminate_on_lock: bool = False
    lock_termination_penalty: float = 1.0
    lock_termination_deceleration_mps2: float = 1.0

    def __post_init__(self) -> None:
        _set(self, distance_scale_m=_at_least("distance_scale_m", self.distance_scale_m, 1e-3))
        for name in ("distance_weight", "lock_weight", "creep_weight", "torque_rate_weight", "time_weight",
                     "shaping_deceleration_mps2", "lock_termination_penalty"):
            _set(self, **{name: _at_least(name, getattr(self, name), 0.0)})
        _set(self, creep_allowance=_at_least("creep_allowance", self.creep_allowance, 0.0),
             lock_termination_deceleration_mps2=_at_least("lock_termination_deceleration_mps2",
                                                           self.lock_termination_deceleration_mps2, 0.0,
                                                           closed=False),
             terminate_on_lock=_flag("terminate_on_lock", self.terminate_on_lock))
        if self.shaping_potential not in SHAPING_POTENTIALS:
            raise ValueError(f"shaping_potential = {self.shaping_potential!r}: must be one of {SHAPING_POTENTIALS}")
        if self.shaping_potential == "speed" and self.shaping_deceleration_mps2 > 0.0 and self.time_weight == 0.0:
            raise ValueError("shaping_potential = 'speed' scales with time_weight = 0.0, which switches the shaping "
                             "off: set time_weight > 0 (e.g. 1 with distance_weight 0) or shaping_potential 'energy'")

    @property
    def weights(self) -> dict[str, float]:
        """The weights of the weighted terms, by term name."""
        return {"distance": self.distance_weight, "lock": self.lock_weight, "creep": self.creep_weight,
                "torque_rate": self.torque_rate_weight, "time": self.time_weight}


@dataclass(frozen=True, kw_only=True)
class ActuatorConfig:
    """The control loop and the brake (Action Space): decision interval, torque range, actuator dynamics."""

    control_interval_s: float = 0.01
    max_torque_nm: float = 25e3
    actuator_time_constant_s: float = 0.1       # first-order lag; 0: the paper's instant torque
    actuator_rate_limit_nm_per_s: float = 0.0   # 0: none

    def __post_init__(self) -> None:
        _set(self, control_interval_s=_at_least("control_interval_s", self.control_interval_s, 1e-4),
             max_torque_nm=_at_least("max_torque_nm", self.max_torque_nm, 1.0),
             actuator_time_constant_s=_at_least("actuator_time_constant_s", self.actuator_time_constant_s, 0.0),
             actuator_rate_limit_nm_per_s=_at_least("actuator_rate_limit_nm_per_s",
                                                    self.actuator_rate_limit_nm_per_s, 0.0))


_GROUPS = {"scenario": ScenarioConfig, "observation": ObservationConfig, "reward": RewardConfig,
           "actuator": ActuatorConfig}
# the simulator options the env sets itself (a group's field): refused inside simulator_options
ENV_OWNED_OPTIONS = ("actuator_time_constant_s", "actuator_rate_limit_nm_per_s", "creep_allowance", "control_interval_s")


@dataclass(frozen=True, kw_only=True)
class EnvConfig:
    """The whole configuration of an HSBrake env: the four groups and any other simulator option by name
    (``simulator_options``, see ``brake_env.option_names()``)."""

    scenario: ScenarioConfig = field(default_factory=ScenarioConfig)
    observation: ObservationConfig = field(default_factory=ObservationConfig)
    reward: RewardConfig = field(default_factory=RewardConfig)
    actuator: ActuatorConfig = field(default_factory=ActuatorConfig)
    simulator_options: Mapping[str, Any] = field(default_factory=dict)

    GROUPS: ClassVar[dict[str, type]] = _GROUPS          # the groups and their classes (a subclass may add one)

    def __post_init__(self) -> None:
        for name, cls in self.GROUPS.items():
            if not isinstance(getattr(self, name), cls):
                raise ValueError(f"{name} = {getattr(self, name)!r}: must be a {cls.__name__}")
        if not isinstance(self.simulator_options, Mapping):
            raise ValueError(f"simulator_options = {self.simulator_options!r}: must be a mapping of option names")
        owned = sorted(set(self.simulator_options) & set(ENV_OWNED_OPTIONS))
        if owned:
            raise ValueError(f"simulator_options has {owned}: these are arguments of the env itself; pass them "
                             f"as gymnasium.make(..., {owned[0]}=...)")
        _set(self, simulator_options=dict(self.simulator_options))     # a copy: the caller's dict may change

    @classmethod
    def keywords(cls) -> dict[str, str]:
        """Every flat keyword the env takes -> the group that holds it."""
        out = {f.name: group for group, kind in cls.GROUPS.items() for f in fields(kind)}
        out["simulator_options"] = "simulator_options"
        return out

    @classmethod
    def from_kwargs(cls, **kwargs: Any) -> "EnvConfig":
        """The config of ``HSBrakeEnv(**kwargs)``: each flat keyword into its group; an unknown one is a
        TypeError naming it, as for any function."""
        return cls().replace(**kwargs)

    def replace(self, **kwargs: Any) -> "EnvConfig":
        """This config with some flat keywords changed (validated again)."""
        where = self.keywords()
        unknown = sorted(set(kwargs) - set(where))
        if unknown:
            raise TypeError(f"HSBrakeEnv got unexpected keyword arguments {unknown}; allowed: {sorted(where)}")
        changes: dict[str, Any] = {}
        for group in self.GROUPS:
            mine = {k: v for k, v in kwargs.items() if where[k] == group}
            if mine:
                changes[group] = dataclasses.replace(getattr(self, group), **mine)
        if "simulator_options" in kwargs:
            changes["simulator_options"] = dict(kwargs["simulator_options"] or {})
        return dataclasses.replace(self, **changes)

    def to_kwargs(self) -> dict[str, Any]:
        """The flat keywords that rebuild this config (``HSBrakeEnv(**config.to_kwargs())``)."""
        out = {f.name: getattr(getattr(self, group), f.name) for group, kind in self.GROUPS.items()
               for f in fields(kind)}
        out["simulator_options"] = dict(self.simulator_options)
        return out
