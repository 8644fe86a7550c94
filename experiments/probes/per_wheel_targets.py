"""How flat the stop is in one wheel's creep target: the slip controller's PI loop at the creep-oracle's

Found: halving one wheel's creep target costs 1.1-2.2 % of braking distance and a quarter off 0.2-0.5 %: one wheel's exploration is buried in the others', hence the learned agent's one shared target (version 0.4).
target on three wheels, and a scaled target on the fourth.

    python -m experiments.probes.per_wheel_targets

At 70 m/s (HSBrake-v0, seed 1), with 1.64 % on dry rail and 4.5 % on wet rail for the other wheels, it
prints the braking distance for the fourth wheel's target at 0.5, 0.75, 1 and 1.25 times that. Measured
(docs/learning/journal.md, version 0.4), wheel 1: dry 705.8 / 698.5 / 696.9 / 700.2 m, wet 1213.0 / 1200.5 /
1197.8 / 1200.3 m; wheel 3 within 0.2 % of that, wheel 0 (leading) x 0.5: 712.0 / 1216.3 m. Halving one
wheel's target costs 1.1-2.2 %, a quarter off 0.2-0.5 %: one wheel's exploration is buried in the others'.
"""


import gymnasium as gym
import numpy as np

import brake_env  # noqa: F401  (registers the ids)
from agents.baselines.slip_loop import INITIAL_TORQUE_NM, creep_pi_torques
from experiments.probes._usage import require_args

require_args(__doc__, 0)


def braking_distance(rail: str, targets: list[float], seed: int = 1, speed_mps: float = 70.0) -> float:
    env = gym.make("HSBrake-v0", rail=rail, initial_speed_mps=speed_mps)
    u = env.unwrapped
    obs, _ = env.reset(seed=seed)
    integral = np.full(4, INITIAL_TORQUE_NM)
    while True:
        q = u.decode_observation(obs)
        torque = creep_pi_torques(np.asarray(targets), q["wheel_speed_rad_s"], q["train_speed_mps"], integral,
                                  u.wheel_radius_m, u.control_interval_s, u.max_torque_nm)
        obs, _, term, trunc, info = env.step(np.clip(2 * torque / u.max_torque_nm - 1, -1, 1).astype(np.float32))
        if term or trunc:
            return info["braking"]["braking_distance_m"] if "braking" in info else float("inf")


if __name__ == "__main__":
    for rail, base in (("dry", 0.0164), ("wet", 0.045)):
        for wheel in (1, 3, 0):
            row = []
            for factor in (0.5, 0.75, 1.0, 1.25):
                targets = [base] * 4
                targets[wheel] = base * factor
                row.append(f"x{factor:g}: {braking_distance(rail, targets):.1f} m")
            print(f"{rail} rail, wheel {wheel}: " + ", ".join(row))
