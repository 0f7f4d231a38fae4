# The live path without hardware: trocard reads two V4L2 grabbers (one per eye, YUYV 1080p60)
# and two MetaMotion boards through the real driver code, but the devices are in-process
# look-alikes: the V4L2 emulator filming the built-in simulator's world, and two boards feeling
# the same world's motion, delivering as BLE does (7.5 ms connection events). The summary shows
# the accuracy against the world's ground truth.
#   trocard --config config/trocard-live-emulated.yaml
# Without an IR tracker V4 starts from gravity and the field, taken while the scope moves, and
# a nominal depth: its absolute error here (about 8 mm, 1 degree over 10 s) is that start's, which
# the windowed optimisation is to remove. With `imus: []` the odometry runs vision only (V2):
# its poses start where the first frame is, so the summary aligns the first pose before
# comparing (about 0.6 mm). Every other key keeps its default
# (config/trocard.yaml documents them all).
source:
  kind: live
  live:
    camera:
      layout: two-devices
      left: emulator:left
      right: emulator:right
      format: yuyv
      resolution: 1920x1080
      fps: 60
      exposure_ms: 8           # the emulator's exposure: stamps moved to mid-exposure
    imus:
      - emulator: shaft        # the calibration's IMU 0
      - emulator: handle       # IMU 1
    emulator:
      exposure_ms: 8
  simulator:                   # the world the emulated grabbers film
    scenario: sweep
    resolution: 1920x1080
    clip_seconds: 2.0
    overrides: [imu.rate_hz=200]  # the boards' rate: the look-alikes stream the world's samples

variant: V4

run:
  seconds: 10
  summary: true

publish:
  shm:
    name: /trocar-poses        # run by hand, not as the unit: POSIX shm (/dev/shm/trocar-poses);
                               # `trocar listen --shm /trocar-poses` reads it
