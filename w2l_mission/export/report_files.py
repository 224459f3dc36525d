"""The plan's report files: `report.json` (every figure, parameter, seed and version, as the plan layer
builds it) and `report.md` (the same for a person), each written atomically."""

from __future__ import annotations

import json
from pathlib import Path

from w2l_mission.outputs import write_text_atomic


def write_report_files(folder: Path, report: dict, markdown: str) -> tuple[Path, Path]:
    """report.json (`report`, already JSON values) and report.md (`markdown`) into `folder`."""
    folder = Path(folder)
    write_text_atomic(folder / "report.json", json.dumps(report, indent=1) + "\n")
    write_text_atomic(folder / "report.md", markdown)
    return folder / "report.json", folder / "report.md"
