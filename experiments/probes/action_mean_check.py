"""Where a PPO torque policy's Gaussian action mean sits along one stop.

Found: the torque ppo of version 0.9 kept its action mean outside [-1, 1] on 30 / 17 / 45 / 33 % of the steps per wheel on dry rail (SB3 clips the sample, not the mean), which led to the linear actor of version 1.0.

    python -m experiments.probes.action_mean_check AGENT RAIL

AGENT is a shipped name (``ppo``) or a model path (``runs/NAME/eval/model_N_steps.zip``); the stop is 70 m/s
on RAIL (HSBrake-v0, sinusoid, seed 0). It prints, per wheel, the share of the steps whose action mean is
outside the action space [-1, 1] (SB3 clips the sample, not the mean) and the mean's 5th / 50th / 95th
percentiles. docs/learning/journal.md (version 0.9) records the figures: the shipped ``ppo`` 30 / 17 / 45 / 33 % outside
on dry rail.
"""


import sys

import gymnasium as gym
import numpy as np
import torch

import brake_env  # noqa: F401  (registers the ids)
from agents.registry import make_agent
from experiments.probes._usage import require_args

require_args(__doc__, 2)

agent = make_agent(sys.argv[1])
env = gym.make("HSBrake-v0", initial_speed_mps=70.0, rail=sys.argv[2], irregularity="sinusoid")
agent.bind(env)
obs, info = env.reset(seed=0)
agent.on_reset(env, info)
policy_agent = getattr(agent, "policy", agent)          # a held agent wraps the RLAgent
state, start, means = None, True, []
while True:
    x, _ = policy_agent.transform(obs, state, np.array([start]))
    with torch.no_grad():
        dist = policy_agent.model.policy.get_distribution(torch.as_tensor(x[None]))
        means.append(dist.distribution.mean.numpy()[0])
    action, state = agent.predict(obs, state, np.array([start]), True)
    start = False
    obs, _, terminated, truncated, _ = env.step(action)
    if terminated or truncated:
        break
m = np.array(means)
print(f"{sys.argv[1]} 70 m/s {sys.argv[2]}: {len(m)} steps; share of steps with the mean outside [-1, 1] per wheel "
      f"{np.round((np.abs(m) > 1).mean(axis=0), 2).tolist()}; percentiles 5 / 50 / 95 per wheel "
      f"{np.round(np.percentile(m, [5, 50, 95], axis=0), 2).tolist()}")
