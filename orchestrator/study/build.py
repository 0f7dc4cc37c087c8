"""``quadfmu build``: build every FMU of the catalogue into fmus/ (or ``--out``).

The verb's options are the fields of :class:`BuildOptions`; :func:`run` does the work
(:mod:`orchestrator.fmubuild.build`, the loader of :mod:`orchestrator.fmubuild.loader`).
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path

from orchestrator.study.verbs import add_options, option, options_from_args, usage_error


@dataclass(frozen=True)
class BuildOptions:
    """What ``quadfmu build`` builds, and where.

    Attributes
    ----------
    out : str or None
        The output folder (None: fmus/ of the checkout; an installed copy needs one).
    only : tuple of str or None
        Build only these FMUs (by name).
    loader : bool
        First recompile the C loader every FMU's binary starts with.
    """

    out: str | None = option(None, "output folder (default: fmus/ of the checkout; an "
                             "installed copy needs --out)")
    only: tuple | None = option(None, "build only these FMUs (by name)", nargs="*",
                                from_cli=tuple)
    loader: bool = option(False, "first recompile the C loader every FMU's binary starts "
                          "with (needs a C compiler; docs/hosts.md), then build")


def run(options: BuildOptions, stop=None) -> int:
    """Build (and validate) the FMUs; returns the exit status (1: an FMU is invalid or the
    loader is stale; 2: a usage error). ``stop`` is not read: a build is short."""
    from orchestrator.fmubuild import build, loader
    from orchestrator.resources import source_tree_refusal
    from orchestrator.study.common import FMU_DIR

    if options.out is None:
        refusal = source_tree_refusal("build (into fmus/)", "give --out DIR to build the "
                                      "FMUs there")
        if refusal:
            return usage_error(refusal)
    out = Path(options.out) if options.out is not None else FMU_DIR
    try:
        if options.loader:
            refusal = source_tree_refusal("build --loader (into orchestrator/fmubuild/loader/)",
                                          "the loader is recompiled in a checkout only")
            if refusal:
                return usage_error(refusal)
            rec = loader.compile_loader()
            print(f"compiled {loader.BINARY} ({rec['compiler']}; sha256 "
                  f"{rec['binary_sha256'][:16]}); commit it with {loader.RECORD.name}")
        loader.committed_binary()  # refuse a stale loader before building anything
    except loader.LoaderError as e:
        print(f"quadfmu build: {e}", file=sys.stderr)
        return 1
    paths = build.build_all(out, names=list(options.only) if options.only else None,
                            progress=lambda p: print(f"built {p}"))
    bad = 0
    for p in paths:
        msgs = build.validate(p)
        if msgs:
            bad += 1
            print(f"{p.name}: fmpy validation: {'; '.join(msgs)}", file=sys.stderr)
    print(f"{len(paths)} FMUs in {out} ({'all validate clean' if not bad else f'{bad} invalid'})")
    return 1 if bad else 0


def cmd_build(args, stop=None) -> int:
    """Run ``quadfmu build`` from its flags."""
    return run(options_from_args(BuildOptions, args), stop=stop)


def register(subparsers) -> None:
    """Add the ``build`` verb."""
    b = subparsers.add_parser("build", help="build every FMU into fmus/ (or --out)")
    add_options(b, BuildOptions)
    b.set_defaults(func=cmd_build)
