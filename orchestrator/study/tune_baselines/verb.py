"""``quadfmu tune-baselines``: one documented tuning procedure for every position baseline.

The verb's options are the fields of :class:`~orchestrator.study.tune_baselines.options.
TuneOptions` (defaults and help texts from there).
"""

from __future__ import annotations

from pathlib import Path

from orchestrator.study.tune_baselines.options import TuneOptions
from orchestrator.study.verbs import add_options, options_from_args


def cmd_tune_baselines(args, stop=None) -> int:
    """Run ``quadfmu tune-baselines``; ``stop``: the CLI's stop object."""
    from orchestrator.resources import source_tree_refusal
    from orchestrator.study.executor import check_scheduler
    from orchestrator.study.tune_baselines.procedure import run
    from orchestrator.study.verbs import RESULTS, new_out_dir, usage_error

    out = Path(args.out) if getattr(args, "out", None) else new_out_dir(RESULTS, "tune-baselines")
    try:
        opts = options_from_args(TuneOptions, args, out=str(out))
        check_scheduler(opts.scheduler)  # before anything is written
    except ValueError as e:
        return usage_error(str(e))
    refusal = opts.update_defaults and source_tree_refusal(
        "--update-defaults", f"without it the tuned gains are written to "
        f"{out}/baseline_gains.json only")
    if refusal:
        return usage_error(refusal)
    r = run(opts, stop=stop)
    for law, s in r["summary"].items():
        print(f"{law}: J {s['J_placeholder']:.6f} -> {s['J_tuned']:.6f} m ({s['choice']})")
    print(f"wrote {out}/tuning.md, tuning.json, baseline_gains.json ({r['wall_time_s']:.0f} s)")
    return 0


def register(subparsers) -> None:
    """Add the ``tune-baselines`` verb."""
    p = subparsers.add_parser(
        "tune-baselines",
        help="tune the position baselines (PID, BS, SMC) on the spiral tuning flight",
        description=__doc__.split("\n\n")[0],
    )
    add_options(p, TuneOptions)
    p.set_defaults(func=cmd_tune_baselines)
