"""`w2l plan MISSION -o OUTDIR`: the main job — a surfacing schedule as mission files, its risk, a review.

Writes plan.geojson, plan.plan, plan.waypoints, plan.gpx, plan.kml, plan.csv (the mission files),
report.json, report.md, plan.png, tradeoff.png and review.rrd (none for `--planner optimal`, which has no
nominal run to review). The files are written into a staging folder beside OUTDIR and moved in together when
all are complete (`outputs.OutputSet`), so an interrupted or failed run leaves the previous plan's files,
never a mix of two plans.
"""

from __future__ import annotations

import math
import sys
import time

from w2l_mission.commands._options import add_mission_argument, add_output_arguments, whole_number
from w2l_mission.sim.configs import PLAN_PLANNERS

# Every file `w2l plan` may write: those not written this time (review.rrd with --rerun none) are removed
# from the folder, so it never holds a review of another plan.
PLAN_FILES = ("plan.geojson", "plan.plan", "plan.waypoints", "plan.gpx", "plan.kml", "plan.csv", "plan.png", "tradeoff.png",
              "review.rrd", "report.json", "report.md")


def register(subparsers, help_text: str) -> None:
    parser = subparsers.add_parser("plan", help=help_text, description=help_text + ".")
    add_mission_argument(parser)
    add_output_arguments(parser, "the plan's files")
    parser.add_argument("--planner", choices=list(PLAN_PLANNERS), default="cc-pomcp",
                        help="planner or named configuration for the schedule (default cc-pomcp, the whole-mission "
                             "bound; cc-pomcp-paper is the paper's configuration; optimal is the fewest fixes for "
                             "the budget, docs/DESIGN.md §7.1)")
    parser.add_argument("--seed", default="0", help="seed of every random draw (default 0)")
    parser.add_argument("--runs", default="1000",
                        help="simulated executions for the Monte-Carlo risk estimate (default 1000); doubled "
                             "until the schedule's 95 %% interval decides against the budget")
    parser.add_argument("--max-runs", default=None,
                        help="at most this many executions for a certification (default 64000, or --runs if "
                             "larger); beyond it the verdict is 'undecided'")
    parser.add_argument("--rerun", default="save", metavar="save|spawn|connect[=URL]|none",
                        help="save review.rrd (default); also open it in a new Rerun viewer (spawn) or send it to "
                             "one already running (connect, default URL rerun+http://127.0.0.1:9876/proxy); or "
                             "skip it")
    parser.add_argument("--online-runs", default="10",
                        help="seeded runs of the online planner on the simulated vehicle, for what it would do "
                             "with the planner on board (default 10; 0 skips them)")
    parser.add_argument("--simulations", help="override the planner's simulations per decision")
    parser.add_argument("--particles", help="override the planner's belief particles")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    parser.set_defaults(handler=run)


class _Progress:
    """One tqdm bar per stage, on stderr."""

    def __init__(self, enabled: bool):
        self.enabled = enabled
        self.bar = None
        self.stage = None

    def __call__(self, stage: str, done: int, total: int) -> None:
        if not self.enabled:
            return
        from tqdm import tqdm

        if stage != self.stage:
            self.close()
            self.stage = stage
            self.bar = tqdm(total=total, desc=stage, unit="step" if stage == "nominal run" else "policy",
                            file=sys.stderr, leave=False)
        self.bar.total = max(total, done)
        self.bar.n = done
        self.bar.refresh()

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None


def run(args) -> int:
    from w2l_mission.config import display_path
    from w2l_mission.errors import input_error
    from w2l_mission.export import write_all
    from w2l_mission.errors import OutputError
    from w2l_mission.outputs import OutputSet
    from w2l_mission.plan.pipeline import make_plan, median_decision_ms
    from w2l_mission.plan.report import reference_line, save_plan_png, save_tradeoff_png, within_budget, write_report
    from w2l_mission.plan.route import mission_plan
    from w2l_mission.scenario import load_scenario, resolve_mission
    from w2l_mission.sim.configs import scenario_params

    began = time.perf_counter()
    seed = whole_number(args.seed, "--seed", 0)
    runs = whole_number(args.runs, "--runs", 1)
    # Unless given, the cap is never below what --runs asked for (a single estimate of many runs).
    max_runs = whole_number(args.max_runs, "--max-runs", 1) if args.max_runs is not None else max(64000, runs)
    simulations = whole_number(args.simulations, "--simulations", 1)
    particles = whole_number(args.particles, "--particles", 1)
    online_runs = whole_number(args.online_runs, "--online-runs", 0)
    from w2l_mission.review import parse_rerun_option

    review_mode, viewer_url = parse_rerun_option(args.rerun)
    mission_path = resolve_mission(args.mission)
    outputs = OutputSet(args.output, force=args.force, own=PLAN_FILES)
    scenario = load_scenario(mission_path)
    if not scenario.grid.crs:
        raise input_error(display_path(mission_path), "map",
                          "a synthetic grid has no lon/lat, so it has no mission files; plan a mission with map "
                          "layers (use `w2l run` or `w2l study` for the synthetic grids)")
    for note in scenario.notes:
        print(f"note: {note}", file=sys.stderr)
    optimal = args.planner == "optimal"
    # the optimal planner plans with the mission's CC-POMCP parameters (its budget c_hat)
    _config, params = scenario_params(scenario, "cc-pomcp" if optimal else args.planner, source="--planner",
                                     simulations=simulations, particles=particles)
    name = args.planner
    progress = _Progress(enabled=not args.quiet and sys.stderr.isatty())
    try:
        result = make_plan(scenario, planner=name, seed=seed, runs=runs, params=params, max_runs=max_runs,
                           keep_particles=review_mode != "none" and not optimal, progress=progress,
                           online_runs=online_runs)
    finally:
        progress.close()
    plan, route = mission_plan(scenario, result.schedule, result.chosen.risk.cumulative_risk, result.auv)
    # Every file goes into a staging folder first and the set is swapped in at the end: an interrupted or
    # failed write leaves the previous plan's files, never some of each.
    with outputs as folder:
        written = {key: path.name for key, path in write_all(plan, folder).items()}
        save_plan_png(result, route, folder / "plan.png")
        written["png"] = "plan.png"
        save_tradeoff_png(result, folder / "tradeoff.png")
        written["tradeoff_png"] = "tradeoff.png"
        if review_mode != "none" and result.record is not None:
            from w2l_mission.review import write_review

            written["review"] = "review.rrd"
            try:
                write_review(folder / "review.rrd", scenario, result.record, schedule=result.review_schedule,
                             recording_id=f"{scenario.name}/{name}/seed-{seed}",
                             executions=result.executions,
                             budget=params.search.c_hat if math.isfinite(params.search.c_hat) else None)
            except RuntimeError as exc:
                # Rerun reports its own failures (an encoder, a sink) as RuntimeError, not as OSError; a full
                # disk comes from our writer as an OSError, which the output set reports.
                raise OutputError(f"{display_path(outputs.target / 'review.rrd')}: cannot write the review "
                                  f"({' '.join(str(exc).split())}); no file of this plan was written, "
                                  f"{display_path(outputs.target)} keeps what it held") from None
        written["report_json"], written["report_md"] = "report.json", "report.md"
        result.timings_s["total_s"] = time.perf_counter() - began
        write_report(result, plan, folder, written, target=outputs.target)
    outdir = outputs.target

    risk = result.chosen.risk
    lo, hi = risk.p_fail_ci95
    print(f"plan {scenario.name} with {name} (seed {seed}): surfaces {len(result.schedule)} times "
          f"on a {scenario.path_length_m / 1000:.2f} km route ({len(plan.waypoints)} mission waypoints)")
    print(f"  predicted P(failure) {100 * risk.p_fail:.1f} % (95 % CI {100 * lo:.1f}-{100 * hi:.1f} %, "
          f"{risk.runs} runs): " + ", ".join(f"{k} {v}" for k, v in risk.by_cause.items()))
    print(f"  {reference_line(result)}")
    if result.repair.get("actions"):
        print("  repaired the planner's schedule: " + "; ".join(result.repair["actions"]))
    if result.repair.get("export", {}).get("source", "planner") != "planner":
        print(f"  exported the {result.repair['export']['source']}'s schedule: {result.repair['export']['why']}")
    if result.online is not None:
        o = result.online
        print(f"  online, with the planner on board ({o.runs} runs): P(failure) {100 * o.p_fail:.1f} % "
              f"(95 % CI {100 * o.p_fail_ci95[0]:.1f}-{100 * o.p_fail_ci95[1]:.1f} %), {o.fixes_mean:.2f} fixes a run")
    if within_budget(result) is False:
        # stderr, like every warning: a script reading the summary on stdout still sees it, and a user piping
        # stdout to a file still gets it on the terminal.
        print(f"warning: plan {scenario.name}: P(failure) {100 * risk.p_fail:.1f} % is above the planner's "
              f"failure budget of {100 * params.search.c_hat:g} % (see report.md)", file=sys.stderr)
    for other in result.baselines:
        print(f"  vs {other.policy:<14} P(failure) {100 * other.risk.p_fail:5.1f} %, "
              f"{other.risk.surfacings_mean - other.risk.arrival_fixes_mean:5.2f} planned fixes + "
              f"{other.risk.arrival_fixes_mean:4.2f} arrival fixes")
    decision = "" if result.record is None else f"median decision {median_decision_ms(result.record):.2f} ms; "
    print(f"  {decision}wrote {display_path(outdir)}/: "
          + ", ".join(written.values()) + f" in {result.timings_s['total_s']:.1f} s")
    has_review = review_mode != "none" and result.record is not None
    if review_mode == "connect" and has_review:
        # Like spawn below: every file is written, so a viewer that is not there is a warning and exit 0 (the
        # plan is done; `w2l review` opens it later), asked first on a socket of our own so that Rerun's SDK
        # does not retry for 7 s and print its coloured log lines.
        from w2l_mission.errors import W2LError
        from w2l_mission.review import send_to_viewer

        review = display_path(outdir / "review.rrd")
        try:
            unreachable = _viewer_unreachable(viewer_url)
            if unreachable:
                raise W2LError(f"the Rerun viewer at {viewer_url} was not reached ({unreachable}); every file is "
                               f"written, open the review with `w2l review {review}`")
            send_to_viewer(outdir / "review.rrd", viewer_url)
            print(f"  sent the review to the Rerun viewer at {viewer_url}")
        except W2LError as exc:
            print(f"warning: {exc}", file=sys.stderr)
    if review_mode == "spawn" and has_review:
        # Last, so that a machine without a display still gets every file and the summary first; and the
        # plan succeeded, so a viewer that cannot start is a note, not a failed command.
        from w2l_mission.errors import W2LError
        from w2l_mission.review import open_in_viewer

        try:
            open_in_viewer(outdir / "review.rrd")
        except W2LError as exc:
            print(f"note: {exc}", file=sys.stderr)
    return 0


def _viewer_unreachable(url: str, timeout_s: float = 3.0) -> str | None:
    """Why nothing listens at a Rerun viewer URL (rerun+http://host:port/proxy), or None when something does."""
    import socket
    from urllib.parse import urlsplit

    parts = urlsplit(url.partition("+")[2] or url)
    try:
        port = parts.port or (443 if parts.scheme == "https" else 80)
        socket.create_connection((parts.hostname or "127.0.0.1", port), timeout=timeout_s).close()
    except (OSError, ValueError) as exc:
        return getattr(exc, "strerror", None) or str(exc) or type(exc).__name__
    return None
