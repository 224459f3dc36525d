"""The whole geo pipeline: mission file -> grid -> snapped start/goal -> path -> direction field."""

import json
from pathlib import Path

import numpy as np
import pytest
import shapely
from scipy import ndimage
from shapely.geometry import shape

from w2l_mission.errors import W2LError
from w2l_mission.geo.grid import LAND, NO_DIRECTION, STEPS, GridMap
from w2l_mission.geo.path import is_four_connected
from w2l_mission.params import PLANNERS
from w2l_mission.scenario import (
    BUILTIN_MISSIONS,
    builtin_scenario,
    data_root,
    load_scenario,
    resolve_mission,
    scenario_from_grid,
)

REPO = Path(__file__).resolve().parent.parent
RUNWAY = shape(json.loads((REPO / "maps/stt/runway_landfill.geojson").read_text())["features"][0]["geometry"])


@pytest.fixture(scope="module")
def scenarios():
    return {name: builtin_scenario(name) for name in BUILTIN_MISSIONS}


@pytest.mark.parametrize("name", list(BUILTIN_MISSIONS))
def test_path_is_four_connected_and_off_land(scenarios, name):
    s = scenarios[name]
    assert s.path.dtype == np.int64 and s.path.shape[1] == 2
    assert is_four_connected(s.path)
    assert not (s.grid.classes[s.path[:, 0], s.path[:, 1]] == LAND).any()
    assert len(np.unique(s.path, axis=0)) == len(s.path)  # never visits a cell twice
    assert s.direction.dtype == np.int8 and s.direction.shape == s.grid.shape
    assert set(s.planners) == set(PLANNERS)


@pytest.mark.parametrize("name", list(BUILTIN_MISSIONS))
def test_direction_field_leads_every_reachable_cell_to_the_goal(scenarios, name):
    """From every water cell connected to the path, following the field reaches the goal, never touching land."""
    s = scenarios[name]
    classes, field = s.grid.classes, s.direction
    labels, _ = ndimage.label(classes != LAND)
    reachable = labels == labels[s.start]
    assert np.all(field[~reachable] == NO_DIRECTION)
    # Walk all cells at once: each step moves every walker one command; none may hit land or leave the map.
    rows, cols = np.nonzero(reachable)
    done = np.zeros(len(rows), dtype=bool)
    for _ in range(classes.size):
        at_goal = (rows == s.goal[0]) & (cols == s.goal[1])
        done |= at_goal
        if done.all():
            break
        command = field[rows, cols]
        moving = ~done
        assert np.all(command[moving] != NO_DIRECTION)
        rows = np.where(moving, rows + STEPS[command, 0], rows)
        cols = np.where(moving, cols + STEPS[command, 1], cols)
        assert bool(np.all(s.grid.in_bounds(rows, cols)))
        assert not (classes[rows, cols] == LAND).any()
    assert done.all(), "some cells never reach the goal"


def test_stt_path_rounds_the_airport_on_its_south_side(scenarios):
    s = scenarios["stt"]
    grid = s.grid
    assert grid.crs.to_epsg() == 32620 and grid.cell_size == 50.0
    lon, lat = grid.cell_to_lonlat(s.path[:, 0], s.path[:, 1])
    # Off the runway landfill: no path cell touches the polygon.
    x, y = grid.cell_to_xy(s.path[:, 0], s.path[:, 1])
    h = grid.cell_size / 2
    runway_xy = shapely.transform(RUNWAY, lambda a, b: grid.lonlat_to_xy(a, b), interleaved=False)
    assert not shapely.intersects(runway_xy, shapely.box(x - h, y - h, x + h, y + h)).any()
    # Rounds it by the west end and the south side: the path passes west of the runway's west end, and
    # south of the runway at its middle; it never crosses the runway's line north of it to the east.
    west_end_lon, runway_lat = -64.9834, 18.3373
    assert lon.min() < west_end_lon
    middle = (lon > -64.978) & (lon < -64.970)
    assert middle.any() and np.all(lat[middle] < runway_lat)
    assert lat[0] > runway_lat and lat[-1] < runway_lat  # Brewers Bay is north of it, Lindbergh Bay south
    # Start and goal (both inside GSHHG's land) moved to water, each within snap_max_m plus half a cell
    # diagonal (the limit applies to the snapped cell, the distance is reported to its centre).
    limit = s.mission.snap_max_m + grid.cell_size / np.sqrt(2)
    assert 40 < s.start_snap_m <= limit and 40 < s.goal_snap_m <= limit


def test_synthetic_start_and_goal_are_the_marked_cells(scenarios):
    s = scenarios["training"]
    assert s.start == (15, 2) and s.goal == (15, 27)
    assert s.start_snap_m == 0.0 and s.grid.crs is None


def test_user_given_path_line(scenarios, tmp_path):
    stt = scenarios["stt"]
    lon, lat = stt.grid.cell_to_lonlat(stt.path[:, 0], stt.path[:, 1])
    route = tmp_path / "route.geojson"
    route.write_text(json.dumps({"type": "FeatureCollection", "features": [{
        "type": "Feature", "properties": {},
        "geometry": {"type": "LineString", "coordinates": [[float(a), float(b)] for a, b in zip(lon, lat)]}}]}))
    text = (REPO / "missions/stt.toml").read_text().replace("../maps", str(REPO / "maps"))
    text = text.replace("[map]\n", f"[map]\npath = \"{route}\"\n")
    mission = tmp_path / "m.toml"
    mission.write_text(text)
    s = load_scenario(mission)
    assert np.array_equal(s.path, stt.path)
    assert s.start_snap_m == pytest.approx(stt.start_snap_m) and s.goal_snap_m == pytest.approx(stt.goal_snap_m)
    # A route that does not start at the mission's start is refused, naming the mission file and field.
    collection = json.loads(route.read_text())
    collection["features"][0]["geometry"]["coordinates"] = collection["features"][0]["geometry"]["coordinates"][30:]
    route.write_text(json.dumps(collection))
    with pytest.raises(W2LError, match=r"m.toml: start: the path line ends \d+ m from the mission's start"):
        load_scenario(mission)


def test_scenario_from_grid():
    classes = np.zeros((5, 7), dtype=np.int8)
    classes[1:4, 3] = LAND
    s = scenario_from_grid("tiny", GridMap.synthetic(classes), (2, 0), (2, 6))
    assert s.start == (2, 0) and s.goal == (2, 6) and s.mission is None
    assert s.path_length_m == len(s.path) - 1


def test_bundled_data_is_found():
    root = data_root()
    assert (root / "missions" / "stt.toml").is_file() and (root / "maps" / "stt").is_dir()
    assert resolve_mission("stt") == root / "missions" / "stt.toml"
    assert resolve_mission("some/file.toml") == Path("some/file.toml")
    with pytest.raises(W2LError, match="no built-in mission 'stx'"):
        builtin_scenario("stx")
