name: learned
recipe: "[HSBrake-v0][learned] in agents/rl/hyperparams.yml, version 0.6 (200 k steps)"
seeds: "100-109, fixed before training (docs/benchmark.md)"
development: false
