"""What the command lines (``evaluate.py``, ``train.py``) share: stop signals and output paths.

Stop signals (SIGINT from Ctrl-C, SIGTERM from ``kill`` or a scheduler, SIGHUP from a closed
terminal) raise :class:`Stopped` in the main process inside :class:`StopSignals`, so that the
command can keep what it finished, remove what it did not, and exit with the shell's status
``128 + signal number`` (130, 143, 129) after one line saying what was kept; the default action
of SIGTERM and SIGHUP would kill the process with no clean-up at all.
"""

from __future__ import annotations

import contextlib
import os
import signal
import threading
from collections.abc import Iterator
from pathlib import Path

STOP_SIGNALS: tuple[signal.Signals, ...] = tuple(
    getattr(signal, n) for n in ("SIGINT", "SIGTERM", "SIGHUP") if hasattr(signal, n))
"""The signals :class:`StopSignals` turns into :class:`Stopped` (SIGHUP where there is one)."""


class Stopped(KeyboardInterrupt):
    """A stop signal arrived. A KeyboardInterrupt, so that code which saves its work on Ctrl-C
    (rl-baselines3-zoo's training loop) does so for SIGTERM and SIGHUP too."""

    kept: str | None = None
    """What the command kept and where, for its one line (set on the way out)."""

    def __init__(self, signum: int) -> None:
        super().__init__(signum)
        self.signum = int(signum)

    @property
    def signame(self) -> str:
        return signal.Signals(self.signum).name

    @property
    def exit_status(self) -> int:
        """The shell's convention for a process ended by the signal: 128 + its number."""
        return 128 + self.signum


class StopSignals:
    """Context manager: inside it a stop signal raises :class:`Stopped` in the main thread.

    After the first signal every stop signal is ignored until the context exits, so the
    clean-up that the first one starts is not itself cut short (it must be bounded: see
    ``evaluate.py``'s ``stop_workers``). A signal that was ignored on entry (``nohup``, a
    background job's SIGINT) stays ignored. Outside the main thread (where Python cannot set
    handlers) it does nothing. :attr:`signum` is the signal that arrived, or None; it stays set
    when the :class:`Stopped` was caught on the way (the zoo catches it to save the model).
    """

    def __init__(self) -> None:
        self.signum: int | None = None
        self._old: dict[int, object] = {}
        self._deferring = 0
        self._pending: int | None = None
        self._outer: StopSignals | None = None

    def __enter__(self) -> StopSignals:
        global _active
        if threading.current_thread() is threading.main_thread():
            for s in STOP_SIGNALS:
                if signal.getsignal(s) is not signal.SIG_IGN:
                    self._old[s] = signal.signal(s, self._handler)
            self._outer, _active = _active, self
        return self

    def _handler(self, signum: int, frame) -> None:
        self.signum = signum
        for s in self._old:
            signal.signal(s, signal.SIG_IGN)
        if self._deferring:
            self._pending = signum  # raised when the deferred step is done
            return
        raise Stopped(signum)

    def __exit__(self, *exc) -> None:
        global _active
        for s, h in self._old.items():
            signal.signal(s, h)
        if self._old:
            _active = self._outer
        self._old = {}


_active: StopSignals | None = None
"""The innermost :class:`StopSignals` in force."""


@contextlib.contextmanager
def signals_deferred() -> Iterator[None]:
    """A stop signal that arrives inside is held back and raised as :class:`Stopped` on exit:
    for steps that must not be cut in half (creating a folder and remembering its name, swapping
    two folders). (Python runs signal handlers in the main thread only, so a flag the handler
    reads holds them back whichever thread the kernel picks, which a signal mask would not.)
    Outside :class:`StopSignals` it holds nothing back."""
    stop = _active
    if stop is None:
        yield
        return
    stop._deferring += 1
    try:
        yield
    finally:
        stop._deferring -= 1
        if not stop._deferring and stop._pending is not None:
            signum, stop._pending = stop._pending, None
            raise Stopped(signum)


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


def worker_init() -> None:
    """Initializer of ``evaluate.py``'s ``--jobs`` workers (a function of the package, so that
    it pickles by name however the script was loaded).

    Ctrl-C in a terminal signals every process of the job; only the main process handles it, so
    the workers ignore SIGINT (else each would print a KeyboardInterrupt traceback, or stop
    inside the pool's queue and leave it locked, or go on with its group) and are ended by the
    main process. And tqdm gets a thread lock: its default one is a multiprocessing lock, a
    named semaphore that a terminated worker cannot remove, which made the resource tracker warn
    of "leaked semaphore objects" after every stop (the workers draw no bars).
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        from tqdm.std import tqdm
    except ImportError:
        return
    tqdm.set_lock(threading.RLock())
