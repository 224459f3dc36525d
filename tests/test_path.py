"""A* path, user-given path lines, snapping and the direction field on small hand-made grids."""

import numpy as np
import pytest
from shapely.geometry import LineString

from w2l_mission.errors import W2LError
from w2l_mission.geo.grid import LAND, NO_DIRECTION, NO_SURFACE, STEPS, GridMap
from w2l_mission.geo.path import (
    astar_path,
    direction_field,
    distance_to_land_m,
    is_four_connected,
    rasterize_path_line,
    snap_to_navigable,
)


def two_obstacles() -> GridMap:
    classes = np.zeros((30, 30), dtype=np.int8)
    classes[5:20, 8:12] = LAND
    classes[12:28, 18:22] = LAND
    lane = classes[14:16, :]
    lane[lane == 0] = NO_SURFACE
    return GridMap.synthetic(classes, name="two-obstacles")


def follow(field, start, goal, classes, limit=10_000):
    """Cells visited following the field from `start`; fails on land or a missing command."""
    cell, visited = tuple(start), [tuple(start)]
    while cell != tuple(goal):
        command = field[cell]
        assert command != NO_DIRECTION, f"no command at {cell}"
        cell = (cell[0] + int(STEPS[command][0]), cell[1] + int(STEPS[command][1]))
        assert classes[cell] != LAND, f"field leads onto land at {cell}"
        visited.append(cell)
        assert len(visited) < limit, "field goes round in circles"
    return visited


def test_astar_path_is_four_connected_off_land_and_ends_at_start_and_goal():
    grid = two_obstacles()
    path = astar_path(grid, (2, 2), (27, 27), clearance_m=2.0)
    assert tuple(path[0]) == (2, 2) and tuple(path[-1]) == (27, 27)
    assert is_four_connected(path)
    assert not np.any(grid.classes[path[:, 0], path[:, 1]] == LAND)
    assert len(np.unique(path, axis=0)) == len(path)


def test_clearance_pushes_the_path_away_from_land():
    grid = two_obstacles()
    tight = astar_path(grid, (2, 2), (27, 27), clearance_m=0.0)
    clear = astar_path(grid, (2, 2), (27, 27), clearance_m=3.0)
    distance = distance_to_land_m(grid)
    assert distance[clear[:, 0], clear[:, 1]].min() >= distance[tight[:, 0], tight[:, 1]].min()
    assert np.mean(distance[clear[:, 0], clear[:, 1]]) > np.mean(distance[tight[:, 0], tight[:, 1]])


def test_direction_field_leads_every_reachable_water_cell_to_the_goal():
    grid = two_obstacles()
    path = astar_path(grid, (2, 2), (27, 27), clearance_m=2.0)
    field = direction_field(grid.classes, path)
    goal = tuple(path[-1])
    assert field[goal] == NO_DIRECTION
    for row, col in zip(*np.nonzero(grid.classes != LAND)):
        follow(field, (row, col), goal, grid.classes)
    assert np.all(field[grid.classes == LAND] == NO_DIRECTION)


def test_direction_field_on_the_path_points_to_the_next_waypoint():
    grid = two_obstacles()
    path = astar_path(grid, (2, 2), (27, 27))
    field = direction_field(grid.classes, path)
    for here, there in zip(path[:-1], path[1:]):
        assert tuple(here + STEPS[field[tuple(here)]]) == tuple(there)


def test_off_path_cells_rejoin_ahead_when_two_waypoints_are_equally_near():
    classes = np.zeros((3, 5), dtype=np.int8)
    path = np.array([[1, c] for c in range(5)])
    field = direction_field(classes, path)
    # (0, 2) is one step from waypoint 2 only; a cell at the corner of two routes prefers the later waypoint.
    assert tuple(np.array([0, 2]) + STEPS[field[0, 2]]) == (1, 2)
    classes = np.zeros((4, 4), dtype=np.int8)
    path = np.array([[0, 0], [0, 1], [0, 2], [1, 2], [2, 2]])  # an L: (1, 1) touches waypoints 1 and 3
    field = direction_field(classes, path)
    assert tuple(np.array([1, 1]) + STEPS[field[1, 1]]) == (1, 2)


def test_water_cut_off_from_the_path_gets_no_direction():
    classes = np.zeros((5, 5), dtype=np.int8)
    classes[:, 2] = LAND
    path = np.array([[0, 0], [1, 0], [2, 0]])
    field = direction_field(classes, path)
    assert np.all(field[:, 3:] == NO_DIRECTION)


def test_unreachable_goal_names_the_cut_off_part():
    classes = np.zeros((6, 6), dtype=np.int8)
    classes[:, 3] = LAND
    with pytest.raises(W2LError, match="goal unreachable.*cut off"):
        astar_path(GridMap.synthetic(classes), (0, 0), (5, 5))


def test_snap_moves_a_point_on_land_to_the_nearest_water_and_reports_the_distance():
    grid = two_obstacles()
    cell, moved = snap_to_navigable(grid, (10, 10), max_distance_m=5.0, what="start")
    assert grid.classes[cell] != LAND
    assert moved == pytest.approx(2.0)
    assert snap_to_navigable(grid, (0, 0), 5.0, "start") == ((0, 0), 0.0)
    with pytest.raises(W2LError, match="start.*snap_max_m"):
        snap_to_navigable(grid, (10, 10), max_distance_m=1.0, what="start")
    with pytest.raises(W2LError, match="outside the map bounds"):
        snap_to_navigable(grid, (40, 0), 5.0, "goal")


def test_user_line_becomes_a_four_connected_checked_path():
    grid = GridMap.synthetic(np.zeros((10, 10), dtype=np.int8))
    # Synthetic cell (row, col) has its centre at x = col + 0.5, y = -(row + 0.5).
    line = LineString([(0.5, -0.5), (8.5, -7.5)])
    path = rasterize_path_line(grid, line)
    assert tuple(path[0]) == (0, 0) and tuple(path[-1]) == (7, 8)
    assert is_four_connected(path)


def test_user_line_over_land_or_crossing_itself_is_refused():
    classes = np.zeros((10, 10), dtype=np.int8)
    classes[4, :] = LAND
    grid = GridMap.synthetic(classes)
    with pytest.raises(W2LError, match="crosses land"):
        rasterize_path_line(grid, LineString([(0.5, -0.5), (0.5, -8.5)]))
    open_grid = GridMap.synthetic(np.zeros((10, 10), dtype=np.int8))
    loop = LineString([(0.5, -0.5), (5.5, -0.5), (5.5, -5.5), (2.5, -5.5), (2.5, -0.2)])
    with pytest.raises(W2LError, match="twice"):
        rasterize_path_line(open_grid, loop)
