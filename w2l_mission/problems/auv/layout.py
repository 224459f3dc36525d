"""What every AUV model shares (docs/DESIGN.md, "The model"): actions, run status, failure causes and the state
slots that the simulators read without knowing the model.

Each model lays out its own float64 state (`grid/kernels.py`, `metric/kernels.py`) but keeps the true position
in slots 0-1, the dead-reckoned position in 2-3, the status in 4 and the just-fixed flag in 5, so that a run, a
schedule simulator and the review can read any model's state the same way.

The models' functions compiled with an explicit signature are cached against their own file only: after
changing a value here, touch `grid/kernels.py` and `metric/kernels.py` (or clear `__pycache__`).
"""

MOVE, LOCALIZE = 0, 1
N_ACTIONS = 2
ACTION_NAMES = ("move", "localize")
# The search's horizon is a stretch of route: only a move advances it (docs/DESIGN.md, "The planners").
HORIZON_ACTIONS = 1 << MOVE
ACTIVE, GOAL, FAILED = 0, 1, 2
# shared state slots: true position, dead-reckoned position, status, fixed (1 right after a fix)
TR, TC, DR, DC, STATUS, FIXED = 0, 1, 2, 3, 4, 5
# failure causes (also the compiled transitions' fifth return value)
# (traffic: a surfacing struck by a vessel, with the graded risk of `[map.traffic]`, docs/DESIGN.md, "Traffic")
CAUSE_NONE, CAUSE_GROUNDING, CAUSE_LEFT_MAP, CAUSE_NO_SURFACE, CAUSE_TRAFFIC = 0, 1, 2, 3, 4
CAUSE_NAMES = {CAUSE_NONE: None, CAUSE_GROUNDING: "grounding", CAUSE_LEFT_MAP: "left-map",
               CAUSE_NO_SURFACE: "no-surface", CAUSE_TRAFFIC: "traffic"}
