# The recipe of `rfl commission BAG... --out DIR` (docs/commissioning.md): from a rig's bags to a
# controller trained for that rig. Copy it, change it, pass it with --recipe FILE.
# Angles in deg, times in s.
identification:
  orders: [2, 3, 4, 5, 6]             # model orders estimated; the selection picks one
  confidence: 0.95                    # of the intervals the report shows
  profile_confidence: 0.99            # the profile's plants lie in this region of the parameters
  split: 0.7                          # identification fraction of the excitation bag (time)
  min_seconds: 20.0                   # a shorter open-loop record is refused
  max_saturated_fraction: 0.05        # of samples at the voltage limit, else refused
  min_alpha_to_noise: 3.0             # alpha's RMS over its noise floor, else refused (rig B's bag: 5.5, the paper bag: 14.9)
training:
  base: robust                        # the shipped recipe trained from (or a recipe file)
  name: K200                          # the commissioned controller: DIR/K200.onnx + .json
  warm_start_from: R200               # the shipped robust controller's weights are the start
  # The budget's share of training sets the rounds: as many rounds of the base's stage as
  # fit in it at seconds_per_round (measured on 2 shared cores: 12 R200 rounds took 377 s
  # over U's 16 corners, the identified profiles have up to 20), at most max_rounds; no new
  # round starts once the share is spent.
  seconds_per_round: 45.0
  max_rounds: 24
  training_share: 0.6                 # of what the budget leaves after identification
  evaluate_rounds: true               # score every round on the scenarios and corners, keep the
                                      # best (false: the last round's lowest loss, no scoring)
  # With evaluate_rounds: the warm start is scored first (round 0, kept if no round beats it)
  # and every round asks the 2 % band from this ratio of its slowest settling time on, on the
  # nominal and the profile's rows (null: the base's targets, no round 0).
  settle_target_of_start: 0.975
  # fields of the base recipe replaced (mappings merged field by field, lists replaced): the
  # settle term weighs enough to act on that target, and the Adam steps move the warm start's
  # weights (the base's barely do)
  overrides:
    loss: {weights: {settle: 400.0}}
    lbfgs: {stages: [{rounds: 12, saturation_leak: 0.05, adam: {steps: 20, lr: 2.0e-3}}]}
monte_carlo:
  plants: 1000                        # sampled plants of the identified profile, plus corners
  seed: 0
  workers: null                       # null: one per core
lp_bound:
  preview_samples: 200                # the controller's preview (the base recipe's largest)
  # every plateau of these scenarios is bounded (about 30 s of LP per distinct plateau on 2
  # shared cores; variable_periodic_step's 30 deg steps are the slowest)
  scenarios: [step, variable_periodic_step, constant_periodic_step]
