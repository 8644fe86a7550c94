# The shipped learned agents: for each name, its recipe, every seed trained with it (run folders under
# agents/policies/), the seed the name loads (the best on the recipe's validation suite; the test suites play no
# part in the choice) and that seed's validation-chosen checkpoint. agents.registry reads this file. Every name's
# seeds are its fresh block (docs/benchmark.md); wsp-learned and wsp-sac drive HSBrakeWSP-v0's valves. learned/seed_0-4
# (version 0.5), ppo/seed_0-2 (version 1.0) and sac/seed_0-2 (version 1.2) are development seeds, kept for the
# figures docs/learning/aggregate.txt quotes. The checkpoints are slim (agents.rl.checkpoints.slim_model: no
# optimizer moments).
learned:
  recipe: "[HSBrake-v0][learned] in agents/rl/hyperparams.yml, version 0.7"
  seeds: [learned/seed_120, learned/seed_121, learned/seed_122, learned/seed_123, learned/seed_124, learned/seed_125,
          learned/seed_126, learned/seed_127, learned/seed_128, learned/seed_129]
  shipped: learned/seed_120
  checkpoint: eval/model_62560_steps.zip
ppo:
  recipe: "[HSBrake-v0][ppo] in agents/rl/hyperparams.yml, version 1.4"
  seeds: [ppo/seed_230, ppo/seed_231, ppo/seed_232, ppo/seed_233, ppo/seed_234]
  shipped: ppo/seed_232
  checkpoint: eval/model_350112_steps.zip
sac:
  recipe: "[HSBrake-v0][sac] in agents/rl/hyperparams.yml, version 1.3"
  seeds: [sac/seed_300, sac/seed_301, sac/seed_302, sac/seed_303, sac/seed_304]
  shipped: sac/seed_304
  checkpoint: eval/model_200000_steps.zip
wsp-learned:
  recipe: "[HSBrakeWSP-v0][learned] in agents/rl/hyperparams.yml, version 1.0"
  seeds: [wsp-learned/seed_400, wsp-learned/seed_401, wsp-learned/seed_402, wsp-learned/seed_403, wsp-learned/seed_404]
  shipped: wsp-learned/seed_403
  checkpoint: eval/model_125120_steps.zip
wsp-sac:
  recipe: "[HSBrakeWSP-v0][sac] in agents/rl/hyperparams.yml, version 1.2"
  seeds: [wsp-sac/seed_520, wsp-sac/seed_521, wsp-sac/seed_522, wsp-sac/seed_523, wsp-sac/seed_524]
  shipped: wsp-sac/seed_521
  checkpoint: eval/model_10000_steps.zip
