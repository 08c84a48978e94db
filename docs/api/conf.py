"""Sphinx configuration of walkgen's API reference (``make docs``; warnings are errors)."""

from importlib.metadata import version as _version

project = "walkgen"
author = "the walkgen developers"
release = _version("walkgen")
extensions = ["sphinx.ext.autodoc", "sphinx.ext.mathjax", "sphinx.ext.viewcode"]
autodoc_member_order = "bysource"
autodoc_typehints = "description"
autodoc_default_options = {"members": True, "show-inheritance": True}
# Heavy or optional imports are real: the reference is built from the installed package.
nitpicky = False
html_theme = "alabaster"
exclude_patterns = ["_build"]
