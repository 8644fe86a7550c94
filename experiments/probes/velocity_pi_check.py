"""What a bounded torque-rate action admits when the law has a proportional part: slip-pi in velocity form.

Found: slip-pi written as a torque rate (its PI law in velocity form) holds the peak: 713 m dry and 1292 m wet at 40 kN m/s, 731 m with the derivative from the 50 ms filter; PPO did not learn it from scratch (ppo version 0.7).

    python -m experiments.probes.velocity_pi_check RATE_NM_PER_S [DERIVATIVE [SPEED_MPS]]

The "policy" sets each wheel's command change per step to slip-pi's PI law written as increments,
``dT = s (Kp (e_k - e_(k-1)) + Ki e_k dt)`` with ``e = 2 % - creep`` and the speed schedule ``s = v / 70``
(agents.baselines.slip_loop), divided by ``RATE * dt`` and clipped to [-1, 1]: the torque-rate action of
``experiments.torque_rate`` with a rate bound of RATE. DERIVATIVE is ``exact`` (the law remembers the last creep)
or ``filter`` (the memoryless form a policy can learn: ``e_k - e_(k-1)`` estimated from the creep minus its
50 ms low-pass copy, the ``feature_filter`` input of the recipes, ``(c - f) / tau * dt``). It prints the braking
distance and the locked time per wheel at SPEED_MPS (default 70 m/s) on dry and wet rail and the sudden change
(HSBrake-v0, seed 0); slip-pi gives 709.0 / 1289.9 m at 70 m/s dry / wet. docs/learning/journal.md (version 0.7)
records the figures.
"""


import math
import sys

import gymnasium as gym
import numpy as np

import brake_env  # noqa: F401  (registers the ids)
from agents.baselines.slip_loop import KI_NM_S, KP_NM
from agents.protocol.evaluation import run_episode
from agents.rl.features import creep_features
from experiments.torque_rate import TorqueRateAgent
from brake_env.env import SPEED_SCALE_MPS
from experiments.probes._usage import require_args

require_args(__doc__, 1)

RATE = float(sys.argv[1])
MODE = sys.argv[2] if len(sys.argv) > 2 else "exact"
SPEED = float(sys.argv[3]) if len(sys.argv) > 3 else 70.0
TAU = 0.05


class VelocityPI:
    name = "velocity-pi"

    def bind(self, env):
        self.env = env.unwrapped
        self.dt = self.env.control_interval_s
        self.alpha = 1.0 - math.exp(-self.dt / TAU)
        return self

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        st = self.env.observation_structure
        creep = creep_features(obs, st, self.env.wheel_radius_m)
        v = np.asarray(obs)[..., st["train_speed"]] * SPEED_SCALE_MPS
        s = np.maximum(v, 1.0) / 70.0
        if state is None or (episode_start is not None and np.any(episode_start)):
            state = creep.copy()
        if MODE == "exact":
            change = creep - state
            state = creep.copy()
        else:                                  # (c - f) / tau estimates dc/dt for a first-order low pass
            state = state + self.alpha * (creep - state)
            change = (creep - state) / TAU * self.dt
        e = 0.02 - creep
        d_torque = s * (KP_NM * (-change) + KI_NM_S * e * self.dt)
        return np.clip(d_torque / (RATE * self.dt), -1.0, 1.0), state


for rail in ("dry", "wet", "change"):
    env = gym.make("HSBrake-v0", rail=rail, initial_speed_mps=SPEED)
    result = run_episode(env, TorqueRateAgent(VelocityPI(), RATE, 8e3), seed=0)
    print(SPEED, rail, MODE, RATE, round(result.braking_distance_m, 1), "m, locked s per wheel:",
          result.locked_duration_s)
