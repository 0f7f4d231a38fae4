# Electrocautery smoke: contrast loss drifting across the view.
name: smoke
description: cautery smoke with strong contrast loss for 6 s
duration_s: 14
disturbances:
  instruments: 1
  smoke:
    - {start_s: 4.0, duration_s: 6.0, density: 0.7}
