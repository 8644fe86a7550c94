name: ppo
recipe: "[HSBrake-v0][ppo] in agents/rl/hyperparams.yml, version 1.3 (650 k steps)"
seeds: "220-224, fixed before training (docs/benchmark.md)"
development: false
