name: wsp-learned 1.1
recipe: "[HSBrakeWSP-v0][learned] version 1.1 (100 k steps: version 1.0 stopped half way), not shipped"
seeds: "410-414, fixed before training (docs/benchmark.md)"
development: false
