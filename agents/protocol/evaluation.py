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

from brake_env.env import unbatch_infos
from brake_env.env_config import EnvConfig
from brake_env.layout import W_SLIDE_ONSET
from brake_env.limits import PeakAdhesionBatch, adhesion_limit
from brake_env.vector_env import HSBrakeVectorEnv, batch_groups
from brake_env.wsp_env import HSBrakeWSPVectorEnv, WSPEnvConfig

from .scores import episode_eta, failed

__all__ = ["EpisodeResult", "EpisodeMeter", "run_episode", "run_episodes", "env_config_for", "evaluate_case",
           "evaluate_cases_batched", "summarise", "format_table", "comparison_table", "TABLE_COLUMNS"]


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
    eta: float = math.nan                   # adhesion utilisation: limit / distance, 0 when failed (scores.py)
    series: dict[str, list] = field(default_factory=dict)
    # HSBrakeWSP-v0's figures per wheel (air_l, valve_actuations, sliding_energy_j, max_slip); empty elsewhere
    wsp: dict[str, list] = field(default_factory=dict)

    def row(self) -> dict[str, Any]:
        d = {k: v for k, v in self.__dict__.items() if k != "series"}
        d["locked_duration_total_s"] = float(sum(self.locked_duration_s))
        return d


def scenario_label(sc: dict[str, Any]) -> str:
    """"70 m/s dry": the label of a scenario in tables and figures."""
    return f"{sc['initial_speed_mps']:g} m/s {sc['rail']}"


class EpisodeMeter:
    """The per-step measurements of a batch of k episodes (one per simulator): maximum creep and adhesion
    utilisation above the lock cut-off, and the speed series every ``record_every`` steps. Row by row (the
    arithmetic of row i never depends on the others), so a batch of one and a batch of many measure alike."""

    def __init__(self, sims: list[Any], record_every: int = 5, measure: bool = True) -> None:
        self.sims = sims
        self.peaks = PeakAdhesionBatch([sim.scenario for sim in sims])
        self.cutoff = np.array([sim.scenario.numerics.lock_cutoff_speed_mps for sim in sims])
        self.record_every, self.measure = record_every, measure
        k = len(sims)
        self.steps = np.zeros(k, dtype=np.int64)
        self.max_creep = np.zeros(k)
        self.used: list[list[float]] = [[] for _ in range(k)]
        self.avail: list[list[float]] = [[] for _ in range(k)]
        self.series = [{"t_s": [0.0], "speed_mps": [sim.speed_mps], "wheel_speed_rad_s": [sim.wheel_speed_rad_s.tolist()],
                        "wheel_radius_m": sim.scenario.train.Rw} for sim in sims]

    def step(self, rows: np.ndarray, info: dict[str, np.ndarray], ended: np.ndarray) -> None:
        """After a step of the episodes ``rows``: ``info`` holds their step infos as arrays (len(rows), ...) and
        ``ended`` which of them ended with it."""
        self.steps[rows] += 1
        v = info["speed_mps"]
        if self.measure:
            hot = np.flatnonzero(v > self.cutoff[rows])
            if hot.size:
                at = rows[hot]
                self.max_creep[at] = np.maximum(self.max_creep[at], np.abs(info["creep"][hot]).max(axis=1))
                peak = self.peaks(at, v[hot], info["contact_force_n"][hot], info["travel_m"][hot])
                used = info["adhesion_force_n"][hot].sum(axis=1)
                avail = peak.sum(axis=1)
                for j, r in enumerate(at):
                    self.used[r].append(float(used[j]))
                    self.avail[r].append(float(avail[j]))
        for j in np.flatnonzero((self.steps[rows] % self.record_every == 0) | ended):
            series = self.series[rows[j]]
            series["t_s"].append(float(info["time_s"][j]))
            series["speed_mps"].append(float(v[j]))
            series["wheel_speed_rad_s"].append(info["wheel_speed_rad_s"][j].tolist())

    def result(self, i: int, agent_name: str, seed: int, summary: dict[str, Any], episode_return: float) -> EpisodeResult:
        """The EpisodeResult of row i once its episode has ended (``summary``: its env's braking summary)."""
        scenario = self.sims[i].scenario
        limit = adhesion_limit(scenario).braking_distance_m
        dist = summary["braking_distance_m"]
        avail = self.avail[i]
        result = EpisodeResult(
            agent=agent_name, scenario=summary["scenario"], seed=seed,
            stopped=summary["stopped"], braking_distance_m=dist, braking_time_s=summary["braking_time_s"],
            locked_duration_s=summary["locked_duration_s"],
            max_creep=float(self.max_creep[i]) if self.measure else math.nan,
            adhesion_utilisation=float(np.sum(self.used[i]) / np.sum(avail)) if avail else math.nan,
            daf_leading=summary["daf"][0], daf_trailing=summary["daf"][3], limit_distance_m=limit,
            over_limit_pct=(100.0 * (dist / limit - 1.0)) if dist else None, episode_return=float(episode_return),
            lock_time_s=summary["lock_time_s"], series=self.series[i],
            wsp={key: summary[key] for key in WSP_FIGURES if key in summary})
        result.eta = episode_eta(result)
        return result


WSP_FIGURES = ("air_l", "valve_actuations", "sliding_energy_j", "max_slip")
_METER_KEYS = ("speed_mps", "creep", "contact_force_n", "travel_m", "adhesion_force_n", "time_s", "wheel_speed_rad_s")


def run_episode(env: gym.Env, agent, seed: int, record_every: int = 5, measure: bool = True) -> EpisodeResult:
    """Run one episode with ``agent`` (SB3 predict protocol) from ``env.reset(seed=seed)``: the one-env path, step
    by step through ``env`` and its wrappers. With ``measure`` false the per-step measurements (maximum creep,
    adhesion utilisation) are skipped and read NaN: the distances, lock times and return are the same, for the
    protocol's scoring, which needs only those. :func:`run_episodes` runs many episodes in one batch with the
    same results, bit for bit."""
    u = env.unwrapped
    agent.bind(env)
    obs, info = env.reset(seed=seed)
    agent.on_reset(env, info, 0)
    meter = EpisodeMeter([u.simulator], record_every, measure)
    state, start, ret = None, True, 0.0
    one = np.zeros(1, dtype=np.int64)
    while True:
        action, state = agent.predict(obs, state, np.array([start]), True)
        start = False
        obs, reward, terminated, truncated, info = env.step(action)
        ret += reward
        ended = bool(terminated or truncated)
        meter.step(one, {k: np.asarray(info[k])[None] for k in _METER_KEYS}, np.array([ended]))
        if ended:
            break
    return meter.result(0, getattr(agent, "name", type(agent).__name__), seed, u.braking_summary(), ret)


# the HSBrake entry points: the config class each builds, and its vector env
_ENTRY_POINTS = {"brake_env.env:HSBrakeEnv": (EnvConfig, HSBrakeVectorEnv),
                 "brake_env.wsp_env:HSBrakeWSPEnv": (WSPEnvConfig, HSBrakeWSPVectorEnv)}


def env_config_for(env_id: str, env_kwargs: dict[str, Any] | None = None):
    """The :class:`~brake_env.env_config.EnvConfig` that ``gymnasium.make(env_id, **env_kwargs)`` builds (an HSBrake id:
    its registered keywords, then ``env_kwargs``; a WSP id: a :class:`~brake_env.wsp_env.WSPEnvConfig`)."""
    spec = gym.spec(env_id)
    if spec.entry_point not in _ENTRY_POINTS:
        raise ValueError(f"env_id = {env_id!r}: not an HSBrake id (its entry point is {spec.entry_point!r})")
    if spec.max_episode_steps is not None:
        raise ValueError(f"env_id = {env_id!r} registers max_episode_steps: the batched evaluation does not add a "
                         "TimeLimit")
    config_class = _ENTRY_POINTS[spec.entry_point][0]
    return config_class().replace(**{**spec.kwargs, **(env_kwargs or {})})


def _vector_class(config: EnvConfig) -> type:
    """The vector env of a config's kind (the table above)."""
    return next(vector for kind, vector in _ENTRY_POINTS.values() if type(config) is kind)


def run_episodes(episodes: list[tuple[Any, Any, int]], record_every: int = 5, measure: bool = True,
                 num_threads: int | None = None, on_result=None, stop_on_slide: bool = False) -> list[EpisodeResult]:
    """Every episode of ``episodes`` ((agent, EnvConfig, seed) each) stepped in one batch: the episodes whose configs
    one vector env can hold (:func:`brake_env.vector_env.batch_groups`) share one
    :class:`~brake_env.vector_env.HSBrakeVectorEnv` (autoreset disabled), and each agent predicts once per control
    step for all its episodes of that batch (its rows; an agent's rows keep their order). An ended episode leaves
    the batch. The results are those of :func:`run_episode` on each episode alone, bit for bit (tested), given
    agents whose rows do not depend on each other (SB3's ``predict`` with a torch policy does not guarantee it;
    the shipped agents do, :mod:`agents.rl.policy_net`). ``on_result(i, result)`` is called as episode i ends.
    ``stop_on_slide``: an episode ends at its first slide (a wheel locked for the sliding duration above the
    cut-off), which already makes it a failure with eta 0: its result is the episode up to there (not stopped,
    no distance), and the batch stops paying for a stop that may run on to its time limit. The failure flags,
    eta and the distances of every other episode are those of the full run (the protocol's validation uses it)."""
    results: list[EpisodeResult | None] = [None] * len(episodes)
    configs = [config for _, config, _ in episodes]
    for group in batch_groups(configs):
        venv = _vector_class(configs[group[0]])(configs=[configs[i] for i in group], autoreset_mode="disabled",
                                                prewarm=False, num_threads=num_threads)
        try:
            _run_group(venv, [episodes[i] for i in group], group, results, record_every, measure, on_result,
                       stop_on_slide)
        finally:
            venv.close()
    return results


def _run_group(venv, episodes, index, results, record_every, measure, on_result, stop_on_slide=False) -> None:
    n = venv.num_envs
    obs, infos = venv.reset(seed=[seed for _, _, seed in episodes])
    reset_infos = unbatch_infos(infos, n)
    owners: dict[int, list[int]] = {}
    agents: dict[int, Any] = {}
    for row, (agent, _, _) in enumerate(episodes):
        owners.setdefault(id(agent), []).append(row)
        agents[id(agent)] = agent
    plan = []
    for key, rows in owners.items():
        agent = agents[key]
        agent.bind(venv.envs[rows[0]])
        agent.on_reset_batch([venv.envs[r] for r in rows], [reset_infos[r] for r in rows])
        plan.append([agent, np.array(rows), None, np.ones(len(rows), dtype=np.bool_)])
    meter = EpisodeMeter([env.simulator for env in venv.envs], record_every, measure)
    returns = np.zeros(n)
    live = np.ones(n, dtype=np.bool_)
    actions = np.zeros((n, 4), dtype=np.float32)
    while live.any():
        for entry in plan:
            agent, rows, state, starts = entry
            if live[rows].any():
                out, entry[2] = agent.predict(obs[rows], state, starts, True)
                actions[rows] = out
                entry[3] = np.zeros(len(rows), dtype=np.bool_)
        stepped = np.flatnonzero(live)
        obs, rewards, terminated, truncated, infos = venv.step(actions)
        returns[stepped] += rewards[stepped]
        ended = (terminated | truncated)[stepped]
        meter.step(stepped, {k: infos[k][stepped] for k in _METER_KEYS}, ended)
        finished = stepped[ended]
        if stop_on_slide:
            onset = venv.batch.state["wh"][:n, W_SLIDE_ONSET, :]
            slid_now = np.flatnonzero(live & ~np.isin(np.arange(n), finished) & (onset >= 0.0).any(axis=1))
            if slid_now.size:
                mask = np.zeros(n, dtype=np.bool_)
                mask[slid_now] = True
                venv.retire(mask)
                finished = np.concatenate([finished, slid_now])
        for row in finished:
            live[row] = False
            agent, _, seed = episodes[row]
            res = meter.result(row, getattr(agent, "name", type(agent).__name__), seed,
                               venv.envs[row].braking_summary(), returns[row])
            results[index[row]] = res
            if on_result is not None:
                on_result(index[row], res)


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


def evaluate_cases_batched(cases: list[dict[str, Any]], trust: bool = False, record_every: int = 5,
                           num_threads: int | None = None, on_result=None) -> list[EpisodeResult]:
    """:func:`evaluate_case` for every case (``agent_name``, ``env_id``, ``env_kwargs``, ``seed``), all in one batch
    (:func:`run_episodes`; one agent object per name): the same results, in the order of ``cases``."""
    import brake_env  # noqa: F401

    from ..registry import make_agent

    agents: dict[str, Any] = {}
    episodes = []
    for case in cases:
        name = case["agent_name"]
        if name not in agents:
            agents[name] = make_agent(name, trust=trust or case.get("trust", False))
        episodes.append((agents[name], env_config_for(case["env_id"], case["env_kwargs"]), case["seed"]))
    return run_episodes(episodes, record_every, True, num_threads, on_result)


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
    ("eta", "eta", "{:.3f}"),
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
            "over_limit_pct": mean("over_limit_pct"), "eta": float(np.mean([r.eta for r in rs])),
            "failed": int(sum(failed(r) for r in rs)), "episode_return": mean("episode_return"),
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
    means, etas, fails = {}, {}, {}
    for a in agents:
        mine = [by[(sc, a)] for sc in scenarios if (sc, a) in by]
        vals = [r["over_limit_pct"] for r in mine]
        means[a] = None if any(v is None for v in vals) else float(np.mean(vals))
        etas[a] = float(np.mean([r["eta"] for r in mine]))
        fails[a] = f"{sum(r['failed'] for r in mine)} / {sum(r['episodes'] for r in mine)}"
    order = sorted(agents, key=lambda a: -etas[a])
    lines += ["", "Across the scenarios (each scenario's mean, then their mean): eta (adhesion-limited distance / "
              "distance; 0 for a stop that slid or did not end), the distance over the adhesion limit, and the "
              "failed episodes:", "",
              "| | " + " | ".join(order) + " |", "|---" * (len(order) + 1) + "|",
              "| eta | " + " | ".join(f"{etas[a]:.3f}" for a in order) + " |",
              "| over the limit | " + " | ".join("-" if means[a] is None else f"{means[a]:+.1f} %" for a in order) + " |",
              "| failed | " + " | ".join(fails[a] for a in order) + " |"]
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
