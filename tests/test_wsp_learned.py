"""The learned WSP's parametrisation (agents/rl/wsp_actions.py): a 2 % target is slip-pi-valves exactly, the training
wrapper shows the policy what the shipped agent shows it (across episode ends), and recipes that mix it with the
torque features are refused."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import brake_env  # noqa: F401
from agents.baselines.wsp_valves import SlipPIValves
from agents.rl.actions import CREEP_TARGET_MAX
from agents.rl.wsp_actions import LOOP_COLUMNS, VecWSPCreepTargets, WSPCreepTargetAgent, with_loop_columns

QUICK = {"track": "rigid", "irregularity": "smooth"}
TWO_PERCENT = 0.02 / (0.5 * CREEP_TARGET_MAX) - 1.0         # the action whose target is slip-pi's 2 %


class Scripted:
    """A stand-in policy: records what it is shown and answers a fixed function of the step count."""

    name = "scripted"

    def __init__(self) -> None:
        self.inputs: list[np.ndarray] = []

    def bind(self, env):
        return self

    def action(self, k: int, n: int) -> np.ndarray:
        return np.tile(np.array([np.sin(0.05 * k), 0.0, 0.2 * np.cos(0.03 * k), -0.3], np.float32), (n, 1))

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        k = 0 if state is None else state
        self.inputs.append(np.array(obs, copy=True))
        return self.action(k, obs.shape[0]), k + 1


def test_a_two_percent_target_is_slip_pi_valves():
    env = gym.make("HSBrakeWSP-v0", **QUICK, rail="low", initial_speed_mps=20.0)

    class TwoPercent(Scripted):
        def action(self, k, n):
            return np.full((n, 4), TWO_PERCENT, np.float32)

    learned, baseline = WSPCreepTargetAgent(TwoPercent()).bind(env), SlipPIValves().bind(env)
    obs, _ = env.reset(seed=3)
    sl, sb, start, steps = None, None, True, 0
    while True:
        a, sl = learned.predict(obs, sl, np.array([start]))
        b, sb = baseline.predict(obs, sb, np.array([start]))
        start = False
        np.testing.assert_array_equal(a, b)
        assert a.dtype == np.int64
        obs, _, terminated, truncated, _ = env.step(a)
        steps += 1
        if terminated or truncated:
            break
    assert terminated and steps > 100


def test_the_training_wrapper_shows_the_policy_what_the_agent_shows_it_across_episode_ends():
    """Two envs of short stops stepped past their ends through VecWSPCreepTargets, against the shipped agent's loop
    on the same episodes one by one: the same policy inputs (the terminal observation's too) and the same valves."""
    from agents.rl.sb3_vec_env import make_batched_vec_env

    kwargs = {**QUICK, "rail": "low", "initial_speed_mps": 6.0}
    venv = VecWSPCreepTargets(make_batched_vec_env("HSBrakeWSP-v0", 2, seed=11, env_kwargs=kwargs), 0.02)
    assert venv.observation_space.shape == (13 + sum(w for _, w, _, _ in LOOP_COLUMNS),)
    assert venv.structure == with_loop_columns(dict(venv.get_attr("observation_structure", [0])[0]), 13)
    script = Scripted()
    obs = venv.reset()
    seen: list[list[np.ndarray]] = [[obs[0]], [obs[1]]]
    ended = [[], []]
    k = [0, 0]
    for _ in range(6000):
        actions = np.stack([script.action(k[i], 1)[0] for i in range(2)])
        obs, _, dones, infos = venv.step(actions)
        for i in range(2):
            k[i] += 1
            if dones[i]:
                seen[i].append(infos[i]["terminal_observation"])
                ended[i].append(len(seen[i]))
                k[i] = 0
            seen[i].append(obs[i])
        if all(len(e) >= 2 for e in ended):
            break
    assert all(len(e) >= 2 for e in ended), "both envs should end two episodes"
    env = gym.make("HSBrakeWSP-v0", **kwargs)
    for i in range(2):
        seed = 11 + i
        rows = seen[i]
        first = 0
        for episode in range(2):
            policy = Scripted()
            agent = WSPCreepTargetAgent(policy, 0.02).bind(env)
            o, _ = env.reset(seed=seed if episode == 0 else None)
            state, start = None, True
            while True:
                a, state = agent.predict(o, state, np.array([start]))
                start = False
                o, _, terminated, truncated, _ = env.step(a)
                if terminated or truncated:
                    agent.predict(o, state, np.array([False]))       # the terminal observation's policy input
                    break
            got = np.concatenate(policy.inputs)
            want = np.stack(rows[first:ended[i][episode]])
            np.testing.assert_array_equal(got, want)
            first = ended[i][episode]


def test_held_targets_train_on_what_the_held_agent_sees_and_the_loop_runs_every_step():
    """decision_interval_s = 50 ms on a 10 ms env: the training wrapper asks for targets every 5 steps and sums the
    rewards of the hold; the shipped agent, stepping the same first episode one control step at a time, asks its
    policy at the same steps with the same inputs, and its episode's rewards are the transitions' rewards."""
    from agents.rl.sb3_vec_env import make_batched_vec_env

    kwargs = {**QUICK, "rail": "low", "initial_speed_mps": 6.0}
    venv = VecWSPCreepTargets(make_batched_vec_env("HSBrakeWSP-v0", 2, seed=11, env_kwargs=kwargs), 0.02, 0.05)
    assert venv.repeat == 5
    script = Scripted()
    obs = venv.reset()
    seen: list[list[np.ndarray]] = [[obs[0]], [obs[1]]]
    returns, done_at = [0.0, 0.0], [None, None]
    k = 0
    while None in done_at:
        obs, rewards, dones, infos = venv.step(script.action(k, 2))
        k += 1
        for i in range(2):
            if done_at[i] is None:
                returns[i] += float(rewards[i])
                if dones[i]:
                    done_at[i] = k
                    seen[i].append(infos[i]["terminal_observation"])
                else:
                    seen[i].append(obs[i])
        assert k < 2000
    env = gym.make("HSBrakeWSP-v0", **kwargs)
    for i in range(2):
        policy = Scripted()
        agent = WSPCreepTargetAgent(policy, 0.02, 0.05).bind(env)
        o, _ = env.reset(seed=11 + i)
        state, start, total, steps = None, True, 0.0, 0
        while True:
            a, state = agent.predict(o, state, np.array([start]))
            start = False
            o, r, terminated, truncated, _ = env.step(a)
            total, steps = total + r, steps + 1
            if terminated or truncated:
                break
        assert len(policy.inputs) == done_at[i] == -(-steps // 5)      # one decision per 5 steps
        np.testing.assert_array_equal(np.concatenate(policy.inputs), np.stack(seen[i][:done_at[i]]))
        assert returns[i] == pytest.approx(total, rel=1e-5)
    with pytest.raises(ValueError, match="decision_interval_s = 0.015 is not a whole number"):
        WSPCreepTargetAgent(Scripted(), 0.02, 0.015).bind(env)


def test_the_loop_columns_and_the_recipe_checks():
    from agents.rl.recipe import make_training_env

    env = gym.make("HSBrakeWSP-v0", **QUICK)
    agent = WSPCreepTargetAgent(Scripted(), None).bind(env)
    obs, _ = env.reset(seed=0)
    _, (memory, _) = agent.predict(obs, None, np.array([True]))
    structure = with_loop_columns(env.unwrapped.observation_structure, 13)
    assert structure["estimated_speed"] == slice(13, 14) and structure["loop_torque"] == slice(18, 22)
    assert memory["est_v"][0] == pytest.approx(env.unwrapped.decode_observation(obs[None])["wheel_speed_rad_s"].max()
                                               * env.unwrapped.wheel_radius_m)
    with pytest.raises(ValueError, match="drives HSBrakeWSP-v0's valves"):
        WSPCreepTargetAgent(Scripted()).bind(gym.make("HSBrake-v0"))
    cfg = {"action": "wsp_creep_target", "features": "creep", "n_envs": 1}
    with pytest.raises(ValueError, match="appends its own creep estimates"):
        make_training_env("HSBrakeWSP-v0", cfg, seed=0, training=True)
    with pytest.raises(ValueError, match="not a WSP env"):
        make_training_env("HSBrake-v0", {"action": "wsp_creep_target", "n_envs": 1}, seed=0, training=True)
    from agents.rl.wsp_actions import WSPCreepLoop

    cyl = env.unwrapped._cyl_params
    ranged = WSPCreepLoop(cyl, 0.01, 0.46, None, [0.01, 0.04])
    np.testing.assert_allclose(ranged.targets(np.array([[-1.0, 0.0, 1.0, 3.0]])), [[0.01, 0.025, 0.04, 0.04]])
    assert ranged.action_of(0.02) == pytest.approx(-1.0 / 3.0)
    plain = WSPCreepLoop(cyl, 0.01, 0.46)
    np.testing.assert_array_equal(plain.targets(np.full((1, 4), TWO_PERCENT)), np.full((1, 4), 0.02))
    for bad in ([0.04, 0.01], [0.01], [-0.01, 0.04], [0.01, 0.6], "wide"):
        with pytest.raises(ValueError, match="creep_target_range = .* is outside the allowed range"):
            WSPCreepLoop(cyl, 0.01, 0.46, None, bad)
    with pytest.raises(ValueError, match="is for action 'wsp_creep_target'"):
        make_training_env("HSBrakeWSP-v0", {"creep_target_range": [0.01, 0.04]}, seed=0, training=True)
    with pytest.raises(ValueError, match="takes no feature_filter"):
        make_training_env("HSBrakeWSP-v0", {"action": "wsp_creep_target", "decision_interval_s": 0.1,
                                            "feature_filter": {"time_constant_s": 0.05}}, seed=0, training=True)


@pytest.mark.slow
@pytest.mark.parametrize("algo", ["learned", "sac"])
def test_the_wsp_recipes_train_end_to_end_and_reload_as_valve_agents(tmp_path, algo):
    """[HSBrakeWSP-v0][learned] (the shipped learned WSP's recipe) and [HSBrakeWSP-v0][sac], a few hundred steps on
    the full env: the run validates on wsp-validation@1 and reloads as a valve agent whose loop is slip-pi-valves'
    (its hold band), speaking int64 valve commands the env accepts."""
    import json
    import subprocess
    import sys
    from pathlib import Path

    from agents.baselines.wsp_valves import HOLD_BAND_BAR
    from agents.rl.loading import load

    root = Path(__file__).resolve().parents[1]
    out = tmp_path / algo
    extra = ["--set", "batch_size=64", "--set", "learning_starts=128"] if algo == "sac" else ["--set", "n_steps=32",
                                                                                               "--set", "batch_size=64"]
    cmd = [sys.executable, "train.py", "--algo", algo, "--env", "HSBrakeWSP-v0", "--timesteps", "512", "--seed", "0",
           "--out", str(out), "--no-progress", "--set", "n_envs=4", *extra,
           "--set", "protocol={eval_freq: 256, suite: wsp-validation@1, validation: 1, restore_rng: true}"]
    res = subprocess.run(cmd, cwd=root, capture_output=True, text=True, timeout=1200)
    assert res.returncode == 0, res.stderr[-3000:]
    val = json.loads((out / "eval" / "validation.json").read_text())
    assert val["suite"] == "wsp-validation@1" and val["best"] is not None and len(val["eta"][0]) == 1
    agent = load(out)
    env = gym.make("HSBrakeWSP-v0", **QUICK, initial_speed_mps=20.0)
    agent.bind(env)
    assert isinstance(agent, WSPCreepTargetAgent) and agent.loop.loop.band == HOLD_BAND_BAR
    if algo == "sac":                 # its decisions held for 100 ms, its targets in [0.5 %, 6 %]
        assert agent.repeat == 10 and agent.loop.target_range == (0.005, 0.06)
    obs, _ = env.reset(seed=0)
    state, start = None, True
    for _ in range(20):
        action, state = agent.predict(obs, state, np.array([start]))
        start = False
        assert action.dtype == np.int64 and env.action_space.contains(action)
        obs, *_ = env.step(action)
