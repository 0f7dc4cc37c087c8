"""The system room's one error, and the closest-name suggestion its messages end with."""

from __future__ import annotations

import difflib
from collections.abc import Iterable, Mapping, Sequence

__all__ = ["AssemblyError", "check_keys", "suggest"]


class AssemblyError(ValueError):
    """An assembly that cannot run: misspelt names, wrong connections, bad timing."""


def suggest(name: str, candidates: Iterable[str]) -> str:
    """``"; did you mean 'x'?"`` for the closest of ``candidates``, else ``""``."""
    matches = difflib.get_close_matches(name, list(candidates), n=1, cutoff=0.6)
    return f"; did you mean {matches[0]!r}?" if matches else ""


def check_keys(table: Mapping, allowed: Sequence[str], where: str) -> None:
    """Refuse a key of ``table`` not in ``allowed`` (a misspelt key would be ignored)."""
    for key in table:
        if key not in allowed:
            raise AssemblyError(f"{where}: unknown key {key!r}{suggest(key, allowed)}")

