"""The study's file handling (issue 11, items 3, 5, 6, 7 and 8)."""

import errno
import json
import os
from pathlib import Path

import pytest

from test_study import small_spec
from w2l_mission.cli import main
from w2l_mission.errors import OutputError, W2LError
from w2l_mission.study import MANIFEST_NAME, RESULTS_NAME, ResultsWriter, StudyOptions, read_results, run_study

QUIET = {"jobs": 1, "progress": False, "log": lambda _: None}


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    outdir = tmp_path_factory.mktemp("files") / "out"
    run_study(small_spec(runs=1, envs=("training",)), outdir, StudyOptions(**QUIET))
    return outdir


def test_force_keeps_the_users_file_in_figures_and_replaces_the_studys(finished, tmp_path):
    import shutil

    outdir = Path(shutil.copytree(finished, tmp_path / "out"))
    (outdir / "figures" / "my_notes.txt").write_text("mine")
    (outdir / "figures" / "collision.png").write_bytes(b"old figure")
    run_study(small_spec(runs=1, envs=("training",)), outdir, StudyOptions(force=True, **QUIET))
    # Before, --force deleted the whole figures/ folder, the user's file with it.
    assert (outdir / "figures" / "my_notes.txt").read_text() == "mine"
    assert (outdir / "figures" / "collision.png").read_bytes() != b"old figure"
    assert not [p for p in tmp_path.rglob("*") if p.name.startswith(".")]


def test_force_without_figures_removes_the_previous_studys_figures_only(finished, tmp_path):
    import shutil

    outdir = Path(shutil.copytree(finished, tmp_path / "out"))
    (outdir / "figures" / "my_notes.txt").write_text("mine")
    run_study(small_spec(runs=1, envs=("training",)), outdir, StudyOptions(force=True, figures=False, **QUIET))
    assert sorted(p.name for p in (outdir / "figures").iterdir()) == ["my_notes.txt"]


def test_a_full_disk_never_leaves_half_a_results_line(tmp_path, monkeypatch):
    path = tmp_path / RESULTS_NAME
    writer = ResultsWriter(path)
    line = {"a": 1, "b": "x" * 100}
    writer.write(line)
    real_write = os.write

    def half_then_full(fd, data):
        if fd == writer._fd and len(data) > 20:
            real_write(fd, bytes(data[:20]))   # part of the line gets out, then the disk is full
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return real_write(fd, data)

    monkeypatch.setattr(os, "write", half_then_full)
    with pytest.raises(OutputError, match=r"results\.jsonl: cannot append the run \(No space left on device\); "
                                          r"every run finished before it is kept"):
        writer.write(line)
    writer.close()
    assert path.read_bytes().count(b"\n") == 1 and path.read_bytes().endswith(b"\n")


def test_a_nan_in_the_results_is_reported_with_its_line(finished, tmp_path):
    rows = (finished / RESULTS_NAME).read_text().splitlines()
    doctored = json.dumps({**json.loads(rows[0]), "cumulative_collision_pct": float("nan")})
    path = tmp_path / RESULTS_NAME
    path.write_text(doctored + "\n")
    # Before, the NaN went into the summary ("collision nan %").
    with pytest.raises(W2LError, match=r"line 1: field 'cumulative_collision_pct' is nan, not a finite number"):
        read_results(path)


@pytest.mark.parametrize("change, message", [
    (lambda m: m["definition"].pop("runs"), "its definition lacks 'runs'"),
    (lambda m: m.pop("definition"), "no 'definition' table"),
    (lambda m: m["definition"].update(runs=0), "study.json: definition.runs: must be >= 1"),
    (lambda m: m["definition"].update(envs=["atlantis"]), "study.json: definition.envs: unknown environment"),
])
def test_a_damaged_study_json_names_itself_not_an_option(finished, tmp_path, capsys, change, message):
    import shutil

    outdir = Path(shutil.copytree(finished, tmp_path / "out"))
    manifest = json.loads((outdir / MANIFEST_NAME).read_text())
    change(manifest)
    (outdir / MANIFEST_NAME).write_text(json.dumps(manifest))
    assert main(["study", "-o", str(outdir), "--resume", "--no-progress"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0], err
    assert "--runs" not in err[0] and "--envs" not in err[0] and "Traceback" not in err[0]


STUDY_ARGS = ["--envs", "training", "--planners", "m1", "--runs", "1", "--no-progress", "--no-figures"]


def test_a_study_that_fails_before_it_starts_leaves_no_empty_folder(tmp_path, capsys):
    out = tmp_path / "study"
    code = main(["study", "-o", str(out), "--dask", "tcp://127.0.0.1:9", "--dask-timeout", "0.5", *STUDY_ARGS])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "Traceback" not in err[0], err
    assert not out.exists()


def test_a_full_disk_writing_study_json_is_one_line_saying_what_is_kept(tmp_path, capsys, monkeypatch):
    import w2l_mission.study.store as study

    def full(path, text):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))

    monkeypatch.setattr(study, "write_text_atomic", full)
    assert main(["study", "-o", str(tmp_path / "s"), *STUDY_ARGS]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "study.json: cannot write (No space left on device)" in err[0], err
    assert "continue with --resume" in err[0]
