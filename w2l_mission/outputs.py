"""Writing outputs without losing what the user had.

Every file is written under a temporary name in its destination folder and renamed into place, so an
interrupted run leaves either the old file or the new one, never half of one.
"""

from __future__ import annotations

import contextlib
import math
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path

from w2l_mission.errors import input_error


@contextlib.contextmanager
def atomic_path(destination: str | Path) -> Iterator[Path]:
    """Yield a temporary path beside `destination`; rename it onto `destination` if the block succeeds."""
    destination = Path(destination)
    fd, tmp_name = tempfile.mkstemp(
        prefix=f".{destination.stem}.", suffix=destination.suffix + ".part", dir=destination.parent
    )
    os.close(fd)
    tmp = Path(tmp_name)
    try:
        yield tmp
        os.replace(tmp, destination)
    finally:
        if tmp.exists():
            tmp.unlink()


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


def prepare_output_dir(path: str | Path, *, force: bool, option: str = "-o/--output") -> Path:
    """Create the output folder, refusing a non-empty one unless `force` (nothing of the user's is clobbered)."""
    path = Path(path)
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
