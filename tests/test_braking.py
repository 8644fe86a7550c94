"""Braking runs: closed forms on the rigid track, the brake's stick/slip, robustness, the API."""

import json
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import brake_env
from brake_env import DRY, WET, RailCondition, SimulationDivergedError, Simulator, simulate_braking
from brake_env.kernels import friction_coefficient
from brake_env.layout import P_FC_LIMIT

FAST = dict(track="rigid", irregularity="smooth")


def rolling_stop_time(tb, v0=70.0, tr=brake_env.TrainParams()):
    """All wheels rolling: M_eff a = -(4 Tb / Rw + Fr), integrated to v = 0."""
    m = tr.total_mass

    def rhs(t, y):
        return [-(4 * tb / tr.Rw + m * (tr.c0 + tr.cv * y[0] + tr.ca * y[0] ** 2)) / tr.effective_mass]

    stop = lambda t, y: y[0]
    stop.terminal = True
    sol = solve_ivp(rhs, (0, 2000), [v0], events=stop, rtol=1e-11, atol=1e-12, dense_output=True)
    return sol.t_events[0][0], sol


@pytest.mark.parametrize("tb", [2e3, 8e3])
def test_rigid_track_all_rolling_against_the_formula(tb):
    r = simulate_braking(tb, **FAST)
    t_ref, sol = rolling_stop_time(tb)
    assert r.braking_time_s == pytest.approx(t_ref, rel=1e-3)
    # distance: integral of v
    dist = solve_ivp(lambda t, y: [sol.sol(t)[0]], (0, t_ref), [0.0], rtol=1e-10).y[0, -1]
    assert r.braking_distance_m == pytest.approx(dist, rel=1e-3)
    assert r.lock_time_s == [None] * 4 and max(r.locked_duration_s) == 0.0
    assert np.all(r.creep[1:] > 0) and np.max(np.abs(r.creep[r.speed_mps > 1])) < 0.01


def test_rigid_track_all_locked_against_the_formula():
    sim = Simulator(brake_env.build_scenario(70.0, "dry", **FAST))
    sim.advance(25e3, 3.0)
    assert sim.locked.all()
    v, q = sim.speed_mps, sim.contact_force_n
    mu = friction_coefficient(DRY.mu0, DRY.A, DRY.B, v)
    tr = sim.scenario.train
    fr = tr.total_mass * (tr.c0 + tr.cv * v + tr.ca * v * v)
    assert sim.acceleration_mps2 == pytest.approx(-(mu * q.sum() + fr) / tr.total_mass, rel=2e-3)


def test_locked_wheel_never_turns_backwards_and_stays_locked_while_the_brake_holds():
    r = simulate_braking(25e3, **FAST, output_interval_s=0.002)
    assert np.all(r.wheel_speed_rad_s >= 0.0)
    assert r.locked_wheels == [1, 2, 3, 4]
    # lock order of the paper: 4, 2, 3, 1
    assert np.argsort(r.lock_time_s).tolist() == [3, 1, 2, 0]
    first = np.argmax(r.locked.all(axis=1))
    v = r.speed_mps
    held = (v > 3.0) & (np.arange(v.size) >= first)
    assert r.locked[held].all()
    # holding condition |f Rw| <= Tb on every locked sample
    lk = r.locked
    assert np.all(np.abs(r.adhesion_force_n[lk]) * 0.46 <= r.torque_nm[lk] + 1e-6)


def test_a_released_wheel_turns_again():
    sim = Simulator(brake_env.build_scenario(70.0, "dry", **FAST))
    sim.advance(25e3, 2.0)
    assert sim.locked.all()
    sim.advance([25e3, 0.0, 25e3, 25e3], 0.5)
    assert not sim.locked[1] and sim.locked[[0, 2, 3]].all()
    # adhesion spins it up at about f Rw / Jw = 80 rad/s^2, back to rolling within ~2 s
    assert 20.0 < sim.wheel_speed_rad_s[1] < 60.0
    sim.advance([25e3, 0.0, 25e3, 25e3], 2.5)
    assert abs(sim.creep[1]) < 0.02


def test_torques_are_validated():
    with pytest.raises(ValueError, match="NaN"):
        simulate_braking(float("nan"), **FAST)
    with pytest.raises(ValueError, match="negative"):
        simulate_braking([1e3, 1e3, -5.0, 1e3], **FAST)
    with pytest.raises(ValueError, match="shape"):
        simulate_braking([1e3, 1e3], **FAST)
    sim = Simulator(brake_env.build_scenario(70.0, **FAST))
    with pytest.raises(ValueError, match="infinite"):
        sim.advance([1e3, np.inf, 0, 0], 0.01)
    with pytest.raises(ValueError, match="duration_s"):
        sim.advance(1e3, -1.0)
    assert sim.time_s == 0.0


def test_divergence_is_reported_with_time_and_state():
    sim = Simulator(brake_env.build_scenario(70.0, **FAST))
    sim.advance(5e3, 0.1)
    sim.par[P_FC_LIMIT] = 1.0      # any contact force now counts as out of range
    with pytest.raises(SimulationDivergedError, match=r"at t = 0\.10020 s: speed .* contact forces"):
        sim.advance(5e3, 0.1)


def test_same_inputs_give_bit_identical_results():
    a = simulate_braking(12e3, track="rigid")
    b = simulate_braking(12e3, track="rigid")
    for name in ("t_s", "speed_mps", "wheel_speed_rad_s", "contact_force_n", "creep"):
        assert np.array_equal(getattr(a, name), getattr(b, name))
    sim = Simulator(brake_env.build_scenario(70.0, track="rigid"))
    sim.advance(12e3, 1.0)
    first = sim.wheel_speed_rad_s
    sim.reset()
    sim.advance(12e3, 1.0)
    assert np.array_equal(first, sim.wheel_speed_rad_s)


def test_controller_interface_and_result_export():
    calls = []

    def controller(t, sim):
        calls.append(t)
        return [9e3, 9e3, 8e3, 8e3] if sim.speed_mps > 30 else 6e3

    r = simulate_braking(controller, **FAST, control_interval_s=0.02, output_interval_s=0.1)
    assert r.stopped and len(calls) > 100
    assert np.allclose(np.diff(calls[:50]), 0.02)
    assert r.torque_nm[5].tolist() == [9e3, 9e3, 8e3, 8e3]
    assert r.torque_nm[-2].tolist() == [6e3] * 4
    d = json.loads(r.to_json())
    assert d["braking_time_s"] == r.braking_time_s and len(d["speed_mps"]) == r.t_s.size
    assert np.asarray(d["contact_force_n"]).shape == (r.t_s.size, 4)
    with pytest.raises(ValueError, match="multiple"):
        simulate_braking(controller, **FAST, control_interval_s=0.03, output_interval_s=0.1)


def test_rail_condition_changing_along_the_track():
    """Dry rail, then wet from 300 m: a torque safe on dry rail locks wheels on the wet stretch."""
    rail = RailCondition.change(DRY, WET, 300.0)
    sim = Simulator(brake_env.build_scenario(70.0, rail, **FAST))
    while sim.travel_m < 280.0:
        sim.advance(9e3, 0.05)
    assert not sim.locked.any()
    r = simulate_braking(9e3, rail=rail, **FAST)
    assert r.locked_wheels == [1, 2, 3, 4]
    i_lock = np.argmax(r.locked.any(axis=1))
    assert r.travel_m[i_lock] + 10.0 > 300.0     # wheel 1 (10 m ahead of the car's centre) hits wet first
    dry = simulate_braking(9e3, **FAST)
    assert dry.locked_wheels == [] and dry.braking_distance_m < r.braking_distance_m


@pytest.mark.parametrize("v0", [5.0, 90.0])
def test_stable_from_high_speed_to_standstill(v0):
    for tb in (6e3, 20e3):
        r = simulate_braking(tb, initial_speed_mps=v0, track="rigid")
        assert r.stopped and np.all(np.isfinite(r.speed_mps)) and np.all(np.isfinite(r.creep))
        assert r.speed_mps[-1] == 0.0 or r.speed_mps[-1] < 0.05


def test_run_ends_when_stopped_and_time_limit_reported():
    r = simulate_braking(10e3, **FAST)
    assert r.stopped and r.speed_mps[-1] <= 0.011
    assert r.t_s[-1] <= r.braking_time_s <= r.t_s[-1] + 0.01
    slow = simulate_braking(0.0, **FAST, max_duration_s=5.0)
    assert not slow.stopped and slow.braking_time_s is None and slow.t_s[-1] == pytest.approx(5.0)


def test_mem_braking_short_run_and_daf():
    r = simulate_braking(11e3, max_duration_s=2.0)
    assert not r.stopped
    assert all(1.2 < d < 2.5 for d in r.daf)
    assert np.all(r.contact_force_n > 0)


@pytest.mark.slow
@pytest.mark.parametrize("tb", [10e3, 11e3, 13e3])
def test_halving_the_time_step_and_refining_the_mesh_moves_the_braking_time_below_half_a_percent(tb):
    base = simulate_braking(tb)
    fine_dt = simulate_braking(tb, time_step_s=1e-4)
    fine_mesh = simulate_braking(tb, fine_element_m=0.125, coarse_element_m=0.5)
    for other in (fine_dt, fine_mesh):
        assert other.braking_time_s == pytest.approx(base.braking_time_s, rel=5e-3)
        assert other.locked_wheels == base.locked_wheels
        for a, b in zip(base.lock_time_s, other.lock_time_s):
            assert (a is None and b is None) or abs(a - b) < 0.05
        assert max(other.daf) == pytest.approx(max(base.daf), rel=0.02)


def test_halving_the_time_step_on_the_rigid_track():
    base = simulate_braking(11e3, track="rigid")
    fine = simulate_braking(11e3, track="rigid", time_step_s=1e-4)
    assert fine.braking_time_s == pytest.approx(base.braking_time_s, rel=5e-3)
    assert fine.locked_wheels == base.locked_wheels


def test_actuator_first_order_lag_and_rate_limit():
    sim = Simulator(brake_env.build_scenario(70.0, **FAST, actuator_time_constant_s=0.1))
    sim.advance(10e3, 0.1)
    assert sim.torque_nm == pytest.approx(np.full(4, 10e3 * (1 - math.exp(-1.0))), rel=1e-9)
    assert sim.commanded_torque_nm.tolist() == [10e3] * 4
    sim.advance(0.0, 0.2)
    assert sim.torque_nm == pytest.approx(np.full(4, 10e3 * (1 - math.exp(-1.0)) * math.exp(-2.0)), rel=1e-9)
    ramp = Simulator(brake_env.build_scenario(70.0, **FAST, actuator_rate_limit_nm_per_s=20e3))
    ramp.advance(10e3, 0.25)
    assert ramp.torque_nm == pytest.approx(np.full(4, 5e3), rel=1e-9)
    ramp.advance(10e3, 0.5)
    assert ramp.torque_nm.tolist() == [10e3] * 4
    with pytest.raises(ValueError, match="actuator_time_constant_s"):
        brake_env.build_scenario(actuator_time_constant_s=-0.1)


def test_creep_excess_integral_counts_sliding_beyond_the_allowance():
    rolling = simulate_braking(8e3, **FAST)
    assert max(rolling.creep_excess_s) == 0.0
    locked = simulate_braking(25e3, **FAST)
    # a locked wheel has creep 1: the excess grows at (1 - 0.1) per second locked
    for ex, dur in zip(locked.creep_excess_s, locked.locked_duration_s):
        assert ex == pytest.approx(0.9 * dur, rel=0.05)


def test_reset_with_a_new_scenario_reuses_the_model_and_matches_a_fresh_simulator():
    sim = Simulator(brake_env.build_scenario(70.0, "dry", "mem"))
    sim.advance(12e3, 0.5)
    track_matrices = sim.track_matrices
    wet = brake_env.build_scenario(60.0, "wet", "mem", irregularity_wavelength_m=4.0)
    sim.reset(wet)
    assert sim.track_matrices is track_matrices      # same train, track and numerics: not rebuilt
    sim.advance(12e3, 0.5)
    fresh = Simulator(wet)
    fresh.advance(12e3, 0.5)
    assert np.array_equal(sim.wheel_speed_rad_s, fresh.wheel_speed_rad_s)
    assert np.array_equal(sim.contact_force_n, fresh.contact_force_n)
    assert sim.summary()["travel_m"] == fresh.summary()["travel_m"]
    rigid = brake_env.build_scenario(60.0, "wet", "rigid")       # another model: new arrays under the kernel
    sim.reset(rigid)
    sim.advance(12e3, 0.5)
    fresh = Simulator(rigid)
    fresh.advance(12e3, 0.5)
    assert np.array_equal(sim.wheel_speed_rad_s, fresh.wheel_speed_rad_s)
    assert sim.summary()["travel_m"] == fresh.summary()["travel_m"]


def test_a_wet_wheel_that_slides_most_of_the_stop_counts_as_sliding():
    # 70 m/s wet, 6.7 kN m: wheels 2 and 4 lock for about 35 s of a 44 s stop, and re-adhere at
    # 3.1-3.7 m/s, above the cut-off: they slide (docs/physics.md section 4)
    r = brake_env.simulate_braking(6.7e3, rail="wet", track="rigid", irregularity="smooth")
    assert r.lock_time_s[1] is not None and r.lock_time_s[3] is not None
    assert r.locked_duration_s[1] > 20.0 and r.locked_duration_s[3] > 20.0
    assert r.lock_time_s[0] is None and r.lock_time_s[2] is None


@pytest.mark.parametrize("track", ["mem", "rigid"])
@pytest.mark.parametrize("v0", [50.0, 90.0])
def test_static_equilibrium_carries_the_static_load_in_hertz_contact(track, v0):
    """At t = 0 on a smooth rail every wheel carries its static load Q0 through Hertz contact with the
    statically deflected rail (the Newton solve starts in contact: out of it the train alone is singular)."""
    from brake_env.layout import W_FC, W_UW, W_YR

    sim = Simulator(brake_env.build_scenario(v0, "dry", track=track, irregularity="smooth"))
    q0 = sim.scenario.train.static_wheel_load
    fc, uw, yr = sim.wh[W_FC], sim.wh[W_UW], sim.wh[W_YR]
    np.testing.assert_allclose(fc, q0, rtol=1e-8)
    np.testing.assert_allclose(sim.kh * np.maximum(yr - uw, 0.0) ** 1.5, fc, rtol=1e-8)
    if track == "mem":
        assert np.all(yr < -1e-4)          # the rail deflects under the load (about 0.8 mm here)
