"""The study as a whole: its runs executed (or resumed) into the study folder, then its summary and figures.

    spec -> tasks (env, config, run index, seed) -> executor (in-process | process pool | dask) -> one line per
    finished run appended to results.jsonl (flushed + fsync'd) -> metrics -> summary.csv/.md, figures
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from w2l_mission.errors import check_whole, input_error
from w2l_mission.outputs import OutputSet
from w2l_mission.signals import Interrupted
from w2l_mission.sim import metrics as met
from w2l_mission.study.executors import (
    _run_dask, _run_pool, _run_serial, _scenario, connect_dask, default_jobs, run_task,
)
from w2l_mission.study.spec import (
    SCHEDULE_CONFIGS, StudySpec, Task, make_tasks, schedule_seed, study_config, study_params, task_seed,
)
from w2l_mission.study.store import (
    FORMAT, MANIFEST_NAME, OWN_FILES, RESULTS_NAME, SUMMARY_FILES, ResultsWriter, _check_resumable,
    _clear_own_files, _load_manifest, _params_json, _write_manifest, read_results, spec_from_manifest,
)
from w2l_mission.study.summary import StudyResult, interval_rows, write_outputs


@dataclass(frozen=True)
class StudyOptions:
    """How a study runs, apart from what it runs (`StudySpec`)."""

    jobs: int | None = None             # worker processes (None: every core)
    dask: str | None = None             # a dask.distributed scheduler's address, instead of local processes
    dask_timeout_s: float = 10.0
    resume: bool = False                # continue the study in the folder
    force: bool = False                 # start over in a non-empty folder
    progress: bool = True               # a progress bar on stderr
    figures: bool = True
    command: str | None = None          # the command line, for summary.md
    max_new_runs: int | None = None     # stop after that many new runs (without summary, like an interruption;
    #                                     for tests and for running a study in slices)
    log: Callable[[str], None] | None = None   # where the study's notes go (default stderr)


def run_study(spec: StudySpec, outdir: str | Path, options: StudyOptions | None = None) -> StudyResult:
    """Run (or resume) a study into `outdir` and write its summary and figures."""
    from w2l_mission.scenario import builtin_scenario

    options = options or StudyOptions()
    say = options.log or (lambda text: print(text, file=sys.stderr))
    began = time.perf_counter()
    outdir = Path(outdir)
    jobs = default_jobs() if options.jobs is None else check_whole(options.jobs, "--jobs", 1)
    scenarios = {env: builtin_scenario(env) for env in spec.envs}
    params = study_params(spec, scenarios)
    tasks = make_tasks(spec, params)
    manifest, done = _open_folder(outdir, spec, tasks, options)
    client = connect_dask(options.dask, options.dask_timeout_s) if options.dask else None
    try:
        if manifest is None:
            manifest = _new_manifest(outdir, spec, params, _schedules(spec, scenarios, params))
        session = _Session(outdir, spec, tasks, done, manifest, say, began)
        session.execute(options, jobs, client)
    finally:
        if client is not None:
            client.close()
    all_lines = [session.lines[t.key] for t in tasks if t.key in session.lines]
    result = StudyResult(outdir=outdir, spec=spec, lines=all_lines,
                         metrics=met.compute_metrics(all_lines, spec.envs, spec.configs), executed=session.executed,
                         resumed=len(done), wall_s=session.wall_s,
                         total_wall_s=sum(s["wall_s"] for s in manifest["sessions"]),
                         sessions=list(manifest["sessions"]))
    if len(all_lines) < len(tasks):
        say(f"{len(tasks) - len(all_lines)} runs still to do; continue with --resume")
        return result
    write_outputs(result, scenarios, figures=options.figures, command=options.command)
    manifest["intervals"] = interval_rows(result)
    _write_manifest(outdir, manifest)
    return result


def _open_folder(outdir: Path, spec: StudySpec, tasks, options: StudyOptions) -> tuple[dict | None, dict]:
    """(the study's manifest, the runs already done) from the folder on --resume; (None, {}) for a fresh
    study, once the folder is checked to take one."""
    manifest = _load_manifest(outdir) if options.resume and outdir.is_dir() else None
    if options.resume and manifest is not None:
        _check_resumable(outdir, spec, manifest)
        done = read_results(outdir / RESULTS_NAME, tasks)
    elif options.resume and outdir.is_dir() and any(outdir.iterdir()):
        raise input_error(outdir, None, f"--resume: this folder holds no study ({MANIFEST_NAME} is missing); "
                                        "choose the study's folder, or start over with --force")
    else:
        # A fresh study (with --resume too, when the folder is empty or absent: nothing to resume yet).
        # Only checked here; the folder is made once the study starts, so that a failure before that (no
        # Dask scheduler) leaves no empty folder behind.
        OutputSet(outdir, force=options.force, own=())
        done = {}
    for name in OWN_FILES + SUMMARY_FILES:
        if (outdir / name).is_dir():
            raise input_error(outdir / name, None, "is a folder, but the study writes a file of that name; move or "
                                                   "rename the folder")
    return manifest, done


def _schedules(spec: StudySpec, scenarios: dict, params: dict) -> dict:
    """Every environment's optimal fixed schedule, where the study flies one (planned here before any run,
    so that a mission none certifies on stops the study at once, and study.json says what was flown)."""
    flown = [name for name in spec.configs if name in SCHEDULE_CONFIGS]
    if not flown:
        return {}
    from w2l_mission.study.schedules import planned, schedule_json

    seeds = {env: schedule_seed(spec.seed, env) for env in spec.envs}
    return {env: schedule_json(planned(env, scenarios[env], params[(env, flown[0])], seeds[env])[1], seeds[env])
            for env in spec.envs}


def _new_manifest(outdir: Path, spec: StudySpec, params: dict, schedules: dict) -> dict:
    """A fresh study's folder: made, the study's own files of an earlier one cleared, study.json written."""
    outdir.mkdir(parents=True, exist_ok=True)
    _clear_own_files(outdir)
    manifest = {"format": FORMAT, "definition": spec.definition(),
                "params": {env: {name: _params_json(params[(env, name)]) for name in spec.configs}
                           for env in spec.envs},
                "sessions": []}
    if schedules:
        manifest["schedules"] = schedules
    _write_manifest(outdir, manifest)
    return manifest


class _Session:
    """One session of a study: the pending runs executed, each line appended to the results as it comes, and
    the session recorded in study.json however it ends."""

    def __init__(self, outdir: Path, spec: StudySpec, tasks, done: dict, manifest: dict, say, began: float):
        self.outdir, self.spec, self.tasks, self.done, self.manifest, self.say, self.began = \
            outdir, spec, tasks, done, manifest, say, began
        self.lines = dict(done)
        self.executed = 0
        self.wall_s = 0.0

    def execute(self, options: StudyOptions, jobs: int, client) -> None:
        pending = [t for t in self.tasks if t.key not in self.done]
        if options.max_new_runs is not None:
            pending = pending[:options.max_new_runs]
        writer = ResultsWriter(self.outdir / RESULTS_NAME)
        workers = min(jobs, len(pending))
        where = (f"Dask at {options.dask}" if client is not None else
                 (f"{workers} processes" if workers > 1 else "this process"))
        if self.done:
            self.say(f"resuming: {len(self.done)} of {len(self.tasks)} runs already in {self.outdir / RESULTS_NAME}")
        if pending:
            self.say(f"running {len(pending)} runs on {where}")
        bar = self._progress_bar() if options.progress else None

        def on_line(line: dict) -> None:
            writer.write(line)
            self.lines[(line["env"], line["config"], line["run"])] = line
            self.executed += 1
            if bar is not None:
                bar.update(1)

        envs = self.spec.envs
        try:
            if not pending:
                pass
            elif client is not None:
                _run_dask(pending, envs, client, on_line)
            elif workers > 1:
                _run_pool(pending, envs, workers, on_line)
            else:
                _run_serial(pending, envs, on_line)
        except KeyboardInterrupt as exc:
            self._interrupted(exc)
            raise
        finally:
            writer.close()
            if bar is not None:
                bar.close()
            self._record(where)

    def _progress_bar(self):
        from tqdm import tqdm

        return tqdm(total=len(self.tasks), initial=len(self.done), desc="study", unit="run", file=sys.stderr,
                    dynamic_ncols=True, mininterval=0.5 if sys.stderr.isatty() else 15.0)

    def _interrupted(self, exc: KeyboardInterrupt) -> None:
        kept = (f"{len(self.lines)} of {len(self.tasks)} runs done, each kept in {self.outdir / RESULTS_NAME}; "
                "continue with --resume")
        if isinstance(exc, Interrupted):
            exc.detail = kept        # the command's one line says it
        else:
            self.say(f"interrupted: {kept}")

    def _record(self, where: str) -> None:
        self.wall_s = wall = time.perf_counter() - self.began
        self.manifest.setdefault("sessions", []).append(
            {"started_unix": round(time.time() - wall, 3), "wall_s": round(wall, 3), "executed": self.executed,
             "executor": where, "complete": len(self.lines) == len(self.tasks)})
        _write_manifest(self.outdir, self.manifest)


def replay(outdir: str | Path, env: str, config: str, run: int, keep_particles: bool = False):
    """Re-run one run of a study folder (by its definition in study.json): the full RunRecord."""
    spec = spec_from_manifest(outdir)
    if spec is None:
        raise input_error(outdir, None, f"no study here ({MANIFEST_NAME} is missing)")
    if env not in spec.envs or config not in spec.configs or not 0 <= run < spec.runs:
        raise input_error(outdir, None, f"run ({env}, {config}, {run}) is not part of this study")
    scenario = _scenario(env)
    params = study_params(StudySpec(envs=(env,), configs=(config,), runs=1, seed=spec.seed,
                                    simulations=spec.simulations, particles=spec.particles), {env: scenario})
    seed = task_seed(spec.seed, env, config, run)
    task = Task(env, config, run, seed, study_config(config).planner, params[(env, config)],
                schedule_seed(spec.seed, env))
    return run_task(task, keep_particles=keep_particles)
