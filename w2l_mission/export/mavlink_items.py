"""The MAVLink mission items a `MissionPlan` becomes on an ArduSub vehicle.

The QGroundControl `.plan` and the `QGC WPL 110` `.waypoints` file carry the same item list; it is built
once here so the two files cannot drift apart.

- transit waypoint: MAV_CMD_NAV_WAYPOINT (16), frame GLOBAL_RELATIVE_ALT (3), z = -depth. ArduSub measures
  altitude above home (the surface), so depth is negative z; it refuses a positive z ("Alt above home must
  be negative").
- surfacing waypoint: MAV_CMD_NAV_LAND (21) at the waypoint's lat/lon with z = 0. ArduSub runs its surface
  routine for NAV_LAND: it first goes to the lat/lon at the depth it currently holds, then ascends. A cmd 16
  waypoint at z = 0 does NOT surface the vehicle: it is an ordinary waypoint, reached once the vehicle is
  within the waypoint radius, so the mission may move on while the antenna is still under water.
  It is followed by MAV_CMD_NAV_DELAY (93), param1 = the GPS-fix hold in seconds, params 2-4 = -1 (the
  hour/minute/second of an absolute UTC wait, -1 meaning "not used"). The next transit item dives again.
"""

from __future__ import annotations

from dataclasses import dataclass

from w2l_mission.export.plan_model import MissionPlan

MAV_CMD_NAV_WAYPOINT = 16
MAV_CMD_NAV_LAND = 21
MAV_CMD_NAV_DELAY = 93

MAV_FRAME_GLOBAL = 0  # home line of a .waypoints file, as Mission Planner / QGC write it
MAV_FRAME_MISSION = 2  # commands without a position (NAV_DELAY), as QGroundControl writes them
MAV_FRAME_GLOBAL_RELATIVE_ALT = 3

MAV_AUTOPILOT_ARDUPILOTMEGA = 3  # QGC plan "firmwareType"
MAV_TYPE_SUBMARINE = 12  # QGC plan "vehicleType"


@dataclass(frozen=True)
class MavItem:
    """One MISSION_ITEM: params are p1..p4, then lat, lon (degrees) and z (metres, up positive)."""

    command: int
    frame: int
    params: tuple[float, float, float, float, float, float, float]
    waypoint_index: int  # the PlanWaypoint this item came from (a surfacing gives two items)
    autocontinue: bool = True

    @property
    def has_position(self) -> bool:
        return self.command != MAV_CMD_NAV_DELAY


def _z(depth_m: float) -> float:
    """Depth (positive down) to z (positive up)."""
    # `-0.0` would print as "-0.0" in JSON and WPL; a surface-level z is written as plain 0.
    return -depth_m if depth_m else 0.0


def mission_items(plan: MissionPlan) -> list[MavItem]:
    """The items in upload order, without the home item (each file adds home in its own way).

    Waypoint 0 (the start) gets an item too: a transit start makes the vehicle reach its transit depth before
    leaving, a surfacing start takes a fix before leaving, and every waypoint index maps to an item.
    """
    items: list[MavItem] = []
    for wp in plan.waypoints:
        if wp.is_surface:
            items.append(MavItem(MAV_CMD_NAV_LAND, MAV_FRAME_GLOBAL_RELATIVE_ALT,
                                 (0.0, 0.0, 0.0, 0.0, wp.lat, wp.lon, 0.0), wp.index))
            items.append(MavItem(MAV_CMD_NAV_DELAY, MAV_FRAME_MISSION,
                                 (plan.gps_fix_hold_s, -1.0, -1.0, -1.0, 0.0, 0.0, 0.0), wp.index))
        else:
            # p1 hold 0 s, p2 acceptance radius 0 = the vehicle's WPNAV_RADIUS, p3 pass radius, p4 yaw 0.
            items.append(MavItem(MAV_CMD_NAV_WAYPOINT, MAV_FRAME_GLOBAL_RELATIVE_ALT,
                                 (0.0, 0.0, 0.0, 0.0, wp.lat, wp.lon, _z(wp.depth_m)), wp.index))
    return items
