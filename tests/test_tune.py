"""agents.training.tuning: the Optuna search's parameter specs, how a trial's values reach train.py, and a two-trial study
run end to end through the protocol."""

import csv
import json
import math
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from agents.training.tuning import Param, apply_params, parse_param, set_options, validation_progress

ROOT = Path(__file__).resolve().parents[1]


def test_parameter_specs_parse_into_ranges_and_choices():
    assert parse_param("learning_rate=log:1e-5:1e-3") == Param("learning_rate", "log", 1e-5, 1e-3)
    assert parse_param("gamma=float:0.95:0.999") == Param("gamma", "float", 0.95, 0.999)
    assert parse_param("n_epochs=int:3:10") == Param("n_epochs", "int", 3, 10)
    p = parse_param("policy_kwargs.net_arch=cat:[64],[128, 128]")
    assert p.name == "policy_kwargs.net_arch" and p.kind == "cat"
    assert p.choices == ([64], [128, 128]) and p.shown() == ["[64]", "[128, 128]"]   # commas inside brackets kept
    q = parse_param("n_steps=cat:32,64,128")
    assert q.choices == (32, 64, 128) and q.shown() == [32, 64, 128] and q.value(64) == 64
    r = parse_param("feature_filter=cat:{time_constant_s: 0.05},null")
    assert r.choices == ({"time_constant_s": 0.05}, None)
    assert r.shown() == ["{time_constant_s: 0.05}", None] and r.value("{time_constant_s: 0.05}") == r.choices[0]


@pytest.mark.parametrize("text, message", [
    ("learning_rate", "expected NAME=KIND:SPEC"),
    ("=log:1e-5:1e-3", "expected NAME=KIND:SPEC"),
    ("a..b=float:0:1", "expected NAME=KIND:SPEC"),
    ("gamma=uniform:0.9:0.99", "kind 'uniform' must be one of"),
    ("gamma=float:0.99:0.9", "LOW = 0.99 must be finite and below HIGH = 0.9"),
    ("gamma=float:0.9", "float expects LOW:HIGH"),
    ("gamma=float:0.9:nan", "must be finite"),
    ("learning_rate=log:0:1e-3", "needs LOW > 0, got 0.0"),
    ("n_steps=int:32:6.5", "are not integers"),
    ("n_steps=cat:32", "needs at least 2 choices"),
])
def test_bad_parameter_specs_are_refused_naming_the_parameter(text, message):
    with pytest.raises(ValueError, match="--param") as err:
        parse_param(text)
    assert message in str(err.value)


def test_a_trial_sets_nested_keys_and_reaches_train_py_as_whole_top_level_values():
    recipe = {"learning_rate": 3e-4, "policy_kwargs": {"net_arch": [64, 64], "log_std_init": -2.0}, "n_envs": 32}
    cfg = apply_params(recipe, {"policy_kwargs.log_std_init": -2.5, "learning_rate": 1e-4})
    assert cfg["policy_kwargs"] == {"net_arch": [64, 64], "log_std_init": -2.5} and cfg["learning_rate"] == 1e-4
    assert recipe["policy_kwargs"]["log_std_init"] == -2.0                 # the recipe itself is untouched
    options = set_options(recipe, cfg)
    assert options[0::2] == ["--set", "--set"]
    decoded = {o.split("=", 1)[0]: yaml.safe_load(o.split("=", 1)[1]) for o in options[1::2]}
    assert decoded == {"learning_rate": 1e-4, "policy_kwargs": cfg["policy_kwargs"]}
    with pytest.raises(ValueError, match="the recipe's n_envs is 32, not a mapping"):
        apply_params(recipe, {"n_envs.x": 1})
    with pytest.raises(ValueError, match="the recipe's normalize is None"):
        apply_params(recipe, {"normalize.gamma": 0.99})


def test_validation_progress_reads_a_growing_curve_and_scores_a_failed_stop_as_inf(tmp_path):
    assert validation_progress(tmp_path) == []
    (tmp_path / "eval").mkdir()
    (tmp_path / "eval" / "validation.json").write_text("{")               # being written
    assert validation_progress(tmp_path) == []
    (tmp_path / "eval" / "validation.json").write_text(json.dumps(
        {"timesteps": [100, 200], "over_limit_pct": [[10.0, 20.0], [5.0, None]], "best": None}))
    assert validation_progress(tmp_path) == [(100, 15.0), (200, math.inf)]


def test_a_study_without_protocol_or_with_bad_counts_is_refused_before_training(tmp_path):
    base = [sys.executable, "-m", "agents.training.tuning", "--algo", "learned", "--env", "HSBrake-v0", "--out",
            str(tmp_path / "study"), "--param", "learning_rate=log:1e-4:1e-3"]
    res = subprocess.run([*base, "--timesteps", "256", "--trials", "1", "--set", "protocol=null"], cwd=ROOT,
                         capture_output=True, text=True, timeout=120)
    assert res.returncode != 0 and "has no protocol" in res.stderr
    res = subprocess.run([*base, "--timesteps", "0", "--trials", "1"], cwd=ROOT, capture_output=True, text=True,
                         timeout=120)
    assert res.returncode != 0 and "--timesteps = 0: must be at least 1" in res.stderr
    res = subprocess.run([*base, "--timesteps", "256", "--trials", "1", "--param", "nope.x=float:0:1"], cwd=ROOT,
                         capture_output=True, text=True, timeout=120)
    assert res.returncode != 0 and "the recipe's nope is None" in res.stderr
    assert not (tmp_path / "study").exists()


def test_a_two_trial_study_runs_in_parallel_through_the_protocol_and_records_every_trial(tmp_path):
    """Two trials of the learned recipe at once, each a train.py run whose validation score is the objective;
    trials.csv records both with their values, best.yml the winner as train.py --set options, and a rerun with
    the same --out continues the study."""
    out = tmp_path / "study"
    cmd = [sys.executable, "-m", "agents.training.tuning", "--algo", "learned", "--env", "HSBrake-v0", "--timesteps", "256",
           "--trials", "2", "--jobs", "2", "--out", str(out), "--param", "learning_rate=log:1e-4:1e-3",
           "--param", "policy_kwargs.log_std_init=float:-3:-1", "--pruner", "none",
           "--set", "n_envs=2", "--set", "n_steps=64", "--set", "batch_size=64", "--set", "checkpoint_freq=256",
           "--set", "protocol={eval_freq: 128, restore_rng: true, validation: 1, test: 1}"]
    res = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=900)
    assert res.returncode == 0, res.stderr[-3000:]
    rows = list(csv.DictReader(open(out / "trials.csv")))
    assert [r["state"] for r in rows] == ["COMPLETE", "COMPLETE"]
    params = set()
    for r in rows:
        val = json.loads((Path(r["folder"]) / "seed_0" / "eval" / "validation.json").read_text())
        assert val["timesteps"] == [128, 256]
        assert float(r["value"]) == pytest.approx(val["best"]["mean_over_limit_pct"], abs=1e-4)
        cfg = yaml.safe_load((Path(r["folder"]) / "seed_0" / "config.yml").read_text())["hyperparameters"]
        assert cfg["learning_rate"] == pytest.approx(float(r["param:learning_rate"]))
        assert cfg["policy_kwargs"]["log_std_init"] == pytest.approx(float(r["param:policy_kwargs.log_std_init"]))
        assert cfg["n_envs"] == 2 and "net_arch" in cfg["policy_kwargs"]       # the rest of the recipe kept
        params.add(r["param:learning_rate"])
    assert len(params) == 2
    best = yaml.safe_load((out / "best.yml").read_text())
    assert best["value_pct"] == pytest.approx(min(float(r["value"]) for r in rows), abs=1e-4)
    assert "best: trial" in res.stdout and "n_envs=2" in best["set"]
    sys.path.insert(0, str(ROOT))
    from agents.training import experiment as train

    # best.yml's --set options on the shipped recipe give the best trial's configuration, key for key
    winner = yaml.safe_load((Path(best["folder"]) / "seed_0" / "config.yml").read_text())["hyperparameters"]
    assert train.load_config(train.DEFAULT_CONFIG, "HSBrake-v0", "learned", best["set"]) == winner
    res = subprocess.run([*cmd[:cmd.index("--trials") + 1], "1", *cmd[cmd.index("--trials") + 2:]], cwd=ROOT,
                         capture_output=True, text=True, timeout=900)
    assert res.returncode == 0, res.stderr[-3000:]
    assert len(list(csv.DictReader(open(out / "trials.csv")))) == 3
