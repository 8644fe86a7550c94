name: learned
recipe: "[HSBrake-v0][learned] in agents/rl/hyperparams.yml, version 0.7 (100 k steps)"
seeds: "120-129, fixed before training (docs/benchmark.md)"
development: false
