"""Evaluation speed: the protocol's validation of a trained PPO model (what a training run pays every
``eval_freq`` steps), with the lean deterministic predict and with SB3's own predict.

    python benchmarks/bench_eval.py [MODEL]

MODEL defaults to the shipped ``ppo`` (the seed and checkpoint agents/policies/manifest.yml names). It prints, per
path, the wall time of the six validation episodes (best of 2, after one warm-up run that fills the
adhesion-limit cache and compiles numba), the env steps they took and the microseconds per step. Both
paths give the same scores, which it checks. Torch runs on one thread, as in training.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402
import torch  # noqa: E402

import brake_env  # noqa: E402,F401
from agents.protocol.suites import VALIDATION  # noqa: E402
from agents.protocol.validation import evaluate_cases  # noqa: E402
from agents.registry import make_agent  # noqa: E402
from floor import floor_line, mem_step_us  # noqa: E402


def inner(agent):
    return agent.policy if hasattr(agent, "policy") else agent


def main() -> int:
    torch.set_num_threads(1)
    agent = make_agent(sys.argv[1] if len(sys.argv) > 1 else "ppo")
    rl = inner(agent)
    if rl._lean is None:
        raise SystemExit(f"{rl.name}: not a plain PPO policy; the lean path does not apply")
    lean = rl._lean
    steps = {"n": 0}
    predict = rl.predict

    def counting(*args, **kwargs):
        steps["n"] += 1
        return predict(*args, **kwargs)

    rl.predict = counting
    scores = {}
    evaluate_cases(agent, VALIDATION)                      # warm-up: limits cached, numba compiled
    us = mem_step_us()
    steps["n"] = 0
    evaluate_cases(agent, VALIDATION)
    floor_s = steps["n"] * 50 * us * 1e-6
    print(floor_line(steps["n"], us, 1, "(the six episodes' physics, one core)"))
    for name, path in (("lean predict", lean), ("SB3 predict", None)):
        rl._lean = path
        best = np.inf
        for _ in range(2):
            steps["n"] = 0
            t = time.perf_counter()
            res = evaluate_cases(agent, VALIDATION)
            best = min(best, time.perf_counter() - t)
        scores[name] = res["over_limit_pct"]
        print(f"{name:14s} validation {best:6.2f} s   {steps['n']} env steps   {1e6 * best / steps['n']:6.1f} us per step"
              f"   ({best / floor_s:.1f}x the floor)")
    rl._lean = lean
    if scores["lean predict"] != scores["SB3 predict"]:
        raise SystemExit("the two paths scored the validation differently")
    print("scores identical on both paths")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
