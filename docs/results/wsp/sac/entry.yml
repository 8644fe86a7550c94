name: wsp-sac
recipe: "[HSBrakeWSP-v0][sac] in agents/rl/hyperparams.yml, version 1.2 (20 k decisions of 100 ms)"
seeds: "520-524, fixed before training (docs/benchmark.md)"
development: false
