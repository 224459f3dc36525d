"""`w2l review FILE.rrd`: open a saved Rerun review in the viewer (or, with --summary, list what it holds)."""

from __future__ import annotations

import argparse


def register(subparsers, help_text: str) -> None:
    parser = subparsers.add_parser(
        "review", help=help_text, description=help_text,
        epilog="The viewer needs a display; on a headless machine copy the file and run `rerun FILE.rrd`.",
    )
    parser.add_argument("file", metavar="FILE.rrd", help="a review written by `w2l plan`")
    parser.add_argument("--summary", action="store_true",
                        help="do not start the viewer; print the file's entities and their row counts")
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    # Imported here: rerun takes about half a second to import, and `w2l --help` should not pay for it.
    from w2l_mission.review.rerun_review import check_rrd, open_in_viewer, summarize_rrd

    if args.summary:
        print(summarize_rrd(check_rrd(args.file)))
        return 0
    proc = open_in_viewer(args.file)
    print(f"opened {args.file} in the Rerun viewer (pid {proc.pid})")
    return 0
