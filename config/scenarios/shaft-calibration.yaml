# The scope in its trocar over a static scene, twice: rolled about its shaft 60 deg each way
# (the shaft's direction: the axis of the roll), then pivoted 15 deg about both axes and slid
# 1.5 cm (where the shaft runs: the lines meeting at the trocar), for `trocar calibrate shaft`.
name: shaft-calibration
description: rolls of 60 deg each way about the shaft, then pivots and sliding, twice
duration_s: 28
motion:
  pivot_x_deg:
    mean: 0
    amplitude: []
    freq_hz: []
    ramps:
      - {start_s: 6, duration_s: 2, delta: 15}
      - {start_s: 8.5, duration_s: 3, delta: -15}
      - {start_s: 20, duration_s: 2, delta: -12}
      - {start_s: 22.5, duration_s: 3, delta: 12}
  pivot_y_deg:
    mean: 0
    amplitude: []
    freq_hz: []
    ramps:
      - {start_s: 7, duration_s: 2, delta: -12}
      - {start_s: 9.5, duration_s: 2.5, delta: 12}
      - {start_s: 21, duration_s: 2, delta: 15}
      - {start_s: 23.5, duration_s: 2.5, delta: -15}
  roll_deg:
    mean: 0
    amplitude: []
    freq_hz: []
    ramps:
      - {start_s: 0.5, duration_s: 2, delta: 60}
      - {start_s: 2.5, duration_s: 3, delta: -120}
      - {start_s: 13, duration_s: 3, delta: 120}
      - {start_s: 16.5, duration_s: 2.5, delta: -60}
  insertion_m:
    mean: 0.085
    amplitude: []
    freq_hz: []
    ramps:
      - {start_s: 6.5, duration_s: 2.5, delta: 0.015}
      - {start_s: 10, duration_s: 2, delta: -0.015}
      - {start_s: 20.5, duration_s: 2.5, delta: -0.015}
      - {start_s: 24, duration_s: 2, delta: 0.015}
