algo: ppo
env: HSBrake-v0
hyperparameters:
  batch_size: 256
  checkpoint_freq: 10000
  clip_range: 0.05
  ent_coef: 0.0
  env_kwargs:
    initial_speed_mps:
    - 50.0
    - 90.0
    irregularity:
    - sinusoid
    - random
    - smooth
    rail:
    - dry
    - dry
    - wet
    - change
  eval_freq: 10000
  features: creep
  gae_lambda: 0.95
  gamma: 0.995
  learning_rate: 1.0e-05
  max_grad_norm: 0.5
  n_envs: 4
  n_epochs: 3
  n_eval_episodes: 2
  n_steps: 512
  normalize:
    gamma: 0.995
    norm_obs: true
    norm_reward: true
  policy: MlpPolicy
  policy_kwargs:
    activation_fn: tanh
    log_std_init: -3.0
    net_arch:
    - 128
    - 128
  pretrain:
    demonstrator: slip-pi
    episodes: 48
    epochs: 30
    log_std: -3.0
  shaping:
    deceleration_mps2: 2.5
  terminate_on_lock: 1.0
  vec_env: dummy
seed: 0
timesteps: 8192
