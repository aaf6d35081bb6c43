"""Sphinx settings of the documentation; rosdoc2 wraps this file (see rosdoc2.yaml).

rosdoc2 adds autodoc, intersphinx, myst_parser and its theme, and runs sphinx-apidoc into the
source folder, so this file only says what is particular to omni_base.
"""

import os
import re
import sys
from pathlib import Path


def _source_root() -> Path | None:
    """The checkout being documented, so autodoc documents it rather than an installed copy."""
    here = Path(globals().get("__file__", "conf.py")).resolve()
    candidates = [here.parent.parent]  # plain sphinx-build: this file is docs/conf.py
    try:
        # rosdoc2 runs this file's text from a conf.py of its own that names this file's path.
        wrapper = re.search(r'exec\(open\("([^"]+)"\)', here.read_text(encoding="utf-8"))
    except OSError:
        wrapper = None
    if wrapper:
        candidates.insert(0, Path(wrapper.group(1)).resolve().parent.parent)
    for folder in candidates:
        if (folder / "omni_base" / "__init__.py").is_file() and (folder / "package.xml").is_file():
            return folder
    return None


_root = _source_root()
if _root is not None:  # else autodoc imports the installed omni_base
    sys.path.insert(0, os.fspath(_root))

project = "omni_base"
author = "omni_base maintainers"
copyright = "omni_base maintainers. License: Apache-2.0"

master_doc = "index"
source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
exclude_patterns = ["_build", "figures/*.py"]

# GitHub's heading anchors, so the guides' links (ros.md#parameters) work here as on GitHub.
myst_heading_anchors = 4
myst_enable_extensions = ["dollarmath"]

autodoc_default_options = {"members": True, "show-inheritance": True}
autodoc_member_order = "bysource"

# rosdoc2 renders the README as standard_docs/README (an include of standard_docs/original/
# README.md); the two other copies it leaves would only repeat it.
exclude_patterns += ["__readme_include.rst", "standard_docs/original/README.md"]


def _link_to_built(target: str, up: str) -> str:
    """A repository-relative link target of the README as the built tree has it."""
    if target.startswith("docs/"):
        return up + target[len("docs/") :]
    if target in ("LICENSE", "CHANGELOG.rst"):
        return f"{up}standard_docs/{target.split('.')[0]}.rst"
    return target


def _readme_links(app) -> None:
    """The README links docs/ and the release files from the repository root; in the built tree
    the guides are the top and the README is standard_docs/README, one folder down. rosdoc2
    copied it into the build folder, so the copy is what changes."""
    readme = Path(app.srcdir) / "standard_docs" / "original" / "README.md"
    if readme.is_file():
        text = readme.read_text(encoding="utf-8")
        text = re.sub(r"\]\(([^)\s#]+)", lambda m: "](" + _link_to_built(m.group(1), "../"), text)
        readme.write_text(text, encoding="utf-8")


def _guide_links(app, docname, source) -> None:
    """The guides link the README as ../README.md; here it is standard_docs/README."""
    up = "../" * docname.count("/")
    source[0] = source[0].replace("](../README.md)", f"]({up}standard_docs/README.rst)")


def _plain_bars(app, what, name, obj, options, lines) -> None:
    """The docstrings are plain text in the paper's notation, where |x| is an absolute value;
    reST would read it as a substitution reference (an error). Escape each bar, except inside
    ``literals`` and literal blocks, where reST shows text as it is."""
    literal_indent = None  # the indent of the line that opened a literal block (it ends "::")
    for i, line in enumerate(lines):
        indent = len(line) - len(line.lstrip())
        if literal_indent is not None and (not line.strip() or indent > literal_indent):
            continue
        literal_indent = indent if line.rstrip().endswith("::") else None
        parts = re.split(r"(``.*?``)", line)
        lines[i] = "".join(p if p.startswith("``") else p.replace("|", "\\|") for p in parts)


def setup(app) -> None:
    app.connect("builder-inited", _readme_links)
    app.connect("source-read", _guide_links)
    app.connect("autodoc-process-docstring", _plain_bars)
