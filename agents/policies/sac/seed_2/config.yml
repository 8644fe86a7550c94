algo: sac
env: HSBrake-v0
hyperparameters:
  action: torque
  batch_size: 256
  buffer_size: 300000
  checkpoint_freq: 50000
  env_kwargs:
    initial_speed_mps:
    - 50.0
    - 90.0
    irregularity:
    - sinusoid
    - random
    rail:
    - dry
    - wet
    - change
  eval_freq: 1000000000
  features: creep
  gamma: 0.99
  gradient_steps: 2
  initial_action: -0.6
  learning_rate: 0.0003
  learning_starts: 5000
  n_envs: 16
  n_eval_episodes: 1
  normalize:
    gamma: 0.99
    norm_obs: true
    norm_reward: true
  policy: MlpPolicy
  policy_kwargs:
    log_std_init: -3.0
    net_arch:
    - 64
    - 64
  protocol:
    eval_freq: 50000
  shaping:
    deceleration_mps2: 2.5
  target_entropy: -12.0
  tau: 0.005
  terminate_on_lock: 0.3
  train_freq: 1
  use_sde: true
  use_sde_at_warmup: true
  vec_env: batched
seed: 2
timesteps: 200000
