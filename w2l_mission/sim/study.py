"""The study (docs/DESIGN.md §6, issue 5): many runs of each planner configuration in each environment.

    spec -> tasks (env, config, run index, seed) -> executor (in-process | process pool | dask) -> one line per
    finished run appended to results.jsonl (flushed + fsync'd) -> metrics -> summary.csv/.md, figures

Reproducibility: the seed of a run is a pure function of (study seed, environment, configuration, run index)
through numpy's SeedSequence, with names hashed by zlib.crc32 (stable across processes and Python versions,
unlike hash()). A run is independent of which process runs it and in what order, so a local study, a resumed
one and one on a Dask cluster write the same lines (up to the timing fields), and any run can be replayed on
its own with `w2l run ENV --planner P --seed SEED` (see `replay_command`).

Files in the study folder:
- study.json      the study's definition (environments, configurations with their parameters, runs, seed,
                  overrides) and its sessions (wall time of each); checked on --resume.
- results.jsonl   one JSON object per finished run, in completion order (`record_summary`).
- summary.csv, summary.md, localizations.csv, figures/  derived from results.jsonl; rewritten at the end.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import signal
import sys
import time
import zlib
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from w2l_mission.constants import THRESHOLD_PCT
from w2l_mission.errors import OutputError, W2LError, check_whole, input_error
from w2l_mission import signals
from w2l_mission.signals import Interrupted
from w2l_mission.outputs import OutputSet, pid_alive, to_json_value, write_text_atomic
from w2l_mission.params import PlannerParams
from w2l_mission.sim import metrics as met
from w2l_mission.sim.configs import STUDY_CONFIGS, get_config, scenario_params

# The paper's study: its ENV-STT is the St. Thomas map in the paper's cell model, the bundled mission stt-paper.
# An environment is a bundled mission by its own name, run in its own model: `stt` is the product's mission,
# planned in metres.
DEFAULT_ENVS = ("training", "training-nolanes", "tunnel", "stt-paper")
DEFAULT_CONFIGS = STUDY_CONFIGS
DEFAULT_RUNS = 100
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


# --- the study's definition -------------------------------------------------------------------------------


@dataclass(frozen=True)
class StudySpec:
    """What a study runs. `simulations`/`particles` override every configuration's (None = keep)."""

    envs: tuple[str, ...] = DEFAULT_ENVS
    configs: tuple[str, ...] = DEFAULT_CONFIGS
    runs: int = DEFAULT_RUNS
    seed: int = 0
    simulations: int | None = None
    particles: int | None = None

    def definition(self) -> dict:
        """The JSON-able definition stored in study.json and compared on resume."""
        return {"envs": list(self.envs), "configs": {c: get_config(c).to_json() for c in self.configs},
                "runs": self.runs, "seed": self.seed,
                "overrides": {"simulations": self.simulations, "particles": self.particles}}


def make_spec(envs: Iterable[str] | None = None, configs: Iterable[str] | None = None, runs: int = DEFAULT_RUNS,
              seed: int = 0, simulations: int | None = None, particles: int | None = None) -> StudySpec:
    """A checked `StudySpec`: known environments and configurations, no duplicates, runs >= 1."""
    from w2l_mission.scenario import BUILTIN_MISSIONS

    envs = tuple(DEFAULT_ENVS if envs is None else envs)
    configs = tuple(DEFAULT_CONFIGS if configs is None else configs)
    if not envs:
        raise input_error("--envs", None, "give at least one environment")
    if not configs:
        raise input_error("--planners", None, "give at least one planner configuration")
    for env in envs:
        if env not in BUILTIN_MISSIONS:
            raise input_error("--envs", None, f"unknown environment {env!r}; choose from {', '.join(BUILTIN_MISSIONS)}")
    for name in configs:
        get_config(name)
    for option, values in (("--envs", envs), ("--planners", configs)):
        repeated = sorted({v for v in values if values.count(v) > 1})
        if repeated:
            raise input_error(option, None, f"{', '.join(repeated)} given more than once")
    return StudySpec(envs=envs, configs=configs, runs=check_whole(runs, "--runs", 1), seed=check_whole(seed, "--seed", 0),
                     simulations=None if simulations is None else check_whole(simulations, "--simulations", 1),
                     particles=None if particles is None else check_whole(particles, "--particles", 1))


def run_seed(seed: int, env: str, config: str, run: int) -> int:
    """The seed of one run: a 63-bit int (what `w2l run --seed` takes) from (seed, env, config, run)."""
    entropy = [int(seed), zlib.crc32(env.encode("utf-8")), zlib.crc32(config.encode("utf-8")), int(run)]
    hi, lo = np.random.SeedSequence(entropy).generate_state(2, np.uint32)
    return ((int(hi) << 32) | int(lo)) >> 1


@dataclass(frozen=True)
class Task:
    env: str
    config: str
    run: int
    seed: int
    planner: str
    params: PlannerParams

    @property
    def key(self) -> tuple[str, str, int]:
        return self.env, self.config, self.run


def study_params(spec: StudySpec, scenarios: dict) -> dict[tuple[str, str], PlannerParams]:
    """The parameters of every (env, config): the mission's for the base planner, the configuration's
    overrides, then the study's (checked, so a bad value stops the study before any run)."""
    return {(env, name): scenario_params(scenarios[env], name, simulations=spec.simulations,
                                         particles=spec.particles)[1]
            for env in spec.envs for name in spec.configs}


def make_tasks(spec: StudySpec, params: dict[tuple[str, str], PlannerParams]) -> list[Task]:
    """Every run of the study, interleaved by run index so that a partial study covers every cell evenly
    and the progress bar's estimate is representative from the start."""
    return [Task(env, name, run, run_seed(spec.seed, env, name, run), get_config(name).planner, params[(env, name)])
            for run in range(spec.runs) for env in spec.envs for name in spec.configs]


# --- one run, in whatever process executes it -------------------------------------------------------------

_SCENARIOS: dict = {}


def _scenario(env: str):
    """The environment's scenario, built once per process (workers keep it between tasks)."""
    scenario = _SCENARIOS.get(env)
    if scenario is None:
        from w2l_mission.scenario import builtin_scenario

        scenario = _SCENARIOS[env] = builtin_scenario(env)
    return scenario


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


def execute(task: Task) -> dict:
    """Run one task (top-level so that process pools and Dask can ship it by reference)."""
    from w2l_mission.sim.run import run_scenario

    began = time.perf_counter()
    record = run_scenario(_scenario(task.env), task.planner, seed=task.seed, params=task.params)
    return record_summary(record, env=task.env, config=task.config, run=task.run,
                          wall_s=time.perf_counter() - began)


def warm_up(envs: Sequence[str] = ("training",)) -> float:
    """Load (or compile, on an empty numba cache) the compiled code and build the scenarios, once per
    process, so that the first real runs are not charged for it. Returns the seconds it took."""
    from w2l_mission.params import default_params
    from w2l_mission.sim.run import run_scenario

    began = time.perf_counter()
    envs = tuple(envs) or ("training",)
    for env in envs:
        _scenario(env)
    # Two steps of each kind of planner with tiny searches: the compiled code is shape-generic, so this
    # loads every specialization the study uses. Each run reseeds, so this does not touch later runs.
    for planner in ("cc-pomcp", "pomcp", "m1"):
        params = default_params(planner).with_changes(simulations=8, particles=8)
        run_scenario(_scenario(envs[0]), planner, seed=0, params=params, max_steps=2)
    return time.perf_counter() - began


def _end_with(study_pid: int) -> None:
    """End this worker when the study's process ends, even by SIGKILL (it could not stop its pool then): no
    orphan keeps computing under PID 1. Its parent, the forkserver, is no help: it lives as long as any worker
    does. A daemon thread waits on a pidfd of the study's process (the compiled loops release the GIL)."""
    import select
    import threading

    try:
        pidfd = os.pidfd_open(study_pid)
    except (AttributeError, OSError):    # not Linux >= 5.3, or it is gone already
        if not pid_alive(study_pid):
            os._exit(1)
        return

    def wait_then_exit() -> None:
        select.select([pidfd], [], [])
        os._exit(1)

    threading.Thread(target=wait_then_exit, name="w2l-end-with-study", daemon=True).start()


def _worker_init(envs: Sequence[str], study_pid: int | None = None) -> None:
    # A Ctrl-C reaches the whole process group: the study's process alone answers it (docs/DESIGN.md,
    # "Signals and faults": it kills the workers, keeps the finished lines and says how to resume) instead of
    # every worker printing a traceback. SIGTERM and SIGHUP come from that process (or the system) as the end.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if study_pid is not None:
        _end_with(study_pid)
    warm_up(envs)


# --- the results file -------------------------------------------------------------------------------------


def _corrupt(path: Path, number: int, message: str) -> W2LError:
    return W2LError(f"{path}: line {number}: {message}; the results file is left as it is: repair or delete "
                    "that line and --resume again, or start over with --force")


def read_results(path: str | Path, tasks: Sequence[Task] | None = None) -> dict[tuple[str, str, int], dict]:
    """The lines of a results file, keyed by (env, config, run). Any line that is not a complete, valid run
    summary of this study (given `tasks`) raises W2LError naming its line number."""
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


# --- executors ---------------------------------------------------------------------------------------------


def default_jobs() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:
        return max(1, os.cpu_count() or 1)


def _mp_context():
    import multiprocessing as mp

    # Not fork: the parent has numba (and maybe its threading layer) initialized; forking a process with
    # threads is unsafe. forkserver forks from a clean server process (cheap); spawn elsewhere.
    methods = mp.get_all_start_methods()
    return mp.get_context("forkserver" if "forkserver" in methods else "spawn")


def _run_serial(tasks, envs, on_line):
    warm_up(envs)
    for task in tasks:
        on_line(execute(task))


def _run_pool(tasks, envs, jobs, on_line):
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

    pool = ProcessPoolExecutor(max_workers=jobs, mp_context=_mp_context(), initializer=_worker_init,
                               initargs=(tuple(envs), os.getpid()))
    try:
        # The submissions start the workers: a signal is held until each has its process (one cut off half
        # way through its start is no pool's to kill, and prints a traceback when its semaphores vanish).
        with signals.deferred():
            pending = {pool.submit(execute, task) for task in tasks}
        while pending:
            finished, pending = wait(pending, return_when=FIRST_COMPLETED)
            for future in finished:
                on_line(future.result())
    except BaseException:
        _kill_pool(pool)
        raise
    pool.shutdown(wait=True)


def _kill_pool(pool) -> None:
    """Stop a pool now: its workers are killed (a run in flight would otherwise finish first, minutes on a
    large study, and keep the process from exiting), then it is shut down, so its queues and their
    semaphores are released (no 'leaked semaphore' warning at exit)."""
    for process in list((getattr(pool, "_processes", None) or {}).values()):
        with contextlib.suppress(Exception):
            process.kill()
    pool.shutdown(wait=True, cancel_futures=True)


def connect_dask(address: str, timeout_s: float = 10.0):
    """A `distributed.Client` for an existing scheduler, or a one-line W2LError within `timeout_s`.

    The address is first asked who it is, on a connection of our own bounded by `timeout_s` as a whole: a
    `Client` pointed at something else (a web server that never answers, one that sends a banner, which
    Dask reads as a frame length of exabytes) hangs, fails with a MemoryError, and then prints a traceback
    from its `__del__`. Only a scheduler that answered gets a Client."""
    try:
        from distributed import Client
    except ImportError:
        raise input_error("--dask", None, "dask.distributed is not installed; pip install 'w2l-mission[dask]'") from None

    def refused(reason: str) -> W2LError:
        return input_error("--dask", None, f"cannot reach a Dask scheduler at {address!r} within {timeout_s:g} s "
                                           f"({reason}); check the address (e.g. tcp://host:8786)")

    began = time.monotonic()
    _ask_scheduler(address, timeout_s, refused)
    left = max(timeout_s - (time.monotonic() - began), 1.0)
    try:
        return Client(address, timeout=f"{left}s", set_as_default=False)
    except (OSError, TimeoutError, ValueError) as exc:
        raise refused(_first_line(exc)) from None


def _first_line(exc: BaseException) -> str:
    return str(exc).splitlines()[0] if str(exc) else type(exc).__name__


def _ask_scheduler(address: str, timeout_s: float, refused) -> None:
    """Connect to `address` and ask its identity, all within `timeout_s`; raise `refused(reason)` unless a Dask
    scheduler answered."""
    import asyncio
    import logging

    from distributed.comm import connect

    async def identity():
        comm = await connect(address, timeout=timeout_s)
        try:
            await comm.write({"op": "identity", "reply": True})
            return await comm.read()
        finally:
            comm.abort()

    # distributed logs each failed try at WARNING/ERROR before raising: the one line below says it.
    quiet = [logging.getLogger(name) for name in ("distributed", "distributed.comm", "tornado")]
    levels = [log.level for log in quiet]
    for log in quiet:
        log.setLevel(logging.CRITICAL)
    try:
        reply = asyncio.run(asyncio.wait_for(identity(), timeout_s))
    except (asyncio.TimeoutError, TimeoutError):
        raise refused("no answer") from None
    except ValueError as exc:
        raise refused(_first_line(exc)) from None
    except OSError as exc:
        raise refused(_first_line(exc)) from None
    except Exception:   # noqa: BLE001 - whatever a server that is not Dask's makes the reader raise (MemoryError too)
        raise refused("something answered, but not in Dask's protocol") from None
    finally:
        for log, level in zip(quiet, levels):
            log.setLevel(level)
    if not isinstance(reply, dict) or reply.get("type") != "Scheduler":
        kind = reply.get("type") if isinstance(reply, dict) else type(reply).__name__
        raise refused(f"it answered, but as {kind!r}, not as a Dask scheduler")


def _run_dask(tasks, envs, client, on_line):
    from distributed import as_completed

    try:
        client.run(warm_up, tuple(envs))  # every worker compiles/loads once, up front
    except Exception:  # noqa: BLE001 - a worker that cannot warm up will fail its first task with the reason
        pass
    # pure=False: two tasks never share a result by argument hashing; each run is executed.
    futures = client.map(execute, tasks, pure=False)
    try:
        # loop=: the client is not the process's default (set_as_default=False, so a study never hijacks
        # a user's own client), and as_completed would otherwise look for a default one.
        for future in as_completed(futures, loop=client.loop):
            on_line(future.result())
    except BaseException:
        client.cancel(futures)
        raise


# --- the study --------------------------------------------------------------------------------------------


@dataclass
class StudyResult:
    outdir: Path
    spec: StudySpec
    lines: list[dict]
    metrics: list[met.CellMetrics]
    executed: int              # runs executed in this session
    resumed: int               # runs found in the results file
    wall_s: float              # this session
    total_wall_s: float        # every session of this study
    figures: list[Path] = field(default_factory=list)
    sessions: list[dict] = field(default_factory=list)   # from study.json: wall_s, executed, executor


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


def spec_from_manifest(outdir: str | Path) -> StudySpec | None:
    """The spec a study folder was started with (None if it holds no study)."""
    manifest = _load_manifest(Path(outdir))
    if manifest is None:
        return None
    d = manifest["definition"]
    try:
        if not isinstance(d["envs"], list) or not isinstance(d["configs"], (dict, list)):
            raise W2LError("definition.envs must be a list and definition.configs a table")
        return make_spec(d["envs"], list(d["configs"]), d["runs"], d["seed"], d["overrides"].get("simulations"),
                         d["overrides"].get("particles"))
    except W2LError as exc:
        # make_spec names the command-line option; here the value came from the study's own record.
        text = str(exc)
        for option, key in (("--envs", "envs"), ("--planners", "configs"), ("--runs", "runs"), ("--seed", "seed"),
                            ("--simulations", "overrides.simulations"), ("--particles", "overrides.particles")):
            if text.startswith(option + ": "):
                text = f"definition.{key}: " + text[len(option) + 2:]
                break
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


def run_study(spec: StudySpec, outdir: str | Path, *, jobs: int | None = None, dask: str | None = None,
              dask_timeout_s: float = 10.0, resume: bool = False, force: bool = False, progress: bool = True,
              figures: bool = True, command: str | None = None, max_new_runs: int | None = None,
              log: Callable[[str], None] | None = None) -> StudyResult:
    """Run (or resume) a study into `outdir` and write its summary and figures.

    `max_new_runs` stops after that many new runs (without summary, like an interruption; for tests and
    for running a study in slices)."""
    from w2l_mission.scenario import builtin_scenario

    say = log or (lambda text: print(text, file=sys.stderr))
    began = time.perf_counter()
    outdir = Path(outdir)
    jobs = default_jobs() if jobs is None else check_whole(jobs, "--jobs", 1)

    scenarios = {env: builtin_scenario(env) for env in spec.envs}
    params = study_params(spec, scenarios)
    tasks = make_tasks(spec, params)

    manifest = _load_manifest(outdir) if resume and outdir.is_dir() else None
    if resume and manifest is not None:
        _check_resumable(outdir, spec, manifest)
        done = read_results(outdir / RESULTS_NAME, tasks)
    elif resume and outdir.is_dir() and any(outdir.iterdir()):
        raise input_error(outdir, None, f"--resume: this folder holds no study ({MANIFEST_NAME} is missing); "
                                        "choose the study's folder, or start over with --force")
    else:
        # A fresh study (with --resume too, when the folder is empty or absent: nothing to resume yet).
        # Only checked here; the folder is made once the study starts, so that a failure before that (no
        # Dask scheduler) leaves no empty folder behind.
        OutputSet(outdir, force=force, own=())
        done = {}
    for name in OWN_FILES + SUMMARY_FILES:
        if (outdir / name).is_dir():
            raise input_error(outdir / name, None, "is a folder, but the study writes a file of that name; move or "
                                                   "rename the folder")
    client = connect_dask(dask, dask_timeout_s) if dask else None

    try:
        if manifest is None:
            outdir.mkdir(parents=True, exist_ok=True)
            _clear_own_files(outdir)
            manifest = {"format": FORMAT, "definition": spec.definition(),
                        "params": {env: {name: _params_json(params[(env, name)]) for name in spec.configs}
                                   for env in spec.envs},
                        "sessions": []}
            _write_manifest(outdir, manifest)

        pending = [t for t in tasks if t.key not in done]
        if max_new_runs is not None:
            pending = pending[:max_new_runs]
        lines = dict(done)
        executed = 0
        writer = ResultsWriter(outdir / RESULTS_NAME)
        workers = min(jobs, len(pending))
        where = f"Dask at {dask}" if client is not None else (f"{workers} processes" if workers > 1 else "this process")
        if done:
            say(f"resuming: {len(done)} of {len(tasks)} runs already in {outdir / RESULTS_NAME}")
        if pending:
            say(f"running {len(pending)} runs on {where}")
        bar = None
        if progress:
            from tqdm import tqdm

            bar = tqdm(total=len(tasks), initial=len(done), desc="study", unit="run", file=sys.stderr,
                       dynamic_ncols=True, mininterval=0.5 if sys.stderr.isatty() else 15.0)

        def on_line(line: dict) -> None:
            nonlocal executed
            writer.write(line)
            lines[(line["env"], line["config"], line["run"])] = line
            executed += 1
            if bar is not None:
                bar.update(1)

        try:
            if not pending:
                pass
            elif client is not None:
                _run_dask(pending, spec.envs, client, on_line)
            elif workers > 1:
                _run_pool(pending, spec.envs, workers, on_line)
            else:
                _run_serial(pending, spec.envs, on_line)
        except KeyboardInterrupt as exc:
            kept = (f"{len(lines)} of {len(tasks)} runs done, each kept in {outdir / RESULTS_NAME}; continue "
                    "with --resume")
            if isinstance(exc, Interrupted):
                exc.detail = kept        # the command's one line says it
            else:
                say(f"interrupted: {kept}")
            raise
        finally:
            writer.close()
            if bar is not None:
                bar.close()
            wall = time.perf_counter() - began
            manifest.setdefault("sessions", []).append(
                {"started_unix": round(time.time() - wall, 3), "wall_s": round(wall, 3), "executed": executed,
                 "executor": where, "complete": len(lines) == len(tasks)})
            _write_manifest(outdir, manifest)
    finally:
        if client is not None:
            client.close()

    all_lines = [lines[t.key] for t in tasks if t.key in lines]
    metrics = met.compute_metrics(all_lines, spec.envs, spec.configs)
    total_wall = sum(s["wall_s"] for s in manifest["sessions"])
    result = StudyResult(outdir=outdir, spec=spec, lines=all_lines, metrics=metrics, executed=executed,
                         resumed=len(done), wall_s=wall, total_wall_s=total_wall,
                         sessions=list(manifest["sessions"]))
    if len(all_lines) < len(tasks):
        say(f"{len(tasks) - len(all_lines)} runs still to do; continue with --resume")
        return result
    # The summary and figures are one set: written in a staging folder and moved in together, so the
    # folder never holds a new summary beside the previous figures.
    own = SUMMARY_FILES + (own_figure_files() if figures else ())
    with OutputSet(outdir, force=True, own=own) as folder:
        write_summary(result, command=command, folder=folder)
        if figures:
            from w2l_mission.sim.figures import write_figures

            written = write_figures(metrics, scenarios, folder / FIGURES_DIR)
    if figures:
        result.figures = [outdir / path.relative_to(folder) for path in written]
    return result


# --- replay ------------------------------------------------------------------------------------------------


def replay_command(line: dict, spec: StudySpec) -> str:
    """A shell command that replays the run of a results line on its own, giving the same record."""
    extra = "".join(f" --{k} {v}" for k, v in (("simulations", spec.simulations), ("particles", spec.particles))
                    if v is not None)
    return f"w2l run {line['env']} --planner {line['config']} --seed {line['seed']}{extra}"


def replay(outdir: str | Path, env: str, config: str, run: int, keep_particles: bool = False):
    """Re-run one run of a study folder (by its definition in study.json): the full RunRecord."""
    from w2l_mission.sim.run import run_scenario

    spec = spec_from_manifest(outdir)
    if spec is None:
        raise input_error(outdir, None, f"no study here ({MANIFEST_NAME} is missing)")
    if env not in spec.envs or config not in spec.configs or not 0 <= run < spec.runs:
        raise input_error(outdir, None, f"run ({env}, {config}, {run}) is not part of this study")
    scenario = _scenario(env)
    params = study_params(StudySpec(envs=(env,), configs=(config,), runs=1, seed=spec.seed,
                                    simulations=spec.simulations, particles=spec.particles), {env: scenario})
    return run_scenario(scenario, get_config(config).planner, seed=run_seed(spec.seed, env, config, run),
                        params=params[(env, config)], keep_particles=keep_particles)


# --- summary ----------------------------------------------------------------------------------------------


def _duration(seconds: float) -> str:
    return f"{seconds:.1f} s" if seconds < 120 else f"{seconds / 60:.1f} min ({seconds:.0f} s)"


def summary_markdown(result: StudyResult, command: str | None = None) -> str:
    spec = result.spec
    lines = ["# Study summary", ""]
    if command:
        lines += ["Command:", "", f"    {command}", ""]
    lines += [f"- environments: {', '.join(spec.envs)}",
              "- planner configurations: " + "; ".join(f"`{c}` ({get_config(c).description})" for c in spec.configs),
              f"- runs per cell: {spec.runs}; study seed: {spec.seed}"]
    overrides = {k: v for k, v in (("simulations", spec.simulations), ("particles", spec.particles)) if v is not None}
    lines.append(f"- overrides: {', '.join(f'{k} = {v}' for k, v in overrides.items())}" if overrides
                 else "- parameters: each mission's (the defaults of docs/DESIGN.md §3; cc-pomcp-paper the paper's)")
    sessions = result.sessions
    lines.append(f"- wall time of the runs: {_duration(result.total_wall_s)}"
                 + (f" on {sessions[0]['executor']}" if len(sessions) == 1 else
                    f" over {len(sessions)} sessions (" + ", ".join(f"{_duration(s['wall_s'])} for {s['executed']} runs"
                                                            for s in sessions) + ")"))
    lines += ["", f"Rates in % of runs; ± is one standard deviation over runs; **>** marks a mean cumulative "
              f"collision percentage above the {THRESHOLD_PCT:g} % threshold; 'runs > {THRESHOLD_PCT:g} %' is the "
              "share of "
              "runs above it. Decision time: median / 90th percentile over every decision (ms).", "",
              met.summary_markdown_table(result.metrics), "",
              "Files: `summary.csv` (every metric), `localizations.csv` (surfacings per cell), "
              "`results.jsonl` (one line per run), `figures/`.", "",
              "## Replaying a run", "",
              "Every run's seed is in `results.jsonl`; this replays one on its own and gives the same record:", ""]
    example = result.lines[0] if result.lines else None
    if example is not None:
        lines += [f"    {replay_command(example, spec)}", "",
                  f"(env {example['env']}, configuration {example['config']}, run {example['run']}: "
                  f"{example['outcome']} after {example['steps']} steps.)"]
    return "\n".join(lines) + "\n"


def write_summary(result: StudyResult, command: str | None = None, folder: Path | None = None) -> None:
    folder = result.outdir if folder is None else folder
    write_text_atomic(folder / "summary.csv", met.summary_csv(result.metrics))
    write_text_atomic(folder / "localizations.csv", met.localizations_csv(result.metrics))
    write_text_atomic(folder / "summary.md", summary_markdown(result, command))


__all__ = ["StudySpec", "StudyResult", "Task", "make_spec", "run_seed", "make_tasks", "study_params", "execute",
           "record_summary", "without_timing", "read_results", "run_study", "replay", "replay_command",
           "connect_dask", "warm_up", "spec_from_manifest", "DEFAULT_ENVS", "DEFAULT_CONFIGS", "RESULTS_NAME",
           "MANIFEST_NAME", "TIMING_FIELDS"]
