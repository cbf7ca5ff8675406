"""Sphinx configuration of hgrain's documentation site (build: see docs/README.md)."""

import os
import sys

sys.path.insert(0, os.path.abspath(".."))

project = "hgrain"
author = "the hgrain developers"
release = "0.1.0"

extensions = ["sphinx.ext.autodoc", "sphinx.ext.mathjax", "numpydoc", "myst_parser"]
source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
exclude_patterns = ["_build"]
root_doc = "index"

# the API reference comes from the docstrings; the order a module lists its names in
autodoc_member_order = "bysource"
autodoc_default_options = {"members": True, "undoc-members": False, "show-inheritance": False}
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
# the pages are GitHub markdown: links to files outside this folder (the benchmarks, tests) are
# plain links there, not cross-references here
myst_heading_anchors = 3
suppress_warnings = ["myst.xref_missing"]

html_theme = "alabaster"
html_static_path = []


def _escape_bars(app, what, name, obj, options, lines):
    """The docstrings write absolute values and norms as |x|, which reStructuredText would read
    as substitution references: escape the bars (no docstring uses a grid table)."""
    for i, line in enumerate(lines):
        if "|" in line and not line.lstrip().startswith(("+-", "+=")):
            lines[i] = line.replace("|", "\\|")


def setup(app):
    app.connect("autodoc-process-docstring", _escape_bars, priority=400)
