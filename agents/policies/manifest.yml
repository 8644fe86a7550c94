# The shipped learned agents: for each name, its recipe, every seed trained with it (run folders under
# agents/policies/), the seed the name loads (the best on the protocol's validation set; the test set plays no
# part in the choice) and that seed's validation-chosen checkpoint. agents.registry reads this file.
learned:
  recipe: "[HSBrake-v0][learned] in agents/rl/hyperparams.yml, version 0.5"
  seeds: [learned/seed_0, learned/seed_1, learned/seed_2, learned/seed_3, learned/seed_4]
  shipped: learned/seed_0
  checkpoint: eval/model_87584_steps.zip
ppo:
  recipe: "[HSBrake-v0][ppo] in agents/rl/hyperparams.yml, version 1.0"
  seeds: [ppo/seed_0, ppo/seed_1, ppo/seed_2]
  shipped: ppo/seed_0
  checkpoint: eval/model_400128_steps.zip
sac:
  recipe: "[HSBrake-v0][sac] in agents/rl/hyperparams.yml, version 1.2"
  seeds: [sac/seed_0, sac/seed_1, sac/seed_2]
  shipped: sac/seed_2
  checkpoint: eval/model_200000_steps.zip
