"""Every relative link in the README and docs/ points at a file of this repository."""

import re

import pytest

from tests.conftest import REPO

PAGES = [REPO / "README.md", REPO / "TESTING.md", REPO / "BENCHMARKS.md", *sorted((REPO / "docs").glob("*.md")),
         *sorted((REPO / "docs" / "experiments").glob("*.md"))]


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.name)
def test_relative_links_resolve(page):
    text = re.sub(r"```.*?```", "", page.read_text(), flags=re.S)  # (code blocks hold commands, not links)
    broken = [url for url in re.findall(r"\]\(([^)\s]+)\)", text)
              if not re.match(r"^(https?:|#|mailto:)", url) and not (page.parent / url.split("#")[0]).exists()]
    assert not broken, f"{page.name}: {broken}"


def test_the_readme_stays_a_newcomers_page():
    lines = (REPO / "README.md").read_text().splitlines()
    assert len(lines) <= 200
    assert "make train" in "\n".join(lines[:40]) and "make test" in "\n".join(lines[:40])
