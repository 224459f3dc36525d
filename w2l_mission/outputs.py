"""Writing outputs without losing what the user had.

Two layers. `atomic_path` writes one file under a temporary name beside it and renames it into place, so
an interrupted write leaves the old file or the new one, never half of one. `OutputSet` does the same for a
command's whole set of files: they are written into a staging folder (beside a new output folder, hidden
inside an existing one) and moved in together only when every one is complete, so the folder holds one plan
or the previous one, never a mix.

Every temporary is a folder `.w2l-PID-XXXXXXXX.part` (the writing process's id; short, so that it fits beside
a folder whose own name is near the 255-byte limit) holding a marker file that says this tool made it. One left
by a killed process is recognised by its name, a dead PID *and* the marker, and removed by the next command
that writes there; a file or folder of the user's that only looks like one is never touched (not even with
--force).
Files are created with mode 0666 and folders 0777 less the umask, as any other program's would be
(`tempfile` makes them 0600/0700, which another user or a map server could not read).
"""

from __future__ import annotations

import contextlib
import errno
import math
import os
import re
import secrets
import shutil
from collections.abc import Iterable, Iterator
from pathlib import Path

from w2l_mission import signals
from w2l_mission.errors import OutputError, display_path, input_error

_TEMP_RE = re.compile(r"^\.w2l-(\d+)-[0-9a-f]{8}\.part$")
MARKER_NAME = ".w2l-mission-staging"
MARKER_TEXT = "A temporary folder of w2l-mission; the next w2l command writing here removes it.\n"
# Staging folders being written by this process: removed by `discard_staging` when the process must stop
# at once (a signal the main thread cannot answer, see signals.Watchdog).
_ACTIVE_STAGING: set[Path] = set()


def _make_temporary_folder(directory: Path) -> Path:
    """A new, marked temporary folder in `directory`."""
    folder = directory / f".w2l-{os.getpid()}-{secrets.token_hex(4)}.part"
    _ACTIVE_STAGING.add(folder)     # before it exists: a process ended at once still removes it
    try:
        os.mkdir(folder, 0o777)
        with open(folder / MARKER_NAME, "x", encoding="ascii") as marker:
            marker.write(MARKER_TEXT)
    except BaseException:
        _remove_temporary_folder(folder)
        raise
    return folder


def _remove_temporary_folder(folder: Path) -> None:
    shutil.rmtree(folder, ignore_errors=True)
    _ACTIVE_STAGING.discard(folder)


def _is_ours(folder: Path) -> bool:
    try:
        with open(folder / MARKER_NAME, encoding="ascii") as marker:
            return marker.read(len(MARKER_TEXT) + 1) == MARKER_TEXT
    except (OSError, UnicodeDecodeError):
        return False


def pid_alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True  # someone else's live process
    except OverflowError:
        return False
    return True


def remove_stale_temporaries(directory: Path) -> None:
    """Delete the temporary folders a killed w2l process left in `directory` (and only those: see above)."""
    try:
        entries = list(directory.iterdir())
    except OSError:
        return
    for entry in entries:
        match = _TEMP_RE.match(entry.name)
        if match is None or pid_alive(int(match.group(1))) or entry.is_symlink() or not entry.is_dir():
            continue
        if _is_ours(entry):
            shutil.rmtree(entry, ignore_errors=True)
        else:
            with contextlib.suppress(OSError):
                entry.rmdir()   # killed between making it and marking it: empty


@contextlib.contextmanager
def atomic_path(destination: str | Path) -> Iterator[Path]:
    """Yield a temporary path beside `destination`; rename it onto `destination` if the block succeeds."""
    destination = Path(destination)
    if destination.is_dir():
        raise input_error(destination, None, "is a folder, but this command writes a file of that name there; "
                                             "move or rename the folder")
    folder = _make_temporary_folder(destination.parent)
    tmp = folder / destination.name
    try:
        # os.open with 0o666 honours the umask (mkstemp would force 0600).
        os.close(os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))
        yield tmp
        os.replace(tmp, destination)
    except OSError as exc:
        # Name the file the user will look for, not the hidden temporary one.
        if exc.filename in (str(tmp), tmp, str(folder), folder) or exc.filename is None:
            raise OSError(exc.errno, exc.strerror or str(exc), str(destination)) from None
        raise
    finally:
        _remove_temporary_folder(folder)


def write_text_atomic(destination: str | Path, text: str) -> Path:
    destination = Path(destination)
    with atomic_path(destination) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return destination


def write_bytes_atomic(destination: str | Path, data: bytes) -> Path:
    destination = Path(destination)
    with atomic_path(destination) as tmp:
        tmp.write_bytes(data)
    return destination


def check_output_option(path: str | Path, option: str = "-o/--output") -> Path:
    """`path` as a Path, refused at once (before any work) where no folder can ever be made there: empty, a
    symbolic link loop, a link to nothing."""
    # Path("") is ".": an empty -o (an unset shell variable) would write into the current folder.
    if str(path).strip() == "":
        raise input_error(option, None, "is empty; give a folder path, e.g. -o out/")
    path = Path(path)
    try:
        os.stat(path)
    except FileNotFoundError:
        for link in (path, *path.parents):
            if link.is_symlink() and not link.exists():
                raise input_error(path, None, f"{option}: {_shown(link)} is a symbolic link to "
                                              f"{os.readlink(link)}, which does not exist; create what it points "
                                              "to, or give another folder") from None
    except OSError as exc:
        if exc.errno == errno.ELOOP:
            raise input_error(path, None, f"{option}: the path is a loop of symbolic links; give another "
                                          "folder") from None
        if exc.errno != errno.ENOTDIR:   # under a file: said below, with the file's name
            raise input_error(path, None, f"{option}: cannot use this path ({exc.strerror}); give another "
                                          "folder") from None
    return path


def prepare_output_dir(path: str | Path, *, force: bool, option: str = "-o/--output") -> Path:
    """Create the output folder, refusing a non-empty one unless `force` (nothing of the user's is clobbered)."""
    path = check_output_option(path, option)
    if path.exists() and not path.is_dir():
        raise input_error(path, None, f"{option} names a file, not a folder; give a folder path")
    if path.is_dir() and any(path.iterdir()) and not force:
        raise input_error(path, None, f"{option} folder is not empty; choose another folder or pass --force")
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise input_error(path, None, f"cannot create the output folder ({exc.strerror}); choose a writable path")
    if not os.access(path, os.W_OK):
        raise input_error(path, None, "output folder is not writable; choose a writable path")
    return path


def committing() -> bool:
    return signals.deferring()


def discard_staging() -> None:
    """Remove this process's staging folders (the previous outputs stay as they were)."""
    for staging in list(_ACTIVE_STAGING):
        for _ in range(3):      # the main thread may still be writing into it
            shutil.rmtree(staging, ignore_errors=True)
            if not staging.exists():
                break
        _ACTIVE_STAGING.discard(staging)


signals.add_cleanup(discard_staging)


def _walk_files(root: Path) -> list[Path]:
    return sorted(p.relative_to(root) for p in root.rglob("*") if not p.is_dir() and p != root / MARKER_NAME)


def _shown(path: Path) -> str:
    return display_path(path)


class OutputSet:
    """A command's set of output files, written in a staging folder and swapped into `target` at once.

        outputs = OutputSet(args.output, force=args.force, own=("grid.tif", "grid.png", "path.geojson"))
        ...                              # build (the folder was checked above, before the long part)
        with outputs as folder:          # folder: the staging folder; write every file there
            write(folder / "grid.tif")

    `own` are the names (relative paths) this command ever writes into the folder: on success those it did
    not write this time (a review.rrd of an earlier plan run with --rerun none) are removed, so the folder
    holds one set. Nothing else in the folder is touched. On failure, or Ctrl-C, the staging folder goes,
    the target is as it was, and a target folder that did not exist is not left behind (empty).
    """

    def __init__(self, target: str | Path, *, force: bool, own: Iterable[str], option: str = "-o/--output"):
        self.target = check_output_option(target, option)
        self.own = tuple(own)
        self.staging: Path | None = None
        self._made: list[Path] = []
        target = self.target
        if target.exists() and not target.is_dir():
            raise input_error(target, None, f"{option} names a file, not a folder; give a folder path")
        if target.is_dir():
            remove_stale_temporaries(target)
            if any(target.iterdir()) and not force:
                raise input_error(target, None, f"{option} folder is not empty; choose another folder or pass --force")
            if not os.access(target, os.W_OK):
                raise input_error(target, None, "output folder is not writable; choose a writable path")
            for name in self.own:
                if (target / name).is_dir() and not name.endswith("/"):
                    raise input_error(target / name, None, "is a folder, but this command writes a file of that "
                                                           "name; move or rename the folder")
        else:
            parent = self.target.resolve().parent
            existing = next((p for p in (parent, *parent.parents) if p.exists()), None)
            if existing is not None and not existing.is_dir():
                raise input_error(target, None, f"cannot create the output folder under {_shown(existing)}, which "
                                                "is a file; give a folder path")
            if existing is not None and not os.access(existing, os.W_OK | os.X_OK):
                raise input_error(target, None, f"cannot create the output folder ({_shown(existing)} is not "
                                                "writable); choose a writable path")

    def __enter__(self) -> Path:
        # An existing folder gets its staging folder inside it (same filesystem even when the folder is a
        # mount point or a link elsewhere, so the moves are renames; `-o .` works); a new one beside it,
        # renamed into place in one step at the end.
        exists = self.target.is_dir()
        where = self.target if exists else self.target.resolve().parent
        missing = [] if exists else [p for p in (where, *where.parents) if not p.exists()]
        try:
            for folder in reversed(missing):
                os.mkdir(folder, 0o777)
                self._made.append(folder)
            remove_stale_temporaries(where)
            if exists:   # a killed run may have staged beside it, before the folder existed
                remove_stale_temporaries(self.target.resolve().parent)
            staging = _make_temporary_folder(where)
        except OSError as exc:
            self._remove_made()
            raise input_error(self.target, None, f"cannot create the output folder ({exc.strerror}); "
                                                 "choose a writable path") from None
        self.staging = staging
        return staging

    def _remove_made(self) -> None:
        for folder in reversed(self._made):
            with contextlib.suppress(OSError):
                folder.rmdir()   # only if still empty
        self._made = []

    def _discard(self) -> None:
        if self.staging is not None:
            _remove_temporary_folder(self.staging)
        self._remove_made()

    def _kept(self) -> str:
        if self.target.is_dir() and any(self.target.iterdir()):
            return f"{_shown(self.target)} keeps its previous files, unchanged"
        return f"nothing was written to {_shown(self.target)}"

    def _as_target(self, name: str | None) -> str:
        """A path inside the staging folder, shown as the file it was going to be in the target."""
        if not name:
            return _shown(self.target)
        if self.staging is not None:
            try:
                return _shown(self.target / Path(name).relative_to(self.staging))
            except ValueError:
                pass
        return _shown(Path(name))

    def __exit__(self, kind, exc, tb) -> bool:
        if exc is not None:
            self._discard()
            if isinstance(exc, OSError):
                raise OutputError(f"{self._as_target(exc.filename)}: cannot write ({exc.strerror or exc}); "
                                  f"{self._kept()}") from None
            return False
        try:
            self._commit()
        except OSError as exc:
            self._discard()
            raise OutputError(f"{self._as_target(exc.filename)}: cannot move the new file into place "
                              f"({exc.strerror or exc}); {_shown(self.target)} may hold part of the new set") from None
        except BaseException:   # a signal: held until the set was in, or refused before the first rename
            self._discard()
            raise
        return False

    def _commit(self) -> None:
        staging = self.staging
        assert staging is not None
        with signals.deferred():
            if not self.target.exists():
                os.unlink(staging / MARKER_NAME)       # the new folder is the user's now
                os.rename(staging, self.target)       # one step: the folder appears complete
                _ACTIVE_STAGING.discard(staging)
                self._made = []
                return
            written = _walk_files(staging)
            for relative in written:
                destination = self.target / relative
                destination.parent.mkdir(parents=True, exist_ok=True)
                os.replace(staging / relative, destination)
            fresh = {str(p) for p in written}
            for name in self.own:
                stale = self.target / name
                if name not in fresh and stale.is_file():
                    stale.unlink()
            _remove_temporary_folder(staging)
            self._made = []


def to_json_value(value, *, nonfinite: str = "null"):
    """`value` as plain JSON values: numpy scalars and arrays, tuples, dict keys made plain.

    JSON has no infinity or NaN. `nonfinite="null"` writes them as null (a figure that has no value, e.g.
    POMCP's budget in a report); `nonfinite="string"` as "inf"/"nan", which float() reads back (parameters
    that must round-trip, e.g. a study's definition compared on resume).
    """
    import numpy as np

    if isinstance(value, dict):
        return {str(k): to_json_value(v, nonfinite=nonfinite) for k, v in value.items()}
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if isinstance(value, (list, tuple)):
        return [to_json_value(v, nonfinite=nonfinite) for v in value]
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, (float, np.floating)):
        value = float(value)
        if math.isfinite(value):
            return value
        return None if nonfinite == "null" else str(value)
    return value
