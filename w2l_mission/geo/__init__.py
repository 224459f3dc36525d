"""Maps: reading GIS layers, the planning grid, the waypoint path and the direction field."""
