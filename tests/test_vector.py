"""The batched simulation and the native vector env: equivalence with single envs bit for bit,
autoreset semantics, seeding, spaces, infos, mixed scenarios, bad actions, SB3 on the adapter."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import data_equivalence
from gymnasium.vector import AutoresetMode, SyncVectorEnv

import brake_env
from brake_env import RailCondition, Simulator, build_scenario
from brake_env.batch_simulator import BatchSimulator
from brake_env.vector_env import HSBrakeVectorEnv, stack_infos

FAST = {"initial_speed_mps": (8.0, 20.0), "max_episode_steps": 300, "rail": ("dry", "wet", "change"), "irregularity": ("random", "sinusoid"),
        "sensor_noise": 1.0}


def _same(x, y) -> bool:
    """Exactly equal, nested, with NaN equal to NaN (a None of an env without the key in a float info)."""
    if isinstance(x, dict):
        return isinstance(y, dict) and set(x) == set(y) and all(_same(x[k], y[k]) for k in x)
    if isinstance(x, tuple):
        return isinstance(y, tuple) and len(x) == len(y) and all(_same(a, b) for a, b in zip(x, y))
    if isinstance(x, np.ndarray) and x.dtype == object:
        return isinstance(y, np.ndarray) and x.shape == y.shape and all(_same(a, b) for a, b in zip(x, y))
    if isinstance(x, list):
        return isinstance(y, list) and len(x) == len(y) and all(_same(a, b) for a, b in zip(x, y))
    if isinstance(x, float) and isinstance(y, float) and x != x:
        return y != y
    if isinstance(x, np.ndarray) and x.dtype.kind == "f":
        return isinstance(y, np.ndarray) and x.dtype == y.dtype and np.array_equal(x, y, equal_nan=True)
    return data_equivalence(x, y, exact=True)


def _actions(rng, n):
    # strong, varied braking so that episodes end (and some wheels lock) within the test
    return rng.uniform(-0.6, 1.0, size=(n, 4)).astype(np.float32)


def _compare_with_sync(env_id, n, steps, mode, seed=7, **kwargs):
    """Step HSBrakeVectorEnv and Gymnasium's SyncVectorEnv of gym.make envs with the same actions;
    everything they return must be identical, bit for bit."""
    native = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", autoreset_mode=mode, **kwargs)
    assert isinstance(native.unwrapped, HSBrakeVectorEnv)
    sync = gym.make_vec(env_id, num_envs=n, vectorization_mode="sync", vector_kwargs={"autoreset_mode": mode},
                        **kwargs)
    assert native.observation_space == sync.observation_space and native.action_space == sync.action_space
    assert native.single_observation_space == sync.single_observation_space
    out_n, out_s = native.reset(seed=seed), sync.reset(seed=seed)
    assert _same(out_n, out_s)
    rng = np.random.default_rng(seed)
    ends = 0
    for t in range(steps):
        a = _actions(rng, n)
        out_n, out_s = native.step(a), sync.step(a)
        assert data_equivalence(out_n[:4], out_s[:4], exact=True), f"step {t}"
        info_n, info_s = out_n[4], out_s[4]
        assert set(info_n) == set(info_s), f"step {t}"
        assert _same(info_n, info_s), f"step {t}"
        ends += int(np.sum(out_s[2] | out_s[3]))
    native.close()
    sync.close()
    return ends


@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
def test_native_vector_env_equals_sync_vector_env_of_single_envs_across_autoresets(mode):
    # rigid track, short stops, random scenarios and noise: many episodes, both autoreset modes
    ends = _compare_with_sync("HSBrakeFast-v0", 3, 900, mode, **FAST)
    assert ends >= 4


def test_prewarmed_run_ins_give_the_same_episodes_and_are_used():
    # no sensor noise: the next episode's run-in is computed ahead in a shadow train of the batch
    kwargs = dict(FAST, sensor_noise=0.0, max_episode_steps=120)
    native = gym.make_vec("HSBrakeRandom-v0", num_envs=2, vectorization_mode="vector_entry_point", **kwargs)
    assert native.unwrapped.prewarm
    ends = _compare_with_sync("HSBrakeRandom-v0", 2, 400, AutoresetMode.SAME_STEP, **kwargs)
    assert ends >= 4
    native.reset(seed=1)
    for _ in range(400):
        native.step(np.full((2, 4), -0.5, np.float32))
    assert native.unwrapped.prewarm_hits >= 4
    noisy = gym.make_vec("HSBrakeRandom-v0", num_envs=2, vectorization_mode="vector_entry_point", sensor_noise=1.0)
    assert not noisy.unwrapped.prewarm         # noise draws from np_random: no prediction


def test_native_vector_env_equals_single_envs_on_the_mem_track_with_truncation():
    # the MEM track, the random env's id, a short time limit: truncations and autoresets
    ends = _compare_with_sync("HSBrakeRandom-v0", 2, 160, AutoresetMode.NEXT_STEP, max_episode_steps=50,
                              initial_speed_mps=(30.0, 40.0), sensor_noise=0.5)
    assert ends >= 4


def test_env_i_reproduces_gym_make_with_seed_plus_i_over_a_whole_mem_episode():
    n = 2
    venv = gym.make_vec("HSBrake-v0", num_envs=n, vectorization_mode="vector_entry_point", initial_speed_mps=25.0)
    singles = [gym.make("HSBrake-v0", initial_speed_mps=25.0) for _ in range(n)]
    obs, _ = venv.reset(seed=100)
    for i, env in enumerate(singles):
        assert np.array_equal(env.reset(seed=100 + i)[0], obs[i])
    torques = np.array([[-0.3] * 4, [-0.1, -0.2, -0.2, -0.3]], dtype=np.float32)
    done = np.zeros(n, bool)
    for _ in range(2000):
        obs, r, term, trunc, info = venv.step(torques)
        for i, env in enumerate(singles):
            if not done[i]:
                o, ri, ti, tri, inf = env.step(torques[i])
                assert np.array_equal(o, obs[i]) and ri == r[i] and ti == term[i] and tri == trunc[i]
                if ti:
                    assert inf["braking"]["braking_distance_m"] == info["braking"]["braking_distance_m"][i]
                    assert info["_braking"][i]
                    done[i] = True
        if done.all():
            break
    assert done.all()


def test_vector_env_spaces_seeding_render_and_registration():
    for env_id in ("HSBrake-v0", "HSBrakeRandom-v0", "HSBrakeFast-v0"):
        assert gym.spec(env_id).vector_entry_point == "brake_env.vector_env:HSBrakeVectorEnv"
    venv = gym.make_vec("HSBrakeFast-v0", num_envs=4, vectorization_mode="vector_entry_point",
                        render_mode="rgb_array", initial_speed_mps=(20.0, 80.0))
    assert venv.num_envs == 4 and venv.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    assert venv.action_space.shape == (4, 4) and venv.observation_space.shape == (4, 14)
    o1, i1 = venv.reset(seed=3)
    o2, i2 = venv.reset(seed=3)
    assert np.array_equal(o1, o2) and venv.observation_space.contains(o1)
    speeds = i1["scenario"]["initial_speed_mps"]
    assert len(set(speeds.tolist())) == 4 and i1["_scenario"].all()       # env i seeded with 3 + i
    frame = venv.render()
    assert frame.ndim == 3 and frame.shape[2] == 3
    assert venv.unwrapped.get_attr("max_torque_nm") == (25e3,) * 4
    with pytest.raises(RuntimeError, match="reset"):
        gym.make_vec("HSBrakeFast-v0", num_envs=2, vectorization_mode="vector_entry_point").step(np.zeros((2, 4)))


def test_a_nan_action_is_refused_for_its_env_before_any_env_moves():
    venv = gym.make_vec("HSBrakeFast-v0", num_envs=3, vectorization_mode="vector_entry_point")
    venv.reset(seed=0)
    before = [s.time_s for s in venv.unwrapped.batch.simulators]
    actions = np.zeros((3, 4), np.float32)
    actions[2, 1] = np.nan
    with pytest.raises(ValueError, match=r"actions\[2\] \(env 2\).*NaN or infinite"):
        venv.step(actions)
    assert [s.time_s for s in venv.unwrapped.batch.simulators] == before
    with pytest.raises(ValueError, match=r"must be \(3, 4\)"):
        venv.step(np.zeros((2, 4)))
    for bad in (0, -1, 2.5, True):
        with pytest.raises(ValueError, match="num_envs"):
            HSBrakeVectorEnv(num_envs=bad)
    with pytest.raises(ValueError, match="autoreset_mode"):
        HSBrakeVectorEnv(num_envs=1, autoreset_mode="sometimes")


def test_stack_infos_matches_gymnasiums_add_info():
    venv = HSBrakeVectorEnv(num_envs=3, track="rigid")
    infos = [{"a": 1.0, "b": np.arange(3.0), "c": {"d": True}}, None, {"a": 2.0, "e": [1, 2], "c": {"d": False}}]
    expected: dict = {}
    for i, info in enumerate(infos):
        if info is not None:
            expected = venv._add_info(expected, info, i)
    got = stack_infos(infos)
    assert set(got) == set(expected)
    for key in expected:
        assert data_equivalence(got[key], expected[key], exact=True), key


def test_batch_of_mixed_scenarios_equals_lone_simulators_bit_for_bit():
    scenarios = [build_scenario(70.0, "dry"), build_scenario(50.0, "wet", actuator_time_constant_s=0.0),
                 build_scenario(90.0, RailCondition.change("dry", "wet", 100.0)),
                 build_scenario(60.0, "dry", irregularity="smooth")]
    batch = BatchSimulator(scenarios, num_threads=2)
    lone = [Simulator(s) for s in scenarios]
    torques = np.array([[9e3] * 4, [6e3] * 4, [12e3, 11e3, 11e3, 10e3], [8e3] * 4])
    for _ in range(400):
        batch.advance(torques, 0.01)
        for sim, tq in zip(lone, torques):
            sim.advance(tq, 0.01)
    for b, s in zip(batch.simulators, lone):
        assert np.array_equal(b.wh, s.wh) and np.array_equal(b.u, s.u) and np.array_equal(b.zt, s.zt)
        assert b.time_s == s.time_s
    # a stopped or masked-out train does not move
    t = [s.time_s for s in batch.simulators]
    batch.advance(torques, 0.01, mask=[True, False, False, False])
    assert [s.time_s for s in batch.simulators][1:] == t[1:] and batch.simulators[0].time_s > t[0]


def test_batch_refuses_mixed_models_and_bad_torques_with_clear_errors():
    with pytest.raises(ValueError, match="another model"):
        BatchSimulator([build_scenario(70.0, "dry"), build_scenario(70.0, "dry", track="rigid")])
    with pytest.raises(ValueError, match="trains is empty"):
        BatchSimulator([])
    batch = BatchSimulator([build_scenario(30.0, "dry", track="rigid")] * 2)
    with pytest.raises(ValueError, match=r"torques_nm\[1\] \(train 1\)"):
        batch.advance([[1e3] * 4, [np.inf, 0, 0, 0]], 0.01)
    with pytest.raises(ValueError, match="num_threads"):
        BatchSimulator([build_scenario(30.0, "dry", track="rigid")], num_threads=0)
    with pytest.raises(ValueError, match="share one model"):
        batch.simulators[0].reset(build_scenario(30.0, "dry", track="mem"))


def test_sb3_adapter_matches_dummy_vec_env_and_trains_with_vecnormalize_and_evaluate_policy():
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    from agents.rl.sb3_vec_env import make_batched_vec_env

    kwargs = {"initial_speed_mps": (8.0, 15.0), "rail": ("dry", "wet"), "max_episode_steps": 250}
    batched = make_batched_vec_env("HSBrakeFast-v0", 3, seed=5, env_kwargs=kwargs)
    limit = kwargs.pop("max_episode_steps")
    dummy = make_vec_env(lambda: gym.make("HSBrakeFast-v0", max_episode_steps=limit, **kwargs), n_envs=3, seed=5)
    ob, od = batched.reset(), dummy.reset()
    assert np.array_equal(ob, od)
    rng = np.random.default_rng(0)
    dones_seen = 0
    for _ in range(700):
        a = _actions(rng, 3)
        ob, rb, db, ib = batched.step(a)
        od, rd, dd, idd = dummy.step(a)
        assert np.array_equal(ob, od) and np.array_equal(rb, rd) and np.array_equal(db, dd)
        for x, y in zip(ib, idd):
            assert x["TimeLimit.truncated"] == y["TimeLimit.truncated"]
            if "terminal_observation" in y:
                assert np.array_equal(x["terminal_observation"], y["terminal_observation"])
                assert x.get("braking") == y.get("braking")
        dones_seen += int(db.sum())
    assert dones_seen >= 3
    venv = VecNormalize(VecMonitor(make_batched_vec_env("HSBrakeFast-v0", 4, seed=0, env_kwargs=kwargs)))
    model = PPO("MlpPolicy", venv, n_steps=256, batch_size=256, n_epochs=1, seed=0, device="cpu")
    model.learn(2048)
    assert model.num_timesteps >= 2048
    venv.training = False
    mean, _ = evaluate_policy(model, venv, n_eval_episodes=2, warn=False)
    assert np.isfinite(mean)
    assert venv.get_attr("max_torque_nm", [0]) == [25e3]


def test_unbatch_infos_inverts_stack_infos_key_for_key():
    from brake_env.env import unbatch_infos
    from brake_env.vector_env import stack_infos

    per_env = [{"a": 1.5, "v": np.arange(3.0), "nested": {"x": True}}, None,
               {"a": 2.5, "b": "text", "v": np.ones(3), "final_obs": np.zeros(2)}]
    back = unbatch_infos(stack_infos(per_env), 3)
    assert back[1] == {} and set(back[0]) == {"a", "v", "nested"} and set(back[2]) == {"a", "b", "v", "final_obs"}
    assert back[0]["a"] == 1.5 and isinstance(back[0]["a"], float) and back[0]["nested"] == {"x": True}
    assert np.array_equal(back[0]["v"], np.arange(3.0)) and back[2]["b"] == "text"
    assert np.array_equal(back[2]["final_obs"], np.zeros(2))
