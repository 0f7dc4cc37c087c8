"""CLI options generated from a frozen options dataclass: one source of defaults and help.

A field declared with :func:`option` is also a command-line option: its flag is
``--name-with-hyphens`` (or ``flag``), its default the field's default, its help the
field's ``help``. :func:`add_options` adds them to a parser, :func:`options_from_args`
builds the dataclass back from the parsed arguments, so no default is written twice::

    @dataclass(frozen=True)
    class Options:
        out: str = option(help="output folder")
        seeds: int = option(3, help="RBF seeds per preset")

    add_options(parser, Options)
    opts = options_from_args(Options, args, out=str(folder))

Used by the ``compare`` and ``tune-baselines`` verbs (a helper of
:mod:`orchestrator.study.verbs` can take its place once there is one).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Iterable

_KEY = "cli"
MISSING = dataclasses.MISSING


def option(default=MISSING, *, help: str, flag: str | None = None, type: Callable | None = None,
           choices: Iterable | None = None, nargs: str | None = None,
           metavar: str | None = None, to_cli: Callable | None = None,
           from_cli: Callable | None = None):
    """A dataclass field that is also a CLI option.

    Parameters
    ----------
    default : object, optional
        The field's default (and the option's). A field without one is required by the
        dataclass; its option defaults to None (the verb fills it in, e.g. ``--out``).
    help : str
        The option's help text.
    flag : str, optional
        The flag (default ``--`` and the field name with ``_`` as ``-``).
    type : callable, optional
        argparse's ``type`` (default: the default's type; bool fields are
        ``store_true`` flags).
    choices, nargs, metavar :
        As in :meth:`argparse.ArgumentParser.add_argument`.
    to_cli : callable, optional
        The default as argparse shows and parses it (e.g. a tuple as ``"1,2,3"``; argparse
        applies ``type`` to a string default).
    from_cli : callable, optional
        The parsed value as the field takes it (e.g. ``tuple`` of an ``nargs`` list).
    """
    meta = {_KEY: {"help": help, "flag": flag, "type": type, "choices": choices,
                   "nargs": nargs, "metavar": metavar, "to_cli": to_cli,
                   "from_cli": from_cli}}
    if default is MISSING:
        return dataclasses.field(metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


def cli_fields(cls) -> list[dataclasses.Field]:
    """The fields of ``cls`` declared with :func:`option`, in declaration order."""
    return [f for f in dataclasses.fields(cls) if _KEY in f.metadata]


def add_options(parser, cls, skip: Iterable[str] = ()) -> None:
    """Add one argparse option per :func:`option` field of ``cls`` (except ``skip``)."""
    skip = set(skip)
    for f in cli_fields(cls):
        if f.name in skip:
            continue
        m = f.metadata[_KEY]
        default = None if f.default is MISSING else f.default
        flag = m["flag"] or "--" + f.name.replace("_", "-")
        kw = {"dest": f.name, "help": m["help"]}
        if isinstance(default, bool) and m["type"] is None:
            parser.add_argument(flag, action="store_false" if default else "store_true",
                                default=default, **kw)
            continue
        kw["default"] = m["to_cli"](default) if m["to_cli"] and default is not None else default
        kind = m["type"] or (type(default) if default is not None else None)
        if kind is not None and kind not in (list, tuple):
            kw["type"] = kind
        for k in ("choices", "nargs", "metavar"):
            if m[k] is not None:
                kw[k] = m[k]
        parser.add_argument(flag, **kw)


def options_from_args(cls, args, **given):
    """``cls(**given, **{field: parsed value})`` for every :func:`option` field not given."""
    kw = {}
    for f in cli_fields(cls):
        if f.name in given:
            continue
        value = getattr(args, f.name)
        conv = f.metadata[_KEY]["from_cli"]
        kw[f.name] = conv(value) if conv is not None and value is not None else value
    return cls(**given, **kw)
