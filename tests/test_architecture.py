"""The package's layers (docs/architecture.md): the import-linter contract of pyproject.toml holds,
and it does fail when a module imports from a layer above its own."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
LINT = [sys.executable, "-c", "import sys; from importlinter.cli import lint_imports_command; "
        "sys.exit(lint_imports_command())", "--no-cache"]


def lint(tree: Path) -> subprocess.CompletedProcess:
    """import-linter on the package in ``tree`` (its cspine_pin/ and pyproject.toml)."""
    env = dict(os.environ, PYTHONPATH=str(tree))
    return subprocess.run([*LINT, str(tree / "pyproject.toml")], cwd=tree, env=env, capture_output=True,
                          text=True, timeout=300)


@pytest.fixture(scope="module")
def copy_of_the_package(tmp_path_factory) -> Path:
    tree = tmp_path_factory.mktemp("tree")
    shutil.copytree(ROOT / "cspine_pin", tree / "cspine_pin", ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy(ROOT / "pyproject.toml", tree / "pyproject.toml")
    return tree


def test_the_layers_contract_is_kept():
    out = lint(ROOT)
    assert out.returncode == 0, out.stdout + out.stderr
    assert "2 kept, 0 broken" in out.stdout


@pytest.mark.parametrize("module, upward", [
    ("model/_upward.py", "from cspine_pin.anatomy.paths import PathSet"),
    ("solve/_upward.py", "from ..pipeline import run_trial"),
    ("anatomy/_upward.py", "import cspine_pin.emg.processing"),
    # the viewer (issue 17): nothing below it imports it, nor any study but the demo
    ("solve/_upward.py", "from cspine_pin.viz import export_result_html"),
    ("study/_upward.py", "import cspine_pin.viz.scene"),
])
def test_an_upward_import_breaks_the_contract(copy_of_the_package, module, upward):
    added = copy_of_the_package / "cspine_pin" / module
    added.write_text(f'"""An import from a layer above."""\n{upward}\n')
    try:
        out = lint(copy_of_the_package)
    finally:
        added.unlink()
    assert out.returncode != 0, out.stdout
    assert "BROKEN" in out.stdout and f"cspine_pin.{module[:-3].replace('/', '.')}" in out.stdout


def test_every_sub_package_is_installed():
    """pyproject.toml lists its packages by hand (the data package maps models/ into it): a new
    sub-package missing from that list would be absent from a wheel."""
    listed = set(tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"])
    on_disk = {".".join(p.parent.relative_to(ROOT).parts) for p in (ROOT / "cspine_pin").rglob("__init__.py")}
    assert on_disk <= listed, sorted(on_disk - listed)
