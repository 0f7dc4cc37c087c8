"""The ``quadfmu regress`` verb: check (default) or regenerate (``--update``) the per-FMU
references of :mod:`orchestrator.study.regress`."""

from __future__ import annotations

import sys
from pathlib import Path

from orchestrator.resources import source_tree_refusal
from orchestrator.study.regress.references import DATA, check_all, update


def cmd_regress(args) -> int:
    """Check (default) or regenerate (``--update``) the per-FMU references."""
    from orchestrator.study.common import FMU_DIR
    from orchestrator.study.verbs import usage_error

    fmu_dir = Path(args.fmu_dir) if args.fmu_dir else FMU_DIR
    data_dir = Path(args.data) if args.data else DATA
    if args.workers < 1:
        return usage_error(f"--workers {args.workers}: must be an integer >= 1")
    if args.update:
        refusal = args.data is None and source_tree_refusal(
            "regress --update", f"give --data DIR to write the new references there "
            f"(the packaged ones, {DATA}, stay as shipped)")
        if refusal:
            return usage_error(refusal)
        manifest = update(fmu_dir, data_dir, workers=args.workers)
        size = sum(f.stat().st_size for f in data_dir.glob("*.csv"))
        print(f"regress: {len(manifest['fmus'])} references in {data_dir} "
              f"({size / 1e6:.2f} MB)")
        return 0
    fmus = {p.stem: p for p in fmu_dir.glob("*.fmu")}
    try:
        results = check_all(fmus, data_dir, workers=args.workers, names=args.only or None)
    except (ValueError, OSError) as exc:
        return usage_error(str(exc))
    for name, msg in results.items():
        print(f"{name:16s} {'ok' if msg is None else 'DIFFERS'}")
    bad = [m for m in results.values() if m]
    for msg in bad:
        print(msg, file=sys.stderr)
    return 1 if bad else 0


def register(subparsers) -> None:
    """Add the ``regress`` verb."""
    p = subparsers.add_parser(
        "regress", help="run every FMU alone (fmpy) against its recorded reference",
        description="Run each FMU alone through fmpy.simulate_fmu on recorded inputs and "
                    "compare with its reference outputs (tests/data/regress/); --update "
                    "records new inputs from closed-loop runs and regenerates the references.",
    )
    p.add_argument("--update", action="store_true", help="regenerate inputs and references")
    p.add_argument("--fmu-dir", default=None,
                   help="FMU folder (default: the packaged FMUs, fmus/ in a checkout)")
    p.add_argument("--data", default=None,
                   help="reference folder (default: the packaged references, "
                        "tests/data/regress/ in a checkout; --update needs it outside one)")
    p.add_argument("--only", nargs="*", help="check only these FMUs (by name)")
    p.add_argument("--workers", type=int, default=2, help="FMU processes at a time (default 2)")
    p.set_defaults(func=cmd_regress)
