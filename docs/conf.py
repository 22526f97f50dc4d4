"""Sphinx configuration of the sheetsteer documentation.

Build the HTML (warnings are errors)::

    pip install -e '.[docs]'
    python -m sphinx -W -b html docs docs/_build/html

``SHEETSTEER_GALLERY`` chooses which gallery examples run during the build:
``all`` (the default, and what CI runs), ``fast`` (all but the two that need a C
compiler, FMPy or a CasADi solve: ``plot_export_c_fmu.py`` and
``plot_optimal_reference.py``, which are then shown with their code but without their
output) or ``none``.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE / "_ext"))

import sheetsteer  # noqa: E402

project = "sheetsteer"
author = "the sheetsteer developers"
copyright = "2026, the sheetsteer developers"
release = version = sheetsteer.__version__

extensions = [
    "myst_parser",
    "numpydoc",
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
    "sphinx.ext.viewcode",
    "sphinxarg.ext",
    "sphinx_copybutton",
    "sphinx_gallery.gen_gallery",
    "sheetsteer_docstrings",  # |x| in a docstring is an absolute value, not a substitution
    "sheetsteer_params",  # the parameter reference, walked from Scenario's groups
    "sheetsteer_bench",  # a benchmark's JSON output as a table
    "sheetsteer_layers",  # the floors of tests/test_layers.py with their modules
]

source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
root_doc = "index"
exclude_patterns = ["_build", "**.ipynb_checkpoints", "auto_examples/*.ipynb",
                    "auto_examples/*.py", "auto_examples/*.zip", "auto_examples/*.md5",
                    "auto_examples/*.json"]
templates_path = ["_templates"]

# -- MyST: the user guide is Markdown that also reads on GitHub ---------------------------
myst_enable_extensions = ["dollarmath", "colon_fence", "deflist"]
myst_heading_anchors = 3

# -- API reference: autosummary over the packages, numpydoc docstrings --------------------
autosummary_generate = True
autosummary_imported_members = False
# a module page documents what the module defines; the package's re-exports (for example
# the function ``sheetsteer.simulate``, which shadows the module of that name) are
# documented where they are defined
autodoc_default_options = {"members": True, "ignore-module-all": True}
autodoc_member_order = "bysource"
autodoc_typehints = "none"          # numpydoc states the types in the docstring
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_xref_param_type = False
numpydoc_validation_checks: set[str] = set()

# -- the gallery -------------------------------------------------------------------------
_GALLERY = os.environ.get("SHEETSTEER_GALLERY", "all")
_RUN = {"all": r"/plot_.*\.py$",
        "fast": r"/plot_(?!export_c_fmu|optimal_reference).*\.py$",
        "none": r"^$"}
if _GALLERY not in _RUN:
    raise ValueError(f"SHEETSTEER_GALLERY must be one of {sorted(_RUN)}, got {_GALLERY!r}")
sphinx_gallery_conf = {
    "examples_dirs": str(HERE.parent / "examples"),
    "gallery_dirs": "auto_examples",
    "filename_pattern": _RUN[_GALLERY],
    "ignore_pattern": r"__init__\.py|/_",
    "download_all_examples": False,
    "remove_config_comments": True,
    "within_subsection_order": "FileNameSortKey",
    "matplotlib_animations": False,
    "abort_on_example_error": True,
    "image_scrapers": ("matplotlib",),
    "reset_modules": ("matplotlib",),
    "show_memory": False,
    "plot_gallery": "True",
}

# -- HTML --------------------------------------------------------------------------------
html_theme = "pydata_sphinx_theme"
html_title = "sheetsteer"
html_static_path: list[str] = []
html_theme_options = {
    "navigation_depth": 3,
    "show_toc_level": 2,
    "navbar_align": "left",
}
html_show_sourcelink = False
