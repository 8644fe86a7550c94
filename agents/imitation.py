"""Behaviour cloning warm start: a policy that imitates a rule-based controller, before PPO.

PPO from scratch on HSBrake settles on braking about as well as the best constant torque. A stop
near the adhesion limit asks for fast creep feedback that random exploration rarely meets without
locking a wheel. Pretraining the actor on demonstrations of the slip controller, and the critic on
their discounted returns, gives PPO a start near the limit; PPO then trains the policy further on
the reward alone. The demonstrations come from the same training distribution and wrappers.
"""

from __future__ import annotations


import numpy as np


def collect_demonstrations(venv, demonstrator: str, episodes: int, gamma: float, seed: int = 0) -> dict[str, np.ndarray]:
    """Run the demonstrator on the (unnormalised) vector env; observations, actions, discounted returns."""
    from .registry import make_agent

    n = venv.num_envs
    base = venv.envs[0].unwrapped
    agent = make_agent(demonstrator).bind(base)
    obs_buf, act_buf, ret_buf = [], [], []
    traj_obs = [[] for _ in range(n)]
    traj_act = [[] for _ in range(n)]
    traj_rew = [[] for _ in range(n)]
    venv.seed(seed)
    obs = venv.reset()
    width = base.observation_space.shape[0]
    state, starts, done_eps = None, np.ones(n, dtype=bool), 0
    from tqdm import tqdm

    bar = tqdm(total=episodes, desc=f"demonstrations ({demonstrator})", unit="episode", leave=False)
    while done_eps < episodes:
        raw = obs[:, :width]                      # the env's own observation, before the features
        action, state = agent.predict(raw, state, starts, True)
        new_obs, reward, dones, infos = venv.step(action)
        for i in range(n):
            traj_obs[i].append(obs[i])
            traj_act[i].append(action[i])
            traj_rew[i].append(reward[i])
            if dones[i]:
                g, rets = 0.0, []
                for r in reversed(traj_rew[i]):
                    g = r + gamma * g
                    rets.append(g)
                obs_buf += traj_obs[i]
                act_buf += traj_act[i]
                ret_buf += rets[::-1]
                traj_obs[i], traj_act[i], traj_rew[i] = [], [], []
                done_eps += 1
                bar.update()
        starts = dones
        obs = new_obs
    bar.close()
    return {"obs": np.array(obs_buf, dtype=np.float32), "actions": np.array(act_buf, dtype=np.float32),
            "returns": np.array(ret_buf, dtype=np.float32)}


def pretrain(model, data: dict[str, np.ndarray], obs_rms, return_scale: float, epochs: int = 20,
             batch_size: int = 1024, lr: float = 1e-3, seed: int = 0) -> dict[str, float]:
    """Fit the PPO actor's mean to the demonstrated actions and its critic to their returns (MSE).

    The critic's targets are the returns divided by ``return_scale``, the scale VecNormalize divides
    the rewards by, so that PPO's critic starts in its own units."""
    import torch

    rng = np.random.default_rng(seed)
    obs = np.clip((data["obs"] - obs_rms.mean) / np.sqrt(obs_rms.var + 1e-8), -10, 10).astype(np.float32)
    obs_t = torch.as_tensor(obs)
    act_t = torch.as_tensor(np.clip(data["actions"], -1, 1))
    ret_t = torch.as_tensor(data["returns"] / return_scale)
    policy = model.policy
    params = list(policy.mlp_extractor.parameters()) + list(policy.action_net.parameters()) + \
        list(policy.value_net.parameters())
    opt = torch.optim.Adam(params, lr=lr)
    n = obs.shape[0]
    losses = {}
    for _ in range(epochs):
        perm = rng.permutation(n)
        for k in range(0, n, batch_size):
            idx = torch.as_tensor(perm[k:k + batch_size])
            features = policy.extract_features(obs_t[idx])
            latent_pi, latent_vf = policy.mlp_extractor(features)
            loss_pi = torch.mean((policy.action_net(latent_pi) - act_t[idx]) ** 2)
            loss_vf = torch.mean((policy.value_net(latent_vf).squeeze(-1) - ret_t[idx]) ** 2)
            opt.zero_grad()
            (loss_pi + 0.5 * loss_vf).backward()
            opt.step()
        losses = {"actor_mse": loss_pi.item(), "critic_mse": loss_vf.item()}
    return losses
