name: rig_c_true
description: >
  Rig C: a softer, less damped link (natural frequency x0.9, damping x0.8), a stronger
  amplifier path (input gain x1.1) with a 0.15 V deadzone and one sample of input delay; a
  2048-count encoder on theta and a noisier strain gauge (0.03 deg) on alpha.
model:
  file: null
  flex_frequency_scale: 0.9
  flex_damping_scale: 0.8
  input_gain_scale: 1.1
actuator:
  saturation_v: 10.0
  deadzone_v: 0.15
  coulomb_friction_v: 0.0
  viscous_friction_v_per_deg_s: 0.0
  input_delay_samples: 1
sensors:
  theta_quantization_deg: 0.17578125
  alpha_quantization_deg: 0.00030517578125
  theta_noise_std_deg: 0.0
  alpha_noise_std_deg: 0.03
  measurement_delay_samples: 0
