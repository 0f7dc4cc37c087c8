"""What the CLI and the verbs of the studies share: output folders, usage errors, the
options of a run (``--t-end``, ``--set``, role swaps, ...).

The CLI (:mod:`orchestrator.cli`) and every verb import this module; it imports
neither of them, so the arrows point one way (cli -> study).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

from orchestrator.study.common import ATTITUDE_FMUS, POSITION_FMUS, REPO

#: where a verb writes when ``--out`` is not given
RESULTS = REPO / "results"


def new_out_dir(base: Path, stem: str) -> Path:
    """A fresh folder ``base/stem-YYYYmmdd-HHMMSS[-n]``."""
    stamp = time.strftime("%Y%m%d-%H%M%S")
    d = base / f"{stem}-{stamp}"
    n = 1
    while d.exists():
        n += 1
        d = base / f"{stem}-{stamp}-{n}"
    return d


def usage_error(msg: str) -> int:
    """Print ``quadfmu: error: MSG`` on stderr; returns the exit code of a usage error (2)."""
    print(f"quadfmu: error: {msg}", file=sys.stderr)
    return 2


def apply_swaps(assembly, position=None, attitude=None):
    """Swap the FMU of the ``position``/``attitude`` role (a flag overrides the file)."""
    from orchestrator.study.common import swap_roles

    return swap_roles(assembly, position, attitude, warn=lambda m: print(m, file=sys.stderr))


def parse_sets(items) -> dict:
    """``comp.var=value`` pairs into a dict (numbers parsed)."""
    out = {}
    for it in items or ():
        if "=" not in it:
            raise ValueError(f"--set {it!r}: expected component.variable=value")
        k, v = it.split("=", 1)
        try:
            val = int(v)
        except ValueError:
            val = float(v)
        out[k.strip()] = val
    return out


def add_run_arguments(p, set_help: str) -> None:
    """The options every verb that runs or writes an assembly shares."""
    p.add_argument("--t-end", type=float, default=None, help="end time, s (default: assembly)")
    p.add_argument("--dt", type=float, default=None, help="communication step, s")
    p.add_argument("--ordering", choices=["gauss-seidel", "jacobi"], default=None)
    p.add_argument("--position", choices=sorted(POSITION_FMUS), default=None,
                   help="swap the position controller")
    p.add_argument("--attitude", choices=sorted(ATTITUDE_FMUS), default=None,
                   help="swap the attitude controller")
    p.add_argument("--set", action="append", metavar="COMP.VAR=VALUE", help=set_help)
    p.add_argument("--fmu-dir", default=None, help="where to find the FMUs (default: assembly's)")
