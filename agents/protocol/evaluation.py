"""One evaluation for every agent: run episodes, measure, compare with the adhesion limit.

Per episode: braking distance and time, time locked per wheel, maximum creep (above the 3 m/s
lock cut-off; below it the creep is regularised and a locked wheel re-adheres), adhesion utilisation
(the mean, over the stop above the cut-off, of the total adhesion force over the total peak
adhesion available at each wheel's load, speed and rail), leading and trailing DAF (wheels 1 and 4),
and the distance over the adhesion limit (brake_env.limits).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np

from brake_env.limits import PeakAdhesion, adhesion_limit

__all__ = ["EpisodeResult", "run_episode", "evaluate_case", "summarise", "format_table", "comparison_table", "TABLE_COLUMNS"]


@dataclass
class EpisodeResult:
    agent: str
    scenario: dict[str, Any]
    seed: int
    stopped: bool
    braking_distance_m: float | None
    braking_time_s: float | None
    locked_duration_s: list[float]
    max_creep: float
    adhesion_utilisation: float
    daf_leading: float
    daf_trailing: float
    limit_distance_m: float
    over_limit_pct: float | None
    episode_return: float
    lock_time_s: list[float | None]
    series: dict[str, list] = field(default_factory=dict)

    def row(self) -> dict[str, Any]:
        d = {k: v for k, v in self.__dict__.items() if k != "series"}
        d["locked_duration_total_s"] = float(sum(self.locked_duration_s))
        return d


def scenario_label(sc: dict[str, Any]) -> str:
    """"70 m/s dry": the label of a scenario in tables and figures."""
    return f"{sc['initial_speed_mps']:g} m/s {sc['rail']}"


def run_episode(env: gym.Env, agent, seed: int, record_every: int = 5, measure: bool = True) -> EpisodeResult:
    """Run one episode with ``agent`` (SB3 predict protocol) from ``env.reset(seed=seed)``. With
    ``measure`` false the per-step measurements (maximum creep, adhesion utilisation) are skipped and
    read NaN: the distances, lock times and return are the same, for the protocol's scoring, which needs
    only those."""
    u = env.unwrapped
    agent.bind(env)
    obs, info = env.reset(seed=seed)
    agent.on_reset(env, info)
    sim = u.simulator
    scenario = sim.scenario
    tr = scenario.train
    peak_adhesion = PeakAdhesion(scenario)
    cutoff = scenario.numerics.lock_cutoff_speed_mps
    state, start, ret, k = None, True, 0.0, 0
    max_creep = 0.0
    used, avail = [], []
    series = {"t_s": [0.0], "speed_mps": [sim.speed_mps], "wheel_speed_rad_s": [sim.wheel_speed_rad_s.tolist()],
              "wheel_radius_m": tr.Rw}
    while True:
        action, state = agent.predict(obs, state, np.array([start]), True)
        start = False
        obs, reward, terminated, truncated, info = env.step(action)
        ret += reward
        k += 1
        v = info["speed_mps"]
        if measure and v > cutoff:
            max_creep = max(max_creep, float(np.max(np.abs(info["creep"]))))
            peak = peak_adhesion(v, info["contact_force_n"], info["travel_m"])
            used.append(float(np.sum(info["adhesion_force_n"])))
            avail.append(float(np.sum(peak)))
        if k % record_every == 0 or terminated or truncated:
            series["t_s"].append(info["time_s"])
            series["speed_mps"].append(v)
            series["wheel_speed_rad_s"].append(info["wheel_speed_rad_s"].tolist())
        if terminated or truncated:
            break
    summary = u.braking_summary()
    limit = adhesion_limit(scenario).braking_distance_m
    dist = summary["braking_distance_m"]
    return EpisodeResult(
        agent=getattr(agent, "name", type(agent).__name__), scenario=summary["scenario"], seed=seed,
        stopped=summary["stopped"], braking_distance_m=dist, braking_time_s=summary["braking_time_s"],
        locked_duration_s=summary["locked_duration_s"], max_creep=max_creep if measure else math.nan,
        adhesion_utilisation=float(np.sum(used) / np.sum(avail)) if avail else math.nan,
        daf_leading=summary["daf"][0], daf_trailing=summary["daf"][3], limit_distance_m=limit,
        over_limit_pct=(100.0 * (dist / limit - 1.0)) if dist else None, episode_return=ret,
        lock_time_s=summary["lock_time_s"], series=series)


def evaluate_case(agent_name: str, env_id: str, env_kwargs: dict[str, Any], seed: int,
                  record_every: int = 5, trust: bool = False) -> EpisodeResult:
    """One (agent, scenario, seed) case, built from names: picklable for process pools (``trust``: see
    :func:`agents.registry.make_agent`)."""
    import brake_env  # noqa: F401  (registers the ids in worker processes)

    from ..registry import make_agent

    env = gym.make(env_id, **env_kwargs)
    try:
        return run_episode(env, make_agent(agent_name, trust=trust), seed, record_every)
    finally:
        env.close()


TABLE_COLUMNS = (
    ("scenario", "scenario", "{}"),
    ("agent", "agent", "{}"),
    ("distance m", "braking_distance_m", "{:.1f}"),
    ("time s", "braking_time_s", "{:.2f}"),
    ("locked s (w1..w4)", "locked_duration_s", "{}"),
    ("max creep", "max_creep", "{:.3f}"),
    ("adh. util.", "adhesion_utilisation", "{:.3f}"),
    ("DAF lead", "daf_leading", "{:.2f}"),
    ("DAF trail", "daf_trailing", "{:.2f}"),
    ("over limit %", "over_limit_pct", "{:+.1f}"),
)


def summarise(results: list[EpisodeResult]) -> list[dict[str, Any]]:
    """Mean over episodes per (scenario, agent), in first-seen order."""
    groups: dict[tuple[str, str], list[EpisodeResult]] = {}
    for r in results:
        groups.setdefault((scenario_label(r.scenario), r.agent), []).append(r)
    rows = []
    for (label, agent), rs in groups.items():
        def mean(name: str) -> float | None:
            vals = [getattr(r, name) for r in rs]
            return None if any(v is None for v in vals) else float(np.mean(vals))

        rows.append({
            "scenario": label, "agent": agent, "episodes": len(rs), "stopped": all(r.stopped for r in rs),
            "braking_distance_m": mean("braking_distance_m"), "braking_time_s": mean("braking_time_s"),
            "locked_duration_s": np.round(np.mean([r.locked_duration_s for r in rs], axis=0), 2).tolist(),
            "max_creep": float(np.max([r.max_creep for r in rs])),
            "adhesion_utilisation": mean("adhesion_utilisation"), "daf_leading": mean("daf_leading"),
            "daf_trailing": mean("daf_trailing"), "limit_distance_m": mean("limit_distance_m"),
            "over_limit_pct": mean("over_limit_pct"), "episode_return": mean("episode_return"),
        })
    return rows


def comparison_table(rows: list[dict[str, Any]]) -> str:
    """The standard comparison as a Markdown table: a row per scenario, a column per agent, each cell the
    braking distance (m) with the distance over the adhesion limit ("locks" when a wheel was locked), then
    the limit; below it the mean over the scenarios of the distance over the limit, per agent, best first.
    ``evaluate.py`` writes it to ``OUT/comparison.md``; the README quotes that file."""
    scenarios = list(dict.fromkeys(r["scenario"] for r in rows))
    agents = list(dict.fromkeys(r["agent"] for r in rows))
    by = {(r["scenario"], r["agent"]): r for r in rows}

    def cell(row: dict[str, Any] | None) -> str:
        if row is None:
            return "-"
        if row["braking_distance_m"] is None:
            return "no stop"
        locked = (not row["stopped"]) or max(row["locked_duration_s"]) > 0.0
        return f"{row['braking_distance_m']:.1f} ({row['over_limit_pct']:+.1f} %)" + (" locks" if locked else "")

    lines = ["| scenario | " + " | ".join(agents) + " | adhesion limit |", "|---" * (len(agents) + 2) + "|"]
    for sc in scenarios:
        limit = next(by[(sc, a)]["limit_distance_m"] for a in agents if (sc, a) in by)
        lines.append(f"| {sc} | " + " | ".join(cell(by.get((sc, a))) for a in agents) + f" | {limit:.1f} |")
    means = {}
    for a in agents:
        vals = [by[(sc, a)]["over_limit_pct"] for sc in scenarios if (sc, a) in by]
        means[a] = None if any(v is None for v in vals) else float(np.mean(vals))
    order = sorted(agents, key=lambda a: np.inf if means[a] is None else means[a])
    lines += ["", "Mean distance over the adhesion limit across the scenarios:", "",
              "| " + " | ".join(order) + " |", "|---" * len(order) + "|",
              "| " + " | ".join("-" if means[a] is None else f"{means[a]:+.1f} %" for a in order) + " |"]
    return "\n".join(lines) + "\n"


def format_table(rows: list[dict[str, Any]]) -> str:
    cells = [[h for h, _, _ in TABLE_COLUMNS]]
    for row in rows:
        line = []
        for _, key, fmt in TABLE_COLUMNS:
            v = row.get(key)
            line.append("-" if v is None else (fmt.format(v) if not isinstance(v, list) else " ".join(f"{x:.2f}" for x in v)))
        cells.append(line)
    widths = [max(len(c[i]) for c in cells) for i in range(len(cells[0]))]
    out = []
    for j, line in enumerate(cells):
        out.append("  ".join(c.rjust(w) if i > 1 else c.ljust(w) for i, (c, w) in enumerate(zip(line, widths))))
        if j == 0:
            out.append("  ".join("-" * w for w in widths))
    return "\n".join(out)
