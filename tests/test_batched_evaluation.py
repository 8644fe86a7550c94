"""The batched evaluation against the one-episode path, bit for bit: every episode of every agent stepped in one
vector env (per-env scenarios, autoreset disabled), the rule-based controllers vectorised, the policies evaluated
row by row, and the searches of many scenarios side by side."""

from __future__ import annotations

import dataclasses

import gymnasium as gym
import numpy as np
import pytest

import brake_env
from agents.baselines.controllers import (
    SlipPI, WheelSlideProtection, _episode_env_kwargs, best_creep_targets, creep_target_distances, lock_flags,
    optimal_constant_torque, optimal_constant_torques,
)
from agents.protocol.evaluation import env_config_for, evaluate_case, evaluate_cases_batched, run_episode, run_episodes
from brake_env.env_config import EnvConfig
from brake_env.vector_env import HSBrakeVectorEnv, batch_groups


def _same(a, b) -> list[str]:
    """The fields in which two EpisodeResults differ (NaN equal to NaN), series included."""
    ra, rb = a.row(), b.row()
    out = [k for k in ra if not (ra[k] == rb[k] or (ra[k] != ra[k] and rb[k] != rb[k]))]
    return out + (["series"] if a.series != b.series else [])


@pytest.fixture(autouse=True)
def _own_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("HSBRAKE_CACHE", str(tmp_path / "cache"))


AGENTS = ("constant:9000", "optimal-constant", "optimal-constant-dry", "wsp", "slip-pi", "creep-oracle", "ppo",
          "sac", "learned")


def test_the_batched_evaluation_repeats_every_agent_alone_bit_for_bit():
    """Nine agents (rule-based, scenario-aware, the shipped PPO, SAC and creep-target agents) on a dry rail and a
    change to wet, all 18 episodes in one batch: each equal to its own episode through gym.make."""
    cases = [{"agent_name": a, "env_id": "HSBrakeFast-v0", "env_kwargs": {"initial_speed_mps": 30.0, "rail": rail},
              "seed": 3} for rail in ("dry", "change") for a in AGENTS]
    batched = evaluate_cases_batched(cases)
    for case, res in zip(cases, batched):
        alone = evaluate_case(**case)
        assert _same(alone, res) == [], (case, _same(alone, res))
        assert res.agent == alone.agent and res.seed == 3
    assert len({r.braking_distance_m for r in batched}) > 12          # the agents and scenarios differ


def test_the_batched_evaluation_on_the_mem_track_and_mixed_tracks():
    """MEM and rigid cases in one call: two batches (one per track model), each episode as alone."""
    cases = [{"agent_name": a, "env_id": env_id, "env_kwargs": {"initial_speed_mps": 25.0, "rail": rail},
              "seed": 1} for env_id in ("HSBrake-v0", "HSBrakeFast-v0") for rail in ("wet", "change")
             for a in ("wsp", "ppo")]
    configs = [env_config_for(c["env_id"], c["env_kwargs"]) for c in cases]
    assert batch_groups(configs) == [[0, 1, 2, 3], [4, 5, 6, 7]]
    seen = []
    batched = evaluate_cases_batched(cases, on_result=lambda i, r: seen.append(i))
    assert sorted(seen) == list(range(len(cases)))
    for case, res in zip(cases, batched):
        assert _same(evaluate_case(**case), res) == []


def test_an_agent_predicts_once_per_control_step_for_all_its_episodes():
    calls = []
    agent = SlipPI()
    predict = agent.predict

    def counting(obs, *args, **kwargs):
        calls.append(obs.shape[0])
        return predict(obs, *args, **kwargs)

    agent.predict = counting
    configs = [env_config_for("HSBrakeFast-v0", {"initial_speed_mps": v}) for v in (20.0, 30.0, 40.0)]
    results = run_episodes([(agent, c, 0) for c in configs])
    steps = [round(r.braking_time_s / 0.01) for r in results]
    assert set(calls) == {3} and abs(len(calls) - max(steps)) <= 2     # one call per step while any episode runs


def test_controllers_are_row_by_row():
    """A controller's actions for a row are the same bits alone and in a batch, over a whole random history."""
    env = gym.make("HSBrakeFast-v0").unwrapped
    rng = np.random.default_rng(0)
    obs = rng.uniform(0.0, 1.0, (60, 8, env.observation_space.shape[0])).astype(np.float32)
    for agent_cls in (WheelSlideProtection, SlipPI):
        batch, single = agent_cls().bind(env), [agent_cls().bind(env) for _ in range(8)]
        state, states = None, [None] * 8
        for t in range(60):
            start = np.full(8, t == 0)
            acts, state = batch.predict(obs[t], state, start)
            for i in range(8):
                a, states[i] = single[i].predict(obs[t, i], states[i], np.array([t == 0]))
                assert np.array_equal(a, acts[i])


def _old_optimal_torque(scenario, tolerance_nm=10.0, high_nm=25e3, k=2):
    """The one-scenario multi-section search as it was written before the searches were batched."""
    lo, hi = 0.0, float(high_nm)
    if not lock_flags(scenario, [hi])[0]:
        return hi
    while hi - lo > tolerance_nm:
        trial = lo + (hi - lo) * np.arange(1, k + 1) / (k + 1)
        flags = lock_flags(scenario, trial)
        first = int(np.argmax(flags)) if flags.any() else k
        lo = trial[first - 1] if first > 0 else lo
        hi = trial[first] if first < k else hi
    return float(lo)


def test_the_batched_torque_searches_equal_one_search_at_a_time():
    scenarios = [brake_env.build_scenario(v, rail, "rigid", irregularity="smooth")
                 for v, rail in ((30.0, "dry"), (40.0, "wet"), (25.0, "wet"))]
    scenarios.append(brake_env.build_scenario(30.0, "dry", "rigid", irregularity="smooth"))     # a repeat
    batched = optimal_constant_torques(scenarios, use_cache=False)
    assert batched == [_old_optimal_torque(sc) for sc in scenarios]
    assert batched[0] == batched[3] and optimal_constant_torque(scenarios[1], use_cache=False) == batched[1]
    assert optimal_constant_torques(scenarios[:1], high_nm=1000.0, use_cache=False) == [1000.0]   # never locks
    with pytest.raises(ValueError, match="points"):
        optimal_constant_torques(scenarios, points=0)


def _old_creep_search(env, lo=0.004, hi=0.12, points=8, rounds=3):
    """The one-scenario creep-target search as it was before the batching (no runs cut short)."""
    kwargs = _episode_env_kwargs(env)
    grid = np.geomspace(lo, hi, points)
    best_t, best_d = None, np.inf
    for _ in range(rounds):
        dist, locked = creep_target_distances(kwargs, grid)
        score = np.where(locked > 0.0, np.inf, dist)
        k = int(np.argmin(score))
        if score[k] < best_d:
            best_t, best_d = float(grid[k]), float(score[k])
        if not np.isfinite(score[k]):
            break
        ratio = grid[1] / grid[0]
        grid = np.geomspace(grid[k] / ratio, grid[k] * ratio, points)
    return float(lo) if best_t is None else best_t


def test_the_batched_creep_searches_with_runs_cut_short_equal_the_full_search():
    envs = []
    for v, rail in ((30.0, "dry"), (35.0, "wet"), (30.0, "change")):
        env = gym.make("HSBrakeFast-v0", initial_speed_mps=v, rail=rail)
        env.reset(seed=2)
        envs.append(env)
    assert best_creep_targets(envs, use_cache=False) == [_old_creep_search(e) for e in envs]


def test_vector_env_with_per_env_scenarios_and_autoreset_disabled():
    base = EnvConfig().replace(track="rigid", irregularity="smooth")
    configs = [base.replace(initial_speed_mps=v, rail=r) for v, r in ((15.0, "dry"), (30.0, "wet"), (20.0, "dry"))]
    venv = HSBrakeVectorEnv(configs=configs, autoreset_mode="disabled")
    singles = [brake_env.env.HSBrakeEnv(c) for c in configs]
    obs, _ = venv.reset(seed=[4, 5, 6])
    for i, env in enumerate(singles):
        assert np.array_equal(env.reset(seed=4 + i)[0], obs[i])
    action = np.full((3, 4), -0.2, dtype=np.float32)
    ended = np.zeros(3, dtype=bool)
    venv.retire(np.array([False, False, True]))            # env 2 ends now, without a step
    for _ in range(3000):
        before = obs.copy()
        obs, rew, term, trunc, infos = venv.step(action)
        for i, env in enumerate(singles):
            if i == 2:
                assert np.array_equal(obs[i], before[i]) and rew[i] == 0.0 and not infos["_speed_mps"][i]
                continue
            if ended[i]:
                assert np.array_equal(obs[i], before[i]) and rew[i] == 0.0 and not (term[i] or trunc[i])
                assert not infos.get("_speed_mps", np.zeros(3, bool))[i]
                continue
            o, r, te, tr, info = env.step(action[i])
            assert np.array_equal(o, obs[i]) and r == rew[i] and te == term[i] and info["speed_mps"] == infos["speed_mps"][i]
            if te or tr:
                assert "braking" in info and infos["_braking"][i]
                ended[i] = True
        if ended[:2].all():
            break
    assert ended[:2].all()
    obs2, _, _, _, infos = venv.step(action)              # every episode over: nothing moves
    assert np.array_equal(obs2, obs) and infos == {}
    venv.reset(seed=[0, 1, 2], options={"reset_mask": np.array([True, False, False])})
    assert venv.step(action)[4]["_speed_mps"].tolist() == [True, False, False]


def test_vector_env_configs_are_checked():
    base = EnvConfig().replace(track="rigid")
    with pytest.raises(ValueError, match=r"configs\[1\] differs from configs\[0\] in \['reward'\]"):
        HSBrakeVectorEnv(configs=[base, base.replace(lock_weight=2.0)])
    with pytest.raises(ValueError, match="one track model"):
        HSBrakeVectorEnv(configs=[base, base.replace(track="mem")])
    with pytest.raises(ValueError, match="give one or the other"):
        HSBrakeVectorEnv(configs=[base], rail="wet")
    with pytest.raises(ValueError, match="must be an EnvConfig"):
        HSBrakeVectorEnv(configs=[{"rail": "wet"}])
    with pytest.raises(ValueError, match="retire"):
        HSBrakeVectorEnv(num_envs=1, track="rigid").retire(np.array([True]))
    assert batch_groups([base, base.replace(track="mem"), base.replace(rail="wet"),
                         dataclasses.replace(base, reward=base.reward)]) == [[0, 2, 3], [1]]
    with pytest.raises(ValueError, match="not an HSBrake id"):
        env_config_for("CartPole-v1")


def test_the_batched_peak_adhesion_equals_the_numpy_grid():
    """limits.PeakAdhesionBatch (one compiled loop over padded rail tables) against PeakAdhesion (numpy) on dry, wet
    and a change of rail, with unloaded wheels and speeds down to 0, to rounding."""
    from brake_env.limits import PeakAdhesion, PeakAdhesionBatch

    env = gym.make("HSBrake-v0", rail="change")
    env.reset(seed=1)
    scenarios = [brake_env.build_scenario(70.0, r, "rigid") for r in ("dry", "wet")] + [env.unwrapped.simulator.scenario]
    batch = PeakAdhesionBatch(scenarios)
    rng = np.random.default_rng(0)
    for _ in range(50):
        index = rng.integers(0, 3, 5)
        v, fc, travel = rng.uniform(0.0, 90.0, 5), rng.uniform(0.0, 2e5, (5, 4)), rng.uniform(0.0, 800.0, 5)
        fc[0, 1] = 0.0
        out = batch(index, v, fc, travel)
        for j in range(5):
            ref = PeakAdhesion(scenarios[index[j]])(v[j], fc[j], travel[j])
            np.testing.assert_allclose(out[j], ref, rtol=1e-14, atol=1e-9)
        assert out[0, 1] == 0.0


def test_stopping_at_the_first_slide_keeps_every_validation_figure():
    """run_episodes(stop_on_slide=True), as the protocol's validation runs: a stop that slides ends at its first
    slide, failed with eta 0 as in the full run, and every other stop is the full run's, bit for bit; the
    validation figures (over the limit, eta, slid) are the full run's."""
    from agents.baselines.controllers import ConstantTorque
    from agents.protocol.scores import failed, slid
    from agents.protocol.suites import Case
    from agents.protocol.validation import evaluate_cases

    cases = [Case("wet", {"initial_speed_mps": 20.0, "rail": "wet", "track": "rigid"}, 7),
             Case("dry", {"initial_speed_mps": 20.0, "rail": "dry", "track": "rigid"}, 8)]
    seen_slide = False
    for agent in (ConstantTorque(25e3), SlipPI()):
        episodes = [(agent, env_config_for("HSBrake-v0", c.env), c.seed) for c in cases]
        full = run_episodes(episodes, record_every=10**9, measure=False)
        short = run_episodes(episodes, record_every=10**9, measure=False, stop_on_slide=True)
        for f, s in zip(full, short):
            assert (failed(f), slid(f), f.eta) == (failed(s), slid(s), s.eta)
            if not slid(f):
                assert _same(f, s) == []
            else:
                assert not s.stopped and s.braking_time_s is None and f.stopped
        figures = evaluate_cases(agent, cases, "HSBrake-v0")
        expected = {"over_limit_pct": [[None if failed(r) else r.over_limit_pct] for r in full],
                    "eta": [[r.eta] for r in full], "slid": [[slid(r)] for r in full]}
        assert {k: figures[k] for k in expected} == expected
        seen_slide = seen_slide or any(slid(r) for r in full)
    assert seen_slide                                   # the full torque slides: the short path was exercised
