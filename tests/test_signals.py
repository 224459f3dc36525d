"""The one signal policy (docs/DESIGN.md, "Signals and faults"; issue 22 items 7, 10, 15, 16): SIGINT, SIGTERM
and SIGHUP at any instant end `w2l plan` and `w2l study` with one line and exit 128 + n, leave no process and
no staging folder, and keep what the output folder held."""

import contextlib
import ctypes
import os
import random
import shutil
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

psutil = pytest.importorskip("psutil")

from w2l_mission.app.plan import PLAN_FILES  # noqa: E402
from w2l_mission.study import RESULTS_NAME, read_results  # noqa: E402

PR_SET_CHILD_SUBREAPER = 36
SMALL_PLAN = ["--runs", "200", "--simulations", "200", "--particles", "100", "--rerun", "none", "--quiet"]
# 6 configurations x 2 runs on the small training grid: about 10 s on 2 cores, with 2 worker processes.
SMALL_STUDY = ["--envs", "training", "--runs", "2", "--no-progress", "--no-figures", "--jobs", "2"]


@pytest.fixture(scope="module")
def subreaper():
    """Orphans of the command (a worker whose parent died) are reparented to this process instead of PID 1,
    so that `leftover_processes` sees every one of them."""
    if not sys.platform.startswith("linux"):
        pytest.skip("child subreaper: Linux only")
    libc = ctypes.CDLL(None, use_errno=True)
    if libc.prctl(PR_SET_CHILD_SUBREAPER, 1, 0, 0, 0) != 0:
        pytest.skip("cannot become a child subreaper")
    yield
    libc.prctl(PR_SET_CHILD_SUBREAPER, 0, 0, 0, 0)
    _reap()


def _reap() -> None:
    with contextlib.suppress(ChildProcessError):
        while os.waitpid(-1, os.WNOHANG)[0]:
            pass


def descendants() -> set[int]:
    return {p.pid for p in psutil.Process().children(recursive=True)}


def leftover_processes(wait_s: float = 10.0, before: frozenset[int] = frozenset()) -> list[str]:
    """Descendants of this process still running `wait_s` after the command ended (the forkserver and the
    resource tracker end a moment after the process that started them), but for those already running
    before the command started (`before`): another command's, not this one's."""
    deadline = time.monotonic() + wait_s
    while True:
        _reap()
        alive = [p for p in psutil.Process().children(recursive=True)
                 if p.status() != psutil.STATUS_ZOMBIE and p.pid not in before]
        if not alive or time.monotonic() > deadline:
            return [" ".join(p.cmdline()[:4]) for p in alive]
        time.sleep(0.1)


# the descendants of this process that were running when each command started, by the command's pid
RUNNING_BEFORE: dict[int, frozenset[int]] = {}


def w2l(*args: str, cwd: Path) -> subprocess.Popen:
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    before = frozenset(descendants())
    proc = subprocess.Popen([sys.executable, "-m", "w2l_mission", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, cwd=cwd, env=env)
    RUNNING_BEFORE[proc.pid] = before
    return proc


def hidden_entries(folder: Path) -> list[str]:
    return [str(p.relative_to(folder)) for p in folder.rglob("*") if p.name.startswith(".")]


def snapshot(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in folder.rglob("*") if p.is_file()}


def check_one_line(err: str, signum: int, command: str) -> None:
    assert "Traceback" not in err and "leaked" not in err and "Warning" not in err, err
    lines = [line for line in err.strip().splitlines() if "interrupted" in line]
    assert len(lines) == 1, err
    assert err.strip().splitlines()[-1] == lines[0], err
    assert lines[0].startswith(f"w2l {command}: interrupted ({signal.Signals(signum).name})"), err


def interrupted(proc: subprocess.Popen, command: str, signum: int, delay_s: float) -> bool:
    """Send `signum` after `delay_s`: False if the command had finished by then; otherwise it must have ended
    with exit 128 + n and one line, and left no process behind."""
    time.sleep(delay_s)
    proc.send_signal(signum)
    _, err = proc.communicate(timeout=60)
    before = RUNNING_BEFORE.pop(proc.pid)
    if proc.returncode == 0:      # it had finished: its new set is in, and nothing of it is left either
        assert leftover_processes(before=before) == [], err
        return False
    assert proc.returncode == 128 + signum, err
    check_one_line(err, signum, command)
    assert leftover_processes(before=before) == [], err
    return True


def trial_delays(seed: int, count: int, longest_s: float) -> list[tuple[int, float]]:
    """`count` (signal, delay) pairs: SIGINT and SIGTERM alternately, at seeded random instants from the start
    (the imports, the map, the planning; SIGHUP is the same handler and has its own test)."""
    rng = random.Random(seed)
    return [((signal.SIGINT, signal.SIGTERM)[i % 2], rng.uniform(0.0, longest_s)) for i in range(count)]


def fake_previous_plan(folder: Path) -> None:
    folder.mkdir(parents=True)
    for name in PLAN_FILES:
        (folder / name).write_bytes(f"the previous plan's {name}\n".encode())
    (folder / "notes.txt").write_text("the user's")


def plan_trial(tmp_path: Path, index: int, signum: int, delay_s: float) -> str | None:
    out = tmp_path / f"plan-{index}"
    fake_previous_plan(out)
    before = snapshot(out)
    if not interrupted(w2l("plan", "stt", "-o", str(out), "--force", *SMALL_PLAN, cwd=tmp_path), "plan", signum,
                       delay_s):
        assert hidden_entries(tmp_path) == [] and (out / "report.json").read_bytes() != before["report.json"]
        return "finished before the signal"
    assert snapshot(out) == before
    assert hidden_entries(tmp_path) == []
    return None


@pytest.fixture(scope="module")
def partial_study(tmp_path_factory):
    """A study folder holding 3 finished runs of SMALL_STUDY (its 12): what every trial resumes."""
    from w2l_mission.study import StudyOptions, make_spec, run_study

    folder = tmp_path_factory.mktemp("study") / "base"
    run_study(make_spec(envs=["training"], runs=2), folder, StudyOptions(jobs=1, progress=False, figures=False, max_new_runs=3,
              log=lambda text: None))
    return folder


def study_trial(tmp_path: Path, base: Path, index: int, signum: int, delay_s: float) -> str | None:
    out = tmp_path / f"study-{index}"
    shutil.copytree(base, out)
    previous = (base / RESULTS_NAME).read_bytes()
    if not interrupted(w2l("study", "-o", str(out), "--resume", *SMALL_STUDY, cwd=tmp_path), "study", signum,
                       delay_s):
        assert hidden_entries(tmp_path) == [] and len(read_results(out / RESULTS_NAME)) == 12
        return "finished before the signal"
    results = (out / RESULTS_NAME).read_bytes()
    assert results.startswith(previous)       # every run of before is kept, whole
    assert len(read_results(out / RESULTS_NAME)) >= 3
    assert hidden_entries(tmp_path) == []
    return None


def run_trials(trial, pairs) -> None:
    finished = [d for i, (signum, d) in enumerate(pairs) if trial(i, signum, d) is not None]
    # The instants are drawn within the command's time: most trials must have interrupted it (in the slow
    # test up to the very end, where a command that has finished exits 0 with its new set).
    assert len(finished) <= len(pairs) // 3, finished


def uninterrupted_s(*args: str, cwd: Path) -> float:
    """How long the command takes when left alone, here and now (the machine may be loaded or idle): the
    trials' instants are drawn within it, so that almost every trial meets the command running."""
    began = time.monotonic()
    proc = w2l(*args, cwd=cwd)
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 0, err
    return time.monotonic() - began


@pytest.fixture(scope="module")
def plan_s(tmp_path_factory):
    folder = tmp_path_factory.mktemp("plan-time")
    return uninterrupted_s("plan", "stt", "-o", str(folder / "out"), *SMALL_PLAN, cwd=folder)


@pytest.fixture(scope="module")
def study_s(tmp_path_factory, partial_study):
    folder = tmp_path_factory.mktemp("study-time")
    shutil.copytree(partial_study, folder / "out")
    return uninterrupted_s("study", "-o", str(folder / "out"), "--resume", *SMALL_STUDY, cwd=folder)


def test_plan_ends_on_sigint_and_sigterm_at_random_instants(tmp_path, subreaper, plan_s):
    run_trials(lambda i, s, d: plan_trial(tmp_path, i, s, d), trial_delays(22, 8, 0.8 * plan_s))


def test_study_ends_on_sigint_and_sigterm_at_random_instants(tmp_path, subreaper, partial_study, study_s):
    run_trials(lambda i, s, d: study_trial(tmp_path, partial_study, i, s, d), trial_delays(23, 8, 0.8 * study_s))


@pytest.mark.slow
def test_plan_and_study_end_on_signals_at_many_random_instants(tmp_path, subreaper, partial_study, plan_s, study_s):
    run_trials(lambda i, s, d: plan_trial(tmp_path, i, s, d), trial_delays(24, 40, plan_s))
    run_trials(lambda i, s, d: study_trial(tmp_path, partial_study, i, s, d), trial_delays(25, 40, study_s))


def test_sighup_ends_a_plan_like_sigint(tmp_path, subreaper, plan_s):
    # half-way through a plan, as long as it takes on this machine (a fixed delay outlives a fast one)
    assert plan_trial(tmp_path, 0, signal.SIGHUP, 0.5 * plan_s) is None


def test_a_study_killed_with_sigkill_leaves_no_worker_running(tmp_path, subreaper):
    """The study cannot clean up after SIGKILL: its workers end with the forkserver, which ends with it."""
    proc = w2l("study", "-o", str(tmp_path / "s"), *SMALL_STUDY, cwd=tmp_path)
    deadline = time.monotonic() + 60
    while len(psutil.Process(proc.pid).children(recursive=True)) < 3 and time.monotonic() < deadline:
        time.sleep(0.2)     # the forkserver and two workers
    proc.send_signal(signal.SIGKILL)
    proc.communicate(timeout=30)
    assert leftover_processes() == []


def _catches_sigterm(pid: int) -> bool:
    """The policy's handlers are in (Python alone catches SIGINT, never SIGTERM)."""
    with open(f"/proc/{pid}/status") as status:
        caught = next(int(line.split()[1], 16) for line in status if line.startswith("SigCgt:"))
    return bool(caught & (1 << (signal.SIGTERM - 1)))


@pytest.mark.skipif(not Path("/proc/self/status").exists(), reason="needs /proc")
def test_ctrl_c_during_the_imports_is_one_line(tmp_path, subreaper):
    """Item 7: the handlers are installed before the imports (numpy, numba: a second), so a Ctrl-C there is
    answered like any other, not a KeyboardInterrupt traceback."""
    for extra_s in (0.0, 0.05, 0.2):
        proc = w2l("plan", "stt", "-o", str(tmp_path / "out"), *SMALL_PLAN, cwd=tmp_path)
        deadline = time.monotonic() + 30
        while not _catches_sigterm(proc.pid) and time.monotonic() < deadline:
            time.sleep(0.002)
        assert interrupted(proc, "plan", signal.SIGINT, extra_s)
        assert not (tmp_path / "out").exists() and hidden_entries(tmp_path) == []


def test_an_interrupt_a_library_swallows_still_ends_the_command(tmp_path):
    """Item 10: a Ctrl-C caught by a bare `except:` on the way (the plan once ran on and wrote its set) is
    answered by the watchdog: exit 130, one line, the staging folder gone."""
    script = f"""
import sys, time
from pathlib import Path
from w2l_mission import signals
from w2l_mission.outputs import OutputSet

signals.install()
watchdog = signals.Watchdog("test")
with OutputSet(Path({str(tmp_path / 'out')!r}), force=False, own=("a",)) as folder:
    (folder / "a").write_text("new")
    for i in range(600):
        try:
            if i == 0:
                print("ready", flush=True)
            time.sleep(0.05)
        except BaseException:   # as a careless library would
            pass
print("not interrupted", flush=True)
"""
    proc = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "ready"
    sent = time.monotonic()
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, (out, err)
    assert "not interrupted" not in out and err.strip() == "w2l test: interrupted (SIGINT)"
    assert time.monotonic() - sent < 20      # grace 1.5 s + 5 s for the cleanup, on a loaded machine
    assert list(tmp_path.iterdir()) == []


def test_no_set_is_moved_in_once_a_signal_has_come(tmp_path):
    """Even when the interrupt was swallowed before the commit, the new set is not moved in."""
    from w2l_mission import signals
    from w2l_mission.outputs import OutputSet

    target = tmp_path / "out"
    target.mkdir()
    (target / "a").write_text("old")
    signals.install()
    try:
        with pytest.raises(signals.Interrupted):
            with OutputSet(target, force=True, own=("a",)) as folder:
                (folder / "a").write_text("new")
                signals._received.append(signal.SIGTERM)   # as the handler records one
        assert (target / "a").read_text() == "old" and hidden_entries(tmp_path) == []
    finally:
        signals.restore()


def test_a_signal_that_meets_a_destructor_still_ends_the_command_in_one_line():
    """The handler's exception raised inside a __del__ (or a weakref callback: the garbage collector runs
    them anywhere) is one Python swallows with an "Exception ignored" traceback; the policy delivers the
    signal again, so the command still ends with its one line and exit 130."""
    script = textwrap.dedent("""
        import signal, sys
        from w2l_mission import signals
        signals.install()
        class Bomb:
            def __del__(self):
                signal.raise_signal(signal.SIGINT)
                for _ in range(1000):   # the handler runs here, inside the destructor
                    pass
        try:
            Bomb()
            for _ in range(10 ** 7):
                pass
            print("not interrupted")
        except signals.Interrupted as exc:
            sys.exit(signals.announce("test", exc))
    """)
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 130, proc.stderr
    assert "not interrupted" not in proc.stdout
    assert proc.stderr.strip() == "w2l test: interrupted (SIGINT)", proc.stderr


def test_an_interrupt_an_extension_turns_into_its_own_error_still_ends_in_one_line(capsys, monkeypatch):
    """A signal during an extension module's initialization comes out as ImportError('initialization
    failed') caused by the interrupt (scipy's HiGHS core, seen in the random trials): the command still ends
    with its one line and 128 + n."""
    from w2l_mission import cli, signals
    from w2l_mission.commands import grid

    def interrupted_import(args):
        try:
            raise signals.Interrupted(signal.SIGTERM)
        except signals.Interrupted as exc:
            raise ImportError("initialization failed") from exc

    monkeypatch.setattr(grid, "run", interrupted_import)
    assert cli.main(["grid", "stt", "-o", "unused"]) == 128 + signal.SIGTERM
    err = capsys.readouterr().err
    assert err.strip() == "w2l grid: interrupted (SIGTERM)", err


def test_an_interrupt_that_a_c_extensions_import_turned_into_an_import_error_ends_as_the_interrupt(
        monkeypatch, capsys):
    """numpy's C import of datetime, interrupted, fails as an ImportError: with a signal received that is the
    interrupt (exit 128 + n, one line); without one it is a real import failure and propagates."""
    from w2l_mission import cli, signals

    def interrupted_import(argv):
        signals._received.append(signal.SIGINT)
        raise ImportError('PyCapsule_Import could not import module "datetime"')

    monkeypatch.setattr(cli, "build_parser", interrupted_import)
    assert cli.main(["plan", "missions/stt.toml", "-o", "unused"]) == 128 + signal.SIGINT
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "SIGINT" in err and "Traceback" not in err

    def broken_import(argv):
        raise ImportError("no module named numpy")

    monkeypatch.setattr(cli, "build_parser", broken_import)
    with pytest.raises(ImportError):
        cli.main(["plan", "missions/stt.toml", "-o", "unused"])
