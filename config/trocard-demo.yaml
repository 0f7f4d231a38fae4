# The README's demo: the built-in live simulator at 960x540 for 10 s, then a summary.
#   trocard --config config/trocard-demo.yaml
# Every other key keeps its default (config/trocard.yaml documents them all).
source:
  kind: simulator
  simulator:
    scenario: sweep
    resolution: 960x540
    clip_seconds: 2.0          # shorter clip: quicker start, less memory

run:
  seconds: 10
  summary: true

threads:
  odometry_priority: 50        # without CAP_SYS_NICE: one warning, normal scheduling

publish:
  shm:
    name: /trocar-poses        # run by hand, not as the unit: POSIX shm (/dev/shm/trocar-poses);
                               # `trocar listen --shm /trocar-poses` reads it
