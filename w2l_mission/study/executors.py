"""Where the study's runs execute: in this process, in a pool of worker processes, or on a Dask cluster.
Each executor calls `on_line(line)` with every finished run's results line, as it finishes."""

from __future__ import annotations

import contextlib
import os
import signal
import time
from collections.abc import Sequence

from w2l_mission import signals
from w2l_mission.errors import W2LError, input_error
from w2l_mission.outputs import pid_alive
from w2l_mission.params import allocates_budget
from w2l_mission.study.spec import SCHEDULE_CONFIGS, Task
from w2l_mission.study.store import record_summary

# --- one run, in whatever process executes it -------------------------------------------------------------

_SCENARIOS: dict = {}


def _scenario(env: str):
    """The environment's scenario, built once per process (workers keep it between tasks)."""
    scenario = _SCENARIOS.get(env)
    if scenario is None:
        from w2l_mission.scenario import builtin_scenario

        scenario = _SCENARIOS[env] = builtin_scenario(env)
    return scenario


def run_task(task: Task, keep_particles: bool = False):
    """The RunRecord of one task: a fixed schedule's row or a CC-POMCP allocating its budget by one flies the
    environment's planned schedule (`study.schedules`), any other configuration its planner."""
    scenario = _scenario(task.env)
    if task.config in SCHEDULE_CONFIGS:
        from w2l_mission.study.schedules import run_schedule

        return run_schedule(task, scenario, keep_particles=keep_particles)
    if allocates_budget(task.planner, task.params):
        from w2l_mission.study.schedules import run_allocated_task

        return run_allocated_task(task, scenario, keep_particles=keep_particles)
    from w2l_mission.sim.run import run_scenario

    return run_scenario(scenario, task.planner, seed=task.seed, params=task.params, keep_particles=keep_particles)


def execute(task: Task) -> dict:
    """Run one task (top-level so that process pools and Dask can ship it by reference)."""
    began = time.perf_counter()
    record = run_task(task)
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
        # a search's first steps load what an allocating one flies too; they need no reference
        params = default_params(planner).with_changes(simulations=8, particles=8, budget_allocation="whole")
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
