"""The ``quadfmu identify`` verb: its arguments, the command, and its provenance line."""

from __future__ import annotations

import os
import sys
from pathlib import Path

from orchestrator.resources import source_tree_refusal
from orchestrator.study.executor import check_scheduler
from orchestrator.study.identify.algorithm import fmt_diag, identify
from orchestrator.study.identify.options import (
    DEFAULTS_FILE,
    DEFAULTS_RELATIVE,
    IdentifyCommand,
    IdentifyOptions,
)
from orchestrator.study.identify.regression import IdentificationError
from orchestrator.study.identify.report import (
    source_line,
    update_defaults,
    write_outputs,
    write_partial,
)
from orchestrator.study.verbs import (
    RESULTS,
    add_options,
    new_out_dir,
    options_from_args,
    usage_error,
)


def command_line(options: IdentifyOptions, update_defaults: bool = False,
                 defaults_file: str | os.PathLike | None = None) -> str:
    """The ``quadfmu identify`` command that reproduces ``options`` (for provenance).

    ``defaults_file`` (the ``--defaults-file`` of ``--update-defaults``) is named only
    when it is not the shipped file.
    """
    import shlex

    d = IdentifyOptions()
    parts = ["quadfmu identify", f"--t1 {options.t1:g}", f"--eps {options.eps:g}",
             f"--max-iter {options.max_iter}"]
    if options.noise:
        parts.append("--noise")
    if Path(options.assembly).resolve() != Path(d.assembly).resolve():
        parts.append(f"--assembly {shlex.quote(options.assembly)}")
    if options.fmu_dir is not None:
        parts.append(f"--fmu-dir {shlex.quote(options.fmu_dir)}")
    if update_defaults:
        parts.append("--update-defaults")
        if defaults_file is not None and Path(defaults_file).resolve() != DEFAULTS_FILE.resolve():
            parts.append(f"--defaults-file {shlex.quote(str(defaults_file))}")
    return " ".join(parts)


def _print_result(result, s: dict, out: Path) -> None:
    """The verb's lines on stdout for a finished run."""
    ph = s["physics"]
    print(f"wrote {out}/identify.md, identified.json, iterations.json, iterations.png")
    print(f"{'converged' if result.converged else 'NOT converged'} after "
          f"{result.n_iterations} iteration(s), last change {result.final.change:.3e}; "
          f"G diag {fmt_diag(result.G)} vs 1/J "
          f"{' '.join(f'{x:.4f}' for x in ph['reference_diag'])} "
          f"(max diag error {100 * ph['max_abs_diag_rel_error']:.3f} %, max off-diagonal "
          f"{100 * ph['max_offdiag_rel']:.3f} %); {result.wall_time_s:.1f} s")


def _update_defaults(result, cmd: IdentifyCommand, command: str) -> int:
    """``--update-defaults``: rewrite the defaults file if the run converged."""
    target = DEFAULTS_FILE if cmd.defaults_file is None else Path(cmd.defaults_file)
    if not result.converged:
        return usage_error(f"--update-defaults: not converged (last relative change "
                           f"{result.final.change:.3e} > eps {result.options.eps:g}); "
                           f"{target} is unchanged")
    path = update_defaults(result.F1, result.G, source_line(result, command), path=target)
    print(f"rewrote {path}")
    if path.resolve() == DEFAULTS_FILE.resolve():
        print("the FMUs embed these defaults: rebuild them (`quadfmu build`) and commit "
              f"{DEFAULTS_RELATIVE.as_posix()} together with fmus/", file=sys.stderr)
    return 0


def cmd_identify(args, stop=None) -> int:
    """Run ``quadfmu identify``; returns the exit code (2 for a usage error); ``stop``: the
    CLI's stop object, read by every flight in this process."""
    cmd = options_from_args(IdentifyCommand, args)
    try:
        options = options_from_args(IdentifyOptions, args)
        check_scheduler(options.scheduler)  # before anything is written
    except ValueError as e:
        return usage_error(str(e))
    if cmd.defaults_file is not None and not cmd.update_defaults:
        return usage_error("--defaults-file is the file --update-defaults rewrites: "
                           "give --update-defaults too")
    refusal = cmd.update_defaults and cmd.defaults_file is None and source_tree_refusal(
        "--update-defaults", "give --defaults-file FILE to write the identified F1, G "
        "into a file of yours (the FMUs read their shipped defaults; --set overrides them)")
    if refusal:
        return usage_error(refusal)
    out = Path(cmd.out) if cmd.out else new_out_dir(RESULTS, "identify")
    command = command_line(options, cmd.update_defaults, cmd.defaults_file)
    try:
        result = identify(options, stop=stop)
    except IdentificationError as e:
        write_partial(e.iterations, out, command, str(e))
        print(f"wrote {out}/iterations.json ({len(e.iterations)} experiment(s))")
        return usage_error(str(e))
    _print_result(result, write_outputs(result, out, command), out)
    return _update_defaults(result, cmd, command) if cmd.update_defaults else 0


def register(subparsers) -> None:
    """Add the ``identify`` verb."""
    p = subparsers.add_parser(
        "identify",
        help="Algorithm 1: identify the MFISMC's F1 and G from flights "
             "(docs/experiments.md#identification)",
        description="Experiment 0 flies the attitude PID; each further experiment flies the "
                    "AttitudeMFISMC with the previous regression's F1, G, until the relative "
                    "change of [F1 G] is <= eps. Writes only under --out unless "
                    "--update-defaults.",
    )
    add_options(p, IdentifyOptions)
    add_options(p, IdentifyCommand)
    p.set_defaults(func=cmd_identify)
