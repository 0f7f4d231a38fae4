# Insertion depth changes of several cm at 1-3 cm/s (what gyro-only tracking cannot see).
name: insertion
description: insertion depth changes of 3 cm at up to 3 cm/s
duration_s: 16
motion:
  insertion_m:
    mean: 0.065
    amplitude: [0.004]
    freq_hz: [0.15]
    ramps:
      - {start_s: 2.0, duration_s: 2.0, delta: 0.03}
      - {start_s: 8.0, duration_s: 1.5, delta: -0.025}
      - {start_s: 12.0, duration_s: 2.0, delta: 0.015}
  pivot_x_deg:
    mean: 0
    amplitude: [6.0]
    freq_hz: [0.05]
  pivot_y_deg:
    mean: 0
    amplitude: [7.0]
    freq_hz: [0.07]
