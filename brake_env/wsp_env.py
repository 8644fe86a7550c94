"""HSBrakeWSP-v0: the braking stop of HSBrake-v0 with a train's own sensing and actuation, the wheel-slide
protection (WSP) task."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any, ClassVar, Sequence

import numpy as np
from gymnasium import spaces

from .env import DECELERATION_SCALE_MPS2, SPEED_SCALE_MPS, HSBrakeEnv
from .env_config import ActuatorConfig, EnvConfig, ObservationConfig, ScenarioConfig, _GROUPS
from .layout import S_A, S_V, W_CREEP, W_F, W_OMEGA
from .wsp import (FILL, Accelerometer, AccelerometerParams, BrakeCylinders, CylinderParams, PhonicWheelParams,
                  PhonicWheels, gather_rows)

__all__ = ["WSPConfig", "WSPEnvConfig", "HSBrakeWSPEnv", "HSBrakeWSPVectorEnv", "VALVE_NAMES"]

VALVE_NAMES = ("vent", "hold", "fill")


def _build(kind: type, names: dict[str, str], values: dict[str, Any]) -> Any:
    """``kind(**{field: values[flat]})``, its ValueError naming the flat keyword instead of the field."""
    try:
        return kind(**{fld: values[flat] for flat, fld in names.items()})
    except ValueError as err:
        text = str(err)
        for flat, fld in names.items():
            if text.startswith(f"{fld} ="):
                text = flat + text[len(fld):]
                break
        raise ValueError(text) from None


_PHONIC = {"teeth": "teeth", "clock_hz": "clock_hz", "jitter_s": "jitter_s", "pitch_error": "pitch_error",
           "speed_timeout_s": "timeout_s"}
_ACCEL = {"accelerometer_noise_mps2": "noise_mps2", "accelerometer_bias_mps2": "bias_mps2"}
_CYLINDER = {"demand_bar": "demand_bar", "dead_time_s": "dead_time_s", "fill_time_constant_s": "fill_time_constant_s",
             "vent_time_constant_s": "vent_time_constant_s", "return_bar": "return_bar",
             "torque_per_bar_nm": "torque_per_bar_nm", "cylinder_volume_l": "volume_l"}


@dataclass(frozen=True, kw_only=True)
class WSPConfig:
    """The train's WSP hardware (docs/physics.md, "Wheel-slide protection hardware") and the air term of the
    reward. Every value is validated by the hardware's own parameter class, the error naming the keyword."""

    # the defaults are the hardware classes' own (brake_env.wsp)
    teeth: int = PhonicWheelParams.teeth
    clock_hz: float = PhonicWheelParams.clock_hz
    jitter_s: float = PhonicWheelParams.jitter_s
    pitch_error: float = PhonicWheelParams.pitch_error
    speed_timeout_s: float = PhonicWheelParams.timeout_s
    accelerometer_noise_mps2: float = AccelerometerParams.noise_mps2
    accelerometer_bias_mps2: float = AccelerometerParams.bias_mps2
    pressure_noise_bar: float = 0.01
    demand_bar: float = CylinderParams.demand_bar
    dead_time_s: float = CylinderParams.dead_time_s
    fill_time_constant_s: float = CylinderParams.fill_time_constant_s
    vent_time_constant_s: float = CylinderParams.vent_time_constant_s
    return_bar: float = CylinderParams.return_bar
    torque_per_bar_nm: float = CylinderParams.torque_per_bar_nm
    cylinder_volume_l: float = CylinderParams.volume_l
    air_weight: float = 0.0

    def __post_init__(self) -> None:
        values = dataclasses.asdict(self)
        _build(PhonicWheelParams, _PHONIC, values)
        _build(AccelerometerParams, _ACCEL, values)
        _build(CylinderParams, _CYLINDER, values)
        for name in ("pressure_noise_bar", "air_weight"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not (
                    math.isfinite(value) and 0.0 <= value <= (1.0 if name == "pressure_noise_bar" else 1e3)):
                raise ValueError(f"{name} = {value!r} is outside the allowed range "
                                 f"[0, {1 if name == 'pressure_noise_bar' else 1000:g}]")

    def hardware(self, sensor_noise: float) -> tuple[PhonicWheelParams, AccelerometerParams, CylinderParams]:
        """The hardware's parameter objects, the sensors' random errors scaled by ``sensor_noise``."""
        v = dataclasses.asdict(self)
        for key in ("jitter_s", "pitch_error", "accelerometer_noise_mps2", "accelerometer_bias_mps2"):
            v[key] = v[key] * sensor_noise
        return _build(PhonicWheelParams, _PHONIC, v), _build(AccelerometerParams, _ACCEL, v), _build(
            CylinderParams, _CYLINDER, v)


@dataclass(frozen=True, kw_only=True)
class WSPEnvConfig(EnvConfig):
    """:class:`EnvConfig` with the ``wsp`` group; nominal sensor errors on (``sensor_noise = 1``), no train-speed
    sensor, and no actuator lag of the env's own (the brake cylinder is the actuator)."""

    GROUPS: ClassVar[dict[str, type]] = {**_GROUPS, "wsp": WSPConfig}

    scenario: ScenarioConfig = field(default_factory=lambda: ScenarioConfig(rail="low"))
    observation: ObservationConfig = field(
        default_factory=lambda: ObservationConfig(observe_train_speed=False, sensor_noise=1.0))
    actuator: ActuatorConfig = field(default_factory=lambda: ActuatorConfig(actuator_time_constant_s=0.0))
    wsp: WSPConfig = field(default_factory=WSPConfig)

    def __post_init__(self) -> None:
        super().__post_init__()
        ac = self.actuator
        if ac.actuator_time_constant_s != 0.0 or ac.actuator_rate_limit_nm_per_s != 0.0:
            raise ValueError(
                f"actuator_time_constant_s = {ac.actuator_time_constant_s!r}, actuator_rate_limit_nm_per_s = "
                f"{ac.actuator_rate_limit_nm_per_s!r}: both must be 0 in the WSP env, whose brake cylinder is the "
                "actuator (set dead_time_s, fill_time_constant_s, vent_time_constant_s)")


class HSBrakeWSPEnv(HSBrakeEnv):
    """Brake a high-speed train on an emergency demand with wheel-slide protection as a train has it.

    ## Description

    The simulation of HSBrake-v0 (the full MEM train-track model, Polach adhesion, wheel lock), with the sensing
    and actuation of a train's wheel-slide protection instead of a test rig's (``brake_env.wsp``, docs/physics.md
    section 14, docs/wsp.md). The driver's emergency brake demands ``demand_bar`` in every brake cylinder; the
    WSP controls each wheel's dump valve, which fills the cylinder towards the demand, holds it or vents it,
    ``dead_time_s`` after the command, with first-order fill and vent. It can take pressure away, never add it:
    the demand is a ceiling. It sees no train speed and no contact force: each wheel's speed from a phonic wheel
    (edge timing with clock, jitter and pitch errors), the body's deceleration from an accelerometer (bias and
    noise), and each cylinder's pressure from a transducer. When every wheel slides at once on low adhesion, no
    sensor shows the train's speed. The task: the shortest stop with no wheel sliding and little air.

    ## Action Space

    ``MultiDiscrete([3, 3, 3, 3])``: the valve command of wheels 1..4 (wheel 1 leading): 0 vent, 1 hold, 2 fill
    (``VALVE_NAMES``). Fill on all four is the brake without WSP. An action that is not four integers in
    {0, 1, 2} (a NaN, a fraction, a 3) raises ``ValueError``.

    ## Observation Space

    ``Box(float32)``, normalised; the slices are named in ``env.unwrapped.observation_structure``:

    | index | name | quantity | unit | scale | bounds |
    |---|---|---|---|---|---|
    | 0-3 | wheel_speed | phonic-wheel reading x Rw, wheels 1..4 | m/s | / 100 | [0, 2] |
    | 4-7 | pressure | brake-cylinder pressure (transducer) | bar | / demand_bar | [0, 1.2] |
    | 8-11 | valve | the last valve command issued (0, 0.5, 1: vent, hold, fill) | - | / 2 | [0, 1] |
    | 12 | deceleration | body deceleration (accelerometer, positive braking) | m/s^2 | / 10 | [-1, 2] |

    With ``observe_train_speed=True`` (a diagnostic, not a train's sensor) the true train speed is inserted after
    ``wheel_speed``, as in HSBrake-v0. ``sensor_noise`` (default 1) scales every random sensor error: the
    phonic wheels' jitter and pitch errors, the accelerometer's noise and bias; the pressure transducer has
    ``pressure_noise_bar`` RMS (0.01 bar). The sensors draw from a generator of their own, seeded from the env's
    ``np_random`` at reset, so an episode repeats bit for bit from its seed.

    ## Rewards

    HSBrake-v0's terms (``distance``, ``time``, ``lock``, ``creep``, ``shaping``, ``lock_termination``,
    ``torque_rate`` is always 0), plus ``air = -air_weight x (free air let in and out in the step, litres)``
    (default weight 0). They sum exactly to the reward, reported in ``info["reward_terms"]``; with the defaults a
    clean stop scores minus its distance in km, as in HSBrake-v0.

    ## Starting State, Episode End, Arguments

    As HSBrake-v0 (its docstring), with the defaults: 70 m/s, ``rail="low"`` (peak adhesion 0.07-0.09; also
    ``"very_low"``, 0.046-0.056, and the changes of ``change_rails``), the paper's sinusoid. At the brake
    application every cylinder is empty and every valve fills. The WSP keywords (group ``wsp``): ``teeth``,
    ``clock_hz``, ``jitter_s``, ``pitch_error``, ``speed_timeout_s`` (phonic wheels), ``accelerometer_noise_mps2``,
    ``accelerometer_bias_mps2``, ``pressure_noise_bar``, ``demand_bar``, ``dead_time_s``, ``fill_time_constant_s``,
    ``vent_time_constant_s``, ``return_bar``, ``torque_per_bar_nm``, ``cylinder_volume_l``, ``air_weight``;
    ``actuator_time_constant_s`` and ``actuator_rate_limit_nm_per_s`` must stay 0. The brake torque is
    ``torque_per_bar_nm x (p - return_bar)`` of the cylinder's mean pressure over each control interval.

    ``info`` adds ``pressure_bar``, ``valve`` (what each valve does now, after the dead time), ``measured_wheel_speed_rad_s``,
    ``measured_deceleration_mps2``, ``air_l`` (free air so far) and ``valve_actuations``; ``info["braking"]``
    (and ``braking_summary()``) add per wheel ``air_l``, ``valve_actuations``, ``sliding_energy_j`` (the
    integral of adhesion force x slip velocity, the wheel-flat risk) and ``max_slip`` (the largest creep above the
    lock cut-off speed, 3 m/s).

    ## Version History

    - v0: initial release.
    """

    def __init__(self, config: EnvConfig | None = None, *, render_mode: str | None = None, **kwargs: Any) -> None:
        if config is not None and not isinstance(config, WSPEnvConfig):
            raise ValueError(f"config = {config!r}: must be a WSPEnvConfig (or pass the keywords themselves)")
        super().__init__(config or WSPEnvConfig(), render_mode=render_mode, **kwargs)
        self.action_space = spaces.MultiDiscrete([3, 3, 3, 3])
        dt = self.control_interval_s
        self._phonic_params, self._accel_params, self._cyl_params = self.config.wsp.hardware(self.sensor_noise)
        self._phonic = PhonicWheels(self._phonic_params, 1, dt)
        self._accel = Accelerometer(self._accel_params, 1)
        self._cylinders = BrakeCylinders(self._cyl_params, 1, dt)
        self._sensor_rng = np.random.default_rng(0)
        self._reset_devices(draw=False)

    # ---------------------------------------------------------------- layout
    def _apply_config(self) -> None:
        super()._apply_config()
        self.pressure_noise_bar = self.config.wsp.pressure_noise_bar
        self.air_weight = self.config.wsp.air_weight
        self._term_names = (*self._term_names, "air")

    def _build_observation_layout(self) -> None:
        names = [("wheel_speed", 4, 0.0, 2.0)]
        if self.observe_train_speed:
            names.append(("train_speed", 1, 0.0, 2.0))
        names += [("pressure", 4, 0.0, 1.2), ("valve", 4, 0.0, 1.0), ("deceleration", 1, -1.0, 2.0)]
        self._lay_out(names)
        self.observation_space = spaces.Box(self._obs_low, self._obs_high, dtype=np.float32)

    @property
    def draws_during_episode(self) -> bool:
        return False                 # the sensors have their own generator

    # ---------------------------------------------------------------- episode
    def _reset_devices(self, draw: bool = True) -> None:
        """The sensors and cylinders at the brake application: a generator of their own (seeded from
        ``np_random``, one draw), the phonic wheels at the wheels' speeds, empty cylinders, every valve filling."""
        seed = int(self.np_random.integers(2**63 - 1)) if draw else 0
        self._sensor_rng = np.random.default_rng(seed)
        wh = self._sim.wh
        self._reading = self._phonic.reset(wh[W_OMEGA][None], self._sensor_rng)[0]
        self._accel.reset(self._sensor_rng)
        self._decel = float(self._accel.read(np.array([-self._sim.sc[S_A]]))[0])
        self._cylinders.reset(0.0, FILL)
        self._valve = np.full(4, FILL, dtype=np.int64)
        self._pressure_read = self._read_pressures([self])[0]
        self._sliding_energy = np.zeros(4)
        self._air_before = 0.0
        self._max_slip = np.maximum(wh[W_CREEP], 0.0).copy()
        self._step_start = ([], None, None, None)

    def _read_pressures(self, envs: Sequence["HSBrakeWSPEnv"]) -> np.ndarray:
        """The transducers' readings (B, 4) of ``envs``' cylinders, each env's noise from its own generator."""
        p = gather_rows([e._cylinders for e in envs], "pressure")
        if self.pressure_noise_bar > 0.0:
            p = p + self.pressure_noise_bar * np.array([e._sensor_rng.standard_normal(4) for e in envs])
        return p

    def _step_commands(self, action: Any) -> np.ndarray:
        return self._batch_commands([self], np.asarray(action)[None], np.array([0]))[0]

    def _batch_commands(self, envs: Sequence["HSBrakeWSPEnv"], actions: Any, rows: np.ndarray) -> np.ndarray:
        """Valve commands (B, 4) of ``envs`` -> the brake torques (N m) of the coming interval: each env's
        cylinders stepped, the interval's start state kept for the sensors; a bad row raises ValueError naming
        its env (``rows``: the envs' indices in a vector env)."""
        raw = np.asarray(actions)
        if raw.dtype.kind not in "iuf" or raw.ndim != 2 or raw.shape[1] != 4:
            raise ValueError(f"action has shape {raw.shape} and dtype {raw.dtype}: must be 4 valve commands per env, "
                             "integers 0 (vent), 1 (hold), 2 (fill)")
        with np.errstate(invalid="ignore"):
            bad = ~(np.isfinite(raw) & (raw == np.round(raw)) & (raw >= 0) & (raw <= 2)).all(axis=1)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            where = f"actions[{rows[i]}] (env {rows[i]})" if len(envs) > 1 or rows[i] != 0 else "action"
            raise ValueError(f"{where} = {raw[i].tolist()}: must be 4 valve commands, integers 0 (vent), 1 (hold), "
                             "2 (fill)")
        commands = raw.astype(np.int64)
        if not envs:
            self._step_start = ([], None, None, None)
            return np.empty((0, 4))
        # the envs of one vector env share their hardware (their configs differ in the scenario group alone), so
        # the cylinders of all of them step in one call; the interval's start state is kept for the sensors
        self._step_start = (list(envs), np.array([e._sim.wh[W_OMEGA] for e in envs]),
                            np.array([e._sim.wh[W_F] for e in envs]), np.array([e._sim.sc[S_V] for e in envs]))
        mean, _ = BrakeCylinders.step_group([e._cylinders for e in envs], commands)
        for e, row in zip(envs, commands):
            e._valve = row
        return self._cyl_params.torque_nm(mean)

    def _extra_terms(self, envs: Sequence["HSBrakeWSPEnv"], wh: np.ndarray, sc: np.ndarray) -> dict[str, np.ndarray]:
        """After the simulation of a step: the sensors read, the episode's metrics updated, and the air term, over
        the batch in one pass (each env's sensors draw from its own generator, in the order a lone env draws)."""
        dt = self.control_interval_s
        known, omega0, force0, v0 = self._step_start
        if len(known) != len(envs) or not all(a is b for a, b in zip(known, envs)):
            raise RuntimeError("_extra_terms of other envs than the last _batch_commands")
        if not envs:
            return {"air": np.zeros(0)}
        omega1, force1, v1 = wh[:, W_OMEGA], wh[:, W_F], sc[:, S_V]
        readings = PhonicWheels.step_group([e._phonic for e in envs], omega0, omega1)
        decel = Accelerometer.read_group([e._accel for e in envs], -sc[:, S_A])
        pressure = self._read_pressures(envs)
        radius = np.array([e.wheel_radius_m for e in envs])[:, None]
        slip0 = np.maximum(np.where(v0 < 0.0, 0.0, v0)[:, None] - omega0 * radius, 0.0)     # max(v, 0) per env
        slip1 = np.maximum(np.where(v1 < 0.0, 0.0, v1)[:, None] - omega1 * radius, 0.0)
        sliding = 0.5 * dt * (np.abs(force0) * slip0 + np.abs(force1) * slip1)
        cutoff = np.array([e._sim.scenario.numerics.lock_cutoff_speed_mps for e in envs])
        fast = v1 > cutoff                               # as the lock and the evaluation count it
        cylinders = [e._cylinders for e in envs]
        used = (gather_rows(cylinders, "air_in_l") + gather_rows(cylinders, "air_out_l")).sum(axis=1)
        before = np.array([e._air_before for e in envs])
        for i, e in enumerate(envs):
            e._reading = readings[i]
            e._decel = float(decel[i])
            e._pressure_read = pressure[i]
            e._sliding_energy += sliding[i]
            if fast[i]:
                np.maximum(e._max_slip, wh[i, W_CREEP], out=e._max_slip)
            e._air_before = float(used[i])
        return {"air": -self.air_weight * (used - before)}

    # ---------------------------------------------------------------- observation and info
    def _observations(self, envs: Sequence["HSBrakeWSPEnv"], wh: np.ndarray, sc: np.ndarray) -> np.ndarray:
        obs = np.empty((len(envs), self._obs_low.shape[0]))
        if not envs:
            return obs.astype(np.float32)
        st = self.observation_structure
        radius = np.array([e.wheel_radius_m for e in envs])[:, None]
        obs[:, st["wheel_speed"]] = np.array([e._reading for e in envs]) * (radius / SPEED_SCALE_MPS)
        if "train_speed" in st:
            v = sc[:, S_V, None]
            obs[:, st["train_speed"]] = np.where(v < 0.0, 0.0, v) / SPEED_SCALE_MPS
        obs[:, st["pressure"]] = np.array([e._pressure_read for e in envs]) / self._cyl_params.demand_bar
        obs[:, st["valve"]] = np.array([e._valve for e in envs]) / 2.0
        obs[:, st["deceleration"]] = np.array([e._decel for e in envs])[:, None] / DECELERATION_SCALE_MPS2
        out = obs.astype(np.float32)
        return np.clip(out, self._obs_low, self._obs_high, out=out)

    def _infos(self, wh: np.ndarray, sc: np.ndarray, terms: dict[str, np.ndarray],
               envs: Sequence["HSBrakeWSPEnv"] | None = None) -> dict[str, Any]:
        out = super()._infos(wh, sc, terms, envs)
        envs = envs if envs is not None else [self]
        out["pressure_bar"] = np.array([e._cylinders.pressure[0] for e in envs])
        out["valve"] = np.array([e._cylinders.mode[0] for e in envs])
        out["measured_wheel_speed_rad_s"] = np.array([e._reading for e in envs])
        out["measured_deceleration_mps2"] = np.array([e._decel for e in envs])
        out["air_l"] = np.array([float((e._cylinders.air_in_l + e._cylinders.air_out_l).sum()) for e in envs])
        out["valve_actuations"] = np.array([int(e._cylinders.actuations.sum()) for e in envs])
        return out

    def braking_summary(self) -> dict[str, Any]:
        out = super().braking_summary()
        cyl = self._cylinders
        out["air_l"] = (cyl.air_in_l + cyl.air_out_l)[0].tolist()
        out["valve_actuations"] = cyl.actuations[0].tolist()
        out["sliding_energy_j"] = self._sliding_energy.tolist()
        out["max_slip"] = self._max_slip.tolist()
        return out

    def decode_observation(self, obs: Any) -> dict[str, np.ndarray]:
        """Observation(s) -> measured quantities in SI units (batch dimensions kept): wheel_speed_rad_s (..., 4),
        pressure_bar (..., 4), valve (..., 4) (0, 1, 2), deceleration_mps2 (...,), train_speed_mps if observed."""
        o = np.asarray(obs, dtype=np.float64)
        st = self.observation_structure
        out = {"wheel_speed_rad_s": o[..., st["wheel_speed"]] * SPEED_SCALE_MPS / self.wheel_radius_m,
               "pressure_bar": o[..., st["pressure"]] * self._cyl_params.demand_bar,
               "valve": np.rint(o[..., st["valve"]] * 2.0),
               "deceleration_mps2": o[..., st["deceleration"]][..., 0] * DECELERATION_SCALE_MPS2}
        if "train_speed" in st:
            out["train_speed_mps"] = o[..., st["train_speed"]][..., 0] * SPEED_SCALE_MPS
        return out


from .vector_env import HSBrakeVectorEnv  # noqa: E402  (the vector env imports the env module, not this one)


class HSBrakeWSPVectorEnv(HSBrakeVectorEnv):
    """N HSBrakeWSP envs whose simulations advance in one parallel numba call (``gymnasium.make_vec("HSBrakeWSP-v0",
    num_envs=N, vectorization_mode="vector_entry_point")``): HSBrakeVectorEnv's contract (env i of ``reset(seed=s)``
    is ``gymnasium.make`` reset with ``s + i``, bit for bit), with each env's sensors and cylinders its own."""

    env_class = HSBrakeWSPEnv
