"""References to the docs stay valid: by section name, never by number (a number breaks when a section is added),
each name one that its doc has, and every relative link of the docs a file that exists.

To enable: run `python /work/notes/section_refs.py` from the repository root, then copy this file to
tests/test_docs_refs.py."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
SECTION = "\u00a7"   # spelled out, so that this file is not a hit of its own search
SOURCES = ["w2l_mission", "tests", "benchmarks", "docs", "maps", "missions"]
SUFFIXES = {".py", ".md", ".toml", ".txt"}
# docs/DESIGN.md, "The planners"   docs/DESIGN.md, "A" and "B"   docs/DESIGN.md,\n    # "Name"   \"Name\" in a literal
REFERENCE = re.compile(r'docs/(?P<doc>[A-Z]+)\.md,\s*(?:#\s*)?(?P<names>\\?"[^"\n\\]+\\?"(?:(?:,\s*|\s+and\s+)\\?"[^"\n\\]+\\?")*)')
NAME = re.compile(r'\\?"([^"\n\\]+)\\?"')
LINK = re.compile(r"\]\((?P<target>[^)#\s]+)(?:#[^)]*)?\)")


def text_files():
    yield ROOT / "README.md"
    for folder in SOURCES:
        for path in sorted((ROOT / folder).rglob("*")):
            if path.is_file() and path.suffix in SUFFIXES and "__pycache__" not in path.parts:
                yield path


def titles(doc: Path) -> list[str]:
    """A doc's headings without their numbers, and its bold paragraph titles."""
    text = doc.read_text(encoding="utf-8")
    headings = re.findall(r"^#{1,6}\s+(?:\d+(?:\.\d+)*\.?\s+)?(.+?)\s*$", text, re.M)
    bold = re.findall(r"^\*\*([^*]+?)\.?\*\*", text, re.M)
    return headings + bold


def test_no_reference_to_a_doc_by_section_number():
    numbered = re.compile(SECTION + r"\s?\d")
    hits = [f"{path.relative_to(ROOT)}:{number}: {line.strip()}"
            for path in text_files() if path.name != Path(__file__).name
            for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1) if numbered.search(line)]
    assert not hits, "refer to a section by its name, e.g. docs/DESIGN.md, \"The planners\":\n" + "\n".join(hits)


def test_every_section_named_is_one_its_doc_has():
    """A name is a heading's words from its start (a heading may go on after a colon or a parenthesis) or a bold
    paragraph title; renaming a heading without its references fails here."""
    unknown = []
    for path in text_files():
        for match in REFERENCE.finditer(path.read_text(encoding="utf-8")):
            doc = ROOT / "docs" / f"{match['doc']}.md"
            if not doc.exists():
                unknown.append(f"{path.relative_to(ROOT)}: {match[0]!r}: no {doc.relative_to(ROOT)}")
                continue
            known = titles(doc)
            for name in NAME.findall(match["names"]):
                if not any(title == name or title.startswith(name) for title in known):
                    unknown.append(f"{path.relative_to(ROOT)}: {name!r} is no section of {doc.relative_to(ROOT)}")
    assert not unknown, "\n".join(unknown)


@pytest.mark.parametrize("page", ["README.md", *sorted(p.relative_to(ROOT).as_posix()
                                                         for p in (ROOT / "docs").glob("*.md"))])
def test_the_docs_relative_links_lead_to_files(page):
    path = ROOT / page
    missing = [target for target in LINK.findall(path.read_text(encoding="utf-8"))
               if "://" not in target and not target.startswith("mailto:")
               and not (path.parent / target).exists()]
    assert not missing, f"{page} links to files that do not exist: {missing}"
