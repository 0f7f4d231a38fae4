# Slow survey of the abdomen: the scope pivots about the trocar at a few deg/s, with small
# insertion changes and roll (the defaults of core/sim/scenario.h). Keys: docs/scenarios.md.
name: sweep
description: slow survey of the abdomen (pivoting, small insertion changes, roll)
duration_s: 20
