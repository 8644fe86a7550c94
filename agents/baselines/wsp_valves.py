"""Wheel-slide protection with a train's own sensing, for HSBrakeWSP-v0 (docs/wsp.md): a speed estimator, the
classic valve WSP, and slip-pi on the estimated speed.

Each controller sees what the env observes (phonic-wheel speeds, the accelerometer, the cylinder pressures, its
own last valve commands) and returns valve commands (0 vent, 1 hold, 2 fill per wheel), batched row by row as the
torque controllers of :mod:`agents.baselines.controllers` are: a row's commands are the same whatever batch it
comes in.

- :class:`SpeedEstimator`: the train speed predicted from the accelerometer and corrected with the fastest wheel,
  which, under braking, turns no faster than the train: quickly upwards, slowly downwards, and not at all when
  the fastest wheel lies far below (every wheel sliding: the estimate coasts on the accelerometer until a wheel
  recovers).
- :class:`ClassicWSP`: the classic logic on that reference: per wheel the slip and the wheel's deceleration beyond
  the train's; vent above the vent thresholds, hold above the hold thresholds or while the wheel spins back up,
  else re-apply in pulses (fill, then hold). Its parameters are tuned by search (:mod:`agents.baselines.wsp_tuning`).
- :class:`SlipPIValves`: slip-pi's creep PI loop on the estimated speed; its torque is a target pressure, reached
  by the valves (fill below it, vent above it, hold within a band of :data:`HOLD_BAND_BAR`).
"""

from __future__ import annotations

import math
from abc import abstractmethod
from dataclasses import asdict, dataclass, fields
from typing import Any

import numpy as np

from ..base import Agent, bound_batch, restart_memory
from .slip_loop import INITIAL_TORQUE_NM, creep_pi_torques

__all__ = ["EstimatorParams", "SpeedEstimator", "ValveController", "ClassicWSPParams", "ClassicWSP", "SlipPIValves",
           "load_classic_params", "VENT", "HOLD", "FILL", "HOLD_BAND_BAR"]

VENT, HOLD, FILL = 0, 1, 2
RELEASED_MARGIN_BAR = 0.05
# slip-pi-valves' hold band: chosen on wsp-validation@1 among 0.05, 0.15, 0.3 and 0.5 bar (docs/wsp.md): a
# narrow band chatters (four times the air of 0.3 bar) and lets the wheels slip together on low adhesion
HOLD_BAND_BAR = 0.3


@dataclass(frozen=True, kw_only=True)
class EstimatorParams:
    """rise_s: the time constant with which the estimate follows a fastest wheel above it; fall_s: the long one
    with which it follows a fastest wheel below it but within ``gate_fraction`` of the speed (a fastest wheel
    further below is taken as sliding and not used); free_s: after this long with its brake released, a wheel
    has spun up to the train's speed, and the fastest such wheel is followed either way."""

    rise_s: float = 0.05
    fall_s: float = 3.0
    gate_fraction: float = 0.02
    free_s: float = 1.0

    def __post_init__(self) -> None:
        for name, hi in (("rise_s", 10.0), ("fall_s", 1000.0), ("gate_fraction", 1.0), ("free_s", 100.0)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not (0.0 < value <= hi):
                raise ValueError(f"{name} = {value!r} is outside the allowed range (0, {hi:g}]")


class SpeedEstimator:
    """The train speed from the wheels and the accelerometer, for a batch of rows: a complementary filter with
    asymmetric gains (docs/wsp.md, "The speed estimate"). Each control step the estimate is predicted with the
    measured deceleration (``v - a dt``) and corrected with the fastest wheel ``z``:

    - with ``rise_s`` when ``z`` is above the prediction (a braked wheel turns no faster than the train, so the
      estimate is low);
    - with the long ``fall_s`` when ``z`` is below but within ``gate_fraction`` of the speed (its own creep, or
      an estimate drifted high);
    - not at all further below: every wheel is sliding, and the estimate coasts on the accelerometer, drifting
      by its bias times the time;
    - with ``rise_s`` either way towards the fastest wheel whose brake has been released for ``free_s`` (with no
      brake torque a sliding wheel spins up to the train's speed well within it): an estimate drifted high
      (the accelerometer's bias, integrated) cannot hold a brake off for ever, since the valve logic it misleads
      releases the brake and the released wheel then corrects it.

    Started at the fastest wheel (every wheel rolls freely before the brake applies)."""

    def __init__(self, params: EstimatorParams | None = None) -> None:
        self.p = params or EstimatorParams()

    @staticmethod
    def initial_memory(n: int) -> dict[str, np.ndarray]:
        return {"est_v": np.zeros(n), "est_free": np.zeros((n, 4)), "est_started": np.zeros(n, dtype=bool)}

    def update(self, memory: dict[str, np.ndarray], wheel_mps: np.ndarray, decel_mps2: np.ndarray, dt: float,
               released: np.ndarray | None = None) -> np.ndarray:
        """The estimate (m/s, (n,)) after a control step: wheel speeds (m/s, (n, 4)), measured deceleration (n,),
        which wheels have no brake torque (n, 4), if known."""
        p = self.p
        v, free, started = memory["est_v"], memory["est_free"], memory["est_started"]
        z = wheel_mps.max(axis=1)
        pred = np.where(started, v - decel_mps2 * dt, z)
        rise, fall = -math.expm1(-dt / p.rise_s), -math.expm1(-dt / p.fall_s)
        gain = np.where(z >= pred, rise, np.where(z > pred * (1.0 - p.gate_fraction), fall, 0.0))
        if released is not None:
            free[:] = np.where(released, free + dt, 0.0)
            rolling = free >= p.free_s
            anchor = rolling.any(axis=1)
            z = np.where(anchor, np.where(rolling, wheel_mps, -np.inf).max(axis=1), z)
            gain = np.where(anchor, rise, gain)
        v[:] = np.maximum(pred + gain * (z - pred), 0.0)
        started[:] = True
        return v.copy()


class ValveController(Agent):
    """A rule-based controller of HSBrakeWSP-v0's valves: subclasses implement :meth:`valves` over a batch of decoded
    observations (``env.decode_observation``) and :meth:`initial_memory`; ``predict`` returns int64 commands."""

    def __init__(self) -> None:
        self.env = None

    def bind(self, env: Any) -> "ValveController":
        self.env = env.unwrapped if hasattr(env, "unwrapped") else env
        if not hasattr(self.env, "_cyl_params"):
            raise ValueError(f"{type(self).__name__} drives HSBrakeWSP-v0's valves; got {type(self.env).__name__}")
        return self.configure(self.env._cyl_params, self.env.control_interval_s, self.env.wheel_radius_m)

    def configure(self, cylinder: Any, dt: float, rw: float) -> "ValveController":
        """The hardware the controller speaks to without an env (a training wrapper reads it from its envs): the
        cylinder's parameters (``brake_env.wsp.CylinderParams``), the control interval, the wheel radius."""
        self.cylinder, self.dt, self.rw = cylinder, float(dt), float(rw)
        return self

    def initial_memory(self, n: int) -> dict[str, np.ndarray]:
        return {}

    def released(self, q: dict[str, np.ndarray]) -> np.ndarray:
        """The wheels with no brake torque to speak of, (n, 4): the cylinder at most ``RELEASED_MARGIN_BAR`` above the
        return spring's pressure (a torque of 2 % of the demand's at most, below any adhesion's grip)."""
        return q["pressure_bar"] < self.cylinder.return_bar + RELEASED_MARGIN_BAR

    @abstractmethod
    def valves(self, q: dict[str, np.ndarray], m: dict[str, np.ndarray]) -> np.ndarray:
        """Valve commands (n, 4) for a batch from its decoded observations; updates the memory ``m`` in place.
        Row by row: no row's result may depend on another row."""

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        batch, single = bound_batch(self, observation, np.float64)
        state = restart_memory(self, state, batch.shape[0], episode_start)
        actions = self.valves(self.env.decode_observation(batch), state).astype(np.int64)
        return (actions[0] if single else actions), state


@dataclass(frozen=True, kw_only=True)
class ClassicWSPParams:
    """The classic WSP's thresholds (slips as fractions of the reference speed; decelerations of the wheel beyond
    the train's, m/s^2), re-application pulses (s), and the gate of its reference speed's estimator."""

    slip_vent: float = 0.15
    slip_hold: float = 0.05
    decel_vent_mps2: float = 10.0
    decel_hold_mps2: float = 4.0
    spin_up_mps2: float = 2.0           # a wheel accelerating faster than this beyond the train is left to recover
    fill_pulse_s: float = 0.03
    hold_pulse_s: float = 0.06
    filter_s: float = 0.02              # the wheel deceleration's low-pass time constant
    inhibit_speed_mps: float = 1.0      # below it the valves fill (the brake as demanded, to standstill)
    gate_fraction: float = EstimatorParams.gate_fraction    # the reference speed's gate (EstimatorParams)

    def __post_init__(self) -> None:
        limits = {"slip_vent": (0.0, 1.0), "slip_hold": (0.0, 1.0), "decel_vent_mps2": (0.0, 100.0),
                  "decel_hold_mps2": (0.0, 100.0), "spin_up_mps2": (0.0, 100.0), "fill_pulse_s": (0.0, 10.0),
                  "hold_pulse_s": (0.0, 10.0), "filter_s": (0.0, 1.0), "inhibit_speed_mps": (0.0, 20.0),
                  "gate_fraction": (1e-4, 1.0)}
        for f in fields(self):
            value = getattr(self, f.name)
            lo, hi = limits[f.name]
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not (
                    math.isfinite(value) and lo <= value <= hi):
                raise ValueError(f"{f.name} = {value!r} is outside the allowed range [{lo:g}, {hi:g}]")
        if self.slip_hold > self.slip_vent:
            raise ValueError(f"slip_hold = {self.slip_hold!r} must not exceed slip_vent = {self.slip_vent!r}")
        if self.decel_hold_mps2 > self.decel_vent_mps2:
            raise ValueError(f"decel_hold_mps2 = {self.decel_hold_mps2!r} must not exceed decel_vent_mps2 = "
                             f"{self.decel_vent_mps2!r}")

    def to_dict(self) -> dict[str, float]:
        return asdict(self)


class ClassicWSP(ValveController):
    """The classic valve WSP (module docstring) on the reference speed of :class:`SpeedEstimator` (its gate from
    ``params.gate_fraction`` unless an ``estimator`` is given)."""

    name = "wsp-classic"

    def __init__(self, params: ClassicWSPParams | None = None, estimator: SpeedEstimator | None = None,
                 name: str | None = None) -> None:
        super().__init__()
        self.params = params or ClassicWSPParams()
        self.estimator = estimator or SpeedEstimator(EstimatorParams(gate_fraction=self.params.gate_fraction))
        if name is not None:
            self.name = name

    def initial_memory(self, n):
        return {**self.estimator.initial_memory(n), "prev": np.zeros((n, 4)), "decel": np.zeros((n, 4)),
                "pulse": np.zeros((n, 4))}

    def valves(self, q, m):
        p, dt = self.params, self.dt
        wheel = q["wheel_speed_rad_s"] * self.rw
        fresh = ~m["est_started"]
        a_train = q["deceleration_mps2"]
        v_ref = self.estimator.update(m, wheel, a_train, dt, self.released(q))
        m["prev"][fresh] = wheel[fresh]
        raw = (m["prev"] - wheel) / dt - a_train[:, None]           # the wheel's deceleration beyond the train's
        m["prev"] = wheel.copy()
        k = dt / (p.filter_s + dt)
        m["decel"] += k * (raw - m["decel"])
        decel = m["decel"]
        slip = (v_ref[:, None] - wheel) / np.maximum(v_ref, 1.0)[:, None]
        out = np.full(wheel.shape, FILL, dtype=np.int64)
        vent = (slip > p.slip_vent) | (decel > p.decel_vent_mps2)
        hold = ~vent & ((slip > p.slip_hold) | (decel > p.decel_hold_mps2) | (decel < -p.spin_up_mps2))
        apply = ~vent & ~hold
        # re-application in pulses: fill for fill_pulse_s, hold for hold_pulse_s, ...; a wheel at the demand fills
        period = p.fill_pulse_s + p.hold_pulse_s
        m["pulse"] = np.where(apply, m["pulse"] + dt, 0.0)
        if period > 0.0:
            phase = np.mod(m["pulse"] - dt, period)
            pulsed_hold = apply & (phase >= p.fill_pulse_s - 1e-12) & (q["pressure_bar"] < 0.98 * self.cylinder.demand_bar)
        else:
            pulsed_hold = np.zeros_like(apply)
        out[vent] = VENT
        out[hold | pulsed_hold] = HOLD
        out[(v_ref < p.inhibit_speed_mps)[:, None] & np.ones((1, 4), dtype=bool)] = FILL
        return out


class SlipPIValves(ValveController):
    """slip-pi on the estimated speed: the creep PI loop's torque as a target pressure, reached by the valves."""

    name = "slip-pi-valves"

    def __init__(self, target_creep: float = 0.02, band_bar: float = HOLD_BAND_BAR, estimator: SpeedEstimator | None = None) -> None:
        super().__init__()
        if not (isinstance(target_creep, (int, float)) and 0.0 < target_creep < 0.5):
            raise ValueError(f"target_creep = {target_creep!r} is outside the allowed range (0, 0.5)")
        if not (isinstance(band_bar, (int, float)) and 0.0 <= band_bar <= 1.0):
            raise ValueError(f"band_bar = {band_bar!r} is outside the allowed range [0, 1]")
        self.target, self.band = float(target_creep), float(band_bar)
        self.estimator = estimator or SpeedEstimator()

    def initial_memory(self, n):
        return {**self.estimator.initial_memory(n), "integral": np.full((n, 4), INITIAL_TORQUE_NM)}

    def valves(self, q, m):
        self.estimate(q, m)
        return self.commands(q, m, self.target)

    def estimate(self, q: dict[str, np.ndarray], m: dict[str, np.ndarray]) -> np.ndarray:
        """The speed estimate (n,) after this observation; updates ``m``."""
        return self.estimator.update(m, q["wheel_speed_rad_s"] * self.rw, q["deceleration_mps2"], self.dt,
                                     self.released(q))

    def top_torque_nm(self) -> float:
        """The torque at the demand's pressure: the PI loop's ceiling."""
        return float(self.cylinder.torque_nm(self.cylinder.demand_bar))

    def commands(self, q: dict[str, np.ndarray], m: dict[str, np.ndarray], target_creep) -> np.ndarray:
        """Valve commands (n, 4) that drive each wheel's creep towards ``target_creep`` (a number or (n, 4)) on the
        estimate :meth:`estimate` left in ``m``; advances the PI integrals."""
        c = self.cylinder
        torque = creep_pi_torques(target_creep, q["wheel_speed_rad_s"], m["est_v"], m["integral"], self.rw, self.dt,
                                  self.top_torque_nm())
        target = np.where(torque > 0.0, c.return_bar + torque / c.torque_per_bar_nm, 0.0)
        p = q["pressure_bar"]
        out = np.full(p.shape, HOLD, dtype=np.int64)
        out[p < target - self.band] = FILL
        out[p > target + self.band] = VENT
        out[target >= c.demand_bar - self.band] = FILL
        return out


def load_classic_params(path) -> ClassicWSPParams:
    """The classic WSP's parameters from a YAML file (``params:`` a mapping of :class:`ClassicWSPParams` fields, as
    :mod:`agents.baselines.wsp_tuning` writes it); a ValueError naming the file for a missing or malformed one."""
    from pathlib import Path

    import yaml

    path = Path(path)
    try:
        table = yaml.safe_load(path.read_text())
        params = table["params"]
        return ClassicWSPParams(**{k: float(v) for k, v in params.items()})
    except (OSError, yaml.YAMLError, KeyError, TypeError, AttributeError) as err:
        raise ValueError(f"{path}: not a classic WSP parameter file ({type(err).__name__}: {err})") from None
