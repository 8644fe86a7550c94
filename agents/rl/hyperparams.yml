# Hyperparameters keyed by env id, then algorithm (RL Baselines3 Zoo style).
# env_kwargs: the training distribution (passed to gymnasium.make); eval_env_kwargs: the periodic
# evaluation's scenario (default: the env id's own). policy_kwargs may name activation_fn as a string.
# learned: PPO choosing one creep target for the four wheels every control step, for the fixed PI loop of
# slip-pi (agents/creep_control.py), from the reward alone (docs/agents.md, version 0.4): the shared action
# (shared_action) moves the four wheels together, gSDE noise held for 10 steps (100 ms) outlasts the
# actuator's lag, the start is a 3 % target (initial_action), and the learning rate falls linearly to 0
# over the 100 k steps, which stops the drift that followed the best checkpoint in every constant-rate run.
# Version 0.5: the policy also sees a 50 ms low-pass copy of its inputs (feature_filter; the paper's sinusoid
# shakes the contact forces at 30 Hz at 90 m/s), and the clip range falls linearly to 0 with the learning
# rate, which steadied the late validation curves and narrowed the seeds' spread (docs/agents.md, version 0.5)
_learned: &learned
  action: creep_target
  shared_action: true
  features: creep
  feature_filter: {time_constant_s: 0.05}
  # speeds to 100 m/s and two sinusoid draws in three: above about 88 m/s the paper's sinusoid throws the
  # wheels onto a bouncing branch (loss of contact, with hysteresis) that 50-90 m/s training barely visited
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
  learning_rate: lin_3.0e-4
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: lin_0.2
  ent_coef: 0.0
  max_grad_norm: 0.5
  use_sde: true
  sde_sample_freq: 10
  policy_kwargs: {net_arch: [64, 64], log_std_init: -2.0, activation_fn: tanh}
  initial_action: -0.5
  shaping: {deceleration_mps2: 2.5}
  # no terminate_on_lock: under exploration noise a termination that can never pay makes releasing the
  # trailing wheels the optimum (docs/agents.md, learned-a/-b); the env's own lock term penalises locks
  protocol: {eval_freq: 12500}
  eval_freq: 1000000000
  n_eval_episodes: 1
  checkpoint_freq: 50000

HSBrake-v0:
  learned: *learned
  ppo:
    # PPO from the reward alone on the four torques (no demonstrations, no controller), version 1.0
    # (docs/agents.md, version 1.0): version 0.7 with a linear actor (net_arch pi: [], the four torque commands
    # one affine map of the normalised input, which can hold a slip law that stops in 698 m at 70 m/s dry)
    # and a 256 x 256 critic (64 x 64 before): the larger critic is what made the linear actor learn the
    # dry rail (probes LIN, LZ). Version 0.7: version 0.6 with the creep features' floor at 0.1 m/s (creep_floor_mps: a wheel that
    # stops turning just before the train shows its creep growing, so no wheel locks as the train comes to
    # rest) and the global RNGs restored after each validation (protocol restore_rng, so the exploration
    # streams do not restart from the seed every 50 k steps). Version 0.6: gSDE exploration held for 10 steps
    # so that it survives the actuator's 0.1 s lag;
    # saturated creep features (creep_saturation: c / (|c| + 2 %)), which resolve the 0.5-5 % creeps and put a
    # locked wheel next to a runaway slip; gamma 0.995 (a 2 s horizon), because releasing a sliding wheel pays
    # only after 1-3 s of spin-up; the feature filter, the schedules and the training distribution of learned.
    # The protocol picks the checkpoint on validation. The behaviour-clone warm start is the documented
    # option: --config agents/policies/ppo-imitation/config.yml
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
    learning_rate: lin_3.0e-4
    gamma: 0.995
    gae_lambda: 0.95
    clip_range: lin_0.2
    ent_coef: 0.0
    max_grad_norm: 0.5
    use_sde: true
    sde_sample_freq: 10
    policy_kwargs: {net_arch: {pi: [], vf: [256, 256]}, log_std_init: -2.0, activation_fn: tanh}
    initial_action: -0.3
    shaping: {deceleration_mps2: 2.5}
    protocol: {eval_freq: 50000, restore_rng: true}
    eval_freq: 1000000000
    n_eval_episodes: 1
    checkpoint_freq: 50000
  sac:
    # SAC from the reward alone on the four torques, version 1.2 (docs/agents.md, version 1.2): version 1.1 trained
    # on the braking time (shaping.objective time: the env's time_weight 1, distance_weight 0 and the speed
    # potential, so a step pays dt (a / a_ref - 1) at every speed, where the distance objective's
    # v dt (a / a_ref - 1) / 1 km faded towards the stop and left every 1.1 seed worst at 50 m/s), with 8 gradient
    # steps per 16 decisions (4 before), 200 k decisions. Version 1.1: version 0.9 with
    # decisions every 100 ms (decision_interval_s; gamma 0.96 and the reward normalisation's 0.96 keep the
    # 2.5 s horizon of 0.98 at 50 ms; gSDE noise redrawn every decision, i.e. still held 100 ms): at 50 ms the
    # true value of raising the four commands by 2.5 kN m for one decision is +0.0006 in the critic's units
    # and the critic's error on that slope is ten times larger, so the actor followed noise and stayed gentle;
    # at 100 ms the slope is 2-3 times larger and the critic tracks its sign (docs/learning/probes/
    # critic_action_slope.py). A linear actor and 128 x 128 ReLU critics (probe SZ's actor; the ReLU critics
    # and fused Adam cost 10-20 % less than 64 x 64 tanh ones), the entropy target SB3's default -4
    # (-12 before: the auto coefficient fell to 1e-11 and the exploration with it).
    # Version 0.8/0.9: the entropy coefficient starts at 1e-5 instead of SB3's 1.0 (tanh squashing gives the
    # highest entropy at the middle of the range, 12.5 kN m, which locked every wheel); the start is a
    # state-independent 6.25 kN m (initial_action, below the wet rail's lock); termination on lock charging
    # the rest of the stop at 2.5 m/s^2 (lock_termination_deceleration_mps2, the shaping's reference); the
    # inputs and training distribution of ppo; 16 batched envs, 4 gradient steps per 16 decisions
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
    protocol: {eval_freq: 50000, restore_rng: true}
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
