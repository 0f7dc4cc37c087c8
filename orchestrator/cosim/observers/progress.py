"""A progress bar on stderr that observes the blocks of steps of a run."""

from __future__ import annotations

import sys

__all__ = ["Progress"]


class Progress:
    """A tqdm bar of ``total`` steps when ``enabled`` (updated once per block of
    :data:`~orchestrator.cosim.observers.record_buffer.CHUNK_ROWS` steps); a no-op
    otherwise. Use as a context manager: the bar is closed on every path."""

    __slots__ = ("_bar",)

    def __init__(self, total: int, enabled: bool):
        self._bar = None
        if enabled:
            from tqdm import tqdm

            self._bar = tqdm(total=total, file=sys.stderr, unit="step", mininterval=0.5)

    def steps_done(self, n: int) -> None:
        """``n`` more steps are done."""
        if self._bar is not None:
            self._bar.update(n)

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, *exc_info) -> None:
        if self._bar is not None:
            self._bar.close()
