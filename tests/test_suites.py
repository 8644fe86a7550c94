"""The benchmark's suites and score: versions pinned by fingerprint, seeds disjoint from each other and from every
training stream, the grids the suites promise, and eta against hand computations."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from agents.protocol.evaluation import env_config_for
from agents.protocol.scores import (episode_eta, eta_of_pct, failed, group_matrix, iqm, iqm_ci,
                                    probability_of_improvement)
from agents.protocol.suites import (EVAL_ENV_SEED_OFFSET, LATEST, SUITE_SEED_FLOOR, SUITES, TRAINING_SEED_LIMIT,
                                    get_suite)

# a change to any case is a new version: an edit in place changes a fingerprint and fails here
FINGERPRINTS = {
    "validation@1": "968ee50536548fd6",
    "test@1": "8b792f53796b57b7",
    "validation@2": "aef47406e27274e2",
    "test@2": "c7071176b0102e9b",
    "ood@1": "f2f0f2c867b3dc80",
    "wsp-validation@1": "96295701964a8045",
    "wsp@1": "e2fad0372a4ca3b4",
}


def test_every_suite_version_keeps_its_fingerprint():
    assert {k: s.fingerprint() for k, s in SUITES.items()} == FINGERPRINTS


def test_the_suites_seeds_are_disjoint_and_above_every_training_stream():
    seen: dict[int, str] = {}
    for key, suite in SUITES.items():
        for case in suite.cases:
            assert case.seed not in seen, f"{key} and {seen[case.seed]} share seed {case.seed}"
            seen[case.seed] = key
    # a training run's env i starts from seed + i, its evaluation env from seed + EVAL_ENV_SEED_OFFSET, with
    # train.py's seed below TRAINING_SEED_LIMIT; later episodes continue each env's own stream
    highest_training_seed = TRAINING_SEED_LIMIT - 1 + EVAL_ENV_SEED_OFFSET + 10**6      # n_envs far below 10**6
    for key in LATEST.values():
        assert min(c.seed for c in SUITES[key].cases) >= SUITE_SEED_FLOOR > highest_training_seed


def test_train_py_refuses_a_seed_in_the_suites_range():
    from agents.training.experiment import main

    with pytest.raises(SystemExit, match=r"--seed 1000000: must lie in \[0, 1000000\)"):
        main(["--algo", "ppo", "--env", "HSBrake-v0", "--timesteps", "10", "--seed", str(TRAINING_SEED_LIMIT), "--out", "unused"])
    with pytest.raises(SystemExit, match="--seed -1"):
        main(["--algo", "ppo", "--env", "HSBrake-v0", "--timesteps", "10", "--seeds", "0", "-1", "--out", "unused"])


def test_the_suites_hold_the_grids_they_promise():
    test = get_suite("test")
    assert len(test) >= 45 and test.episodes_per_group >= 3
    speeds = {c.env["initial_speed_mps"] for c in test.cases}
    rails = {c.env["rail"] for c in test.cases}
    assert speeds == {50.0, 60.0, 70.0, 80.0, 90.0} and rails == {"dry", "wet", "change"}
    assert all(c.env["irregularity"] == "random" for c in test.cases)
    ood = get_suite("ood")
    assert len(ood) >= 30 and len(ood.groups) == 10
    envs = [c.env for c in ood.cases]
    assert min(e["initial_speed_mps"] for e in envs) < 50.0 and max(e["initial_speed_mps"] for e in envs) > 100.0
    assert any(e["rail"] == "low" for e in envs)
    assert {tuple(e["change_rails"]) for e in envs if "change_rails" in e} == {("wet", "dry"), ("dry", "low")}
    assert any(e.get("track") == "rigid" for e in envs) and any(e.get("sensor_noise", 0) > 0 for e in envs)
    assert any(e.get("actuator_time_constant_s", 0.1) > 0.1 for e in envs)
    wsp = get_suite("wsp")
    assert wsp.env_id == "HSBrakeWSP-v0" and len(wsp) >= 36 and wsp.episodes_per_group >= 3
    assert {c.env["initial_speed_mps"] for c in wsp.cases} == {50.0, 70.0, 90.0}
    assert {(c.env["rail"], tuple(c.env.get("change_rails", ()))) for c in wsp.cases} == {
        ("dry", ()), ("low", ()), ("very_low", ()), ("change", ("dry", "low"))}
    for key, suite in SUITES.items():
        counts = {g: sum(c.group == g for c in suite.cases) for g in suite.groups}
        assert len(set(counts.values())) == 1, f"{key}: groups of unequal size {counts}"
        for case in suite.cases:                     # every case builds a valid env
            env_config_for(suite.env_id, case.env)


def test_get_suite_names_and_refuses_unknown_ones():
    assert get_suite("test").key == LATEST["test"] and get_suite("test@1").retired
    with pytest.raises(ValueError, match="suite = 'tset': unknown; use one of validation, test, ood"):
        get_suite("tset")


def _result(distance, limit=1000.0, stopped=True, locks=(None, None, None, None)):
    return SimpleNamespace(stopped=stopped, braking_distance_m=distance, limit_distance_m=limit,
                           lock_time_s=list(locks))


def test_eta_against_hand_computations():
    assert episode_eta(_result(1250.0)) == pytest.approx(0.8)
    assert episode_eta(_result(1000.0)) == 1.0
    assert episode_eta(_result(1100.0, locks=(None, 12.5, None, None))) == 0.0      # slid: a failure
    assert episode_eta(_result(None, stopped=False)) == 0.0                           # no stop: a failure
    assert failed(_result(None, stopped=False)) and not failed(_result(1200.0))
    assert eta_of_pct(25.0) == pytest.approx(0.8) and eta_of_pct(None) == 0.0 and eta_of_pct(math.inf) == 0.0


def test_iqm_and_its_stratified_ci_on_synthetic_scores():
    m = group_matrix([[0.1, 0.5, 0.6, 1.0], [0.2, 0.55, 0.65, 0.9]])      # 2 groups x 4 episodes -> (4, 2)
    assert m.shape == (4, 2)
    # IQM: the mean of the middle half of the 8 scores (0.5, 0.55, 0.6, 0.65)
    assert iqm(m) == pytest.approx(0.575)
    point, lo, hi = iqm_ci(m, reps=500)
    assert point == pytest.approx(0.575) and lo < point < hi and 0.0 <= lo and hi <= 1.0
    assert iqm_ci(m, reps=500) == (point, lo, hi)                           # seeded: the same CI again
    p, _, _ = iqm_ci(np.full((1, 3), 0.9))
    assert p == pytest.approx(0.9)
    assert math.isnan(iqm_ci(np.full((1, 3), 0.9))[1])                     # one row: no CI, never a zero width
    with pytest.raises(ValueError, match="same number"):
        group_matrix([[1.0], [1.0, 0.5]])


def test_probability_of_improvement_on_synthetic_runs():
    x = np.array([[0.9, 0.95], [0.92, 0.96], [0.91, 0.97]])
    y = x - 0.1
    assert probability_of_improvement(x, y, reps=300)[0] == 1.0
    assert probability_of_improvement(y, x, reps=300)[0] == 0.0
    assert probability_of_improvement(x, x, reps=300)[0] == pytest.approx(0.5)
