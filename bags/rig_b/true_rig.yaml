# Plant profile (docs/profiles.md) of "rig B", a rotary flexible link that is not the paper's:
# a stiffer, better damped link on a weaker amplifier, read by its own sensors. It made the bag
# next to it (bench/rig_bag.py) and judges the controller commissioned from that bag; the
# commissioning itself never reads this file.
name: rig_b_true
description: >
  Rig B: the paper model with the flexible mode's natural frequency x1.12 and damping ratio
  x1.4, the input gain x0.88; a 4096-count encoder on theta, a 16-bit strain gauge with
  0.015 deg of noise on alpha.
model:
  file: null
  flex_frequency_scale: 1.12
  flex_damping_scale: 1.4
  input_gain_scale: 0.88
actuator:
  saturation_v: 10.0
  deadzone_v: 0.0
  coulomb_friction_v: 0.0
  viscous_friction_v_per_deg_s: 0.0
  input_delay_samples: 0
sensors:
  theta_quantization_deg: 0.087890625
  alpha_quantization_deg: 0.00030517578125
  theta_noise_std_deg: 0.0
  alpha_noise_std_deg: 0.015
  measurement_delay_samples: 0
