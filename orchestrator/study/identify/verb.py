"""The ``quadfmu identify`` verb: its arguments, the command, and its provenance line."""

from __future__ import annotations

import os
from pathlib import Path

from orchestrator.study.common import FMU_DIR, REPO
from orchestrator.study.identify.algorithm import _fmt_diag, identify
from orchestrator.study.identify.options import (
    DEFAULTS_FILE,
    DEFAULTS_RELATIVE,
    PAPER_NOISE_STD,
    IdentifyOptions,
)
from orchestrator.study.identify.regression import IdentificationError
from orchestrator.study.identify.report import (
    source_line,
    update_defaults,
    write_outputs,
    write_partial,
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


def cmd_identify(args) -> int:
    import sys

    from orchestrator.study.verbs import new_out_dir, usage_error

    try:
        options = IdentifyOptions(
            t1=args.t1, eps=args.eps, max_iter=args.max_iter, noise=args.noise,
            assembly=args.assembly, fmu_dir=args.fmu_dir,
        )
    except ValueError as e:
        return usage_error(str(e))
    if args.defaults_file is not None and not args.update_defaults:
        return usage_error("--defaults-file is the file --update-defaults rewrites: "
                    "give --update-defaults too")
    out = Path(args.out) if args.out else new_out_dir(REPO / "results", "identify")
    command = command_line(options, args.update_defaults, args.defaults_file)
    try:
        result = identify(options)
    except IdentificationError as e:
        write_partial(e.iterations, out, command, str(e))
        print(f"wrote {out}/iterations.json ({len(e.iterations)} experiment(s))")
        return usage_error(str(e))
    s = write_outputs(result, out, command)
    ph = s["physics"]
    print(f"wrote {out}/identify.md, identified.json, iterations.json, iterations.png")
    print(f"{'converged' if result.converged else 'NOT converged'} after "
          f"{result.n_iterations} iteration(s), last change {result.final.change:.3e}; "
          f"G diag {_fmt_diag(result.G)} vs 1/J "
          f"{' '.join(f'{x:.4f}' for x in ph['reference_diag'])} "
          f"(max diag error {100 * ph['max_abs_diag_rel_error']:.3f} %, max off-diagonal "
          f"{100 * ph['max_offdiag_rel']:.3f} %); {result.wall_time_s:.1f} s")
    if args.update_defaults:
        target = DEFAULTS_FILE if args.defaults_file is None else Path(args.defaults_file)
        if not result.converged:
            return usage_error(f"--update-defaults: not converged (last relative change "
                        f"{result.final.change:.3e} > eps {options.eps:g}); {target} is "
                        "unchanged")
        path = update_defaults(result.F1, result.G, source_line(result, command), path=target)
        print(f"rewrote {path}")
        if path.resolve() == DEFAULTS_FILE.resolve():
            print("the FMUs embed these defaults: rebuild them (`quadfmu build`) and commit "
                  f"{DEFAULTS_RELATIVE.as_posix()} together with fmus/", file=sys.stderr)
    return 0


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
    d = IdentifyOptions()
    p.add_argument("--out", default=None, help="output folder (default: new folder in results/)")
    p.add_argument("--t1", type=float, default=d.t1,
                   help=f"length T1 of each experiment, s (default {d.t1:g})")
    p.add_argument("--eps", type=float, default=d.eps,
                   help=f"stop when the relative change of [F1 G] is <= eps (default {d.eps:g})")
    p.add_argument("--max-iter", type=int, default=d.max_iter,
                   help=f"at most this many MFISMC iterations after the PID experiment "
                        f"(default {d.max_iter})")
    p.add_argument("--noise", action="store_true",
                   help=f"measurement noise on (attitude std {PAPER_NOISE_STD:g} rad, paper "
                        f"Fig. 7)")
    p.add_argument("--assembly", default=d.assembly,
                   help="scenario assembly (default: the paper's circle)")
    p.add_argument("--fmu-dir", default=None,
                   help=f"where to find the FMUs (default: the assembly's, {FMU_DIR.name}/)")
    p.add_argument("--update-defaults", action="store_true",
                   help=f"rewrite {DEFAULTS_RELATIVE.as_posix()} (or --defaults-file) with the "
                        "result, only if the run converged (then rebuild the FMUs and commit)")
    p.add_argument("--defaults-file", default=None, metavar="FILE",
                   help=f"with --update-defaults: the file to rewrite instead of "
                        f"{DEFAULTS_RELATIVE.as_posix()} (e.g. a copy, to try the update "
                        "without touching the tracked file)")
    p.set_defaults(func=cmd_identify)
