"""Sphinx configuration of the sb3-lyapunov documentation: ``python -m sphinx -W --keep-going -b html docs <out>``."""

import sb3_lyapunov

project = "sb3-lyapunov"
author = "sb3-lyapunov contributors"
copyright = "2026, sb3-lyapunov contributors"
release = sb3_lyapunov.__version__
version = release

extensions = ["myst_parser", "sphinx.ext.autodoc", "sphinx.ext.viewcode"]
source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
root_doc = "index"
# Only pages are sources: figures are read by the pages, nothing else under docs/ is a page.
exclude_patterns = ["_build", "figures"]

# Markdown: `[text](page.md#a-heading)` links work as on GitHub (anchors of every heading level).
myst_heading_anchors = 6

# API pages: Sphinx-style `:param:` docstrings, members in source order, type hints in the descriptions.
autodoc_member_order = "bysource"
autodoc_typehints = "description"
autodoc_default_options = {"members": True, "show-inheritance": True}

html_theme = "sphinx_rtd_theme"
html_title = f"sb3-lyapunov {release}"
