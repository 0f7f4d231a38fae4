# Periodic tissue motion from ventilation: the floor and the organs move by a few mm.
name: breathing
description: breathing moves organs and the floor by 4 mm at 0.25 Hz
duration_s: 20
disturbances:
  breathing_amplitude_m: 0.004
  breathing_freq_hz: 0.25
