# Instruments crossing the view (rigid, moving independently of the tissue) and one full
# occlusion of 1 s (a fogged lens being wiped).
name: occlusion
description: two instruments crossing the view and a full 1 s occlusion
duration_s: 15
disturbances:
  instruments: 2
  instrument_speed: 1.5
  occlusions:
    - {start_s: 3.0, duration_s: 1.0}
