"""Mission-file exporters, checked by reading every file back with the parser real software uses.

The expected MAVLink items are spelled out here from the plan, not taken from the package's own item
builder, so a wrong command, frame, sign or axis order in the exporter shows up as a mismatch.
"""

from __future__ import annotations

import csv
import json
import math
import re
import time
from pathlib import Path

import gpxpy
import pyogrio
import pyogrio.raw
import pytest
import shapely
from fastkml import kml
from pymavlink import mavwp

from w2l_mission.errors import W2LError
from w2l_mission.export import (
    FILE_NAMES,
    MissionPlan,
    PlanWaypoint,
    write_all,
    write_csv,
    write_geojson,
    write_gpx,
    write_kml,
    write_qgc_plan,
    write_waypoints,
)

# MAVSDK stores lat/lon as int32 degrees * 1e7 (MISSION_ITEM_INT), so 1e-6 degree (about 0.1 m) is the
# tolerance there; the text formats carry at least ten decimals, so they are held to 1e-9.
MAVSDK_TOL_DEG = 1e-6
TEXT_TOL_DEG = 1e-9
# GeoJSON positions are rounded to 7 decimals (about 1 cm): within half a unit of the 7th decimal.
GEOJSON_TOL_DEG = 0.5e-7 + 1e-12

TRANSIT_DEPTH = 12.5
HOLD_S = 45.0
HOLD_DEPTH = 0.25

# Off St. Thomas, USVI: out of Charlotte Amalie's approach, heading south-west. Coordinates carry many
# decimals so that any rounding to fewer than ~9 places fails the text-format checks. Lon and lat differ
# in sign and magnitude, so a swapped axis cannot pass by accident.
_POINTS = [
    # (lon, lat, action)
    (-64.9312345678901, 18.3301234567891, "transit"),
    (-64.9401987654321, 18.3212345678912, "transit"),
    (-64.9523456789012, 18.3154321098765, "surface"),
    (-64.9634567890123, 18.3087654321098, "transit"),
    (-64.9745678901234, 18.3010987654321, "transit"),
    (-64.9856789012345, 18.2954321987654, "surface"),
    (-64.9967890123456, 18.2898765432109, "transit"),
]


def make_plan() -> MissionPlan:
    waypoints = tuple(
        PlanWaypoint(index=i, lon=lon, lat=lat, action=action, depth_m=TRANSIT_DEPTH,
                     eta_s=600.0 * i + 0.125, cumulative_risk=0.0031 * i)
        for i, (lon, lat, action) in enumerate(_POINTS)
    )
    return MissionPlan(name="stt-southwest", waypoints=waypoints, transit_depth_m=TRANSIT_DEPTH,
                       gps_fix_hold_s=HOLD_S, speed_m_s=1.2, surface_hold_depth_m=HOLD_DEPTH)


def expected_items(plan: MissionPlan) -> list[dict]:
    """What ArduSub must receive, per docs/DESIGN.md, "The schedule, its risk and the mission files", written out
    independently of the exporter."""
    items = []
    for wp in plan.waypoints:
        if wp.action == "surface":
            items.append(dict(command=21, frame=3, params=(0, 0, 0, 0), lat=wp.lat, lon=wp.lon, z=0.0, wp=wp.index))
            # The hold: a waypoint at the fix point with p1 = the hold, just under the surface (docs/ARDUSUB.md).
            items.append(dict(command=16, frame=3, params=(HOLD_S, 0, 0, 0), lat=wp.lat, lon=wp.lon, z=-HOLD_DEPTH,
                              wp=wp.index))
        else:
            items.append(dict(command=16, frame=3, params=(0, 0, 0, 0), lat=wp.lat, lon=wp.lon, z=-wp.depth_m,
                              wp=wp.index))
    # The final surfacing at the goal, for recovery (the goal here is a transit point).
    goal = plan.waypoints[-1]
    items.append(dict(command=21, frame=3, params=(0, 0, 0, 0), lat=goal.lat, lon=goal.lon, z=0.0, wp=goal.index))
    return items


@pytest.fixture
def plan() -> MissionPlan:
    return make_plan()


@pytest.fixture
def files(tmp_path: Path, plan: MissionPlan) -> dict[str, Path]:
    return write_all(plan, tmp_path)


# ------------------------------------------------------------------------------------------------ model


def test_model_home_and_counts(plan: MissionPlan) -> None:
    assert (plan.home_lon, plan.home_lat) == (_POINTS[0][0], _POINTS[0][1])
    assert plan.surface_count == 2
    assert len(expected_items(plan)) == 10  # 5 transits + 2 surfacings x (LAND + hold) + the final LAND


def _wp(**overrides) -> PlanWaypoint:
    base = dict(index=0, lon=-64.97, lat=18.33, action="transit", depth_m=10.0, eta_s=0.0, cumulative_risk=0.0)
    base.update(overrides)
    return PlanWaypoint(**base)


@pytest.mark.parametrize("overrides", [
    {"action": "dive"},
    {"action": "SURFACE"},
    {"lat": 95.0},
    {"lon": -200.0},
    {"lat": math.nan},
    {"depth_m": -1.0},
    {"depth_m": math.inf},
    {"eta_s": -5.0},
    {"cumulative_risk": 1.5},
    {"cumulative_risk": -0.1},
    {"index": -1},
    {"lat": True},
])
def test_waypoint_validation(overrides: dict) -> None:
    with pytest.raises(ValueError):
        _wp(**overrides)


def test_waypoint_accepts_edges() -> None:
    wp = _wp(lat=90, lon=-180, depth_m=0, cumulative_risk=1)
    assert isinstance(wp.lat, float) and wp.lat == 90.0


@pytest.mark.parametrize("change", [
    lambda p: dict(p, waypoints=p["waypoints"][:1]),  # fewer than 2 waypoints
    lambda p: dict(p, waypoints=(p["waypoints"][1], p["waypoints"][0])),  # indices out of order
    lambda p: dict(p, waypoints=(_wp(index=0, eta_s=50.0), _wp(index=1, eta_s=10.0))),  # time going back
    lambda p: dict(p, gps_fix_hold_s=0.0),  # no time at the surface is no fix
    lambda p: dict(p, gps_fix_hold_s=70000.0),  # ArduSub's hold is 16 bits of seconds
    lambda p: dict(p, surface_hold_depth_m=0.0),  # ArduSub reads z = 0 as "the current altitude"
    lambda p: dict(p, surface_hold_depth_m=2.0),  # not at the surface any more
    lambda p: dict(p, final_surfacing=2),
    lambda p: dict(p, speed_m_s=0.0),
    lambda p: dict(p, transit_depth_m=-3.0),
    lambda p: dict(p, name="  "),
])
def test_plan_validation(change) -> None:
    good = dict(name="m", waypoints=(_wp(index=0), _wp(index=1, eta_s=10.0)), transit_depth_m=10.0,
                gps_fix_hold_s=30.0, speed_m_s=1.0)
    MissionPlan(**good)  # the baseline is valid, so each failure below is the change's doing
    with pytest.raises(ValueError):
        MissionPlan(**change(good))


# --------------------------------------------------------------------------------------------- write_all


def test_write_all_writes_every_format(files: dict[str, Path], tmp_path: Path) -> None:
    assert set(files) == {"geojson", "plan", "waypoints", "gpx", "kml", "csv"}
    for fmt, path in files.items():
        assert path == tmp_path / FILE_NAMES[fmt]
        assert path.is_file() and path.stat().st_size > 0
    # Nothing but the six files: no temporary ".part" files left behind.
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(FILE_NAMES.values())


def test_write_all_refuses_missing_folder(tmp_path: Path, plan: MissionPlan) -> None:
    with pytest.raises(W2LError):
        write_all(plan, tmp_path / "nope")


# ------------------------------------------------------------------------------------------------ GeoJSON


def test_geojson_read_by_pyogrio_and_shapely(files: dict[str, Path], plan: MissionPlan) -> None:
    path = files["geojson"]
    info = pyogrio.read_info(path)
    assert info["driver"] == "GeoJSON"
    assert info["features"] == 1 + len(plan.waypoints)
    # GDAL reads RFC 7946 GeoJSON as lon/lat WGS 84; total_bounds is (minx=lon, miny=lat, maxx, maxy).
    assert info["crs"] == "EPSG:4326"
    lons = [wp.lon for wp in plan.waypoints]
    lats = [wp.lat for wp in plan.waypoints]
    assert info["total_bounds"] == pytest.approx((min(lons), min(lats), max(lons), max(lats)), abs=GEOJSON_TOL_DEG)

    meta, _fids, wkb, columns = pyogrio.raw.read(path)
    fields = dict(zip(meta["fields"], columns))
    geoms = shapely.from_wkb(wkb)

    route = geoms[0]
    assert fields["kind"][0] == "route"
    assert route.geom_type == "LineString"
    assert not route.has_z  # RFC 7946 z would be ellipsoidal height, not depth: positions stay 2-D
    assert len(route.coords) == len(plan.waypoints)
    for (x, y), wp in zip(route.coords, plan.waypoints):
        assert x == pytest.approx(wp.lon, abs=GEOJSON_TOL_DEG)
        assert y == pytest.approx(wp.lat, abs=GEOJSON_TOL_DEG)

    for row, wp in enumerate(plan.waypoints, start=1):
        point = geoms[row]
        assert point.geom_type == "Point"
        assert point.x == pytest.approx(wp.lon, abs=GEOJSON_TOL_DEG)
        assert point.y == pytest.approx(wp.lat, abs=GEOJSON_TOL_DEG)
        assert fields["kind"][row] == "waypoint"
        assert int(fields["index"][row]) == wp.index
        assert fields["action"][row] == wp.action
        assert fields["depth_m"][row] == pytest.approx(wp.depth_m)
        assert fields["eta_s"][row] == pytest.approx(wp.eta_s)
        assert fields["cumulative_risk"][row] == pytest.approx(wp.cumulative_risk)
        # The route passes through its waypoints, in order.
        assert route.distance(point) < 1e-12
    assert list(fields["action"][1:]).count("surface") == 2

    # RFC 7946 leaves no room for a "crs" member; the top level is a FeatureCollection.
    doc = json.loads(path.read_text())
    assert doc["type"] == "FeatureCollection" and "crs" not in doc


# ------------------------------------------------------------------------------------------ QGC .plan


def test_qgc_plan_structure(files: dict[str, Path], plan: MissionPlan) -> None:
    doc = json.loads(files["plan"].read_text())
    assert doc["fileType"] == "Plan" and doc["groundStation"] == "QGroundControl" and doc["version"] == 1
    assert doc["geoFence"] == {"circles": [], "polygons": [], "version": 2}
    assert doc["rallyPoints"] == {"points": [], "version": 2}
    mission = doc["mission"]
    assert mission["firmwareType"] == 3 and mission["vehicleType"] == 12
    assert mission["cruiseSpeed"] == mission["hoverSpeed"] == plan.speed_m_s
    home_lat, home_lon, home_alt = mission["plannedHomePosition"]
    assert (home_lat, home_lon, home_alt) == (plan.home_lat, plan.home_lon, 0)  # lat first

    items = mission["items"]
    expected = expected_items(plan)
    assert [it["doJumpId"] for it in items] == list(range(1, len(expected) + 1))
    for it, exp in zip(items, expected, strict=True):
        assert it["type"] == "SimpleItem" and it["autoContinue"] is True
        assert (it["command"], it["frame"]) == (exp["command"], exp["frame"])
        assert len(it["params"]) == 7
        assert it["params"][:4] == pytest.approx(exp["params"])
        assert it["params"][4:] == pytest.approx([exp["lat"], exp["lon"], exp["z"]], abs=TEXT_TOL_DEG)
        # QGC writes these on items with a position; Altitude mirrors params[6] (relative mode = 1).
        assert it["AMSLAltAboveTerrain"] is None
        assert it["Altitude"] == it["params"][6] and it["AltitudeMode"] == 1


@pytest.fixture(scope="module")
def mission_raw():
    """MAVSDK's MissionRaw plugin, in-process and offline.

    mavsdk 4.x is a ctypes binding to libcmavsdk (no mavsdk_server, no gRPC). A plugin needs a System, and
    a System appears only once a vehicle's HEARTBEAT arrives, so a pymavlink-built ArduSub heartbeat is fed
    through MAVSDK's "raw://" connection: nothing touches the network. The heartbeat matters: MAVSDK
    imports a .plan the ArduPilot way (home as item 0) because it says ArduPilot.
    """
    from mavsdk import ComponentType, Configuration, Mavsdk
    from mavsdk.plugins.mission_raw.mission_raw import MissionRaw
    from pymavlink.dialects.v20 import common as mavlink2

    sdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    assert sdk.add_any_connection("raw://").name == "SUCCESS"
    sent = []
    sdk.subscribe_raw_bytes_to_be_sent(sent.append)  # swallow MAVSDK's own outgoing heartbeats

    class _Sink:
        def write(self, _data: bytes) -> None:
            pass

    vehicle = mavlink2.MAVLink(_Sink(), srcSystem=1, srcComponent=1)
    heartbeat = vehicle.heartbeat_encode(mavlink2.MAV_TYPE_SUBMARINE, mavlink2.MAV_AUTOPILOT_ARDUPILOTMEGA,
                                         0, 0, mavlink2.MAV_STATE_STANDBY).pack(vehicle)
    system = None
    for _ in range(40):
        sdk.pass_received_raw_bytes(heartbeat)
        system = sdk.first_autopilot(0.1)
        if system is not None:
            break
        time.sleep(0.05)
    assert system is not None, "MAVSDK did not discover the fake ArduSub heartbeat"
    plugin = MissionRaw(system)
    yield plugin
    sdk.destroy()


def test_qgc_plan_imported_by_mavsdk(files: dict[str, Path], plan: MissionPlan, mission_raw) -> None:
    imported = mission_raw.import_qgroundcontrol_mission(str(files["plan"]))
    assert imported.geofence_items == [] and imported.rally_items == []
    items = imported.mission_items
    expected = expected_items(plan)
    # For ArduPilot, MAVSDK puts plannedHomePosition in as item 0, then the plan's items.
    assert len(items) == 1 + len(expected)
    home = items[0]
    assert home.seq == 0 and home.command == 16
    assert home.x / 1e7 == pytest.approx(plan.home_lat, abs=MAVSDK_TOL_DEG)
    assert home.y / 1e7 == pytest.approx(plan.home_lon, abs=MAVSDK_TOL_DEG)

    for seq, (it, exp) in enumerate(zip(items[1:], expected, strict=True), start=1):
        assert it.seq == seq
        assert (it.command, it.frame, it.autocontinue) == (exp["command"], exp["frame"], 1)
        assert (it.param1, it.param2, it.param3, it.param4) == pytest.approx(exp["params"])
        # x/y are MISSION_ITEM_INT: latitude and longitude in degrees * 1e7, as int32.
        assert isinstance(it.x, int) and isinstance(it.y, int)
        assert it.x / 1e7 == pytest.approx(exp["lat"], abs=MAVSDK_TOL_DEG)
        assert it.y / 1e7 == pytest.approx(exp["lon"], abs=MAVSDK_TOL_DEG)
        assert it.z == pytest.approx(exp["z"])
    commands = [it.command for it in items[1:]]
    # Every planned surfacing is LAND then a hold at the same point, and the item after the hold dives again;
    # the mission ends with LAND at the goal. No NAV_DELAY: ArduSub refuses it ("Bad alt frame").
    assert 93 not in commands
    for pos, command in enumerate(commands[:-1]):
        if command == 21:
            land, hold, after = items[1 + pos], items[2 + pos], items[3 + pos]
            assert hold.command == 16 and hold.param1 == pytest.approx(HOLD_S) and (hold.x, hold.y) == (land.x, land.y)
            assert hold.z == pytest.approx(-HOLD_DEPTH) and after.command == 16 and after.z == -TRANSIT_DEPTH
    assert commands.count(21) == 3 and commands[-1] == 21
    # No cmd 16 pretends to be a surfacing: every one is below the surface.
    assert all(it.z < 0 for it in items[1:] if it.command == 16)


# ------------------------------------------------------------------------------------ QGC WPL .waypoints


def test_waypoints_read_by_pymavlink(files: dict[str, Path], plan: MissionPlan) -> None:
    assert files["waypoints"].read_text().splitlines()[0] == "QGC WPL 110"
    loader = mavwp.MAVWPLoader()
    expected = expected_items(plan)
    assert loader.load(str(files["waypoints"])) == 1 + len(expected)

    home = loader.wp(0)
    assert (home.seq, home.current, home.frame, home.command) == (0, 1, 0, 16)
    assert home.x == pytest.approx(plan.home_lat, abs=TEXT_TOL_DEG)  # WPL is lat, lon
    assert home.y == pytest.approx(plan.home_lon, abs=TEXT_TOL_DEG)
    assert home.z == 0

    for seq, exp in enumerate(expected, start=1):
        it = loader.wp(seq)
        assert (it.seq, it.current, it.autocontinue) == (seq, 0, 1)
        assert (it.command, it.frame) == (exp["command"], exp["frame"])
        assert (it.param1, it.param2, it.param3, it.param4) == pytest.approx(exp["params"])
        assert it.x == pytest.approx(exp["lat"], abs=TEXT_TOL_DEG)
        assert it.y == pytest.approx(exp["lon"], abs=TEXT_TOL_DEG)
        assert it.z == pytest.approx(exp["z"])


def test_plan_and_waypoints_carry_the_same_items(files: dict[str, Path]) -> None:
    doc = json.loads(files["plan"].read_text())
    loader = mavwp.MAVWPLoader()
    loader.load(str(files["waypoints"]))
    from_wpl = [(w.command, w.frame, w.param1, w.param2, w.param3, w.param4, w.x, w.y, w.z)
                for w in (loader.wp(i) for i in range(1, loader.count()))]
    from_plan = [(it["command"], it["frame"], *it["params"]) for it in doc["mission"]["items"]]
    assert len(from_wpl) == len(from_plan)
    for a, b in zip(from_wpl, from_plan):
        assert a[:2] == b[:2]
        assert a[2:] == pytest.approx(b[2:], abs=TEXT_TOL_DEG)


# ----------------------------------------------------------------------------------------------- GPX


def test_gpx_read_by_gpxpy(files: dict[str, Path], plan: MissionPlan) -> None:
    gpx = gpxpy.parse(files["gpx"].read_text(encoding="utf-8"))
    assert gpx.version == "1.1"
    assert len(gpx.routes) == 1 and not gpx.tracks and not gpx.waypoints
    route = gpx.routes[0]
    assert route.name == plan.name
    assert len(route.points) == len(plan.waypoints)
    for point, wp in zip(route.points, plan.waypoints):
        assert point.latitude == pytest.approx(wp.lat, abs=TEXT_TOL_DEG)
        assert point.longitude == pytest.approx(wp.lon, abs=TEXT_TOL_DEG)
        assert point.elevation == pytest.approx(-wp.depth_m)  # ele is up: under water is negative
        assert point.type == wp.action
        assert point.name.startswith(f"WP{wp.index:03d}")
    assert [p.type for p in route.points].count("surface") == 2


GPX_XSD = Path(__file__).parent / "data" / "gpx-1.1.xsd"  # a local copy of topografix.com's GPX 1.1 schema


def _near_null_island() -> MissionPlan:
    """A plan whose numbers Python's repr writes in exponent form (5e-05): coordinates next to 0, 0 (in the
    Gulf of Guinea), a tiny ETA and risk."""
    points = [(5e-05, -3e-05, "transit"), (-0.00007, 0.00001, "surface"), (0.0000123, -0.0000456, "transit")]
    waypoints = tuple(PlanWaypoint(index=i, lon=lon, lat=lat, action=action, depth_m=TRANSIT_DEPTH,
                                   eta_s=1e-05 * i, cumulative_risk=1e-06 * i)
                      for i, (lon, lat, action) in enumerate(points))
    return MissionPlan(name="null-island", waypoints=waypoints, transit_depth_m=TRANSIT_DEPTH,
                       gps_fix_hold_s=HOLD_S, speed_m_s=1.0)


@pytest.mark.parametrize("which", ["stt", "near-null-island"])
def test_gpx_valid_against_the_gpx_1_1_schema(which: str, tmp_path: Path) -> None:
    from lxml import etree

    schema = etree.XMLSchema(etree.parse(str(GPX_XSD)))
    plan = make_plan() if which == "stt" else _near_null_island()
    document = etree.parse(str(write_gpx(plan, tmp_path / "plan.gpx")))
    assert schema.validate(document), schema.error_log.last_error
    # The schema is strict enough to catch the old writer's exponent form: the same file with one repr'd
    # latitude ("5e-05") is invalid.
    point = document.getroot().find(".//{http://www.topografix.com/GPX/1/1}rtept")
    point.set("lat", "5e-05")
    assert not schema.validate(document)


def test_no_file_writes_exponent_notation(tmp_path: Path) -> None:
    plan = _near_null_island()
    files = write_all(plan, tmp_path)
    exponent = re.compile(r"\d[eE][-+]?\d")
    for fmt, path in files.items():
        assert not exponent.findall(path.read_text()), f"{fmt} has exponent notation"
    # ... and the values still read back: GPX through gpxpy, GeoJSON through GDAL (rounded to 7 decimals).
    route = gpxpy.parse(files["gpx"].read_text()).routes[0]
    assert [(p.latitude, p.longitude) for p in route.points] == [(wp.lat, wp.lon) for wp in plan.waypoints]
    _meta, _fids, wkb, _cols = pyogrio.raw.read(files["geojson"])
    points = shapely.from_wkb(wkb)[1:]
    assert [(pt.x, pt.y) for pt in points] == [(round(wp.lon, 7), round(wp.lat, 7)) for wp in plan.waypoints]
    with files["csv"].open(newline="") as handle:
        rows = list(csv.DictReader(handle))
    assert [float(r["cumulative_risk"]) for r in rows] == [wp.cumulative_risk for wp in plan.waypoints]


def test_geojson_positions_have_at_most_seven_decimals(files: dict[str, Path]) -> None:
    doc = json.loads(files["geojson"].read_text())
    positions = [pos for f in doc["features"] for pos in
                 (f["geometry"]["coordinates"] if f["geometry"]["type"] == "LineString"
                  else [f["geometry"]["coordinates"]])]
    assert positions and all(round(v, 7) == v for pos in positions for v in pos)
    # The test plan's coordinates have 13 decimals, so rounding must have happened.
    assert positions[0] != [_POINTS[0][0], _POINTS[0][1]]


# ----------------------------------------------------------------------------------------------- KML


def test_kml_read_by_fastkml(files: dict[str, Path], plan: MissionPlan) -> None:
    # validate=True checks the file against the OGC KML 2.2 schema (fastkml ships it; needs lxml), so
    # element order and names are checked too, not only what fastkml happens to tolerate.
    root = kml.KML.parse(files["kml"], validate=True)
    (document,) = root.features
    assert document.name == plan.name
    style_ids = {style.id for style in document.styles}
    assert {"surface", "transit", "route"} <= style_ids
    placemarks = list(document.features)
    assert len(placemarks) == 1 + len(plan.waypoints)

    route = placemarks[0]
    assert route.geometry.geom_type == "LineString"
    assert len(route.geometry.coords) == len(plan.waypoints)
    for (x, y, z), wp in zip(route.geometry.coords, plan.waypoints):  # KML is lon, lat, alt
        assert x == pytest.approx(wp.lon, abs=TEXT_TOL_DEG)
        assert y == pytest.approx(wp.lat, abs=TEXT_TOL_DEG)
        assert z == pytest.approx(-wp.depth_m)

    for mark, wp in zip(placemarks[1:], plan.waypoints):
        x, y, z = mark.geometry.coords[0]
        assert mark.geometry.geom_type == "Point"
        assert x == pytest.approx(wp.lon, abs=TEXT_TOL_DEG)
        assert y == pytest.approx(wp.lat, abs=TEXT_TOL_DEG)
        assert z == pytest.approx(-wp.depth_m)
        # Surface points use their own style, so they look different in Google Earth.
        assert mark.style_url.url == f"#{wp.action}"
        data = {d.name: d.value for d in mark.extended_data.elements}
        assert int(data["index"]) == wp.index and data["action"] == wp.action
        assert float(data["depth_m"]) == wp.depth_m
        assert float(data["eta_s"]) == wp.eta_s
        assert float(data["cumulative_risk"]) == wp.cumulative_risk
    assert sum(m.style_url.url == "#surface" for m in placemarks[1:]) == 2


# ----------------------------------------------------------------------------------------------- CSV


def test_csv_read_back(files: dict[str, Path], plan: MissionPlan) -> None:
    with files["csv"].open(newline="", encoding="utf-8") as handle:
        reader = csv.DictReader(handle)
        assert reader.fieldnames == ["index", "lat", "lon", "action", "depth_m", "eta_s", "cumulative_risk"]
        rows = list(reader)
    assert len(rows) == len(plan.waypoints)
    for row, wp in zip(rows, plan.waypoints):
        # repr-formatted floats round-trip exactly.
        assert (int(row["index"]), float(row["lat"]), float(row["lon"])) == (wp.index, wp.lat, wp.lon)
        assert row["action"] == wp.action
        assert float(row["depth_m"]) == wp.depth_m
        assert float(row["eta_s"]) == wp.eta_s
        assert float(row["cumulative_risk"]) == wp.cumulative_risk


# ------------------------------------------------------------------------------------- atomic writing

WRITERS = [write_geojson, write_qgc_plan, write_waypoints, write_gpx, write_kml, write_csv]


def _fail_half_way(monkeypatch: pytest.MonkeyPatch) -> None:
    """Make every file write die after writing half its text, like a full disk or a kill mid-write."""
    real_write_text = Path.write_text

    def half_then_fail(self: Path, data: str, *args, **kwargs):
        real_write_text(self, data[: len(data) // 2], *args, **kwargs)
        raise OSError(28, "No space left on device (simulated)")

    monkeypatch.setattr(Path, "write_text", half_then_fail)


@pytest.mark.parametrize("writer", WRITERS, ids=lambda w: w.__name__)
def test_interrupted_write_keeps_existing_file(writer, tmp_path: Path, plan: MissionPlan,
                                               monkeypatch: pytest.MonkeyPatch) -> None:
    destination = tmp_path / "mission.out"
    destination.write_text("the user's previous mission\n")
    _fail_half_way(monkeypatch)
    with pytest.raises(OSError, match="simulated"):
        writer(plan, destination)
    monkeypatch.undo()
    assert destination.read_text() == "the user's previous mission\n"
    assert [p.name for p in tmp_path.iterdir()] == ["mission.out"]  # no partial temp file left


@pytest.mark.parametrize("writer", WRITERS, ids=lambda w: w.__name__)
def test_interrupted_write_leaves_no_file(writer, tmp_path: Path, plan: MissionPlan,
                                          monkeypatch: pytest.MonkeyPatch) -> None:
    _fail_half_way(monkeypatch)
    with pytest.raises(OSError, match="simulated"):
        writer(plan, tmp_path / "fresh.out")
    monkeypatch.undo()
    assert list(tmp_path.iterdir()) == []


def test_rewrite_replaces_existing_file(tmp_path: Path, plan: MissionPlan) -> None:
    # The other half of atomicity: a successful write does replace what was there.
    destination = tmp_path / "plan.csv"
    destination.write_text("old\n")
    write_csv(plan, destination)
    assert destination.read_text().startswith("index,lat,lon,")


# ------------------------------------------------------------------------------ ArduSub surfacing options


def test_hold_rounds_up_to_whole_seconds_and_final_surfacing_can_be_off() -> None:
    from w2l_mission.export.mavlink_items import mission_items

    base = make_plan()
    # ArduSub keeps p1 as whole seconds: 45.2 s written as 45.2 would hold 45 s, short of the fix time.
    fractional = MissionPlan(**{**base.__dict__, "gps_fix_hold_s": 45.2})
    holds = [it.params[0] for it in mission_items(fractional) if it.command == 16 and it.params[0] > 0]
    assert holds == [46.0, 46.0]
    off = MissionPlan(**{**base.__dict__, "final_surfacing": False})
    commands = [it.command for it in mission_items(off)]
    assert commands[-1] == 16 and commands.count(21) == 2
    # A goal that is itself a fix already ends at the surface: no second LAND after its hold.
    last = base.waypoints[-1]
    surfaced_goal = MissionPlan(**{**base.__dict__, "waypoints": (*base.waypoints[:-1],
                                                                   PlanWaypoint(**{**last.__dict__, "action": "surface"}))})
    commands = [it.command for it in mission_items(surfaced_goal)]
    assert commands[-2:] == [21, 16] and commands.count(21) == 3
