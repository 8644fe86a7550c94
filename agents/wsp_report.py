"""The WSP report: ``python -m agents.wsp_report`` writes the tables of docs/wsp.md and its speed / pressure traces
from the committed benchmark reports of the ``wsp`` suite.

It reads every ``docs/results/wsp/*/wsp@1.json`` (written by ``python -m agents.benchmark AGENT ... --suite
wsp --out docs/results/wsp/baselines``), replaces the block between ``<!-- wsp-tables -->`` and
``<!-- /wsp-tables -->`` of docs/wsp.md with the summary and the per-group tables, and draws the traces of one
episode per baseline (``docs/wsp/trace_AGENT.png``: train speed, the estimate and the wheels; cylinder
pressures and valve commands), the kind of record a WSP supplier shows from a test run. ``--check`` exits 1 when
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

ROOT = Path(__file__).resolve().parents[1]
REPORTS = ROOT / "docs" / "results" / "wsp"          # beside the HSBrake-v0 reports of agents.results
PAGE = ROOT / "docs" / "wsp.md"
FIGURES = ROOT / "docs" / "wsp"
SUITE = "wsp@1"
BEGIN, END = "<!-- wsp-tables -->", "<!-- /wsp-tables -->"
TRACE_GROUP = "70 m/s dry to low"
TRACE_AGENTS = ("wsp-tuned", "slip-pi-valves")

__all__ = ["load_rows", "tables", "write_page", "trace", "draw_traces", "build_parser", "main"]


def load_rows(reports: Path = REPORTS, suite: str = SUITE) -> list[dict[str, Any]]:
    """Every agent row of every committed report of ``suite``, best IQM eta first."""
    rows = []
    for path in sorted(reports.glob(f"*/{suite}.json")):
        report = json.loads(path.read_text())
        rows += report["agents"]
    if not rows:
        raise SystemExit(f"no {suite}.json under {reports}: run python -m agents.benchmark ... --suite wsp --out "
                         f"{reports.relative_to(ROOT)}/baselines first")
    return sorted(rows, key=lambda r: -r["iqm_eta"])


def _ci(row) -> str:
    lo, hi = row["ci95_eta"]
    return f"[{lo:.3f}, {hi:.3f}]" if lo is not None and math.isfinite(lo) else "-"


def tables(rows: list[dict[str, Any]]) -> str:
    """The summary table and the per-group table (markdown)."""
    out = ["| agent | IQM eta [95 % CI] | mean eta | worst eta | failed | air per stop (L) | valve actuations "
           "per stop | largest sliding energy of a wheel (kJ) | largest slip |",
           "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        out.append(f"| `{r['agent']}` | {r['iqm_eta']:.3f} {_ci(r)} | {r['mean_eta']:.3f} | {r['worst_eta']:.3f} | "
                   f"{100 * r['failure_rate']:.0f} % | {r['mean_air_l']:.0f} | {r['mean_valve_actuations']:.0f} | "
                   f"{r['max_sliding_energy_kj']:.0f} | {r['max_slip']:.3f} |")
    groups = list(dict.fromkeys(e["group"] for e in rows[0]["episodes"]))
    out += ["", "Per group (mean of its three episodes): eta, the stopping-distance extension against the adhesion "
            "limit, and the air per stop.", "",
            "| group | " + " | ".join(f"`{r['agent']}` eta / extension / air" for r in rows) + " |",
            "|---|" + "---|" * len(rows)]
    for g in groups:
        cells = []
        for r in rows:
            eps = [e for e in r["episodes"] if e["group"] == g]
            ext = [e["extension_pct"] for e in eps if e["extension_pct"] is not None]
            ext_s = f"{np.mean(ext):+.1f} %" if len(ext) == len(eps) else "did not stop"
            fail = sum(e["failed"] for e in eps)
            cells.append(f"{np.mean([e['eta'] for e in eps]):.3f} / {ext_s} / {np.mean([e['air_l'] for e in eps]):.0f} L"
                         + (f" ({fail} failed)" if fail else ""))
        out.append(f"| {g} | " + " | ".join(cells) + " |")
    return "\n".join(out)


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
        rec["est"].append(float(state["est_v"][0]))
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
    page = write_page(tables(load_rows()))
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
    return 0


if __name__ == "__main__":
    sys.exit(main())
