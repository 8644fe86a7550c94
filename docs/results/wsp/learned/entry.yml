name: wsp-learned
recipe: "[HSBrakeWSP-v0][learned] in agents/rl/hyperparams.yml, version 1.0 (200 k steps)"
seeds: "400-404, fixed before training (docs/benchmark.md)"
development: false
