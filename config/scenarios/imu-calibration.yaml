# Off the patient, the scope is set down in 12 orientations for 2.5 s each (1.5 s turns in
# between) so that gravity and the earth's field point along every direction of each board:
# the recording `trocar calibrate imu` and `calibrate mag` fit (paper § V-B, Fig. 1). The
# (pivot_y, roll) of each rest are the polar and azimuth angles of gravity in the shaft frame:
# once along the shaft, three times at 45 deg, four across it, three at 135 deg and once against
# it. The images show the abdomen from wherever that puts the camera: nothing needs them.
name: imu-calibration
description: 12 rests in orientations spread over the sphere, for the accelerometer, gyro and magnetometer
duration_s: 48
motion:
  tilt_deg: 0
  pivot_x_deg: {mean: 0, amplitude: [], freq_hz: []}
  pivot_y_deg:
    mean: 0
    amplitude: []
    freq_hz: []
    ramps:
      - {start_s: 3, duration_s: 1.5, delta: 45}
      - {start_s: 15, duration_s: 1.5, delta: 45}
      - {start_s: 31, duration_s: 1.5, delta: 45}
      - {start_s: 43, duration_s: 1.5, delta: 45}
  roll_deg:
    mean: 0
    amplitude: []
    freq_hz: []
    ramps:
      - {start_s: 7, duration_s: 1.5, delta: 120}
      - {start_s: 11, duration_s: 1.5, delta: 120}
      - {start_s: 15, duration_s: 1.5, delta: 60}
      - {start_s: 19, duration_s: 1.5, delta: 90}
      - {start_s: 23, duration_s: 1.5, delta: 90}
      - {start_s: 27, duration_s: 1.5, delta: 90}
      - {start_s: 31, duration_s: 1.5, delta: 30}
      - {start_s: 35, duration_s: 1.5, delta: 120}
      - {start_s: 39, duration_s: 1.5, delta: 120}
  insertion_m: {mean: 0.085, amplitude: [], freq_hz: []}
