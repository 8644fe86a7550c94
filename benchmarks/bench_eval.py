"""Evaluation speed: the protocol's validation of a trained model (what a training run pays every ``eval_freq``
steps), one episode at a time through ``gymnasium.make`` and all of a suite's episodes in one batch.

    python benchmarks/bench_eval.py [AGENT [SUITE]]

AGENT defaults to the shipped ``ppo`` (the seed and checkpoint agents/policies/manifest.yml names), SUITE to
``validation@1`` (the shipped recipes' validation). It prints, per path, the wall time of the suite's episodes (best of 2, after one warm-up run that fills the
adhesion-limit cache and compiles numba), the env steps they took and the microseconds per env step, each beside
the physics floor on this machine's cores. Both paths give the same scores, which it checks.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402

import brake_env  # noqa: E402,F401
from agents.protocol.evaluation import run_episode  # noqa: E402
from agents.protocol.suites import get_suite  # noqa: E402
from agents.protocol.validation import evaluate_cases  # noqa: E402
from agents.registry import make_agent  # noqa: E402
from brake_env.batch_simulator import max_threads  # noqa: E402
from floor import floor_line, mem_step_us  # noqa: E402


SUITE = get_suite(sys.argv[2] if len(sys.argv) > 2 else "validation@1")


def one_at_a_time(agent) -> tuple[list[float | None], int]:
    """The validation scores episode by episode (the path before the batching) and the env steps taken."""
    scores, steps = [], 0
    for case in SUITE.cases:
        env = gym.make(SUITE.env_id, **case.env)
        r = run_episode(env, agent, case.seed, record_every=10**9, measure=False)
        steps += env.unwrapped._steps
        scores.append(None if any(t is not None for t in r.lock_time_s) else r.over_limit_pct)
    return scores, steps


def batched(agent) -> list[float | None]:
    return [v for eps in evaluate_cases(agent, SUITE)["over_limit_pct"] for v in eps]


def main() -> int:
    agent = make_agent(sys.argv[1] if len(sys.argv) > 1 else "ppo")
    scores, steps = one_at_a_time(agent)                 # warm-up: limits cached, numba compiled
    batched(agent)
    us = mem_step_us()
    cores = max_threads()
    print(f"{agent.name}: {len(SUITE)} episodes of {SUITE.key}, {steps} env steps of 50 Newmark steps")
    print(floor_line(steps, us, 1, "(one core)"))
    print(floor_line(steps, us, cores, f"({cores} cores)"))
    floors = {"one at a time": steps * 50 * us * 1e-6, "batched": steps * 50 * us * 1e-6 / cores}
    results = {}
    for name, run in (("one at a time", lambda: one_at_a_time(agent)[0]), ("batched", lambda: batched(agent))):
        best = np.inf
        for _ in range(2):
            t = time.perf_counter()
            results[name] = run()
            best = min(best, time.perf_counter() - t)
        print(f"{name:14s} validation {best:6.2f} s   {1e6 * best / steps:6.1f} us per env step   "
              f"({best / floors[name]:.1f}x its floor)")
    if results["one at a time"] != results["batched"] or results["batched"] != scores:
        raise SystemExit("the two paths scored the validation differently")
    print("scores identical on both paths")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
