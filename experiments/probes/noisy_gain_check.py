"""The noisy objective of a linear PPO actor along its gain on each wheel's own applied torque.

Found: under its own exploration noise PPO's objective rewards a negative gain on each wheel's applied torque, against the deterministic optimum; a 256 x 256 critic resolved the creep gains instead (ppo version 1.0).

    python -m experiments.probes.noisy_gain_check MODEL DELTAS [LOG_STD_SHIFT]

MODEL: a checkpoint of a run with a linear actor (``net_arch: {pi: []}``), e.g. probe LIN's
``runs/LIN/seed_0/eval/model_700224_steps.zip``; DELTAS: comma-separated shifts of the coefficient on each
wheel's own applied torque in action units (``a_T = 2 T / Tmax - 1``; the law of docs/learning/journal.md, ppo version 1.0,
has 1 there); LOG_STD_SHIFT (default 0): added to the policy's learned log std (-20: no noise). For each
shift it runs the *stochastic* policy (gSDE, its noise redrawn every 10 steps as in training) at 70 m/s on
dry and wet rail (sinusoid, three episode and noise seeds each) and prints the mean braking distance, locked
wheel-seconds and the env's return. docs/learning/journal.md (version 1.0) records the figures.
"""

import sys, numpy as np, torch, gymnasium as gym, brake_env
from agents.rl.loading import load
from experiments.probes._usage import require_args

require_args(__doc__, 2)
torch.set_num_threads(1)
path = sys.argv[1]; deltas = [float(d) for d in sys.argv[2].split(",")]; shift = float(sys.argv[3]) if len(sys.argv) > 3 else 0.0
ag = load(path); inner = ag.policy if hasattr(ag, "policy") else ag
pol = inner.model.policy
W0 = pol.action_net.weight.detach().clone()
with torch.no_grad(): pol.log_std.add_(shift)
env = gym.make("HSBrake-v0"); inner.bind(env)
st = inner.split_structure; sd = np.sqrt(inner.obs_rms.var + inner.epsilon)
tcols = list(range(st["torque"].start, st["torque"].stop))
for d in deltas:
    W = W0.clone()
    for i, c in enumerate(tcols):
        W[i, c] += d * 2.0 * sd[c]          # +d on the a_T coefficient of wheel i's own torque
    with torch.no_grad(): pol.action_net.weight.copy_(W)
    res = []
    for rail in ("dry", "wet"):
        for seed in range(3):
            e = gym.make("HSBrake-v0", initial_speed_mps=70.0, rail=rail, irregularity="sinusoid")
            inner.bind(e); obs, _ = e.reset(seed=seed); torch.manual_seed(100 + seed)
            state, k, ret = None, 0, 0.0
            while True:
                if k % 10 == 0: pol.reset_noise(1)
                x, state = inner.transform(obs, state, np.array([k == 0]))
                with torch.no_grad():
                    a = pol.get_distribution(torch.as_tensor(x[None], dtype=torch.float32)).get_actions(False).numpy()[0]
                obs, r, te, tr, _ = e.step(np.clip(a, -1, 1)); ret += r; k += 1
                if te or tr: break
            sm = e.unwrapped.braking_summary()
            res.append((rail, sm["braking_distance_m"] or np.nan, sum(sm["locked_duration_s"]), ret))
    dry = [r for r in res if r[0] == "dry"]; wet = [r for r in res if r[0] == "wet"]
    f = lambda rs, j: np.mean([r[j] for r in rs])
    print(f"delta {d:+.2f}: dry {f(dry,1):.0f} m lock {f(dry,2):.2f} ret {f(dry,3):.2f} | wet {f(wet,1):.0f} m lock {f(wet,2):.2f} ret {f(wet,3):.2f}")
