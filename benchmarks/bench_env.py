"""Environment speed: env steps per second on HSBrake-v0 (MEM, 10 ms control interval), one env and
two processes, and the overhead of the env over the bare simulator.

    python benchmarks/bench_env.py [--steps 2000]

Each measurement runs a constant 10 kN m command from the reset state (episodes restart when they
end), numba cache warm, best of 3. "bare simulator" is ``Simulator.advance`` with the same torque and
interval in a plain loop; "env (raw)" is ``HSBrakeEnv.step``; "gym.make" adds Gymnasium's wrappers
(TimeLimit, OrderEnforcing, PassiveEnvChecker); "async x2" is ``gymnasium.make_vec(...,
vectorization_mode="async")`` with two worker processes; the last line is the same vector env around a trivial env, the cost of
the inter-process round trip alone.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("NUMBA_NUM_THREADS", "1")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402

import brake_env  # noqa: E402,F401
from floor import floor_line, mem_step_us  # noqa: E402


def best_of(fn, repeat: int = 3) -> float:
    return min(fn() for _ in range(repeat))


def bare_simulator(steps: int) -> float:
    env = gym.make("HSBrake-v0").unwrapped
    env.reset(seed=0)
    sim = env.simulator
    sim.advance(10e3, 0.01)

    def run() -> float:
        sim.reset()
        t0 = time.perf_counter()
        for _ in range(steps):
            if sim.advance(10e3, 0.01):
                sim.reset()
        return (time.perf_counter() - t0) / steps

    return best_of(run)


def env_steps(steps: int, raw: bool) -> float:
    env = gym.make("HSBrake-v0")
    target = env.unwrapped if raw else env
    action = env.unwrapped.torque_to_action(10e3)
    target.reset(seed=0)

    def run() -> float:
        target.reset(seed=0)
        t0 = time.perf_counter()
        for _ in range(steps):
            _, _, term, trunc, _ = target.step(action)
            if term or trunc:
                target.reset()
        return (time.perf_counter() - t0) / steps

    return best_of(run)


def async_steps(steps: int, n: int = 2) -> float:
    envs = gym.make_vec("HSBrake-v0", num_envs=n, vectorization_mode="async")
    action = np.tile(gym.make("HSBrake-v0").unwrapped.torque_to_action(10e3), (n, 1))
    envs.reset(seed=0)
    for _ in range(20):
        envs.step(action)

    def run() -> float:
        t0 = time.perf_counter()
        for _ in range(steps):
            envs.step(action)          # autoreset restarts finished episodes
        return (time.perf_counter() - t0) / (steps * n)

    out = best_of(run)
    envs.close()
    return out


def ipc_floor(steps: int) -> float:
    """The same async x2 vector env around a trivial env (Pendulum): the cost of the IPC alone."""
    envs = gym.make_vec("Pendulum-v1", num_envs=2, vectorization_mode="async")
    action = np.zeros((2, 1), dtype=np.float32)
    envs.reset(seed=0)
    for _ in range(20):
        envs.step(action)
    t0 = time.perf_counter()
    for _ in range(steps):
        envs.step(action)
    envs.close()
    return (time.perf_counter() - t0) / steps


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=2000)
    args = ap.parse_args()
    bare = bare_simulator(args.steps)
    raw = env_steps(args.steps, raw=True)
    wrapped = env_steps(args.steps, raw=False)
    par = async_steps(args.steps)
    floor = ipc_floor(args.steps)
    us = mem_step_us()
    print(f"HSBrake-v0 (MEM, 10 ms control interval = 50 Newmark steps), {args.steps} steps, best of 3, one core each")
    print(f"{floor_line(1, us, 1, 'per control step')} (MEM {us:.2f} us per Newmark step)")
    print(f"bare simulator        {1e6 * bare:7.1f} us per control step  {1 / bare:8.0f} steps/s")
    print(f"env (raw step)        {1e6 * raw:7.1f} us per env step      {1 / raw:8.0f} steps/s   "
          f"overhead {100 * (raw / bare - 1):5.1f} %")
    print(f"gym.make (wrappers)   {1e6 * wrapped:7.1f} us per env step      {1 / wrapped:8.0f} steps/s   "
          f"overhead {100 * (wrapped / bare - 1):5.1f} %")
    print(f"async x2 processes    {1e6 * par:7.1f} us per env step      {1 / par:8.0f} steps/s   "
          f"({bare / par:.2f}x one env)")
    print(f"IPC floor: async x2 around Pendulum-v1 costs {1e6 * floor:.0f} us per vector step on this machine")


if __name__ == "__main__":
    main()
