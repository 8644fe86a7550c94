"""The results page, written by a command from committed data: ``python -m agents.results``.

Reads the benchmark reports under ``docs/results/benchmark/`` (``ENTRY/SUITE.json``, as ``python -m
agents.benchmark ... --out docs/results/benchmark/ENTRY`` writes them) and writes ``docs/results.md`` with
``docs/results/performance_profile_SUITE.png`` and ``docs/results/learning_curves.png``. Two kinds of entry:

- ``baselines/``: each agent of the report is an entry of its own (one deterministic run: its scores are its
  episodes, and its CI is over them);
- any other folder is a recipe: its ``entry.yml`` names it (``name``, ``recipe``, ``seeds``: what the seeds
  are, ``development``: true for seeds the recipe was developed on), and every agent of its reports is one of
  its seeds (a run folder), whose validation curve (``RUN/eval/validation.json``) gives the learning curve.

Per suite, per entry: the IQM of eta with its 95 % stratified bootstrap CI (rows: a recipe's seeds, each entry
the seed's mean eta over a group's episodes; a baseline's episodes), the failure rate, the worst seed (its mean
eta), the probability of improvement over ``slip-pi`` and ``creep-oracle`` (episodes of the entry against
episodes of the baseline, group by group) and the performance profile. The README's results table is
:func:`readme_table` of the same data (a test compares them).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from .protocol.scores import BOOTSTRAP_REPS, eta_of_pct, iqm_ci, performance_profile, probability_of_improvement

__all__ = ["Entry", "load_entries", "summarise", "render_page", "readme_table", "write_page", "main"]

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "docs" / "results" / "benchmark"
PAGE = ROOT / "docs" / "results.md"
COMPARED_WITH = ("slip-pi", "creep-oracle")
TAUS = np.linspace(0.60, 1.0, 81)


@dataclass
class Entry:
    """One line of the tables: a baseline or a recipe, with its reports by suite."""

    name: str
    kind: str                                  # "baseline" | "recipe"
    description: str
    development: bool = False
    runs: dict[str, list[dict[str, Any]]] = field(default_factory=dict)   # suite -> the agent rows of its runs
    folders: list[str] = field(default_factory=list)

    def label(self) -> str:
        return f"{self.name} (development seeds)" if self.development else self.name


def load_entries(data: Path = DATA) -> tuple[list[Entry], dict[str, dict[str, Any]]]:
    """(entries, suite key -> {"fingerprint", "groups", "episodes"}) from the report folders."""
    entries: list[Entry] = []
    suites: dict[str, dict[str, Any]] = {}
    if not Path(data).is_dir():
        raise FileNotFoundError(f"{data}: no benchmark reports (python -m agents.benchmark ... --out {data}/ENTRY)")
    for folder in sorted(p for p in Path(data).iterdir() if p.is_dir()):
        reports = sorted(folder.glob("*.json"))
        if folder.name == "baselines":
            by_name: dict[str, Entry] = {}
            for path in reports:
                rep = _read(path, suites)
                for row in rep["agents"]:
                    means = str(row.get("means", ""))
                    means = means.split(": ", 1)[1] if means.startswith(f"{row['agent']}: ") else means
                    e = by_name.setdefault(row["agent"], Entry(row["agent"], "baseline", means))
                    e.runs[rep["suite"]] = [row]
            entries.extend(by_name.values())
            continue
        meta_path = folder / "entry.yml"
        if not meta_path.exists():
            raise ValueError(f"{folder}: a recipe's reports need an entry.yml (name, recipe, seeds, development)")
        meta = yaml.safe_load(meta_path.read_text()) or {}
        missing = {"name", "recipe", "seeds", "development"} - set(meta)
        if missing:
            raise ValueError(f"{meta_path}: missing {sorted(missing)}")
        e = Entry(str(meta["name"]), "recipe", f"{meta['recipe']}; seeds {meta['seeds']}", bool(meta["development"]))
        for path in reports:
            rep = _read(path, suites)
            e.runs[rep["suite"]] = list(rep["agents"])
            e.folders = [row["agent"] for row in rep["agents"]]
        entries.append(e)
    return entries, suites


def _read(path: Path, suites: dict[str, dict[str, Any]]) -> dict[str, Any]:
    try:
        rep = json.loads(path.read_text())
        key, fp = rep["suite"], rep["fingerprint"]
        groups = list(dict.fromkeys(ep["group"] for ep in rep["agents"][0]["episodes"]))
    except (OSError, ValueError, KeyError, IndexError, TypeError):
        raise ValueError(f"{path}: not a benchmark report") from None
    seen = suites.setdefault(key, {"fingerprint": fp, "groups": groups, "episodes": rep["episodes"]})
    if seen["fingerprint"] != fp:
        raise ValueError(f"{path}: suite {key} with fingerprint {fp}, but another report has {seen['fingerprint']}")
    return rep


def _episode_matrix(rows: list[dict[str, Any]], groups: list[str]) -> np.ndarray:
    """(runs x episodes per group, groups) of eta."""
    cols = [[ep["eta"] for row in rows for ep in row["episodes"] if ep["group"] == g] for g in groups]
    return np.array(cols, dtype=np.float64).T


def _run_matrix(rows: list[dict[str, Any]], groups: list[str]) -> np.ndarray:
    """(runs, groups): each run's mean eta over a group's episodes."""
    return np.array([[np.mean([ep["eta"] for ep in row["episodes"] if ep["group"] == g]) for g in groups]
                     for row in rows], dtype=np.float64)


def summarise(entries: list[Entry], suites: dict[str, dict[str, Any]], reps: int = BOOTSTRAP_REPS) -> dict[str, Any]:
    """Every figure of the page, by suite and entry (deterministic: the bootstrap is seeded)."""
    out: dict[str, Any] = {}
    for key in sorted(suites, key=_suite_order):
        groups = suites[key]["groups"]
        base = {e.name: _episode_matrix(e.runs[key], groups) for e in entries
                if e.kind == "baseline" and e.name in COMPARED_WITH and key in e.runs}
        rows, matrices = [], {}
        for e in entries:
            if key not in e.runs:
                continue
            episodes = _episode_matrix(e.runs[key], groups)
            scores = episodes if e.kind == "baseline" else _run_matrix(e.runs[key], groups)
            point, lo, hi = iqm_ci(scores, reps)
            per_run = [float(np.mean(_episode_matrix([r], groups))) for r in e.runs[key]]
            failures = [ep["failed"] for r in e.runs[key] for ep in r["episodes"]]
            clean = [ep["over_limit_pct"] for r in e.runs[key] for ep in r["episodes"] if ep["over_limit_pct"] is not None]
            row = {"entry": e.label(), "kind": e.kind, "runs": len(e.runs[key]), "iqm_eta": point, "ci95": [lo, hi],
                   "failure_rate": float(np.mean(failures)), "worst_run_eta": float(min(per_run)),
                   "median_over_limit_pct": float(np.median(clean)) if clean else None,
                   "seeds": dict(zip(e.folders, per_run)) if e.kind == "recipe" else {},
                   "improvement": {}}
            for b, bm in base.items():
                if b != e.name:
                    row["improvement"][b] = list(probability_of_improvement(episodes, bm, reps))
            rows.append(row)
            matrices[e.label()] = episodes
        profile = performance_profile(matrices, TAUS, reps=min(reps, 500)) if matrices else {}
        out[key] = {"groups": groups, "fingerprint": suites[key]["fingerprint"], "rows": rows, "profile": profile}
    return out


def _suite_order(key: str) -> tuple[int, str]:
    name = key.split("@")[0]
    return ({"test": 0, "ood": 1, "validation": 2}.get(name, 3), key)


def _fmt_ci(ci: list[float]) -> str:
    return "-" if not all(math.isfinite(x) for x in ci) else f"[{ci[0]:.3f}, {ci[1]:.3f}]"


def _poi(row: dict[str, Any], baseline: str) -> str:
    if baseline not in row["improvement"]:
        return "-"
    p, lo, hi = row["improvement"][baseline]
    return f"{p:.2f} [{lo:.2f}, {hi:.2f}]" if math.isfinite(lo) else f"{p:.2f}"


def _table(summary: dict[str, Any], key: str) -> str:
    s = summary[key]
    lines = ["| agent | runs | IQM eta | 95 % CI | worst run | failed | P(> slip-pi) | P(> creep-oracle) |",
             "|---|---|---|---|---|---|---|---|"]
    for row in sorted(s["rows"], key=lambda r: -r["iqm_eta"]):
        lines.append(f"| {row['entry']} | {row['runs']} | {row['iqm_eta']:.3f} | {_fmt_ci(row['ci95'])} | "
                     f"{row['worst_run_eta']:.3f} | {100 * row['failure_rate']:.1f} % | {_poi(row, 'slip-pi')} | "
                     f"{_poi(row, 'creep-oracle')} |")
    return "\n".join(lines)


def readme_table(summary: dict[str, Any]) -> str:
    """The README's results block: the table of every suite with data, test first."""
    parts = []
    for key in summary:
        parts.append(f"Suite `{key}` ({len(summary[key]['groups'])} groups; fingerprint {summary[key]['fingerprint']}):"
                     f"\n\n{_table(summary, key)}")
    return "\n\n".join(parts) + "\n"


def render_page(entries: list[Entry], summary: dict[str, Any]) -> str:
    """docs/results.md as text."""
    out = ["# Results", "",
           "Written by `python -m agents.results` from the benchmark reports in `docs/results/benchmark/` "
           "(each written by `python -m agents.benchmark ... --out docs/results/benchmark/ENTRY`); do not edit by hand.",
           "",
           "eta = adhesion-limited distance / distance (1: the physical limit; a stop that slid or never ended "
           "scores 0 and counts as failed). IQM and 95 % stratified bootstrap CI (rliable, 2000 resamples) over "
           "the suite's groups: a recipe's rows are its seeds (each the seed's mean eta over a group), a baseline's "
           "its episodes. \"worst run\": a recipe's worst seed, by its mean eta (a baseline's one run: its mean). P(> X): the probability that an "
           "episode of the agent scores above an episode of X on the same group (rliable's probability of "
           "improvement), with its 95 % CI.", ""]
    out += ["## Entries", ""]
    for e in entries:
        out.append(f"- **{e.label()}** ({e.kind}): {e.description}")
    for key, s in summary.items():
        out += ["", f"## Suite `{key}`", "", f"Fingerprint {s['fingerprint']}; groups: {', '.join(s['groups'])}.", "",
                _table(summary, key), "",
                f"![performance profile on {key}](results/performance_profile_{key.replace('@', '-')}.png)", ""]
        recipes = [r for r in s["rows"] if r["kind"] == "recipe"]
        for r in recipes:
            seeds = ", ".join(f"{Path(k).name} {v:.3f}" for k, v in r["seeds"].items())
            out.append(f"- {r['entry']}: mean eta per seed: {seeds}")
        groups = ["| group | " + " | ".join(r["entry"] for r in s["rows"]) + " |",
                  "|---" * (len(s["rows"]) + 1) + "|"]
        out += ["", "Mean eta per group:", ""] + groups
        for g in s["groups"]:
            cells = []
            for e in entries:
                if key in e.runs:
                    cells.append(f"{np.mean(_episode_matrix(e.runs[key], [g])):.3f}")
            out.append(f"| {g} | " + " | ".join(cells) + " |")
    if any(e.kind == "recipe" for e in entries):
        out += ["", "## Learning curves", "", "![learning curves](results/learning_curves.png)", "",
                "IQM of the validation eta over the seeds (95 % CI band) at each validation of the runs."]
    return "\n".join(out) + "\n"


def _order_rows(summary: dict[str, Any], entries: list[Entry]) -> None:
    """The per-group table's columns follow the entries' order, as its header does."""
    order = {e.label(): k for k, e in enumerate(entries)}
    for s in summary.values():
        s["rows"].sort(key=lambda r: order[r["entry"]])


def _plot_bands(series: dict[str, tuple[list, list, list, list]], xlabel: str, ylabel: str, path: Path) -> Path:
    """One line per name with its CI band ((x, y, low, high) each), written atomically."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from brake_env.atomic_io import atomic_output

    fig, ax = plt.subplots(figsize=(6, 3.6))
    for name, (x, y, lo, hi) in series.items():
        ax.plot(x, y, label=name)
        if all(math.isfinite(v) for v in lo):
            ax.fill_between(x, lo, hi, alpha=0.2)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.legend(fontsize=7)
    fig.tight_layout()
    with atomic_output(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png", metadata={"Software": None})
    plt.close(fig)
    return path


def _plot_profile(summary: dict[str, Any], key: str, path: Path) -> Path:
    series = {name: (p["tau"], p["fraction"], p["ci_low"], p["ci_high"]) for name, p in summary[key]["profile"].items()}
    return _plot_bands(series, "eta (adhesion-limited distance / distance)",
                       f"fraction of episodes with eta > tau\n(suite {key})", path)


def _curves(entries: list[Entry], reps: int) -> dict[str, dict[str, list[float]]]:
    """Per recipe: the IQM and CI of the validation eta over its seeds at each validation step they share."""
    out = {}
    for e in entries:
        if e.kind != "recipe" or not e.folders:
            continue
        vals = []
        for folder in e.folders:
            path = (ROOT / folder if not Path(folder).is_absolute() else Path(folder)) / "eval" / "validation.json"
            if path.exists():
                vals.append(json.loads(path.read_text()))
        if not vals:
            continue
        steps = [t for t in vals[0]["timesteps"] if all(t in v["timesteps"] for v in vals)]
        iqm, lo, hi = [], [], []
        for t in steps:
            rows = []
            for v in vals:
                k = v["timesteps"].index(t)
                rows.append(v["eta"][k] if v.get("eta") else [eta_of_pct(x) for x in v["over_limit_pct"][k]])
            a, b, c = iqm_ci(np.array(rows), reps)
            iqm.append(a), lo.append(b), hi.append(c)
        out[e.label()] = {"timesteps": steps, "iqm": iqm, "ci_low": lo, "ci_high": hi}
    return out


def _plot_curves(curves: dict[str, dict[str, list[float]]], path: Path) -> Path:
    series = {name: (c["timesteps"], c["iqm"], c["ci_low"], c["ci_high"]) for name, c in curves.items()}
    return _plot_bands(series, "env steps", "validation eta (IQM over seeds)", path)


def write_page(data: Path = DATA, page: Path = PAGE, reps: int = BOOTSTRAP_REPS, figures: bool = True) -> dict[str, Any]:
    """Regenerate the page (and its figures); returns the summary."""
    from brake_env.atomic_io import atomic_write_json, atomic_write_text

    from .protocol.aggregate import json_safe

    entries, suites = load_entries(data)
    summary = summarise(entries, suites, reps)
    _order_rows(summary, entries)
    figdir = page.parent / "results"
    if figures:
        for key in summary:
            if summary[key]["profile"]:
                _plot_profile(summary, key, figdir / f"performance_profile_{key.replace('@', '-')}.png")
        curves = _curves(entries, min(reps, 500))
        if curves:
            _plot_curves(curves, figdir / "learning_curves.png")
    atomic_write_text(page, render_page(entries, summary))
    atomic_write_json(figdir / "summary.json", json_safe({k: {kk: vv for kk, vv in v.items() if kk != "profile"}
                                                          for k, v in summary.items()}))
    return summary


def _shown(path: Path) -> str:
    try:
        return str(Path(path).resolve().relative_to(Path.cwd()))
    except ValueError:
        return str(path)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m agents.results", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--data", type=Path, default=DATA, help="the benchmark reports (default docs/results/benchmark)")
    p.add_argument("--page", type=Path, default=PAGE, help="the page to write (default docs/results.md)")
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        summary = write_page(args.data, args.page)
    except (FileNotFoundError, ValueError) as err:
        raise SystemExit(f"python -m agents.results: {err}") from None
    print(readme_table(summary))
    print(f"wrote {_shown(args.page)} and its figures in {_shown(args.page.parent / 'results')}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
