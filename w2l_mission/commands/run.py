"""`w2l run MISSION`: simulate one run of a planner along a mission (the paper's Algorithm 1).

Prints a summary (outcome, steps, where it surfaced, the cumulative collision percentage against the
budget, planning time), or with `--json` the whole run record as JSON on stdout. The planner's parameters
are the mission's (the paper's where the mission sets none), overridden by the options given here.
"""

from __future__ import annotations

import json
import math
import sys

from w2l_mission.commands._options import add_mission_argument, whole_number
from w2l_mission.errors import input_error
from w2l_mission.params import ONLINE_PLANNERS, minimum_of, planner_entry
from w2l_mission.sim.configs import CONFIGS


def register(subparsers, help_text: str) -> None:
    parser = subparsers.add_parser("run", help=help_text, description=help_text + ".")
    add_mission_argument(parser)
    parser.add_argument("--planner", default="cc-pomcp", metavar="{" + ",".join(CONFIGS) + "}",
                        help="high-level planner or named configuration, as in `w2l study` (default cc-pomcp)")
    parser.add_argument("--seed", default="0", help="random seed of the run (default 0): same seed, same run")
    parser.add_argument("--reference-seed", dest="reference_seed", default=None,
                        help="seed of the optimal fixed schedule CC-POMCP allocates its budget by, planned before "
                             "the run (default: --seed)")
    parser.add_argument("--simulations", default=None, help="tree-search simulations per decision")
    parser.add_argument("--particles", default=None, help="belief particles (and root particles of the search)")
    parser.add_argument("--depth", default=None, help="tree-search depth")
    parser.add_argument("--c-hat", dest="c_hat", default=None, type=str,
                        help="CC-POMCP's failure-probability budget, e.g. 0.1")
    parser.add_argument("--max-steps", dest="max_steps", default=None,
                        help="stop a run after this many steps (default: 4 x path length + 50)")
    parser.add_argument("--json", action="store_true", help="print the run record as JSON instead of a summary")
    parser.set_defaults(handler=handle)


# The options of this command that set a planner parameter, by field: a bad value is reported under its option.
PARAMETER_OPTIONS = {"simulations": "--simulations", "particles": "--particles", "depth": "--depth",
                     "c_hat": "--c-hat"}


def parameter_changes(args) -> dict:
    """The planner parameters the options set, each checked as a number here and by its rule in the job."""
    changes = {}
    for name in ("simulations", "particles", "depth"):
        value = whole_number(getattr(args, name), PARAMETER_OPTIONS[name], minimum_of(name))
        if value is not None:
            changes[name] = value
    if args.c_hat is not None:
        try:
            changes["c_hat"] = float(args.c_hat)
        except ValueError:
            raise input_error("--c-hat", None, f"expected a number, got {args.c_hat!r}") from None
    return changes


def summary(record, params, label: str | None = None) -> list[str]:
    lines = [f"{label or record.planner} on {record.scenario or 'mission'} (seed {record.seed}): {record.outcome}"
             + (f" ({record.failure_cause})" if record.failure_cause else "")
             + f" after {record.steps} steps, {record.localizations} localizations"]
    surfaced = record.localize_cells
    if len(surfaced):
        cells = ", ".join(f"({r},{c})" for r, c in surfaced[:12].tolist())
        lines.append(f"surfaced at {cells}" + (" ..." if len(surfaced) > 12 else ""))
    budget = f" (budget {100 * params.search.c_hat:g} %)" if (math.isfinite(params.search.c_hat)
                                                          and planner_entry(record.planner).constrained) else ""
    lines.append(f"cumulative collision percentage {record.cumulative_collision_pct:.1f} %{budget}; "
                 f"return {record.total_return:g}")
    if record.planner in ONLINE_PLANNERS and record.planning_time_s:
        times = sorted(record.planning_time_s)
        median = times[len(times) // 2]
        lines.append(f"planning {1000 * median:.2f} ms per decision (median), {1000 * times[-1]:.2f} ms max; "
                     f"{params.search.simulations} simulations, {params.belief.particles} particles, horizon "
                     f"{record.search_depth} {params.search.horizon}")
    if record.deprived_steps:
        lines.append(f"note: every particle failed at step(s) {record.deprived_steps[:10]}; the belief was reset "
                     "to the dead-reckoned cell")
    return lines


def handle(args) -> int:
    from w2l_mission.app.run import RunRequest, simulate_run

    request = RunRequest(mission=args.mission, planner=args.planner, seed=whole_number(args.seed, "--seed", 0),
                         reference_seed=whole_number(args.reference_seed, "--reference-seed", 0),
                         max_steps=whole_number(args.max_steps, "--max-steps", 1), changes=parameter_changes(args),
                         source_of=lambda key: PARAMETER_OPTIONS.get(key, key))
    outcome = simulate_run(request, note=lambda text: print(f"note: {text}", file=sys.stderr))
    if args.json:
        json.dump(outcome.record.to_json(), sys.stdout)
        sys.stdout.write("\n")
    else:
        for line in summary(outcome.record, outcome.params, args.planner):
            print(line)
    return 0
