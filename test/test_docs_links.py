"""Every relative link in README.md and docs/*.md leads to a file of the repository (and, with a
``#fragment``, to a heading of that page), so moving a page or renaming a heading cannot strand a reader."""

import pathlib
import re

import pytest

REPO = pathlib.Path(__file__).resolve().parents[1]
PAGES = [REPO / "README.md", *sorted((REPO / "docs").glob("*.md"))]
# [text](target) and ![alt](target): the target up to a space (a title may follow) or the parenthesis.
LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)[^)]*\)")
FENCE = re.compile(r"^```.*?^```", re.DOTALL | re.MULTILINE)
CODE_SPAN = re.compile(r"`[^`\n]*`")


def links(page: pathlib.Path) -> list[str]:
    """The link targets of a page, except those shown as code."""
    return LINK.findall(CODE_SPAN.sub("", FENCE.sub("", page.read_text())))


def anchors(page: pathlib.Path) -> set[str]:
    """GitHub's heading anchors: lower case, punctuation but hyphens dropped, spaces to hyphens."""
    found = set()
    for line in FENCE.sub("", page.read_text()).splitlines():
        if line.startswith("#"):
            title = line.lstrip("#").strip().lower()
            found.add(re.sub(r"[^\w\- ]", "", title).replace(" ", "-"))
    return found


def broken_links(page: pathlib.Path) -> list[str]:
    broken = []
    for target in links(page):
        if re.match(r"[a-z][a-z0-9+.-]*:", target):  # http:, https:, mailto:
            continue
        path, _, fragment = target.partition("#")
        resolved = (page.parent / path).resolve() if path else page
        if not resolved.exists():
            broken.append(f"{target}: no such file")
        elif fragment and resolved.suffix == ".md" and fragment not in anchors(resolved):
            broken.append(f"{target}: no heading #{fragment} in {resolved.name}")
    return broken


@pytest.mark.parametrize("page", PAGES, ids=lambda page: str(page.relative_to(REPO)))
def test_relative_links_resolve(page):
    broken = broken_links(page)
    assert not broken, f"{page.relative_to(REPO)}: " + "; ".join(broken)


def test_the_check_finds_each_kind_of_broken_link(tmp_path):
    (tmp_path / "there.md").write_text("# The `ff` command, here\n\n```\n# not a heading\n```\n")
    page = tmp_path / "page.md"
    page.write_text(
        "[a](there.md) ![b](there.md#the-ff-command-here) [c](missing.md) [d](there.md#not-a-heading)\n"
        "`[e](in-a-code-span.md)` [f](https://example.org/x.md) [g](#nowhere)\n"
    )
    assert links(page) == [
        "there.md",
        "there.md#the-ff-command-here",
        "missing.md",
        "there.md#not-a-heading",
        "https://example.org/x.md",
        "#nowhere",
    ]
    assert broken_links(page) == [
        "missing.md: no such file",
        "there.md#not-a-heading: no heading #not-a-heading in there.md",
        "#nowhere: no heading #nowhere in page.md",
    ]
