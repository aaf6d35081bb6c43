"""Every local link and image in README.md and docs/ resolves to a tracked file (a fresh clone).

In a git checkout "tracked" means `git ls-files` (an ignored or uncommitted file is missing from a
clone, so it counts as missing here); outside one (an sdist, a copied tree) the filesystem stands
in. A link to a heading of a Markdown file must name a heading that exists (GitHub's anchors).
The figures are small and each is made by docs/figures/make_figures.py.
"""

from __future__ import annotations

import re
import shutil
import subprocess
from functools import cache
from pathlib import Path
from urllib.parse import unquote

import pytest

ROOT = Path(__file__).resolve().parents[1]
FIGURES = ROOT / "docs" / "figures"
MAX_FIGURE_BYTES = 150_000

# [text](target) and ![alt](target); the target ends at whitespace or the closing parenthesis.
_LINK = re.compile(
    r"!?\[(?:[^\]\[]|\[[^\]]*\])*\]\(\s*<?([^)\s>]+)>?(?:\s+(?:\"[^\"]*\"|'[^']*'))?\s*\)"
)
_HTML_SRC = re.compile(r"<(?:img|a)\b[^>]*?\b(?:src|href)=\"([^\"]+)\"", re.IGNORECASE)
_FENCE = re.compile(r"^(```|~~~)")


@cache
def tracked_files() -> frozenset[str] | None:
    """Repository-relative paths git tracks, or None outside a git checkout."""
    if shutil.which("git") is None:
        return None
    top = subprocess.run(
        ["git", "-C", str(ROOT), "rev-parse", "--show-toplevel"], capture_output=True, check=False
    )
    # Only this repository's own checkout: a copy inside some other repository (a colcon
    # workspace under version control, say) is judged by its files.
    if top.returncode != 0 or Path(top.stdout.decode().strip()).resolve() != ROOT:
        return None
    result = subprocess.run(
        ["git", "-C", str(ROOT), "ls-files", "-z"], capture_output=True, check=False
    )
    if result.returncode != 0:
        return None
    tracked = frozenset(p for p in result.stdout.decode("utf-8").split("\0") if p)
    return tracked or None  # a repository with nothing committed yet: judge the files


def exists(relative: str) -> bool:
    tracked = tracked_files()
    if tracked is None:
        return (ROOT / relative).exists()
    # a folder counts when git tracks a file inside it
    return relative in tracked or any(p.startswith(relative.rstrip("/") + "/") for p in tracked)


def documents() -> list[Path]:
    docs = [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]
    return [d for d in docs if exists(d.relative_to(ROOT).as_posix())]


def links(text: str) -> list[tuple[int, str]]:
    """(line number, target) of every Markdown or HTML link and image outside code."""
    found: list[tuple[int, str]] = []
    in_code = False
    for number, line in enumerate(text.splitlines(), start=1):
        if _FENCE.match(line.lstrip()):
            in_code = not in_code
            continue
        if in_code:
            continue
        bare = re.sub(r"`[^`]*`", "", line)  # inline code is not a link
        found += [(number, m.group(1)) for m in _LINK.finditer(bare)]
        found += [(number, m.group(1)) for m in _HTML_SRC.finditer(bare)]
    return found


def anchors(text: str) -> set[str]:
    """GitHub's heading anchors: lower case, no punctuation, spaces to hyphens, -1 for repeats."""
    seen: dict[str, int] = {}
    out: set[str] = set()
    in_code = False
    for line in text.splitlines():
        if _FENCE.match(line.lstrip()):
            in_code = not in_code
            continue
        match = re.match(r"^#{1,6}\s+(.*?)\s*#*\s*$", line)
        if in_code or not match:
            continue
        slug = re.sub(r"[^\w\- ]", "", match.group(1).strip().lower()).replace(" ", "-")
        count = seen.get(slug, 0)
        seen[slug] = count + 1
        out.add(slug if count == 0 else f"{slug}-{count}")
    return out


def broken_links(document: Path, text: str | None = None) -> list[str]:
    """What is wrong with the links of ``document`` (its own text, or ``text`` placed there)."""
    text = document.read_text(encoding="utf-8") if text is None else text
    problems = []
    for number, target in links(text):
        if re.match(r"^[a-z][a-z0-9+.-]*:", target, re.IGNORECASE):  # http:, https:, mailto:
            continue
        path_part, _, fragment = target.partition("#")
        where = f"{document.relative_to(ROOT)}:{number}: {target}"
        if path_part:
            resolved = (document.parent / unquote(path_part)).resolve()
            try:
                relative = resolved.relative_to(ROOT).as_posix()
            except ValueError:
                problems.append(f"{where} (outside the repository)")
                continue
            if not exists(relative):
                problems.append(f"{where} (not a tracked file)")
                continue
        else:
            resolved = document
        if not fragment or resolved.suffix != ".md":
            continue
        known = anchors(text if resolved == document else resolved.read_text(encoding="utf-8"))
        if unquote(fragment) not in known:
            problems.append(f"{where} (no such heading)")
    return problems


def test_the_checker_sees_links_images_and_anchors() -> None:
    text = (
        "# A title, with (punctuation)\n## Twice\n## Twice\n"
        "See [a](docs/x.md#a-title-with-punctuation) and ![b](fig.png 'x').\n"
        '```\n[not](a-link.md)\n```\n`[nor](this.md)` <img src="pic.svg">\n'
    )
    assert links(text) == [
        (4, "docs/x.md#a-title-with-punctuation"),
        (4, "fig.png"),
        (8, "pic.svg"),
    ]
    assert anchors(text) == {"a-title-with-punctuation", "twice", "twice-1"}


def test_the_checker_reports_a_missing_file_and_heading() -> None:
    text = (
        "[ok](ros.md#parameters) [gone](figures/no-such-figure.png) [bad](ros.md#no-such)\n"
        "[up](../README.md) [web](https://example.invalid/x.png) [out](../../elsewhere.md)\n"
    )
    problems = broken_links(ROOT / "docs" / "probe.md", text)
    assert [p.split(": ", 1)[1] for p in problems] == [
        "figures/no-such-figure.png (not a tracked file)",
        "ros.md#no-such (no such heading)",
        "../../elsewhere.md (outside the repository)",
    ]


@pytest.mark.parametrize("document", documents(), ids=lambda d: d.relative_to(ROOT).as_posix())
def test_every_local_link_and_image_resolves(document: Path) -> None:
    problems = broken_links(document)
    assert not problems, "\n".join(problems)


def test_the_readme_shows_a_figure_and_the_guides_exist() -> None:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    images = [t for _, t in links(text) if re.search(r"\.(png|svg)$", t)]
    assert images, "the README shows no picture"
    for guide in ("simulation", "ros", "hardware", "calibration-and-tuning", "dynamics"):
        assert f"(docs/{guide}.md)" in text, guide


def test_the_readme_is_a_landing_page() -> None:
    lines = (ROOT / "README.md").read_text(encoding="utf-8").splitlines()
    assert len(lines) <= 250, len(lines)


def test_figures_are_small_and_each_has_its_command() -> None:
    import importlib.util

    spec = importlib.util.spec_from_file_location("make_figures", FIGURES / "make_figures.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    figures = sorted(p.name for p in FIGURES.iterdir() if p.suffix in (".png", ".svg"))
    assert figures == sorted(module.FIGURES), (
        "each figure under docs/figures has its command in FIGURES of make_figures.py"
    )
    for name, command in module.FIGURES.items():
        assert command[0] == module.CLI or (ROOT / command[0]).is_file(), (name, command)
    for name in figures:
        size = (FIGURES / name).stat().st_size
        assert size < MAX_FIGURE_BYTES, f"{name}: {size} bytes"
        assert exists(f"docs/figures/{name}"), f"{name} is not tracked (.gitignore?)"
