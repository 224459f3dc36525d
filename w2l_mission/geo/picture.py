"""Pictures of the planning grid (docs/DESIGN.md, "Review"): land, no-surface zones, traffic density, path, start and
goal.

`draw_map(ax, grid, ...)` draws on a caller's axes in the grid's own coordinates (projected metres, or the
synthetic grid's cell units), so later figures (the plan with numbered surfacing points, the study's
per-cell localization counts) draw on top of it with `cells_xy(grid, cells)`.
"""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only; never needs a display

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.colors import ListedColormap  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402
from matplotlib.patches import Patch  # noqa: E402
from matplotlib.ticker import FixedLocator, FuncFormatter  # noqa: E402
from mpl_toolkits.axes_grid1.anchored_artists import AnchoredSizeBar  # noqa: E402

from w2l_mission.geo.grid import CLASS_NAMES, HAZARD_NAMES, LAND, NO_SURFACE, WATER, GridMap  # noqa: E402
from w2l_mission.constants import CLASS_COLOURS  # noqa: E402
from w2l_mission.outputs import atomic_path  # noqa: E402

PATH_COLOUR = "#1b2f5e"
START_COLOUR = "#f2c12e"
GOAL_COLOUR = "#2ca02c"
# Chart hazards (blocking like land, told apart): shallow water a darker sea blue, as charts shade it;
# rocks, wrecks and obstructions a strong magenta, as charts print dangers; unknown depth grey.
HAZARD_COLOURS = {1: "#3f7fb0", 2: "#b0207a", 3: "#8c8c8c"}


def cells_xy(grid: GridMap, cells) -> tuple[np.ndarray, np.ndarray]:
    """Plot coordinates (x, y) of cell centres given as an (N, 2) array of (row, col)."""
    cells = np.asarray(cells, dtype=float).reshape(-1, 2)
    return grid.cell_to_xy(cells[:, 0], cells[:, 1])


def grid_extent(grid: GridMap) -> tuple[float, float, float, float]:
    """(left, right, bottom, top) for imshow."""
    t = grid.transform
    return t.c, t.c + grid.width * t.a, t.f + grid.height * t.e, t.f


def _nice_step(span: float, target: int) -> float:
    raw = span / max(target, 1)
    magnitude = 10 ** math.floor(math.log10(raw))
    for factor in (1, 2, 5, 10):
        if factor * magnitude >= raw:
            return factor * magnitude
    return 10 * magnitude


def _hemisphere(value: float, positive: str, negative: str, decimals: int) -> str:
    return f"{abs(value):.{decimals}f}°{positive if value >= 0 else negative}"


def _lonlat_ticks(ax, grid: GridMap) -> None:
    """Label the metric axes in degrees: lon ticks placed along the bottom edge, lat ticks along the left."""
    left, right, bottom, top = grid_extent(grid)
    lon0, lat0 = grid.xy_to_lonlat(left, bottom)
    lon1, lat1 = grid.xy_to_lonlat(right, top)
    for axis, (lo, hi) in (("x", (lon0, lon1)), ("y", (lat0, lat1))):
        if not (math.isfinite(lo) and math.isfinite(hi) and hi > lo):
            # Near a pole, or in a polar CRS, the corners' longitudes need not increase left to right: no
            # degree ticks on that axis rather than a math domain error after grid.tif is written.
            (ax.xaxis if axis == "x" else ax.yaxis).set_major_locator(FixedLocator([]))
            continue
        step = _nice_step(hi - lo, 6)
        decimals = max(0, -math.floor(math.log10(step)))
        values = np.arange(math.ceil(lo / step) * step, hi, step)
        if axis == "x":
            positions = grid.lonlat_to_xy(values, np.full_like(values, lat0))[0]
            ax.xaxis.set_major_locator(FixedLocator(positions))
            ax.set_xticklabels([_hemisphere(v, "E", "W", decimals) for v in values])
        else:
            positions = grid.lonlat_to_xy(np.full_like(values, lon0), values)[1]
            ax.yaxis.set_major_locator(FixedLocator(positions))
            ax.set_yticklabels([_hemisphere(v, "N", "S", decimals) for v in values])


def _cell_ticks(ax, grid: GridMap) -> None:
    """Synthetic grids: label axes with column and row numbers."""
    cs = grid.cell_size
    step = max(1, int(_nice_step(max(grid.width, grid.height), 6)))
    ax.xaxis.set_major_locator(FixedLocator((np.arange(0, grid.width, step) + 0.5) * cs))
    ax.yaxis.set_major_locator(FixedLocator(-(np.arange(0, grid.height, step) + 0.5) * cs))
    ax.xaxis.set_major_formatter(FuncFormatter(lambda x, _: f"{int(x / cs)}"))
    ax.yaxis.set_major_formatter(FuncFormatter(lambda y, _: f"{int(-y / cs)}"))
    ax.set_xlabel("column")
    ax.set_ylabel("row")


def _scale_bar(ax, grid: GridMap) -> None:
    width_m = grid.width * grid.cell_size
    length = _nice_step(width_m / 5, 1)
    label = f"{length / 1000:g} km" if length >= 1000 else f"{length:g} m"
    if grid.crs is None:
        label = f"{length / grid.cell_size:g} cells ({label})"
    bar = AnchoredSizeBar(ax.transData, length, label, "lower left", pad=0.4, borderpad=0.6, sep=3,
                          frameon=True, size_vertical=grid.cell_size * max(grid.height, 30) / 150,
                          fontproperties={"size": 8})
    bar.patch.set_alpha(0.8)
    ax.add_artist(bar)


def draw_traffic(ax, grid: GridMap, traffic) -> None:
    """The traffic layer's density over the water (not over land or a no-surface zone, whose classes say more),
    shaded with a colour bar in vessels per km2 that also reads as the surfacing risk (docs/DESIGN.md,
    "Traffic: a graded surfacing risk")."""
    density = np.where((grid.classes == WATER) & (traffic.density > 0), traffic.density, np.nan)
    if not np.isfinite(density).any():
        return
    top = float(np.nanmax(density))
    # PuRd without its white end, which would not stand out from the water's blue
    cmap = ListedColormap(plt.get_cmap("PuRd")(np.linspace(0.25, 1.0, 256)))
    image = ax.imshow(density, cmap=cmap, vmin=0.0, vmax=top, alpha=0.85, extent=grid_extent(grid),
                      origin="upper", interpolation="nearest", zorder=1)
    bar = ax.figure.colorbar(image, ax=ax, shrink=0.6, pad=0.02)
    risk = float(np.nanmax(np.where(np.isfinite(density), traffic.risk, np.nan)))
    bar.set_label(f"traffic, vessels per km² (surfacing risk up to {100 * risk:.2f} %)", fontsize=8)
    bar.ax.tick_params(labelsize=7)


def draw_map(ax, grid: GridMap, path=None, *, start_given=None, goal_given=None, title: str | None = None,
             legend: bool = True, scale_bar: bool = True, ticks: bool = True, traffic=None):
    """Draw the grid's classes, the traffic density (a `geo.traffic.TrafficLayer`, if given), the path and
    its start and goal on `ax`; returns `ax`.

    `path` is an (N, 2) array of (row, col): a path's cells, or a route's vertices; start and goal are its
    ends. `start_given` and `goal_given` are the mission's points before snapping to water, as (x, y) in the
    grid's CRS: drawn as crosses joined to the snapped cell, so the snap is visible.
    """
    colours = [np.array(CLASS_COLOURS[v]) / 255 for v in (WATER, LAND, NO_SURFACE)]
    ax.imshow(grid.classes, cmap=ListedColormap(colours), vmin=-0.5, vmax=2.5, extent=grid_extent(grid),
              origin="upper", interpolation="nearest", zorder=0)
    ax.set_aspect("equal")
    if traffic is not None:
        draw_traffic(ax, grid, traffic)
    handles = [Patch(facecolor=colours[v], edgecolor="0.4", label=CLASS_NAMES[v]) for v in (WATER, LAND, NO_SURFACE)
               if v != NO_SURFACE or (grid.classes == NO_SURFACE).any()]
    if grid.hazards is not None:
        handles.extend(_draw_hazards(ax, grid))
    if path is not None and len(path):
        path = np.asarray(path)
        x, y = cells_xy(grid, path)
        ax.plot(x, y, "-", color=PATH_COLOUR, lw=1.6, zorder=3, solid_joinstyle="round")
        steps = np.abs(np.diff(path, axis=0)).sum(axis=1)
        # a path of cells, or a route's vertices joined by straight legs
        label = f"path ({len(path)} cells)" if np.all(steps == 1) else f"route ({len(path) - 1} straight legs)"
        handles.append(Line2D([], [], color=PATH_COLOUR, lw=1.6, label=label))
        start, goal = path[0], path[-1]
    else:
        start = goal = None
    for cell, given, colour, marker, label in ((start, start_given, START_COLOUR, "o", "start"),
                                               (goal, goal_given, GOAL_COLOUR, "*", "goal")):
        if cell is None:
            continue
        x, y = cells_xy(grid, [cell])
        if given is not None:
            ax.plot([given[0], x[0]], [given[1], y[0]], ":", color="k", lw=1, zorder=4)
            ax.plot(*given, "x", color="k", ms=6, zorder=4)
        ax.plot(x, y, marker, color=colour, mec="k", mew=0.8, ms=11 if marker == "*" else 8, zorder=5)
        handles.append(Line2D([], [], marker=marker, color=colour, mec="k", ls="", ms=9, label=label))
    if start_given is not None or goal_given is not None:
        handles.append(Line2D([], [], marker="x", color="k", ls=":", ms=6, label="given point (snapped)"))
    if ticks:
        if grid.crs is not None:
            _lonlat_ticks(ax, grid)
        else:
            _cell_ticks(ax, grid)
    ax.tick_params(labelsize=8)
    if scale_bar:
        _scale_bar(ax, grid)
    if legend:
        ax.legend(handles=handles, loc="upper right", fontsize=8, framealpha=0.85)
    if title:
        ax.set_title(title, fontsize=10)
    return ax


def _draw_hazards(ax, grid: GridMap) -> list:
    """The chart's grounding hazards over the classes, each kind in its colour; their legend entries."""
    kinds = sorted(int(k) for k in np.unique(grid.hazards) if k in HAZARD_COLOURS)
    if not kinds:
        return []
    codes = sorted(HAZARD_COLOURS)
    masked = np.ma.masked_equal(grid.hazards, 0)
    ax.imshow(masked, cmap=ListedColormap([HAZARD_COLOURS[k] for k in codes]), vmin=codes[0] - 0.5,
              vmax=codes[-1] + 0.5, extent=grid_extent(grid), origin="upper", interpolation="nearest", zorder=1)
    return [Patch(facecolor=HAZARD_COLOURS[k], edgecolor="0.4", label=f"{HAZARD_NAMES[k]} (blocks)") for k in kinds]


def map_figure(grid: GridMap, width_in: float = 9.0):
    """A figure and axes sized to the grid's aspect ratio."""
    aspect = grid.height / grid.width
    fig, ax = plt.subplots(figsize=(width_in, max(3.0, min(width_in * aspect + 0.8, 14.0))))
    return fig, ax


def save_figure(fig, destination: str | Path, dpi: int = 150) -> Path:
    """Lay out and write `fig` atomically (format from the file's suffix), then close it."""
    destination = Path(destination)
    try:
        fig.tight_layout()
        with atomic_path(destination) as tmp:
            fig.savefig(tmp, dpi=dpi, format=destination.suffix.lstrip(".") or "png")
    finally:
        plt.close(fig)
    return destination


def save_map_png(grid: GridMap, destination: str | Path, path=None, dpi: int = 150, **kwargs) -> Path:
    """Draw the grid (see `draw_map`) into a PNG, written atomically."""
    fig, ax = map_figure(grid)
    try:
        draw_map(ax, grid, path, **kwargs)
    except BaseException:
        plt.close(fig)
        raise
    return save_figure(fig, destination, dpi)
