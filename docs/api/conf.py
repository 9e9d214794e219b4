"""Sphinx configuration of the API reference (built from the docstrings).

Build it from the repository's root, warnings as errors (as CI does)::

    python -m sphinx -W --keep-going -b html docs/api docs/_build/html
"""

from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
# The reference documents the source tree it sits in, installed or not.
sys.path.insert(0, str(ROOT / "src"))

from qapcorr import __version__  # noqa: E402

project = "qapcorr"
author = "qapcorr developers"
copyright = "2026, qapcorr developers"
release = version = __version__

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.intersphinx",
    "sphinx.ext.viewcode",
    "numpydoc",
]
templates_path = ["_templates"]
exclude_patterns = ["_build", "generated/*.tmp"]

autosummary_generate = True
# A package's page lists its submodules (its __all__ re-exports them: each name is documented
# once, where it is defined); a module's page documents its __all__ (autodoc's default).
autosummary_ignore_module_all = True
autodoc_default_options = {"show-inheritance": True}
autodoc_typehints = "none"  # the numpydoc sections carry the types
autodoc_member_order = "bysource"
autoclass_content = "class"
# numpydoc: one page per module, members inline (no per-method stub pages)
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_xref_param_type = False

# No network at build time: intersphinx inventories are not fetched (the references stay text).
intersphinx_mapping: dict = {}

html_theme = "alabaster"
html_static_path: list[str] = []
html_title = f"qapcorr {__version__} API reference"
