"""Agents: the baselines on the fast env, the adhesion limit, training, saving, evaluate.py end to end."""

import json
import os
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import yaml
import pytest

import brake_env
from agents import ConstantTorque, OptimalConstantTorque, SlipPI, WheelSlideProtection, optimal_constant_torque
from agents.protocol.evaluation import run_episode
from brake_env.limits import adhesion_limit

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(autouse=True)
def private_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("HSBRAKE_CACHE", str(tmp_path / "cache"))


@pytest.mark.parametrize("rail", ["dry", "wet"])
def test_wsp_never_lets_a_wheel_stay_locked(rail):
    env = gym.make("HSBrakeFast-v0", rail=rail)
    r = run_episode(env, WheelSlideProtection(), seed=0)
    assert r.stopped and r.lock_time_s == [None] * 4
    const = run_episode(gym.make("HSBrakeFast-v0", rail=rail), ConstantTorque(20e3), seed=0)
    assert const.lock_time_s != [None] * 4          # the same demand without WSP locks


def test_optimal_constant_torque_locks_no_wheel_and_the_next_torque_up_does():
    env = gym.make("HSBrakeFast-v0", initial_speed_mps=50.0)
    env.reset(seed=0)
    scenario = env.unwrapped.simulator.scenario
    t_opt = optimal_constant_torque(scenario, tolerance_nm=10.0)
    assert 8e3 < t_opt < 14e3
    below = brake_env.simulator.run_braking(brake_env.Simulator(scenario), t_opt)
    above = brake_env.simulator.run_braking(brake_env.Simulator(scenario), t_opt + 20.0)
    assert max(below.locked_duration_s) == 0.0 and max(above.locked_duration_s) > 0.0
    # cached: the second call does not simulate
    assert optimal_constant_torque(scenario, tolerance_nm=10.0) == t_opt
    agent = OptimalConstantTorque()
    r = run_episode(env, agent, seed=0)
    assert agent.torque_nm == t_opt and max(r.locked_duration_s) == 0.0


def test_batched_lock_flags_agree_with_full_braking_runs():
    from agents.baselines.controllers import lock_flags

    scenario = brake_env.build_scenario(40.0, "wet", "rigid", irregularity="smooth")
    torques = [3e3, 6e3, 9e3, 20e3]
    flags = lock_flags(scenario, torques)
    full = [max(brake_env.simulator.run_braking(brake_env.Simulator(scenario), t).locked_duration_s) > 0.0
            for t in torques]
    assert flags.tolist() == full and not full[0] and full[-1]


def test_creep_oracle_matches_a_brute_force_search_of_the_creep_target():
    from agents.baselines.controllers import CreepOracle, _episode_env_kwargs, best_creep_target, creep_target_distances

    env = gym.make("HSBrakeFast-v0", initial_speed_mps=40.0, rail="wet")
    env.reset(seed=0)
    best = best_creep_target(env, use_cache=False)
    grid = np.linspace(0.005, 0.12, 47)
    dist, locked = creep_target_distances(_episode_env_kwargs(env), np.append(grid, best))
    brute = np.min(np.where(locked[:-1] > 0, np.inf, dist[:-1]))
    assert locked[-1] == 0.0 and dist[-1] <= brute * 1.001          # as short as the finest grid, or shorter
    oracle = run_episode(env, CreepOracle(), seed=0)
    assert oracle.braking_distance_m == pytest.approx(dist[-1], rel=1e-9) and max(oracle.locked_duration_s) == 0.0
    pi = run_episode(env, SlipPI(), seed=0)
    assert oracle.braking_distance_m < pi.braking_distance_m             # wet rail: 2 % creep is far too low


def test_slip_pi_brakes_closer_to_the_limit_than_the_optimal_constant():
    env = gym.make("HSBrakeFast-v0")
    pi = run_episode(env, SlipPI(), seed=0)
    opt = run_episode(env, OptimalConstantTorque(), seed=0)
    assert max(pi.locked_duration_s) == 0.0
    assert pi.braking_distance_m < 0.9 * opt.braking_distance_m
    assert pi.limit_distance_m < pi.braking_distance_m
    assert 0.9 < pi.adhesion_utilisation <= 1.0 and opt.adhesion_utilisation < pi.adhesion_utilisation


def test_controllers_take_batches_and_reset_their_memory_at_episode_start():
    env = gym.make("HSBrakeFast-v0")
    obs, _ = env.reset(seed=0)
    agent = WheelSlideProtection().bind(env)
    batch = np.stack([obs, obs])
    actions, state = agent.predict(batch, None, np.array([True, True]))
    assert actions.shape == (2, 4) and actions.dtype == np.float32 and state["command"].shape == (2, 4)
    state["command"][0] = 123.0
    kept = state["command"][1].copy()
    _, state2 = agent.predict(batch, state, np.array([True, False]))
    # row 0 restarted (a fresh WSP applies 40 % of the demand), row 1 went on from its memory (raised at the apply rate)
    assert np.all(state2["command"][0] == 0.4 * 25e3) and np.all(state2["command"][1] > kept)
    single, _ = ConstantTorque(10e3).bind(env).predict(obs)
    assert single.shape == (4,)
    with pytest.raises(RuntimeError, match="bind"):
        SlipPI().predict(obs)


def test_adhesion_limit_against_the_closed_form_for_constant_friction():
    """With B = 0 friction does not fall with slip and no load transfer (h = 0): the peak is mu Q at
    full slide, so a = -(mu g + Fr / M), integrated in closed form by an ODE."""
    from scipy.integrate import solve_ivp

    ad = brake_env.AdhesionParams(kA=1.0, kS=0.4, mu0=0.3, A=0.4, B=0.0)
    sc = brake_env.build_scenario(60.0, ad, "rigid", irregularity="smooth", h1=0.0, h2=0.0, h3=0.0)
    lim = adhesion_limit(sc)
    tr = sc.train

    def rhs(t, y):
        return [-(0.3 * tr.g + tr.c0 + tr.cv * y[0] + tr.ca * y[0] ** 2), y[0]]

    ev = lambda t, y: y[0]
    ev.terminal = True
    sol = solve_ivp(rhs, (0, 100), [60.0, 0.0], events=ev, rtol=1e-10)
    assert lim.braking_distance_m == pytest.approx(sol.y_events[0][0][1], rel=5e-3)
    # with the real curve and load transfer the limit is shorter on dry than on wet, longer at speed
    dry = adhesion_limit(brake_env.build_scenario(70.0, "dry")).braking_distance_m
    wet = adhesion_limit(brake_env.build_scenario(70.0, "wet")).braking_distance_m
    fast = adhesion_limit(brake_env.build_scenario(90.0, "dry")).braking_distance_m
    assert dry < wet and dry < fast


def _train(tmp_path, algo, steps, *extra):
    out = tmp_path / f"run-{algo}"
    cmd = [sys.executable, "train.py", "--algo", algo, "--env", "HSBrakeFast-v0", "--timesteps", str(steps),
           "--seed", "0", "--out", str(out), "--no-progress", *extra]
    res = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=600,
                         env={**__import__("os").environ, "PYTHONPATH": str(ROOT)})
    assert res.returncode == 0, res.stderr[-3000:]
    return out, res.stdout


def test_ppo_training_end_to_end_save_reload_and_resume(tmp_path):
    out, stdout = _train(tmp_path, "ppo", 512, "--set", "n_steps=64", "--set", "batch_size=64",
                         "--set", "checkpoint_freq=256", "--set", "eval_freq=256", "--set", "n_envs=2")
    assert "trained ppo" in stdout
    for name in ("model.zip", "vecnormalize.json", "config.yml", "command.txt", "commit.txt", "training.json"):
        assert (out / name).exists(), name
    assert list((out / "checkpoints").glob("model_*_steps.zip"))
    assert list((out / "tb").iterdir())
    from agents.rl.loading import RLAgent

    env = gym.make("HSBrakeFast-v0")
    obs, _ = env.reset(seed=0)
    a1, _ = RLAgent(out).bind(env).predict(obs)
    a2, _ = RLAgent(out).bind(env).predict(obs)
    assert a1.shape == (4,) and np.array_equal(a1, a2)
    # every model the run wrote loads through one function, with its features and normalisation
    from agents.rl.loading import load

    ckpt = sorted((out / "checkpoints").glob("model_*_steps.zip"))[0]
    for model in (out, ckpt, out / "eval" / "best_model.zip"):
        agent = load(model).bind(env)
        action, _ = agent.predict(obs)
        assert action.shape == (4,) and np.all(np.isfinite(action)), model
        assert np.array_equal(load(model).bind(env).predict(obs)[0], action)
    # a finished run resumes from its final model to a larger --timesteps, with its own config
    out2, stdout2 = _train(tmp_path, "ppo", 1024, "--resume")
    assert "resuming from the final model at 512 steps" in stdout2
    assert json.loads((out / "training.json").read_text())["timesteps"] >= 1024
    # ... and as finished to the same --timesteps, writing nothing
    before = (out / "model.zip").stat().st_mtime_ns
    _, stdout3 = _train(tmp_path, "ppo", 1024, "--resume")
    assert "already trained" in stdout3 and (out / "model.zip").stat().st_mtime_ns == before


def _replay_pair(out):
    """A trained run's shipped agent, bound to the standard env, beside the run's own training stack (frozen
    normalisation) on the same scenario, both reset from seed 7: (agent, venv, env, venv obs, env obs)."""
    from agents.rl.loading import load
    from agents.rl.recipe import make_training_env

    agent = load(out)
    cfg = yaml.safe_load((out / "config.yml").read_text())["hyperparameters"]
    kwargs = {"initial_speed_mps": 40.0, "rail": "wet"}
    venv = make_training_env("HSBrakeFast-v0", cfg, 7, training=False, n_envs=1, env_kwargs=kwargs,
                             normalize_path=out / "vecnormalize.json")
    env = gym.make("HSBrakeFast-v0", **kwargs)
    agent.bind(env)
    return agent, venv, env, venv.reset(), env.reset(seed=7)[0]


def _train_fails(tmp_path, args):
    res = subprocess.run([sys.executable, "train.py", *args], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert res.returncode != 0
    return res.stderr.strip().splitlines()[-1]


def test_train_refuses_bad_arguments_and_never_destroys_a_run(tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    (run / "config.yml").write_text("algo: ppo\nenv: HSBrakeFast-v0\nseed: 0\ntimesteps: 100\nhyperparameters: {}\n")
    base = ["--env", "HSBrakeFast-v0", "--out", str(run)]
    assert "--algo ppo, not sac" in _train_fails(tmp_path, ["--algo", "sac", "--timesteps", "100", "--resume", *base])
    assert "--env HSBrakeFast-v0, not HSBrake-v0" in _train_fails(
        tmp_path, ["--algo", "ppo", "--timesteps", "100", "--resume", "--env", "HSBrake-v0", "--out", str(run)])
    assert "no complete state to continue from" in _train_fails(
        tmp_path, ["--algo", "ppo", "--timesteps", "100", "--resume", *base])
    assert "--timesteps 0" in _train_fails(tmp_path, ["--algo", "ppo", "--timesteps", "0", *base])
    assert "not empty" in _train_fails(tmp_path, ["--algo", "ppo", "--timesteps", "100", *base])
    assert "n_envs = 0" in _train_fails(tmp_path, ["--algo", "ppo", "--timesteps", "100", "--env", "HSBrakeFast-v0",
                                                   "--out", str(tmp_path / "new"), "--set", "n_envs=0"])
    assert sorted(p.name for p in run.iterdir()) == ["config.yml"]          # nothing written


def test_evaluate_refuses_bad_arguments_in_one_line(tmp_path):
    for args, expected in ((["--episodes", "0"], "--episodes 0"),
                           (["--agents", str(tmp_path / "no-such-run")], "no such run folder"),
                           (["--agents", "nonsense"], "--agents nonsense"),
                           (["--env", "Nope-v0"], "--env 'Nope-v0' unknown")):
        res = subprocess.run([sys.executable, "evaluate.py", *args, "--out", str(tmp_path)], cwd=ROOT,
                             capture_output=True, text=True, timeout=300)
        assert res.returncode != 0 and expected in res.stderr and len(res.stderr.strip().splitlines()) == 1, args


def test_sac_training_end_to_end(tmp_path):
    out, stdout = _train(tmp_path, "sac", 300, "--set", "learning_starts=100", "--set", "batch_size=32",
                         "--set", "checkpoint_freq=10000", "--set", "eval_freq=10000")
    assert "trained sac" in stdout
    from agents.rl.loading import RLAgent

    env = gym.make("HSBrakeFast-v0")
    agent = RLAgent(out).bind(env)
    assert agent.algo == "sac"
    r = run_episode(gym.make("HSBrakeFast-v0", max_episode_steps=50), agent, seed=0)
    assert r.series["t_s"][-1] == pytest.approx(0.5)


def test_decision_interval_trains_at_its_interval_and_the_agent_holds_each_decision(tmp_path):
    """decision_interval_s: 0.03 trains on a 30 ms control interval; the shipped agent on the 10 ms env asks its
    policy every third step and holds the action, which replays the training stack's actions and its physics
    (speed and creeps equal after each decision) with the feature filter stepping once a decision."""
    from agents.rl.actions import HeldAgent
    from agents.rl.recipe import check_decision_interval

    out, stdout = _train(tmp_path, "ppo", 256, "--set", "n_steps=64", "--set", "batch_size=64", "--set", "n_envs=2",
                         "--set", "protocol=null", "--set", "decision_interval_s=0.03",
                         "--set", "feature_filter={time_constant_s: 0.05}",
                         "--set", "policy_kwargs={net_arch: [16], log_std_init: -1.0}")
    assert "trained ppo" in stdout
    agent, venv, env, obs_t, obs = _replay_pair(out)
    assert isinstance(agent, HeldAgent) and agent.repeat == 3
    assert agent.policy.filter.alpha == pytest.approx(1.0 - np.exp(-0.03 / 0.05), rel=1e-9)   # one filter step a decision
    state, seen = None, set()
    for k in range(40):
        policy_action, _ = agent.policy.model.predict(obs_t, deterministic=True)
        for j in range(3):
            action, state = agent.predict(obs, state, np.array([k == 0 and j == 0]))
            assert np.allclose(action, np.clip(policy_action[0], -1, 1), atol=1e-5), (k, j)
            if j == 0:
                decided = action.copy()
            assert np.array_equal(action, decided)              # held for the interval
            obs, _, _, _, info = env.step(action)
        seen.add(tuple(np.round(action, 4)))
        # the training stack stepped with the agent's decision (SB3's own predict rounds differently in the 7th
        # digit: agents.rl.policy_net)
        obs_t, _, _, infos = venv.step(decided[None])
        assert infos[0]["time_s"] == pytest.approx(info["time_s"], abs=1e-9)
        assert infos[0]["speed_mps"] == pytest.approx(info["speed_mps"], rel=1e-12)
        assert np.allclose(infos[0]["creep"], info["creep"], rtol=1e-9, atol=1e-12)
    assert len(seen) > 1                                    # the policy's action changes with the state
    with pytest.raises(ValueError, match="not a whole number"):
        agent.bind(gym.make("HSBrakeFast-v0", control_interval_s=0.02))
    with pytest.raises(ValueError, match="decision_interval_s = 0"):
        check_decision_interval({"decision_interval_s": 0})
    with pytest.raises(ValueError, match="for torque policies and wsp_creep_target, not action 'creep_target'"):
        check_decision_interval({"decision_interval_s": 0.03, "action": "creep_target"})
    from agents.rl.recipe import make_training_env

    with pytest.raises(ValueError, match="contradicts decision_interval_s"):
        make_training_env("HSBrakeFast-v0", {"decision_interval_s": 0.03, "env_kwargs": {"control_interval_s": 0.02}},
                          seed=0, training=True)


def test_evaluate_end_to_end_tiny(tmp_path):
    res = subprocess.run(
        [sys.executable, "evaluate.py", "--agents", "constant:9000", "wsp", "--env", "HSBrakeFast-v0",
         "--initial-speed", "30", "--rail", "dry", "--episodes", "1", "--out", str(tmp_path), "--jobs", "1",
         "--no-progress"], cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr[-3000:]
    assert "constant:9000" in res.stdout and "over limit %" in res.stdout
    data = json.loads((tmp_path / "evaluation.json").read_text())
    assert {r["agent"] for r in data["rows"]} == {"constant:9000", "wsp"}
    assert (tmp_path / "evaluation.csv").read_text().count("\n") == 3
    assert (tmp_path / "braking_distance.png").stat().st_size > 1000
    assert list(tmp_path.glob("speeds_*.png"))


def test_shaping_is_discount_free_telescopes_and_terminate_on_lock():
    env = gym.make("HSBrakeFast-v0", initial_speed_mps=40.0, shaping_deceleration_mps2=2.5)
    env.reset(seed=0)
    action = env.unwrapped.torque_to_action(8e3)
    shaped, true = 0.0, 0.0
    while True:
        _, r, term, trunc, info = env.step(action)
        shaped += r
        true += r - info["reward_terms"]["shaping"]
        if term or trunc:
            break
    # discount-free shaping sums to Phi(stop) - Phi(start) = v0^2 / (2 a_ref) / 1000 m
    assert shaped - true == pytest.approx(40.0**2 / (2 * 2.5) / 1000.0, rel=1e-9)
    assert -true == pytest.approx(info["braking"]["braking_distance_m"] / 1000.0, rel=1e-12)
    lock = gym.make("HSBrakeFast-v0", terminate_on_lock=True, lock_termination_penalty=1.0)
    lock.reset(seed=0)
    for _ in range(1000):
        _, r, term, _, info = lock.step(lock.unwrapped.torque_to_action(25e3))
        if term:
            break
    assert info.get("terminated_on_lock") and r < -1.0 and lock.unwrapped.simulator.speed_mps > 30.0
    v = lock.unwrapped.simulator.speed_mps
    assert info["reward_terms"]["lock_termination"] == pytest.approx(-(1.0 + v * v / 2.0 / 1000.0), rel=1e-12)
    with pytest.raises(RuntimeError, match="reset"):
        lock.step(lock.action_space.sample())


def test_time_objective_scores_the_braking_time_at_every_speed_and_charges_a_lock_in_seconds():
    """distance_weight 0, time_weight 1 and the speed potential: each step pays dt (a / a_ref - 1) whatever
    the speed, a clean stop sums to v0 / a_ref - T (the braking time), and termination on lock charges the rest
    of the stop's time at the sliding deceleration."""
    kw = dict(initial_speed_mps=40.0, distance_weight=0.0, time_weight=1.0, shaping_potential="speed",
              shaping_deceleration_mps2=2.5)
    env = gym.make("HSBrakeFast-v0", **kw)
    env.reset(seed=0)
    action = env.unwrapped.torque_to_action(8e3)
    total, v_prev, steps = 0.0, 40.0, 0
    while True:
        _, r, term, trunc, info = env.step(action)
        total += r
        steps += 1
        assert info["reward_terms"]["distance"] == 0.0
        if not term:   # a whole step: the shaping is the speed drop over a_ref, the time term -dt
            assert info["reward_terms"]["time"] == pytest.approx(-env.unwrapped.control_interval_s, rel=1e-9)
            assert info["reward_terms"]["shaping"] == pytest.approx((v_prev - info["speed_mps"]) / 2.5, rel=1e-9)
        v_prev = info["speed_mps"]
        if term or trunc:
            break
    assert term and steps > 100
    assert total == pytest.approx(40.0 / 2.5 - info["braking"]["braking_time_s"], rel=1e-9)
    # the default reward has the time term, always zero
    plain = gym.make("HSBrakeFast-v0", initial_speed_mps=40.0)
    plain.reset(seed=0)
    assert plain.step(action)[4]["reward_terms"]["time"] == 0.0
    lock = gym.make("HSBrakeFast-v0", terminate_on_lock=True, lock_termination_penalty=1.0,
                    distance_weight=0.0, time_weight=1.0)
    lock.reset(seed=0)
    for _ in range(1000):
        _, r, term, _, info = lock.step(lock.unwrapped.torque_to_action(25e3))
        if term:
            break
    assert info.get("terminated_on_lock")
    v = lock.unwrapped.simulator.speed_mps
    assert info["reward_terms"]["lock_termination"] == pytest.approx(-(1.0 + v / 1.0), rel=1e-12)
    with pytest.raises(ValueError, match="shaping_potential"):
        gym.make("HSBrakeFast-v0", shaping_potential="energy2")
    with pytest.raises(ValueError, match="time_weight = 0.0"):
        gym.make("HSBrakeFast-v0", shaping_potential="speed", shaping_deceleration_mps2=2.5)
    with pytest.raises(ValueError, match="time_weight"):
        gym.make("HSBrakeFast-v0", time_weight=-1.0)


def test_training_config_maps_to_the_env_reward_options():
    from agents.rl.recipe import training_env_kwargs

    kw = training_env_kwargs({"env_kwargs": {"rail": ["dry"]}, "shaping": {"deceleration_mps2": 2.5},
                              "terminate_on_lock": 0.3})
    assert kw == {"rail": ["dry"], "shaping_deceleration_mps2": 2.5, "terminate_on_lock": True,
                  "lock_termination_penalty": 0.3}
    kw = training_env_kwargs({"shaping": {"deceleration_mps2": 2.5, "objective": "time"}})
    assert kw == {"shaping_deceleration_mps2": 2.5, "distance_weight": 0.0, "time_weight": 1.0,
                  "shaping_potential": "speed"}
    with pytest.raises(ValueError, match="shaping.objective = 'fast'"):
        training_env_kwargs({"shaping": {"deceleration_mps2": 2.5, "objective": "fast"}})
    with pytest.raises(ValueError, match="distance_weight"):
        training_env_kwargs({"env_kwargs": {"distance_weight": 2.0},
                             "shaping": {"deceleration_mps2": 2.5, "objective": "time"}})
    with pytest.raises(ValueError, match="unknown keys"):
        training_env_kwargs({"shaping": {"deceleration": 2.5}})


def test_seeds_side_by_side_with_the_protocol_then_aggregate(tmp_path):
    out = tmp_path / "multi"
    cmd = [sys.executable, "train.py", "--algo", "ppo", "--env", "HSBrakeFast-v0", "--timesteps", "256",
           "--seeds", "0", "1", "--out", str(out), "--set", "n_steps=64", "--set", "batch_size=64", "--set", "n_envs=2",
           "--set", "protocol={eval_freq: 128, env: HSBrakeFast-v0, validation: 1, test: 2}",
           "--set", "eval_freq=100000", "--set", "checkpoint_freq=100000"]
    res = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stdout + res.stderr
    assert "seed 0: ok" in res.stdout and "seed 1: ok" in res.stdout
    for s in (0, 1):
        run = out / f"seed_{s}"
        val = json.loads((run / "eval" / "validation.json").read_text())
        test = json.loads((run / "test.json").read_text())
        assert val["timesteps"][0] == 128 and val["best"]["timesteps"] in val["timesteps"]
        # the first two cases of the test suite: two profiles of its first group
        assert test["suite"] == "test@2" and test["scenarios"] == ["50 m/s dry"] and len(test["eta"][0]) == 2
        assert (run / test["checkpoint"]).exists()
        assert yaml.safe_load((run / "config.yml").read_text())["seed"] == s
    agg = subprocess.run([sys.executable, "-m", "agents.protocol.aggregate", f"tiny={out}/seed_*", "--out", str(tmp_path / "agg"),
                          "--reps", "200"], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert agg.returncode == 0 and "tiny" in agg.stdout


def test_every_registered_id_has_hyperparameters_for_both_algorithms():
    sys.path.insert(0, str(ROOT))
    from agents.training import experiment as train

    for env_id in ("HSBrake-v0", "HSBrakeRandom-v0", "HSBrakeFast-v0"):
        for algo in ("ppo", "sac"):
            cfg = train.load_config(train.DEFAULT_CONFIG, env_id, algo, [])
            assert cfg["vec_env"] == "batched" and cfg["n_envs"] >= 1


def test_creep_targets_at_two_percent_are_exactly_slip_pi():
    from agents.rl.actions import CreepTargetAgent

    class Fixed:                                  # a "policy" that always asks for 2 % on every wheel
        name = "fixed"

        def bind(self, env):
            return self

        def predict(self, obs, state=None, episode_start=None, deterministic=True):
            n = np.atleast_2d(obs).shape[0]
            return np.full((n, 4), 2 * 0.02 / 0.12 - 1.0), None

    env = gym.make("HSBrakeFast-v0", initial_speed_mps=40.0, rail="wet")
    a = run_episode(env, CreepTargetAgent(Fixed()), seed=0)
    b = run_episode(env, SlipPI(), seed=0)
    assert a.braking_distance_m == pytest.approx(b.braking_distance_m, rel=1e-9)


def test_learned_recipe_trains_end_to_end_and_reloads_as_a_torque_agent(tmp_path):
    out, stdout = _train(tmp_path, "learned", 512, "--set", "n_steps=64", "--set", "batch_size=64",
                         "--set", "n_envs=2", "--set", "protocol=null", "--set", "checkpoint_freq=256")
    assert "trained learned" in stdout
    from agents.rl.actions import CreepTargetAgent
    from agents.rl.loading import load

    agent = load(out)
    assert isinstance(agent, CreepTargetAgent)
    env = gym.make("HSBrakeFast-v0")
    obs, _ = env.reset(seed=0)
    a1, s1 = agent.bind(env).predict(obs)
    a2, _ = load(out).bind(env).predict(obs)
    assert a1.shape == (4,) and np.array_equal(a1, a2) and env.action_space.contains(a1)


def test_the_shipped_learned_agent_loads_by_name_and_speaks_torques():
    from agents.registry import make_agent, shipped_agents

    assert shipped_agents()["learned"].model_path.exists()
    env = gym.make("HSBrakeFast-v0", initial_speed_mps=30.0)
    r = run_episode(env, make_agent("learned"), seed=0)
    assert r.agent == "learned" and r.stopped and max(r.locked_duration_s) == 0.0


# the shipped names: (algo, env id, a short episode's env) of each
SHIPPED = {"ppo": ("ppo", "HSBrake-v0", "HSBrakeFast-v0"), "sac": ("sac", "HSBrake-v0", "HSBrakeFast-v0"),
           "learned": ("learned", "HSBrake-v0", "HSBrakeFast-v0"),
           "wsp-learned": ("learned", "HSBrakeWSP-v0", "HSBrakeWSP-v0"),
           "wsp-sac": ("sac", "HSBrakeWSP-v0", "HSBrakeWSP-v0")}


@pytest.mark.parametrize("name", list(SHIPPED))
def test_the_manifest_names_each_agents_best_validation_seed_and_its_chosen_checkpoint(name):
    """The manifest's shipped seed is the best of its seeds on validation (the test set plays no part), its
    checkpoint is that seed's validation choice, and the name loads it and speaks torques."""
    from agents.registry import make_agent, shipped_agents

    entry = shipped_agents()[name]
    assert len(entry.seeds) >= 3
    scores = {}
    for seed, run in zip(entry.seeds, entry.seed_folders):
        cfg = yaml.safe_load((run / "config.yml").read_text())
        assert (cfg["algo"], cfg["env"]) == SHIPPED[name][:2]
        best = json.loads((run / "eval" / "validation.json").read_text())["best"]
        assert (run / "eval" / best["model"]).exists()
        scores[seed] = best["mean_over_limit_pct"]
    assert scores[entry.shipped] == min(v for v in scores.values() if v is not None)
    best = json.loads((ROOT / "agents" / "policies" / entry.shipped / "eval" / "validation.json").read_text())["best"]
    assert entry.checkpoint == f"eval/{best['model']}"
    agent = make_agent(name)
    env = gym.make(SHIPPED[name][2], initial_speed_mps=30.0)
    obs, _ = env.reset(seed=0)
    action, _ = agent.bind(env).predict(obs)
    assert env.action_space.contains(action) and agent.name == name


@pytest.mark.parametrize("name", list(SHIPPED))
def test_every_shipped_seed_was_trained_with_the_recipe_in_hyperparams(name):
    """The committed run folders are the recipe of agents/rl/hyperparams.yml, key for key (the README's training
    command retrains them), the seeds of one agent share one budget, and each keeps only what a reader needs:
    config, a portable command, a commit, the validation curve and the chosen checkpoint (and the test score of a
    recipe scored on test@1, before the suites' reports held it)."""
    from agents.registry import shipped_agents

    entry = shipped_agents()[name]
    algo, env_id, _ = SHIPPED[name]
    recipe = yaml.safe_load((ROOT / "agents" / "rl" / "hyperparams.yml").read_text())[env_id][algo]
    configs = [yaml.safe_load((run / "config.yml").read_text()) for run in entry.seed_folders]
    assert configs and all(cfg["hyperparameters"] == recipe for cfg in configs)
    assert len({cfg["timesteps"] for cfg in configs}) == 1 and len({cfg["seed"] for cfg in configs}) == len(configs)
    for run, cfg in zip(entry.seed_folders, configs):
        command = (run / "command.txt").read_text().strip()
        assert command.startswith("python train.py ") and "/work" not in command and " /" not in command
        assert f"--seed {cfg['seed']}" in command and f"--algo {algo}" in command and f"--env {env_id}" in command
        commit = (run / "commit.txt").read_text().strip()
        assert len(commit) == 40 and "uncommitted" not in commit
        best = json.loads((run / "eval" / "validation.json").read_text())["best"]["model"]
        norm = best.replace("model_", "model_vecnormalize_").replace(".zip", ".json")
        files = {str(f.relative_to(run)) for f in run.rglob("*") if f.is_file()}
        needed = {"config.yml", "command.txt", "commit.txt", "eval/validation.json", f"eval/{best}", f"eval/{norm}"}
        assert needed <= files <= needed | {"test.json"}


def test_a_slimmed_model_acts_as_the_original_bit_for_bit(tmp_path):
    """agents.rl.checkpoints.slim_model: the optimizers' moments dropped (a third of the size for Adam), every
    weight kept, so the loaded agent's actions are the original's bit for bit; the shipped checkpoints are slim."""
    import io
    import shutil
    import zipfile

    import torch

    from agents.registry import shipped_agents
    from agents.rl.checkpoints import slim_model
    from agents.rl.loading import load

    entry = shipped_agents()["ppo"]
    run = tmp_path / "run"
    shutil.copytree(entry.model_path.parents[1], run)
    target = run / "eval" / entry.model_path.name
    slim_model(entry.model_path, target)

    def moments(path):
        with zipfile.ZipFile(path) as zf:
            return {m: torch.load(io.BytesIO(zf.read(m)), weights_only=True) for m in zf.namelist()
                    if m.endswith("optimizer.pth")}

    assert moments(target) and all(st["state"] == {} and st["param_groups"] for st in moments(target).values())
    with zipfile.ZipFile(target) as zf, zipfile.ZipFile(entry.model_path) as orig:
        assert zf.read("policy.pth") == orig.read("policy.pth")
    env = gym.make("HSBrake-v0")
    env.reset(seed=0)
    rows = np.stack([env.observation_space.sample() for _ in range(32)])
    a, _ = load(entry.model_path).bind(env).predict(rows, None, np.ones(32, bool))
    b, _ = load(target).bind(env).predict(rows, None, np.ones(32, bool))
    assert np.array_equal(a, b)
    for name, shipped in shipped_agents().items():
        assert all(st["state"] == {} for st in moments(shipped.model_path).values()), f"{name} is not slim"


def test_shipped_artefacts_stay_small():
    """agents/policies holds every seed of every shipped recipe (five shipped names, 5-10 seeds each, slim) and the
    development seeds docs/learning/aggregate.txt quotes: 9.3 MB at wsp-sac 1.0, a SAC seed about 0.37 MB with its
    critics; the ceiling leaves room for one more block."""
    from agents.registry import POLICIES

    size = sum(f.stat().st_size for f in POLICIES.rglob("*") if f.is_file())
    assert size <= 12 * 2**20, f"agents/policies holds {size / 2**20:.1f} MB (at most 12 MB)"


def test_a_shipped_agent_loads_with_the_experiments_folder_absent(tmp_path):
    """Nothing on a shipped agent's load path imports experiments/: a copy of agents/ in a folder without
    experiments/ loads and runs every named agent."""
    import shutil

    shutil.copytree(ROOT / "agents", tmp_path / "agents", ignore=shutil.ignore_patterns("__pycache__"))
    code = ("import sys, gymnasium as gym, brake_env, agents\n"
            f"assert agents.__file__.startswith({str(tmp_path)!r}), agents.__file__\n"
            "from agents.registry import make_agent\n"
            "env = gym.make('HSBrakeFast-v0', initial_speed_mps=30.0)\n"
            "obs, _ = env.reset(seed=0)\n"
            "for name in ('learned', 'ppo', 'sac', 'slip-pi'):\n"
            "    a, _ = make_agent(name).bind(env).predict(obs)\n"
            "    assert env.action_space.contains(a), name\n"
            "assert not any(m.startswith('experiments') for m in sys.modules), sorted(sys.modules)\n"
            "print('ok')\n")
    res = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=300,
                         env={**os.environ, "PYTHONPATH": str(tmp_path)})
    assert not (tmp_path / "experiments").exists()
    assert res.returncode == 0 and res.stdout.strip() == "ok", res.stderr[-2000:]


def test_train_ray_connection_failure_is_one_line(monkeypatch):
    ray = pytest.importorskip("ray")
    from agents.training import experiment

    def refuse(*args, **kwargs):
        raise ConnectionError("could not reach the head\ntraceback follows")

    monkeypatch.setattr(ray, "init", refuse)
    with pytest.raises(SystemExit) as err:
        experiment._run_on_ray([["true"]], "ray://head:10001", "1")
    assert str(err.value).startswith("train.py: --ray ray://head:10001: cannot connect") and "\n" not in str(err.value)


def _braking_observation(env):
    """The observation after 0.3 s of uneven braking (a different torque per wheel), from seed 0."""
    obs, _ = env.reset(seed=0)
    for _ in range(30):
        obs, *_ = env.step(np.array([-0.2, -0.3, -0.4, -0.5], dtype=np.float32))
    return obs


def test_protocol_callback_of_a_resumed_run_continues_its_validation_curve(tmp_path):
    from agents.protocol.validation import ProtocolCallback

    (tmp_path / "eval").mkdir()
    saved = {"timesteps": [100, 200], "scenarios": ["a"], "over_limit_pct": [[50.0], [None]],
             "best": {"timesteps": 100, "mean_over_limit_pct": 50.0, "model": "model_100_steps.zip", "env": "HSBrake-v0"}}
    (tmp_path / "eval" / "validation.json").write_text(json.dumps(saved))
    cb = ProtocolCallback(tmp_path, 100)
    assert cb.curve == saved and cb._last == 200
    assert ProtocolCallback(tmp_path / "fresh", 100).curve["timesteps"] == []


class _SavingModel:
    """The part of an SB3 model ProtocolCallback.evaluate touches: save, and no normalisation."""

    num_timesteps = 0

    def save(self, path):
        Path(path).write_text("model")

    def get_vec_normalize_env(self):
        return None


def test_protocol_callback_keeps_only_the_best_and_the_latest_checkpoint(tmp_path, monkeypatch):
    """Whatever the order of the validation scores, the eval folder ends with the best and the latest."""
    import agents.protocol.validation as protocol
    import agents.rl.loading

    scores = iter([5.0, 11.0, 7.0, 3.0, 4.0, 2.0, 6.0, 8.0])

    monkeypatch.setattr(agents.rl.loading, "load", lambda path: None)
    monkeypatch.setattr(protocol, "evaluate_cases",
                        lambda agent, cases, env_id: {"scenarios": ["a"], "over_limit_pct": [[v := next(scores)]],
                                                      "eta": [[100.0 / (100.0 + v)]]})
    cb = protocol.ProtocolCallback(tmp_path, 100)
    cb.model = _SavingModel()
    kept = []
    for step in range(100, 900, 100):
        cb.num_timesteps = step
        cb.evaluate()
        kept.append(sorted(int(p.name.split("_")[1]) for p in (tmp_path / "eval").glob("model_*_steps.zip")))
    assert kept == [[100], [100, 200], [100, 300], [400], [400, 500], [600], [600, 700], [600, 800]]
    assert cb.curve["best"]["timesteps"] == 600


def test_protocol_callback_restores_the_global_rngs_that_loading_a_checkpoint_reseeds(tmp_path, monkeypatch):
    """SB3's load re-seeds torch, numpy and random with the run's seed; with restore_rng the training's
    streams continue after a validation as if it had not happened, without it they restart from the seed."""
    import random

    import torch
    from stable_baselines3.common.utils import set_random_seed

    import agents.protocol.validation as protocol
    import agents.rl.loading

    monkeypatch.setattr(agents.rl.loading, "load", lambda path: set_random_seed(3))      # what PPO.load does
    monkeypatch.setattr(protocol, "evaluate_cases",
                        lambda agent, cases, env_id: {"scenarios": ["a"], "over_limit_pct": [[1.0]], "eta": [[0.99]]})

    def draws():
        return torch.rand(3).tolist(), np.random.rand(3).tolist(), [random.random() for _ in range(3)]

    set_random_seed(3)
    draws()
    expected = draws()                    # the streams' continuation
    set_random_seed(3)
    restarted = draws()
    for restore, want in ((True, expected), (False, restarted)):
        cb = protocol.ProtocolCallback(tmp_path / str(restore), 100, restore_rng=restore)
        cb.model = _SavingModel()
        cb.model.num_timesteps = 100
        set_random_seed(3)
        draws()
        cb.evaluate()
        assert draws() == want
    with pytest.raises(ValueError, match="restore_rng"):
        protocol.ProtocolCallback(tmp_path, 100, restore_rng="yes")


def test_protocol_scores_a_sliding_stop_as_failed():
    from agents.protocol.suites import Case
    from agents.protocol.validation import evaluate_cases

    cases = [Case(group="30 m/s dry", env={"initial_speed_mps": 30.0, "rail": "dry"}, seed=5)]
    res = evaluate_cases(ConstantTorque(25e3), cases, env_id="HSBrakeFast-v0")         # locks every wheel
    clean = evaluate_cases(ConstantTorque(4e3), cases, env_id="HSBrakeFast-v0")
    assert res["slid"] == [[True]] and res["over_limit_pct"] == [[None]] and res["eta"] == [[0.0]]
    assert clean["slid"] == [[False]] and clean["over_limit_pct"][0][0] > 0
    assert clean["eta"][0][0] == pytest.approx(100.0 / (100.0 + clean["over_limit_pct"][0][0]))


def _wheel_info(rng, locked=(False, False, False, False), creep=(0.02, 0.03, 0.15, 0.01)):
    return {"locked": np.array(locked), "creep": np.array(creep), "speed_mps": 60.0, "deceleration_mps2": 3.1,
            "adhesion_force_n": rng.uniform(1e4, 3e4, 4)}


def test_shared_action_recipe_gives_every_wheel_one_target_and_reloads_identically(tmp_path):
    """shared_action: the policy's one output is every wheel's creep target."""
    out, stdout = _train(tmp_path, "learned", 512, "--set", "n_steps=64", "--set", "batch_size=64",
                         "--set", "n_envs=2", "--set", "protocol=null", "--set", "shared_action=true")
    assert "trained learned" in stdout
    from agents.rl.loading import load

    agent = load(out)
    assert agent.policy.model.action_space.shape == (1,)
    env = gym.make("HSBrakeFast-v0")
    agent.bind(env)
    obs = _braking_observation(env)
    targets, _ = agent.policy.predict(obs)
    assert targets.shape == (4,) and np.all(targets == targets[0])
    batch, _ = agent.policy.predict(np.stack([obs, obs]))
    assert batch.shape == (2, 4)
    np.testing.assert_allclose(batch[1], targets, rtol=1e-6, atol=1e-6)   # batch vs row: float32 rounding
    assert np.array_equal(agent.predict(obs)[0], load(out).bind(env).predict(obs)[0])


def test_linear_schedules_in_the_rl_zoo_notation():
    import pickle

    from agents.rl.recipe import LinearSchedule, schedule_from

    lr = schedule_from("learning_rate", "lin_3e-4")
    assert isinstance(lr, LinearSchedule) and lr(1.0) == 3e-4 and lr(0.5) == 1.5e-4 and lr(0.0) == 0.0
    assert pickle.loads(pickle.dumps(lr))(0.25) == lr(0.25)          # SB3 saves it with the model
    assert schedule_from("learning_rate", 1e-3) == 1e-3
    for bad in ("lin_", "lin_-1", "cosine_3e-4", "lin_3e-4_4e-4", "lin_3e-4_-1e-4", "lin_3e-4_1e-4_0", "lin_inf"):
        with pytest.raises(ValueError, match="learning_rate"):
            schedule_from("learning_rate", bad)
    # lin_X_Y over a run of n steps is lin_X over 2n stopped half way, when Y = X / 2
    half = schedule_from("learning_rate", "lin_3e-4_1.5e-4")
    assert half(1.0) == 3e-4 and half(0.0) == 1.5e-4 and repr(half) == "lin_0.0003_0.00015"
    for done in (0.0, 0.3, 0.7, 1.0):
        assert half(1.0 - done) == pytest.approx(lr(1.0 - done / 2), rel=1e-12)
    old = pickle.loads(pickle.dumps(lr))
    del old.__dict__["final"]                           # a schedule pickled before lin_X_Y: the class default
    assert old(0.5) == lr(0.5) and repr(old) == "lin_0.0003"


def test_feature_filter_is_a_first_order_low_pass_restarted_at_each_episode():
    from agents.rl.features import FeatureFilter

    filt = FeatureFilter({"time_constant_s": 0.05}, dt=0.01)
    alpha = 1.0 - np.exp(-0.2)
    x0, x1 = np.zeros((2, 3), np.float32), np.ones((2, 3), np.float32)
    out, state = filt.apply(x0, None, None)
    assert out.shape == (2, 6) and np.array_equal(out[:, 3:], x0)          # started at the first observation
    for _ in range(10):
        out, state = filt.apply(x1, state, np.array([False, False]))
    assert np.allclose(out[:, 3:], 1.0 - (1.0 - alpha) ** 10, rtol=1e-5)    # the step response, closed form
    assert np.array_equal(out[:, :3], x1)                                   # the raw copy passes unchanged
    out, state = filt.apply(2 * x1, state, np.array([True, False]))
    assert np.array_equal(out[0, 3:], 2 * x1[0]) and np.all(out[1, 3:] < 2.0)   # only row 0 restarts
    alone = FeatureFilter({"time_constant_s": 0.05, "keep_raw": False}, dt=0.01)
    assert alone.width(3) == 3 and alone.apply(x1, None, None)[0].shape == (2, 3)
    layout = {"a": slice(0, 1), "b": slice(1, 3)}
    part = FeatureFilter({"time_constant_s": 0.05, "drop_raw": ["b"]}, dt=0.01, structure=layout)
    out, _ = part.apply(np.array([[1.0, 2.0, 3.0]], np.float32), None, None)
    assert part.width(3) == 4 and np.array_equal(out[0], [1.0, 1.0, 2.0, 3.0])   # raw "a", then all filtered
    with pytest.raises(ValueError, match="drop_raw"):
        FeatureFilter({"time_constant_s": 0.05, "drop_raw": ["c"]}, dt=0.01, structure=layout)
    # drop: neither raw nor filtered; the state still filters every input
    from agents.rl.sb3_vec_env import filtered_structure

    x = np.array([[1.0, 2.0, 3.0]], np.float32)
    gone = FeatureFilter({"time_constant_s": [0.05, 0.5], "drop": ["a"]}, dt=0.01, structure=layout)
    out, state = gone.apply(x, None, None)
    assert gone.width(3) == 6 and np.array_equal(out[0], [2.0, 3.0] * 3) and state.shape == (1, 6)
    full = FeatureFilter({"time_constant_s": [0.05, 0.5]}, dt=0.01, structure=layout)
    ref, ref_state = full.apply(x, None, None)
    for k in range(5):                                    # the kept columns of the unselected filter, exactly
        out, state = gone.apply(x * k, state, None)
        ref, ref_state = full.apply(x * k, ref_state, None)
        assert np.array_equal(out, ref[:, [1, 2, 4, 5, 7, 8]])
    assert gone.space(__import__("gymnasium").spaces.Box(-1.0, 1.0, (3,))).shape == (6,)
    assert filtered_structure(layout, gone, 3) == {"b": slice(0, 2), "b@0.05": slice(2, 4), "b@0.5": slice(4, 6)}
    both = FeatureFilter({"time_constant_s": 0.05, "drop": ["a"], "drop_raw": ["b"]}, dt=0.01, structure=layout)
    assert both.width(3) == 2 and np.array_equal(both.apply(x, None, None)[0][0], [2.0, 3.0])
    assert filtered_structure(layout, both, 3) == {"b@0.05": slice(0, 2)}
    for bad in ({"drop": ["c"]}, {"drop": "a"}, {"drop": ["a", "b"]}):
        with pytest.raises(ValueError, match="feature_filter.drop"):
            FeatureFilter({"time_constant_s": 0.05, **bad}, dt=0.01, structure=layout)
    for bad, match in (({"time_constant_s": 0.0}, "time_constant_s"), ({"time_constant_s": float("nan")}, "time_constant_s"),
                       ({"time_constant_s": 0.05, "keep_raw": "yes"}, "keep_raw"), ({"tau": 0.05}, "feature_filter")):
        with pytest.raises(ValueError, match=match):
            FeatureFilter(bad, dt=0.01)


def test_feature_filter_with_several_time_constants_keeps_one_low_pass_copy_each():
    from agents.rl.features import FeatureFilter

    filt = FeatureFilter({"time_constant_s": [0.05, 0.5]}, dt=0.01)
    fast, slow = 1.0 - np.exp(-0.2), 1.0 - np.exp(-0.02)
    x1 = np.ones((2, 3), np.float32)
    out, state = filt.apply(np.zeros((2, 3), np.float32), None, None)
    assert filt.width(3) == 9 and out.shape == (2, 9) and state.shape == (2, 6)
    assert filt.space(__import__("gymnasium").spaces.Box(-1.0, 1.0, (3,))).shape == (9,)
    for _ in range(10):
        out, state = filt.apply(x1, state, None)
    assert np.array_equal(out[:, :3], x1)                                            # the raw inputs
    assert np.allclose(out[:, 3:6], 1.0 - (1.0 - fast) ** 10, rtol=1e-5)             # the 50 ms copy
    assert np.allclose(out[:, 6:], 1.0 - (1.0 - slow) ** 10, rtol=1e-5)              # the 0.5 s copy
    out, state = filt.apply(2 * x1, state, np.array([True, False]))
    assert np.array_equal(out[0, 3:], np.full(6, 2.0)) and np.all(out[1, 6:] < 0.3)  # row 0 restarts, both copies
    single = FeatureFilter({"time_constant_s": [0.05]}, dt=0.01)                     # a list of one: as a number
    plain = FeatureFilter({"time_constant_s": 0.05}, dt=0.01)
    a, sa = single.apply(x1, None, None)
    b, sb = plain.apply(x1, None, None)
    for _ in range(3):
        a, sa = single.apply(x1 * 0.5, sa, None)
        b, sb = plain.apply(x1 * 0.5, sb, None)
    assert np.array_equal(a, b)
    for bad in ([], [0.05, -1.0], [0.05] * 5, [0.05, True]):
        with pytest.raises(ValueError, match="time_constant_s"):
            FeatureFilter({"time_constant_s": bad}, dt=0.01)


def test_creep_saturation_spreads_the_creeps_that_matter_and_keeps_a_lock_next_to_a_slip():
    from agents.rl.features import check_saturation, creep_features
    from agents.rl.recipe import make_training_env

    layout = {"train_speed": slice(0, 1), "wheel_speed": slice(1, 5)}
    creep = np.array([0.0, 0.01, 0.1, 1.0])
    obs = np.concatenate([[0.5], 0.5 * (1.0 - creep)])[None]
    raw = creep_features(obs, layout, 0.46)
    assert np.allclose(raw, creep)
    soft = creep_features(obs, layout, 0.46, saturation=0.02)
    assert np.allclose(soft, creep / (creep + 0.02))                   # closed form: 1 % -> 1/3, 10 % -> 5/6
    assert soft[0, 3] - soft[0, 2] < 0.2 < soft[0, 2] - soft[0, 1]      # a lock sits next to a 10 % slip
    for bad in (0.0, -0.01, 2.0, float("nan"), True, "0.02"):
        with pytest.raises(ValueError, match="creep_saturation"):
            check_saturation(bad)
    with pytest.raises(ValueError, match="creep_saturation"):
        make_training_env("HSBrakeFast-v0", {"creep_saturation": 0.02}, seed=0, training=True)


def test_creep_floor_shows_a_wheel_stopping_just_before_the_train():
    """creep_floor_mps sets the denominator's floor: at 0.3 m/s a wheel slipping at 2.6 cm/s is at 8.7 %
    creep, which the default 1 m/s floor reads as 2.6 % (the slip velocity over 1 m/s)."""
    from agents.rl.features import check_floor, creep_features
    from agents.rl.recipe import make_training_env
    from agents.rl.sb3_vec_env import VecCreepFeatures

    layout = {"train_speed": slice(0, 1), "wheel_speed": slice(1, 5)}
    v, slip = 0.3, np.array([0.0, 0.026, 0.1, 0.3])                    # m/s
    obs = np.concatenate([[v], v - slip])[None] / 100.0                 # speeds over 100 m/s
    assert np.allclose(creep_features(obs, layout, 0.46), slip / 1.0)
    assert np.allclose(creep_features(obs, layout, 0.46, floor_mps=0.1), slip / v)
    fast = np.concatenate([[50.0], 50.0 * (1 - np.array([0.0, 0.01, 0.03, 1.0]))])[None] / 100.0
    assert np.array_equal(creep_features(fast, layout, 0.46), creep_features(fast, layout, 0.46, floor_mps=0.1))
    assert check_floor(None) == 1.0 and check_floor(0.1) == 0.1
    for bad in (0.0, -1.0, 20.0, float("inf"), True, "0.1"):
        with pytest.raises(ValueError, match="creep_floor_mps"):
            check_floor(bad)
    with pytest.raises(ValueError, match="creep_floor_mps"):
        make_training_env("HSBrakeFast-v0", {"creep_floor_mps": 0.1}, seed=0, training=True)
    venv = make_training_env("HSBrakeFast-v0", {"features": "creep", "creep_floor_mps": 0.1, "n_envs": 1}, seed=0,
                             training=True)
    creep_layer = venv
    while not isinstance(creep_layer, VecCreepFeatures):
        creep_layer = creep_layer.venv
    assert creep_layer.floor_mps == 0.1


def test_feature_filter_recipe_reloads_with_the_training_stacks_inputs(tmp_path):
    """The shipped agent saturates the creep features and filters them (two time constants) in its predict
    state exactly as VecCreepFeatures and VecFeatureFilter did in training."""
    out, stdout = _train(tmp_path, "learned", 512, "--set", "n_steps=64", "--set", "batch_size=64",
                         "--set", "n_envs=2", "--set", "protocol=null", "--set", "creep_saturation=0.02",
                         "--set", "feature_filter={time_constant_s: [0.05, 0.5]}", "--set", "creep_floor_mps=0.1")
    assert "trained learned" in stdout
    agent, venv, env, obs_t, obs = _replay_pair(out)
    assert agent.policy.creep_floor_mps == 0.1          # the reloaded agent reads the run's floor
    state = None
    for k in range(40):
        x, _ = agent.policy.transform(obs, None if state is None else state[1], np.array([k == 0]))
        assert np.allclose(x, obs_t[0], atol=1e-5), k
        policy_action, _ = agent.policy.model.predict(obs_t, deterministic=True)
        action, state = agent.predict(obs, state, np.array([k == 0]))
        obs_t, *_ = venv.step(policy_action)
        obs, *_ = env.step(action)
    # the 14 observations and 4 creeps, filtered at 50 ms and at 0.5 s
    assert state[1].shape == (1, 36) and agent.policy.filter.time_constants_s == (0.05, 0.5)


def test_the_shipped_sac_recipe_trains_end_to_end_through_the_protocol(tmp_path):
    """[HSBrake-v0][sac] of agents/rl/hyperparams.yml (version 1.2), a few hundred gradient steps on the full MEM env:
    the run decides every 100 ms, trains on the braking time (the env's time weight and speed potential, no
    distance weight), validates and tests through the protocol on the standard 10 ms env, and reloads as SAC
    held for ten control steps, with the recipe's linear actor and two 128 x 128 ReLU critics."""
    import torch
    from stable_baselines3 import SAC

    from agents.rl.actions import HeldAgent
    from agents.rl.loading import load

    out = tmp_path / "sac"
    cmd = [sys.executable, "train.py", "--algo", "sac", "--env", "HSBrake-v0", "--timesteps", "512", "--seed", "0",
           "--out", str(out), "--no-progress", "--set", "n_envs=4", "--set", "batch_size=64",
           "--set", "learning_starts=128", "--set", "protocol={eval_freq: 256, restore_rng: true, validation: 1, test: 1}"]
    res = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=900)
    assert res.returncode == 0, res.stderr[-3000:]
    assert "test: 1 held-out episodes" in res.stdout
    hyper = yaml.safe_load((out / "config.yml").read_text())["hyperparameters"]
    assert hyper["decision_interval_s"] == 0.1 and hyper["ent_coef"] == "auto_1e-5" and hyper["gamma"] == 0.96
    assert hyper["target_entropy"] == -4.0 and hyper["normalize"]["gamma"] == 0.96
    assert hyper["env_kwargs"]["lock_termination_deceleration_mps2"] == 2.5 and hyper["terminate_on_lock"] == 0.3
    assert hyper["shaping"] == {"deceleration_mps2": 2.5, "objective": "time"} and hyper["gradient_steps"] == 8
    from agents.rl.recipe import make_training_env

    venv = make_training_env("HSBrake-v0", hyper, 0, training=True, n_envs=1)
    assert venv.get_attr("lock_termination_deceleration_mps2") == [2.5] and venv.get_attr("terminate_on_lock") == [True]
    weights = venv.get_attr("weights")[0]
    assert weights["time"] == 1.0 and weights["distance"] == 0.0 and venv.get_attr("shaping_potential") == ["speed"]
    val = json.loads((out / "eval" / "validation.json").read_text())
    assert val["timesteps"][:2] == [256, 512] and val["best"] is not None
    agent = load(out / "eval" / val["best"]["model"])
    env = gym.make("HSBrake-v0")
    obs, _ = env.reset(seed=0)
    agent.bind(env)
    assert isinstance(agent, HeldAgent) and agent.repeat == 10 and isinstance(agent.policy.model, SAC)
    action, state = agent.predict(obs, None, np.array([True]))
    assert action.shape == (4,) and np.all(np.isfinite(action))
    assert agent.policy.model.ent_coef_optimizer is not None          # automatic, from its small start
    policy = agent.policy.model.policy
    assert len(policy.actor.latent_pi) == 0                           # linear actor: one affine map of the input
    assert len(policy.critic.q_networks) == 2
    for q_net in policy.critic.q_networks:
        assert [m.out_features for m in q_net if hasattr(m, "out_features")] == [128, 128, 1]
        assert any(isinstance(m, torch.nn.ReLU) for m in q_net)
    assert policy.critic.optimizer.defaults["fused"] is True


def test_the_shipped_ppo_recipe_trains_end_to_end_through_the_protocol(tmp_path):
    """[HSBrake-v0][ppo] of agents/rl/hyperparams.yml (version 1.4), a few rollouts on the full MEM env: the run
    records the recipe's floor and RNG restore, validates, tests the chosen checkpoint and reloads as a torque
    agent whose features use the floor, with the recipe's linear actor and 256 x 256 critic."""
    out = tmp_path / "ppo"
    cmd = [sys.executable, "train.py", "--algo", "ppo", "--env", "HSBrake-v0", "--timesteps", "512", "--seed", "0",
           "--out", str(out), "--no-progress", "--set", "n_envs=4", "--set", "batch_size=64",
           "--set", "protocol={eval_freq: 256, restore_rng: true, validation: 1, test: 1}"]
    res = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=900)
    assert res.returncode == 0, res.stderr[-3000:]
    assert "test: 1 held-out episodes" in res.stdout
    hyper = yaml.safe_load((out / "config.yml").read_text())["hyperparameters"]
    assert hyper["creep_floor_mps"] == 0.1 and hyper["protocol"]["restore_rng"] is True
    val = json.loads((out / "eval" / "validation.json").read_text())
    assert val["timesteps"][:2] == [256, 512] and val["best"] is not None
    from agents.rl.loading import load

    agent = load(out / "eval" / val["best"]["model"])
    env = gym.make("HSBrake-v0")
    obs, _ = env.reset(seed=0)
    action, _ = agent.bind(env).predict(obs, None, np.array([True]))
    assert action.shape == (4,) and np.all(np.isfinite(action)) and agent.creep_floor_mps == 0.1
    policy = agent.model.policy
    assert len(policy.mlp_extractor.policy_net) == 0 and agent._rowwise is not None
    assert [m.out_features for m in policy.mlp_extractor.value_net if hasattr(m, "out_features")] == [256, 256]


@pytest.mark.parametrize("policy_kwargs", [{"net_arch": [16, 16]}, {"net_arch": {"pi": [], "vf": [16]}},
                                           {"net_arch": [16], "activation_fn": "relu"}])
@pytest.mark.parametrize("algo", ["ppo", "sac"])
@pytest.mark.parametrize("use_sde", [False, True])
def test_rowwise_policy_is_batch_invariant_and_sb3s_action(policy_kwargs, algo, use_sde):
    """The evaluation's deterministic action (agents.rl.policy_net): a row's action is the same bits alone and in a
    batch of 64 (torch's is not), equal to SB3's deterministic predict to float32 rounding, clip or squash
    included (means pushed past both bounds); policies it does not cover keep SB3's predict (None)."""
    import torch
    from stable_baselines3 import PPO, SAC
    from stable_baselines3.common.policies import ActorCriticPolicy

    from agents.rl.policy_net import rowwise_policy
    from agents.rl.recipe import policy_kwargs_from

    env = gym.make("HSBrakeFast-v0")
    kwargs = policy_kwargs_from(dict(policy_kwargs))
    if algo == "ppo":
        model = PPO("MlpPolicy", env, use_sde=use_sde, policy_kwargs=kwargs, seed=0, device="cpu")
        last = model.policy.action_net
    else:
        arch = kwargs.pop("net_arch")
        kwargs["net_arch"] = arch["pi"] if isinstance(arch, dict) else arch
        model = SAC("MlpPolicy", env, use_sde=use_sde, policy_kwargs=kwargs, seed=0, device="cpu", buffer_size=100)
        last = [m for m in model.policy.actor.mu.modules() if isinstance(m, torch.nn.Linear)][0]
    with torch.no_grad():
        last.bias.copy_(torch.tensor([3.0, -3.0, 0.2, 0.0]))
    act = rowwise_policy(model)
    assert act is not None
    rows = np.random.default_rng(1).normal(0.0, 2.0, (64, env.observation_space.shape[0]))
    batch = act(rows.astype(np.float32))
    alone = np.concatenate([act(rows[i:i + 1]) for i in range(64)])
    assert batch.dtype == np.float32 and batch.shape == (64, 4)
    assert np.array_equal(batch, alone)
    sb3 = np.concatenate([model.predict(rows[i:i + 1].astype(np.float32), deterministic=True)[0] for i in range(64)])
    np.testing.assert_allclose(batch, sb3, rtol=0, atol=2e-6)
    assert batch.max() > 0.95 and batch.min() < -0.95       # (gSDE SAC clips its mean to +-2: tanh(2) = 0.964)
    if algo == "ppo":
        assert np.any(batch == 1.0) and np.any(batch == -1.0)
        assert rowwise_policy(PPO("MlpPolicy", env, use_sde=True, policy_kwargs={"squash_output": True}, seed=0,
                                  device="cpu")) is None

        class Subclass(ActorCriticPolicy):                   # a subclass's actor may differ
            pass

        assert rowwise_policy(PPO(Subclass, env, seed=0, device="cpu")) is None


def test_protocol_scoring_without_measurements_keeps_distance_locks_and_return():
    env = gym.make("HSBrakeFast-v0", initial_speed_mps=30.0, rail="wet")
    full = run_episode(env, SlipPI(), 3)
    lean = run_episode(env, SlipPI(), 3, measure=False)
    assert lean.braking_distance_m == full.braking_distance_m and lean.over_limit_pct == full.over_limit_pct
    assert lean.lock_time_s == full.lock_time_s and lean.episode_return == full.episode_return
    assert np.isnan(lean.max_creep) and np.isnan(lean.adhesion_utilisation) and full.max_creep > 0


def test_a_linear_policy_on_a_selected_input_reloads_with_the_training_stacks_inputs(tmp_path):
    """``feature_filter.drop`` takes whole parts out of the policy input (raw and filtered) and ``net_arch:
    {pi: []}`` makes the actor linear in what is left: the reloaded agent's input and actions replay the
    training stack's step by step, and its policy is one affine map of the 18 inputs."""
    out, stdout = _train(tmp_path, "ppo", 256, "--set", "n_steps=64", "--set", "batch_size=64",
                         "--set", "n_envs=2", "--set", "features=creep", "--set", "creep_saturation=0.02",
                         "--set", "feature_filter={time_constant_s: 0.05, drop: [wheel_speed, contact_force, deceleration]}",
                         "--set", "policy_kwargs={net_arch: {pi: [], vf: [16]}}", "--set", "use_sde=true")
    assert "trained ppo" in stdout
    agent, venv, env, obs_t, obs = _replay_pair(out)
    assert venv.observation_space.shape == (18,)
    assert set(agent.input_structure) == {"train_speed", "torque", "creep_estimate", "train_speed@0.05",
                                          "torque@0.05", "creep_estimate@0.05"}
    assert agent.model.policy.action_net.in_features == 18 and len(agent.model.policy.mlp_extractor.policy_net) == 0
    state = None
    for k in range(40):
        x, _ = agent.transform(obs, state, np.array([k == 0]))
        assert np.allclose(x, obs_t[0], atol=1e-5), k
        policy_action, _ = agent.model.predict(obs_t, deterministic=True)
        action, state = agent.predict(obs, state, np.array([k == 0]))
        assert np.allclose(action, policy_action[0], atol=1e-5), k
        obs_t, *_ = venv.step(policy_action)
        obs, *_ = env.step(action)

