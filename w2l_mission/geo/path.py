"""The waypoint path and the direction field the low-level planner steers by (docs/DESIGN.md, "The model").

The path is a 4-connected sequence of navigable cells from start to goal, found by A* with a cost that keeps
it clear of land, or given by the user as a line. The direction field gives, for every navigable cell, the
command the vehicle follows when it believes it is there: along the path towards the goal, or back to it.
"""

from __future__ import annotations

import heapq
import math

import numpy as np
from numba import njit
from scipy import ndimage
from shapely.geometry import LineString

from w2l_mission.errors import input_error
from w2l_mission.geo.grid import DOWN, LAND, LEFT, NO_DIRECTION, RIGHT, STEPS, UP, GridMap

# How much a cell right against land costs on top of the unit step, relative to one clear of it: large
# enough that A* detours several cells to keep its clearance, small enough that a narrow channel is still used.
CLEARANCE_WEIGHT = 10.0
# What a turn of the any-angle route is worth, in cells of straight leg: a vehicle's turn costs time and
# heading error, so a turn that saves less than this is straightened out.
TURN_COST_CELLS = 1.0
_FOUR = ndimage.generate_binary_structure(2, 1)


def _describe_cell(grid: GridMap, cell) -> str:
    row, col = int(cell[0]), int(cell[1])
    if grid.crs is None:
        return f"cell (row {row}, col {col})"
    lon, lat = (float(v) for v in grid.cell_to_lonlat(row, col))
    return (f"cell (row {row}, col {col}) at {abs(lat):.5f} {'N' if lat >= 0 else 'S'}, "
            f"{abs(lon):.5f} {'E' if lon >= 0 else 'W'}")


def distance_to_land_m(grid: GridMap) -> np.ndarray:
    """Euclidean distance from each cell centre to the nearest land cell centre or to just beyond the map's
    edge, in metres: leaving the map fails a run as surely as grounding, so the edge needs clearance too."""
    blocked = np.pad(grid.classes == LAND, 1, constant_values=True)
    return ndimage.distance_transform_edt(~blocked)[1:-1, 1:-1] * grid.cell_size


def clearance_cost(grid: GridMap, clearance_m: float) -> np.ndarray:
    """Cost of entering each cell: 1, plus a penalty rising linearly as the cell comes closer than
    `clearance_m` to land; inf on land."""
    cost = np.ones(grid.shape)
    if clearance_m > 0:
        shortfall = np.clip((clearance_m - distance_to_land_m(grid)) / clearance_m, 0.0, 1.0)
        cost += CLEARANCE_WEIGHT * shortfall
    cost[grid.classes == LAND] = np.inf
    return cost


def snap_to_navigable(grid: GridMap, cell, max_distance_m: float, what: str) -> tuple[tuple[int, int], float]:
    """The navigable cell nearest to `cell` and the distance moved in metres.

    Real coastlines are coarse (GSHHG puts both St. Thomas end points inside land), so start and goal are
    moved to the nearest water; a point further than `max_distance_m` from water is an error, not a guess.
    """
    row, col = int(cell[0]), int(cell[1])
    if not bool(grid.in_bounds(row, col)):
        raise input_error(None, what, f"{_describe_cell(grid, (row, col))} lies outside the map bounds; widen the bounds")
    land = grid.classes == LAND
    if land.all():
        raise input_error(None, what, "the map has no navigable water at all; check the land layer and the bounds")
    if not land[row, col]:
        return (row, col), 0.0
    distance, (rows, cols) = ndimage.distance_transform_edt(land, return_indices=True)
    moved_m = float(distance[row, col]) * grid.cell_size
    if moved_m > max_distance_m:
        raise input_error(
            None, what, f"{_describe_cell(grid, (row, col))} is on land {moved_m:.0f} m from the nearest water, "
            f"more than snap_max_m = {max_distance_m:.0f} m; move the point into water or raise snap_max_m"
        )
    return (int(rows[row, col]), int(cols[row, col])), moved_m


def _check_connected(grid: GridMap, start, goal) -> None:
    labels, _ = ndimage.label(grid.navigable(), structure=_FOUR)
    start_label, goal_label = labels[tuple(start)], labels[tuple(goal)]
    if start_label != goal_label:
        start_cells = int(np.count_nonzero(labels == start_label))
        goal_cells = int(np.count_nonzero(labels == goal_label))
        raise input_error(
            None, None, f"goal unreachable: the goal {_describe_cell(grid, goal)} lies in a body of water of "
            f"{goal_cells} cells cut off by land from the start's body of water ({start_cells} cells); "
            "widen the bounds, use smaller cells, or check the land layer"
        )


def _checked_ends(grid: GridMap, start, goal) -> tuple[tuple[int, int], tuple[int, int]]:
    """`start` and `goal` as cells, checked: navigable, apart, and in one body of water."""
    start, goal = (int(start[0]), int(start[1])), (int(goal[0]), int(goal[1]))
    for what, cell in (("start", start), ("goal", goal)):
        if not bool(grid.in_bounds(*cell)) or grid.classes[cell] == LAND:
            raise input_error(None, what, f"{_describe_cell(grid, cell)} is not navigable water")
    if start == goal:
        # caught here: a one-cell path would fail deep inside, in an internal "(N, 2) array" message
        raise input_error(None, "goal", f"is in the same cell as the start ({_describe_cell(grid, goal)}); a mission "
                                        "needs start and goal at least one cell apart")
    _check_connected(grid, start, goal)
    return start, goal


def astar_path(grid: GridMap, start, goal, clearance_m: float = 0.0) -> np.ndarray:
    """Least-cost 4-connected path of navigable cells from `start` to `goal` as an (N, 2) array of (row, col).

    Lanes (NO_SURFACE) may be crossed underwater, so only land blocks the search.
    """
    start, goal = _checked_ends(grid, start, goal)
    cost = clearance_cost(grid, clearance_m)
    height, width = grid.shape
    best = np.full(grid.shape, np.inf)
    parent = np.full(grid.shape + (2,), -1, dtype=np.int64)
    best[start] = 0.0
    # Manhattan distance is admissible: every step costs at least 1. The counter breaks ties first-in-first-out,
    # which makes the path a deterministic function of the grid.
    frontier = [(abs(start[0] - goal[0]) + abs(start[1] - goal[1]), 0, start)]
    counter = 0
    done = np.zeros(grid.shape, dtype=bool)
    while frontier:
        _, _, cell = heapq.heappop(frontier)
        if done[cell]:
            continue
        done[cell] = True
        if cell == goal:
            break
        for d_row, d_col in STEPS:
            nxt = (cell[0] + int(d_row), cell[1] + int(d_col))
            if not (0 <= nxt[0] < height and 0 <= nxt[1] < width) or done[nxt]:
                continue
            candidate = best[cell] + cost[nxt]
            if candidate < best[nxt]:
                best[nxt] = candidate
                parent[nxt] = cell
                counter += 1
                heuristic = abs(nxt[0] - goal[0]) + abs(nxt[1] - goal[1])
                heapq.heappush(frontier, (candidate + heuristic, counter, nxt))
    cells = [goal]
    while cells[-1] != start:
        cells.append((int(parent[cells[-1]][0]), int(parent[cells[-1]][1])))
    return np.array(cells[::-1], dtype=np.int64)


# --- the any-angle route (the metric model's) -------------------------------------------------------------
# A 4-connected path flies every stair of a diagonal; a vehicle flies straight legs. Theta* (Nash et al., "Theta*:
# any-angle path planning on grids", JAIR 2010) searches the same grid and the same clearance cost, but a node's
# parent may be any cell in line of sight, so the route's vertices are the turns the water requires. A leg's cost is
# the clearance cost integrated along it, cell by cell, so keeping clear of land weighs the same as in A*.
# Hand-written (one compiled function): the visibility-graph libraries (extremitypathfinder, pyvisgraph) give
# the shortest polygonal path round buffered land, which has no clearance cost, so the route would graze the
# buffer wherever it turns, and a channel narrower than the buffer closes entirely.


@njit(cache=True)
def _leg_cost(cost, r0, c0, r1, c1):
    """The cost of the straight leg between the centres of cells (r0, c0) and (r1, c1): the sum over the cells
    it crosses of the cell's cost times the length inside it (in cells); inf if it touches land, a cell corner
    it passes exactly through included (both cells beside the corner must be water)."""
    dr, dc = r1 - r0, c1 - c0
    adr, adc = abs(dr), abs(dc)
    step_r = 1 if dr > 0 else -1
    step_c = 1 if dc > 0 else -1
    length = math.sqrt(float(dr * dr + dc * dc))
    r, c = r0, c0
    kr, kc = 0, 0          # cell boundaries crossed so far along each axis
    t_prev, total = 0.0, 0.0
    while True:
        here = cost[r, c]
        if not here < np.inf:
            return np.inf
        # the next boundary along each axis at t = (2k + 1) / (2 |d|); compared exactly, in integers
        if kr < adr and kc < adc:
            lhs, rhs = (2 * kr + 1) * adc, (2 * kc + 1) * adr
        elif kr < adr:
            lhs, rhs = 0, 1
        elif kc < adc:
            lhs, rhs = 1, 0
        else:
            return total + here * (1.0 - t_prev) * length
        if lhs <= rhs:
            t = (2 * kr + 1) / (2.0 * adr)
        else:
            t = (2 * kc + 1) / (2.0 * adc)
        total += here * (t - t_prev) * length
        t_prev = t
        if lhs == rhs:
            if not (cost[r + step_r, c] < np.inf and cost[r, c + step_c] < np.inf):
                return np.inf
            r += step_r
            c += step_c
            kr += 1
            kc += 1
        elif lhs < rhs:
            r += step_r
            kr += 1
        else:
            c += step_c
            kc += 1


@njit(cache=True)
def _theta_star(cost, start_r, start_c, goal_r, goal_c):
    """Theta* over the 8-connected grid of `cost` (inf: land); the route's vertices from start to goal as an
    (K, 2) array, empty when the goal cannot be reached."""
    height, width = cost.shape
    g = np.full(height * width, np.inf)
    parent = np.full(height * width, -1, np.int64)
    closed = np.zeros(height * width, np.bool_)
    start, goal = start_r * width + start_c, goal_r * width + goal_c
    g[start] = 0.0
    parent[start] = start
    # the straight-line distance is admissible (no cell costs less than 1 per cell); the counter breaks ties
    # first-in-first-out, so the route is a deterministic function of the grid
    frontier = [(math.hypot(goal_r - start_r, goal_c - start_c), 0, start)]
    counter = 0
    while frontier:
        _f, _n, node = heapq.heappop(frontier)
        if closed[node]:
            continue
        closed[node] = True
        if node == goal:
            break
        r, c = node // width, node % width
        up = parent[node]
        ur, uc = up // width, up % width
        for d_r in range(-1, 2):
            for d_c in range(-1, 2):
                nr, nc = r + d_r, c + d_c
                if (d_r == 0 and d_c == 0) or nr < 0 or nr >= height or nc < 0 or nc >= width:
                    continue
                nxt = nr * width + nc
                if closed[nxt] or not cost[nr, nc] < np.inf:
                    continue
                via, best = node, g[node] + _leg_cost(cost, r, c, nr, nc)
                if up != node:
                    direct = g[up] + _leg_cost(cost, ur, uc, nr, nc)
                    if direct <= best:
                        via, best = up, direct
                if best < g[nxt]:
                    g[nxt] = best
                    parent[nxt] = via
                    counter += 1
                    heapq.heappush(frontier, (best + math.hypot(goal_r - nr, goal_c - nc), counter, nxt))
    if not closed[goal]:
        return np.empty((0, 2), np.int64)
    count, node = 1, goal
    while node != start:
        node = parent[node]
        count += 1
    out = np.empty((count, 2), np.int64)
    node = goal
    for k in range(count - 1, -1, -1):
        out[k, 0], out[k, 1] = node // width, node % width
        node = parent[node]
    return out


def _pull_string(cost: np.ndarray, vertices: np.ndarray) -> np.ndarray:
    """Drops every run of vertices whose legs cost no less than the one straight leg that replaces them, less
    `TURN_COST_CELLS` per turn saved: Theta* checks line of sight to the parent only, so a turn it keeps may
    still be cut, and the clearance cost's gradient leaves turns that gain less than a cell."""
    kept = [0]
    legs = [float(_leg_cost(cost, *vertices[k], *vertices[k + 1])) for k in range(len(vertices) - 1)]
    i = 0
    while i < len(vertices) - 1:
        j, via = i + 1, legs[i]
        for candidate in range(i + 2, len(vertices)):
            via += legs[candidate - 1]
            saved = candidate - i - 1
            if _leg_cost(cost, *vertices[i], *vertices[candidate]) <= via + TURN_COST_CELLS * saved + 1e-9:
                j = candidate
        # the cost from i to the kept j is now its straight leg; the rest of the route carries on from j
        kept.append(j)
        i = j
    return vertices[kept]


def any_angle_route(grid: GridMap, start, goal, clearance_m: float = 0.0) -> np.ndarray:
    """The route from `start` to `goal` (cells) as its vertices: (K, 2) int64 (row, col) of cells whose
    centres the straight legs join, start and goal included. Same checks and clearance cost as `astar_path`."""
    start, goal = _checked_ends(grid, start, goal)
    cost = clearance_cost(grid, clearance_m)
    vertices = _theta_star(cost, start[0], start[1], goal[0], goal[1])
    if len(vertices) == 0:   # _check_connected passed: the water joins only through diagonal corners
        raise input_error(None, None, f"goal unreachable: the water between the start {_describe_cell(grid, start)} and the goal "
                       f"{_describe_cell(grid, goal)} joins only where two land cells meet at a corner; use "
                       "smaller cells or check the land layer")
    return _pull_string(cost, vertices)


def _leg_cells(a, b) -> list[tuple[int, int]]:
    """The cells the straight leg between the centres of cells `a` and `b` crosses, in order, `a` and `b`
    included; where it passes exactly through a corner, the cell beside it along the row comes first."""
    (r0, c0), (r1, c1) = (int(v) for v in a), (int(v) for v in b)
    adr, adc = abs(r1 - r0), abs(c1 - c0)
    step_r, step_c = (1 if r1 > r0 else -1), (1 if c1 > c0 else -1)
    cells = [(r0, c0)]
    r, c, kr, kc = r0, c0, 0, 0
    while kr < adr or kc < adc:
        lhs = (2 * kr + 1) * adc if kr < adr else None
        rhs = (2 * kc + 1) * adr if kc < adc else None
        if rhs is None or (lhs is not None and lhs < rhs):
            r, kr = r + step_r, kr + 1
        elif lhs is None or rhs < lhs:
            c, kc = c + step_c, kc + 1
        else:
            cells.append((r + step_r, c))
            r, c, kr, kc = r + step_r, c + step_c, kr + 1, kc + 1
        cells.append((r, c))
    return cells


def route_path(vertices: np.ndarray) -> np.ndarray:
    """The 4-connected path of cells under a route's straight legs (the paper-grid model, the direction field
    and the pictures need one cell after another); where the route doubles back through a cell, the loop is cut."""
    cells: list[tuple[int, int]] = [tuple(int(v) for v in vertices[0])]
    where = {cells[0]: 0}
    for a, b in zip(vertices[:-1], vertices[1:]):
        for cell in _leg_cells(a, b)[1:]:
            if cell in where:   # a sharp turn passes a cell twice: the vehicle need not
                for dropped in cells[where[cell] + 1:]:
                    del where[dropped]
                del cells[where[cell] + 1:]
                continue
            where[cell] = len(cells)
            cells.append(cell)
    return np.array(cells, dtype=np.int64)


def route_length_m(vertices: np.ndarray, cell_size: float) -> float:
    """The length of a route's straight legs, in metres."""
    return float(np.hypot(*np.diff(np.asarray(vertices, float), axis=0).T).sum()) * cell_size


def is_four_connected(path: np.ndarray) -> bool:
    steps = np.abs(np.diff(np.asarray(path), axis=0)).sum(axis=1)
    return bool(np.all(steps == 1))


def path_length_m(path: np.ndarray, cell_size: float) -> float:
    return float(len(path) - 1) * cell_size


def segment_samples(grid: GridMap, a, b) -> np.ndarray:
    """Points along the segment from `a` to `b` (projected x, y), both ends included, at most a quarter cell
    apart: dense enough that no cell the segment crosses is missed."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    count = max(1, int(np.ceil(np.hypot(*(b - a)) / (grid.cell_size / 4))))
    return a + (b - a) * np.linspace(0.0, 1.0, count + 1)[:, None]


def rasterize_path_line(grid: GridMap, line, source: str = "path") -> np.ndarray:
    """Cells of a user-given LineString (in the grid's CRS) as a checked 4-connected path.

    The line is sampled at a quarter cell, so no cell it crosses is skipped; where it crosses a cell corner
    diagonally, the navigable one of the two side cells is inserted (the one nearer the line if both are).
    """
    coords = np.asarray(line.coords, dtype=float)[:, :2]
    if len(coords) < 2:
        raise input_error(source, None, "the path line needs at least two vertices")
    samples = np.concatenate([coords[:1]] + [segment_samples(grid, a, b)[1:] for a, b in zip(coords[:-1], coords[1:])])
    rows, cols = grid.xy_to_cell(samples[:, 0], samples[:, 1])
    cells: list[tuple[int, int]] = []
    for row, col in zip(rows.tolist(), cols.tolist()):
        if not bool(grid.in_bounds(row, col)):
            raise input_error(source, None, f"the path line leaves the map bounds near row {row}, col {col}; widen the bounds")
        if cells and (row, col) == cells[-1]:
            continue
        if cells and abs(row - cells[-1][0]) + abs(col - cells[-1][1]) == 2:
            prev = cells[-1]
            side_a, side_b = (prev[0], col), (row, prev[1])
            options = [c for c in (side_a, side_b) if grid.classes[c] != LAND] or [side_a]
            cells.append(min(options, key=lambda c: _distance_to_line(grid, line, c)))
        cells.append((row, col))
    path = np.array(cells, dtype=np.int64)
    on_land = grid.classes[path[:, 0], path[:, 1]] == LAND
    if on_land.any():
        first = path[np.argmax(on_land)]
        raise input_error(source, None, f"the path line crosses land at {_describe_cell(grid, first)}; route it through water")
    if len(path) < 2:
        raise input_error(source, None, f"the path line lies within one cell ({_describe_cell(grid, path[0])}); give a line "
                       "from start to goal at least one cell long")
    _, first_index, counts = np.unique(path, axis=0, return_index=True, return_counts=True)
    if (counts > 1).any():
        repeated = path[np.sort(first_index[counts > 1])[0]]
        raise input_error(source, None, f"the path line passes {_describe_cell(grid, repeated)} twice; give a line that does not cross itself")
    return path


def _distance_to_line(grid: GridMap, line, cell) -> float:
    from shapely.geometry import Point

    x, y = grid.cell_to_xy(*cell)
    return line.distance(Point(float(x), float(y)))


def direction_field(classes: np.ndarray, path: np.ndarray) -> np.ndarray:
    """For every navigable cell, the command (UP/DOWN/LEFT/RIGHT) the vehicle takes when it believes it is there.

    On the path: towards the next waypoint (none at the goal). Off it: one step along a shortest 4-connected
    route back to the path, breaking ties towards the waypoint furthest along, so that a vehicle pushed off
    the path re-joins ahead rather than behind. Land and water that cannot reach the path get NO_DIRECTION.
    """
    classes = np.asarray(classes)
    path = np.asarray(path, dtype=np.int64).reshape(-1, 2)
    field = np.full(classes.shape, NO_DIRECTION, dtype=np.int8)
    step_to_command = {(-1, 0): UP, (1, 0): DOWN, (0, -1): LEFT, (0, 1): RIGHT}
    for index in range(len(path) - 1):
        d_row, d_col = path[index + 1] - path[index]
        field[path[index, 0], path[index, 1]] = step_to_command[(int(d_row), int(d_col))]
    _spread_directions(np.ascontiguousarray(classes == LAND), path, field)
    return field


@njit(cache=True, nogil=True)
def _spread_directions(land, path, field):
    """`direction_field` off the path: breadth-first from the path, one ring at a time (a grid of a whole chart
    has some 10^5 cells, which this visits once each). A cell's progress is the best progress among its
    neighbours in the previous ring, which needs that whole ring settled first."""
    height, width = land.shape
    distance = np.full(land.shape, -1, np.int64)
    progress = np.full(land.shape, -1, np.int64)  # index of the waypoint a cell's route re-joins
    ring = np.empty(max(path.shape[0], height * width), np.int64)   # cells as row * width + col
    next_ring = np.empty(height * width, np.int64)
    for index in range(path.shape[0]):
        row, col = path[index, 0], path[index, 1]
        distance[row, col] = 0
        progress[row, col] = index
        ring[index] = row * width + col
    size, depth = path.shape[0], 0
    while size > 0:
        depth += 1
        grown = 0
        for k in range(size):
            row, col = ring[k] // width, ring[k] % width
            for step in range(4):
                r, c = row + STEPS[step, 0], col + STEPS[step, 1]
                if 0 <= r < height and 0 <= c < width and not land[r, c] and distance[r, c] == -1:
                    distance[r, c] = depth
                    next_ring[grown] = r * width + c
                    grown += 1
        for k in range(grown):
            r, c = next_ring[k] // width, next_ring[k] % width
            best_progress, best_command = -1, NO_DIRECTION
            for command in range(4):
                nr, nc = r + STEPS[command, 0], c + STEPS[command, 1]
                if 0 <= nr < height and 0 <= nc < width and distance[nr, nc] == depth - 1:
                    if progress[nr, nc] > best_progress:
                        best_progress, best_command = progress[nr, nc], command
            progress[r, c] = best_progress
            field[r, c] = best_command
        ring, next_ring, size = next_ring, ring, grown


# --- the route a vehicle flies ---------------------------------------------------------------------------
# The planning path has a waypoint per cell (a 5 km route at 50 m cells is a hundred of them, most of them in
# straight lines or on the stairs of a 4-connected diagonal). A vehicle wants the turns: the path is simplified
# (Douglas-Peucker, within half a cell, so the vehicle stays in the cells the planner checked) between fixed
# anchors (start, every surfacing point, goal), and every straight leg is checked against the grid: a leg that
# would cut a land cell is split at its middle waypoint until none does.
def _leg_touches_land(grid: GridMap, a, b) -> bool:
    """Whether the straight leg between the centres of cells `a` and `b` passes over a land cell."""
    points = segment_samples(grid, grid.cell_to_xy(*a), grid.cell_to_xy(*b))
    rows, cols = grid.xy_to_cell(points[:, 0], points[:, 1])
    return bool(np.any(grid.classes[rows, cols] == LAND))


def _simplify_piece(grid: GridMap, path: np.ndarray, lo: int, hi: int) -> list[int]:
    """Kept waypoint indices in [lo, hi] (both ends kept)."""
    if hi - lo < 2:
        return list(range(lo, hi + 1))
    x, y = grid.cell_to_xy(path[lo:hi + 1, 0], path[lo:hi + 1, 1])
    simplified = LineString(np.column_stack([x, y])).simplify(grid.cell_size / 2, preserve_topology=False)
    # Douglas-Peucker keeps a subset of the vertices; map them back to waypoint indices in order.
    lookup = {(float(px), float(py)): lo + i for i, (px, py) in enumerate(zip(x, y))}
    kept = sorted({lookup[(float(px), float(py))] for px, py in simplified.coords} | {lo, hi})
    out = [kept[0]]
    for a, b in zip(kept[:-1], kept[1:]):
        out.extend(_split_until_clear(grid, path, a, b)[1:])
    return out


def _split_until_clear(grid: GridMap, path: np.ndarray, a: int, b: int) -> list[int]:
    if b - a < 2 or not _leg_touches_land(grid, path[a], path[b]):
        return [a, b]
    mid = (a + b) // 2
    return _split_until_clear(grid, path, a, mid) + _split_until_clear(grid, path, mid, b)[1:]


def route_indices(grid: GridMap, path: np.ndarray, schedule: list[int]) -> list[int]:
    """The path indices that become mission waypoints: start, goal, every surfacing point, and the turns."""
    anchors = sorted({0, len(path) - 1, *schedule})
    out = [0]
    for lo, hi in zip(anchors[:-1], anchors[1:]):
        out.extend(_simplify_piece(grid, path, lo, hi)[1:])
    return out
