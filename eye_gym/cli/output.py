"""The output folder of ``evaluate.py``: it only ever holds one whole run.

The run is written into a new hidden folder beside it (``.<name>.new-*``, :func:`new_run_folder`)
and swapped in at the end (:func:`swap_in`: two renames in one folder), replacing an earlier run
there. A folder that holds anything ``evaluate.py`` does not write (:data:`OUTPUT_NAMES`) is
refused, so nothing else is deleted; so are the current folder, a folder holding it and the home
folder (:func:`resolve_output_folder`). A run that fails or is stopped keeps the groups that
finished in ``<name>.incomplete`` (:func:`keep_incomplete`); a whole run that cannot be swapped
in is kept in ``<name>.new`` (:func:`set_aside`).
"""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from pathlib import Path

from eye_gym.cli.args import UsageError
from eye_gym.cli.stop import signals_deferred
from eye_gym.files import check_dangling, current_umask

OUTPUT_NAMES = frozenset({"report.txt", "saccades.csv", "saccades.json", "analysis.json",
                          "run.json", "tables", "records", "figures"})
"""Everything ``evaluate.py`` writes into its output folder: a folder holding only these (or
nothing) may be replaced by a new run."""


def foreign_entries(folder: Path) -> list[str]:
    """Entries of ``folder`` that evaluate.py does not write (empty if it does not exist)."""
    if not folder.exists():
        return []
    if not folder.is_dir():
        return [folder.name]
    return sorted(p.name for p in folder.iterdir() if p.name not in OUTPUT_NAMES)


def resolve_output_folder(out: Path) -> Path:
    """The folder a run is swapped into: ``-f out`` made absolute with its symlinks followed,
    so that a run into a symlink to a folder lands in the link's target and the link stays.

    Checked before anything runs, since the swap at the end replaces the folder as a whole.

    Raises:
        UsageError: ``out`` runs through a symlink whose target does not exist (the target is
            not created: see :func:`eye_gym.files.check_dangling`); ``out`` is the current folder
            or a folder holding it (``.``, ``..``, ``/``: the current folder cannot be renamed
            away under the shell that runs in it); ``out`` is the home folder.
    """
    try:
        check_dangling(out, "-f")
    except ValueError as e:
        raise UsageError(str(e)) from None
    real = out.resolve()
    cwd = Path.cwd().resolve()
    try:
        home = Path.home().resolve()
    except RuntimeError:  # no home folder known
        home = None
    if real == cwd or real in cwd.parents or real == home:
        what = ("the current folder" if real == cwd else
                f"a folder holding the current folder {cwd}" if real in cwd.parents else
                "the home folder")
        fix = "results" if real == cwd else os.path.join(out, "results")
        raise UsageError(f"-f: {out} is {what}; a run replaces its output folder as a whole, so "
                         f"it must be a folder of its own: use e.g. -f {fix}")
    return real


def new_run_folder(out: Path) -> Path:
    """A fresh hidden folder beside ``out`` (from :func:`resolve_output_folder`) for this run,
    swapped in by :func:`swap_in` or set aside by :func:`set_aside`.

    Raises:
        UsageError: ``out`` is a file, holds other files, or its parent is not writable.
    """
    if out.exists() and not out.is_dir():
        raise UsageError(f"-f: {out} is a file, not a folder")
    other = foreign_entries(out)
    if other:
        shown = ", ".join(other[:5]) + (", ..." if len(other) > 5 else "")
        raise UsageError(f"-f: {out} holds files evaluate.py does not write ({shown}); choose "
                         "an empty or new folder, or one of an earlier run")
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        return Path(tempfile.mkdtemp(dir=out.parent, prefix=f".{out.name}.new-"))
    except OSError as e:
        raise UsageError(f"-f: cannot write {out}: {e.strerror or e}") from e


def swap_in(tmp: Path, out: Path) -> None:
    """Replace ``out`` (an earlier run, or nothing) by the finished run in ``tmp``: two renames
    in one folder, so ``out`` is at no time a mix of both runs (stop signals are held back
    meanwhile).

    Raises:
        OSError: a rename failed (``out`` is as it was; ``tmp`` is left for :func:`set_aside`).
        RuntimeError: ``out`` now holds files evaluate.py does not write.
    """
    with signals_deferred():
        old = None
        if out.exists():
            other = foreign_entries(out)  # checked again: something may have appeared meanwhile
            if other:
                raise RuntimeError(f"{out} now holds files evaluate.py does not write "
                                   f"({', '.join(other)})")
            old = Path(tempfile.mkdtemp(dir=out.parent, prefix=f".{out.name}.old-"))
            os.replace(out, old / "run")
        try:
            # mkdtemp creates 0700; the run folder gets the mode a plain mkdir would have given
            os.chmod(tmp, 0o777 & ~current_umask())
            os.replace(tmp, out)
        except OSError:
            if old is not None:  # put the earlier run back
                os.replace(old / "run", out)
                old.rmdir()
            raise
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)


def set_aside(tmp: Path, out: Path, suffix: str) -> Path:
    """Rename the hidden run folder ``tmp`` to ``<out>.<suffix>`` beside ``out``, replacing an
    earlier one that holds only what evaluate.py writes, else to a new ``<out>.<suffix>-XXXX``;
    returns where it went (``tmp`` itself only if no rename in that folder works)."""
    dest = out.with_name(f"{out.name}.{suffix}")
    with signals_deferred():
        try:
            if dest.is_symlink() or foreign_entries(dest):
                raise FileExistsError(dest)
            if dest.exists():
                shutil.rmtree(dest)
            os.replace(tmp, dest)
        except OSError:
            try:
                dest = Path(tempfile.mkdtemp(dir=out.parent, prefix=f"{out.name}.{suffix}-"))
                os.replace(tmp, dest)  # onto the empty folder just made
            except OSError:
                return tmp
        with contextlib.suppress(OSError):
            os.chmod(dest, 0o777 & ~current_umask())
    return dest


def finished_groups(folder: Path) -> int:
    """How many groups' records ``folder`` holds."""
    return sum(1 for _ in (folder / "records").glob("*.json"))


def keep_incomplete(tmp: Path, out: Path) -> Path | None:
    """After a failure or a stop signal: the run folder ``tmp``, with the records of the groups
    that finished, becomes ``<out>.incomplete`` (for ``--reuse``; see :func:`set_aside`); it is
    removed when no group finished. Returns where the records are, or None."""
    if not finished_groups(tmp):
        shutil.rmtree(tmp, ignore_errors=True)
        return None
    return set_aside(tmp, out, "incomplete")
