"""Stop signals of the command lines (``evaluate.py``, ``train.py``).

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
    :func:`eye_gym.cli.workers.stop_workers`). A signal that was ignored on entry (``nohup``, a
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


EXIT_WATCHDOG_S = 10.0
"""After a stop signal, seconds the exit of the process may take (the interpreter joins the
worker pool's threads) before it is cut short."""


def exit_with(status: int) -> None:
    """``SystemExit(status)`` of a command's ``main``; after a stop signal (``status`` > 128)
    nothing is left to write, so no exit hook may hang the exit: further stop signals are
    ignored and a watchdog ends the process after :data:`EXIT_WATCHDOG_S`."""
    if status > 128:
        for s in (signal.SIGINT, signal.SIGTERM):
            signal.signal(s, signal.SIG_IGN)
        watchdog = threading.Timer(EXIT_WATCHDOG_S, os._exit, (status,))
        watchdog.daemon = True  # it must not itself hold up the exit
        watchdog.start()
    raise SystemExit(status)
