algo: sac
env: HSBrakeWSP-v0
hyperparameters:
  action: wsp_creep_target
  batch_size: 256
  buffer_size: 1000000
  checkpoint_freq: 10000
  creep_saturation: 0.02
  creep_target_range:
  - 0.005
  - 0.06
  decision_interval_s: 0.1
  ent_coef: auto_1e-5
  env_kwargs:
    change_rails:
    - - dry
      - low
    - - low
      - dry
    - - dry
      - very_low
    initial_speed_mps:
    - 50.0
    - 90.0
    irregularity: random
    rail:
    - dry
    - low
    - very_low
    - change
  eval_freq: 1000000000
  gamma: 0.96
  gradient_steps: 2
  initial_action: -0.4545
  learning_rate: 0.0003
  learning_starts: 2000
  n_envs: 16
  n_eval_episodes: 1
  normalize:
    gamma: 0.96
    norm_obs: true
    norm_reward: true
  policy: MlpPolicy
  policy_kwargs:
    activation_fn: relu
    log_std_init: -3.0
    net_arch:
      pi:
      - 64
      - 64
      qf:
      - 128
      - 128
    optimizer_kwargs:
      fused: true
  protocol:
    eval_freq: 10000
    restore_rng: true
    suite: wsp-validation@1
  sde_sample_freq: 1
  shaping:
    deceleration_mps2: 1.0
    objective: time
  shared_action: true
  target_entropy: -1.0
  tau: 0.005
  train_freq: 1
  use_sde: true
  use_sde_at_warmup: true
  vec_env: batched
seed: 523
timesteps: 20000
