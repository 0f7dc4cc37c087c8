"""What the example scripts share: their two options and where they write.

Every script takes ``--out DIR`` (default ``examples_out/<script>`` under the current
folder) and ``--t-end S`` (a shorter flight than the script's default, as the test suite
flies them: tests/test_examples.py).
"""

from __future__ import annotations

import argparse
from pathlib import Path


def options(name: str, t_end: float, doc: str, extra=None) -> argparse.Namespace:
    """Parse ``--out`` and ``--t-end`` (and what ``extra(parser)`` adds); make ``--out``."""
    p = argparse.ArgumentParser(prog=name, description=doc)
    p.add_argument("--out", type=Path, default=Path("examples_out") / name,
                   help="output folder (default: examples_out/%(prog)s)")
    p.add_argument("--t-end", type=float, default=t_end,
                   help="flight length, s (default: %(default)g)")
    if extra is not None:
        extra(p)
    args = p.parse_args()
    if not args.t_end > 0:
        p.error(f"--t-end {args.t_end:g}: it must be > 0 s")
    args.out.mkdir(parents=True, exist_ok=True)
    return args


def pyplot():
    """matplotlib on its file-only backend (the scripts write PNG files)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt
