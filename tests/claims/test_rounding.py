"""The claims suite's own rounding rule (no flight: not marked slow)."""

from __future__ import annotations

import pytest

from .conftest import rounds_to

pytestmark = pytest.mark.claims


def test_rounds_to_reads_the_stated_digits():
    assert rounds_to(0.005389, "0.00539") and rounds_to(0.0053949, "0.00539")
    assert not rounds_to(0.005396, "0.00539") and not rounds_to(0.00538, "0.00539")
    assert rounds_to(2.8049e-3, "2.80e-3") and not rounds_to(2.81e-3, "2.80e-3")
    assert rounds_to(-3.46, "-3.5") and rounds_to(54, "54") and not rounds_to(55, "54")
