"""The `w2l` command itself: help, unknown commands, and a reader that goes away."""

import subprocess
import sys

from w2l_mission.cli import main


def test_no_command_prints_help_and_fails(capsys):
    assert main([]) == 2
    assert "plan" in capsys.readouterr().out


def test_every_subcommand_is_offered(capsys):
    try:
        main(["--help"])
    except SystemExit as exit_:
        assert exit_.code == 0
    out = capsys.readouterr().out
    for name in ("grid", "run", "plan", "study", "review"):
        assert name in out


def test_a_closed_stdout_is_not_a_traceback():
    child = subprocess.Popen([sys.executable, "-m", "w2l_mission", "run", "training", "--planner", "m1", "--json"],
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    child.stdout.close()  # the reader is gone before the child writes anything
    _, err = child.communicate(timeout=120)
    assert b"Traceback" not in err
    assert child.returncode == 141
