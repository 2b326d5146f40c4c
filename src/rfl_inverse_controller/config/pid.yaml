# PID baseline with anti-windup, exported by `rfl design-pid`.
# Velocity (incremental) form, e = theta_ref - theta (deg), u(k-1) = the APPLIED (saturated)
# voltage from the window, so the integral cannot wind up:
#   u(k) = u(k-1) + kp [b (r(k) - r(k-1)) - (theta(k) - theta(k-1))] + ki Ts e(k)
#          - kd (theta_dot(k) - theta_dot(k-1))
name: pid
model_file: null            # null: the shipped paper model
gains:
  kp: 2.7040762396069833    # V/deg
  ki: 8.83534713310209      # V/(deg s)
  kd: -0.29660992939149877  # V s/deg (negative: see tuning.note)
  setpoint_weight: 0.5723794037701193   # b, proportional set-point weight (0..1)
# How the gains were found: rfl_inverse_controller.design.pid.tune_pid(paper model) with its defaults
# (`rfl design-pid --tune` re-runs it; about 2-4 min on one core).
tuning:
  method: scipy differential_evolution (seed 0, popsize 10, maxiter 30) then Nelder-Mead (200 evaluations)
  cost: >-
    step_cost(20 deg) + 0.5 step_cost(30 deg) + 0.25 step_cost(20 deg, 3 samples of delay),
    step_cost = settling time (+-2 %) + 0.02 ITAE + 0.5 max(0, overshoot % - 1) + max(0, |alpha|peak - 4 deg)
  constraints: >-
    linear closed-loop spectral radius <= 0.998 for input gain 0.8, 1.0, 1.2 without delay,
    and < 0.9999 (stable) with 1, 2 and 3 samples of computation delay
  bounds: {kp: [0, 20], ki: [0, 80], kd: [-0.5, 0.5], setpoint_weight: [0, 1]}
  note: >-
    Without the delay terms the optimum is a high-gain, nearly bang-bang PID (kp 17 V/deg,
    ki 112 V/(deg s)) that limit-cycles with one sample of delay: with a computation delay d the
    applied u(k-1) is the command of k-1-d, so the velocity form adds each increment to a stale
    base (u(k) = u(k-1-d) + du), which puts a mode at the (d+1)-th roots of unity (z = -1 for
    d = 1). The small negative kd damps that mode through the rate's feed-through C B u(k-1).
