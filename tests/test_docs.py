"""The docs as a reference: links resolve, generated result files say what made them,
and the tables a page repeats from a generated file are that file's."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from tests.conftest import REPO_ROOT

DOCS = REPO_ROOT / "docs"
PAGES = [REPO_ROOT / "README.md", *sorted(DOCS.glob("*.md"))]
RESULTS = sorted((DOCS / "results").glob("*.md"))
PROTOCOL_REPORT = DOCS / "results" / "generalize.md"
LINK = re.compile(r"\[[^\]]*\]\(([^)\s]+)\)")


def slug(heading: str) -> str:
    """GitHub's anchor for a heading: lower case, punctuation dropped, spaces to '-'."""
    return re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")


def anchors(page: Path) -> set[str]:
    text = re.sub(r"```.*?```", "", page.read_text(encoding="utf-8"), flags=re.S)
    return {slug(line.lstrip("#")) for line in text.splitlines() if line.startswith("#")}


@pytest.mark.parametrize("page", PAGES + RESULTS, ids=lambda p: p.name)
def test_every_relative_link_reaches_a_file_and_its_heading(page: Path) -> None:
    broken = []
    for target in LINK.findall(page.read_text(encoding="utf-8")):
        if "://" in target or target.startswith("mailto:"):
            continue
        path, _, anchor = target.partition("#")
        file = (page.parent / path).resolve() if path else page
        if not file.exists():
            broken.append(f"{target}: no such file")
        elif anchor and file.suffix == ".md" and anchor not in anchors(file):
            broken.append(f"{target}: no such heading")
    assert not broken, f"{page.name}: " + "; ".join(broken)


@pytest.mark.parametrize("result", RESULTS, ids=lambda p: p.name)
def test_a_generated_result_file_names_its_command_and_date(result: Path) -> None:
    title, blank, stamp = result.read_text(encoding="utf-8").splitlines()[:3]
    assert title.startswith("# ") and blank == ""
    assert re.fullmatch(r"`python -m [\w.]+[^`]*`, \d{4}-\d{2}-\d{2}", stamp), stamp


def table_rows(text: str) -> list[str]:
    return [line for line in text.splitlines() if line.startswith("|")]


def test_the_protocol_tables_in_accuracy_md_are_the_generated_report_s() -> None:
    """accuracy.md repeats bench.generalize's tables (the issue asks for them there);
    they must be the report's rows, not a retyped or older copy."""
    report = table_rows(PROTOCOL_REPORT.read_text(encoding="utf-8"))
    page = table_rows((DOCS / "accuracy.md").read_text(encoding="utf-8"))
    start = page.index(report[0])
    assert page[start:start + len(report)] == report


#: The reference pages (README and docs/*.md) are read whole by a new user: a budget
#: keeps them a reference rather than a logbook.  Generated figures are outside it,
#: in the result files and where accuracy.md copies the protocol report's tables (a
#: copy the test above checks), so a benchmark that reports more does not cost prose.
PAGES_BUDGET_BYTES = 76_400


def prose_bytes(page: Path) -> int:
    """A page's bytes, less the rows it copies from the protocol report."""
    size = len(page.read_bytes())
    if page.name == "accuracy.md":
        size -= sum(len(row.encode("utf-8")) + 1
                    for row in table_rows(PROTOCOL_REPORT.read_text(encoding="utf-8")))
    return size


def test_the_reference_pages_fit_their_budget() -> None:
    sizes = {page.name: prose_bytes(page) for page in PAGES}
    assert sum(sizes.values()) <= PAGES_BUDGET_BYTES, sorted(sizes.items(), key=lambda i: -i[1])
