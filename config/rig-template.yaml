# A rig's calibration before `trocar calibrate` has measured anything: what a datasheet and a
# ruler say. Each tool replaces its own numbers and keeps the rest (docs/calibration.md, "The
# whole chain"): camera -> imu -> mag -> time -> extrinsics -> shaft [-> hand-eye].
format: trocar-calibration-1
camera_rate_hz: 60
cam0:                                  # calibrate camera: replaced whole
  resolution: [1920, 1080]
  intrinsics: [1250, 1250, 959.5, 539.5]
  distortion_k1_k2_p1_p2_k3: [0, 0, 0, 0, 0]
cam1:
  resolution: [1920, 1080]
  intrinsics: [1250, 1250, 959.5, 539.5]
  distortion_k1_k2_p1_p2_k3: [0, 0, 0, 0, 0]
T_c0_c1:                               # the datasheet's baseline
  - [1, 0, 0, 0.0045]
  - [0, 1, 0, 0]
  - [0, 0, 1, 0]
  - [0, 0, 0, 1]
shaft:                                 # calibrate shaft: a 0-degree scope, its shaft centred
  o_c: [0, 0, 0]
  d_c: [0, 0, -1]
p_w_trocar: [0, 0, 0]
g_w: [0, 0, -9.81]
m_w_ut: [21.3, 0, -43.7]               # calibrate mag: strength (--field-ut) and dip
ir_time_offset_ns: 0                   # calibrate time
T_c_m:                                 # calibrate hand-eye
  - [1, 0, 0, 0]
  - [0, 1, 0, 0]
  - [0, 0, 1, 0]
  - [0, 0, 0, 1]
imus:
  - T_c_i:                             # calibrate extrinsics: the rotation; the lever arm by ruler
      - [1, 0, 0, 0.03]
      - [0, 1, 0, 0]
      - [0, 0, 1, -0.30]
      - [0, 0, 0, 1]
    time_offset_ns: 0                  # calibrate time
    rate_hz: 220
    mag_rate_hz: 25
    b_g: [0, 0, 0]                     # calibrate imu
    b_a: [0, 0, 0]
    d_a: 1
    b_m: [0, 0, 0]                     # calibrate mag
    d_m: 1
    gyro_noise_density: 0.00012        # the datasheet's (BMI160)
    gyro_random_walk: 0.00002
    accel_noise_density: 0.0018
    accel_random_walk: 0.0003
    mag_noise_ut: 0.4
  - T_c_i:
      - [1, 0, 0, -0.02]
      - [0, 1, 0, 0.02]
      - [0, 0, 1, -0.27]
      - [0, 0, 0, 1]
    time_offset_ns: 0
    rate_hz: 220
    mag_rate_hz: 25
    b_g: [0, 0, 0]
    b_a: [0, 0, 0]
    d_a: 1
    b_m: [0, 0, 0]
    d_m: 1
    gyro_noise_density: 0.00012
    gyro_random_walk: 0.00002
    accel_noise_density: 0.0018
    accel_random_walk: 0.0003
    mag_noise_ut: 0.4
