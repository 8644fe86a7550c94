"""The benchmark command: a named agent, a run folder and a policy written outside the project, scored in one
batch per agent with the scores of one episode at a time, bit for bit; the README's outside-policy example runs."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import brake_env  # noqa: F401
from agents.benchmark import OutsidePolicy, benchmark, load_outside_policy, resolve_agent
from agents.protocol.evaluation import run_episode
from agents.protocol.scores import episode_eta
from agents.protocol.suites import Case, Suite

ROOT = Path(__file__).resolve().parents[1]
RUN = "agents/policies/learned/seed_1"          # a run folder with a protocol-chosen checkpoint


def _readme_policy() -> str:
    """The README's example of a policy written outside the project (the python block after its marker)."""
    text = (ROOT / "README.md").read_text()
    block = re.search(r"<!-- outside-policy -->\s*```python\n(.*?)```", text, re.S)
    assert block, "README.md: the outside-policy example is missing"
    return block.group(1)


SMALL = Suite("small", 1, "HSBrake-v0", tuple(
    Case(group=g, env={"initial_speed_mps": v, "rail": r, "irregularity": "random"}, seed=1_500_000_000 + k)
    for k, (g, v, r) in enumerate([("30 m/s dry", 30.0, "dry"), ("30 m/s dry", 30.0, "dry"),
                                   ("25 m/s change", 25.0, "change"), ("25 m/s change", 25.0, "change")])),
    "a small suite for the tests")


def _one_at_a_time(agent, suite):
    etas = []
    for case in suite.cases:
        env = gym.make(suite.env_id, **case.env)
        try:
            etas.append(episode_eta(run_episode(env, agent, case.seed, record_every=10**9, measure=False)))
        finally:
            env.close()
    return etas


def test_the_benchmark_scores_a_named_agent_a_run_folder_and_an_outside_policy_as_one_episode_at_a_time(tmp_path,
                                                                                                        monkeypatch):
    (tmp_path / "outside_policy.py").write_text(_readme_policy())
    monkeypatch.chdir(tmp_path)
    monkeypatch.syspath_prepend(str(tmp_path))
    specs = ["slip-pi", str(ROOT / RUN), "outside_policy:SlipLimiter"]
    report = benchmark(specs, SMALL, reps=200)
    assert report["suite"] == "small@1" and [r["agent"] for r in report["agents"]] == specs
    for spec, row in zip(specs, report["agents"]):
        batched = [e["eta"] for e in row["episodes"]]
        assert batched == _one_at_a_time(resolve_agent(spec).agent, SMALL), spec      # bit for bit
        assert row["iqm_eta"] <= 1.0 and 0.0 <= row["failure_rate"] <= 1.0
        assert set(row["group_mean_eta"]) == {"30 m/s dry", "25 m/s change"}
    assert "protocol-chosen checkpoint eval/model_100352_steps.zip" in report["agents"][1]["means"]
    assert report["agents"][0]["iqm_eta"] > 0.85          # slip-pi stops near the limit


def test_an_outside_policy_is_checked_and_named(tmp_path, monkeypatch):
    (tmp_path / "bad_policies.py").write_text(
        "import numpy as np\n"
        "def nan_policy(obs):\n    return np.full((len(obs), 4), np.nan)\n"
        "def short_policy(obs):\n    return np.zeros((len(obs), 3))\n"
        "class Sb3Like:\n    def predict(self, obs, state=None, episode_start=None, deterministic=True):\n"
        "        return np.zeros((len(obs), 4), dtype=np.float32), state\n")
    monkeypatch.chdir(tmp_path)
    monkeypatch.syspath_prepend(str(tmp_path))
    obs = np.zeros((3, 14), dtype=np.float32)
    with pytest.raises(ValueError, match="'bad_policies:nan_policy': returned a NaN or infinite action"):
        load_outside_policy("bad_policies:nan_policy").predict(obs)
    with pytest.raises(ValueError, match=r"returned actions of shape \(3, 3\) for 3 observations"):
        load_outside_policy("bad_policies:short_policy").predict(obs)
    actions, _ = load_outside_policy("bad_policies:Sb3Like").predict(obs)     # a class is built once
    assert actions.shape == (3, 4)
    with pytest.raises(ValueError, match="cannot import 'no_such_module'"):
        load_outside_policy("no_such_module:policy")
    with pytest.raises(ValueError, match="has no attribute 'missing'"):
        load_outside_policy("bad_policies:missing")
    with pytest.raises(ValueError, match="has no predict"):
        OutsidePolicy(42, "x")


def test_the_benchmark_command_prints_the_table_and_writes_json(tmp_path):
    (tmp_path / "outside_policy.py").write_text(_readme_policy())
    out = tmp_path / "out"
    res = subprocess.run([sys.executable, "-m", "agents.benchmark", "slip-pi", "outside_policy:SlipLimiter",
                          "--suite", "validation@1", "--out", str(out), "--reps", "200"],
                         cwd=tmp_path, capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr
    assert "suite validation@1 (6 episodes" in res.stdout and "IQM eta" in res.stdout
    assert "outside_policy:SlipLimiter: a policy of your own" in res.stdout
    report = json.loads((out / "validation@1.json").read_text())
    assert {r["agent"] for r in report["agents"]} == {"slip-pi", "outside_policy:SlipLimiter"}
    assert all(len(r["episodes"]) == 6 for r in report["agents"])
    bad = subprocess.run([sys.executable, "-m", "agents.benchmark", "slip-pi", "--suite", "nope"], cwd=tmp_path,
                         capture_output=True, text=True, timeout=120)
    assert bad.returncode != 0 and "--suite: suite = 'nope': unknown" in bad.stderr
