"""HSBrakeWSP-v0's vector env: env steps per second beside the physics floor, and against another checkout.

    python benchmarks/bench_wsp.py [--envs 16] [--seconds 10] [--other ../base] [--rounds 3]

``gymnasium.make_vec("HSBrakeWSP-v0", num_envs=N, vectorization_mode="vector_entry_point", num_threads=1)`` on
the WSP training distribution (50-90 m/s; dry, low, very low or a change; the random track profile), its valves
commanded by a fixed pattern (fill, with holds and vents on a few wheels, so that the cylinders, the phonic wheels
and the slides all work; episodes autoreset), on one core. Prints env steps/s, the share of the wall outside the
batched kernel (the env's, sensors' and cylinders' Python) and the floor: Newmark steps x us per MEM step (measured
here, ``floor.mem_step_us``). With ``--other``, the same probe runs alternately in this checkout and in OTHER
(the root of another checkout), ``--rounds`` times each in fresh processes, and prints the medians, their ratio
and whether the two checkouts' episodes agree bit for bit (a hash of every observation and reward of the
first 250 steps).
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
sys.path.insert(0, str(ROOT / "benchmarks"))

PROBE = r"""
import hashlib, json, os, sys, time
sys.path.insert(0, os.getcwd())
import gymnasium as gym
import numpy as np
import brake_env
from brake_env import batch_simulator
n, seconds = int(sys.argv[1]), float(sys.argv[2])
venv = gym.make_vec("HSBrakeWSP-v0", num_envs=n, vectorization_mode="vector_entry_point", num_threads=1,
                    initial_speed_mps=[50.0, 90.0], rail=["dry", "low", "very_low", "change"], irregularity="random")
venv.reset(seed=0)
pattern = np.full((n, 4), 2)
digest = hashlib.sha256()
kernel = [0.0, 0]
advance = batch_simulator.BatchSimulator.advance_steps
def timed(self, tb, n_steps, mask=None):
    t0 = time.perf_counter()
    try:
        return advance(self, tb, n_steps, mask)
    finally:
        kernel[0] += time.perf_counter() - t0
        kernel[1] += int(n_steps) * int(self.size if mask is None else np.count_nonzero(mask))
batch_simulator.BatchSimulator.advance_steps = timed
def step(k):
    a = pattern.copy()
    a[k % n, k % 4] = (k // 7) % 3              # one wheel of one env off the fill at a time
    obs, rew, *_ = venv.step(a)
    if k < 250:                                      # the hash: the first 250 steps, whatever the wall
        digest.update(obs.tobytes()); digest.update(rew.tobytes())
for k in range(50):                                  # numba's cache loaded, the batch warmed
    step(k)
kernel[:] = [0.0, 0]
steps, t0 = 0, time.perf_counter()
while time.perf_counter() - t0 < seconds or steps < 200:
    step(50 + steps)
    steps += 1
wall = time.perf_counter() - t0
print(json.dumps({"env_steps_per_s": steps * n / wall, "outside_kernel": 1.0 - kernel[0] / wall,
                  "newmark": kernel[1], "wall": wall, "env_steps": steps * n, "hash": digest.hexdigest()}))
"""


def probe(root: Path, envs: int, seconds: float) -> dict:
    env = {**os.environ, "NUMBA_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}
    out = subprocess.run([sys.executable, "-c", PROBE, str(envs), str(seconds)], cwd=root, env=env,
                         capture_output=True, text=True)
    if out.returncode != 0:
        raise SystemExit(f"the probe failed in {root}:\n{out.stderr[-2000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--envs", type=int, default=16, help="envs in the vector env (at least 1)")
    ap.add_argument("--seconds", type=float, default=10.0, help="timed seconds per probe (more than 0)")
    ap.add_argument("--other", type=Path, default=None, help="the root of another checkout to compare with")
    ap.add_argument("--rounds", type=int, default=3, help="probes per checkout with --other (at least 1)")
    args = ap.parse_args(argv)
    if args.envs < 1:
        raise SystemExit(f"--envs {args.envs}: must be at least 1")
    if not args.seconds > 0:
        raise SystemExit(f"--seconds {args.seconds}: must be more than 0")
    if args.rounds < 1:
        raise SystemExit(f"--rounds {args.rounds}: must be at least 1")
    from floor import mem_step_us

    us = mem_step_us()
    print(f"HSBrakeWSP-v0 vector env, {args.envs} envs, one core; MEM step {us:.2f} us (floor.mem_step_us)")
    if args.other is None:
        r = probe(ROOT, args.envs, args.seconds)
        floor_s = r["newmark"] * us * 1e-6
        print(f"{r['env_steps_per_s']:.0f} env steps/s ({r['env_steps']} in {r['wall']:.1f} s), "
              f"{100 * r['outside_kernel']:.1f} % of the wall outside the batched kernel")
        print(f"floor: {r['newmark']} Newmark steps x {us:.2f} us / 1 core = {floor_s:.1f} s; the run takes "
              f"{r['wall'] / floor_s:.2f}x its floor")
        return 0
    other = args.other.resolve()
    if not (other / "brake_env" / "wsp_env.py").is_file():
        raise SystemExit(f"--other {args.other}: not the root of a checkout of this project (no brake_env/wsp_env.py)")
    this, that = [], []
    print("round   this (env steps/s, outside the kernel)   other")
    for k in range(args.rounds):
        pair = (ROOT, other) if k % 2 == 0 else (other, ROOT)
        got = {root: probe(root, args.envs, args.seconds) for root in pair}
        this.append(got[ROOT])
        that.append(got[other])
        print(f"{k + 1:5d}   {got[ROOT]['env_steps_per_s']:8.0f}  {100 * got[ROOT]['outside_kernel']:5.1f} %"
              f"                      {got[other]['env_steps_per_s']:8.0f}  {100 * got[other]['outside_kernel']:5.1f} %")
    a = statistics.median(r["env_steps_per_s"] for r in this)
    b = statistics.median(r["env_steps_per_s"] for r in that)
    print(f"median  {a:8.0f}                               {b:8.0f}")
    print(f"this / other: {a / b:.2f}x the env steps per second")
    same = this[0]["hash"] == that[0]["hash"]
    print("the episodes agree bit for bit over the first 250 steps" if same else "the episodes differ")
    return 0


if __name__ == "__main__":
    sys.exit(main())
