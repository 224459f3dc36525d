"""Numbers and colours that several stages must agree on, each written once.

No imports: every layer may use this module.
"""

from __future__ import annotations

# The motion probabilities of the mission file (p_move_ok + p_overshoot + p_undershoot) must sum to 1 within
# this. They are decimals a person typed (0.94, 0.03, 0.03), so the tolerance covers the rounding of a
# decimal written to six places, not only float error: 1e-9 refused 0.333333 + 0.333333 + 0.333334 = 1 in
# the model after the mission file had accepted it at 1e-6.
PROBABILITY_SUM_TOLERANCE = 1e-6

# The paper's constraint and the product's default failure budget: at most 10 % of the belief's particles may
# fail over a run (the study's threshold line), and the budget a planner without one is judged against.
THRESHOLD_PCT = 10.0
FAILURE_THRESHOLD = THRESHOLD_PCT / 100.0

# The grid's classes in RGB, the same in the GeoTIFF's colour table, the QGIS style, the pictures and the
# Rerun review (keyed by `geo.grid` WATER, LAND, NO_SURFACE: 0, 1, 2).
CLASS_COLOURS = {
    0: (166, 206, 227),   # water: light blue
    1: (205, 170, 125),   # land: tan
    2: (250, 128, 114),   # no-surface: salmon, as the paper draws shipping lanes
}
