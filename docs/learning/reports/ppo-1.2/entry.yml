name: ppo 1.2
recipe: "[HSBrake-v0][ppo] version 1.2 (500 k steps: version 1.1 stopped half way), not shipped"
seeds: "210-214, fixed before training (docs/benchmark.md)"
development: false
