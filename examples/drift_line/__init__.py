"""A third vehicle model, `drift-line`, in a package of its own: a vehicle that follows its route exactly
along the track and drifts across it at a constant rate per metre (drawn anew at every fix, 1-sigma the
mission's `cross_track_pct`), lost where it strays beyond the corridor (the route's `clearance_m`).

It shows what adding a model takes: compiled kernels with the solver's signatures (`kernels.py`), a class with
the operations of `w2l_mission.problems.auv.contract.AuvModel` and a builder from a scenario (`model.py`), and
the registration below. Importing the package makes `model = "drift-line"` a valid `[vehicle.navigation]
model`; nothing in w2l_mission names it. Installed, the package names the module that registers it in its
metadata, and `w2l` imports it when a mission asks for the model:

    [project.entry-points."w2l_mission.models"]
    drift-line = "drift_line"
"""

from drift_line.model import NAME, DriftLineModel, build
from w2l_mission.model_registry import register

register(NAME, build)

__all__ = ["NAME", "DriftLineModel", "build"]
