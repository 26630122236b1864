"""Sphinx configuration of the motioncard manual (docs/): Markdown pages through MyST.

Build: ``sphinx-build -W docs docs/_build`` (tests/docs/test_manual.py builds it with warnings as errors)."""

project = "motioncard"
author = "the motioncard developers"
import os
import sys

sys.path.insert(0, os.path.abspath(".."))        # the packages, importable without an install too

extensions = ["myst_parser", "sphinx.ext.autodoc", "sphinx.ext.napoleon"]
napoleon_google_docstring = False            # numpydoc sections (Parameters, Attributes)
napoleon_use_ivar = True
autodoc_default_options = {"show-inheritance": True}
autodoc_typehints = "signature"
source_suffix = {".md": "markdown"}
root_doc = "index"
exclude_patterns = ["_build"]
myst_heading_anchors = 3
html_theme = "alabaster"
html_title = "motioncard manual"
