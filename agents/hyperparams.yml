# Hyperparameters keyed by env id, then algorithm (RL Baselines3 Zoo style).
# env_kwargs: the training distribution (passed to gymnasium.make); eval_env_kwargs: the periodic
# evaluation's scenario (default: the env id's own). policy_kwargs may name activation_fn as a string.
# learned: PPO choosing per-wheel creep targets every control step for the fixed PI loop of slip-pi
# (agents/creep_control.py); it starts at slip-pi's 2 % (initial_action), and learns from the reward alone
_learned: &learned
  action: creep_target
  features: creep
  env_kwargs:
    initial_speed_mps: [50.0, 90.0]
    rail: [dry, wet, change]
    irregularity: [sinusoid, random]
  n_envs: 32
  vec_env: batched
  normalize: {norm_obs: true, norm_reward: true, gamma: 0.99}
  policy: MlpPolicy
  n_steps: 64
  batch_size: 512
  n_epochs: 5
  learning_rate: 3.0e-4
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  max_grad_norm: 0.5
  policy_kwargs: {net_arch: [64, 64], log_std_init: -2.0, activation_fn: tanh}
  initial_action: -0.6667
  shaping: {deceleration_mps2: 2.5}
  # no terminate_on_lock: under exploration noise a termination that can never pay makes releasing the
  # trailing wheels the optimum (docs/agents.md, learned-a/-b); the env's own lock term penalises locks
  protocol: {eval_freq: 50000}
  eval_freq: 1000000000
  n_eval_episodes: 1
  checkpoint_freq: 100000

HSBrake-v0:
  learned: *learned
  ppo:
    # PPO warm-started by behaviour cloning of the slip controller, then trained on the reward
    # (docs/agents.md: PPO from scratch settles at the optimal constant torque).
    features: creep
    env_kwargs:
      initial_speed_mps: [50.0, 90.0]
      rail: [dry, dry, wet, change]
      irregularity: [sinusoid, random, smooth]
    n_envs: 32
    vec_env: batched
    normalize: {norm_obs: true, norm_reward: true, gamma: 0.995}
    policy: MlpPolicy
    n_steps: 64
    batch_size: 256
    n_epochs: 3
    learning_rate: 1.0e-5
    gamma: 0.995
    gae_lambda: 0.95
    clip_range: 0.05
    ent_coef: 0.0
    max_grad_norm: 0.5
    policy_kwargs: {net_arch: [128, 128], log_std_init: -3.0, activation_fn: tanh}
    pretrain: {demonstrator: slip-pi, episodes: 48, epochs: 30, log_std: -3.0}
    shaping: {deceleration_mps2: 2.5}
    terminate_on_lock: 1.0
    eval_freq: 10000
    n_eval_episodes: 2
    checkpoint_freq: 10000
  sac:
    features: creep
    initial_action: -0.3
    env_kwargs:
      initial_speed_mps: [50.0, 90.0]
      rail: [dry, dry, wet, change]
      irregularity: [sinusoid, random, smooth]
    n_envs: 1
    vec_env: batched
    normalize: {norm_obs: true, norm_reward: false, gamma: 0.995}
    policy: MlpPolicy
    buffer_size: 200000
    batch_size: 256
    learning_starts: 5000
    learning_rate: 3.0e-4
    gamma: 0.995
    tau: 0.005
    train_freq: 1
    gradient_steps: 1
    policy_kwargs: {net_arch: [128, 128]}
    eval_freq: 25000
    n_eval_episodes: 2
    checkpoint_freq: 25000
HSBrakeFast-v0:
  learned:
    <<: *learned
    env_kwargs: {initial_speed_mps: [50.0, 90.0], rail: [dry, wet, change]}
  ppo:
    features: creep
    env_kwargs: {initial_speed_mps: [50.0, 90.0], rail: [dry, wet, change]}
    n_envs: 32
    vec_env: batched
    normalize: {norm_obs: true, norm_reward: true, gamma: 0.995}
    policy: MlpPolicy
    n_steps: 64
    batch_size: 256
    n_epochs: 10
    learning_rate: 3.0e-4
    gamma: 0.995
    gae_lambda: 0.95
    clip_range: 0.2
    ent_coef: 0.0
    policy_kwargs: {net_arch: [128, 128], log_std_init: -1.5, activation_fn: tanh}
    eval_freq: 25000
    n_eval_episodes: 2
    checkpoint_freq: 25000
  sac:
    features: creep
    env_kwargs: {initial_speed_mps: [50.0, 90.0], rail: [dry, wet, change]}
    n_envs: 1
    vec_env: batched
    normalize: {norm_obs: true, norm_reward: false, gamma: 0.995}
    policy: MlpPolicy
    buffer_size: 200000
    batch_size: 256
    learning_starts: 5000
    learning_rate: 3.0e-4
    gamma: 0.995
    train_freq: 1
    gradient_steps: 1
    policy_kwargs: {net_arch: [128, 128]}
    eval_freq: 25000
    n_eval_episodes: 2
    checkpoint_freq: 25000
HSBrakeRandom-v0:
  learned:
    <<: *learned
    env_kwargs: {}
  # the id's own distribution (50-90 m/s; dry, wet or a sudden change; random track profile):
  # the HSBrake-v0 recipes without their env_kwargs
  ppo:
    features: creep
    n_envs: 32
    vec_env: batched
    normalize: {norm_obs: true, norm_reward: true, gamma: 0.995}
    policy: MlpPolicy
    n_steps: 64
    batch_size: 256
    n_epochs: 3
    learning_rate: 3.0e-4
    gamma: 0.995
    gae_lambda: 0.95
    clip_range: 0.2
    ent_coef: 0.0
    max_grad_norm: 0.5
    policy_kwargs: {net_arch: [128, 128], log_std_init: -1.5, activation_fn: tanh}
    initial_action: -0.3
    shaping: {deceleration_mps2: 2.5}
    terminate_on_lock: 1.0
    eval_freq: 20000
    n_eval_episodes: 2
    checkpoint_freq: 20000
  sac:
    features: creep
    initial_action: -0.3
    n_envs: 1
    vec_env: batched
    normalize: {norm_obs: true, norm_reward: false, gamma: 0.995}
    policy: MlpPolicy
    buffer_size: 200000
    batch_size: 256
    learning_starts: 5000
    learning_rate: 3.0e-4
    gamma: 0.995
    tau: 0.005
    train_freq: 1
    gradient_steps: 1
    policy_kwargs: {net_arch: [128, 128]}
    eval_freq: 25000
    n_eval_episodes: 2
    checkpoint_freq: 25000
