"""HSBrake-v0: a braking stop of the full MEM train-track simulation as a Gymnasium task."""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Sequence

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from .env_config import (IRREGULARITY_CHOICES, RAIL_CHOICES, EnvConfig,
                         check_irregularity, check_rail, check_speed)
from .options import build_scenario
from .params import AdhesionParams, Irregularity, RailCondition, as_adhesion
from .layout import S_A, S_S, S_STOP_S, S_STOP_T, S_T, S_V, W_CREEP, W_CREEP_EXCESS, W_F, W_FC, W_LOCKED, W_LOCKED_TIME, W_OMEGA, W_TB, W_TCMD
from .simulator import Simulator


__all__ = ["HSBrakeEnv", "RAIL_CHOICES", "IRREGULARITY_CHOICES", "unbatch_infos"]


def unbatch_infos(infos: dict[str, Any], n: int) -> list[dict[str, Any]]:
    """Batched infos (arrays with a leading axis of n) -> one info dict per entry: 0-d values as Python
    floats and bools, rows as arrays, nested dicts alike, built column by column. A key with a ``_key``
    mask (Gymnasium's vector layout) goes only into the entries its mask marks, and the masks are dropped:
    the inverse of :func:`brake_env.vector_env.stack_infos`."""
    cols: dict[str, Any] = {}
    partial: dict[str, np.ndarray] = {}
    for key, value in infos.items():
        if key[:1] == "_":
            if not value.all():
                partial[key[1:]] = value
            continue
        if isinstance(value, dict):
            cols[key] = unbatch_infos(value, n)
        elif value.ndim == 1 and value.dtype != object:
            cols[key] = value.tolist()
        else:
            cols[key] = list(value)
    out = [{key: col[i] for key, col in cols.items()} for i in range(n)]
    for key, mask in partial.items():
        for i in np.flatnonzero(~mask):
            out[i].pop(key, None)
    return out


SPEED_SCALE_MPS = 100.0
DECELERATION_SCALE_MPS2 = 10.0
CONTACT_FORCE_MAX = 10.0          # observation bound, in static wheel loads
# nominal sensor noise (standard deviations at sensor_noise = 1)
NOISE_WHEEL_SPEED_RAD_S = 0.05
NOISE_TRAIN_SPEED_MPS = 0.1
NOISE_CONTACT_FORCE = 0.02        # of the static load
NOISE_TORQUE = 0.01               # of the maximum torque
NOISE_DECELERATION_MPS2 = 0.05


class HSBrakeEnv(gym.Env):
    """Brake a high-speed train from speed to standstill, as hard as the rails allow, without sliding.

    ## Description

    The full model of Tran, Ang, Luong & Dai (VSD 2016), as in ``brake_env``: a 15-DOF half train
    on a rail beam solved by the moving element method (or a rigid rail), Hertz contact with loss of
    contact, Polach adhesion, friction brakes with wheel lock. Each control step (default 10 ms =
    50 Newmark steps, one numba call) holds the commanded brake torques; a brake actuator (first-order
    lag, default 0.1 s) turns them into applied torques. Past the adhesion peak a wheel under too
    much torque decelerates until it locks and slides, which lengthens the stop and flats the wheel.
    The task: the shortest stop with no wheel sliding.

    ## Action Space

    ``Box(-1, 1, (4,), float32)``: the commanded torque of wheels 1..4 (wheel 1 leading), mapped
    linearly to ``0 .. max_torque_nm`` (default 25 kN m): ``T = (a + 1) / 2 * max_torque_nm``.
    Values outside [-1, 1] are clipped; a NaN or infinite action raises ``ValueError``.

    ## Observation Space

    ``Box(float32)``, normalised; the slices are named in ``env.unwrapped.observation_structure``
    (do not hard-code indices: the train speed is left out with ``observe_train_speed=False``).
    Values are clipped to the bounds.

    | index | name | quantity | unit | scale | bounds |
    |---|---|---|---|---|---|
    | 0-3 | wheel_speed | wheel angular speed x Rw, wheels 1..4 | m/s | / 100 | [0, 2] |
    | 4 | train_speed | train speed (omitted if ``observe_train_speed=False``) | m/s | / 100 | [0, 2] |
    | 5-8 | contact_force | wheel-rail contact force | N | / static wheel load (73.6 kN) | [0, 10] |
    | 9-12 | torque | applied brake torque (after the actuator) | N m | / max_torque_nm | [0, 1] |
    | 13 | deceleration | train deceleration (positive when braking) | m/s^2 | / 10 | [-1, 2] |

    With ``sensor_noise = s > 0`` Gaussian noise of standard deviation ``s`` times (0.05 rad/s, 0.1 m/s,
    2 % of the static load, 1 % of the maximum torque, 0.05 m/s^2) is added to the respective
    measurements.

    ## Rewards

    Per control step, the sum of named terms, each reported in ``info["reward_terms"]``
    (they sum exactly to the reward):

    - ``distance = -distance_weight * (distance travelled in the step) / distance_scale_m``
      (default 1 per 1000 m), so the return of a clean stop is minus its braking distance in km;
    - ``time = -time_weight * (braking time in the step)`` (default 0, per second): a stop ranked by its
      braking time instead, a training option whose per-step signal does not shrink with the speed;
    - ``lock = -lock_weight * (wheel-seconds locked in the step)`` (default 1 per wheel-second);
    - ``creep = -creep_weight * (integral of max(|creep| - creep_allowance, 0) dt, summed over wheels)``
      (default weight 1, allowance 0.1: creep beyond 10 % counts as sliding);
    - ``torque_rate = -torque_rate_weight * sum |change of command| / max_torque_nm`` (default 0);
    - ``shaping = Phi(s') - Phi(s)`` with ``Phi = -v^2 / (2 shaping_deceleration_mps2) / distance_scale_m``
      and ``Phi = 0`` once stopped (off by default): potential-based shaping (Ng, Harada & Russell 1999)
      *without* a discount. Over a stop it sums to the constant ``v0^2 / (2 a_ref) / distance_scale_m``, so
      it ranks stops exactly as the distance does; per step it pays ``v dt (a / a_ref - 1) / distance_scale_m``,
      i.e. it rewards decelerating harder than ``a_ref`` at once. (The discounted form ``gamma Phi(s') - Phi(s)``
      would add ``(1 - gamma) v^2 / (2 a_ref)`` per step: a reward for staying fast.)
      With ``shaping_potential="speed"`` the potential is ``Phi = -time_weight * v / a_ref`` (the time to go
      at ``a_ref``), the time objective's counterpart: it pays ``time_weight dt a / a_ref`` per step, so
      with ``distance_weight=0, time_weight=1`` the step's reward is ``dt (a / a_ref - 1)``, the same at
      every speed, and a clean stop scores ``v0 / a_ref - T``.
    - ``lock_termination = -(lock_termination_penalty + distance_weight v^2 / (2 lock_termination_deceleration_mps2) /
      distance_scale_m)`` on the step at which a wheel locks above the lock cut-off speed, with
      ``terminate_on_lock=True`` (off by default); the episode then terminates. The second part charges
      the stop the termination cuts short at a sliding deceleration (default 1 m/s^2, below what any
      clean continuation achieves; with ``time_weight`` it also charges ``time_weight * v / a`` for its
      time), so ending an episode by a lock never pays: with a bare penalty of 0.3-1 km, locking at 85 m/s
      on wet rail was cheaper than braking the remaining 2 km.

    With the defaults, a stop in which no wheel locks or exceeds the creep allowance scores exactly
    ``-distance / distance_scale_m``: of two such stops the shorter always scores higher, and any
    sliding only lowers the return. With shaping on, a clean stop from ``v0`` scores
    ``(-distance + v0^2 / (2 a_ref)) / distance_scale_m``, still ranked by distance.

    ## Starting State

    The train runs at the initial speed (fixed, or uniform in a range) in its steady response to the
    irregularity (a 1 s run-in), brakes released; the rail condition and the irregularity are fixed
    or drawn per episode. All randomness comes from ``self.np_random`` (seeded by ``reset(seed=...)``).
    With ``slide_start_probability = p > 0`` (a training option, default 0), each wheel independently
    starts the episode sliding with probability ``p``: its angular speed is set to ``v (1 - c) / Rw``
    with the creep ``c`` uniform in ``slide_start_creep`` (default 5-50 %), as if it had slid just
    before the brake application, so that a policy meets the sliding states its own noise rarely
    lets it stay in (exploring starts). With ``p = 0`` nothing is drawn, so episodes are unchanged
    bit for bit.

    ## Episode End

    Terminates when the train has stopped (speed below 0.01 m/s), or, with ``terminate_on_lock=True``,
    when a wheel locks above the lock cut-off speed (``info["terminated_on_lock"]``). Truncated at the
    episode's time limit, which fits the scenario: ``max_episode_s="auto"`` (default) gives
    ``max(60 s, 4 v0 / (mu0 g))`` with mu0 the lowest peak friction along the rail (60 s at 70 m/s dry,
    95 s at 70 m/s wet, 204 s at 150 m/s wet); a number fixes it, None removes it.
    ``gymnasium.make(..., max_episode_steps=N)`` adds Gymnasium's ``TimeLimit`` on top, as usual. Stepping an ended episode raises ``RuntimeError``:
    call ``reset()``. ``info`` at every step: time, travel, speed, per-wheel creep,
    locked flags, contact and adhesion forces, applied and commanded torques, reward terms; at
    termination also ``info["braking"]``: braking distance and time, lock times, locked durations,
    excess creep and DAF (``env.unwrapped.braking_summary()`` gives it at any time).

    ## Arguments

    ``gymnasium.make("HSBrake-v0", **kwargs)`` or ``reset(options={...})`` for the scenario keys
    (``initial_speed_mps``, ``rail``, ``irregularity``). The keywords are grouped, validated and kept in
    ``env.unwrapped.config``, an :class:`~brake_env.env_config.EnvConfig` of four frozen groups that the
    vector env shares: ``scenario`` (the speed, rail, irregularity, track, time limit and exploring starts),
    ``observation`` (``observe_train_speed``, ``sensor_noise``), ``reward`` (the weights, shaping and
    termination options) and ``actuator`` (control interval, torque range, actuator dynamics);
    ``HSBrakeEnv(config, **kwargs)`` takes a config with keywords changed on top, and
    ``env.unwrapped.episode_config()`` the config that rebuilds the current episode:

    - ``initial_speed_mps``: a speed or a ``(low, high)`` range (m/s), default 70;
    - ``rail``: ``"dry"``, ``"wet"``, ``"low"`` (contaminated rail, peak adhesion 0.07-0.09: the low-adhesion
      tests of EN 15595), ``"change"`` (dry, then wet from a point drawn uniformly in ``wet_start_m`` ahead
      of the train's centre at brake application, up to ``wet_length_m`` long or to the end: the sudden loss
      of adhesion of the EN 15595 WSP tests; ``change_rails`` (default ``("dry", "wet")``) names the rails
      before and after, e.g. ``("wet", "dry")`` or ``("dry", "low")``, or a sequence of such pairs, one drawn
      per episode), ``"very_low"`` (peak adhesion 0.046-0.056), a sequence of these (one drawn
      per episode), an ``AdhesionParams`` or a ``RailCondition``;
    - ``irregularity``: ``"sinusoid"`` (the paper's 1.5 mm, 3 m), ``"random"`` (German high-speed
      spectrum, ``irregularity_level`` "low" or "high", a new profile every episode), ``"smooth"``, a
      sequence of these, or an ``Irregularity``;
    - ``track``: ``"mem"`` (default) or ``"rigid"``;
    - ``control_interval_s`` (0.01), ``max_torque_nm`` (25e3), ``actuator_time_constant_s`` (0.1; 0 gives
      the paper's instant torque), ``actuator_rate_limit_nm_per_s`` (0: none);
    - ``sensor_noise`` (0), ``observe_train_speed`` (True);
    - ``distance_weight``, ``distance_scale_m``, ``lock_weight``, ``creep_weight``, ``creep_allowance``,
      ``torque_rate_weight``, ``time_weight`` (0), ``shaping_deceleration_mps2`` (0: off),
      ``shaping_potential`` ("energy" or "speed"), ``terminate_on_lock``,
      ``lock_termination_penalty`` (1.0), ``lock_termination_deceleration_mps2`` (1.0): the reward and the
      training options of Rewards;
    - ``max_episode_s``: the time limit (Episode End);
    - ``slide_start_probability`` (0), ``slide_start_creep`` ((0.05, 0.5)): exploring starts (Starting State);
    - ``simulator_options``: any other simulator option by name (``brake_env.option_names()``);
    - ``render_mode``: ``"rgb_array"`` or ``"human"``.

    ## Version History

    - v0: initial release; discount-free shaping and termination on lock as documented options
      (default off, so the default reward is unchanged); later, a ``time`` term and the speed potential
      (``time_weight``, ``shaping_potential``, default 0 and "energy"), which add a zero term to
      ``info["reward_terms"]`` and leave every default reward unchanged bit for bit.
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 25}

    def __init__(self, config: EnvConfig | None = None, *, render_mode: str | None = None, **kwargs: Any) -> None:
        """``config`` (default: :class:`EnvConfig` ()) with any flat keyword of Arguments changed (``kwargs``)."""
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode = {render_mode!r}: must be one of {self.metadata['render_modes']}")
        if config is not None and not isinstance(config, EnvConfig):
            raise ValueError(f"config = {config!r}: must be an EnvConfig (or pass the keywords themselves)")
        self.config = (config or EnvConfig()).replace(**kwargs)
        self.render_mode = render_mode
        self._apply_config()
        # a first scenario validates every simulator option now, not at the first reset
        self._sim = Simulator(self._scenario(self._speed_range[0], self._fixed_rail(), self._fixed_irregularity()))
        self.static_load_n = self._sim.static_wheel_load_n
        self.wheel_radius_m = self._sim.scenario.train.Rw
        self._build_observation_layout()
        self._steps_per_control = self._sim.scenario.numerics.steps(self.control_interval_s)
        dt = self._sim.scenario.numerics.time_step_s
        if abs(self._steps_per_control * dt - self.control_interval_s) > 1e-9 * self.control_interval_s:
            raise ValueError(f"control_interval_s = {self.control_interval_s!r} is not a whole number of time steps "
                             f"(time_step_s = {dt!r}): use a multiple such as {max(1, self._steps_per_control) * dt:g}")
        self.action_space = spaces.Box(-1.0, 1.0, shape=(4,), dtype=np.float32)
        self._last_command = np.zeros(4)
        self._renderer = None
        self._steps = 0
        self._ended = True           # no episode until reset()
        self._limit_steps: int | None = None
        self._potential_now = 0.0

    def _apply_config(self) -> None:
        """The config's values as the attributes the step code reads (one place that unpacks it)."""
        sc, ob, rw, ac = self.config.scenario, self.config.observation, self.config.reward, self.config.actuator
        self._speed_range, self._rail_spec, self._irr_spec = sc.speed_range_mps, sc.rail, sc.irregularity
        self.wet_start_m, self.wet_length_m, self.change_rails = sc.wet_start_m, sc.wet_length_m, sc.change_rails
        self._change_pairs = (sc.change_rails,) if isinstance(sc.change_rails[0], str) else sc.change_rails
        self.irregularity_level, self.track, self.max_episode_s = sc.irregularity_level, sc.track, sc.max_episode_s
        self.slide_start_probability, self.slide_start_creep = sc.slide_start_probability, sc.slide_start_creep
        self.observe_train_speed, self.sensor_noise = ob.observe_train_speed, ob.sensor_noise
        self.weights = rw.weights
        self.distance_scale_m, self.creep_allowance = rw.distance_scale_m, rw.creep_allowance
        self.shaping_deceleration_mps2, self.shaping_potential = rw.shaping_deceleration_mps2, rw.shaping_potential
        self.terminate_on_lock, self.lock_termination_penalty = rw.terminate_on_lock, rw.lock_termination_penalty
        self.lock_termination_deceleration_mps2 = rw.lock_termination_deceleration_mps2
        self._term_names = (*self.weights, "shaping", "lock_termination")
        self.control_interval_s, self.max_torque_nm = ac.control_interval_s, ac.max_torque_nm
        self._sim_options = dict(self.config.simulator_options)
        self._sim_options.update(actuator_time_constant_s=ac.actuator_time_constant_s,
                                 actuator_rate_limit_nm_per_s=ac.actuator_rate_limit_nm_per_s,
                                 creep_allowance=rw.creep_allowance, control_interval_s=ac.control_interval_s)

    def _build_observation_layout(self) -> None:
        """``observation_structure`` (the named slices), the bounds, scales and nominal noise of each entry."""
        names = [("wheel_speed", 4, 0.0, 2.0)]
        if self.observe_train_speed:
            names.append(("train_speed", 1, 0.0, 2.0))
        names += [("contact_force", 4, 0.0, CONTACT_FORCE_MAX), ("torque", 4, 0.0, 1.0), ("deceleration", 1, -1.0, 2.0)]
        k = self._lay_out(names)
        # physical units -> observation: per-slice scale and nominal noise
        scale = np.empty(k)
        noise = np.empty(k)
        per_slice = {
            "wheel_speed": (self.wheel_radius_m / SPEED_SCALE_MPS, NOISE_WHEEL_SPEED_RAD_S),
            "train_speed": (1.0 / SPEED_SCALE_MPS, NOISE_TRAIN_SPEED_MPS),
            "contact_force": (1.0 / self.static_load_n, NOISE_CONTACT_FORCE * self.static_load_n),
            "torque": (1.0 / self.max_torque_nm, NOISE_TORQUE * self.max_torque_nm),
            "deceleration": (1.0 / DECELERATION_SCALE_MPS2, NOISE_DECELERATION_MPS2),
        }
        for name, sl in self.observation_structure.items():
            scale[sl], noise[sl] = per_slice[name]
        self._obs_scale = scale
        self._noise_std = self.sensor_noise * noise
        self._obs_buffer = np.empty(k)
        self.observation_space = spaces.Box(self._obs_low, self._obs_high, dtype=np.float32)

    def _lay_out(self, names: list[tuple[str, int, float, float]]) -> int:
        """``observation_structure`` and the float32 bounds from (name, size, low, high) slices in order; the
        observation's length."""
        self.observation_structure: dict[str, slice] = {}
        low, high, k = [], [], 0
        for name, n, lo_b, hi_b in names:
            self.observation_structure[name] = slice(k, k + n)
            low += [lo_b] * n
            high += [hi_b] * n
            k += n
        self._obs_low = np.array(low, dtype=np.float32)
        self._obs_high = np.array(high, dtype=np.float32)
        return k

    def episode_config(self) -> EnvConfig:
        """The config that rebuilds the current episode's scenario exactly: this env's, with the initial speed,
        the rail and the irregularity fixed to the episode's draws (``reset()`` first)."""
        sc = self._sim.scenario
        return dataclasses.replace(self.config, scenario=dataclasses.replace(
            self.config.scenario, initial_speed_mps=sc.initial_speed_mps, rail=sc.rail, irregularity=sc.irregularity))

    @staticmethod
    def _choose(choices: tuple[str, ...], rng: np.random.Generator) -> str:
        """One of the choices, uniformly (no draw when there is only one)."""
        return choices[int(rng.integers(len(choices)))] if len(choices) > 1 else choices[0]

    # ---------------------------------------------------------------- scenarios
    def _scenario(self, v0: float, rail: Any, irregularity: Irregularity):
        return build_scenario(v0, rail, self.track, irregularity=irregularity, **self._sim_options)

    def _fixed_rail(self) -> Any:
        spec = self._rail_spec
        if not isinstance(spec, tuple):
            return spec
        choice = spec[0]
        if choice == "change":
            return RailCondition.change(*self._change_pairs[0], self.wet_start_m[0])
        return as_adhesion(choice)

    def _fixed_irregularity(self) -> Irregularity:
        spec = self._irr_spec
        if isinstance(spec, Irregularity):
            return spec
        if spec[0] == "random":
            return Irregularity.random(np.random.default_rng(0), self.irregularity_level)
        return Irregularity.sinusoid() if spec[0] == "sinusoid" else Irregularity.smooth()

    def episode_time_limit_s(self, scenario: Any) -> float | None:
        """The episode's time limit (s): ``max_episode_s``, or with "auto" ``max(60 s, 4 v0 / (mu0 g))``,
        mu0 the lowest peak friction coefficient along the rail: four times the stop at a constant
        deceleration of the full peak adhesion. It fits the scenario: 60 s at 70 m/s on dry rail (the
        stop takes 18 s at the adhesion limit), 95 s at 70 m/s wet (32 s), 204 s at 150 m/s wet (73 s)."""
        if self.max_episode_s is None:
            return None
        if self.max_episode_s != "auto":
            return float(self.max_episode_s)
        mu0 = min(a.mu0 for _, a in scenario.rail.stretches)
        return max(60.0, 4.0 * scenario.initial_speed_mps / (mu0 * scenario.train.g))

    def _episode_limit_steps(self, scenario: Any) -> int | None:
        limit = self.episode_time_limit_s(scenario)
        return None if limit is None else int(math.ceil(limit / self.control_interval_s - 1e-9))

    def _draw_scenario(self, rng: np.random.Generator, options: dict[str, Any]) -> tuple[Any, dict[str, Any]]:
        """The episode's scenario, drawn from ``rng`` (the env's ``np_random`` at reset; a copy of it to
        predict the next episode, brake_env.vector_env), and its labels."""
        speed = check_speed(options["initial_speed_mps"]) if "initial_speed_mps" in options else self._speed_range
        rail_spec = check_rail(options["rail"]) if "rail" in options else self._rail_spec
        irr_spec = check_irregularity(options["irregularity"]) if "irregularity" in options else self._irr_spec
        v0 = speed[0] if speed[0] == speed[1] else float(rng.uniform(*speed))
        rail, rail_label, wet_start = self._draw_rail(rail_spec, rng)
        irregularity, irr_label = self._draw_irregularity(irr_spec, rng)
        return self._scenario(v0, rail, irregularity), {"initial_speed_mps": v0, "rail": rail_label,
                                                        "wet_start_m": wet_start, "irregularity": irr_label}

    def _draw_rail(self, spec: Any, rng: np.random.Generator) -> tuple[Any, str, float | None]:
        if isinstance(spec, (AdhesionParams, RailCondition)):
            return spec, getattr(spec, "label", getattr(spec, "name", "custom")), None
        choice = self._choose(spec, rng)
        if choice == "change":
            start = float(rng.uniform(*self.wet_start_m))
            until = None if self.wet_length_m is None else start + self.wet_length_m
            pairs = self._change_pairs       # one pair draws nothing more, so its episodes are as before
            before, after = pairs[int(rng.integers(len(pairs)))] if len(pairs) > 1 else pairs[0]
            label = "change" if len(pairs) == 1 else f"{before}->{after}"
            return RailCondition.change(before, after, start, until), label, start
        return as_adhesion(choice), choice, None

    def _draw_irregularity(self, spec: Any, rng: np.random.Generator) -> tuple[Irregularity, str]:
        if isinstance(spec, Irregularity):
            return spec, spec.kind
        choice = self._choose(spec, rng)
        if choice == "random":
            return Irregularity.random(rng, self.irregularity_level), "random"
        if choice == "sinusoid":
            return self._sinusoid, "sinusoid"
        return self._smooth, "smooth"

    _sinusoid = Irregularity.sinusoid()
    _smooth = Irregularity.smooth()

    # ---------------------------------------------------------------- Gymnasium API
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        options = dict(options or {})
        unknown = set(options) - {"initial_speed_mps", "rail", "irregularity"}
        if unknown:
            raise ValueError(f"reset options {sorted(unknown)} unknown; allowed: initial_speed_mps, rail, irregularity")
        scenario, episode = self._draw_scenario(self.np_random, options)
        v0, rail_label, wet_start, irr_label = (episode["initial_speed_mps"], episode["rail"], episode["wet_start_m"],
                                                episode["irregularity"])
        current = self._sim.scenario
        if (scenario.initial_speed_mps == current.initial_speed_mps and scenario.rail == current.rail
                and scenario.irregularity == current.irregularity):
            self._sim.reset()                      # the cached post-run-in state
        else:
            self._sim.reset(scenario)
        self._last_command = np.zeros(4)
        self._steps = 0
        self._ended = False
        self._limit_steps = self._episode_limit_steps(self._sim.scenario)
        if self.slide_start_probability > 0.0:
            self._slide_start()
        self._potential_now = self._potential()
        self._episode = {"initial_speed_mps": v0, "rail": rail_label, "wet_start_m": wet_start,
                         "irregularity": irr_label}
        if self._renderer is not None:
            self._renderer.reset()
        self._reset_devices()
        obs = self._observation()
        info = self._info({name: 0.0 for name in self._term_names})
        info["scenario"] = dict(self._episode)
        if self.render_mode == "human":
            self.render()
        return obs, info

    def _slide_start(self) -> None:
        """Exploring starts (Starting State): some wheels begin the episode sliding; 8 draws every reset."""
        chosen = self.np_random.random(4) < self.slide_start_probability
        creep = self.np_random.uniform(*self.slide_start_creep, size=4)
        wh, v = self._sim.wh, float(self._sim.sc[S_V])
        wh[W_OMEGA, chosen] = v * (1.0 - creep[chosen]) / self.wheel_radius_m
        wh[W_CREEP, chosen] = creep[chosen]

    def action_to_torque(self, action: Any) -> np.ndarray:
        """Action in [-1, 1]^4 (clipped) -> commanded torques (N m); a NaN or infinite value raises ValueError.

        Also takes a batch ``(B, 4)`` (the vector env), with the same arithmetic row by row.
        """
        raw = np.asarray(action)
        if raw.dtype.kind not in "iuf":
            raise ValueError(f"action has dtype {raw.dtype}: must be real numbers in [-1, 1] (wheels 1..4)")
        a = np.array(raw, dtype=np.float64)
        if a.shape[-1:] != (4,) or a.ndim > 2:
            raise ValueError(f"action has shape {a.shape}: must be (4,) (wheels 1..4)")
        if not np.isfinite(a).all():
            bad = np.flatnonzero(~np.isfinite(a.reshape(-1, 4)).all(axis=1))
            row = a.reshape(-1, 4)[bad[0]]
            where = f"[{bad[0]}]" if a.ndim == 2 else ""
            raise ValueError(f"action{where} = {row.tolist()}: NaN or infinite values are not allowed; range [-1, 1]")
        np.clip(a, -1.0, 1.0, out=a)
        a += 1.0
        a *= 0.5 * self.max_torque_nm
        return a

    # Hooks of the step a variant with other sensing or actuation (brake_env.wsp_env) overrides.
    def _reset_devices(self) -> None:
        """At reset, before the first observation: the env's own sensors and actuators (none here)."""

    @property
    def draws_during_episode(self) -> bool:
        """Whether a step draws from ``np_random`` (the sensor noise): the vector env then cannot predict the
        next episode's scenario from a copy of it."""
        return self.sensor_noise > 0.0

    def _step_commands(self, action: Any) -> np.ndarray:
        """One env's action -> the commanded torques (N m) of the coming interval."""
        return self.action_to_torque(action)

    def _batch_commands(self, envs: Sequence["HSBrakeEnv"], actions: Any, rows: np.ndarray) -> np.ndarray:
        """The actions (B, 4) of ``envs`` (the vector env's envs ``rows``) -> their commanded torques (B, 4); a bad
        row raises ValueError naming its env."""
        try:
            return self.action_to_torque(actions)
        except ValueError as err:
            bad = int(np.flatnonzero(~np.isfinite(np.asarray(actions, dtype=np.float64)).all(axis=1))[0])
            raise ValueError(f"actions[{rows[bad]}] (env {rows[bad]}): {err}") from None

    def _extra_terms(self, envs: Sequence["HSBrakeEnv"], wh: np.ndarray, sc: np.ndarray) -> dict[str, np.ndarray]:
        """After the simulation of a step, before its observation: reward terms beyond HSBrake-v0's (none)."""
        return {}

    def decode_observation(self, obs: Any) -> dict[str, np.ndarray]:
        """Observation(s) -> physical quantities in SI units (batch dimensions kept).

        Keys: wheel_speed_rad_s (..., 4), train_speed_mps (..., ) if observed, contact_force_n (..., 4),
        torque_nm (..., 4), deceleration_mps2 (...,).
        """
        o = np.asarray(obs, dtype=np.float64) / self._obs_scale
        st = self.observation_structure
        out = {"wheel_speed_rad_s": o[..., st["wheel_speed"]], "contact_force_n": o[..., st["contact_force"]],
               "torque_nm": o[..., st["torque"]], "deceleration_mps2": o[..., st["deceleration"]][..., 0]}
        if "train_speed" in st:
            out["train_speed_mps"] = o[..., st["train_speed"]][..., 0]
        return out

    def torque_to_action(self, torque_nm: Any) -> np.ndarray:
        """Inverse of :meth:`action_to_torque` (float32), for rule-based controllers."""
        t = np.asarray(torque_nm, dtype=np.float64)
        if t.ndim == 0:
            t = np.full(4, float(t))
        return np.clip(2.0 * t / self.max_torque_nm - 1.0, -1.0, 1.0).astype(np.float32)

    def step(self, action: Any):
        if self._ended:
            raise RuntimeError("step() called on an episode that has ended (terminated, truncated, or never reset): "
                               "call reset() first")
        command = self._step_commands(action)
        sim = self._sim
        before = self._measure(sim.wh[None], sim.sc[None])
        sim.advance_steps(command, self._steps_per_control)
        obs, reward, terminated, truncated, infos, extras = self._finish_steps([self], sim.wh[None], sim.sc[None],
                                                                               command[None], before)
        info = unbatch_infos(infos, 1)[0]
        if extras[0]:
            info.update(extras[0])
        if self.render_mode == "human":
            self.render()
        return obs[0], float(reward[0]), bool(terminated[0]), bool(truncated[0]), info

    # The step's measurements, reward, observation and info are written over a leading batch axis:
    # a lone env is a batch of one, and the vector env (brake_env.vector_env) runs the same code on the
    # stacked state of all its envs, which share this env's configuration.
    @staticmethod
    def _measure(wh: np.ndarray, sc: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(travel, wheel-seconds locked, excess creep, time) of each train (B,), before a step."""
        return (sc[:, S_S].copy(), wh[:, W_LOCKED_TIME].sum(axis=1), wh[:, W_CREEP_EXCESS].sum(axis=1),
                sc[:, S_T].copy())

    def _potentials(self, sc: np.ndarray, stopped: np.ndarray) -> np.ndarray:
        """Phi of the shaping term (see Rewards): minus the distance (energy potential) or the weighted time
        (speed potential) to go at a_ref, 0 once stopped."""
        if self.shaping_deceleration_mps2 == 0.0:
            return np.zeros(sc.shape[0])
        v = np.maximum(sc[:, S_V], 0.0)
        if self.shaping_potential == "speed":
            phi = -self.weights["time"] * v / self.shaping_deceleration_mps2
        else:
            phi = -v * v / (2.0 * self.shaping_deceleration_mps2) / self.distance_scale_m
        phi[stopped] = 0.0
        return phi

    def _potential(self) -> float:
        return float(self._potentials(self._sim.sc[None], np.array([self._sim.stopped]))[0])

    def _finish_steps(self, envs: Sequence["HSBrakeEnv"], wh: np.ndarray, sc: np.ndarray, commands: np.ndarray,
                      before: tuple[np.ndarray, np.ndarray, np.ndarray]):
        """After the simulation of a step of ``envs`` (stacked state ``wh`` (B, rows, 4), ``sc`` (B, n)):
        observations (B, n_obs), rewards (B,), terminations (B,), truncations (B,, the episode time
        limit), infos as arrays (B, ...), and per env the extra info of an ended episode (``braking``,
        ``terminated_on_lock``) or None."""
        travel0, locked0, excess0, time0 = before
        stopped = np.array([e._sim.stopped for e in envs])
        w = self.weights
        travel = np.where(stopped, sc[:, S_STOP_S], sc[:, S_S])   # at the stop, the braking distance
        terms = {
            "distance": -w["distance"] * (travel - travel0) / self.distance_scale_m,
            "lock": -w["lock"] * (wh[:, W_LOCKED_TIME].sum(axis=1) - locked0),
            "creep": -w["creep"] * (wh[:, W_CREEP_EXCESS].sum(axis=1) - excess0),
            "torque_rate": np.zeros(len(envs)),
            "time": -w["time"] * (np.where(stopped, sc[:, S_STOP_T], sc[:, S_T]) - time0),
            "shaping": np.zeros(len(envs)),
            "lock_termination": np.zeros(len(envs)),
        }
        terms.update(self._extra_terms(envs, wh, sc))
        if w["torque_rate"]:
            last = np.array([e._last_command for e in envs])
            terms["torque_rate"] = -w["torque_rate"] * np.abs(commands - last).sum(axis=1) / self.max_torque_nm
        if self.shaping_deceleration_mps2 > 0.0:
            phi = self._potentials(sc, stopped)
            terms["shaping"] = phi - np.array([e._potential_now for e in envs])
            for e, value in zip(envs, phi):
                e._potential_now = float(value)
        terminated = stopped.copy()
        locked_early = np.zeros(len(envs), dtype=np.bool_)
        if self.terminate_on_lock:
            cutoff = self._sim.scenario.numerics.lock_cutoff_speed_mps
            locked_early = ~stopped & (wh[:, W_LOCKED] == 1.0).any(axis=1) & (sc[:, S_V] > cutoff)
            # the stop the termination cuts short is charged at a sliding deceleration, so that ending
            # an episode by locking a wheel never pays against braking on to the stop
            v = np.maximum(sc[:, S_V], 0.0)
            a_slide = self.lock_termination_deceleration_mps2
            rest = w["distance"] * v * v / (2.0 * a_slide) / self.distance_scale_m + w["time"] * v / a_slide
            terms["lock_termination"][locked_early] = -(self.lock_termination_penalty + rest[locked_early])
            terminated |= locked_early
        reward = np.zeros(len(envs))
        for value in terms.values():
            reward += value
        extras: list[dict[str, Any] | None] = [None] * len(envs)
        truncated = np.zeros(len(envs), dtype=np.bool_)
        for i, e in enumerate(envs):
            e._steps += 1
            e._last_command = commands[i]
            truncated[i] = e._limit_steps is not None and e._steps >= e._limit_steps     # as TimeLimit does
            e._ended = bool(terminated[i] or truncated[i])
            if terminated[i]:
                extras[i] = {"braking": e.braking_summary()}
                if locked_early[i]:
                    extras[i]["terminated_on_lock"] = True
        return (self._observations(envs, wh, sc), reward, terminated, truncated, self._infos(wh, sc, terms, envs),
                extras)

    def _observations(self, envs: Sequence["HSBrakeEnv"], wh: np.ndarray, sc: np.ndarray) -> np.ndarray:
        """The observations (B, n_obs) of the class docstring, noise added per env, clipped to the bounds."""
        obs = np.empty((wh.shape[0], self._obs_scale.shape[0]))
        st = self.observation_structure
        obs[:, st["wheel_speed"]] = wh[:, W_OMEGA]
        obs[:, st["contact_force"]] = wh[:, W_FC]
        obs[:, st["torque"]] = wh[:, W_TB]
        obs[:, st["deceleration"]] = -sc[:, S_A, None]
        if self.observe_train_speed:
            obs[:, st["train_speed"]] = np.maximum(sc[:, S_V, None], 0.0)
        if self.sensor_noise > 0:
            for i, e in enumerate(envs):
                obs[i] += e.np_random.normal(0.0, 1.0, size=obs.shape[1]) * self._noise_std
        obs *= self._obs_scale
        out = obs.astype(np.float32)
        return np.clip(out, self._obs_low, self._obs_high, out=out)

    def _observation(self) -> np.ndarray:
        return self._observations([self], self._sim.wh[None], self._sim.sc[None])[0]

    def _infos(self, wh: np.ndarray, sc: np.ndarray, terms: dict[str, np.ndarray],
               envs: Sequence["HSBrakeEnv"] | None = None) -> dict[str, Any]:
        """The per-step info of the class docstring, as arrays with a leading batch axis (of ``envs``)."""
        return {
            "time_s": sc[:, S_T].copy(), "travel_m": sc[:, S_S].copy(), "speed_mps": np.maximum(sc[:, S_V], 0.0),
            "deceleration_mps2": -sc[:, S_A], "creep": wh[:, W_CREEP].copy(), "locked": wh[:, W_LOCKED] == 1.0,
            "contact_force_n": wh[:, W_FC].copy(), "adhesion_force_n": wh[:, W_F].copy(),
            "torque_nm": wh[:, W_TB].copy(), "commanded_torque_nm": wh[:, W_TCMD].copy(),
            "wheel_speed_rad_s": wh[:, W_OMEGA].copy(), "reward_terms": terms,
        }

    def _info(self, terms: dict[str, float]) -> dict[str, Any]:
        batched = {k: np.array([v]) for k, v in terms.items()}
        return unbatch_infos(self._infos(self._sim.wh[None], self._sim.sc[None], batched), 1)[0]

    def braking_summary(self) -> dict[str, Any]:
        """The BrakingResult summary of the episode so far, with the episode's scenario."""
        out = self._sim.summary()
        out["scenario"] = dict(self._episode)
        return out

    @property
    def simulator(self) -> Simulator:
        return self._sim

    # ---------------------------------------------------------------- rendering
    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; set render_mode='rgb_array' or 'human'")
            return None
        from .render import BrakeRenderer

        if self._renderer is None:
            self._renderer = BrakeRenderer(self)
        frame = self._renderer.frame()
        if self.render_mode == "human":
            self._renderer.show(frame)
            return None
        return frame

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        state["_renderer"] = None
        return state
