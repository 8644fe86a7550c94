"""Where a training run's time goes: ``python benchmarks/bench_train.py --algo ppo --timesteps 65536``.

Trains one seed of a shipped recipe (``agents/rl/hyperparams.yml``, HSBrake-v0, or ``--env HSBrakeWSP-v0``: there
a held-decision recipe counts its steps in decisions) through ``train.py``'s own code path in this process, with
timers around: the batched kernel (``BatchSimulator.advance_steps``), the env step around it (the native vector
env and SB3's wrapper stack: the env's Python), the gradient updates (``model.train``) and the protocol's
validation (``ProtocolCallback.evaluate``); the rest is SB3's rollout (policy forward passes, the buffer,
callbacks) and start-up. Prints env steps/s, the wall and each part's share, beside the physics floor (Newmark
steps x us per step / cores, the us per step measured on the same kernel in this process). Numba compiles
before the timed part (``warm_numba_cache``).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))


class Timers:
    """Seconds spent in each wrapped function; the kernel's calls are counted apart inside validation."""

    def __init__(self) -> None:
        self.seconds = {"kernel": 0.0, "kernel in validation": 0.0, "env": 0.0, "gradient": 0.0, "validation": 0.0}
        self.newmark = 0
        self.in_validation = False

    def wrap(self, owner, name: str, key: str) -> None:
        original = getattr(owner, name)
        timers = self

        def timed(*args, **kwargs):
            t0 = time.perf_counter()
            if key == "validation":
                timers.in_validation = True
            try:
                return original(*args, **kwargs)
            finally:
                if key == "validation":
                    timers.in_validation = False
                where = "kernel in validation" if key == "kernel" and timers.in_validation else key
                timers.seconds[where] += time.perf_counter() - t0

        setattr(owner, name, timed)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--algo", default="ppo", choices=("ppo", "sac", "learned"))
    p.add_argument("--env", default="HSBrake-v0", choices=("HSBrake-v0", "HSBrakeWSP-v0"))
    p.add_argument("--timesteps", type=int, default=65536)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="a recipe override, as train.py")
    args = p.parse_args(argv)

    from agents.protocol import validation
    from agents.rl import sb3_vec_env
    from agents.training.experiment import main as train_main
    from brake_env import batch_simulator
    from brake_env.studies.runner import warm_numba_cache
    from floor import mem_step_us

    warm_numba_cache()
    us, cores = mem_step_us(), 2
    timers = Timers()
    original_advance = batch_simulator.BatchSimulator.advance_steps

    def counting(self, tb, n_steps, mask=None):
        import numpy as np

        if not timers.in_validation:
            timers.newmark += int(n_steps) * (self.size if mask is None else int(np.count_nonzero(mask)))
        return original_advance(self, tb, n_steps, mask)

    batch_simulator.BatchSimulator.advance_steps = counting
    timers.wrap(batch_simulator.BatchSimulator, "advance_steps", "kernel")
    timers.wrap(sb3_vec_env.BatchedVecEnv, "step_wait", "env")
    timers.wrap(validation.ProtocolCallback, "evaluate", "validation")
    import stable_baselines3 as sb3

    timers.wrap({"ppo": sb3.PPO, "learned": sb3.PPO, "sac": sb3.SAC}[args.algo], "train", "gradient")
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        code = train_main(["--algo", args.algo, "--env", args.env, "--timesteps", str(args.timesteps), "--seed",
                           str(args.seed), "--out", str(Path(tmp) / "run"), "--no-progress", "--set",
                           "checkpoint_freq=100000000", *[a for s in args.set for a in ("--set", s)]])
        wall = time.perf_counter() - t0
    if code != 0:
        return code
    t = timers.seconds
    floor = timers.newmark * us * 1e-6 / cores
    parts = [("batched kernel (rollouts)", t["kernel"]), ("env Python (rollouts)", t["env"] - t["kernel"]),
             ("gradient updates (model.train)", t["gradient"]), ("validation (its kernel: "
                                                                f"{t['kernel in validation']:.1f} s)", t["validation"])]
    rest = wall - t["env"] - t["gradient"] - t["validation"]
    print(f"{args.algo} on {args.env}: {args.timesteps} env steps in {wall:.1f} s "
          f"({args.timesteps / wall:.0f} env steps/s)")
    print(f"floor (rollouts): {timers.newmark} Newmark steps x {us:.2f} us / {cores} cores = {floor:.1f} s; the run "
          f"takes {wall / floor:.2f}x its floor")
    for name, sec in parts + [("SB3 rollout, callbacks and start-up (the rest)", rest)]:
        print(f"  {name:<48} {sec:7.1f} s  {100 * sec / wall:5.1f} %")
    return 0


if __name__ == "__main__":
    sys.exit(main())
