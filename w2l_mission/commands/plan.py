"""`w2l plan MISSION -o OUTDIR`: the main job — a surfacing schedule as mission files, its risk, a review.

Writes plan.geojson, plan.plan, plan.waypoints, plan.gpx, plan.kml, plan.csv (the mission files),
report.json, report.md, plan.png, tradeoff.png and review.rrd (none for `--planner optimal`, which has no
nominal run to review): the job is `app.plan.plan_mission`; this module parses its options and prints what it
did.
"""

from __future__ import annotations

import sys

from w2l_mission.commands._options import add_mission_argument, add_output_arguments, whole_number
from w2l_mission.sim.configs import PLAN_PLANNERS


def register(subparsers, help_text: str) -> None:
    parser = subparsers.add_parser("plan", help=help_text, description=help_text + ".")
    add_mission_argument(parser)
    add_output_arguments(parser, "the plan's files")
    parser.add_argument("--planner", choices=list(PLAN_PLANNERS), default="cc-pomcp",
                        help="planner or named configuration for the schedule (default cc-pomcp, the whole-mission "
                             "bound; cc-pomcp-paper is the paper's configuration; optimal is the fewest fixes for "
                             "the budget, docs/DESIGN.md, \"The optimal fixed schedule\")")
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

    def __call__(self, stage: str | None, done: int, total: int) -> None:
        if not self.enabled:
            return
        if stage is None:   # the planning is over
            self.close()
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
    from w2l_mission.app.plan import PlanRequest, plan_mission
    from w2l_mission.review import parse_rerun_option

    counts = {"seed": whole_number(args.seed, "--seed", 0), "runs": whole_number(args.runs, "--runs", 1),
              "max_runs": whole_number(args.max_runs, "--max-runs", 1),
              "simulations": whole_number(args.simulations, "--simulations", 1),
              "particles": whole_number(args.particles, "--particles", 1),
              "online_runs": whole_number(args.online_runs, "--online-runs", 0)}
    review_mode, viewer_url = parse_rerun_option(args.rerun)
    request = PlanRequest(mission=args.mission, output=args.output, force=args.force, planner=args.planner,
                          review=review_mode, **counts)
    outcome = plan_mission(request, note=lambda text: print(f"note: {text}", file=sys.stderr),
                           progress=_Progress(enabled=not args.quiet and sys.stderr.isatty()))
    _print_summary(outcome)
    if review_mode in ("connect", "spawn") and outcome.has_review:
        _show_review(outcome, review_mode, viewer_url)
    return 0


def _print_summary(outcome) -> None:
    from w2l_mission.errors import display_path
    from w2l_mission.plan.pipeline import median_decision_ms
    from w2l_mission.plan.report import reference_line, within_budget

    result = outcome.result
    scenario, risk = result.scenario, result.chosen.risk
    lo, hi = risk.p_fail_ci95
    print(f"plan {scenario.name} with {result.label} (seed {result.seed}): surfaces {len(result.schedule)} times "
          f"on a {scenario.path_length_m / 1000:.2f} km route ({len(outcome.plan.waypoints)} mission waypoints)")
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
              f"failure budget of {100 * result.params.search.c_hat:g} % (see report.md)", file=sys.stderr)
    for other in result.baselines:
        print(f"  vs {other.policy:<14} P(failure) {100 * other.risk.p_fail:5.1f} %, "
              f"{other.risk.surfacings_mean - other.risk.arrival_fixes_mean:5.2f} planned fixes + "
              f"{other.risk.arrival_fixes_mean:4.2f} arrival fixes")
    decision = "" if result.record is None else f"median decision {median_decision_ms(result.record):.2f} ms; "
    print(f"  {decision}wrote {display_path(outcome.outdir)}/: "
          + ", ".join(outcome.written.values()) + f" in {result.timings_s['total_s']:.1f} s")


def _show_review(outcome, mode: str, viewer_url: str | None) -> None:
    """Every file is written and the plan is done, so a viewer that is not there, or cannot start, is a
    warning (connect) or a note (spawn) and exit 0: `w2l review` opens the review later. Spawn comes last,
    so that a machine without a display still gets every file and the summary first."""
    from w2l_mission.app.plan import open_review, send_review
    from w2l_mission.errors import W2LError

    try:
        if mode == "connect":
            send_review(outcome, viewer_url)
            print(f"  sent the review to the Rerun viewer at {viewer_url}")
        else:
            open_review(outcome)
    except W2LError as exc:
        print(f"{'warning' if mode == 'connect' else 'note'}: {exc}", file=sys.stderr)
