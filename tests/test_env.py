"""HSBrake-v0: Gymnasium's and SB3's checkers, determinism, pickling, vector envs, reward, spaces."""

import pickle
import warnings

import gymnasium as gym
import numpy as np
import pytest

import brake_env
from brake_env.env import HSBrakeEnv


def run_episode(env, policy, max_steps=100_000, seed=0):
    obs, info = env.reset(seed=seed)
    observations, rewards, infos = [obs], [], [info]
    for _ in range(max_steps):
        obs, r, term, trunc, info = env.step(policy(obs))
        observations.append(obs)
        rewards.append(r)
        infos.append(info)
        if term or trunc:
            break
    return np.array(observations), np.array(rewards), infos, term, trunc


@pytest.mark.parametrize("env_id", ["HSBrakeFast-v0", "HSBrake-v0", "HSBrakeRandom-v0"])
def test_gymnasium_and_sb3_checkers_pass_without_warnings(env_id):
    from gymnasium.utils.env_checker import check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = gym.make(env_id, render_mode="rgb_array")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped)
        sb3_check_env(env.unwrapped, warn=True)
    assert [str(w.message) for w in caught] == []


def test_registered_ids_and_spec():
    for env_id in ("HSBrake-v0", "HSBrakeRandom-v0", "HSBrakeFast-v0"):
        assert gym.spec(env_id).max_episode_steps is None       # the env's own, scenario-fitted limit
    env = gym.make("HSBrake-v0")
    u = env.unwrapped
    assert u.track == "mem" and u._speed_range == (70.0, 70.0) and u._rail_spec == ("dry",)
    assert u.action_space == gym.spaces.Box(-1, 1, (4,), np.float32)
    assert set(u.observation_structure) == {"wheel_speed", "train_speed", "contact_force", "torque", "deceleration"}
    for section in ("## Description", "## Action Space", "## Observation Space", "## Rewards", "## Starting State",
                    "## Episode End", "## Arguments", "## Version History"):
        assert section in HSBrakeEnv.__doc__


def test_same_seed_same_episode_bit_for_bit():
    def episode():
        env = gym.make("HSBrakeRandom-v0", track="rigid", sensor_noise=1.0)
        env.action_space.seed(3)
        obs, rew, infos, *_ = run_episode(env, lambda o: env.action_space.sample(), max_steps=300, seed=11)
        return obs, rew, infos[0]["scenario"]

    a, b = episode(), episode()
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1]) and a[2] == b[2]
    env = gym.make("HSBrakeRandom-v0", track="rigid")
    seen = {env.reset(seed=s)[1]["scenario"]["initial_speed_mps"] for s in range(4)}
    assert len(seen) == 4


def test_env_pickles_and_continues_identically():
    env = gym.make("HSBrakeFast-v0")
    env.reset(seed=0)
    for _ in range(20):
        env.step(np.full(4, -0.2, dtype=np.float32))
    clone = pickle.loads(pickle.dumps(env))
    for _ in range(20):
        o1, r1, *_ = env.step(np.full(4, 0.1, dtype=np.float32))
        o2, r2, *_ = clone.step(np.full(4, 0.1, dtype=np.float32))
        assert np.array_equal(o1, o2) and r1 == r2


def test_async_vector_env_and_sb3_subproc_vec_env_run():
    envs = gym.make_vec("HSBrake-v0", num_envs=2, vectorization_mode="async")
    obs, _ = envs.reset(seed=0)
    assert obs.shape == (2, 14)
    for _ in range(5):
        obs, rew, term, trunc, info = envs.step(np.zeros((2, 4), dtype=np.float32))
    assert np.all(np.isfinite(rew)) and obs.dtype == np.float32
    envs.close()
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import SubprocVecEnv

    # workers started by forkserver import nothing: "module:id" makes gym.make import brake_env there
    venv = make_vec_env("brake_env:HSBrakeFast-v0", n_envs=2, vec_env_cls=SubprocVecEnv, seed=0)
    venv.reset()
    for _ in range(5):
        obs, rew, done, info = venv.step(np.zeros((2, 4), dtype=np.float32))
    assert obs.shape == (2, 14)
    venv.close()


def test_reward_is_the_sum_of_its_terms_and_observations_stay_in_the_space():
    env = gym.make("HSBrakeFast-v0", torque_rate_weight=0.5)
    rng = np.random.default_rng(0)
    obs, rewards, infos, term, _ = run_episode(env, lambda o: rng.uniform(-1.2, 1.2, 4), seed=1)
    assert term
    space = env.observation_space
    assert all(space.contains(o) for o in obs)
    for r, info in zip(rewards, infos[1:]):
        assert r == sum(info["reward_terms"].values())
    assert set(infos[1]["reward_terms"]) == {"distance", "lock", "creep", "torque_rate", "time", "shaping", "lock_termination"}
    assert "braking" in infos[-1] and infos[-1]["braking"]["stopped"]
    # the distance term sums to minus the braking distance / 1000 m
    total = sum(i["reward_terms"]["distance"] for i in infos[1:])
    assert total == pytest.approx(-infos[-1]["braking"]["braking_distance_m"] / 1000.0, rel=1e-3)


def test_constant_optimal_torque_reproduces_simulate_braking():
    env = gym.make("HSBrake-v0", actuator_time_constant_s=0.0)
    u = env.unwrapped
    torque = 10e3
    action = u.torque_to_action(torque)
    obs, rew, infos, term, _ = run_episode(env, lambda o: action)
    assert term
    applied = u.action_to_torque(action)[0]
    ref = brake_env.simulate_braking(applied)
    got = infos[-1]["braking"]
    assert got["braking_distance_m"] == pytest.approx(ref.braking_distance_m, rel=1e-9)
    assert got["braking_time_s"] == pytest.approx(ref.braking_time_s, rel=1e-9)
    assert got["lock_time_s"] == ref.lock_time_s == [None] * 4
    assert got["daf"] == pytest.approx(ref.daf, rel=1e-9)
    assert sum(rew) == pytest.approx(-ref.braking_distance_m / 1000.0, rel=1e-6)


def test_nan_and_infinite_actions_are_refused_and_out_of_range_is_clipped():
    env = gym.make("HSBrakeFast-v0")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="NaN"):
        env.step(np.array([0, np.nan, 0, 0], dtype=np.float32))
    with pytest.raises(ValueError, match="infinite"):
        env.step(np.array([0, 0, np.inf, 0], dtype=np.float32))
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(3, dtype=np.float32))
    u = env.unwrapped
    assert u.action_to_torque(np.array([5.0, -5.0, 1.0, -1.0])).tolist() == [25e3, 0.0, 25e3, 0.0]
    obs, *_ = env.step(np.array([5.0, -5.0, 1.0, -1.0], dtype=np.float32))
    assert env.observation_space.contains(obs)


def test_reward_ranks_clean_shorter_stops_higher_and_sliding_lower():
    returns = {}
    for torque in (6e3, 9e3, 10e3, 13e3):
        env = gym.make("HSBrakeFast-v0")
        action = env.unwrapped.torque_to_action(torque)
        _, rew, infos, *_ = run_episode(env, lambda o: action)
        returns[torque] = (sum(rew), infos[-1]["braking"])
    clean = [t for t in returns if max(returns[t][1]["locked_duration_s"]) == 0]
    assert clean == [6e3, 9e3, 10e3]
    dist = {t: returns[t][1]["braking_distance_m"] for t in returns}
    for a in clean:
        for b in clean:
            if dist[a] < dist[b]:
                assert returns[a][0] > returns[b][0]
    assert returns[13e3][0] < returns[10e3][0]
    assert returns[10e3][0] == pytest.approx(-dist[10e3] / 1000.0, rel=1e-9)


def test_scenarios_through_make_and_reset_options():
    env = gym.make("HSBrakeFast-v0", rail="change", wet_start_m=(100.0, 200.0))
    for seed in range(3):
        _, info = env.reset(seed=seed)
        sc = info["scenario"]
        assert sc["rail"] == "change" and 100.0 <= sc["wet_start_m"] <= 200.0
        assert env.unwrapped.simulator.scenario.rail.stretches[1][0] == sc["wet_start_m"]
    _, info = env.reset(seed=0, options={"initial_speed_mps": 55.0, "rail": "wet", "irregularity": "random"})
    sim = env.unwrapped.simulator
    assert sim.scenario.initial_speed_mps == 55.0 and sim.scenario.rail.label == "wet"
    assert sim.scenario.irregularity.kind == "random-low"
    with pytest.raises(ValueError, match="unknown"):
        env.reset(options={"speed": 3})
    with pytest.raises(ValueError, match="rail"):
        gym.make("HSBrakeFast-v0", rail="icy")
    with pytest.raises(ValueError, match="initial_speed_mps"):
        gym.make("HSBrakeFast-v0", initial_speed_mps=(90.0, 50.0))
    env = gym.make("HSBrakeFast-v0", control_interval_s=0.02, actuator_time_constant_s=0.0,
                   simulator_options={"winkler_stiffness": 2e7})
    assert env.unwrapped.simulator.scenario.track.winkler_stiffness == 2e7
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.zeros(4, dtype=np.float32))
    assert info["time_s"] == pytest.approx(0.02)


def test_hidden_train_speed_and_sensor_noise():
    env = gym.make("HSBrakeFast-v0", observe_train_speed=False, sensor_noise=1.0)
    st = env.unwrapped.observation_structure
    assert "train_speed" not in st and env.observation_space.shape == (13,)
    obs, _ = env.reset(seed=0)
    clean = gym.make("HSBrakeFast-v0", observe_train_speed=False)
    obs_clean, _ = clean.reset(seed=0)
    assert not np.array_equal(obs, obs_clean)
    assert np.max(np.abs(obs - obs_clean)) < 0.1
    # noise is a measurement: the dynamics do not change
    for _ in range(50):
        _, _, _, _, i1 = env.step(np.zeros(4, dtype=np.float32))
        _, _, _, _, i2 = clean.step(np.zeros(4, dtype=np.float32))
    assert i1["speed_mps"] == i2["speed_mps"]


def test_actuator_lag_shapes_the_applied_torque():
    env = gym.make("HSBrakeFast-v0")          # default lag 0.1 s
    env.reset(seed=0)
    for _ in range(10):
        _, _, _, _, info = env.step(np.ones(4, dtype=np.float32))
    assert info["torque_nm"] == pytest.approx(np.full(4, 25e3 * (1 - np.exp(-1.0))), rel=1e-6)
    assert info["commanded_torque_nm"].tolist() == [25e3] * 4


def test_time_limit_truncates():
    env = gym.make("HSBrakeFast-v0", max_episode_steps=5)
    env.reset(seed=0)
    for k in range(5):
        _, _, term, trunc, _ = env.step(np.zeros(4, dtype=np.float32))
    assert trunc and not term


def test_rgb_array_frames_and_video_recording(tmp_path):
    env = gym.make("HSBrakeFast-v0", render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    for _ in range(30):
        env.step(np.ones(4, dtype=np.float32))
    later = env.render()
    assert later.shape == frame.shape and not np.array_equal(frame, later)
    from gymnasium.wrappers import RecordVideo

    folder = tmp_path / "videos"
    env = RecordVideo(gym.make("HSBrakeFast-v0", render_mode="rgb_array", max_episode_steps=40),
                      str(folder), episode_trigger=lambda k: True, disable_logger=True)
    env.reset(seed=0)
    done = False
    while not done:
        _, _, term, trunc, _ = env.step(np.zeros(4, dtype=np.float32))
        done = term or trunc
    env.close()
    videos = list(folder.glob("*.mp4"))
    assert videos and videos[0].stat().st_size > 1000
    assert HSBrakeEnv.metadata["render_fps"] > 0


def test_the_time_limit_fits_the_scenario_and_truncation_ends_the_episode():
    limits = {}
    for v0, rail in ((70.0, "dry"), (70.0, "wet"), (150.0, "dry"), (150.0, "wet")):
        env = gym.make("HSBrake-v0", initial_speed_mps=v0, rail=rail, track="rigid")
        env.reset(seed=0)
        limits[(v0, rail)] = env.unwrapped._limit_steps * env.unwrapped.control_interval_s
    assert limits[(70.0, "dry")] == pytest.approx(60.0)                 # HSBrake-v0 as before
    from brake_env.limits import adhesion_limit

    for (v0, rail), limit in limits.items():                            # room over the best possible stop
        best = adhesion_limit(brake_env.build_scenario(v0, rail, irregularity="smooth")).braking_time_s
        assert limit > 1.5 * best, (v0, rail)
    env = gym.make("HSBrakeFast-v0", max_episode_s=0.05)
    env.reset(seed=0)
    for k in range(5):
        *_, term, trunc, _ = env.step(env.action_space.sample())
        if trunc:
            break
    assert trunc and not term and k == 4
    with pytest.raises(RuntimeError, match="reset"):
        env.step(env.action_space.sample())
    with pytest.raises(ValueError, match="max_episode_s"):
        gym.make("HSBrakeFast-v0", max_episode_s=-1.0)


@pytest.mark.parametrize("kwargs, match", [
    ({"rail": 3}, "rail = 3"), ({"rail": None}, "rail = None"), ({"irregularity": 7}, "irregularity = 7"),
    ({"wet_start_m": 5}, "wet_start_m = 5"), ({"observe_train_speed": "no"}, "observe_train_speed"),
    ({"simulator_options": {"control_interval_s": 0.05}}, "simulator_options has"),
    ({"control_interval_s": 0.0003}, "not a whole number of time steps"),
    ({"simulator_options": {"time_step_s": 5e-3}}, "time_step_s"),
    ({"slide_start_probability": 1.5}, "slide_start_probability = 1.5"),
    ({"slide_start_creep": (0.5, 0.1)}, "slide_start_creep"), ({"slide_start_creep": 3}, "slide_start_creep"),
])
def test_bad_env_arguments_are_clear_errors_naming_the_argument(kwargs, match):
    with pytest.raises(ValueError, match=match):
        gym.make("HSBrakeFast-v0", **kwargs)


def test_actions_complex_huge_and_nan():
    env = gym.make("HSBrakeFast-v0")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="dtype complex"):
        env.step(np.array([1j, 0, 0, 0]))
    with pytest.raises(ValueError, match="NaN or infinite"):
        env.step(np.array([np.nan, 0, 0, 0]))
    env.step(np.array([1e308, 1e308, 0.0, 0.0]))          # finite: clipped to the range, as documented
    assert env.unwrapped.simulator.commanded_torque_nm.tolist() == [25e3, 25e3, 12.5e3, 12.5e3]


def test_simulator_refuses_time_steps_that_give_no_physical_answer():
    with pytest.raises(ValueError, match="time_step_s"):
        brake_env.simulate_braking(11e3, time_step_s=5e-3)
    with pytest.raises(ValueError, match="control_interval_s"):
        brake_env.simulate_braking(11e3, control_interval_s=3e-4)


def test_slide_start_begins_episodes_with_sliding_wheels_reproducibly_and_is_off_by_default():
    """Exploring starts: with probability 1 every wheel starts at a creep in the range, the same for the same
    seed in the single env and the batched one; with the default 0 the episode is the standard one bit for bit."""
    from brake_env.vector_env import HSBrakeVectorEnv

    env = gym.make("HSBrakeFast-v0", slide_start_probability=1.0, slide_start_creep=(0.1, 0.3))
    obs, _ = env.reset(seed=4)
    u = env.unwrapped
    q = u.decode_observation(obs)
    creep = 1.0 - q["wheel_speed_rad_s"] * u.wheel_radius_m / q["train_speed_mps"]
    assert np.all((creep > 0.1 - 1e-6) & (creep < 0.3 + 1e-6))
    assert np.array_equal(env.reset(seed=4)[0], obs)
    venv = HSBrakeVectorEnv(num_envs=2, track="rigid", irregularity="smooth", slide_start_probability=1.0,
                            slide_start_creep=(0.1, 0.3))          # HSBrakeFast-v0, batched
    vobs, _ = venv.reset(seed=4)
    assert np.array_equal(vobs[0], obs)
    action = np.full(4, -1.0, dtype=np.float32)             # brakes off: the sliding wheels spin back up
    single = [env.step(action)[0] for _ in range(20)][-1]
    batched = [venv.step(np.stack([action, action]))[0] for _ in range(20)][-1]
    assert np.array_equal(batched[0], single)
    q = u.decode_observation(single)
    assert np.all(1.0 - q["wheel_speed_rad_s"] * u.wheel_radius_m / q["train_speed_mps"] < creep)
    plain, off = gym.make("HSBrakeFast-v0"), gym.make("HSBrakeFast-v0", slide_start_probability=0.0)
    a, b = plain.reset(seed=4)[0], off.reset(seed=4)[0]
    assert np.array_equal(a, b)
    for _ in range(10):
        assert np.array_equal(plain.step(action)[0], off.step(action)[0])


def test_env_config_groups_validate_round_trip_and_rebuild_the_episode():
    """The flat keywords land in four validated groups; to_kwargs rebuilds the config; a config plus keywords
    changes only those; episode_config() rebuilds the current episode bit for bit; every field is documented in
    the env's docstring."""
    import dataclasses

    from brake_env.env import HSBrakeEnv
    from brake_env.env_config import (ActuatorConfig, EnvConfig, ObservationConfig, RewardConfig, ScenarioConfig)

    env = gym.make("HSBrakeFast-v0", rail=["dry", "wet"], initial_speed_mps=[20.0, 40.0], sensor_noise=0.0,
                   time_weight=0.5, control_interval_s=0.02, simulator_options={"winkler_stiffness": 2e7})
    cfg = env.unwrapped.config
    assert cfg.scenario.rail == ("dry", "wet") and cfg.scenario.speed_range_mps == (20.0, 40.0)
    assert cfg.reward.time_weight == 0.5 and cfg.actuator.control_interval_s == 0.02
    assert dict(cfg.simulator_options) == {"winkler_stiffness": 2e7}
    assert EnvConfig.from_kwargs(**cfg.to_kwargs()) == cfg
    again = HSBrakeEnv(cfg, lock_weight=2.0)
    assert again.config.reward.lock_weight == 2.0 and again.config.scenario == cfg.scenario
    for bad, field in (({"wet_start_m": (5.0, 1.0)}, "wet_start_m"), ({"max_torque_nm": 0.5}, "max_torque_nm"),
                       ({"sensor_noise": -1.0}, "sensor_noise"), ({"shaping_potential": "x"}, "shaping_potential"),
                       ({"terminate_on_lock": 1}, "terminate_on_lock"), ({"track": "fem"}, "track"),
                       ({"simulator_options": {"creep_allowance": 0.2}}, "simulator_options")):
        with pytest.raises(ValueError, match=field):
            EnvConfig.from_kwargs(**bad)
    with pytest.raises(TypeError, match="unexpected keyword arguments \\['bogus'\\]"):
        EnvConfig.from_kwargs(bogus=1)
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.reward.lock_weight = 3.0
    # the episode's own config rebuilds it: the same first steps from the same seed
    env.reset(seed=3)
    episode = env.unwrapped.episode_config()
    rebuilt = HSBrakeEnv(episode)
    assert rebuilt.config.scenario.initial_speed_mps == env.unwrapped.simulator.scenario.initial_speed_mps
    o1, _ = rebuilt.reset(seed=3)
    o2 = env.unwrapped._observation()
    assert np.array_equal(o1, o2)
    a = np.array([-0.4, -0.3, -0.2, -0.1], dtype=np.float32)
    for _ in range(20):
        r1 = rebuilt.step(a)
        r2 = env.step(a)
        assert np.array_equal(r1[0], r2[0]) and r1[1] == r2[1]
    doc = HSBrakeEnv.__doc__
    for group in (ScenarioConfig, ObservationConfig, RewardConfig, ActuatorConfig):
        for f in dataclasses.fields(group):
            assert f"``{f.name}``" in doc, f.name
