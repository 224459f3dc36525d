"""Fixtures shared by several test files."""

import numpy as np
import pytest

from w2l_mission.geo.grid import LAND, NO_SURFACE, GridMap
from w2l_mission.geo.path import astar_path, direction_field


@pytest.fixture(scope="session")
def lanes_grid():
    """16 x 26: two obstacles and two 4-cell-wide shipping lanes across the path (like ENV-TRAINING), as
    (classes, path, direction)."""
    classes = np.zeros((16, 26), np.int8)
    classes[0:9, 6:9] = LAND
    classes[7:16, 16:19] = LAND
    for cols in (slice(10, 14), slice(20, 24)):
        band = classes[:, cols]
        band[band == 0] = NO_SURFACE
    grid = GridMap.synthetic(classes, name="mini-training")
    path = astar_path(grid, (13, 1), (2, 25), clearance_m=1)
    return classes, path, direction_field(classes, path)
