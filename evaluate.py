"""Score agents on HSBrake scenarios with one evaluation, print one table, write JSON, CSV, the comparison
table (Markdown, as the README shows it) and figures.

    python evaluate.py --agents ppo optimal-constant wsp --env HSBrake-v0 --initial-speed 70 --rail dry
    python evaluate.py            # the standard comparison (shipped learned agents against the baselines)

Agents: constant:TORQUE_NM, optimal-constant (largest constant torque with no lock, for the episode's
scenario), optimal-constant-dry (the dry-rail optimum applied whatever the rail), wsp (wheel-slide
protection), slip-pi (creep PI control), creep-oracle (the slip controller at the best constant creep
target for the scenario), the shipped learned agents ppo and sac (from the reward alone, on the
torques) and learned (creep targets over the PI loop), or a run folder (its protocol-chosen checkpoint) /
model .zip.
Scenarios: every combination of --initial-speed and --rail; "change" is dry rail turning wet at a
random point 30-300 m ahead (one draw per episode seed). The same seeds serve every agent.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import signal
import sys
import threading
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent
STANDARD_AGENTS = ("ppo", "sac", "learned", "optimal-constant", "optimal-constant-dry", "wsp", "slip-pi", "creep-oracle")
STANDARD_SPEEDS = (50.0, 70.0, 90.0)
STANDARD_RAILS = ("dry", "wet", "change")


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--agents", nargs="+", default=None, help=f"default: {' '.join(STANDARD_AGENTS)}")
    p.add_argument("--env", default="HSBrake-v0")
    p.add_argument("--initial-speed", type=float, nargs="+", default=None, help="m/s (default 50 70 90)")
    p.add_argument("--rail", nargs="+", choices=STANDARD_RAILS, default=None, help="default: dry wet change")
    p.add_argument("--episodes", type=int, default=None,
                   help="episodes per scenario (default: 1 for dry and wet, which are deterministic, 3 for change)")
    p.add_argument("--seed", type=int, default=0, help="first episode seed")
    p.add_argument("--json", type=Path, default=None, help="default: OUT/evaluation.json")
    p.add_argument("--csv", type=Path, default=None, help="default: OUT/evaluation.csv")
    p.add_argument("--out", type=Path, default=Path("results") / "evaluate", help="folder for figures and files")
    p.add_argument("--jobs", type=int, default=None,
                   help="threads of the batched simulation (default: all cores); every episode runs in one batch")
    p.add_argument("--no-figures", action="store_true")
    p.add_argument("--trust", action="store_true",
                   help="also load run folders that hold pickles (made before the JSON format): they run code")
    p.add_argument("--no-progress", action="store_true")
    return p.parse_args(argv)


def check_args(args: argparse.Namespace) -> None:
    """One-line errors naming the argument, before any episode runs."""
    if args.episodes is not None and args.episodes < 1:
        raise SystemExit(f"evaluate.py: --episodes {args.episodes}: must be at least 1")
    if args.jobs is not None and args.jobs < 1:
        raise SystemExit(f"evaluate.py: --jobs {args.jobs}: must be at least 1")
    for v in args.initial_speed or []:
        if not 0.0 < v <= 150.0:
            raise SystemExit(f"evaluate.py: --initial-speed {v:g}: must be within (0, 150] m/s")
    import gymnasium as gym

    import brake_env  # noqa: F401

    if args.env not in gym.registry:
        raise SystemExit(f"evaluate.py: --env {args.env!r} unknown; HSBrake ids: "
                         f"{', '.join(k for k in gym.registry if k.startswith('HSBrake'))}")
    from agents.registry import check_agent_name

    for name in dict.fromkeys(args.agents or STANDARD_AGENTS):
        try:
            check_agent_name(name, args.trust)    # no model loaded yet: every name is checked first
        except (ValueError, FileNotFoundError) as err:
            raise SystemExit(f"evaluate.py: --agents {name}: {err}") from None


def build_cases(args: argparse.Namespace) -> list[dict[str, Any]]:
    agents = args.agents or list(STANDARD_AGENTS)
    speeds = args.initial_speed or list(STANDARD_SPEEDS)
    rails = args.rail or list(STANDARD_RAILS)
    cases = []
    for v in speeds:
        for rail in rails:
            n = args.episodes if args.episodes is not None else (3 if rail == "change" else 1)
            for k in range(n):
                for agent in agents:
                    cases.append({"agent_name": agent, "env_id": args.env,
                                  "env_kwargs": {"initial_speed_mps": v, "rail": rail}, "seed": args.seed + k,
                                  **({"trust": True} if args.trust else {})})
    return cases


def write_csv(rows: list[dict[str, Any]], path: Path) -> None:
    from brake_env.atomic_io import atomic_output

    keys = list(rows[0])
    with atomic_output(path) as tmp, tmp.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=keys)
        w.writeheader()
        for r in rows:
            w.writerow({k: (json.dumps(v) if isinstance(v, list) else v) for k, v in r.items()})


def draw_figures(results, rows, out: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from brake_env.atomic_io import atomic_output

    out.mkdir(parents=True, exist_ok=True)
    written = []
    # the paper's Fig. 4: speed and wheel angular speeds against time, per agent, per scenario (first seed)
    from agents.protocol.evaluation import scenario_label

    first_seed = min(r.seed for r in results)
    by_scenario: dict[str, list] = {}
    for r in results:
        if r.seed == first_seed:
            by_scenario.setdefault(scenario_label(r.scenario), []).append(r)
    for label, rs in by_scenario.items():
        fig, axes = plt.subplots(1, len(rs), figsize=(3.2 * len(rs), 3.0), sharey=True, squeeze=False)
        for ax, r in zip(axes[0], rs):
            t = np.array(r.series["t_s"])
            w = np.array(r.series["wheel_speed_rad_s"]) * r.series["wheel_radius_m"]
            for i in range(4):
                ax.plot(t, w[:, i], lw=0.9, label=f"wheel {i + 1} x Rw")
            ax.plot(t, r.series["speed_mps"], "k--", lw=1.2, label="train")
            dist = "-" if r.braking_distance_m is None else f"{r.braking_distance_m:.0f} m"
            ax.set_title(f"{r.agent}\n{dist}", fontsize=9)
            ax.set_xlabel("t (s)")
        axes[0][0].set_ylabel("speed (m/s)")
        axes[0][0].legend(fontsize=6)
        fig.suptitle(label, fontsize=10)
        fig.tight_layout()
        path = out / f"speeds_{label.replace(' ', '_').replace('/', '')}.png"
        with atomic_output(path) as tmp:
            fig.savefig(tmp, dpi=110, format="png")
        plt.close(fig)
        written.append(path)
    # braking distance per agent per scenario
    scenarios = list(dict.fromkeys(r["scenario"] for r in rows))
    agents = list(dict.fromkeys(r["agent"] for r in rows))
    fig, ax = plt.subplots(figsize=(max(6, 1.1 * len(scenarios)), 3.6))
    width = 0.8 / len(agents)
    for j, agent in enumerate(agents):
        vals = [next((r["braking_distance_m"] or np.nan for r in rows if r["scenario"] == s and r["agent"] == agent), np.nan)
                for s in scenarios]
        ax.bar(np.arange(len(scenarios)) + j * width, vals, width, label=agent)
    limits = [next(r["limit_distance_m"] for r in rows if r["scenario"] == s) for s in scenarios]
    ax.scatter(np.arange(len(scenarios)) + 0.4 - width / 2, limits, marker="_", s=400, c="k", label="adhesion limit",
               zorder=3)
    ax.set_xticks(np.arange(len(scenarios)) + 0.4 - width / 2)
    ax.set_xticklabels(scenarios, rotation=30, ha="right", fontsize=8)
    ax.set_ylabel("braking distance (m)")
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    path = out / "braking_distance.png"
    with atomic_output(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)
    written.append(path)
    return written


def check_outputs(args: argparse.Namespace) -> tuple[Path, Path, Path]:
    """The JSON, CSV and figure folder, each tried for writing before the first episode runs."""
    from brake_env.atomic_io import OutputError, check_writable

    json_path = args.json or args.out / "evaluation.json"
    csv_path = args.csv or args.out / "evaluation.csv"
    try:
        for folder, what in ((args.out, "--out"), (json_path.parent, "--json's folder"), (csv_path.parent, "--csv's folder")):
            check_writable(folder, what)
    except OutputError as err:
        raise SystemExit(f"evaluate.py: {err}") from None
    return json_path, csv_path, args.out


def write_outputs(args: argparse.Namespace, results: list, rows: list[dict[str, Any]], paths: tuple[Path, Path, Path],
                  figures: bool) -> list[Path]:
    """The JSON, CSV and Markdown table of ``results`` and their ``rows`` (each atomically), and the figures."""
    from agents.protocol.evaluation import comparison_table
    from brake_env.atomic_io import atomic_write_json, atomic_write_text

    json_path, csv_path, out = paths
    atomic_write_json(json_path, {"env": args.env, "rows": rows, "episodes": [r.row() for r in results]})
    write_csv(rows, csv_path)
    atomic_write_text(out / "comparison.md", comparison_table(rows))
    written = [json_path, csv_path, out / "comparison.md"]
    if figures:
        written += draw_figures(results, rows, out)
    return written


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    if threading.current_thread() is threading.main_thread():
        # Ctrl-C (SIGINT) ends the job keeping the finished episodes, also where the job was started in the
        # background by a shell, which starts it with SIGINT ignored
        signal.signal(signal.SIGINT, signal.default_int_handler)
    sys.path.insert(0, str(ROOT))
    from tqdm import tqdm

    from agents.protocol.evaluation import EpisodeResult, evaluate_cases_batched, format_table, summarise
    from brake_env.atomic_io import OutputError, describe

    check_args(args)
    paths = check_outputs(args)
    from agents.registry import describe_agent

    for name in dict.fromkeys(args.agents or STANDARD_AGENTS):
        if not name.startswith("constant:") and name not in STANDARD_AGENTS:
            print(describe_agent(name))             # a run folder: which of its models this is
    t0 = time.perf_counter()
    cases = build_cases(args)
    # each finished episode is appended to OUT/episodes.jsonl as it finishes: a crash loses at most one
    finished: dict[int, EpisodeResult] = {}
    log_path = paths[2] / "episodes.jsonl"
    log = log_path.open("w")
    bar = tqdm(total=len(cases), desc="episodes", disable=args.no_progress, leave=False)

    def keep(i: int, result: EpisodeResult) -> None:
        finished[i] = result
        bar.update()
        try:
            log.write(json.dumps({"case": i, **result.row()}) + "\n")
            log.flush()
            os.fsync(log.fileno())
        except OSError as err:
            raise OutputError(err.errno, f"cannot write {log_path}: {describe(err)}") from None

    try:
        results = evaluate_cases_batched(cases, args.trust, num_threads=args.jobs, on_result=keep)
    except KeyboardInterrupt:
        bar.close()
        log.close()
        done = [finished[i] for i in sorted(finished)]
        if done:
            try:
                written = write_outputs(args, done, summarise(done), paths, figures=False)
            except OutputError as err:
                raise SystemExit(f"evaluate.py: interrupted, and {err}") from None
            print(f"\nevaluate.py: interrupted after {len(done)} of {len(cases)} episodes; the finished ones are in "
                  f"{', '.join(str(p) for p in written)} and {log_path}", file=sys.stderr)
        else:
            print(f"\nevaluate.py: interrupted before any of {len(cases)} episodes finished", file=sys.stderr)
        return 130
    except OutputError as err:
        raise SystemExit(f"evaluate.py: {err}") from None
    bar.close()
    log.close()
    rows = summarise(results)
    print(format_table(rows))
    try:
        written = write_outputs(args, results, rows, paths, not args.no_figures)
    except OutputError as err:
        raise SystemExit(f"evaluate.py: {err}") from None
    print(f"\nwrote {', '.join(str(p) for p in written)} ({log_path}: each episode as it finished)")
    print(f"({len(results)} episodes in {time.perf_counter() - t0:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
