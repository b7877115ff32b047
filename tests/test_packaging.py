"""Packaging: the controllers in the top-level folder ``agents/`` install as ``eye_gym.agents``
(pyproject's ``package-dir``), and no top-level ``agents`` of ours is importable once installed."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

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
