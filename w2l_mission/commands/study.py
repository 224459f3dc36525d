"""`w2l study -o OUTDIR`: the planner comparison study (docs/DESIGN.md, "Metrics") over environments and configurations.

    w2l study -o study/                                   # the paper's: 6 planners x 4 environments x 100 runs
    w2l study --envs stt stt-chart --runs 300 -o product/ # the product's, on real-map missions in metres
    w2l study --envs tunnel --planners cc-pomcp pomcp --runs 20 --simulations 500 -o quick/
    w2l study --resume -o study/                           # continue an interrupted study
    w2l study --dask tcp://scheduler:8786 -o study/        # on an existing Dask cluster

Each finished run is appended to OUTDIR/results.jsonl at once, so an interrupted study loses nothing and
--resume continues it (with the options it was started with, read from OUTDIR/study.json). The summary
(summary.csv, summary.md) and figures are written when every run is done. Any run can be replayed on its own
with the `w2l run` command printed at the end (and in summary.md).
"""

from __future__ import annotations

import shlex
import sys

from w2l_mission.commands._options import whole_number
from w2l_mission.errors import input_error
from w2l_mission.params import minimum_of
from w2l_mission.sim.configs import STUDY_CONFIGS
from w2l_mission.study.spec import PRODUCT_CONFIGS


def _names(values):
    """`--envs a b` and `--envs a,b` both work."""
    if values is None:
        return None
    return [part for value in values for part in value.split(",") if part]


def register(subparsers, help_text: str) -> None:
    parser = subparsers.add_parser("study", help=help_text, description=help_text + ".")
    parser.add_argument("-o", "--output", default=None, metavar="OUTDIR", help="study folder (created; required)")
    parser.add_argument("--envs", nargs="+", default=None, metavar="ENV",
                        help="environments, each a bundled mission by its name, run in its own model (default: "
                             "training training-nolanes tunnel stt-paper, the paper's; e.g. reef, the held-out map; "
                             "stt, stt-chart, stt-west, stt-traffic, the real-map missions in metres)")
    parser.add_argument("--planners", nargs="+", default=None, metavar="CONFIG",
                        help=f"planner configurations (default: {' '.join(STUDY_CONFIGS)}; where every environment "
                             f"is in the metric model {' '.join(PRODUCT_CONFIGS)}; --list-planners shows them all)")
    parser.add_argument("--runs", default=None, help="runs per environment and planner (default 100)")
    parser.add_argument("--seed", default=None, help="study seed (default 0); every run's seed derives from it")
    parser.add_argument("--simulations", default=None, help="override every planner's simulations per decision")
    parser.add_argument("--particles", default=None, help="override every planner's particles")
    parser.add_argument("--jobs", default=None, help="parallel worker processes (default: every core)")
    parser.add_argument("--dask", default=None, metavar="ADDRESS",
                        help="run on an existing dask.distributed scheduler (e.g. tcp://host:8786)")
    parser.add_argument("--dask-timeout", dest="dask_timeout", default="10",
                        help="seconds to wait for the Dask scheduler (default 10)")
    parser.add_argument("--resume", action="store_true", help="continue the study in OUTDIR")
    parser.add_argument("--force", action="store_true", help="start over in a non-empty OUTDIR (replaces the study's files)")
    parser.add_argument("--no-figures", dest="figures", action="store_false", help="skip the figures")
    parser.add_argument("--no-progress", dest="progress", action="store_false", help="no progress bar")
    parser.add_argument("--list-planners", dest="list_planners", action="store_true",
                        help="list the planner configurations and exit")
    parser.set_defaults(handler=handle)


def handle(args) -> int:
    from w2l_mission.sim.configs import CONFIGS
    from w2l_mission.app.study import StudyRequest, run_study_job
    from w2l_mission.study import StudyOptions, replay_command
    from w2l_mission.study.spec import SCHEDULE_CONFIGS
    from w2l_mission.study.summary import interval_rows

    if args.list_planners:
        for name, config in {**CONFIGS, **SCHEDULE_CONFIGS}.items():
            overrides = ", ".join(f"{k}={v!r}" for k, v in config.overrides.items())
            print(f"{name:14s} {config.planner:9s} {config.description}" + (f" [{overrides}]" if overrides else ""))
        return 0
    if args.output is None:
        raise input_error("-o/--output", None, "give the study folder, e.g. -o study/")
    if args.resume and args.force:
        raise input_error("--resume", None, "--resume continues a study, --force starts it over: give one")
    given = {"envs": _names(args.envs), "configs": _names(args.planners), "runs": whole_number(args.runs, "--runs", 1),
             "seed": whole_number(args.seed, "--seed", 0), "simulations": whole_number(args.simulations, "--simulations", minimum_of("simulations")),
             "particles": whole_number(args.particles, "--particles", minimum_of("particles"))}
    jobs = whole_number(args.jobs, "--jobs", 1)
    try:
        timeout = float(args.dask_timeout)
    except ValueError:
        raise input_error("--dask-timeout", None, f"expected seconds, got {args.dask_timeout!r}") from None
    if not timeout > 0:
        raise input_error("--dask-timeout", None, f"must be > 0, got {args.dask_timeout}")

    command = "w2l study " + " ".join(shlex.quote(a) for a in sys.argv[2:]) if sys.argv[1:2] == ["study"] else None
    options = StudyOptions(jobs=jobs, dask=args.dask, dask_timeout_s=timeout, resume=args.resume, force=args.force,
                           progress=args.progress, figures=args.figures, command=command)
    outcome = run_study_job(StudyRequest(output=args.output, **given, options=options))
    if not outcome.complete:
        return 1
    result, spec = outcome.result, outcome.result.spec
    print(f"study: {len(result.lines)} runs ({result.executed} now, {result.resumed} resumed) in "
          f"{result.wall_s:.1f} s; summary in {result.outdir / 'summary.md'}")
    print("  (95 % intervals: failure Wilson, fixes Student t)")
    for m, row in zip(result.metrics, interval_rows(result)):
        (f_lo, f_hi), (lo, hi) = row["failure_ci95"], row["fixes_ci95"]
        print(f"  {m.env:17s} {m.config:14s} success {100 * m.success_rate:5.1f} %  failure {100 * m.failure_rate:5.1f} % "
              f"[{100 * f_lo:4.1f}, {100 * f_hi:4.1f}]  fixes {m.localizations_mean:5.2f} [{lo:5.2f}, {hi:5.2f}]  "
              f"collision {m.collision_pct_mean:6.1f} %")
    if result.lines:
        runnable = [line for line in result.lines if line["config"] not in SCHEDULE_CONFIGS] or result.lines
        print(f"replay a run, e.g.: {replay_command(runnable[0], spec, result.outdir)}")
    return 0
