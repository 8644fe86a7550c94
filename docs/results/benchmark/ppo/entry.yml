name: ppo
recipe: "[HSBrake-v0][ppo] in agents/rl/hyperparams.yml, version 1.4 (600 k steps)"
seeds: "230-234, fixed before training (docs/benchmark.md)"
development: false
