"""Shared helpers of the claims suite (``pytest -m claims``).

The claims suite runs what the README and the docs say, as a user would (the
``quadfmu`` commands through a real subprocess, on a fresh build of the FMUs), and
asserts every figure they state *to the digits they state it*: a stated value of
0.00539 holds when the measured value rounds to 0.00539. Each figure is held where it
is written: the README's simulate run in README.md, the experiments' figures in
docs/experiments.md (``held_in(page)`` gives the assertion for one page).

Every test module here marks itself ``pytestmark = [pytest.mark.claims,
pytest.mark.slow]`` (the claims fly the README's real scenarios).
"""

from __future__ import annotations

import re
import subprocess
import sys
from decimal import ROUND_HALF_EVEN, ROUND_HALF_UP, Decimal
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]


def rounds_to(measured: float, stated: str) -> bool:
    """True when ``measured`` rounds to the README's ``stated`` figure at its own digits.

    ``stated`` is the figure exactly as the README prints it ("0.00539", "2.80e-3",
    "57.325", "-3.5"). Its last printed digit sets the quantum; either rounding
    convention (half-up or half-even) is accepted at a tie.
    """
    d = Decimal(stated)
    quantum = Decimal(1).scaleb(d.as_tuple().exponent)
    m = Decimal(repr(float(measured)))
    return any(m.quantize(quantum, rounding=r) == d for r in (ROUND_HALF_UP, ROUND_HALF_EVEN))


def in_doc(page: str, stated: str) -> bool:
    """True when the figure appears in ``page`` (a path from the repository's top,
    "README.md" or "docs/experiments.md") as a number of its own (a leading minus may be
    written as U+2212)."""
    text = (REPO / page).read_text(encoding="utf-8")
    forms = {stated, stated.replace("-", "\u2212", 1) if stated.startswith("-") else stated}
    return any(re.search(rf"(?<![\d.]){re.escape(f)}(?![\d])", text) for f in forms)


def in_readme(stated: str) -> bool:
    """:func:`in_doc` for README.md."""
    return in_doc("README.md", stated)


def held_in(page: str):
    """The assertion of :func:`rounds_to` for the figures that ``page`` states.

    The stated figure must also be in that page: a claim test holds what the page says,
    so editing a figure there without its test (or the reverse), or moving it to another
    page without its test, fails here."""

    def assert_rounds_to(measured: float, stated: str, what: str) -> None:
        assert in_doc(page, stated), f"{what} = {stated} is held here but {page} does not state it"
        assert rounds_to(measured, stated), (
            f"{page} states {what} = {stated}; measured {measured!r}")

    return assert_rounds_to


#: The assertion for the figures of README.md (the simulate run it shows).
assert_rounds_to = held_in("README.md")


def quadfmu(*args, cwd: Path = REPO, timeout: float = 900) -> subprocess.CompletedProcess:
    """Run ``quadfmu ARGS`` as a user would, in a real subprocess."""
    return subprocess.run([sys.executable, "-m", "orchestrator.cli", *map(str, args)],
                          capture_output=True, text=True, timeout=timeout, cwd=cwd)


@pytest.fixture(scope="session")
def claims_fmus(quadfmu_build) -> Path:
    """The FMUs built from the working tree by ``quadfmu build`` (once per session, shared
    by every test process: tests/conftest.py)."""
    return quadfmu_build.folder

