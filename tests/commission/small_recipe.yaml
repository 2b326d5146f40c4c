# A reduced commission recipe for the tests: orders 4 only, one short training round on a few
# episodes, few corner episodes, no LP bound.
identification:
  orders: [4]
  confidence: 0.95
  profile_confidence: 0.99
  split: 0.7
  min_seconds: 20.0
  max_saturated_fraction: 0.05
  min_alpha_to_noise: 3.0
training:
  base: robust
  name: K200
  warm_start_from: R200
  seconds_per_round: 1000.0
  max_rounds: 1
  training_share: 0.5
  evaluate_rounds: false
  settle_target_of_start: null
  overrides:
    episodes: {step_sizes_deg: [20], start_levels_deg: [0], extra_pairs_deg: []}
    lbfgs: {stages: [{rounds: 1, saturation_leak: 0.05, adam: {steps: 1, lr: 1.0e-4}}]}
    robust: {corner_pairs_deg: [[-10, 20]]}
monte_carlo:
  plants: 16
  seed: 0
  workers: 1
lp_bound:
  preview_samples: 200
  scenarios: []                     # the LP takes minutes: tested apart
