"""What the CLI and the verbs of the studies share: output folders, usage errors, the
options of a run (``--t-end``, ``--set``, role swaps, ...), and flags generated from an
options dataclass (:func:`option`, :func:`add_options`, :func:`options_from_args`).

The CLI (:mod:`orchestrator.cli`) and every verb import this module; it imports
neither of them, so the arrows point one way (cli -> study).
"""

from __future__ import annotations

import argparse
import dataclasses
import re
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


#: what ``--set`` reads as a number: plain decimal notation only (no ``1_6``, no hex)
_INT = re.compile(r"[+-]?[0-9]+")
_FLOAT = re.compile(r"[+-]?([0-9]+\.?[0-9]*|\.[0-9]+)([eE][+-]?[0-9]+)?")


def set_value(text: str):
    """A ``--set`` value: an int, a float, ``true``/``false``, or else the text itself.

    Numbers are read strictly (decimal notation, as TOML writes them): ``1_6`` or ``0x10``
    stay text, so the assembly check refuses them for a numeric variable, naming it.
    """
    t = text.strip()
    if _INT.fullmatch(t):
        return int(t)
    if _FLOAT.fullmatch(t):
        return float(t)
    if t.lower() in ("true", "false"):
        return t.lower() == "true"
    return text


def parse_sets(items) -> dict:
    """``comp.var=value`` pairs into a dict (numbers and true/false parsed, else text)."""
    out = {}
    for it in items or ():
        if "=" not in it:
            raise ValueError(f"--set {it!r}: expected component.variable=value")
        k, v = it.split("=", 1)
        if not k.strip() or "." not in k:
            raise ValueError(f"--set {it!r}: expected component.variable=value")
        out[k.strip()] = set_value(v)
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


# -- flags from an options dataclass --------------------------------------------------
def option(default, help: str, **argparse_kw):
    """A field of a frozen options dataclass that is also a flag of its verb.

    Parameters
    ----------
    default : object
        The one default (the dataclass's); ``{default}`` in ``help`` shows it.
    help : str
        The flag's help text.
    **argparse_kw
        ``flag`` (default ``--name-with-dashes``) and ``add_argument`` keywords
        (``type``, ``metavar``, ``action``, ...).
    """
    return dataclasses.field(default=default, metadata={"help": help, **argparse_kw})


def add_options(parser, cls) -> None:
    """Add one flag per :func:`option` field of the dataclass ``cls`` to ``parser``.

    A ``False`` default gives ``store_true``; otherwise the type is the default's (str for
    a ``None`` default unless ``type`` is given). argparse holds no default
    (``argparse.SUPPRESS``): a flag not given is absent from the namespace, so the
    dataclass fills it in (:func:`options_from_args`) and a verb can see what was given
    (:func:`given_options`).
    """
    for f in dataclasses.fields(cls):
        if "help" not in f.metadata:
            continue
        kw = dict(f.metadata)
        flag = kw.pop("flag", "--" + f.name.replace("_", "-"))
        shown = f"{f.default:g}" if isinstance(f.default, float) else str(f.default)
        kw["help"] = kw["help"].replace("{default}", shown)
        if f.default is False:
            kw.setdefault("action", "store_true")
        elif "action" not in kw:
            kw.setdefault("type", str if f.default is None else type(f.default))
        parser.add_argument(flag, dest=f.name, default=argparse.SUPPRESS, **kw)


def given_options(cls, args) -> dict:
    """``{name: value}`` of the :func:`option` fields of ``cls`` given on the command line."""
    return {f.name: getattr(args, f.name) for f in dataclasses.fields(cls)
            if "help" in f.metadata and hasattr(args, f.name)}


def options_from_args(cls, args, **overrides):
    """``cls`` built from the flags given, ``overrides`` and the dataclass's own defaults."""
    return cls(**{**given_options(cls, args), **overrides})
