"""``quadfmu compare``: the paper's comparison (Table 2, Figs. 3, 5–7), flown alike for all.

The verb's options are the fields of :class:`~orchestrator.study.compare.options.
CompareOptions` (defaults and help texts from there).
"""

from __future__ import annotations

from pathlib import Path

from orchestrator.study.compare.options import CompareOptions
from orchestrator.study.verbs import add_options, options_from_args


def cmd_compare(args, stop=None) -> int:
    """Run ``quadfmu compare``; ``stop``: the CLI's stop object."""
    from orchestrator.study.compare.run import compare
    from orchestrator.study.executor import check_scheduler
    from orchestrator.study.verbs import RESULTS, new_out_dir, usage_error

    out = Path(args.out) if getattr(args, "out", None) else new_out_dir(RESULTS, "compare")
    try:
        opts = options_from_args(CompareOptions, args, out=str(out))
        check_scheduler(opts.scheduler)  # before anything is written
    except ValueError as e:
        return usage_error(str(e))
    s = compare(opts, stop=stop)
    print((out / "table2.md").read_text(encoding="utf-8").split("\n\n")[1])
    print(f"wrote {out}/table2.csv, table2.md, attitude.*, "
          f"{'noise.*, ' if opts.noise else ''}figures, report.md "
          f"({s['wall_time_s']:.0f} s wall)")
    return 1 if any(r["failed"] for r in s["runs"]) else 0


def register(subparsers) -> None:
    """Add the ``compare`` verb."""
    p = subparsers.add_parser(
        "compare",
        help="the paper's comparison: Table 2, Figs. 3, 5-7 (all controllers, same scenario)",
        description=__doc__.split("\n\n")[0],
    )
    add_options(p, CompareOptions)
    p.set_defaults(func=cmd_compare)
