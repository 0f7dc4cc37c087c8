"""Every citation of the docs resolves inside the repository, and nothing cites the fixing
document that lives outside it.

- ``docs/PAGE.md`` named anywhere (code, tests, README, docs) exists;
- ``docs/PAGE.md#anchor`` and Markdown links ``[..](PAGE.md#anchor)`` land on a heading
  of that page (GitHub's anchors: lower case, spaces to hyphens, punctuation dropped);
- ``docs/PAGE.md, Heading`` (the form code comments use) names a heading of that page
  (its first words, since a comment may wrap the heading onto the next line);
- no tracked text file cites "SPEC" (the repository must stand on its own).
"""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
DOCS = REPO / "docs"
TEXT = (".py", ".md", ".toml", ".json", ".cfg", ".txt", ".cff")


def _tracked() -> list[Path]:
    out = subprocess.run(["git", "ls-files"], cwd=REPO, capture_output=True, text=True,
                         check=True).stdout.split()
    return [REPO / p for p in out if p.endswith(TEXT) and not p.startswith("fmus/")
            and (REPO / p).is_file()]


FILES = _tracked()


def slug(heading: str) -> str:
    """GitHub's anchor of a Markdown heading."""
    s = re.sub(r"[`*_]", "", heading.strip().lower())
    s = re.sub(r"[^\w\- ]", "", s)
    return s.replace(" ", "-")


def _headings(page: Path) -> list[str]:
    return [m.group(1).strip() for m in re.finditer(r"^#{1,6} (.+)$", page.read_text(),
                                                     re.M)]


HEADINGS = {p.name: _headings(p) for p in DOCS.glob("*.md")}


def _words(text: str) -> list[str]:
    return re.findall(r"[a-z0-9]+", text.lower())


def test_the_checks_see_citations():
    assert len(FILES) > 100 and "timing.md" in HEADINGS
    assert slug("Interval and instant outputs") == "interval-and-instant-outputs"
    assert slug("libcosimpy 0.0.6") == "libcosimpy-006"


def _citations():
    page_ref = re.compile(r"docs/([\w-]+\.md)(#[\w-]+)?")
    link = re.compile(r"\]\(((?:\.\./|docs/)?[\w-]+\.md)(#[\w-]+)?\)")
    named = re.compile(r"docs/([\w-]+\.md), ([A-Z][\w ./-]*[\w])")
    for f in FILES:
        if f.name == Path(__file__).name:  # this file's docstring shows the forms
            continue
        text = f.read_text(encoding="utf-8", errors="replace")
        rel = f.relative_to(REPO)
        for m in page_ref.finditer(text):
            yield rel, m.group(1), m.group(2), None
        if f.suffix == ".md":
            for m in link.finditer(text):
                page = m.group(1).split("/")[-1]
                base = f.parent if not m.group(1).startswith("docs/") else REPO / "docs"
                if (base / page).parent.resolve() == DOCS.resolve():
                    yield rel, page, m.group(2), None
        for m in named.finditer(text):
            yield rel, m.group(1), None, m.group(2)


CITATIONS = sorted(set(_citations()), key=str)


def test_every_cited_page_exists_and_every_anchor_and_heading_resolves():
    bad = []
    for where, page, anchor, heading in CITATIONS:
        if page not in HEADINGS:
            bad.append(f"{where}: docs/{page} does not exist")
            continue
        if anchor and anchor[1:] not in {slug(h) for h in HEADINGS[page]}:
            bad.append(f"{where}: docs/{page}{anchor}: no such heading")
        if heading:
            words = _words(heading)[:3]
            if not any(_words(h)[:len(words)] == words for h in HEADINGS[page]):
                bad.append(f"{where}: docs/{page}, {heading!r}: no heading starts so")
    assert len(CITATIONS) > 50
    assert not bad, "\n".join(bad)


def test_nothing_cites_the_document_outside_the_repository():
    spec = re.compile(r"\bSPEC\b")  # the fixing document; SPECS (a name) is fine
    hits = [f"{f.relative_to(REPO)}:{i}: {line.strip()}" for f in FILES
            for i, line in enumerate(f.read_text(errors="replace").splitlines(), 1)
            if spec.search(line) and f.name != Path(__file__).name]
    assert not hits, "cited in:\n" + "\n".join(hits)
