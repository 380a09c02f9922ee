"""Sphinx configuration of the ThrusterBiped documentation site (furo + MyST).

Build: ``bash scripts/build-docs.sh`` (warnings are errors, internal links checked). The API pages
import the installed ``thruster_biped`` package (``bash scripts/install.sh ...`` first); the
scenario and extras tables are generated at build time by ``docs/_ext/thruster_docs.py``.
"""

from __future__ import annotations

import os
import shutil
import sys
from pathlib import Path

DOCS = Path(__file__).resolve().parent
ROOT = DOCS.parent
sys.path.insert(0, str(DOCS / "_ext"))

project = "ThrusterBiped"
author = "The ThrusterBiped developers"
copyright = "The ThrusterBiped developers (MIT licence)"
try:
    import thruster_biped

    release = version = thruster_biped.__version__
except ImportError:  # the API pages then fail loudly in autodoc (a warning, so an error with -W)
    release = version = ""

extensions = [
    "myst_parser",
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "thruster_docs",
]

source_suffix = {".md": "markdown"}
root_doc = "index"
exclude_patterns = ["_build", "_ext", "Thumbs.db", ".DS_Store"]
# The rustdoc link exists only when scripts/build-docs.sh --rustdoc built and copies it.
if os.environ.get("THRUSTER_RUSTDOC_DIR"):
    tags.add("rustdoc")  # noqa: F821 - `tags` is injected by Sphinx

# MyST: ```{directive}``` and :::{directive}::: blocks, anchors for headings down to ###, so that
# `[text](page.md#a-heading)` links resolve (and are checked: a missing anchor is a warning).
myst_enable_extensions = ["colon_fence", "deflist", "fieldlist", "attrs_inline"]
myst_heading_anchors = 4

# Autodoc: the docstrings are reStructuredText with Sphinx roles (Gymnasium's convention).
autodoc_default_options = {"members": True, "member-order": "bysource", "undoc-members": False}
autodoc_typehints = "description"
autodoc_class_signature = "separated"
autosummary_generate = False

html_theme = "furo"
html_title = "ThrusterBiped"
html_static_path: list[str] = []
html_show_sourcelink = False
html_last_updated_fmt = None
# Every external URL is skipped by `-b linkcheck` (no network here); internal links are checked by
# scripts/check_links.py on the built HTML.
linkcheck_ignore = [r"https?://.*"]


def _env_docstring(app, what, name, obj, options, lines):
    """The env's class docstring is Markdown (Gymnasium's env-page convention) and is the source of
    the environment page: in the API reference keep its first line and point to that page."""
    if name == "thruster_biped.ThrusterBipedEnv" or name == "thruster_biped.env.ThrusterBipedEnv":
        if what == "class" and any(line.strip() == "## Description" for line in lines):
            first = lines[0]
            lines[:] = [first, "", "Spaces, rewards, episode end and every keyword: :doc:`/environment`.", ""]


def _inherited_docstring(app, what, name, obj, options, lines):
    """A method of the package without a docstring of its own inherits gymnasium's or SB3's, written
    for their sites (Google style, their own references): name the method it implements instead."""
    if not name.startswith("thruster_biped.") or what not in ("method", "attribute", "property"):
        return
    func = getattr(obj, "fget", obj)
    if lines and getattr(func, "__doc__", "") is None:
        for base in ("gymnasium", "stable_baselines3"):
            owner = next((c for c in _mro_of(name) if c.__module__.startswith(base) and hasattr(c, name.rsplit(".", 1)[1])), None)
            if owner is not None:
                lines[:] = [f"``{owner.__module__}.{owner.__qualname__}.{name.rsplit('.', 1)[1]}``, as documented by "
                            f"{base}; the env's behaviour is on :doc:`/environment`.", ""]
                return


def _mro_of(name):
    """The MRO of the class that defines attribute ``name`` (a dotted path under thruster_biped)."""
    import importlib

    parts = name.split(".")
    for i in range(len(parts) - 1, 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:i]))
        except ImportError:
            continue
        for part in parts[i:-1]:
            obj = getattr(obj, part, None)
        return list(getattr(obj, "__mro__", ()))[1:]
    return []


def _orphan_notebook(app, docname, source):
    """The lab notebook is built but stays out of the navigation (linked once, from the front page)."""
    if docname == "notebook" and not source[0].lstrip().startswith("---"):
        source[0] = "---\norphan: true\n---\n\n" + source[0]


def _copy_rustdoc(app, exception):
    """With THRUSTER_RUSTDOC_DIR (cargo's target/doc), copy the built rustdoc to <html>/rustdoc/."""
    src = os.environ.get("THRUSTER_RUSTDOC_DIR")
    if exception is None and src and app.builder.format == "html":
        dst = Path(app.outdir) / "rustdoc"
        shutil.rmtree(dst, ignore_errors=True)
        shutil.copytree(src, dst)


def setup(app):
    app.connect("autodoc-process-docstring", _env_docstring)
    app.connect("autodoc-process-docstring", _inherited_docstring)
    app.connect("source-read", _orphan_notebook)
    app.connect("build-finished", _copy_rustdoc)
