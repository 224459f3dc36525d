"""The study's figures (docs/DESIGN.md, "Review"), each as PNG and PDF, from the per-cell metrics.

- failure_rates: physical failure rate per environment and planner, stacked by cause;
- collision: cumulative collision percentage, mean ± std over runs, with the 10 % threshold line;
- localizations: localizations per run, mean ± std;
- heatmap_<env>: where each planner surfaced (total surfacings per cell over the runs), over the map.

Bars are grouped by environment, one bar per planner configuration in the same colour everywhere.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.colors import LogNorm  # noqa: E402
from matplotlib.patches import Patch  # noqa: E402
from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter  # noqa: E402

from w2l_mission.geo.picture import draw_map, grid_extent  # noqa: E402
from w2l_mission.outputs import atomic_path  # noqa: E402
from w2l_mission.constants import THRESHOLD_PCT  # noqa: E402
from w2l_mission.sim.metrics import CAUSES, CellMetrics  # noqa: E402

FORMATS = ("png", "pdf")
CAUSE_HATCH = {"grounding": "", "left-map": "//", "no-surface": "xx"}
CAUSE_ATTR = {"grounding": "grounding_rate", "left-map": "left_map_rate", "no-surface": "no_surface_rate"}


def _save(fig, outdir: Path, stem: str) -> list[Path]:
    written = []
    for fmt in FORMATS:
        destination = outdir / f"{stem}.{fmt}"
        with atomic_path(destination) as tmp:
            fig.savefig(tmp, format=fmt, dpi=150, bbox_inches="tight")
        written.append(destination)
    plt.close(fig)
    return written


def _layout(metrics: Sequence[CellMetrics]):
    envs = list(dict.fromkeys(m.env for m in metrics))
    configs = list(dict.fromkeys(m.config for m in metrics))
    colours = {c: plt.get_cmap("tab10")(i % 10) for i, c in enumerate(configs)}
    width = 0.8 / len(configs)
    where = {(m.env, m.config): envs.index(m.env) + (configs.index(m.config) - (len(configs) - 1) / 2) * width
             for m in metrics}
    return envs, configs, colours, width, where


def _axes(envs, configs):
    fig, ax = plt.subplots(figsize=(max(6.0, 1.0 + 0.45 * len(envs) * len(configs)), 4.2))
    ax.set_xticks(range(len(envs)))
    ax.set_xticklabels(envs)
    ax.grid(axis="y", alpha=0.3)
    ax.set_axisbelow(True)
    return fig, ax


def failure_rates_figure(metrics: Sequence[CellMetrics], outdir: Path) -> list[Path]:
    envs, configs, colours, width, where = _layout(metrics)
    fig, ax = _axes(envs, configs)
    for m in metrics:
        bottom = 0.0
        for cause in CAUSES:
            value = 100 * getattr(m, CAUSE_ATTR[cause])
            ax.bar(where[(m.env, m.config)], value, width, bottom=bottom, color=colours[m.config],
                   hatch=CAUSE_HATCH[cause], edgecolor="0.2", linewidth=0.5)
            bottom += value
        # The 95 % interval of the total failure rate: 100 runs are not many.
        x = where[(m.env, m.config)]
        ax.plot([x, x], [100 * m.failure_ci95_lo, 100 * m.failure_ci95_hi], color="k", lw=0.8)
    handles = [Patch(facecolor=colours[c], edgecolor="0.2", label=c) for c in configs]
    handles += [Patch(facecolor="white", edgecolor="0.2", hatch=CAUSE_HATCH[c], label=c) for c in CAUSES]
    ax.legend(handles=handles, fontsize=8, ncol=2, loc="upper left", bbox_to_anchor=(1.0, 1.0))
    ax.set_ylabel("physical failure rate (% of runs)")
    ax.set_ylim(0, 105)
    ax.set_title("Failures by cause (line: 95 % interval of the total)", fontsize=10)
    return _save(fig, outdir, "failure_rates")


def _mean_std_figure(metrics, outdir, stem, mean_attr, std_attr, ylabel, title, threshold=None):
    envs, configs, colours, width, where = _layout(metrics)
    fig, ax = _axes(envs, configs)
    for m in metrics:
        ax.bar(where[(m.env, m.config)], getattr(m, mean_attr), width, yerr=getattr(m, std_attr),
               color=colours[m.config], edgecolor="0.2", linewidth=0.5, capsize=2, error_kw={"lw": 0.8})
    handles = [Patch(facecolor=colours[c], edgecolor="0.2", label=c) for c in configs]
    if threshold is not None:
        ax.axhline(threshold, color="crimson", ls="--", lw=1.2)
        handles.append(plt.Line2D([], [], color="crimson", ls="--", label=f"{threshold:g} % threshold"))
    ax.set_ylim(bottom=0)
    ax.legend(handles=handles, fontsize=8, loc="upper left", bbox_to_anchor=(1.0, 1.0))
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=10)
    return _save(fig, outdir, stem)


def collision_figure(metrics: Sequence[CellMetrics], outdir: Path) -> list[Path]:
    return _mean_std_figure(metrics, outdir, "collision", "collision_pct_mean", "collision_pct_std",
                            "cumulative collision percentage (%)",
                            "Cumulative collision percentage, mean ± std over runs", threshold=THRESHOLD_PCT)


def localizations_figure(metrics: Sequence[CellMetrics], outdir: Path) -> list[Path]:
    return _mean_std_figure(metrics, outdir, "localizations", "localizations_mean", "localizations_std",
                            "localizations per run", "Localizations per run, mean ± std over runs")


def heatmap_figure(env: str, metrics: Sequence[CellMetrics], scenario, outdir: Path) -> list[Path]:
    """One panel per configuration: the map, the path, and the total surfacings per cell (log colour)."""
    grid = scenario.grid
    cells = [m for m in metrics if m.env == env]
    n = len(cells)
    ncols = min(n, 3)
    nrows = -(-n // ncols)
    aspect = grid.height / grid.width
    # constrained layout leaves room for the colour bars and the title without the blank band tight_layout
    # leaves when panels are narrowed by their colour bars.
    fig, axes = plt.subplots(nrows, ncols, figsize=(4.4 * ncols, 3.7 * aspect * nrows + 0.7), squeeze=False,
                             layout="constrained")
    for ax in axes.flat[n:]:
        ax.set_visible(False)
    for ax, m in zip(axes.flat, cells):
        draw_map(ax, grid, scenario.path, legend=False, scale_bar=False)
        counts = np.zeros(grid.classes.shape, float)
        for (r, c), k in m.localize_cells.items():
            counts[r, c] = k
        total = int(counts.sum())
        if total:
            shown = np.ma.masked_equal(counts, 0)
            image = ax.imshow(shown, extent=grid_extent(grid), origin="upper", interpolation="nearest",
                              cmap="viridis", norm=LogNorm(vmin=1, vmax=max(counts.max(), 2)), zorder=6, alpha=0.9)
            bar = fig.colorbar(image, ax=ax, fraction=0.046, pad=0.02)
            # Plain counts (1, 2, 5, 10, ...) rather than the log axis's 2 x 10^0.
            bar.ax.yaxis.set_major_locator(LogLocator(base=10, subs=(1.0, 2.0, 5.0)))
            bar.ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
            bar.ax.yaxis.set_minor_formatter(NullFormatter())
            bar.ax.tick_params(labelsize=7)
            bar.set_label("surfacings", fontsize=7)
        ax.set_title(f"{m.config}: {total} surfacings / {m.runs} runs", fontsize=9)
    fig.suptitle(f"Where each planner surfaced: {env}", fontsize=11)
    return _save(fig, outdir, f"heatmap_{env}")


def write_figures(metrics: Sequence[CellMetrics], scenarios: Mapping[str, object], outdir: str | Path) -> list[Path]:
    """Every figure of the study into `outdir` (created); returns the files written."""
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    written = failure_rates_figure(metrics, outdir) + collision_figure(metrics, outdir) + \
        localizations_figure(metrics, outdir)
    for env in dict.fromkeys(m.env for m in metrics):
        written += heatmap_figure(env, metrics, scenarios[env], outdir)
    return written


__all__ = ["write_figures", "failure_rates_figure", "collision_figure", "localizations_figure", "heatmap_figure"]
