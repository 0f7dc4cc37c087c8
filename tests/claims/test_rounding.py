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


def test_a_held_figure_must_be_in_the_readme():
    from .conftest import assert_rounds_to, in_readme

    assert in_readme("0.00539") and in_readme("2.80e-3")
    assert not in_readme("0.00538") and not in_readme("0.0053")  # no figure of its own
    with pytest.raises(AssertionError, match="README.md does not state it"):
        assert_rounds_to(0.00538, "0.00538", "a figure nobody wrote")


def test_a_figure_held_in_a_docs_page_must_be_in_that_page():
    from .conftest import held_in, in_doc

    # Table 2's ASMC e_x lives in docs/experiments.md, not in the README
    assert in_doc("docs/experiments.md", "0.00528") and not in_doc("README.md", "0.00528")
    held_in("docs/experiments.md")(0.005281, "0.00528", "ASMC paper preset e_x")
    with pytest.raises(AssertionError, match="README.md does not state it"):
        held_in("README.md")(0.005281, "0.00528", "a figure held in the wrong page")
    with pytest.raises(AssertionError, match="docs/experiments.md states"):
        held_in("docs/experiments.md")(0.00531, "0.00528", "a figure that moved")
