"""The results page: the aggregate on synthetic reports against hand computations, regenerated identically, and
the committed page and the README's results block equal to what the command makes of the committed data."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from agents.results import DATA, PAGE, load_entries, readme_table, render_page, summarise, write_page

ROOT = Path(__file__).resolve().parents[1]
GROUPS = ["50 m/s dry", "70 m/s wet"]


def _report(suite, agents):
    """A benchmark report of ``agents`` ({name: [[eta of each episode] per group]})."""
    rows = []
    for name, per_group in agents.items():
        episodes = [{"group": g, "seed": 7, "eta": eta, "failed": eta == 0.0, "slid": eta == 0.0, "stopped": True,
                     "braking_distance_m": 1000.0 / eta if eta else 2000.0, "limit_distance_m": 1000.0,
                     "over_limit_pct": None if eta == 0.0 else 100.0 * (1.0 / eta - 1.0)}
                    for g, etas in zip(GROUPS, per_group) for eta in etas]
        rows.append({"agent": name, "means": f"{name}: synthetic", "episodes": episodes})
    return {"suite": suite, "fingerprint": "abc", "env_id": "HSBrake-v0", "episodes": 6, "wall_s": 1.0,
            "agents": rows}


def _data(tmp_path):
    data = tmp_path / "benchmark"
    (data / "baselines").mkdir(parents=True)
    (data / "baselines" / "test@2.json").write_text(json.dumps(_report("test@2", {
        "slip-pi": [[0.90, 0.92, 0.94], [0.90, 0.91, 0.92]],
        "creep-oracle": [[0.96, 0.97, 0.98], [0.95, 0.96, 0.97]]})))
    recipe = data / "toy"
    recipe.mkdir()
    (recipe / "entry.yml").write_text(yaml.safe_dump({"name": "toy", "recipe": "toy 1.0", "seeds": "100-102",
                                                      "development": False}))
    seeds = {}
    for k, level in enumerate((0.97, 0.98, 0.99)):
        run = tmp_path / "runs" / f"seed_{k}"
        (run / "eval").mkdir(parents=True)
        (run / "eval" / "validation.json").write_text(json.dumps(
            {"timesteps": [100, 200], "over_limit_pct": [[10.0, 12.0], [3.0, 2.0]],
             "eta": [[0.9, 0.89], [level, level]]}))
        seeds[str(run)] = [[level, level, 0.0 if k == 0 else level], [level] * 3]
    (recipe / "test@2.json").write_text(json.dumps(_report("test@2", seeds)))
    return data


def test_the_aggregate_on_synthetic_reports_against_hand_computations(tmp_path):
    entries, suites = load_entries(_data(tmp_path))
    assert [e.name for e in entries] == ["slip-pi", "creep-oracle", "toy"]
    rows = {r["entry"]: r for r in summarise(entries, suites, reps=300)["test@2"]["rows"]}
    # slip-pi's six episodes: the IQM is the 25 % trimmed mean
    from scipy.stats import trim_mean

    etas = np.array([0.90, 0.92, 0.94, 0.90, 0.91, 0.92])

    assert rows["slip-pi"]["iqm_eta"] == pytest.approx(trim_mean(etas, 0.25))
    assert rows["slip-pi"]["failure_rate"] == 0.0 and rows["slip-pi"]["runs"] == 1
    lo, hi = rows["slip-pi"]["ci95"]
    assert lo < rows["slip-pi"]["iqm_eta"] < hi                    # a CI over episodes, never zero-width
    toy = rows["toy"]
    # seeds x groups of per-seed means: seed 0 (0.97, 0.97, 0) -> 0.6467 on the dry group
    m = np.array([[(0.97 + 0.97) / 3, 0.97], [0.98, 0.98], [0.99, 0.99]])
    assert toy["iqm_eta"] == pytest.approx(trim_mean(m.ravel(), 0.25))
    assert toy["failure_rate"] == pytest.approx(1 / 18) and toy["runs"] == 3
    assert toy["worst_run_eta"] == pytest.approx(np.mean([0.97, 0.97, 0.0, 0.97, 0.97, 0.97]))
    assert toy["improvement"]["slip-pi"][0] > 0.9 and 0.5 < toy["improvement"]["creep-oracle"][0] < 1.0
    assert rows["creep-oracle"]["improvement"]["slip-pi"][0] == 1.0


def test_the_page_is_regenerated_identically(tmp_path):
    data = _data(tmp_path)
    page = tmp_path / "docs" / "results.md"
    first = write_page(data, page, reps=300)
    text = page.read_text()
    assert (page.parent / "results" / "performance_profile_test-2.png").exists()
    assert (page.parent / "results" / "learning_curves.png").exists()
    assert "| toy | 3 |" in text and "Suite `test@2`" in text and "toy 1.0; seeds 100-102" in text
    second = write_page(data, page, reps=300)
    assert page.read_text() == text and json.dumps(first, default=str) == json.dumps(second, default=str)
    (data / "toy" / "entry.yml").unlink()
    with pytest.raises(ValueError, match="need an entry.yml"):
        load_entries(data)


def _committed_summary() -> dict:
    committed = json.loads((DATA.parent / "summary.json").read_text())
    return {k: {**v, "profile": {}} for k, v in committed.items()}


def test_the_committed_page_and_the_readme_agree_with_the_committed_reports():
    """Every figure of docs/results/summary.json that no bootstrap makes (IQMs, failure rates, worst runs, per-seed
    means, the probabilities of improvement) recomputed from the committed reports, and the page and the README's
    block rendered from summary.json; the bootstrap CIs are recomputed in the slow test below (their 2000 resamples
    take minutes)."""
    from agents.results import _order_rows

    entries, suites = load_entries(DATA)
    fresh = summarise(entries, suites, reps=100)
    _order_rows(fresh, entries)
    committed = _committed_summary()
    assert list(fresh) == list(committed)
    for key in fresh:
        assert [r["entry"] for r in fresh[key]["rows"]] == [r["entry"] for r in committed[key]["rows"]]
        for a, b in zip(fresh[key]["rows"], committed[key]["rows"]):
            for field in ("kind", "runs", "iqm_eta", "failure_rate", "worst_run_eta", "median_over_limit_pct", "seeds"):
                assert a[field] == pytest.approx(b[field], abs=0) if a[field] is not None else b[field] is None, field
            assert {k: v[0] for k, v in a["improvement"].items()} == {k: v[0] for k, v in b["improvement"].items()}
    assert PAGE.read_text() == render_page(entries, committed)
    assert readme_table(committed).strip() in (ROOT / "README.md").read_text()


@pytest.mark.slow
def test_the_committed_page_and_the_readme_come_from_the_committed_reports():
    """The whole summary, bootstrap CIs included (2000 resamples, seeded), recomputed from the reports."""
    entries, suites = load_entries(DATA)
    summary = summarise(entries, suites)
    from agents.results import _order_rows

    _order_rows(summary, entries)
    assert PAGE.read_text() == render_page(entries, summary)
    assert readme_table(summary).strip() in (ROOT / "README.md").read_text()


def test_the_wsp_page_comes_from_its_committed_reports():
    """docs/wsp.md's tables are what agents.wsp_report makes of docs/results/wsp/*/wsp@1.json (its --check), and the
    tables hold every agent of the reports with the WSP figures."""
    from agents import wsp_report

    assert wsp_report.main(["--check"]) == 0
    text = wsp_report.PAGE.read_text()
    for row in wsp_report.load_rows():
        assert {"mean_air_l", "mean_valve_actuations", "max_sliding_energy_kj", "max_slip"} <= set(row)
    for e in wsp_report.load_entries():
        label = f"`{e.label()}` ({len(e.runs['wsp@1'])} seeds)" if e.kind == "recipe" else f"`{e.name}`"
        assert f"| {label} | {wsp_report.figures(e)['iqm_eta']:.3f}" in text
    assert (wsp_report.FIGURES / "trace_wsp-tuned.png").exists()


def test_the_wsp_report_scores_a_recipe_over_its_seeds_and_the_goals_on_the_low_adhesion_groups(tmp_path):
    """agents.wsp_report on synthetic reports: a baseline's IQM is over its episodes, a recipe's over its seeds'
    group means (as docs/results.md); the goals' table leaves the dry groups out; each seed's figure is listed."""
    from agents import wsp_report
    from agents.protocol.scores import iqm_ci

    groups = ["50 m/s dry", "50 m/s low", "50 m/s dry to low"]
    rng = np.random.default_rng(0)

    def episode(group, eta, air):
        return {"group": group, "seed": 0, "eta": eta, "failed": False, "slid": False, "stopped": True,
                "braking_distance_m": 1.0, "limit_distance_m": eta, "over_limit_pct": 100 * (1 / eta - 1),
                "extension_pct": 100 * (1 / eta - 1), "air_l": air, "valve_actuations": 10,
                "sliding_energy_kj": [1.0] * 4, "max_sliding_energy_kj": 1.0, "max_slip": 0.1}

    def report(folder, agents):
        rows = [{"agent": name, "means": name, "iqm_eta": 0.0, "episodes": [episode(g, eta, 100.0) for g, eta in eps]}
                for name, eps in agents.items()]
        (tmp_path / folder).mkdir()
        (tmp_path / folder / "wsp@1.json").write_text(json.dumps(
            {"suite": "wsp@1", "fingerprint": "f", "env_id": "HSBrakeWSP-v0", "episodes": 6, "agents": rows}))

    base = [(g, float(rng.uniform(0.8, 0.9))) for g in groups for _ in range(2)]
    seeds = {f"runs/x/seed_{s}": [(g, float(rng.uniform(0.85, 0.99))) for g in groups for _ in range(2)] for s in range(4)}
    report("baselines", {"wsp-tuned": base})
    report("learned", seeds)
    (tmp_path / "learned" / "entry.yml").write_text("name: wsp-learned\nrecipe: r\nseeds: 0-3\ndevelopment: false\n")
    entries = {e.name: e for e in wsp_report.load_entries(tmp_path)}
    run_means = np.array([[np.mean([eta for g2, eta in eps if g2 == g]) for g in groups] for eps in seeds.values()])
    assert wsp_report.figures(entries["wsp-learned"])["iqm_eta"] == iqm_ci(run_means)[0]
    assert wsp_report.figures(entries["wsp-tuned"])["iqm_eta"] == iqm_ci(np.array([[e for g2, e in base if g2 == g] for g in groups]).T)[0]
    goal = wsp_report.figures(entries["wsp-learned"], wsp_report.goal_groups(groups))
    assert wsp_report.goal_groups(groups) == groups[1:]
    assert goal["mean_eta"] == pytest.approx(np.mean([eta for eps in seeds.values() for g, eta in eps if g != groups[0]]))
    text = wsp_report.tables(list(entries.values()))
    assert "`wsp-learned` (4 seeds)" in text and "seed_3" in text and "P(better than `wsp-tuned`)" in text
