"""Does a SAC critic see what one decision's torque is worth? Its action slope against the true one.

Found: at 50 ms decisions one decision's true value (+0.0006 in the critic's units) is a tenth of the critic's error on it; at 100 ms it is 2-3 times larger and the critic tracks its sign (sac version 1.1); training on the braking time doubles it against the error at 55 m/s (version 1.2).

    python -m experiments.probes.critic_action_slope MODEL [V0] [RAIL] [DELTA]

MODEL: a SAC checkpoint of a run folder (its ``config.yml`` two levels up gives the training reward), e.g.
``runs/SC/checkpoints/model_200000_steps.zip``; V0 (default 70 m/s), RAIL (default dry), DELTA (default 0.2,
in action units: 0.2 is 2.5 kN m on every wheel's command). The shipped agent brakes one stop (sinusoid,
seed 0); every 2 s of it (at a decision boundary) the env and the agent's state are copied, and from the copy

- **the true value** of raising the four commands by DELTA for that one decision (then the policy again) is
  measured by two rollouts of 5 s, with and without the shift, on the *training* reward (the config's
  shaping and termination on lock), discounted per decision by the config's gamma and divided by the
  checkpoint's reward scale (VecNormalize's return std), i.e. in the critic's own units (to 5 s; at gamma
  0.98 the rest of the horizon weighs 0.98^100 = 13 %);
- **the critic's value** of the same shift is ``min(Q1, Q2)(s, a + DELTA) - min(Q1, Q2)(s, a)``.

It prints both per state, and their means. docs/learning/journal.md (sac, version 1.1) records the figures.
"""

import copy
import pickle
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch
import yaml

import brake_env  # noqa: F401  (registers the ids)
from agents.rl.loading import load
from agents.rl.recipe import training_env_kwargs
from experiments.probes._usage import require_args

require_args(__doc__, 1)

torch.set_num_threads(1)
path = Path(sys.argv[1])
v0 = float(sys.argv[2]) if len(sys.argv) > 2 else 70.0
rail = sys.argv[3] if len(sys.argv) > 3 else "dry"
delta = float(sys.argv[4]) if len(sys.argv) > 4 else 0.2
cfg = yaml.safe_load((path.parent.parent / "config.yml").read_text())["hyperparameters"]
gamma = float(cfg["gamma"])
# the training reward (shaping with its objective, termination on lock and its charge) on this one scenario
train_kwargs = training_env_kwargs(cfg)
reward_keys = ("shaping_deceleration_mps2", "distance_weight", "time_weight", "shaping_potential",
               "terminate_on_lock", "lock_termination_penalty", "lock_termination_deceleration_mps2")
env_kwargs = dict(initial_speed_mps=v0, rail=rail, irregularity="sinusoid",
                  **{k: train_kwargs[k] for k in reward_keys if k in train_kwargs})
env = gym.make("HSBrake-v0", **env_kwargs).unwrapped
agent = load(path)
agent.bind(env)
inner = agent.policy
model = inner.model
vn = path.with_name(path.name.replace("model_", "model_vecnormalize_").replace(".zip", ".pkl"))
with open(vn, "rb") as f:
    scale = float(np.sqrt(pickle.load(f).ret_rms.var + 1e-8))   # VecNormalize divides rewards by this
repeat = agent.repeat


def rollout(env, obs, state, shift, decisions):
    """Discounted training return of `decisions` decisions from a copied state, the first one shifted."""
    ret, disc = 0.0, 1.0
    for k in range(decisions):
        r_dec = 0.0
        for j in range(repeat):
            a, state = agent.predict(obs, state, np.array([False]), True)
            if k == 0:
                a = np.clip(a + shift, -1.0, 1.0).astype(np.float32)
            obs, r, te, tr, _ = env.step(a)
            r_dec += r
            if te or tr:
                return ret + disc * r_dec
        ret += disc * r_dec
        disc *= gamma
    return ret


obs, info = env.reset(seed=0)
agent.on_reset(env, info)
state, start, step, info = None, True, 0, {"time_s": [0.0], "speed_mps": [v0]}
every = int(round(2.0 / env.control_interval_s))
print(f"{'t (s)':>6} {'v (m/s)':>8} {'true dQ':>9} {'critic dQ':>10}")
true_all, critic_all = [], []
while True:
    if step % every == 0 and step > 0 and step % repeat == 0:
        snap_env, snap_obs, snap_state = copy.deepcopy(env), obs.copy(), copy.deepcopy(state)
        a0, _ = agent.predict(snap_obs, copy.deepcopy(snap_state), np.array([False]), True)
        # the policy's input at this decision: the held agent's inner (feature filter) state is its third part
        x = torch.as_tensor(inner.transform(snap_obs[None], copy.deepcopy(snap_state[2]), np.array([False]))[0])
        base = rollout(copy.deepcopy(snap_env), snap_obs, copy.deepcopy(snap_state), 0.0, 100)
        up = rollout(snap_env, snap_obs, snap_state, delta, 100)
        with torch.no_grad():
            a = torch.as_tensor(a0[None])
            q0 = torch.min(*model.critic(x, a)).item()
            q1 = torch.min(*model.critic(x, (a + delta).clamp(-1, 1))).item()
        true_all.append((up - base) / scale)
        critic_all.append(q1 - q0)
        print(f"{float(np.ravel(info['time_s'])[0]):6.1f} {float(np.ravel(info['speed_mps'])[0]):8.2f} {true_all[-1]:+9.4f} {critic_all[-1]:+10.4f}")
    a, state = agent.predict(obs, state, np.array([start]), True)
    start = False
    obs, r, te, tr, info = env.step(a)
    step += 1
    if te or tr:
        break
err = np.asarray(critic_all) - np.asarray(true_all)
print(f"mean over {len(true_all)} states: true {np.mean(true_all):+.4f}, critic {np.mean(critic_all):+.4f}, "
      f"critic - true rms {np.sqrt(np.mean(err ** 2)):.4f} (critic units; DELTA = {delta:+g}); "
      f"stop {env.braking_summary()['braking_distance_m']:.1f} m")
