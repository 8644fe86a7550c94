algo: learned
env: HSBrakeWSP-v0
hyperparameters:
  action: wsp_creep_target
  batch_size: 512
  checkpoint_freq: 50000
  clip_range: lin_0.2
  creep_saturation: 0.02
  ent_coef: 0.0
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
  gae_lambda: 0.95
  gamma: 0.99
  initial_action: -0.667
  learning_rate: lin_3.0e-4
  max_grad_norm: 0.5
  n_envs: 32
  n_epochs: 5
  n_eval_episodes: 1
  n_steps: 64
  normalize:
    gamma: 0.99
    norm_obs: true
    norm_reward: true
  policy: MlpPolicy
  policy_kwargs:
    activation_fn: tanh
    log_std_init: -2.0
    net_arch:
    - 64
    - 64
  protocol:
    eval_freq: 25000
    restore_rng: true
    suite: wsp-validation@1
  sde_sample_freq: 10
  shaping:
    deceleration_mps2: 1.0
    objective: time
  shared_action: true
  use_sde: true
  vec_env: batched
seed: 404
timesteps: 200000
