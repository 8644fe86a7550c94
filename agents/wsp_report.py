"""The WSP report: ``python -m agents.wsp_report`` writes the tables of docs/wsp.md and its speed / pressure traces
from the committed benchmark reports of the ``wsp`` suite.

It reads every ``docs/results/wsp/*/wsp@1.json`` (written by ``python -m agents.benchmark AGENT ... --suite
wsp --out docs/results/wsp/baselines``), replaces the block between ``<!-- wsp-tables -->`` and
``<!-- /wsp-tables -->`` of docs/wsp.md with the summary and the per-group tables, and draws the traces of one
episode per agent of :data:`TRACE_AGENTS` (``docs/wsp/trace_AGENT.png``: train speed, the estimate and the wheels;
cylinder pressures and valve commands), the kind of record a WSP supplier shows from a test run, and a learned
recipe's validation curve over its seeds (``docs/wsp/learning_curves.png``). ``--check`` exits 1 when
docs/wsp.md's tables differ from what the reports give (a test runs it).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

from brake_env.env_config import ActuatorConfig

from .protocol.scores import BOOTSTRAP_REPS, iqm, iqm_ci, probability_of_improvement
from .results import Entry, _curves, _episode_matrix, _plot_curves, _run_matrix
from .results import load_entries as load_result_entries
from .rl.loading import read_run_config
from .rl.actions import decision_steps

ROOT = Path(__file__).resolve().parents[1]
REPORTS = ROOT / "docs" / "results" / "wsp"          # beside the HSBrake-v0 reports of agents.results
PAGE = ROOT / "docs" / "wsp.md"
FIGURES = ROOT / "docs" / "wsp"
SUITE = "wsp@1"
BEGIN, END = "<!-- wsp-tables -->", "<!-- /wsp-tables -->"
TRACE_GROUP = "70 m/s dry to low"
TRACE_AGENTS = ("wsp-tuned", "slip-pi-valves", "wsp-learned", "wsp-sac")
REFERENCE = "wsp-tuned"                          # the learned WSP's goals are set against it

__all__ = ["load_entries", "load_rows", "goal_groups", "figures", "tables", "control_step_curves", "write_page", "trace", "draw_traces", "build_parser", "main"]


def load_entries(reports: Path = REPORTS, suite: str = SUITE) -> list[Entry]:
    """Every entry of the committed reports of ``suite`` (``agents.results``' two kinds: each agent of
    ``baselines/`` an entry of its own; any other folder a recipe, its ``entry.yml`` naming it and every agent of
    its report one of its seeds), best IQM eta first."""
    try:
        entries, _ = load_result_entries(reports)
    except FileNotFoundError:
        entries = []
    entries = [e for e in entries if suite in e.runs]
    if not entries:
        raise SystemExit(f"no {suite}.json under {reports}: run python -m agents.benchmark ... --suite wsp --out "
                         f"{reports.relative_to(ROOT)}/baselines first")
    return sorted(entries, key=lambda e: -iqm(_scores(e, _groups(e, suite), suite)))


def load_rows(reports: Path = REPORTS, suite: str = SUITE) -> list[dict[str, Any]]:
    """Every agent row (a baseline, or one seed of a recipe) of every committed report of ``suite``."""
    return [row for e in load_entries(reports, suite) for row in e.runs[suite]]


def goal_groups(groups: list[str]) -> list[str]:
    """The low-adhesion and sudden-change groups, on which the learned WSP's goals are set: every group but the
    dry reference."""
    return [g for g in groups if not g.endswith(" dry")]


def _groups(e: Entry, suite: str = SUITE) -> list[str]:
    return list(dict.fromkeys(ep["group"] for ep in e.runs[suite][0]["episodes"]))


def _scores(e: Entry, groups: list[str], suite: str = SUITE) -> np.ndarray:
    """The rows the IQM is taken over: a baseline's episodes, a recipe's seeds (each its mean eta over a group's
    episodes), by group."""
    rows = e.runs[suite]
    return _episode_matrix(rows, groups) if e.kind == "baseline" else _run_matrix(rows, groups)


def figures(e: Entry, only: list[str] | None = None, suite: str = SUITE, reps: int = BOOTSTRAP_REPS) -> dict[str, Any]:
    """An entry's figures over the groups ``only`` (default all): IQM eta with its 95 % stratified bootstrap CI
    (a baseline's rows its episodes; a recipe's its seeds, each the seed's mean eta over a group's episodes, as
    docs/results.md has it), mean and worst eta, failure rate, the episodes that slid, air and valve actuations
    per stop, the largest sliding energy of a wheel and the largest slip, over every seed's episodes."""
    rows = e.runs[suite]
    groups = [g for g in _groups(e, suite) if only is None or g in only]
    point, lo, hi = iqm_ci(_scores(e, groups, suite), reps)
    eps = [ep for row in rows for ep in row["episodes"] if ep["group"] in groups]
    return {"iqm_eta": point, "ci95_eta": [lo, hi], "mean_eta": float(np.mean([ep["eta"] for ep in eps])),
            "worst_eta": float(min(ep["eta"] for ep in eps)),
            "failure_rate": float(np.mean([ep["failed"] for ep in eps])), "slid": int(sum(ep["slid"] for ep in eps)),
            "mean_air_l": float(np.mean([ep["air_l"] for ep in eps])),
            "mean_valve_actuations": float(np.mean([ep["valve_actuations"] for ep in eps])),
            "max_sliding_energy_kj": float(max(ep["max_sliding_energy_kj"] for ep in eps)),
            "max_slip": float(max(ep["max_slip"] for ep in eps)),
            "episode_matrix": _episode_matrix(rows, groups),
            "seeds": {row["agent"]: float(np.mean([ep["eta"] for ep in row["episodes"] if ep["group"] in groups]))
                      for row in rows} if e.kind == "recipe" else {}}


def _label(e: Entry) -> str:
    return f"`{e.label()}` ({len(e.runs[SUITE])} seeds)" if e.kind == "recipe" else f"`{e.name}`"


def _ci(f) -> str:
    lo, hi = f["ci95_eta"]
    return f"[{lo:.3f}, {hi:.3f}]" if lo is not None and math.isfinite(lo) else "-"


def tables(entries: list[Entry], reference: str = REFERENCE, curves: dict[str, dict[str, list]] | None = None) -> str:
    """The summary table, the goals' table (the low-adhesion and sudden-change groups), each recipe's seeds and
    learning curve (``curves``: ``agents.results._curves`` of the entries, computed here if not given) and the
    per-group table (markdown)."""
    groups = _groups(entries[0])
    goal = goal_groups(groups)
    whole = {e.label(): figures(e) for e in entries}
    on_goal = {e.label(): figures(e, goal) for e in entries}
    if curves is None:
        curves = control_step_curves(entries, _curves(entries, BOOTSTRAP_REPS))
    out = ["| agent | IQM eta [95 % CI] | mean eta | worst eta | failed | air per stop (L) | valve actuations "
           "per stop | largest sliding energy of a wheel (kJ) | largest slip |",
           "|---|---|---|---|---|---|---|---|---|"]
    for e in entries:
        f = whole[e.label()]
        out.append(f"| {_label(e)} | {f['iqm_eta']:.3f} {_ci(f)} | {f['mean_eta']:.3f} | {f['worst_eta']:.3f} | "
                   f"{100 * f['failure_rate']:.0f} % | {f['mean_air_l']:.0f} | {f['mean_valve_actuations']:.0f} | "
                   f"{f['max_sliding_energy_kj']:.0f} | {f['max_slip']:.3f} |")
    ref = next((e for e in entries if e.name == reference), None)
    ref_matrix = on_goal[ref.label()]["episode_matrix"] if ref is not None else None
    out += ["", f"On the low-adhesion and sudden-change groups ({len(goal)} of the {len(groups)}), where the learned "
            f"WSP's goals lie: P(better than `{reference}`) is the probability that an episode of the agent uses "
            f"more adhesion than one of `{reference}` on the same group (rliable, ties counting half).", "",
            f"| agent | IQM eta [95 % CI] | mean eta | worst eta | slid | failed | air per stop (L) | "
            f"P(better than `{reference}`) |", "|---|---|---|---|---|---|---|---|"]
    for e in entries:
        f = on_goal[e.label()]
        if ref_matrix is not None and e.name != reference:
            p, lo, hi = probability_of_improvement(f["episode_matrix"], ref_matrix)
            poi = f"{p:.2f} [{lo:.2f}, {hi:.2f}]"
        else:
            poi = "-"
        out.append(f"| {_label(e)} | {f['iqm_eta']:.3f} {_ci(f)} | {f['mean_eta']:.3f} | {f['worst_eta']:.3f} | "
                   f"{f['slid']} | {100 * f['failure_rate']:.0f} % | {f['mean_air_l']:.0f} | {poi} |")
    recipes = [e for e in entries if e.kind == "recipe"]
    for e in recipes:
        seeds = on_goal[e.label()]["seeds"]
        out += ["", f"`{e.label()}`, each seed's mean eta on those groups: "
                + ", ".join(f"{Path(k).name} {v:.3f}" for k, v in seeds.items()) + "."]
        if e.label() in curves:
            name, c = e.label(), curves[e.label()]
            out += ["", f"`{name}`'s learning curve: the IQM over its seeds of the validation eta "
                    f"(`wsp-validation@1`, 8 stops), 95 % CI.", "",
                    "| env steps (10 ms) | " + " | ".join(str(t) for t in c["timesteps"]) + " |",
                    "|---|" + "---|" * len(c["timesteps"]),
                    "| IQM eta | " + " | ".join(f"{v:.3f}" for v in c["iqm"]) + " |",
                    "| 95 % CI | " + " | ".join(f"[{lo:.3f}, {hi:.3f}]" for lo, hi in zip(c["ci_low"], c["ci_high"])) + " |"]
    out += ["", "Per group (mean of its episodes, every seed's for a recipe): eta, the stopping-distance extension "
            "against the adhesion limit, and the air per stop.", "",
            "| group | " + " | ".join(f"{_label(e)} eta / extension / air" for e in entries) + " |",
            "|---|" + "---|" * len(entries)]
    for g in groups:
        cells = []
        for e in entries:
            eps = [ep for row in e.runs[SUITE] for ep in row["episodes"] if ep["group"] == g]
            ext = [ep["extension_pct"] for ep in eps if ep["extension_pct"] is not None]
            ext_s = f"{np.mean(ext):+.1f} %" if len(ext) == len(eps) else "did not stop"
            fail = sum(ep["failed"] for ep in eps)
            cells.append(f"{np.mean([ep['eta'] for ep in eps]):.3f} / {ext_s} / "
                         f"{np.mean([ep['air_l'] for ep in eps]):.0f} L" + (f" ({fail} failed)" if fail else ""))
        out.append(f"| {g} | " + " | ".join(cells) + " |")
    return "\n".join(out)


def control_step_curves(entries: list[Entry], curves: dict[str, dict[str, list]]) -> dict[str, dict[str, list]]:
    """``curves`` with each recipe's training steps counted in the env's 10 ms control steps: a policy that decides
    every ``decision_interval_s`` (its run's config.yml) counts decisions, each that many control steps, so that
    recipes share one axis."""
    out = {}
    for e in entries:
        if e.label() not in curves:
            continue
        repeat = 1
        if e.folders:
            folder = Path(e.folders[0])
            cfg = read_run_config((folder if folder.is_absolute() else ROOT / folder) / "config.yml")
            interval = (cfg.get("hyperparameters") or {}).get("decision_interval_s")
            control = ((cfg.get("hyperparameters") or {}).get("env_kwargs") or {}).get(
                "control_interval_s", ActuatorConfig().control_interval_s)
            repeat = decision_steps(interval, control)
        c = curves[e.label()]
        out[e.label()] = {**c, "timesteps": [int(t) * repeat for t in c["timesteps"]]}
    return out


def write_page(text: str, page: Path = PAGE) -> str:
    """docs/wsp.md with its generated block replaced by ``text``."""
    body = page.read_text()
    if BEGIN not in body or END not in body:
        raise SystemExit(f"{page}: no {BEGIN} ... {END} block")
    head, rest = body.split(BEGIN, 1)
    _, tail = rest.split(END, 1)
    return f"{head}{BEGIN}\n{text}\n{END}{tail}"


def trace(agent_name: str, group: str = TRACE_GROUP) -> dict[str, np.ndarray]:
    """One episode of ``group`` (its first case of the suite) with ``agent_name``: the per-step record."""
    import gymnasium as gym

    import brake_env  # noqa: F401

    from .protocol.suites import get_suite
    from .registry import make_agent

    suite = get_suite(SUITE)
    case = next(c for c in suite.cases if c.group == group)
    env = gym.make(suite.env_id, **case.env)
    agent = make_agent(agent_name).bind(env)
    obs, info = env.reset(seed=case.seed)
    rec: dict[str, list] = {k: [] for k in ("t", "v", "est", "wheel", "pressure", "valve")}
    state, start = None, True
    while True:
        action, state = agent.predict(obs, state, np.array([start]))
        start = False
        obs, _, terminated, truncated, info = env.step(action)
        rec["t"].append(info["time_s"])
        rec["v"].append(info["speed_mps"])
        memory = state[0] if isinstance(state, tuple) else state       # a learned WSP: (loop memory, policy state)
        rec["est"].append(float(memory["est_v"][0]))
        rec["wheel"].append(info["wheel_speed_rad_s"] * env.unwrapped.wheel_radius_m)
        rec["pressure"].append(info["pressure_bar"])
        rec["valve"].append(np.asarray(action))
        if terminated or truncated:
            break
    out = {k: np.asarray(v) for k, v in rec.items()}
    out["change_m"] = info["braking"]["scenario"].get("wet_start_m")
    return out


def draw_traces(folder: Path = FIGURES, agents=TRACE_AGENTS, group: str = TRACE_GROUP, window_s: float = 12.0) -> list[Path]:
    """docs/wsp/trace_AGENT.png for each agent: the first ``window_s`` after the change of rail."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for name in agents:
        r = trace(name, group)
        fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
        ax1.plot(r["t"], r["v"], color="k", lw=1.6, label="train speed")
        ax1.plot(r["t"], r["est"], color="tab:orange", lw=1.2, ls="--", label="estimated speed")
        for j, color in ((0, "tab:blue"), (3, "tab:green")):
            ax1.plot(r["t"], r["wheel"][:, j], color=color, lw=0.8, label=f"wheel {j + 1}")
        ax1.set_ylabel("speed (m/s)")
        ax1.legend(loc="upper right", fontsize=8)
        for j, color in ((0, "tab:blue"), (3, "tab:green")):
            ax2.plot(r["t"], r["pressure"][:, j], color=color, lw=0.9, label=f"cylinder {j + 1}")
        ax2.step(r["t"], 3.8 * r["valve"][:, 0] / 2.0, color="tab:gray", lw=0.5, where="post",
                 label="valve 1 (vent / hold / fill)")
        ax2.set_ylabel("pressure (bar)")
        ax2.set_xlabel("time from brake application (s)")
        ax2.legend(loc="upper right", fontsize=8)
        ax1.set_xlim(0.0, min(float(r["t"][-1]), window_s))
        ax1.set_title(f"{name}, {group} (the first {window_s:g} s)")
        fig.tight_layout()
        path = folder / f"trace_{name}.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        paths.append(path)
    return paths


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m agents.wsp_report", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--check", action="store_true", help="exit 1 if docs/wsp.md's tables differ from the reports")
    p.add_argument("--no-figures", action="store_true", help="tables only")
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    entries = load_entries()
    curves = control_step_curves(entries, _curves(entries, BOOTSTRAP_REPS))
    page = write_page(tables(entries, curves=curves))
    if args.check:
        if page != PAGE.read_text():
            print("docs/wsp.md's tables differ from the reports: run python -m agents.wsp_report")
            return 1
        print("docs/wsp.md's tables agree with the reports")
        return 0
    PAGE.write_text(page)
    print(f"wrote {PAGE.relative_to(ROOT)}")
    if not args.no_figures:
        for path in draw_traces():
            print(f"wrote {path.relative_to(ROOT)}")
        if curves:
            path = _plot_curves(curves, FIGURES / "learning_curves.png")
            print(f"wrote {path.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
