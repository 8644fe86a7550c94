algo: ppo
env: HSBrake-v0
hyperparameters:
  action: torque
  batch_size: 512
  checkpoint_freq: 50000
  clip_range: lin_0.2_0.08
  creep_floor_mps: 0.1
  creep_saturation: 0.02
  ent_coef: 0.0
  env_kwargs:
    initial_speed_mps:
    - 50.0
    - 100.0
    irregularity:
    - sinusoid
    - sinusoid
    - random
    rail:
    - dry
    - wet
    - change
  eval_freq: 1000000000
  feature_filter:
    time_constant_s: 0.05
  features: creep
  gae_lambda: 0.95
  gamma: 0.995
  initial_action: -0.3
  learning_rate: lin_3.0e-4_1.2e-4
  max_grad_norm: 0.5
  n_envs: 32
  n_epochs: 5
  n_eval_episodes: 1
  n_steps: 64
  normalize:
    gamma: 0.995
    norm_obs: true
    norm_reward: true
  policy: MlpPolicy
  policy_kwargs:
    activation_fn: tanh
    log_std_init: -2.0
    net_arch:
      pi: []
      vf:
      - 256
      - 256
  protocol:
    eval_freq: 50000
    restore_rng: true
    suite: validation@2
  sde_sample_freq: 10
  shaping:
    deceleration_mps2: 2.5
    objective: time
  use_sde: true
  vec_env: batched
seed: 232
timesteps: 600000
