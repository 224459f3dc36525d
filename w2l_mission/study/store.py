"""The study's files: its definition and sessions (study.json) and its results (results.jsonl), read back
and checked on --resume.

- study.json      the study's definition (environments, configurations with their parameters, runs, seed,
                  overrides) and its sessions (wall time of each); checked on --resume.
- results.jsonl   one JSON object per finished run, in completion order (`record_summary`), each written and
                  fsync'd before the next, so an interrupted study loses nothing.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from w2l_mission.errors import MissionError, OutputError, input_error
from w2l_mission.outputs import to_json_value, write_text_atomic
from w2l_mission.params import PlannerParams
from w2l_mission.sim import metrics as met
from w2l_mission.study.spec import StudySpec, Task, make_spec

RESULTS_NAME = "results.jsonl"

MANIFEST_NAME = "study.json"

FORMAT = 1
# The files the study writes (and, with --force, replaces) in its folder; nothing else there is touched.
SUMMARY_FILES = ("summary.csv", "summary.md", "localizations.csv")

OWN_FILES = (RESULTS_NAME, MANIFEST_NAME, *SUMMARY_FILES)

FIGURES_DIR = "figures"

DEFINITION_KEYS = ("envs", "configs", "runs", "seed", "overrides")


def own_figure_files() -> tuple[str, ...]:
    """Every file the study may write in figures/ (relative to the study folder): only these are replaced
    or removed there; a file of the user's in figures/ stays."""
    from w2l_mission.scenario import BUILTIN_MISSIONS
    from w2l_mission.sim.figures import FORMATS

    stems = ["failure_rates", "collision", "localizations"] + [f"heatmap_{env}" for env in BUILTIN_MISSIONS]
    return tuple(f"{FIGURES_DIR}/{stem}.{fmt}" for stem in stems for fmt in FORMATS)

# Fields of a results line that depend on the machine's speed, not on the seed.
TIMING_FIELDS = ("planning_ms", "decision_ms_median", "decision_ms_p90", "wall_s")
LINE_FIELDS = {
    "env": str, "config": str, "planner": str, "run": int, "seed": int, "outcome": str,
    "failure_cause": (str, type(None)), "steps": int, "localizations": int, "localize_cells": list,
    "cumulative_collision_pct": (int, float), "total_return": (int, float), "discounted_return": (int, float),
    "deprived_steps": int, "planning_ms": list, "decision_ms_median": (int, float, type(None)),
    "decision_ms_p90": (int, float, type(None)), "wall_s": (int, float),
}
OUTCOMES = ("goal", "failed", "timeout")


def record_summary(record, *, env: str, config: str, run: int, wall_s: float) -> dict:
    """One results line: everything the metrics need, no per-step arrays except the decision times."""
    times_ms = [round(1000.0 * t, 4) for t in record.planning_time_s]
    return {
        "env": env, "config": config, "planner": record.planner, "run": int(run), "seed": int(record.seed),
        "outcome": record.outcome, "failure_cause": record.failure_cause, "steps": int(record.steps),
        "localizations": int(record.localizations),
        "localize_cells": [[int(r), int(c)] for r, c in record.localize_cells.tolist()],
        "cumulative_collision_pct": float(record.cumulative_collision_pct),
        "total_return": float(record.total_return), "discounted_return": float(record.discounted_return),
        "deprived_steps": len(record.deprived_steps),
        "planning_ms": times_ms,
        "decision_ms_median": float(np.median(times_ms)) if times_ms else None,
        "decision_ms_p90": float(np.percentile(times_ms, 90)) if times_ms else None,
        "wall_s": round(float(wall_s), 6),
    }


def without_timing(line: dict) -> dict:
    """A results line without the fields that depend on the machine's speed."""
    return {k: v for k, v in line.items() if k not in TIMING_FIELDS}


def _corrupt(path: Path, number: int, message: str) -> MissionError:
    return input_error(path, f"line {number}", f"{message}; the results file is left as it is: repair or delete "
                                               "that line and --resume again, or start over with --force")


def read_results(path: str | Path, tasks: Sequence[Task] | None = None) -> dict[tuple[str, str, int], dict]:
    """The lines of a results file, keyed by (env, config, run). Any line that is not a complete, valid run
    summary of this study (given `tasks`) raises a MissionError naming its line number."""
    path = Path(path)
    if not path.exists():
        return {}
    expected = {t.key: t for t in tasks} if tasks is not None else None
    data = path.read_bytes()
    chunks = data.split(b"\n")
    done: dict[tuple[str, str, int], dict] = {}
    for number, raw in enumerate(chunks, 1):
        last = number == len(chunks)
        if last and raw == b"":
            break  # the file ends with a newline, as every complete line does
        if last:
            raise _corrupt(path, number, "incomplete line (no newline at the end: a write was interrupted)")
        try:
            line = json.loads(raw.decode("utf-8"))
        except (UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise _corrupt(path, number, f"not valid JSON ({exc})") from None
        if not isinstance(line, dict):
            raise _corrupt(path, number, "not a JSON object")
        for key, kind in LINE_FIELDS.items():
            if key not in line:
                raise _corrupt(path, number, f"missing field {key!r}")
            value = line[key]
            if not isinstance(value, kind) or (isinstance(value, bool) and kind is not bool):
                raise _corrupt(path, number, f"field {key!r} has the wrong type ({type(value).__name__})")
        for key, kind in LINE_FIELDS.items():
            # JSON's NaN/Infinity are not valid JSON, but Python's reader takes them: a NaN would show in
            # the summary as "collision nan %".
            if kind in ((int, float), (int, float, type(None))) and isinstance(line[key], float) \
                    and not math.isfinite(line[key]):
                raise _corrupt(path, number, f"field {key!r} is {line[key]}, not a finite number")
        if line["outcome"] not in OUTCOMES:
            raise _corrupt(path, number, f"unknown outcome {line['outcome']!r}")
        if line["outcome"] == "failed" and line["failure_cause"] not in met.CAUSES:
            raise _corrupt(path, number, f"unknown failure cause {line['failure_cause']!r}")
        key = (line["env"], line["config"], line["run"])
        if key in done:
            raise _corrupt(path, number, f"run {key} appears twice")
        if expected is not None:
            task = expected.get(key)
            if task is None:
                raise _corrupt(path, number, f"run {key} is not part of this study")
            if line["seed"] != task.seed or line["planner"] != task.planner:
                raise _corrupt(path, number, f"run {key} has seed {line['seed']} / planner {line['planner']!r}, "
                                             f"the study's are {task.seed} / {task.planner!r}")
        done[key] = line
    return done


class ResultsWriter:
    """Appends one line per finished run; each is written and fsync'd before the next, so an interrupted
    study loses at most the runs in flight, never a written line."""

    def __init__(self, path: Path):
        self.path = path
        self._fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o666)
        self.lines = 0

    def write(self, line: dict) -> None:
        # One write of a whole line: a kill can only leave an incomplete *last* line, which read_results
        # reports rather than skips. A write that fails (disk full) is undone, so the file never ends
        # mid-line and --resume continues from the last whole run.
        data = (json.dumps(line, separators=(",", ":"), allow_nan=False) + "\n").encode("utf-8")
        size = os.fstat(self._fd).st_size
        try:
            view = memoryview(data)
            while view:
                view = view[os.write(self._fd, view):]
            os.fsync(self._fd)
        except OSError as exc:
            with contextlib.suppress(OSError):
                os.ftruncate(self._fd, size)
            raise OutputError(f"{self.path}: cannot append the run ({exc.strerror or exc}); every run finished "
                              "before it is kept in the file; free space and continue with --resume") from None
        self.lines += 1

    def close(self) -> None:
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None


def _load_manifest(outdir: Path) -> dict | None:
    path = outdir / MANIFEST_NAME
    if not path.exists():
        return None
    try:
        manifest = json.loads(path.read_text(encoding="utf-8"))
        if not isinstance(manifest, dict) or not isinstance(manifest.get("definition"), dict):
            raise ValueError("no 'definition' table")
        missing = [k for k in DEFINITION_KEYS if k not in manifest["definition"]]
        if missing:
            raise ValueError(f"its definition lacks {', '.join(repr(k) for k in missing)}")
        if not isinstance(manifest["definition"]["overrides"], dict):
            raise ValueError("its definition's 'overrides' is not a table")
        if not isinstance(manifest.get("sessions", []), list):
            raise ValueError("its 'sessions' is not a list")
    except (ValueError, UnicodeDecodeError, OSError) as exc:
        raise input_error(path, None, f"not a readable study manifest ({exc}); start over with --force") from None
    return manifest


# The study.json key of each option `make_spec` names in its errors.
MANIFEST_KEYS = {"--envs": "envs", "--planners": "configs", "--runs": "runs", "--seed": "seed",
                 "--simulations": "overrides.simulations", "--particles": "overrides.particles"}


def spec_from_manifest(outdir: str | Path) -> StudySpec | None:
    """The spec a study folder was started with (None if it holds no study)."""
    manifest = _load_manifest(Path(outdir))
    if manifest is None:
        return None
    d = manifest["definition"]
    try:
        if not isinstance(d["envs"], list) or not isinstance(d["configs"], (dict, list)):
            raise input_error(None, None, "definition.envs must be a list and definition.configs a table")
        return make_spec(d["envs"], list(d["configs"]), d["runs"], d["seed"], d["overrides"].get("simulations"),
                         d["overrides"].get("particles"))
    except MissionError as exc:
        # make_spec names the command-line option; here the value came from the study's own record.
        key = MANIFEST_KEYS.get(exc.source)
        text = f"definition.{key}: {exc.detail}" if key else str(exc)
        raise input_error(Path(outdir) / MANIFEST_NAME, None,
                          f"{text}; the study's record is damaged: start over with --force") from None


def _check_resumable(outdir: Path, spec: StudySpec, manifest: dict) -> None:
    stored = manifest["definition"]
    current = json.loads(json.dumps(spec.definition()))
    for key in current:
        if stored.get(key) != current[key]:
            raise input_error(outdir / MANIFEST_NAME, key,
                              f"the study in this folder was started with {key} = {json.dumps(stored.get(key))}, "
                              f"not {json.dumps(current[key])}; resume with the same options (or omit them), "
                              "or start over with --force")


def _clear_own_files(outdir: Path) -> None:
    """--force: remove the study's own files, and only those (a note of the user's in figures/ stays)."""
    for name in OWN_FILES + own_figure_files():
        if (outdir / name).is_file() or (outdir / name).is_symlink():
            (outdir / name).unlink()
    with contextlib.suppress(OSError):
        (outdir / FIGURES_DIR).rmdir()   # only if the study's were all it held


def _write_manifest(outdir: Path, manifest: dict) -> None:
    try:
        write_text_atomic(outdir / MANIFEST_NAME, json.dumps(manifest, indent=2) + "\n")
    except OSError as exc:
        raise OutputError(f"{outdir / MANIFEST_NAME}: cannot write ({exc.strerror or exc}); every finished run "
                          f"is kept in {outdir / RESULTS_NAME}; free space and continue with --resume") from None


def _params_json(params: PlannerParams) -> dict:
    return to_json_value(params.flat(), nonfinite="string")
