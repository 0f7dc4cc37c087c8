"""Shared helpers of the claims suite (``pytest -m claims``).

The claims suite runs what the README says, as a user would (the ``quadfmu``
commands through a real subprocess, on a fresh build of the FMUs), and asserts
every figure the README states *to the digits it states them*: a README value of
0.00539 holds when the measured value rounds to 0.00539.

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


def in_readme(stated: str) -> bool:
    """True when the figure appears in README.md as a number of its own (a leading minus
    may be written as U+2212)."""
    text = (REPO / "README.md").read_text(encoding="utf-8")
    forms = {stated, stated.replace("-", "\u2212", 1) if stated.startswith("-") else stated}
    return any(re.search(rf"(?<![\d.]){re.escape(f)}(?![\d])", text) for f in forms)


def assert_rounds_to(measured: float, stated: str, what: str) -> None:
    """Assert :func:`rounds_to`, naming the README figure in the message.

    The stated figure must also be in README.md: a claim test holds what the README says,
    so editing a figure there without its test (or the reverse) fails here."""
    assert in_readme(stated), f"{what} = {stated} is held here but README.md does not state it"
    assert rounds_to(measured, stated), (
        f"README states {what} = {stated}; measured {measured!r}"
    )


def quadfmu(*args, cwd: Path = REPO, timeout: float = 900) -> subprocess.CompletedProcess:
    """Run ``quadfmu ARGS`` as a user would, in a real subprocess."""
    return subprocess.run([sys.executable, "-m", "orchestrator.cli", *map(str, args)],
                          capture_output=True, text=True, timeout=timeout, cwd=cwd)


@pytest.fixture(scope="session")
def claims_fmus(tmp_path_factory) -> Path:
    """The FMUs built from the working tree by ``quadfmu build`` (once per session)."""
    out = tmp_path_factory.mktemp("claims_fmus")
    proc = quadfmu("build", "--out", out)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return out

