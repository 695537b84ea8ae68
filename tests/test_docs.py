"""The documentation's examples run, and its pages list what the repository holds.

Every ```python block of a page of docs/ runs, the blocks of one page in order in one namespace,
from the repository's root (the pages' paths are relative to it); every docstring example
(``>>>``) of mpcvs runs as a doctest. The Sphinx build itself (``sphinx-build -W``, warnings as
errors, the notebooks executed) runs in ``.ci/run`` after the test suite, being longer than a test.
"""

from __future__ import annotations

import doctest
import importlib
import inspect
import pkgutil
import re
from pathlib import Path

import matplotlib
import pytest

import mpcvs

matplotlib.use("Agg")

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
PAGES = sorted(p for p in DOCS.rglob("*.md") if "_build" not in p.parts and "notebooks" not in p.parts)
BLOCK = re.compile(r"^```python\n(.*?)^```", re.S | re.M)


def page_blocks(page: Path) -> list[str]:
    """The Python blocks of one page, in order."""
    return BLOCK.findall(page.read_text())


PAGES_WITH_CODE = [page for page in PAGES if page_blocks(page)]


def test_the_guide_has_runnable_examples():
    names = {page.relative_to(DOCS).as_posix() for page in PAGES_WITH_CODE}
    assert {"guide/features.md", "guide/ocp.md", "guide/servo.md", "formulas.md"} <= names


@pytest.mark.parametrize("page", PAGES_WITH_CODE, ids=[p.relative_to(DOCS).as_posix() for p in PAGES_WITH_CODE])
def test_page_examples_run(page, monkeypatch):
    monkeypatch.chdir(ROOT)
    namespace: dict = {"__name__": "docs_example"}
    for number, block in enumerate(page_blocks(page)):
        exec(compile(block, f"{page.relative_to(ROOT)} block {number + 1}", "exec"), namespace)
    import matplotlib.pyplot as plt
    plt.close("all")


def _modules_with_examples() -> list[str]:
    names = ["mpcvs"] + [info.name for info in pkgutil.walk_packages(mpcvs.__path__, prefix="mpcvs.")]
    found = []
    for name in sorted(names):
        source = (ROOT / Path(*name.split("."))).with_suffix(".py")
        if not source.exists():
            source = ROOT / Path(*name.split(".")) / "__init__.py"
        if ">>>" in source.read_text():
            found.append(name)
    return found


MODULES_WITH_EXAMPLES = _modules_with_examples()


def test_there_are_docstring_examples():
    assert "mpcvs.mpc.declaration" in MODULES_WITH_EXAMPLES


@pytest.mark.parametrize("name", MODULES_WITH_EXAMPLES)
def test_docstring_examples_run(name):
    module = importlib.import_module(name)
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    assert result.attempted > 0, f"{name}: no example found by doctest"
    assert result.failed == 0, f"{name}: {result.failed} of {result.attempted} examples failed"


def _toctree_entries(page: Path) -> set[str]:
    entries = set()
    for body in re.findall(r"```\{toctree\}\n(.*?)```", page.read_text(), re.S):
        entries |= {line.strip() for line in body.splitlines() if line.strip() and not line.startswith(":")}
    return entries


def test_every_notebook_is_in_the_gallery():
    notebooks = {f"notebooks/{p.stem}" for p in (ROOT / "notebooks").glob("*.ipynb")}
    assert notebooks and notebooks == _toctree_entries(DOCS / "gallery.md")


def test_every_guide_page_is_in_the_guide():
    pages = {p.stem for p in (DOCS / "guide").glob("*.md")} - {"index"}
    assert pages == _toctree_entries(DOCS / "guide" / "index.md")


def test_docs_build_command_is_in_the_readme_and_in_ci():
    command = "sphinx-build -W -b html docs docs/_build/html"
    assert command in (ROOT / "README.md").read_text()
    assert command in (ROOT / ".ci" / "run").read_text()
    assert command in (DOCS / "index.md").read_text()
