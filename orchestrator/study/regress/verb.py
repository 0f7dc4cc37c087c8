"""The ``quadfmu regress`` verb: check (default) or regenerate (``--update``) the per-FMU
references of :mod:`orchestrator.study.regress`.

The verb's options are the fields of :class:`RegressOptions` (flags, defaults and help
texts from there); :func:`run` does the work.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path

from orchestrator.resources import source_tree_refusal
from orchestrator.study.regress.references import DATA, check_all, update
from orchestrator.study.verbs import add_options, option, options_from_args, usage_error


@dataclass(frozen=True)
class RegressOptions:
    """What ``quadfmu regress`` checks or regenerates.

    Attributes
    ----------
    update : bool
        Regenerate the inputs and references instead of checking them.
    fmu_dir, data : str or None
        The FMU folder and the reference folder (None: the packaged ones).
    only : tuple of str or None
        Check only these FMUs (by name).
    workers : int
        FMU processes at a time.
    """

    update: bool = option(False, "regenerate inputs and references")
    fmu_dir: str | None = option(None, "FMU folder (default: the packaged FMUs, fmus/ in a "
                                 "checkout)")
    data: str | None = option(None, "reference folder (default: the packaged references, "
                              "tests/data/regress/ in a checkout; --update needs it outside "
                              "one)")
    only: tuple | None = option(None, "check only these FMUs (by name)", nargs="*",
                                from_cli=tuple)
    workers: int = option(2, "FMU processes at a time (default 2)")

    def __post_init__(self):
        if isinstance(self.workers, bool) or not isinstance(self.workers, int) \
                or self.workers < 1:
            raise ValueError(f"--workers {self.workers}: must be an integer >= 1")


def run(options: RegressOptions, stop=None) -> int:
    """Check (default) or regenerate (``update``) the per-FMU references; returns the exit
    status (1: a reference differs). ``stop`` is read by the closed-loop runs of
    ``--update`` (the FMUs alone run in worker processes of their own)."""
    from orchestrator.study.common import FMU_DIR

    fmu_dir = Path(options.fmu_dir) if options.fmu_dir else FMU_DIR
    data_dir = Path(options.data) if options.data else DATA
    if options.update:
        refusal = options.data is None and source_tree_refusal(
            "regress --update", f"give --data DIR to write the new references there "
            f"(the packaged ones, {DATA}, stay as shipped)")
        if refusal:
            return usage_error(refusal)
        manifest = update(fmu_dir, data_dir, workers=options.workers, stop=stop)
        size = sum(f.stat().st_size for f in data_dir.glob("*.csv"))
        print(f"regress: {len(manifest['fmus'])} references in {data_dir} "
              f"({size / 1e6:.2f} MB)")
        return 0
    fmus = {p.stem: p for p in fmu_dir.glob("*.fmu")}
    try:
        results = check_all(fmus, data_dir, workers=options.workers,
                            names=list(options.only) if options.only else None)
    except (ValueError, OSError) as exc:
        return usage_error(str(exc))
    for name, msg in results.items():
        print(f"{name:16s} {'ok' if msg is None else 'DIFFERS'}")
    bad = [m for m in results.values() if m]
    for msg in bad:
        print(msg, file=sys.stderr)
    return 1 if bad else 0


def cmd_regress(args, stop=None) -> int:
    """Run ``quadfmu regress`` from its flags."""
    try:
        options = options_from_args(RegressOptions, args)
    except ValueError as e:
        return usage_error(str(e))
    return run(options, stop=stop)


def register(subparsers) -> None:
    """Add the ``regress`` verb."""
    p = subparsers.add_parser(
        "regress", help="run every FMU alone (fmpy) against its recorded reference",
        description="Run each FMU alone through fmpy.simulate_fmu on recorded inputs and "
                    "compare with its reference outputs (tests/data/regress/); --update "
                    "records new inputs from closed-loop runs and regenerates the references.",
    )
    add_options(p, RegressOptions)
    p.set_defaults(func=cmd_regress)
