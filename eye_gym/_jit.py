"""numba's ``njit`` for eye_gym's compiled kernels, with an on-disk cache that notices every
kernel source it depends on.

numba's ``cache=True`` stamps each cached function with its own source file only. A kernel that
calls (or inlines) a kernel of another file, as the env's step kernel calls the plant's, is
therefore loaded from the cache unchanged after that other file changed: a development checkout
then runs the old plant code without a word (found by the wrapped-cable tests, issue 21). Here
every kernel's cache stamp also holds one digest of all of the package's kernel sources
(:func:`kernel_sources_digest`: every ``.py`` file of ``eye_gym`` and ``eye_gym.agents`` that
compiles a kernel, with the numba version), so a change in any of them recompiles all of them.

Usage is numba's: ``from eye_gym._jit import njit`` then ``@njit(cache=True, ...)``.
"""

from __future__ import annotations

import functools
import hashlib
from pathlib import Path

import numba

_MARKER = b"from eye_gym._jit import njit"
"""How a kernel module imports this decorator; the digest covers the files that contain it."""


def _package_dirs() -> list[Path]:
    """eye_gym's folder and the folder eye_gym.agents is installed from (``agents/`` of a
    checkout, ``eye_gym/agents`` of a wheel), found without importing the agents."""
    import importlib.util

    here = Path(__file__).resolve().parent
    dirs = [here]
    spec = importlib.util.find_spec("eye_gym.agents")
    for loc in (spec.submodule_search_locations or []) if spec is not None else []:
        p = Path(loc).resolve()
        if p != here and here not in p.parents:
            dirs.append(p)
    return dirs


@functools.lru_cache(maxsize=1)
def kernel_sources_digest() -> str:
    """SHA-256 (hex) of numba's version and of every kernel source of the package, in path
    order (read once per process: a few milliseconds)."""
    h = hashlib.sha256(numba.__version__.encode())
    for d in _package_dirs():
        for path in sorted(d.rglob("*.py")):
            data = path.read_bytes()
            if _MARKER in data and path.name != "_jit.py":
                h.update(path.relative_to(d).as_posix().encode())
                h.update(hashlib.sha256(data).digest())
    return h.hexdigest()


def _stamp(dispatcher) -> None:
    """Put :func:`kernel_sources_digest` into the cache stamp of ``dispatcher``.

    numba keeps the stamp in ``dispatcher._cache._cache_file._source_stamp`` (read when the
    function is decorated, compared with the stamp stored in the cache index when an overload
    is loaded, written with every overload saved). That is numba's internal layout
    (0.59-0.68); ``tests/test_jit.py`` fails if it moves, rather than the cache silently going
    back to per-file stamps.
    """
    cache_file = getattr(getattr(dispatcher, "_cache", None), "_cache_file", None)
    if cache_file is not None and hasattr(cache_file, "_source_stamp"):
        cache_file._source_stamp = (cache_file._source_stamp, kernel_sources_digest())


def njit(*args, **kwargs):
    """``numba.njit`` with the package-wide cache stamp where ``cache=True``; same signature
    (``@njit``, ``@njit(...)`` or ``njit(f, ...)``)."""
    if args and callable(args[0]) and not isinstance(args[0], (str, numba.core.types.Type)):
        return njit(**kwargs)(args[0])
    decorate = numba.njit(*args, **kwargs)
    if not kwargs.get("cache", False):
        return decorate

    def wrap(func):
        dispatcher = decorate(func)
        _stamp(dispatcher)
        return dispatcher

    return wrap
