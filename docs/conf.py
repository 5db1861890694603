"""Sphinx configuration of the ehafdd documentation site.

Build (warnings are errors)::

    sphinx-build -W --keep-going -b html docs docs/_build/html

The prose is Markdown (MyST), the API reference is rendered from the numpydoc docstrings, and
the gallery examples in ``docs/gallery`` are executed at every build (sphinx-gallery), so none
of them can drift from the code.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
os.environ.setdefault("MPLBACKEND", "Agg")

HERE = Path(__file__).resolve().parent
# the source tree comes first, so a checkout builds its own docs even beside an installed package
sys.path.insert(0, str(HERE.parent / "src"))

import ehafdd  # noqa: E402

project = "ehafdd"
author = "ehafdd contributors"
copyright = "ehafdd contributors, MIT licence"  # noqa: A001
release = ehafdd.__version__
version = release

extensions = [
    "myst_parser",
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
    "numpydoc",
    "sphinx_gallery.gen_gallery",
]

source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
root_doc = "index"
exclude_patterns = [
    "_build",
    "Thumbs.db",
    ".DS_Store",
    "gallery/README.rst",  # sphinx-gallery turns it into auto_gallery/index.rst
    "auto_gallery/*.py",
    "auto_gallery/*.ipynb",
    "auto_gallery/*.zip",
    "auto_gallery/*.md5",
    "auto_gallery/*.json",
    "tools/*",
    "examples/*",
]
templates_path = ["_templates"]

# -- MyST ---------------------------------------------------------------------------------------
myst_enable_extensions = ["colon_fence", "deflist"]
# anchors for the headings of the existing chapters, so that ``page.md#section`` links resolve
myst_heading_anchors = 3

# -- autodoc / autosummary / numpydoc ----------------------------------------------------------
autosummary_generate = True
autosummary_imported_members = True
autosummary_ignore_module_all = False  # document exactly what each module lists in __all__
autodoc_default_options = {"members": True, "member-order": "bysource"}
autodoc_typehints = "none"  # numpydoc renders the types written in the docstrings
autodoc_preserve_defaults = True
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_xref_param_type = False

# -- sphinx-gallery ----------------------------------------------------------------------------
sphinx_gallery_conf = {
    "examples_dirs": "gallery",
    "gallery_dirs": "auto_gallery",
    "filename_pattern": r"/plot_",
    "within_subsection_order": "FileNameSortKey",
    "download_all_examples": False,
    "remove_config_comments": True,
    "show_memory": False,
    "abort_on_example_error": True,
    "matplotlib_animations": False,
    "image_scrapers": ("matplotlib",),
    "reset_modules": ("matplotlib",),
    "plot_gallery": "True",
}

# -- HTML --------------------------------------------------------------------------------------
html_theme = "furo"
html_title = f"ehafdd {release}"
html_static_path = ["_static"]
html_css_files = ["ehafdd.css"]
html_show_sourcelink = False
html_theme_options = {
    "navigation_with_keys": True,
}

# numpydoc's "See Also" and autodoc cross-references should resolve; a missing target is a warning
nitpicky = False
