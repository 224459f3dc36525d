"""Mission-file exporters: a `MissionPlan` (the fixed surfacing schedule) to files vehicle and GIS software load.

See docs/DESIGN.md, "The schedule, its risk and the mission files". `write_all(plan, outdir)` writes plan.geojson,
plan.plan, plan.waypoints, plan.gpx, plan.kml and plan.csv, each atomically.
"""

from w2l_mission.export.plan_model import ACTIONS, MissionPlan, PlanWaypoint
from w2l_mission.export.writers import (
    FILE_NAMES,
    write_all,
    write_csv,
    write_geojson,
    write_gpx,
    write_kml,
    write_qgc_plan,
    write_waypoints,
)

__all__ = [
    "ACTIONS",
    "FILE_NAMES",
    "MissionPlan",
    "PlanWaypoint",
    "write_all",
    "write_csv",
    "write_geojson",
    "write_gpx",
    "write_kml",
    "write_qgc_plan",
    "write_waypoints",
]
