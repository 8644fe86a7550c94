"""Wheel-slide protection hardware against closed forms: the phonic wheel's quantisation bound and its slow-wheel
and standstill readings, the brake cylinder's dead time, fill and vent curves, its demand ceiling and its air."""

from __future__ import annotations

import math

import numpy as np
import pytest

from brake_env.wsp import (FILL, HOLD, VENT, Accelerometer, AccelerometerParams, BrakeCylinders, CylinderParams,
                           PhonicWheelParams, PhonicWheels)

DT = 0.01


def _steady(omega, params, steps=6, seed=0):
    s = PhonicWheels(params, 1, DT)
    w = np.full((1, 4), float(omega))
    s.reset(w, np.random.default_rng(seed))
    for _ in range(steps):
        r = s.step(w, w)
    return r[0]


@pytest.mark.parametrize("omega", [20.0, 60.0, 152.2, 250.0])
def test_a_steady_wheel_reads_within_the_clock_quantisation_bound(omega):
    exact = PhonicWheelParams(jitter_s=0.0, pitch_error=0.0)
    err = np.abs(_steady(omega, exact) / omega - 1.0)
    assert np.all(err <= PhonicWheels.resolution_bound(omega, exact.teeth, DT, exact.clock_hz))
    fine = PhonicWheelParams(jitter_s=0.0, pitch_error=0.0, clock_hz=1e10)      # a near-perfect clock
    assert np.all(np.abs(_steady(omega, fine) / omega - 1.0) < 1e-6)


def test_a_slow_wheel_reads_one_pitch_over_the_time_between_its_last_two_edges():
    exact = PhonicWheelParams(jitter_s=0.0, pitch_error=0.0, clock_hz=1e10)
    omega = 2.0                     # 100 teeth: an edge every 31.4 ms, fewer than two per 10 ms window
    r = _steady(omega, exact, steps=20)
    # between edges the reading is min(pitch / gap, pitch / time since the last edge): never above omega
    assert np.all(r <= omega * (1 + 1e-7)) and np.all(r >= omega * 0.3)
    s = PhonicWheels(exact, 1, DT)
    w = np.full((1, 4), omega)
    s.reset(w, np.random.default_rng(1))
    readings = np.array([s.step(w, w)[0] for _ in range(40)])
    assert np.max(readings) == pytest.approx(omega, rel=1e-6)                   # right after each edge


def test_a_stopped_wheel_decays_as_one_pitch_over_the_time_since_its_last_edge_then_reads_zero():
    p = PhonicWheelParams(jitter_s=0.0, pitch_error=0.0, clock_hz=1e10, timeout_s=0.5)
    s = PhonicWheels(p, 1, DT)
    w = np.full((1, 4), 50.0)
    s.reset(w, np.random.default_rng(2))
    s.step(w, w)
    last = s.last.copy()
    zero = np.zeros((1, 4))
    s.step(w, zero)                 # stops within the interval
    last = s.last.copy()
    for k in range(1, 80):
        r = s.step(zero, zero)[0]
        since = s.t - last[0]
        expected = np.where(since <= p.timeout_s, p.pitch_rad / since, 0.0)
        np.testing.assert_allclose(r, np.minimum(expected, r.max() + 1.0), rtol=1e-9)
    assert np.all(r == 0.0)


def test_pitch_errors_and_jitter_are_drawn_from_the_seed_and_stay_small():
    p = PhonicWheelParams()                       # 0.3 % pitch errors, 2 us jitter
    a, b = _steady(150.0, p, seed=5), _steady(150.0, p, seed=5)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, _steady(150.0, p, seed=6))
    # about 24 edges per window: the pitch error of the two end teeth over 23 pitches, plus the jitter
    assert np.all(np.abs(a / 150.0 - 1.0) < 5 * (math.sqrt(2) * p.pitch_error / 23 + 2 * p.jitter_s / 0.0092))


def test_the_accelerometer_reads_its_bias_plus_noise():
    acc = Accelerometer(AccelerometerParams(noise_mps2=0.05, bias_mps2=0.1), 3)
    acc.reset(np.random.default_rng(0))
    reads = np.array([acc.read(np.full(3, 1.5)) for _ in range(4000)])
    np.testing.assert_allclose(reads.mean(axis=0), 1.5 + acc.bias, atol=4 * 0.05 / math.sqrt(4000))
    np.testing.assert_allclose(reads.std(axis=0), 0.05, rtol=0.05)


def _cyl(**kw):
    return BrakeCylinders(CylinderParams(**kw), 1, DT)


def test_the_cylinder_fills_after_its_dead_time_along_the_first_order_curve():
    c = _cyl(dead_time_s=0.0)
    pressures = [c.step(np.full((1, 4), FILL))[1][0, 0] for _ in range(50)]
    t = DT * np.arange(1, 51)
    np.testing.assert_allclose(pressures, 3.8 * (1 - np.exp(-t / 0.25)), rtol=1e-12)
    # the mean over an interval is the exact integral of the curve
    c = _cyl(dead_time_s=0.0)
    mean, end = c.step(np.full((1, 4), FILL))
    assert mean[0, 0] == pytest.approx(3.8 * (1 - 0.25 / DT * (1 - math.exp(-DT / 0.25))), rel=1e-12)


def test_the_dead_time_delays_every_command_also_inside_an_interval():
    c = _cyl(dead_time_s=0.025)                # 2.5 intervals
    c.reset(pressure_bar=2.0, mode=HOLD)
    ends = [c.step(np.full((1, 4), VENT))[1][0, 0] for _ in range(5)]
    assert ends[0] == ends[1] == 2.0                                 # the valve still holds
    assert ends[2] == pytest.approx(2.0 * math.exp(-0.005 / 0.15), rel=1e-12)   # vents from 25 ms on
    assert ends[4] == pytest.approx(2.0 * math.exp(-0.025 / 0.15), rel=1e-12)
    assert c.actuations[0, 0] == 1


def test_vent_and_hold_and_the_demand_is_a_ceiling_under_any_commands():
    c = _cyl(dead_time_s=0.0)
    c.reset(pressure_bar=3.0, mode=HOLD)
    assert c.step(np.full((1, 4), HOLD))[1][0, 0] == 3.0
    vented = [c.step(np.full((1, 4), VENT))[1][0, 0] for _ in range(10)]
    np.testing.assert_allclose(vented, 3.0 * np.exp(-DT * np.arange(1, 11) / 0.15), rtol=1e-12)
    rng = np.random.default_rng(4)
    c = BrakeCylinders(CylinderParams(), 8, DT)
    for _ in range(2000):
        mean, end = c.step(rng.integers(0, 3, size=(8, 4)))
        assert np.all(end <= 3.8) and np.all(mean <= 3.8) and np.all(end >= 0.0)
    with pytest.raises(ValueError, match="valve commands"):
        c.step(np.full((8, 4), 3))
    with pytest.raises(ValueError, match="valve commands"):
        c.step(np.full((8, 4), 1.0))


def test_the_air_is_the_volume_times_the_pressure_filled_and_vented():
    c = _cyl(dead_time_s=0.0, volume_l=2.0)
    for _ in range(300):
        c.step(np.full((1, 4), FILL))
    p = c.pressure[0, 0]
    assert c.air_in_l[0, 0] == pytest.approx(2.0 * p, rel=1e-12) and c.air_out_l[0, 0] == 0.0
    for _ in range(300):
        c.step(np.full((1, 4), VENT))
    assert c.air_out_l[0, 0] == pytest.approx(2.0 * (p - c.pressure[0, 0]), rel=1e-12)


def test_the_torque_map_is_linear_above_the_return_spring():
    cp = CylinderParams(return_bar=0.3, torque_per_bar_nm=7000.0)
    np.testing.assert_allclose(cp.torque_nm(np.array([0.0, 0.3, 1.3, 3.8])), [0.0, 0.0, 7000.0, 24500.0])
    with pytest.raises(ValueError, match="dead_time_s = -0.1 is outside the allowed range"):
        CylinderParams(dead_time_s=-0.1)
    with pytest.raises(ValueError, match="teeth = 2 is outside"):
        PhonicWheelParams(teeth=2)


@pytest.mark.parametrize("dead_time_s", [0.03, 0.025])
def test_the_devices_of_several_trains_step_in_one_call_as_each_alone_bit_for_bit(dead_time_s):
    """step_group / read_group (how a vector env steps its envs' hardware): sets of devices of 1 and 2 trains, each
    with its own generator, stepped together, read and end exactly as each set stepped on its own, over wheels at
    different speeds that then slow down (so each set draws its own number of timing jitters per interval)."""
    sizes = [1, 2, 1, 1]
    phonic, cyl = PhonicWheelParams(), CylinderParams(dead_time_s=dead_time_s)
    accel = AccelerometerParams()

    def build():
        devices = []
        for k, n in enumerate(sizes):
            rng = np.random.default_rng(100 + k)
            w = PhonicWheels(phonic, n, DT)
            a = Accelerometer(accel, n)
            c = BrakeCylinders(cyl, n, DT)
            w.reset(np.full((n, 4), 50.0 * (k + 1)), rng)
            a.reset(rng)
            devices.append((w, a, c))
        return devices

    alone, together = build(), build()
    rng = np.random.default_rng(0)
    total = sum(sizes)
    omega = np.tile(50.0 * np.repeat(np.arange(1, len(sizes) + 1), sizes)[:, None], (1, 4))
    for step in range(120):
        new = np.maximum(omega + rng.normal(0.0, 8.0, omega.shape) - (step > 80) * 40.0, 0.0)
        commands = rng.integers(VENT, FILL + 1, size=(total, 4))
        decel = rng.normal(1.0, 0.3, total)
        rows = np.cumsum([0] + sizes)
        expected = [[], [], [], []]
        for (w, a, c), lo, hi in zip(alone, rows[:-1], rows[1:]):
            expected[0].append(w.step(omega[lo:hi], new[lo:hi]))
            expected[1].append(a.read(decel[lo:hi]))
            mean, end = c.step(commands[lo:hi])
            expected[2].append(mean)
            expected[3].append(end)
        got = (PhonicWheels.step_group([d[0] for d in together], omega, new),
               Accelerometer.read_group([d[1] for d in together], decel),
               *BrakeCylinders.step_group([d[2] for d in together], commands.astype(np.int64)))
        for want, have in zip(expected, got):
            assert np.array_equal(np.concatenate(want), have)
        omega = new
    for (w, _, c), (w2, _, c2) in zip(alone, together):
        assert np.array_equal(w.angle, w2.angle) and np.array_equal(w.last, w2.last) and w.t == w2.t
        for key in ("pressure", "mode", "air_in_l", "air_out_l", "actuations"):
            assert np.array_equal(getattr(c, key), getattr(c2, key))
