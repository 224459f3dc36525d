"""Writers for the mission files of docs/DESIGN.md, "The schedule, its risk and the mission files".

Each `write_X(plan, path)` renders the whole file in memory first and then writes it through
`w2l_mission.outputs` (temporary name beside the destination, then a rename), so an interrupted export
leaves the user's previous file intact and never a half-written one.

Axis order differs between formats and is the easiest thing to get wrong:
GeoJSON and KML are (lon, lat); GPX attributes, QGC `params` and WPL columns are (lat, lon).
Depth is positive down in the model; every format that has a vertical coordinate gets z = -depth.
Every number is written in fixed-point notation, never exponent form (`5e-05`): the GPX 1.1 schema types
coordinates as xsd:decimal, which has no exponent, and some WPL/KML readers reject one too. JSON, CSV and GPX
get the shortest decimal that reads back as the same float (`_plain`); WPL and KML ten decimals (1e-10 degree
is about 0.01 mm); GeoJSON positions are rounded to 7 decimals (about 1 cm, far below the 50 m grid the route
comes from), which is what GIS tools show and keeps the file small.
"""

from __future__ import annotations

import csv
import io
import json
import math
import re
import xml.etree.ElementTree as ET
from decimal import Decimal
from functools import partial
from pathlib import Path

from w2l_mission.errors import input_error
from w2l_mission.export.mavlink_items import (
    MAV_AUTOPILOT_ARDUPILOTMEGA,
    MAV_CMD_NAV_WAYPOINT,
    MAV_FRAME_GLOBAL,
    MAV_TYPE_SUBMARINE,
    MavItem,
    mission_items,
)
from w2l_mission.export.mavlink_items import _z as _z  # same depth-to-z rule (and no -0.0) everywhere
from w2l_mission.export.plan_model import MissionPlan
from w2l_mission.outputs import write_text_atomic

# QGroundControl's AltitudeMode enum (QGroundControlQmlGlobal::AltMode): 1 = relative to home, which is what
# frame 3 (GLOBAL_RELATIVE_ALT) means; QGC writes it, with the altitude and a null AMSLAltAboveTerrain, on
# every item that has a position.
QGC_ALTITUDE_MODE_RELATIVE = 1

FILE_NAMES = {
    "geojson": "plan.geojson",
    "plan": "plan.plan",
    "waypoints": "plan.waypoints",
    "gpx": "plan.gpx",
    "kml": "plan.kml",
    "csv": "plan.csv",
}


GEOJSON_DECIMALS = 7  # lon/lat: 1e-7 degree is about 1 cm


def _fixed(value: float) -> str:
    # Fixed notation, never exponent form ("1e-05"), which some WPL/KML readers do not accept.
    return f"{value:.10f}"


def _plain(value: float) -> str:
    """The shortest decimal that reads back as `value` (repr's digits), in fixed-point notation."""
    text = repr(float(value))
    if "e" not in text and "E" not in text:
        return text
    # Decimal keeps repr's digits exactly; format "f" writes them without an exponent (5e-05 -> 0.00005).
    return format(Decimal(text), "f")


def _json(value, indent: int, level: int = 0) -> str:
    """JSON like json.dumps(indent=...), with every float in fixed-point notation (`_plain`).

    json.dumps offers no hook for floats (it calls float.__repr__ directly), hence this small writer.
    """
    pad, inner = " " * (indent * level), " " * (indent * (level + 1))
    if isinstance(value, bool) or value is None or isinstance(value, (int, str)):
        return json.dumps(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            raise ValueError(f"not a JSON number: {value!r}")  # the model rejects these; NaN is not JSON
        return _plain(value)
    if isinstance(value, dict):
        if not value:
            return "{}"
        body = ",\n".join(f"{inner}{json.dumps(str(k))}: {_json(v, indent, level + 1)}" for k, v in value.items())
        return "{\n" + body + "\n" + pad + "}"
    if isinstance(value, (list, tuple)):
        if not value:
            return "[]"
        body = ",\n".join(f"{inner}{_json(v, indent, level + 1)}" for v in value)
        return "[\n" + body + "\n" + pad + "]"
    raise TypeError(f"cannot write {type(value).__name__} as JSON")


def _lonlat(lon: float, lat: float) -> list[float]:
    return [round(lon, GEOJSON_DECIMALS), round(lat, GEOJSON_DECIMALS)]


# ----------------------------------------------------------------------------------------------- GeoJSON


def render_geojson(plan: MissionPlan) -> str:
    # Positions are 2-D on purpose: RFC 7946 defines a third coordinate as height above the WGS 84
    # ellipsoid, and depth below the sea surface is not that (the geoid is tens of metres off it here).
    # Depth travels as the depth_m property instead.
    route = {
        "type": "Feature",
        "geometry": {"type": "LineString", "coordinates": [_lonlat(wp.lon, wp.lat) for wp in plan.waypoints]},
        "properties": {
            "kind": "route",
            "name": plan.name,
            "transit_depth_m": plan.transit_depth_m,
            "gps_fix_hold_s": plan.gps_fix_hold_s,
            "speed_m_s": plan.speed_m_s,
        },
    }
    points = [
        {
            "type": "Feature",
            "geometry": {"type": "Point", "coordinates": _lonlat(wp.lon, wp.lat)},
            "properties": {
                "kind": "waypoint",
                "index": wp.index,
                "action": wp.action,
                "depth_m": wp.depth_m,
                "eta_s": wp.eta_s,
                "cumulative_risk": wp.cumulative_risk,
            },
        }
        for wp in plan.waypoints
    ]
    collection = {"type": "FeatureCollection", "name": plan.name, "features": [route, *points]}
    return _json(collection, indent=2) + "\n"


def write_geojson(plan: MissionPlan, path: str | Path) -> Path:
    return write_text_atomic(path, render_geojson(plan))


# ----------------------------------------------------------------------------------- QGroundControl .plan


def _qgc_item(item: MavItem, jump_id: int) -> dict:
    # Every item has a position (frame 3), so every item carries QGC's altitude keys.
    entry: dict = {"AMSLAltAboveTerrain": None, "Altitude": item.params[6],
                   "AltitudeMode": QGC_ALTITUDE_MODE_RELATIVE}
    entry.update({
        "autoContinue": item.autocontinue,
        "command": item.command,
        "doJumpId": jump_id,
        "frame": item.frame,
        "params": list(item.params),
        "type": "SimpleItem",
    })
    return entry


def render_qgc_plan(plan: MissionPlan) -> str:
    items = [_qgc_item(item, jump_id) for jump_id, item in enumerate(mission_items(plan), start=1)]
    document = {
        "fileType": "Plan",
        "geoFence": {"circles": [], "polygons": [], "version": 2},
        "groundStation": "QGroundControl",
        "mission": {
            "cruiseSpeed": plan.speed_m_s,
            "firmwareType": MAV_AUTOPILOT_ARDUPILOTMEGA,
            "globalPlanAltitudeMode": QGC_ALTITUDE_MODE_RELATIVE,
            "hoverSpeed": plan.speed_m_s,
            "items": items,
            # Home is the start at the surface: [lat, lon, alt], lat first as QGC writes it.
            "plannedHomePosition": [plan.home_lat, plan.home_lon, 0],
            "vehicleType": MAV_TYPE_SUBMARINE,
            "version": 2,
        },
        "rallyPoints": {"points": [], "version": 2},
        "version": 1,
    }
    return _json(document, indent=4) + "\n"


def write_qgc_plan(plan: MissionPlan, path: str | Path) -> Path:
    return write_text_atomic(path, render_qgc_plan(plan))


# ---------------------------------------------------------------------------------- QGC WPL 110 .waypoints


def render_waypoints(plan: MissionPlan) -> str:
    # Line 0 is home, marked current, frame 0 (absolute) at the surface, as Mission Planner and QGC write it;
    # ArduPilot overwrites mission item 0 with its own home on upload anyway.
    rows = [(0, 1, MAV_FRAME_GLOBAL, MAV_CMD_NAV_WAYPOINT, (0.0, 0.0, 0.0, 0.0, plan.home_lat, plan.home_lon, 0.0), 1)]
    for seq, item in enumerate(mission_items(plan), start=1):
        rows.append((seq, 0, item.frame, item.command, item.params, int(item.autocontinue)))
    lines = ["QGC WPL 110"]
    for seq, current, frame, command, params, autocontinue in rows:
        fields = [str(seq), str(current), str(frame), str(command), *(_fixed(p) for p in params), str(autocontinue)]
        lines.append("\t".join(fields))
    return "\n".join(lines) + "\n"


def write_waypoints(plan: MissionPlan, path: str | Path) -> Path:
    return write_text_atomic(path, render_waypoints(plan))


# ------------------------------------------------------------------------------------------------- GPX


def _point_name(plan: MissionPlan, index: int) -> str:
    wp = plan.waypoints[index]
    return f"WP{index:03d}-{'SURF' if wp.is_surface else 'TRAN'}"


# What XML 1.0 can hold at all (its production Char): ElementTree escapes <, & and quotes, but writes a control
# character (ESC, BEL; from a mission's name) as it is, and no XML reader takes the file then.
_NOT_XML_CHAR = re.compile("[^\t\n\r\u0020-\ud7ff\ue000-\ufffd\U00010000-\U0010ffff]")


def xml_text(text: str) -> str:
    """`text` with each character XML cannot hold written as a visible escape (ESC as \\x1b)."""
    return _NOT_XML_CHAR.sub(lambda m: f"\\x{ord(m.group()):02x}" if ord(m.group()) < 0x100
                             else f"\\u{ord(m.group()):04x}", text)


def _sub_element(namespace: str, parent: ET.Element, tag: str, text: str | None = None, **attrs: str) -> ET.Element:
    """A child `tag` of `parent` in `namespace`, with optional text and attributes (GPX and KML alike)."""
    node = ET.SubElement(parent, f"{{{namespace}}}{tag}", {k: xml_text(v) for k, v in attrs.items()})
    if text is not None:
        node.text = xml_text(text)
    return node


GPX_NS = "http://www.topografix.com/GPX/1/1"


def render_gpx(plan: MissionPlan) -> str:
    # Written with ElementTree rather than gpxpy: gpxpy is only a test/export-check extra of the package,
    # and exporting must work on a plain install. The tests read the file back with gpxpy.
    ET.register_namespace("", GPX_NS)

    el = partial(_sub_element, GPX_NS)

    root = ET.Element(f"{{{GPX_NS}}}gpx", {"version": "1.1", "creator": "w2l-mission"})
    route = el(root, "rte")
    el(route, "name", plan.name)
    el(route, "desc", f"AUV surfacing schedule: transit depth {_plain(plan.transit_depth_m)} m, "
                      f"GPS-fix hold {_plain(plan.gps_fix_hold_s)} s")
    for wp in plan.waypoints:
        # GPX is lat, lon (attributes); ele is metres up, so a point under water has ele = -depth.
        # Child order is fixed by the GPX 1.1 schema: ele, name, cmt, sym, type.
        # The schema's longitude range is [-180, 180): the 180 meridian is written as -180.
        lon = -180.0 if wp.lon == 180.0 else wp.lon
        point = el(route, "rtept", lat=_plain(wp.lat), lon=_plain(lon))
        el(point, "ele", _plain(_z(wp.depth_m)))
        el(point, "name", _point_name(plan, wp.index))
        el(point, "cmt", f"eta {_plain(wp.eta_s)} s, cumulative risk {_plain(wp.cumulative_risk)}")
        if wp.is_surface:
            el(point, "sym", "Flag, Blue")  # a symbol most handhelds know, so the fixes stand out on screen
        el(point, "type", wp.action)
    ET.indent(root)
    return ET.tostring(root, encoding="unicode", xml_declaration=True) + "\n"


def write_gpx(plan: MissionPlan, path: str | Path) -> Path:
    return write_text_atomic(path, render_gpx(plan))


# ------------------------------------------------------------------------------------------------- KML

KML_NS = "http://www.opengis.net/kml/2.2"


def _kml_coord(lon: float, lat: float, depth_m: float) -> str:
    return f"{_fixed(lon)},{_fixed(lat)},{_fixed(_z(depth_m))}"


def render_kml(plan: MissionPlan) -> str:
    ET.register_namespace("", KML_NS)

    el = partial(_sub_element, KML_NS)

    root = ET.Element(f"{{{KML_NS}}}kml")
    doc = el(root, "Document")
    el(doc, "name", plan.name)
    # Surface points are yellow and larger than transit points so the fixes stand out in Google Earth.
    for style_id, colour, scale in (("surface", "ff00ffff", "1.3"), ("transit", "ffffaa55", "0.8")):
        style = el(doc, "Style", id=style_id)
        icon_style = el(style, "IconStyle")
        el(icon_style, "color", colour)
        el(icon_style, "scale", scale)
    route_style = el(doc, "Style", id="route")
    line_style = el(route_style, "LineStyle")
    el(line_style, "color", "ff0000ff")
    el(line_style, "width", "3")

    # clampToGround: Google Earth draws the route on the sea surface, where it can be seen. The z kept in the
    # coordinates (= -depth) is ignored in that mode; depth is also in each point's ExtendedData.
    route = el(doc, "Placemark")
    el(route, "name", f"{plan.name} route")
    el(route, "styleUrl", "#route")
    line = el(route, "LineString")
    el(line, "tessellate", "1")
    el(line, "altitudeMode", "clampToGround")
    el(line, "coordinates", " ".join(_kml_coord(wp.lon, wp.lat, wp.depth_m) for wp in plan.waypoints))

    for wp in plan.waypoints:
        mark = el(doc, "Placemark")
        el(mark, "name", _point_name(plan, wp.index))
        el(mark, "description", f"{wp.action}; depth {_plain(wp.depth_m)} m; eta {_plain(wp.eta_s)} s; "
                                f"cumulative risk {_plain(wp.cumulative_risk)}")
        el(mark, "styleUrl", f"#{wp.action}")
        data = el(mark, "ExtendedData")
        for key, value in (("index", str(wp.index)), ("action", wp.action), ("depth_m", _plain(wp.depth_m)),
                           ("eta_s", _plain(wp.eta_s)), ("cumulative_risk", _plain(wp.cumulative_risk))):
            el(el(data, "Data", name=key), "value", value)
        point = el(mark, "Point")
        el(point, "altitudeMode", "clampToGround")
        el(point, "coordinates", _kml_coord(wp.lon, wp.lat, wp.depth_m))

    ET.indent(root)
    return ET.tostring(root, encoding="unicode", xml_declaration=True) + "\n"


def write_kml(plan: MissionPlan, path: str | Path) -> Path:
    return write_text_atomic(path, render_kml(plan))


# ------------------------------------------------------------------------------------------------- CSV

CSV_COLUMNS = ("index", "lat", "lon", "action", "depth_m", "eta_s", "cumulative_risk")


def render_csv(plan: MissionPlan) -> str:
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(CSV_COLUMNS)
    for wp in plan.waypoints:
        writer.writerow([wp.index, _plain(wp.lat), _plain(wp.lon), wp.action, _plain(wp.depth_m), _plain(wp.eta_s),
                         _plain(wp.cumulative_risk)])
    return buffer.getvalue()


def write_csv(plan: MissionPlan, path: str | Path) -> Path:
    return write_text_atomic(path, render_csv(plan))


# ------------------------------------------------------------------------------------------------- all

WRITERS = {
    "geojson": write_geojson,
    "plan": write_qgc_plan,
    "waypoints": write_waypoints,
    "gpx": write_gpx,
    "kml": write_kml,
    "csv": write_csv,
}


def write_all(plan: MissionPlan, outdir: str | Path) -> dict[str, Path]:
    """Write every format into `outdir` (which must exist: creating and checking it is the caller's job,
    see `outputs.prepare_output_dir`). Returns {format: path}."""
    outdir = Path(outdir)
    if not outdir.is_dir():
        raise input_error(outdir, None, "mission-file folder does not exist or is not a folder; create it first")
    return {fmt: writer(plan, outdir / FILE_NAMES[fmt]) for fmt, writer in WRITERS.items()}
