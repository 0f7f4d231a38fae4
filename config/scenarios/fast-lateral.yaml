# A fast swing from left to right and back, like the paper's MITI segment at 637 s, with an
# instrument moving through the view.
name: fast-lateral
description: fast left-right swings (peak ~60 deg/s) with an instrument in view
duration_s: 12
motion:
  pivot_y_deg:
    mean: -22
    amplitude: [2.0]
    freq_hz: [0.3]
    ramps:
      - {start_s: 2.5, duration_s: 1.4, delta: 44}
      - {start_s: 7.0, duration_s: 1.2, delta: -44}
  pivot_x_deg:
    mean: 0
    amplitude: [5.0]
    freq_hz: [0.11]
disturbances:
  instruments: 1
