"""Files and folders: atomic writes (JSON, CSV, bytes), JSON-safe conversion, and the checks of
an output path before any work (a symlink to nowhere, a folder that cannot be written).

Every writer of results (the episode runner's record files, ``evaluate.py``'s tables and
reports, the figures, the NARX weights) uses these, so a reader never sees half a file and a
bad output path is one clear error before the work rather than a traceback after it.
"""

from __future__ import annotations

import csv
import io
import json
import os
import tempfile
from collections.abc import Sequence
from pathlib import Path

import numpy as np


def to_jsonable(x, max_size: int = 20_000):
    """numpy -> plain Python, recursively; arrays bigger than ``max_size`` become a note."""
    if isinstance(x, dict):
        return {str(k): to_jsonable(v, max_size) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [to_jsonable(v, max_size) for v in x]
    if isinstance(x, np.ndarray):
        return x.tolist() if x.size <= max_size else f"<array {x.shape} omitted>"
    if isinstance(x, (np.bool_,)):
        return bool(x)
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, np.floating):
        return float(x)
    if isinstance(x, (str, int, float, bool)) or x is None:
        return x
    if hasattr(x, "to_dict"):
        return to_jsonable(x.to_dict(), max_size)
    return repr(x)


def current_umask() -> int:
    """The process's file-mode creation mask (read by setting and restoring it)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def atomic_write(path: str | Path, data: bytes | str) -> Path:
    """Write ``data`` to ``path`` so that readers see the old file or the whole new one, never
    a part: a temporary file in the same folder (so the rename stays on one file system),
    flushed to disk, then ``os.replace``. Folders are created."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    blob = data.encode() if isinstance(data, str) else data
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(blob)
            f.flush()
            os.fsync(f.fileno())
        # mkstemp creates 0600; the result gets the mode a plain open() would have given it
        os.chmod(tmp, 0o666 & ~current_umask())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def write_json(path: str | Path, obj) -> Path:
    """``obj`` as indented JSON (numpy converted, NaN allowed), written atomically."""
    return atomic_write(path, json.dumps(to_jsonable(obj, max_size=10**9), indent=1,
                                         allow_nan=True))


def write_csv(path: str | Path, rows: Sequence[dict]) -> Path:
    """Rows of dicts as CSV (columns: every key, in order of first appearance), atomically."""
    keys: list[str] = []
    for r in rows:
        keys += [k for k in r if k not in keys]
    buf = io.StringIO(newline="")
    w = csv.DictWriter(buf, fieldnames=keys)
    w.writeheader()
    for r in rows:
        w.writerow({k: r.get(k, "") for k in keys})
    return atomic_write(path, buf.getvalue())


def dangling_link(path: Path) -> tuple[Path, Path] | None:
    """The first symlink on ``path`` (itself or a folder above it) whose target does not exist,
    with that target; None if there is none."""
    p = Path(os.path.abspath(path))
    for q in (*reversed(p.parents), p):
        if q.is_symlink() and not q.exists():
            return q, Path(os.path.join(q.parent, os.readlink(q)))
    return None


def check_dangling(path: Path, flag: str) -> None:
    """Raises ValueError (naming ``flag``, the link and its target) if ``path`` runs through a
    symlink whose target does not exist: the command would otherwise fail with "File exists"
    or write a folder in place of the link. The target is not created: a link that points
    nowhere is more often a mistake (a scratch disk not mounted) than an instruction."""
    bad = dangling_link(path)
    if bad is not None:
        link, target = bad
        raise ValueError(f"{flag}: {link} is a symlink to {target}, which does not exist; "
                         f"create it (mkdir -p {target}) or name another folder")


def writable_folder(path: Path, flag: str) -> Path:
    """Create the folder ``path`` (and the folders above it) if needed, through symlinks, and
    check that a file can be written in it; returns ``path``.

    Raises:
        ValueError: a dangling symlink on the way, a file in the way, or no permission; the
            message names ``flag`` and the path.
    """
    check_dangling(path, flag)
    try:
        path.mkdir(parents=True, exist_ok=True)
        probe = path / f".write-test-{os.getpid()}"
        probe.write_text("")
        probe.unlink()
    except OSError as e:
        raise ValueError(f"{flag}: cannot write to {path}: {e.strerror or e}") from e
    return path
