"""``quadfmu``: one verb per job. This module parses and dispatches only: each verb's
package under :mod:`orchestrator.study` has its options dataclass and ``run(options,
stop)``; the CLI owns the signals and hands the stop object down."""

from __future__ import annotations

import argparse
import sys

from orchestrator.study import VERBS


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
