"""The docs are findable and the README stays an entrance.

- every page under docs/ has a row in the index, docs/README.md, and every row names a
  page that exists;
- README.md is at most 250 lines and links the index and the master's contract
  (docs/cosim.md), and keeps the two commands `.ci/run` and a new user run.
"""

from __future__ import annotations

import re
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
DOCS = REPO / "docs"
README_MAX_LINES = 250


def _index_rows() -> list[str]:
    """The pages linked from the first column of docs/README.md's table."""
    text = (DOCS / "README.md").read_text(encoding="utf-8")
    return re.findall(r"^\| \[[^\]]+\]\(([\w-]+\.md)\) \|", text, re.M)


def test_every_docs_page_is_indexed_and_every_row_is_a_page():
    pages = {p.name for p in DOCS.glob("*.md")} - {"README.md"}
    rows = _index_rows()
    assert len(rows) == len(set(rows)), f"a page indexed twice: {sorted(rows)}"
    missing = sorted(pages - set(rows))
    assert not missing, f"docs/README.md does not index: {', '.join(missing)}"
    stale = sorted(set(rows) - pages)
    assert not stale, f"docs/README.md indexes pages that do not exist: {', '.join(stale)}"


def test_the_readme_is_an_entrance():
    text = (REPO / "README.md").read_text(encoding="utf-8")
    n = len(text.splitlines())
    assert n <= README_MAX_LINES, f"README.md has {n} lines; at most {README_MAX_LINES}"
    assert "](docs/README.md)" in text, "README.md does not link the docs index"
    assert "](docs/cosim.md)" in text, "README.md does not link the master's contract"


def test_the_readme_keeps_the_commands_ci_and_users_run():
    text = (REPO / "README.md").read_text(encoding="utf-8")
    ci = (REPO / ".ci" / "run").read_text(encoding="utf-8").strip().splitlines()[-1]
    assert ci in text, f"README.md does not hold .ci/run's command {ci!r}"
    for command in ("python -m pip install . && quadfmu reproduce --out results/reproduce",
                    "quadfmu simulate --out results/paper"):
        assert command in text, f"README.md lost the command {command!r}"
