# `shaft-calibration` over a chessboard on the table: the scope upright in its trocar, 7.5 cm
# above a 9 x 6 board of 4 mm squares, rolled 60 deg each way about its shaft, then pivoted and
# slid less than over tissue (the whole board must stay in view: 8 deg and 4 deg, 1 cm), twice.
# For `trocar calibrate shaft --board 9x6 --square-mm 4`: the camera's poses from the board's
# corners (PnP on known geometry) instead of vision's odometry over tissue.
name: shaft-board
description: shaft-calibration's rolls, pivots and sliding over a chessboard on the table
duration_s: 28
motion:
  tilt_deg: 0
  pivot_x_deg:
    mean: 0
    amplitude: []
    freq_hz: []
    ramps:
      - {start_s: 6, duration_s: 2, delta: 4}
      - {start_s: 8.5, duration_s: 3, delta: -4}
      - {start_s: 20, duration_s: 2, delta: -4}
      - {start_s: 22.5, duration_s: 3, delta: 4}
  pivot_y_deg:
    mean: 0
    amplitude: []
    freq_hz: []
    ramps:
      - {start_s: 7, duration_s: 2, delta: -8}
      - {start_s: 9.5, duration_s: 2.5, delta: 8}
      - {start_s: 21, duration_s: 2, delta: 8}
      - {start_s: 23.5, duration_s: 2.5, delta: -8}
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
      - {start_s: 6.5, duration_s: 2.5, delta: 0.01}
      - {start_s: 10, duration_s: 2, delta: -0.01}
      - {start_s: 20.5, duration_s: 2.5, delta: -0.01}
      - {start_s: 24, duration_s: 2, delta: 0.01}
scene:
  organs: 0
  board:
    squares: [9, 6]
    square_m: 0.004
    margin_m: 0.004
    centre_m: [0, 0, -0.16]
