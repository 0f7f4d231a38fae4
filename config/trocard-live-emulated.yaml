# The live path without hardware: trocard reads two V4L2 grabbers (one per eye, YUYV 1080p60)
# through the real driver code, but the devices are the in-process V4L2 emulator filming the
# built-in simulator's world; the summary shows the accuracy against its ground truth.
#   trocard --config config/trocard-live-emulated.yaml
# With no IMU boards the odometry runs vision only (V2): its poses start where the first frame
# is, so the summary aligns the first pose before comparing. Every other key keeps its
# default (config/trocard.yaml documents them all).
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
    imus: []
    emulator:
      exposure_ms: 8
  simulator:                   # the world the emulated grabbers film
    scenario: sweep
    resolution: 1920x1080
    clip_seconds: 2.0

variant: V2

run:
  seconds: 10
  summary: true
