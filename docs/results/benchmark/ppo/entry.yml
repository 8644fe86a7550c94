name: ppo
recipe: "[HSBrake-v0][ppo] in agents/rl/hyperparams.yml, version 1.1 (1 M steps)"
seeds: "200-204, fixed before training (docs/benchmark.md)"
development: false
