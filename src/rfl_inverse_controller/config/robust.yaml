# Robust closed-loop training of a preview MLP over the nominal plant and the plant profile
# `uncertain` (the uncertainty set U), with a bound on the nominal margins (docs/robustness.md).
# `rfl train-specialized --config robust [--out DIR] [--keep-rounds DIR]`.
# Angles in deg, voltages in V, times in s, lengths of windows in samples (Ts = 2 ms).
#
# It starts from P50, the controller that holds best over U, widened to the full preview, and
# trains robustness first: the nominal target is the goal (2.0 s), not beyond it, and the
# perturbed plants weigh three times as much. Each round's network is scored on the nominal
# goal, the nominal margins and U's corners; the best round is exported.
name: R200
model_file: null                    # null: the shipped paper model
# Regressor: theta_ref(k + p) for each p below, then theta, alpha, theta_dot, alpha_dot at k
# and u(k-1). The largest p is the preview the reference node must publish ahead (0.4 s).
preview_offsets: [0, 6, 12, 25, 50, 75, 100, 125, 150, 175, 200]
hidden: [10]                        # P50's: its weights are the start
# mapminmax of each input over +-this (deg, deg/s, V): the operating envelope.
input_half_ranges: {theta_ref: 30.0, theta: 30.0, alpha: 10.0, theta_dot: 400.0,
                    alpha_dot: 1500.0, u: 10.0}
seed: 0
# Warm start by imitation (unused here: robust.warm_start_from starts from P50's weights).
warm_start:
  teacher: P50
  episodes: 96
  adam_steps: 800
  adam_lr: 3.0e-3
  lbfgs_samples: 60000
  lbfgs_rounds: 6
# Closed-loop training on a fixed set of step episodes, each starting at rest on r0 (the
# equilibrium voltage applied), r0 held for pre_s, then r1 for post_s.
episodes:
  pre_s: 0.4
  post_s: 3.0
  step_sizes_deg: [10, 15, 20, 25, 30]
  start_levels_deg: [-20, -10, 0, 10, 20]
  level_limit_deg: 22.0
  extra_pairs_deg: [[0, 10], [10, -10], [-10, 20], [20, -5], [-5, 15], [15, -15], [0, 20], [20, 0]]
loss:
  settle_after_s: 2.0               # theta must be inside margin x (2 % band) from here on
  band_margin: 0.85
  # Before the step theta stays within margin x this of r0. With the preview a network learns
  # to move ahead of a step; 0.2 (S200's) let it leave the previous plateau's band (0.2 deg
  # after a 10 deg step), so that plateau never settled, and 0.1 still did on 1 of 1016
  # plants of U: measured, docs/robustness.md.
  band_before_deg: 0.05
  overshoot_free_pct: 1.0
  ess_scale_deg: 0.1                # mean error over the last 1 s, in units of this
  weights: {iae: 10.0, settle: 20.0, before: 100.0, overshoot: 50.0, ess: 1.0, du: 1.0e-3}
lbfgs:
  max_iter: 20                      # (L-BFGS stages only)
  history: 30
  # Adam: L-BFGS's line search stalled from P50's weights (no progress after its first round,
  # measured). 12 rounds of 10 steps; the later rounds show the trade (docs/robustness.md).
  stages:
    - {rounds: 12, saturation_leak: 0.05, adam: {steps: 10, lr: 5.0e-4}}
# Robustness: every episode also on plants drawn from the profile, the corner episodes on each
# of its corners, and a bound on the nominal loop's distance to -1.
robust:
  profile: uncertain
  seed: 0
  warm_start_from: P50              # its weights, zero on the preview inputs it lacks
  plants_per_episode: 1             # plants drawn per episode
  corner_pairs_deg: [[-10, 20], [20, -10], [-15, 15]]   # run on every corner of the profile
  weight: 3.0                       # of the perturbed rows' loss
  loss: {settle_after_s: 2.4, band_margin: 0.85, overshoot_free_pct: 3.0}   # the robust goal's
  margins:
    levels_deg: [-20, -15, -10, -5, 0, 5, 10, 15, 20]   # operating points: at rest on these
    modulus_min: 0.5                # |1 + L| >= this everywhere: gain margin >= 6 dB
    crossover_modulus_min: 0.77     # and this near a crossover: phase margin >= 45 deg
    crossover_band: 0.7             # |L| above which a frequency counts as near one
    weight: 2000.0
