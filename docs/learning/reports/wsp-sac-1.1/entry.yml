name: wsp-sac 1.1
recipe: "[HSBrakeWSP-v0][sac] version 1.1 (10 k decisions: version 1.0 stopped half way), not shipped"
seeds: "510-514, fixed before training (docs/benchmark.md)"
development: false
