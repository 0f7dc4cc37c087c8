"""``quadfmu``: one verb per job. This module parses and dispatches only: each verb's
package under :mod:`orchestrator.study` has its options dataclass and ``run(options,
stop)``; the CLI owns the signals and hands the stop object down."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from orchestrator.study import VERBS
from orchestrator.study.common import FMU_DIR
from orchestrator.study.verbs import usage_error


# -- build ------------------------------------------------------------------
def cmd_build(args, stop=None) -> int:
    from orchestrator.fmubuild import build, loader
    from orchestrator.resources import source_tree_refusal

    if args.out is None:
        refusal = source_tree_refusal("build (into fmus/)", "give --out DIR to build the "
                                      "FMUs there")
        if refusal:
            return usage_error(refusal)
    out = Path(args.out) if args.out is not None else FMU_DIR
    try:
        if args.loader:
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
    paths = build.build_all(out, names=args.only or None,
                            progress=lambda p: print(f"built {p}"))
    bad = 0
    for p in paths:
        msgs = build.validate(p)
        if msgs:
            bad += 1
            print(f"{p.name}: fmpy validation: {'; '.join(msgs)}", file=sys.stderr)
    print(f"{len(paths)} FMUs in {out} ({'all validate clean' if not bad else f'{bad} invalid'})")
    return 1 if bad else 0


# -- info -------------------------------------------------------------------
def cmd_info(args, stop=None) -> int:
    from orchestrator.cosim.info import describe

    path = Path(args.fmu)
    if not path.exists() and (FMU_DIR / path).exists():
        path = FMU_DIR / path
    if not path.exists() and (FMU_DIR / f"{args.fmu}.fmu").exists():
        path = FMU_DIR / f"{args.fmu}.fmu"
    if not path.exists():
        return usage_error(f"no FMU at {args.fmu} (nor in {FMU_DIR})")
    if not path.is_file():
        return usage_error(f"{path}: a folder, not an .fmu file")
    from orchestrator.cosim.fmu import FMUFormatError

    try:
        text = describe(path)
    except (FMUFormatError, OSError) as e:
        return usage_error(str(e))
    print(text)
    return 0


def write_failure(verb: str, e: OSError) -> int:
    """The system refused the verb something during its work (a full disk, a file size
    limit, a folder made read-only meanwhile, a scheduler out of reach): the reason and
    the file, no traceback, exit 1. Bad input is refused before the work starts (exit 2)."""
    where = f": {e.filename}" if e.filename else ""
    print(f"quadfmu: {verb}: {e.strerror or e}{where}; what was written before stays",
          file=sys.stderr)
    return 1


def make_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="quadfmu",
        description="FMI co-simulation of An, Zhou & Wang (2024): build, simulate, reproduce.",
    )
    sub = p.add_subparsers(dest="verb", required=True)

    b = sub.add_parser("build", help="build every FMU into fmus/ (or --out)")
    b.add_argument("--out", default=None,
                   help="output folder (default: fmus/ of the checkout; an installed copy "
                        "needs --out)")
    b.add_argument("--only", nargs="*", help="build only these FMUs (by name)")
    b.add_argument("--loader", action="store_true",
                   help="first recompile the C loader every FMU's binary starts with "
                        "(needs a C compiler; docs/hosts.md), then build")
    b.set_defaults(func=cmd_build)

    i = sub.add_parser("info", help="ports, units, parameters and defaults of an FMU")
    i.add_argument("fmu", help="path to an .fmu, or a packaged FMU's name (quadfmu fmus)")
    i.set_defaults(func=cmd_info)

    import importlib

    for verb in VERBS:  # each verb's package registers its flags (orchestrator.study)
        importlib.import_module(f"{__package__}.study.{verb}").register(sub)
    return p


def main(argv=None) -> int:
    args = make_parser().parse_args(argv)
    if args.verb == "simulate":  # its own handling: it keeps the part flown
        return _run_simulate(args)
    return _run_verb(args)


def _run_simulate(args) -> int:
    """``quadfmu simulate``; SIGINT and SIGTERM stop the run at the next step (the verb
    writes what was flown); a second one closes result.csv and ends the process."""
    from orchestrator import signals
    from orchestrator.cosim import master

    flag = master.StopFlag()
    streams: list = []

    def second(signum):
        for stream in streams:
            stream.close()
        print(f"quadfmu: {signals.signal_name(signum)} again: stopped at once",
              file=sys.stderr)

    with signals.stop_on_signals(flag, on_second=second):
        try:
            return args.func(args, stop=flag, streams=streams)
        except OSError as e:
            return write_failure("simulate", e)


def _run_verb(args) -> int:
    """Run a verb; the first SIGINT or SIGTERM stops it (docs/cosim.md, Interruptions).

    No FMU is blamed: a flight in this process stops at its next step boundary, a wait
    on Dask workers ends at once; the executor then cancels what is pending and shuts
    its cluster down (the workers remove their extracted FMUs). What a verb keeps of the
    work done is its own (``sweep`` keeps every finished run); the exit status is 130
    (SIGINT) or 143 (SIGTERM).
    """
    from orchestrator import signals
    from orchestrator.cosim import master

    def second(signum):
        from orchestrator.study.executor import remove_scratch
        from orchestrator.study.verbs import pass_on

        pass_on(signum)  # a step of reproduce ends at once too
        remove_scratch()
        print(f"quadfmu: {signals.signal_name(signum)} again: stopped at once",
              file=sys.stderr)

    with signals.interrupt_on_signals(on_second=second) as flag:
        try:
            code = args.func(args, stop=flag)
        except master.Interrupted as e:
            print(f"quadfmu: {args.verb}: {e}; stopped", file=sys.stderr)
            return 128 + e.signal
        except OSError as e:
            return write_failure(args.verb, e)
        if flag.signal and code == 0:  # after the last flight: the work is complete
            print(f"quadfmu: {args.verb}: interrupted "
                  f"({signals.signal_name(flag.signal)}) as it finished",
                  file=sys.stderr)
            return 128 + flag.signal
        return code


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
