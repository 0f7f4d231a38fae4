# trocard configuration: every key, set to its default. This file is the reference.
#   trocard --config /etc/trocar/trocard.yaml
# Validation is strict: an unknown key, a wrong type or an out-of-range value stops trocard
# with "FILE:LINE: key.path: what is wrong" and exit status 78 (nothing is started). A key or
# whole section left out takes the default shown here. Relative paths are taken from this
# file's directory. SIGHUP re-reads the file and applies only publish.udp.destinations,
# publish.igtl.allowlist and log_level; other changed keys are logged as needing a restart.

source:
  kind: simulator            # simulator (built-in live simulator) | replay (recorded sequence) | live (V4L2)
  simulator:
    scenario: sweep          # built-in name (trocar simulate --list) or a scenario YAML file
    resolution: 1920x1080    # WxH of each camera, even, 64x64..7680x4320
    seed: 1                  # random seed of the scenario (same seed: same images)
    clip_seconds: 4.0        # clip pre-rendered at start, held in memory, played back and forth (0.1..60);
                             # W x H x 2 eyes x clip_seconds x the scenario's rate bytes, at most 8 GiB
                             # (or half the memory): 1080p, 4 s at 60 Hz is 0.93 GiB
    overrides: []            # scenario overrides as in `trocar simulate --set`, e.g. ["render.noise_sigma=3"]
  replay:
    path: ""                 # sequence directory in our EuRoC layout; required for kind: replay
    realtime: true           # pace at the recorded rate; false: as fast as the odometry runs
    loop: false              # start over at the end instead of stopping
  live:                      # the laparoscope's video through V4L2 (docs/hardware.md)
    calibration: ""          # trocar-calibration-1 or Kalibr camchain YAML of the rig; "" only with emulator: devices
    camera:
      layout: two-devices    # two-devices (a grabber per eye) | side-by-side | top-bottom | line-interleaved (one device)
      left: ""               # device: a stable name (/dev/v4l/by-id/..., /dev/v4l/by-path/...), or emulator:NAME
      right: ""              # the right eye's device, two-devices only
      format: yuyv           # yuyv | uyvy | nv12 | grey | mjpeg (`trocar devices` lists what a device offers)
      resolution: 1920x1080  # of each device's frame (both eyes' in the one-device layouts)
      fps: 60                # asked for with VIDIOC_S_PARM (1..240)
      buffers: 4             # MMAP buffers per device (2..32)
      pair_tolerance_ms: 4.0 # left and right stamps this close make a stereo pair (0.01..50)
      exposure_ms: 0         # known exposure: stamps moved to mid-exposure; 0: as the driver gives them (0..100)
      timeout_ms: 500        # no pair this long: the stream has stalled and is reopened (50..10000)
      reopen_interval_ms: 1000  # back-off between attempts to (re)open the devices (1000..60000)
    imus: []                 # MetaMotion boards, board i = the calibration's IMU i; empty: vision only (V2)
    # Each board is a map (docs/hardware.md), e.g.
    #   imus:
    #     - ble: C8:4B:10:12:34:56   # or a name to scan for ("MetaWear"); usb: SERIAL or /dev/serial/by-id/...;
    #                                # emulator: NAME (a look-alike in the emulated camera's world)
    #       name: shaft              # for the log, STATUS= and the summary (default imu<i>)
    #       adapter: hci0            # BLE adapter; "": the first
    #       scan_timeout_ms: 10000   # BLE: how long a scan for the board may take (1000..120000)
    #       gyro_hz: 200             # 25 50 100 200 400 800 1600 3200
    #       accel_hz: 200            # 0 (off) 12.5 25 ... 1600
    #       mag_hz: 25               # 0 (off) 2 6 8 10 15 20 25 30
    #       gyro_range_dps: 1000     # 125 250 500 1000 2000
    #       accel_range_g: 8         # 2 4 8 16
    emulator:                # serves the emulator:... devices, filming source.simulator's world
      sequence: ""           # a recorded sequence to serve once instead (its frames held in memory)
      stamp_jitter_us: 100   # ± on each buffer stamp (0..5000)
      right_offset_us: 300   # the right grabber's stamps against the left's (-5000..5000)
      exposure_ms: 8         # emulated exposure; stamps are the end of frame (0..8)
      board_interval_ms: 7.5 # emulated boards: BLE connection interval, notifications leave at its events (0..100; 0: at once)
      board_jitter_us: 1000  # emulated boards: each connection event's delay, uniform in [0, this] (0..10000)
      board_stalls_per_min: 0  # emulated boards: link stalls of 50-100 ms, then a burst (0..600)

variant: V4                  # V1 gyro only | V2 vision only | V3 both, trocar given | V4 both, trocar estimated
max_imu_extrapolation_ms: 5.0  # live sources: how far past the last gyro sample a frame may be (0..100)

# Odometry tuning, the same flat keys as `trocar replay --config` (docs/odometry.md); the
# variant is the top-level key above. Each key's range is checked with the rest of the file:
# decimal numbers only (no hex, .nan or .inf), each key once.
odometry:
  min_inliers: 25                  # fewer inliers: vision does not support the pose (4..2000, at most max_landmarks)
  keyframe_min_tracked: 150        # fewer live landmarks: new keyframe (0..max_landmarks)
  keyframe_max_interval_s: 0.5     # new keyframe at least this often (0.01..60)
  keyframe_max_rotation_deg: 8.0   # or after this much rotation (0.1..90)
  max_landmarks: 300               # landmarks kept (10..2000; each costs LK time every frame)
  ransac_px: 2.0                   # RANSAC inlier threshold, pixels (0.1..50)
  ransac_iterations: 60            # RANSAC hypotheses per frame (1..1000)
  sanity_rotation_deg: 1.5         # refined rotation vs gyro prediction, larger: rejected (0.01..45)
  sanity_pivot_m: 0.003            # PnP translation vs the trocar constraint, larger: rejected (1e-05..0.1)
  max_rms_px: 1.5                  # reprojection RMS above this: degraded (0.1..50)
  gyro_attitude: true              # rotation from the gyro, corrected slowly by vision
  attitude_gain: 0.0016666666666666668  # per frame, pull of vision on that attitude (10 s at 60 Hz) (1e-06..1)
  attitude_blend: 0.1              # gyro_attitude false: pull of the gyro attitude on the prior (0..1)
  bias_attitude: true              # a window's gyro biases alone (feedback_pose false): turn the attitude by what the old bias did
  initial_insertion_m: 0.085       # without an IR tracker: nominal insertion depth at start (0..0.5)
  insertion_rate_tau_s: 0.25       # the insertion rate from tracked frames, smoothed over this (0..10; 0: depth held through vision loss)
  insertion_coast_s: 1.0           # ... carries the prediction through frames vision does not support, decaying over this (0..60)
  ir_align_s: 4.0                  # with an IR tracker: the world aligned to its poses over this long after the first, one breath (0..60; 0: the first pose alone)
  ir_settle_s: 1.0                 # ... its first step, with the pairs so far: windows are solved from then on (0..60, at most ir_align_s)
  lk.window: 15                    # LK patch side, pixels of the tracked level (odd, 5..31)
  lk.levels: 3                     # LK pyramid levels above the tracked one (0..6)
  lk.epsilon: 0.02                 # LK stops below this update, pixels of the tracked level (0.0001..1)
  lk.coarse_epsilon: 0.1           # ... on the coarser pyramid levels, pixels of that level (0.0001..1)
  lk.fb_max_px: 0.5                # LK forward-backward error limit, full-resolution pixels (0.01..20)
  stereo.max_features: 600         # FAST corners in the left image (40..5000)
  stereo.max_hamming: 64           # ORB descriptor distance limit, of 256 bits (0..256)
  stereo.ratio: 0.85               # best / second-best descriptor distance (0.1..1)
  stereo.epipolar_max: 0.002       # distance from the epipolar line, normalised plane (1e-05..0.1)
  refine.sigma_px: 1.0             # pose refinement: pixel noise (0.01..100)
  refine.huber: 2.0                # pose refinement: Huber threshold on the normalised error (0.1..100)
  refine.sigma_pivot_m: 0.0005     # pose refinement: how tightly the trocar constraint holds (1e-06..0.1)
  refine.sigma_rot_rad: 0.0005     # pose refinement: trust in the gyro rotation per frame (1e-06..1)
  trocar.min_lines: 8              # trocar estimate: shaft lines needed (2..200)
  trocar.min_eigenvalue: 0.02      # trocar estimate: spread of the lines needed (0..1)
  trocar.max_rms_m: 0.003          # trocar estimate: lines must meet within this to be trusted (1e-05..0.1)
  # The paper's windowed optimisation (docs/optimization.md) on the keyframe thread, fed back
  # into the odometry. Off by default, and the keys below are Table II's, as the paper: so
  # weighted it is worse than V4 (1080p sweep: 1.82 mm / 0.56 deg against 0.14 mm / 0.04 deg).
  # docs/optimization.md ("Where it stands") has the configuration that beats V4 and holds a
  # gyro calibration 0.47 deg/s off (normalise_counts false, var_gyro 1e-6, var_pivot 0.001,
  # hold_oldest, correction_resolution_deg 0.1, bias_resolution_dps 0.03,
  # correction_resolution_mm 0.2), and where it fails.
  optimization.enabled: false
  optimization.window: 10          # keyframes optimised together (2..50)
  optimization.trigger: 10         # a window every this many keyframes (1..window)
  optimization.gamma: 0.4          # gyroscope (gamma) vs reprojection (1 - gamma) (0..1)
  optimization.huber_delta: 1.345  # Huber threshold on reprojection, in its standard deviations (0.01..100)
  optimization.var_reprojection: 9.3767  # Table II variances: px^2 (1e-12..1e6, all five)
  optimization.var_gyro: 0.0051    # rad^2
  optimization.var_pivot: 0.4374   # cm^2
  optimization.var_gravity: 0.0405 # g^2
  optimization.var_field: 4.2801   # uT^2
  optimization.gyro_random_walk: 2.0e-05  # gyro bias random walk, rad/s^2/sqrt(Hz) (1e-09..1)
  optimization.bias_prior_sigma: 100      # bias prior each window starts from, rad/s (1e-06..10000)
  optimization.max_iterations: 10  # solver iterations per window (1..100)
  optimization.estimate_gyro_bias: true
  optimization.optimise_landmarks: true
  optimization.adaptive_weights: false   # beyond the paper: each Var from the residuals of the windows so far
  optimization.adaptive_rate: 0.5        # how far each window moves those variances (0.01..1)
  optimization.normalise_counts: true    # the paper's 1/N in each weight; false: every residual whitened alone
  optimization.hold_oldest: false        # hold each window's oldest keyframe where it was (no older anchor fixed)
  optimization.feedback_pose: true       # feed back the pose and landmarks too; false: the gyro biases only
  correction_frames: 10            # a correction reaches the published pose over this many frames (0..600)
  correction_resolution_deg: 0     # a window's rotation correction shrunk by what a window resolves: max(0, 1 - res^2/size^2) (0..10; 0: in full)
  bias_resolution_dps: 0           # the same for its gyro biases, deg/s (0..10; 0: in full)
  correction_resolution_mm: 0      # the same for the camera centre's move, mm (0..100; 0: in full)

publish:
  device_name: CameraToTrocar      # OpenIGTLink device name of T_w_c (at most 20 bytes)
  shm:                             # shared-memory pose ring (docs/shared-memory.md)
    enabled: true
    name: /run/trocar/poses        # a file in the unit's RuntimeDirectory=, which only trocard can
                                   # write; or a POSIX shm name (/trocar-poses: /dev/shm/trocar-poses,
                                   # which any local user can take first). Unlinked on clean stop
    slots: 256                     # poses kept for readers to catch up, power of two (2..65536)
    mode: "0640"                   # octal, quoted; owner rw, group/others at most r (readers map it read-only)
    group: ""                      # group owning the segment (name or number 0..4294967294); "": trocard's group
  udp:                             # OpenIGTLink TRANSFORM as UDP datagrams (docs/openigtlink.md)
    enabled: false
    destinations: []               # "host:port" (IPv4 or host name, unicast or multicast); reloadable
                                   # at most 16: each is a sendto per pose on the publishing path
                                   # (~4 us; 10,000 dropped trocard to 23 Hz); many receivers: multicast
    multicast_ttl: 1               # 0..255; 1: this subnet only
    multicast_loopback: true       # also deliver multicast to listeners on this host
    multicast_interface: ""        # IPv4 address of the sending interface; "": routing decides
  igtl:                            # OpenIGTLink TCP server for 3D Slicer / PLUS
    enabled: true
    bind: 127.0.0.1                # IPv4 address to listen on; 0.0.0.0: all interfaces
    port: 18944                    # OpenIGTLink's conventional port (0: any free port)
    allowlist: [127.0.0.0/8]       # IPv4 addresses or CIDR blocks admitted; []: nobody; reloadable
    max_clients: 4                 # 1..64; more are refused at accept
    client_buffer_kb: 64           # per-client send buffer (1..65536); a client that fills it is dropped
    idle_timeout_s: 10             # 0..3600; a client whose backlog does not clear, or that has sent and
                                   # read nothing, for this long is dropped (docs/openigtlink.md); 0: never

threads:
  odometry_priority: 50            # SCHED_FIFO priority of the odometry thread, 1..99; 0: normal scheduling
  odometry_cpu: -1                 # CPU to pin the odometry thread to (0..1023); -1: no affinity
  eye_helper: true                 # track the right eye on a second real-time thread meanwhile
  eye_helper_cpu: -1               # CPU to pin that thread to (apart from odometry_cpu); -1: no affinity
  mlockall: true                   # lock all memory (no page faults on the real-time path)
  background_nice: 10              # nice of the keyframe, publisher and recording threads (0..19)

rings:
  frames: 4                        # frame pool slots and ready-ring capacity, power of two (2..64)
  frames_overflow: drop-oldest     # drop-oldest (lowest latency) | drop-newest, counted either way
  imu: 1024                        # IMU ring capacity, power of two (16..65536)
  keyframes: 16                    # keyframe ring to the optimisation thread, power of two (2..256)

run:
  seconds: 0                       # stop after this long; 0: until SIGTERM / SIGINT
  summary: true                    # at exit: rates, drops, latency, accuracy vs ground truth if known
  trajectory: ""                   # TUM trajectory written at exit; "": none

log_level: info                    # trace | debug | info | warn | error; reloadable
