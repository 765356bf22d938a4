"""Sphinx configuration of the windrower_verify documentation.

Build: ``sphinx-build -W -b html docs /tmp/docs-out`` (warnings are errors).  The
configuration and check references and each command's options are generated at build time
from the package (``_ext/wv_reference.py``), never copied by hand.
"""

import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE / "_ext"))
sys.path.insert(0, str(HERE.parent / "src"))

from windrower_verify import __version__  # noqa: E402

project = "windrower_verify"
author = "the windrower_verify authors"
copyright = "the windrower_verify authors"
version = release = __version__
extensions = ["sphinx.ext.autodoc", "sphinx.ext.napoleon", "wv_reference"]
autodoc_member_order = "bysource"
autodoc_typehints = "none"
napoleon_google_docstring = False
napoleon_numpy_docstring = True
exclude_patterns = ["_build"]
html_theme = "alabaster"
html_static_path = []
html_last_updated_fmt = None
html_show_sourcelink = False
