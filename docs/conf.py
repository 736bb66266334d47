"""Sphinx configuration of the mitsuba-shade site (``docs/``).

Build: ``.venv/bin/python -m sphinx -W --keep-going -b html docs docs/_build/html``
(the ``docs`` extra installs Sphinx, myst-parser and sphinx-gallery).

Everything is offline: the alabaster theme that ships with Sphinx, math as
MathML (no MathJax from a CDN), no fonts or scripts from the network; the
browser test (tests/test_docs_browser.py) checks that no page names an
external URL.
"""

import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE / "_ext"))

import mitsuba_shade  # noqa: E402,F401  (first: it picks the bundled LLVM before mitsuba/drjit load)

project = "mitsuba-shade"
author = "the mitsuba-shade authors"
release = version = mitsuba_shade.__version__
copyright = "the mitsuba-shade authors"

extensions = [
    "myst_parser",
    "sphinx.ext.autodoc",
    "sphinx.ext.napoleon",
    "sphinx_gallery.gen_gallery",
    "mitsuba_dialect",
    "plugin_pages",
    "cli_reference",
]

source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
root_doc = "index"
exclude_patterns = ["_build", "fit_image", "images", "plugins/_generated", "auto_examples/*.ipynb", "**/*.py.md5"]
html_static_path = ["_static"]

html_theme = "alabaster"
html_theme_options = {"show_powered_by": False, "description": "Classic shading models in Mitsuba 3",
                      "fixed_sidebar": False, "page_width": "1100px"}
html_show_sphinx = False
html_show_sourcelink = False
html_copy_source = False
html_math_renderer = "mathml"
html_title = "mitsuba-shade"

# Anchors for headings down to ###, so that links such as fitting.md#--optimizer-lmadam resolve.
myst_heading_anchors = 3

autodoc_member_order = "bysource"
autodoc_default_options = {"undoc-members": False}
napoleon_numpy_docstring = True
napoleon_google_docstring = False
# Attributes as fields of the class: autodoc also documents dataclass fields as members.
napoleon_use_ivar = True

sphinx_gallery_conf = {
    "examples_dirs": str(HERE.parent / "examples" / "gallery"),
    "gallery_dirs": "auto_examples",
    "filename_pattern": r"/",  # run every example during the build
    "ignore_pattern": r"(__init__|_common)\.py",
    "image_scrapers": ("matplotlib",),
    "show_signature": False,
    "remove_config_comments": True,
    "download_all_examples": False,
    "within_subsection_order": "FileNameSortKey",
    "capture_repr": (),
    "matplotlib_animations": False,
    "reset_modules": ("matplotlib",),
    # Its execution-times page loads jQuery, Bootstrap and DataTables from CDNs.
    "write_computation_times": False,
}
