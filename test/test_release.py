"""Release files agree with each other: LICENSE, CHANGELOG.rst, package.xml and setup.py."""

from __future__ import annotations

import ast
import re
import xml.etree.ElementTree as ET
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
# package.xml's rosdep key of a Python dependency -> its name on PyPI
PYPI_NAME = {"python3-numpy": "numpy", "python3-serial": "pyserial", "python3-yaml": "pyyaml"}


def _package() -> ET.Element:
    return ET.parse(ROOT / "package.xml").getroot()


def _setup_keyword(name: str) -> object:
    tree = ast.parse((ROOT / "setup.py").read_text(encoding="utf-8"))
    for node in ast.walk(tree):
        if isinstance(node, ast.keyword) and node.arg == name:
            return ast.literal_eval(node.value)
    raise AssertionError(f"setup.py has no {name}=")


def test_license_is_the_apache_2_text_package_xml_and_setup_py_name() -> None:
    text = (ROOT / "LICENSE").read_text(encoding="utf-8")
    assert "Apache License" in text and "Version 2.0, January 2004" in text
    assert "END OF TERMS AND CONDITIONS" in text
    assert _package().findtext("license") == "Apache-2.0"
    assert _setup_keyword("license") == "Apache-2.0"


def test_every_python_exec_depend_is_installed_by_pip() -> None:
    requires = {
        re.split(r"[<>=!~ ]", r, maxsplit=1)[0].lower() for r in _setup_keyword("install_requires")
    }
    depends = {e.text for e in _package().iter("exec_depend") if e.text.startswith("python3-")}
    assert depends <= set(PYPI_NAME), f"add the PyPI name of {depends - set(PYPI_NAME)}"
    missing = {PYPI_NAME[d] for d in depends} - requires
    assert not missing, f"setup.py install_requires lacks {missing}"


def test_changelog_is_in_the_ros_format_with_this_version() -> None:
    lines = (ROOT / "CHANGELOG.rst").read_text(encoding="utf-8").splitlines()
    title = "Changelog for package omni_base"
    assert lines[1] == title and set(lines[0]) == set(lines[2]) == {"^"}
    assert len(lines[0]) == len(title)
    sections = [
        (lines[i], lines[i + 1])
        for i in range(3, len(lines) - 1)
        if lines[i + 1] and set(lines[i + 1]) == {"-"}
    ]
    for heading, underline in sections:
        assert len(underline) == len(heading), heading
        assert heading == "Forthcoming" or re.fullmatch(
            r"\d+\.\d+\.\d+ \(\d{4}-\d{2}-\d{2}\)", heading
        ), heading
    versions = [h.split()[0] for h, _ in sections if h != "Forthcoming"]
    assert versions and versions[0] == _package().findtext("version") == _setup_keyword("version")
    assert all(h != "Forthcoming" for h, _ in sections[1:]), "Forthcoming comes first"
