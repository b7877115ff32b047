"""The compiled kernels' on-disk cache notices a change in any kernel source (eye_gym._jit)."""

import importlib
import subprocess
import sys
import textwrap

import pytest

from eye_gym import _jit

pytestmark = pytest.mark.no_float  # files, processes, the packaging: CI's second run skips

KERNEL_MODULES = ("eye_gym.cost", "eye_gym.noise", "eye_gym.plant.kernels",
                  "eye_gym.plant.adjoint", "eye_gym.envs.episode", "eye_gym.envs.step_kernel",
                  "eye_gym.agents.minvar_sqp", "eye_gym.agents.narx_sqp")


def test_every_cached_kernel_carries_the_package_digest():
    """numba keeps the stamp where _jit puts it (its internal layout; a numba release that moves
    it fails here rather than silently going back to per-file stamps)."""
    digest = _jit.kernel_sources_digest()
    n = 0
    for name in KERNEL_MODULES:
        mod = importlib.import_module(name)
        for obj in vars(mod).values():
            cache_file = getattr(getattr(obj, "_cache", None), "_cache_file", None)
            if cache_file is None or getattr(obj, "__module__", None) != name:
                continue
            assert cache_file._source_stamp[1] == digest, (name, obj)
            n += 1
    assert n >= 40  # measured 44 cached kernels


def test_digest_covers_every_kernel_source_and_only_those(tmp_path, monkeypatch):
    a, b, other = tmp_path / "a.py", tmp_path / "b.py", tmp_path / "c.py"
    a.write_text(f"{_jit._MARKER.decode()}\n\n@njit(cache=True)\ndef f(x):\n    return x\n")
    b.write_text(f"{_jit._MARKER.decode()}\n")
    other.write_text("x = 1\n")
    monkeypatch.setattr(_jit, "_package_dirs", lambda: [tmp_path])
    _jit.kernel_sources_digest.cache_clear()
    try:
        d0 = _jit.kernel_sources_digest()
        other.write_text("x = 2\n")  # not a kernel source
        _jit.kernel_sources_digest.cache_clear()
        assert _jit.kernel_sources_digest() == d0
        b.write_text(f"{_jit._MARKER.decode()}\nY = 1\n")  # a kernel source another calls
        _jit.kernel_sources_digest.cache_clear()
        assert _jit.kernel_sources_digest() != d0
    finally:
        _jit.kernel_sources_digest.cache_clear()


def test_the_real_package_lists_its_kernel_sources():
    """The digest reads the modules above (and no others define kernels with our njit)."""
    found = set()
    for d in _jit._package_dirs():
        for path in d.rglob("*.py"):
            if _jit._MARKER in path.read_bytes() and path.name != "_jit.py":
                found.add(path.stem)
    assert found == {m.rsplit(".", 1)[1] for m in KERNEL_MODULES}


@pytest.mark.parametrize("same_digest, hit", [(True, True), (False, False)])
def test_a_cached_kernel_is_reused_only_under_the_same_digest(tmp_path, same_digest, hit):
    """End to end, through numba's own cache: a kernel compiled and cached by one process is
    loaded by the next only if the kernel-source digest is the same."""
    (tmp_path / "kmod.py").write_text(textwrap.dedent(f"""
        {_jit._MARKER.decode()}

        @njit(cache=True)
        def f(x):
            return 2.0 * x + 1.0
    """))
    prog = textwrap.dedent("""
        import sys
        from eye_gym import _jit
        if sys.argv[1] != "same":
            _jit.kernel_sources_digest = lambda: "another digest"
        sys.path.insert(0, sys.argv[2])
        import kmod
        assert kmod.f(1.5) == 4.0
        print(kmod.f.stats.cache_hits.get(kmod.f.signatures[0], 0))
    """)

    def run(mode: str) -> int:
        r = subprocess.run([sys.executable, "-c", prog, mode, str(tmp_path)],
                           capture_output=True, text=True, timeout=300)
        assert r.returncode == 0, r.stderr[-2000:]
        return int(r.stdout.split()[-1])

    assert run("same") == 0  # first compile, saved
    assert run("same" if same_digest else "other") == (1 if hit else 0)
