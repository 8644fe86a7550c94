"""Batched simulation: env steps per second of the native vector env against one plain env, over
the batch size N and the thread count, memory per env, and PPO through train.py before and after.

    python benchmarks/bench_vec.py [--quick] [--no-ppo] [--no-memory]

- Throughput: ``gymnasium.make_vec("HSBrake-v0", num_envs=N, vectorization_mode="vector_entry_point",
  num_threads=T)`` stepped with a constant 10 kN m command (episodes autoreset), against one
  ``gymnasium.make("HSBrake-v0")`` env with its wrappers. The two are measured alternately, several
  rounds, and the speed-up is the median of the per-round ratios: this machine's speed drifts
  between runs by up to 30 %, and alternation cancels most of it. Numba's compile time is kept out
  (the kernels are warmed first; compile time is printed apart).
- Memory: resident memory added by a vector env of 1024 envs (and of 64), per env.
- PPO: ``python train.py --algo ppo --env HSBrake-v0`` for the same number of steps with the
  repository's PPO hyperparameters, today's way (``vec_env: dummy``, 4 envs x 512 steps) and
  batched (``vec_env: batched``, 32 envs x 64 steps, the same 2048 steps per update: the shipped setting), without the
  warm start and the periodic evaluation; the steps/s each run prints, in one table.
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402

import brake_env  # noqa: E402,F401
from brake_env import kernels  # noqa: E402
from floor import mem_step_us  # noqa: E402

TORQUE_ACTION = -0.2          # 10 kN m of 25


def single_rate(env, seconds: float) -> float:
    action = np.full(4, TORQUE_ACTION, np.float32)
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        _, _, term, trunc, _ = env.step(action)
        n += 1
        if term or trunc:
            env.reset()
    return n / (time.perf_counter() - t0)


def vector_rate(venv, seconds: float) -> float:
    actions = np.full((venv.num_envs, 4), TORQUE_ACTION, np.float32)
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        venv.step(actions)
        n += venv.num_envs
    return n / (time.perf_counter() - t0)


def rss_bytes() -> int:
    with open("/proc/self/statm") as fh:
        return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")


def throughput(sizes: list[int], threads: list[int], rounds: int, seconds: float) -> None:
    single = gym.make("HSBrake-v0")
    single.reset(seed=0)
    single_rate(single, 0.2)
    us = mem_step_us()
    print(f"floor: {1e6 / (50 * us):.0f} env steps/s per thread (50 Newmark steps x {us:.2f} us each; the physics "
          f"alone), i.e. threads x that")
    print(f"{'N':>4} {'threads':>7} {'env steps/s':>12} {'one env':>9} {'speed-up':>9} {'of floor':>9}")
    for t in threads:
        for n in sizes:
            venv = gym.make_vec("HSBrake-v0", num_envs=n, vectorization_mode="vector_entry_point", num_threads=t)
            venv.reset(seed=0)
            vector_rate(venv, 0.2)
            ratios, rates, ones = [], [], []
            for _ in range(rounds):
                one = single_rate(single, seconds)
                kernels.set_threads(t)
                rate = vector_rate(venv, seconds)
                ratios.append(rate / one)
                rates.append(rate)
                ones.append(one)
            floor = t * 1e6 / (50 * us)
            print(f"{n:>4} {t:>7} {np.median(rates):>12.0f} {np.median(ones):>9.0f} {np.median(ratios):>8.2f}x "
                  f"{np.median(rates) / floor:>8.0%}", flush=True)
            venv.close()


def memory(sizes: list[int]) -> None:
    for n in sizes:
        before = rss_bytes()
        t0 = time.perf_counter()
        venv = gym.make_vec("HSBrake-v0", num_envs=n, vectorization_mode="vector_entry_point")
        venv.reset(seed=0)
        venv.step(np.full((n, 4), TORQUE_ACTION, np.float32))
        added = rss_bytes() - before
        print(f"{n:>5} envs: {added / 2**20:7.1f} MiB resident added, {added / n / 2**10:6.1f} KiB per env, "
              f"built in {time.perf_counter() - t0:.1f} s", flush=True)
        venv.close()
        del venv


def ppo(timesteps: int) -> None:
    runs = {
        "dummy, 4 envs x 512 (today)": ["vec_env=dummy", "n_envs=4", "n_steps=512"],
        "batched, 32 envs x 64": ["vec_env=batched", "n_envs=32", "n_steps=64"],
    }
    common = ["pretrain=null", "eval_freq=1000000000", "checkpoint_freq=1000000000"]
    rates = {}
    with tempfile.TemporaryDirectory() as tmp:
        for label, sets in runs.items():
            cmd = [sys.executable, str(ROOT / "train.py"), "--algo", "ppo", "--env", "HSBrake-v0",
                   "--timesteps", str(timesteps), "--seed", "0", "--out", str(Path(tmp) / label.split(",")[0]),
                   "--no-progress"]
            for item in common + sets:
                cmd += ["--set", item]
            res = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT)
            m = re.search(r"\(([\d.]+) steps/s\)", res.stdout)
            if res.returncode != 0 or m is None:
                print(f"{label}: train.py failed\n{res.stdout}\n{res.stderr}")
                return
            rates[label] = float(m.group(1))
            print(f"PPO {label:<28} {rates[label]:7.0f} env steps/s  ({res.stdout.strip().splitlines()[-1]})",
                  flush=True)
    base, new = rates.values()
    print(f"PPO speed-up of the batched env: {new / base:.2f}x")


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--quick", action="store_true", help="fewer sizes and rounds")
    p.add_argument("--no-ppo", action="store_true")
    p.add_argument("--no-memory", action="store_true")
    p.add_argument("--no-throughput", action="store_true")
    p.add_argument("--ppo-steps", type=int, default=30_000)
    args = p.parse_args()
    top = kernels.max_threads()
    print(f"numba sees {top} threads ({os.cpu_count()} cores); threading layer after warm-up below")
    t0 = time.perf_counter()
    warm = gym.make_vec("HSBrake-v0", num_envs=2, vectorization_mode="vector_entry_point")
    warm.reset(seed=0)
    warm.step(np.zeros((2, 4), np.float32))
    import numba

    print(f"warm-up (numba compile or cache load): {time.perf_counter() - t0:.1f} s; "
          f"threading layer {numba.threading_layer()}")
    sizes = [1, 8, 32] if args.quick else [1, 2, 4, 8, 16, 32, 64]
    threads = sorted({1, top}) if args.quick else list(range(1, top + 1))
    if not args.no_throughput:
        throughput(sizes, threads, rounds=3 if args.quick else 5, seconds=0.5 if args.quick else 1.0)
    if not args.no_memory:
        memory([64, 1024] if not args.quick else [64])
    if not args.no_ppo:
        ppo(args.ppo_steps)
    return 0


if __name__ == "__main__":
    sys.exit(main())
