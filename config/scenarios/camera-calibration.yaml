# A chessboard of 9 x 6 squares of 5 mm (8 x 5 inner corners, not symmetric under a half
# turn) moved by hand 6 to 9 cm under a still scope: tilted up to 35 deg about both axes,
# turned, and slid so that it reaches the image's edges, for `trocar calibrate camera` (the
# paper's § V-A, Zhang's method). No organs and no instruments: nothing between lens and board.
name: camera-calibration
description: a 9 x 6 chessboard of 5 mm squares moved under a still scope
duration_s: 30
motion:
  tilt_deg: 0
  pivot_x_deg: {mean: 0, amplitude: [], freq_hz: []}
  pivot_y_deg: {mean: 0, amplitude: [], freq_hz: []}
  roll_deg: {mean: 0, amplitude: [], freq_hz: []}
  insertion_m: {mean: 0.085, amplitude: [], freq_hz: []}
scene:
  organs: 0
  board:
    squares: [9, 6]
    square_m: 0.005
    margin_m: 0.004
    centre_m: [0, 0, -0.16]
    x_m: {mean: 0, amplitude: [0.03], freq_hz: [0.11]}
    y_m: {mean: 0, amplitude: [0.02], freq_hz: [0.083]}
    z_m: {mean: 0, amplitude: [0.015], freq_hz: [0.047]}
    tilt_x_deg: {mean: 0, amplitude: [35], freq_hz: [0.071]}
    tilt_y_deg: {mean: 0, amplitude: [35], freq_hz: [0.053]}
    spin_deg: {mean: 0, amplitude: [40], freq_hz: [0.031]}
