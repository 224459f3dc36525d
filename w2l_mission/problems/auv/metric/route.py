"""The metric model's route: the stations it flies (the route's turns, with points added on long legs) and
where it ends (the recovery point, a standoff from land)."""

from __future__ import annotations

import math

import numpy as np


def end_with_standoff(vertices: np.ndarray, clearance: np.ndarray, fine: float, standoff: float) -> np.ndarray:
    """The route cut where it last keeps `standoff` metres from land before the goal: the recovery point.

    A goal cell on a beach lies a fraction of a cell from land, so an arrival there would carry a risk set by
    the cell size; a standoff in metres makes the final approach the same at any cell size. Unchanged where
    the goal already keeps the standoff (or no point of the route does).
    """
    hf, wf = clearance.shape

    def clear_at(point) -> float:
        i, j = int(point[0] // fine), int(point[1] // fine)
        return float(clearance[i, j]) if 0 <= i < hf and 0 <= j < wf else 0.0

    if clear_at(vertices[-1]) >= standoff:
        return vertices
    for k in range(len(vertices) - 1, 0, -1):
        a, b = vertices[k - 1], vertices[k]
        steps = max(1, int(np.ceil(np.hypot(*(b - a)) / (0.5 * fine))))
        for t in np.linspace(1.0, 0.0, steps + 1)[1:]:
            point = a + (b - a) * t
            if clear_at(point) >= standoff:
                return np.vstack([vertices[:k], point[None, :]])
    return vertices


def stations_along(points: np.ndarray, spacing: float) -> tuple[np.ndarray, np.ndarray]:
    """The route's vertices with points added so that no leg is longer than `spacing`; (stations (M, 2), is
    a vertex of the route (M,) bool)."""
    out, vertex = [points[0]], [True]
    for a, b in zip(points[:-1], points[1:]):
        pieces = max(1, math.ceil(float(np.hypot(*(b - a))) / spacing - 1e-9))
        for k in range(1, pieces + 1):
            out.append(a + (b - a) * (k / pieces))
            vertex.append(k == pieces)
    return np.array(out, np.float64), np.array(vertex, bool)
