"""The ``quadfmu simulate`` verb: its flags and the command."""

from __future__ import annotations

from orchestrator.study.simulate.options import SimulateOptions
from orchestrator.study.verbs import (
    add_options,
    add_run_arguments,
    options_from_args,
    run_options_from_args,
    usage_error,
)


def cmd_simulate(args, stop=None, streams: list | None = None) -> int:
    """Run ``quadfmu simulate``; ``stop`` (the CLI's StopFlag) stops the run at its next
    step; every CSV stream opened is appended to ``streams`` (the CLI closes them on a
    second signal)."""
    from orchestrator.study.simulate.run import run

    try:
        options = options_from_args(SimulateOptions, args, position=args.position,
                                    attitude=args.attitude,
                                    request=run_options_from_args(args))
    except ValueError as e:
        return usage_error(str(e))
    return run(options, stop=stop, streams=streams)


def register(subparsers) -> None:
    """Add the ``simulate`` verb."""
    s = subparsers.add_parser("simulate",
                              help="run an assembly; write result.csv, metrics.json, report")
    add_options(s, SimulateOptions, skip=("out",))
    add_run_arguments(s, set_help="override a parameter (repeatable)")
    add_options(s, SimulateOptions, skip=("assembly",))
    s.set_defaults(func=cmd_simulate)
