# Recipes keyed by env id, then algorithm (RL Baselines3 Zoo style); agents.rl.recipe builds them and
# agents.training.experiment trains them (python train.py --algo ALGO --env ID ...). env_kwargs: the training
# distribution (gymnasium.make keywords); eval_env_kwargs: the periodic evaluation's scenario (default: the id's
# own); policy_kwargs may name activation_fn as a string; lin_X: linear from X to 0 over the run, lin_X_Y: from X
# to Y. Why each part of the HSBrake-v0 recipes is there: docs/agents.md; how they were found: docs/learning/journal.md.
#
# learned, version 0.7: PPO choosing one creep target for the four wheels for slip-pi's PI loop; 100 k steps
# (python train.py --algo learned --timesteps 100000), its checkpoint chosen on validation@2 every 12.5 k steps:
# version 0.6 (200 k steps) stopped half way, its rate and clip range falling as they did over 0.6's first 100 k
_learned: &learned
  action: creep_target
  shared_action: true
  features: creep
  feature_filter: {time_constant_s: 0.05}
  # to 100 m/s, the sinusoid two times in three: above ~88 m/s it throws the wheels onto a bouncing branch
  env_kwargs:
    initial_speed_mps: [50.0, 100.0]
    rail: [dry, wet, change]
    irregularity: [sinusoid, sinusoid, random]
  n_envs: 32
  vec_env: batched
  normalize: {norm_obs: true, norm_reward: true, gamma: 0.99}
  policy: MlpPolicy
  n_steps: 64
  batch_size: 512
  n_epochs: 5
  learning_rate: lin_3.0e-4_1.5e-4
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: lin_0.2_0.1
  ent_coef: 0.0
  max_grad_norm: 0.5
  use_sde: true
  sde_sample_freq: 10
  policy_kwargs: {net_arch: [64, 64], log_std_init: -2.0, activation_fn: tanh}
  initial_action: -0.5
  shaping: {deceleration_mps2: 2.5}
  protocol: {eval_freq: 12500, suite: validation@2}
  eval_freq: 1000000000
  n_eval_episodes: 1
  checkpoint_freq: 50000

HSBrake-v0:
  learned: *learned
  ppo:
    # version 1.4: PPO on the four torques from the reward alone; a linear actor and a 256 x 256 critic, trained
    # on the braking time; 600 k steps (python train.py --algo ppo --timesteps 600000), its checkpoint chosen on
    # validation@2: version 1.1 (1 M steps) stopped at 600 k, its rate and clip range falling as over 1.1's first 600 k
    action: torque
    features: creep
    creep_saturation: 0.02
    creep_floor_mps: 0.1
    feature_filter: {time_constant_s: 0.05}
    env_kwargs:
      initial_speed_mps: [50.0, 100.0]
      rail: [dry, wet, change]
      irregularity: [sinusoid, sinusoid, random]
    n_envs: 32
    vec_env: batched
    normalize: {norm_obs: true, norm_reward: true, gamma: 0.995}
    policy: MlpPolicy
    n_steps: 64
    batch_size: 512
    n_epochs: 5
    learning_rate: lin_3.0e-4_1.2e-4
    gamma: 0.995
    gae_lambda: 0.95
    clip_range: lin_0.2_0.08
    ent_coef: 0.0
    max_grad_norm: 0.5
    use_sde: true
    sde_sample_freq: 10
    policy_kwargs: {net_arch: {pi: [], vf: [256, 256]}, log_std_init: -2.0, activation_fn: tanh}
    initial_action: -0.3
    shaping: {deceleration_mps2: 2.5, objective: time}
    protocol: {eval_freq: 50000, restore_rng: true, suite: validation@2}
    eval_freq: 1000000000
    n_eval_episodes: 1
    checkpoint_freq: 50000
  sac:
    # version 1.3: SAC on the four torques from the reward alone; decisions every 100 ms, trained on the
    # braking time, 8 gradient steps per 16 decisions; its checkpoint chosen on validation@2
    action: torque
    features: creep
    creep_saturation: 0.02
    creep_floor_mps: 0.1
    feature_filter: {time_constant_s: 0.05}
    decision_interval_s: 0.1
    env_kwargs:
      initial_speed_mps: [50.0, 100.0]
      rail: [dry, wet, change]
      irregularity: [sinusoid, sinusoid, random]
      lock_termination_deceleration_mps2: 2.5
    n_envs: 16
    vec_env: batched
    normalize: {norm_obs: true, norm_reward: true, gamma: 0.96}
    policy: MlpPolicy
    buffer_size: 1000000
    batch_size: 256
    learning_starts: 5000
    learning_rate: 3.0e-4
    gamma: 0.96
    tau: 0.005
    train_freq: 1
    gradient_steps: 8
    ent_coef: auto_1e-5
    target_entropy: -4.0
    use_sde: true
    use_sde_at_warmup: true
    sde_sample_freq: 1
    policy_kwargs: {net_arch: {pi: [], qf: [128, 128]}, log_std_init: -3.0, activation_fn: relu, optimizer_kwargs: {fused: true}}
    initial_action: -0.5
    shaping: {deceleration_mps2: 2.5, objective: time}
    terminate_on_lock: 0.3
    protocol: {eval_freq: 50000, restore_rng: true, suite: validation@2}
    eval_freq: 1000000000
    n_eval_episodes: 1
    checkpoint_freq: 50000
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
  # the id's own distribution (50-90 m/s; dry, wet or a sudden change; random track profile)
  learned:
    <<: *learned
    env_kwargs: {}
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
HSBrakeWSP-v0:
  ppo:
    # development (no shipped version): PPO on the valves (MultiDiscrete fill / hold / vent) from the reward alone,
    # from the train's own sensors; the time objective
    action: torque               # the env's own action: here the valves
    env_kwargs:
      initial_speed_mps: [50.0, 90.0]
      rail: [dry, low, very_low, change]
      change_rails: [[dry, low], [low, dry], [dry, very_low]]
      irregularity: random
    n_envs: 16
    vec_env: batched
    normalize: {norm_obs: true, norm_reward: true, gamma: 0.995}
    policy: MlpPolicy
    n_steps: 128
    batch_size: 512
    n_epochs: 5
    learning_rate: lin_3.0e-4
    gamma: 0.995
    gae_lambda: 0.95
    clip_range: lin_0.2
    ent_coef: 0.001
    max_grad_norm: 0.5
    policy_kwargs: {net_arch: {pi: [64, 64], vf: [256, 256]}, activation_fn: tanh}
    shaping: {deceleration_mps2: 1.0, objective: time}
    protocol: {eval_freq: 50000, suite: wsp-validation@1}
    eval_freq: 1000000000
    n_eval_episodes: 1
    checkpoint_freq: 50000
  learned:
    # version 1.0 (the learned WSP; fresh block 400-404, docs/benchmark.md): PPO choosing one creep target for the
    # four wheels for the valve loop of slip-pi-valves (action: wsp_creep_target, agents.rl.wsp_actions; its hold
    # band 0.3 bar), from the train's own sensors; the time objective
    action: wsp_creep_target
    shared_action: true
    creep_saturation: 0.02
    env_kwargs:
      initial_speed_mps: [50.0, 90.0]
      rail: [dry, low, very_low, change]
      change_rails: [[dry, low], [low, dry], [dry, very_low]]
      irregularity: random
    n_envs: 32
    vec_env: batched
    normalize: {norm_obs: true, norm_reward: true, gamma: 0.99}
    policy: MlpPolicy
    n_steps: 64
    batch_size: 512
    n_epochs: 5
    learning_rate: lin_3.0e-4
    gamma: 0.99
    gae_lambda: 0.95
    clip_range: lin_0.2
    ent_coef: 0.0
    max_grad_norm: 0.5
    use_sde: true
    sde_sample_freq: 10
    policy_kwargs: {net_arch: [64, 64], log_std_init: -2.0, activation_fn: tanh}
    initial_action: -0.667
    shaping: {deceleration_mps2: 1.0, objective: time}
    protocol: {eval_freq: 25000, suite: wsp-validation@1, restore_rng: true}
    eval_freq: 1000000000
    n_eval_episodes: 1
    checkpoint_freq: 50000
  sac:
    # version 1.2 (the SAC WSP; fresh block 520-524, docs/benchmark.md): SAC choosing one creep target for the
    # four wheels in [0.5 %, 6 %] for the valve loop of slip-pi-valves (action: wsp_creep_target, as the learned
    # WSP), from the train's own sensors; a decision every 100 ms held while the loop runs every 10 ms (gamma 0.96:
    # a 2.5 s horizon); the time objective; 2 gradient steps per 16 decisions (version 1.0: 8); 20 k decisions
    action: wsp_creep_target
    shared_action: true
    creep_saturation: 0.02
    creep_target_range: [0.005, 0.06]
    decision_interval_s: 0.1
    env_kwargs:
      initial_speed_mps: [50.0, 90.0]
      rail: [dry, low, very_low, change]
      change_rails: [[dry, low], [low, dry], [dry, very_low]]
      irregularity: random
    n_envs: 16
    vec_env: batched
    normalize: {norm_obs: true, norm_reward: true, gamma: 0.96}
    policy: MlpPolicy
    buffer_size: 1000000
    batch_size: 256
    learning_starts: 2000
    learning_rate: 3.0e-4
    gamma: 0.96
    tau: 0.005
    train_freq: 1
    gradient_steps: 2
    ent_coef: auto_1e-5
    target_entropy: -1.0
    use_sde: true
    use_sde_at_warmup: true
    sde_sample_freq: 1
    policy_kwargs: {net_arch: {pi: [64, 64], qf: [128, 128]}, log_std_init: -3.0, activation_fn: relu, optimizer_kwargs: {fused: true}}
    initial_action: -0.4545
    shaping: {deceleration_mps2: 1.0, objective: time}
    protocol: {eval_freq: 10000, suite: wsp-validation@1, restore_rng: true}
    eval_freq: 1000000000
    n_eval_episodes: 1
    checkpoint_freq: 10000
