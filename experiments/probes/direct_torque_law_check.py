"""What a memoryless law on the `ppo` recipe's own inputs can do through the direct-torque action.

Found: a memoryless law on the ppo recipe's own inputs stops in 702.0 m dry and 1293.4 m wet at 70 m/s with K 10, P 30 (slip-pi 709.0 / 1289.9 m); integral action alone (P 0) gives 940.7-966.7 m dry (ppo version 0.9).

    python -m experiments.probes.direct_torque_law_check K P [TARGET [SPEED_MPS]]

Each wheel's command is ``T_cmd = T_obs + Tmax (K (c* - f) - P (c - f))``: ``T_obs`` the observed applied
torque (an input of every torque policy), ``c`` the wheel's creep estimate (floor 0.1 m/s, unsaturated) and
``f`` its 50 ms low-pass copy (the recipes' feature filter), ``c*`` = TARGET (default 2 %). Through the
actuator's lag the command's lead over the applied torque is a rate, so ``K`` is an integral gain and ``P``
(on the creep minus its filtered copy, a derivative estimate) a proportional one: slip-pi's structure, written
as a function of one observation. It prints the braking distance and the locked time per wheel at SPEED_MPS
(default 70 m/s) on dry and wet rail (HSBrake-v0, sinusoid, seed 0; slip-pi 709.0 / 1289.9 m at 70 m/s,
`optimal-constant` 838.1 / 1358.6 m). docs/learning/journal.md (version 0.9) records the figures.
"""


import sys

import gymnasium as gym
import numpy as np

import brake_env  # noqa: F401  (registers the ids)
from agents.rl.features import creep_features
from experiments.probes._usage import require_args

require_args(__doc__, 2)

K, P = float(sys.argv[1]), float(sys.argv[2])
TARGET = float(sys.argv[3]) if len(sys.argv) > 3 else 0.02
SPEED = float(sys.argv[4]) if len(sys.argv) > 4 else 70.0
ALPHA = 1.0 - np.exp(-0.01 / 0.05)          # the 50 ms filter at the 10 ms control interval

for rail in ("dry", "wet"):
    env = gym.make("HSBrake-v0", initial_speed_mps=SPEED, rail=rail, irregularity="sinusoid")
    u = env.unwrapped
    layout = u.observation_structure
    obs, _ = env.reset(seed=0)
    filtered = None
    while True:
        creep = creep_features(obs, layout, u.wheel_radius_m, None, 0.1)
        filtered = creep if filtered is None else filtered + ALPHA * (creep - filtered)
        applied = obs[layout["torque"]] * u.max_torque_nm
        command = np.clip(applied + u.max_torque_nm * (K * (TARGET - filtered) - P * (creep - filtered)),
                          0.0, u.max_torque_nm)
        obs, _, terminated, truncated, _ = env.step((2.0 * command / u.max_torque_nm - 1.0).astype(np.float32))
        if terminated or truncated:
            break
    summary = u.braking_summary()
    print(f"K={K:g} P={P:g} target={TARGET:g} {SPEED:g} m/s {rail}: {summary['braking_distance_m']:.1f} m, "
          f"locked {np.round(summary['locked_duration_s'], 2).tolist()} s")
