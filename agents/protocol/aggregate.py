"""Aggregate training runs as the field reports them: per agent, the interquartile mean (IQM) of the
distance over the adhesion limit with a 95 % stratified bootstrap confidence interval (rliable,
Agarwal et al. 2021), on the held-out test scenarios, and learning curves (IQM and CI band against
env steps) on the validation scenarios.

    python -m agents.protocol.aggregate ppo=runs/ppo/seed_* learned=runs/learned/seed_* --out docs/figures

A run folder contributes two files:

- ``test.json``: ``{"scenarios": [label, ...], "over_limit_pct": [[episode %, ...] per scenario]}``, the
  chosen checkpoint on the held-out test scenarios (used neither in training nor to choose it);
- ``eval/validation.json``: ``{"timesteps": [...], "scenarios": [...], "over_limit_pct": [[% per
  scenario] per evaluation]}``, the validation curve from which the checkpoint was chosen.

Scores are runs x scenarios (each the mean over that scenario's episodes); the bootstrap resamples
runs within each scenario (rliable's stratified bootstrap). A run with a stop that never ended
(``None``) scores ``+inf`` on that scenario, which the IQM tolerates while it stays in the outer
quartiles. Prints a table and writes ``aggregate.json`` and ``learning_curves.png``.
"""

from __future__ import annotations

import argparse
import glob
import json
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["mean_pct", "json_safe", "load_runs", "score_matrix", "aggregate", "curves", "main"]

FAIL_PCT = math.inf


def mean_pct(values: list[float | None]) -> float:
    """Mean distance over the limit (%) of episodes, a failed one (None) counting as +inf."""
    vals = [FAIL_PCT if v is None else float(v) for v in values]
    return float(np.mean(vals)) if vals else math.nan


def json_safe(x: Any) -> Any:
    """``x`` with every non-finite float as None: JSON has no infinity, and a failed score is null."""
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if isinstance(x, dict):
        return {k: json_safe(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [json_safe(v) for v in x]
    return x


def load_runs(folders: list[Path]) -> list[dict[str, Any]]:
    """The test results and validation curves of run folders (each must have test.json)."""
    runs = []
    for folder in folders:
        folder = Path(folder)
        test_path = folder / "test.json"
        if not test_path.exists():
            raise FileNotFoundError(f"{folder}: no test.json (a run trained with the protocol writes it at the end)")
        run = {"folder": str(folder), "test": json.loads(test_path.read_text())}
        val = folder / "eval" / "validation.json"
        run["validation"] = json.loads(val.read_text()) if val.exists() else None
        cfg = folder / "config.yml"
        if cfg.exists():                     # a policy deciding every k control steps counts its decisions
            import yaml

            hyper = (yaml.safe_load(cfg.read_text()) or {}).get("hyperparameters") or {}
            run["decision_interval_s"] = hyper.get("decision_interval_s")
        runs.append(run)
    return runs


def score_matrix(runs: list[dict[str, Any]]) -> tuple[np.ndarray, list[str]]:
    """(runs x scenarios) mean distance over the limit (%) on the test scenarios, scenarios aligned."""
    labels = list(runs[0]["test"]["scenarios"])
    for r in runs:
        if list(r["test"]["scenarios"]) != labels:
            raise ValueError(f"{r['folder']}: its test scenarios differ from {runs[0]['folder']}'s")
    return np.array([[mean_pct(eps) for eps in r["test"]["over_limit_pct"]] for r in runs]), labels


def _iqm_ci(matrix: np.ndarray, reps: int, seed: int) -> tuple[float, float, float]:
    from rliable import metrics

    from .scores import _bootstrap

    ok = matrix[np.isfinite(matrix)]
    if not ok.size:                          # every score failed: nothing to estimate
        return math.inf, math.inf, math.inf
    big = 10.0 * float(np.max(np.abs(ok))) + 100.0                           # a failed stop: far worse than any
    finite = np.where(np.isfinite(matrix), matrix, big)
    point, interval = _bootstrap({"x": finite}, lambda x: np.array([metrics.aggregate_iqm(x)]), reps, seed)
    return float(point["x"][0]), float(interval["x"][0, 0]), float(interval["x"][1, 0])


def eta_matrix(runs: list[dict[str, Any]]) -> np.ndarray:
    """(runs x scenarios) mean eta on the test scenarios (``test.json``'s ``eta``, or from its distances over the
    limit for a file written before eta: ``100 / (100 + pct)``, 0 for a failed episode)."""
    from .scores import eta_of_pct

    return np.array([[float(np.mean(e)) for e in r["test"]["eta"]] if "eta" in r["test"] else
                     [float(np.mean([eta_of_pct(v) for v in eps])) for eps in r["test"]["over_limit_pct"]]
                     for r in runs])


def aggregate(groups: dict[str, list[dict[str, Any]]], reps: int = 2000, seed: int = 0) -> list[dict[str, Any]]:
    """Per agent: IQM and 95 % CI of eta and of the distance over the limit on the test set, plus per-scenario
    medians (a single run's CI has no spread to resample: the benchmark's CI over episodes is the one to quote)."""
    from .scores import iqm_ci

    rows = []
    for name, runs in groups.items():
        m, labels = score_matrix(runs)
        iqm, lo, hi = _iqm_ci(m, reps, seed)
        e_iqm, e_lo, e_hi = iqm_ci(eta_matrix(runs), reps, seed)
        rows.append({"agent": name, "runs": len(runs), "iqm_eta": e_iqm, "ci95_eta": [e_lo, e_hi],
                     "iqm_over_limit_pct": iqm, "ci95": [lo, hi],
                     "failed_fraction": float(np.mean(~np.isfinite(m))),
                     "median_per_scenario": dict(zip(labels, np.median(m, axis=0).tolist())),
                     "worst_run_mean_pct": float(np.max(np.mean(m, axis=1)))})
    return rows


def _nearest(timesteps: list[int], step: int, tolerance: float = 0.02) -> int | None:
    """Index of the evaluation within ``tolerance`` (relative) of ``step``, or None."""
    k = int(np.argmin([abs(t - step) for t in timesteps]))
    return k if abs(timesteps[k] - step) <= tolerance * step else None


def curves(groups: dict[str, list[dict[str, Any]]], reps: int = 500, seed: int = 0) -> dict[str, dict[str, list]]:
    """Per agent, at each evaluation step every run has (within 2 %, so that a resumed run's extra
    evaluation at its restart does not shift the others): IQM and 95 % CI over runs x validation scenarios."""
    out = {}
    for name, runs in groups.items():
        vals = [r["validation"] for r in runs if r["validation"]]
        if not vals:
            continue
        steps, iqm, lo, hi = [], [], [], []
        for step in vals[0]["timesteps"]:
            idx = [_nearest(v["timesteps"], step) for v in vals]
            if any(k is None for k in idx) or (steps and step - steps[-1] < 0.02 * step):
                continue
            m = np.array([[FAIL_PCT if x is None else x for x in v["over_limit_pct"][k]] for v, k in zip(vals, idx)])
            a, b, c = _iqm_ci(m, reps, seed)
            steps.append(int(step))
            iqm.append(a)
            lo.append(b)
            hi.append(c)
        out[name] = {"timesteps": steps, "iqm": iqm, "ci_low": lo, "ci_high": hi,
                     "decision_interval_s": runs[0].get("decision_interval_s")}
    return out


def plot_curves(curve_data: dict[str, dict[str, list]], path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.6))
    for name, c in curve_data.items():
        dt = c.get("decision_interval_s")
        ax.plot(c["timesteps"], c["iqm"], label=name if dt is None else f"{name} (a step = {dt * 1e3:g} ms)")
        ax.fill_between(c["timesteps"], c["ci_low"], c["ci_high"], alpha=0.25)
    ax.set_xlabel("env steps (policy decisions: 10 ms unless named)")
    shown = [v for c in curve_data.values() for v in c["ci_low"] + c["iqm"] if math.isfinite(v)]
    if shown and min(shown) > 0:
        ax.set_yscale("log")             # learned agents at +7 % and reward-only ones at +50 % on one axis
    ax.set_ylabel("distance over the adhesion limit (%)\nIQM, 95 % CI (validation set)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    from brake_env.atomic_io import atomic_output

    with atomic_output(path) as tmp:
        fig.savefig(tmp, dpi=120, format="png")
    plt.close(fig)
    return path


def format_table(rows: list[dict[str, Any]]) -> str:
    """The table; a failed score (a stop that slid or never ended) counts as far worse than any, and
    "failed" gives their share of runs x scenarios: above 25 % the IQM itself rests on failures."""
    lines = [f"{'agent':<16} {'runs':>4} {'IQM eta':>8} {'95 % CI':>16} {'IQM over limit %':>17} {'95 % CI':>17} "
             f"{'worst run %':>12} {'failed':>7}"]
    for r in rows:
        ci = "[{:+.2f}, {:+.2f}]".format(*r["ci95"]) if math.isfinite(r["ci95"][1]) and r["runs"] > 1 else "-"
        iqm = f"{r['iqm_over_limit_pct']:+.2f}" if math.isfinite(r["iqm_over_limit_pct"]) else "all fail"
        eci = "[{:.3f}, {:.3f}]".format(*r["ci95_eta"]) if math.isfinite(r["ci95_eta"][0]) else "-"
        lines.append(f"{r['agent']:<16} {r['runs']:>4} {r['iqm_eta']:>8.3f} {eci:>16} {iqm:>17} {ci:>17} "
                     f"{r['worst_run_mean_pct']:>+12.2f} {100 * r.get('failed_fraction', 0.0):>6.0f}%")
    return "\n".join(lines)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m agents.protocol.aggregate", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("groups", nargs="+", metavar="NAME=GLOB", help="an agent's name and its run folders (a glob)")
    p.add_argument("--out", type=Path, default=Path("results") / "aggregate")
    p.add_argument("--reps", type=int, default=2000, help="bootstrap resamples (default 2000)")
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    groups = {}
    for item in args.groups:
        if "=" not in item:
            raise SystemExit(f"python -m agents.protocol.aggregate: {item!r}: expected NAME=GLOB")
        name, pattern = item.split("=", 1)
        folders = sorted(Path(f) for f in glob.glob(pattern) if Path(f).is_dir())
        if not folders:
            raise SystemExit(f"python -m agents.protocol.aggregate: {name}={pattern}: no run folder matches")
        try:
            groups[name] = load_runs(folders)
        except (FileNotFoundError, ValueError) as err:
            raise SystemExit(f"python -m agents.protocol.aggregate: {name}: {err}") from None
    from brake_env.atomic_io import OutputError, atomic_write_json, atomic_write_text, check_writable

    try:
        check_writable(args.out, "--out")
    except OutputError as err:
        raise SystemExit(f"python -m agents.protocol.aggregate: {err}") from None
    rows = aggregate(groups, args.reps)
    table = format_table(rows)
    print(table)
    data = curves(groups)
    atomic_write_json(args.out / "aggregate.json", json_safe({"rows": rows, "curves": data}))
    # the printed table as well, so that the committed text can never lag behind the json
    atomic_write_text(args.out / "aggregate.txt", table + "\n")
    written = [args.out / "aggregate.json", args.out / "aggregate.txt"]
    if data:
        written.append(plot_curves(data, args.out / "learning_curves.png"))
    print(f"wrote {', '.join(str(w) for w in written)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
