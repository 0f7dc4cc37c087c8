"""The paper's closed loops, identification and SARSA, flown through the master: every
test here flies seconds of closed loop or more, so all of them carry the ``slow`` mark
(``pytest -m "not slow"`` is the fast inner loop)."""

from __future__ import annotations

from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent


def pytest_collection_modifyitems(config, items):
    for item in items:
        if HERE in Path(str(item.fspath)).resolve().parents:
            item.add_marker(pytest.mark.slow)
