"""The aggregation of training runs (IQM, stratified bootstrap CI, learning curves) on synthetic runs."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from agents.protocol.aggregate import aggregate, curves, load_runs, score_matrix

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ["50 m/s dry", "70 m/s wet", "90 m/s change"]


def _write_run(folder: Path, level: float, rng, steps=(1000, 2000, 3000)):
    (folder / "eval").mkdir(parents=True)
    test = {"scenarios": SCENARIOS,
            "over_limit_pct": [[level + rng.normal(0, 0.1) for _ in range(3)] for _ in SCENARIOS]}
    (folder / "test.json").write_text(json.dumps(test))
    val = {"timesteps": list(steps), "scenarios": SCENARIOS,
           "over_limit_pct": [[level + 10.0 / (k + 1) for _ in SCENARIOS] for k in range(len(steps))]}
    (folder / "eval" / "validation.json").write_text(json.dumps(val))


def test_iqm_and_ci_of_synthetic_runs(tmp_path):
    rng = np.random.default_rng(0)
    for i, level in enumerate([3.0, 3.2, 2.9, 3.1, 40.0]):          # one bad seed among five
        _write_run(tmp_path / "a" / f"seed_{i}", level, rng)
    for i, level in enumerate([8.0, 8.1, 7.9]):
        _write_run(tmp_path / "b" / f"seed_{i}", level, rng)
    groups = {"a": load_runs(sorted((tmp_path / "a").iterdir())), "b": load_runs(sorted((tmp_path / "b").iterdir()))}
    m, labels = score_matrix(groups["a"])
    assert m.shape == (5, 3) and labels == SCENARIOS
    rows = {r["agent"]: r for r in aggregate(groups, reps=500)}
    a, b = rows["a"], rows["b"]
    assert 2.8 < a["iqm_over_limit_pct"] < 3.4            # the IQM discards the outlier seed; a mean would not
    assert a["ci95"][0] <= a["iqm_over_limit_pct"] <= a["ci95"][1]
    assert a["iqm_over_limit_pct"] < b["ci95"][0] and b["ci95"][1] - b["ci95"][0] < 1.0
    assert a["worst_run_mean_pct"] > 39.0 and a["runs"] == 5
    c = curves(groups, reps=200)
    assert c["a"]["timesteps"] == [1000, 2000, 3000]
    assert c["a"]["iqm"][0] > c["a"]["iqm"][-1]            # the synthetic curves improve


def test_aggregate_command_writes_table_json_and_curves(tmp_path):
    rng = np.random.default_rng(1)
    for i in range(3):
        _write_run(tmp_path / "runs" / f"seed_{i}", 5.0 + i, rng)
    res = subprocess.run([sys.executable, "-m", "agents.protocol.aggregate", f"x={tmp_path}/runs/seed_*", "--out",
                          str(tmp_path / "out"), "--reps", "300"], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    assert "IQM over limit %" in res.stdout and "x" in res.stdout
    data = json.loads((tmp_path / "out" / "aggregate.json").read_text())
    assert data["rows"][0]["runs"] == 3
    table = (tmp_path / "out" / "aggregate.txt").read_text()
    assert table.startswith("agent") and table.strip() in res.stdout
    assert (tmp_path / "out" / "learning_curves.png").stat().st_size > 2000
    bad = subprocess.run([sys.executable, "-m", "agents.protocol.aggregate", f"y={tmp_path}/nothing*"], cwd=ROOT,
                         capture_output=True, text=True, timeout=120)
    assert bad.returncode != 0 and "no run folder matches" in bad.stderr


def test_a_run_without_a_stop_scores_worst_not_nan(tmp_path):
    rng = np.random.default_rng(2)
    for i in range(4):
        _write_run(tmp_path / f"seed_{i}", 4.0, rng)
    t = json.loads((tmp_path / "seed_3" / "test.json").read_text())
    t["over_limit_pct"][0][0] = None
    (tmp_path / "seed_3" / "test.json").write_text(json.dumps(t))
    row = aggregate({"a": load_runs(sorted(tmp_path.iterdir()))}, reps=300)[0]
    assert np.isfinite(row["iqm_over_limit_pct"]) and row["iqm_over_limit_pct"] == pytest.approx(4.0, abs=0.5)


def test_an_agent_whose_every_score_failed_is_reported_as_failing_not_as_a_number():
    from agents.protocol.aggregate import _iqm_ci, format_table

    m = np.full((3, 2), np.inf)
    assert _iqm_ci(m, 100, 0) == (np.inf, np.inf, np.inf)
    row = {"agent": "slides", "runs": 3, "iqm_eta": 0.0, "ci95_eta": [0.0, 0.0], "iqm_over_limit_pct": np.inf,
           "ci95": [np.inf, np.inf], "worst_run_mean_pct": np.inf, "failed_fraction": 1.0}
    line = format_table([row]).splitlines()[1]
    assert "all fail" in line and "100%" in line and " 0.000 " in line


def test_the_bootstrap_is_deterministic():
    from agents.protocol.aggregate import _iqm_ci

    m = np.random.default_rng(3).normal(5.0, 1.0, size=(5, 4))
    assert _iqm_ci(m, 300, 0) == _iqm_ci(m, 300, 0)


def _goal_rows(distances):
    """An evaluation JSON's rows from {(agent, scenario): distance}; the limit is 1000 m everywhere."""
    return {"rows": [{"agent": a, "scenario": s, "stopped": True, "braking_distance_m": d,
                      "locked_duration_s": [0.0] * 4, "over_limit_pct": 100.0 * (d / 1000.0 - 1.0)}
                     for (a, s), d in distances.items()]}


def test_acceptance_checks_judge_each_criterion_on_the_rows():
    from agents.protocol.acceptance import check_acceptance

    scen = ["70 m/s dry", "70 m/s wet", "70 m/s change"]
    ref = {("slip-pi", s): 1090.0 for s in scen} | {("creep-oracle", s): d for s, d in zip(scen, (1020.0, 1010.0, 1080.0))}
    ref |= {("optimal-constant", s): 1200.0 for s in scen}
    good = dict(ref) | {("learned", "70 m/s dry"): 1025.0, ("learned", "70 m/s wet"): 1015.0,
                        ("learned", "70 m/s change"): 1060.0}
    assert all(ok for _, ok, _ in check_acceptance(_goal_rows(good), "learned", "oracle-level"))
    # 1.1 % longer than the oracle on wet, and the mean over the limit above +4 %
    bad = dict(good) | {("learned", "70 m/s wet"): 1021.2, ("learned", "70 m/s change"): 1079.0}
    res = {c: ok for c, ok, _ in check_acceptance(_goal_rows(bad), "learned", "oracle-level")}
    assert not res["within 1 % of creep-oracle on dry and wet rail"]
    assert res["shorter than creep-oracle on the sudden change"] and not res["mean over the limit at most +4 %"]
    # beats-constant: 10 % at 70 m/s dry, shorter everywhere, and a locked wheel fails
    torque = dict(ref) | {("ppo", "70 m/s dry"): 1079.0, ("ppo", "70 m/s wet"): 1150.0, ("ppo", "70 m/s change"): 1190.0}
    rows = _goal_rows(torque)
    assert all(ok for _, ok, _ in check_acceptance(rows, "ppo", "beats-constant"))
    rows["rows"][-1]["locked_duration_s"] = [0.0, 0.2, 0.0, 0.0]
    assert [ok for _, ok, _ in check_acceptance(rows, "ppo", "beats-constant")] == [False, True, True]
    with pytest.raises(ValueError, match="not in the evaluation"):
        check_acceptance(rows, "sac", "beats-constant")
    with pytest.raises(ValueError, match="kind"):
        check_acceptance(rows, "ppo", "rate")


def test_acceptance_command_exits_nonzero_on_a_failed_check(tmp_path, capsys):
    from agents.protocol.acceptance import main

    scen = ["70 m/s dry"]
    rows = _goal_rows({("optimal-constant", scen[0]): 1000.0, ("ppo", scen[0]): 950.0})
    path = tmp_path / "evaluation.json"
    path.write_text(json.dumps(rows))
    assert main([str(path), "ppo"]) == 1
    out = capsys.readouterr().out
    assert "PASS  shorter than optimal-constant everywhere" in out and "FAIL  at least 10 %" in out
