name: wsp-learned 1.2
recipe: "[HSBrakeWSP-v0][learned] version 1.2 (125 k steps: version 1.0 stopped at 125 k), not shipped"
seeds: "420-424, fixed before training (docs/benchmark.md)"
development: false
