"""Packaging: the controllers in the top-level folder ``agents/`` install as ``eye_gym.agents``
(pyproject's ``package-dir``), and no top-level ``agents`` of ours is importable once installed."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.no_float  # files, processes, the packaging: CI's second run skips

ROOT = Path(__file__).resolve().parents[1]


def _pyproject() -> dict:
    try:
        import tomllib
    except ModuleNotFoundError:  # Python 3.10
        tomllib = pytest.importorskip("tomli")
    return tomllib.loads((ROOT / "pyproject.toml").read_text())


def test_every_package_folder_is_listed():
    tool = _pyproject()["tool"]["setuptools"]
    listed = set(tool["packages"])
    found = {".".join(p.parent.relative_to(ROOT).parts)
             for p in (ROOT / "eye_gym").rglob("__init__.py")}
    # the folder agents/ and its subpackages, mapped by package-dir
    found |= {".".join(("eye_gym", *p.parent.relative_to(ROOT).parts))
              for p in (ROOT / "agents").rglob("__init__.py")}
    assert listed == found
    assert tool["package-dir"]["eye_gym.agents"] == "agents"
    assert (ROOT / "agents" / "__init__.py").is_file()


def test_installed_import_name_is_eye_gym_agents(tmp_path):
    # run outside the checkout, so that only the installed package can be found
    code = ("import importlib.util, pathlib, eye_gym.agents.registry as r, eye_gym.agents.rl\n"
            "print(pathlib.Path(r.__file__).resolve().parent)\n"
            "s = importlib.util.find_spec('agents')\n"
            "print(None if s is None else pathlib.Path(s.origin).resolve().parent)\n")
    out = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True,
                         text=True, check=True).stdout.split("\n")
    # editable install: this checkout's agents/; a wheel: site-packages/eye_gym/agents
    assert Path(out[0]) in (ROOT / "agents",) or Path(out[0]).parts[-2:] == ("eye_gym", "agents")
    # a top-level "agents" may belong to another distribution, never to this checkout
    assert out[1] == "None" or Path(out[1]) != ROOT / "agents"


# --- layout (issue 19): one home per concern, imports that run one way ----------------------

def _python_files() -> list[Path]:
    return [*(ROOT / "eye_gym").rglob("*.py"), *(ROOT / "agents").rglob("*.py"),
            ROOT / "train.py", ROOT / "evaluate.py", *(ROOT / "benchmarks").rglob("*.py")]


def _module_of(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    if parts[0] == "agents":
        parts = ("eye_gym", *parts)
    return ".".join(parts).removesuffix(".__init__")


def _imports(path: Path) -> set[str]:
    """Every module ``path`` imports (function-level imports included); ``from a import b``
    counts as ``a.b`` where ``b`` is a module of ours."""
    import ast

    out = set()
    for n in ast.walk(ast.parse(path.read_text())):
        if isinstance(n, ast.Import):
            out |= {a.name for a in n.names}
        elif isinstance(n, ast.ImportFrom) and n.module and n.level == 0:
            out.add(n.module)
            out |= {f"{n.module}.{a.name}" for a in n.names}
    return out


def _node(module: str) -> str | None:
    """The subpackage of a module (eye_gym.agents with its rl/; eye_gym's top-level modules:
    each its own node)."""
    p = module.split(".")
    if p[0] in ("train", "evaluate"):
        return "scripts"
    if p[0] != "eye_gym" or len(p) == 1:
        return None
    return f"eye_gym.{p[1]}"


def _subpackage_graph() -> dict[str, set[str]]:
    ours = {_module_of(f) for f in _python_files()}
    graph: dict[str, set[str]] = {}
    for f in _python_files():
        if f.parent.name == "benchmarks" or f.name in ("train.py", "evaluate.py") and \
                f.parent == ROOT:
            src = "scripts" if f.parent == ROOT else None
        else:
            src = _node(_module_of(f))
        if src is None:
            continue
        for m in _imports(f):
            if m in ours or m.rsplit(".", 1)[0] in ours:
                dst = _node(m if m in ours else m.rsplit(".", 1)[0])
                if dst is not None and dst != src:
                    graph.setdefault(src, set()).add(dst)
    return graph


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected groups of more than one node (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    out: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            group = []
            while True:
                w = stack.pop()
                group.append(w)
                if w == v:
                    break
            if len(group) > 1:
                out.append(sorted(group))

    for v in sorted(set(graph) | {w for ws in graph.values() for w in ws}):
        if v not in index:
            visit(v)
    return out


def test_command_lines_sit_on_top():
    """No library module imports the command lines (eye_gym.cli, train.py, evaluate.py);
    tests and benchmarks import library modules (eye_gym.cli included), never the scripts;
    the episode runner and the file helpers import none of the layers above them."""
    scripts = {"train", "evaluate"}
    for f in _python_files() + list((ROOT / "tests").glob("*.py")):
        if f in (ROOT / "train.py", ROOT / "evaluate.py"):
            continue
        imported = _imports(f)
        assert not imported & scripts, (f, imported & scripts)
        if f.parent.name in ("tests", "benchmarks") or _module_of(f).startswith("eye_gym.cli"):
            continue
        cli = {m for m in imported if m == "eye_gym.cli" or m.startswith("eye_gym.cli.")}
        assert not cli, (f, cli)
    for low in ("eye_gym/runner.py", "eye_gym/files.py"):
        above = {m for m in _imports(ROOT / low) if m.startswith(
            ("eye_gym.agents", "eye_gym.analysis", "eye_gym.evaluation", "eye_gym.cli"))}
        assert not above, (low, above)


def test_env_ids_are_written_once():
    """The env ids are spelled in eye_gym/__init__.py only; code names them by
    eye_gym.ENV_ID / PLAN_ENV_ID (docstrings and comments may spell them)."""
    import ast

    found = []
    for f in _python_files():
        tree = ast.parse(f.read_text())
        docs = {id(st.value) for n in ast.walk(tree)
                if isinstance(n, (ast.Module, ast.ClassDef, ast.FunctionDef,
                                  ast.AsyncFunctionDef))
                for st in n.body if isinstance(st, ast.Expr)
                and isinstance(st.value, ast.Constant) and isinstance(st.value.value, str)}
        found += [f"{f.relative_to(ROOT)}:{n.lineno}" for n in ast.walk(tree)
                  if isinstance(n, ast.Constant) and isinstance(n.value, str)
                  and id(n) not in docs and ("BioEye-v0" in n.value
                                             or "BioEyePlan-v0" in n.value)]
    assert found == ["eye_gym/__init__.py:21", "eye_gym/__init__.py:33"]


def test_subpackages_import_without_cycles():
    """The subpackages import one way (issue 19): the experiment drivers sit on top of the
    controllers and the analysis, the figure plumbing (eye_gym.plotting) below both."""
    graph = _subpackage_graph()
    assert _cycles(graph) == [], graph


def test_analysis_imports_no_controller_and_no_experiment():
    """Scoring code never imports a controller (eye_gym.agents) or an experiment driver
    (eye_gym.experiments), and no library module imports an experiment: only the drivers (and
    tests, benchmarks) run controllers on sets."""
    graph = _subpackage_graph()
    assert not graph.get("eye_gym.analysis", set()) & {
        "eye_gym.agents", "eye_gym.experiments", "eye_gym.evaluation", "eye_gym.cli"}
    importers = sorted(src for src, dst in graph.items() if "eye_gym.experiments" in dst)
    assert importers == [], importers
    for low in ("eye_gym.agents", "eye_gym.models"):
        assert "eye_gym.analysis" not in graph.get(low, set()), low


def _module_graph() -> dict[str, set[str]]:
    """Module -> the modules of ours it imports (library modules; function-level imports
    included). ``from pkg import name`` is an edge to ``pkg.name`` where that is a module, to
    ``pkg`` (its ``__init__``) for any other name."""
    import ast

    ours = {_module_of(f) for f in _python_files()}
    graph: dict[str, set[str]] = {}
    for f in _python_files():
        src = _module_of(f)
        if f.parent.name == "benchmarks" or src in ("train", "evaluate"):
            continue
        out: set[str] = set()
        for n in ast.walk(ast.parse(f.read_text())):
            if isinstance(n, ast.Import):
                out |= {a.name for a in n.names if a.name in ours}
            elif isinstance(n, ast.ImportFrom) and n.module and n.level == 0:
                subs = {f"{n.module}.{a.name}" for a in n.names} & ours
                out |= subs
                if len(subs) < len(n.names) and n.module in ours:
                    out.add(n.module)
        graph[src] = out - {src}
    return graph


def test_modules_import_without_cycles():
    """No module imports one that imports it back, inside a subpackage too (the plant and its
    pretension solver did: both now validate through eye_gym.plant.inputs)."""
    assert _cycles(_module_graph()) == []


@pytest.mark.parametrize("name", ["noise", "cost2d"])
def test_moved_experiment_commands_name_their_new_place(name):
    """``python -m eye_gym.analysis.<name>`` (the command of the earlier reports) is one error
    line naming ``python -m eye_gym.experiments.<name>``, exit 2 (the analysis module keeps the
    scoring, tables and figures, and imports no experiment)."""
    out = subprocess.run([sys.executable, "-m", f"eye_gym.analysis.{name}", "--out", "x"],
                         cwd=ROOT, capture_output=True, text=True)
    assert out.returncode == 2
    assert out.stderr.strip().splitlines() == [
        f"python -m eye_gym.analysis.{name}: error: the "
        f"{'Monte Carlo' if name == 'noise' else 'experiment'} driver moved to python -m "
        f"eye_gym.experiments.{name} (same arguments)"]
