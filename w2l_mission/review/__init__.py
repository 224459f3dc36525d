"""Review of a plan or a simulated run: a Rerun recording (`.rrd`) and a way to open it (docs/DESIGN.md, "Review")."""

from w2l_mission.review.rerun_review import (
    DEFAULT_VIEWER_URL,
    REVIEW_MODES,
    check_rrd,
    open_in_viewer,
    parse_rerun_option,
    publish_review,
    send_to_viewer,
    write_review,
)

__all__ = ["DEFAULT_VIEWER_URL", "REVIEW_MODES", "check_rrd", "open_in_viewer", "parse_rerun_option",
           "publish_review", "send_to_viewer", "write_review"]
