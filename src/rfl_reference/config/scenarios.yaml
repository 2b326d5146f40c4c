# theta reference scenarios: the paper's three (section 3.5).
# Segments: hold, ramp [from, to], sine {offset_deg, amplitude_deg, frequency_hz, phase_deg},
# square {low_deg, high_deg, period_s, start_high}; each with duration_s. Values in degrees.
scenarios:
  step:
    description: 0 deg until t = 1 s, then a 20 deg step held until t = 20 s
    segments:
      - {hold: 0.0, duration_s: 1.0}
      - {hold: 20.0, duration_s: 19.0}
  variable_periodic_step:
    description: levels 10, -10, 20, -5, 15, -15 deg, each held 5 s after 1 s at 0 deg (31 s)
    segments:
      - {hold: 0.0, duration_s: 1.0}
      - {hold: 10.0, duration_s: 5.0}
      - {hold: -10.0, duration_s: 5.0}
      - {hold: 20.0, duration_s: 5.0}
      - {hold: -5.0, duration_s: 5.0}
      - {hold: 15.0, duration_s: 5.0}
      - {hold: -15.0, duration_s: 5.0}
  constant_periodic_step:
    description: square wave 0 <-> 20 deg, period 10 s, 20 deg from t = 1 s (61 s)
    segments:
      - {hold: 0.0, duration_s: 1.0}
      - {square: {low_deg: 0.0, high_deg: 20.0, period_s: 10.0, start_high: true}, duration_s: 60.0}
