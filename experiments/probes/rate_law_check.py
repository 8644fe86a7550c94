"""What the torque-rate action admits: a hand-written law on the rate, through the shipped agent's wrapper.

Found: integral-only control of the creep through a torque rate stops in 1042-1061 m at 70 m/s dry (slip-pi 709 m): with the 0.1 s actuator lag it overshoots the adhesion peak into a limit cycle.

    python -m experiments.probes.rate_law_check GAIN TARGET RELEASE_NM_PER_S

The "policy" sets each wheel's rate to ``clip(GAIN * (TARGET - creep), -1, 1)`` (apply at 40 kN m/s,
release at RELEASE_NM_PER_S, starting from 5 kN m), i.e. integral-only control of the creep. It prints
the braking distance and the locked time per wheel at 70 m/s on dry and wet rail (HSBrake-v0, seed 0).
Measured (docs/learning/journal.md): GAIN 5 / 15 / 30 at 2 %: 1042 / 1060 / 1061 m dry, 1299 / 1307 / 1409 m wet
(slip-pi, PI control at the same 2 %: 709 m / 1290 m): with the 0.1 s actuator lag the loop overshoots
the adhesion peak and settles into a limit cycle.
"""


import sys

import gymnasium as gym
import numpy as np

import brake_env  # noqa: F401  (registers the ids)
from agents.protocol.evaluation import run_episode
from agents.rl.features import creep_features
from experiments.torque_rate import TorqueRateAgent
from experiments.probes._usage import require_args

require_args(__doc__, 3)

GAIN, TARGET, RELEASE = (float(x) for x in sys.argv[1:4])


class RateLaw:
    name = "rate-law"

    def bind(self, env):
        self.env = env.unwrapped
        return self

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        creep = creep_features(obs, self.env.observation_structure, self.env.wheel_radius_m)
        return np.clip(GAIN * (TARGET - creep), -1.0, 1.0), None


for rail in ("dry", "wet"):
    result = run_episode(gym.make("HSBrake-v0", rail=rail), TorqueRateAgent(RateLaw(), 40e3, 5e3, RELEASE), seed=0)
    print(rail, round(result.braking_distance_m, 1), "m, locked s per wheel:", result.locked_duration_s)
