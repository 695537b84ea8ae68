"""Sphinx configuration of the mpcvs documentation.

Build: ``sphinx-build -W -b html docs docs/_build/html`` (warnings are errors). The notebooks of
``notebooks/`` (``docs/notebooks`` links to them) are executed during the build and cached by
jupyter-cache under ``docs/_build/.jupyter_cache``, so a rebuild re-executes only the notebooks that
changed. ``MPCVS_DOCS_EXECUTE=off`` renders them without executing them (the quick check run by
``tests/test_docs.py``).
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # document the checkout being built, not an installed copy

import mpcvs  # noqa: E402

project = "mpcvs"
author = "the mpcvs authors"
copyright = "2026, the mpcvs authors"
release = mpcvs.__version__
version = release

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
    "sphinx.ext.viewcode",
    "numpydoc",
    "myst_nb",
]

source_suffix = {".rst": "restructuredtext", ".md": "myst-nb", ".ipynb": "myst-nb"}
templates_path = ["_templates"]
exclude_patterns = ["_build", "**.ipynb_checkpoints", "Thumbs.db", ".DS_Store"]

# API reference: one page per module, generated from the docstrings (numpydoc style).
autosummary_generate = True
autosummary_imported_members = False
autodoc_default_options = {"members": True, "show-inheritance": True, "ignore-module-all": True}
autodoc_member_order = "bysource"
autodoc_typehints = "none"  # the numpydoc Parameters sections carry the types
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_xref_param_type = False

# Notebooks: executed (cached) unless MPCVS_DOCS_EXECUTE says otherwise.
nb_execution_mode = os.environ.get("MPCVS_DOCS_EXECUTE", "cache")
nb_execution_cache_path = str(ROOT / "docs" / "_build" / ".jupyter_cache")
nb_execution_timeout = 900
nb_execution_raise_on_error = True
nb_execution_show_tb = True
nb_merge_streams = True
myst_enable_extensions = ["dollarmath", "amsmath"]
myst_heading_anchors = 3

html_theme = "furo"
html_title = f"mpcvs {release}"
suppress_warnings = ["mystnb.unknown_mime_type"]


def _skip_member(app, what, name, obj, skip, options):
    """Document a module's own ``__all__`` only; leave out aliases of NumPy functions and types.

    A package re-exports its modules' names, and each is documented once, in the module that
    defines it; ``NumpyOps.sin`` is ``numpy.sin`` (documented by NumPy), ``Intrinsics`` a type alias.
    """
    import types

    if isinstance(obj, (types.GenericAlias, types.ModuleType)):
        return True
    if str(getattr(obj, "__module__", "") or "").startswith("numpy") or type(obj).__name__ == "ufunc":
        return True
    if what == "module":
        module = sys.modules.get(getattr(obj, "__module__", None) or "")
        public = getattr(module, "__all__", None)
        if public is not None and name not in public:
            return True
    return None


def setup(app):
    app.connect("autodoc-skip-member", _skip_member)
