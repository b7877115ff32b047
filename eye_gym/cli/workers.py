"""The worker processes of ``evaluate.py --jobs``: started from a clean fork server, ignoring
Ctrl-C (the main process handles it), and ended at once after a failure or a stop signal.

They inherit the environment, so the one-thread-per-process setting that ``evaluate.py`` makes
before numpy is imported holds in every worker.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import signal
import threading
import time
from concurrent.futures import Future, ProcessPoolExecutor

DEFAULT_JOBS = max(1, min(2, os.cpu_count() or 1))
"""``--jobs`` default: the cores there are, at most 2 (the CI and the reference machine have 2;
more processes than cores only add start-up cost, about 1-5 s each for numba and torch)."""


class SerialExecutor:
    """``submit`` runs the call at once, in this process (``--jobs 1``); same interface as
    :class:`concurrent.futures.ProcessPoolExecutor` for what :func:`main` uses."""

    def submit(self, fn, *args, **kwargs) -> Future:
        fut: Future = Future()
        try:
            fut.set_result(fn(*args, **kwargs))
        except Exception as e:  # re-raised by fut.result(), as a pool would
            fut.set_exception(e)
        return fut

    def shutdown(self, wait: bool = True, cancel_futures: bool = False) -> None:
        pass


WORKER_STOP_S = 5.0
"""Seconds :func:`stop_workers` waits for the terminated workers before it kills them."""


def start_workers(n: int, rl: bool = False) -> ProcessPoolExecutor:
    """``n`` worker processes (:func:`worker_context`) set up by
    :func:`worker_init`: they ignore SIGINT, which only this process handles, and
    are ended by :func:`stop_workers`."""
    return ProcessPoolExecutor(n, mp_context=worker_context(rl=rl), initializer=worker_init)


def stop_workers(pool) -> None:
    """End a pool at once, after a failure or a stop signal: cancel the calls not started and
    terminate the workers (SIGTERM, then SIGKILL after :data:`WORKER_STOP_S`), whose results
    would be thrown away. ``shutdown(wait=True)`` would wait for the running groups instead
    (minutes for plant-sqp), and a worker left running holds up the exit of this process, which
    joins the pool's threads then."""
    if not isinstance(pool, ProcessPoolExecutor):
        return
    # the pool's own handle on its processes (private; Python 3.14 adds terminate_workers)
    procs = list((getattr(pool, "_processes", None) or {}).values())
    manager = getattr(pool, "_executor_manager_thread", None)
    pool.shutdown(wait=False, cancel_futures=True)
    for proc in procs:
        with contextlib.suppress(OSError, ValueError):
            proc.terminate()
    deadline = time.monotonic() + WORKER_STOP_S
    for proc in procs:
        with contextlib.suppress(OSError, ValueError):
            proc.join(max(0.0, deadline - time.monotonic()))
            if proc.is_alive():
                proc.kill()
                proc.join(1.0)
    if manager is not None:  # it sees the workers gone and releases the pool's queues
        manager.join(WORKER_STOP_S)


WORKER_PRELOAD = ("numpy", "scipy.stats", "scipy.optimize", "scipy.sparse", "numba",
                  "gymnasium", "matplotlib.figure", "matplotlib.backends.backend_agg", "tqdm.auto")
"""Imported once by the fork server, so that every worker is forked with them loaded. Only
third-party modules: the server does not get this process's ``sys.path`` (CPython passes it
under a key the server ignores), so it would import the installed ``eye_gym`` and ``agents``
instead of this checkout's; each worker imports those itself."""

RL_PRELOAD = ("torch", "stable_baselines3")
"""Added to :data:`WORKER_PRELOAD` when an RL agent is run (torch alone takes 4-6 s to import)."""


def worker_context(rl: bool = False):
    """The start method of the workers: ``forkserver`` where there is one (a clean server
    process, so no lock or thread of this process is inherited, that imports
    :data:`WORKER_PRELOAD`, plus :data:`RL_PRELOAD` with ``rl``, once for all workers), else
    ``spawn``."""
    if "forkserver" in multiprocessing.get_all_start_methods():
        ctx = multiprocessing.get_context("forkserver")
        ctx.set_forkserver_preload(list(WORKER_PRELOAD + (RL_PRELOAD if rl else ())))
        return ctx
    return multiprocessing.get_context("spawn")


def worker_init() -> None:
    """Initializer of ``evaluate.py``'s ``--jobs`` workers (a function of the package, so that
    it pickles by name).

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


ADJOINT_POLICIES = frozenset({"plant-sqp", "plant-sqp-chain", "plant-mpc", "minvar-sqp"})
"""The policies that plan through the plant's adjoint (:mod:`eye_gym.plant.adjoint`), the
largest set of compiled kernels (about half of a cold start's compile time)."""

WARM_UP_PARTS = ("adjoint", "env")


def warm_kernels(part: str, env_kwargs: dict) -> None:
    """Compile, or load from numba's on-disk cache, one part of the kernels an evaluation uses,
    by running that part once on a 5 deg saccade: ``"adjoint"`` plans it with plant-sqp (the
    adjoint, the plant's rollouts and linear-qp's warm start), ``"env"`` plays it with the zero
    policy through the env's step kernel.

    ``evaluate.py`` submits one of each first, to different workers, so that on a cold cache
    (a fresh install) the two workers compile different kernels at the same time instead of the
    same ones twice; the planners' groups come after the others, by when the adjoint's kernels
    are in the cache. On a warm cache each call takes about a second. It changes no result:
    every group still builds its own env and policy."""
    import gymnasium as gym

    from eye_gym import ENV_ID

    if part not in WARM_UP_PARTS:
        raise ValueError(f"part must be one of {WARM_UP_PARTS}, got {part!r}")
    env = gym.make(ENV_ID, **env_kwargs)
    try:
        env.reset(seed=0, options={"goal": (5.0, 0.0), "start": "zero"})
        if part == "adjoint":
            from eye_gym.agents.registry import make_policy

            make_policy("plant-sqp").plan(env.unwrapped)
        else:
            import numpy as np

            hold = np.zeros(env.action_space.shape, np.float32)
            terminated = truncated = False
            while not (terminated or truncated):
                _, _, terminated, truncated, _ = env.step(hold)
    finally:
        env.close()
