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

from orchestrator.resources import results_dir
from orchestrator.study.common import ATTITUDE_FMUS, POSITION_FMUS

#: where a verb writes when ``--out`` is not given: ``results/`` of the checkout, or of
#: the current folder for an installed copy (:func:`orchestrator.resources.results_dir`)
RESULTS = results_dir()


def new_out_dir(base: Path, stem: str) -> Path:
    """A fresh folder ``base/stem-YYYYmmdd-HHMMSS[-n]``."""
    stamp = time.strftime("%Y%m%d-%H%M%S")
    d = base / f"{stem}-{stamp}"
    n = 1
    while d.exists():
        n += 1
        d = base / f"{stem}-{stamp}-{n}"
    return d


#: Subprocesses a verb runs in sessions of their own (``reproduce``'s steps): a terminal's
#: signals do not reach them, so the CLI passes a second signal on to them before it ends
#: at once (:func:`pass_on`); the first one the verb passes on itself.
CHILDREN: set = set()


def pass_on(signum: int) -> None:
    """Send ``signum`` to every subprocess in :data:`CHILDREN` still running."""
    for child in list(CHILDREN):
        if child.poll() is None:
            try:
                child.send_signal(signum)
            except OSError:
                pass


def usage_error(msg: str) -> int:
    """Print ``quadfmu: error: MSG`` on stderr; returns the exit code of a usage error (2)."""
    print(f"quadfmu: error: {msg}", file=sys.stderr)
    return 2


def apply_swaps(assembly, position=None, attitude=None):
    """Swap the FMU of the ``position``/``attitude`` role (a flag overrides the file)."""
    from orchestrator.study.common import swap_roles

    return swap_roles(assembly, position, attitude, warn=lambda m: print(m, file=sys.stderr),
                      paths=True)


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


class DeprecatedAlias(argparse.Action):
    """A flag kept as an alias of another that says so on stderr (``--dt`` of ``--step``):
    ``quadfmu: --dt is deprecated: use --step``, and a DeprecationWarning for a Python
    caller of :func:`orchestrator.cli.main`. Giving both with different values is a usage
    error naming both."""

    def __init__(self, option_strings, dest, new_flag: str, **kw):
        self.new_flag = new_flag
        super().__init__(option_strings, dest, **kw)

    def __call__(self, parser, namespace, values, option_string=None):
        import warnings

        print(f"quadfmu: {option_string} is deprecated: use {self.new_flag}", file=sys.stderr)
        warnings.warn(f"{option_string} is deprecated: use {self.new_flag}",
                      DeprecationWarning, stacklevel=2)
        given = getattr(namespace, self.dest, None)
        if given is not None and given != values:
            parser.error(f"{self.new_flag} {given!r} and its deprecated alias "
                         f"{option_string} {values!r} differ; give {self.new_flag} only")
        setattr(namespace, self.dest, values)


def add_step_argument(p, help: str = "communication step h, s (default: assembly)") -> None:
    """``--step S``, and ``--dt S`` its deprecated alias (:class:`DeprecatedAlias`)."""
    p.add_argument("--step", type=float, default=None, help=help)
    p.add_argument("--dt", type=float, dest="step", action=DeprecatedAlias, new_flag="--step",
                   help=argparse.SUPPRESS)


def add_run_arguments(p, set_help: str) -> None:
    """The options every verb that runs or writes an assembly shares (read back as one
    run request by :func:`run_options_from_args`)."""
    p.add_argument("--t-end", type=float, default=None, help="end time, s (default: assembly)")
    add_step_argument(p)
    p.add_argument("--ordering", choices=["gauss-seidel", "jacobi"], default=None)
    p.add_argument("--position", default=None, metavar="|".join(sorted(POSITION_FMUS)) + "|FMU",
                   help="swap the position controller: one of ours by key, or an .fmu file "
                        "with the role's ports (docs/ports.md)")
    p.add_argument("--attitude", default=None, metavar="|".join(sorted(ATTITUDE_FMUS)) + "|FMU",
                   help="swap the attitude controller: one of ours by key, or an .fmu file "
                        "with the role's ports (docs/ports.md)")
    p.add_argument("--set", action="append", metavar="COMP.VAR=VALUE", help=set_help)
    p.add_argument("--fmu-dir", default=None, help="where to find the FMUs (default: assembly's)")


def run_options_from_args(args):
    """The run request the flags of :func:`add_run_arguments` give: a
    :class:`~orchestrator.cosim.master.RunOptions` (``--set`` in ``params``).

    Raises
    ------
    ValueError
        For a malformed ``--set``.
    """
    from orchestrator.cosim.master import RunOptions

    return RunOptions(params=parse_sets(args.set) or None, t_end=args.t_end, step=args.step,
                      ordering=args.ordering, fmu_dir=args.fmu_dir)


# -- flags from an options dataclass --------------------------------------------------
_KEY = "cli"


def option(default=dataclasses.MISSING, help: str = "", *, flag: str | None = None,
           to_cli=None, from_cli=None, **argparse_kw):
    """A field of a frozen options dataclass that is also a flag of its verb.

    The dataclass's default is the one default: argparse holds none, and the help shows
    it (``{default}`` in ``help`` places it; otherwise `` (default: X)`` is appended when
    the help does not mention a default itself).

    Parameters
    ----------
    default : object, optional
        The field's default. A field without one must be given by the verb (e.g. ``out``).
    help : str
        The flag's help text.
    flag : str, optional
        The flag (default ``--`` and the field name with ``_`` as ``-``).
    to_cli : callable, optional
        The default as the command line writes it (for the help: a tuple as ``1,2,3``).
    from_cli : callable, optional
        The parsed value as the field takes it (e.g. ``tuple`` of an ``nargs`` list).
    **argparse_kw
        ``add_argument`` keywords (``type``, ``choices``, ``nargs``, ``metavar``, ...).
    """
    meta = {_KEY: {"help": help, "flag": flag, "to_cli": to_cli, "from_cli": from_cli,
                   "kw": argparse_kw}}
    if default is dataclasses.MISSING:
        return dataclasses.field(metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


def cli_fields(cls) -> list[dataclasses.Field]:
    """The fields of ``cls`` declared with :func:`option`, in declaration order."""
    return [f for f in dataclasses.fields(cls) if _KEY in f.metadata]


def _shown(f: dataclasses.Field) -> str:
    value, conv = f.default, f.metadata[_KEY]["to_cli"]
    if conv is not None and value is not None:
        value = conv(value)
    if isinstance(value, float):
        return f"{value:g}"
    if isinstance(value, list | tuple):
        return " ".join(map(str, value))
    return str(value)


def add_options(parser, cls, skip=()) -> None:
    """Add one flag per :func:`option` field of the dataclass ``cls`` to ``parser``.

    A ``False`` default gives ``store_true`` (``True``: ``store_false``); otherwise the
    type is ``type`` or the default's (str for a ``None`` default). argparse holds no
    default (``argparse.SUPPRESS``): a flag not given is absent from the namespace, so
    the dataclass fills it in (:func:`options_from_args`) and a verb can see what was
    given (:func:`given_options`).
    """
    for f in cli_fields(cls):
        if f.name in skip:
            continue
        m = f.metadata[_KEY]
        kw = dict(m["kw"])
        flag = m["flag"] or "--" + f.name.replace("_", "-")
        text = m["help"]
        has_default = f.default is not dataclasses.MISSING
        if "{default}" in text:
            text = text.replace("{default}", _shown(f))
        elif has_default and f.default is not None and not isinstance(f.default, bool) \
                and "default" not in text:
            text = f"{text} (default: {_shown(f)})"
        kw["help"] = text
        if isinstance(f.default, bool) and "type" not in kw:
            kw.setdefault("action", "store_false" if f.default else "store_true")
        elif "action" not in kw and "type" not in kw:
            kind = type(f.default) if has_default and f.default is not None else str
            if kind not in (list, tuple):
                kw["type"] = kind
        parser.add_argument(flag, dest=f.name, default=argparse.SUPPRESS, **kw)


def given_options(cls, args) -> dict:
    """``{name: value}`` of the :func:`option` fields of ``cls`` given on the command line."""
    out = {}
    for f in cli_fields(cls):
        if hasattr(args, f.name):
            value, conv = getattr(args, f.name), f.metadata[_KEY]["from_cli"]
            out[f.name] = conv(value) if conv is not None and value is not None else value
    return out


def options_from_args(cls, args, **overrides):
    """``cls`` built from the flags given, ``overrides`` and the dataclass's own defaults."""
    return cls(**{**given_options(cls, args), **overrides})
