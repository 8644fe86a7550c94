"""A train's own wheel-slide protection hardware: phonic-wheel speed sensors, a body accelerometer and the brake
cylinders with their dump valves (docs/physics.md, "Wheel-slide protection hardware").

Everything here is array code over a batch of trains (rows) and their four wheels, stepped once per control
interval of length ``dt``, with the randomness drawn from a generator the caller passes (the env's
``np_random``), so an episode repeats bit for bit from its seed.

- :class:`PhonicWheels`: each wheel carries a toothed ring read by a sensor; every tooth edge is time-stamped by
  a clock of finite resolution, with timing jitter and a fixed pattern of tooth pitch errors. The speed is the
  angle between the first and last edge of the sample window over their time apart (edge-timing), or, with
  fewer than two edges in the window, one pitch over the time between the last two edges, capped by one pitch
  over the time since the last edge (a wheel that shows no edge cannot turn faster than that).
- :class:`Accelerometer`: the body's longitudinal deceleration with a bias drawn per episode and white noise.
- :class:`BrakeCylinders`: per wheel a valve that fills the cylinder towards the driver's demand, holds it or
  vents it, acting after a dead time; first-order fill and vent with their time constants, integrated exactly;
  the pressure never exceeds the demand. The torque is linear in the pressure above the return spring's
  pressure. Air: the free-air volume let in by fills and let out by vents.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np
from numba import njit

__all__ = ["PhonicWheelParams", "PhonicWheels", "AccelerometerParams", "Accelerometer", "CylinderParams",
           "BrakeCylinders", "gather_rows", "VENT", "HOLD", "FILL"]

VENT, HOLD, FILL = 0, 1, 2          # a valve's commands (MultiDiscrete(3) per wheel)


def _stack(arrays: Sequence[np.ndarray]) -> np.ndarray:
    """``arrays`` stacked along their rows (one array: itself, not a copy)."""
    return arrays[0] if len(arrays) == 1 else np.concatenate(arrays)


def gather_rows(devices, name: str) -> np.ndarray:
    """The rows of attribute ``name`` of ``devices`` (sets of devices of one or more trains), stacked in order (one
    device: its own array, not a copy)."""
    return _stack([getattr(d, name) for d in devices])


def _scatter(devices, name: str, rows: np.ndarray) -> None:
    """Give each of ``devices`` its rows of ``rows`` as attribute ``name`` (views; one device: the array itself)."""
    if len(devices) == 1:
        setattr(devices[0], name, rows)
        return
    a = 0
    for d in devices:
        setattr(d, name, rows[a:a + d.n])
        a += d.n


def _check(name: str, value: float, low: float, high: float = math.inf, low_open: bool = False) -> float:
    ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value) and (
        (value > low) if low_open else (value >= low)) and value <= high
    if not ok:
        bound = f"{'(' if low_open else '['}{low:g}, {high:g}]"
        raise ValueError(f"{name} = {value!r} is outside the allowed range {bound}")
    return float(value)


@dataclass(frozen=True, kw_only=True)
class PhonicWheelParams:
    """teeth: per revolution; sample_period_s: the window of one speed sample (one control interval);
    clock_hz: the edge time-stamp clock (a stamp is the clock tick at or before the edge); jitter_s: RMS of
    the edges' timing noise; pitch_error: RMS of the teeth's angular position errors, a fraction of one pitch,
    fixed per wheel and drawn per episode; timeout_s: no edge for this long reads 0 (standstill)."""

    teeth: int = 100
    clock_hz: float = 1e6
    jitter_s: float = 2e-6
    pitch_error: float = 0.003
    timeout_s: float = 0.5

    def __post_init__(self) -> None:
        if not isinstance(self.teeth, int) or isinstance(self.teeth, bool) or not 4 <= self.teeth <= 10_000:
            raise ValueError(f"teeth = {self.teeth!r} is outside the allowed range [4, 10000]")
        _check("clock_hz", self.clock_hz, 1e3, 1e10)
        _check("jitter_s", self.jitter_s, 0.0, 1e-2)
        _check("pitch_error", self.pitch_error, 0.0, 0.2)
        _check("timeout_s", self.timeout_s, 0.0, 60.0, low_open=True)

    @property
    def pitch_rad(self) -> float:
        return 2.0 * math.pi / self.teeth


@njit(cache=True)
def _phonic_step(angle, last, before, reading, offsets, w0, w1, noise, times, dt, pitch_rad, clock_hz, timeout_s):
    """One control interval of every phonic wheel, in place (angles in pitches, speeds in pitches/s): the edges
    passed, their stamps, the reading; ``times``: each row's time at the interval's start."""
    n = angle.shape[0]
    teeth = offsets.shape[2]
    for i in range(n):
        t0 = times[i]
        for j in range(4):
            a0 = angle[i, j]
            turned = 0.5 * (w0[i, j] + w1[i, j]) * dt
            a1 = a0 + turned
            acc = (w1[i, j] - w0[i, j]) / dt
            count = 0
            first_stamp = 0.0
            prev_stamp = -np.inf
            last_stamp = -np.inf
            if turned > 0.0:
                k = math.floor(a0) - 1                 # an edge k lies within a fraction of a pitch of k
                while k < a1 + 1.0:
                    k += 1
                    pos = k + offsets[i, j, int(k) % teeth]
                    if pos <= a0 or pos > a1:
                        continue
                    c = pos - a0
                    if abs(acc) * dt <= 1e-9 * max(w0[i, j], w1[i, j]):
                        tau = c / w0[i, j]
                    else:
                        disc = max(w0[i, j] * w0[i, j] + 2.0 * acc * c, 0.0)
                        tau = 2.0 * c / (w0[i, j] + math.sqrt(disc))
                    tau = min(max(tau, 0.0), dt)
                    jitter = noise[i, j, count] if count < noise.shape[2] else 0.0
                    stamp = math.floor((t0 + tau + jitter) * clock_hz) / clock_hz
                    if count == 0:
                        first_stamp = stamp
                    prev_stamp = last_stamp
                    last_stamp = stamp
                    count += 1
            now = t0 + dt
            if count >= 2:
                span = last_stamp - first_stamp
                if span > 0.0:
                    reading[i, j] = (count - 1) * pitch_rad / span
                before[i, j] = prev_stamp
                last[i, j] = last_stamp
            else:
                if count == 1:
                    before[i, j] = last[i, j]
                    last[i, j] = last_stamp
                since = now - last[i, j]
                gap = last[i, j] - before[i, j]
                if since <= timeout_s and gap > 0.0 and math.isfinite(gap):
                    reading[i, j] = min(pitch_rad / gap, pitch_rad / since)
                else:
                    reading[i, j] = 0.0
            angle[i, j] = a1


class PhonicWheels:
    """The speed sensors of ``n`` trains x 4 wheels. :meth:`reset` at the episode's start (the wheels' angular
    speeds, a generator for the pitch errors); :meth:`step` after each control interval with the angular
    speeds at its start and end (the wheel's speed is taken linear in time between them) returns the
    measured angular speeds (rad/s)."""

    def __init__(self, params: PhonicWheelParams, n: int, dt: float) -> None:
        self.p, self.n, self.dt = params, int(n), _check("dt", dt, 0.0, 10.0, low_open=True)
        self.angle = np.zeros((self.n, 4))           # since the episode's start, in pitches
        self.t = 0.0
        self.last = np.full((self.n, 4), -np.inf)    # the last two edge stamps (s)
        self.before = np.full((self.n, 4), -np.inf)
        self.offsets = np.zeros((self.n, 4, params.teeth))
        self.reading = np.zeros((self.n, 4))

    def reset(self, omega: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """A new episode: the teeth's pitch errors drawn, the wheels at a random phase, turning steadily at
        ``omega`` before it (so the last two edges lie one pitch apart in the past); reads ``omega``."""
        p = self.p
        self._rng = rng
        self.offsets = p.pitch_error * rng.standard_normal((self.n, 4, p.teeth))
        self.angle = rng.random((self.n, 4))
        self.t = 0.0
        w = np.maximum(np.asarray(omega, dtype=np.float64).reshape(self.n, 4), 0.0) / p.pitch_rad
        safe = np.where(w > 0, w, 1.0)
        self.last = np.where(w > 0, -self.angle / safe, -np.inf)
        self.before = np.where(w > 0, self.last - 1.0 / safe, -np.inf)
        self.reading = w * p.pitch_rad
        return self.reading.copy()

    def step(self, omega_start: np.ndarray, omega_end: np.ndarray) -> np.ndarray:
        """The readings (rad/s) at the end of a control interval over which each wheel's angular speed went
        linearly from ``omega_start`` to ``omega_end``."""
        return PhonicWheels.step_group([self], omega_start, omega_end)

    @staticmethod
    def step_group(wheels: Sequence["PhonicWheels"], omega_start: np.ndarray, omega_end: np.ndarray) -> np.ndarray:
        """:meth:`step` of several sets of phonic wheels with the same parameters and interval in one call (the rows
        of ``omega_start`` and ``omega_end`` follow ``wheels``' rows in order); each set draws its timing jitter
        from its own generator, as many values as its own :meth:`step` would, so the readings are the same bit
        for bit."""
        first = wheels[0]
        p, dt = first.p, first.dt
        sizes = [w.n for w in wheels]
        n = sum(sizes)
        w0 = np.maximum(np.asarray(omega_start, dtype=np.float64).reshape(n, 4), 0.0) / p.pitch_rad
        w1 = np.maximum(np.asarray(omega_end, dtype=np.float64).reshape(n, 4), 0.0) / p.pitch_rad
        fastest = np.maximum.reduceat(np.max(w0 + w1, axis=1, initial=0.0), np.cumsum([0] + sizes[:-1]))
        edges = (0.5 * fastest * dt).tolist()                     # per set: the turn of its fastest wheel, pitches
        if not all(map(math.isfinite, edges)):
            raise ValueError(f"omega_start, omega_end = {omega_start!r}, {omega_end!r}: must be finite")
        most = [int(math.ceil(e)) + 2 for e in edges]            # the edges a wheel of each set can pass
        noise = np.zeros((n, 4, max(most)))                      # past a set's own draws: no jitter, as alone
        a = 0
        for w, m in zip(wheels, most):
            noise[a:a + w.n, :, :m] = p.jitter_s * w._rng.standard_normal((w.n, 4, m))
            a += w.n
        times = np.repeat([w.t for w in wheels], sizes)
        angle, last, before, reading = (gather_rows(wheels, k) for k in ("angle", "last", "before", "reading"))
        offsets = gather_rows(wheels, "offsets")
        _phonic_step(angle, last, before, reading, offsets, w0, w1, noise, times, dt, p.pitch_rad, p.clock_hz,
                     p.timeout_s)
        for key, rows in (("angle", angle), ("last", last), ("before", before), ("reading", reading)):
            _scatter(wheels, key, rows)
        for w in wheels:
            w.t += dt
        return reading.copy()

    @staticmethod
    def resolution_bound(omega: float, teeth: int, window_s: float, clock_hz: float) -> float:
        """The largest relative error of an edge-timing reading at a steady ``omega`` with exact teeth and no
        jitter: the span between the window's first and last stamps is known within one clock tick, so the
        error is at most ``tick / (span - tick)``, the span being at least the window less one pitch's time."""
        pitch_t = 2.0 * math.pi / teeth / omega
        span = max(window_s - pitch_t, pitch_t)
        tick = 1.0 / clock_hz
        return tick / (span - tick)


@dataclass(frozen=True, kw_only=True)
class AccelerometerParams:
    """noise_mps2: RMS white noise per sample; bias_mps2: RMS of the bias, drawn per episode."""

    noise_mps2: float = 0.02
    bias_mps2: float = 0.02

    def __post_init__(self) -> None:
        _check("noise_mps2", self.noise_mps2, 0.0, 10.0)
        _check("bias_mps2", self.bias_mps2, 0.0, 10.0)


class Accelerometer:
    """The body's longitudinal deceleration (m/s^2, positive braking) of ``n`` trains, as measured."""

    def __init__(self, params: AccelerometerParams, n: int) -> None:
        self.p, self.n = params, int(n)
        self.bias = np.zeros(self.n)

    def reset(self, rng: np.random.Generator) -> None:
        self.bias = self.p.bias_mps2 * rng.standard_normal(self.n)
        self._rng = rng

    def read(self, decel_mps2: np.ndarray) -> np.ndarray:
        return Accelerometer.read_group([self], decel_mps2)

    @staticmethod
    def read_group(accelerometers: Sequence["Accelerometer"], decel_mps2: np.ndarray) -> np.ndarray:
        """:meth:`read` of several accelerometers with the same parameters (rows in order), each drawing its noise
        from its own generator: the same readings bit for bit."""
        first = accelerometers[0]
        noise = _stack([a._rng.standard_normal(a.n) for a in accelerometers])
        return np.asarray(decel_mps2, dtype=np.float64) + gather_rows(accelerometers, "bias") + first.p.noise_mps2 * noise


@dataclass(frozen=True, kw_only=True)
class CylinderParams:
    """The brake cylinder of each wheel and its dump valve: demand_bar (the driver's emergency demand, the
    ceiling), dead_time_s (from a command to the valve acting), fill_time_constant_s and
    vent_time_constant_s (first-order approach to the demand, and to 0), return_bar (the return spring: no
    torque below it), torque_per_bar_nm (the torque per bar above it), volume_l (for the air)."""

    demand_bar: float = 3.8
    dead_time_s: float = 0.03
    fill_time_constant_s: float = 0.25
    vent_time_constant_s: float = 0.15
    return_bar: float = 0.3
    torque_per_bar_nm: float = 25e3 / 3.5
    volume_l: float = 2.0

    def __post_init__(self) -> None:
        _check("demand_bar", self.demand_bar, 0.0, 10.0, low_open=True)
        _check("dead_time_s", self.dead_time_s, 0.0, 1.0)
        _check("fill_time_constant_s", self.fill_time_constant_s, 0.0, 10.0, low_open=True)
        _check("vent_time_constant_s", self.vent_time_constant_s, 0.0, 10.0, low_open=True)
        _check("return_bar", self.return_bar, 0.0, self.demand_bar)
        _check("torque_per_bar_nm", self.torque_per_bar_nm, 0.0, 1e6, low_open=True)
        _check("volume_l", self.volume_l, 0.0, 100.0, low_open=True)

    def torque_nm(self, pressure_bar: np.ndarray) -> np.ndarray:
        """The brake torque (N m) at a cylinder pressure: ``torque_per_bar_nm (p - return_bar)``, 0 below."""
        return self.torque_per_bar_nm * np.maximum(np.asarray(pressure_bar, dtype=np.float64) - self.return_bar, 0.0)


class BrakeCylinders:
    """The cylinders of ``n`` trains x 4 wheels, stepped once per control interval ``dt``: :meth:`step` takes the
    valve commands (VENT, HOLD, FILL per wheel) issued at the interval's start, applies the commands whose dead
    time has run out (a switch may fall inside the interval), and returns the mean pressure over the interval
    (what the brake applies through it) and the pressure at its end. Every piece is integrated exactly:
    fill ``p -> demand - (demand - p) exp(-t / tau_fill)``, vent ``p -> p exp(-t / tau_vent)``, hold constant."""

    def __init__(self, params: CylinderParams, n: int, dt: float) -> None:
        self.p, self.n, self.dt = params, int(n), _check("dt", dt, 0.0, 10.0, low_open=True)
        # dead time = delay_steps whole intervals + delay_frac (in [0, dt)): the command issued at the start of
        # interval k acts from delay_frac after the start of interval k + delay_steps
        self.delay_steps = int(math.floor(params.dead_time_s / self.dt + 1e-9))
        self.delay_frac = max(params.dead_time_s - self.delay_steps * self.dt, 0.0)
        if self.delay_frac < 1e-12 * self.dt:
            self.delay_frac = 0.0
        self.reset()

    def reset(self, pressure_bar: float = 0.0, mode: int = FILL) -> None:
        """A new episode: every cylinder at ``pressure_bar``, every valve doing ``mode`` (FILL: the driver's
        demand goes straight through, as without any WSP action) and the commands in flight all ``mode``."""
        self.pressure = np.full((self.n, 4), float(pressure_bar))
        self.mode = np.full((self.n, 4), int(mode), dtype=np.int64)       # what each valve does now
        self.history = [self.mode.copy() for _ in range(self.delay_steps + 1)]   # commands in flight, oldest first
        self.air_in_l = np.zeros((self.n, 4))       # free air (at 1 bar) let in by fills
        self.air_out_l = np.zeros((self.n, 4))      # and let out by vents
        self.actuations = np.zeros((self.n, 4), dtype=np.int64)

    def _advance(self, p: np.ndarray, mode: np.ndarray, t: float) -> tuple[np.ndarray, np.ndarray]:
        """(pressure after t, integral of the pressure over t) for each mode, exactly."""
        c = self.p
        d = c.demand_bar
        ef, ev = math.exp(-t / c.fill_time_constant_s), math.exp(-t / c.vent_time_constant_s)
        # fill: towards the demand, never above it (a cylinder above the demand is vented to it by the relay valve
        # at once, which the emergency demand's constant ceiling never needs)
        fill_end = d - (d - p) * ef
        fill_int = d * t - (d - p) * c.fill_time_constant_s * (1.0 - ef)
        vent_end = p * ev
        vent_int = p * c.vent_time_constant_s * (1.0 - ev)
        end = np.where(mode == FILL, fill_end, np.where(mode == VENT, vent_end, p))
        integral = np.where(mode == FILL, fill_int, np.where(mode == VENT, vent_int, p * t))
        return end, integral

    def step(self, commands: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        raw = np.asarray(commands)
        if raw.dtype.kind not in "iu" or raw.size != self.n * 4 or np.any((raw < VENT) | (raw > FILL)):
            raise ValueError(f"valve commands = {raw.tolist()!r}: must be {self.n} x 4 integers 0 (vent), 1 (hold) "
                             "or 2 (fill)")
        return BrakeCylinders.step_group([self], raw.reshape(self.n, 4).astype(np.int64))

    @staticmethod
    def step_group(cylinders: Sequence["BrakeCylinders"], commands: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`step` of several sets of cylinders with the same parameters and interval in one call: ``commands``
        (rows in order, int64, already checked) -> (mean pressure over the interval, pressure at its end), each
        set's state updated as its own :meth:`step` would, bit for bit."""
        first = cylinders[0]
        oldest, following = [], []
        a = 0
        for c in cylinders:
            c.history.append(commands[a:a + c.n])
            oldest.append(c.history[0])
            following.append(c.history[1])
            c.history.pop(0)
            a += c.n
        pieces = ([(_stack(oldest), first.delay_frac)] if first.delay_frac > 0.0 else []) + [
            (_stack(following), first.dt - first.delay_frac)]
        p, mode = gather_rows(cylinders, "pressure"), gather_rows(cylinders, "mode")
        actuations, air_in, air_out = (gather_rows(cylinders, k) for k in ("actuations", "air_in_l", "air_out_l"))
        integral = np.zeros(p.shape)
        volume = first.p.volume_l
        for new_mode, t in pieces:
            actuations += (new_mode != mode)
            end, part = first._advance(p, new_mode, t)
            litres = volume * (end - p)                  # free air at 1 bar, isothermal
            air_in += np.maximum(litres, 0.0)
            air_out += np.maximum(-litres, 0.0)
            integral += part
            p, mode = end, new_mode.copy()
        for key, rows in (("pressure", p), ("mode", mode), ("actuations", actuations), ("air_in_l", air_in),
                          ("air_out_l", air_out)):
            _scatter(cylinders, key, rows)
        return integral / first.dt, p.copy()
