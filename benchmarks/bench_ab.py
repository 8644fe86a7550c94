"""The MEM step of two checkouts, measured alternately: ``python benchmarks/bench_ab.py OTHER [--rounds 5]``.

The machines of this project drift in speed by up to 2x within an hour, so two versions of the kernel are only
comparable when measured side by side in time. OTHER is the root of another checkout of this project (for
example ``git worktree add ../base v0.3`` then ``python benchmarks/bench_ab.py ../base``). Each round runs, in a
fresh process of each checkout in turn (the order alternating), the full stop of ``bench_sim.py`` (70 m/s, 10 kN
m, dry, MEM, one core) twice and keeps the faster; the kernel alone (one call for the whole stop, no Python
between the 10 ms output samples) and the full ``simulate_braking`` are timed apart. Prints each round, the
median of each column and the ratio of the medians, and whether the two stops agree bit for bit.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

PROBE = r"""
import json, os, sys, time
sys.path.insert(0, os.getcwd())
import numpy as np
import brake_env
from brake_env.layout import W_TCMD
from brake_env.simulator import Simulator
brake_env.simulate_braking(10e3, max_duration_s=0.01)           # load numba's cache
full = min((brake_env.simulate_braking(10e3) for _ in range(2)), key=lambda r: r.wall_time_s)
sim = Simulator(brake_env.build_scenario(70.0, "dry", "mem"))
best = None
for _ in range(2):
    sim.reset()
    sim.wh[W_TCMD] = 10e3
    t0 = time.perf_counter()
    sim._run_kernel(10 ** 7)
    wall = time.perf_counter() - t0
    best = wall if best is None else min(best, wall)
print(json.dumps({"kernel_us": 1e6 * best / sim.steps_done, "full_us": 1e6 * full.wall_time_s / full.steps,
                  "stop": [full.braking_time_s, full.braking_distance_m, full.steps]}))
"""


def probe(root: Path) -> dict:
    env = {**os.environ, "NUMBA_NUM_THREADS": "1"}
    out = subprocess.run([sys.executable, "-c", PROBE], cwd=root, env=env, capture_output=True, text=True,
                         check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("other", type=Path, help="the root of the checkout to compare this one with")
    ap.add_argument("--rounds", type=int, default=5)
    args = ap.parse_args(argv)
    other = args.other.resolve()
    if not (other / "brake_env" / "kernels.py").is_file():
        raise SystemExit(f"other = {str(args.other)!r} is not a checkout of this project (no brake_env/kernels.py)")
    if args.rounds < 1:
        raise SystemExit(f"--rounds = {args.rounds} is outside the allowed range [1, inf)")
    roots = {"this": ROOT, "other": other}
    runs: dict[str, list[dict]] = {"this": [], "other": []}
    print(f"this: {ROOT}\nother: {other}\nround   this kernel / full (us per step)   other kernel / full")
    for k in range(args.rounds):
        for name in (("this", "other") if k % 2 == 0 else ("other", "this")):
            runs[name].append(probe(roots[name]))
        a, b = runs["this"][-1], runs["other"][-1]
        print(f"{k + 1:5d}   {a['kernel_us']:8.2f} / {a['full_us']:5.2f}{'':19s}{b['kernel_us']:8.2f} / "
              f"{b['full_us']:5.2f}")
    med = {n: {c: statistics.median(r[c] for r in runs[n]) for c in ("kernel_us", "full_us")} for n in runs}
    print(f"median  {med['this']['kernel_us']:8.2f} / {med['this']['full_us']:5.2f}{'':19s}"
          f"{med['other']['kernel_us']:8.2f} / {med['other']['full_us']:5.2f}")
    print(f"this / other: kernel {med['this']['kernel_us'] / med['other']['kernel_us']:.3f}, "
          f"full stop {med['this']['full_us'] / med['other']['full_us']:.3f}")
    same = runs["this"][0]["stop"] == runs["other"][0]["stop"]
    print("the two stops agree bit for bit (braking time, distance, steps)" if same else
          f"the stops differ: this {runs['this'][0]['stop']}, other {runs['other'][0]['stop']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
