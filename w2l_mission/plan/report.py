"""The plan's report: `report.json` (every figure, parameter, seed and version), `report.md` (for a person)
and `plan.png` (the map with the route and numbered surfacing points)."""

from __future__ import annotations

import math
import os
import platform
from dataclasses import asdict
from importlib import metadata
from pathlib import Path


from w2l_mission import __version__
from w2l_mission.export.report_files import write_report_files
from w2l_mission.outputs import to_json_value
from w2l_mission.params import NavigationParams
from w2l_mission.plan.candidates import candidates_markdown
from w2l_mission.plan.pipeline import PlanResult, median_decision_ms

VERSIONED = ("numpy", "numba", "shapely", "pyproj", "rasterio", "pyogrio", "rerun-sdk", "matplotlib", "scipy")


def _versions() -> dict[str, str]:
    out = {"w2l-mission": __version__, "python": platform.python_version()}
    for name in VERSIONED:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "not installed"
    return out


REPORT_FORMAT = 2   # report.json's layout; raised when a key moves or changes meaning


def report_dict(result: PlanResult, plan, files: dict[str, str], outdir: Path | None = None) -> dict:
    """report.json: results first, the parameters they came from, then the run's timings apart. Paths are
    relative to `outdir` (the output folder), so the folder can be moved with its report."""
    scenario = result.scenario
    grid = scenario.grid
    record = result.record
    nominal = None if record is None else {
        "steps": record.steps, "outcome": record.outcome, "localizations": record.localizations,
        "cumulative_collision_pct": record.cumulative_collision_pct, "seed": record.seed,
        "belief_p_fail": record.predicted_risk}
    surface_points = [{"waypoint": wp.index, "lon": wp.lon, "lat": wp.lat, "eta_s": wp.eta_s,
                       "cumulative_risk": wp.cumulative_risk} for wp in plan.waypoints if wp.is_surface]
    mission = scenario.mission
    source = mission.source if mission and mission.source else None
    if source is not None and outdir is not None:
        source = os.path.relpath(source, Path(outdir).resolve())
    return to_json_value({
        "format_version": REPORT_FORMAT,
        "mission": {"name": scenario.name, "file": str(source) if source is not None else None,
                    "start_lonlat": list(mission.start) if mission and mission.start else None,
                    "goal_lonlat": list(mission.goal) if mission and mission.goal else None,
                    "start_snap_m": scenario.start_snap_m, "goal_snap_m": scenario.goal_snap_m,
                    "start_snap": scenario.snap_text("start"), "goal_snap": scenario.snap_text("goal")},
        "grid": {"rows": grid.height, "cols": grid.width, "cell_size_m": grid.cell_size,
                 "crs": grid.crs.to_string() if grid.crs is not None else None, "cells": grid.counts()},
        "map_accuracy": {"model": result.auv.kind,
                         "stated": [{"source": what, "uncertainty_m": metres}
                                    for what, metres in scenario.map_accuracy]},
        "path": {"cells": int(len(scenario.path)), "length_m": result.auv.route_length_m,
                 "decision_points": result.auv.n_points,
                 "mission_waypoints": len(plan.waypoints)},
        "planner": {"name": result.label, "base_planner": result.planner, "seed": result.seed,
                    "params": result.params.flat(), "nominal_run": nominal},
        "schedule": {"decision_points": result.schedule, "surface_points": surface_points},
        "risk": result.chosen.to_json(),
        "predicted": _predicted_json(result),
        "budget": {"c_hat": result.params.search.c_hat, "within": within_budget(result)},
        "certification": result.certified.to_json() if result.certified else None,
        "optimum": result.optimum.to_json() if result.optimum else None,
        "route": result.route_choice.to_json() if result.route_choice else None,
        "reference": reference_line(result),
        "repair": result.repair,
        "online": result.online.to_json() if result.online else None,
        "comparison": [b.to_json() for b in result.baselines],
        "vehicle": asdict(scenario.vehicle),
        "navigation": asdict(getattr(scenario, "navigation", None) or NavigationParams(model="paper-grid")),
        "traffic": _traffic_json(scenario),
        "model": asdict(scenario.model),
        "monte_carlo": {"runs": result.runs, "max_runs": result.max_runs, "confidence": 0.95,
                        "interval": "Clopper-Pearson",
                        "runs_exported_schedule": result.certified.risk.runs if result.certified else result.runs},
        "timings": {"stages_s": result.timings_s,
                    "median_decision_ms": median_decision_ms(record) if record is not None else None},
        "files": files,
        "versions": _versions(),
    })


def _traffic_json(scenario) -> dict | None:
    """The graded surfacing risk of `[map.traffic]` (docs/DESIGN.md, "Traffic: a graded surfacing risk"): where it came
    from, the conversion's figures and the risk along the map's water, or None without a traffic layer."""
    layer = getattr(scenario, "traffic", None)
    if layer is None:
        return None
    ref = scenario.mission.traffic
    density_max, risk_max, _share = layer.on_water(scenario.grid.classes)
    return {"source": layer.source, "encounter_m": ref.encounter_m, "vessel_speed_m_s": ref.vessel_speed_m_s,
            "exposure_s": scenario.vehicle.gps_fix_hold_s + scenario.vehicle.surface_time_s,
            "formula": "p = 1 - exp(-density * 2 * encounter_m * vessel_speed_m_s * exposure_s)",
            "density_max_per_km2": density_max, "risk_max": risk_max}


def planned_monte_carlo(result: PlanResult) -> tuple[float, list[float]]:
    """The Monte-Carlo P(failure) and interval of the schedule the planner planned (before any repair): what
    its belief predicted along the nominal run is a prediction about that schedule."""
    planned = (result.repair or {}).get("planned_risk")
    if planned:
        return float(planned["p_fail"]), list(planned["p_fail_ci95"])
    return result.chosen.risk.p_fail, list(result.chosen.risk.p_fail_ci95)


def predicted_agrees(result: PlanResult) -> bool:
    """Whether the belief's prediction along the nominal run and the Monte-Carlo of the schedule it planned
    agree: their 95 % intervals overlap."""
    lo, hi = result.predicted["p_fail_ci95"]
    _p, (mc_lo, mc_hi) = planned_monte_carlo(result)
    return bool(lo <= mc_hi and mc_lo <= hi)


def _predicted_json(result: PlanResult) -> dict | None:
    if result.record is None:   # the optimal planner runs no planner, so no belief predicted anything
        return None
    p, interval = planned_monte_carlo(result)
    return {**result.predicted, "monte_carlo_p_fail": p, "monte_carlo_p_fail_ci95": interval,
            "agrees_with_monte_carlo": predicted_agrees(result)}


def within_budget(result: PlanResult) -> bool | None:
    """Whether the schedule is certified within the planner's budget c_hat: the upper end of its 95 %
    Clopper-Pearson interval at or under it (None for planners without one)."""
    c_hat = float(result.params.search.c_hat)
    if not math.isfinite(c_hat):
        return None
    return result.chosen.risk.p_fail_ci95[1] <= c_hat


def reference_line(result: PlanResult) -> str:
    """'CC-POMCP: n fixes, P = ...; optimum for this budget: k fixes, P = ...' (the verified numbers)."""
    risk = result.chosen.risk
    source = export_source(result)
    head = (f"exported ({source if source != 'planner' else result.label}): {len(result.schedule)} fixes, "
            f"P = {_pct(risk.p_fail)} {_ci(risk.p_fail_ci95)}")
    optimum = result.optimum
    if optimum is None:
        return head
    if optimum.schedule is None:
        return head + "; optimum for this budget: none of the fix counts tried certifies"
    o = optimum.certified.risk
    return head + f"; optimum for this budget: {optimum.fixes} fixes, P = {_pct(o.p_fail)} {_ci(o.p_fail_ci95)}"


def export_source(result: PlanResult) -> str:
    """Where the exported schedule comes from: "planner", "optimum" or "trade-off curve" (`best_certified`)."""
    return (result.repair or {}).get("export", {}).get("source", "planner")


def _export_label(result: PlanResult) -> str:
    source = export_source(result)
    return result.label if source == "planner" else f"{source}; {result.label}'s was dominated"


def _ci(ci) -> str:
    return f"[{100 * ci[0]:.2f}, {100 * ci[1]:.2f}]"


def _pct(p: float | None) -> str:
    # POMCP's budget is inf, which report.json (JSON has no infinity) holds as null: no budget
    if p is None or not math.isfinite(p):
        return "none"
    return f"{100 * p:.2f} %"


def _duration(seconds: float) -> str:
    minutes, sec = divmod(int(round(seconds)), 60)
    hours, minutes = divmod(minutes, 60)
    return f"{hours} h {minutes:02d} min" if hours else f"{minutes} min {sec:02d} s"


def _causes_text(by_cause: dict) -> str:
    """'grounding 3, left the map 0, surfaced in a no-surface zone 1[, struck by traffic 2]'."""
    text = (f"grounding {by_cause['grounding']}, left the map {by_cause['left-map']}, "
            f"surfaced in a no-surface zone {by_cause['no-surface']}")
    return text + (f", struck by traffic {by_cause['traffic']}" if by_cause.get("traffic") else "")


def _traffic_lines(report: dict) -> list[str]:
    t = report.get("traffic")
    if not t:
        return []
    return [f"Traffic ({t['source']}): up to {t['density_max_per_km2']:.2f} vessels per km2 on the water, a surfacing's "
            f"risk up to {_pct(t['risk_max'])} ({t['formula']}; encounter {t['encounter_m']:g} m, vessels at "
            f"{t['vessel_speed_m_s']:g} m/s, {t['exposure_s']:g} s at the surface).", ""]


def report_markdown(report: dict) -> str:
    lines = [*_summary_lines(report), *_surface_table_lines(report), "", *_tradeoff_lines(report)]
    if report.get("route"):
        lines += ["", *candidates_markdown(report["route"])]
    lines += ["", *_comparison_lines(report), *_closing_lines(report)]
    return "\n".join(lines)


def _summary_lines(report: dict) -> list[str]:
    """The title, the grid and route, the risk of the schedule and every verdict on it."""
    risk = report["risk"]
    lo, hi = risk["p_fail_ci95"]
    return [
        f"# Surfacing plan: {report['mission']['name']}",
        "",
        f"Planner **{report['planner']['name']}** (seed {report['planner']['seed']}) on a "
        f"{report['grid']['rows']} x {report['grid']['cols']} grid of {report['grid']['cell_size_m']:g} m cells"
        + (f" ({report['grid']['crs']})" if report["grid"]["crs"] else "") + ".",
        f"Route: {report['path']['length_m'] / 1000:.2f} km, {report['path']['cells']} cells, "
        f"{report['path']['decision_points']} decision points, "
        f"{report['path']['mission_waypoints']} mission waypoints; {report['mission']['start_snap']}, "
        f"{report['mission']['goal_snap']}.",
        _map_accuracy_line(report),
        "",
        f"**Surfaces {len(report['schedule']['surface_points'])} times.** Predicted probability of failure "
        f"{_pct(risk['p_fail'])} (95 % interval {_pct(lo)} - {_pct(hi)}, {risk['runs']} simulated executions of "
        f"this fixed schedule): {_causes_text(risk['by_cause'])}. Expected fixes: "
        f"{risk['planned_fixes_mean']:.2f} planned, plus {risk['arrival_fixes_mean']:.2f} where the vehicle "
        "believes it has arrived but has not.",
        "",
        f"**{report['reference']}.**",
        "",
        *_traffic_lines(report),
        *_certification_lines(report),
        *_online_lines(report),
        *([_predicted_line(report), ""] if report["predicted"] else []),
    ]


def _map_accuracy_line(report: dict) -> str:
    """What the collision check assumed of the map's own positional accuracy."""
    accuracy = report.get("map_accuracy") or {}
    if accuracy.get("model") != "metric":
        return "Map accuracy: the paper's cell model checks collisions on the planning cells as drawn."
    stated = accuracy.get("stated") or []
    if not stated:
        return ("Map accuracy: none stated, so the map is taken as exact; a coast off by more than the route's "
                "clearance is a risk this report does not count (state `uncertainty_m` on a land layer, or plan "
                "on a chart with M_QUAL zones; docs/DESIGN.md, \"The map's accuracy\").")
    return ("Map accuracy: land grown in the collision check by "
            + ", ".join(f"{s['uncertainty_m']:g} m ({s['source']})" for s in stated)
            + "; the certified P(failure) holds for any coast within it.")


def _surface_table_lines(report: dict) -> list[str]:
    lines = ["| # | waypoint | lat | lon | ETA | risk so far |", "|---|---|---|---|---|---|"]
    for n, point in enumerate(report["schedule"]["surface_points"], 1):
        lines.append(f"| {n} | {point['waypoint']} | {point['lat']:.6f} | {point['lon']:.6f} | "
                     f"{_duration(point['eta_s'])} | {_pct(point['cumulative_risk'])} |")
    return lines


def _comparison_lines(report: dict) -> list[str]:
    """The exported schedule beside no planned fix and the static policies, and how durations are counted."""
    traffic = bool(report.get("traffic"))
    lines = [
        "## Compared with other policies on the same map",
        "",
        "| policy | P(failure) | 95 % interval | grounding | left map | no-surface | " + ("traffic | " if traffic else "")
        + "planned fixes | arrival fixes | duration |",
        "|---|---|---|---|---|---|---|---|---|" + ("---|" if traffic else ""),
    ]
    for r in [report["risk"], *report["comparison"]]:
        a, b = r["p_fail_ci95"]
        lines.append(f"| {r['policy']} | {_pct(r['p_fail'])} | {_pct(a)} - {_pct(b)} | {r['by_cause']['grounding']} | "
                     f"{r['by_cause']['left-map']} | {r['by_cause']['no-surface']} | "
                     + (f"{r['by_cause']['traffic']} | " if traffic else "") + f"{r['planned_fixes_mean']:.2f} | "
                     f"{r['arrival_fixes_mean']:.2f} | {_duration(r['duration_s'])} |")
    return [
        *lines,
        "",
        f"Durations: {report['vehicle']['speed_m_s']:g} m/s, each surfacing {report['vehicle']['surface_time_s']:g} s "
        f"up and down plus a {report['vehicle']['gps_fix_hold_s']:g} s GPS-fix hold. Static policies m1/m2/m3 "
        "surface after every 1/2/3 moves (" + ("legs of at most "
        f"{report['navigation']['decision_spacing_m']:g} m between decision points"
        if report["navigation"]["model"] == "metric" else "cells") + "); 'no planned fix' dives to the goal on "
        "dead reckoning and surfaces only where it believes it has arrived but has not (the arrival fixes, "
        "counted apart: no schedule asks for them).",
        "",
    ]


def _closing_lines(report: dict) -> list[str]:
    """Where the schedule came from, the files, and the map's caveat."""
    nominal = report["planner"]["nominal_run"]
    if nominal:
        lines = [f"The schedule came from the planner run along the nominal outcome: {nominal['steps']} steps, "
                 f"median decision {report['timings']['median_decision_ms']:.2f} ms, belief collision sum "
                 f"{nominal['cumulative_collision_pct']:.1f} %.", ""]
    else:
        lines = ["The schedule is the optimal fixed schedule (no search, no nominal run): the DP over the leg "
                 "risks, verified by the full Monte-Carlo (docs/DESIGN.md, \"The optimal fixed schedule\").", ""]
    return [*lines, "Files: " + ", ".join(f"`{name}`" for name in report["files"].values()) + ".", "",
            "Approximate map data: not for navigation.", ""]


def _certification_lines(report: dict) -> list[str]:
    cert, repair = report["certification"], report["repair"]
    lines = []
    if cert is None or cert["verdict"] is None:
        lines.append("No failure budget: the risk is estimated, not certified.")
    else:
        word = {"within": "**Certified within the failure budget**", "over": "**Over the failure budget**",
                "undecided": "**Undecided** against the failure budget"}[cert["verdict"]]
        runs = " -> ".join(str(n) for n in cert["runs_tried"])
        lines.append(f"{word} of {_pct(cert['c_hat'])}: {cert['why']} (executions {runs}, at most "
                     f"{cert['max_runs']}).")
    if repair.get("export"):
        lines.append(f"Exported: the {repair['export']['source']}'s schedule, because "
                     f"{repair['export']['why']}.")
    if repair.get("actions"):
        planned = repair["planned_risk"]
        lines.append(f"Repair of the planner's schedule ({len(repair['planned'])} fixes at decision points "
                     f"{repair['planned']}, {planned['verdict']}: {_pct(planned['p_fail'])}): "
                     + "; ".join(repair["actions"]) + ".")
    elif repair.get("note"):
        lines.append(f"Schedule: {repair['note']}.")
    return [*lines, ""]


def _online_lines(report: dict) -> list[str]:
    online = report.get("online")
    if not online:
        return []
    lo, hi = online["p_fail_ci95"]
    f_lo, f_hi = online["fixes_ci95"]
    return [f"With the planner on board (the online policy, {online['runs']} seeded runs on the simulated "
            f"vehicle): P(failure) {_pct(online['p_fail'])} (95 % interval {_pct(lo)} - {_pct(hi)}), "
            f"{online['fixes_mean']:.2f} fixes a run (95 % interval {f_lo:.2f} - {f_hi:.2f}), against the "
            f"exported schedule's {len(report['schedule']['decision_points'])}.", ""]


def _tradeoff_lines(report: dict) -> list[str]:
    optimum = report["optimum"]
    if not optimum:
        return []
    chosen = len(report["schedule"]["decision_points"])
    lines = ["## Trade-off: P(failure) against the number of fixes (the optimal schedule for each count)", "",
             f"Budget {_pct(report['budget']['c_hat'])}. Leg risks from {optimum['leg_risks']['runs_per_pass']} "
             "executions per decision point; the DP's estimate assumes legs independent given a fix"
             + (", each starting with what one fix at its decision point teaches the navigator (the legs of a "
                "learning navigator share what every earlier fix taught, docs/DESIGN.md, "
                "\"`metric`: the vehicle's navigation in metres\")"
                if report["navigation"].get("learn_from_fixes") else "")
             + "; the Monte-Carlo column is the full simulation of that schedule (docs/DESIGN.md, "
             "\"The optimal fixed schedule\"). Also in "
             "`tradeoff.png`.", "",
             "| fixes | DP estimate | Monte-Carlo P(failure) | 95 % interval | executions | verdict | |",
             "|---|---|---|---|---|---|---|"]
    for row in optimum["curve"]:
        a, b = row["p_fail_ci95"]
        mark = []
        if row["fixes"] == optimum["fixes"]:
            mark.append("optimum")
        if row["fixes"] == chosen:
            mark.append("exported" if row["schedule"] == report["schedule"]["decision_points"]
                        else f"exported schedule: {_pct(report['risk']['p_fail'])}")
        # a leg past its bounded pass makes the DP's estimate a lower bound (docs/DESIGN.md,
        # "The optimal fixed schedule")
        dp = ("" if row.get("dp_exact", True) else "≥ ") + _pct(row["p_fail_dp"])
        lines.append(f"| {row['fixes']} | {dp} | {_pct(row['p_fail'])} | {_pct(a)} - {_pct(b)} | "
                     f"{row['runs']} | {row['verdict'] or '-'} | {', '.join(mark)} |")
    return lines


def _predicted_line(report: dict) -> str:
    predicted = report["predicted"]
    lo, hi = predicted["p_fail_ci95"]
    verdict = ("they agree (the 95 % intervals overlap)" if predicted["agrees_with_monte_carlo"]
               else "**they disagree** (the 95 % intervals do not overlap)")
    return (f"The planner's own belief predicted {_pct(predicted['p_fail'])} (95 % interval {_pct(lo)} - {_pct(hi)}, "
            f"{predicted['particles']} particles, averaged over {predicted['runs']} simulated executions of the "
            f"planned schedule) against the "
            f"Monte-Carlo's {_pct(predicted['monte_carlo_p_fail'])} for the schedule it planned: {verdict}. "
            f"Navigation model: {report['navigation']['model']}"
            + ("; the navigator learns its current from every fix" if report["navigation"].get("learn_from_fixes")
               else "") + ".")


def write_report(result: PlanResult, plan, outdir: Path, files: dict[str, str], target: Path | None = None) -> dict:
    """report.json and report.md into `outdir`; paths in them relative to `target`, the folder the files end
    up in (where `outdir` is a staging folder)."""
    report = report_dict(result, plan, files, target if target is not None else outdir)
    write_report_files(outdir, report, report_markdown(report))
    return report


def save_plan_png(result: PlanResult, route_cells, destination: Path, dpi: int = 150) -> Path:
    """The map with the path, the mission waypoints (`route_cells`, (row, col) cell coordinates) and the
    numbered surfacings."""
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D

    from w2l_mission.geo.picture import cells_xy, draw_map, map_figure, save_figure

    scenario = result.scenario
    grid = scenario.grid
    risk = result.chosen.risk
    fig, ax = map_figure(grid)
    try:
        title = (f"{scenario.name}: {result.label} surfaces {len(result.schedule)} times, "
                 f"P(failure) {100 * risk.p_fail:.1f} % (95 % CI {100 * risk.p_fail_ci95[0]:.1f}-"
                 f"{100 * risk.p_fail_ci95[1]:.1f} %)")
        route = scenario.path if scenario.route is None else scenario.route   # the legs flown, where straight
        draw_map(ax, grid, route, title=title, traffic=getattr(scenario, "traffic", None))
        rx, ry = cells_xy(grid, route_cells)
        ax.plot(rx, ry, "o", color="white", mec="#1f3b73", ms=3.5, zorder=4)
        if result.schedule:
            sx, sy = cells_xy(grid, result.schedule_cells)
            ax.plot(sx, sy, "o", color="#ffd21f", mec="k", mew=1.0, ms=13, zorder=6)
            for n, (x, y) in enumerate(zip(sx, sy), 1):
                ax.annotate(str(n), (x, y), ha="center", va="center", fontsize=7, fontweight="bold", zorder=7)
        handles = list(ax.get_legend().legend_handles) + [
            Line2D([], [], marker="o", color="white", mec="#1f3b73", ls="", ms=5, label="mission waypoint"),
            Line2D([], [], marker="o", color="#ffd21f", mec="k", ls="", ms=10, label="surfacing (numbered)"),
        ]
        ax.legend(handles=handles, loc="upper right", fontsize=8, framealpha=0.85)
    except BaseException:
        plt.close(fig)
        raise
    return save_figure(fig, destination, dpi)


def save_tradeoff_png(result: PlanResult, destination: Path, dpi: int = 120) -> Path:
    """P(failure) against the number of fixes: the optimum's curve (the full Monte-Carlo of the DP's schedule
    for each count, with its 95 % interval, and the DP's own estimate), the budget, and the exported schedule."""
    import matplotlib.pyplot as plt

    from w2l_mission.geo.picture import save_figure

    curve = result.optimum.curve if result.optimum else []
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    try:
        if curve:
            k = [row["fixes"] for row in curve]
            p = [100 * row["p_fail"] for row in curve]
            lo = [100 * (row["p_fail"] - row["p_fail_ci95"][0]) for row in curve]
            hi = [100 * (row["p_fail_ci95"][1] - row["p_fail"]) for row in curve]
            ax.errorbar(k, p, yerr=[lo, hi], fmt="o-", color="#1f3b73", capsize=3,
                        label="optimal schedule for k fixes (Monte-Carlo, 95 %)")
            ax.plot(k, [100 * row["p_fail_dp"] if row.get("dp_exact", True) else math.nan for row in curve], "x--",
                    color="#888888", label="DP estimate")
        c_hat = float(result.params.search.c_hat)
        if math.isfinite(c_hat):
            ax.axhline(100 * c_hat, color="#b22222", lw=1, label=f"budget {100 * c_hat:g} %")
        risk = result.chosen.risk
        ax.errorbar([len(result.schedule)], [100 * risk.p_fail],
                    yerr=[[100 * (risk.p_fail - risk.p_fail_ci95[0])], [100 * (risk.p_fail_ci95[1] - risk.p_fail)]],
                    fmt="*", ms=14, color="#ffb000", mec="k", capsize=3, label=f"exported ({_export_label(result)})")
        ax.set_xlabel("planned fixes")
        ax.set_ylabel("P(failure) %")
        ax.set_yscale("symlog", linthresh=1.0)
        ax.set_title(f"{result.scenario.name}: P(failure) against the number of fixes", fontsize=10)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    except BaseException:
        plt.close(fig)
        raise
    return save_figure(fig, destination, dpi)
