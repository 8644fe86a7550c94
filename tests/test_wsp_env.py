"""HSBrakeWSP-v0 (brake_env/wsp_env.py): Gymnasium's checker, determinism, the vector env and the SB3 adapter, the
demand as a ceiling, no train speed or contact force in the observation, bad input, and the episode's WSP
figures (air, actuations, sliding energy, largest slip) recomputed from the step infos."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import brake_env  # noqa: F401  (registers the ids)
from brake_env.wsp import FILL, HOLD, VENT
from brake_env.wsp_env import HSBrakeWSPVectorEnv

# short stops for the tests: 25 m/s on the rigid track
QUICK = {"initial_speed_mps": 15.0, "track": "rigid", "irregularity": "smooth"}


def _random_valves(rng: np.random.Generator, n: int | None = None) -> np.ndarray:
    """Mostly fill, with holds and vents, so that wheels both slip and recover."""
    shape = (4,) if n is None else (n, 4)
    return rng.choice([VENT, HOLD, FILL], p=[0.25, 0.15, 0.6], size=shape)


def _episode(env: gym.Env, seed: int, action_seed: int, limit: int = 10_000) -> tuple[list, list, list]:
    rng = np.random.default_rng(action_seed)
    obs, info = env.reset(seed=seed)
    observations, rewards, infos = [obs], [], [info]
    for _ in range(limit):
        obs, reward, terminated, truncated, info = env.step(_random_valves(rng))
        observations.append(obs)
        rewards.append(reward)
        infos.append(info)
        if terminated or truncated:
            break
    return observations, rewards, infos


@pytest.mark.parametrize("env_id", ["HSBrakeWSP-v0", "HSBrakeWSPRandom-v0"])
def test_gymnasium_checker_passes_and_the_spaces_are_a_trains(env_id):
    env = gym.make(env_id, track="rigid")
    check_env(env.unwrapped, skip_render_check=True)
    assert env.action_space == gym.spaces.MultiDiscrete([3, 3, 3, 3])
    names = set(env.unwrapped.observation_structure)
    assert names == {"wheel_speed", "pressure", "valve", "deceleration"}       # no train speed, no contact force
    assert env.observation_space.shape == (13,)


def test_the_same_seed_gives_the_same_episode_bit_for_bit():
    env = gym.make("HSBrakeWSP-v0", **QUICK, rail="low")
    a = _episode(env, 5, 1)
    b = _episode(gym.make("HSBrakeWSP-v0", **QUICK, rail="low"), 5, 1)
    assert len(a[0]) == len(b[0]) > 50
    assert all(np.array_equal(x, y) for x, y in zip(a[0], b[0]))
    assert a[1] == b[1]
    c = _episode(env, 6, 1)                           # another seed: other sensor errors
    assert not np.array_equal(a[0][1], c[0][1])


def test_the_vector_env_is_the_single_env_bit_for_bit_across_autoresets():
    """Env i of reset(seed=s) is gymnasium.make reset with s + i, given the same valve commands, through an
    autoreset (next step) and the pre-warmed run-ins."""
    n, seed = 3, 11
    kwargs = dict(QUICK, initial_speed_mps=(4.0, 8.0), rail=("dry", "wet"))
    venv = gym.make_vec("HSBrakeWSP-v0", num_envs=n, vectorization_mode="vector_entry_point", **kwargs)
    assert isinstance(venv, HSBrakeWSPVectorEnv) and venv.prewarm
    singles = [gym.make("HSBrakeWSP-v0", **kwargs) for _ in range(n)]
    obs, _ = venv.reset(seed=seed)
    single_obs = [env.reset(seed=seed + i)[0] for i, env in enumerate(singles)]
    rng = np.random.default_rng(0)
    pending = np.zeros(n, dtype=bool)
    ends = 0
    for _ in range(2500):
        actions = _random_valves(rng, n)
        obs, rewards, terminated, truncated, infos = venv.step(actions)
        for i, env in enumerate(singles):
            if pending[i]:
                single_obs[i], _ = env.reset()
                assert rewards[i] == 0.0
            else:
                single_obs[i], r, term, trunc, _ = env.step(actions[i])
                assert r == rewards[i] and term == terminated[i] and trunc == truncated[i]
            assert np.array_equal(single_obs[i], obs[i])
        pending = terminated | truncated
        ends += int(pending.sum())
        if ends >= n + 1:
            break
    assert ends >= n + 1


def test_sb3_trains_on_it_through_the_batched_adapter():
    from stable_baselines3 import PPO

    from agents.rl.sb3_vec_env import make_batched_vec_env

    venv = make_batched_vec_env("HSBrakeWSP-v0", 2, seed=0, env_kwargs=QUICK)
    model = PPO("MlpPolicy", venv, n_steps=32, batch_size=32, n_epochs=1, seed=0, device="cpu")
    model.learn(128)
    action, _ = model.predict(venv.reset(), deterministic=True)
    assert action.shape == (2, 4) and set(np.unique(action)) <= {0, 1, 2}


def test_the_demand_is_a_ceiling_and_the_torque_follows_the_cylinder():
    env = gym.make("HSBrakeWSP-v0", **QUICK)
    u = env.unwrapped
    _, _, infos = _episode(env, 0, 2)
    p = np.array([i["pressure_bar"] for i in infos])
    torque = np.array([i["torque_nm"] for i in infos[1:]])
    assert p.max() <= u.config.wsp.demand_bar and p.max() > 0.5 * u.config.wsp.demand_bar
    assert torque.max() <= u._cyl_params.torque_nm(u.config.wsp.demand_bar) + 1e-9
    assert np.all(torque >= 0.0)
    # all fill: the cylinder follows its closed form exactly (empty at the application, dead time irrelevant)
    env.reset(seed=0)
    tau, d = u.config.wsp.fill_time_constant_s, u.config.wsp.demand_bar
    for k in range(1, 301):
        _, _, _, _, info = env.step(np.full(4, FILL))
        np.testing.assert_allclose(info["pressure_bar"], d * (1.0 - np.exp(-k * 0.01 / tau)), rtol=1e-12)
        assert np.all(info["pressure_bar"] <= d)
    assert np.all(info["pressure_bar"] > 0.99999 * d)


def test_bad_actions_and_bad_keywords_are_refused_with_the_name():
    env = gym.make("HSBrakeWSP-v0", **QUICK)
    env.reset(seed=0)
    for bad in ([2, 2, 2, 3], [2, 2, 1.5, 2], [np.nan, 2, 2, 2], [2, 2, -1, 2], [2, 2, 2]):
        with pytest.raises(ValueError, match="valve commands|shape"):
            env.step(np.array(bad))
    venv = gym.make_vec("HSBrakeWSP-v0", num_envs=2, vectorization_mode="vector_entry_point", **QUICK)
    venv.reset(seed=0)
    with pytest.raises(ValueError, match=r"actions\[1\] \(env 1\)"):
        venv.step(np.array([[2, 2, 2, 2], [2, 2, 9, 2]]))
    with pytest.raises(ValueError, match="teeth = 2"):
        gym.make("HSBrakeWSP-v0", teeth=2)
    with pytest.raises(ValueError, match="demand_bar"):
        gym.make("HSBrakeWSP-v0", demand_bar=-1.0)
    with pytest.raises(ValueError, match="actuator_time_constant_s = 0.1"):
        gym.make("HSBrakeWSP-v0", actuator_time_constant_s=0.1)
    with pytest.raises(ValueError, match="air_weight"):
        gym.make("HSBrakeWSP-v0", air_weight=float("nan"))


def test_the_episode_figures_are_recomputed_from_the_step_infos():
    """Air = volume x the pressure's rises and falls; actuations = the valves' changes of mode; sliding energy =
    the trapezoid of adhesion force x slip velocity; the largest slip = the largest creep; the air term."""
    w_air = 0.01
    env = gym.make("HSBrakeWSP-v0", **QUICK, rail="low", air_weight=w_air)
    _, rewards, infos = _episode(env, 3, 4)
    summary = infos[-1]["braking"]
    u = env.unwrapped
    p = np.array([i["pressure_bar"] for i in infos])
    air = u.config.wsp.cylinder_volume_l * np.abs(np.diff(p, axis=0)).sum(axis=0)
    # within an interval the pressure moves one way (one valve mode per interval: the dead time is 3 intervals)
    np.testing.assert_allclose(summary["air_l"], air, rtol=1e-9)
    modes = np.array([i["valve"] for i in infos])
    np.testing.assert_array_equal(summary["valve_actuations"], (np.diff(modes, axis=0) != 0).sum(axis=0))
    assert sum(summary["valve_actuations"]) > 10
    v = np.array([i["speed_mps"] for i in infos])
    slip = np.maximum(v[:, None] - np.array([i["wheel_speed_rad_s"] for i in infos]) * u.wheel_radius_m, 0.0)
    power = np.abs(np.array([i["adhesion_force_n"] for i in infos])) * slip
    energy = 0.5 * 0.01 * (power[1:] + power[:-1]).sum(axis=0)
    np.testing.assert_allclose(summary["sliding_energy_j"], energy, rtol=1e-9)
    assert np.all(np.array(summary["sliding_energy_j"]) > 0)
    creep = np.array([i["creep"] for i in infos])
    hot = v > 3.0                                   # above the lock cut-off speed
    np.testing.assert_allclose(summary["max_slip"], np.maximum(creep[hot].max(axis=0), 0.0), rtol=0, atol=0)
    air_terms = np.array([i["reward_terms"]["air"] for i in infos[1:]])
    np.testing.assert_allclose(air_terms.sum(), -w_air * air.sum(), rtol=1e-9)
    for r, i in zip(rewards, infos[1:]):
        assert r == pytest.approx(sum(i["reward_terms"].values()), abs=1e-12)


def test_a_clean_stop_scores_minus_its_distance():
    """Below the adhesion (dry rail, 1.5 bar demand) the brake without WSP action stops clean and the return is
    minus the distance in km, as in HSBrake-v0."""
    env = gym.make("HSBrakeWSP-v0", **QUICK, rail="dry", demand_bar=1.5)
    env.reset(seed=0)
    total, info = 0.0, {}
    while True:
        _, r, term, trunc, info = env.step(np.full(4, FILL))
        total += r
        if term or trunc:
            break
    b = info["braking"]
    assert term and b["lock_time_s"] == [None] * 4
    assert total == pytest.approx(-b["braking_distance_m"] / 1000.0, rel=1e-9)
    assert b["max_slip"] and max(b["max_slip"]) < 0.05


def test_the_random_variant_draws_the_change_pairs_and_very_low_adhesion():
    env = gym.make("HSBrakeWSPRandom-v0", track="rigid")
    rails = set()
    for seed in range(60):
        _, info = env.reset(seed=seed)
        rails.add(info["scenario"]["rail"])
    assert {"dry", "low", "very_low", "dry->low", "low->dry", "dry->very_low"} <= rails


def test_observe_train_speed_is_a_diagnostic_option():
    env = gym.make("HSBrakeWSP-v0", **QUICK, observe_train_speed=True)
    obs, info = env.reset(seed=0)
    st = env.unwrapped.observation_structure
    assert obs[st["train_speed"]][0] == pytest.approx(info["speed_mps"] / 100.0, rel=1e-6)
    decoded = env.unwrapped.decode_observation(obs)
    assert decoded["train_speed_mps"] == pytest.approx(info["speed_mps"], rel=1e-6)
    np.testing.assert_allclose(decoded["wheel_speed_rad_s"], info["measured_wheel_speed_rad_s"], rtol=1e-6)


def test_a_ppo_valve_policy_acts_row_by_row_as_sb3s_deterministic_predict():
    """agents.rl.policy_net on a MultiDiscrete PPO policy: each valve's first largest logit, the same bits alone
    and in a batch, equal to SB3's deterministic predict."""
    import torch
    from stable_baselines3 import PPO

    from agents.rl.policy_net import rowwise_policy

    env = gym.make("HSBrakeWSP-v0", **QUICK)
    model = PPO("MlpPolicy", env, policy_kwargs={"net_arch": [16]}, seed=0, device="cpu")
    with torch.no_grad():                       # logits that the observation decides between
        model.policy.action_net.weight.mul_(100.0)
    act = rowwise_policy(model)
    rows = np.stack([env.observation_space.sample() for _ in range(64)]).astype(np.float32)
    batch = act(rows)
    assert batch.dtype == np.int64 and batch.shape == (64, 4)
    assert np.array_equal(batch, np.concatenate([act(rows[i:i + 1]) for i in range(64)]))
    assert np.array_equal(batch, model.predict(rows, deterministic=True)[0])
    assert len(np.unique(batch)) > 1
