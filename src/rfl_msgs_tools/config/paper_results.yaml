# The paper's closed-loop results (Tables 3-8, section 3.8), printed beside ours by the campaign.
# Degrees; RMSE in deg, IAE in deg*s, ITAE in deg*s^2, overshoot in %, settling time in s.
step:                      # Tables 3 and 4
  C1: {overshoot_pct: 32.6, settling_time_s: 11.28, alpha_range_deg: [-11.1, 3.9], rmse_deg: 7.6990, iae: 109.4850, itae: 840.0724}
  C2: {overshoot_pct: 56.7, settling_time_s: 8.52, alpha_range_deg: [-9.0, 5.1], rmse_deg: 9.9954, iae: 164.9611, itae: 1349.4845}
  C3: {overshoot_pct: 57.4, settling_time_s: 7.68, alpha_range_deg: [-11.1, 6.4], rmse_deg: 9.5792, iae: 156.5936, itae: 1287.0993}
  C4: {overshoot_pct: 22.7, settling_time_s: 7.48, alpha_range_deg: [-3.3, 1.1], rmse_deg: 9.7163, iae: 142.9398, itae: 1030.5302}
  C5: {overshoot_pct: 7.3, settling_time_s: 7.56, alpha_range_deg: [-3.5, 0.8], rmse_deg: 9.1722, iae: 102.2241, itae: 529.4320}
  C6: {overshoot_pct: 55.7, settling_time_s: 2.20, alpha_range_deg: [-20.4, 9.4], rmse_deg: 17.4475, iae: 343.1674, itae: 3442.3005}
variable_periodic_step:    # Tables 5 and 6
  C1: {alpha_range_deg: [-14.6, 6.7], rmse_deg: 8.8691, iae: 522.1624, itae: 20022.8260}
  C2: {alpha_range_deg: [-9.1, 5.3], rmse_deg: 9.1393, iae: 615.1249, itae: 23273.9122}
  C3: {alpha_range_deg: [-11.2, 6.7], rmse_deg: 8.7681, iae: 589.7227, itae: 22370.7007}
  C4: {alpha_range_deg: [-3.4, 2.0], rmse_deg: 8.9462, iae: 543.6551, itae: 20005.5536}
  C5: {alpha_range_deg: [-3.5, 2.1], rmse_deg: 8.3926, iae: 419.3452, itae: 14944.0715}
  C6: {alpha_range_deg: [-20.5, 9.4], rmse_deg: 18.3018, iae: 1432.3069, itae: 57311.4578}
constant_periodic_step:    # Tables 7 and 8
  C1: {alpha_range_deg: [-61.9, -30.9], rmse_deg: 31.7209, iae: 1282.9760, itae: 54425.4854}
  C2: {alpha_range_deg: [-16.5, -15.0], rmse_deg: 15.4694, iae: 834.2291, itae: 32438.9853}
  C3: {alpha_range_deg: [-22.1, -21.6], rmse_deg: 15.8182, iae: 847.0670, itae: 33297.9880}
  C4: {alpha_range_deg: [-6.1, -5.7], rmse_deg: 16.8459, iae: 774.7553, itae: 29764.4846}
  C5: {alpha_range_deg: [-6.5, -6.1], rmse_deg: 17.7625, iae: 752.8363, itae: 29147.5748}
  C6: {alpha_range_deg: [-25.5, -19.2], rmse_deg: 22.7026, iae: 1628.4212, itae: 65823.4133}
bibo:                      # section 3.8, eq. (20): C5 on the step
  C5: {b1: 0.0002971, a1: -1.966, a2: 0.9667, poles: [[0.9830, 0.0203], [0.9830, -0.0203]], pole_magnitude: 0.9832}
