"""Every relative link of ``README.md`` and of the pages of ``docs/`` points to a file that exists.

A link is a Markdown inline link ``[text](target)``; web addresses (``http:``, ``https:``,
``mailto:``) and links within the page (``#anchor``) are not files, and a target's own
``#anchor`` is not checked, only its file. Targets resolve from the linking page's folder,
as on GitHub.
"""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
LINK = re.compile(r"\[[^\]]*\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)")
CODE_BLOCK = re.compile(r"^```.*?^```", flags=re.S | re.M)


def relative_links(text: str) -> list[str]:
    """The targets of the page's relative links (code blocks aside), anchors removed."""
    targets = []
    for target in LINK.findall(CODE_BLOCK.sub("", text)):
        if re.match(r"^[a-z][a-z0-9+.-]*:", target) or target.startswith("#"):
            continue
        targets.append(target.split("#", 1)[0])
    return targets


def broken_links(page: Path) -> list[str]:
    return [target for target in relative_links(page.read_text())
            if not (page.parent / target).exists()]


def test_every_relative_link_points_to_an_existing_file():
    broken = {page.relative_to(ROOT).as_posix(): broken_links(page) for page in PAGES}
    broken = {page: targets for page, targets in broken.items() if targets}
    assert not broken, "links to files that do not exist: " + "; ".join(
        f"{page} -> {', '.join(targets)}" for page, targets in broken.items())


def test_the_pages_link_to_one_another():
    """Every page of ``docs/`` is reachable from the README, directly or through a page."""
    reached, todo = set(), [ROOT / "README.md"]
    while todo:
        page = todo.pop()
        for target in relative_links(page.read_text()):
            path = (page.parent / target).resolve()
            if path.suffix == ".md" and path.exists() and path not in reached:
                reached.add(path)
                todo.append(path)
    unreached = [p.relative_to(ROOT).as_posix() for p in PAGES[1:] if p.resolve() not in reached]
    assert not unreached, f"pages no link from the README reaches: {unreached}"


def test_the_rules_catch_what_they_should():
    text = ("[a](docs/cli.md) [b](https://example.org) [c](#here) [d](missing.md#x) "
            "[e](docs/equations.md#5)\n```\n[f](not_a_link.md)\n```\n")
    assert relative_links(text) == ["docs/cli.md", "missing.md", "docs/equations.md"]
    page = ROOT / "README.md"
    assert [t for t in relative_links(text) if not (page.parent / t).exists()] == ["missing.md"]
