"""Score any agent on a benchmark suite: ``python -m agents.benchmark AGENT ... --suite test``.

An AGENT is

- a named agent of ``evaluate.py`` (``slip-pi``, ``creep-oracle``, ``optimal-constant``, ``wsp``, ``ppo``,
  ``sac``, ``learned``, ``constant:TORQUE_NM``);
- a run folder of ``train.py`` (its protocol-chosen checkpoint ``eval/model_N_steps.zip`` where it has one, else
  its final model; the table says which) or a saved model ``.zip``;
- a policy of your own as ``module:attr`` (``attr`` may be dotted, and the module is imported from the working
  directory too): an object with stable-baselines3's ``predict(obs, state, episode_start, deterministic)``, or
  a callable from a batch of observations ``(n, 14)`` to a batch of actions ``(n, 4)``, both in
  ``HSBrake-v0``'s own spaces (observation as the env returns it, action in [-1, 1] per wheel). If ``attr`` is a
  class or a function of no arguments, it is called once to build the policy.

Each agent's episodes of the suite run in one batch through the native vector env, one ``predict`` per
control step for all of them (:func:`agents.protocol.evaluation.run_episodes`); a policy whose rows do not
depend on each other gets the scores of one episode at a time, bit for bit. The table gives per agent the
IQM of eta (adhesion-limited distance / distance; 0 for a stop that slid or never ended) with its 95 %
stratified bootstrap CI over the suite's episodes (rliable), the mean eta, the failure rate and the IQM of
the distance over the limit; ``--out`` writes every episode and the aggregates as JSON.
"""

from __future__ import annotations

import argparse
import importlib
import inspect
import json
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .base import Agent
from .protocol.scores import BOOTSTRAP_REPS, failed, group_matrix, iqm, iqm_ci, slid
from .protocol.suites import Suite, get_suite, suite_names

__all__ = ["OutsidePolicy", "load_outside_policy", "resolve_agent", "benchmark", "format_table", "main"]


class OutsidePolicy(Agent):
    """A policy written outside the project as an agent: ``policy`` has SB3's ``predict`` or maps a batch of
    observations to a batch of actions. Its actions are checked: shape (n, 4), finite (a NaN is refused with the
    policy's name, not stepped)."""

    def __init__(self, policy: Any, name: str) -> None:
        if not (hasattr(policy, "predict") or callable(policy)):
            raise ValueError(f"agent {name!r}: {type(policy).__name__} has no predict() and is not callable")
        self.policy, self.name = policy, name

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        obs = np.asarray(observation, dtype=np.float32)
        single = obs.ndim == 1
        batch = obs[None] if single else obs
        if hasattr(self.policy, "predict"):
            out = self.policy.predict(batch, state, episode_start, deterministic)
            actions, state = (out if isinstance(out, tuple) else (out, state))
        else:
            actions = self.policy(batch)
        actions = np.asarray(actions, dtype=np.float32)
        if actions.shape != (batch.shape[0], 4):
            raise ValueError(f"agent {self.name!r}: returned actions of shape {actions.shape} for {batch.shape[0]} "
                             f"observations; expected ({batch.shape[0]}, 4)")
        if not np.all(np.isfinite(actions)):
            raise ValueError(f"agent {self.name!r}: returned a NaN or infinite action")
        return (actions[0] if single else actions), state


def load_outside_policy(spec: str) -> OutsidePolicy:
    """``module:attr`` as an :class:`OutsidePolicy` (a ValueError naming what is missing)."""
    module_name, _, attr = spec.partition(":")
    if not module_name or not attr:
        raise ValueError(f"agent {spec!r}: a policy of your own is module:attr")
    if str(Path.cwd()) not in sys.path:
        sys.path.insert(0, str(Path.cwd()))
    try:
        obj: Any = importlib.import_module(module_name)
    except ImportError as err:
        raise ValueError(f"agent {spec!r}: cannot import {module_name!r} ({err})") from None
    for part in attr.split("."):
        if not hasattr(obj, part):
            raise ValueError(f"agent {spec!r}: {module_name} has no attribute {attr!r}")
        obj = getattr(obj, part)
    if inspect.isclass(obj) or (inspect.isfunction(obj) and not inspect.signature(obj).parameters):
        obj = obj()                        # a factory: build the policy once
    return OutsidePolicy(obj, spec)


def _is_outside(spec: str) -> bool:
    head = spec.split(":", 1)[0]
    return ":" in spec and not spec.startswith("constant:") and "/" not in head and not Path(spec).exists()


@dataclass
class Resolved:
    """An agent built from its name, and what the name meant."""

    spec: str
    agent: Any
    means: str


def resolve_agent(spec: str, trust: bool = False) -> Resolved:
    """The agent a command-line name stands for, and a line saying what it means."""
    from .registry import describe_agent, make_agent

    if _is_outside(spec):
        return Resolved(spec, load_outside_policy(spec), f"{spec}: a policy of your own")
    agent = make_agent(spec, trust=trust)
    agent.name = spec
    return Resolved(spec, agent, describe_agent(spec))


def benchmark(agents: list[str | Any], suite: str | Suite = "test", reps: int = BOOTSTRAP_REPS,
              num_threads: int | None = None, trust: bool = False, on_result=None) -> dict[str, Any]:
    """Run every agent on every case of ``suite`` and score it; agents are names (see the module) or agent
    objects (anything with ``predict``). Returns ``{"suite", "fingerprint", "agents": [{"agent", "means",
    "groups", "episodes", aggregates...}]}``."""
    from .protocol.evaluation import env_config_for, run_episodes

    chosen = suite if isinstance(suite, Suite) else get_suite(suite)
    resolved = []
    for a in agents:
        if isinstance(a, str):
            resolved.append(resolve_agent(a, trust))
        else:
            obj = a if isinstance(a, Agent) else OutsidePolicy(a, getattr(a, "name", type(a).__name__))
            resolved.append(Resolved(getattr(obj, "name", type(obj).__name__), obj, "an agent object"))
    names = [r.spec for r in resolved]
    if len(set(names)) != len(names):
        raise ValueError(f"agents {names}: each agent may be named once")
    configs = [env_config_for(chosen.env_id, case.env) for case in chosen.cases]
    episodes = [(r.agent, config, case.seed) for r in resolved for config, case in zip(configs, chosen.cases)]
    t0 = time.perf_counter()
    results = run_episodes(episodes, record_every=10**9, measure=False, num_threads=num_threads, on_result=on_result)
    wall = time.perf_counter() - t0
    n = len(chosen.cases)
    rows = []
    for k, r in enumerate(resolved):
        mine = results[k * n:(k + 1) * n]
        rows.append(_agent_row(r, chosen, mine, reps))
    return {"suite": chosen.key, "fingerprint": chosen.fingerprint(), "env_id": chosen.env_id,
            "episodes": n, "wall_s": wall, "agents": rows}


def _agent_row(r: Resolved, suite: Suite, results: list, reps: int) -> dict[str, Any]:
    per_episode = []
    for case, res in zip(suite.cases, results):
        fail = failed(res)
        per_episode.append({"group": case.group, "seed": case.seed, "eta": res.eta, "failed": fail,
                            "slid": slid(res), "stopped": res.stopped,
                            "braking_distance_m": res.braking_distance_m, "limit_distance_m": res.limit_distance_m,
                            "over_limit_pct": None if fail else res.over_limit_pct})
        if res.wsp:                     # HSBrakeWSP-v0: the EN 15595-style figures
            per_episode[-1].update(_wsp_figures(res))
    groups = suite.groups
    eta_by_group = [[e["eta"] for e in per_episode if e["group"] == g] for g in groups]
    m = group_matrix(eta_by_group)
    point, lo, hi = iqm_ci(m, reps)
    pct = [e["over_limit_pct"] for e in per_episode]
    clean = [p for p in pct if p is not None]
    wsp = {}
    if per_episode and "air_l" in per_episode[0]:
        wsp = {"mean_air_l": float(np.mean([e["air_l"] for e in per_episode])),
               "mean_valve_actuations": float(np.mean([e["valve_actuations"] for e in per_episode])),
               "max_sliding_energy_kj": float(np.max([e["max_sliding_energy_kj"] for e in per_episode])),
               "max_slip": float(np.max([e["max_slip"] for e in per_episode]))}
    return {"agent": r.spec, "means": r.means, **wsp, "iqm_eta": point, "ci95_eta": [lo, hi],
            "mean_eta": float(np.mean(m)), "worst_eta": float(np.min(m)),
            "failure_rate": float(np.mean([e["failed"] for e in per_episode])),
            "iqm_over_limit_pct": iqm(np.asarray(clean)[:, None]) if clean else None,
            "group_mean_eta": dict(zip(groups, [float(np.mean(g)) for g in eta_by_group])),
            "episodes": per_episode}


def _wsp_figures(res) -> dict[str, Any]:
    """An HSBrakeWSP-v0 episode's figures: the stopping-distance extension against the adhesion limit (%, any stop),
    the air (free litres let in and out, all wheels), the valve actuations, each wheel's sliding energy (kJ) and the
    largest slip."""
    dist = res.braking_distance_m
    energy = [e / 1e3 for e in res.wsp["sliding_energy_j"]]
    return {"extension_pct": None if dist is None else 100.0 * (dist / res.limit_distance_m - 1.0),
            "air_l": float(sum(res.wsp["air_l"])), "valve_actuations": int(sum(res.wsp["valve_actuations"])),
            "sliding_energy_kj": energy, "max_sliding_energy_kj": float(max(energy)),
            "max_slip": float(max(res.wsp["max_slip"]))}


def format_table(report: dict[str, Any]) -> str:
    """The printed table: one line per agent, best IQM eta first."""
    head = (f"{'agent':<28} {'IQM eta':>8} {'95 % CI':>16} {'mean eta':>9} {'worst':>6} {'failed':>7} "
            f"{'IQM over limit':>15}")
    lines = [f"suite {report['suite']} ({report['episodes']} episodes, {report['env_id']}, fingerprint "
             f"{report['fingerprint']})", head, "-" * len(head)]
    for row in sorted(report["agents"], key=lambda r: -r["iqm_eta"]):
        lo, hi = row["ci95_eta"]
        ci = f"[{lo:.3f}, {hi:.3f}]" if math.isfinite(lo) else "-"
        pct = "-" if row["iqm_over_limit_pct"] is None else f"{row['iqm_over_limit_pct']:+.2f} %"
        lines.append(f"{row['agent']:<28} {row['iqm_eta']:>8.3f} {ci:>16} {row['mean_eta']:>9.3f} "
                     f"{row['worst_eta']:>6.3f} {100 * row['failure_rate']:>6.1f}% {pct:>15}")
    lines.append("eta = adhesion-limited distance / distance (1: the limit; 0: slid or did not stop); CI: 95 % "
                 "stratified bootstrap over the suite's episodes (rliable)")
    rows = [r for r in report["agents"] if "mean_air_l" in r]
    if rows:
        head = f"{'agent':<28} {'air L':>8} {'actuations':>11} {'max sliding energy kJ':>22} {'max slip':>9}"
        lines += ["", head, "-" * len(head)]
        for row in sorted(rows, key=lambda r: -r["iqm_eta"]):
            lines.append(f"{row['agent']:<28} {row['mean_air_l']:>8.0f} {row['mean_valve_actuations']:>11.0f} "
                         f"{row['max_sliding_energy_kj']:>22.0f} {row['max_slip']:>9.3f}")
        lines.append("per episode (mean): free air let in and out of the four cylinders, valve actuations; over "
                     "the suite: the largest sliding energy of a wheel and the largest slip")
    return "\n".join(lines)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m agents.benchmark", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("agents", nargs="+", metavar="AGENT")
    p.add_argument("--suite", default="test", help=f"one of {', '.join(suite_names())} (default: test)")
    p.add_argument("--out", type=Path, default=None, help="write OUT/SUITE.json (every episode and the aggregates)")
    p.add_argument("--jobs", type=int, default=None, help="numba threads of the batch (default: every core)")
    p.add_argument("--reps", type=int, default=BOOTSTRAP_REPS, help="bootstrap resamples (default 2000)")
    p.add_argument("--trust", action="store_true", help="also load run folders that hold pickles (they run code)")
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    prog = "python -m agents.benchmark"
    try:
        suite = get_suite(args.suite)
    except ValueError as err:
        raise SystemExit(f"{prog}: --suite: {err}") from None
    if args.jobs is not None and args.jobs < 1:
        raise SystemExit(f"{prog}: --jobs = {args.jobs}: must be at least 1")
    if args.reps < 100:
        raise SystemExit(f"{prog}: --reps = {args.reps}: must be at least 100")
    if args.out is not None:
        from brake_env.atomic_io import OutputError, check_writable

        try:
            check_writable(args.out, "--out")
        except OutputError as err:
            raise SystemExit(f"{prog}: {err}") from None
    resolved = []
    for spec in args.agents:
        try:
            resolved.append(resolve_agent(spec, args.trust))
        except (ValueError, FileNotFoundError) as err:
            raise SystemExit(f"{prog}: {err}") from None
    for r in resolved:
        print(r.means)
    from tqdm import tqdm

    total = len(resolved) * len(suite.cases)
    with tqdm(total=total, desc=f"{suite.key}", unit="episode", disable=not sys.stderr.isatty()) as bar:
        report = benchmark([r.agent for r in resolved], suite, args.reps, args.jobs,
                           on_result=lambda i, res: bar.update(1))
    for row, r in zip(report["agents"], resolved):
        row["agent"], row["means"] = r.spec, r.means
    print(format_table(report))
    print(f"({total} episodes in {report['wall_s']:.0f} s)")
    if args.out is not None:
        from brake_env.atomic_io import atomic_write_json

        from .protocol.aggregate import json_safe

        path = args.out / f"{suite.key}.json"
        atomic_write_json(path, json_safe(report))
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
