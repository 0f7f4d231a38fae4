# A 30 deg oblique scope: the optical axis is tilted from the shaft, so rolling the scope
# sweeps the view around the shaft.
name: oblique
description: 30 deg oblique scope with large roll
duration_s: 20
scope:
  type: oblique30
motion:
  tilt_deg: 25
  roll_deg:
    mean: 0
    amplitude: [35.0]
    freq_hz: [0.05]
